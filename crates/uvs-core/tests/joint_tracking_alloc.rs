//! The joint-tracking law's hot path allocates nothing after construction: 2 s of
//! `ScenarioController::step` of the `gen3-excitation` scenario on the Rust plant (and the
//! plant's steps), and its error path. A counting global allocator counts every allocation while
//! the steps run.

use std::path::PathBuf;

use uvs_core::sim::plant::Plant;
use uvs_core::sim::runner::ScenarioController;
use uvs_core::sim::scenario::Scenario;

#[path = "support/counting_alloc.rs"]
mod counting_alloc;
use counting_alloc::count;

#[test]
fn joint_tracking_steps_allocate_nothing() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let text =
        std::fs::read_to_string(root.join("python/uvs/scenarios/gen3-excitation.toml")).unwrap();
    let urdf = std::fs::read_to_string(root.join("python/uvs/robots/data/gen3.urdf")).unwrap();
    let mut s = Scenario::from_toml(&text).unwrap();
    s.trajectory = match s.trajectory {
        uvs_core::sim::scenario::TrajectoryConfig::Excitation(mut x) => {
            x.iterations = 20; // the design is construction, not the hot path
            uvs_core::sim::scenario::TrajectoryConfig::Excitation(x)
        }
        t => t,
    };
    let mut ctl = ScenarioController::new(&s, &urdf).unwrap();
    let (marker, _) = s.robot.marker_corners_local();
    let mut plant = Plant::new(
        ctl.model().clone(),
        s.robot.tip(),
        &marker,
        0.0,
        0.0,
        ctl.q0(),
    )
    .unwrap();
    let dt = s.dt;
    let mut q = [0.0; 4];
    let mut dq = [0.0; 4];
    let mut tau = [0.0; 4];
    // one warm-up step
    tau.copy_from_slice(ctl.step(0.0, dt, plant.q(), plant.dq(), None).unwrap());
    plant.step(&tau, dt).unwrap();
    let mut errs = 0;
    let n = count(|| {
        for k in 1..2000 {
            q.copy_from_slice(plant.q());
            dq.copy_from_slice(plant.dq());
            match ctl.step(k as f64 * dt, dt, &q, &dq, None) {
                Ok(t) => tau.copy_from_slice(t),
                Err(_) => errs += 1,
            }
            if plant.step(&tau, dt).is_err() {
                errs += 1;
            }
        }
        let mut bad = q;
        bad[1] = f64::NAN;
        errs += 10 * usize::from(ctl.step(2.0, dt, &bad, &dq, None).is_ok());
    });
    assert_eq!(errs, 0);
    assert_eq!(n, 0, "{n} allocations in 2000 joint-tracking steps");
    assert_eq!(ctl.last_telemetry().desired().len(), 4);
}
