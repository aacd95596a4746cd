//! Identity tests of the Wang & Liu kernels: every regressor against the linear identity it
//! came from, with random geometry, random Δθ, random k and n (both 2k > n and 2k ≤ n).
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, Matrix3, Matrix3x4, Rotation3, Vector2, Vector3, Vector4};

use super::kernels::*;
use super::pinv::{Pinv, PinvConfig};
use super::potential::*;
use super::velocity::*;
use super::*;
use crate::error::UvsError;

/// SplitMix64 — deterministic test randomness without a dependency.
pub(crate) struct Rng(pub u64);
impl Rng {
    pub fn u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [lo, hi).
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.u64() >> 11) as f64 / (1u64 << 53) as f64)
    }
    pub fn int(&mut self, lo: usize, hi: usize) -> usize {
        lo + (self.u64() % ((hi - lo + 1) as u64)) as usize
    }
    pub fn vec3(&mut self, s: f64) -> Vector3<f64> {
        Vector3::new(
            self.uniform(-s, s),
            self.uniform(-s, s),
            self.uniform(-s, s),
        )
    }
}

/// A random pinhole camera `K [R | t]` looking at the origin from ~2.5 m, normalised to `m34`.
pub(crate) fn random_camera(rng: &mut Rng, m34: f64) -> Theta {
    let au = rng.uniform(800.0, 2000.0);
    let av = au * rng.uniform(0.9, 1.1);
    let k = Matrix3::new(
        au,
        0.0,
        rng.uniform(200.0, 400.0),
        0.0,
        av,
        rng.uniform(150.0, 350.0),
        0.0,
        0.0,
        1.0,
    );
    let r = Rotation3::from_scaled_axis(rng.vec3(1.5)).into_inner();
    let t = Vector3::new(
        rng.uniform(-0.3, 0.3),
        rng.uniform(-0.3, 0.3),
        rng.uniform(2.0, 3.0),
    );
    let mut m = Matrix3x4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(k * r));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(k * t));
    theta_from_m(&normalize_m(&m, m34).unwrap())
}

/// A consistent random scene: true θ, an estimate θ̂, points in front of both cameras, their
/// Jacobians, q̇ and the true image velocities of eq. (4).
pub(crate) struct Scene {
    pub dims: Dims,
    pub m34: f64,
    pub theta: Theta,
    pub theta_hat: Theta,
    pub x: Vec<Vector3<f64>>,
    pub jac: Vec<PointJacobian>,
    pub qdot: JointVector,
    pub y: Vec<Vector2<f64>>,
    pub ydot: Vec<Vector2<f64>>,
    pub y_d: Vec<Vector2<f64>>,
    pub yd_dot: Vec<Vector2<f64>>,
}

pub(crate) fn random_scene(rng: &mut Rng, k: usize, n: usize, rel: f64) -> Scene {
    let m34 = rng.uniform(0.5, 3.0);
    let theta = random_camera(rng, m34);
    loop {
        let mut theta_hat = theta;
        for j in 0..N_THETA {
            theta_hat[j] +=
                rel * rng.uniform(-1.0, 1.0) * (theta[j].abs() + 0.1 * theta.amax() / 1000.0);
        }
        let x: Vec<_> = (0..k).map(|_| rng.vec3(0.5)).collect();
        if x.iter().any(|xi| {
            depth(&theta_hat, m34, xi) <= 0.05 * m34 || depth(&theta, m34, xi) <= 0.05 * m34
        }) {
            continue;
        }
        let jac: Vec<_> = (0..k)
            .map(|_| {
                let mut j = PointJacobian::zeros();
                for r in 0..3 {
                    for c in 0..n {
                        j[(r, c)] = rng.uniform(-1.0, 1.0);
                    }
                }
                j
            })
            .collect();
        let mut qdot = JointVector::zeros();
        for c in 0..n {
            qdot[c] = rng.uniform(-1.0, 1.0);
        }
        let y: Vec<_> = x
            .iter()
            .map(|xi| project(&theta, m34, xi).unwrap())
            .collect();
        let ydot: Vec<_> = (0..k)
            .map(|i| {
                point_image_jacobian(&theta, m34, &y[i], &jac[i]) * qdot / depth(&theta, m34, &x[i])
            })
            .collect();
        let y_d: Vec<_> = y
            .iter()
            .map(|yi| yi + Vector2::new(rng.uniform(-30.0, 30.0), rng.uniform(-30.0, 30.0)))
            .collect();
        let yd_dot: Vec<_> = (0..k)
            .map(|_| Vector2::new(rng.uniform(-20.0, 20.0), rng.uniform(-20.0, 20.0)))
            .collect();
        return Scene {
            dims: Dims::new(k, n).unwrap(),
            m34,
            theta,
            theta_hat,
            x,
            jac,
            qdot,
            y,
            ydot,
            y_d,
            yd_dot,
        };
    }
}

fn rel_close(a: f64, b: f64, tol: f64) -> bool {
    (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
}

#[test]
fn theta_m_roundtrip_and_normalisation() {
    let mut rng = Rng(1);
    let m = Matrix3x4::from_fn(|_, _| rng.uniform(-5.0, 5.0));
    let mn = normalize_m(&m, 2.0).unwrap();
    assert!((mn[(2, 3)] - 2.0).abs() < 1e-12);
    assert!((mn - m * (2.0 / m[(2, 3)])).norm() < 1e-9);
    let th = theta_from_m(&mn);
    assert_eq!(th[3], mn[(0, 3)]);
    assert_eq!(th[8], mn[(2, 0)]);
    assert_eq!(m_from_theta(&th, 2.0), mn);
    let mut z = m;
    z[(2, 3)] = 0.0;
    assert!(normalize_m(&z, 1.0).is_err());
}

#[test]
fn depth_and_projection_match_the_pinhole_camera() {
    // Eqs. (2)-(3): with M = K[R|t]/t_z·m34 the depth is (r3ᵀx + t_z)·m34/t_z.
    let k = Matrix3::new(1806.0, 0.0, 282.0, 0.0, 1812.0, 249.0, 0.0, 0.0, 1.0);
    let r = Rotation3::from_euler_angles(0.1, -0.2, 0.3).into_inner();
    let t = Vector3::new(0.1, -0.2, 1.5);
    let mut m = Matrix3x4::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&(k * r));
    m.fixed_view_mut::<3, 1>(0, 3).copy_from(&(k * t));
    let m34 = 0.7;
    let th = theta_from_m(&normalize_m(&m, m34).unwrap());
    let x = Vector3::new(0.2, 0.1, -0.3);
    let pc = r * x + t;
    assert!(rel_close(depth(&th, m34, &x), pc[2] * m34 / t[2], 1e-12));
    let y = project(&th, m34, &x).unwrap();
    let uv = k * pc;
    assert!((y - Vector2::new(uv[0] / uv[2], uv[1] / uv[2])).norm() < 1e-9);
    // A point behind the camera (camera-frame z = −1) is refused.
    let behind = r.transpose() * (Vector3::new(0.0, 0.0, -1.0) - t);
    assert!(depth(&th, m34, &behind) < 0.0);
    assert!(project(&th, m34, &behind).is_err());
}

#[test]
fn eq4_interaction_matrix_gives_image_velocity() {
    // ẏ = A J q̇ / c_z, checked against a central finite difference of the projection.
    let mut rng = Rng(2);
    for _ in 0..20 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.0);
        let mut q = QMatrix::zeros();
        combined_matrix_q(&s.theta, s.m34, &s.y, &s.jac, s.dims, &mut q).unwrap();
        let qq = q * s.qdot;
        for i in 0..k {
            let xdot = s.jac[i] * s.qdot;
            let h = 1e-6;
            let fd = (project(&s.theta, s.m34, &(s.x[i] + xdot * h)).unwrap()
                - project(&s.theta, s.m34, &(s.x[i] - xdot * h)).unwrap())
                / (2.0 * h);
            let cz = depth(&s.theta, s.m34, &s.x[i]);
            let a = interaction_matrix(&s.theta, s.m34, &s.y[i]);
            let pred = a * Vector4::new(xdot[0], xdot[1], xdot[2], 0.0) / cz;
            assert!(
                (fd - pred).norm() < 1e-5 * (1.0 + fd.norm()),
                "{fd} vs {pred}"
            );
            // eq. (7): block i of Q q̇ is c_z ẏ.
            let blk = Vector2::new(qq[2 * i], qq[2 * i + 1]);
            assert!((blk - fd * cz).norm() < 1e-5 * (1.0 + blk.norm()));
        }
        // Rows beyond 2k and columns beyond n stay zero.
        for r in 2 * k..R_MAX {
            assert!(q.row(r).iter().all(|v| *v == 0.0));
        }
    }
}

/// Eq. (6): `combined_matrix_q` equals the blocks `A_i [J_i; 0]` built entry by entry from
/// `interaction_matrix` (the former implementation), bit for bit, for every shape; the unused
/// rows and columns are zero.
#[test]
fn eq6_combined_matrix_equals_the_blocks_bit_for_bit() {
    let mut rng = Rng(66);
    for _ in 0..200 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let mut q = QMatrix::from_element(7.0);
        combined_matrix_q(&s.theta, s.m34, &s.y, &s.jac, s.dims, &mut q).unwrap();
        for r in 0..R_MAX {
            for c in 0..N_MAX {
                let want = if r < 2 * k && c < n {
                    let (i, rr) = (r / 2, r % 2);
                    let a = interaction_matrix(&s.theta, s.m34, &s.y[i]);
                    let j = &s.jac[i];
                    a[(rr, 0)] * j[(0, c)] + a[(rr, 1)] * j[(1, c)] + a[(rr, 2)] * j[(2, c)]
                } else {
                    0.0
                };
                assert_eq!(
                    q[(r, c)].to_bits(),
                    want.to_bits(),
                    "k {k} n {n} ({r}, {c})"
                );
            }
        }
    }
}

#[test]
fn eq5_interaction_matrix_has_rank_two_and_annihilates_the_point() {
    let mut rng = Rng(3);
    let s = random_scene(&mut rng, 3, 4, 0.0);
    for i in 0..3 {
        let a = interaction_matrix(&s.theta, s.m34, &s.y[i]);
        let xh = Vector4::new(s.x[i][0], s.x[i][1], s.x[i][2], 1.0);
        assert!((a * xh).norm() < 1e-8 * a.norm());
        let sv = DMatrix::from_column_slice(2, 4, a.as_slice()).singular_values();
        assert!(sv.min() > 1e-6 * sv.max());
    }
}

#[test]
fn eq8_property2_is_affine_not_linear() {
    let mut rng = Rng(4);
    for _ in 0..50 {
        let m34 = rng.uniform(0.5, 3.0);
        let th = random_camera(&mut rng, m34);
        let th2 = random_camera(&mut rng, m34);
        let y = Vector2::new(rng.uniform(0.0, 640.0), rng.uniform(0.0, 480.0));
        let rho = Vector4::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(0.2, 1.0),
        );
        let a = interaction_matrix(&th, m34, &y);
        let d = regressor_d(&rho, &y);
        // With ρ₄ ≠ 0 the printed A ρ = D θ fails by exactly −m34 ρ₄ y ...
        let printed_gap = a * rho - d * th;
        assert!(printed_gap.norm() > 1e-3);
        assert!(
            (printed_gap - property2_remainder(m34, &rho, &y)).norm()
                < 1e-8 * (1.0 + (a * rho).norm())
        );
        // ... it holds for velocities (ρ₄ = 0) ...
        let v = Vector4::new(rho[0], rho[1], rho[2], 0.0);
        assert!((a * v - regressor_d(&v, &y) * th).norm() < 1e-8 * (1.0 + (a * v).norm()));
        // ... and differences are linear in Δθ for every ρ.
        let a2 = interaction_matrix(&th2, m34, &y);
        assert!(((a2 - a) * rho - d * (th2 - th)).norm() < 1e-8 * (1.0 + (a * rho).norm()));
    }
}

/// Four points on one link of a 7-joint arm: `Q̂ = B C` with `B` 2k×6 (the points' image
/// motion per link twist) and `C` 6×7 (the twist Jacobian) has rank 6. The factorisation drops
/// the structurally null direction and gives the exact Moore–Penrose inverse (against nalgebra's
/// SVD), and `I − Q̂⁺Q̂` is the one-dimensional joint null space: `Q̂ (I − Q̂⁺Q̂) z = 0`.
#[test]
fn pinv_of_a_rank_6_q_is_moore_penrose_and_spans_the_null_space() {
    let mut rng = Rng(17);
    let cfg = PinvConfig::default();
    for _ in 0..20 {
        let (k, n) = (4, 7);
        let dims = Dims::new(k, n).unwrap();
        let b = DMatrix::from_fn(2 * k, 6, |_, _| rng.uniform(-100.0, 100.0));
        let c = DMatrix::from_fn(6, n, |_, _| rng.uniform(-1.0, 1.0));
        let qd = &b * &c;
        let q = QMatrix::from_fn(|r, col| {
            if r < 2 * k && col < n {
                qd[(r, col)]
            } else {
                0.0
            }
        });
        let mut p = Pinv::new();
        p.factor(&q, dims, &cfg).unwrap();
        let qp = p.matrix(&q);
        let reference = qd.clone().pseudo_inverse(1e-9 * qd.amax()).unwrap();
        for r in 0..n {
            for col in 0..2 * k {
                assert!(
                    (qp[(r, col)] - reference[(r, col)]).abs() < 1e-8 * (1.0 + reference.amax()),
                    "({r}, {col}): {} vs {}",
                    qp[(r, col)],
                    reference[(r, col)]
                );
            }
        }
        let z = JointVector::from_fn(|i, _| if i < n { rng.uniform(-1.0, 1.0) } else { 0.0 });
        let w = null_space_projection(&p, &q, dims, &z);
        let qw = q * w;
        assert!(
            qw.amax() < 1e-9 * (1.0 + q.amax()),
            "Q (I - Q+Q) z = {}",
            qw.amax()
        );
        assert!(w.norm() > 1e-6, "the null space is not empty");
        // A second projection changes nothing (a projector).
        let w2 = null_space_projection(&p, &q, dims, &w);
        assert!((w2 - w).amax() < 1e-9);
    }
    // A genuinely full-rank 8×7 matrix keeps all seven directions (no truncation).
    let q = QMatrix::from_fn(|r, c| {
        if r < 8 && c < 7 {
            rng.uniform(-1.0, 1.0)
        } else {
            0.0
        }
    });
    let mut p = Pinv::new();
    p.factor(&q, Dims::new(4, 7).unwrap(), &cfg).unwrap();
    let z = JointVector::from_fn(|i, _| if i < 7 { 1.0 } else { 0.0 });
    let w = null_space_projection(&p, &q, Dims::new(4, 7).unwrap(), &z);
    assert!(
        w.amax() < 1e-9,
        "full column rank: no null space, got {}",
        w.amax()
    );
}

#[test]
fn pinv_is_moore_penrose_for_both_shapes() {
    let mut rng = Rng(5);
    let cfg = PinvConfig::default();
    let mut tall = 0;
    let mut wide = 0;
    for _ in 0..60 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let dims = Dims::new(k, n).unwrap();
        let mut q = QMatrix::zeros();
        for r in 0..2 * k {
            for c in 0..n {
                q[(r, c)] = rng.uniform(-100.0, 100.0);
            }
        }
        let mut p = Pinv::new();
        p.factor(&q, dims, &cfg).unwrap();
        assert_eq!(p.damping(), 0.0);
        if p.is_left_inverse() {
            tall += 1
        } else {
            wide += 1
        }
        let qp = p.matrix(&q);
        let qd = DMatrix::from_fn(2 * k, n, |r, c| q[(r, c)]);
        let reference = qd.clone().pseudo_inverse(1e-12).unwrap();
        for r in 0..n {
            for c in 0..2 * k {
                assert!((qp[(r, c)] - reference[(r, c)]).abs() < 1e-9 * (1.0 + reference.amax()));
            }
        }
        // Π Q = Q and Π symmetric.
        let pi = p.projector(&q);
        let piq = pi * q;
        assert!((piq - q).amax() < 1e-8 * q.amax());
        assert!((pi - pi.transpose()).amax() < 1e-10);
        if !p.is_left_inverse() {
            // full row rank: Π = I on the used block.
            for r in 0..2 * k {
                assert!((pi[(r, r)] - 1.0).abs() < 1e-9);
            }
        }
    }
    assert!(tall > 5 && wide > 5);
}

#[test]
fn pinv_damps_near_singularity_and_refuses_rank_loss() {
    let dims = Dims::new(2, 3).unwrap();
    let cfg = PinvConfig::default();
    let mut q = QMatrix::zeros();
    // Rank 2 plus a tiny third direction: σ_min/σ_max = 1e-5 (inside the damping band).
    q[(0, 0)] = 1.0;
    q[(1, 1)] = 1.0;
    q[(2, 2)] = 1e-5;
    q[(3, 0)] = 0.5;
    let mut p = Pinv::new();
    p.factor(&q, dims, &cfg).unwrap();
    assert!(p.damping() > 0.0);
    let mut b = ImageVector::zeros();
    b[2] = 1.0;
    let x = p.solve(&q, &b);
    // Undamped this would be 1e5; damped it is bounded by 1/(2 σ0) with σ0 = 1e-3 σ_max.
    assert!(x.norm() < 1.0e3, "{}", x.norm());
    assert!(x.iter().all(|v| v.is_finite()));
    // Exactly rank deficient → error, not NaN.
    q[(2, 2)] = 0.0;
    assert!(matches!(
        p.factor(&q, dims, &cfg),
        Err(UvsError::Singular { .. })
    ));
    assert!(matches!(
        p.factor(&QMatrix::zeros(), dims, &cfg),
        Err(UvsError::Singular { .. })
    ));
    q[(0, 0)] = f64::NAN;
    assert!(p.factor(&q, dims, &cfg).is_err());
}

/// Stacked helpers for the identity tests.
fn stack(v: &[Vector2<f64>]) -> ImageVector {
    let mut out = ImageVector::zeros();
    for (i, vi) in v.iter().enumerate() {
        out[2 * i] = vi[0];
        out[2 * i + 1] = vi[1];
    }
    out
}

#[test]
fn eq20_21_y_regressor_identities() {
    // s_qᵀ Q̂ᵀ K3 h = hᵀ Π K3 h − Δθᵀ Y h, (a) with true depths and ẏ_r (the seed's form) and
    // (b) with estimated depths and ẏ (the implementable form).
    let mut rng = Rng(6);
    let cfg = PinvConfig::default();
    let mut both = [0usize; 2];
    for _ in 0..80 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let dims = s.dims;
        let lambda = rng.uniform(0.5, 5.0);
        let alpha = rng.uniform(0.1, 3.0);
        let mut qh = QMatrix::zeros();
        combined_matrix_q(&s.theta_hat, s.m34, &s.y, &s.jac, dims, &mut qh).unwrap();
        let mut p = Pinv::new();
        if p.factor(&qh, dims, &cfg).is_err() || p.damping() > 0.0 {
            continue;
        }
        both[usize::from(p.is_left_inverse())] += 1;
        let mut yr = vec![];
        let mut sy = vec![];
        let mut h = vec![];
        let mut hh = vec![];
        let mut zr = vec![];
        for i in 0..k {
            let dy = image_error(&s.y[i], &s.y_d[i]);
            let r = reference_image_velocity(&s.yd_dot[i], &dy, lambda);
            let si = image_sliding(&s.ydot[i], &r);
            h.push(depth_weighted_sliding(depth(&s.theta, s.m34, &s.x[i]), &si));
            hh.push(depth_weighted_sliding(
                depth(&s.theta_hat, s.m34, &s.x[i]),
                &si,
            ));
            zr.push(r * depth(&s.theta_hat, s.m34, &s.x[i]));
            yr.push(r);
            sy.push(si);
        }
        let qdot_r = p.solve(&qh, &stack(&zr));
        let s_q = s.qdot - qdot_r;
        let pi = p.projector(&qh);
        let dtheta = s.theta_hat - s.theta;
        for (vel, hv) in [(&yr, &h), (&s.ydot, &hh)] {
            let hv = stack(hv);
            let mut g = StackedRegressor::zeros();
            stacked_bracket_regressor(&s.x, &s.jac, &s.y, vel, &s.qdot, dims, &mut g).unwrap();
            // bracket of (20): Q̂ q̇ − ẑ_r = h + G Δθ
            let lhs_b = qh * s.qdot - stack(&zr);
            assert!((lhs_b - hv - g * dtheta).amax() < 1e-7 * (1.0 + lhs_b.amax()));
            let y = regressor_y(&g, &pi, alpha, dims);
            let lhs = (s_q.transpose() * qh.transpose() * hv)[0] * alpha;
            let rhs = alpha * (hv.transpose() * pi * hv)[0] - (dtheta.transpose() * y * hv)[0];
            assert!(rel_close(lhs, rhs, 1e-7), "k={k} n={n}: {lhs} vs {rhs}");
        }
    }
    assert!(both[0] > 5 && both[1] > 5, "{both:?}");
}

#[test]
fn eq22_l_regressor_identity() {
    let mut rng = Rng(7);
    for _ in 0..50 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let alpha = rng.uniform(0.1, 3.0);
        let mut qh = QMatrix::zeros();
        combined_matrix_q(&s.theta_hat, s.m34, &s.y, &s.jac, s.dims, &mut qh).unwrap();
        let sy: Vec<_> = (0..k)
            .map(|_| Vector2::new(rng.uniform(-5.0, 5.0), rng.uniform(-5.0, 5.0)))
            .collect();
        let mut v = ImageVector::zeros();
        for i in 0..k {
            let dz = depth(&s.theta_hat, s.m34, &s.x[i]) - depth(&s.theta, s.m34, &s.x[i]);
            v[2 * i] = dz * sy[i][0];
            v[2 * i + 1] = dz * sy[i][1];
        }
        let lhs = -(qh.transpose() * v) * alpha;
        let l = regressor_l(&qh, alpha, &s.x, &sy, s.dims).unwrap();
        let rhs = l * (s.theta_hat - s.theta);
        assert!((lhs - rhs).amax() < 1e-8 * (1.0 + lhs.amax()));
    }
}

#[test]
fn eq28_31_projection_error_identity() {
    let mut rng = Rng(8);
    for _ in 0..50 {
        let k = rng.int(1, K_MAX);
        let s = random_scene(&mut rng, k, 3, 0.4);
        for i in 0..k {
            let e = projection_error(&s.theta_hat, s.m34, &s.x[i], &s.y[i]);
            let w = regressor_w(&s.x[i], &s.y[i]);
            let pred = w * (s.theta_hat - s.theta);
            assert!((e - pred).norm() < 1e-8 * (1.0 + e.norm()), "{e} vs {pred}");
            assert!(
                projection_error(&s.theta, s.m34, &s.x[i], &s.y[i]).norm()
                    < 1e-8 * (1.0 + e.norm())
            );
            // eq. (29)-(30) form
            let dz = depth(&s.theta_hat, s.m34, &s.x[i]) - depth(&s.theta, s.m34, &s.x[i]);
            let mh = m_from_theta(&s.theta_hat, s.m34);
            let m = m_from_theta(&s.theta, s.m34);
            let xh = Vector4::new(s.x[i][0], s.x[i][1], s.x[i][2], 1.0);
            let dpx = (mh - m).fixed_view::<2, 4>(0, 0) * xh;
            assert!((e - (s.y[i] * dz - dpx)).norm() < 1e-8 * (1.0 + e.norm()));
        }
    }
}

fn test_potential() -> PotentialParams {
    PotentialParams::new(0.8, 0.5, 2.0, 0.6).unwrap()
}

#[test]
fn eq26_27_potential_is_continuous_and_its_gradient_is_exact() {
    let pp = test_potential();
    let (eps, phi) = (pp.epsilon(), pp.phi());
    // (27): continuity of the slope at |p| = ε − φ is what `a` is for.
    let b = eps - phi;
    for &p0 in &[b, -b, eps, -eps] {
        let d = 1e-9;
        assert!(
            (pp.value(p0 - d) - pp.value(p0 + d)).abs() < 1e-7,
            "U jumps at {p0}"
        );
        assert!(
            (pp.slope(p0 - d) - pp.slope(p0 + d)).abs() < 1e-6,
            "U' jumps at {p0}"
        );
    }
    assert_eq!(pp.value(eps * 1.01), 0.0);
    assert_eq!(pp.slope(-eps * 1.5), 0.0);
    assert!(pp.value(0.0) > pp.value(0.5 * b) && pp.value(0.5 * b) > pp.value(b));
    // slope is the derivative of value everywhere (incl. across the pieces)
    for i in 0..200 {
        let p = -2.5 + 5.0 * (i as f64 + 0.37) / 200.0;
        let h = 1e-6;
        let fd = (pp.value(p + h) - pp.value(p - h)) / (2.0 * h);
        assert!(
            (fd - pp.slope(p)).abs() < 1e-5 * (1.0 + fd.abs()),
            "p={p}: {fd} vs {}",
            pp.slope(p)
        );
    }
    // printed inner formula at p and printed a
    let (eta, gamma) = (0.8, 0.5);
    let p: f64 = 0.4;
    let ex = (eta * p * p).exp();
    assert!(rel_close(
        pp.slope(p),
        -2.0 * eta * p * ex / (ex - 1.0 + gamma).powi(2),
        1e-12
    ));
    let eb = (eta * b * b).exp();
    assert!(rel_close(
        pp.a(),
        2.0 * eta * eb / (eb - 1.0 + gamma).powi(2),
        1e-12
    ));
    assert!(PotentialParams::new(1.0, 1.0, 1.0, 1.0).is_err());
    assert!(PotentialParams::new(-1.0, 1.0, 2.0, 1.0).is_err());
}

#[test]
fn eq26_gradient_matches_finite_differences_in_theta() {
    let mut rng = Rng(9);
    for _ in 0..30 {
        let th = Theta::from_fn(|_, _| rng.uniform(-1.5, 1.5));
        let g = singularity_measure_gradient(&th);
        let pp = PotentialParams::new(
            0.5,
            0.3,
            1.5 * singularity_measure(&th).abs().max(0.1),
            0.3 * singularity_measure(&th).abs().max(0.1),
        )
        .unwrap();
        let gu = potential_gradient(&pp, &th);
        for j in 0..N_THETA {
            let h = 1e-6;
            let mut tp = th;
            let mut tm = th;
            tp[j] += h;
            tm[j] -= h;
            let fdp = (singularity_measure(&tp) - singularity_measure(&tm)) / (2.0 * h);
            assert!((fdp - g[j]).abs() < 1e-6 * (1.0 + g.amax()));
            let fdu = (potential_value(&pp, &tp) - potential_value(&pp, &tm)) / (2.0 * h);
            assert!(
                (fdu - gu[j]).abs() < 1e-5 * (1.0 + gu.amax()),
                "j={j}: {fdu} vs {}",
                gu[j]
            );
        }
        // p is the determinant of the left block.
        let m = m_from_theta(&th, 1.0);
        assert!(rel_close(
            singularity_measure(&th),
            m.fixed_view::<3, 3>(0, 0).determinant(),
            1e-12
        ));
    }
}

/// The cross terms of V̇ with the controller's own θ̂̇: for the implementable law
/// `−s_qᵀQ̂ᵀK3ĥ + ΔθᵀΓθ̂̇ = −ĥᵀΠK3ĥ − Σ e_iᵀB1e_i − ‖s_q‖² ΔθᵀB2 ∂U/∂θ̂` exactly (eq. (43)).
#[test]
fn controller_rate_cancels_the_regression_terms_of_vdot() {
    let mut rng = Rng(10);
    let mut checked = 0;
    let mut printed_residual = 0.0f64;
    for _ in 0..60 {
        let k = rng.int(1, K_MAX);
        let n = rng.int(1, N_MAX);
        let s = random_scene(&mut rng, k, n, 0.3);
        let gamma = Theta::from_fn(|_, _| rng.uniform(0.5, 2.0));
        let b2 = Theta::from_fn(|_, _| rng.uniform(0.0, 1e-3));
        let alpha = rng.uniform(0.2, 2.0);
        let p0 = singularity_measure(&s.theta_hat).abs();
        for law in [AdaptiveLaw::Implementable, AdaptiveLaw::Printed] {
            let model = WangLiuModel {
                dims: s.dims,
                m34: s.m34,
                gains: WangLiuGains {
                    lambda: 1.5,
                    k1: JointVector::repeat(2.0),
                    k2: 0.1,
                    k3: alpha,
                    gamma,
                    b1: Vector2::new(0.3, 0.7),
                    b2,
                },
                potential: PotentialParams::new(1.0 / (p0 * p0), 1.0, 2.0 * p0, 0.5 * p0).unwrap(),
                pinv: PinvConfig::default(),
                qddot_r_tau: 0.0,
                law,
            };
            let mut c = WangLiu::new(model, s.theta_hat).unwrap();
            let inp = StepInput {
                x: &s.x,
                jacobians: &s.jac,
                y: &s.y,
                y_dot: &s.ydot,
                qdot: &s.qdot.as_slice()[..n],
                y_d: &s.y_d,
                yd_dot: &s.yd_dot,
                qdot_null: None,
            };
            if c.step(&inp, 1e-3).is_err() || c.pinv_state().1 > 0.0 {
                continue;
            }
            let mut hh = ImageVector::zeros();
            hh.as_mut_slice()[..2 * k].copy_from_slice(c.h_hat());
            let mut sq = JointVector::zeros();
            sq.as_mut_slice()[..n].copy_from_slice(c.s_q());
            let qh = *c.q_hat();
            let mut p = Pinv::new();
            p.factor(&qh, s.dims, &PinvConfig::default()).unwrap();
            let pi = p.projector(&qh);
            let dtheta = s.theta_hat - s.theta;
            let rate = c.theta_rate();
            let gu = potential_gradient(&model.potential, &s.theta_hat);
            assert!(gu.norm() > 0.0);
            let lhs = -alpha * (sq.transpose() * qh.transpose() * hh)[0]
                + (0..N_THETA)
                    .map(|j| dtheta[j] * gamma[j] * rate[j])
                    .sum::<f64>();
            let e_term: f64 = c
                .projection_errors()
                .iter()
                .map(|e| 0.3 * e[0] * e[0] + 0.7 * e[1] * e[1])
                .sum();
            let rhs = -alpha * (hh.transpose() * pi * hh)[0]
                - e_term
                - sq.norm_squared() * (0..N_THETA).map(|j| dtheta[j] * b2[j] * gu[j]).sum::<f64>();
            let scale = 1.0 + lhs.abs().max(rhs.abs()) + e_term;
            if law == AdaptiveLaw::Implementable {
                assert!(
                    (lhs - rhs).abs() < 1e-7 * scale,
                    "k={k} n={n}: {lhs} vs {rhs}"
                );
                checked += 1;
            } else {
                printed_residual = printed_residual.max((lhs - rhs).abs() / scale);
            }
        }
    }
    assert!(checked > 20);
    // The printed rule with estimated depths does not cancel (see docs/seed-errata.md (Wang & Liu section)).
    assert!(printed_residual > 1e-3, "{printed_residual}");
}

fn simple_model(dims: Dims, m34: f64) -> WangLiuModel {
    WangLiuModel {
        dims,
        m34,
        gains: WangLiuGains {
            lambda: 1.0,
            k1: JointVector::repeat(1.0),
            k2: 0.0,
            k3: 1.0,
            gamma: Theta::repeat(1e12),
            b1: Vector2::zeros(),
            b2: Theta::zeros(),
        },
        potential: PotentialParams::new(1.0, 1.0, 1e-9, 1e-10).unwrap(),
        pinv: PinvConfig::default(),
        qddot_r_tau: 0.0,
        law: AdaptiveLaw::Implementable,
    }
}

#[test]
fn controller_rejects_bad_input_without_changing_state() {
    let mut rng = Rng(11);
    let s = random_scene(&mut rng, 2, 3, 0.2);
    let mut model = simple_model(s.dims, s.m34);
    model.gains.gamma = Theta::repeat(1.0);
    let mut c = WangLiu::new(model, s.theta_hat).unwrap();
    let qd = s.qdot.as_slice()[..3].to_vec();
    let good = StepInput {
        x: &s.x,
        jacobians: &s.jac,
        y: &s.y,
        y_dot: &s.ydot,
        qdot: &qd,
        y_d: &s.y_d,
        yd_dot: &s.yd_dot,
        qdot_null: None,
    };
    let th0 = *c.theta_hat();
    let short = [qd[0], qd[1]];
    assert!(matches!(
        c.step(
            &StepInput {
                qdot: &short,
                ..good
            },
            1e-3
        ),
        Err(UvsError::Shape { arg: "qdot", .. })
    ));
    let mut ybad = s.y.clone();
    ybad[1][0] = f64::NAN;
    assert!(matches!(
        c.step(&StepInput { y: &ybad, ..good }, 1e-3),
        Err(UvsError::NonFinite { arg: "y" })
    ));
    assert!(matches!(
        c.step(&good, 0.0),
        Err(UvsError::Domain { arg: "dt", .. })
    ));
    assert!(matches!(
        c.step(
            &StepInput {
                x: &s.x[..1],
                ..good
            },
            1e-3
        ),
        Err(UvsError::Shape { arg: "x", .. })
    ));
    // A point behind the estimated camera.
    let m3 = Vector3::new(s.theta_hat[8], s.theta_hat[9], s.theta_hat[10]);
    let mut xb = s.x.clone();
    xb[0] = -m3 * (10.0 * s.m34 / m3.norm_squared());
    assert!(matches!(
        c.step(&StepInput { x: &xb, ..good }, 1e-3),
        Err(UvsError::Domain { arg: "x", .. })
    ));
    // Zero Jacobians: Q̂ = 0 is singular.
    let jz = vec![PointJacobian::zeros(); 2];
    assert!(matches!(
        c.step(
            &StepInput {
                jacobians: &jz,
                ..good
            },
            1e-3
        ),
        Err(UvsError::Singular { .. })
    ));
    assert_eq!(*c.theta_hat(), th0);
    c.step(&good, 1e-3).unwrap();
    assert_ne!(*c.theta_hat(), th0);
    let mut tau = [0.0; 3];
    c.torque(&[1.0, 2.0, 3.0], &mut tau).unwrap();
    for j in 0..3 {
        assert_eq!(tau[j], [1.0, 2.0, 3.0][j] + c.image_torque()[j]);
    }
    assert!(c.torque(&[1.0, 2.0], &mut tau).is_err());
    let mut bad_model = simple_model(s.dims, s.m34);
    bad_model.gains.lambda = -1.0;
    assert!(WangLiu::new(bad_model, s.theta_hat).is_err());
}

#[test]
fn qddot_r_is_the_filtered_derivative_of_qdot_r() {
    // Q̂ frozen (Γ huge) and ẏ_d ramping: q̇_r is affine in time, so q̈_r → its slope.
    let mut rng = Rng(12);
    let s = random_scene(&mut rng, 2, 4, 0.0);
    let mut model = simple_model(s.dims, s.m34);
    model.qddot_r_tau = 0.02;
    let mut c = WangLiu::new(model, s.theta).unwrap();
    let qd = s.qdot.as_slice()[..4].to_vec();
    let dt = 1e-3;
    let slope = Vector2::new(3.0, -2.0);
    let mut prev: Option<Vec<f64>> = None;
    for step in 0..400 {
        let t = step as f64 * dt;
        let ydd: Vec<_> = s.yd_dot.iter().map(|v| v + slope * t).collect();
        let inp = StepInput {
            x: &s.x,
            jacobians: &s.jac,
            y: &s.y,
            y_dot: &s.ydot,
            qdot: &qd,
            y_d: &s.y_d,
            yd_dot: &ydd,
            qdot_null: None,
        };
        c.step(&inp, dt).unwrap();
        if step == 399 {
            let fd: Vec<f64> = c
                .qdot_r()
                .iter()
                .zip(prev.as_ref().unwrap())
                .map(|(a, b)| (a - b) / dt)
                .collect();
            for j in 0..4 {
                assert!(
                    (c.qddot_r()[j] - fd[j]).abs() < 1e-6 * (1.0 + fd[j].abs()),
                    "{:?} vs {fd:?}",
                    c.qddot_r()
                );
                assert!(fd[j].abs() > 1e-6 || c.qddot_r()[j].abs() < 1e-6);
            }
            assert!(fd.iter().any(|v| v.abs() > 1e-3));
        }
        if step == 0 {
            assert!(c.qddot_r().iter().all(|v| *v == 0.0));
        }
        prev = Some(c.qdot_r().to_vec());
    }
}

#[test]
fn estimator_tracks_a_circle_with_latency_and_gaps() {
    // y(t) = (60 sin ωt + 265, −60 cos ωt + 190) sampled at 120 Hz, 13 ms latency, evaluated at
    // 1 kHz by extrapolation. ω = 2 rad/s (ten times the seed's) to make the test demanding.
    let w = 2.0;
    let truth = |t: f64| Vector2::new(60.0 * (w * t).sin() + 265.0, -60.0 * (w * t).cos() + 190.0);
    let vel = |t: f64| Vector2::new(60.0 * w * (w * t).cos(), 60.0 * w * (w * t).sin());
    let cfg = AlphaBetaConfig::default();
    let mut est = ImageVelocityEstimator::new(cfg, 1).unwrap();
    let period = 1.0 / 120.0;
    let latency = 0.013;
    let mut next_capture = 0.0;
    let mut pending: Vec<(f64, f64)> = vec![]; // (arrival, capture)
    let mut max_pos: f64 = 0.0;
    let mut max_vel: f64 = 0.0;
    let mut max_pos_gap: f64 = 0.0;
    let mut max_vel_gap: f64 = 0.0;
    let mut frame = 0usize;
    let (mut yo, mut vo) = ([Vector2::zeros()], [Vector2::zeros()]);
    for step in 0..6000 {
        let t = step as f64 * 1e-3;
        while next_capture <= t {
            // frames 300..303 are lost (a 4-frame gap).
            if !(300..304).contains(&frame) {
                pending.push((next_capture + latency, next_capture));
            }
            frame += 1;
            next_capture += period;
        }
        while let Some(&(arr, cap)) = pending.first() {
            if arr > t {
                break;
            }
            est.update(cap, &[truth(cap)]).unwrap();
            pending.remove(0);
        }
        if t < 1.0 {
            continue;
        }
        est.estimate(t, &mut yo, &mut vo).unwrap();
        let ep = (yo[0] - truth(t)).norm();
        let ev = (vo[0] - vel(t)).norm();
        if (2.5..3.2).contains(&t) {
            max_pos_gap = max_pos_gap.max(ep);
            max_vel_gap = max_vel_gap.max(ev);
        } else {
            max_pos = max_pos.max(ep);
            max_vel = max_vel.max(ev);
        }
    }
    eprintln!("estimator: pos {max_pos:.4} px, vel {max_vel:.4} px/s, gap pos {max_pos_gap:.4}, gap vel {max_vel_gap:.4}");
    // Measured: see docs/theory.md (Wang & Liu section) (speed 120 px/s); a zero-order hold of the last frame with
    // 13 ms latency would be off by up to 120·(13+8.3) ms ≈ 2.6 px.
    assert!(max_pos < 0.05, "position error {max_pos}");
    assert!(max_vel < 2.0, "velocity error {max_vel}");
    assert!(max_pos_gap < 0.25, "gap position error {max_pos_gap}");
    assert!(max_vel_gap < 5.0, "gap velocity error {max_vel_gap}");
    // stale / ordering errors
    assert!(est.estimate(100.0, &mut yo, &mut vo).is_err());
    assert!(est.update(0.5, &[truth(0.5)]).is_err());
    assert!(ImageVelocityEstimator::new(cfg, 0).is_err());
    assert!(ImageVelocityEstimator::new(
        AlphaBetaConfig {
            alpha: 1.0,
            beta: 2.5,
            ..cfg
        },
        1
    )
    .is_err());
}

#[test]
fn estimator_restarts_after_a_long_gap_and_needs_a_sample() {
    for start in [TrackerStart::Differences, TrackerStart::Rest] {
        let cfg = AlphaBetaConfig {
            start,
            ..AlphaBetaConfig::default()
        };
        let mut tr = ImagePointTracker::default();
        assert!(tr.estimate(&cfg, 0.0).is_err());
        tr.update(&cfg, 0.0, &Vector2::new(1.0, 2.0)).unwrap();
        let (y, v) = tr.estimate(&cfg, 0.01).unwrap();
        assert_eq!((y, v), (Vector2::new(1.0, 2.0), Vector2::zeros()));
        tr.update(&cfg, 0.01, &Vector2::new(1.1, 2.0)).unwrap();
        let v = tr.estimate(&cfg, 0.01).unwrap().1;
        // the two-point difference, or the steady-state gain β/dt on the innovation
        let want = match start {
            TrackerStart::Differences => 10.0,
            TrackerStart::Rest => cfg.beta * 0.1 / 0.01,
        };
        assert!(
            (v - Vector2::new(want, 0.0)).norm() < 1e-9,
            "{start:?}: {v}"
        );
        tr.update(&cfg, 1.0, &Vector2::new(5.0, 5.0)).unwrap();
        assert_eq!(tr.samples(), 1);
    }
}

/// The start of a tracker on a point at rest seen with 0.7 px noise at 120 Hz, read 20 ms
/// after each capture (one frame period plus latency), over its first 30 frames: from rest
/// the extrapolated position stays within a few σ of the truth; from finite differences the
/// three-point acceleration (σ_a ≈ √6·σ/h²) makes it run tens of pixels away — the kick of
/// issue 10's envelope that the `Rest` start removes. Noise-free, both starts are exact on a
/// still point, and from rest the tracker locks onto a moving point within a second.
#[test]
fn tracker_started_from_rest_does_not_amplify_the_first_frames_noise() {
    let h = 1.0 / 120.0;
    let truth = Vector2::new(300.0, 200.0);
    let worst = |start: TrackerStart, sigma: f64, seed: u64| -> (f64, f64) {
        let cfg = AlphaBetaConfig {
            start,
            ..AlphaBetaConfig::fading_memory(0.9, 0.1, 0.1)
        };
        let mut rng = Rng(seed);
        let mut tr = ImagePointTracker::default();
        let (mut ep, mut ev) = (0.0f64, 0.0f64);
        for f in 0..30 {
            let t = f as f64 * h;
            // uniform noise of standard deviation sigma per coordinate
            let a = sigma * 3f64.sqrt();
            let y = truth + Vector2::new(rng.uniform(-a, a), rng.uniform(-a, a));
            tr.update(&cfg, t, &y).unwrap();
            let (yh, vh) = tr.estimate(&cfg, t + 0.02).unwrap();
            ep = ep.max((yh - truth).norm());
            ev = ev.max(vh.norm());
        }
        (ep, ev)
    };
    let (mut rest_p, mut diff_p, mut rest_v) = (0.0f64, 0.0f64, 0.0f64);
    for seed in 1..=20 {
        let (p, v) = worst(TrackerStart::Rest, 0.7, seed);
        rest_p = rest_p.max(p);
        rest_v = rest_v.max(v);
        diff_p = diff_p.max(worst(TrackerStart::Differences, 0.7, seed).0);
    }
    eprintln!("first 30 frames, worst of 20: rest {rest_p:.2} px ({rest_v:.1} px/s), differences {diff_p:.2} px");
    assert!(rest_p < 3.0, "from rest: {rest_p} px");
    assert!(rest_v < 60.0, "from rest: {rest_v} px/s");
    assert!(
        diff_p > 10.0,
        "from differences: {diff_p} px (the test must discriminate)"
    );
    for start in [TrackerStart::Rest, TrackerStart::Differences] {
        assert!(worst(start, 0.0, 1).0 < 1e-12);
    }
    // From rest onto a point moving at 60 px/s: the velocity is learnt within a second.
    let cfg = AlphaBetaConfig::fading_memory(0.9, 0.1, 0.1);
    let mut tr = ImagePointTracker::default();
    for f in 0..120 {
        let t = f as f64 * h;
        tr.update(&cfg, t, &(truth + Vector2::new(60.0 * t, 0.0)))
            .unwrap();
    }
    let t = 119.0 * h;
    let (yh, vh) = tr.estimate(&cfg, t).unwrap();
    assert!(
        (yh - truth - Vector2::new(60.0 * t, 0.0)).norm() < 0.05,
        "{yh}"
    );
    assert!((vh - Vector2::new(60.0, 0.0)).norm() < 0.5, "{vh}");
}

#[test]
fn regressor_scaled_gamma_normalises_the_w_columns() {
    let mut rng = Rng(13);
    let s = random_scene(&mut rng, 3, 3, 0.0);
    let g = gamma_from_regressor_scale(&s.x, &s.y, 2.0).unwrap();
    for j in 0..N_THETA {
        let col: f64 = (0..3)
            .map(|i| {
                let w = regressor_w(&s.x[i], &s.y[i]);
                w[(0, j)].powi(2) + w[(1, j)].powi(2)
            })
            .sum();
        assert!(rel_close(g[j], col / 2.0, 1e-12));
    }
    assert!(gamma_from_regressor_scale(&s.x, &s.y, 0.0).is_err());
    assert!(gamma_from_regressor_scale(&s.x, &s.y[..2], 1.0).is_err());
    assert!(gamma_from_regressor_scale(&[Vector3::zeros()], &[Vector2::zeros()], 1.0).is_err());
}

/// [`positive_finite`] is `v.is_finite() && v > 0.0`, and [`finite`] is `v.is_finite()`, on every class of `f64` (zeros of both
/// signs, subnormals, the extremes and their neighbours, infinities, NaNs of both signs with
/// payloads) and on 100,000 random bit patterns.
#[test]
fn positive_finite_is_the_float_test_on_every_class() {
    let classes = [
        0.0,
        -0.0,
        f64::MIN_POSITIVE,
        f64::from_bits(1),
        f64::from_bits(2),
        -f64::from_bits(1),
        f64::from_bits(0x000f_ffff_ffff_ffff),
        -f64::from_bits(0x000f_ffff_ffff_ffff),
        1.0,
        -3.5,
        f64::MAX,
        f64::from_bits(f64::MAX.to_bits() - 1),
        f64::MIN,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NAN,
        -f64::NAN,
        f64::from_bits(0x7ff0_0000_0000_0001),
        f64::from_bits(0x7fff_ffff_ffff_ffff),
        f64::from_bits(0xfff8_dead_beef_0001),
        f64::from_bits(u64::MAX),
    ];
    let want = |v: f64| v.is_finite() && v > 0.0;
    for c in classes {
        assert_eq!(positive_finite(c), want(c), "{c:?} ({:#x})", c.to_bits());
        assert_eq!(finite(c), c.is_finite(), "{c:?} ({:#x})", c.to_bits());
    }
    let mut rng = Rng(0x05ee_d0ff_1a7e);
    for _ in 0..100_000 {
        let v = f64::from_bits(rng.u64());
        assert_eq!(positive_finite(v), want(v), "{:#x}", v.to_bits());
        assert_eq!(finite(v), v.is_finite(), "{:#x}", v.to_bits());
    }
}

/// `ImageVelocityEstimator::update` (trackers updated in place after the up-front checks) is
/// the copy-then-commit update it replaced: the same result and the same trackers, bit for bit,
/// after every frame of random sequences with repeated, decreasing, non-finite capture times,
/// non-finite points, gaps beyond `max_gap` and both tracker starts.
#[test]
fn estimator_update_in_place_is_the_atomic_copy() {
    let mut rng = Rng(0x0e57_0a7e);
    for trial in 0..400 {
        let k = rng.int(1, K_MAX);
        let cfg = AlphaBetaConfig {
            start: if trial % 2 == 0 {
                TrackerStart::Rest
            } else {
                TrackerStart::Differences
            },
            ..AlphaBetaConfig::fading_memory(rng.uniform(0.1, 0.9), 0.1, 0.25)
        };
        let mut est = ImageVelocityEstimator::new(cfg, k).unwrap();
        let mut reference = [ImagePointTracker::default(); K_MAX];
        let mut t = 0.0;
        for _ in 0..40 {
            t += match rng.int(0, 9) {
                0 => 0.0,
                1 => -0.01,
                2 => 0.2,
                _ => rng.uniform(0.005, 0.05),
            };
            let mut ts = t;
            let mut y: Vec<Vector2<f64>> = (0..k)
                .map(|_| Vector2::new(rng.uniform(-300.0, 300.0), rng.uniform(-300.0, 300.0)))
                .collect();
            match rng.int(0, 30) {
                0 => ts = f64::NAN,
                1 => ts = f64::INFINITY,
                2 => y[rng.int(0, k - 1)][1] = f64::NAN,
                _ => {}
            }
            // The update it replaced: every tracker on a copy, committed if all succeed.
            let want = (|| -> crate::Result<()> {
                crate::error::check_len("y", k, y.len())?;
                for yi in &y {
                    crate::error::check_finite("y", yi.as_slice())?;
                }
                let mut next = reference;
                for (tr, yi) in next.iter_mut().zip(y.iter()) {
                    tr.update(&cfg, ts, yi)?;
                }
                reference = next;
                Ok(())
            })();
            let got = est.update(ts, &y);
            assert_eq!(got, want, "trial {trial}");
            for i in 0..k {
                assert_eq!(
                    est.tracker(i),
                    Some(&reference[i]),
                    "trial {trial}, point {i}"
                );
            }
        }
    }
}

/// `kernels::transpose_mul` (all columns in one pass over the rows) is the dot product per
/// column it replaced in `image_feedback_torque` and `Pinv::solve`, bit for bit, for every
/// n ∈ 0..=7 and rows ∈ 0..=16 (entries outside the block random, never read), and leaves the
/// entries n.. zero.
#[test]
fn transpose_mul_is_the_dot_per_column() {
    let mut rng = Rng(0x07a9_5e01);
    for trial in 0..3000 {
        let n = trial % (N_MAX + 1);
        let rows = rng.int(0, R_MAX);
        let q = QMatrix::from_fn(|_, _| rng.uniform(-10.0, 10.0));
        let v = ImageVector::from_fn(|_, _| rng.uniform(-10.0, 10.0));
        let got = transpose_mul(&q, rows, n, v.as_slice());
        for a in 0..N_MAX {
            let mut acc = 0.0;
            if a < n {
                for r in 0..rows {
                    acc += q[(r, a)] * v[r];
                }
            }
            assert_eq!(
                got[a].to_bits(),
                acc.to_bits(),
                "trial {trial}: n {n}, rows {rows}, {a}"
            );
        }
    }
}

/// The fused image-input checks of `WangLiu::step` return what the four sequential
/// length-and-finiteness checks returned, on random inputs with wrong lengths and non-finite
/// entries in any of the slices (several at once included).
#[test]
fn image_input_checks_are_the_sequential_ones() {
    let mut rng = Rng(0x0c4e_c5ed);
    let args = ["y", "y_dot", "y_d", "yd_dot"];
    for trial in 0..5000 {
        let k = rng.int(1, K_MAX);
        let mut v: Vec<Vec<Vector2<f64>>> = (0..4)
            .map(|_| {
                let len = if rng.int(0, 9) == 0 {
                    rng.int(0, K_MAX)
                } else {
                    k
                };
                (0..len)
                    .map(|_| Vector2::new(rng.uniform(-9.0, 9.0), rng.uniform(-9.0, 9.0)))
                    .collect()
            })
            .collect();
        for s in v.iter_mut() {
            if !s.is_empty() && rng.int(0, 4) == 0 {
                let i = rng.int(0, s.len() - 1);
                s[i][rng.int(0, 1)] = [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][rng.int(0, 2)];
            }
        }
        let inp = StepInput {
            x: &[],
            jacobians: &[],
            y: &v[0],
            y_dot: &v[1],
            qdot: &[],
            y_d: &v[2],
            yd_dot: &v[3],
            qdot_null: None,
        };
        let mut want = Ok(());
        for (s, arg) in v.iter().zip(args) {
            if s.len() != k {
                want = Err(UvsError::Shape {
                    arg,
                    expected: k,
                    got: s.len(),
                });
                break;
            }
            if !s.iter().all(|p| p.iter().all(|c| c.is_finite())) {
                want = Err(UvsError::NonFinite { arg });
                break;
            }
        }
        assert_eq!(
            controller::check_image_inputs(k, &inp),
            want,
            "trial {trial}"
        );
    }
}
