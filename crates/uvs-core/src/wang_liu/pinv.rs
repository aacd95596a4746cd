//! Wang & Liu eqs. (15)–(16): the Moore–Penrose pseudo-inverse of the estimated combined
//! image Jacobian `Q̂` (2k×n), for both shapes:
//!
//! * `2k ≥ n` (the seed's assumption, eq. (16)): the left inverse `Q̂⁺ = (Q̂ᵀQ̂)⁻¹ Q̂ᵀ`;
//! * `2k < n` (the seed's own experiment: one point, three joints): the right inverse
//!   `Q̂⁺ = Q̂ᵀ (Q̂Q̂ᵀ)⁻¹`.
//!
//! Both are computed from the smaller Gram matrix `G` (size `m = min(2k, n) ≤ 7`) through its
//! symmetric eigen-decomposition. Near singularity the inverse is damped (damped least squares,
//! Nakamura–Maciejewski style): with `σ_min, σ_max` the extreme singular values of `Q̂` and
//! `σ0 = damping_band · σ_max`, the damping is `μ² = max(0, σ0² − σ_min²)`, i.e. zero away from
//! singularity (exact Moore–Penrose) and continuous, flooring the smallest damped eigenvalue at
//! `σ0²` inside the band. The push-through identity `Qᵀ(QQᵀ+μ²I)⁻¹ = (QᵀQ+μ²I)⁻¹Qᵀ` makes both
//! shapes the same damped operator. When `σ_min < singular_tol · σ_max` (numerically rank
//! deficient: M̂ lost rank 3 or the arm is singular) [`Pinv::factor`] returns
//! `UvsError::Singular` instead of a meaningless result.
//!
//! Structural rank. Feature points fixed on one rigid link move with that link's 6-D twist, so
//! `rank Q̂ ≤ min(2k, n, 6)`: a 7-joint arm tracking four points has an 8×7 `Q̂` of rank 6. The
//! factorisation drops the Gram eigen-directions beyond the [`MAX_RANK`] largest whose singular
//! value is below the damping band (numerically null: the null space the rigid-body structure
//! imposes; a genuinely full-rank `Q̂` keeps all its directions); the result is then
//! the exact Moore–Penrose inverse of the rank-6 `Q̂`, `(Q̂ᵀQ̂)⁺Q̂ᵀ`, and `I − Q̂⁺Q̂` is the joint
//! null space a redundant arm's secondary task uses. For `min(2k, n) ≤ 6` nothing is dropped.

use nalgebra::{SMatrix, SVector, SymmetricEigen};

use super::{positive_finite, Dims, ImageVector, JointVector, PinvMatrix, QMatrix, N_MAX, R_MAX};
use crate::error::{Result, UvsError};

/// Largest rank of `Q̂` for points on one rigid link (the dimension of a twist).
pub const MAX_RANK: usize = 6;

/// Symmetric eigen-decomposition of the used `M×M` block of `g` by nalgebra's fixed-size
/// symmetric QR iteration of exactly that size, embedded in the padded outputs (directions
/// `j ≥ M`: unit vectors with the padding value `g[(j, j)]`). A macro, one function per size:
/// nalgebra's decompositions need concrete fixed dimensions.
macro_rules! block_eigen {
    ($name:ident, $m:literal) => {
        fn $name(
            g: &SMatrix<f64, N_MAX, N_MAX>,
        ) -> Result<(SVector<f64, N_MAX>, SMatrix<f64, N_MAX, N_MAX>)> {
            let b: SMatrix<f64, $m, $m> = g.fixed_view::<$m, $m>(0, 0).into_owned();
            let e = SymmetricEigen::try_new(b, f64::EPSILON, 1000).ok_or(UvsError::Singular {
                what: "eigen-decomposition of the Gram matrix failed",
            })?;
            let mut vals = SVector::<f64, N_MAX>::zeros();
            let mut vecs = SMatrix::<f64, N_MAX, N_MAX>::identity();
            for j in 0..N_MAX {
                if j < $m {
                    vals[j] = e.eigenvalues[j];
                    for a in 0..$m {
                        vecs[(a, j)] = e.eigenvectors[(a, j)];
                    }
                } else {
                    vals[j] = g[(j, j)];
                }
            }
            Ok((vals, vecs))
        }
    };
}
block_eigen!(block_eigen_3, 3);
block_eigen!(block_eigen_4, 4);
block_eigen!(block_eigen_5, 5);
block_eigen!(block_eigen_6, 6);
block_eigen!(block_eigen_7, 7);
const _: () = assert!(N_MAX == 7, "gram_eigen dispatches sizes 3..=7");

/// Eigen-decomposition `(values, vectors)` of the padded Gram matrix whose used block is `m×m`:
/// closed form for `m ≤ 2` (one feature point: the 2×2 Gram of the right inverse — a Jacobi
/// rotation, exact to rounding), otherwise nalgebra's symmetric QR iteration on the `m×m` block
/// itself (a fixed-size matrix of that size, not the zero-padded `N_MAX×N_MAX`: the padded
/// matrix is block diagonal, so both give the same decomposition up to rounding). The padded
/// directions `j ≥ m` are unit vectors with the padding value.
fn gram_eigen(
    g: &SMatrix<f64, N_MAX, N_MAX>,
    m: usize,
) -> Result<(SVector<f64, N_MAX>, SMatrix<f64, N_MAX, N_MAX>)> {
    if m <= 2 {
        let mut vals = SVector::<f64, N_MAX>::zeros();
        let mut vecs = SMatrix::<f64, N_MAX, N_MAX>::identity();
        for j in m..N_MAX {
            vals[j] = g[(j, j)];
        }
        if m == 1 {
            vals[0] = g[(0, 0)];
        } else if m == 2 {
            let (a, b, c) = (g[(0, 0)], g[(0, 1)], g[(1, 1)]);
            let th = 0.5 * (2.0 * b).atan2(a - c);
            let (s, co) = th.sin_cos();
            let mean = 0.5 * (a + c);
            let r = (0.5 * (a - c)).hypot(b);
            vals[0] = mean + r;
            vals[1] = mean - r;
            vecs[(0, 0)] = co;
            vecs[(1, 0)] = s;
            vecs[(0, 1)] = -s;
            vecs[(1, 1)] = co;
        }
        return Ok((vals, vecs));
    }
    match m {
        3 => block_eigen_3(g),
        4 => block_eigen_4(g),
        5 => block_eigen_5(g),
        6 => block_eigen_6(g),
        _ => block_eigen_7(g),
    }
}

/// The old padded decomposition (nalgebra's iteration on the whole zero-padded
/// `N_MAX×N_MAX`), kept to check [`gram_eigen`] against.
#[cfg(test)]
fn gram_eigen_padded(
    g: &SMatrix<f64, N_MAX, N_MAX>,
) -> Option<(SVector<f64, N_MAX>, SMatrix<f64, N_MAX, N_MAX>)> {
    SymmetricEigen::try_new(*g, f64::EPSILON, 1000).map(|e| (e.eigenvalues, e.eigenvectors))
}

/// Relative margin (of `tr G`) added to the damping-band shift of the Cholesky band test: far
/// above the backward error of a Cholesky factorisation of an `m ≤ 7` Gram matrix
/// (`≈ m² ε tr G`) and of the eigenvalues the eigen path would compute (`≈ ε λ_max`).
const BAND_TEST_MARGIN: f64 = 1e-12;

/// Lower Cholesky factor `L` (`L Lᵀ = A − shift·I`) of the used `m×m` block of `a`, written into
/// the block of `l`; `false` as soon as a pivot is not positive (the shifted block is not
/// positive definite, or not finite). Plain loops, fixed storage: no allocation, no panic.
fn cholesky_shifted(
    a: &SMatrix<f64, N_MAX, N_MAX>,
    m: usize,
    shift: f64,
    l: &mut SMatrix<f64, N_MAX, N_MAX>,
) -> bool {
    // One fixed-size copy of the loops per block size (unrolled, no index checks).
    match m {
        0 => true,
        1 => cholesky_shifted_block::<1>(a, shift, l),
        2 => cholesky_shifted_block::<2>(a, shift, l),
        3 => cholesky_shifted_block::<3>(a, shift, l),
        4 => cholesky_shifted_block::<4>(a, shift, l),
        5 => cholesky_shifted_block::<5>(a, shift, l),
        6 => cholesky_shifted_block::<6>(a, shift, l),
        _ => cholesky_shifted_block::<N_MAX>(a, shift, l),
    }
}

/// [`cholesky_shifted`] of the `M×M` block (`M ≤ N_MAX`): the same loops, in the same order.
#[inline(always)]
fn cholesky_shifted_block<const M: usize>(
    a: &SMatrix<f64, N_MAX, N_MAX>,
    shift: f64,
    l: &mut SMatrix<f64, N_MAX, N_MAX>,
) -> bool {
    for j in 0..M {
        let mut d = a[(j, j)] - shift;
        for k in 0..j {
            d -= l[(j, k)] * l[(j, k)];
        }
        if !positive_finite(d) {
            return false;
        }
        let djj = d.sqrt();
        l[(j, j)] = djj;
        for i in j + 1..M {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[(i, k)] * l[(j, k)];
            }
            l[(i, j)] = s / djj;
        }
    }
    true
}

/// `out = L⁻ᵀ L⁻¹ v` on the `M×M` block of the lower Cholesky factor `l` (`M ≤ N_MAX`; the
/// other entries of `out` are left as they are): forward, then backward substitution.
#[inline(always)]
fn cholesky_solve_block<const M: usize>(
    l: &SMatrix<f64, N_MAX, N_MAX>,
    v: &SVector<f64, N_MAX>,
    out: &mut SVector<f64, N_MAX>,
) {
    for i in 0..M {
        let mut s = v[i];
        for k in 0..i {
            s -= l[(i, k)] * out[k];
        }
        out[i] = s / l[(i, i)];
    }
    for i in (0..M).rev() {
        let mut s = out[i];
        for k in i + 1..M {
            s -= l[(k, i)] * out[k];
        }
        out[i] = s / l[(i, i)];
    }
}

/// The `M×M` Gram block of `Q̂` into `g`: `QᵀQ` (`tall`, `M = n`) or `QQᵀ` (`M = 2k`), each
/// entry summed in index order; one fixed-size copy of the loops per block size.
#[inline(always)]
fn gram_block<const M: usize>(
    q: &QMatrix,
    rows: usize,
    n: usize,
    tall: bool,
    g: &mut SMatrix<f64, N_MAX, N_MAX>,
) {
    let qs = q.as_slice();
    if tall {
        // All the column dot products in one pass over the rows (each still summed in row
        // order from 0, as one dot product at a time would): no loop set-up per entry.
        let mut acc = [[0.0; M]; M];
        for r in 0..rows.min(R_MAX) {
            let mut v = [0.0; M];
            for (a, va) in v.iter_mut().enumerate() {
                *va = qs[R_MAX * a + r];
            }
            for a in 0..M {
                for b in a..M {
                    acc[a][b] += v[a] * v[b];
                }
            }
        }
        for a in 0..M {
            for b in a..M {
                g[(a, b)] = acc[a][b];
                g[(b, a)] = acc[a][b];
            }
        }
        return;
    }
    for a in 0..M {
        for b in a..M {
            let mut acc = 0.0;
            for c in 0..n {
                acc += q[(a, c)] * q[(b, c)];
            }
            g[(a, b)] = acc;
            g[(b, a)] = acc;
        }
    }
}

/// Regularisation settings of [`Pinv`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PinvConfig {
    /// Singular-value ratio `σ_min/σ_max` below which damping starts (default `1e-3`).
    pub damping_band: f64,
    /// Ratio below which `Q̂` is declared singular (error; default `1e-7`, above the `√ε`
    /// accuracy of the Gram eigenvalues).
    pub singular_tol: f64,
}

impl Default for PinvConfig {
    fn default() -> Self {
        Self {
            damping_band: 1e-3,
            singular_tol: 1e-7,
        }
    }
}

impl PinvConfig {
    /// Validates `0 ≤ singular_tol < damping_band < 1` (finite).
    pub fn validate(&self) -> Result<()> {
        let ok = self.damping_band.is_finite()
            && self.singular_tol.is_finite()
            && self.singular_tol >= 0.0
            && self.singular_tol < self.damping_band
            && self.damping_band < 1.0;
        if ok {
            Ok(())
        } else {
            Err(UvsError::Domain {
                arg: "pinv",
                reason: "need 0 <= singular_tol < damping_band < 1",
            })
        }
    }
}

/// A factorisation of `Q̂` from which `Q̂⁺ b`, `Q̂⁺` and `Π = Q̂Q̂⁺` are evaluated. Fixed size:
/// creating, factoring and solving allocate nothing.
#[derive(Debug, Clone)]
pub struct Pinv {
    /// Cholesky band test passed: `G = L Lᵀ` with every eigenvalue above the damping band, so
    /// `μ² = 0`, nothing is dropped and `G⁻¹` is applied by two triangular solves with `chol`.
    fast: bool,
    /// The lower Cholesky factor of the used Gram block (valid when `fast`).
    chol: SMatrix<f64, N_MAX, N_MAX>,
    /// Workspace of the padded Gram matrix (see [`Pinv::factor_with`]).
    work: SMatrix<f64, N_MAX, N_MAX>,
    /// Workspace of the band test's shifted factor (each entry it reads was written first, so
    /// it is not cleared between factorisations).
    band: SMatrix<f64, N_MAX, N_MAX>,
    /// The used columns of the padded Gram matrix of the last fast factorisation (for
    /// [`Pinv::sigma_ratio`], which computes no eigenvalues on that path; only the used block
    /// is read).
    gram: SMatrix<f64, N_MAX, N_MAX>,
    evals: SVector<f64, N_MAX>,
    evecs: SMatrix<f64, N_MAX, N_MAX>,
    /// Eigen-directions dropped as structurally null (see the module doc).
    dropped: [bool; N_MAX],
    mu2: f64,
    m: usize,
    tall: bool,
    rows: usize,
    n: usize,
    sigma_ratio: f64,
}

impl Default for Pinv {
    fn default() -> Self {
        Self::new()
    }
}

impl Pinv {
    /// An empty factorisation (factor before solving).
    pub fn new() -> Self {
        Self {
            fast: false,
            chol: SMatrix::zeros(),
            work: SMatrix::zeros(),
            band: SMatrix::zeros(),
            gram: SMatrix::zeros(),
            evals: SVector::zeros(),
            evecs: SMatrix::zeros(),
            dropped: [false; N_MAX],
            mu2: 0.0,
            m: 0,
            tall: true,
            rows: 0,
            n: 0,
            sigma_ratio: 0.0,
        }
    }

    /// Wang & Liu eqs. (15)–(16): factor `Q̂` (top-left 2k×n block of `q`). Errors with
    /// `Singular` when `Q̂` is zero, non-finite or numerically rank deficient.
    ///
    /// Away from the damping band (the usual case) no eigenvalue is computed: when the Cholesky
    /// factorisation of `G − (β² + 10⁻¹²) tr(G) I` succeeds (`β` = `damping_band`), every
    /// eigenvalue of `G` exceeds `β² tr G ≥ β² λ_max`, so `μ² = 0`, no direction is dropped,
    /// `Q̂` is not singular, and `G⁻¹` is applied through the Cholesky factor of `G` itself.
    /// Otherwise (inside the band, or `m ≤ 2`) the eigen-decomposition path below runs.
    pub fn factor(&mut self, q: &QMatrix, dims: Dims, cfg: &PinvConfig) -> Result<()> {
        self.factor_with(q, dims, cfg, true)
    }

    /// [`Pinv::factor`], with the Cholesky band test allowed or not (tests compare both paths).
    fn factor_with(
        &mut self,
        q: &QMatrix,
        dims: Dims,
        cfg: &PinvConfig,
        allow_fast: bool,
    ) -> Result<()> {
        let rows = dims.rows();
        let n = dims.n();
        let tall = rows >= n;
        let m = if tall { n } else { rows };
        // The padded Gram matrix, in the workspace: its used block and padding diagonal are
        // written below, and nothing reads its other entries (the Cholesky factors read the
        // used block, `gram_eigen` the block and the diagonal), so it is not cleared.
        let g = &mut self.work;
        match m {
            0 => {}
            1 => gram_block::<1>(q, rows, n, tall, g),
            2 => gram_block::<2>(q, rows, n, tall, g),
            3 => gram_block::<3>(q, rows, n, tall, g),
            4 => gram_block::<4>(q, rows, n, tall, g),
            5 => gram_block::<5>(q, rows, n, tall, g),
            6 => gram_block::<6>(q, rows, n, tall, g),
            _ => gram_block::<N_MAX>(q, rows, n, tall, g),
        }
        let mut trace = 0.0;
        for a in 0..m {
            trace += g[(a, a)];
        }
        if !positive_finite(trace) {
            return Err(UvsError::Singular {
                what: "estimated image Jacobian Q is zero or not finite",
            });
        }
        // Pad the unused block with 2·trace (> λ_max): the padded matrix is block diagonal, so
        // its inverse restricted to the used block is exactly G⁻¹.
        for a in m..N_MAX {
            g[(a, a)] = 2.0 * trace;
        }
        if allow_fast && m >= 3 {
            let shift = (cfg.damping_band * cfg.damping_band + BAND_TEST_MARGIN) * trace;
            if cholesky_shifted(g, m, shift, &mut self.band)
                && cholesky_shifted(g, m, 0.0, &mut self.chol)
            {
                self.fast = true;
                // The used columns only: `sigma_ratio` reads the used block, nothing else.
                self.gram.as_mut_slice()[..N_MAX * m].copy_from_slice(&g.as_slice()[..N_MAX * m]);
                self.mu2 = 0.0;
                self.dropped = [false; N_MAX];
                self.m = m;
                self.tall = tall;
                self.rows = rows;
                self.n = n;
                self.sigma_ratio = f64::NAN;
                return Ok(());
            }
        }
        self.fast = false;
        let eig = gram_eigen(g, m)?;
        // The eigen-directions of the used block, and which of them the structural rank drops.
        let mut used = [false; N_MAX];
        let mut dropped = [false; N_MAX];
        for (j, u) in used.iter_mut().enumerate() {
            let mut w = 0.0;
            for a in 0..m {
                w += eig.1[(a, j)] * eig.1[(a, j)];
            }
            *u = w > 0.5;
        }
        let n_used = used.iter().filter(|u| **u).count();
        let lmax_all = (0..N_MAX)
            .filter(|j| used[*j])
            .map(|j| eig.0[j])
            .fold(0.0f64, f64::max);
        for _ in MAX_RANK..n_used {
            let mut jmin = None;
            for j in 0..N_MAX {
                if used[j] && !dropped[j] && jmin.is_none_or(|i: usize| eig.0[j] < eig.0[i]) {
                    jmin = Some(j);
                }
            }
            // Only a direction that is numerically null (below the damping band) is the
            // structural one; a genuinely full-rank Q̂ keeps all its directions.
            if let Some(j) = jmin {
                let ratio = (eig.0[j].max(0.0) / lmax_all).sqrt();
                if ratio < cfg.damping_band {
                    dropped[j] = true;
                }
            }
        }
        let mut lmin = f64::INFINITY;
        let mut lmax = 0.0f64;
        for j in 0..N_MAX {
            if used[j] && !dropped[j] {
                let l = eig.0[j].max(0.0);
                lmin = lmin.min(l);
                lmax = lmax.max(l);
            }
        }
        if lmax.is_nan() || lmax <= 0.0 || !lmin.is_finite() {
            return Err(UvsError::Singular {
                what: "estimated image Jacobian Q is zero",
            });
        }
        let ratio = (lmin / lmax).sqrt();
        if ratio < cfg.singular_tol {
            return Err(UvsError::Singular {
                what: "estimated image Jacobian Q is rank deficient",
            });
        }
        let s0sq = cfg.damping_band * cfg.damping_band * lmax;
        self.mu2 = (s0sq - lmin).max(0.0);
        self.evals = eig.0;
        self.evecs = eig.1;
        self.dropped = dropped;
        self.m = m;
        self.tall = tall;
        self.rows = rows;
        self.n = n;
        self.sigma_ratio = ratio;
        Ok(())
    }

    /// `σ_min/σ_max` of the last factored `Q̂`. After the Cholesky path of [`Pinv::factor`] it
    /// is computed here, from the stored Gram matrix by the same eigen-decomposition the other
    /// path uses (the same value, bit for bit; NaN if that decomposition fails).
    pub fn sigma_ratio(&self) -> f64 {
        if !self.fast {
            return self.sigma_ratio;
        }
        let Ok((vals, _)) = gram_eigen(&self.gram, self.m) else {
            return f64::NAN;
        };
        let mut lmin = f64::INFINITY;
        let mut lmax = 0.0f64;
        for j in 0..self.m.min(N_MAX) {
            let l = vals[j].max(0.0);
            lmin = lmin.min(l);
            lmax = lmax.max(l);
        }
        (lmin / lmax).sqrt()
    }

    /// The damping `μ²` in use (0 away from singularity).
    pub fn damping(&self) -> f64 {
        self.mu2
    }

    /// Whether the left inverse (`2k ≥ n`) is used.
    pub fn is_left_inverse(&self) -> bool {
        self.tall
    }

    fn gram_inv_apply(&self, v: &SVector<f64, N_MAX>) -> SVector<f64, N_MAX> {
        let mut out = SVector::<f64, N_MAX>::zeros();
        if self.fast {
            // G⁻¹v = L⁻ᵀ L⁻¹ v: forward then backward substitution on the used block, one
            // fixed-size copy of the loops per block size (unrolled, no index checks).
            let l = &self.chol;
            match self.m {
                0 => {}
                1 => cholesky_solve_block::<1>(l, v, &mut out),
                2 => cholesky_solve_block::<2>(l, v, &mut out),
                3 => cholesky_solve_block::<3>(l, v, &mut out),
                4 => cholesky_solve_block::<4>(l, v, &mut out),
                5 => cholesky_solve_block::<5>(l, v, &mut out),
                6 => cholesky_solve_block::<6>(l, v, &mut out),
                _ => cholesky_solve_block::<N_MAX>(l, v, &mut out),
            }
            return out;
        }
        // The used directions are the first m ([`gram_eigen`]); the padded ones are unit
        // vectors outside the used block and contribute nothing.
        for j in 0..self.m {
            if self.dropped[j] {
                continue;
            }
            let col = self.evecs.column(j);
            let mut d = 0.0;
            for a in 0..self.m {
                d += col[a] * v[a];
            }
            let c = d / (self.evals[j] + self.mu2);
            for a in 0..self.m {
                out[a] += c * col[a];
            }
        }
        out
    }

    /// Wang & Liu eq. (15): `x = Q̂⁺ b` (first 2k entries of `b` used, first n of `x` set).
    pub fn solve(&self, q: &QMatrix, b: &ImageVector) -> JointVector {
        let mut x = JointVector::zeros();
        if self.tall {
            let c = super::kernels::transpose_mul(q, self.rows, self.n, b.as_slice());
            let s = self.gram_inv_apply(&c);
            for a in 0..self.n {
                x[a] = s[a];
            }
        } else {
            let mut c = SVector::<f64, N_MAX>::zeros();
            for r in 0..self.rows {
                c[r] = b[r];
            }
            let w = self.gram_inv_apply(&c);
            for a in 0..self.n {
                let mut acc = 0.0;
                for r in 0..self.rows {
                    acc += q[(r, a)] * w[r];
                }
                x[a] = acc;
            }
        }
        x
    }

    /// `Π v = Q̂ Q̂⁺ v` (the orthogonal projector onto the range of `Q̂`; the identity when
    /// `2k ≤ n` and `Q̂` has full row rank).
    pub fn apply_projector(&self, q: &QMatrix, v: &ImageVector) -> ImageVector {
        let x = self.solve(q, v);
        let mut out = ImageVector::zeros();
        for r in 0..self.rows {
            let mut acc = 0.0;
            for a in 0..self.n {
                acc += q[(r, a)] * x[a];
            }
            out[r] = acc;
        }
        out
    }

    /// The explicit pseudo-inverse `Q̂⁺` (n×2k block).
    pub fn matrix(&self, q: &QMatrix) -> PinvMatrix {
        let mut p = PinvMatrix::zeros();
        let mut e = ImageVector::zeros();
        for r in 0..self.rows {
            e.fill(0.0);
            e[r] = 1.0;
            let x = self.solve(q, &e);
            for a in 0..self.n {
                p[(a, r)] = x[a];
            }
        }
        p
    }

    /// The explicit projector `Π = Q̂ Q̂⁺` (2k×2k block).
    pub fn projector(&self, q: &QMatrix) -> SMatrix<f64, R_MAX, R_MAX> {
        let mut p = SMatrix::<f64, R_MAX, R_MAX>::zeros();
        let mut e = ImageVector::zeros();
        for r in 0..self.rows {
            e.fill(0.0);
            e[r] = 1.0;
            let col = self.apply_projector(q, &e);
            p.set_column(r, &col);
        }
        p
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `Σ_{j used} v_j v_jᵀ / (λ_j + μ)` over the directions with weight in the used block.
    fn damped_inverse(
        e: &(SVector<f64, N_MAX>, SMatrix<f64, N_MAX, N_MAX>),
        m: usize,
        mu: f64,
    ) -> SMatrix<f64, N_MAX, N_MAX> {
        let mut out = SMatrix::<f64, N_MAX, N_MAX>::zeros();
        for j in 0..N_MAX {
            let w: f64 = (0..m).map(|a| e.1[(a, j)] * e.1[(a, j)]).sum();
            if w > 0.5 {
                let c = e.1.column(j).into_owned();
                out += c * c.transpose() / (e.0[j] + mu);
            }
        }
        out
    }

    /// The runtime-size loops [`cholesky_shifted`] ran before its fixed-size blocks.
    fn cholesky_shifted_loops(
        a: &SMatrix<f64, N_MAX, N_MAX>,
        m: usize,
        shift: f64,
        l: &mut SMatrix<f64, N_MAX, N_MAX>,
    ) -> bool {
        for j in 0..m.min(N_MAX) {
            let mut d = a[(j, j)] - shift;
            for k in 0..j {
                d -= l[(j, k)] * l[(j, k)];
            }
            if !d.is_finite() || d <= 0.0 {
                return false;
            }
            let djj = d.sqrt();
            l[(j, j)] = djj;
            for i in j + 1..m.min(N_MAX) {
                let mut s = a[(i, j)];
                for k in 0..j {
                    s -= l[(i, k)] * l[(j, k)];
                }
                l[(i, j)] = s / djj;
            }
        }
        true
    }

    /// [`cholesky_shifted`] by fixed-size blocks is the runtime-size loops bit for bit: the
    /// same verdict and the same factor entries (and the same partial factor when it fails), for
    /// every `m` in 0..=8, random Gram matrices (positive definite, and indefinite after the
    /// shift), shifts from 0 to above the trace, and a non-finite entry.
    #[test]
    fn cholesky_blocks_equal_the_runtime_loops_bit_for_bit() {
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let (mut ok, mut failed) = (0, 0);
        for trial in 0..3000 {
            let m = trial % 9;
            let b = SMatrix::<f64, N_MAX, N_MAX>::from_fn(|_, _| next());
            let mut g = b * b.transpose();
            if trial % 50 == 7 {
                g[(m.min(N_MAX - 1), 0)] = f64::NAN;
            }
            let tr = g.trace();
            let shift = match trial % 3 {
                0 => 0.0,
                1 => (next() + 0.5) * 0.2 * tr,
                _ => (next() + 0.5) * 1.5 * tr,
            };
            let mut l1 = SMatrix::<f64, N_MAX, N_MAX>::from_fn(|_, _| next());
            let mut l2 = l1;
            let r1 = cholesky_shifted(&g, m, shift, &mut l1);
            let r2 = cholesky_shifted_loops(&g, m, shift, &mut l2);
            assert_eq!(r1, r2, "trial {trial}");
            for (x, y) in l1.iter().zip(l2.iter()) {
                assert_eq!(x.to_bits(), y.to_bits(), "trial {trial}");
            }
            if r1 {
                ok += 1;
            } else {
                failed += 1;
            }
        }
        assert!(ok > 500 && failed > 500, "{ok} {failed}");
    }

    /// The Gram block and the fast path's triangular solves by fixed-size blocks are the
    /// runtime-size loops bit for bit: every shape k = 1..=8, n = 1..=7 (tall and wide), 40
    /// random `Q̂` each; the padded Gram of the factorisation and `G⁻¹v` for a random `v`.
    #[test]
    fn gram_and_solve_blocks_equal_the_runtime_loops_bit_for_bit() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut fast = 0;
        for k in 1..=8 {
            for n in 1..=7 {
                let dims = Dims::new(k, n).unwrap();
                let (rows, tall) = (2 * k, 2 * k >= n);
                let m = if tall { n } else { rows };
                for _ in 0..40 {
                    let mut q = QMatrix::zeros();
                    for r in 0..rows {
                        for c in 0..n {
                            q[(r, c)] = next();
                        }
                    }
                    let mut want = SMatrix::<f64, N_MAX, N_MAX>::zeros();
                    for a in 0..m {
                        for b in a..m {
                            let mut acc = 0.0;
                            if tall {
                                for r in 0..rows {
                                    acc += q[(r, a)] * q[(r, b)];
                                }
                            } else {
                                for c in 0..n {
                                    acc += q[(a, c)] * q[(b, c)];
                                }
                            }
                            want[(a, b)] = acc;
                            want[(b, a)] = acc;
                        }
                    }
                    let mut p = Pinv::new();
                    if p.factor(&q, dims, &PinvConfig::default()).is_err() || !p.fast {
                        continue;
                    }
                    fast += 1;
                    for a in 0..m {
                        for b in 0..m {
                            assert_eq!(p.gram[(a, b)].to_bits(), want[(a, b)].to_bits());
                        }
                    }
                    let v = SVector::<f64, N_MAX>::from_fn(|_, _| next());
                    let mut out = SVector::<f64, N_MAX>::zeros();
                    for i in 0..m {
                        let mut s = v[i];
                        for j in 0..i {
                            s -= p.chol[(i, j)] * out[j];
                        }
                        out[i] = s / p.chol[(i, i)];
                    }
                    for i in (0..m).rev() {
                        let mut s = out[i];
                        for j in i + 1..m {
                            s -= p.chol[(j, i)] * out[j];
                        }
                        out[i] = s / p.chol[(i, i)];
                    }
                    let got = p.gram_inv_apply(&v);
                    for i in 0..N_MAX {
                        assert_eq!(got[i].to_bits(), out[i].to_bits());
                    }
                }
            }
        }
        assert!(fast > 1000, "{fast}");
    }

    /// The fixed-size decomposition of the used block equals the old padded one: the same
    /// eigenvalues and the same damped Gram inverse, to rounding (random Gram matrices of
    /// every size 1..=7, moderately and badly conditioned).
    #[test]
    fn block_eigen_equals_the_padded_decomposition() {
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        for m in 1..=N_MAX {
            for trial in 0..50 {
                let rows = m + 3;
                let mut q = SMatrix::<f64, 12, N_MAX>::zeros();
                for r in 0..rows {
                    for c in 0..m {
                        q[(r, c)] = rnd() * 10f64.powi((c as i32) * (trial % 3) - 2);
                    }
                }
                let mut g = SMatrix::<f64, N_MAX, N_MAX>::zeros();
                for a in 0..m {
                    for b in 0..m {
                        g[(a, b)] = (0..rows).map(|r| q[(r, a)] * q[(r, b)]).sum();
                    }
                }
                let trace: f64 = (0..m).map(|a| g[(a, a)]).sum();
                for a in m..N_MAX {
                    g[(a, a)] = 2.0 * trace;
                }
                let new = gram_eigen(&g, m).unwrap();
                let old = gram_eigen_padded(&g).unwrap();
                let mut ln: Vec<f64> = (0..m).map(|j| new.0[j]).collect();
                let mut lo: Vec<f64> = (0..N_MAX)
                    .filter(|j| (0..m).map(|a| old.1[(a, *j)].powi(2)).sum::<f64>() > 0.5)
                    .map(|j| old.0[j])
                    .collect();
                ln.sort_by(f64::total_cmp);
                lo.sort_by(f64::total_cmp);
                assert_eq!(ln.len(), lo.len());
                let lmax = lo[m - 1];
                for (a, b) in ln.iter().zip(&lo) {
                    assert!((a - b).abs() <= 1e-13 * lmax, "m={m}: {ln:?} vs {lo:?}");
                }
                let mu = 1e-3 * lmax;
                let dn = damped_inverse(&new, m, mu);
                let dold = damped_inverse(&old, m, mu);
                let scale = dold.abs().max();
                assert!(
                    (dn - dold).abs().max() <= 1e-11 * scale,
                    "m={m}: {}",
                    (dn - dold).abs().max() / scale
                );
            }
        }
    }

    /// The Cholesky band test of [`Pinv::factor`] against the eigen-decomposition path on the
    /// same `Q̂`: outside the damping band both give `μ² = 0` and the same `σ_min/σ_max` (bit for
    /// bit), and `Q̂⁺ b`, `Π v` agree to `1e-10` relative (the two factorisations of a Gram
    /// matrix of condition number up to `10⁶` round differently); inside the band the fast path
    /// is never taken, so everything is bit-identical. Every shape `k = 1..4`, `n = 1..7`, well
    /// and badly scaled columns, and matrices pushed into the band.
    #[test]
    fn cholesky_band_test_equals_the_eigen_path() {
        use super::super::Dims;
        let mut seed = 0x9e37_79b9_7f4a_7c15u64;
        let mut rnd = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            (seed >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
        };
        let cfg = PinvConfig::default();
        let (mut n_fast, mut n_band, mut worst) = (0, 0, 0.0f64);
        for k in 1..=4 {
            for n in 1..=N_MAX {
                let dims = Dims::new(k, n).unwrap();
                let rows = dims.rows();
                for trial in 0..40 {
                    let mut q = QMatrix::zeros();
                    for r in 0..rows {
                        for c in 0..n {
                            q[(r, c)] = rnd() * 10f64.powi((c as i32 % 3) * (trial % 3) - 1);
                        }
                    }
                    if trial % 4 == 3 {
                        // Push towards the band: one column (row) nearly a combination of others.
                        let t = 10f64.powi(-(trial % 7));
                        if rows >= n && n >= 2 {
                            for r in 0..rows {
                                q[(r, n - 1)] = q[(r, 0)] * 0.7 + q[(r, n - 1)] * t * 1e-3;
                            }
                        } else if rows >= 2 {
                            for c in 0..n {
                                q[(rows - 1, c)] = q[(0, c)] * 0.7 + q[(rows - 1, c)] * t * 1e-3;
                            }
                        }
                    }
                    let mut b = ImageVector::zeros();
                    for r in 0..rows {
                        b[r] = rnd();
                    }
                    let (mut fast, mut eig) = (Pinv::new(), Pinv::new());
                    let rf = fast.factor_with(&q, dims, &cfg, true);
                    let re = eig.factor_with(&q, dims, &cfg, false);
                    assert_eq!(rf.is_ok(), re.is_ok(), "k={k} n={n} trial={trial}");
                    if re.is_err() {
                        continue;
                    }
                    assert!(!eig.fast);
                    assert_eq!(fast.damping().to_bits(), eig.damping().to_bits());
                    assert_eq!(fast.sigma_ratio().to_bits(), eig.sigma_ratio().to_bits());
                    let (xf, xe) = (fast.solve(&q, &b), eig.solve(&q, &b));
                    let (pf, pe) = (fast.apply_projector(&q, &b), eig.apply_projector(&q, &b));
                    if fast.fast {
                        n_fast += 1;
                        assert!(eig.damping() == 0.0 && eig.sigma_ratio() >= cfg.damping_band);
                        let ex = (xf - xe).norm() / xe.norm();
                        let ep = (pf - pe).norm() / pe.norm().max(b.norm());
                        worst = worst.max(ex).max(ep);
                        assert!(ex <= 1e-10 && ep <= 1e-10, "k={k} n={n}: {ex:e} {ep:e}");
                    } else {
                        if dims.rows().min(n) >= 3 {
                            n_band += 1;
                        }
                        assert_eq!(xf, xe);
                        assert_eq!(pf, pe);
                    }
                }
            }
        }
        assert!(n_fast > 300 && n_band > 10, "fast {n_fast}, band {n_band}");
        println!("fast path {n_fast}, eigen path (m >= 3) {n_band}, worst relative {worst:e}");
    }
}
