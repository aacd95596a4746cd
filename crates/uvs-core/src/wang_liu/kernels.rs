//! One function per Wang & Liu equation (kinematic / vision side).
//!
//! Conventions: `Δθ = θ̂ − θ` (as in the seed), `m34` is a fixed, caller-chosen constant, points
//! are given by their three Cartesian coordinates (the homogeneous 1 is implicit) and their
//! velocities by three coordinates (the homogeneous 0 is implicit).

use nalgebra::{Matrix2x4, Matrix3x4, SMatrix, Vector2, Vector3, Vector4};

use super::{
    Dims, ImageVector, JointVector, LMatrix, PinvMatrix, PointJacobian, QMatrix, RowRegressor,
    StackedRegressor, Theta, YMatrix, N_MAX, N_THETA, R_MAX,
};
use crate::error::{check_finite, check_len, Result, UvsError};

/// Wang & Liu §II, parameter vector θ: the 11 entries of `M` other than `m34`, in the printed
/// order `(m11, m12, m13, m14, m21, m22, m23, m24, m31, m32, m33)`. `m34` is dropped; call
/// [`normalize_m`] first if `M` is not already scaled to the chosen `m34`.
pub fn theta_from_m(m: &Matrix3x4<f64>) -> Theta {
    Theta::from_column_slice(&[
        m[(0, 0)],
        m[(0, 1)],
        m[(0, 2)],
        m[(0, 3)],
        m[(1, 0)],
        m[(1, 1)],
        m[(1, 2)],
        m[(1, 3)],
        m[(2, 0)],
        m[(2, 1)],
        m[(2, 2)],
    ])
}

/// Wang & Liu §II: the projection matrix `M` (3×4) rebuilt from θ and the fixed `m34`.
pub fn m_from_theta(theta: &Theta, m34: f64) -> Matrix3x4<f64> {
    Matrix3x4::new(
        theta[0], theta[1], theta[2], theta[3], theta[4], theta[5], theta[6], theta[7], theta[8],
        theta[9], theta[10], m34,
    )
}

/// Wang & Liu Property 1: `M` is defined up to scale, so rescale it to have the fixed `m34`.
/// Errors if `M`'s own `m34` is (numerically) zero or the input is not finite.
pub fn normalize_m(m: &Matrix3x4<f64>, m34: f64) -> Result<Matrix3x4<f64>> {
    check_finite("m", m.as_slice())?;
    check_finite("m34", &[m34])?;
    let own = m[(2, 3)];
    if own.abs() <= 1e-12 * m.norm() || m34 == 0.0 {
        return Err(UvsError::Domain {
            arg: "m",
            reason: "m34 is zero: cannot fix the scale",
        });
    }
    Ok(m * (m34 / own))
}

/// Wang & Liu eq. (3): the depth `c_z = m3ᵀ x` of a point (homogeneous x, so `m34` is added).
/// With θ̂ this is the estimated depth `ĉz`.
#[inline]
pub fn depth(theta: &Theta, m34: f64, x: &Vector3<f64>) -> f64 {
    theta[8] * x[0] + theta[9] * x[1] + theta[10] * x[2] + m34
}

/// Wang & Liu eq. (2): the image point `y = P x / c_z`. Errors if the point is not in front of
/// the camera described by θ (`c_z ≤ 0`).
pub fn project(theta: &Theta, m34: f64, x: &Vector3<f64>) -> Result<Vector2<f64>> {
    let cz = depth(theta, m34, x);
    if cz.is_nan() || cz <= 0.0 {
        return Err(UvsError::Domain {
            arg: "x",
            reason: "point is not in front of the camera",
        });
    }
    let u = theta[0] * x[0] + theta[1] * x[1] + theta[2] * x[2] + theta[3];
    let v = theta[4] * x[0] + theta[5] * x[1] + theta[6] * x[2] + theta[7];
    Ok(Vector2::new(u / cz, v / cz))
}

/// Wang & Liu eq. (5): the depth-independent interaction matrix `A = P − y m3ᵀ` (2×4).
pub fn interaction_matrix(theta: &Theta, m34: f64, y: &Vector2<f64>) -> Matrix2x4<f64> {
    let m = m_from_theta(theta, m34);
    let mut a = Matrix2x4::zeros();
    for c in 0..4 {
        a[(0, c)] = m[(0, c)] - y[0] * m[(2, c)];
        a[(1, c)] = m[(1, c)] - y[1] * m[(2, c)];
    }
    a
}

/// Wang & Liu eq. (4): the depth-independent image Jacobian block `A_i [J_i; 0]` (2×n, columns
/// beyond `n` follow `J_i` and are zero when `J_i`'s are).
pub fn point_image_jacobian(
    theta: &Theta,
    m34: f64,
    y: &Vector2<f64>,
    jac: &PointJacobian,
) -> SMatrix<f64, 2, N_MAX> {
    let a = interaction_matrix(theta, m34, y);
    a.fixed_view::<2, 3>(0, 0) * jac
}

/// Wang & Liu eq. (6): the combined depth-independent image Jacobian `Q` (2k×n), written into
/// the top-left block of `q` (the rest is zeroed).
pub fn combined_matrix_q(
    theta: &Theta,
    m34: f64,
    y: &[Vector2<f64>],
    jac: &[PointJacobian],
    dims: Dims,
    q: &mut QMatrix,
) -> Result<()> {
    check_len("y", dims.k(), y.len())?;
    check_len("jacobians", dims.k(), jac.len())?;
    q.as_mut_slice().fill(0.0);
    combined_matrix_q_block(theta, m34, y, jac, dims, q)
}

/// [`combined_matrix_q`] (eq. (6)) without clearing `q`: only the top-left 2k×n block is
/// written, the other entries are left as they are (for a caller whose `q` keeps them zero).
pub(crate) fn combined_matrix_q_block(
    theta: &Theta,
    m34: f64,
    y: &[Vector2<f64>],
    jac: &[PointJacobian],
    dims: Dims,
    q: &mut QMatrix,
) -> Result<()> {
    check_len("y", dims.k(), y.len())?;
    check_len("jacobians", dims.k(), jac.len())?;
    // The rows of A (eq. (5), as `interaction_matrix`) against J_i's columns, column by column
    // of the column-major storage (the same arithmetic, in the same order; A's fourth column
    // meets the zero row of `[J_i; 0]`).
    let _ = m34;
    let n = dims.n();
    for (i, (yi, ji)) in y.iter().zip(jac.iter()).enumerate() {
        let mut a = [[0.0; 3]; 2];
        for c in 0..3 {
            a[0][c] = theta[c] - yi[0] * theta[8 + c];
            a[1][c] = theta[4 + c] - yi[1] * theta[8 + c];
        }
        let (qs, js) = (q.as_mut_slice(), ji.as_slice());
        for c in 0..n {
            let jc = &js[3 * c..3 * c + 3];
            for r in 0..2 {
                qs[R_MAX * c + 2 * i + r] = a[r][0] * jc[0] + a[r][1] * jc[1] + a[r][2] * jc[2];
            }
        }
    }
    Ok(())
}

/// Wang & Liu eq. (8) (Property 2): the regressor `D(ρ, y)` (2×11) with
/// `A(θ) ρ = D(ρ, y) θ − m34 ρ₄ y` (see [`property2_remainder`]); hence
/// `(Â − A) ρ = D(ρ, y) Δθ` for *every* ρ, and `A ρ = D θ` exactly only when `ρ₄ = 0`.
pub fn regressor_d(rho: &Vector4<f64>, y: &Vector2<f64>) -> RowRegressor {
    let mut d = RowRegressor::zeros();
    for c in 0..4 {
        d[(0, c)] = rho[c];
        d[(1, 4 + c)] = rho[c];
    }
    for c in 0..3 {
        d[(0, 8 + c)] = -y[0] * rho[c];
        d[(1, 8 + c)] = -y[1] * rho[c];
    }
    d
}

/// Wang & Liu eq. (8), the part the seed omits: `A ρ − D(ρ, y) θ = −m34 ρ₄ y`, because `m34`
/// is fixed and not in θ. Zero for velocities (`ρ₄ = 0`), non-zero for positions.
pub fn property2_remainder(m34: f64, rho: &Vector4<f64>, y: &Vector2<f64>) -> Vector2<f64> {
    -y * (m34 * rho[3])
}

/// Wang & Liu eq. (12): image position error `Δy_i = y_i − y_id`.
#[inline]
pub fn image_error(y: &Vector2<f64>, y_d: &Vector2<f64>) -> Vector2<f64> {
    y - y_d
}

/// Wang & Liu eq. (11): nominal reference image velocity `ẏ_ir = ẏ_id − λ Δy_i`.
#[inline]
pub fn reference_image_velocity(
    yd_dot: &Vector2<f64>,
    dy: &Vector2<f64>,
    lambda: f64,
) -> Vector2<f64> {
    yd_dot - dy * lambda
}

/// Wang & Liu eq. (13): image sliding vector `s_iy = ẏ_i − ẏ_ir`.
#[inline]
pub fn image_sliding(y_dot: &Vector2<f64>, y_dot_r: &Vector2<f64>) -> Vector2<f64> {
    y_dot - y_dot_r
}

/// Wang & Liu eq. (14): depth-weighted sliding vector block `h_i = c_z_i s_iy`. The controller
/// can only evaluate it with the estimated depth `ĉz_i` (giving `ĥ_i`).
#[inline]
pub fn depth_weighted_sliding(depth: f64, s_y: &Vector2<f64>) -> Vector2<f64> {
    s_y * depth
}

/// Wang & Liu eq. (17): joint-space sliding vector `s_q = q̇ − q̇_r` (first `n` entries).
pub fn joint_sliding(qdot: &JointVector, qdot_r: &JointVector) -> JointVector {
    qdot - qdot_r
}

/// Wang & Liu eq. (28): estimated projection error `e_i = ĉz_i y_i − P̂ x_i` (equal to
/// `−Â_i x_i`; it vanishes when θ̂ = θ).
pub fn projection_error(
    theta_hat: &Theta,
    m34: f64,
    x: &Vector3<f64>,
    y: &Vector2<f64>,
) -> Vector2<f64> {
    let cz = depth(theta_hat, m34, x);
    let pu = theta_hat[0] * x[0] + theta_hat[1] * x[1] + theta_hat[2] * x[2] + theta_hat[3];
    let pv = theta_hat[4] * x[0] + theta_hat[5] * x[1] + theta_hat[6] * x[2] + theta_hat[7];
    Vector2::new(cz * y[0] - pu, cz * y[1] - pv)
}

/// Wang & Liu eq. (31): `W(x_i, y_i)` (2×11) with `e_i = W_i Δθ`. Derived:
/// `e_i = −(Â_i − A_i)[x_i; 1] = −D([x_i; 1], y_i) Δθ` because `A_i [x_i; 1] = 0`.
pub fn regressor_w(x: &Vector3<f64>, y: &Vector2<f64>) -> RowRegressor {
    -regressor_d(&Vector4::new(x[0], x[1], x[2], 1.0), y)
}

/// The "depth selector" row `[0₁ₓ₈, x̄ᵀ]`: `ĉz − c_z = sel(x) Δθ` (eq. (3), m34 fixed).
fn depth_selector_into(
    out: &mut RowRegressor,
    row: usize,
    scale: &Vector2<f64>,
    x: &Vector3<f64>,
    sign: f64,
) {
    for c in 0..3 {
        out[(row, 8 + c)] += sign * scale[0] * x[c];
        out[(row + 1, 8 + c)] += sign * scale[1] * x[c];
    }
}

/// Wang & Liu eq. (20), the bracketed term, one point: `G_i` (2×11) such that block `i` of
/// `Q̂ q̇ − ẑ_r` equals `h_i + G_i Δθ`, where `ẑ_r,i = ĉz_i ẏ_ir`:
/// `G_i = D([ẋ_i; 0], y_i) − w_i [0₁ₓ₈, x̄_iᵀ]`.
///
/// * with `w_i = ẏ_ir` the left side holds with the *true* depths, `h_i = c_z_i s_iy` (the
///   seed's form, eq. (20));
/// * with `w_i = ẏ_i` it holds with the *estimated* depths, `ĥ_i = ĉz_i s_iy` (the form the
///   controller can evaluate; see `docs/theory.md (Wang & Liu section)`).
pub fn bracket_regressor(
    x_dot: &Vector3<f64>,
    x: &Vector3<f64>,
    y: &Vector2<f64>,
    w: &Vector2<f64>,
) -> RowRegressor {
    let mut g = regressor_d(&Vector4::new(x_dot[0], x_dot[1], x_dot[2], 0.0), y);
    depth_selector_into(&mut g, 0, w, x, -1.0);
    g
}

/// Wang & Liu eq. (20): the stacked bracket regressor `G` (2k×11), blocks from
/// [`bracket_regressor`] with `ẋ_i = J_i q̇` and the velocities `w_i`.
#[allow(clippy::too_many_arguments)]
pub fn stacked_bracket_regressor(
    x: &[Vector3<f64>],
    jac: &[PointJacobian],
    y: &[Vector2<f64>],
    w: &[Vector2<f64>],
    qdot: &JointVector,
    dims: Dims,
    g: &mut StackedRegressor,
) -> Result<()> {
    check_len("x", dims.k(), x.len())?;
    check_len("jacobians", dims.k(), jac.len())?;
    check_len("y", dims.k(), y.len())?;
    check_len("w", dims.k(), w.len())?;
    g.as_mut_slice().fill(0.0);
    for i in 0..dims.k() {
        let xdot = jac[i] * qdot;
        let gi = bracket_regressor(&xdot, &x[i], &y[i], &w[i]);
        g.fixed_view_mut::<2, N_THETA>(2 * i, 0).copy_from(&gi);
    }
    Ok(())
}

/// Wang & Liu eq. (21): `Y = −Gᵀ Π K3` (11×2k) with `Π = Q̂ Q̂⁺` and `K3 = α I` (eq. (45)), so
/// that `s_qᵀ Q̂ᵀ K3 h = hᵀ Π K3 h − Δθᵀ Y h`. `g` from [`stacked_bracket_regressor`], `proj` the
/// 2k×2k projector (see [`super::Pinv::projector`]).
pub fn regressor_y(
    g: &StackedRegressor,
    proj: &SMatrix<f64, R_MAX, R_MAX>,
    alpha: f64,
    dims: Dims,
) -> YMatrix {
    let mut y = YMatrix::zeros();
    let r = dims.rows();
    for a in 0..N_THETA {
        for b in 0..r {
            let mut acc = 0.0;
            for c in 0..r {
                acc += g[(c, a)] * proj[(c, b)];
            }
            y[(a, b)] = -alpha * acc;
        }
    }
    y
}

/// Wang & Liu eq. (22): `L` (n×11) with `−Q̂ᵀ K3 [(ĉz_i − c_z_i) s_iy]_i = L Δθ`:
/// `L = −α Q̂ᵀ S`, `S_i = s_iy [0₁ₓ₈, x̄_iᵀ]`.
pub fn regressor_l(
    q_hat: &QMatrix,
    alpha: f64,
    x: &[Vector3<f64>],
    s_y: &[Vector2<f64>],
    dims: Dims,
) -> Result<LMatrix> {
    check_len("x", dims.k(), x.len())?;
    check_len("s_y", dims.k(), s_y.len())?;
    let mut l = LMatrix::zeros();
    for i in 0..dims.k() {
        for j in 0..dims.n() {
            let qs = q_hat[(2 * i, j)] * s_y[i][0] + q_hat[(2 * i + 1, j)] * s_y[i][1];
            for c in 0..3 {
                l[(j, 8 + c)] -= alpha * qs * x[i][c];
            }
        }
    }
    Ok(l)
}

/// Eq. (21) at the estimate: `Y` (11×2k) of [`regressor_y`] with `Q̂` from `theta_hat`
/// ([`combined_matrix_q`]), its projector `Π = Q̂ Q̂⁺` (pseudo-inverse of `pinv`) and `G` from
/// [`stacked_bracket_regressor`] with velocities `w`. Errors: wrong lengths, a singular `Q̂`.
#[allow(clippy::too_many_arguments)]
pub fn regressor_y_at(
    theta_hat: &Theta,
    m34: f64,
    x: &[Vector3<f64>],
    jac: &[PointJacobian],
    y: &[Vector2<f64>],
    w: &[Vector2<f64>],
    qdot: &JointVector,
    alpha: f64,
    dims: Dims,
    pinv: &super::PinvConfig,
) -> Result<YMatrix> {
    let mut q = QMatrix::zeros();
    combined_matrix_q(theta_hat, m34, y, jac, dims, &mut q)?;
    let mut p = super::Pinv::new();
    p.factor(&q, dims, pinv)?;
    let mut g = StackedRegressor::zeros();
    stacked_bracket_regressor(x, jac, y, w, qdot, dims, &mut g)?;
    Ok(regressor_y(&g, &p.projector(&q), alpha, dims))
}

/// Eq. (22) at the estimate: `L` (n×11) of [`regressor_l`] with `Q̂` from `theta_hat`.
#[allow(clippy::too_many_arguments)]
pub fn regressor_l_at(
    theta_hat: &Theta,
    m34: f64,
    x: &[Vector3<f64>],
    jac: &[PointJacobian],
    y: &[Vector2<f64>],
    s_y: &[Vector2<f64>],
    alpha: f64,
    dims: Dims,
) -> Result<LMatrix> {
    let mut q = QMatrix::zeros();
    combined_matrix_q(theta_hat, m34, y, jac, dims, &mut q)?;
    regressor_l(&q, alpha, x, s_y, dims)
}

/// Eqs. (15)–(16): the (damped) pseudo-inverse `q⁺` (n×2k block) of `q` (2k×n block).
pub fn pseudo_inverse(q: &QMatrix, dims: Dims, cfg: &super::PinvConfig) -> Result<PinvMatrix> {
    let mut p = super::Pinv::new();
    p.factor(q, dims, cfg)?;
    Ok(p.matrix(q))
}

/// Wang & Liu eq. (32): `θ̂̇ = −Γ⁻¹ { Y h + Lᵀ s_q + Σ_j W_jᵀ B1 e_j + B2 ‖s_q‖² ∂U/∂θ̂ }` with
/// diagonal Γ and B2 (given as their diagonals). The four terms are passed already evaluated
/// (`l_t_sq` is zero for the implementable law, see [`super::AdaptiveLaw`]).
pub fn adaptive_rate(
    gamma: &Theta,
    b2: &Theta,
    y_h: &Theta,
    l_t_sq: &Theta,
    w_b1_e: &Theta,
    sq_norm2: f64,
    grad_u: &Theta,
) -> Theta {
    let mut out = Theta::zeros();
    for j in 0..N_THETA {
        out[j] = -(y_h[j] + l_t_sq[j] + w_b1_e[j] + b2[j] * sq_norm2 * grad_u[j]) / gamma[j];
    }
    out
}

/// Wang & Liu eq. (32), third term for one point: `W_iᵀ B1 e_i` with B1 = diag(b1) **2×2**
/// (the seed's "3×3" cannot multiply the 2-vector `e_i`).
pub fn projection_error_term(
    x: &Vector3<f64>,
    y: &Vector2<f64>,
    e: &Vector2<f64>,
    b1: &Vector2<f64>,
) -> Theta {
    let w = regressor_w(x, y);
    w.transpose() * Vector2::new(b1[0] * e[0], b1[1] * e[1])
}

/// Wang & Liu eq. (34), image part: `τ_img = −(K1 + K2 ‖∂U/∂θ̂‖) s_q − Q̂ᵀ K3 ĥ` with
/// K1 = diag(k1), K3 = α I and `ĥ` evaluated with the estimated depths. The full torque is
/// `τ = F(q, q̇, q̇_r, q̈_r) φ̂ + τ_img`.
#[allow(clippy::too_many_arguments)]
pub fn image_feedback_torque(
    q_hat: &QMatrix,
    h_hat: &ImageVector,
    s_q: &JointVector,
    k1: &JointVector,
    k2: f64,
    alpha: f64,
    grad_u_norm: f64,
    dims: Dims,
) -> JointVector {
    let mut tau = JointVector::zeros();
    let qth = transpose_mul(q_hat, dims.rows(), dims.n(), h_hat.as_slice());
    for j in 0..dims.n() {
        tau[j] = -(k1[j] + k2 * grad_u_norm) * s_q[j] - alpha * qth[j];
    }
    tau
}

/// `Q̂ᵀ v` on the used 2k×n block (`rows` = 2k, first `rows` entries of `v`; entries `n..` of
/// the result zero): each entry summed over the rows in order from 0, as a dot product per
/// column would, but in one pass over the rows for all n columns (no loop set-up per column).
pub(crate) fn transpose_mul(q: &QMatrix, rows: usize, n: usize, v: &[f64]) -> JointVector {
    match n {
        0 => JointVector::zeros(),
        1 => transpose_mul_n::<1>(q, rows, v),
        2 => transpose_mul_n::<2>(q, rows, v),
        3 => transpose_mul_n::<3>(q, rows, v),
        4 => transpose_mul_n::<4>(q, rows, v),
        5 => transpose_mul_n::<5>(q, rows, v),
        6 => transpose_mul_n::<6>(q, rows, v),
        _ => transpose_mul_n::<N_MAX>(q, rows, v),
    }
}

#[inline(always)]
fn transpose_mul_n<const N: usize>(q: &QMatrix, rows: usize, v: &[f64]) -> JointVector {
    let qs = q.as_slice();
    let mut acc = [0.0; N];
    for (r, vr) in v.iter().enumerate().take(rows.min(R_MAX)) {
        for (a, acc_a) in acc.iter_mut().enumerate() {
            *acc_a += qs[R_MAX * a + r] * vr;
        }
    }
    let mut out = JointVector::zeros();
    out.as_mut_slice()[..N].copy_from_slice(&acc);
    out
}

/// Wang & Liu eq. (33): `φ̂̇ = −K4⁻¹ Fᵀ s_q`, with F row-major n×p, K4 = diag(k4) (length p).
pub fn dynamics_parameter_rate(
    f: &[f64],
    n: usize,
    s_q: &[f64],
    k4: &[f64],
    out: &mut [f64],
) -> Result<()> {
    let p = k4.len();
    check_len("s_q", n, s_q.len())?;
    check_len("f", n * p, f.len())?;
    check_len("out", p, out.len())?;
    check_finite("f", f)?;
    check_finite("s_q", s_q)?;
    if k4.iter().any(|v| !v.is_finite() || *v <= 0.0) {
        return Err(UvsError::Domain {
            arg: "k4",
            reason: "gains must be positive and finite",
        });
    }
    for (c, o) in out.iter_mut().enumerate() {
        let mut acc = 0.0;
        for r in 0..n {
            acc += f[r * p + c] * s_q[r];
        }
        *o = -acc / k4[c];
    }
    Ok(())
}

/// Wang & Liu eq. (38): `V = ½ (s_qᵀ H s_q + Δθᵀ Γ Δθ + Δφᵀ K4 Δφ)` (H row-major n×n, Γ and K4
/// diagonal). A diagnostic for tests and simulations with a known truth.
pub fn lyapunov_v(
    h: &[f64],
    s_q: &[f64],
    dtheta: &Theta,
    gamma: &Theta,
    dphi: &[f64],
    k4: &[f64],
) -> Result<f64> {
    let n = s_q.len();
    check_len("h", n * n, h.len())?;
    check_len("k4", dphi.len(), k4.len())?;
    check_finite("h", h)?;
    check_finite("s_q", s_q)?;
    check_finite("dphi", dphi)?;
    let mut v = 0.0;
    for r in 0..n {
        for c in 0..n {
            v += s_q[r] * h[r * n + c] * s_q[c];
        }
    }
    for j in 0..N_THETA {
        v += gamma[j] * dtheta[j] * dtheta[j];
    }
    for (d, k) in dphi.iter().zip(k4.iter()) {
        v += k * d * d;
    }
    Ok(0.5 * v)
}

/// A diagonal Γ for eq. (32) scaled to the regressors (a tuning aid, not a seed equation):
/// `Γ_j = Σ_i ‖W_i[:, j]‖² / κ` over sample points `(x_i, y_i)` (e.g. the initial view). The
/// entries of θ differ by orders of magnitude (pixels vs. 1/depth), so a scalar Γ makes some
/// directions adapt 10⁴× slower than others; with this Γ, `κ·b1` sets the rate of the
/// projection-error descent and `κ·α` that of the tracking-driven adaptation. Errors if `κ` is
/// not positive, the slices differ in length or a column is identically zero.
pub fn gamma_from_regressor_scale(
    x: &[Vector3<f64>],
    y: &[Vector2<f64>],
    kappa: f64,
) -> Result<Theta> {
    check_len("y", x.len(), y.len())?;
    if !kappa.is_finite() || kappa <= 0.0 {
        return Err(UvsError::Domain {
            arg: "kappa",
            reason: "must be positive and finite",
        });
    }
    let mut s = Theta::zeros();
    for (xi, yi) in x.iter().zip(y.iter()) {
        check_finite("x", xi.as_slice())?;
        check_finite("y", yi.as_slice())?;
        let w = regressor_w(xi, yi);
        for j in 0..N_THETA {
            s[j] += w[(0, j)] * w[(0, j)] + w[(1, j)] * w[(1, j)];
        }
    }
    if s.iter().any(|v| *v <= 0.0) {
        return Err(UvsError::Domain {
            arg: "x",
            reason: "a regressor column is zero (need a point off the coordinate planes)",
        });
    }
    Ok(s / kappa)
}
