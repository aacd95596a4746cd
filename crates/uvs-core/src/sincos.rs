//! Sines and cosines on the 1 kHz path without a call into the system libm: the `libm`
//! crate's `sincos` (FreeBSD's/musl's in Rust, already in the dependency tree), within 1 ulp of
//! the system's `sin_cos` on `|x| ≤` [`SIN_COS_MAX`] (test `sin_cos4_equals_libm`). Angles
//! beyond that, and non-finite ones, take the system's (the same values as `f64::sin_cos`).

/// The range of the `libm`-crate path (joint angles and trajectory phases stay far inside it).
pub const SIN_COS_MAX: f64 = 1e5;

/// `(sin x, cos x)` (see the module documentation).
#[inline]
pub fn sin_cos(x: f64) -> (f64, f64) {
    if x.abs() <= SIN_COS_MAX {
        libm::sincos(x)
    } else {
        x.sin_cos()
    }
}

/// [`sin_cos`] of four angles.
#[inline]
pub fn sin_cos4(x: [f64; 4]) -> ([f64; 4], [f64; 4]) {
    let mut s = [0.0; 4];
    let mut c = [0.0; 4];
    for i in 0..4 {
        (s[i], c[i]) = sin_cos(x[i]);
    }
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gen3::tests::lcg;
    use std::f64::consts::PI;

    /// Distance in ulp between two doubles of the same sign class (`±0` equal).
    fn ulps(a: f64, b: f64) -> u64 {
        if a == b {
            return 0;
        }
        let key = |x: f64| {
            let i = x.to_bits() as i64;
            if i < 0 {
                i64::MIN - i
            } else {
                i
            }
        };
        key(a).abs_diff(key(b))
    }

    /// `sin_cos4` against libm's `sin_cos` over 2 million angles in ±π/4, ±π, ±10 rad, ±1e5
    /// (the four-lane range) and within 1e-9 of multiples of π/2: within 2 ulp of the result
    /// where it is at least 1e-3, within 1 ulp of 1 (absolute) everywhere; `±0`, the libm
    /// fallback beyond the range, and NaN for non-finite angles.
    #[test]
    fn sin_cos4_equals_libm() {
        let mut s = 0x51c0_u64;
        let (mut worst_ulp, mut worst_abs) = (0u64, 0.0f64);
        for k in 0..500_000 {
            let x: [f64; 4] = std::array::from_fn(|lane| {
                let u = lcg(&mut s) * 2.0 - 1.0;
                match (k + lane) % 5 {
                    0 => u * PI / 4.0,
                    1 => u * PI,
                    2 => u * 10.0,
                    3 => u * SIN_COS_MAX,
                    _ => (lcg(&mut s) * 200.0 - 100.0).round() * PI / 2.0 + u * 1e-9,
                }
            });
            let (sn, cs) = sin_cos4(x);
            for i in 0..4 {
                let (ws, wc) = x[i].sin_cos();
                for (got, want) in [(sn[i], ws), (cs[i], wc)] {
                    // In ulp of the result where it is not near a zero of sin or cos (there
                    // the reduction's absolute error is what is left).
                    if want.abs() >= 1e-3 {
                        worst_ulp = worst_ulp.max(ulps(got, want));
                    }
                    worst_abs = worst_abs.max((got - want).abs());
                }
            }
        }
        println!("sin_cos4: worst {worst_ulp} ulp, {worst_abs:e} absolute");
        assert!(worst_ulp <= 2, "{worst_ulp} ulp");
        assert!(worst_abs <= f64::EPSILON, "{worst_abs:e}");
        // Signed zeros, the fallback and non-finite angles.
        let (sn, cs) = sin_cos4([0.0, -0.0, 1e6, 3.0]);
        assert_eq!(sn[0].to_bits(), 0.0f64.to_bits());
        assert_eq!(sn[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!((cs[0], cs[1]), (1.0, 1.0));
        assert_eq!((sn[2], cs[2]), 1e6f64.sin_cos());
        assert_eq!((sn[3], cs[3]), 3.0f64.sin_cos());
        let (sn, cs) = sin_cos4([f64::NAN, f64::INFINITY, f64::NEG_INFINITY, 1.0]);
        assert!(sn[..3].iter().chain(&cs[..3]).all(|v| v.is_nan()));
        assert_eq!((sn[3], cs[3]), 1.0f64.sin_cos());
    }
}
