//! Value tests of the Leite–Lizarralde terms (issue 15): each law of Table 1 against a
//! hand-derived number, one printed-law `step` against the composition of those laws, and one
//! rejection test per rule of [`LeiteGains::validate`].

use super::*;
use crate::camera::OpticalAxis;
use nalgebra::{Matrix3x4, RowVector4, SVector};

use super::tests::PointMasses;

fn gains() -> LeiteGains {
    LeiteGains {
        k_xy: Vector2::new(3.0, 2.0),
        k_a: 1.5,
        k_o: Vector2::new(10.0, 7.0),
        gamma_perp: Vector6::new(0.1, 0.2, 0.3, 0.4, 0.5, 0.6),
        gamma_z: Vector3::new(2e-9, 3e-9, 4e-9),
        gamma_d: vec![0.5, 0.25, 1.0, 2.0],
        k_d: Vector4::new(40.0, 30.0, 20.0, 10.0),
        ref_filter_tau: 0.005,
        pinv_eps: 1e-6,
        pinv_lambda_max: 0.5,
        pitch_task: Some((2.0, 0.1)),
        tau_limit: Vector4::from_element(1e6),
        sample_timeout: 0.1,
        law: LeiteLaw::Printed,
        robust: RobustGains::default(),
    }
}

fn close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

fn vclose<const N: usize>(a: &SVector<f64, N>, b: &SVector<f64, N>, tol: f64, what: &str) {
    for i in 0..N {
        assert!(close(a[i], b[i], tol), "{what}[{i}]: {} vs {}", a[i], b[i]);
    }
}

// --------------------------------------------------------------------- hand-derived law values

#[test]
fn pitch_task_hand_computed() {
    let theta = Vector4::new(0.3, 0.5, -0.2, 0.1); // φ = 0.5 + 0.2 − 0.1 = 0.6
    let u1 = Vector4::new(1.0, 2.0, 3.0, 4.0); // J₂u₁ = 2 − 3 − 4 = −5
    let (k, phi_d) = (2.0, 0.1);
    // err = −2(0.6 − 0.1) + 5 = 4; P = 0: Ĵ₂ = J₂, ‖Ĵ₂‖² = 3, gain 3.01.
    let c = pitch_task(&theta, &Matrix4::zeros(), &u1, k, phi_d);
    let g = 4.0 / 3.01;
    vclose(&c, &Vector4::new(0.0, g, -g, -g), 1e-14, "P = 0");
    // P = e₂e₂ᵀ (joint 2 taken by the primary task): Ĵ₂ = [0, 0, −1, −1], gain 2.01.
    let mut p = Matrix4::zeros();
    p[(1, 1)] = 1.0;
    let c = pitch_task(&theta, &p, &u1, k, phi_d);
    let g = 4.0 / 2.01;
    vclose(&c, &Vector4::new(0.0, 0.0, -g, -g), 1e-14, "P = e2e2ᵀ");
    // In the null space of the primary task, and it drives φ̇ towards −k(φ − φ_d).
    assert_eq!((p * c).norm(), 0.0);
    let j2 = RowVector4::new(0.0, 1.0, -1.0, -1.0);
    let phidot = (j2 * (u1 + c))[0];
    assert!(close(phidot, -5.0 + 4.0 * 2.0 / 2.01, 1e-14), "{phidot}");
    // A small error: err = −2(0.12 − 0.1) − 0 = −0.04, undamped-like behaviour.
    let theta = Vector4::new(0.0, 0.12, 0.0, 0.0);
    let c = pitch_task(&theta, &Matrix4::zeros(), &Vector4::zeros(), k, phi_d);
    let g = -0.04 / 3.01;
    vclose(&c, &Vector4::new(0.0, g, -g, -g), 1e-12, "small error");
}

#[test]
fn visual_servo_law_inverts_the_jacobian_and_weights_each_error() {
    let j = Matrix3x4::new(1.0, 2.0, 0.0, 1.0, 0.0, 1.0, 3.0, -1.0, 2.0, 0.0, 1.0, 1.0);
    let p_hat = Vector3::new(330.0, 236.0, 1010.0);
    let r = FeatureReference {
        p_vd: Vector3::new(320.0, 240.0, 1000.0),
        dp_vd: Vector3::new(1.0, -2.0, 3.0),
    };
    let (u, proj, l2) =
        visual_servo_law(&j, &p_hat, &r, &Vector2::new(3.0, 2.0), 1.5, 1e-6, 0.5).unwrap();
    assert_eq!(l2, 0.0);
    // J u = ṗ_vd − K_v(p̂_v − p_vd) = [1 − 30, −2 + 8, 3 − 15].
    vclose(&(j * u), &Vector3::new(-29.0, 6.0, -12.0), 1e-12, "J u");
    // u is the minimum-norm solution (in the row space of J).
    vclose(&(proj * u), &u, 1e-12, "P u = u");
    // P = J⁺J is a projector with J P = J.
    vclose(&(proj * proj * u), &(proj * u), 1e-12, "P² = P");
    let jp = j * proj;
    for r in 0..3 {
        for c in 0..4 {
            assert!(close(jp[(r, c)], j[(r, c)], 1e-12));
        }
    }
}

#[test]
fn output_errors_hand_computed() {
    let (exy, eo, ea) = output_errors(
        &Vector3::new(330.0, 236.0, 1010.0),
        &Vector2::new(331.5, 230.0),
        &Vector3::new(320.0, 240.0, 1000.0),
    );
    assert_eq!(exy, Vector2::new(10.0, -4.0));
    assert_eq!(eo, Vector2::new(1.5, -6.0));
    assert_eq!(ea, 10.0);
}

/// `dp̂_xy/dt = a_v^{1/2}[Ĵ⊥u − (p_xy − o_c + e_xy) Ĵ_z u] − K_o e_o + K_xy e_xy` by hand.
#[test]
fn observer_rate_hand_computed() {
    let d = observer_rate(
        &Vector2::new(2.0, -1.0),
        0.5,
        &Vector3::new(330.0, 236.0, 4.0), // √a_v = 2
        &Vector2::new(320.0, 240.0),
        &Vector2::new(1.0, 2.0),
        &Vector2::new(0.5, -0.25),
        &Vector2::new(10.0, 8.0),
        &Vector2::new(3.0, 4.0),
    );
    // c = (10, −4) + (1, 2) = (11, −2); Ĵ⊥u − c Ĵ_z u = (2 − 5.5, −1 + 1) = (−3.5, 0);
    // ×2 = (−7, 0); − K_o e_o = (−5, 2); + K_xy e_xy = (3, 8).
    assert_eq!(d, Vector2::new(-9.0, 10.0));
}

/// `â̇⊥ = Γ⊥Ȳ⊥ᵀe`, `â̇_z = −Γ_zȲ_zᵀe`, `e = [e_xy − e_o; e_a]`, by hand.
#[test]
fn adaptation_rates_hand_computed() {
    let mut yp = nalgebra::Matrix3x6::zeros();
    yp[(0, 0)] = 1.0;
    yp[(1, 0)] = 2.0;
    yp[(2, 5)] = 3.0;
    yp[(1, 3)] = -1.0;
    let mut yz = nalgebra::Matrix3::zeros();
    yz[(0, 1)] = 2.0;
    yz[(2, 2)] = 1.0;
    yz[(1, 0)] = 4.0;
    let (dp, dz) = adaptation_rates(
        &yp,
        &yz,
        &Vector2::new(3.0, 1.0),
        &Vector2::new(1.0, 2.0),
        5.0,
        &Vector6::new(1.0, 2.0, 3.0, 4.0, 5.0, 6.0),
        &Vector3::new(1.0, 0.5, 2.0),
    );
    // e = (2, −1, 5); Ȳ⊥ᵀe = (2 − 2, 0, 0, 1, 0, 15); Ȳ_zᵀe = (−4, 4, 5).
    assert_eq!(dp, Vector6::new(0.0, 0.0, 0.0, 4.0, 0.0, 90.0));
    assert_eq!(dz, Vector3::new(4.0, -2.0, -10.0));
}

/// `τ = Y_d â_d − K_D σ`, `σ = θ̇ − θ̇_r`, gradient `Y_dᵀσ`.
#[test]
fn torque_law_hand_computed() {
    let mut grad = [0.0; 4];
    let tau = torque_law(
        &mut PointMasses,
        &Vector4::zeros(),
        &Vector4::new(1.0, 2.0, 3.0, 4.0),
        &Vector4::new(0.5, 2.5, 3.0, 0.0),
        &Vector4::new(2.0, -1.0, 1.0, 3.0),
        &[1.0, 2.0, 3.0, 4.0],
        &Vector4::new(10.0, 20.0, 30.0, 40.0),
        &mut grad,
    )
    .unwrap();
    // σ = (0.5, −0.5, 0, 4); Yâ = (2, −2, 3, 12); −K_Dσ = (−5, 10, 0, −160).
    assert_eq!(tau, Vector4::new(-3.0, 8.0, 3.0, -148.0));
    assert_eq!(grad, [1.0, 0.5, 0.0, 12.0]);
}

#[test]
fn reference_filter_hand_computed() {
    let u = Vector4::new(1.0, 2.0, 3.0, 4.0);
    let prev = Vector4::new(0.0, 1.0, 1.0, 5.0);
    let filt = Vector4::new(0.5, 0.5, 0.5, 0.5);
    let f = ReferenceFilter { tau: 0.5 };
    let (dq, ddq) = f.references(&u, &filt, &prev, 0.01);
    assert_eq!(dq, filt);
    assert_eq!(ddq, Vector4::new(1.0, 3.0, 5.0, 7.0));
    let f = ReferenceFilter { tau: 0.0 };
    let (dq, ddq) = f.references(&u, &filt, &prev, 0.5);
    assert_eq!(dq, u);
    assert_eq!(ddq, Vector4::new(2.0, 2.0, 4.0, -2.0));
}

fn controller(g: LeiteGains) -> LeiteController<PointMasses> {
    LeiteController::new(
        g,
        OpticalAxis::MinusZ,
        Vector2::new(320.0, 240.0),
        PointMasses,
        Vector6::new(300.0, 250.0, 120.0, -20.0, 15.0, 10.0),
        Vector3::new(0.4, 0.3, 0.1),
        &[1.0, 2.0, 0.5, 0.3],
    )
    .unwrap()
}

#[test]
fn kinematic_lyapunov_hand_computed() {
    let g = gains();
    let mut st = controller(g.clone()).state().clone();
    st.e_xy = Vector2::new(1.0, 2.0);
    st.e_o = Vector2::new(-1.0, 0.5);
    st.e_a = 3.0;
    st.a_perp = Vector6::new(1.0, 1.0, 1.0, 1.0, 1.0, 1.0);
    st.a_z = Vector3::new(1.0, 1.0, 1.0);
    let ap_true = Vector6::new(0.0, 1.0, 1.0, 1.0, 1.0, 3.0); // Δ = (1, 0, 0, 0, 0, −2)
    let az_true = Vector3::new(1.0, 1.0 - 2e-4, 1.0); // Δ = (0, 2e-4, 0)
    let v = kinematic_lyapunov(&st, &g, &ap_true, &az_true);
    // ½(5 + 1.25 + 9) + ½(1/0.1 + 4/0.6) + ½(4e-8/3e-9).
    let want = 0.5 * 15.25 + 0.5 * (10.0 + 4.0 / 0.6) + 0.5 * (4e-8 / 3e-9);
    assert!(close(v, want, 1e-12), "{v} vs {want}");
    // Zero at the truth with zero errors.
    st.e_xy = Vector2::zeros();
    st.e_o = Vector2::zeros();
    st.e_a = 0.0;
    assert_eq!(
        kinematic_lyapunov(&st, &g, &st.a_perp.clone(), &st.a_z.clone()),
        0.0
    );
}

// --------------------------------------------------------------- one step against its laws

/// Two printed-law steps (the second with a non-zero observer error) against the composition
/// of Table 1's laws evaluated here: `u` (with the pitch task), the observer, both adaptation
/// laws, the reference filter, the torque law and the explicit Euler updates.
#[test]
fn printed_step_is_the_composition_of_table_1() {
    let g = gains();
    let mut ctl = controller(g.clone());
    let axis = OpticalAxis::MinusZ;
    let o_c = Vector2::new(320.0, 240.0);
    let dt = 1e-3;
    let theta = Vector4::new(0.2, 0.3, -1.8, 2.1);
    let dtheta = Vector4::new(0.1, -0.2, 0.3, 0.05);
    let r = FeatureReference {
        p_vd: Vector3::new(340.0, 230.0, 1100.0),
        dp_vd: Vector3::new(5.0, -3.0, 10.0),
    };
    let samples = [
        Vector3::new(330.0, 236.0, 1010.0),
        Vector3::new(331.0, 235.0, 1012.0),
    ];
    for (k, p_v) in samples.iter().enumerate() {
        let t = k as f64 * dt;
        let before = ctl.state().clone();
        let p_hat = if k == 0 {
            Vector2::new(p_v[0], p_v[1])
        } else {
            before.p_hat_xy
        };
        let tau = ctl
            .step(t, dt, &theta, &dtheta, Some((t, *p_v)), &r)
            .unwrap();
        let st = ctl.state().clone();
        // Visual-servo law + pitch task at the estimates before the step.
        let trig = Trig::new(&theta);
        let jp = j_perp_trig(&trig, &before.a_perp, axis);
        let jz = j_z_trig(&trig, &before.a_z, axis);
        let p_v_hat = Vector3::new(p_hat[0], p_hat[1], p_v[2]);
        let jv = feature_jacobian(&jp, &jz, &p_v_hat, &o_c);
        let (u1, proj, l2) = visual_servo_law(
            &jv,
            &p_v_hat,
            &r,
            &g.k_xy,
            g.k_a,
            g.pinv_eps,
            g.pinv_lambda_max,
        )
        .unwrap();
        let (kp, phid) = g.pitch_task.unwrap();
        let u = u1 + pitch_task(&theta, &proj, &u1, kp, phid);
        vclose(&st.u, &u, 1e-12, "u");
        assert_eq!(st.lambda2, l2);
        let (exy, eo, ea) = output_errors(p_v, &p_hat, &r.p_vd);
        assert_eq!((st.e_xy, st.e_o, st.e_a), (exy, eo, ea));
        if k == 1 {
            assert!(eo.norm() > 1e-3, "the observer error is exercised: {eo}");
        }
        // Observer and adaptation, integrated by explicit Euler.
        let dp = observer_rate(
            &(jp * u),
            (jz * u)[0],
            p_v,
            &o_c,
            &exy,
            &eo,
            &g.k_o,
            &g.k_xy,
        );
        vclose(&st.p_hat_xy, &(p_hat + dp * dt), 1e-14, "p̂_xy");
        let ybp = y_bar_perp_from(&y_perp_trig(&trig, &u, axis), p_v);
        let ybz = y_bar_z_from(&y_z_trig(&trig, &u, axis), p_v, &o_c);
        let (dap, daz) = adaptation_rates(&ybp, &ybz, &exy, &eo, ea, &g.gamma_perp, &g.gamma_z);
        assert!(dap.norm() > 0.0 && daz.norm() > 0.0);
        vclose(&st.a_perp, &(before.a_perp + dap * dt), 1e-14, "â⊥");
        vclose(&st.a_z, &(before.a_z + daz * dt), 1e-14, "â_z");
        // Reference filter and torque law.
        let f = ReferenceFilter {
            tau: g.ref_filter_tau,
        };
        let (dq_r, ddq_r) = f.references(&u, &before.dq_r, &before.u, dt);
        let mut grad = [0.0; 4];
        let tau_want = torque_law(
            &mut PointMasses,
            &theta,
            &dtheta,
            &dq_r,
            &ddq_r,
            &before.a_d,
            &g.k_d,
            &mut grad,
        )
        .unwrap();
        vclose(&tau, &tau_want, 1e-12, "τ");
        assert_eq!(st.tau, tau);
        vclose(&st.sigma, &(dtheta - dq_r), 1e-14, "σ");
        vclose(&st.ddq_r, &ddq_r, 1e-14, "θ̈_r");
        vclose(&st.dq_r, &(dq_r + ddq_r * dt), 1e-14, "θ̇_r next");
        for (i, gr) in grad.iter().enumerate() {
            let want = before.a_d[i] - dt * g.gamma_d[i] * gr;
            assert!(close(st.a_d[i], want, 1e-14), "â_d[{i}]");
        }
        assert!(grad.iter().any(|v| v.abs() > 0.0));
        assert!(st.vision_ok);
        assert!(!st.saturated);
    }
}

/// With the target lost the command is the pitch task alone (`P = 0`, `u₁ = 0`), and a torque
/// above `τ_max` is clamped.
#[test]
fn blind_step_is_the_pitch_task_and_torques_saturate() {
    let mut g = gains();
    g.tau_limit = Vector4::new(1e6, 1e-3, 1e6, 1e6);
    let mut ctl = controller(g.clone());
    let theta = Vector4::new(0.0, 0.9, 0.1, 0.2); // φ = 0.6
    let r = FeatureReference {
        p_vd: Vector3::new(340.0, 230.0, 1100.0),
        dp_vd: Vector3::zeros(),
    };
    let tau = ctl
        .step(
            0.0,
            1e-3,
            &theta,
            &Vector4::new(0.0, 1.0, 0.0, 0.0),
            None,
            &r,
        )
        .unwrap();
    let st = ctl.state();
    assert!(!st.vision_ok);
    let gq = -2.0 * (0.6 - 0.1) / 3.01;
    vclose(&st.u, &Vector4::new(0.0, gq, -gq, -gq), 1e-12, "blind u");
    assert!(st.saturated);
    assert_eq!(tau[1].abs(), 1e-3);
}

// ------------------------------------------------------------------ validate: one test per rule

#[test]
fn leite_gains_validate_rejects_each_rule() {
    let ok = gains();
    assert!(ok.validate(4).is_ok());
    // Allowed boundaries: T = 0, λ_max = 0, Γ_d = 0, no pitch task.
    let mut edge = gains();
    edge.ref_filter_tau = 0.0;
    edge.pinv_lambda_max = 0.0;
    edge.gamma_d = vec![0.0; 4];
    edge.pitch_task = None;
    assert!(edge.validate(4).is_ok());
    type Set = fn(&mut LeiteGains, f64);
    let nonpos = [0.0, -1.0, f64::NAN, f64::INFINITY];
    let neg = [-1e-9, f64::NAN, f64::INFINITY];
    let check = |name: &str, set: Set, vals: &[f64]| {
        for v in vals {
            let mut g = gains();
            set(&mut g, *v);
            assert!(
                matches!(
                    g.validate(4),
                    Err(UvsError::Domain { .. } | UvsError::NonFinite { .. })
                ),
                "{name} = {v} accepted"
            );
            assert!(
                LeiteController::new(
                    g,
                    OpticalAxis::MinusZ,
                    Vector2::zeros(),
                    PointMasses,
                    Vector6::zeros(),
                    Vector3::zeros(),
                    &[1.0; 4]
                )
                .is_err(),
                "{name} = {v}: controller built"
            );
        }
    };
    check("k_xy", |g, v| g.k_xy[1] = v, &nonpos);
    check("k_a", |g, v| g.k_a = v, &nonpos);
    check("k_o", |g, v| g.k_o[0] = v, &nonpos);
    check("gamma_perp", |g, v| g.gamma_perp[5] = v, &nonpos);
    check("gamma_z", |g, v| g.gamma_z[2] = v, &nonpos);
    check("k_d", |g, v| g.k_d[3] = v, &nonpos);
    check("tau_limit", |g, v| g.tau_limit[0] = v, &nonpos);
    check("gamma_d", |g, v| g.gamma_d[2] = v, &neg);
    check("ref_filter_tau", |g, v| g.ref_filter_tau = v, &neg);
    check("pinv_eps", |g, v| g.pinv_eps = v, &nonpos);
    check("pinv_lambda_max", |g, v| g.pinv_lambda_max = v, &neg);
    check("sample_timeout", |g, v| g.sample_timeout = v, &nonpos);
    check("pitch k", |g, v| g.pitch_task = Some((v, 0.0)), &[f64::NAN]);
    check(
        "pitch φ_d",
        |g, v| g.pitch_task = Some((1.0, v)),
        &[f64::INFINITY],
    );
    check(
        "robust.gamma_perp_rel",
        |g, v| g.robust.gamma_perp_rel = v,
        &neg,
    );
    check("robust.gamma_z_rel", |g, v| g.robust.gamma_z_rel = v, &neg);
    check(
        "robust.pinv_eps_rel",
        |g, v| g.robust.pinv_eps_rel = v,
        &nonpos,
    );
    check(
        "robust.pinv_lambda_rel",
        |g, v| g.robust.pinv_lambda_rel = v,
        &neg,
    );
    check(
        "robust.dead_zone_px",
        |g, v| g.robust.dead_zone_px = v,
        &neg,
    );
    check("robust.sigma_mod", |g, v| g.robust.sigma_mod = v, &neg);
    check(
        "robust.param_ratio",
        |g, v| g.robust.param_ratio = v,
        &[1.0, 0.5, f64::NAN],
    );
    check("robust.gate_rel", |g, v| g.robust.gate_rel = v, &neg);
    check("robust.gate_min_px", |g, v| g.robust.gate_min_px = v, &neg);
    check(
        "robust.gate_area_rel",
        |g, v| g.robust.gate_area_rel = v,
        &neg,
    );
    check(
        "robust.gate_reset_s",
        |g, v| g.robust.gate_reset_s = v,
        &neg,
    );
    check("robust.ref_blend_s", |g, v| g.robust.ref_blend_s = v, &neg);
    check(
        "robust.ref_blend_speed",
        |g, v| g.robust.ref_blend_speed = v,
        &neg,
    );
    check(
        "robust.filter.memory_s",
        |g, v| g.robust.filter.memory_s = v,
        &nonpos,
    );
    check(
        "robust.filter.prior_frames",
        |g, v| g.robust.filter.prior_frames = v,
        &nonpos,
    );
    check(
        "robust.filter.tilt_prior_frames",
        |g, v| g.robust.filter.tilt_prior_frames = v,
        &nonpos,
    );
    check(
        "robust.filter.offset_prior_ratio",
        |g, v| g.robust.filter.offset_prior_ratio = v,
        &[0.0, -0.1, 1.5, f64::NAN, f64::INFINITY],
    );
    check("robust.limit_gain", |g, v| g.robust.limit_gain = v, &neg);
    check(
        "robust.limit_margin",
        |g, v| g.robust.limit_margin = v,
        &neg,
    );
    check("robust.u_max", |g, v| g.robust.u_max = v, &neg);
    check("robust.scale_id_s", |g, v| g.robust.scale_id_s = v, &neg);
    check(
        "robust.integral_ratio",
        |g, v| g.robust.integral_ratio = v,
        &neg,
    );
    check(
        "robust.integral_limit",
        |g, v| g.robust.integral_limit = v,
        &[0.0, -1.0, f64::NAN, f64::INFINITY],
    );
    check(
        "robust.velocity_ratio",
        |g, v| g.robust.velocity_ratio = v,
        &[-0.1, 1.5, f64::NAN, f64::INFINITY],
    );
    check("robust.damper_gain", |g, v| g.robust.damper_gain = v, &neg);
    check(
        "robust.damper_margin",
        |g, v| g.robust.damper_margin = v,
        &neg,
    );
    check(
        "robust.joint_velocity",
        |g, v| g.robust.joint_velocity[3] = v,
        &[0.0, -1.0, f64::NAN],
    );
    check(
        "robust.link_shape",
        |g, v| g.robust.link_shape[1] = v,
        &[-0.1, f64::NAN, f64::INFINITY],
    );
    check(
        "robust.joint_limits lo > hi",
        |g, v| g.robust.joint_limits[2] = [v, 0.0],
        &[0.1],
    );
    check(
        "robust.joint_limits NaN lo",
        |g, v| g.robust.joint_limits[0] = [v, 1.0],
        &[f64::NAN],
    );
    check(
        "robust.joint_limits NaN hi",
        |g, v| g.robust.joint_limits[3] = [0.0, v],
        &[f64::NAN],
    );
    // An interval with no finite angle in it (R10's and R15's terms assume lo < +∞, hi > −∞).
    check(
        "robust.joint_limits lo = +inf",
        |g, v| g.robust.joint_limits[1] = [v, v],
        &[f64::INFINITY],
    );
    check(
        "robust.joint_limits hi = -inf",
        |g, v| g.robust.joint_limits[2] = [v, v],
        &[f64::NEG_INFINITY],
    );
    // One infinite side is a valid (one-sided) range.
    let mut g = gains();
    g.robust.joint_limits[0] = [f64::NEG_INFINITY, 1.0];
    g.robust.joint_limits[3] = [-1.0, f64::INFINITY];
    assert!(g.validate(4).is_ok());
    // Γ_d of the wrong length.
    let mut g = gains();
    g.gamma_d = vec![1.0; 3];
    assert!(matches!(g.validate(4), Err(UvsError::Shape { .. })));
    // Equal joint limits are a valid (locked) range.
    let mut g = gains();
    g.robust.joint_limits[1] = [0.5, 0.5];
    assert!(g.validate(4).is_ok());
}
