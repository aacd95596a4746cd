//! R17 of the robust Leite–Lizarralde law (`docs/theory.md` § Robust Leite–Lizarralde, "R17
//! projective camera model"): the camera of Table 1 as the full projective map of the 4-DoF
//! chain, estimated from feature *positions* by recursive least squares.
//!
//! Eq. (1) is `J_v = [a_v^{1/2}(J⊥ − (p_xy − o_c) J_z); −2 a_v^{3/2} J_z]`. With `w = a_v^{-1/2}`
//! it is the Jacobian of `p_xy = o_c + N(θ)/w(θ)`, `a_v = w(θ)^{-2}` for any `N`, `w` with
//! `∂N/∂θ = J⊥`, `∂w/∂θ = J_z` (`ẇ = −½a^{-3/2}ȧ = J_z u`, `d/dt[(p − o_c)w] = J⊥ u`). §1.3–1.4
//! integrate to `N = B φ(θ)`, `w = bᵀφ(θ)` on the nine trigonometric terms of the chain,
//! `φ = [c1s2, c1s24, c1s246, s1s2, s1s24, s1s246, c2, c24, c246, 1]` (the last one for the
//! offsets), with `B` and `b` *restricted*: `N` only on the six horizontal terms with the
//! rotation structure of `a⊥`, `w` only on the three vertical ones (`a_z`). That restriction is
//! a camera whose optical axis is parallel to joint 1. A camera tilted by `ψ` sees depth change
//! with the horizontal terms (`sin ψ`) and image position with the vertical ones; the restricted
//! model then misses the positions by up to 5 px rms over the default envelope (least squares
//! on recorded runs, orbits up to 0.5 rad), and no adaptation of `a⊥`, `a_z` can remove it. R17
//! drops the restriction: `Θ = [B_x; B_y; b]ᵀ ∈ ℝ^{10×3}` (27 camera terms and 3 offsets), and
//! Table 1's Jacobians become `J⊥ = [B_x; B_y] ∂φ/∂θ`, `J_z = bᵀ ∂φ/∂θ`. With `Θ` built from
//! `a⊥`, `a_z` ([`embed_leite`]) they are exactly Table 1's (test
//! `embedding_reproduces_table1_jacobians`).
//!
//! The model is linear in `Θ` with a regressor of the measured joint angles only:
//! `y = [(p_x − o_cx)w, (p_y − o_cy)w, w] = Θᵀφ(θ)`, `w = a_v^{-1/2}`. [`PositionFilter`] fits
//! it over the past frames with exponential forgetting and a prior floor (Wang & Liu R9's
//! information filter, one 10×10 information matrix shared by the three outputs).

use crate::camera::OpticalAxis;
use crate::gen3::Trig;
use nalgebra::{Matrix2x4, RowVector4, SMatrix, SVector, Vector3, Vector6};

/// Number of regressor terms `φ(θ)` of R17 (nine trigonometric terms and the constant).
pub const N_PHI: usize = 10;
/// The regressor `φ(θ)`.
pub type Phi = SVector<f64, N_PHI>;
/// The parameter matrix `Θ` (columns: `N_x`, `N_y`, `w`).
pub type ProjParams = SMatrix<f64, N_PHI, 3>;

/// R17: the regressor `φ(θ) = [c1s2, c1s24, c1s246, s1s2, s1s24, s1s246, c2, c24, c246, 1]` of
/// the projective position model (Leite–Lizarralde §1.1's abbreviations; `s24 = sin(θ2 − θ4)`,
/// `s246 = sin(θ2 − θ4 − θ6)`).
pub fn regressor_phi(t: &Trig) -> Phi {
    Phi::from([
        t.c1 * t.s2,
        t.c1 * t.s24,
        t.c1 * t.s246,
        t.s1 * t.s2,
        t.s1 * t.s24,
        t.s1 * t.s246,
        t.c2,
        t.c24,
        t.c246,
        1.0,
    ])
}

/// R17: `∂φ/∂θ` (10×4, θ = [θ1, θ2, θ4, θ6]; the constant's row is zero).
pub fn regressor_phi_jacobian(t: &Trig) -> SMatrix<f64, N_PHI, 4> {
    let (s1, c1, s2, c2) = (t.s1, t.c1, t.s2, t.c2);
    let (s24, c24, s246, c246) = (t.s24, t.c24, t.s246, t.c246);
    SMatrix::<f64, N_PHI, 4>::from_row_slice(&[
        -s1 * s2,
        c1 * c2,
        0.0,
        0.0,
        -s1 * s24,
        c1 * c24,
        -c1 * c24,
        0.0,
        -s1 * s246,
        c1 * c246,
        -c1 * c246,
        -c1 * c246,
        c1 * s2,
        s1 * c2,
        0.0,
        0.0,
        c1 * s24,
        s1 * c24,
        -s1 * c24,
        0.0,
        c1 * s246,
        s1 * c246,
        -s1 * c246,
        -s1 * c246,
        0.0,
        -s2,
        0.0,
        0.0,
        0.0,
        -s24,
        s24,
        0.0,
        0.0,
        -s246,
        s246,
        s246,
        0.0,
        0.0,
        0.0,
        0.0,
    ])
}

/// R17: the parameter matrix of Table 1's restricted camera (`a⊥`, `a_z`, convention sign `s`),
/// offsets zero: `N_x = [a1, a2, a3, −a4, −a5, −a6, 0, 0, 0]`,
/// `N_y = s[−a4, −a5, −a6, −a1, −a2, −a3, 0, 0, 0]`, `w = s[0₆, a_z]` (so that
/// `[N_x; N_y] ∂φ/∂θ = J⊥` and `wᵀ∂φ/∂θ = J_z` of §1.3–1.4 as printed).
pub fn embed_leite(a_perp: &Vector6<f64>, a_z: &Vector3<f64>, axis: OpticalAxis) -> ProjParams {
    let s = axis.sign();
    let a = a_perp;
    let mut th = ProjParams::zeros();
    let nx = [a[0], a[1], a[2], -a[3], -a[4], -a[5]];
    let ny = [-a[3], -a[4], -a[5], -a[0], -a[1], -a[2]];
    for j in 0..6 {
        th[(j, 0)] = nx[j];
        th[(j, 1)] = s * ny[j];
    }
    for j in 0..3 {
        th[(6 + j, 2)] = s * a_z[j];
    }
    th
}

/// R17: the Table 1 parameters nearest to `Θ` (the least-squares inverse of [`embed_leite`] on
/// its image; exact for an embedded `Θ`). Only for telemetry (`â⊥`, `â_z` of the logs).
pub fn leite_part(th: &ProjParams, axis: OpticalAxis) -> (Vector6<f64>, Vector3<f64>) {
    let s = axis.sign();
    let (bx, by) = (th.column(0), th.column(1));
    let a = Vector6::new(
        0.5 * (bx[0] - s * by[3]),
        0.5 * (bx[1] - s * by[4]),
        0.5 * (bx[2] - s * by[5]),
        0.5 * (-bx[3] - s * by[0]),
        0.5 * (-bx[4] - s * by[1]),
        0.5 * (-bx[5] - s * by[2]),
    );
    let z = Vector3::new(s * th[(6, 2)], s * th[(7, 2)], s * th[(8, 2)]);
    (a, z)
}

/// R17: Table 1's `J⊥ = [N_x; N_y] ∂φ/∂θ` and `J_z = wᵀ ∂φ/∂θ` of the projective model, the
/// product `Θᵀ ∂φ/∂θ` ([`regressor_phi_jacobian`]) in closed form. With `Θ_{j}` output k's
/// coefficient of φ's term j and, for the three angles `x ∈ {θ2, θ2−θ4, θ2−θ4−θ6}` of §1.1 with
/// coefficients `(Θ_a, Θ_b, Θ_c)` of `(c1 sin x, s1 sin x, cos x)`:
/// `T_x = (Θ_a c1 + Θ_b s1) cos x − Θ_c sin x` (the derivative of those three terms in x), the
/// columns are `∂/∂θ1 = Σ_x (Θ_b c1 − Θ_a s1) sin x`, `∂/∂θ2 = T_2 + T_24 + T_246`,
/// `∂/∂θ4 = −(T_24 + T_246)`, `∂/∂θ6 = −T_246` (each `x` is `θ2 − …`): a third of the product's
/// flops and none on its 18 zero entries (test `closed_form_jacobians_equal_the_product`).
pub fn projective_jacobians(th: &ProjParams, t: &Trig) -> (Matrix2x4<f64>, RowVector4<f64>) {
    let sx = [t.s2, t.s24, t.s246];
    let cx = [t.c2, t.c24, t.c246];
    let mut j = [[0.0; 4]; 3];
    for (k, row) in j.iter_mut().enumerate() {
        let c = th.column(k);
        let mut d1 = 0.0;
        let mut tx = [0.0; 3];
        for x in 0..3 {
            let (ta, tb, tc) = (c[x], c[3 + x], c[6 + x]);
            d1 += (tb * t.c1 - ta * t.s1) * sx[x];
            tx[x] = (ta * t.c1 + tb * t.s1) * cx[x] - tc * sx[x];
        }
        let t46 = tx[1] + tx[2];
        *row = [d1, tx[0] + t46, -t46, -tx[2]];
    }
    (
        Matrix2x4::new(
            j[0][0], j[0][1], j[0][2], j[0][3], j[1][0], j[1][1], j[1][2], j[1][3],
        ),
        RowVector4::new(j[2][0], j[2][1], j[2][2], j[2][3]),
    )
}

/// R17: the measured outputs `y = [(p_x − o_cx)w, (p_y − o_cy)w, w]`, `w = a_v^{-1/2}` of a
/// detection `p_v = [p_x, p_y, a_v]` (`None` for a non-positive or non-finite area).
pub fn measured_outputs(p_v: &Vector3<f64>, o_c: &nalgebra::Vector2<f64>) -> Option<Vector3<f64>> {
    if !(p_v[2] > 0.0 && p_v.iter().all(|v| v.is_finite())) {
        return None;
    }
    let w = 1.0 / p_v[2].sqrt();
    Some(Vector3::new(
        (p_v[0] - o_c[0]) * w,
        (p_v[1] - o_c[1]) * w,
        w,
    ))
}

/// `A⁻¹b` for a symmetric positive definite `A` (10×10, the lower triangle read) by its
/// `LDLᵀ` factorisation (Crout order: no square root, one division per pivot, the other
/// entries multiplied by its reciprocal; fixed size, no allocation), then `L y = b`,
/// `D z = y`, `Lᵀx = z`. The same solution as nalgebra's Cholesky to rounding (test
/// `spd_solve_equals_cholesky`). `None` when a pivot is not positive and finite (not
/// positive definite, or not finite).
pub fn spd_solve(a: &SMatrix<f64, N_PHI, N_PHI>, b: &Phi) -> Option<Phi> {
    const N: usize = N_PHI;
    // l[i][j] (j < i): the unit lower factor; u[i][j] = l[i][j] d_j; rd[j] = 1/d_j.
    let mut l = [[0.0; N]; N];
    let mut u = [[0.0; N]; N];
    let mut rd = [0.0; N];
    for j in 0..N {
        let mut d = a[(j, j)];
        for k in 0..j {
            d -= l[j][k] * u[j][k];
        }
        if !(d > 0.0 && d < f64::INFINITY) {
            return None;
        }
        let r = 1.0 / d;
        rd[j] = r;
        for i in j + 1..N {
            let mut s = a[(i, j)];
            for k in 0..j {
                s -= l[i][k] * u[j][k];
            }
            u[i][j] = s;
            l[i][j] = s * r;
        }
    }
    let mut x = *b;
    for i in 0..N {
        let mut s = x[i];
        for k in 0..i {
            s -= l[i][k] * x[k];
        }
        x[i] = s;
    }
    for i in 0..N {
        x[i] *= rd[i];
    }
    for i in (0..N).rev() {
        let mut s = x[i];
        for k in i + 1..N {
            s -= l[k][i] * x[k];
        }
        x[i] = s;
    }
    Some(x)
}

/// Settings of [`PositionFilter`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FilterGains {
    /// Forgetting time constant `T` (s): `λ = exp(−Δt/T)` per update.
    pub memory_s: f64,
    /// Weight of the prior, in frames of the first frame's information.
    pub prior_frames: f64,
    /// Prior weight of the constant (offset) term relative to the others (R9a's `r`).
    pub offset_prior_ratio: f64,
    /// Weight of the prior on the terms outside Table 1's structure (the vertical terms of
    /// `N`, the horizontal ones of `w`: a tilted optical axis), in frames like `prior_frames`.
    pub tilt_prior_frames: f64,
}

/// Whether term `j` of output `k` (0, 1: `N_x`, `N_y`; 2: `w`) is outside Table 1's structure.
fn is_tilt_term(j: usize, k: usize) -> bool {
    match k {
        0 | 1 => (6..9).contains(&j),
        _ => j < 6,
    }
}

/// R17: the recursive least-squares fit of `y = Θᵀφ(θ)` (Wang & Liu R9's information filter on
/// the projective model; `docs/theory.md`). At each accepted frame (`φ = φ(θ_c)` at the capture
/// time, `e = Θᵀφ − y` the a-priori residual of each output):
///
/// * `R⁺ = λR + φφᵀ`, `M_k⁺ = R⁺ + P_k` for each output `k` (`λ = exp(−Δt/T)`; the prior
///   `P_k = ε diag(π_k)` fixed at the first frame, `ε = |φ|²/10`, `π_kj = prior_frames` on
///   Table 1's terms of output `k`, `tilt_prior_frames` on the others, `r·prior_frames` on
///   the constant),
/// * `Θ_k ← Θ_k − M_k⁺⁻¹φ e_k` (the `LDLᵀ` solve [`spd_solve`] of the 10×10 `M_k⁺`: fixed size, no allocation).
///
/// With `V = ½ Σ_k ΔΘ_kᵀ M_k ΔΘ_k` (`ΔΘ = Θ − Θ*`, `y = Θ*ᵀφ + n`) and `A_k = λR + P_k`:
/// `2V⁺ = Σ_k (ΔΘ_kᵀA_kΔΘ_k − q_k + n_k²)`, `q_k = e_k²/(1 + φᵀA_k⁻¹φ)` exactly, so a frame
/// lowers `V` whenever `Σq_k > ‖n‖²` and `V ≥ ½ Σ_k ΔΘ_kᵀP_kΔΘ_k` bounds the estimate (no
/// projection needed). The first frame also sets the offsets so that the model reproduces it.
#[derive(Debug, Clone, PartialEq)]
pub struct PositionFilter {
    /// `R`: the exponentially forgotten information `Σ λ^j φ_jφ_jᵀ`.
    pub r_mat: SMatrix<f64, N_PHI, N_PHI>,
    /// The diagonals of the priors `P_k` (columns; zero before the first frame).
    pub prior: ProjParams,
    /// Capture time of the last update.
    pub t_last: f64,
    /// Whether the first frame was seen.
    pub started: bool,
    /// Frames used.
    pub updates: u64,
}

impl Default for PositionFilter {
    fn default() -> Self {
        PositionFilter {
            r_mat: SMatrix::zeros(),
            prior: ProjParams::zeros(),
            t_last: f64::NEG_INFINITY,
            started: false,
            updates: 0,
        }
    }
}

impl PositionFilter {
    /// `½ Σ_k δ_kᵀ M_k δ_k` for a parameter difference `δ` (`M_k = R + P_k`).
    pub fn metric(&self, d: &ProjParams) -> f64 {
        let mut v = 0.0;
        for k in 0..3 {
            let c = d.column(k);
            let mut m = self.r_mat * c;
            for j in 0..N_PHI {
                m[j] += self.prior[(j, k)] * c[j];
            }
            v += 0.5 * c.dot(&m);
        }
        v
    }

    /// One frame: `phi = φ(θ_c)`, `y` the measured outputs, `t` the capture time. Returns whether
    /// `Θ` changed (false: a degenerate or non-finite update, nothing changed).
    pub fn update(
        &mut self,
        th: &mut ProjParams,
        phi: &Phi,
        y: &Vector3<f64>,
        t: f64,
        g: &FilterGains,
    ) -> bool {
        if !(phi.iter().all(|v| v.is_finite()) && y.iter().all(|v| v.is_finite()) && t.is_finite())
        {
            return false;
        }
        if !self.started {
            let eps = phi.norm_squared() / N_PHI as f64;
            if !(eps.is_finite() && eps > 0.0) {
                return false;
            }
            let mut p = ProjParams::zeros();
            for k in 0..3 {
                for j in 0..N_PHI {
                    p[(j, k)] = eps
                        * if j == N_PHI - 1 {
                            g.prior_frames * g.offset_prior_ratio
                        } else if is_tilt_term(j, k) {
                            g.tilt_prior_frames
                        } else {
                            g.prior_frames
                        };
                }
            }
            // The offsets reproduce the first frame.
            let e = th.transpose() * phi - y;
            for k in 0..3 {
                th[(N_PHI - 1, k)] -= e[k];
            }
            self.prior = p;
            self.started = true;
            self.t_last = t;
        }
        let dt = (t - self.t_last).max(0.0);
        let lam = (-dt / g.memory_s).exp();
        let r_new = self.r_mat * lam + phi * phi.transpose();
        let e = th.transpose() * phi - y;
        if !e.iter().all(|v| v.is_finite()) {
            return false;
        }
        let mut step = ProjParams::zeros();
        // `(R + P_k)⁻¹φ`, once per distinct prior column (the N_x and N_y columns share theirs):
        // the same arithmetic as one factorisation per column.
        let mut gain = Phi::zeros();
        for k in 0..3 {
            if k == 0 || self.prior.column(k) != self.prior.column(k - 1) {
                let mut m = r_new;
                for j in 0..N_PHI {
                    m[(j, j)] += self.prior[(j, k)];
                }
                let Some(g) = spd_solve(&m, phi) else {
                    return false;
                };
                gain = g;
            }
            let h = gain * e[k];
            if !h.iter().all(|v| v.is_finite()) {
                return false;
            }
            step.set_column(k, &h);
        }
        *th -= step;
        self.r_mat = r_new;
        self.t_last = t;
        self.updates += 1;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `spd_solve` against nalgebra's Cholesky on random SPD matrices over 12 decades of
    /// conditioning (`A = QΛQᵀ + φφᵀ`-like: Gram matrices of random regressors plus a
    /// diagonal prior): the solutions agree within `1e3 ε κ(A)` relative, `A x = b` holds to
    /// the same, and a matrix that is not positive definite (a negative or zero or NaN pivot)
    /// gives `None` as the Cholesky does.
    #[test]
    fn spd_solve_equals_cholesky() {
        let mut s = 0x5eed_cafe_u64;
        let mut rnd = || crate::gen3::tests::lcg(&mut s) * 2.0 - 1.0;
        for case in 0..300 {
            let frames = 1 + case % 40;
            let mut a = SMatrix::<f64, N_PHI, N_PHI>::zeros();
            for _ in 0..frames {
                let phi = Phi::from_fn(|_, _| rnd());
                a += phi * phi.transpose() * 10f64.powf(3.0 * rnd());
            }
            let floor = 10f64.powf(-6.0 + 3.0 * rnd());
            for j in 0..N_PHI {
                a[(j, j)] += floor * (1.0 + rnd().abs());
            }
            let b = Phi::from_fn(|_, _| rnd());
            let want = nalgebra::linalg::Cholesky::new(a).unwrap().solve(&b);
            let got = spd_solve(&a, &b).unwrap();
            let ev = a.symmetric_eigenvalues();
            let kappa = ev.max() / ev.min();
            let tol = 1e3 * f64::EPSILON * kappa;
            assert!(
                (got - want).norm() <= tol * want.norm(),
                "case {case}: κ {kappa:e}, |Δ| {:e}",
                (got - want).norm() / want.norm()
            );
            assert!((a * got - b).norm() <= tol * a.norm() * got.norm());
        }
        // Not positive definite: an indefinite matrix, a zero pivot, a NaN, an infinity.
        let mut a = SMatrix::<f64, N_PHI, N_PHI>::identity();
        a[(3, 3)] = -1.0;
        assert!(spd_solve(&a, &Phi::repeat(1.0)).is_none());
        assert!(nalgebra::linalg::Cholesky::new(a).is_none());
        a[(3, 3)] = 0.0;
        assert!(spd_solve(&a, &Phi::repeat(1.0)).is_none());
        let mut a = SMatrix::<f64, N_PHI, N_PHI>::identity();
        a[(9, 0)] = 2.0; // lower triangle read: pivot 9 becomes 1 − 4 < 0
        assert!(spd_solve(&a, &Phi::repeat(1.0)).is_none());
        a[(9, 0)] = f64::NAN;
        assert!(spd_solve(&a, &Phi::repeat(1.0)).is_none());
        let mut a = SMatrix::<f64, N_PHI, N_PHI>::identity();
        a[(5, 5)] = f64::INFINITY;
        assert!(spd_solve(&a, &Phi::repeat(1.0)).is_none());
    }
    use crate::leite::{j_perp_trig, j_z_trig};
    use nalgebra::{Vector2, Vector4};

    use crate::control::leite::robust::tests::Lcg;

    fn random_theta(rng: &mut Lcg) -> Vector4<f64> {
        Vector4::from_fn(|_, _| rng.range(-2.5, 2.5))
    }

    /// Filter settings over their useful ranges (memory, priors, the offset and tilt ratios).
    fn random_gains(rng: &mut Lcg) -> FilterGains {
        FilterGains {
            memory_s: rng.range(0.5, 20.0),
            prior_frames: rng.range(1.0, 30.0),
            offset_prior_ratio: rng.range(1e-3, 1.0),
            tilt_prior_frames: rng.range(0.1, 30.0),
        }
    }

    #[test]
    fn regressor_jacobian_equals_finite_differences() {
        let mut rng = Lcg(3);
        for _ in 0..50 {
            let th = random_theta(&mut rng);
            let d = regressor_phi_jacobian(&Trig::new(&th));
            for c in 0..4 {
                let h = 1e-6;
                let mut tp = th;
                let mut tm = th;
                tp[c] += h;
                tm[c] -= h;
                let fd =
                    (regressor_phi(&Trig::new(&tp)) - regressor_phi(&Trig::new(&tm))) / (2.0 * h);
                for r in 0..N_PHI {
                    assert!((fd[r] - d[(r, c)]).abs() < 1e-8, "row {r} col {c}");
                }
            }
        }
    }

    /// The closed form of `projective_jacobians` equals the product `Θᵀ ∂φ/∂θ` it stands for,
    /// on random parameters and angles (to rounding of the product's sums).
    #[test]
    fn closed_form_jacobians_equal_the_product() {
        let mut rng = Lcg(17);
        for _ in 0..200 {
            let th = random_theta(&mut rng);
            let t = Trig::new(&th);
            let p = ProjParams::from_fn(|_, _| rng.range(-2.0, 2.0));
            let prod = p.transpose() * regressor_phi_jacobian(&t);
            let (jp, jz) = projective_jacobians(&p, &t);
            let scale = p.norm();
            for c in 0..4 {
                for r in 0..2 {
                    assert!(
                        (jp[(r, c)] - prod[(r, c)]).abs() <= 1e-14 * scale,
                        "{r} {c}"
                    );
                }
                assert!((jz[c] - prod[(2, c)]).abs() <= 1e-14 * scale, "z {c}");
            }
        }
    }

    #[test]
    fn embedding_reproduces_table1_jacobians() {
        let mut rng = Lcg(5);
        for axis in [OpticalAxis::PlusZ, OpticalAxis::MinusZ] {
            for _ in 0..50 {
                let th = random_theta(&mut rng);
                let t = Trig::new(&th);
                let a = Vector6::from_fn(|_, _| rng.range(-500.0, 500.0));
                let z = Vector3::from_fn(|_, _| rng.range(-1.0, 1.0));
                let p = embed_leite(&a, &z, axis);
                let (jp, jz) = projective_jacobians(&p, &t);
                let (jp0, jz0) = (j_perp_trig(&t, &a, axis), j_z_trig(&t, &z, axis));
                assert!(
                    (jp - jp0).norm() <= 1e-12 * jp0.norm().max(1.0),
                    "{jp} {jp0}"
                );
                assert!((jz - jz0).norm() <= 1e-12 * jz0.norm().max(1.0));
                let (a2, z2) = leite_part(&p, axis);
                assert!((a2 - a).norm() <= 1e-12 * a.norm());
                assert!((z2 - z).norm() <= 1e-12 * z.norm().max(1.0));
            }
        }
    }

    #[test]
    fn model_jacobian_is_the_feature_jacobian_of_eq1() {
        // p = o_c + N/w, a = w⁻²: its finite-difference Jacobian equals eq. (1) built from the
        // model's J⊥, J_z (crate::leite::feature_jacobian).
        let mut rng = Lcg(9);
        let o_c = Vector2::new(320.0, 240.0);
        for _ in 0..30 {
            let mut p = ProjParams::from_fn(|_, _| rng.range(-0.05, 0.05));
            // w = a_v^{-1/2} > 0 (eq. (1) takes a_v^{1/2} = 1/w): w ∈ [0.055, 0.145], a_v ≈ 100 px².
            for j in 0..N_PHI - 1 {
                p[(j, 2)] *= 0.1;
            }
            p[(N_PHI - 1, 2)] = 0.1;
            let th = random_theta(&mut rng);
            let feat = |q: &Vector4<f64>| {
                let y = p.transpose() * regressor_phi(&Trig::new(q));
                Vector3::new(
                    o_c[0] + y[0] / y[2],
                    o_c[1] + y[1] / y[2],
                    1.0 / (y[2] * y[2]),
                )
            };
            let pv = feat(&th);
            let (jp, jz) = projective_jacobians(&p, &Trig::new(&th));
            let jv = crate::leite::feature_jacobian(&jp, &jz, &pv, &o_c);
            for c in 0..4 {
                let h = 1e-7;
                let mut tp = th;
                let mut tm = th;
                tp[c] += h;
                tm[c] -= h;
                let fd = (feat(&tp) - feat(&tm)) / (2.0 * h);
                let col = jv.column(c);
                assert!((fd - col).norm() <= 1e-5 * (1.0 + col.norm()), "{fd} {col}");
            }
        }
    }

    fn gains() -> FilterGains {
        FilterGains {
            memory_s: 10.0,
            prior_frames: 10.0,
            offset_prior_ratio: 0.01,
            tilt_prior_frames: 10.0,
        }
    }

    #[test]
    fn filter_update_satisfies_the_metric_identity() {
        // 2V⁺ = Σ ΔᵀAΔ − q + ‖n‖² with A = λR + P, q = ‖e‖²/(1 + φᵀA⁻¹φ), for random true
        // models, noise and forgetting; V never rises on noise-free frames.
        let mut rng = Lcg(11);
        for case in 0..100 {
            let truth = ProjParams::from_fn(|_, _| rng.range(-1.0, 1.0));
            let mut est = truth + ProjParams::from_fn(|_, _| rng.range(-0.3, 0.3));
            let mut f = PositionFilter::default();
            let g = random_gains(&mut rng);
            let noisy = case % 2 == 0;
            let mut t = 0.0;
            for k in 0..15 {
                let phi = regressor_phi(&Trig::new(&random_theta(&mut rng)));
                let n = if noisy {
                    Vector3::from_fn(|_, _| rng.range(-0.01, 0.01))
                } else {
                    Vector3::zeros()
                };
                let y = truth.transpose() * phi + n;
                t += rng.range(0.01, 0.2);
                if k == 0 {
                    assert!(f.update(&mut est, &phi, &y, t, &g));
                    continue;
                }
                let v0 = f.metric(&(est - truth));
                let lam = (-(t - f.t_last) / g.memory_s).exp();
                let d = est - truth;
                let e = est.transpose() * phi - y;
                let mut da = 0.0;
                let mut q = 0.0;
                for c in 0..3 {
                    let mut a = f.r_mat * lam;
                    for j in 0..N_PHI {
                        a[(j, j)] += f.prior[(j, c)];
                    }
                    da += d.column(c).dot(&(a * d.column(c)));
                    let ainv_phi = a.cholesky().unwrap().solve(&phi);
                    q += e[c] * e[c] / (1.0 + phi.dot(&ainv_phi));
                }
                assert!(f.update(&mut est, &phi, &y, t, &g));
                let v1 = f.metric(&(est - truth));
                let rhs = da - q + n.norm_squared();
                assert!(
                    (2.0 * v1 - rhs).abs() <= 1e-7 * (2.0 * v1).abs().max(rhs.abs()).max(1e-12),
                    "case {case} frame {k}: {} vs {rhs}",
                    2.0 * v1
                );
                if !noisy {
                    assert!(v1 <= v0 * (1.0 + 1e-9) + 1e-15, "V rose: {v0} -> {v1}");
                }
            }
        }
    }

    /// The update with one factorisation per distinct prior column equals one factorisation
    /// per column bit for bit: the filter's own prior (N_x, N_y share a column) and priors whose
    /// three columns all differ.
    #[test]
    fn filter_update_shares_a_factorisation_only_between_equal_prior_columns() {
        let mut rng = Lcg(29);
        for case in 0..40 {
            let mut est = ProjParams::from_fn(|_, _| rng.range(-1.0, 1.0));
            let mut f = PositionFilter::default();
            let g = random_gains(&mut rng);
            let mut t = 0.0;
            for k in 0..12 {
                let phi = regressor_phi(&Trig::new(&random_theta(&mut rng)));
                let y = Vector3::from_fn(|_, _| rng.range(-1.0, 1.0));
                t += rng.range(0.01, 0.2);
                if k == 0 {
                    assert!(f.update(&mut est, &phi, &y, t, &g));
                    assert_eq!(f.prior.column(0), f.prior.column(1));
                    if case % 2 == 1 {
                        // Three different prior columns.
                        for j in 0..N_PHI {
                            f.prior[(j, 1)] *= 1.5;
                        }
                    }
                    continue;
                }
                // Reference: the update with one factorisation per column.
                let lam = (-(t - f.t_last) / g.memory_s).exp();
                let r_new = f.r_mat * lam + phi * phi.transpose();
                let e = est.transpose() * phi - y;
                let mut want = est;
                for c in 0..3 {
                    let mut m = r_new;
                    for j in 0..N_PHI {
                        m[(j, j)] += f.prior[(j, c)];
                    }
                    let h = spd_solve(&m, &phi).unwrap() * e[c];
                    for j in 0..N_PHI {
                        want[(j, c)] -= h[j];
                    }
                }
                assert!(f.update(&mut est, &phi, &y, t, &g));
                assert_eq!(est, want, "case {case} frame {k}");
            }
        }
    }

    #[test]
    fn filter_learns_a_tilted_camera_table1_cannot_represent() {
        // Consistency: truth a projective camera with terms outside Table 1's structure (a
        // tilted optical axis), start from a wrong Table 1 estimate; with a negligible prior
        // and no forgetting, 20 s of noise-free 60 Hz frames along a joint-space path give
        // the truth's Jacobians to 1 % along the path, while the nearest restricted (Table 1)
        // camera is off by more than 10 %. (The default prior keeps the directions this small
        // path hardly excites near the initial estimate; the envelope measures that choice.)
        let mut rng = Lcg(21);
        let axis = OpticalAxis::MinusZ;
        let a = Vector6::from_fn(|_, _| rng.range(-400.0, 400.0)) * 1e-3;
        let z = Vector3::new(0.2, 0.3, 0.1) * 1e-1;
        let mut truth = embed_leite(&a, &z, axis);
        for j in 0..6 {
            truth[(j, 2)] = 0.3 * z[j % 3]; // depth changes with horizontal terms (tilt)
        }
        for j in 6..9 {
            truth[(j, 0)] = 0.2 * a[j - 6];
            truth[(j, 1)] = -0.3 * a[j - 3];
        }
        truth[(9, 0)] = 0.01;
        truth[(9, 1)] = -0.02;
        truth[(9, 2)] = 0.12;
        let mut est = embed_leite(&(a * 1.4), &(z * 0.7), axis);
        let mut f = PositionFilter::default();
        let g = FilterGains {
            memory_s: 1e9,
            prior_frames: 1e-6,
            offset_prior_ratio: 1.0,
            tilt_prior_frames: 1e-6,
        };
        let th0 = Vector4::new(0.2, 0.3, -1.8, 2.1);
        let path = |t: f64| {
            th0 + Vector4::new(
                0.3 * (0.5 * t).sin(),
                0.2 * (0.37 * t).sin(),
                0.25 * (0.29 * t + 1.0).sin(),
                0.15 * (0.41 * t).cos(),
            )
        };
        for k in 0..1200 {
            let t = k as f64 / 60.0;
            let phi = regressor_phi(&Trig::new(&path(t)));
            let y = truth.transpose() * phi;
            assert!(f.update(&mut est, &phi, &y, t, &g));
        }
        // Relative errors of J⊥ and J_z at points of the path, against the truth.
        let rel = |m: &ProjParams, tr: &Trig| {
            let (jp, jz) = projective_jacobians(&truth, tr);
            let (ep, ez) = projective_jacobians(m, tr);
            ((jp - ep).norm() / jp.norm()).max((jz - ez).norm() / jz.norm())
        };
        let (ra, rz) = leite_part(&truth, axis);
        let restricted = embed_leite(&ra, &rz, axis);
        let mut worst = 0.0_f64;
        let mut worst_restricted = 0.0_f64;
        for k in 0..50 {
            let tr = Trig::new(&path(10.0 + k as f64 * 0.2));
            worst = worst.max(rel(&est, &tr));
            worst_restricted = worst_restricted.max(rel(&restricted, &tr));
        }
        assert!(
            worst < 0.01,
            "projective fit off by {worst} (restricted {worst_restricted})"
        );
        assert!(worst_restricted > 0.1, "restricted {worst_restricted}");
    }

    #[test]
    fn filter_refuses_non_finite_input_and_changes_nothing() {
        let mut est = embed_leite(
            &Vector6::repeat(0.1),
            &Vector3::repeat(0.01),
            OpticalAxis::MinusZ,
        );
        let before = est;
        let mut f = PositionFilter::default();
        let phi = regressor_phi(&Trig::new(&Vector4::new(0.1, 0.2, 0.3, 0.4)));
        assert!(!f.update(
            &mut est,
            &phi,
            &Vector3::new(f64::NAN, 0.0, 0.1),
            0.0,
            &gains()
        ));
        assert!(!f.update(&mut est, &phi, &Vector3::zeros(), f64::INFINITY, &gains()));
        assert_eq!(est, before);
        assert!(!f.started);
        let y = Vector3::new(0.3, -0.2, 0.1);
        assert!(f.update(&mut est, &phi, &y, 0.0, &gains()));
        // The first frame is reproduced by the offsets.
        assert!((est.transpose() * phi - y).norm() < 1e-12);
        assert!(measured_outputs(&Vector3::new(1.0, 2.0, 0.0), &Vector2::zeros()).is_none());
        let y = measured_outputs(
            &Vector3::new(330.0, 250.0, 400.0),
            &Vector2::new(320.0, 240.0),
        )
        .unwrap();
        assert!((y - Vector3::new(0.5, 0.5, 0.05)).norm() < 1e-15);
    }
}
