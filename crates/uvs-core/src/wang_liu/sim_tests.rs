//! Closed-loop sanity tests of the Wang & Liu controller, entirely in Rust and independent of
//! the dynamics module: spatial arms with analytic Jacobians seen by a true pinhole camera.
#![allow(clippy::needless_range_loop, clippy::manual_memcpy)]

use nalgebra::{Matrix3, Matrix3x4, Rotation3, Unit, Vector2, Vector3};

use super::kernels::*;
use super::potential::singularity_measure;
use super::*;

/// A serial arm of revolute joints: joint j sits at offset `d[j]` (in the previous frame) and
/// turns about `axis[j]` (local). Feature points are fixed in the last frame.
struct Arm {
    d: Vec<Vector3<f64>>,
    axis: Vec<Vector3<f64>>,
    tool: Vec<Vector3<f64>>,
}

impl Arm {
    fn n(&self) -> usize {
        self.d.len()
    }
    /// Positions of the feature points and their analytic 3×n Jacobians `z_j × (x − o_j)`.
    fn points(&self, q: &[f64]) -> (Vec<Vector3<f64>>, Vec<PointJacobian>) {
        let mut r = Matrix3::identity();
        let mut p = Vector3::zeros();
        let mut o = vec![];
        let mut z = vec![];
        for j in 0..self.n() {
            p += r * self.d[j];
            let zj = r * self.axis[j];
            o.push(p);
            z.push(zj);
            r *= Rotation3::from_axis_angle(&Unit::new_normalize(self.axis[j]), q[j]).into_inner();
        }
        let x: Vec<_> = self.tool.iter().map(|t| p + r * t).collect();
        let jac = x
            .iter()
            .map(|xi| {
                let mut jm = PointJacobian::zeros();
                for j in 0..self.n() {
                    jm.set_column(j, &z[j].cross(&(xi - o[j])));
                }
                jm
            })
            .collect();
        (x, jac)
    }
}

/// The seed's intrinsics (a_u, a_v, u0, v0) = (1806, 1812, 282, 249); the camera looks along
/// the base +y axis (as the seed's T̂), slightly tilted, placed so that base point `p0` is seen
/// at pixel `target` from depth `dist`. Returned normalised to `m34`.
fn camera(p0: &Vector3<f64>, target: Vector2<f64>, dist: f64, m34: f64) -> Theta {
    let k = Matrix3::new(1806.0, 0.0, 282.0, 0.0, 1812.0, 249.0, 0.0, 0.0, 1.0);
    let base = Matrix3::new(1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0);
    let r = Rotation3::from_euler_angles(0.05, -0.08, 0.03).into_inner() * base;
    let pc = Vector3::new(
        dist * (target[0] - 282.0) / 1806.0,
        dist * (target[1] - 249.0) / 1812.0,
        dist,
    );
    let c = p0 - r.transpose() * pc;
    let t = -r * c;
    let mut m = Matrix3x4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(k * r));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(k * t));
    theta_from_m(&normalize_m(&m, m34).unwrap())
}

/// θ̂(0): every entry 35 % off (alternating signs), so ‖Δθ‖/‖θ‖ = 0.35.
fn perturbed(theta: &Theta, rel: f64) -> Theta {
    Theta::from_fn(|j, _| theta[j] * (1.0 + if j % 2 == 0 { rel } else { -rel }))
}

/// Γ preconditioned by the regressor scales (see [`gamma_from_regressor_scale`]).
fn gamma_for(x: &[Vector3<f64>], y: &[Vector2<f64>], kappa: f64) -> Theta {
    gamma_from_regressor_scale(x, y, kappa).unwrap()
}

fn normalised_m(theta: &Theta, m34: f64) -> Matrix3x4<f64> {
    let m = m_from_theta(theta, m34);
    m / m.norm()
}

/// k = 1 point, n = 3 joints (2k < n: the right inverse, as in the seed's experiment); the
/// plant is a double integrator `q̈ = τ` (H = I, so `Fφ̂ = q̈_r` exactly) driven by the composed
/// torque (34); the camera runs at 120 Hz with 13 ms latency and ẏ comes from the estimator.
#[test]
fn closed_loop_tracks_the_seed_circle_with_one_point() {
    let arm = Arm {
        d: vec![
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, 0.3),
            Vector3::new(0.0, 0.0, 0.4),
        ],
        axis: vec![Vector3::z(), Vector3::x(), Vector3::x()],
        tool: vec![Vector3::new(0.0, 0.0, 0.35)],
    };
    let mut q = vec![0.1, -0.6, -1.0];
    let mut qd = [0.0; 3];
    let (x0, _) = arm.points(&q);
    let m34 = 1.0;
    // y_d(0) = (265, 130); the arm starts ~25 px away.
    let theta = camera(&x0[0], Vector2::new(280.0, 150.0), 1.2, m34);
    let theta0 = perturbed(&theta, 0.35);
    assert!((theta0 - theta).norm() / theta.norm() >= 0.3);
    let dims = Dims::new(1, 3).unwrap();
    let model = WangLiuModel {
        dims,
        m34,
        gains: WangLiuGains {
            lambda: 5.0,
            k1: JointVector::repeat(20.0),
            k2: 1e-6,
            k3: 1e-5,
            gamma: gamma_for(&x0, &[project(&theta, m34, &x0[0]).unwrap()], 3e6),
            b1: Vector2::new(1e-6, 1e-6),
            b2: Theta::repeat(1e-9),
        },
        potential: PotentialParams::relative_to(singularity_measure(&theta0), 0.5).unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.005,
        law: AdaptiveLaw::Implementable,
    };
    let mut ctl = WangLiu::new(model, theta0).unwrap();
    let mut est = ImageVelocityEstimator::new(AlphaBetaConfig::default(), 1).unwrap();
    let dt = 1e-3;
    let period = 1.0 / 120.0;
    let latency = 0.013;
    let mut next_capture = 0.0;
    let mut pending: Vec<(f64, f64, Vector2<f64>)> = vec![];
    let yd = |t: f64| {
        Vector2::new(
            60.0 * (0.2 * t).sin() + 265.0,
            -60.0 * (0.2 * t).cos() + 190.0,
        )
    };
    let yd_dot = |t: f64| Vector2::new(12.0 * (0.2 * t).cos(), 12.0 * (0.2 * t).sin());
    let t_end = 90.0;
    let steps = (t_end / dt) as usize;
    let (mut ye, mut ve) = ([Vector2::zeros()], [Vector2::zeros()]);
    let mut e0 = None;
    let mut max_err_late: f64 = 0.0;
    let mut max_e_late: f64 = 0.0;
    let mut err_start = 0.0;
    let mut v0 = None;
    let mut v_end = 0.0;
    let mut v_prev = f64::INFINITY;
    for step in 0..steps {
        let t = step as f64 * dt;
        let (x, jac) = arm.points(&q);
        if t + 1e-12 >= next_capture {
            pending.push((t + latency, t, project(&theta, m34, &x[0]).unwrap()));
            next_capture += period;
        }
        while let Some(&(arr, cap, y)) = pending.first() {
            if arr > t + 1e-12 {
                break;
            }
            est.update(cap, &[y]).unwrap();
            pending.remove(0);
        }
        if t < 0.05 {
            continue; // let the estimator collect three frames with the arm at rest
        }
        est.estimate(t, &mut ye, &mut ve).unwrap();
        let inp = StepInput {
            x: &x,
            jacobians: &jac,
            y: &ye,
            y_dot: &ve,
            qdot: &qd,
            y_d: &[yd(t)],
            yd_dot: &[yd_dot(t)],
            qdot_null: None,
        };
        ctl.step(&inp, dt).unwrap();
        // H = I, C = 0, g = 0: F(q, q̇, q̇_r, q̈_r) φ = q̈_r.
        let mut tau = [0.0; 3];
        ctl.torque(ctl.qddot_r(), &mut tau).unwrap();
        let y_true = project(&theta, m34, &x[0]).unwrap();
        let err = (y_true - yd(t)).norm();
        let e = ctl.projection_errors()[0].norm();
        // V of eq. (38) with H = I and Δφ = 0.
        let v = lyapunov_v(
            &[1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            ctl.s_q(),
            &(ctl.theta_hat() - theta),
            &model.gains.gamma,
            &[],
            &[],
        )
        .unwrap();
        if e0.is_none() {
            e0 = Some(e);
            err_start = err;
            v0 = Some(v);
        }
        if t > t_end - 30.0 {
            max_err_late = max_err_late.max(err);
            max_e_late = max_e_late.max(e);
        }
        v_end = v;
        if step % 5000 == 0 {
            // Sampled every 5 s, V of eq. (38) never grows (measured 0.137 -> 0.043).
            assert!(
                v <= v_prev * (1.0 + 1e-6),
                "V grew at t={t}: {v_prev} -> {v}"
            );
            v_prev = v;
        }
        for j in 0..3 {
            qd[j] += dt * tau[j];
            q[j] += dt * qd[j];
        }
    }
    let e0 = e0.unwrap();
    let v0 = v0.unwrap();
    eprintln!(
        "circle k=1: |dy| start {err_start:.2} px, max last 30 s {max_err_late:.4} px; |e| start {e0:.3}, max last 30 s {max_e_late:.5}; V {v0:.4e} -> {v_end:.4e}; theta rel err {:.3} -> {:.3}",
        (theta0 - theta).norm() / theta.norm(),
        (ctl.theta_hat() - theta).norm() / theta.norm()
    );
    assert!(err_start > 20.0);
    // Measured: 24.6 px -> 0.44 px (max over the last 30 s), |e| 1251 -> 1.65 (see docs).
    assert!(max_err_late < 1.0, "image error {max_err_late}");
    assert!(
        max_e_late < 0.003 * e0,
        "projection error {max_e_late} vs {e0}"
    );
    assert!(v_end < v0);
}

/// k = 4 points, n = 4 joints (2k > n: the left inverse), kinematic plant (q̇ = q̇_r) with rich
/// realisable desired trajectories: the image errors vanish and M̂ converges to M up to scale.
#[test]
fn closed_loop_identifies_the_camera_with_four_points() {
    let arm = Arm {
        d: vec![
            Vector3::zeros(),
            Vector3::new(0.0, 0.0, 0.3),
            Vector3::new(0.0, 0.0, 0.4),
            Vector3::new(0.0, 0.0, 0.35),
        ],
        axis: vec![Vector3::z(), Vector3::x(), Vector3::x(), Vector3::y()],
        tool: vec![
            Vector3::new(0.0, 0.0, 0.05),
            Vector3::new(0.12, 0.0, 0.05),
            Vector3::new(0.0, 0.12, 0.05),
            Vector3::new(0.06, 0.06, 0.2),
        ],
    };
    let n = 4;
    let q0 = [0.1, -0.6, -1.0, 0.2];
    let qdes = |t: f64| -> ([f64; 4], [f64; 4]) {
        let amp = [0.25, 0.2, 0.25, 0.4];
        let w = [0.31, 0.47, 0.23, 0.59];
        let ph = [0.0, 1.0, 2.0, 3.0];
        let mut p = [0.0; 4];
        let mut v = [0.0; 4];
        for j in 0..4 {
            p[j] = q0[j] + amp[j] * (w[j] * t + ph[j]).sin() - amp[j] * ph[j].sin();
            v[j] = amp[j] * w[j] * (w[j] * t + ph[j]).cos();
        }
        (p, v)
    };
    let m34 = 1.0;
    let (x0, _) = arm.points(&q0);
    let theta = camera(&x0[0], Vector2::new(300.0, 200.0), 1.3, m34);
    let y0: Vec<_> = x0
        .iter()
        .map(|xi| project(&theta, m34, xi).unwrap())
        .collect();
    let theta0 = perturbed(&theta, 0.35);
    let dims = Dims::new(4, n).unwrap();
    let model = WangLiuModel {
        dims,
        m34,
        gains: WangLiuGains {
            lambda: 2.0,
            k1: JointVector::repeat(20.0),
            k2: 0.0,
            k3: 1e-3,
            gamma: gamma_for(&x0, &y0, 3e4),
            b1: Vector2::new(3e-4, 3e-4),
            b2: Theta::zeros(),
        },
        potential: PotentialParams::relative_to(singularity_measure(&theta0), 0.5).unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.005,
        law: AdaptiveLaw::Implementable,
    };
    let mut ctl = WangLiu::new(model, theta0).unwrap();
    let dt = 2e-3;
    let t_end = 120.0;
    // start 10° away on joint 2 so the image error is non-zero
    let mut q = q0.to_vec();
    q[1] += 0.05;
    let mut qd = [0.0; 4];
    let mut err_start = None;
    let mut v_prev = f64::INFINITY;
    let mut max_err_late: f64 = 0.0;
    for step in 0..(t_end / dt) as usize {
        let t = step as f64 * dt;
        let (x, jac) = arm.points(&q);
        let (pd, vd) = qdes(t);
        let (xd, jd) = arm.points(&pd);
        let mut y = [Vector2::zeros(); 4];
        let mut ydot = [Vector2::zeros(); 4];
        let mut y_d = [Vector2::zeros(); 4];
        let mut yd_dot = [Vector2::zeros(); 4];
        let mut qdv = JointVector::zeros();
        let mut vdv = JointVector::zeros();
        for j in 0..n {
            qdv[j] = qd[j];
            vdv[j] = vd[j];
        }
        for i in 0..4 {
            y[i] = project(&theta, m34, &x[i]).unwrap();
            ydot[i] =
                point_image_jacobian(&theta, m34, &y[i], &jac[i]) * qdv / depth(&theta, m34, &x[i]);
            y_d[i] = project(&theta, m34, &xd[i]).unwrap();
            yd_dot[i] = point_image_jacobian(&theta, m34, &y_d[i], &jd[i]) * vdv
                / depth(&theta, m34, &xd[i]);
        }
        let inp = StepInput {
            x: &x,
            jacobians: &jac,
            y: &y,
            y_dot: &ydot,
            qdot: &qd,
            y_d: &y_d,
            yd_dot: &yd_dot,
            qdot_null: None,
        };
        ctl.step(&inp, dt).unwrap();
        let err = (0..4).map(|i| (y[i] - y_d[i]).norm()).fold(0.0, f64::max);
        if err_start.is_none() {
            err_start = Some(err);
        }
        if t > t_end - 20.0 {
            max_err_late = max_err_late.max(err);
        }
        if step % 2500 == 0 {
            // V of eq. (38) (s_q ≈ 0 for the kinematic plant): sampled every 5 s it never grows.
            let v = lyapunov_v(
                &[],
                &[],
                &(ctl.theta_hat() - theta),
                &model.gains.gamma,
                &[],
                &[],
            )
            .unwrap();
            assert!(
                v <= v_prev * (1.0 + 1e-6),
                "V grew at t={t}: {v_prev} -> {v}"
            );
            v_prev = v;
        }
        // kinematic plant: the joints follow the nominal reference.
        for j in 0..n {
            qd[j] = ctl.qdot_r()[j];
            q[j] += dt * qd[j];
        }
    }
    let mh = normalised_m(ctl.theta_hat(), m34);
    let mt = normalised_m(&theta, m34);
    let d0 = (normalised_m(&theta0, m34) - mt).norm();
    let d1 = (mh - mt).norm().min((mh + mt).norm());
    let e_end: f64 = ctl
        .projection_errors()
        .iter()
        .map(|e| e.norm())
        .fold(0.0, f64::max);
    eprintln!(
        "4 points: |dy| start {:.2} px, max last 20 s {max_err_late:.4} px; |M^/|M^| - M/|M|| {d0:.4} -> {d1:.5}; |e| end {e_end:.5}; theta rel err {:.4}",
        err_start.unwrap(),
        (ctl.theta_hat() - theta).norm() / theta.norm()
    );
    assert!(err_start.unwrap() > 10.0);
    // Measured: 46.4 px -> 0.57 px; normalised M error 0.2365 -> 0.0374 after 120 s (0.0165
    // after 240 s: still converging, limited by the excitation; see docs).
    assert!(max_err_late < 1.0, "image error {max_err_late}");
    assert!(d1 < 0.25 * d0, "M^ did not converge: {d0} -> {d1}");
    assert!(e_end < 0.003 * 1220.0, "projection error {e_end}");
}
