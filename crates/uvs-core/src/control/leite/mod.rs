//! Leite–Lizarralde Table 1: adaptive image-based visual servoing without image-velocity
//! measurement, in cascade with a Slotine–Li adaptive torque law.
//!
//! One [`LeiteController::step`] per control period (1 kHz) does, in order:
//! 1. the visual-servo law `u = Ĵ_v^†(θ, p̂_v)[ṗ_vd − K_v(p̂_v − p_vd)]` ([`visual_servo_law`]),
//!    plus an optional null-space task holding the pitch `φ = θ2 − θ4 − θ6` ([`pitch_task`]);
//! 2. the adaptive observer for `p̂_xy` ([`observer_rate`]);
//! 3. the adaptation laws for `â⊥` and `â_z` ([`adaptation_rates`]);
//! 4. the cascade `θ̇_r = u` through a first-order reference filter ([`ReferenceFilter`]), which
//!    gives `θ̈_r` as the exact derivative of the `θ̇_r` it outputs;
//! 5. the torque law `τ = Y_d â_d − K_D σ`, `σ = θ̇ − θ̇_r`, and `â̇_d = −Γ_d Y_dᵀ σ`
//!    ([`torque_law`]).
//!
//! With `θ̇ = u` the function `V = ½(|e_xy|² + |e_o|² + e_a²) + ½Δa⊥ᵀΓ⊥⁻¹Δa⊥ + ½Δa_zᵀΓ_z⁻¹Δa_z` has
//! `V̇ = −e_xyᵀK_xy e_xy − e_oᵀK_o e_o − k_a e_a²` exactly for the printed observer (the
//! `+ e_xy` inside `(p_xy − o_c + e_xy)` cancels the cross term `e_xyᵀ e_o a_v^{1/2} Ĵ_z u`, and
//! `+K_xy e_xy` cancels `−e_xyᵀK_xy e_o`); see `docs/theory.md`. [`kinematic_lyapunov`] evaluates it.

pub mod config;
pub mod projective;
pub mod robust;
#[cfg(test)]
mod value_tests;

pub use robust::{CameraModel, LeiteLaw, RobustGains};

use super::{damped_right_pinv_3x4, saturate, SlotineLiRegressor};
use crate::camera::OpticalAxis;
use crate::error::{check_finite, check_len, Result, UvsError};
use crate::gen3::Trig;
use crate::leite::{
    check_features, feature_jacobian, j_perp_trig, j_z_trig, y_bar_perp_from, y_bar_z_from,
    y_perp_trig, y_z_trig,
};
use nalgebra::{Matrix4, Vector2, Vector3, Vector4, Vector6};

/// Gains and limits of the Leite–Lizarralde controller (all diagonal matrices as vectors).
#[derive(Debug, Clone, PartialEq)]
pub struct LeiteGains {
    /// `K_xy` (diagonal), image-position gain of `K_v = diag{K_xy, k_a}`.
    pub k_xy: Vector2<f64>,
    /// `k_a`, area gain of `K_v`.
    pub k_a: f64,
    /// `K_o` (diagonal), observer gain.
    pub k_o: Vector2<f64>,
    /// `Γ⊥` (diagonal).
    pub gamma_perp: Vector6<f64>,
    /// `Γ_z` (diagonal).
    pub gamma_z: Vector3<f64>,
    /// `Γ_d` (diagonal, one entry per dynamic parameter).
    pub gamma_d: Vec<f64>,
    /// `K_D` (diagonal).
    pub k_d: Vector4<f64>,
    /// Time constant `T` (s) of the reference filter `θ̇_r' = (u − θ̇_r)/T`; 0 disables it and
    /// then `θ̈_r` is the backward difference of `u`.
    pub ref_filter_tau: f64,
    /// Singular-value threshold `ε` and maximum damping `λ_max` of the pseudo-inverse.
    pub pinv_eps: f64,
    pub pinv_lambda_max: f64,
    /// Null-space pitch task: `Some((k_φ, φ_d))` holds `φ = θ2 − θ4 − θ6` at `φ_d`.
    pub pitch_task: Option<(f64, f64)>,
    /// Torque saturation `±τ_max` per joint (N·m).
    pub tau_limit: Vector4<f64>,
    /// A camera sample older than this (s) counts as "target not seen".
    pub sample_timeout: f64,
    /// The printed law or its robust form ([`robust`]).
    pub law: LeiteLaw,
    /// Gains of the robust form (unused by the printed law).
    pub robust: RobustGains,
}

impl LeiteGains {
    fn validate(&self, n_params: usize) -> Result<()> {
        let vals = [
            self.k_a,
            self.ref_filter_tau,
            self.pinv_eps,
            self.pinv_lambda_max,
            self.sample_timeout,
        ];
        check_finite("gains", &vals)?;
        for v in self
            .k_xy
            .iter()
            .chain(self.k_o.iter())
            .chain(self.gamma_perp.iter())
            .chain(self.gamma_z.iter())
            .chain(self.k_d.iter())
            .chain(self.tau_limit.iter())
        {
            if !v.is_finite() || *v <= 0.0 {
                return Err(UvsError::Domain {
                    arg: "gains",
                    reason: "diagonal gains and torque limits must be positive",
                });
            }
        }
        check_len("gains.gamma_d", n_params, self.gamma_d.len())?;
        if self.gamma_d.iter().any(|g| !g.is_finite() || *g < 0.0) {
            return Err(UvsError::Domain {
                arg: "gains.gamma_d",
                reason: "must be finite and non-negative",
            });
        }
        if self.k_a <= 0.0
            || self.ref_filter_tau < 0.0
            || self.pinv_eps <= 0.0
            || self.pinv_lambda_max < 0.0
            || self.sample_timeout <= 0.0
        {
            return Err(UvsError::Domain { arg: "gains", reason: "k_a, pinv_eps, sample_timeout must be positive; ref_filter_tau, pinv_lambda_max non-negative" });
        }
        if let Some((k, phi)) = self.pitch_task {
            check_finite("gains.pitch_task", &[k, phi])?;
        }
        let r = &self.robust;
        let vals = [
            r.gamma_perp_rel,
            r.gamma_z_rel,
            r.pinv_eps_rel,
            r.pinv_lambda_rel,
            r.dead_zone_px,
            r.sigma_mod,
            r.param_ratio,
            r.gate_rel,
            r.gate_min_px,
            r.gate_area_rel,
            r.gate_reset_s,
            r.ref_blend_s,
            r.ref_blend_speed,
            r.limit_gain,
            r.limit_margin,
            r.u_max,
            r.scale_id_s,
            r.integral_ratio,
            r.integral_limit,
            r.velocity_ratio,
            r.damper_gain,
            r.damper_margin,
            r.filter.memory_s,
            r.filter.prior_frames,
            r.filter.offset_prior_ratio,
            r.filter.tilt_prior_frames,
        ];
        check_finite("gains.robust", &vals)?;
        if r.filter.memory_s <= 0.0
            || r.filter.prior_frames <= 0.0
            || r.filter.tilt_prior_frames <= 0.0
            || r.filter.offset_prior_ratio <= 0.0
            || r.filter.offset_prior_ratio > 1.0
        {
            return Err(UvsError::Domain {
                arg: "gains.robust.filter",
                reason: "memory_s, prior_frames and tilt_prior_frames must be positive, \
                         offset_prior_ratio in (0, 1]",
            });
        }
        if vals.iter().any(|v| *v < 0.0)
            || r.param_ratio <= 1.0
            || r.pinv_eps_rel <= 0.0
            || r.integral_limit <= 0.0
            || r.velocity_ratio > 1.0
            || r.joint_velocity.iter().any(|v| v.is_nan() || *v <= 0.0)
            || r.link_shape.iter().any(|v| !v.is_finite() || *v < 0.0)
            || r.joint_limits.iter().any(|[lo, hi]| {
                lo.is_nan()
                    || hi.is_nan()
                    || lo > hi
                    || *lo == f64::INFINITY
                    || *hi == f64::NEG_INFINITY
            })
        {
            return Err(UvsError::Domain {
                arg: "gains.robust",
                reason: "robust gains must be non-negative, param_ratio > 1, pinv_eps_rel > 0, \
                         integral_limit > 0, velocity_ratio <= 1, joint velocity limits > 0, \
                         joint limits lo <= hi (lo < +inf, hi > -inf)",
            });
        }
        Ok(())
    }
}

/// The desired features at the current instant: `p_vd = [p_xyd, a_vd]` and `ṗ_vd`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FeatureReference {
    pub p_vd: Vector3<f64>,
    pub dp_vd: Vector3<f64>,
}

/// Everything `step` computed, readable after each call.
#[derive(Debug, Clone, PartialEq)]
pub struct LeiteState {
    /// Observer estimate `p̂_xy` (px).
    pub p_hat_xy: Vector2<f64>,
    /// Planar parameter estimate `â⊥`.
    pub a_perp: Vector6<f64>,
    /// Depth parameter estimate `â_z`.
    pub a_z: Vector3<f64>,
    /// Dynamic parameter estimate `â_d`.
    pub a_d: Vec<f64>,
    /// Latest measured features `p_v` and their timestamp.
    pub p_v: Vector3<f64>,
    pub sample_time: f64,
    /// Whether the target was seen recently enough (see [`LeiteGains::sample_timeout`]).
    pub vision_ok: bool,
    /// `e_xy = p_xy − p_xyd`, `e_o = p̂_xy − p_xy`, `e_a = a_v − a_vd`.
    pub e_xy: Vector2<f64>,
    pub e_o: Vector2<f64>,
    pub e_a: f64,
    /// Visual-servo command `u`, references `θ̇_r`, `θ̈_r`, `σ = θ̇ − θ̇_r`.
    pub u: Vector4<f64>,
    pub dq_r: Vector4<f64>,
    pub ddq_r: Vector4<f64>,
    pub sigma: Vector4<f64>,
    /// Last torque command (after saturation) and whether it saturated.
    pub tau: Vector4<f64>,
    pub saturated: bool,
    /// Damping `λ²` used by the pseudo-inverse at the last step.
    pub lambda2: f64,
    initialized: bool,
}

/// Leite–Lizarralde Table 1, visual-servo law: `u = Ĵ_v^†(θ, p̂_v)[ṗ_vd − K_v(p̂_v − p_vd)]`, with
/// the damped pseudo-inverse of [`damped_right_pinv_3x4`]. Returns `(u, Ĵ_v^† Ĵ_v, λ²)`.
pub fn visual_servo_law(
    j_v_hat: &nalgebra::Matrix3x4<f64>,
    p_v_hat: &Vector3<f64>,
    reference: &FeatureReference,
    k_xy: &Vector2<f64>,
    k_a: f64,
    eps: f64,
    lambda_max: f64,
) -> Result<(Vector4<f64>, Matrix4<f64>, f64)> {
    let (pinv, l2) = damped_right_pinv_3x4(j_v_hat, eps, lambda_max)?;
    let e = p_v_hat - reference.p_vd;
    let v = reference.dp_vd - Vector3::new(k_xy[0] * e[0], k_xy[1] * e[1], k_a * e[2]);
    Ok((pinv * v, pinv * j_v_hat, l2))
}

/// Damping `λ²` of the pitch task's scalar pseudo-inverse.
pub const PITCH_TASK_DAMPING: f64 = 1e-2;

/// Null-space task holding the pitch `φ = θ2 − θ4 − θ6` (which keeps the target fronto-parallel,
/// as eq. (2) assumes), in the task-priority form of Nakamura–Hanafusa–Yoshikawa: with
/// `J₂ = ∇φ = [0, 1, −1, −1]`, `P = Ĵ_v^†Ĵ_v` and `Ĵ₂ = J₂(I − P)`, the correction
/// `Ĵ₂^† (−k_φ(φ − φ_d) − J₂ u₁)` added to the primary command `u₁` lies in the null space of `Ĵ_v`
/// (the image features are not disturbed) and drives `φ̇ = −k_φ(φ − φ_d)` where that is possible.
/// `Ĵ₂^†` is damped by [`PITCH_TASK_DAMPING`].
pub fn pitch_task(
    theta: &Vector4<f64>,
    projector: &Matrix4<f64>,
    u1: &Vector4<f64>,
    k_phi: f64,
    phi_d: f64,
) -> Vector4<f64> {
    let phi = theta[1] - theta[2] - theta[3];
    // `J₂ x = x₁ − x₂ − x₃` for J₂ = [0, 1, −1, −1], written out (no products by 0 and ±1).
    let j2_of = |x: [f64; 4]| x[1] - x[2] - x[3];
    let m = Matrix4::identity() - projector;
    let j2_hat =
        nalgebra::RowVector4::from_fn(|_, c| j2_of([m[(0, c)], m[(1, c)], m[(2, c)], m[(3, c)]]));
    let gain = j2_hat.norm_squared() + PITCH_TASK_DAMPING;
    let err = -k_phi * (phi - phi_d) - j2_of([u1[0], u1[1], u1[2], u1[3]]);
    j2_hat.transpose() * (err / gain)
}

/// Leite–Lizarralde Table 1, output errors: `e_xy = p_xy − p_xyd`, `e_o = p̂_xy − p_xy`,
/// `e_a = a_v − a_vd` (and `e_v = p_v − p_vd = [e_xy; e_a]`).
pub fn output_errors(
    p_v: &Vector3<f64>,
    p_hat_xy: &Vector2<f64>,
    p_vd: &Vector3<f64>,
) -> (Vector2<f64>, Vector2<f64>, f64) {
    let p_xy = Vector2::new(p_v[0], p_v[1]);
    (
        p_xy - Vector2::new(p_vd[0], p_vd[1]),
        p_hat_xy - p_xy,
        p_v[2] - p_vd[2],
    )
}

/// Leite–Lizarralde Table 1, adaptive observer:
/// `dp̂_xy/dt = a_v^{1/2}[Ĵ⊥ − (p_xy − o_c + e_xy) Ĵ_z] u − K_o e_o + K_xy e_xy`.
#[allow(clippy::too_many_arguments)]
pub fn observer_rate(
    j_perp_u: &Vector2<f64>,
    j_z_u: f64,
    p_v: &Vector3<f64>,
    o_c: &Vector2<f64>,
    e_xy: &Vector2<f64>,
    e_o: &Vector2<f64>,
    k_o: &Vector2<f64>,
    k_xy: &Vector2<f64>,
) -> Vector2<f64> {
    let r = p_v[2].sqrt();
    let c = Vector2::new(p_v[0] - o_c[0], p_v[1] - o_c[1]) + e_xy;
    (j_perp_u - c * j_z_u) * r - k_o.component_mul(e_o) + k_xy.component_mul(e_xy)
}

/// Leite–Lizarralde Table 1, adaptation laws:
/// `â̇⊥ = Γ⊥ Ȳ⊥ᵀ(θ, p_v, u) [e_xy − e_o; e_a]` and `â̇_z = −Γ_z Ȳ_zᵀ(θ, p_v, u) [e_xy − e_o; e_a]`
/// (the printed `â_z` row lost its first block; the Lyapunov derivation restores it).
pub fn adaptation_rates(
    y_bar_perp: &nalgebra::Matrix3x6<f64>,
    y_bar_z: &nalgebra::Matrix3<f64>,
    e_xy: &Vector2<f64>,
    e_o: &Vector2<f64>,
    e_a: f64,
    gamma_perp: &Vector6<f64>,
    gamma_z: &Vector3<f64>,
) -> (Vector6<f64>, Vector3<f64>) {
    let e = Vector3::new(e_xy[0] - e_o[0], e_xy[1] - e_o[1], e_a);
    let dp = gamma_perp.component_mul(&(y_bar_perp.transpose() * e));
    let dz = -gamma_z.component_mul(&(y_bar_z.transpose() * e));
    (dp, dz)
}

/// Leite–Lizarralde Table 1, robot control law `τ = Y_d(θ, θ̇, θ̇_r, θ̈_r) â_d − K_D σ` and
/// adaptation `â̇_d = −Γ_d Y_dᵀ σ`: returns `τ` and writes `Y_dᵀσ` into `grad`.
#[allow(clippy::too_many_arguments)]
pub fn torque_law<const N: usize, R: SlotineLiRegressor<N>>(
    regressor: &mut R,
    q: &nalgebra::SVector<f64, N>,
    dq: &nalgebra::SVector<f64, N>,
    dq_r: &nalgebra::SVector<f64, N>,
    ddq_r: &nalgebra::SVector<f64, N>,
    a_d: &[f64],
    k_d: &nalgebra::SVector<f64, N>,
    grad: &mut [f64],
) -> Result<nalgebra::SVector<f64, N>> {
    torque_law_with_sin_cos(regressor, &[None; N], q, dq, dq_r, ddq_r, a_d, k_d, grad)
}

/// [`torque_law`] (Leite–Lizarralde Table 1, `τ = Y_d â_d − K_D σ`, `Y_dᵀσ` into `grad`) with
/// `known[i]`, when given, the sine and cosine of `q[i]` already computed this step (from
/// §1.1's abbreviations, [`crate::gen3::Trig::joint_sin_cos`]), passed to
/// [`SlotineLiRegressor::torque_and_gradient_with_sin_cos`]: the same result to rounding.
#[allow(clippy::too_many_arguments)]
pub fn torque_law_with_sin_cos<const N: usize, R: SlotineLiRegressor<N>>(
    regressor: &mut R,
    known: &[Option<(f64, f64)>; N],
    q: &nalgebra::SVector<f64, N>,
    dq: &nalgebra::SVector<f64, N>,
    dq_r: &nalgebra::SVector<f64, N>,
    ddq_r: &nalgebra::SVector<f64, N>,
    a_d: &[f64],
    k_d: &nalgebra::SVector<f64, N>,
    grad: &mut [f64],
) -> Result<nalgebra::SVector<f64, N>> {
    let sigma = dq - dq_r;
    let mut tau = nalgebra::SVector::<f64, N>::zeros();
    regressor
        .torque_and_gradient_with_sin_cos(known, q, dq, dq_r, ddq_r, a_d, &sigma, &mut tau, grad)?;
    Ok(tau - k_d.component_mul(&sigma))
}

/// Leite–Lizarralde Table 1, dynamics adaptation `â̇_d = −Γ_d Y_dᵀσ`, one explicit Euler step:
/// `next = â_d − dt Γ_d (Y_dᵀσ)` (entry by entry, `grad = Y_dᵀσ`, over the shortest of the
/// slices). Returns whether every entry of `next` is finite, tested in the same pass
/// (branch-free, [`crate::error::finite_carry`]): a non-finite gradient, or one that
/// overflows, is then refused by the caller.
pub fn dynamics_adaptation_step(
    next: &mut [f64],
    a_d: &[f64],
    grad: &[f64],
    gamma_d: &[f64],
    dt: f64,
) -> bool {
    let n = next.len().min(a_d.len()).min(grad.len()).min(gamma_d.len());
    // Re-sliced to one length: the loop has no bounds tests and vectorises.
    let (next, a_d, grad, gamma_d) = (&mut next[..n], &a_d[..n], &grad[..n], &gamma_d[..n]);
    let mut carry = 0u64;
    for i in 0..n {
        let x = a_d[i] - dt * gamma_d[i] * grad[i];
        next[i] = x;
        carry |= crate::error::finite_carry(x);
    }
    crate::error::carries_finite(carry)
}

/// `V` of the kinematic loop (see the module doc) for known true parameters.
pub fn kinematic_lyapunov(
    state: &LeiteState,
    gains: &LeiteGains,
    a_perp_true: &Vector6<f64>,
    a_z_true: &Vector3<f64>,
) -> f64 {
    let dp = state.a_perp - a_perp_true;
    let dz = state.a_z - a_z_true;
    let mut v =
        0.5 * (state.e_xy.norm_squared() + state.e_o.norm_squared() + state.e_a * state.e_a);
    for i in 0..6 {
        v += 0.5 * dp[i] * dp[i] / gains.gamma_perp[i];
    }
    for i in 0..3 {
        v += 0.5 * dz[i] * dz[i] / gains.gamma_z[i];
    }
    v
}

/// The first-order reference filter of the cascade: output `θ̇_r`, with `θ̈_r = (u − θ̇_r)/T`
/// its exact derivative (so the Slotine–Li law sees a consistent pair).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ReferenceFilter {
    pub tau: f64,
}

impl ReferenceFilter {
    /// `θ̈_r` for the current output `dq_r` and input `u` (`prev_u` used when `T = 0`).
    pub fn acceleration(
        &self,
        u: &Vector4<f64>,
        dq_r: &Vector4<f64>,
        prev_u: &Vector4<f64>,
        dt: f64,
    ) -> Vector4<f64> {
        if self.tau > 0.0 {
            (u - dq_r) / self.tau
        } else {
            (u - prev_u) / dt
        }
    }

    /// The pair `(θ̇_r, θ̈_r)` the torque law takes: the filter's output `filtered` (or `u`
    /// itself when `T = 0`) and its [`ReferenceFilter::acceleration`].
    pub fn references(
        &self,
        u: &Vector4<f64>,
        filtered: &Vector4<f64>,
        prev_u: &Vector4<f64>,
        dt: f64,
    ) -> (Vector4<f64>, Vector4<f64>) {
        let dq_r = if self.tau > 0.0 { *filtered } else { *u };
        (dq_r, self.acceleration(u, &dq_r, prev_u, dt))
    }
}

/// The Leite–Lizarralde controller: immutable gains and camera convention, a dynamics regressor,
/// and the state advanced by [`LeiteController::step`].
pub struct LeiteController<R: SlotineLiRegressor<4>> {
    gains: LeiteGains,
    axis: OpticalAxis,
    o_c: Vector2<f64>,
    regressor: R,
    state: LeiteState,
    grad: Vec<f64>,
    /// The robust step's next `â_d`, kept only when every entry is finite (swapped with
    /// `state.a_d`: no copy, no allocation).
    a_d_next: Vec<f64>,
    robust: robust::RobustState,
}

impl<R: SlotineLiRegressor<4>> LeiteController<R> {
    /// Builds the controller from initial estimates. Allocates (once).
    pub fn new(
        gains: LeiteGains,
        axis: OpticalAxis,
        o_c: Vector2<f64>,
        regressor: R,
        a_perp0: Vector6<f64>,
        a_z0: Vector3<f64>,
        a_d0: &[f64],
    ) -> Result<Self> {
        let n = regressor.n_params();
        gains.validate(n)?;
        check_finite("o_c", o_c.as_slice())?;
        check_finite("a_perp0", a_perp0.as_slice())?;
        check_finite("a_z0", a_z0.as_slice())?;
        check_len("a_d0", n, a_d0.len())?;
        check_finite("a_d0", a_d0)?;
        let state = LeiteState {
            p_hat_xy: Vector2::zeros(),
            a_perp: a_perp0,
            a_z: a_z0,
            a_d: a_d0.to_vec(),
            p_v: Vector3::zeros(),
            sample_time: f64::NEG_INFINITY,
            vision_ok: false,
            e_xy: Vector2::zeros(),
            e_o: Vector2::zeros(),
            e_a: 0.0,
            u: Vector4::zeros(),
            dq_r: Vector4::zeros(),
            ddq_r: Vector4::zeros(),
            sigma: Vector4::zeros(),
            tau: Vector4::zeros(),
            saturated: false,
            lambda2: 0.0,
            initialized: false,
        };
        let robust = robust::RobustState::new(&a_perp0, &a_z0, &gains.robust, axis);
        Ok(LeiteController {
            gains,
            axis,
            o_c,
            regressor,
            state,
            grad: vec![0.0; n],
            a_d_next: vec![0.0; n],
            robust,
        })
    }

    /// The state after the last step.
    pub fn state(&self) -> &LeiteState {
        &self.state
    }

    /// The gains.
    pub fn gains(&self) -> &LeiteGains {
        &self.gains
    }

    /// What the robust law handled without stopping (all zero for the printed law).
    pub fn events(&self) -> &crate::control::servo::Events {
        &self.robust.events
    }

    /// The camera convention the controller assumes.
    pub fn optical_axis(&self) -> OpticalAxis {
        self.axis
    }

    /// The regressor (e.g. to read the dynamics model).
    pub fn regressor(&self) -> &R {
        &self.regressor
    }

    /// One control period of length `dt` at time `t`.
    ///
    /// `sample` is the newest camera measurement `(timestamp, p_v)` if one arrived since the last
    /// call (the controller holds the latest one); `None` when no new frame arrived or the target
    /// was not found. When no sample is younger than `sample_timeout`, the visual loop stops
    /// (`u` = pitch task only, observer and adaptation frozen) and the torque loop brings the arm
    /// to rest. Returns the saturated joint torques.
    #[allow(clippy::too_many_arguments)]
    pub fn step(
        &mut self,
        t: f64,
        dt: f64,
        theta: &Vector4<f64>,
        dtheta: &Vector4<f64>,
        sample: Option<(f64, Vector3<f64>)>,
        reference: &FeatureReference,
    ) -> Result<Vector4<f64>> {
        check_finite("t", &[t])?;
        check_finite("dt", &[dt])?;
        if dt <= 0.0 {
            return Err(UvsError::Domain {
                arg: "dt",
                reason: "must be positive",
            });
        }
        check_finite("theta", theta.as_slice())?;
        check_finite("dtheta", dtheta.as_slice())?;
        check_finite("reference", reference.p_vd.as_slice())?;
        check_finite("reference", reference.dp_vd.as_slice())?;
        if self.gains.law == LeiteLaw::Robust {
            return Ok(self.step_robust(t, dt, theta, dtheta, sample, reference));
        }
        if let Some((ts, p_v)) = sample {
            check_finite("sample", &[ts])?;
            check_features("sample", &p_v)?;
            self.state.p_v = p_v;
            self.state.sample_time = ts;
            if !self.state.initialized {
                self.state.p_hat_xy = Vector2::new(p_v[0], p_v[1]);
                self.state.initialized = true;
            }
        }
        let g = &self.gains;
        let st = &mut self.state;
        st.vision_ok = st.initialized && t - st.sample_time <= g.sample_timeout;

        let trig = Trig::new(theta);
        let prev_u = st.u;
        let mut d_p_hat = Vector2::zeros();
        let mut d_a_perp = Vector6::zeros();
        let mut d_a_z = Vector3::zeros();
        if st.vision_ok {
            let p_v = st.p_v;
            let jp = j_perp_trig(&trig, &st.a_perp, self.axis);
            let jz = j_z_trig(&trig, &st.a_z, self.axis);
            let p_v_hat = Vector3::new(st.p_hat_xy[0], st.p_hat_xy[1], p_v[2]);
            let jv = feature_jacobian(&jp, &jz, &p_v_hat, &self.o_c);
            let (mut u, proj, l2) = visual_servo_law(
                &jv,
                &p_v_hat,
                reference,
                &g.k_xy,
                g.k_a,
                g.pinv_eps,
                g.pinv_lambda_max,
            )?;
            if let Some((k, phi_d)) = g.pitch_task {
                u += pitch_task(theta, &proj, &u, k, phi_d);
            }
            st.lambda2 = l2;
            st.u = u;
            (st.e_xy, st.e_o, st.e_a) = output_errors(&p_v, &st.p_hat_xy, &reference.p_vd);
            let jpu = jp * u;
            let jzu = (jz * u)[0];
            d_p_hat = observer_rate(
                &jpu, jzu, &p_v, &self.o_c, &st.e_xy, &st.e_o, &g.k_o, &g.k_xy,
            );
            let ybp = y_bar_perp_from(&y_perp_trig(&trig, &u, self.axis), &p_v);
            let ybz = y_bar_z_from(&y_z_trig(&trig, &u, self.axis), &p_v, &self.o_c);
            (d_a_perp, d_a_z) = adaptation_rates(
                &ybp,
                &ybz,
                &st.e_xy,
                &st.e_o,
                st.e_a,
                &g.gamma_perp,
                &g.gamma_z,
            );
        } else {
            st.u = match g.pitch_task {
                Some((k, phi_d)) => {
                    pitch_task(theta, &Matrix4::zeros(), &Vector4::zeros(), k, phi_d)
                }
                None => Vector4::zeros(),
            };
        }

        let (dq_r, ddq_r) = ReferenceFilter {
            tau: g.ref_filter_tau,
        }
        .references(&st.u, &st.dq_r, &prev_u, dt);
        let mut tau = torque_law(
            &mut self.regressor,
            theta,
            dtheta,
            &dq_r,
            &ddq_r,
            &st.a_d,
            &g.k_d,
            &mut self.grad,
        )?;
        check_finite("torque", tau.as_slice()).map_err(|_| UvsError::Singular {
            what: "torque law produced a non-finite torque",
        })?;
        st.saturated = saturate(&mut tau, &g.tau_limit);
        st.sigma = dtheta - dq_r;
        st.ddq_r = ddq_r;
        st.tau = tau;

        // Explicit Euler on every adaptive state.
        st.p_hat_xy += d_p_hat * dt;
        st.a_perp += d_a_perp * dt;
        st.a_z += d_a_z * dt;
        for ((a, gr), gam) in st
            .a_d
            .iter_mut()
            .zip(self.grad.iter())
            .zip(g.gamma_d.iter())
        {
            *a -= dt * gam * gr;
        }
        st.dq_r = if g.ref_filter_tau > 0.0 {
            dq_r + ddq_r * dt
        } else {
            st.u
        };
        Ok(tau)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{depth_to_area_beta, AxisAlignedCamera};
    use crate::gen3::{self, Links};
    use crate::leite::{a_perp, a_z, planar_lengths};
    use nalgebra::SVector;

    /// Decoupled double integrator `m_i q̈_i = τ_i`: `Y = diag(q̈_r)`, `π = m`
    /// (`Y â = q̈_r ∘ â`, `Yᵀσ = q̈_r ∘ σ`; also used by the value tests).
    pub(super) struct PointMasses;
    impl SlotineLiRegressor<4> for PointMasses {
        fn n_params(&self) -> usize {
            4
        }
        fn torque_and_gradient(
            &mut self,
            _q: &SVector<f64, 4>,
            _dq: &SVector<f64, 4>,
            _dq_r: &SVector<f64, 4>,
            ddq_r: &SVector<f64, 4>,
            params: &[f64],
            sigma: &SVector<f64, 4>,
            tau: &mut SVector<f64, 4>,
            grad: &mut [f64],
        ) -> Result<()> {
            for i in 0..4 {
                tau[i] = ddq_r[i] * params[i];
                grad[i] = ddq_r[i] * sigma[i];
            }
            Ok(())
        }
    }

    fn gains() -> LeiteGains {
        LeiteGains {
            k_xy: Vector2::from_element(3.0),
            k_a: 3.0,
            k_o: Vector2::new(10.0, 10.0),
            gamma_perp: Vector6::from_element(0.1),
            gamma_z: Vector3::from_element(2e-9),
            gamma_d: vec![0.5; 4],
            k_d: Vector4::from_element(40.0),
            ref_filter_tau: 0.005,
            pinv_eps: 1.0,
            pinv_lambda_max: 0.5,
            pitch_task: Some((2.0, 0.0)),
            tau_limit: Vector4::from_element(1e3),
            sample_timeout: 0.1,
            law: LeiteLaw::Printed,
            robust: RobustGains::default(),
        }
    }

    struct Setup {
        cam: AxisAlignedCamera,
        side: f64,
        a_perp_true: Vector6<f64>,
        a_z_true: Vector3<f64>,
    }

    fn setup() -> Setup {
        let fa = 800.0;
        let phi = 0.5;
        let cam = AxisAlignedCamera::new(
            OpticalAxis::MinusZ,
            phi,
            fa,
            Vector2::new(320.0, 240.0),
            Vector3::new(0.4, -0.05, 2.2),
        )
        .unwrap();
        let side = 0.1;
        let beta = depth_to_area_beta(fa, side).unwrap();
        let l = planar_lengths(&Links::SEED);
        Setup {
            cam,
            side,
            a_perp_true: a_perp(&l, beta, fa, phi).unwrap(),
            a_z_true: a_z(&l, beta).unwrap(),
        }
    }

    fn features(s: &Setup, th: &Vector4<f64>) -> Vector3<f64> {
        s.cam
            .features(
                &gen3::fk(&Links::SEED, th)
                    .unwrap()
                    .fixed_rows::<3>(0)
                    .into_owned(),
                s.side,
            )
            .unwrap()
    }

    /// Runs the controller against a double-integrator arm; returns max |e_xy|, |e_a| over the
    /// last 20 % and the kinematic Lyapunov history.
    fn run(gains: LeiteGains, seconds: f64) -> (f64, f64, f64, LeiteState) {
        let s = setup();
        let l = planar_lengths(&Links::SEED);
        let beta = depth_to_area_beta(800.0, 0.1).unwrap();
        // Initial estimates: lengths +30 %, β −30 %, fα +30 %, φ off by 0.4 rad.
        let ap0 = a_perp(&(l * 1.3), beta * 0.7, 800.0 * 1.3, 0.9).unwrap();
        let az0 = a_z(&(l * 1.3), beta * 0.7).unwrap();
        let masses = [1.0, 2.0, 0.5, 0.3];
        let mut ctl = LeiteController::new(
            gains.clone(),
            OpticalAxis::MinusZ,
            s.cam.o_c,
            PointMasses,
            ap0,
            az0,
            &[0.5, 1.0, 0.25, 0.15],
        )
        .unwrap();
        let mut th = Vector4::new(0.2, 0.3, -1.8, 2.1);
        let mut dth = Vector4::zeros();
        let p0 = features(&s, &th);
        let dt = 1e-3;
        let n = (seconds / dt) as usize;
        let (mut max_xy, mut max_a) = (0.0f64, 0.0f64);
        let mut max_pitch = 0.0f64;
        for k in 0..n {
            let t = k as f64 * dt;
            let w = 0.4;
            let p_vd = p0
                + Vector3::new(
                    30.0 * (w * t).sin() + 15.0,
                    25.0 * (1.0 - (w * t).cos()) - 10.0,
                    150.0 * (0.5 * w * t).sin() + 60.0,
                );
            let dp_vd = Vector3::new(
                30.0 * w * (w * t).cos(),
                25.0 * w * (w * t).sin(),
                150.0 * 0.5 * w * (0.5 * w * t).cos(),
            );
            let meas = features(&s, &th);
            let tau = ctl
                .step(
                    t,
                    dt,
                    &th,
                    &dth,
                    Some((t, meas)),
                    &FeatureReference { p_vd, dp_vd },
                )
                .unwrap();
            if k > n / 2 {
                max_pitch = max_pitch.max((th[1] - th[2] - th[3]).abs());
            }
            if k > n * 4 / 5 {
                let st = ctl.state();
                max_xy = max_xy.max(st.e_xy.norm());
                max_a = max_a.max(st.e_a.abs() / p_vd[2]);
            }
            for i in 0..4 {
                dth[i] += dt * tau[i] / masses[i];
            }
            th += dth * dt;
        }
        (max_xy, max_a, max_pitch, ctl.state().clone())
    }

    #[test]
    fn dynamics_adaptation_step_is_the_euler_step_and_flags_non_finite_results() {
        let mut seed = 0x1234_5678_u64;
        let mut rnd = || crate::gen3::tests::lcg(&mut seed) * 2.0 - 1.0;
        for n in [0, 1, 3, 4, 7, 40, 70] {
            let a: Vec<f64> = (0..n).map(|_| 10.0 * rnd()).collect();
            let g: Vec<f64> = (0..n).map(|_| 1e3 * rnd()).collect();
            let gam: Vec<f64> = (0..n).map(|_| rnd().abs()).collect();
            let dt = 1e-3;
            let mut next = vec![f64::NAN; n];
            assert!(dynamics_adaptation_step(&mut next, &a, &g, &gam, dt));
            for i in 0..n {
                assert_eq!(next[i], a[i] - dt * gam[i] * g[i], "n {n} entry {i}");
            }
            // Any non-finite entry anywhere is reported (and the others still written).
            for i in 0..n {
                for bad in [f64::NAN, f64::INFINITY, f64::NEG_INFINITY] {
                    let mut g2 = g.clone();
                    g2[i] = bad;
                    assert!(!dynamics_adaptation_step(&mut next, &a, &g2, &gam, dt));
                }
                // A finite gradient that overflows â_d.
                let mut g2 = g.clone();
                g2[i] = -f64::MAX;
                let mut gam2 = gam.clone();
                gam2[i] = 1.0;
                assert!(!dynamics_adaptation_step(&mut next, &a, &g2, &gam2, 1e10));
            }
        }
        // Slices of different lengths: the shortest one's.
        let mut next = vec![9.0; 5];
        assert!(dynamics_adaptation_step(
            &mut next, &[1.0; 3], &[4.0; 4], &[1.0; 5], 0.5
        ));
        assert_eq!(next, vec![-1.0, -1.0, -1.0, 9.0, 9.0]);
    }

    #[test]
    fn tracks_image_trajectory_with_unknown_camera_and_dynamics() {
        let (max_xy, max_a, _, st) = run(gains(), 40.0);
        assert!(max_xy < 0.5, "image error over the last 20 %: {max_xy} px");
        assert!(max_a < 0.01, "relative area error: {max_a}");
        assert!(st.e_o.norm() < 0.5, "observer error {}", st.e_o.norm());
    }

    #[test]
    fn pitch_task_keeps_the_target_fronto_parallel() {
        let (_, _, pitch, _) = run(gains(), 20.0);
        let mut g = gains();
        g.pitch_task = None;
        let (err_free, _, pitch_free, _) = run(g, 20.0);
        assert!(
            pitch < 0.05,
            "pitch held: max |φ| = {pitch}, free {pitch_free}"
        );
        // Without the task the redundant direction is free and the pitch drifts away.
        assert!(
            pitch_free > 2.0 * pitch,
            "pitch without the task: {pitch_free} (with: {pitch})"
        );
        assert!(err_free.is_finite());
    }

    #[test]
    fn bad_input_is_an_error() {
        let s = setup();
        let mut ctl = LeiteController::new(
            gains(),
            OpticalAxis::MinusZ,
            s.cam.o_c,
            PointMasses,
            s.a_perp_true,
            s.a_z_true,
            &[1.0; 4],
        )
        .unwrap();
        let r = FeatureReference {
            p_vd: Vector3::new(320.0, 240.0, 1000.0),
            dp_vd: Vector3::zeros(),
        };
        let th = Vector4::zeros();
        assert!(ctl.step(0.0, 0.0, &th, &th, None, &r).is_err());
        assert!(ctl
            .step(0.0, 1e-3, &Vector4::from_element(f64::NAN), &th, None, &r)
            .is_err());
        assert!(matches!(
            ctl.step(
                0.0,
                1e-3,
                &th,
                &th,
                Some((0.0, Vector3::new(1.0, 1.0, -3.0))),
                &r
            ),
            Err(UvsError::Domain { arg: "sample", .. })
        ));
        assert!(LeiteController::new(
            gains(),
            OpticalAxis::MinusZ,
            s.cam.o_c,
            PointMasses,
            s.a_perp_true,
            s.a_z_true,
            &[1.0; 3]
        )
        .is_err());
    }

    #[test]
    fn target_lost_stops_the_visual_loop_and_brings_the_arm_to_rest() {
        let s = setup();
        let mut g = gains();
        g.pitch_task = None;
        let masses = [1.0, 2.0, 0.5, 0.3];
        let mut ctl = LeiteController::new(
            g,
            OpticalAxis::MinusZ,
            s.cam.o_c,
            PointMasses,
            s.a_perp_true,
            s.a_z_true,
            &masses,
        )
        .unwrap();
        let mut th = Vector4::new(0.2, 0.3, -1.8, 2.1);
        let mut dth = Vector4::zeros();
        let r = FeatureReference {
            p_vd: features(&s, &th) + Vector3::new(40.0, -20.0, 0.0),
            dp_vd: Vector3::zeros(),
        };
        let dt = 1e-3;
        let mut a_perp_at_loss = s.a_perp_true;
        for k in 0..3000 {
            let t = k as f64 * dt;
            // The target is seen for 0.5 s, then lost for good.
            let sample = (t < 0.5).then(|| (t, features(&s, &th)));
            let tau = ctl.step(t, dt, &th, &dth, sample, &r).unwrap();
            if k == 700 {
                assert!(!ctl.state().vision_ok);
                assert_eq!(ctl.state().u, Vector4::zeros());
                a_perp_at_loss = ctl.state().a_perp;
            }
            for i in 0..4 {
                dth[i] += dt * tau[i] / masses[i];
            }
            th += dth * dt;
        }
        assert_eq!(
            ctl.state().a_perp,
            a_perp_at_loss,
            "adaptation frozen while blind"
        );
        assert!(dth.norm() < 1e-3, "arm at rest: |dθ| = {}", dth.norm());
    }

    /// The robust law on the double integrator: a start 30 px off the trajectory, one +300 px
    /// detection at 10 s (rejected by the gate, R7) and a 3 s occlusion from 15 s (hold, then a
    /// smooth resume, R8): it still tracks to < 0.5 px over the last 20 %.
    #[test]
    fn robust_law_rejects_an_outlier_and_survives_an_occlusion() {
        let s = setup();
        let l = planar_lengths(&Links::SEED);
        let beta = depth_to_area_beta(800.0, 0.1).unwrap();
        let ap0 = a_perp(&(l * 1.3), beta * 0.7, 800.0 * 1.3, 0.9).unwrap();
        let az0 = a_z(&(l * 1.3), beta * 0.7).unwrap();
        let mut g = gains();
        g.law = LeiteLaw::Robust;
        let masses = [1.0, 2.0, 0.5, 0.3];
        let mut ctl = LeiteController::new(
            g,
            OpticalAxis::MinusZ,
            s.cam.o_c,
            PointMasses,
            ap0,
            az0,
            &[0.5, 1.0, 0.25, 0.15],
        )
        .unwrap();
        let mut th = Vector4::new(0.2, 0.3, -1.8, 2.1);
        let mut dth = Vector4::zeros();
        let p0 = features(&s, &th) + Vector3::new(30.0, 0.0, 0.0);
        let dt = 1e-3;
        let n = 30_000;
        let mut max_xy = 0.0f64;
        let mut max_jump = 0.0f64;
        let mut last_u = Vector4::zeros();
        for k in 0..n {
            let t = k as f64 * dt;
            let w = 0.4;
            let p_vd = p0 + Vector3::new(30.0 * (w * t).sin(), 25.0 * (1.0 - (w * t).cos()), 0.0);
            let dp_vd = Vector3::new(30.0 * w * (w * t).cos(), 25.0 * w * (w * t).sin(), 0.0);
            let meas = features(&s, &th);
            let sample = if k == 10_000 {
                Some((t, meas + Vector3::new(300.0, 0.0, 0.0)))
            } else if (15_000..18_000).contains(&k) {
                None
            } else {
                Some((t, meas))
            };
            let tau = ctl
                .step(t, dt, &th, &dth, sample, &FeatureReference { p_vd, dp_vd })
                .unwrap();
            let u = ctl.state().u;
            if k > 100 {
                max_jump = max_jump.max((u - last_u).amax());
            }
            last_u = u;
            if k > n * 4 / 5 {
                let e = meas - p_vd;
                max_xy = max_xy.max(Vector2::new(e.x, e.y).norm());
            }
            for i in 0..4 {
                dth[i] += dt * tau[i] / masses[i];
            }
            th += dth * dt;
        }
        let ev = *ctl.events();
        assert_eq!(ev.frames_outlier, 1, "{ev:?}");
        assert_eq!(ev.vision_lost, 1, "{ev:?}");
        assert!(ev.hold_steps >= 2900, "{ev:?}");
        assert!(max_xy < 0.5, "image error over the last 20 %: {max_xy} px");
        assert!(max_jump < 0.2, "u jumped by {max_jump} rad/s in one period");
    }
}
