//! The joint-tracking law's hot path allocates nothing after construction: 2 s of
//! `ScenarioController::step` of the `gen3-excitation` scenario on the Rust plant (and the
//! plant's steps), and its error path. A counting global allocator counts every allocation while
//! the steps run.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::PathBuf;

use uvs_core::sim::plant::Plant;
use uvs_core::sim::runner::ScenarioController;
use uvs_core::sim::scenario::Scenario;

struct Counting;

thread_local! {
    static COUNTING: Cell<bool> = const { Cell::new(false) };
    static ALLOCS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    let _ = COUNTING.try_with(|c| {
        if c.get() {
            let _ = ALLOCS.try_with(|a| a.set(a.get() + 1));
        }
    });
}

// SAFETY: forwards every call to the system allocator unchanged; only counts them.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc(layout) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

fn count<F: FnMut()>(mut f: F) -> usize {
    ALLOCS.with(|a| a.set(0));
    COUNTING.with(|c| c.set(true));
    f();
    COUNTING.with(|c| c.set(false));
    ALLOCS.with(|a| a.get())
}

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
