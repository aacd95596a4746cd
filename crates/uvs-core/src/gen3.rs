//! The Kinova Gen3 of Leite–Lizarralde §1.1: the Table 2 DH chain (d7 reaching the target's
//! centroid) and the 4-DoF reduced model driven by θ1, θ2, θ4, θ6.
//!
//! Angles follow the seed's convention (Table 2 writes joints 4 and 6 as `−θ + π`); the reduced
//! joint vector is `theta = [θ1, θ2, θ4, θ6]`. Corrections to the printed formulas are listed in
//! `docs/seed-errata.md`; each is proven by a test in this module.

use crate::dh::{DhChain, DhRow};
use crate::error::{check_finite, Result};
use nalgebra::{Isometry3, Matrix4, Vector4};
use std::f64::consts::PI;

/// Leite–Lizarralde Table 2: standard DH rows of the Gen3, base row first, joints θ1…θ7.
pub const TABLE2: [DhRow; 8] = [
    DhRow::fixed(PI, 0.0, 0.0, 0.285),
    DhRow::revolute(PI / 2.0, 0.0, 1.0, 0.0, 0.0),
    DhRow::revolute(PI / 2.0, 0.0, 1.0, PI, 0.0),
    DhRow::revolute(PI / 2.0, 0.0, 1.0, PI, -0.42),
    DhRow::revolute(PI / 2.0, 0.0, -1.0, PI, 0.0),
    DhRow::revolute(PI / 2.0, 0.0, 1.0, PI, -0.31),
    DhRow::revolute(PI / 2.0, 0.0, -1.0, PI, 0.0),
    DhRow::revolute(PI, 0.0, 1.0, PI, -0.36),
];

/// Values of the locked joints (θ3, θ5, θ7) of the reduced model, in the seed's convention.
///
/// The seed prints θ3 = π; only θ3 = 0 makes its closed-form kinematics agree with Table 2
/// (erratum E2, test `printed_fixed_theta3_disagrees_with_table2`).
pub const FIXED_JOINTS: [f64; 3] = [0.0, 0.0, 0.0];

/// Indices of the reduced model's active joints θ1, θ2, θ4, θ6 in the 7-vector θ1…θ7.
pub const ACTIVE_JOINTS: [usize; 4] = [0, 1, 3, 5];

/// The joint-sign map between the seed's angles and the URDF's, the one definition of it:
/// `q = URDF_SIGN ∘ θ` for the reduced joints `[θ1, θ2, θ4, θ6]` (Table 2 writes joints 4 and 6
/// as `−θ + π`, the URDF's zero pose absorbs the π: `q4 = −θ4`, `q6 = −θ6`).
pub const URDF_SIGN: [f64; 4] = [1.0, 1.0, -1.0, -1.0];

/// URDF angles `q` of the reduced Gen3 from the seed's `θ` ([`URDF_SIGN`]).
pub fn seed_to_urdf(theta: &[f64; 4]) -> [f64; 4] {
    core::array::from_fn(|i| URDF_SIGN[i] * theta[i])
}

/// The seed's `θ` from URDF angles `q` (the map is its own inverse).
pub fn urdf_to_seed(q: &[f64; 4]) -> [f64; 4] {
    seed_to_urdf(q)
}

/// Link lengths of the reduced model (Leite–Lizarralde §1.1): `l1 = d0`, `l2 = −d3`,
/// `l3 = −d5`, `l4 = −d7` of Table 2.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Links {
    pub l1: f64,
    pub l2: f64,
    pub l3: f64,
    pub l4: f64,
}

impl Links {
    /// The lengths read off [`TABLE2`] (0.285, 0.42, 0.31, 0.36 m).
    pub const SEED: Links = Links {
        l1: TABLE2[0].d0,
        l2: -TABLE2[3].d0,
        l3: -TABLE2[5].d0,
        l4: -TABLE2[7].d0,
    };
}

/// The sines and cosines that every §1.1–1.4 formula uses: `s1, c1, s2, c2, s24, c24, s246,
/// c246`, with `24 = θ2 − θ4` and `246 = θ2 − θ4 − θ6`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trig {
    pub s1: f64,
    pub c1: f64,
    pub s2: f64,
    pub c2: f64,
    pub s24: f64,
    pub c24: f64,
    pub s246: f64,
    pub c246: f64,
}

impl Trig {
    /// Leite–Lizarralde §1.1, the abbreviations.
    pub fn new(theta: &Vector4<f64>) -> Self {
        let x = [
            theta[0],
            theta[1],
            theta[1] - theta[2],
            theta[1] - theta[2] - theta[3],
        ];
        let (s, c) = crate::sincos::sin_cos4(x);
        let [s1, s2, s24, s246] = s;
        let [c1, c2, c24, c246] = c;
        Trig {
            s1,
            c1,
            s2,
            c2,
            s24,
            c24,
            s246,
            c246,
        }
    }

    /// The sines and cosines of the four joint angles `theta = [θ1, θ2, θ4, θ6]` from the
    /// abbreviations, without another `sin_cos`: `θ1`, `θ2` directly, and by the subtraction
    /// formulas `θ4 = θ2 − (θ2 − θ4)`, `θ6 = (θ2 − θ4) − (θ2 − θ4 − θ6)`:
    /// `sin θ4 = s2 c24 − c2 s24`, `cos θ4 = c2 c24 + s2 s24`, `sin θ6 = s24 c246 − c24 s246`,
    /// `cos θ6 = c24 c246 + s24 s246`. The last two pairs differ from `sin_cos` by the rounding
    /// of the differences `θ2 − θ4`, `θ2 − θ4 − θ6` that the abbreviations are taken of, within
    /// `ε(4 + |θ2| + |θ4| + |θ6|)` (absolute; test `joint_sin_cos_equals_libm`): what the
    /// Slotine–Li kernel's joint rotations need (`c p1 + s p2`, entries of size 1).
    pub fn joint_sin_cos(&self) -> [(f64, f64); 4] {
        [
            (self.s1, self.c1),
            (self.s2, self.c2),
            (
                self.s2 * self.c24 - self.c2 * self.s24,
                self.c2 * self.c24 + self.s2 * self.s24,
            ),
            (
                self.s24 * self.c246 - self.c24 * self.s246,
                self.c24 * self.c246 + self.s24 * self.s246,
            ),
        ]
    }
}

/// The 7-vector θ1…θ7 of the reduced model's configuration `theta = [θ1, θ2, θ4, θ6]`.
pub fn expand(theta: &Vector4<f64>) -> [f64; 7] {
    let f = FIXED_JOINTS;
    [theta[0], theta[1], f[0], theta[2], f[1], theta[3], f[2]]
}

/// Leite–Lizarralde Table 2: pose of the target frame (the QR-code centroid) for θ1…θ7.
pub fn fk_dh(q7: &[f64; 7]) -> Result<Isometry3<f64>> {
    check_finite("q7", q7)?;
    let mut t = TABLE2[0].transform(0.0);
    for (row, q) in TABLE2[1..].iter().zip(q7.iter()) {
        t *= row.transform(*q);
    }
    Ok(t)
}

/// The Table 2 chain as a general [`DhChain`] (7 joints). Construction allocates.
pub fn table2_chain() -> Result<DhChain> {
    DhChain::new(TABLE2.to_vec())
}

/// `r = l2 s2 + l3 s24 + l4 s246` and its θ2-derivative `r' = l2 c2 + l3 c24 + l4 c246`.
fn reach(l: &Links, t: &Trig) -> (f64, f64) {
    (
        l.l2 * t.s2 + l.l3 * t.s24 + l.l4 * t.s246,
        l.l2 * t.c2 + l.l3 * t.c24 + l.l4 * t.c246,
    )
}

/// Leite–Lizarralde §1.1, forward kinematics `[p_x, p_y, p_z, φ]` of the reduced model, with the
/// sign of `p_y` corrected to agree with Table 2 and with the printed Jacobian (erratum E1):
/// `p_y = −s1 (l2 s2 + l3 s24 + l4 s246)`.
pub fn fk(links: &Links, theta: &Vector4<f64>) -> Result<Vector4<f64>> {
    check_finite("theta", theta.as_slice())?;
    let t = Trig::new(theta);
    let (r, _) = reach(links, &t);
    let pz = links.l1 + links.l2 * t.c2 + links.l3 * t.c24 + links.l4 * t.c246;
    Ok(Vector4::new(
        t.c1 * r,
        -t.s1 * r,
        pz,
        theta[1] - theta[2] - theta[3],
    ))
}

/// Leite–Lizarralde §1.1, the manipulator Jacobian `J(θ)` of `[p_x, p_y, p_z, φ]` (as printed).
pub fn jacobian(links: &Links, theta: &Vector4<f64>) -> Result<Matrix4<f64>> {
    check_finite("theta", theta.as_slice())?;
    let t = Trig::new(theta);
    Ok(jacobian_trig(links, &t))
}

/// [`jacobian`] from precomputed [`Trig`] (no validation; used by the regressors).
pub fn jacobian_trig(l: &Links, t: &Trig) -> Matrix4<f64> {
    let (r, rp) = reach(l, t);
    let r4 = l.l3 * t.c24 + l.l4 * t.c246;
    let r6 = l.l4 * t.c246;
    let z4 = l.l3 * t.s24 + l.l4 * t.s246;
    let z6 = l.l4 * t.s246;
    Matrix4::new(
        -t.s1 * r,
        t.c1 * rp,
        -t.c1 * r4,
        -t.c1 * r6,
        -t.c1 * r,
        -t.s1 * rp,
        t.s1 * r4,
        t.s1 * r6,
        0.0,
        -r,
        z4,
        z6,
        0.0,
        1.0,
        -1.0,
        -1.0,
    )
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    pub(crate) fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64)
    }

    fn random_theta(s: &mut u64) -> Vector4<f64> {
        Vector4::from_fn(|_, _| lcg(s) * 2.0 * PI - PI)
    }

    /// `Trig::joint_sin_cos` against libm on 100,000 random configurations over several turns:
    /// the first two pairs are [`crate::sincos::sin_cos4`]'s, the derived ones within `ε(4 + |θ2| + |θ4| + |θ6|)`
    /// (absolute), and within `8ε` on the joints' own range (|θ| ≤ π; 4.5ε measured).
    #[test]
    fn joint_sin_cos_equals_libm() {
        let mut s = 0x5eed_u64;
        let (mut worst, mut worst_pi) = (0.0f64, 0.0f64);
        for k in 0..100_000 {
            let turns = if k % 2 == 0 { 1.0 } else { 4.0 };
            let th = Vector4::from_fn(|_, _| (lcg(&mut s) * 2.0 - 1.0) * turns * PI);
            let got = Trig::new(&th).joint_sin_cos();
            let scale = 4.0 + th[1].abs() + th[2].abs() + th[3].abs();
            let (s4, c4) = crate::sincos::sin_cos4([th[0], th[1], 0.0, 0.0]);
            for i in 0..4 {
                let want = th[i].sin_cos();
                if i < 2 {
                    assert_eq!(got[i], (s4[i], c4[i]));
                }
                let e = (got[i].0 - want.0).abs().max((got[i].1 - want.1).abs());
                worst = worst.max(e / (scale * f64::EPSILON));
                if turns == 1.0 {
                    worst_pi = worst_pi.max(e / f64::EPSILON);
                }
            }
        }
        assert!(worst <= 1.0, "worst {worst} ε(4 + |θ|)");
        assert!(worst_pi <= 8.0, "worst {worst_pi} ε on |θ| ≤ π");
    }

    #[test]
    fn seed_links_are_read_off_table2() {
        assert_eq!(
            Links::SEED,
            Links {
                l1: 0.285,
                l2: 0.42,
                l3: 0.31,
                l4: 0.36
            }
        );
    }

    #[test]
    fn closed_form_fk_equals_table2_chain() {
        let mut s = 1;
        for _ in 0..1000 {
            let th = random_theta(&mut s);
            let pose = fk_dh(&expand(&th)).unwrap();
            let p = fk(&Links::SEED, &th).unwrap();
            for i in 0..3 {
                assert!((pose.translation.vector[i] - p[i]).abs() < 1e-12);
            }
            // φ is the pitch of the target normal: z axis = (c1 sφ, −s1 sφ, cφ).
            let z = pose.rotation * nalgebra::Vector3::z();
            let (sp, cp) = p[3].sin_cos();
            let (s1, c1) = th[0].sin_cos();
            assert!((z - nalgebra::Vector3::new(c1 * sp, -s1 * sp, cp)).norm() < 1e-12);
        }
    }

    #[test]
    fn printed_py_sign_disagrees_with_table2() {
        // Erratum E1: the printed p_y = +s1(...) is off by a sign wherever s1·r ≠ 0.
        let th = Vector4::new(0.4, 0.7, -0.3, 0.2);
        let pose = fk_dh(&expand(&th)).unwrap();
        let t = Trig::new(&th);
        let (r, _) = reach(&Links::SEED, &t);
        assert!((pose.translation.vector[1] - t.s1 * r).abs() > 0.1);
        assert!((pose.translation.vector[1] + t.s1 * r).abs() < 1e-12);
    }

    #[test]
    fn printed_fixed_theta3_disagrees_with_table2() {
        // Erratum E2: with θ3 = π (as printed) the chain is not the printed closed form.
        let th = Vector4::new(0.4, 0.7, -0.3, 0.2);
        let mut q = expand(&th);
        q[2] = PI;
        let pose = fk_dh(&q).unwrap();
        let p = fk(&Links::SEED, &th).unwrap();
        assert!((pose.translation.vector - p.fixed_rows::<3>(0)).norm() > 0.1);
    }

    #[test]
    fn general_chain_agrees_with_const_table() {
        let chain = table2_chain().unwrap();
        let mut data = chain.data();
        let mut s = 5;
        for _ in 0..20 {
            let th = random_theta(&mut s);
            let q = expand(&th);
            chain.forward(&mut data, &q).unwrap();
            let a = data.tip().to_homogeneous();
            let b = fk_dh(&q).unwrap().to_homogeneous();
            assert!((a - b).abs().max() < 1e-12);
        }
    }

    #[test]
    fn jacobian_matches_central_differences() {
        let mut s = 3;
        let h = 1e-6;
        for _ in 0..1000 {
            let th = random_theta(&mut s);
            let j = jacobian(&Links::SEED, &th).unwrap();
            for c in 0..4 {
                let mut tp = th;
                let mut tm = th;
                tp[c] += h;
                tm[c] -= h;
                let d =
                    (fk(&Links::SEED, &tp).unwrap() - fk(&Links::SEED, &tm).unwrap()) / (2.0 * h);
                for r in 0..4 {
                    assert!((j[(r, c)] - d[r]).abs() < 1e-7);
                }
            }
        }
    }

    #[test]
    fn non_finite_theta_is_an_error() {
        let th = Vector4::new(0.0, f64::NAN, 0.0, 0.0);
        assert!(fk(&Links::SEED, &th).is_err());
        assert!(jacobian(&Links::SEED, &th).is_err());
        assert!(fk_dh(&[0.0, 0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0]).is_err());
    }
}
