//! Leite–Lizarralde §1.2–1.4 and Table 1: the image-feature Jacobian of a target carried by the
//! 4-DoF Gen3, its planar and depth parameterisations and their regressors.
//!
//! Features are `p_v = [p_xy, a_v]` (centroid in px, area in px²), the joint vector is
//! `theta = [θ1, θ2, θ4, θ6]` and `u = [u1, u2, u4, u6]` a joint-velocity-like vector. Every
//! function has a validated form taking `theta` and a `_trig` form taking precomputed
//! [`Trig`] for the 1 kHz loop. The camera convention ([`OpticalAxis`]) enters as the sign `s`:
//! `J⊥` row 2 and `J_z` are multiplied by `s` (see [`crate::camera`]).

use crate::camera::OpticalAxis;
use crate::error::{check_finite, Result, UvsError};
use crate::gen3::{Links, Trig};
use nalgebra::{
    Matrix2x4, Matrix2x6, Matrix3, Matrix3x4, Matrix3x6, RowVector3, RowVector4, Vector2, Vector3,
    Vector4, Vector6,
};

/// The seed's principal point `o_c = [320, 240]` (px).
pub const SEED_O_C: [f64; 2] = [320.0, 240.0];

fn check_positive(arg: &'static str, v: f64) -> Result<()> {
    check_finite(arg, &[v])?;
    if v > 0.0 {
        Ok(())
    } else {
        Err(UvsError::Domain {
            arg,
            reason: "must be positive",
        })
    }
}

/// Validates image features: finite, area `a_v > 0`.
pub fn check_features(arg: &'static str, p_v: &Vector3<f64>) -> Result<()> {
    check_finite(arg, p_v.as_slice())?;
    if p_v[2] > 0.0 {
        Ok(())
    } else {
        Err(UvsError::Domain {
            arg,
            reason: "area a_v must be positive",
        })
    }
}

/// Leite–Lizarralde §1.3, the planar parameter vector
/// `a⊥ = βfα [l2 cφ, l3 cφ, l4 cφ, l2 sφ, l3 sφ, l4 sφ]` (φ: camera rotation about its axis).
pub fn a_perp(l: &Vector3<f64>, beta: f64, f_alpha: f64, phi: f64) -> Result<Vector6<f64>> {
    check_finite("l", l.as_slice())?;
    check_positive("beta", beta)?;
    check_positive("f_alpha", f_alpha)?;
    check_finite("phi", &[phi])?;
    let (s, c) = phi.sin_cos();
    let k = beta * f_alpha;
    Ok(Vector6::new(
        l[0] * k * c,
        l[1] * k * c,
        l[2] * k * c,
        l[0] * k * s,
        l[1] * k * s,
        l[2] * k * s,
    ))
}

/// Leite–Lizarralde §1.4, the depth parameter vector `a_z = β [l2, l3, l4]`.
pub fn a_z(l: &Vector3<f64>, beta: f64) -> Result<Vector3<f64>> {
    check_finite("l", l.as_slice())?;
    check_positive("beta", beta)?;
    Ok(l * beta)
}

/// `(l2, l3, l4)` of a link set, the lengths that enter `a⊥` and `a_z`.
pub fn planar_lengths(links: &Links) -> Vector3<f64> {
    Vector3::new(links.l2, links.l3, links.l4)
}

/// Leite–Lizarralde §1.3, the planar Jacobian `J⊥(θ; a⊥)` entry by entry as printed
/// (row 2 times the convention sign `s`).
pub fn j_perp_trig(t: &Trig, a: &Vector6<f64>, axis: OpticalAxis) -> Matrix2x4<f64> {
    let s = axis.sign();
    let (s1, c1, s2, c2, s24, c24, s246, c246) =
        (t.s1, t.c1, t.s2, t.c2, t.s24, t.c24, t.s246, t.c246);
    let j11 = -a[0] * s1 * s2
        - a[1] * s1 * s24
        - a[2] * s1 * s246
        - a[3] * c1 * s2
        - a[4] * c1 * s24
        - a[5] * c1 * s246;
    let j12 = a[0] * c1 * c2 + a[1] * c1 * c24 + a[2] * c1 * c246
        - a[3] * s1 * c2
        - a[4] * s1 * c24
        - a[5] * s1 * c246;
    let j13 = -a[1] * c1 * c24 - a[2] * c1 * c246 + a[4] * s1 * c24 + a[5] * s1 * c246;
    let j14 = -a[2] * c1 * c246 + a[5] * s1 * c246;
    let j21 = a[3] * s1 * s2 + a[4] * s1 * s24 + a[5] * s1 * s246
        - a[0] * c1 * s2
        - a[1] * c1 * s24
        - a[2] * c1 * s246;
    let j22 = -a[3] * c1 * c2
        - a[4] * c1 * c24
        - a[5] * c1 * c246
        - a[0] * s1 * c2
        - a[1] * s1 * c24
        - a[2] * s1 * c246;
    let j23 = a[4] * c1 * c24 + a[5] * c1 * c246 + a[1] * s1 * c24 + a[2] * s1 * c246;
    let j24 = a[5] * c1 * c246 + a[2] * s1 * c246;
    Matrix2x4::new(j11, j12, j13, j14, s * j21, s * j22, s * j23, s * j24)
}

/// Leite–Lizarralde §1.4, the depth Jacobian `J_z(θ; a_z)` as printed (times `s`).
pub fn j_z_trig(t: &Trig, a: &Vector3<f64>, axis: OpticalAxis) -> RowVector4<f64> {
    let s = axis.sign();
    let jz2 = -a[0] * t.s2 - a[1] * t.s24 - a[2] * t.s246;
    let jz3 = a[1] * t.s24 + a[2] * t.s246;
    let jz4 = a[2] * t.s246;
    RowVector4::new(0.0, s * jz2, s * jz3, s * jz4)
}

/// Leite–Lizarralde §1.3, the regressor `Y⊥(θ, u)` with `J⊥(θ) u = Y⊥(θ, u) a⊥`
/// (entry `Y⊥23` corrected, erratum E3; row 2 times `s`).
pub fn y_perp_trig(t: &Trig, u: &Vector4<f64>, axis: OpticalAxis) -> Matrix2x6<f64> {
    let s = axis.sign();
    let (s1, c1, s2, c2, s24, c24, s246, c246) =
        (t.s1, t.c1, t.s2, t.c2, t.s24, t.c24, t.s246, t.c246);
    let u24 = u[1] - u[2];
    let u246 = u[1] - u[2] - u[3];
    let y11 = -s2 * s1 * u[0] + c2 * c1 * u[1];
    let y12 = -s24 * s1 * u[0] + c24 * c1 * u24;
    let y13 = -s246 * s1 * u[0] + c246 * c1 * u246;
    let y14 = -s2 * c1 * u[0] - s1 * c2 * u[1];
    let y15 = -s24 * c1 * u[0] - c24 * s1 * u24;
    let y16 = -s246 * c1 * u[0] - s1 * c246 * u246;
    let y21 = -c1 * s2 * u[0] - c2 * s1 * u[1];
    let y22 = -s24 * c1 * u[0] - c24 * s1 * u24;
    let y23 = -s246 * c1 * u[0] - c246 * s1 * u246;
    let y24 = s2 * s1 * u[0] - c2 * c1 * u[1];
    let y25 = s24 * s1 * u[0] - c24 * c1 * u24;
    let y26 = s246 * s1 * u[0] - c246 * c1 * u246;
    Matrix2x6::new(
        y11,
        y12,
        y13,
        y14,
        y15,
        y16,
        s * y21,
        s * y22,
        s * y23,
        s * y24,
        s * y25,
        s * y26,
    )
}

/// Leite–Lizarralde §1.4, the regressor `Y_z(θ, u)` with `J_z(θ) u = Y_z(θ, u) a_z` (times `s`).
pub fn y_z_trig(t: &Trig, u: &Vector4<f64>, axis: OpticalAxis) -> RowVector3<f64> {
    let s = axis.sign();
    RowVector3::new(
        -t.s2 * u[1],
        -t.s24 * (u[1] - u[2]),
        -t.s246 * (u[1] - u[2] - u[3]),
    ) * s
}

/// Leite–Lizarralde Table 1, `Ȳ⊥(θ, p_v, u) = [a_v^{1/2} I2; 0 0] Y⊥(θ, u)`.
pub fn y_bar_perp_from(y_perp: &Matrix2x6<f64>, p_v: &Vector3<f64>) -> Matrix3x6<f64> {
    let r = p_v[2].sqrt();
    let mut out = Matrix3x6::zeros();
    out.fixed_rows_mut::<2>(0).copy_from(&(y_perp * r));
    out
}

/// Leite–Lizarralde Table 1, `Ȳ_z(θ, p_v, u) = [a_v^{1/2}(p_xy − o_c); 2 a_v^{3/2}] Y_z(θ, u)`.
pub fn y_bar_z_from(y_z: &RowVector3<f64>, p_v: &Vector3<f64>, o_c: &Vector2<f64>) -> Matrix3<f64> {
    let r = p_v[2].sqrt();
    let col = Vector3::new(
        r * (p_v[0] - o_c[0]),
        r * (p_v[1] - o_c[1]),
        2.0 * p_v[2] * r,
    );
    col * y_z
}

/// Leite–Lizarralde eq. (1): `J_v = [a_v^{1/2}(J⊥ − (p_xy − o_c) J_z); −2 a_v^{3/2} J_z]`.
pub fn feature_jacobian(
    j_perp: &Matrix2x4<f64>,
    j_z: &RowVector4<f64>,
    p_v: &Vector3<f64>,
    o_c: &Vector2<f64>,
) -> Matrix3x4<f64> {
    let r = p_v[2].sqrt();
    let d = Vector2::new(p_v[0] - o_c[0], p_v[1] - o_c[1]);
    let mut out = Matrix3x4::zeros();
    out.fixed_rows_mut::<2>(0)
        .copy_from(&((j_perp - d * j_z) * r));
    out.row_mut(2).copy_from(&(j_z * (-2.0 * p_v[2] * r)));
    out
}

/// Leite–Lizarralde eq. (1) applied to a joint vector `x`, without forming `J_v`:
/// `J_v x = [a_v^{1/2}(J⊥x − (p_xy − o_c) J_z x); −2 a_v^{3/2} J_z x]` (the same product to
/// rounding as [`feature_jacobian`]`· x`; test `feature_jacobian_mul_is_the_product`).
pub fn feature_jacobian_mul(
    j_perp: &Matrix2x4<f64>,
    j_z: &RowVector4<f64>,
    p_v: &Vector3<f64>,
    o_c: &Vector2<f64>,
    x: &Vector4<f64>,
) -> Vector3<f64> {
    let r = p_v[2].sqrt();
    let jpx = j_perp * x;
    let jzx = j_z.dot(&x.transpose());
    Vector3::new(
        r * (jpx[0] - (p_v[0] - o_c[0]) * jzx),
        r * (jpx[1] - (p_v[1] - o_c[1]) * jzx),
        -2.0 * p_v[2] * r * jzx,
    )
}

fn trig_of(theta: &Vector4<f64>) -> Result<Trig> {
    check_finite("theta", theta.as_slice())?;
    Ok(Trig::new(theta))
}

/// Validated [`j_perp_trig`].
pub fn j_perp(
    theta: &Vector4<f64>,
    a_perp: &Vector6<f64>,
    axis: OpticalAxis,
) -> Result<Matrix2x4<f64>> {
    let t = trig_of(theta)?;
    check_finite("a_perp", a_perp.as_slice())?;
    Ok(j_perp_trig(&t, a_perp, axis))
}

/// Validated [`j_z_trig`].
pub fn j_z(theta: &Vector4<f64>, a_z: &Vector3<f64>, axis: OpticalAxis) -> Result<RowVector4<f64>> {
    let t = trig_of(theta)?;
    check_finite("a_z", a_z.as_slice())?;
    Ok(j_z_trig(&t, a_z, axis))
}

/// Validated [`y_perp_trig`].
pub fn y_perp(theta: &Vector4<f64>, u: &Vector4<f64>, axis: OpticalAxis) -> Result<Matrix2x6<f64>> {
    let t = trig_of(theta)?;
    check_finite("u", u.as_slice())?;
    Ok(y_perp_trig(&t, u, axis))
}

/// Validated [`y_z_trig`].
pub fn y_z(theta: &Vector4<f64>, u: &Vector4<f64>, axis: OpticalAxis) -> Result<RowVector3<f64>> {
    let t = trig_of(theta)?;
    check_finite("u", u.as_slice())?;
    Ok(y_z_trig(&t, u, axis))
}

/// Validated `Ȳ⊥(θ, p_v, u)` (Table 1).
pub fn y_bar_perp(
    theta: &Vector4<f64>,
    p_v: &Vector3<f64>,
    u: &Vector4<f64>,
    axis: OpticalAxis,
) -> Result<Matrix3x6<f64>> {
    check_features("p_v", p_v)?;
    Ok(y_bar_perp_from(&y_perp(theta, u, axis)?, p_v))
}

/// Validated `Ȳ_z(θ, p_v, u)` (Table 1).
pub fn y_bar_z(
    theta: &Vector4<f64>,
    p_v: &Vector3<f64>,
    u: &Vector4<f64>,
    o_c: &Vector2<f64>,
    axis: OpticalAxis,
) -> Result<Matrix3<f64>> {
    check_features("p_v", p_v)?;
    check_finite("o_c", o_c.as_slice())?;
    Ok(y_bar_z_from(&y_z(theta, u, axis)?, p_v, o_c))
}

/// Leite–Lizarralde eq. (1) / Table 1 with estimates: `Ĵ_v(θ, p̂_v)` built from `J⊥(θ; â⊥)`
/// and `J_z(θ; â_z)`, so that `Ĵ_v w = Ȳ⊥ â⊥ − Ȳ_z â_z` for every `w`.
pub fn image_jacobian(
    theta: &Vector4<f64>,
    p_v: &Vector3<f64>,
    a_perp: &Vector6<f64>,
    a_z: &Vector3<f64>,
    o_c: &Vector2<f64>,
    axis: OpticalAxis,
) -> Result<Matrix3x4<f64>> {
    check_features("p_v", p_v)?;
    check_finite("o_c", o_c.as_slice())?;
    let jp = j_perp(theta, a_perp, axis)?;
    let jz = j_z(theta, a_z, axis)?;
    Ok(feature_jacobian(&jp, &jz, p_v, o_c))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{depth_to_area_beta, AxisAlignedCamera};
    use crate::gen3::{self, Links};
    use nalgebra::Vector4;
    use std::f64::consts::PI;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((*seed >> 11) as f64) / ((1u64 << 53) as f64)
    }
    fn v4(s: &mut u64, scale: f64) -> Vector4<f64> {
        Vector4::from_fn(|_, _| (lcg(s) * 2.0 - 1.0) * scale)
    }
    fn rel_close(a: f64, b: f64, scale: f64) -> bool {
        (a - b).abs() <= 1e-12 * scale.max(1.0)
    }
    const AXES: [OpticalAxis; 2] = [OpticalAxis::PlusZ, OpticalAxis::MinusZ];

    #[test]
    fn regressors_satisfy_their_linear_identities() {
        let mut s = 42;
        for _ in 0..500 {
            let th = v4(&mut s, PI);
            let u = v4(&mut s, 2.0);
            let l = Vector3::new(0.42, 0.31, 0.36) + Vector3::from_fn(|_, _| lcg(&mut s) * 0.1);
            let beta = 0.5 + lcg(&mut s) * 5.0;
            let fa = 300.0 + lcg(&mut s) * 900.0;
            let phi = (lcg(&mut s) * 2.0 - 1.0) * PI;
            let ap = a_perp(&l, beta, fa, phi).unwrap();
            let az = a_z(&l, beta).unwrap();
            let p_v = Vector3::new(
                100.0 + 400.0 * lcg(&mut s),
                50.0 + 300.0 * lcg(&mut s),
                100.0 + 3000.0 * lcg(&mut s),
            );
            let oc = Vector2::new(320.0, 240.0);
            for axis in AXES {
                let lhs = j_perp(&th, &ap, axis).unwrap() * u;
                let rhs = y_perp(&th, &u, axis).unwrap() * ap;
                let scale = ap.abs().max() * u.abs().max() * 3.0;
                for i in 0..2 {
                    assert!(rel_close(lhs[i], rhs[i], scale), "Y_perp row {i}");
                }
                let lz = (j_z(&th, &az, axis).unwrap() * u)[0];
                let rz = (y_z(&th, &u, axis).unwrap() * az)[0];
                assert!(rel_close(lz, rz, az.abs().max() * u.abs().max() * 3.0));
                let jv = image_jacobian(&th, &p_v, &ap, &az, &oc, axis).unwrap() * u;
                let yb = y_bar_perp(&th, &p_v, &u, axis).unwrap() * ap
                    - y_bar_z(&th, &p_v, &u, &oc, axis).unwrap() * az;
                let scale = jv.abs().max();
                for i in 0..3 {
                    assert!(
                        (jv[i] - yb[i]).abs() <= 1e-12 * scale.max(1.0),
                        "Jv row {i}"
                    );
                }
            }
        }
    }

    #[test]
    fn printed_y_perp_23_fails_the_identity() {
        // Erratum E3: printed Y⊥23 = −s246 c1 u1 − c24 s1 (u2 − u4).
        let th = Vector4::new(0.4, 0.9, -0.5, 0.3);
        let u = Vector4::new(0.2, -0.7, 0.4, 1.1);
        let t = Trig::new(&th);
        let printed = -t.s246 * t.c1 * u[0] - t.c24 * t.s1 * (u[1] - u[2]);
        let ap = Vector6::new(0.0, 0.0, 1.0, 0.0, 0.0, 0.0);
        let truth = (j_perp(&th, &ap, OpticalAxis::PlusZ).unwrap() * u)[1];
        assert!((printed - truth).abs() > 1e-2);
        assert!((y_perp(&th, &u, OpticalAxis::PlusZ).unwrap()[(1, 2)] - truth).abs() < 1e-14);
    }

    #[test]
    fn planar_jacobian_is_beta_k_p_perp_times_position_jacobian() {
        let mut s = 9;
        for axis in AXES {
            for _ in 0..200 {
                let th = v4(&mut s, PI);
                let phi = (lcg(&mut s) * 2.0 - 1.0) * PI;
                let cam = AxisAlignedCamera::new(
                    axis,
                    phi,
                    700.0,
                    Vector2::new(320.0, 240.0),
                    Vector3::zeros(),
                )
                .unwrap();
                let beta = 1.7;
                let jpos = gen3::jacobian(&Links::SEED, &th)
                    .unwrap()
                    .fixed_rows::<3>(0)
                    .into_owned();
                let l = planar_lengths(&Links::SEED);
                let jp = j_perp(&th, &a_perp(&l, beta, 700.0, phi).unwrap(), axis).unwrap();
                let jz = j_z(&th, &a_z(&l, beta).unwrap(), axis).unwrap();
                assert!((jp - cam.k_p_perp() * jpos * beta).abs().max() < 1e-10);
                assert!((jz - cam.k_pz() * jpos * beta).abs().max() < 1e-12);
            }
        }
    }

    #[test]
    fn feature_jacobian_matches_pinhole_projection() {
        let mut s = 77;
        let side = 0.1;
        for axis in AXES {
            let zcam = if axis == OpticalAxis::PlusZ {
                -1.5
            } else {
                3.0
            };
            for _ in 0..200 {
                let phi = (lcg(&mut s) * 2.0 - 1.0) * PI;
                let fa = 500.0 + 500.0 * lcg(&mut s);
                let cam = AxisAlignedCamera::new(
                    axis,
                    phi,
                    fa,
                    Vector2::new(320.0, 240.0),
                    Vector3::new(0.2, -0.1, zcam),
                )
                .unwrap();
                let beta = depth_to_area_beta(fa, side).unwrap();
                let th = v4(&mut s, 1.5);
                let dth = v4(&mut s, 1.0);
                let feat = |t: &Vector4<f64>| {
                    cam.features(
                        &gen3::fk(&Links::SEED, t)
                            .unwrap()
                            .fixed_rows::<3>(0)
                            .into_owned(),
                        side,
                    )
                    .unwrap()
                };
                let p_v = feat(&th);
                let l = planar_lengths(&Links::SEED);
                let jv = image_jacobian(
                    &th,
                    &p_v,
                    &a_perp(&l, beta, fa, phi).unwrap(),
                    &a_z(&l, beta).unwrap(),
                    &cam.o_c,
                    axis,
                )
                .unwrap();
                let h = 1e-6;
                let fd = (feat(&(th + dth * h)) - feat(&(th - dth * h))) / (2.0 * h);
                let pred = jv * dth;
                for i in 0..3 {
                    assert!(
                        (fd[i] - pred[i]).abs() <= 1e-6 * pred.abs().max().max(1.0),
                        "axis {axis:?} row {i}: {} vs {}",
                        fd[i],
                        pred[i]
                    );
                }
            }
        }
    }

    #[test]
    fn feature_jacobian_mul_is_the_product() {
        let mut s = 91;
        for _ in 0..2000 {
            let jp = Matrix2x4::from_fn(|_, _| 400.0 * (lcg(&mut s) - 0.5));
            let jz = RowVector4::from_fn(|_, _| 0.01 * (lcg(&mut s) - 0.5));
            let p_v = Vector3::new(640.0 * lcg(&mut s), 480.0 * lcg(&mut s), 1e4 * lcg(&mut s));
            let o_c = Vector2::new(320.0, 240.0);
            let x = v4(&mut s, 1.0);
            let want = feature_jacobian(&jp, &jz, &p_v, &o_c) * x;
            let got = feature_jacobian_mul(&jp, &jz, &p_v, &o_c, &x);
            // Rounding of two different orders of the same products (entries of J_v·x).
            let scale = feature_jacobian(&jp, &jz, &p_v, &o_c).abs() * x.abs();
            for i in 0..3 {
                assert!(
                    (got[i] - want[i]).abs() <= 8.0 * f64::EPSILON * scale[i],
                    "row {i}: {} vs {}",
                    got[i],
                    want[i]
                );
            }
        }
    }

    #[test]
    fn invalid_features_are_errors() {
        let th = Vector4::zeros();
        let u = Vector4::zeros();
        let bad = Vector3::new(1.0, 2.0, 0.0);
        assert!(matches!(
            y_bar_perp(&th, &bad, &u, OpticalAxis::PlusZ),
            Err(UvsError::Domain { arg: "p_v", .. })
        ));
        assert!(matches!(
            y_bar_z(
                &th,
                &Vector3::new(1.0, f64::NAN, 3.0),
                &u,
                &Vector2::zeros(),
                OpticalAxis::PlusZ
            ),
            Err(UvsError::NonFinite { .. })
        ));
        assert!(a_perp(&Vector3::zeros(), -1.0, 1.0, 0.0).is_err());
        assert!(a_z(&Vector3::zeros(), 0.0).is_err());
    }
}
