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

use super::{saturate_slice, ChainRegressor, LinkPoints, NullSpaceTask};
use crate::dynamics::{self, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::wang_liu::{
    lyapunov_v, ImageVelocityEstimator, JointVector, PointJacobian, StepInput, Theta, WangLiu,
    K_MAX, N_MAX,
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
    regressor: ChainRegressor,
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
        let regressor = ChainRegressor::new(model.clone())?;
        let points = LinkPoints::new(model, link, points)?;
        let mut lim = JointVector::zeros();
        lim.as_mut_slice()[..n].copy_from_slice(tau_limit);
        Ok(WangLiuController {
            wl,
            regressor,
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
        })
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
        lyapunov_v(
            &h[..n * n],
            self.wl.s_q(),
            &dtheta,
            &self.wl.model().gains.gamma,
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
            self.velocity.update(ts, pts)?;
            self.status.sample_time = ts;
        }
        let fresh = t - self.status.sample_time <= self.timeout;
        let mut y = [Vector2::zeros(); K_MAX];
        let mut ydot = [Vector2::zeros(); K_MAX];
        let vision_ok = fresh
            && self
                .velocity
                .estimate(t, &mut y[..k], &mut ydot[..k])
                .is_ok();
        let mut tau = JointVector::zeros();
        if vision_ok {
            let mut x = [Vector3::zeros(); K_MAX];
            let mut jacs = [PointJacobian::zeros(); K_MAX];
            self.points.evaluate(q, &mut x[..k], &mut jacs[..k])?;
            let mut q_null = JointVector::zeros();
            if let Some(ns) = &self.null_space {
                ns.velocity(q, &mut q_null.as_mut_slice()[..n]);
            }
            let inp = StepInput {
                x: &x[..k],
                jacobians: &jacs[..k],
                y: &y[..k],
                y_dot: &ydot[..k],
                qdot: dq,
                y_d,
                yd_dot,
                qdot_null: self.null_space.as_ref().map(|_| &q_null.as_slice()[..n]),
            };
            self.wl.step(&inp, dt)?;
            let mut f_phi = JointVector::zeros();
            self.regressor.torque_and_gradient(
                q,
                dq,
                self.wl.qdot_r(),
                self.wl.qddot_r(),
                &self.phi_hat,
                self.wl.s_q(),
                &mut f_phi.as_mut_slice()[..n],
                &mut self.grad,
            )?;
            self.wl
                .torque(&f_phi.as_slice()[..n], &mut tau.as_mut_slice()[..n])?;
            for (p, g) in self.phi_hat.iter_mut().zip(self.grad.iter()) {
                *p -= dt * g / self.k4;
            }
        } else {
            // Hold: τ = F(q, q̇, 0, 0) φ̂ − K1 q̇ (gravity and Coriolis compensation plus damping).
            let zero = [0.0; N_MAX];
            let mut f_phi = JointVector::zeros();
            self.regressor.torque_and_gradient(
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
                tau[j] = f_phi[j] - self.k1[j] * dq[j];
            }
        }
        if tau.iter().any(|v| !v.is_finite()) {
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
