//! The built-in scenarios (python/uvs/scenarios) in closed loop on the Rust plant: the
//! controllers issue's acceptance runs.

use std::path::PathBuf;
use uvs_core::sim::runner::{run, RunOutput};
use uvs_core::sim::scenario::Scenario;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load(name: &str) -> (Scenario, String) {
    let text =
        std::fs::read_to_string(root().join(format!("python/uvs/scenarios/{name}.toml"))).unwrap();
    let s = Scenario::from_toml(&text).unwrap();
    let file = if s.robot.urdf_name() == "gen3-seed" {
        "gen3_seed.urdf"
    } else {
        "gen3.urdf"
    };
    let urdf = std::fs::read_to_string(root().join("python/uvs/robots/data").join(file)).unwrap();
    (s, urdf)
}

fn run_named(name: &str) -> RunOutput {
    let (s, urdf) = load(name);
    let out = run(&s, &urdf, None).unwrap();
    eprintln!("{name}: {:?}", out.metrics);
    out
}

#[test]
fn leite_translation_tracks_with_unknown_camera_and_dynamics() {
    let (s, _) = load("leite-translation");
    assert!(s.estimates.camera_error >= 0.3 && s.estimates.dynamics_error >= 0.3);
    assert!(s.estimates.camera_rotation_deg.abs() >= 10.0);
    let m = run_named("leite-translation").metrics;
    assert!(m.rms_px_last < 0.5, "rms {}", m.rms_px_last);
    assert!(
        m.area_err_rel_last < 0.01,
        "area error {}",
        m.area_err_rel_last
    );
    assert!(m.torque_within_limits && m.max_abs_torque <= 39.0);
    assert_eq!(m.frames_not_visible, 0);
}

#[test]
fn wang_liu_circle_tracks_and_beats_the_miscalibrated_baseline() {
    let wl = run_named("wang-liu-circle");
    let m = &wl.metrics;
    assert!(m.rms_px_last < 0.5, "rms {}", m.rms_px_last);
    assert!(m.torque_within_limits);
    let base = run_named("ibvs-baseline").metrics;
    let (s, _) = load("ibvs-baseline");
    assert!(s.estimates.focal_error.abs() >= 0.2);
    assert!(
        base.rms_px_last > 2.0 * m.rms_px_last,
        "baseline {} vs adaptive {}",
        base.rms_px_last,
        m.rms_px_last
    );
    // V of eq. (38) (true H(q), Δθ, Δφ) never grows, sampled once a second, on the Gen3 plant.
    let v = &wl.channel("lyapunov").unwrap().data;
    let per_s = v.iter().step_by(100).collect::<Vec<_>>();
    assert!(
        per_s.windows(2).all(|w| w[1] <= w[0]),
        "V(38) increased: {per_s:?}"
    );
    // One point does not identify M (eq. 48 needs seven non-coplanar positions): the estimate
    // must stay bounded, not converge. Identification with k = 4 is tested in wang_liu::sim_tests.
    let e = wl.channel("estimate_error").unwrap();
    let worst = e.data.iter().cloned().fold(0.0, f64::max);
    assert!(worst < 1.5 * e.data[0], "{} -> max {}", e.data[0], worst);
}

#[test]
fn scenario_files_round_trip() {
    for name in ["leite-translation", "wang-liu-circle", "ibvs-baseline"] {
        let (s, _) = load(name);
        assert_eq!(Scenario::from_toml(&s.to_toml().unwrap()).unwrap(), s);
    }
    let (mut s, _) = load("leite-translation");
    s.dt = 0.0;
    assert!(s.validate().is_err());
    assert!(Scenario::from_toml("name = 3").is_err());
}

/// The servo-interface refactor (one `Servo` trait, the registry, arms of any size) changed no
/// number: the built-in scenarios reproduce the metrics of the code before it (rms to 1e-6 px;
/// values recorded on the earlier main with `uvs.run_rust(name)`).
#[test]
fn builtin_metrics_match_the_pre_refactor_values() {
    for (name, rms, max_tau) in [
        ("leite-translation", 0.26737021979547637, 17.069100697051482),
        ("wang-liu-circle", 0.4094885578169324, 12.816800006549002),
        ("ibvs-baseline", 0.9592766823415316, 14.268574543865833),
    ] {
        let (mut s, urdf) = load(name);
        // Law parity: the bare law, without the joint-limit shield added since.
        s.safety.joint_limit_shield = false;
        let m = run(&s, &urdf, None).unwrap().metrics;
        assert!(
            (m.rms_px_last - rms).abs() < 1e-6,
            "{name}: rms {} vs {rms}",
            m.rms_px_last
        );
        assert!(
            (m.max_abs_torque - max_tau).abs() < 1e-6,
            "{name}: max |τ| {}",
            m.max_abs_torque
        );
    }
}

/// The IBVS baseline can invert the adaptive laws' initial (wrong) camera: with no camera
/// error it is the calibrated baseline exactly; with an error it runs differently.
#[test]
fn ibvs_initial_estimate_camera_is_the_perturbed_one() {
    let (mut s, urdf) = load("ibvs-baseline");
    s.duration_s = 2.0;
    s.estimates.focal_error = 0.0;
    s.estimates.camera_error = 0.0;
    s.estimates.camera_rotation_deg = 0.0;
    let cal = run(&s, &urdf, None).unwrap().metrics;
    s.controller
        .insert("camera_estimate".into(), "initial-estimate".into());
    let same = run(&s, &urdf, None).unwrap().metrics;
    assert_eq!(cal.rms_px_last, same.rms_px_last);
    s.estimates.camera_error = 0.3;
    s.estimates.camera_rotation_deg = 10.0;
    let wrong = run(&s, &urdf, None).unwrap().metrics;
    assert!(
        (wrong.rms_px_last - cal.rms_px_last).abs() > 1e-3,
        "{wrong:?}"
    );
    s.controller.insert("camera_estimate".into(), "nope".into());
    assert!(run(&s, &urdf, None).is_err());
}
