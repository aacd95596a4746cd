//! Physical consistency of identified base parameters.
//!
//! Base parameters β are combinations of the standard ones, so "is β̂ physical?" means: is there
//! a standard parameter vector π with `K π = β̂` in which every body is a real mass distribution,
//! i.e. has a positive-definite pseudo-inertia `J(π_b) ≻ 0` (Wensing, Kim & Slotine 2017)? Both
//! sets are convex (an affine subspace and a product of shifted PSD cones), so alternating
//! projections between them (von Neumann / Bregman POCS) find a point of the intersection when
//! there is one. The projections are exact in the inner product `⟨π, π'⟩ = Σ_b tr(J(π_b) J(π'_b))`
//! (plus the Euclidean one on friction): onto the affine set by [`affine_projection`], onto the
//! cone by clipping the eigenvalues of each `J(π_b)` ([`psd_projection`]).

use nalgebra::{DMatrix, DVector, Matrix4, SMatrix};

use super::base::BaseParameters;
use crate::dynamics::{is_physically_consistent, pseudo_inertia};
use crate::error::{check_len, Result, UvsError};

/// The 10 parameters of a body from its pseudo-inertia `J = [[Σ, h], [hᵀ, m]]`:
/// `m = J₃₃`, `h = J[0..3, 3]`, `I = tr(Σ)·1 − Σ` (inverse of [`pseudo_inertia`], since
/// `Σ = ½tr(I)·1 − I` gives `tr(Σ) = ½tr(I)`).
pub fn params_from_pseudo_inertia(j: &Matrix4<f64>) -> [f64; 10] {
    let s = j.fixed_view::<3, 3>(0, 0);
    let tr = s.trace();
    let i = |a: usize, b: usize| if a == b { tr - s[(a, b)] } else { -s[(a, b)] };
    [
        j[(3, 3)],
        j[(0, 3)],
        j[(1, 3)],
        j[(2, 3)],
        i(0, 0),
        i(0, 1),
        i(0, 2),
        i(1, 1),
        i(1, 2),
        i(2, 2),
    ]
}

/// The Gram matrix `G_kl = tr(J(e_k) J(e_l))` of the pseudo-inertia inner product on one body's
/// 10 parameters (`‖π‖²_G = ‖J(π)‖²_F`).
fn body_gram() -> SMatrix<f64, 10, 10> {
    let e: Vec<Matrix4<f64>> = (0..10)
        .map(|k| {
            let mut p = [0.0; 10];
            p[k] = 1.0;
            pseudo_inertia(&p)
        })
        .collect();
    SMatrix::<f64, 10, 10>::from_fn(|k, l| (e[k] * e[l]).trace())
}

/// Projection onto `{π : K π = β}` in the metric G: `π = π₀ + G⁻¹Kᵀ (K G⁻¹ Kᵀ)⁻¹ (β − K π₀)`.
pub fn affine_projection(
    k: &DMatrix<f64>,
    g_inv: &DMatrix<f64>,
    kgk_inv: &DMatrix<f64>,
    beta: &DVector<f64>,
    pi0: &DVector<f64>,
) -> DVector<f64> {
    pi0 + g_inv * k.transpose() * (kgk_inv * (beta - k * pi0))
}

/// Projection of one body's parameters onto `{J(π) ⪰ ε·1}` in the Frobenius metric of J:
/// eigenvalues of `J(π)` clipped from below at ε.
pub fn psd_projection(p: &[f64; 10], eps: f64) -> [f64; 10] {
    let j = pseudo_inertia(p);
    let eig = nalgebra::SymmetricEigen::new(j);
    if eig.eigenvalues.iter().all(|&l| l >= eps) {
        return *p;
    }
    let d = eig.eigenvalues.map(|l| l.max(eps));
    let jc = eig.eigenvectors * Matrix4::from_diagonal(&d) * eig.eigenvectors.transpose();
    params_from_pseudo_inertia(&jc)
}

/// The outcome of [`feasible_standard`].
#[derive(Debug, Clone, PartialEq)]
pub struct Feasibility {
    /// Standard parameters with `K π = β` (to rounding), as physical as the search got.
    pub standard: Vec<f64>,
    /// Per body: physically consistent ([`is_physically_consistent`]).
    pub consistent: Vec<bool>,
    /// Iterations used.
    pub iterations: usize,
}

/// Looks for physically consistent standard parameters reproducing β (module documentation):
/// alternating projections from `start` (e.g. [`super::nearest_standard`]'s result), at most
/// `max_iter` rounds, margin `ε_b = 1e-6 · tr J(π_nom,b)` per body. The last step is always the
/// affine projection, so `K π = β` holds; a body reported consistent is proven so.
pub fn feasible_standard(
    base: &BaseParameters,
    beta: &[f64],
    pi_nom: &[f64],
    start: &[f64],
    max_iter: usize,
) -> Result<Feasibility> {
    let p = base.n_standard;
    let r = base.rank();
    let n = base.dof;
    check_len("beta", r, beta.len())?;
    check_len("params", p, pi_nom.len())?;
    check_len("start", p, start.len())?;
    let k = DMatrix::from_row_slice(r, p, &base.projection_matrix());
    let gb = body_gram();
    let gb_inv = gb.try_inverse().ok_or(UvsError::Singular {
        what: "pseudo-inertia Gram matrix",
    })?;
    let mut g_inv = DMatrix::<f64>::identity(p, p);
    for b in 0..n {
        g_inv
            .view_mut((10 * b, 10 * b), (10, 10))
            .copy_from(&gb_inv);
    }
    let kgk = &k * &g_inv * k.transpose();
    let kgk_inv = kgk.try_inverse().ok_or(UvsError::Singular {
        what: "base projection (K G⁻¹ Kᵀ)",
    })?;
    let beta = DVector::from_column_slice(beta);
    let eps: Vec<f64> = (0..n)
        .map(|b| {
            let mut q = [0.0; 10];
            q.copy_from_slice(&pi_nom[10 * b..10 * b + 10]);
            1e-6 * pseudo_inertia(&q).trace().abs().max(1e-12)
        })
        .collect();
    let check = |v: &DVector<f64>| -> Vec<bool> {
        (0..n)
            .map(|b| is_physically_consistent(&v.as_slice()[10 * b..10 * b + 10], 1e-12))
            .collect()
    };
    let mut x = affine_projection(
        &k,
        &g_inv,
        &kgk_inv,
        &beta,
        &DVector::from_column_slice(start),
    );
    let mut it = 0;
    while it < max_iter && !check(&x).iter().all(|c| *c) {
        for (b, e) in eps.iter().enumerate() {
            let mut q = [0.0; 10];
            q.copy_from_slice(&x.as_slice()[10 * b..10 * b + 10]);
            let c = psd_projection(&q, *e);
            x.as_mut_slice()[10 * b..10 * b + 10].copy_from_slice(&c);
        }
        x = affine_projection(&k, &g_inv, &kgk_inv, &beta, &x);
        it += 1;
    }
    let consistent = check(&x);
    Ok(Feasibility {
        standard: x.as_slice().to_vec(),
        consistent,
        iterations: it,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pseudo_inertia_round_trip_and_clipping() {
        let p = [1.2, 0.01, -0.02, 0.1, 0.02, 1e-4, -2e-4, 0.021, 3e-4, 0.005];
        let back = params_from_pseudo_inertia(&pseudo_inertia(&p));
        for (a, b) in p.iter().zip(&back) {
            assert!((a - b).abs() < 1e-15);
        }
        // Break the triangle inequality; the projection restores consistency.
        let bad = [1.0, 0.0, 0.0, 0.0, 0.001, 0.0, 0.0, 0.001, 0.0, 0.003];
        assert!(!is_physically_consistent(&bad, 1e-12));
        let fixed = psd_projection(&bad, 1e-6);
        assert!(is_physically_consistent(&fixed, 1e-12));
        // Already consistent: unchanged.
        assert_eq!(psd_projection(&p, 1e-9), p);
    }
}
