//! Visual-servo control laws and the pieces they share.
//!
//! * [`servo`] — the one interface every law implements ([`servo::Servo`]), its frame,
//!   desired features and telemetry.
//! * [`registry`] — the laws by name (`controller.kind`), each with its config and builder.
//! * [`leite`] — Leite–Lizarralde Table 1: kinematic visual-servo law with adaptive observer and
//!   adaptation laws, in cascade with a Slotine–Li adaptive torque law (the reduced Gen3).
//! * [`wang_liu`] — Wang & Liu eqs. (32)–(34) on any arm of 1–7 joints.
//! * [`ibvs`] — the calibrated IBVS + computed-torque baseline on any arm of 1–7 joints.
//! * [`joint_tracking`] — computed-torque tracking of a joint-space trajectory (the exciting
//!   trajectory of identification before servoing), no vision.
//!
//! Each controller is a model (gains, limits; immutable) plus a state that `step` advances once
//! per control period, allocating nothing and never panicking.

pub mod ibvs;
pub mod joint_tracking;
pub mod leite;
pub mod registry;
pub mod safety;
pub mod servo;
pub mod wang_liu;

use crate::dynamics::{self, Data, Model};
use crate::error::{check_finite, check_len, Result, UvsError};
use nalgebra::{Matrix3, Matrix3x4, Matrix4x3, SVector};

/// The robot-dynamics side of an adaptive torque law: the Slotine–Li regressor
/// `Y(q, q̇, q̇_r, q̈_r)` with `Y π = M(q) q̈_r + C(q, q̇) q̇_r + g(q)`, used only through the two
/// products an adaptive law needs. Implementations must not allocate.
pub trait SlotineLiRegressor<const N: usize> {
    /// Number of dynamic parameters `π`.
    fn n_params(&self) -> usize;

    /// Writes `τ = Y(q, q̇, q̇_r, q̈_r) params` to `tau` and `Yᵀ σ` to `grad` (length
    /// [`SlotineLiRegressor::n_params`]).
    #[allow(clippy::too_many_arguments)]
    fn torque_and_gradient(
        &mut self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        dq_r: &SVector<f64, N>,
        ddq_r: &SVector<f64, N>,
        params: &[f64],
        sigma: &SVector<f64, N>,
        tau: &mut SVector<f64, N>,
        grad: &mut [f64],
    ) -> Result<()>;

    /// [`SlotineLiRegressor::torque_and_gradient`] where `known[i]`, when given, is `q[i]`'s
    /// sine and cosine to rounding (computed elsewhere in the same step), for an
    /// implementation that can use it; the default ignores it.
    #[allow(clippy::too_many_arguments)]
    fn torque_and_gradient_with_sin_cos(
        &mut self,
        known: &[Option<(f64, f64)>; N],
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        dq_r: &SVector<f64, N>,
        ddq_r: &SVector<f64, N>,
        params: &[f64],
        sigma: &SVector<f64, N>,
        tau: &mut SVector<f64, N>,
        grad: &mut [f64],
    ) -> Result<()> {
        let _ = known;
        self.torque_and_gradient(q, dq, dq_r, ddq_r, params, sigma, tau, grad)
    }
}

/// Feature points fixed in one link of a known kinematic model: their base-frame positions
/// `x_i` and 3×n position Jacobians `J_i` (`ẋ_i = J_i q̇`) at a configuration — what the
/// point-feature controllers need each period. Preallocated; `evaluate` allocates nothing.
pub struct LinkPoints {
    kin: Model,
    data: Data,
    link: usize,
    points: [[f64; 3]; crate::wang_liu::K_MAX],
    k: usize,
    /// The fixed-size Slotine–Li kernel of `kin` (arms of 1–7 joints).
    kernel: Option<dynamics::ChainKernel>,
}

impl LinkPoints {
    /// `points` (at most `K_MAX`) are given in the frame of link `link` of `kin`.
    pub fn new(kin: Model, link: &str, points: &[[f64; 3]]) -> Result<Self> {
        if points.is_empty() || points.len() > crate::wang_liu::K_MAX {
            return Err(UvsError::Domain {
                arg: "points",
                reason: "between 1 and 8 feature points",
            });
        }
        for p in points {
            check_finite("points", p)?;
        }
        let link = kin.link_index(link)?;
        let mut pts = [[0.0; 3]; crate::wang_liu::K_MAX];
        pts[..points.len()].copy_from_slice(points);
        let data = Data::new(&kin);
        let kernel = dynamics::ChainKernel::new(&kin)?;
        Ok(LinkPoints {
            kin,
            data,
            link,
            points: pts,
            k: points.len(),
            kernel,
        })
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.k
    }

    /// Whether there are no points (never true for a constructed value).
    pub fn is_empty(&self) -> bool {
        self.k == 0
    }

    /// The kinematic model.
    pub fn model(&self) -> &Model {
        &self.kin
    }

    /// A workspace of the model, for other algorithms on it.
    pub fn model_and_data(&mut self) -> (&Model, &mut Data) {
        (&self.kin, &mut self.data)
    }

    /// Writes `x_i` and `J_i` (columns beyond the model's dof left zero) for the first
    /// [`LinkPoints::len`] entries of `x` and `j`.
    pub fn evaluate(
        &mut self,
        q: &[f64],
        x: &mut [nalgebra::Vector3<f64>],
        j: &mut [crate::wang_liu::PointJacobian],
    ) -> Result<()> {
        check_len("x", self.k, x.len().min(self.k))?;
        check_len("j", self.k, j.len().min(self.k))?;
        // One kinematic pass for the link pose and all k Jacobians.
        dynamics::link_points_jacobians(
            &self.kin,
            &mut self.data,
            q,
            self.link,
            &self.points[..self.k],
            &mut x[..self.k],
            &mut j[..self.k],
        )
    }

    /// The Slotine–Li products `τ = Y(q, q̇, q̇_r, q̈_r) π` and `Yᵀσ` on the kinematic model
    /// (as [`ChainRegressor::torque_and_gradient`]), by the fixed-size
    /// [`dynamics::SlotineLiKernel`] (Wang & Liu eqs. (10), (33)–(34): `F φ̂` and `Fᵀ s_q`).
    #[allow(clippy::too_many_arguments)]
    pub fn torque_and_gradient(
        &mut self,
        q: &[f64],
        dq: &[f64],
        dq_r: &[f64],
        ddq_r: &[f64],
        params: &[f64],
        sigma: &[f64],
        tau: &mut [f64],
        grad: &mut [f64],
    ) -> Result<()> {
        // The fixed-size kernel, on the joint rotations of the workspace when it holds the
        // kinematics at this q (`evaluate` computed them for the point Jacobians), else on its
        // own from sin/cos; the slice-based pass for a slice of another length (its error).
        if let Some(k) = &self.kernel {
            let r = match dynamics::cached_joint_transforms(&self.kin, &self.data, q) {
                Some(rot) => k.torque_and_gradient_with_rotations(
                    rot, q, dq, dq_r, ddq_r, params, sigma, tau, grad,
                ),
                None => k.torque_and_gradient(q, dq, dq_r, ddq_r, params, sigma, tau, grad),
            };
            if let Some(r) = r {
                return r;
            }
        }
        dynamics::slotine_li_and_transpose_mul(
            &self.kin,
            &mut self.data,
            q,
            dq,
            dq_r,
            ddq_r,
            Some(params),
            sigma,
            tau,
            grad,
        )
    }
}

/// The Slotine–Li products of a [`dynamics::Model`] with any number of active joints (slices of
/// length `dof`): `τ = Y(q, q̇, q̇_r, q̈_r) π` and `Yᵀσ` in one kinematic and one forward pass.
pub struct ChainRegressor {
    model: Model,
    data: Data,
}

impl ChainRegressor {
    pub fn new(model: Model) -> Result<Self> {
        let data = Data::new(&model);
        Ok(ChainRegressor { model, data })
    }

    /// The wrapped model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// Number of dynamic parameters.
    pub fn n_params(&self) -> usize {
        self.model.parameters().len()
    }

    /// Writes `Y π` to `tau` and `Yᵀσ` to `grad`.
    #[allow(clippy::too_many_arguments)]
    pub fn torque_and_gradient(
        &mut self,
        q: &[f64],
        dq: &[f64],
        dq_r: &[f64],
        ddq_r: &[f64],
        params: &[f64],
        sigma: &[f64],
        tau: &mut [f64],
        grad: &mut [f64],
    ) -> Result<()> {
        dynamics::slotine_li_and_transpose_mul(
            &self.model,
            &mut self.data,
            q,
            dq,
            dq_r,
            ddq_r,
            Some(params),
            sigma,
            tau,
            grad,
        )
    }
}

/// Secondary task of a redundant arm (more joints than image constraints): the joint velocity
/// `q̇₀ = −k (q − q_mid) / r²` (per joint, `q_mid` and `r` the middle and half-width of its
/// range) that keeps the joints near the middle of their range, projected into the null space of
/// the image Jacobian by the law. This is the gradient `−k ∇H` of `H(q) = ½ Σ ((q − q_mid)/r)²`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NullSpaceTask {
    pub gain: f64,
    pub mid: [f64; crate::wang_liu::N_MAX],
    pub half_range: [f64; crate::wang_liu::N_MAX],
    pub n: usize,
}

impl NullSpaceTask {
    /// From the joint limits of a model; continuous joints (infinite range) get a half-range of
    /// π around 0.
    pub fn from_limits(gain: f64, limits: &[dynamics::JointLimits]) -> Result<Self> {
        let n = limits.len();
        if n > crate::wang_liu::N_MAX || !(gain.is_finite() && gain >= 0.0) {
            return Err(UvsError::Domain {
                arg: "null_space_gain",
                reason: "must be finite and non-negative (at most 7 joints)",
            });
        }
        let mut mid = [0.0; crate::wang_liu::N_MAX];
        let mut half = [1.0; crate::wang_liu::N_MAX];
        for (i, l) in limits.iter().enumerate() {
            if l.lower.is_finite() && l.upper.is_finite() && l.upper > l.lower {
                mid[i] = 0.5 * (l.lower + l.upper);
                half[i] = 0.5 * (l.upper - l.lower);
            } else {
                mid[i] = 0.0;
                half[i] = std::f64::consts::PI;
            }
        }
        Ok(NullSpaceTask {
            gain,
            mid,
            half_range: half,
            n,
        })
    }

    /// The posture task: `H(q) = ½ Σ ((q − q_target)/r)²`, the same per-joint weights `1/r²`
    /// as [`Self::from_limits`] but centred on `target` (e.g. the initial configuration, where
    /// the scene was set up and the target is seen well) instead of the middle of each range.
    pub fn toward(gain: f64, target: &[f64], limits: &[dynamics::JointLimits]) -> Result<Self> {
        let mut task = Self::from_limits(gain, limits)?;
        check_len("null_space target", task.n, target.len())?;
        check_finite("null_space target", target)?;
        task.mid[..task.n].copy_from_slice(target);
        Ok(task)
    }

    fn check(&self, n: usize) -> Result<()> {
        check_len("null_space", n, self.n)
    }

    /// `q̇₀(q)`, written to `out` (length n).
    pub fn velocity(&self, q: &[f64], out: &mut [f64]) {
        for i in 0..self.n.min(q.len()).min(out.len()) {
            let r = self.half_range[i];
            out[i] = -self.gain * (q[i] - self.mid[i]) / (r * r);
        }
    }
}

/// Clamps each torque to `±limit` (slices of equal length); returns whether any was clamped.
pub fn saturate_slice(tau: &mut [f64], limits: &[f64]) -> bool {
    let mut clamped = false;
    for (t, l) in tau.iter_mut().zip(limits.iter()) {
        if t.abs() > *l {
            *t = t.signum() * *l;
            clamped = true;
        }
    }
    clamped
}

/// A [`SlotineLiRegressor`] over a [`dynamics::Model`] of `N` active joints, with a per-joint sign
/// map between the controller's joint convention and the model's (`q = sign ∘ θ`; e.g. the
/// Gen3's `q4 = −θ4`, `q6 = −θ6`). Then `Y_θ(θ, …) = S Y_q(Sθ, …)` with `S = diag(sign)`, so
/// `τ_θ = S τ_q` and `Y_θᵀσ = Y_qᵀ(Sσ)`.
pub struct ModelRegressor<const N: usize> {
    model: Model,
    sign: SVector<f64, N>,
    kernel: dynamics::SlotineLiKernel<N>,
}

impl<const N: usize> ModelRegressor<N> {
    /// Wraps a model whose dof is `N`; `sign` entries must be ±1.
    pub fn new(model: Model, sign: SVector<f64, N>) -> Result<Self> {
        check_len("model.dof", N, model.dof())?;
        if sign.iter().any(|s| *s != 1.0 && *s != -1.0) {
            return Err(UvsError::Domain {
                arg: "sign",
                reason: "entries must be +1 or -1",
            });
        }
        let kernel = dynamics::SlotineLiKernel::new(&model, &sign.data.0[0])?;
        Ok(ModelRegressor {
            model,
            sign,
            kernel,
        })
    }

    /// The wrapped model.
    pub fn model(&self) -> &Model {
        &self.model
    }

    /// The sign map `q = sign ∘ θ`.
    pub fn sign(&self) -> &SVector<f64, N> {
        &self.sign
    }
}

impl<const N: usize> SlotineLiRegressor<N> for ModelRegressor<N> {
    fn n_params(&self) -> usize {
        self.model.parameters().len()
    }

    fn torque_and_gradient(
        &mut self,
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        dq_r: &SVector<f64, N>,
        ddq_r: &SVector<f64, N>,
        params: &[f64],
        sigma: &SVector<f64, N>,
        tau: &mut SVector<f64, N>,
        grad: &mut [f64],
    ) -> Result<()> {
        // One kinematic, one forward and one backward pass for both products, on stack
        // arrays, with the sign map folded into the kernel's axes.
        self.kernel.torque_and_gradient(
            &q.data.0[0],
            &dq.data.0[0],
            &dq_r.data.0[0],
            &ddq_r.data.0[0],
            params,
            &sigma.data.0[0],
            &mut tau.data.0[0],
            grad,
        )
    }

    fn torque_and_gradient_with_sin_cos(
        &mut self,
        known: &[Option<(f64, f64)>; N],
        q: &SVector<f64, N>,
        dq: &SVector<f64, N>,
        dq_r: &SVector<f64, N>,
        ddq_r: &SVector<f64, N>,
        params: &[f64],
        sigma: &SVector<f64, N>,
        tau: &mut SVector<f64, N>,
        grad: &mut [f64],
    ) -> Result<()> {
        // The kernel's angles are θ itself (the sign map is folded into its axes).
        self.kernel.torque_and_gradient_with_sin_cos(
            known,
            &q.data.0[0],
            &dq.data.0[0],
            &dq_r.data.0[0],
            &ddq_r.data.0[0],
            params,
            &sigma.data.0[0],
            &mut tau.data.0[0],
            grad,
        )
    }
}

/// Damped right pseudo-inverse `Jᵀ (J Jᵀ + λ² I)⁻¹` of a 3×4 matrix.
///
/// The damping follows Nakamura–Hanafusa / Chiaverini: with `σ_min` the smallest singular value
/// of `J`, `λ² = 0` when `σ_min ≥ ε` and `λ² = λ_max² (1 − (σ_min/ε)²)` below, so the inverse is the
/// exact Moore–Penrose inverse away from singularities and stays bounded by `1/(2λ)` near them.
/// Returns the inverse and the `λ²` used.
pub fn damped_right_pinv_3x4(
    j: &Matrix3x4<f64>,
    eps: f64,
    lambda_max: f64,
) -> Result<(Matrix4x3<f64>, f64)> {
    check_finite("jacobian", j.as_slice())?;
    let jjt: Matrix3<f64> = j * j.transpose();
    // Only the smallest eigenvalue is needed: the eigenvalue-only iteration (the same
    // rotations as the full decomposition, without accumulating the eigenvectors).
    let smin2 = jjt.symmetric_eigenvalues().min().max(0.0);
    let smin = smin2.sqrt();
    let lambda2 = if smin >= eps {
        0.0
    } else {
        lambda_max * lambda_max * (1.0 - (smin / eps).powi(2))
    };
    let reg = jjt + Matrix3::identity() * lambda2;
    let inv = reg.try_inverse().ok_or(UvsError::Singular {
        what: "image Jacobian (damped)",
    })?;
    let out = j.transpose() * inv;
    check_finite("jacobian pseudo-inverse", out.as_slice()).map_err(|_| UvsError::Singular {
        what: "image Jacobian",
    })?;
    Ok((out, lambda2))
}

/// Clamps each torque to `±limit`; returns whether any was clamped.
pub fn saturate<const N: usize>(tau: &mut SVector<f64, N>, limits: &SVector<f64, N>) -> bool {
    let mut clamped = false;
    for (t, l) in tau.iter_mut().zip(limits.iter()) {
        if t.abs() > *l {
            *t = t.signum() * *l;
            clamped = true;
        }
    }
    clamped
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The posture task is the gradient of `½Σ((q − q_target)/r)²` scaled by `−k`, with the
    /// range weights of the centring task (π for a continuous joint), and refuses a target of
    /// the wrong length or with a non-finite entry.
    #[test]
    fn null_space_task_toward_a_target_is_the_weighted_gradient() {
        let lim = |lower: f64, upper: f64| dynamics::JointLimits {
            lower,
            upper,
            effort: 10.0,
            velocity: 1.0,
        };
        let limits = [
            lim(-2.0, 2.0),
            lim(-1.0, 3.0),
            lim(f64::NEG_INFINITY, f64::INFINITY),
        ];
        let target = [0.5, -0.25, 1.0];
        let task = NullSpaceTask::toward(3.0, &target, &limits).unwrap();
        let q = [1.0, 0.75, -2.0];
        let mut out = [0.0; 3];
        task.velocity(&q, &mut out);
        let pi2 = std::f64::consts::PI * std::f64::consts::PI;
        let want = [-3.0 * 0.5 / 4.0, -3.0 * 1.0 / 4.0, -3.0 * -3.0 / pi2];
        for (o, w) in out.iter().zip(want) {
            assert!((o - w).abs() < 1e-15, "{out:?} vs {want:?}");
        }
        // at the target it is zero; the centring task pulls towards the middle instead
        task.velocity(&target, &mut out);
        assert_eq!(out, [0.0; 3]);
        let centre = NullSpaceTask::from_limits(3.0, &limits).unwrap();
        centre.velocity(&target, &mut out);
        assert!(
            (out[0] + 3.0 * 0.5 / 4.0).abs() < 1e-15 && (out[1] - 3.0 * 1.25 / 4.0).abs() < 1e-15
        );
        assert!(NullSpaceTask::toward(3.0, &target[..2], &limits).is_err());
        assert!(NullSpaceTask::toward(3.0, &[0.0, f64::NAN, 0.0], &limits).is_err());
        assert!(NullSpaceTask::toward(-1.0, &target, &limits).is_err());
    }

    #[test]
    fn pinv_is_exact_away_from_singularity_and_bounded_near_it() {
        let j = Matrix3x4::new(1.0, 0.2, -0.3, 0.1, 0.0, 1.5, 0.4, -0.2, 0.3, 0.1, 2.0, 0.5);
        let (p, l2) = damped_right_pinv_3x4(&j, 1e-3, 0.05).unwrap();
        assert_eq!(l2, 0.0);
        assert!((j * p - Matrix3::identity()).abs().max() < 1e-12);
        // Rank-2 matrix: the third row is a combination of the first two.
        let mut s = j;
        let r = s.row(0) * 0.5 + s.row(1) * 2.0;
        s.set_row(2, &r);
        let (p, l2) = damped_right_pinv_3x4(&s, 1e-2, 0.05).unwrap();
        assert!(l2 > 0.0);
        assert!(p.norm() < 4.0 / 0.05, "bounded: {}", p.norm());
        assert!(damped_right_pinv_3x4(&Matrix3x4::from_element(f64::NAN), 1e-3, 0.1).is_err());
    }

    #[test]
    fn eigenvalue_only_iteration_equals_the_full_decomposition() {
        let j = Matrix3x4::new(1.0, 0.2, -0.3, 0.1, 0.0, 1.5, 0.4, -0.2, 0.3, 0.1, 2.0, 0.5);
        for k in 0..20 {
            let jk = j.map(|v| v * (1.0 + 0.1 * k as f64))
                + Matrix3x4::from_fn(|r, c| ((r * 4 + c + k) as f64 * 0.37).sin() * 0.2);
            let jjt = jk * jk.transpose();
            let full = nalgebra::SymmetricEigen::new(jjt).eigenvalues;
            let only = jjt.symmetric_eigenvalues();
            assert_eq!(full.min().to_bits(), only.min().to_bits());
        }
    }

    #[test]
    fn saturation_clamps_symmetrically() {
        let mut t = SVector::<f64, 3>::new(50.0, -50.0, 1.0);
        assert!(saturate(&mut t, &SVector::<f64, 3>::new(39.0, 39.0, 9.0)));
        assert_eq!(t, SVector::<f64, 3>::new(39.0, -39.0, 1.0));
    }
}
