//! Identification on the Rust plant with the Gen3 URDF: the regressor identity of the base
//! parameters, exact recovery without noise, calibrated standard errors with noise.

use super::*;
use crate::dynamics::{Data, Model};
use crate::sim::camera::Rng;
use crate::sim::plant::with_point_mass;

const GEN3: &str = include_str!("../../../../python/uvs/robots/data/gen3.urdf");
/// A pose of the reduced Gen3 well inside its limits (the lab's `Q_FACING_CAMERA`).
const Q0: [f64; 4] = [0.0, 0.5, 0.5, 0.57];

fn gen3_reduced() -> Model {
    Model::from_urdf_str(
        GEN3,
        "base_link",
        "target_link",
        Some(&["joint_1", "joint_2", "joint_4", "joint_6"]),
        &[("joint_3", 0.0), ("joint_5", 0.0), ("joint_7", 0.0)],
    )
    .unwrap()
}

/// The true plant: the URDF arm carrying an unmodelled 0.8 kg payload at the target link, so
/// that the truth differs from the nominal model used for tracking and for the ridge.
fn true_plant(nominal: &Model) -> Model {
    let link = nominal.link_index("target_link").unwrap();
    with_point_mass(nominal.clone(), link, 0.8).unwrap()
}

fn quick_run(damping: f64) -> ExcitationRun {
    let mut run = ExcitationRun::new(&Q0);
    run.design.iterations = 60;
    run.design.samples = 50;
    run.damping = damping;
    run
}

#[test]
fn base_regressor_reproduces_the_full_regressor() {
    let model = gen3_reduced();
    let n = model.dof();
    for friction in [Friction::None, Friction::ViscousCoulomb] {
        let base = base_parameters(&model, friction, 200, 3).unwrap();
        let p = base.n_standard;
        let r = base.rank();
        assert_eq!(p, 10 * n + friction.count(n));
        assert!(
            r < 10 * n,
            "rank {r}: some inertial parameters must be unidentifiable"
        );
        assert!(r >= 10 + friction.count(n), "rank {r} is implausibly small");
        // Y_b β = Y π for random states and random (not necessarily physical) π.
        let mut rng = Rng::new(11);
        let mut data = Data::new(&model);
        let mut y_buf = vec![0.0; n * 10 * n];
        let mut row = vec![0.0; n * p];
        let mut rb = vec![0.0; n * r];
        for _ in 0..20 {
            let v = |rng: &mut Rng| (0..n).map(|_| 3.0 * rng.normal()).collect::<Vec<_>>();
            let (q, dq, ddq) = (v(&mut rng), v(&mut rng), v(&mut rng));
            let pi: Vec<f64> = (0..p).map(|_| rng.normal()).collect();
            identification_regressor(
                &model, &mut data, friction, &q, &dq, &ddq, &mut y_buf, &mut row,
            )
            .unwrap();
            base.select_columns(&row, &mut rb).unwrap();
            let beta = base.project(&pi).unwrap();
            for i in 0..n {
                let full: f64 = (0..p).map(|c| row[i * p + c] * pi[c]).sum();
                let red: f64 = (0..r).map(|c| rb[i * r + c] * beta[c]).sum();
                assert!(
                    (full - red).abs() < 1e-9 * (1.0 + full.abs()),
                    "{full} vs {red}"
                );
            }
        }
        // The same rank from another random stack: structural, not an accident of sampling.
        assert_eq!(
            base_parameters(&model, friction, 300, 99).unwrap().rank(),
            r
        );
        assert_eq!(base.names().len(), r);
    }
    // Body 0 turns about its z axis only: of its 10 parameters only Izz_0 can show up.
    let base = base_parameters(&model, Friction::None, 200, 3).unwrap();
    let nd = base.dependent.len();
    for c in 0..10 {
        let appears = base.independent.contains(&c)
            || base
                .dependent
                .iter()
                .position(|&d| d == c)
                .is_some_and(|k| (0..base.rank()).any(|i| base.combination[i * nd + k] != 0.0));
        assert_eq!(appears, c == 9, "standard parameter {c} of body 0");
    }
}

#[test]
fn exciting_trajectory_starts_at_rest_within_bounds_and_improves_the_condition() {
    let model = gen3_reduced();
    let run = quick_run(0.0);
    let base = base_parameters(&model, run.design.friction, 200, 1).unwrap();
    let bounds = ExcitationBounds::from_model(&model, &Q0, 0.1, 0.5, 3.0, 0.8).unwrap();
    let ex = design_excitation(&model, &base, &Q0, &bounds, &run.design).unwrap();
    assert!(
        ex.cond < ex.cond_initial,
        "{} !< {}",
        ex.cond,
        ex.cond_initial
    );
    assert!(ex.cond.is_finite() && ex.torque_ratio <= 1.0);
    let tr = &ex.trajectory;
    let n = 4;
    let (mut q, mut dq, mut ddq) = (vec![0.0; n], vec![0.0; n], vec![0.0; n]);
    tr.eval(0.0, &mut q, &mut dq, &mut ddq);
    for j in 0..n {
        assert!((q[j] - Q0[j]).abs() < 1e-12 && dq[j].abs() < 1e-12 && ddq[j].abs() < 1e-12);
    }
    for k in 0..2000 {
        tr.eval(k as f64 * 0.01, &mut q, &mut dq, &mut ddq);
        for j in 0..n {
            // Enforced on a grid of 40 samples per period of the highest harmonic: between
            // grid points a peak can overshoot by 1 − cos(π/40) ≈ 0.3 %.
            let tol = 0.01;
            let span = bounds.upper[j] - bounds.lower[j];
            assert!(q[j] >= bounds.lower[j] - tol * span && q[j] <= bounds.upper[j] + tol * span);
            assert!(dq[j].abs() <= bounds.velocity[j] * (1.0 + tol));
            assert!(ddq[j].abs() <= bounds.acceleration[j] * (1.0 + tol));
        }
        // Velocities are the derivatives of the positions.
        let h = 1e-6;
        let t = k as f64 * 0.01;
        let (mut qa, mut qb) = (vec![0.0; n], vec![0.0; n]);
        tr.eval(t + h, &mut qa, &mut vec![0.0; n], &mut vec![0.0; n]);
        tr.eval(t - h, &mut qb, &mut vec![0.0; n], &mut vec![0.0; n]);
        for j in 0..n {
            assert!(((qa[j] - qb[j]) / (2.0 * h) - dq[j]).abs() < 1e-6);
        }
    }
}

#[test]
fn noise_free_plant_log_recovers_the_base_parameters_to_1e6() {
    let nominal = gen3_reduced();
    let truth = true_plant(&nominal);
    let damping = 0.15;
    let (log, ex) = excitation_log(&truth, &nominal, &quick_run(damping)).unwrap();
    assert_eq!(log.rows(), 20001);
    let opts = IdentifyOptions {
        holdout: 0.2,
        ..IdentifyOptions::default()
    };
    let id = identify(&nominal, &log, &opts).unwrap();
    eprintln!(
        "rank {} cond {:.3e} scaled {:.3e} holdout {:.3e} consistent {:?} design cond {:.3e}",
        id.base.rank(),
        id.cond,
        id.cond_scaled,
        id.holdout_error_total,
        id.physically_consistent,
        ex.cond
    );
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
    eprintln!("worst relative error {worst:.3e}");
    for (i, (b, t)) in id.beta.iter().zip(&beta_true).enumerate() {
        // 1e-6 relative, with a floor of 1e-9 of the largest parameter for structural zeros.
        assert!(
            (b - t).abs() <= 1e-6 * t.abs().max(1e-3 * scale),
            "β_{i} = {b}, true {t}, rel {}",
            (b - t).abs() / t.abs()
        );
    }
    // The truth differs from the nominal model by far more than that.
    let dn: f64 = id
        .beta_nominal
        .iter()
        .zip(&beta_true)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(dn > 1e-2, "{dn}");
    assert!(id.holdout_error_total < 1e-8, "{}", id.holdout_error_total);
    assert!(id.cond.is_finite() && id.cond > 1.0 && id.cond_scaled <= id.cond * 10.0);
    assert!(ex.cond.is_finite());
    // The standard parameters reproduce β̂ and the payload-carrying truth is a real body.
    let back = id.base.project(&id.standard).unwrap();
    for (a, b) in back.iter().zip(&id.beta) {
        assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()));
    }
    // The payload-carrying truth is a real arm: the search finds a consistent π with K π = β̂.
    assert_eq!(id.physically_consistent, vec![true; 4]);
    // −β would make M(q) negative definite: no real arm has it, and the search says so.
    let neg: Vec<f64> = beta_true.iter().map(|v| -v).collect();
    let mut pi_nom = nominal.parameters().to_vec();
    pi_nom.extend([0.0; 4]);
    let start = nearest_standard(&id.base, &neg, &pi_nom).unwrap();
    let f = consistency::feasible_standard(&id.base, &neg, &pi_nom, &start, 300).unwrap();
    assert!(f.consistent.iter().any(|c| !c), "{:?}", f.consistent);
    // A large ridge pulls the estimate to the nominal base parameters.
    let ridge = IdentifyOptions {
        ridge: 1e8,
        ..opts.clone()
    };
    let idr = identify(&nominal, &log, &ridge).unwrap();
    for (b, nb) in idr.beta.iter().zip(&idr.beta_nominal) {
        assert!((b - nb).abs() < 1e-4 * (1.0 + nb.abs()), "{b} vs {nb}");
    }
}

#[test]
fn with_one_percent_torque_noise_the_standard_errors_are_calibrated() {
    let nominal = gen3_reduced();
    let truth = true_plant(&nominal);
    let (clean, _) = excitation_log(&truth, &nominal, &quick_run(0.0)).unwrap();
    let opts = IdentifyOptions {
        stride: 2,
        ..IdentifyOptions::default()
    };
    let base = base_parameters(&nominal, opts.friction, opts.base_samples, opts.seed).unwrap();
    let mut pi_true = truth.parameters().to_vec();
    pi_true.extend(std::iter::repeat_n(0.0, 4));
    let beta_true = base.project(&pi_true).unwrap();
    let (mut inside, mut total, mut z2) = (0usize, 0usize, 0.0);
    for seed in 1..=4 {
        let mut log = clean.clone();
        add_torque_noise(&mut log, 0.01, seed).unwrap();
        let id = identify_with_base(&nominal, &base, &log, &opts).unwrap();
        for ((b, t), se) in id.beta.iter().zip(&beta_true).zip(&id.std_err) {
            let z = (b - t) / se;
            z2 += z * z;
            total += 1;
            if z.abs() <= 1.96 {
                inside += 1;
            }
        }
    }
    let coverage = inside as f64 / total as f64;
    let mean_z2 = z2 / total as f64;
    eprintln!("coverage {coverage} mean z² {mean_z2}");
    // Nominal: 95 % inside ±1.96 SE and E[z²] = 1.
    assert!(coverage >= 0.88, "coverage {coverage}");
    assert!((0.6..1.5).contains(&mean_z2), "mean z² {mean_z2}");
}

#[test]
fn bad_input_is_an_error_not_a_panic() {
    let model = gen3_reduced();
    let log = JointLog {
        dof: 4,
        t: vec![0.0, 0.001, 0.002],
        q: vec![0.0; 12],
        dq: vec![0.0; 12],
        tau: vec![0.0; 11],
    };
    assert!(identify(&model, &log, &IdentifyOptions::default()).is_err());
    let mut bad_t = log.clone();
    bad_t.tau.push(0.0);
    bad_t.t = vec![0.0, 0.001, 0.005];
    assert!(bad_t.validate().is_err());
    let opts = IdentifyOptions {
        holdout: 1.5,
        ..IdentifyOptions::default()
    };
    let mut ok = log.clone();
    ok.tau.push(0.0);
    assert!(identify(&model, &ok, &opts).is_err());
    // A log at rest does not excite anything: rank deficiency is reported.
    let rows = 200;
    let rest = JointLog {
        dof: 4,
        t: (0..rows).map(|k| k as f64 * 1e-3).collect(),
        q: Q0.iter().cycle().take(4 * rows).copied().collect(),
        dq: vec![0.0; 4 * rows],
        tau: vec![1.0; 4 * rows],
    };
    assert!(identify(&model, &rest, &IdentifyOptions::default()).is_err());
    assert!(Friction::parse("dry").is_err());
    assert!(FourierTrajectory::new(-1.0, 3, &Q0, &[0.0; 12], &[0.0; 12]).is_err());
}

fn scenario(name: &str) -> crate::sim::scenario::Scenario {
    let text = std::fs::read_to_string(format!(
        "{}/../../python/uvs/scenarios/{name}.toml",
        env!("CARGO_MANIFEST_DIR")
    ))
    .unwrap();
    crate::sim::scenario::Scenario::from_toml(&text).unwrap()
}

#[test]
fn adaptive_run_logs_the_estimate_and_the_runners_joint_state() {
    let s = scenario("leite-translation");
    let out = run_adaptive(&s, GEN3, Some(1.0), 250).unwrap();
    assert_eq!(out.joints.rows(), 1000);
    assert_eq!(out.phi_t, vec![0.0, 0.25, 0.5, 0.75, 0.999]);
    assert_eq!(out.phi_hat.len(), 5 * 40);
    // The estimate starts off the truth (dynamics_error = 0.3) and adapts.
    let first = &out.phi_hat[..40];
    let last = &out.phi_hat[160..];
    assert!(first
        .iter()
        .zip(&out.phi_true)
        .any(|(a, b)| (a - b).abs() > 0.1 * b.abs()));
    assert!(first.iter().zip(last).any(|(a, b)| a != b));
    // Same loop as the batch runner: the same joint trajectory.
    let run = crate::sim::runner::run(&s, GEN3, Some(1.0)).unwrap();
    let q = &run.channel("q").unwrap().data;
    let every = s.log_every;
    for (k, row) in q.chunks(4).enumerate() {
        assert_eq!(row, &out.joints.q[4 * k * every..4 * k * every + 4]);
    }
    // The IBVS baseline adapts no dynamics.
    let ibvs = run_adaptive(&scenario("ibvs-baseline"), GEN3, Some(0.01), 1).unwrap();
    assert!(ibvs.phi_hat.is_empty());
}
