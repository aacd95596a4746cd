//! Identification before servoing: the built-in `gen3-excitation` scenario (`[trajectory] kind =
//! "excitation"`, `controller.kind = "joint-tracking"`) on the Rust plant — it parses, stays in
//! the joint limits, tracks, and its logs identify the base parameters to 1e-6 relative.

use std::path::PathBuf;
use uvs_core::dynamics::Model;
use uvs_core::identify::{self, IdentifyOptions, JointLog};
use uvs_core::sim::plant::with_point_mass;
use uvs_core::sim::runner::{run, scenario_model, RunOutput, ScenarioController};
use uvs_core::sim::scenario::{Scenario, TrajectoryConfig};

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn load() -> (Scenario, String, String) {
    let text =
        std::fs::read_to_string(root().join("python/uvs/scenarios/gen3-excitation.toml")).unwrap();
    let urdf = std::fs::read_to_string(root().join("python/uvs/robots/data/gen3.urdf")).unwrap();
    (Scenario::from_toml(&text).unwrap(), urdf, text)
}

fn joint_log(out: &RunOutput) -> JointLog {
    let ch = |name| out.channel(name).unwrap().data.clone();
    JointLog {
        dof: 4,
        t: ch("t"),
        q: ch("q"),
        dq: ch("dq"),
        tau: ch("tau"),
    }
}

#[test]
fn the_scenario_parses_and_rejects_what_it_cannot_run() {
    let (s, urdf, text) = load();
    assert_eq!(s.controller_kind(), "joint-tracking");
    let TrajectoryConfig::Excitation(x) = &s.trajectory else {
        panic!("not an excitation trajectory")
    };
    assert_eq!((x.harmonics, x.period_s, x.seed), (5, 10.0, None));
    assert_eq!(Scenario::from_toml(&s.to_toml().unwrap()).unwrap(), s);
    // defaults: only the kind is needed
    let minimal = text.split("[trajectory]").next().unwrap().to_string()
        + "[trajectory]\nkind = \"excitation\"\n";
    let m = Scenario::from_toml(&minimal).unwrap();
    let TrajectoryConfig::Excitation(d) = &m.trajectory else {
        panic!()
    };
    assert_eq!(
        (d.iterations, d.margin_rad, d.friction.as_str()),
        (300, 0.2, "viscous")
    );
    for (bad, what) in [
        ("amplitude_fraction = 1.0", "amplitude_fraction = 0.0"),
        ("harmonics = 5", "harmonics = 0"),
        ("friction = \"viscous\"", "friction = \"dry\""),
        ("samples = 100", "samplez = 100"),
        ("joint_rms_max = 0.005", "joint_rms_max = -1.0"),
    ] {
        let t = text.replace(bad, what);
        assert!(Scenario::from_toml(&t).is_err(), "{what} accepted");
    }
    // an image law cannot track a joint-space trajectory, nor the joint law an image one
    let mut ibvs = Scenario::from_toml(
        &std::fs::read_to_string(root().join("python/uvs/scenarios/ibvs-baseline.toml")).unwrap(),
    )
    .unwrap();
    let image_traj = ibvs.trajectory.clone();
    ibvs.trajectory = s.trajectory.clone();
    ibvs.robot.initial_q = s.robot.initial_q.clone();
    let e = ScenarioController::new(&ibvs, &urdf).err().unwrap();
    assert!(e.to_string().contains("joint-space trajectory"), "{e}");
    let mut joint = s.clone();
    joint.trajectory = image_traj;
    let e = ScenarioController::new(&joint, &urdf).err().unwrap();
    assert!(e.to_string().contains("excitation"), "{e}");
    // the start pose must leave the margin to the limits
    let mut edge = s.clone();
    edge.robot.initial_q = Some(vec![0.0, 2.3, 0.5, 0.57]);
    let e = ScenarioController::new(&edge, &urdf).err().unwrap();
    assert!(e.to_string().contains("margin_rad"), "{e}");
}

#[test]
fn the_designed_trajectory_starts_at_rest_and_stays_within_the_bounds() {
    let (s, urdf, _) = load();
    let ctl = ScenarioController::new(&s, &urdf).unwrap();
    let tr = ctl.joint_trajectory().unwrap();
    let TrajectoryConfig::Excitation(x) = &s.trajectory else {
        panic!()
    };
    let model = scenario_model(&s, &urdf).unwrap();
    let q0 = s.robot.initial_q.clone().unwrap();
    let (mut q, mut dq, mut ddq) = ([0.0; 4], [0.0; 4], [0.0; 4]);
    tr.eval(0.0, &mut q, &mut dq, &mut ddq);
    for j in 0..4 {
        assert!((q[j] - q0[j]).abs() < 1e-12 && dq[j].abs() < 1e-12 && ddq[j].abs() < 1e-12);
    }
    let lim = model.joint_limits();
    let mut span = [0.0f64; 4];
    for k in 0..=2000 {
        tr.eval(k as f64 * 0.01, &mut q, &mut dq, &mut ddq);
        for j in 0..4 {
            // the bounds are enforced on a grid of 40 samples per period of the highest
            // harmonic: between the grid points a peak overshoots by at most 1 − cos(π/40)
            if lim[j].lower.is_finite() {
                assert!(
                    q[j] > lim[j].lower + 0.99 * x.margin_rad,
                    "joint {j}: {}",
                    q[j]
                );
                assert!(
                    q[j] < lim[j].upper - 0.99 * x.margin_rad,
                    "joint {j}: {}",
                    q[j]
                );
            }
            assert!(dq[j].abs() <= 1.01 * x.velocity_fraction * lim[j].velocity);
            assert!(ddq[j].abs() <= 1.01 * x.acceleration_max);
            span[j] = span[j].max((q[j] - q0[j]).abs());
        }
    }
    // every joint moves (it is exciting)
    assert!(span.iter().all(|s| *s > 0.1), "{span:?}");
}

/// The identification of `out`'s logs against the truth `truth` (its standard parameters and
/// viscous damping): the largest relative error of the base parameters (a floor of 1e-3 of the
/// largest for structural zeros) and the held-out torque error.
fn identification_error(
    out: &RunOutput,
    nominal: &Model,
    truth: &Model,
    damping: f64,
) -> (f64, f64) {
    let log = joint_log(out);
    assert_eq!(log.rows(), 20000);
    let id = identify::identify(
        nominal,
        &log,
        &IdentifyOptions {
            holdout: 0.2,
            ..IdentifyOptions::default()
        },
    )
    .unwrap();
    let mut pi_true = truth.parameters().to_vec();
    pi_true.extend(std::iter::repeat_n(damping, 4));
    let beta_true = id.base.project(&pi_true).unwrap();
    let scale = beta_true.iter().map(|v| v.abs()).fold(0.0, f64::max);
    let worst = id
        .beta
        .iter()
        .zip(&beta_true)
        .map(|(b, t)| (b - t).abs() / t.abs().max(1e-3 * scale))
        .fold(0.0, f64::max);
    eprintln!(
        "rank {} cond {:.3e} holdout {:.3e} worst {worst:.3e}",
        id.base.rank(),
        id.cond,
        id.holdout_error_total
    );
    (worst, id.holdout_error_total)
}

#[test]
fn runs_on_the_rust_plant_tracks_within_the_limits_and_identifies_the_urdf_to_1e6() {
    let (s, urdf, _) = load();
    let out = run(&s, &urdf, None).unwrap();
    let m = &out.metrics;
    eprintln!("{m:?}");
    assert!(m.success, "{}", m.failure_reason);
    assert!(m.joint_space && m.joints_within_limits && m.torque_within_limits);
    assert!(m.rms_px_last.is_nan());
    // the exact model: what remains is the integrator's O(dt) lag
    assert!(m.joint_rms_last < 1e-3, "{}", m.joint_rms_last);
    assert!(m.min_joint_margin > 0.15, "{}", m.min_joint_margin);
    assert_eq!(m.events.joint_limit_steps, 0);
    assert_eq!(m.saturated_steps, 0);
    // the logs: every period (log_every = 1), features = q and desired = q_d
    let f = &out.channel("features").unwrap().data;
    assert_eq!(f, &out.channel("q").unwrap().data);
    let d = &out.channel("desired").unwrap().data;
    let worst = f
        .iter()
        .zip(d)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(worst < 2e-3, "{worst}");
    let model = scenario_model(&s, &urdf).unwrap();
    let (rel, holdout) = identification_error(&out, &model, &model, 0.0);
    assert!(rel <= 1e-6, "{rel}");
    assert!(holdout < 1e-8, "{holdout}");
}

#[test]
fn its_logs_identify_a_truth_the_nominal_model_does_not_know_to_1e6() {
    let (mut s, urdf, _) = load();
    // an unmodelled 0.8 kg payload at the tip and viscous damping: computed torque on the URDF
    // model then tracks the light wrist joint poorly (K_p M̂₆₆ is small), but every torque it
    // applies is logged, and the identification does not need good tracking
    s.robot.payload_kg = 0.8;
    s.robot.damping = 0.15;
    let out = run(&s, &urdf, None).unwrap();
    let m = &out.metrics;
    eprintln!("{m:?}");
    assert!(m.joints_within_limits && m.aborted_at_s.is_none());
    let nominal = scenario_model(&s, &urdf).unwrap();
    let link = nominal.link_index("target_link").unwrap();
    let truth = with_point_mass(nominal.clone(), link, 0.8).unwrap();
    let (rel, holdout) = identification_error(&out, &nominal, &truth, 0.15);
    assert!(rel <= 1e-6, "{rel}");
    assert!(holdout < 1e-8, "{holdout}");
}
