//! The Wang & Liu kinematic/vision controller: model (gains, m34, sizes) + preallocated data +
//! state (θ̂, the q̈_r filter). One [`WangLiu::step`] per control period computes eqs.
//! (11)–(17), (26), (28), the image part of (34) and the rate (32), then integrates θ̂.
//!
//! Composition with the dynamics regressor (another module) per period:
//!
//! ```text
//! ctl.step(&input, dt)?;                    // q̇_r, q̈_r, s_q, τ_img; θ̂ ← θ̂ + dt θ̂̇
//! let fphi = F(q, q̇, ctl.qdot_r(), ctl.qddot_r()) φ̂;          // dynamics module
//! ctl.torque(&fphi, &mut tau)?;              // τ = Fφ̂ − (K1 + K2‖∂U/∂θ̂‖) s_q − Q̂ᵀK3ĥ
//! dynamics_parameter_rate(&F, n, ctl.s_q(), &k4, &mut phi_rate)?;   // eq. (33)
//! ```
//!
//! `q̈_r` (needed by F) is the time derivative of `q̇_r`, obtained by a first-order filtered
//! ("dirty") backward difference, `D(s) = s/(τ_d s + 1)` discretised by backward Euler:
//! `q̈_r,k = (τ_d q̈_r,k−1 + (q̇_r,k − q̇_r,k−1)) / (τ_d + dt)` (`τ_d = 0`: plain backward
//! difference; the first step gives 0). `ÿ_d` is therefore not needed.
//!
//! θ̂ is integrated by explicit Euler with the rate evaluated at the current sample (outputs of
//! a step correspond to θ̂ *before* the update).

use nalgebra::{SMatrix, Vector2, Vector3};

use super::kernels::{
    adaptive_rate, bracket_regressor, combined_matrix_q, combined_matrix_q_block, depth,
    depth_weighted_sliding, image_error, image_feedback_torque, image_sliding, projection_error,
    projection_error_term, reference_image_velocity,
};
use super::pinv::{Pinv, PinvConfig};
use super::potential::{
    potential_gradient, singularity_measure, singularity_measure_gradient, PotentialParams,
};
use super::{
    finite, positive_finite, Dims, ImageVector, JointVector, PointJacobian, QMatrix, Theta, K_MAX,
    N_THETA,
};
use crate::error::{all_finite, check_finite, check_len, Result, UvsError};

/// Which form of the adaptive rule (32) is integrated.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AdaptiveLaw {
    /// The implementable exact law (default): `θ̂̇ = −Γ⁻¹{Ŷ ĥ + Σ WᵀB1e + B2‖s_q‖²∂U/∂θ̂}` with
    /// `Ŷ = Y` of eq. (21) built from the bracket regressor with the *measured* `ẏ_i` and applied
    /// to the *estimated-depth* `ĥ` used by the control law. Then `s_qᵀQ̂ᵀK3ĥ = ĥᵀΠK3ĥ − ΔθᵀŶĥ`
    /// holds exactly, the `L` term (22) is not needed and V̇ of (43) is recovered.
    Implementable,
    /// The printed eq. (32) with the unknown true depths of `h` replaced by the estimates:
    /// `Y(ẏ_r) ĥ + Lᵀ s_q + …` (the cancellation is then only approximate).
    Printed,
    /// The robust law (the scenarios' default, `docs/theory.md`, "The robust law"): the camera
    /// estimate descends the projection error only, through a noise-sized dead zone, and is
    /// projected (Γ-metric) onto a convex set of physically meaningful parameters,
    /// `θ̂_{k+1} = Proj_Ω(θ̂_k − dt Γ⁻¹{Σ W_jᵀB1 DZ(e_j) + B2‖s_q‖²∂U/∂θ̂})`, Ω = {points at
    /// least `z_min` in front of the estimated camera} ∩ {‖θ̂ − θ̂(0)‖_Γ ≤ R}. No `ẏ` enters θ̂̇,
    /// so `½ΔθᵀΓΔθ` is non-increasing by itself; the hot path regularises instead of erroring
    /// (depth floor, damped pseudo-inverse) and counts what it did ([`LawEvents`]).
    Robust,
}

/// Settings of [`AdaptiveLaw::Robust`] (ignored by the other laws).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobustParams {
    /// `z_min = min_depth_ratio · z_ref`, `z_ref` the smallest estimated depth at the first
    /// step (|m34| if that is not positive): the depth half-spaces of Ω.
    pub min_depth_ratio: f64,
    /// `R = ball_ratio · ‖θ̂(0)‖_Γ`, the radius of the Γ-ball of Ω around θ̂(0).
    pub ball_ratio: f64,
    /// Dead zone of the projection error of point i: `d_i = ĉz_i (dead_zone_px + dead_zone_sigmas · σ̂ √2)`
    /// with σ̂ the measured image noise (px per coordinate, [`WangLiu::set_noise_level`]).
    pub dead_zone_sigmas: f64,
    /// Fixed part of the dead zone (px).
    pub dead_zone_px: f64,
    /// diag B3 = b3 I of the velocity-prediction term `Σ G'_jᵀ B3 δ_j`, `δ_j = Q̂_j q̇ − ĉz_j ẏ_j
    /// = G'_j Δθ` (0 disables it).
    pub b3: f64,
    /// Add the printed law's regression terms `Y(ẏ_r)ĥ + Lᵀs_q` of (32) to the rate (no
    /// Lyapunov argument for them, WL-E6; the projection and the hot-path handling still apply).
    pub printed_terms: bool,
    /// Forgetting time `T` (s) of the information filter (R9; 0 disables it and the law
    /// adapts by the Γ-gradient of R3–R4 instead).
    pub memory_s: f64,
    /// Prior weight of the information filter: `εΓ'` carries `prior_frames` times the
    /// information (trace) of the first frame.
    pub prior_frames: f64,
    /// Prior of the image-offset parameters `m14`, `m24` relative to the others (R9a): the
    /// prior metric is `εΓ'` with `Γ' = Γ` except `Γ'_{m14,m24} = offset_prior_ratio·Γ`. They
    /// carry the principal point and the camera translation and do not enter the
    /// depth-independent interaction matrix, so a small ratio lets the filter explain an image
    /// offset by an offset first instead of by turning the Jacobian (1 = the plain Γ prior).
    pub offset_prior_ratio: f64,
    /// Keep θ̂ out of the barrier's inner branch across discrete steps ([`rank_guard`], R10).
    pub rank_guard: bool,
}

impl Default for RobustParams {
    fn default() -> Self {
        Self {
            min_depth_ratio: 0.25,
            ball_ratio: 3.0,
            dead_zone_sigmas: 3.0,
            dead_zone_px: 0.0,
            b3: 0.0,
            printed_terms: false,
            memory_s: 10.0,
            prior_frames: 10.0,
            offset_prior_ratio: 0.01,
            rank_guard: true,
        }
    }
}

impl RobustParams {
    /// Checks `0 < min_depth_ratio < 1`, `ball_ratio > 0`, non-negative dead zone.
    pub fn validate(&self) -> Result<()> {
        let ok = self.min_depth_ratio > 0.0
            && self.min_depth_ratio < 1.0
            && self.ball_ratio.is_finite()
            && self.ball_ratio > 0.0
            && self.dead_zone_sigmas.is_finite()
            && self.dead_zone_sigmas >= 0.0
            && self.dead_zone_px.is_finite()
            && self.dead_zone_px >= 0.0
            && self.b3.is_finite()
            && self.b3 >= 0.0
            && self.memory_s.is_finite()
            && self.memory_s >= 0.0
            && self.prior_frames.is_finite()
            && self.prior_frames > 0.0
            && self.offset_prior_ratio.is_finite()
            && self.offset_prior_ratio > 0.0
            && self.offset_prior_ratio <= 1.0;
        if ok {
            Ok(())
        } else {
            Err(UvsError::Domain {
                arg: "robust",
                reason: "need 0 < min_depth_ratio < 1, ball_ratio > 0, dead zone >= 0, b3 >= 0, \
                         memory_s >= 0, prior_frames > 0, 0 < offset_prior_ratio <= 1",
            })
        }
    }
}

/// The information-weighted (recursive least-squares) camera adaptation of the robust law
/// (`docs/theory.md`, R9). At every accepted camera frame, with the k points stacked,
/// `e = W θ̂ + m34 y` (eq. (28), affine in θ̂ with the regressor W of eq. (31)):
///
/// * `R⁺ = λ R + WᵀW`, `M⁺ = R⁺ + εΓ` (λ = `exp(−Δt/T)`, forgetting; εΓ the prior weight),
/// * `g = Wᵀe`, `h = M⁺⁻¹ g`, `q = ‖e‖² − gᵀh` (= `eᵀ(I + W(λR + εΓ)⁻¹Wᵀ)⁻¹e`),
/// * if `q > Σ dᵢ²` (the dead zone): `θ̂ ← θ̂ − h`, `R ← R⁺`; otherwise nothing changes.
///
/// With `V_θ = ½ Δθᵀ M Δθ` and `e = WΔθ + n`: `2V_θ⁺ = Δθᵀ(λR + εΓ)Δθ − q + ‖n‖²`, so the
/// update lowers `V_θ` whenever `‖n‖² ≤ Σ dᵢ² < q` (exact; no step-size condition).
#[derive(Debug, Clone)]
pub struct InformationFilter {
    /// `R`: the exponentially forgotten information `Σ λ^j W_jᵀW_j` of the accepted frames.
    pub r_mat: SMatrix<f64, N_THETA, N_THETA>,
    /// ε of the prior weight εΓ' (set at the first frame, 0 before).
    pub eps: f64,
    /// The diagonal of the prior `εΓ'` (set at the first frame, zero before).
    pub prior: Theta,
    /// Cholesky factor of `M = R + εΓ` (`None` before the first frame).
    chol: Option<nalgebra::linalg::Cholesky<f64, nalgebra::Const<N_THETA>>>,
    /// Time since the last accepted update (s).
    pub(crate) since: f64,
    /// A frame arrived since the last step.
    pending: bool,
    /// Frames used / skipped by the dead zone.
    pub updates: u64,
    pub skipped: u64,
}

impl InformationFilter {
    pub(crate) fn new() -> Self {
        Self {
            r_mat: SMatrix::zeros(),
            eps: 0.0,
            prior: Theta::zeros(),
            chol: None,
            since: 0.0,
            pending: false,
            updates: 0,
            skipped: 0,
        }
    }

    /// `½ δᵀ M δ` in the filter's metric (`None` before the first frame).
    pub fn metric(&self, d: &Theta) -> Option<f64> {
        self.chol.as_ref()?;
        let mut m = self.r_mat * d;
        for j in 0..N_THETA {
            m[j] += self.prior[j] * d[j];
        }
        Some(0.5 * d.dot(&m))
    }

    /// `M⁻¹ v` (`None` before the first frame).
    pub fn solve(&self, v: &Theta) -> Option<Theta> {
        self.chol.as_ref().map(|c| c.solve(v))
    }

    /// One frame of the filter. Returns the new θ̂ (or `None`: dead zone, or a degenerate
    /// factorisation — nothing changed).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn update(
        &mut self,
        th: &Theta,
        m34: f64,
        x: &[Vector3<f64>],
        y: &[Vector2<f64>],
        d2: f64,
        gamma: &Theta,
        p: &RobustParams,
    ) -> Option<Theta> {
        let (info, g, e2) = frame_information(th, m34, x, y);
        if self.chol.is_none() {
            let gp = prior_metric(gamma, p);
            let tg: f64 = gp.iter().sum();
            self.eps = p.prior_frames * info.trace() / tg;
            if !(self.eps.is_finite() && self.eps > 0.0) {
                return None;
            }
            self.prior = gp * self.eps;
        }
        let lam = (-self.since / p.memory_s).exp();
        let r_new = self.r_mat * lam + info;
        let mut m = r_new;
        for j in 0..N_THETA {
            m[(j, j)] += self.prior[j];
        }
        let chol = nalgebra::linalg::Cholesky::new(m)?;
        let h = chol.solve(&g);
        let q = e2 - g.dot(&h);
        if self.chol.is_none() {
            // The first frame fixes the metric (prior only) even if it is not used.
            let mut m0 = SMatrix::<f64, N_THETA, N_THETA>::zeros();
            for j in 0..N_THETA {
                m0[(j, j)] = self.prior[j];
            }
            self.chol = nalgebra::linalg::Cholesky::new(m0);
        }
        if !(finite(q) && q > d2 && all_finite(h.as_slice())) {
            self.skipped += 1;
            return None;
        }
        self.r_mat = r_new;
        self.chol = Some(chol);
        self.since = 0.0;
        self.updates += 1;
        Some(th - h)
    }

    /// Projection of θ onto the depth half-spaces `m̂3ᵀxᵢ + m34 ≥ z_min` in the metric M (each
    /// `θ ← θ + M⁻¹a (b − aᵀθ)/(aᵀM⁻¹a)`, `a = [0₈; xᵢ]`): non-expansive towards every θ* of
    /// the half-spaces in `‖·‖_M`, so it never raises `V_θ`. Returns whether θ moved.
    pub(crate) fn project(&self, th: &mut Theta, x: &[Vector3<f64>], m34: f64, z_min: f64) -> bool {
        let Some(chol) = &self.chol else {
            return false;
        };
        let b = z_min - m34;
        let mut moved = false;
        for _ in 0..4 {
            let mut any = false;
            for xi in x {
                let ax = th[8] * xi[0] + th[9] * xi[1] + th[10] * xi[2];
                if ax < b {
                    let mut a = Theta::zeros();
                    a[8] = xi[0];
                    a[9] = xi[1];
                    a[10] = xi[2];
                    let ma = chol.solve(&a);
                    let den = a.dot(&ma);
                    if den > 0.0 && den.is_finite() {
                        *th += ma * ((b - ax) / den);
                        any = true;
                    }
                }
            }
            moved |= any;
            if !any {
                break;
            }
        }
        moved
    }
}

/// Robust law, the information of one frame (`docs/theory.md`, R9): `(Σ WᵢᵀWᵢ, Σ Wᵢᵀeᵢ,
/// Σ ‖eᵢ‖²)` over the points, with `Wᵢ` the regressor of eq. (31)
/// ([`regressor_w`](super::kernels::regressor_w)) and `eᵢ`
/// the projection error of eq. (28) ([`projection_error`]).
///
/// `Wᵢ = −D([xᵢ; 1], yᵢ)` has the rows `[−ū, 0₄, y₀x̄]` and `[0₄, −ū, y₁x̄]` (`ū = [xᵢ; 1]`,
/// `x̄ = xᵢ`), so only the products of its non-zero entries are formed, each from the entries
/// `regressor_w` stores and in the order of the dense products (`Σ_r W[r,a] W[r,b]`, r = 0, 1);
/// the dense products only add exact zeros, which change nothing in sums that start at `+0`
/// (such a sum is never `−0`). The same values, bit for bit, as `Σ WᵀW`, `Σ Wᵀe` (test:
/// `frame_information_is_the_dense_products`).
pub(crate) fn frame_information(
    th: &Theta,
    m34: f64,
    x: &[Vector3<f64>],
    y: &[Vector2<f64>],
) -> (SMatrix<f64, N_THETA, N_THETA>, Theta, f64) {
    let mut info = SMatrix::<f64, N_THETA, N_THETA>::zeros();
    let mut g = Theta::zeros();
    let mut e2 = 0.0;
    for (xi, yi) in x.iter().zip(y.iter()) {
        let e = projection_error(th, m34, xi, yi);
        // W's non-zero entries, computed as `regressor_w` computes them: `−ū` (columns 0–3 of
        // row 0 and 4–7 of row 1) and `−(−y_r x̄)` (columns 8–10 of row r).
        let u = [-xi[0], -xi[1], -xi[2], -1.0];
        let mut c0 = [0.0; 3];
        let mut c1 = [0.0; 3];
        for c in 0..3 {
            c0[c] = -(-yi[0] * xi[c]);
            c1[c] = -(-yi[1] * xi[c]);
        }
        for a in 0..4 {
            for b in 0..4 {
                let p = u[a] * u[b];
                info[(a, b)] += p;
                info[(4 + a, 4 + b)] += p;
            }
            for b in 0..3 {
                let p0 = u[a] * c0[b];
                let p1 = u[a] * c1[b];
                info[(a, 8 + b)] += p0;
                info[(8 + b, a)] += p0;
                info[(4 + a, 8 + b)] += p1;
                info[(8 + b, 4 + a)] += p1;
            }
            g[a] += u[a] * e[0];
            g[4 + a] += u[a] * e[1];
        }
        for a in 0..3 {
            for b in 0..3 {
                info[(8 + a, 8 + b)] += c0[a] * c0[b] + c1[a] * c1[b];
            }
            g[8 + a] += c0[a] * e[0] + c1[a] * e[1];
        }
        e2 += e.norm_squared();
    }
    (info, g, e2)
}

/// Robust law, the prior metric `Γ'` of the information filter (R9a): `Γ` with the entries
/// of the image-offset parameters `m14`, `m24` (θ indices 3 and 7) scaled by
/// `offset_prior_ratio`.
pub fn prior_metric(gamma: &Theta, p: &RobustParams) -> Theta {
    let mut g = *gamma;
    g[3] *= p.offset_prior_ratio;
    g[7] *= p.offset_prior_ratio;
    g
}

/// What the law handled without stopping (cumulative control periods).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LawEvents {
    /// Periods with a floored depth, a damped pseudo-inverse or a zero `Q̂` (held).
    pub regularised_steps: u64,
    /// Periods in which the parameter projection moved θ̂.
    pub projection_steps: u64,
    /// Periods with the adaptation frozen (every point inside its dead zone, or a non-finite
    /// update discarded).
    pub adaptation_frozen_steps: u64,
    /// Periods in which the rank barrier of eq. (26) was active (`∂U/∂θ̂ ≠ 0`).
    pub barrier_steps: u64,
}

/// Robust law, velocity-prediction error of one point (`docs/theory.md`, R6):
/// `δ_i = Â_i [ẋ_i; 0] − ĉz_i ẏ_i`, how far the estimated depth-independent Jacobian is from
/// predicting the observed image velocity. Because `A_i [ẋ_i; 0] = c_z,i ẏ_i` (eq. (4)),
/// `δ_i = (Â_i − A_i)[ẋ_i; 0] − (ĉz_i − c_z,i) ẏ_i = G'_i Δθ` with `G'_i` the bracket regressor of
/// eq. (20) at `w = ẏ_i` ([`bracket_regressor`]), and `δ_i = −Ẇ_i Δθ` (the rate of the projection
/// error at frozen θ̂).
pub fn velocity_prediction_error(
    theta_hat: &Theta,
    m34: f64,
    x: &Vector3<f64>,
    x_dot: &Vector3<f64>,
    y: &Vector2<f64>,
    y_dot: &Vector2<f64>,
) -> Vector2<f64> {
    let cz = depth(theta_hat, m34, x);
    let a = super::kernels::interaction_matrix(theta_hat, m34, y);
    let ax = a * nalgebra::Vector4::new(x_dot[0], x_dot[1], x_dot[2], 0.0);
    ax - y_dot * cz
}

/// Robust law, dead zone: `DZ(e) = e · max(0, 1 − d/‖e‖)` (continuous; zero inside the ball of
/// radius `d`). With `e = WΔθ + ĉz ν` (ν the image noise) and `d ≥ ĉz ‖ν‖`,
/// `(WΔθ)ᵀ DZ(e) = (1 − d/‖e‖)₊ (‖e‖² − ĉz νᵀe) ≥ 0` (`docs/theory.md`, "The robust law", R3).
pub fn dead_zone(e: &Vector2<f64>, d: f64) -> Vector2<f64> {
    let r = e.norm();
    if r <= d || r == 0.0 {
        Vector2::zeros()
    } else {
        e * (1.0 - d / r)
    }
}

/// Robust law, rank guard (`docs/theory.md`, "The robust law", R10): keeps the estimate in
/// `P = {θ : sign p(θ) = s₀, |p(θ)| ≥ ε − φ}`, the set where the barrier of eq. (26) has not
/// reached its steep inner branch (p of [`singularity_measure`], `s₀` the sign of p(θ̂(0))).
/// A discrete step can jump across the barrier, which in continuous time would repel it (p
/// crossing zero means a rank-deficient M̂ on the way). A step `Δ = θ_new − θ_old` that leaves
/// `P` from inside is first made tangent to the level set of p: with `a = s₀∂p/∂θ̂` at `θ_old`,
/// its component against `a` is removed in the metric N of `V_θ = ½ΔθᵀNΔθ` (Γ, or the
/// information filter's M, R9), `Δ ← Δ − N⁻¹a (aᵀΔ)/(aᵀN⁻¹a)` (the N-projection onto the
/// half-space `aᵀΔ ≥ 0`; `n_inv` applies N⁻¹), so the estimate slides along the barrier instead
/// of stopping at it; then it backtracks, `θ_old + αΔ`, `α = 1, ½, ¼, …` (at most 30 halvings),
/// to the first point in `P`, and keeps `θ_old` if none is. Whenever the truth θ* satisfies
/// `aᵀ(θ* − θ_old) ≥ 0` (it lies beyond the tangent plane, as when `|p(θ*)| > |p(θ_old)|` and
/// p is near-linear between them), the half-space projection does not increase `‖θ − θ*‖_N`,
/// and backtracking along a segment never raises a convex `V_θ` above its larger end.
/// Returns the guarded θ and whether the step was changed; `θ_old` outside `P` (no barrier
/// yet) passes the step unchanged.
pub fn rank_guard(
    old: &Theta,
    new: &Theta,
    params: &PotentialParams,
    sign0: f64,
    n_inv: impl Fn(&Theta) -> Option<Theta>,
) -> (Theta, bool) {
    let floor = params.epsilon() - params.phi();
    let inside = |t: &Theta| {
        let p = singularity_measure(t);
        finite(p) && p * sign0 > 0.0 && p.abs() >= floor
    };
    if inside(new) || !inside(old) {
        return (*new, false);
    }
    let mut step = new - old;
    let a = singularity_measure_gradient(old) * sign0;
    let along = a.dot(&step);
    if along < 0.0 {
        if let Some(na) = n_inv(&a) {
            let den = a.dot(&na);
            if den.is_finite() && den > 0.0 {
                step -= na * (along / den);
            }
        }
    }
    let mut alpha = 1.0;
    for _ in 0..31 {
        let t = old + step * alpha;
        if inside(&t) {
            return (t, true);
        }
        alpha *= 0.5;
    }
    (*old, true)
}

/// Robust law, projection onto Ω (`docs/theory.md`, "The robust law", R2), in the Γ-metric
/// `‖v‖²_Γ = vᵀΓv` (Γ diagonal, given as its diagonal): first onto the ball
/// `‖θ − θ0‖_Γ ≤ radius`, then `sweeps` passes over the depth half-spaces
/// `m̂3ᵀx_i + m34 ≥ z_min` (each an exact Γ-metric projection
/// `θ ← θ + Γ⁻¹a (b − aᵀθ)/(aᵀΓ⁻¹a)`, `a = [0₈; x_i]`, `b = z_min − m34`). Every single projection
/// is onto a convex set containing any θ* ∈ Ω, hence `‖P(z) − θ*‖_Γ ≤ ‖z − θ*‖_Γ` for the
/// composition too. Returns the projected θ and whether anything moved.
#[allow(clippy::too_many_arguments)]
pub fn project_theta(
    z: &Theta,
    theta0: &Theta,
    gamma: &Theta,
    radius: f64,
    x: &[Vector3<f64>],
    m34: f64,
    z_min: f64,
    sweeps: usize,
) -> (Theta, bool) {
    let mut th = *z;
    let mut moved = false;
    let d = th - theta0;
    let r2: f64 = (0..N_THETA).map(|j| gamma[j] * d[j] * d[j]).sum();
    if r2 > radius * radius {
        th = theta0 + d * (radius / r2.sqrt());
        moved = true;
    }
    let b = z_min - m34;
    for _ in 0..sweeps {
        let mut any = false;
        for xi in x {
            let ax = th[8] * xi[0] + th[9] * xi[1] + th[10] * xi[2];
            if ax < b {
                let den: f64 = (0..3).map(|c| xi[c] * xi[c] / gamma[8 + c]).sum();
                if den > 0.0 {
                    let s = (b - ax) / den;
                    for c in 0..3 {
                        th[8 + c] += s * xi[c] / gamma[8 + c];
                    }
                    any = true;
                }
            }
        }
        moved |= any;
        if !any {
            break;
        }
    }
    (th, moved)
}

/// Gains of eqs. (11), (32), (34), all diagonal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WangLiuGains {
    /// λ of eq. (11) (same for all points).
    pub lambda: f64,
    /// diag K1 (first n used).
    pub k1: JointVector,
    /// K2 (scalar times identity).
    pub k2: f64,
    /// K3 = α I (eq. (45)).
    pub k3: f64,
    /// diag Γ.
    pub gamma: Theta,
    /// diag B1, **2×2** (the printed 3×3 cannot multiply a 2-vector `e_j`).
    pub b1: Vector2<f64>,
    /// diag B2.
    pub b2: Theta,
}

/// The immutable controller model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WangLiuModel {
    /// Sizes k, n.
    pub dims: Dims,
    /// The fixed entry m34 of M.
    pub m34: f64,
    /// Gains.
    pub gains: WangLiuGains,
    /// Rank-3 potential (26)–(27).
    pub potential: PotentialParams,
    /// Pseudo-inverse regularisation.
    pub pinv: PinvConfig,
    /// Time constant τ_d (s) of the q̈_r dirty derivative (0 = plain backward difference).
    pub qddot_r_tau: f64,
    /// Form of the adaptive rule.
    pub law: AdaptiveLaw,
}

impl WangLiuModel {
    /// Checks every gain (positive, finite) and setting.
    pub fn validate(&self) -> Result<()> {
        let g = &self.gains;
        let n = self.dims.n();
        let pos = |v: f64| v.is_finite() && v > 0.0;
        let nonneg = |v: f64| v.is_finite() && v >= 0.0;
        if !(self.m34.is_finite() && self.m34 != 0.0) {
            return Err(UvsError::Domain {
                arg: "m34",
                reason: "must be finite and non-zero",
            });
        }
        if !pos(g.lambda) {
            return Err(UvsError::Domain {
                arg: "lambda",
                reason: "must be positive",
            });
        }
        if !g.k1.iter().take(n).all(|v| pos(*v)) {
            return Err(UvsError::Domain {
                arg: "k1",
                reason: "must be positive",
            });
        }
        if !nonneg(g.k2) {
            return Err(UvsError::Domain {
                arg: "k2",
                reason: "must be non-negative",
            });
        }
        if !pos(g.k3) {
            return Err(UvsError::Domain {
                arg: "k3",
                reason: "must be positive",
            });
        }
        if !g.gamma.iter().all(|v| pos(*v)) {
            return Err(UvsError::Domain {
                arg: "gamma",
                reason: "must be positive",
            });
        }
        if !g.b1.iter().all(|v| nonneg(*v)) {
            return Err(UvsError::Domain {
                arg: "b1",
                reason: "must be non-negative",
            });
        }
        if !g.b2.iter().all(|v| nonneg(*v)) {
            return Err(UvsError::Domain {
                arg: "b2",
                reason: "must be non-negative",
            });
        }
        if !nonneg(self.qddot_r_tau) {
            return Err(UvsError::Domain {
                arg: "qddot_r_tau",
                reason: "must be non-negative",
            });
        }
        self.pinv.validate()
    }
}

/// Inputs of one period (lengths: k for per-point slices, n for `qdot`). Jacobian columns
/// `n..N_MAX` are ignored.
#[derive(Debug, Clone, Copy)]
pub struct StepInput<'a> {
    /// Feature point positions x_i (base frame).
    pub x: &'a [Vector3<f64>],
    /// Position Jacobians J_i (3×n), `ẋ_i = J_i q̇`.
    pub jacobians: &'a [PointJacobian],
    /// Image points y_i (pixels).
    pub y: &'a [Vector2<f64>],
    /// Estimated image velocities ẏ_i (pixels/s).
    pub y_dot: &'a [Vector2<f64>],
    /// Joint velocity q̇.
    pub qdot: &'a [f64],
    /// Desired image points y_id.
    pub y_d: &'a [Vector2<f64>],
    /// Desired image velocities ẏ_id.
    pub yd_dot: &'a [Vector2<f64>],
    /// Optional secondary joint velocity `q̇₀` (length n) for a redundant arm, added to eq. (15)
    /// through the null-space projector: `q̇_r = Q̂⁺z_r + (I − Q̂⁺Q̂) q̇₀`. It changes nothing in
    /// the image (`Q̂(I − Q̂⁺Q̂) = 0`), so the Lyapunov argument of (38)–(43) is unchanged.
    pub qdot_null: Option<&'a [f64]>,
}

/// The nominal references of eqs. (11)–(17) (one period's values; first k / 2k / n entries).
#[derive(Debug, Clone)]
pub struct NominalReferences {
    /// Eq. (6): Q̂ and its factored pseudo-inverse (eqs. (15)–(16)).
    pub q_hat: QMatrix,
    pub pinv: Pinv,
    /// Estimated depths ĉz_i (eq. (3) with θ̂).
    pub depth_hat: [f64; K_MAX],
    /// Eq. (12): Δy_i; eq. (11): ẏ_ir; eq. (13): s_iy.
    pub dy: [Vector2<f64>; K_MAX],
    pub ydot_r: [Vector2<f64>; K_MAX],
    pub s_y: [Vector2<f64>; K_MAX],
    /// `ĉz_i ẏ_ir` stacked (the right-hand side of eq. (15)) and eq. (14) ĥ.
    pub z_r: ImageVector,
    pub h_hat: ImageVector,
    /// q̇, eq. (15) q̇_r (with the optional null-space term) and eq. (17) s_q.
    pub qdot: JointVector,
    pub qdot_r: JointVector,
    pub s_q: JointVector,
}

impl NominalReferences {
    /// Zeroed storage.
    pub fn new() -> Self {
        Self {
            q_hat: QMatrix::zeros(),
            pinv: Pinv::new(),
            depth_hat: [0.0; K_MAX],
            dy: [Vector2::zeros(); K_MAX],
            ydot_r: [Vector2::zeros(); K_MAX],
            s_y: [Vector2::zeros(); K_MAX],
            z_r: ImageVector::zeros(),
            h_hat: ImageVector::zeros(),
            qdot: JointVector::zeros(),
            qdot_r: JointVector::zeros(),
            s_q: JointVector::zeros(),
        }
    }
}

impl Default for NominalReferences {
    fn default() -> Self {
        Self::new()
    }
}

/// Wang & Liu eqs. (11)–(17), the composition [`WangLiu::step`] uses: for each point the
/// estimated depth, Δy_i (12), ẏ_ir (11), s_iy (13) and ĥ_i (14); then Q̂ (6), its
/// pseudo-inverse (15)–(16), `q̇_r = Q̂⁺ (ĉz ẏ_r)` plus the optional null-space term, and
/// `s_q = q̇ − q̇_r` (17). Errors on a point with `ĉz ≤ 0` or a singular `Q̂`. Lengths are
/// checked by the caller (`WangLiu::step`).
pub fn nominal_references(
    th: &Theta,
    m34: f64,
    lambda: f64,
    inp: &StepInput<'_>,
    dims: Dims,
    pinv_cfg: &PinvConfig,
    d: &mut NominalReferences,
) -> Result<()> {
    nominal_references_floored(th, m34, lambda, inp, dims, pinv_cfg, 0.0, d).map(|_| ())
}

/// [`nominal_references`] with a depth floor: `depth_floor > 0` replaces an estimated depth
/// below it by the floor (the robust law; returns `true` if it did) instead of the error.
#[allow(clippy::too_many_arguments)]
pub fn nominal_references_floored(
    th: &Theta,
    m34: f64,
    lambda: f64,
    inp: &StepInput<'_>,
    dims: Dims,
    pinv_cfg: &PinvConfig,
    depth_floor: f64,
    d: &mut NominalReferences,
) -> Result<bool> {
    references(th, m34, lambda, inp, dims, pinv_cfg, depth_floor, d, true)
}

/// [`nominal_references_floored`]; `clear = false` writes only the used entries of `d` (the
/// 2k×n block of `q_hat`, the first 2k of `z_r` and `h_hat`, the first n of `qdot`), for
/// [`WangLiu`]'s own data, whose other entries stay zero: its sizes are fixed and nothing else
/// writes there.
#[allow(clippy::too_many_arguments)]
fn references(
    th: &Theta,
    m34: f64,
    lambda: f64,
    inp: &StepInput<'_>,
    dims: Dims,
    pinv_cfg: &PinvConfig,
    depth_floor: f64,
    d: &mut NominalReferences,
    clear: bool,
) -> Result<bool> {
    let (k, n) = (dims.k(), dims.n());
    let mut floored = false;
    if clear {
        d.qdot.as_mut_slice().fill(0.0);
        d.z_r.as_mut_slice().fill(0.0);
        d.h_hat.as_mut_slice().fill(0.0);
    }
    // Element by element: n ≤ 7 moves are cheaper than a `memcpy` call.
    for (a, b) in d.qdot.iter_mut().zip(&inp.qdot[..n]) {
        *a = *b;
    }
    for i in 0..k {
        let mut cz = depth(th, m34, &inp.x[i]);
        if depth_floor > 0.0 && (cz.is_nan() || cz < depth_floor) {
            cz = depth_floor;
            floored = true;
        }
        if cz.is_nan() || cz <= 0.0 {
            return Err(UvsError::Domain {
                arg: "x",
                reason: "feature point behind the estimated camera (estimated depth <= 0)",
            });
        }
        d.depth_hat[i] = cz;
        d.dy[i] = image_error(&inp.y[i], &inp.y_d[i]);
        d.ydot_r[i] = reference_image_velocity(&inp.yd_dot[i], &d.dy[i], lambda);
        d.s_y[i] = image_sliding(&inp.y_dot[i], &d.ydot_r[i]);
        let hi = depth_weighted_sliding(cz, &d.s_y[i]);
        let zi = d.ydot_r[i] * cz;
        d.h_hat[2 * i] = hi[0];
        d.h_hat[2 * i + 1] = hi[1];
        d.z_r[2 * i] = zi[0];
        d.z_r[2 * i + 1] = zi[1];
    }
    if clear {
        combined_matrix_q(th, m34, inp.y, inp.jacobians, dims, &mut d.q_hat)?;
    } else {
        combined_matrix_q_block(th, m34, inp.y, inp.jacobians, dims, &mut d.q_hat)?;
    }
    d.pinv.factor(&d.q_hat, dims, pinv_cfg)?;
    d.qdot_r = d.pinv.solve(&d.q_hat, &d.z_r);
    if let Some(z0) = inp.qdot_null {
        check_len("qdot_null", n, z0.len())?;
        check_finite("qdot_null", z0)?;
        let mut z = JointVector::zeros();
        z.as_mut_slice()[..n].copy_from_slice(z0);
        d.qdot_r += null_space_projection(&d.pinv, &d.q_hat, dims, &z);
    }
    d.s_q = d.qdot - d.qdot_r;
    Ok(floored)
}

/// Preallocated workspace and last outputs.
#[derive(Debug, Clone)]
pub struct WangLiuData {
    r: NominalReferences,
    e: [Vector2<f64>; K_MAX],
    qddot_r: JointVector,
    tau_img: JointVector,
    grad_u: Theta,
    grad_u_norm: f64,
    p: f64,
    theta_rate: Theta,
    prev_qdot_r: JointVector,
    has_prev: bool,
}

impl WangLiuData {
    fn new() -> Self {
        Self {
            r: NominalReferences::new(),
            e: [Vector2::zeros(); K_MAX],
            qddot_r: JointVector::zeros(),
            tau_img: JointVector::zeros(),
            grad_u: Theta::zeros(),
            grad_u_norm: 0.0,
            p: 0.0,
            theta_rate: Theta::zeros(),
            prev_qdot_r: JointVector::zeros(),
            has_prev: false,
        }
    }
}

/// `(I − Q̂⁺Q̂) z` for a factored pseudo-inverse (zero when Q̂ has full column rank).
pub fn null_space_projection(pinv: &Pinv, q: &QMatrix, dims: Dims, z: &JointVector) -> JointVector {
    let mut qz = ImageVector::zeros();
    for r in 0..dims.rows() {
        let mut acc = 0.0;
        for c in 0..dims.n() {
            acc += q[(r, c)] * z[c];
        }
        qz[r] = acc;
    }
    z - pinv.solve(q, &qz)
}

/// The Wang & Liu kinematic/vision controller (state θ̂ and the q̈_r filter).
#[derive(Debug, Clone)]
pub struct WangLiu {
    model: WangLiuModel,
    data: WangLiuData,
    theta_hat: Theta,
    theta0: Theta,
    /// The sign of p(θ̂(0)) (eq. (26)), the side of the rank barrier the rank guard keeps (R10).
    sign0: f64,
    robust: RobustParams,
    /// `z_min` of Ω (set at the first robust step, 0 before).
    z_min: f64,
    noise: f64,
    events: LawEvents,
    /// Image velocities for the robust law's velocity-prediction term (`None`: `StepInput::y_dot`).
    adapt_ydot: Option<[Vector2<f64>; K_MAX]>,
    /// Information filter of the robust law (R9).
    info: InformationFilter,
}

fn check_points(arg: &'static str, k: usize, v: &[Vector2<f64>]) -> Result<()> {
    check_len(arg, k, v.len())?;
    let mut ok = true;
    for p in v {
        ok &= all_finite(p.as_slice());
    }
    if ok {
        Ok(())
    } else {
        Err(UvsError::NonFinite { arg })
    }
}

/// `check_points` of `y`, `y_dot`, `y_d`, `yd_dot` in this order (the first failure is the
/// error): when all four have length k, their finiteness in one pass over the points, else
/// one slice after the other (test: `image_input_checks_are_the_sequential_ones`).
pub(crate) fn check_image_inputs(k: usize, inp: &StepInput<'_>) -> Result<()> {
    let sl = [inp.y, inp.y_dot, inp.y_d, inp.yd_dot];
    if sl.iter().any(|v| v.len() != k) {
        check_points("y", k, inp.y)?;
        check_points("y_dot", k, inp.y_dot)?;
        check_points("y_d", k, inp.y_d)?;
        return check_points("yd_dot", k, inp.yd_dot);
    }
    let mut ok = [true; 4];
    for (((y, yv), yd), ydd) in inp.y.iter().zip(inp.y_dot).zip(inp.y_d).zip(inp.yd_dot) {
        ok[0] &= all_finite(y.as_slice());
        ok[1] &= all_finite(yv.as_slice());
        ok[2] &= all_finite(yd.as_slice());
        ok[3] &= all_finite(ydd.as_slice());
    }
    for (good, arg) in ok.iter().zip(["y", "y_dot", "y_d", "yd_dot"]) {
        if !good {
            return Err(UvsError::NonFinite { arg });
        }
    }
    Ok(())
}

/// The terms both adaptive laws compute the same way after the nominal references: q̈_r as the
/// dirty derivative of q̇_r (backward Euler of s/(τ s + 1)), the potential of eq. (26) and its
/// gradient, and the image part of the torque, eq. (34). Returns q̈_r.
fn shared_terms(
    model: &WangLiuModel,
    d: &mut WangLiuData,
    th: &Theta,
    dt: f64,
    dims: Dims,
) -> JointVector {
    let g = &model.gains;
    let mut qddot_r = JointVector::zeros();
    if d.has_prev {
        let tau = model.qddot_r_tau;
        for j in 0..dims.n {
            qddot_r[j] = (tau * d.qddot_r[j] + (d.r.qdot_r[j] - d.prev_qdot_r[j])) / (tau + dt);
        }
    }
    // Eq. (26).
    d.p = singularity_measure(th);
    d.grad_u = potential_gradient(&model.potential, th);
    d.grad_u_norm = d.grad_u.norm();
    // Eq. (34), image part.
    d.tau_img = image_feedback_torque(
        &d.r.q_hat,
        &d.r.h_hat,
        &d.r.s_q,
        &g.k1,
        g.k2,
        g.k3,
        d.grad_u_norm,
        dims,
    );
    qddot_r
}

impl WangLiu {
    /// Builds the controller from a validated model and the initial estimate θ̂(0).
    pub fn new(model: WangLiuModel, theta0: Theta) -> Result<Self> {
        model.validate()?;
        check_finite("theta0", theta0.as_slice())?;
        Ok(Self {
            model,
            data: WangLiuData::new(),
            theta_hat: theta0,
            theta0,
            sign0: singularity_measure(&theta0).signum(),
            robust: RobustParams::default(),
            z_min: 0.0,
            noise: 0.0,
            events: LawEvents::default(),
            adapt_ydot: None,
            info: InformationFilter::new(),
        })
    }

    /// The image velocities (length k) the robust law's velocity-prediction term uses in the
    /// next step (a smoother estimate than the control's: its noise enters the regressor and
    /// the error alike, `docs/theory.md`, R6); non-finite or wrong-length input is ignored.
    pub fn set_adaptation_velocity(&mut self, v: &[Vector2<f64>]) {
        let k = self.model.dims.k();
        let mut finite = true;
        for p in v {
            finite &= all_finite(p.as_slice());
        }
        if v.len() == k && finite {
            // Entries k.. are never read: an existing array is overwritten in place.
            let a = self.adapt_ydot.get_or_insert([Vector2::zeros(); K_MAX]);
            for (d, s) in a.iter_mut().zip(v) {
                *d = *s;
            }
        }
    }

    /// Whether a step reads the velocities of [`Self::set_adaptation_velocity`]: only the
    /// robust law's velocity-prediction term does (`b3 > 0`, without the information filter).
    pub fn uses_adaptation_velocity(&self) -> bool {
        let rls = self.robust.memory_s > 0.0;
        self.model.law == AdaptiveLaw::Robust && self.robust.b3 > 0.0 && !rls
    }

    /// Sets the robust law's parameters (validated).
    pub fn set_robust(&mut self, p: RobustParams) -> Result<()> {
        p.validate()?;
        self.robust = p;
        Ok(())
    }
    /// The robust law's information filter (R9).
    pub fn information(&self) -> &InformationFilter {
        &self.info
    }
    /// A new camera frame was accepted: the robust law's information filter (R9) updates at
    /// the next step.
    pub fn note_new_frame(&mut self) {
        self.info.pending = true;
    }
    /// The camera-adaptation term of V for `dtheta`: `½ΔθᵀMΔθ` in the information filter's
    /// metric when it runs (R9), `½ΔθᵀΓΔθ` (eq. (38)) otherwise.
    pub fn camera_lyapunov(&self, dtheta: &Theta) -> f64 {
        let gamma = &self.model.gains.gamma;
        if self.model.law == AdaptiveLaw::Robust && self.robust.memory_s > 0.0 {
            if let Some(v) = self.info.metric(dtheta) {
                return v;
            }
        }
        0.5 * (0..N_THETA)
            .map(|j| gamma[j] * dtheta[j] * dtheta[j])
            .sum::<f64>()
    }
    /// The robust law's parameters.
    pub fn robust(&self) -> &RobustParams {
        &self.robust
    }
    /// The measured image noise σ̂ (px per coordinate) the dead zone is sized from; negative
    /// or non-finite values count as 0.
    pub fn set_noise_level(&mut self, sigma: f64) {
        self.noise = if sigma.is_finite() {
            sigma.max(0.0)
        } else {
            0.0
        };
    }
    /// What the law handled without stopping so far.
    pub fn events(&self) -> &LawEvents {
        &self.events
    }
    /// `z_min` of the robust law's parameter set (0 before its first step).
    pub fn min_depth(&self) -> f64 {
        self.z_min
    }

    /// The model.
    pub fn model(&self) -> &WangLiuModel {
        &self.model
    }

    /// One control period of length `dt` (s). Computes eqs. (11)–(17), (28), (26), the image
    /// part of (34) and (32), then `θ̂ ← θ̂ + dt θ̂̇`. Errors (θ̂ and the filter unchanged) on
    /// wrong lengths, non-finite input, a point with `ĉz ≤ 0` or a singular `Q̂`.
    pub fn step(&mut self, inp: &StepInput<'_>, dt: f64) -> Result<()> {
        let dims = self.model.dims;
        let (k, n) = (dims.k(), dims.n());
        let m34 = self.model.m34;
        let g = &self.model.gains;
        if !positive_finite(dt) {
            return Err(UvsError::Domain {
                arg: "dt",
                reason: "must be positive and finite",
            });
        }
        check_len("x", k, inp.x.len())?;
        for xi in inp.x {
            check_finite("x", xi.as_slice())?;
        }
        check_len("jacobians", k, inp.jacobians.len())?;
        for ji in inp.jacobians {
            check_finite("jacobians", ji.as_slice())?;
        }
        check_image_inputs(k, inp)?;
        check_len("qdot", n, inp.qdot.len())?;
        check_finite("qdot", inp.qdot)?;

        let th = self.theta_hat;
        if self.model.law == AdaptiveLaw::Robust {
            return self.step_robust(inp, dt);
        }
        let d = &mut self.data;
        nominal_references(&th, m34, g.lambda, inp, dims, &self.model.pinv, &mut d.r)?;
        for i in 0..k {
            d.e[i] = projection_error(&th, m34, &inp.x[i], &inp.y[i]);
        }

        let qddot_r = shared_terms(&self.model, d, &th, dt, dims);
        self.events.barrier_steps += u64::from(d.grad_u_norm > 0.0);

        // Eq. (32).
        let w = d.r.pinv.apply_projector(&d.r.q_hat, &(d.r.h_hat * g.k3));
        let mut y_h = Theta::zeros();
        let mut l_t_sq = Theta::zeros();
        let mut w_b1_e = Theta::zeros();
        for i in 0..k {
            let xdot = inp.jacobians[i] * d.r.qdot;
            let vel = match self.model.law {
                AdaptiveLaw::Implementable => inp.y_dot[i],
                AdaptiveLaw::Printed | AdaptiveLaw::Robust => d.r.ydot_r[i],
            };
            let gi = bracket_regressor(&xdot, &inp.x[i], &inp.y[i], &vel);
            let wi = Vector2::new(w[2 * i], w[2 * i + 1]);
            y_h -= gi.transpose() * wi;
            if self.model.law == AdaptiveLaw::Printed {
                let mut qs = Vector2::zeros();
                for j in 0..n {
                    qs[0] += d.r.q_hat[(2 * i, j)] * d.r.s_q[j];
                    qs[1] += d.r.q_hat[(2 * i + 1, j)] * d.r.s_q[j];
                }
                let sdot = d.r.s_y[i].dot(&qs);
                for c in 0..3 {
                    l_t_sq[8 + c] -= g.k3 * sdot * inp.x[i][c];
                }
            }
            w_b1_e += projection_error_term(&inp.x[i], &inp.y[i], &d.e[i], &g.b1);
        }
        let sq2 = d.r.s_q.norm_squared();
        d.theta_rate = adaptive_rate(&g.gamma, &g.b2, &y_h, &l_t_sq, &w_b1_e, sq2, &d.grad_u);
        let next = th + d.theta_rate * dt;
        if next.as_slice().iter().any(|v| !v.is_finite())
            || qddot_r.as_slice().iter().any(|v| !v.is_finite())
        {
            return Err(UvsError::NonFinite { arg: "theta_hat" });
        }
        d.qddot_r = qddot_r;
        d.prev_qdot_r = d.r.qdot_r;
        d.has_prev = true;
        self.theta_hat = next;
        Ok(())
    }

    /// [`AdaptiveLaw::Robust`], one period (inputs validated by `step`): eqs. (11)–(17) with the
    /// depth floor `z_min/2`, the damped pseudo-inverse (a zero `Q̂` gives `q̇_r = 0` and
    /// `τ_img = −K1 q̇`), eq. (28), the dead zone, the rate without the `ẏ` regressor and the
    /// projection onto Ω. Never errors on the hot path; counts in [`LawEvents`].
    fn step_robust(&mut self, inp: &StepInput<'_>, dt: f64) -> Result<()> {
        let dims = self.model.dims;
        let (k, n) = (dims.k(), dims.n());
        let m34 = self.model.m34;
        let g = &self.model.gains;
        let th = self.theta_hat;
        if self.z_min <= 0.0 {
            let zr = inp.x[..k]
                .iter()
                .map(|x| depth(&th, m34, x))
                .fold(f64::INFINITY, f64::min);
            let zr = if zr.is_finite() && zr > 0.0 {
                zr
            } else {
                m34.abs()
            };
            self.z_min = self.robust.min_depth_ratio * zr;
        }
        let floor = 0.5 * self.z_min;
        let d = &mut self.data;
        let mut regularised = false;
        match references(
            &th,
            m34,
            g.lambda,
            inp,
            dims,
            &self.model.pinv,
            floor,
            &mut d.r,
            false,
        ) {
            Ok(floored) => regularised |= floored || d.r.pinv.damping() > 0.0,
            Err(_) => {
                // Zero or non-finite Q̂ (degenerate Jacobians): no image direction to servo.
                regularised = true;
                d.r.qdot_r.fill(0.0);
                d.r.qdot.fill(0.0);
                d.r.qdot.as_mut_slice()[..n].copy_from_slice(&inp.qdot[..n]);
                d.r.s_q = d.r.qdot;
                d.r.h_hat.fill(0.0);
                d.r.q_hat.fill(0.0);
            }
        }
        // R9: with the information filter the camera adaptation is the filter's frame update
        // (below), in its own metric; the Γ-gradient terms (b1, b3) are not used.
        let rls = self.robust.memory_s > 0.0;
        let mut w_b1_e = Theta::zeros();
        if self.robust.b3 > 0.0 && !regularised && !rls {
            let b3 = self.robust.b3;
            for i in 0..k {
                let v = self.adapt_ydot.map_or(inp.y_dot[i], |a| a[i]);
                let xdot = inp.jacobians[i] * d.r.qdot;
                let delta = velocity_prediction_error(&th, m34, &inp.x[i], &xdot, &inp.y[i], &v);
                let gi = bracket_regressor(&xdot, &inp.x[i], &inp.y[i], &v);
                w_b1_e += gi.transpose() * (delta * b3);
            }
        }
        let sig = self.robust.dead_zone_px
            + self.robust.dead_zone_sigmas * self.noise * std::f64::consts::SQRT_2;
        let mut all_dead = true;
        for i in 0..k {
            d.e[i] = projection_error(&th, m34, &inp.x[i], &inp.y[i]);
            let ez = dead_zone(&d.e[i], d.r.depth_hat[i].max(floor) * sig);
            all_dead &= ez == Vector2::zeros();
            if !rls {
                w_b1_e += projection_error_term(&inp.x[i], &inp.y[i], &ez, &g.b1);
            }
        }
        let mut th = th;
        if rls && self.info.pending && !regularised {
            self.info.pending = false;
            let mut d2 = 0.0;
            for i in 0..k {
                let r = d.r.depth_hat[i].max(floor) * sig;
                d2 += r * r;
            }
            self.info.since += dt;
            match self.info.update(
                &th,
                m34,
                &inp.x[..k],
                &inp.y[..k],
                d2,
                &g.gamma,
                &self.robust,
            ) {
                Some(t1) => th = t1,
                None => all_dead = true,
            }
        } else if rls {
            self.info.since += dt;
            all_dead = true;
        }
        let qddot_r = shared_terms(&self.model, d, &th, dt, dims);
        self.events.barrier_steps += u64::from(d.grad_u_norm > 0.0);
        let mut y_h = Theta::zeros();
        let mut l_t_sq = Theta::zeros();
        if self.robust.printed_terms && !regularised {
            let w = d.r.pinv.apply_projector(&d.r.q_hat, &(d.r.h_hat * g.k3));
            for i in 0..k {
                let xdot = inp.jacobians[i] * d.r.qdot;
                let gi = bracket_regressor(&xdot, &inp.x[i], &inp.y[i], &d.r.ydot_r[i]);
                let wi = Vector2::new(w[2 * i], w[2 * i + 1]);
                y_h -= gi.transpose() * wi;
                let mut qs = Vector2::zeros();
                for j in 0..n {
                    qs[0] += d.r.q_hat[(2 * i, j)] * d.r.s_q[j];
                    qs[1] += d.r.q_hat[(2 * i + 1, j)] * d.r.s_q[j];
                }
                let sdot = d.r.s_y[i].dot(&qs);
                for c in 0..3 {
                    l_t_sq[8 + c] -= g.k3 * sdot * inp.x[i][c];
                }
            }
        }
        let sq2 = d.r.s_q.norm_squared();
        d.theta_rate = adaptive_rate(&g.gamma, &g.b2, &y_h, &l_t_sq, &w_b1_e, sq2, &d.grad_u);
        if rls {
            // The remaining terms (potential, optional printed terms) in the filter's metric:
            // `−M⁻¹{…}` in place of `−Γ⁻¹{…}`, so that ΔθᵀM θ̂̇ keeps the seed's cross terms.
            let braces = d.theta_rate.component_mul(&g.gamma) * -1.0;
            // With the potential inactive and no printed terms (the usual period) the braces
            // are `+0` and so is `M⁻¹·0` (the triangular solves of a `+0` vector stay `+0`):
            // the solve is skipped, and `θ̂̇` keeps the `−0` entries `−r` would give (test:
            // `zero_braces_skip_the_filter_solve_bit_for_bit`).
            let any_bit = braces.iter().fold(0u64, |acc, b| acc | b.to_bits());
            if any_bit != 0 {
                if let Some(r) = self.info.solve(&braces) {
                    d.theta_rate = -r;
                }
            }
        }
        let next = th + d.theta_rate * dt;
        let ok = all_finite(next.as_slice())
            && all_finite(qddot_r.as_slice())
            && all_finite(d.tau_img.as_slice());
        if !ok {
            d.theta_rate.fill(0.0);
            d.tau_img.fill(0.0);
            for j in 0..n {
                d.tau_img[j] = -g.k1[j] * inp.qdot[j];
            }
            self.events.adaptation_frozen_steps += 1;
            self.events.regularised_steps += u64::from(regularised);
            return Ok(());
        }
        if rls {
            let mut proj = next;
            let moved = if self.info.eps > 0.0 {
                self.info.project(&mut proj, &inp.x[..k], m34, self.z_min)
            } else {
                // Before the first frame V_θ is still `½ΔθᵀΓΔθ`: the Γ-metric projection.
                let (p, moved) = project_theta(
                    &next,
                    &self.theta0,
                    &g.gamma,
                    f64::INFINITY,
                    &inp.x[..k],
                    m34,
                    self.z_min,
                    4,
                );
                proj = p;
                moved
            };
            let (proj, cut) = if !self.robust.rank_guard {
                (proj, false)
            } else {
                rank_guard(
                    &self.theta_hat,
                    &proj,
                    &self.model.potential,
                    self.sign0,
                    |a| {
                        if self.info.eps > 0.0 {
                            self.info.solve(a)
                        } else {
                            Some(a.component_div(&g.gamma))
                        }
                    },
                )
            };
            self.events.barrier_steps += u64::from(cut && d.grad_u_norm == 0.0);
            self.events.regularised_steps += u64::from(regularised);
            self.events.projection_steps += u64::from(moved);
            self.events.adaptation_frozen_steps += u64::from(all_dead && d.grad_u_norm == 0.0);
            d.qddot_r = qddot_r;
            d.prev_qdot_r = d.r.qdot_r;
            d.has_prev = true;
            self.theta_hat = proj;
            return Ok(());
        }
        let radius = self.robust.ball_ratio * {
            let r2: f64 = (0..N_THETA)
                .map(|j| g.gamma[j] * self.theta0[j] * self.theta0[j])
                .sum();
            r2.sqrt()
        };
        let (proj, moved) = project_theta(
            &next,
            &self.theta0,
            &g.gamma,
            radius,
            &inp.x[..k],
            m34,
            self.z_min,
            4,
        );
        let (proj, cut) = if !self.robust.rank_guard {
            (proj, false)
        } else {
            rank_guard(
                &self.theta_hat,
                &proj,
                &self.model.potential,
                self.sign0,
                |a| Some(a.component_div(&g.gamma)),
            )
        };
        self.events.barrier_steps += u64::from(cut && d.grad_u_norm == 0.0);
        self.events.regularised_steps += u64::from(regularised);
        self.events.projection_steps += u64::from(moved);
        self.events.adaptation_frozen_steps += u64::from(all_dead && d.grad_u_norm == 0.0);
        d.qddot_r = qddot_r;
        d.prev_qdot_r = d.r.qdot_r;
        d.has_prev = true;
        self.theta_hat = proj;
        Ok(())
    }

    /// Eq. (34): `τ = Fφ̂ + τ_img` with `f_phi = F(q, q̇, q̇_r, q̈_r) φ̂` from the dynamics module.
    pub fn torque(&self, f_phi: &[f64], tau: &mut [f64]) -> Result<()> {
        let n = self.model.dims.n();
        check_len("f_phi", n, f_phi.len())?;
        check_len("tau", n, tau.len())?;
        check_finite("f_phi", f_phi)?;
        for j in 0..n {
            tau[j] = f_phi[j] + self.data.tau_img[j];
        }
        Ok(())
    }

    /// Current θ̂.
    pub fn theta_hat(&self) -> &Theta {
        &self.theta_hat
    }
    /// Overwrites θ̂ (e.g. re-initialisation); resets the q̈_r filter.
    pub fn set_theta_hat(&mut self, theta: Theta) -> Result<()> {
        check_finite("theta", theta.as_slice())?;
        self.theta_hat = theta;
        self.data.has_prev = false;
        self.data.qddot_r.fill(0.0);
        Ok(())
    }
    /// Eq. (15): q̇_r of the last step (length n).
    pub fn qdot_r(&self) -> &[f64] {
        &self.data.r.qdot_r.as_slice()[..self.model.dims.n()]
    }
    /// d/dt q̇_r (dirty derivative) of the last step (length n).
    pub fn qddot_r(&self) -> &[f64] {
        &self.data.qddot_r.as_slice()[..self.model.dims.n()]
    }
    /// Eq. (17): s_q of the last step (length n).
    pub fn s_q(&self) -> &[f64] {
        &self.data.r.s_q.as_slice()[..self.model.dims.n()]
    }
    /// Image part of eq. (34): `−(K1 + K2‖∂U/∂θ̂‖) s_q − Q̂ᵀK3ĥ` (length n).
    pub fn image_torque(&self) -> &[f64] {
        &self.data.tau_img.as_slice()[..self.model.dims.n()]
    }
    /// Eq. (32): θ̂̇ used in the last update.
    pub fn theta_rate(&self) -> &Theta {
        &self.data.theta_rate
    }
    /// Eq. (28): projection errors e_i of the last step (length k).
    pub fn projection_errors(&self) -> &[Vector2<f64>] {
        &self.data.e[..self.model.dims.k()]
    }
    /// Eq. (12): image errors Δy_i of the last step (length k).
    pub fn image_errors(&self) -> &[Vector2<f64>] {
        &self.data.r.dy[..self.model.dims.k()]
    }
    /// Eq. (13): image sliding vectors s_iy (length k).
    pub fn image_sliding(&self) -> &[Vector2<f64>] {
        &self.data.r.s_y[..self.model.dims.k()]
    }
    /// Estimated depths ĉz_i (length k).
    pub fn depths(&self) -> &[f64] {
        &self.data.r.depth_hat[..self.model.dims.k()]
    }
    /// Eq. (14) with estimated depths: ĥ (length 2k).
    pub fn h_hat(&self) -> &[f64] {
        &self.data.r.h_hat.as_slice()[..self.model.dims.rows()]
    }
    /// Eq. (6): Q̂ of the last step (top-left 2k×n block used).
    pub fn q_hat(&self) -> &QMatrix {
        &self.data.r.q_hat
    }
    /// `p(θ̂)` and `‖∂U/∂θ̂‖` of the last step.
    pub fn potential_state(&self) -> (f64, f64) {
        (self.data.p, self.data.grad_u_norm)
    }
    /// σ_min/σ_max of Q̂ and the damping μ² used by the pseudo-inverse.
    pub fn pinv_state(&self) -> (f64, f64) {
        (self.data.r.pinv.sigma_ratio(), self.data.r.pinv.damping())
    }
}
