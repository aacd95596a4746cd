//! Wang & Liu eqs. (26)–(27): the potential `U(θ̂)` that keeps `M̂` at rank 3.
//!
//! The seed (and its transcription) leaves `p(θ̂)` undefined. We take
//! `p(θ̂) = det(M̂₁:₃,₁:₃)`, the determinant of the left 3×3 block of `M̂`:
//!
//! * for every genuine pinhole camera `M = s K [R | t]`, so `det(M₁:₃,₁:₃) = s³ a_u a_v det R ≠ 0`;
//! * `det ≠ 0` implies `rank M̂ = 3` (a 3×3 sub-block of rank 3), which is what Propositions 1–2
//!   need; the condition is sufficient (conservative), never weaker than rank 3;
//! * it is a cubic polynomial in θ̂ with a closed-form gradient (the cofactor matrix), smooth and
//!   cheap at 1 kHz, and does not involve `m34` (fixed), `m14` or `m24` (translation).
//!
//! `U` depends on `p` only: `U = 1/(e^{ηp²} − 1 + γ) + C` for `|p| < ε − φ`, a cubic spline
//! `(a/φ)(ε³/6 − ε p²/2 + |p|³/3)` for `ε − φ ≤ |p| ≤ ε` and 0 beyond ε, where `a` is eq. (27) and
//! `C` makes `U` continuous. Its `p`-derivative is exactly the printed eq. (26) factor; `U`, `U'`
//! are continuous at both breakpoints (tested).

use super::{Theta, N_THETA};
use crate::error::{Result, UvsError};
use nalgebra::Vector3;

/// The parameters η, γ, ε, φ of eqs. (26)–(27) (all positive, `φ < ε`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PotentialParams {
    eta: f64,
    gamma: f64,
    epsilon: f64,
    phi: f64,
    a: f64,
    c_inner: f64,
}

impl PotentialParams {
    /// Validates `η > 0`, `γ > 0`, `0 < φ < ε` and `η (ε − φ)² ≤ 700` (no overflow of `e^{ηp²}`).
    pub fn new(eta: f64, gamma: f64, epsilon: f64, phi: f64) -> Result<Self> {
        let all = [eta, gamma, epsilon, phi];
        if all.iter().any(|v| !v.is_finite() || *v <= 0.0) {
            return Err(UvsError::Domain {
                arg: "potential",
                reason: "eta, gamma, epsilon, phi must be positive and finite",
            });
        }
        if phi >= epsilon {
            return Err(UvsError::Domain {
                arg: "potential",
                reason: "need phi < epsilon",
            });
        }
        let b = epsilon - phi;
        if eta * b * b > 700.0 {
            return Err(UvsError::Domain {
                arg: "potential",
                reason: "eta (epsilon - phi)^2 must be <= 700",
            });
        }
        let a = Self::a_of(eta, gamma, b);
        let u_mid_b = (a / phi) * (epsilon.powi(3) / 6.0 - epsilon * b * b / 2.0 + b.powi(3) / 3.0);
        let c_inner = u_mid_b - 1.0 / ((eta * b * b).exp() - 1.0 + gamma);
        Ok(Self {
            eta,
            gamma,
            epsilon,
            phi,
            a,
            c_inner,
        })
    }

    /// Convenience: ε = r|p_ref|, φ = ε/4, η = 1/(ε − φ)², γ = 1 — the barrier acts only when
    /// `|p(θ̂)|` has fallen below the fraction `r` (0 < r < 1; the built-ins use ½) of a
    /// reference value (e.g. `p(θ̂(0))`).
    pub fn relative_to(p_ref: f64, r: f64) -> Result<Self> {
        if !(r.is_finite() && r > 0.0 && r < 1.0) {
            return Err(UvsError::Domain {
                arg: "barrier_ratio",
                reason: "must be in (0, 1)",
            });
        }
        let eps = r * p_ref.abs();
        let phi = 0.25 * eps;
        Self::new(1.0 / ((eps - phi) * (eps - phi)), 1.0, eps, phi)
    }

    fn a_of(eta: f64, gamma: f64, b: f64) -> f64 {
        let ex = (eta * b * b).exp();
        2.0 * eta * ex / ((ex - 1.0 + gamma) * (ex - 1.0 + gamma))
    }

    /// Wang & Liu eq. (27): `a = 2η e^{η(ε−φ)²} / (e^{η(ε−φ)²} − 1 + γ)²`.
    pub fn a(&self) -> f64 {
        self.a
    }
    /// ε (the barrier is off for `|p| > ε`).
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }
    /// φ (width of the blending band).
    pub fn phi(&self) -> f64 {
        self.phi
    }

    /// The potential `U(p)` whose p-derivative is the factor of eq. (26).
    pub fn value(&self, p: f64) -> f64 {
        let ap = p.abs();
        if ap > self.epsilon {
            0.0
        } else if ap >= self.epsilon - self.phi {
            let e = self.epsilon;
            (self.a / self.phi) * (e * e * e / 6.0 - e * p * p / 2.0 + ap * ap * ap / 3.0)
        } else {
            1.0 / ((self.eta * p * p).exp() - 1.0 + self.gamma) + self.c_inner
        }
    }

    /// Wang & Liu eq. (26), scalar factor: `dU/dp`, so that `∂U/∂θ̂ = (dU/dp) ∂p/∂θ̂`.
    pub fn slope(&self, p: f64) -> f64 {
        let ap = p.abs();
        if ap > self.epsilon {
            0.0
        } else if ap >= self.epsilon - self.phi {
            -(self.a / self.phi) * (self.epsilon - ap) * p
        } else {
            let ex = (self.eta * p * p).exp();
            let d = ex - 1.0 + self.gamma;
            -2.0 * self.eta * p * ex / (d * d)
        }
    }
}

/// `p(θ̂) = det(M̂₁:₃,₁:₃)` (our choice for the undefined p of eq. (26)).
pub fn singularity_measure(theta: &Theta) -> f64 {
    let (r0, r1, r2) = rows(theta);
    r0.dot(&r1.cross(&r2))
}

/// `∂p/∂θ̂` (11): the cofactors of the left 3×3 block; zero for m14, m24.
pub fn singularity_measure_gradient(theta: &Theta) -> Theta {
    let (r0, r1, r2) = rows(theta);
    let c0 = r1.cross(&r2);
    let c1 = r2.cross(&r0);
    let c2 = r0.cross(&r1);
    let mut g = Theta::zeros();
    for j in 0..3 {
        g[j] = c0[j];
        g[4 + j] = c1[j];
        g[8 + j] = c2[j];
    }
    g
}

fn rows(theta: &Theta) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    (
        Vector3::new(theta[0], theta[1], theta[2]),
        Vector3::new(theta[4], theta[5], theta[6]),
        Vector3::new(theta[8], theta[9], theta[10]),
    )
}

/// `U(θ̂) = U(p(θ̂))`.
pub fn potential_value(params: &PotentialParams, theta: &Theta) -> f64 {
    params.value(singularity_measure(theta))
}

/// Wang & Liu eq. (26): the potential force `∂U/∂θ̂` (11), piecewise in `|p|` with breakpoints
/// `ε − φ` and `ε`, zero beyond ε.
pub fn potential_gradient(params: &PotentialParams, theta: &Theta) -> Theta {
    let p = singularity_measure(theta);
    let s = params.slope(p);
    if s == 0.0 {
        return Theta::zeros();
    }
    let mut g = singularity_measure_gradient(theta);
    for j in 0..N_THETA {
        g[j] *= s;
    }
    g
}

/// Wang & Liu eq. (44), corrected (erratum WL-E17): the smallest `K2 = k I` for which the
/// potential term `−s_qᵀ(K2 − ‖ΔθᵀB2‖)‖∂U/∂θ̂‖ s_q` of eq. (43) is non-positive for all t,
/// `k ≥ σ ξ √(2V(0)/γ_min)`, with ξ = λ_max(B2), γ_min = λ_min(Γ) (both diagonal) and σ > 1.
/// Derivation: `‖ΔθᵀB2‖ ≤ ξ‖Δθ‖` and `½γ_min‖Δθ‖² ≤ ½ΔθᵀΓΔθ ≤ V(t) ≤ V(0)`. The printed
/// `σξ√V(0)/‖Γ‖` ([`k2_bound_printed`]) is not dimensionally a bound on `‖ΔθᵀB2‖`.
pub fn k2_lower_bound(v0: f64, gamma: &Theta, b2: &Theta, sigma: f64) -> Result<f64> {
    let (gmin, xi) = k2_inputs(v0, gamma, b2, sigma)?;
    Ok(sigma * xi * (2.0 * v0 / gmin).sqrt())
}

/// The bound as printed in eq. (44): `σ ξ √V(0)/‖Γ‖` (‖Γ‖ = λ_max(Γ)); wrong, see
/// [`k2_lower_bound`] and erratum WL-E17.
pub fn k2_bound_printed(v0: f64, gamma: &Theta, b2: &Theta, sigma: f64) -> Result<f64> {
    k2_inputs(v0, gamma, b2, sigma)?;
    let gmax = gamma.iter().cloned().fold(0.0, f64::max);
    let xi = b2.iter().cloned().fold(0.0, f64::max);
    Ok(sigma * xi * v0.sqrt() / gmax)
}

fn k2_inputs(v0: f64, gamma: &Theta, b2: &Theta, sigma: f64) -> Result<(f64, f64)> {
    let ok = v0.is_finite()
        && v0 >= 0.0
        && sigma.is_finite()
        && sigma > 1.0
        && gamma.iter().all(|g| g.is_finite() && *g > 0.0)
        && b2.iter().all(|b| b.is_finite() && *b >= 0.0);
    if !ok {
        return Err(UvsError::Domain {
            arg: "k2_bound",
            reason: "need V(0) >= 0, sigma > 1, Γ > 0 and B2 >= 0 (finite)",
        });
    }
    let gmin = gamma.iter().cloned().fold(f64::INFINITY, f64::min);
    let xi = b2.iter().cloned().fold(0.0, f64::max);
    Ok((gmin, xi))
}

#[cfg(test)]
mod k2_tests {
    use super::*;
    use crate::wang_liu::tests::Rng;

    /// WL-E17: on the sublevel set `½ΔθᵀΓΔθ ≤ V(0)` (random directions scaled to its boundary,
    /// and the worst axis), `‖ΔθᵀB2‖` never exceeds the corrected bound over σ, and the worst
    /// axis attains it when ξ and γ_min are on the same axis. The printed bound is exceeded in
    /// most draws: for `Γ = γI` it is `√(2γ)` times the true worst case, i.e. far too small
    /// for the seed-sized Γ (γ ≪ 1).
    #[test]
    fn corrected_k2_bound_covers_the_sublevel_set_and_the_printed_one_does_not() {
        let mut rng = Rng(44);
        let mut printed_violated = 0;
        for trial in 0..500 {
            let gamma = Theta::from_fn(|_, _| 10f64.powf(rng.uniform(-8.0, 2.0)));
            let b2 = Theta::from_fn(|_, _| 10f64.powf(rng.uniform(-10.0, 0.0)));
            let v0 = 10f64.powf(rng.uniform(-3.0, 3.0));
            let sigma = rng.uniform(1.01, 3.0);
            let bound = k2_lower_bound(v0, &gamma, &b2, sigma).unwrap() / sigma;
            let printed = k2_bound_printed(v0, &gamma, &b2, sigma).unwrap() / sigma;
            let mut worst = 0.0f64;
            for _ in 0..50 {
                let d = Theta::from_fn(|_, _| rng.uniform(-1.0, 1.0));
                let vq: f64 = (0..N_THETA).map(|j| 0.5 * gamma[j] * d[j] * d[j]).sum();
                let d = d * (v0 / vq).sqrt();
                worst = worst.max(d.component_mul(&b2).norm());
            }
            for j in 0..N_THETA {
                let mut d = Theta::zeros();
                d[j] = (2.0 * v0 / gamma[j]).sqrt();
                worst = worst.max(d.component_mul(&b2).norm());
            }
            assert!(
                worst <= bound * (1.0 + 1e-12),
                "trial {trial}: {worst} > {bound}"
            );
            printed_violated += usize::from(worst > printed);
        }
        assert!(
            printed_violated > 250,
            "printed bound violated in {printed_violated} of 500"
        );
        // Attained: Γ = γI, B2 = bI, Δθ along one axis on the boundary.
        let (g, b, v0) = (1e-5, 1e-9, 0.77);
        let bound = k2_lower_bound(v0, &Theta::repeat(g), &Theta::repeat(b), 2.0).unwrap() / 2.0;
        let mut d = Theta::zeros();
        d[3] = (2.0 * v0 / g).sqrt();
        assert!((d.component_mul(&Theta::repeat(b)).norm() - bound).abs() <= 1e-12 * bound);
        assert!(k2_lower_bound(1.0, &Theta::repeat(1.0), &Theta::repeat(1.0), 1.0).is_err());
        assert!(k2_lower_bound(f64::NAN, &Theta::repeat(1.0), &Theta::repeat(1.0), 2.0).is_err());
    }
}
