//! Tests of the robust law's identities (`docs/theory.md`, "The robust law", R1–R5, R9).

use nalgebra::{Vector2, Vector3};

use super::tests::{random_scene, Rng};
use super::*;

fn random_gamma(rng: &mut Rng) -> Theta {
    Theta::from_fn(|_, _| 10f64.powf(rng.uniform(-3.0, 3.0)))
}

fn gnorm2(v: &Theta, g: &Theta) -> f64 {
    (0..N_THETA).map(|j| g[j] * v[j] * v[j]).sum()
}

/// R2: each single Γ-metric projection satisfies the variational inequality
/// `(θ* − P z)ᵀ Γ (z − P z) ≤ 0` for every θ* in its set, and the composed projection onto Ω
/// never moves away from any θ* ∈ Ω: `‖P z − θ*‖_Γ ≤ ‖z − θ*‖_Γ` — so, with `z` the Euler step,
/// the projection can only lower `½ΔθᵀΓΔθ`. Random Γ, sets, θ*, z.
#[test]
fn projection_onto_omega_is_nonexpansive_towards_every_admissible_theta() {
    let mut rng = Rng(101);
    let mut moved_count = 0;
    for trial in 0..2000 {
        let k = rng.int(1, 4);
        let gamma = random_gamma(&mut rng);
        let m34 = rng.uniform(0.5, 3.0);
        let theta0 = Theta::from_fn(|_, _| rng.uniform(-2.0, 2.0));
        let x: Vec<Vector3<f64>> = (0..k).map(|_| rng.vec3(1.0)).collect();
        let depth0 = x
            .iter()
            .map(|xi| theta0[8] * xi[0] + theta0[9] * xi[1] + theta0[10] * xi[2] + m34)
            .fold(f64::INFINITY, f64::min);
        let z_min = depth0 - rng.uniform(0.01, 1.0);
        let radius = rng.uniform(0.5, 5.0) * gnorm2(&theta0, &gamma).sqrt().max(1e-3);
        // An admissible θ* near θ0 (θ0 is strictly inside Ω).
        let mut star = None;
        for _ in 0..100 {
            let mut c = theta0;
            let f = rng.uniform(0.0, 0.2);
            for j in 0..N_THETA {
                c[j] += rng.uniform(-1.0, 1.0) * f * radius / gamma[j].sqrt() / 4.0;
            }
            let in_ball = gnorm2(&(c - theta0), &gamma) <= radius * radius;
            let in_half = x
                .iter()
                .all(|xi| c[8] * xi[0] + c[9] * xi[1] + c[10] * xi[2] + m34 >= z_min);
            if in_ball && in_half {
                star = Some(c);
                break;
            }
        }
        let Some(star) = star else { continue };
        let mut z = star;
        for j in 0..N_THETA {
            z[j] += rng.uniform(-3.0, 3.0) * radius / gamma[j].sqrt();
        }
        let (p, moved) = project_theta(&z, &theta0, &gamma, radius, &x, m34, z_min, 4);
        moved_count += usize::from(moved);
        let before = gnorm2(&(z - star), &gamma);
        let after = gnorm2(&(p - star), &gamma);
        assert!(
            after <= before * (1.0 + 1e-12) + 1e-12,
            "trial {trial}: {after} > {before}"
        );
        // The single half-space projection: variational inequality.
        let (p1, _) = project_theta(&z, &theta0, &gamma, f64::INFINITY, &x[..1], m34, z_min, 1);
        let vi: f64 = (0..N_THETA)
            .map(|j| (star[j] - p1[j]) * gamma[j] * (z[j] - p1[j]))
            .sum();
        assert!(vi <= 1e-9 * (1.0 + before), "trial {trial}: VI {vi}");
        // And it is exactly on or inside the half-space.
        let d1 = p1[8] * x[0][0] + p1[9] * x[0][1] + p1[10] * x[0][2] + m34;
        assert!(d1 >= z_min - 1e-9, "{d1} < {z_min}");
        // Inside Ω nothing moves.
        let (q, m) = project_theta(&star, &theta0, &gamma, radius, &x, m34, z_min, 4);
        assert!(!m && q == star);
    }
    assert!(moved_count > 500, "{moved_count}");
}

/// R3: with `e = WΔθ + ĉz ν` and a dead zone `d ≥ ĉz‖ν‖`, `(WΔθ)ᵀ DZ(e) ≥ 0`: the camera term
/// cannot grow through the noise (random Δθ, geometry, noise up to the bound).
#[test]
fn dead_zone_keeps_the_noisy_descent_direction() {
    let mut rng = Rng(102);
    let mut active = 0;
    for _ in 0..5000 {
        let s = random_scene(&mut rng, 1, 3, 0.3);
        let dth = s.theta_hat - s.theta;
        let w = regressor_w(&s.x[0], &s.y[0]);
        let cz = depth(&s.theta_hat, s.m34, &s.x[0]);
        let sigma = rng.uniform(0.0, 2.0);
        let nu = Vector2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) * sigma;
        let e_true = w * dth;
        let e = e_true + nu * cz;
        let d = cz * nu.norm() * rng.uniform(1.0, 2.0);
        let ez = dead_zone(&e, d);
        active += usize::from(ez != Vector2::zeros());
        assert!(e_true.dot(&ez) >= -1e-9 * e_true.norm() * e.norm());
        // Continuity: ‖DZ(e)‖ = (‖e‖ − d)₊.
        assert!((ez.norm() - (e.norm() - d).max(0.0)).abs() < 1e-9 * (1.0 + e.norm()));
    }
    assert!(active > 1000, "{active}");
}

/// R1 (eq. (31)): the measured projection error is `e = WΔθ` exactly (noise-free), and the
/// robust rate is `−Γ⁻¹ Σ WᵀB1DZ(e)`, so `ΔθᵀΓθ̂̇ = −Σ (WΔθ)ᵀB1 DZ(e) ≤ 0`: evaluated with
/// the controller's own θ̂̇ (potential inactive), random scenes k ∈ 1..4, n ∈ 1..7, with and
/// without the velocity-prediction term (`+ Σ b3‖δ‖²`).
#[test]
fn robust_rate_is_a_descent_direction_of_the_camera_term() {
    let mut rng = Rng(103);
    let mut checked = 0;
    for _ in 0..300 {
        let k = rng.int(1, 4);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let gamma = random_gamma(&mut rng);
        let model = WangLiuModel {
            dims: s.dims,
            m34: s.m34,
            gains: WangLiuGains {
                lambda: 2.0,
                k1: JointVector::repeat(5.0),
                k2: 0.0,
                k3: 1e-4,
                gamma,
                b1: Vector2::new(rng.uniform(0.1, 2.0), rng.uniform(0.1, 2.0)),
                b2: Theta::zeros(),
            },
            potential: PotentialParams::relative_to(
                potential::singularity_measure(&s.theta_hat),
                0.5,
            )
            .unwrap(),
            pinv: PinvConfig {
                singular_tol: 0.0,
                ..PinvConfig::default()
            },
            qddot_r_tau: 0.0,
            law: AdaptiveLaw::Robust,
        };
        let mut c = WangLiu::new(model, s.theta_hat).unwrap();
        let b3 = if checked % 2 == 0 {
            0.0
        } else {
            rng.uniform(1e-3, 1.0)
        };
        c.set_robust(RobustParams {
            b3,
            memory_s: 0.0,
            ..RobustParams::default()
        })
        .unwrap();
        let qd = s.qdot.as_slice()[..n].to_vec();
        let inp = StepInput {
            x: &s.x,
            jacobians: &s.jac,
            y: &s.y,
            y_dot: &s.ydot,
            qdot: &qd,
            y_d: &s.y_d,
            yd_dot: &s.yd_dot,
            qdot_null: None,
        };
        c.step(&inp, 1e-3).unwrap();
        let dth = s.theta_hat - s.theta;
        let lhs: f64 = (0..N_THETA)
            .map(|j| dth[j] * gamma[j] * c.theta_rate()[j])
            .sum();
        let mut rhs: f64 = c
            .projection_errors()
            .iter()
            .map(|e| e.component_mul(&model.gains.b1).dot(e))
            .sum();
        if c.events().regularised_steps == 0 {
            for i in 0..k {
                let xdot = s.jac[i] * s.qdot;
                let d = velocity_prediction_error(
                    &s.theta_hat,
                    s.m34,
                    &s.x[i],
                    &xdot,
                    &s.y[i],
                    &s.ydot[i],
                );
                rhs += b3 * d.norm_squared();
            }
        } else {
            continue;
        }
        assert!(lhs <= 0.0, "{lhs}");
        assert!(
            (lhs + rhs).abs() <= 1e-8 * rhs.max(1e-300),
            "{lhs} vs -{rhs}"
        );
        checked += 1;
    }
    assert!(checked > 200, "{checked}");
}

/// The robust law does not error on the hot path: a point behind the estimated camera is
/// floored (and the projection restores its depth), a rank-deficient Q̂ is damped.
#[test]
fn robust_law_regularises_instead_of_erroring() {
    let mut rng = Rng(104);
    let s = random_scene(&mut rng, 1, 3, 0.2);
    let mut bad = s.theta_hat;
    // Put the point behind the estimated camera.
    let cz = depth(&bad, s.m34, &s.x[0]);
    let x = s.x[0];
    let shift = -(cz + 0.5) / x.norm_squared();
    for c in 0..3 {
        bad[8 + c] += shift * x[c];
    }
    assert!(depth(&bad, s.m34, &x) < 0.0);
    let model = WangLiuModel {
        dims: s.dims,
        m34: s.m34,
        gains: WangLiuGains {
            lambda: 2.0,
            k1: JointVector::repeat(5.0),
            k2: 0.0,
            k3: 1e-4,
            gamma: Theta::repeat(1.0),
            b1: Vector2::zeros(),
            b2: Theta::zeros(),
        },
        potential: PotentialParams::relative_to(1.0, 0.5).unwrap(),
        pinv: PinvConfig {
            singular_tol: 0.0,
            ..PinvConfig::default()
        },
        qddot_r_tau: 0.0,
        law: AdaptiveLaw::Robust,
    };
    let mut c = WangLiu::new(model, bad).unwrap();
    let qd = s.qdot.as_slice()[..3].to_vec();
    let inp = StepInput {
        x: &s.x,
        jacobians: &s.jac,
        y: &s.y,
        y_dot: &s.ydot,
        qdot: &qd,
        y_d: &s.y_d,
        yd_dot: &s.yd_dot,
        qdot_null: None,
    };
    c.step(&inp, 1e-3).unwrap();
    eprintln!("{:?}", c.events());
    assert!(c.events().regularised_steps == 1);
    // z_ref was not positive: z_min = ratio·|m34|; the projection restored the depth.
    assert!(depth(c.theta_hat(), s.m34, &x) >= c.min_depth() - 1e-9);
    assert!(c.events().projection_steps == 1);
    assert!(c.image_torque().iter().all(|v| v.is_finite()));
    // A zero Jacobian (Q̂ = 0) is held, not an error.
    let zj = [PointJacobian::zeros()];
    let inp0 = StepInput {
        jacobians: &zj,
        ..inp
    };
    c.step(&inp0, 1e-3).unwrap();
    assert_eq!(c.events().regularised_steps, 2);
    for (t, v) in c.image_torque().iter().zip(qd.iter()) {
        assert!((t + 5.0 * v).abs() < 1e-12);
    }
}

/// The innovation gate: a +50 px and a +300 px jump of one frame are rejected (the trackers
/// do not move), the following frames are used; a jump that persists for `max_rejects` frames
/// restarts the trackers; the first frames are never gated (a start offset is not a jump).
#[test]
fn innovation_gate_rejects_jumps_and_accepts_persistent_moves() {
    let cfg = AlphaBetaConfig::fading_memory(0.7, 0.1, 0.1);
    let gate = InnovationGate {
        px: 15.0,
        sigmas: 6.0,
        max_rejects: 12,
    };
    let mut est = ImageVelocityEstimator::new(cfg, 1).unwrap();
    let dt = 1.0 / 120.0;
    let y = |t: f64| {
        Vector2::new(
            300.0 + 60.0 * (0.4 * t).sin(),
            200.0 - 60.0 * (0.4 * t).cos(),
        )
    };
    assert_eq!(
        est.update_gated(0.0, &[y(0.0)], &gate).unwrap(),
        GateOutcome::Accepted
    );
    let mut outliers = 0;
    for i in 1..600 {
        let t = f64::from(i) * dt;
        let jump = match i {
            300 => Vector2::new(50.0, 0.0),
            400 => Vector2::new(0.0, 300.0),
            _ => Vector2::zeros(),
        };
        let r = est.update_gated(t, &[y(t) + jump], &gate).unwrap();
        outliers += usize::from(r == GateOutcome::Outlier);
        if i == 300 || i == 400 {
            assert_eq!(r, GateOutcome::Outlier, "frame {i}");
        }
    }
    assert_eq!(outliers, 2);
    let (mut yo, mut vo) = ([Vector2::zeros()], [Vector2::zeros()]);
    est.estimate(599.0 * dt, &mut yo, &mut vo).unwrap();
    assert!((yo[0] - y(599.0 * dt)).norm() < 0.1);
    // A persistent 40 px move: rejected until the gate's restart (or the tracker's own gap
    // restart, whichever comes first: here the gap of 0.1 s after 11 rejected frames), then used.
    let mut first_used = None;
    for i in 600..700 {
        let t = f64::from(i) * dt;
        let r = est
            .update_gated(t, &[y(t) + Vector2::new(40.0, 0.0)], &gate)
            .unwrap();
        if r != GateOutcome::Outlier && first_used.is_none() {
            first_used = Some(i);
        }
    }
    let first = first_used.unwrap();
    assert!((611..=612).contains(&first), "{first}");
    est.estimate(699.0 * dt, &mut yo, &mut vo).unwrap();
    assert!((yo[0] - y(699.0 * dt) - Vector2::new(40.0, 0.0)).norm() < 0.1);
    // The noise level is measured from the innovations.
    let mut est = ImageVelocityEstimator::new(cfg, 1).unwrap();
    let mut rng = Rng(7);
    for i in 0..2000 {
        let t = f64::from(i) * dt;
        let nz = Vector2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) * 3f64.sqrt() * 0.5;
        est.update_gated(t, &[y(t) + nz], &gate).unwrap();
    }
    let s = est.noise_level();
    assert!(s > 0.5 && s < 0.8, "σ̂ {s} for σ = 0.5");
}

/// R1 and R6: `δ_i = Â_i[ẋ_i; 0] − ĉz_i ẏ_i = G'_i Δθ` (exact, random scenes), `δ_i = −Ẇ_iΔθ`
/// (finite difference of the projection error along the motion at frozen θ̂), and block i of
/// `Q̂q̇ − ẑ_r` equals `ĥ_i + δ_i`.
#[test]
fn velocity_prediction_error_is_the_bracket_regressor_times_dtheta() {
    let mut rng = Rng(105);
    for _ in 0..500 {
        let k = rng.int(1, 4);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let dth = s.theta_hat - s.theta;
        let mut z_r = vec![0.0; 2 * k];
        for i in 0..k {
            let xdot = s.jac[i] * s.qdot;
            let d =
                velocity_prediction_error(&s.theta_hat, s.m34, &s.x[i], &xdot, &s.y[i], &s.ydot[i]);
            let g = bracket_regressor(&xdot, &s.x[i], &s.y[i], &s.ydot[i]);
            let gd = g * dth;
            assert!((d - gd).norm() <= 1e-9 * (1.0 + d.norm()), "{d} vs {gd}");
            // −Ẇ Δθ by a central difference along x(t) = x + t ẋ, y(t) its true projection.
            let h = 1e-6;
            let e_at = |t: f64| {
                let x = s.x[i] + xdot * t;
                let y = project(&s.theta, s.m34, &x).unwrap();
                regressor_w(&x, &y) * dth
            };
            let wdot = (e_at(h) - e_at(-h)) / (2.0 * h);
            assert!(
                (d + wdot).norm() <= 1e-4 * (1.0 + d.norm()),
                "{d} vs {}",
                -wdot
            );
            let cz = depth(&s.theta_hat, s.m34, &s.x[i]);
            let ydr = reference_image_velocity(&s.yd_dot[i], &image_error(&s.y[i], &s.y_d[i]), 2.0);
            z_r[2 * i] = cz * ydr[0];
            z_r[2 * i + 1] = cz * ydr[1];
            let qq = point_image_jacobian(&s.theta_hat, s.m34, &s.y[i], &s.jac[i]) * s.qdot;
            let hh = (s.ydot[i] - ydr) * cz;
            let lhs = qq - Vector2::new(z_r[2 * i], z_r[2 * i + 1]);
            assert!((lhs - hh - d).norm() <= 1e-9 * (1.0 + lhs.norm()));
        }
    }
}

/// WL-E14: V of eq. (38) has no image-error term. A state on the sliding surface with exact
/// estimates (`s_q = 0`, `Δθ = 0`, `Δφ = 0`) has `V = 0` whatever the image error: the nominal
/// reference `q̇_r = Q⁺ c_z(ẏ_d − λΔy)` is defined for any Δy (here 100 px), so "bounded V ⇒
/// bounded image errors" does not follow from (38); the image error is bounded only through
/// `ĥ` (R6: `s_y = Δẏ + λΔy` is a stable filter of Δy).
#[test]
fn v38_has_no_image_error_term() {
    let mut rng = Rng(106);
    let s = random_scene(&mut rng, 1, 3, 0.0);
    let mut r = NominalReferences::new();
    let far = [s.y[0] + Vector2::new(100.0, 0.0)];
    let inp = StepInput {
        x: &s.x,
        jacobians: &s.jac,
        y: &s.y,
        y_dot: &s.ydot,
        qdot: &s.qdot.as_slice()[..3],
        y_d: &far,
        yd_dot: &s.yd_dot,
        qdot_null: None,
    };
    nominal_references(
        &s.theta,
        s.m34,
        2.0,
        &inp,
        s.dims,
        &PinvConfig::default(),
        &mut r,
    )
    .unwrap();
    // Move q̇ onto q̇_r: s_q = 0 exactly; the image error stays 100 px.
    let qdot = r.qdot_r;
    let inp = StepInput {
        qdot: &qdot.as_slice()[..3],
        ..inp
    };
    nominal_references(
        &s.theta,
        s.m34,
        2.0,
        &inp,
        s.dims,
        &PinvConfig::default(),
        &mut r,
    )
    .unwrap();
    assert!(r.s_q.norm() < 1e-9 * (1.0 + qdot.norm()));
    assert!((r.dy[0].norm() - 100.0).abs() < 1e-9);
    let h = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let v = lyapunov_v(
        &h,
        &r.s_q.as_slice()[..3],
        &Theta::zeros(),
        &Theta::repeat(1.0),
        &[0.0],
        &[1.0],
    )
    .unwrap();
    assert!(v < 1e-15, "{v}");
}

/// R9: one frame of the information filter, random cameras, points, noise and forgetting:
/// `2V⁺ = Δθᵀ(λR + εΓ)Δθ − q + ‖n‖²` exactly (`V = ½ΔθᵀMΔθ`, `e = WΔθ + n`,
/// `n_i = c_z,i ν_i`), so an accepted update (`q > Σdᵢ² ≥ ‖n‖²`) never raises V; a frame inside
/// the dead zone changes nothing; and the M-metric projection onto the depth half-spaces is
/// non-expansive towards a θ in them.
#[test]
fn information_filter_update_lowers_v_in_its_own_metric() {
    let mut rng = Rng(109);
    let (mut accepted, mut skipped) = (0, 0);
    for _ in 0..300 {
        let k = rng.int(1, 4);
        let s = random_scene(&mut rng, k, 4, 0.3);
        let gamma = random_gamma(&mut rng);
        let p = RobustParams {
            memory_s: rng.uniform(0.5, 20.0),
            prior_frames: 10f64.powf(rng.uniform(-1.0, 3.0)),
            offset_prior_ratio: 10f64.powf(rng.uniform(-3.0, 0.0)),
            ..RobustParams::default()
        };
        let mut f = InformationFilter::new();
        let mut th = s.theta_hat;
        for frame in 0..12 {
            let x: Vec<Vector3<f64>> = (0..k).map(|_| rng.vec3(0.5)).collect();
            if x.iter()
                .any(|xi| depth(&s.theta, s.m34, xi) <= 0.05 * s.m34)
            {
                continue;
            }
            let sigma = if frame % 3 == 0 {
                0.0
            } else {
                rng.uniform(0.0, 2.0)
            };
            let mut n2 = 0.0;
            let y: Vec<Vector2<f64>> = x
                .iter()
                .map(|xi| {
                    let cz = depth(&s.theta, s.m34, xi);
                    let pu =
                        s.theta[0] * xi[0] + s.theta[1] * xi[1] + s.theta[2] * xi[2] + s.theta[3];
                    let pv =
                        s.theta[4] * xi[0] + s.theta[5] * xi[1] + s.theta[6] * xi[2] + s.theta[7];
                    let nu = Vector2::new(rng.uniform(-1.0, 1.0), rng.uniform(-1.0, 1.0)) * sigma;
                    n2 += (nu * cz).norm_squared();
                    Vector2::new(pu / cz, pv / cz) + nu
                })
                .collect();
            f.since = rng.uniform(0.001, 0.1);
            let lam = (-f.since / p.memory_s).exp();
            let r_old = f.r_mat;
            let dth = th - s.theta;
            // The metric before the frame (the first frame fixes ε; V is then measured in εΓ).
            let first = f.eps == 0.0;
            // A dead zone that covers the noise (or, for one frame in four, that does not).
            let e2_now: f64 = x
                .iter()
                .zip(y.iter())
                .map(|(xi, yi)| projection_error(&th, s.m34, xi, yi).norm_squared())
                .sum();
            let d2 = match frame % 4 {
                3 => 2.0 * e2_now + 1.0, // q ≤ ‖e‖²: inside the dead zone
                2 => 0.0,
                _ => n2 * rng.uniform(1.0, 3.0),
            };
            let res = f.update(&th, s.m34, &x, &y, d2, &gamma, &p);
            // The prior εΓ' (R9a): Γ with the offset entries scaled, times ε.
            let gp = prior_metric(&gamma, &p);
            for j in 0..N_THETA {
                assert!((f.prior[j] - f.eps * gp[j]).abs() <= 1e-12 * f.prior[j].abs());
            }
            assert_eq!(gp[3], gamma[3] * p.offset_prior_ratio);
            assert_eq!(gp[7], gamma[7] * p.offset_prior_ratio);
            assert_eq!(gp[0], gamma[0]);
            let mut lam_m = r_old * lam;
            for j in 0..N_THETA {
                lam_m[(j, j)] += f.prior[j];
            }
            let v_before = if first {
                0.5 * gnorm2(&dth, &gp) * f.eps
            } else {
                let mut m = r_old;
                for j in 0..N_THETA {
                    m[(j, j)] += f.prior[j];
                }
                0.5 * dth.dot(&(m * dth))
            };
            match res {
                Some(next) => {
                    accepted += 1;
                    // q from the stacked data at M⁺.
                    let mut g = Theta::zeros();
                    let mut e2 = 0.0;
                    for (xi, yi) in x.iter().zip(y.iter()) {
                        let w = regressor_w(xi, yi);
                        let e = projection_error(&th, s.m34, xi, yi);
                        g += w.transpose() * e;
                        e2 += e.norm_squared();
                    }
                    let q = e2 - g.dot(&f.solve(&g).unwrap());
                    let v_after = f.metric(&(next - s.theta)).unwrap();
                    let predicted = 0.5 * (dth.dot(&(lam_m * dth)) - q + n2);
                    let scale = v_before.abs() + n2 + e2;
                    assert!(
                        (v_after - predicted).abs() <= 1e-7 * scale,
                        "2V+ identity: {v_after} vs {predicted} (scale {scale})"
                    );
                    assert!(q > d2);
                    assert!(v_after <= v_before + 1e-9 * scale, "{v_after} > {v_before}");
                    th = next;
                }
                None => {
                    skipped += 1;
                    assert_eq!(
                        f.r_mat, r_old,
                        "a skipped frame must not change the information"
                    );
                }
            }
        }
        // Projection in the metric M onto the depth half-spaces of the true camera's points.
        if f.eps > 0.0 {
            let x: Vec<Vector3<f64>> = (0..k).map(|_| rng.vec3(0.5)).collect();
            let z_min = x
                .iter()
                .map(|xi| depth(&s.theta, s.m34, xi))
                .fold(f64::INFINITY, f64::min)
                * rng.uniform(0.2, 1.0);
            let mut z = s.theta;
            for j in 8..N_THETA {
                z[j] -= rng.uniform(0.0, 3.0) * s.theta.amax() / 1000.0;
            }
            let mut pz = z;
            f.project(&mut pz, &x, s.m34, z_min);
            let before = f.metric(&(z - s.theta)).unwrap();
            let after = f.metric(&(pz - s.theta)).unwrap();
            assert!(
                after <= before * (1.0 + 1e-9) + 1e-300,
                "projection expanded: {after} > {before}"
            );
        }
    }
    assert!(
        accepted > 500 && skipped > 100,
        "accepted {accepted}, skipped {skipped}"
    );
}

/// R9a: when the initial estimate is wrong only in its image offset (m14, m24) and the point
/// has not moved yet (one position, the start of every run), the offset prior lets the filter
/// explain the projection error by the offset parameters: the interaction-matrix parameters
/// (the other nine) move less than a tenth of what they move under the plain Γ prior
/// (ratio 1; with the regressor-scaled Γ each row spreads its correction over its parameters
/// in proportion to `1/Γ'_j`, about 5 of 105 shares with the ratio 0.01 against 5 of 6
/// without), and the offset error is removed to a tenth while the plain prior leaves most of
/// it (the correction went into turning the Jacobian instead).
#[test]
fn offset_prior_explains_an_image_offset_by_the_offset_parameters() {
    let mut rng = Rng(311);
    for _ in 0..50 {
        let s = random_scene(&mut rng, 1, 4, 0.0);
        let x = loop {
            let x = rng.vec3(0.5);
            if depth(&s.theta, s.m34, &x) > 0.3 * s.m34 {
                break x;
            }
        };
        let cz = depth(&s.theta, s.m34, &x);
        let pu = s.theta[0] * x[0] + s.theta[1] * x[1] + s.theta[2] * x[2] + s.theta[3];
        let pv = s.theta[4] * x[0] + s.theta[5] * x[1] + s.theta[6] * x[2] + s.theta[7];
        let y = Vector2::new(pu / cz, pv / cz);
        let mut th0 = s.theta;
        th0[3] += cz * rng.uniform(-80.0, 80.0);
        th0[7] += cz * rng.uniform(-80.0, 80.0);
        // Γ as the scenarios scale it: each parameter by its regressor column at the start.
        let w = regressor_w(&x, &y);
        let gamma = Theta::from_fn(|j, _| (w[(0, j)].powi(2) + w[(1, j)].powi(2)).max(1e-6));
        let run = |ratio: f64| {
            let p = RobustParams {
                prior_frames: 10.0,
                offset_prior_ratio: ratio,
                ..RobustParams::default()
            };
            let mut f = InformationFilter::new();
            let mut th = th0;
            for _ in 0..30 {
                f.since = 1.0 / 120.0;
                if let Some(t) = f.update(&th, s.m34, &[x], &[y], 0.0, &gamma, &p) {
                    th = t;
                }
            }
            let mut jac = 0.0;
            for j in (0..N_THETA).filter(|j| *j != 3 && *j != 7) {
                jac += (th[j] - th0[j]).powi(2);
            }
            let off = ((th[3] - s.theta[3]).powi(2) + (th[7] - s.theta[7]).powi(2)).sqrt();
            (jac.sqrt(), off)
        };
        let off0 = ((th0[3] - s.theta[3]).powi(2) + (th0[7] - s.theta[7]).powi(2)).sqrt();
        let (jac_plain, off_plain) = run(1.0);
        let (jac_off, off_off) = run(0.01);
        assert!(
            jac_off < 0.1 * jac_plain,
            "Jacobian parameters moved {jac_off} (offset prior) vs {jac_plain} (plain)"
        );
        assert!(off_off < 0.1 * off0, "offset left {off_off} of {off0}");
        assert!(
            off_plain > 0.3 * off0,
            "plain prior removed the offset: {off_plain} of {off0}"
        );
    }
}

/// R10: a camera-like θ (`M = K[R|t]`, p = f_u f_v > 0) and a random diagonal metric.
fn guard_case(rng: &mut Rng) -> (Theta, Theta, PotentialParams) {
    let r = nalgebra::Rotation3::from_euler_angles(
        rng.uniform(-0.5, 0.5),
        rng.uniform(-0.5, 0.5),
        rng.uniform(-3.0, 3.0),
    );
    let f = rng.uniform(300.0, 2000.0);
    let k = nalgebra::Matrix3::new(
        f,
        0.0,
        320.0,
        0.0,
        f * rng.uniform(0.9, 1.1),
        240.0,
        0.0,
        0.0,
        1.0,
    );
    let mut rt = nalgebra::Matrix3x4::zeros();
    rt.fixed_columns_mut::<3>(0).copy_from(r.matrix());
    rt.set_column(3, &Vector3::new(0.1, -0.2, rng.uniform(0.5, 2.0)));
    let theta = theta_from_m(&(k * rt));
    let gamma = Theta::from_fn(|_, _| 10f64.powf(rng.uniform(-6.0, -2.0)));
    let pp = PotentialParams::relative_to(potential::singularity_measure(&theta), 0.5).unwrap();
    (theta, gamma, pp)
}

/// R10 in `WangLiu::step` with the information filter (R9, `memory_s > 0`): a step that leaves P
/// (the same step without the guard ends outside P) is cut back into P and counted as a barrier
/// step, since the barrier was not active (`|p(θ̂)| > ε`, ∂U/∂θ̂ = 0); a step that stays in P is
/// not counted. The large step comes from the printed terms with a large K3.
#[test]
fn rls_rank_guard_cut_is_a_barrier_step() {
    let mut rng = Rng(0x0bad_cafe);
    let (mut cut, mut kept) = (0, 0);
    for trial in 0..60 {
        let s = random_scene(&mut rng, 1, 3, 0.3);
        let p0 = potential::singularity_measure(&s.theta_hat);
        let pp = PotentialParams::relative_to(p0, 0.99).unwrap();
        let floor = pp.epsilon() - pp.phi();
        let in_p = |t: &Theta| {
            let p = potential::singularity_measure(t);
            p * p0.signum() > 0.0 && p.abs() >= floor
        };
        let model = WangLiuModel {
            dims: s.dims,
            m34: s.m34,
            gains: WangLiuGains {
                lambda: 2.0,
                k1: JointVector::repeat(5.0),
                k2: 0.0,
                k3: 10f64.powi(trial % 6),
                gamma: Theta::repeat(1.0),
                b1: Vector2::zeros(),
                b2: Theta::zeros(),
            },
            potential: pp,
            pinv: PinvConfig::default(),
            qddot_r_tau: 0.0,
            law: AdaptiveLaw::Robust,
        };
        let qd = s.qdot.as_slice()[..3].to_vec();
        let inp = StepInput {
            x: &s.x,
            jacobians: &s.jac,
            y: &s.y,
            y_dot: &s.ydot,
            qdot: &qd,
            y_d: &s.y_d,
            yd_dot: &s.yd_dot,
            qdot_null: None,
        };
        let run = |guard: bool| {
            let mut c = WangLiu::new(model, s.theta_hat).unwrap();
            c.set_robust(RobustParams {
                printed_terms: true,
                rank_guard: guard,
                ..RobustParams::default()
            })
            .unwrap();
            c.step(&inp, 1e-2).unwrap();
            (*c.theta_hat(), *c.events())
        };
        let (th_free, ev_free) = run(false);
        let (th_guard, ev_guard) = run(true);
        if ev_guard.regularised_steps > 0 {
            continue;
        }
        assert_eq!(ev_free.barrier_steps, 0);
        assert!(
            in_p(&th_guard),
            "trial {trial}: the guarded estimate left P"
        );
        if in_p(&th_free) {
            assert_eq!(th_guard, th_free);
            assert_eq!(ev_guard.barrier_steps, 0, "trial {trial}");
            kept += 1;
        } else {
            assert_eq!(ev_guard.barrier_steps, 1, "trial {trial}");
            cut += 1;
        }
    }
    assert!(cut >= 5 && kept >= 5, "cut {cut} kept {kept}");
}

/// R10: a step that stays in P passes unchanged; from outside P the guard does not act; a step
/// that crosses p = 0 ends in P (sign kept, |p| ≥ ε − φ), and for a truth beyond the tangent
/// plane the guarded point's V_θ = ½‖θ − θ*‖²_Γ is at most the larger of its two ends.
#[test]
fn rank_guard_keeps_the_estimate_in_p_without_raising_v() {
    let mut rng = Rng(0x5eed_0011);
    let mut cut_steps = 0;
    for _ in 0..300 {
        let (old, gamma, pp) = guard_case(&mut rng);
        let p_old = potential::singularity_measure(&old);
        let floor = pp.epsilon() - pp.phi();
        let n_inv = |a: &Theta| Some(a.component_div(&gamma));
        // Inside: a small step is returned unchanged.
        let small = old + Theta::from_fn(|_, _| rng.uniform(-1e-6, 1e-6)).component_mul(&old);
        assert_eq!(rank_guard(&old, &small, &pp, 1.0, n_inv), (small, false));
        // A step that scales the first row of M̂ by −c (so p by −c): cut, and the result is
        // in P.
        let mut new = old;
        let c = rng.uniform(0.2, 2.0);
        for j in 0..3 {
            new[j] = -c * old[j];
        }
        new[5] *= rng.uniform(0.5, 1.5);
        let (g, cut) = rank_guard(&old, &new, &pp, 1.0, n_inv);
        assert!(cut);
        let pg = potential::singularity_measure(&g);
        assert!(
            pg > 0.0 && pg >= floor * (1.0 - 1e-12),
            "p {pg} floor {floor} p_old {p_old}"
        );
        // From outside P (θ_old below the floor) the guard passes the step.
        let mut low = old;
        low[0] *= 0.1;
        low[1] *= 0.1;
        low[2] *= 0.1;
        assert_eq!(rank_guard(&low, &new, &pp, 1.0, n_inv), (new, false));
        // The truth: a larger |p| beyond the tangent plane at θ_old.
        let a = potential::singularity_measure_gradient(&old);
        let mut star = old * rng.uniform(1.0, 1.3);
        star[3] = old[3];
        star[7] = old[7];
        if a.dot(&(star - old)) < 0.0 {
            continue;
        }
        let v = |t: &Theta| 0.5 * (t - star).component_mul(&gamma).dot(&(t - star));
        assert!(
            v(&g) <= v(&old).max(v(&new)) * (1.0 + 1e-12),
            "V {} > max({}, {})",
            v(&g),
            v(&old),
            v(&new)
        );
        cut_steps += 1;
    }
    assert!(cut_steps > 100, "{cut_steps}");
}

/// `barrier_ratio`: ε = r|p_ref|, φ = ε/4; r outside (0, 1) is refused.
#[test]
fn barrier_ratio_sets_epsilon_relative_to_the_reference() {
    for (p, r) in [(2.0e6, 0.5), (-3.0, 0.9), (7.0, 0.05)] {
        let pp = PotentialParams::relative_to(p, r).unwrap();
        assert!((pp.epsilon() - r * f64::abs(p)).abs() <= 1e-12 * f64::abs(p));
        assert!((pp.phi() - 0.25 * pp.epsilon()).abs() <= 1e-12 * f64::abs(p));
    }
    for r in [0.0, 1.0, -0.5, f64::NAN] {
        assert!(PotentialParams::relative_to(1.0, r).is_err());
    }
}

/// R9, the skipped solve of `WangLiu::step_robust`: with every term of the braces zero (the
/// potential inactive, no printed terms), eq. (32)'s rate is `−0` in every entry, the braces
/// `−θ̂̇ ⊙ Γ` are `+0`, and the filter's `−M⁻¹·braces` is again `−0` in every entry, bit for bit,
/// so skipping the solve changes nothing. Random filters (scenes, Γ, forgetting, priors) after
/// 1–6 frames, and random `‖s_q‖²`, B2.
#[test]
fn zero_braces_skip_the_filter_solve_bit_for_bit() {
    let mut rng = Rng(113);
    let mut checked = 0;
    for _ in 0..200 {
        let k = rng.int(1, 4);
        let s = random_scene(&mut rng, k, 4, 0.3);
        let gamma = random_gamma(&mut rng);
        let p = RobustParams {
            memory_s: rng.uniform(0.5, 20.0),
            prior_frames: 10f64.powf(rng.uniform(-1.0, 3.0)),
            offset_prior_ratio: 10f64.powf(rng.uniform(-3.0, 0.0)),
            ..RobustParams::default()
        };
        let mut f = InformationFilter::new();
        let mut th = s.theta_hat;
        for _ in 0..rng.int(1, 6) {
            let x: Vec<Vector3<f64>> = (0..k).map(|_| rng.vec3(0.5)).collect();
            if x.iter()
                .any(|xi| depth(&s.theta, s.m34, xi) <= 0.05 * s.m34)
            {
                continue;
            }
            let y: Vec<Vector2<f64>> = x
                .iter()
                .map(|xi| {
                    let cz = depth(&s.theta, s.m34, xi);
                    let pu =
                        s.theta[0] * xi[0] + s.theta[1] * xi[1] + s.theta[2] * xi[2] + s.theta[3];
                    let pv =
                        s.theta[4] * xi[0] + s.theta[5] * xi[1] + s.theta[6] * xi[2] + s.theta[7];
                    Vector2::new(pu / cz, pv / cz)
                })
                .collect();
            f.since = rng.uniform(0.001, 0.1);
            if let Some(t) = f.update(&th, s.m34, &x, &y, 0.0, &gamma, &p) {
                th = t;
            }
        }
        let b2 = Theta::from_fn(|_, _| rng.uniform(0.0, 2.0));
        let z = Theta::zeros();
        let rate = adaptive_rate(&gamma, &b2, &z, &z, &z, rng.uniform(0.0, 5.0), &z);
        assert!(rate.iter().all(|v| v.to_bits() == (-0.0f64).to_bits()));
        let braces = rate.component_mul(&gamma) * -1.0;
        assert!(braces.iter().all(|v| v.to_bits() == 0));
        if let Some(r) = f.solve(&braces) {
            let solved = -r;
            for j in 0..N_THETA {
                assert_eq!(solved[j].to_bits(), rate[j].to_bits());
            }
            checked += 1;
        }
    }
    assert!(checked > 150, "{checked}");
}

/// R9: [`controller::frame_information`] (the products of W's non-zero entries only) is the
/// dense `Σ WᵀW`, `Σ Wᵀe`, `Σ ‖e‖²` of the regressor of eq. (31) and the projection error of
/// eq. (28), bit for bit, on random frames (1–8 points, some coordinates exactly zero or of
/// either sign, image points of either sign).
#[test]
fn frame_information_is_the_dense_products() {
    let mut rng = Rng(0x01f0_f7a3e);
    for trial in 0..3000 {
        let k = rng.int(1, K_MAX);
        let th = Theta::from_fn(|_, _| rng.uniform(-3.0, 3.0));
        let m34 = rng.uniform(-2.0, 2.0);
        let coord = |rng: &mut Rng, scale: f64| match rng.int(0, 9) {
            0 => 0.0,
            1 => -0.0,
            _ => rng.uniform(-scale, scale),
        };
        let x: Vec<Vector3<f64>> = (0..k)
            .map(|_| {
                Vector3::new(
                    coord(&mut rng, 2.0),
                    coord(&mut rng, 2.0),
                    coord(&mut rng, 2.0),
                )
            })
            .collect();
        let y: Vec<Vector2<f64>> = (0..k)
            .map(|_| Vector2::new(coord(&mut rng, 500.0), coord(&mut rng, 500.0)))
            .collect();
        let mut info = nalgebra::SMatrix::<f64, N_THETA, N_THETA>::zeros();
        let mut g = Theta::zeros();
        let mut e2 = 0.0;
        for (xi, yi) in x.iter().zip(y.iter()) {
            let w = regressor_w(xi, yi);
            let e = projection_error(&th, m34, xi, yi);
            info += w.transpose() * w;
            g += w.transpose() * e;
            e2 += e.norm_squared();
        }
        let (fi, fg, fe2) = controller::frame_information(&th, m34, &x, &y);
        for (a, b) in info.iter().zip(fi.iter()) {
            assert_eq!(
                a.to_bits(),
                b.to_bits(),
                "trial {trial}: info {a:e} vs {b:e}"
            );
        }
        for (a, b) in g.iter().zip(fg.iter()) {
            assert_eq!(a.to_bits(), b.to_bits(), "trial {trial}: g {a:e} vs {b:e}");
        }
        assert_eq!(e2.to_bits(), fe2.to_bits(), "trial {trial}");
    }
}

/// The robust step writes only the used block of its own `Q̂` (`combined_matrix_q_block`):
/// after every step of a run on random scenes (k ∈ 1..8, n ∈ 1..7, steps with different θ̂),
/// `q_hat()` is bit for bit `combined_matrix_q` of the step's θ̂ and inputs, the zeros outside
/// the 2k×n block included.
#[test]
fn robust_step_q_hat_is_the_cleared_combined_matrix() {
    let mut rng = Rng(0x0b10_c4ed);
    for _ in 0..200 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let model = WangLiuModel {
            dims: s.dims,
            m34: s.m34,
            gains: WangLiuGains {
                lambda: 2.0,
                k1: JointVector::repeat(5.0),
                k2: 0.0,
                k3: 1e-4,
                gamma: random_gamma(&mut rng),
                b1: Vector2::new(1.0, 1.0),
                b2: Theta::zeros(),
            },
            potential: PotentialParams::relative_to(
                potential::singularity_measure(&s.theta_hat),
                0.5,
            )
            .unwrap(),
            pinv: PinvConfig::default(),
            qddot_r_tau: 0.0,
            law: AdaptiveLaw::Robust,
        };
        let mut c = WangLiu::new(model, s.theta_hat).unwrap();
        let qd = s.qdot.as_slice()[..n].to_vec();
        let inp = StepInput {
            x: &s.x,
            jacobians: &s.jac,
            y: &s.y,
            y_dot: &s.ydot,
            qdot: &qd,
            y_d: &s.y_d,
            yd_dot: &s.yd_dot,
            qdot_null: None,
        };
        for _ in 0..5 {
            let th = *c.theta_hat();
            c.note_new_frame();
            c.step(&inp, 1e-2).unwrap();
            let mut want = QMatrix::repeat(f64::NAN);
            combined_matrix_q(&th, s.m34, &s.y, &s.jac, s.dims, &mut want).unwrap();
            if c.events().regularised_steps > 0 && c.q_hat().iter().all(|v| *v == 0.0) {
                continue; // the zero-Q̂ fallback
            }
            for (a, b) in want.iter().zip(c.q_hat().iter()) {
                assert_eq!(a.to_bits(), b.to_bits(), "{a:e} vs {b:e}");
            }
        }
    }
}

/// The controller estimates the smoother trackers' velocities only when
/// [`WangLiu::uses_adaptation_velocity`]: whenever it is false, setting any adaptation velocity
/// before each step changes nothing, bit for bit (θ̂, θ̂̇, q̇_r, s_q, τ_img), for every law and
/// robust setting (b3 = 0, the information filter on or off); when it is true the term is read.
#[test]
fn adaptation_velocity_is_read_only_when_used() {
    let mut rng = Rng(0x0ada_97e1);
    let mut used_and_changed = 0;
    for trial in 0..240 {
        let k = rng.int(1, 4);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let law = [
            AdaptiveLaw::Robust,
            AdaptiveLaw::Implementable,
            AdaptiveLaw::Printed,
        ][trial % 3];
        let model = WangLiuModel {
            dims: s.dims,
            m34: s.m34,
            gains: WangLiuGains {
                lambda: 2.0,
                k1: JointVector::repeat(5.0),
                k2: 0.0,
                k3: 1e-4,
                gamma: random_gamma(&mut rng),
                b1: Vector2::new(1.0, 1.0),
                b2: Theta::zeros(),
            },
            potential: PotentialParams::relative_to(
                potential::singularity_measure(&s.theta_hat),
                0.5,
            )
            .unwrap(),
            pinv: PinvConfig {
                singular_tol: 0.0,
                ..PinvConfig::default()
            },
            qddot_r_tau: 0.0,
            law,
        };
        let b3 = if (trial / 3) % 2 == 0 { 0.0 } else { 0.5 };
        let memory_s = if (trial / 6) % 2 == 0 { 0.0 } else { 10.0 };
        let mut a = WangLiu::new(model, s.theta_hat).unwrap();
        a.set_robust(RobustParams {
            b3,
            memory_s,
            ..RobustParams::default()
        })
        .unwrap();
        let mut b = a.clone();
        let qd = s.qdot.as_slice()[..n].to_vec();
        let inp = StepInput {
            x: &s.x,
            jacobians: &s.jac,
            y: &s.y,
            y_dot: &s.ydot,
            qdot: &qd,
            y_d: &s.y_d,
            yd_dot: &s.yd_dot,
            qdot_null: None,
        };
        let used = a.uses_adaptation_velocity();
        assert_eq!(
            used,
            law == AdaptiveLaw::Robust && b3 > 0.0 && memory_s == 0.0
        );
        let mut same = true;
        for _ in 0..4 {
            let v: Vec<Vector2<f64>> = (0..k)
                .map(|_| Vector2::new(rng.uniform(-50.0, 50.0), rng.uniform(-50.0, 50.0)))
                .collect();
            b.set_adaptation_velocity(&v);
            a.note_new_frame();
            b.note_new_frame();
            let (ra, rb) = (a.step(&inp, 1e-2), b.step(&inp, 1e-2));
            assert_eq!(ra.is_ok(), rb.is_ok());
            let bits = |c: &WangLiu| {
                let mut v: Vec<u64> = c.theta_hat().iter().map(|x| x.to_bits()).collect();
                v.extend(c.theta_rate().iter().map(|x| x.to_bits()));
                v.extend(c.qdot_r().iter().map(|x| x.to_bits()));
                v.extend(c.s_q().iter().map(|x| x.to_bits()));
                v.extend(c.image_torque().iter().map(|x| x.to_bits()));
                v
            };
            same &= bits(&a) == bits(&b);
        }
        if used {
            used_and_changed += usize::from(!same);
        } else {
            assert!(
                same,
                "trial {trial}: an unused adaptation velocity changed the step"
            );
        }
    }
    assert!(used_and_changed > 10, "{used_and_changed}");
}
