//! Wang & Liu, *Uncalibrated Dynamic Visual Tracking of Manipulators* — the kinematic / vision
//! side of the adaptive controller (seed `001`), independent of any robot model.
//!
//! Every period the caller supplies plain matrices: for each feature point `i` its position
//! `x_i` (base frame, the homogeneous 1 is implicit), its 3×n position Jacobian `J_i`
//! (`ẋ_i = J_i q̇`), the image point `y_i` (pixels) and its estimated velocity `ẏ_i`
//! (see [`velocity`]), the joint velocity `q̇` and the desired `y_id`, `ẏ_id`.
//!
//! * [`kernels`] — eqs. (2)–(8), (11)–(14), (17), (20)–(22), (28)–(31), (32)–(34), (38): one
//!   function per equation.
//! * [`pinv`] — the Moore–Penrose pseudo-inverse of eqs. (15)–(16) for `2k > n` *and* `2k ≤ n`,
//!   damped near singularity.
//! * [`potential`] — the rank-3 potential of eqs. (26)–(27) with `p(θ̂) = det(M̂₁:₃,₁:₃)`.
//! * [`velocity`] — alpha–beta image-velocity estimator (camera rate, latency, missing frames).
//! * [`controller`] — [`WangLiu`]: model + preallocated data + state, one `step` per period.
//!
//! Sizes are runtime values with fixed capacity: `1 ≤ n ≤` [`N_MAX`] joints and
//! `1 ≤ k ≤` [`K_MAX`] points. Unused rows/columns of the fixed-capacity matrices are zero.
//! Nothing here allocates after construction (proven by `tests/wang_liu_alloc.rs`).
//!
//! See `docs/theory.md (Wang & Liu section)` for the derivations and `docs/seed-errata.md (Wang & Liu section)` for the
//! printed formulas that lost against tests.

pub mod controller;
pub mod kernels;
pub mod pinv;
pub mod potential;
pub mod velocity;

#[cfg(test)]
mod robust_tests;
#[cfg(test)]
mod sim_tests;
#[cfg(test)]
mod tests;
#[cfg(test)]
mod value_tests;

pub use controller::{
    dead_zone, nominal_references, nominal_references_floored, null_space_projection, prior_metric,
    project_theta, rank_guard, velocity_prediction_error, AdaptiveLaw, InformationFilter,
    LawEvents, NominalReferences, RobustParams, StepInput, WangLiu, WangLiuData, WangLiuGains,
    WangLiuModel,
};
pub use kernels::*;
pub use pinv::{Pinv, PinvConfig};
pub use potential::PotentialParams;
pub use velocity::{
    AlphaBetaConfig, GateOutcome, ImagePointTracker, ImageVelocityEstimator, InnovationGate,
    TrackerStart,
};

use nalgebra::{SMatrix, SVector};

use crate::error::{Result, UvsError};

/// Number of unknown projection parameters θ (m34 is fixed).
pub const N_THETA: usize = 11;
/// Maximum number of joints `n`.
pub const N_MAX: usize = 7;
/// Maximum number of feature points `k`.
pub const K_MAX: usize = 8;
/// Maximum number of image rows `2k`.
pub const R_MAX: usize = 2 * K_MAX;

/// θ = (m11, m12, m13, m14, m21, m22, m23, m24, m31, m32, m33) in the printed order.
pub type Theta = SVector<f64, N_THETA>;
/// 3×n position Jacobian of one feature point (columns `n..N_MAX` unused, must be zero).
pub type PointJacobian = SMatrix<f64, 3, N_MAX>;
/// Combined depth-independent image Jacobian `Q` (2k×n used).
pub type QMatrix = SMatrix<f64, R_MAX, N_MAX>;
/// A 2×11 regressor block (D_i, W_i, G_i).
pub type RowRegressor = SMatrix<f64, 2, N_THETA>;
/// 2k×11 stacked regressor.
pub type StackedRegressor = SMatrix<f64, R_MAX, N_THETA>;
/// 11×2k regressor `Y` of eq. (21).
pub type YMatrix = SMatrix<f64, N_THETA, R_MAX>;
/// n×11 regressor `L` of eq. (22).
pub type LMatrix = SMatrix<f64, N_MAX, N_THETA>;
/// n×2k pseudo-inverse `Q⁺`.
pub type PinvMatrix = SMatrix<f64, N_MAX, R_MAX>;
/// Joint-space vector (n used).
pub type JointVector = SVector<f64, N_MAX>;
/// Stacked image-space vector (2k used).
pub type ImageVector = SVector<f64, R_MAX>;

/// `v.is_finite() && v > 0.0` as one integer comparison: the positive finite doubles are
/// exactly the bit patterns `1 ..= f64::MAX.to_bits()` (`+0`, the negatives, the infinities and
/// every NaN fall outside). LLVM expands the float form into some twenty instructions of class
/// tests (test: `positive_finite_is_the_float_test_on_every_class`).
#[inline(always)]
pub(crate) fn positive_finite(v: f64) -> bool {
    v.to_bits().wrapping_sub(1) < f64::MAX.to_bits()
}

/// `v.is_finite()` as one integer comparison on the magnitude bits (the float form combined
/// with other comparisons is expanded by LLVM into class tests; test:
/// `positive_finite_is_the_float_test_on_every_class`).
#[inline(always)]
pub(crate) fn finite(v: f64) -> bool {
    (v.to_bits() & !(1u64 << 63)) < f64::INFINITY.to_bits()
}

/// The runtime sizes: `k` feature points, `n` joints.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Dims {
    k: usize,
    n: usize,
}

impl Dims {
    /// Validates `1 ≤ k ≤ K_MAX` and `1 ≤ n ≤ N_MAX`.
    pub fn new(k: usize, n: usize) -> Result<Self> {
        if k == 0 || k > K_MAX {
            return Err(UvsError::Domain {
                arg: "k",
                reason: "number of feature points must be in 1..=8",
            });
        }
        if n == 0 || n > N_MAX {
            return Err(UvsError::Domain {
                arg: "n",
                reason: "number of joints must be in 1..=7",
            });
        }
        Ok(Self { k, n })
    }
    /// Number of feature points.
    #[inline]
    pub fn k(&self) -> usize {
        self.k
    }
    /// Number of joints.
    #[inline]
    pub fn n(&self) -> usize {
        self.n
    }
    /// Number of image rows `2k`.
    #[inline]
    pub fn rows(&self) -> usize {
        2 * self.k
    }
}
