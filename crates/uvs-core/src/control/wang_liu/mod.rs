//! Wang & Liu's complete controller: the kinematic/vision part of [`crate::wang_liu`] composed
//! with the robot-dynamics regressor, eqs. (33)–(34):
//! `τ = F(q, q̇, q̇_r, q̈_r) φ̂ − (K1 + K2‖∂U/∂θ̂‖) s_q − Q̂ᵀ K3 ĥ_y` and `φ̂̇ = −K4⁻¹ Fᵀ s_q`.
//!
//! The feature points are fixed points of one link (known kinematics, unknown camera and
//! dynamics); each period the controller computes their positions `x_i` and Jacobians `J_i`
//! from its kinematic model, and the image velocities from the camera samples with the α–β
//! tracker of [`crate::wang_liu::velocity`], extrapolated to the current time (which also
//! compensates the camera latency to first order).

pub mod config;

use super::{saturate_slice, LinkPoints, NullSpaceTask};
use crate::control::servo::Events;
use crate::dynamics::{self, Model};
use crate::error::{all_finite, check_finite, check_len, Result, UvsError};
use crate::wang_liu::{
    lyapunov_v, GateOutcome, ImageVelocityEstimator, InnovationGate, JointVector, PointJacobian,
    StepInput, Theta, WangLiu, K_MAX, N_MAX,
};
use nalgebra::{Vector2, Vector3};

/// The outputs of the last step, for logs and dashboards.
#[derive(Debug, Clone, PartialEq)]
pub struct WangLiuStatus {
    pub vision_ok: bool,
    /// Last torques (first n used).
    pub tau: JointVector,
    pub saturated: bool,
    pub sample_time: f64,
}

/// Wang & Liu eqs. (32)–(34) on an arm of 1 to 7 active joints.
pub struct WangLiuController {
    wl: WangLiu,
    /// The feature points and, on the same model and workspace, the Slotine–Li products
    /// (one kinematic pass per period serves both).
    points: LinkPoints,
    k: usize,
    n: usize,
    null_space: Option<NullSpaceTask>,
    phi_hat: Vec<f64>,
    grad: Vec<f64>,
    dphi: Vec<f64>,
    k4v: Vec<f64>,
    k4: f64,
    k1: JointVector,
    tau_limit: JointVector,
    timeout: f64,
    velocity: ImageVelocityEstimator,
    status: WangLiuStatus,
    /// Innovation gate on the camera frames (`None`: every frame is used).
    gate: Option<InnovationGate>,
    /// Joint stiffness of the hold (1/s): `τ = ĝ(q) − K1 (q̇ + k_h (q − q_hold))`.
    hold_gain: f64,
    q_hold: JointVector,
    holding: bool,
    events: Events,
    /// `[½s_qᵀHs_q, ½ΔθᵀΓΔθ, ½ΔφᵀK4Δφ, ½‖θ̂_k − θ̂_{k−1}‖²_Γ]` of the last `lyapunov` call.
    v_terms: [f64; 4],
    prev_theta: Theta,
    /// The smoother trackers of the robust law's velocity-prediction term.
    adapt_velocity: Option<ImageVelocityEstimator>,
    /// Integral action on the image error (R11): gain λ_i (1/s²), limit of `λ_i‖z_i‖` (px/s)
    /// and the integrals `z_i = ∫Δy_i dt`.
    integral: ImageIntegral,
    /// Workspace of the feature points' positions and Jacobians (the first k entries are
    /// overwritten by every vision step; kept here so that a step does not zero 1.5 kB).
    x: [Vector3<f64>; K_MAX],
    jacs: [PointJacobian; K_MAX],
    /// Workspace of the image estimates `ŷ`, `ẏ̂`, the shifted desired velocities of R11 and
    /// the adaptation trackers' estimates (the first k entries are written before they are
    /// read, every period that reads them).
    y: [Vector2<f64>; K_MAX],
    ydot: [Vector2<f64>; K_MAX],
    yd_dot_i: [Vector2<f64>; K_MAX],
    ya: [Vector2<f64>; K_MAX],
    va: [Vector2<f64>; K_MAX],
}

/// Robust law, integral action on the image error (`docs/theory.md`, R11): the reference
/// velocity of eq. (11) becomes `ẏ_ir = ẏ_id − λ_i z_i − λΔy_i` with `ż_i = Δy_i`, so that
/// `s_iy = 0` is the stable second-order filter `Δÿ_i + λΔẏ_i + λ_iΔy_i = 0` (for λ, λ_i > 0)
/// and a constant or slowly varying mismatch of the feed-forward `ẏ_id` (the wrong Q̂ of one
/// point) leaves no steady image error. `λ_i‖z_i‖` is clamped at `limit` (anti-windup) and `z`
/// is frozen while the arm holds without vision.
#[derive(Debug, Clone, Copy)]
pub struct ImageIntegral {
    pub gain: f64,
    pub limit: f64,
    z: [Vector2<f64>; K_MAX],
}

impl ImageIntegral {
    /// Off (`gain = 0`).
    pub fn off() -> Self {
        Self {
            gain: 0.0,
            limit: 0.0,
            z: [Vector2::zeros(); K_MAX],
        }
    }
    /// Integrates `Δy = y − y_d` over `dt` and returns the shifted desired velocities
    /// `ẏ_d − λ_i z` (first k entries of `out`).
    pub fn update(
        &mut self,
        dt: f64,
        y: &[Vector2<f64>],
        y_d: &[Vector2<f64>],
        yd_dot: &[Vector2<f64>],
        out: &mut [Vector2<f64>],
    ) {
        let points = out.iter_mut().zip(yd_dot).take(y.len());
        if self.gain <= 0.0 {
            for (o, v) in points {
                *o = *v;
            }
            return;
        }
        let zmax = self.limit / self.gain;
        for ((((o, v), zi), yi), ydi) in points.zip(self.z.iter_mut()).zip(y).zip(y_d) {
            let z = *zi + (yi - ydi) * dt;
            let n = z.norm();
            *zi = if n > zmax && n > 0.0 {
                z * (zmax / n)
            } else {
                z
            };
            *o = *v - *zi * self.gain;
        }
    }
}

impl WangLiuController {
    /// `wl`: the kinematic controller (k points, n joints); `model`: the arm's kinematic/dynamic
    /// structure with n active joints (its parameters are not used — `phi0` is the initial
    /// estimate); `link` and `points`: where the feature points sit (link frame); `tau_limit`:
    /// n torque limits; `null_space`: the optional secondary task of a redundant arm.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        wl: WangLiu,
        model: Model,
        link: &str,
        points: &[[f64; 3]],
        phi0: &[f64],
        k4: f64,
        tau_limit: &[f64],
        timeout: f64,
        velocity: ImageVelocityEstimator,
        null_space: Option<NullSpaceTask>,
    ) -> Result<Self> {
        let dims = wl.model().dims;
        let n = dims.n();
        check_len("model.dof", n, model.dof())?;
        check_len("tau_limit", n, tau_limit.len())?;
        if tau_limit.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err(UvsError::Domain {
                arg: "tau_limit",
                reason: "torque limits must be positive",
            });
        }
        if let Some(ns) = &null_space {
            ns.check(n)?;
        }
        check_len("points", dims.k(), points.len())?;
        check_len("phi0", model.parameters().len(), phi0.len())?;
        check_finite("phi0", phi0)?;
        if !(k4.is_finite() && k4 > 0.0 && timeout > 0.0) {
            return Err(UvsError::Domain {
                arg: "k4",
                reason: "K4 and the sample timeout must be positive",
            });
        }
        let k1 = wl.model().gains.k1;
        let points = LinkPoints::new(model, link, points)?;
        let mut lim = JointVector::zeros();
        lim.as_mut_slice()[..n].copy_from_slice(tau_limit);
        Ok(WangLiuController {
            wl,
            points,
            k: dims.k(),
            n,
            null_space,
            phi_hat: phi0.to_vec(),
            grad: vec![0.0; phi0.len()],
            dphi: vec![0.0; phi0.len()],
            k4v: vec![k4; phi0.len()],
            k4,
            k1,
            tau_limit: lim,
            timeout,
            velocity,
            status: WangLiuStatus {
                vision_ok: false,
                tau: JointVector::zeros(),
                saturated: false,
                sample_time: f64::NEG_INFINITY,
            },
            gate: None,
            hold_gain: 0.0,
            q_hold: JointVector::zeros(),
            holding: false,
            events: Events::default(),
            v_terms: [0.0; 4],
            prev_theta: Theta::zeros(),
            adapt_velocity: None,
            integral: ImageIntegral::off(),
            x: [Vector3::zeros(); K_MAX],
            jacs: [PointJacobian::zeros(); K_MAX],
            y: [Vector2::zeros(); K_MAX],
            ydot: [Vector2::zeros(); K_MAX],
            yd_dot_i: [Vector2::zeros(); K_MAX],
            ya: [Vector2::zeros(); K_MAX],
            va: [Vector2::zeros(); K_MAX],
        })
    }

    /// Integral action on the image error (R11): gain λ_i ≥ 0 (1/s², 0: off) and the limit
    /// (px/s, > 0) of `λ_i‖z_i‖`.
    pub fn set_integral(&mut self, gain: f64, limit: f64) -> Result<()> {
        if !(gain.is_finite() && gain >= 0.0 && limit.is_finite() && limit > 0.0) {
            return Err(UvsError::Domain {
                arg: "integral",
                reason: "gain must be non-negative and limit positive (finite)",
            });
        }
        self.integral.gain = gain;
        self.integral.limit = limit;
        Ok(())
    }

    /// Smoother trackers fed with the same (gated) frames, whose velocities the robust law's
    /// velocity-prediction term uses.
    pub fn set_adaptation_estimator(&mut self, est: ImageVelocityEstimator) {
        self.adapt_velocity = Some(est);
    }

    /// Enables the innovation gate on the camera frames (outliers counted in
    /// `Events::frames_outlier`).
    pub fn set_gate(&mut self, gate: InnovationGate) -> Result<()> {
        gate.validate()?;
        self.gate = Some(gate);
        Ok(())
    }
    /// The joint stiffness `k_h ≥ 0` (1/s) of the hold without vision (0: damping only).
    pub fn set_hold_gain(&mut self, k_h: f64) -> Result<()> {
        if !(k_h.is_finite() && k_h >= 0.0) {
            return Err(UvsError::Domain {
                arg: "hold_gain",
                reason: "must be non-negative",
            });
        }
        self.hold_gain = k_h;
        Ok(())
    }
    /// What the controller handled without stopping: its own counts (frames, hold) and the
    /// kinematic law's (regularised, projection, frozen adaptation, barrier).
    pub fn events(&self) -> Events {
        let l = self.wl.events();
        let mut e = self.events;
        e.regularised_steps += l.regularised_steps;
        e.projection_steps += l.projection_steps;
        e.adaptation_frozen_steps += l.adaptation_frozen_steps;
        e.barrier_steps += l.barrier_steps;
        e
    }
    /// The terms of V (38) at the last [`Self::lyapunov`] call: `[½s_qᵀH s_q, ½ΔθᵀΓΔθ,
    /// ½ΔφᵀK4Δφ]`, and `½‖θ̂ − θ̂_prev‖²_Γ` for the θ̂ of the previous call (the second-order
    /// term of the explicit Euler step, `docs/theory.md`, R5).
    pub fn lyapunov_terms(&self) -> [f64; 4] {
        self.v_terms
    }

    pub fn kinematic(&self) -> &WangLiu {
        &self.wl
    }
    /// Wang & Liu eq. (38), `V = ½(s_qᵀH(q)s_q + ΔθᵀΓΔθ + ΔφᵀK4Δφ)`, for a known truth
    /// (simulation): `H(q)` from the model, `Δθ = θ̂ − θ`, `Δφ = φ̂ − φ`. Allocation-free.
    pub fn lyapunov(&mut self, q: &[f64], theta_true: &Theta, phi_true: &[f64]) -> Result<f64> {
        let n = self.n;
        check_len("q", n, q.len())?;
        check_len("phi_true", self.phi_hat.len(), phi_true.len())?;
        let mut h = [0.0; N_MAX * N_MAX];
        let (kin, data) = self.points.model_and_data();
        dynamics::mass_matrix(kin, data, q, &mut h[..n * n])?;
        for ((d, a), b) in self
            .dphi
            .iter_mut()
            .zip(self.phi_hat.iter())
            .zip(phi_true.iter())
        {
            *d = a - b;
        }
        let dtheta = self.wl.theta_hat() - theta_true;
        let gamma = self.wl.model().gains.gamma;
        let v_joint = lyapunov_v(
            &h[..n * n],
            self.wl.s_q(),
            &Theta::zeros(),
            &gamma,
            &[],
            &[],
        )?;
        let v_cam = self.wl.camera_lyapunov(&dtheta);
        let v_dyn = 0.5
            * self
                .dphi
                .iter()
                .zip(self.k4v.iter())
                .map(|(d, k)| k * d * d)
                .sum::<f64>();
        let step = self.wl.theta_hat() - self.prev_theta;
        let v_step = self.wl.camera_lyapunov(&step);
        self.prev_theta = *self.wl.theta_hat();
        self.v_terms = [v_joint, v_cam, v_dyn, v_step];
        lyapunov_v(
            &h[..n * n],
            self.wl.s_q(),
            &dtheta,
            &gamma,
            &self.dphi,
            &self.k4v,
        )
    }

    pub fn phi_hat(&self) -> &[f64] {
        &self.phi_hat
    }
    pub fn status(&self) -> &WangLiuStatus {
        &self.status
    }

    /// Number of active joints.
    pub fn dof(&self) -> usize {
        self.n
    }

    /// One period: `q`, `dq` of the n active joints; `sample` is a new camera measurement
    /// `(t_capture, points)` (k image points in the order of the feature points), `y_d`/`yd_dot`
    /// the desired points. Without a sample younger than the timeout the arm holds still
    /// (`q̇_r = 0`, adaptation frozen). Returns the saturated torques (first n entries).
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        q: &[f64],
        dq: &[f64],
        sample: Option<(f64, &[Vector2<f64>])>,
        y_d: &[Vector2<f64>],
        yd_dot: &[Vector2<f64>],
    ) -> Result<JointVector> {
        let n = self.n;
        check_finite("t", &[t, dt])?;
        check_len("q", n, q.len())?;
        check_len("dq", n, dq.len())?;
        check_finite("q", q)?;
        check_finite("dq", dq)?;
        let k = self.k;
        if let Some((ts, pts)) = sample {
            check_len("sample", k, pts.len())?;
            let outcome = match &self.gate {
                Some(g) => self.velocity.update_gated(ts, pts, g)?,
                None => {
                    self.velocity.update(ts, pts)?;
                    GateOutcome::Accepted
                }
            };
            if outcome == GateOutcome::Outlier {
                self.events.frames_outlier += 1;
            } else {
                self.status.sample_time = ts;
                self.wl.note_new_frame();
                if let Some(av) = &mut self.adapt_velocity {
                    if outcome == GateOutcome::Restarted {
                        *av = ImageVelocityEstimator::new(*av.config(), k)?;
                    }
                    av.update(ts, pts)?;
                }
            }
            self.wl.set_noise_level(self.velocity.noise_level());
        }
        let fresh = t - self.status.sample_time <= self.timeout;
        let (y, ydot) = (&mut self.y, &mut self.ydot);
        let vision_ok = fresh
            && self
                .velocity
                .estimate(t, &mut y[..k], &mut ydot[..k])
                .is_ok();
        let mut tau = JointVector::zeros();
        if vision_ok && self.holding {
            self.holding = false;
        }
        if vision_ok {
            self.points
                .evaluate(q, &mut self.x[..k], &mut self.jacs[..k])?;
            let mut q_null = JointVector::zeros();
            if let Some(ns) = &self.null_space {
                ns.velocity(q, &mut q_null.as_mut_slice()[..n]);
            }
            self.integral
                .update(dt, &y[..k], y_d, yd_dot, &mut self.yd_dot_i[..k]);
            let inp = StepInput {
                x: &self.x[..k],
                jacobians: &self.jacs[..k],
                y: &y[..k],
                y_dot: &ydot[..k],
                qdot: dq,
                y_d,
                yd_dot: &self.yd_dot_i[..k],
                qdot_null: self.null_space.as_ref().map(|_| &q_null.as_slice()[..n]),
            };
            // The smoother trackers' velocities only enter the law's velocity-prediction term
            // (R6, robust law with b3 > 0 and without the information filter): otherwise the
            // law never reads them and they are not estimated.
            if let Some(av) = self
                .adapt_velocity
                .as_ref()
                .filter(|_| self.wl.uses_adaptation_velocity())
            {
                if av.estimate(t, &mut self.ya[..k], &mut self.va[..k]).is_ok() {
                    self.wl.set_adaptation_velocity(&self.va[..k]);
                }
            }
            self.wl.step(&inp, dt)?;
            let mut f_phi = JointVector::zeros();
            self.points.torque_and_gradient(
                q,
                dq,
                self.wl.qdot_r(),
                self.wl.qddot_r(),
                &self.phi_hat,
                self.wl.s_q(),
                &mut f_phi.as_mut_slice()[..n],
                &mut self.grad,
            )?;
            let finite = all_finite(f_phi.as_slice()) && all_finite(&self.grad);
            if !finite && self.gate.is_some() {
                // Robust law: a non-finite dynamics term is dropped for this period (image
                // feedback and damping only) and φ̂ is not updated.
                f_phi.fill(0.0);
                self.events.regularised_steps += 1;
            }
            self.wl
                .torque(&f_phi.as_slice()[..n], &mut tau.as_mut_slice()[..n])?;
            if finite {
                for (p, g) in self.phi_hat.iter_mut().zip(self.grad.iter()) {
                    *p -= dt * g / self.k4;
                }
            }
        } else {
            // Hold (adaptation frozen): τ = F(q, q̇, 0, 0) φ̂ − K1 (q̇ + k_h (q − q_hold)), the
            // estimated gravity plus damping and a joint spring to where vision was lost.
            if !self.holding {
                self.holding = true;
                self.q_hold.as_mut_slice()[..n].copy_from_slice(q);
                if self.status.sample_time.is_finite() {
                    self.events.vision_lost += 1;
                }
            }
            self.events.hold_steps += 1;
            let zero = [0.0; N_MAX];
            let mut f_phi = JointVector::zeros();
            self.points.torque_and_gradient(
                q,
                dq,
                &zero[..n],
                &zero[..n],
                &self.phi_hat,
                dq,
                &mut f_phi.as_mut_slice()[..n],
                &mut self.grad,
            )?;
            for j in 0..n {
                tau[j] = f_phi[j] - self.k1[j] * (dq[j] + self.hold_gain * (q[j] - self.q_hold[j]));
            }
        }
        if !all_finite(tau.as_slice()) {
            return Err(UvsError::Singular {
                what: "Wang-Liu torque is not finite",
            });
        }
        let saturated = saturate_slice(
            &mut tau.as_mut_slice()[..n],
            &self.tau_limit.as_slice()[..n],
        );
        self.status.vision_ok = vision_ok;
        self.status.tau = tau;
        self.status.saturated = saturated;
        Ok(tau)
    }
}

#[cfg(test)]
mod integral_tests {
    use super::ImageIntegral;
    use nalgebra::Vector2;

    /// R11: `ẏ_d − λ_i z` with `z = ∫Δy dt` (explicit Euler), `λ_i‖z‖` clamped at the limit
    /// along z's direction, and nothing when off.
    #[test]
    fn integral_shifts_the_desired_velocity_by_the_clamped_integral() {
        let y = [Vector2::new(103.0, 48.0), Vector2::new(10.0, 10.0)];
        let yd = [Vector2::new(100.0, 50.0), Vector2::new(10.0, 10.0)];
        let ydd = [Vector2::new(5.0, -1.0), Vector2::new(0.5, 0.25)];
        let mut out = [Vector2::zeros(); 2];
        let mut off = ImageIntegral::off();
        off.update(0.01, &y, &yd, &ydd, &mut out);
        assert_eq!(out, ydd);
        let mut ig = ImageIntegral::off();
        ig.gain = 8.0;
        ig.limit = 20.0;
        ig.update(0.01, &y, &yd, &ydd, &mut out);
        let want = ydd[0] - Vector2::new(3.0, -2.0) * (0.01 * 8.0);
        assert!((out[0] - want).norm() < 1e-12, "{:?} vs {want:?}", out[0]);
        assert_eq!(out[1], ydd[1]);
        ig.update(0.01, &y, &yd, &ydd, &mut out);
        let want = ydd[0] - Vector2::new(3.0, -2.0) * (0.02 * 8.0);
        assert!((out[0] - want).norm() < 1e-12);
        // Wind-up: after long enough the shift is the limit, along Δy.
        for _ in 0..10_000 {
            ig.update(0.01, &y, &yd, &ydd, &mut out);
        }
        let shift = ydd[0] - out[0];
        assert!((shift.norm() - 20.0).abs() < 1e-9, "{}", shift.norm());
        let dir = Vector2::new(3.0, -2.0).normalize();
        assert!((shift.normalize() - dir).norm() < 1e-12);
    }
}
