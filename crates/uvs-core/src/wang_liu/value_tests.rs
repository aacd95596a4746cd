//! Value tests of the Wang & Liu terms (issue 15): every term against a hand-derived number or a
//! re-computation from the paper's formula with other kernels, and one rejection test per rule
//! of every `validate` of this module. Closed loops that still converge with a wrong term are
//! not enough; these are meant to fail on any change of sign, index, gain or operator.

use nalgebra::{Matrix3x4, Vector2};

use super::kernels::*;
use super::pinv::PinvConfig;
use super::potential::*;
use super::tests::{random_scene, Rng};
use super::velocity::{AlphaBetaConfig, InnovationGate, TrackerStart};
use super::*;
use crate::error::UvsError;

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

// ---------------------------------------------------------------- kernels, hand-derived values

#[test]
fn normalize_m_rescales_and_refuses_a_numerically_zero_m34() {
    // ‖M‖ ≈ 1000: the threshold is 1e-12·‖M‖ ≈ 1e-9.
    let mut m = Matrix3x4::from_element(0.0);
    m[(0, 0)] = 1000.0;
    m[(2, 3)] = 2.0;
    let n = normalize_m(&m, 4.0).unwrap();
    assert_eq!(n[(0, 0)], 2000.0);
    assert_eq!(n[(2, 3)], 4.0);
    // A tiny but non-zero own m34 (1e-10 < 1e-9) cannot fix the scale.
    m[(2, 3)] = 1e-10;
    assert!(matches!(
        normalize_m(&m, 1.0),
        Err(UvsError::Domain { arg: "m", .. })
    ));
    m[(2, 3)] = -1e-10;
    assert!(normalize_m(&m, 1.0).is_err());
    // Just above the threshold it works (and the sign of the scale is kept).
    m[(2, 3)] = -1e-8;
    let n = normalize_m(&m, 1.0).unwrap();
    assert!(close(n[(0, 0)], -1e11, 1e-12));
    // A zero target m34, non-finite input.
    m[(2, 3)] = 2.0;
    assert!(normalize_m(&m, 0.0).is_err());
    assert!(normalize_m(&m, f64::NAN).is_err());
    m[(1, 1)] = f64::INFINITY;
    assert!(normalize_m(&m, 1.0).is_err());
}

#[test]
fn joint_sliding_is_qdot_minus_qdot_r() {
    let qd = JointVector::from_column_slice(&[1.0, -2.0, 3.5, 0.0, 4.0, 5.0, -6.0]);
    let qr = JointVector::from_column_slice(&[0.5, 1.0, -1.5, 2.0, 4.0, -1.0, 0.25]);
    let s = joint_sliding(&qd, &qr);
    let want = [0.5, -3.0, 5.0, -2.0, 0.0, 6.0, -6.25];
    for j in 0..7 {
        assert_eq!(s[j], want[j], "entry {j}");
    }
}

/// Eq. (34), image part, for k = 2, n = 3 by hand:
/// `τ_j = −(k1_j + k2‖∂U/∂θ̂‖) s_qj − α Σ_r Q̂_rj ĥ_r`.
#[test]
fn image_feedback_torque_hand_computed() {
    let dims = Dims::new(2, 3).unwrap();
    let mut q = QMatrix::zeros();
    // Q̂ (4×3), rows r, columns j.
    let qv = [
        [1.0, 2.0, 0.0],
        [0.0, -1.0, 3.0],
        [2.0, 0.5, 1.0],
        [-1.0, 0.0, 4.0],
    ];
    for r in 0..4 {
        for j in 0..3 {
            q[(r, j)] = qv[r][j];
        }
    }
    // Entries outside the 4×3 block must be ignored.
    q[(5, 1)] = 100.0;
    q[(0, 4)] = 100.0;
    let mut h = ImageVector::zeros();
    h.as_mut_slice()[..4].copy_from_slice(&[1.0, 2.0, -1.0, 0.5]);
    h[5] = 100.0;
    let s_q = JointVector::from_column_slice(&[0.1, -0.2, 0.3, 0.0, 0.0, 0.0, 0.0]);
    let k1 = JointVector::from_column_slice(&[2.0, 3.0, 4.0, 1.0, 1.0, 1.0, 1.0]);
    let (k2, alpha, gu) = (0.5, 1.5, 3.0);
    let tau = image_feedback_torque(&q, &h, &s_q, &k1, k2, alpha, gu, dims);
    // Q̂ᵀĥ = [1·1 + 0·2 + 2·(−1) + (−1)·0.5, 2·1 − 1·2 + 0.5·(−1) + 0, 0 + 3·2 − 1 + 4·0.5]
    //      = [−1.5, −0.5, 7]
    let qth = [-1.5, -0.5, 7.0];
    for j in 0..3 {
        let want = -(k1[j] + k2 * gu) * s_q[j] - alpha * qth[j];
        assert!(close(tau[j], want, 1e-15), "τ_{j}: {} vs {want}", tau[j]);
    }
    // Hand numbers: τ = [−(3.5)(0.1) + 2.25, −(4.5)(−0.2) + 0.75, −(5.5)(0.3) − 10.5].
    assert!(close(tau[0], 1.9, 1e-14));
    assert!(close(tau[1], 1.65, 1e-14));
    assert!(close(tau[2], -12.15, 1e-14));
    for j in 3..7 {
        assert_eq!(tau[j], 0.0);
    }
}

/// Eq. (33) by hand: `φ̂̇_c = −(Σ_r F_rc s_qr) / k4_c`.
#[test]
fn dynamics_parameter_rate_hand_computed() {
    // F is 2×3 row-major.
    let f = [1.0, 2.0, 3.0, -1.0, 0.5, 4.0];
    let s_q = [2.0, 3.0];
    let k4 = [2.0, 0.5, 4.0];
    let mut out = [0.0; 3];
    dynamics_parameter_rate(&f, 2, &s_q, &k4, &mut out).unwrap();
    // Fᵀs = [2 − 3, 4 + 1.5, 6 + 12] = [−1, 5.5, 18].
    assert_eq!(out, [0.5, -11.0, -4.5]);
    // Rejections: lengths, non-finite F / s_q, k4 ≤ 0 or non-finite.
    assert!(dynamics_parameter_rate(&f, 2, &s_q[..1], &k4, &mut out).is_err());
    assert!(dynamics_parameter_rate(&f[..5], 2, &s_q, &k4, &mut out).is_err());
    assert!(dynamics_parameter_rate(&f, 2, &s_q, &k4, &mut out[..2]).is_err());
    let mut fb = f;
    fb[4] = f64::NAN;
    assert!(dynamics_parameter_rate(&fb, 2, &s_q, &k4, &mut out).is_err());
    assert!(dynamics_parameter_rate(&f, 2, &[1.0, f64::INFINITY], &k4, &mut out).is_err());
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(
            matches!(
                dynamics_parameter_rate(&f, 2, &s_q, &[2.0, bad, 4.0], &mut out),
                Err(UvsError::Domain { arg: "k4", .. })
            ),
            "k4 = {bad}"
        );
    }
}

/// Eq. (38) by hand with a non-symmetric H: `V = ½(s_qᵀHs_q + ΔθᵀΓΔθ + ΔφᵀK4Δφ)`.
#[test]
fn lyapunov_v_hand_computed() {
    // n = 3 (with n = 2, `n + n` would equal `n * n`).
    let h = [2.0, 1.0, 0.0, -0.5, 3.0, 1.0, 0.0, 2.0, 1.0];
    let s_q = [1.0, 2.0, -1.0];
    // H s = (4, 4.5, 3); s_qᵀHs_q = 4 + 9 − 3 = 10.
    let mut dth = Theta::zeros();
    dth[0] = 1.0;
    dth[10] = -2.0;
    let mut gamma = Theta::repeat(7.0);
    gamma[0] = 3.0;
    gamma[10] = 0.5;
    // ΔθᵀΓΔθ = 3 + 2 = 5.
    let dphi = [1.0, -3.0];
    let k4 = [2.0, 0.25];
    // ΔφᵀK4Δφ = 2 + 2.25 = 4.25.
    let v = lyapunov_v(&h, &s_q, &dth, &gamma, &dphi, &k4).unwrap();
    assert_eq!(v, 0.5 * (10.0 + 5.0 + 4.25));
    // The s_q part alone.
    let v = lyapunov_v(&h, &s_q, &Theta::zeros(), &gamma, &[], &[]).unwrap();
    assert_eq!(v, 5.0);
    // Rejections.
    assert!(lyapunov_v(&h[..8], &s_q, &dth, &gamma, &dphi, &k4).is_err());
    assert!(lyapunov_v(&h, &s_q, &dth, &gamma, &dphi, &k4[..1]).is_err());
    let mut hb = h;
    hb[4] = f64::NAN;
    assert!(lyapunov_v(&hb, &s_q, &dth, &gamma, &dphi, &k4).is_err());
    assert!(lyapunov_v(&h, &[f64::NAN, 0.0, 0.0], &dth, &gamma, &dphi, &k4).is_err());
    assert!(lyapunov_v(&h, &s_q, &dth, &gamma, &[f64::NAN, 0.0], &k4).is_err());
}

// ------------------------------------------------- the controller's rate against eq. (32) itself

fn scene_model(s: &super::tests::Scene, law: AdaptiveLaw, rng: &mut Rng) -> WangLiuModel {
    let p0 = singularity_measure(&s.theta_hat).abs();
    WangLiuModel {
        dims: s.dims,
        m34: s.m34,
        gains: WangLiuGains {
            lambda: 1.7,
            k1: JointVector::repeat(2.0),
            k2: 0.3,
            k3: rng.uniform(0.5, 2.0),
            gamma: Theta::from_fn(|_, _| rng.uniform(0.5, 2.0)),
            b1: Vector2::new(0.3, 0.7),
            b2: Theta::from_fn(|_, _| rng.uniform(1e-4, 1e-3)),
        },
        potential: PotentialParams::new(1.0 / (p0 * p0), 1.0, 2.0 * p0, 0.5 * p0).unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.0,
        law,
    }
}

/// `θ̂̇` of one `step` equals eq. (32) evaluated from the stacked regressors of eqs. (20)–(22)
/// and (31) ([`regressor_y_at`], [`regressor_l_at`], [`regressor_w`]): for the printed law
/// `−Γ⁻¹{Y(ẏ_r)ĥ + Lᵀs_q + ΣWᵀB1e + B2‖s_q‖²∂U/∂θ̂}`, for the implementable law with `Y(ẏ)` and
/// no L term. The controller accumulates these per point in its own loop; any change of a row
/// index, sign or factor there shows up here.
#[test]
fn step_rate_is_eq32_from_the_stacked_regressors() {
    let mut rng = Rng(0x15);
    let mut checked = [0usize; 2];
    for _ in 0..40 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(2, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        for (li, law) in [AdaptiveLaw::Printed, AdaptiveLaw::Implementable]
            .into_iter()
            .enumerate()
        {
            let model = scene_model(&s, law, &mut rng);
            let g = model.gains;
            let mut c = WangLiu::new(model, s.theta_hat).unwrap();
            // Measured image velocities other than the true ones (so ẏ ≠ ẏ_r ≠ true ẏ).
            let ydot: Vec<_> = s
                .ydot
                .iter()
                .map(|v| v + Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)))
                .collect();
            let inp = StepInput {
                x: &s.x,
                jacobians: &s.jac,
                y: &s.y,
                y_dot: &ydot,
                qdot: &s.qdot.as_slice()[..n],
                y_d: &s.y_d,
                yd_dot: &s.yd_dot,
                qdot_null: None,
            };
            if c.step(&inp, 1e-3).is_err() || c.pinv_state().1 > 0.0 {
                continue;
            }
            let th = s.theta_hat;
            // Eq. (11): ẏ_r = ẏ_d − λ(y − y_d); eq. (13) s_y = ẏ − ẏ_r; (14) ĥ = ĉz s_y.
            let ydot_r: Vec<_> = (0..k)
                .map(|i| s.yd_dot[i] - (s.y[i] - s.y_d[i]) * g.lambda)
                .collect();
            let mut h = ImageVector::zeros();
            let mut s_y = Vec::new();
            for i in 0..k {
                let sy = ydot[i] - ydot_r[i];
                let cz = depth(&th, s.m34, &s.x[i]);
                h[2 * i] = cz * sy[0];
                h[2 * i + 1] = cz * sy[1];
                s_y.push(sy);
            }
            for r in 0..2 * k {
                assert!(close(c.h_hat()[r], h[r], 1e-10), "ĥ_{r}");
            }
            let mut sq = JointVector::zeros();
            sq.as_mut_slice()[..n].copy_from_slice(c.s_q());
            let w = match law {
                AdaptiveLaw::Printed => &ydot_r,
                _ => &ydot,
            };
            let y = regressor_y_at(
                &th,
                s.m34,
                &s.x,
                &s.jac,
                &s.y,
                w,
                &s.qdot,
                g.k3,
                s.dims,
                &model.pinv,
            )
            .unwrap();
            let mut y_h = y * h;
            if law == AdaptiveLaw::Printed {
                let l = regressor_l_at(&th, s.m34, &s.x, &s.jac, &s.y, &s_y, g.k3, s.dims).unwrap();
                y_h += l.transpose() * sq;
            }
            for i in 0..k {
                let e = projection_error(&th, s.m34, &s.x[i], &s.y[i]);
                let wi = regressor_w(&s.x[i], &s.y[i]);
                y_h += wi.transpose() * Vector2::new(g.b1[0] * e[0], g.b1[1] * e[1]);
            }
            let gu = potential_gradient(&model.potential, &th);
            assert!(gu.norm() > 0.0);
            let sq2 = sq.norm_squared();
            let rate = c.theta_rate();
            let scale = (0..N_THETA)
                .map(|j| (y_h[j] / g.gamma[j]).abs())
                .fold(0.0, f64::max);
            for j in 0..N_THETA {
                let want = -(y_h[j] + g.b2[j] * sq2 * gu[j]) / g.gamma[j];
                assert!(
                    (rate[j] - want).abs() <= 1e-9 * (1.0 + scale),
                    "{law:?} k={k} n={n} θ̂̇_{j}: {} vs {want}",
                    rate[j]
                );
            }
            // θ̂ moved by dt θ̂̇.
            for j in 0..N_THETA {
                assert!(close(c.theta_hat()[j], th[j] + 1e-3 * rate[j], 1e-14));
            }
            // The image torque of the same step, eq. (34).
            let qh = c.q_hat();
            for j in 0..n {
                let mut acc = 0.0;
                for r in 0..2 * k {
                    acc += qh[(r, j)] * h[r];
                }
                let want = -(g.k1[j] + g.k2 * gu.norm()) * sq[j] - g.k3 * acc;
                assert!(close(c.image_torque()[j], want, 1e-9), "τ_img_{j}");
            }
            checked[li] += 1;
        }
    }
    assert!(checked[0] > 10 && checked[1] > 10, "{checked:?}");
}

/// A θ̂̇ that overflows (Γ tiny, so `−{…}/Γ` is infinite) is an error on the first step (where
/// q̈_r = 0 is finite) and leaves θ̂ unchanged.
#[test]
fn an_overflowing_rate_is_an_error_even_with_a_finite_qddot_r() {
    let mut rng = Rng(0x16);
    let s = random_scene(&mut rng, 3, 4, 0.3);
    let mut model = scene_model(&s, AdaptiveLaw::Implementable, &mut rng);
    model.gains.gamma = Theta::repeat(1e-308);
    let mut c = WangLiu::new(model, s.theta_hat).unwrap();
    let inp = StepInput {
        x: &s.x,
        jacobians: &s.jac,
        y: &s.y,
        y_dot: &s.ydot,
        qdot: &s.qdot.as_slice()[..4],
        y_d: &s.y_d,
        yd_dot: &s.yd_dot,
        qdot_null: None,
    };
    assert!(matches!(
        c.step(&inp, 1e-3),
        Err(UvsError::NonFinite { arg: "theta_hat" })
    ));
    assert_eq!(*c.theta_hat(), s.theta_hat);
    assert!(c.qddot_r().iter().all(|v| *v == 0.0));
}

// ------------------------------------------------------------------ validate: one test per rule

fn valid_model() -> WangLiuModel {
    WangLiuModel {
        dims: Dims::new(2, 3).unwrap(),
        m34: 1.0,
        gains: WangLiuGains {
            lambda: 1.0,
            k1: JointVector::repeat(1.0),
            k2: 0.0,
            k3: 1.0,
            gamma: Theta::repeat(1.0),
            b1: Vector2::zeros(),
            b2: Theta::zeros(),
        },
        potential: PotentialParams::new(1.0, 1.0, 1e-3, 1e-4).unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.0,
        law: AdaptiveLaw::Implementable,
    }
}

fn rejects(m: WangLiuModel, arg: &str) {
    match m.validate() {
        Err(UvsError::Domain { arg: a, .. }) => assert_eq!(a, arg),
        other => panic!("expected a Domain error on {arg}, got {other:?}"),
    }
    assert!(WangLiu::new(m, Theta::repeat(0.1)).is_err());
}

#[test]
fn wang_liu_model_validate_rejects_each_rule() {
    // Boundaries that are allowed: k2 = b1 = b2 = qddot_r_tau = 0, negative m34, k1 beyond n.
    let mut ok = valid_model();
    ok.m34 = -2.0;
    ok.gains.k1[5] = -1.0;
    assert!(ok.validate().is_ok());
    let nan = f64::NAN;
    for v in [0.0, nan, f64::INFINITY] {
        rejects(
            WangLiuModel {
                m34: v,
                ..valid_model()
            },
            "m34",
        );
    }
    for v in [0.0, -1.0, nan, f64::INFINITY] {
        let mut m = valid_model();
        m.gains.lambda = v;
        rejects(m, "lambda");
        let mut m = valid_model();
        m.gains.k1[2] = v;
        rejects(m, "k1");
        let mut m = valid_model();
        m.gains.k3 = v;
        rejects(m, "k3");
        let mut m = valid_model();
        m.gains.gamma[10] = v;
        rejects(m, "gamma");
    }
    for v in [-1e-9, nan, f64::INFINITY] {
        let mut m = valid_model();
        m.gains.k2 = v;
        rejects(m, "k2");
        let mut m = valid_model();
        m.gains.b1[1] = v;
        rejects(m, "b1");
        let mut m = valid_model();
        m.gains.b2[7] = v;
        rejects(m, "b2");
        let mut m = valid_model();
        m.qddot_r_tau = v;
        rejects(m, "qddot_r_tau");
    }
    let mut m = valid_model();
    m.pinv.singular_tol = m.pinv.damping_band;
    rejects(m, "pinv");
}

#[test]
fn pinv_config_validate_rejects_each_rule() {
    let ok = PinvConfig {
        damping_band: 0.5,
        singular_tol: 0.0,
    };
    assert!(ok.validate().is_ok());
    let bad = [
        (f64::NAN, 0.0),
        (0.5, f64::NAN),
        (0.5, -1e-9),
        (0.5, 0.5),
        (0.1, 0.2),
        (1.0, 0.1),
    ];
    for (band, tol) in bad {
        let c = PinvConfig {
            damping_band: band,
            singular_tol: tol,
        };
        assert!(c.validate().is_err(), "band {band} tol {tol}");
    }
}

#[test]
fn robust_params_validate_rejects_each_rule() {
    let base = RobustParams::default();
    assert!(base.validate().is_ok());
    let mut zero_ok = base;
    zero_ok.dead_zone_sigmas = 0.0;
    zero_ok.dead_zone_px = 0.0;
    zero_ok.b3 = 0.0;
    zero_ok.memory_s = 0.0;
    assert!(zero_ok.validate().is_ok());
    type Set = fn(&mut RobustParams, f64);
    let check = |set: Set, vals: &[f64]| {
        for v in vals.iter() {
            let mut p = base;
            set(&mut p, *v);
            assert!(
                matches!(p.validate(), Err(UvsError::Domain { arg: "robust", .. })),
                "value {v} accepted"
            );
            let mut c = WangLiu::new(valid_model(), Theta::repeat(0.1)).unwrap();
            assert!(c.set_robust(p).is_err());
            assert_eq!(*c.robust(), RobustParams::default());
        }
    };
    check(|p, v| p.min_depth_ratio = v, &[0.0, 1.0, -0.1, f64::NAN]);
    check(
        |p, v| p.ball_ratio = v,
        &[0.0, -1.0, f64::INFINITY, f64::NAN],
    );
    check(
        |p, v| p.dead_zone_sigmas = v,
        &[-0.1, f64::INFINITY, f64::NAN],
    );
    check(|p, v| p.dead_zone_px = v, &[-0.1, f64::INFINITY, f64::NAN]);
    check(|p, v| p.b3 = v, &[-0.1, f64::INFINITY, f64::NAN]);
    check(|p, v| p.memory_s = v, &[-0.1, f64::INFINITY, f64::NAN]);
    check(
        |p, v| p.prior_frames = v,
        &[0.0, -1.0, f64::INFINITY, f64::NAN],
    );
}

#[test]
fn potential_params_reject_each_rule() {
    assert!(PotentialParams::new(1.0, 1.0, 2.0, 1.0).is_ok());
    for v in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(PotentialParams::new(v, 1.0, 2.0, 1.0).is_err());
        assert!(PotentialParams::new(1.0, v, 2.0, 1.0).is_err());
        assert!(PotentialParams::new(1.0, 1.0, v, 1.0).is_err());
        assert!(PotentialParams::new(1.0, 1.0, 2.0, v).is_err());
    }
    // φ < ε.
    assert!(PotentialParams::new(1.0, 1.0, 1.0, 1.0).is_err());
    assert!(PotentialParams::new(1.0, 1.0, 1.0, 2.0).is_err());
    // η(ε − φ)² ≤ 700: exactly 700 is allowed, above is not.
    assert!(PotentialParams::new(700.0, 1.0, 2.0, 1.0).is_ok());
    assert!(PotentialParams::new(700.5, 1.0, 2.0, 1.0).is_err());
}

#[test]
fn estimator_and_gate_validate_reject_each_rule() {
    let base = AlphaBetaConfig {
        alpha: 0.5,
        beta: 0.3,
        gamma: 0.1,
        max_gap: 0.2,
        max_extrapolation: 0.1,
        start: TrackerStart::Rest,
    };
    assert!(base.validate().is_ok());
    let mut edge = base;
    edge.alpha = 1.0;
    edge.gamma = 0.0;
    assert!(edge.validate().is_ok());
    type Set = fn(&mut AlphaBetaConfig, f64);
    let check = |set: Set, vals: &[f64]| {
        for v in vals.iter() {
            let mut c = base;
            set(&mut c, *v);
            assert!(c.validate().is_err(), "value {v} accepted");
        }
    };
    check(|c, v| c.alpha = v, &[0.0, 1.01, f64::NAN]);
    // β < 4 − 2α = 3 and β > 0 (and γ < β).
    check(|c, v| c.beta = v, &[0.0, 3.0, f64::INFINITY, f64::NAN, 0.1]);
    check(|c, v| c.gamma = v, &[-0.01, 0.3, f64::INFINITY, f64::NAN]);
    check(|c, v| c.max_gap = v, &[0.0, -1.0, f64::NAN]);
    check(|c, v| c.max_extrapolation = v, &[0.0, -1.0, f64::NAN]);
    let gate = InnovationGate {
        px: 1.0,
        sigmas: 0.0,
        max_rejects: 3,
    };
    assert!(gate.validate().is_ok());
    for (px, sg) in [
        (0.0, 1.0),
        (-1.0, 1.0),
        (f64::NAN, 1.0),
        (f64::INFINITY, 1.0),
        (1.0, -0.1),
        (1.0, f64::NAN),
        (1.0, f64::INFINITY),
    ] {
        let g = InnovationGate {
            px,
            sigmas: sg,
            max_rejects: 3,
        };
        assert!(g.validate().is_err(), "px {px} sigmas {sg}");
    }
}
