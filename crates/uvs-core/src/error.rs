//! The one error type of uvs-core.
//!
//! Every variant is built from `&'static str` and plain numbers so that constructing an error on
//! the 1 kHz hot path allocates nothing. Construction-time code (URDF parsing, scenario loading)
//! may use [`UvsError::Model`], which carries an owned message.

use core::fmt;

/// Errors returned by uvs-core. Hot-path functions never panic: they return one of these.
#[derive(Debug, Clone, PartialEq)]
pub enum UvsError {
    /// An argument holds NaN or an infinity.
    NonFinite { arg: &'static str },
    /// An argument has the wrong length or shape.
    Shape {
        arg: &'static str,
        expected: usize,
        got: usize,
    },
    /// An argument is outside its domain (e.g. a non-positive image area).
    Domain {
        arg: &'static str,
        reason: &'static str,
    },
    /// A matrix that must be inverted is singular or too ill-conditioned.
    Singular { what: &'static str },
    /// A model could not be built (URDF, scenario, chain definition).
    Model(String),
}

impl fmt::Display for UvsError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            UvsError::NonFinite { arg } => write!(f, "{arg}: contains a non-finite value"),
            UvsError::Shape { arg, expected, got } => {
                write!(f, "{arg}: expected length {expected}, got {got}")
            }
            UvsError::Domain { arg, reason } => write!(f, "{arg}: {reason}"),
            UvsError::Singular { what } => write!(f, "singular configuration: {what}"),
            UvsError::Model(msg) => write!(f, "{msg}"),
        }
    }
}

impl std::error::Error for UvsError {}

/// Result alias used across uvs-core.
pub type Result<T> = core::result::Result<T, UvsError>;

/// Returns `Err(NonFinite)` unless every value is finite.
///
/// Branch-free (one pass, no early exit, so the loop vectorises): a value is not finite exactly
/// when its 11 exponent bits are all ones, i.e. when adding one to the exponent field carries
/// into the sign bit; the carries of all values are OR-ed (the same answer as
/// `values.iter().all(|v| v.is_finite())`, test `check_finite_is_is_finite_on_every_class`).
#[inline]
pub fn check_finite(arg: &'static str, values: &[f64]) -> Result<()> {
    if all_finite(values) {
        Ok(())
    } else {
        Err(UvsError::NonFinite { arg })
    }
}

/// Whether every value is finite: the branch-free test of [`check_finite`].
#[inline]
pub fn all_finite(values: &[f64]) -> bool {
    all_finite_in([values])
}

/// Whether every value of every slice is finite: [`all_finite`]'s carries of all the slices
/// OR-ed, one test at the end (no branch per slice).
#[inline]
pub fn all_finite_in<const K: usize>(slices: [&[f64]; K]) -> bool {
    let mut carry = 0u64;
    for values in slices {
        for v in values {
            carry |= finite_carry(*v);
        }
    }
    carries_finite(carry)
}

/// The test of [`all_finite`] for one value: its exponent field plus one, whose top bit is set
/// exactly when `v` is not finite (all 11 exponent bits ones). OR the carries of many values
/// and test them once with [`carries_finite`].
#[inline(always)]
pub fn finite_carry(v: f64) -> u64 {
    const EXP: u64 = 0x7ff0_0000_0000_0000;
    const EXP_ONE: u64 = 0x0010_0000_0000_0000;
    (v.to_bits() & EXP).wrapping_add(EXP_ONE)
}

/// Whether OR-ed [`finite_carry`]s come from finite values only.
#[inline(always)]
pub fn carries_finite(carry: u64) -> bool {
    carry >> 63 == 0
}

/// Returns `Err(Shape)` unless `got == expected`.
#[inline]
pub fn check_len(arg: &'static str, expected: usize, got: usize) -> Result<()> {
    if got == expected {
        Ok(())
    } else {
        Err(UvsError::Shape { arg, expected, got })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finite_check_names_the_argument() {
        assert_eq!(check_finite("theta", &[0.0, 1.0]), Ok(()));
        let err = check_finite("theta", &[0.0, f64::NAN]).unwrap_err();
        assert_eq!(err, UvsError::NonFinite { arg: "theta" });
        assert!(err.to_string().starts_with("theta:"));
        assert!(check_finite("u", &[f64::INFINITY]).is_err());
    }

    /// The branch-free check is `iter().all(is_finite)` on every class of `f64` (zeros of both
    /// signs, subnormals, the extremes, infinities, NaNs of both signs with payloads), alone and
    /// in every position of a slice of finite values, and on 100,000 random bit patterns (one
    /// pattern alone and in pairs).
    #[test]
    fn check_finite_is_is_finite_on_every_class() {
        let classes = [
            0.0,
            -0.0,
            f64::MIN_POSITIVE,
            f64::from_bits(1),
            -f64::from_bits(0x000f_ffff_ffff_ffff),
            1.0,
            -3.5,
            f64::MAX,
            f64::MIN,
            f64::from_bits(0x7fef_ffff_ffff_ffff),
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            -f64::NAN,
            f64::from_bits(0x7ff0_0000_0000_0001),
            f64::from_bits(0xfff8_dead_beef_0001),
        ];
        let want = |v: &[f64]| v.iter().all(|x| x.is_finite());
        assert_eq!(check_finite("x", &[]), Ok(()));
        for c in classes {
            assert_eq!(check_finite("x", &[c]).is_ok(), c.is_finite(), "{c:?}");
            assert_eq!(all_finite(&[c]), c.is_finite(), "{c:?}");
            for pos in 0..5 {
                let mut v = [1.0, -2.0, 0.5, 7.0, -0.0];
                v[pos] = c;
                assert_eq!(check_finite("x", &v).is_ok(), want(&v), "{c:?} at {pos}");
                // The same value in any of three slices (one of them empty).
                let (a, b) = v.split_at(pos.min(3));
                assert_eq!(all_finite_in([a, &[], b]), want(&v), "{c:?} at {pos}");
                assert_eq!(all_finite_in([b, a]), want(&v), "{c:?} at {pos}");
            }
        }
        let mut s = 0x9e37_79b9_7f4a_7c15u64;
        let mut next = || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            s
        };
        for _ in 0..100_000 {
            let (a, b) = (f64::from_bits(next()), f64::from_bits(next()));
            assert_eq!(check_finite("x", &[a]).is_ok(), a.is_finite());
            assert_eq!(check_finite("x", &[a, b]).is_ok(), want(&[a, b]));
        }
    }

    #[test]
    fn len_check_reports_both_lengths() {
        let err = check_len("u", 4, 3).unwrap_err();
        assert_eq!(err.to_string(), "u: expected length 4, got 3");
        assert!(check_len("u", 4, 4).is_ok());
    }
}
