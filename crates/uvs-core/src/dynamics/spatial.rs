//! Spatial (6-D) algebra in Featherstone's convention, written out on 3-vectors.
//!
//! A motion vector is `[ω; v]` (angular velocity, linear velocity of the point at the frame
//! origin); a force vector is `[n; f]` (moment about the frame origin, force). A [`Transform`]
//! holds the pose of a child frame in its parent: rotation `r` (child axes in parent coordinates)
//! and translation `p` (child origin in parent coordinates).

use nalgebra::{Matrix3, SMatrix, Vector3};

/// A spatial vector: `a` is the angular part (ω or n), `l` the linear part (v or f).
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Sv {
    pub a: Vector3<f64>,
    pub l: Vector3<f64>,
}

impl Sv {
    pub const ZERO: Sv = Sv {
        a: Vector3::new(0.0, 0.0, 0.0),
        l: Vector3::new(0.0, 0.0, 0.0),
    };

    #[inline]
    pub fn new(a: Vector3<f64>, l: Vector3<f64>) -> Sv {
        Sv { a, l }
    }

    #[inline]
    pub fn add(&self, o: &Sv) -> Sv {
        Sv {
            a: self.a + o.a,
            l: self.l + o.l,
        }
    }

    #[inline]
    pub fn scale(&self, s: f64) -> Sv {
        Sv {
            a: self.a * s,
            l: self.l * s,
        }
    }

    /// `self ·ᵀ other` (the 6-D dot product).
    #[inline]
    pub fn dot(&self, o: &Sv) -> f64 {
        self.a.dot(&o.a) + self.l.dot(&o.l)
    }

    /// Motion cross product `self × m` (self a motion vector).
    #[inline]
    pub fn cross_motion(&self, m: &Sv) -> Sv {
        Sv {
            a: self.a.cross(&m.a),
            l: self.a.cross(&m.l) + self.l.cross(&m.a),
        }
    }

    /// Force cross product `self ×* f` (self a motion vector, f a force vector).
    #[inline]
    pub fn cross_force(&self, f: &Sv) -> Sv {
        Sv {
            a: self.a.cross(&f.a) + self.l.cross(&f.l),
            l: self.a.cross(&f.l),
        }
    }
}

/// Pose of a child frame in its parent frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Transform {
    /// Child axes in parent coordinates.
    pub r: Matrix3<f64>,
    /// Child origin in parent coordinates.
    pub p: Vector3<f64>,
}

impl Default for Transform {
    fn default() -> Self {
        Transform::IDENTITY
    }
}

impl Transform {
    pub const IDENTITY: Transform = Transform {
        r: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        p: Vector3::new(0.0, 0.0, 0.0),
    };

    /// `self ∘ other`: the pose of other's child frame in self's parent frame.
    #[inline]
    pub fn compose(&self, o: &Transform) -> Transform {
        Transform {
            r: self.r * o.r,
            p: self.r * o.p + self.p,
        }
    }

    /// A point given in the child frame, in parent coordinates.
    #[inline]
    pub fn apply_point(&self, x: &Vector3<f64>) -> Vector3<f64> {
        self.r * x + self.p
    }

    /// Motion vector in parent coordinates -> child coordinates (`ᶜXₚ m`).
    #[inline]
    pub fn motion_to_child(&self, m: &Sv) -> Sv {
        let rt = self.r.transpose();
        Sv {
            a: rt * m.a,
            l: rt * (m.l - self.p.cross(&m.a)),
        }
    }

    /// Force vector in child coordinates -> parent coordinates (`ᵖX*꜀ f`).
    #[inline]
    pub fn force_to_parent(&self, f: &Sv) -> Sv {
        let rf = self.r * f.l;
        Sv {
            a: self.r * f.a + self.p.cross(&rf),
            l: rf,
        }
    }
}

/// Rotation by `angle` about the unit vector `axis` (Rodrigues).
#[inline]
pub fn axis_rotation(axis: &Vector3<f64>, angle: f64) -> Matrix3<f64> {
    let (s, c) = crate::sincos::sin_cos(angle);
    let k = skew(axis);
    Matrix3::identity() + k * s + k * k * (1.0 - c)
}

/// The cross-product matrix `[x]×`.
#[inline]
pub fn skew(x: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -x.z, x.y, x.z, 0.0, -x.x, -x.y, x.x, 0.0)
}

/// A rigid-body spatial inertia about a frame origin: mass `m`, first moment `h = m·c`, and the
/// rotational inertia `io` about the frame origin (not the centre of mass).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct RigidInertia {
    pub m: f64,
    pub h: Vector3<f64>,
    pub io: Matrix3<f64>,
}

impl Default for RigidInertia {
    fn default() -> Self {
        RigidInertia::ZERO
    }
}

impl RigidInertia {
    pub const ZERO: RigidInertia = RigidInertia {
        m: 0.0,
        h: Vector3::new(0.0, 0.0, 0.0),
        io: Matrix3::new(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0),
    };

    /// From the 10 inertial parameters `[m, hx, hy, hz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`.
    #[inline]
    pub fn from_params(p: &[f64; 10]) -> RigidInertia {
        RigidInertia {
            m: p[0],
            h: Vector3::new(p[1], p[2], p[3]),
            io: Matrix3::new(p[4], p[5], p[6], p[5], p[7], p[8], p[6], p[8], p[9]),
        }
    }

    /// The 10 inertial parameters `[m, hx, hy, hz, Ixx, Ixy, Ixz, Iyy, Iyz, Izz]`.
    #[inline]
    pub fn to_params(&self) -> [f64; 10] {
        let i = &self.io;
        [
            self.m,
            self.h.x,
            self.h.y,
            self.h.z,
            i[(0, 0)],
            i[(0, 1)],
            i[(0, 2)],
            i[(1, 1)],
            i[(1, 2)],
            i[(2, 2)],
        ]
    }

    /// `I·u` for a motion vector u: `[io·ω + h×v ; m·v − h×ω]`.
    #[inline]
    pub fn mul(&self, u: &Sv) -> Sv {
        Sv {
            a: self.io * u.a + self.h.cross(&u.l),
            l: u.l * self.m - self.h.cross(&u.a),
        }
    }

    #[inline]
    pub fn add(&self, o: &RigidInertia) -> RigidInertia {
        RigidInertia {
            m: self.m + o.m,
            h: self.h + o.h,
            io: self.io + o.io,
        }
    }

    /// The same inertia expressed about the parent frame origin in parent axes (`X*ᵀ I X` for the
    /// transform `x` of this frame in the parent).
    #[inline]
    pub fn to_parent(&self, x: &Transform) -> RigidInertia {
        let rh = x.r * self.h;
        let sp = skew(&x.p);
        let srh = skew(&rh);
        let io = x.r * self.io * x.r.transpose() - srh * sp - sp * srh - sp * sp * self.m;
        RigidInertia {
            m: self.m,
            h: rh + x.p * self.m,
            io,
        }
    }
}

/// One body's terms of the O(n²) Coriolis algorithm ([`super::coriolis_matrix`]), in base
/// coordinates: the joint's motion axis `j` and its rate `dj = v_{parent}×j`, the body's
/// (then composite) inertia `iw`, and the (composite) 6×6 operator
/// `A = ½(v×*I − I v× + (I v)×̄*)` as its three non-zero 3×3 blocks (`A₂₂ = 0`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoriolisBody {
    pub j: Sv,
    pub dj: Sv,
    pub iw: RigidInertia,
    pub a11: Matrix3<f64>,
    pub a12: Matrix3<f64>,
    pub a21: Matrix3<f64>,
}

impl Default for CoriolisBody {
    fn default() -> Self {
        CoriolisBody {
            j: Sv::ZERO,
            dj: Sv::ZERO,
            iw: RigidInertia::ZERO,
            a11: Matrix3::zeros(),
            a12: Matrix3::zeros(),
            a21: Matrix3::zeros(),
        }
    }
}

impl CoriolisBody {
    /// Sets `A` for inertia `i` (`[io, S(h); S(h)ᵀ, m]`) moving at `v = [ω; u]`:
    /// with `D = v×*I − I v×`, `D₁₁ = [S(ω), io] − S(u)S(h) − S(h)S(u)`,
    /// `D₁₂ = −D₂₁ = S(ω×h) + m S(u)`, `D₂₂ = 0`, and `x ×* (I v) = −[S(hₐ) S(hₗ); S(hₗ) 0]·x`
    /// for `I v = [hₐ; hₗ]`: `A = ½(D + that)`.
    #[inline]
    pub fn set_body(&mut self, i: &RigidInertia, v: &Sv) {
        let sw = skew(&v.a);
        let su = skew(&v.l);
        let sh = skew(&i.h);
        let hv = i.mul(v);
        let sha = skew(&hv.a);
        let shl = skew(&hv.l);
        let d11 = sw * i.io - i.io * sw - su * sh - sh * su;
        let d12 = skew(&v.a.cross(&i.h)) + su * i.m;
        self.a11 = (d11 - sha) * 0.5;
        self.a12 = (d12 - shl) * 0.5;
        self.a21 = (-d12 - shl) * 0.5;
    }

    /// Adds a child's composite terms (`A` and the inertia) to this body's.
    #[inline]
    pub fn accumulate(&mut self, child: &CoriolisBody) {
        self.a11 += child.a11;
        self.a12 += child.a12;
        self.a21 += child.a21;
        self.iw = self.iw.add(&child.iw);
    }

    /// `A·x` for a motion vector x.
    #[inline]
    pub fn apply(&self, x: &Sv) -> Sv {
        Sv::new(self.a11 * x.a + self.a12 * x.l, self.a21 * x.a)
    }

    /// `Aᵀ·y`.
    #[inline]
    pub fn apply_transpose(&self, y: &Sv) -> Sv {
        Sv::new(
            self.a11.tr_mul(&y.a) + self.a21.tr_mul(&y.l),
            self.a12.tr_mul(&y.a),
        )
    }
}

/// The 6×10 matrix `A(u)` with `I·u = A(u)·π` for the parameter order of
/// [`RigidInertia::to_params`].
#[inline]
pub fn inertia_regressor(u: &Sv) -> SMatrix<f64, 6, 10> {
    let (w, v) = (&u.a, &u.l);
    let mut a = SMatrix::<f64, 6, 10>::zeros();
    // m
    a[(3, 0)] = v.x;
    a[(4, 0)] = v.y;
    a[(5, 0)] = v.z;
    // h: angular rows −[v]× h, linear rows [ω]× h
    let sv = skew(v);
    let sw = skew(w);
    for r in 0..3 {
        for c in 0..3 {
            a[(r, 1 + c)] = -sv[(r, c)];
            a[(3 + r, 1 + c)] = sw[(r, c)];
        }
    }
    // io: [Ixx, Ixy, Ixz, Iyy, Iyz, Izz]
    a[(0, 4)] = w.x;
    a[(0, 5)] = w.y;
    a[(0, 6)] = w.z;
    a[(1, 5)] = w.x;
    a[(1, 7)] = w.y;
    a[(1, 8)] = w.z;
    a[(2, 6)] = w.x;
    a[(2, 8)] = w.y;
    a[(2, 9)] = w.z;
    a
}

/// `A(u)ᵀ·y` without forming `A(u)` ([`inertia_regressor`]): the gradient of `y·(I(π) u)` in π,
/// `[y_l·v ; v×y_a − ω×y_l ; y_a ⊗ ω (symmetrised)]` for `u = [ω; v]`, `y = [y_a; y_l]`.
#[inline]
pub fn inertia_regressor_transpose_mul(u: &Sv, y: &Sv) -> [f64; 10] {
    let (w, v) = (&u.a, &u.l);
    let (ya, yl) = (&y.a, &y.l);
    let h = v.cross(ya) - w.cross(yl);
    [
        yl.dot(v),
        h.x,
        h.y,
        h.z,
        ya.x * w.x,
        ya.x * w.y + ya.y * w.x,
        ya.x * w.z + ya.z * w.x,
        ya.y * w.y,
        ya.y * w.z + ya.z * w.y,
        ya.z * w.z,
    ]
}

/// Column `c` of a 6×N matrix as a spatial vector.
#[inline]
pub fn column<const N: usize>(m: &SMatrix<f64, 6, N>, c: usize) -> Sv {
    Sv {
        a: Vector3::new(m[(0, c)], m[(1, c)], m[(2, c)]),
        l: Vector3::new(m[(3, c)], m[(4, c)], m[(5, c)]),
    }
}

/// Writes a spatial vector into column `c` of a 6×N matrix.
#[inline]
pub fn set_column<const N: usize>(m: &mut SMatrix<f64, 6, N>, c: usize, s: &Sv) {
    m[(0, c)] = s.a.x;
    m[(1, c)] = s.a.y;
    m[(2, c)] = s.a.z;
    m[(3, c)] = s.l.x;
    m[(4, c)] = s.l.y;
    m[(5, c)] = s.l.z;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sv(x: [f64; 6]) -> Sv {
        Sv::new(
            Vector3::new(x[0], x[1], x[2]),
            Vector3::new(x[3], x[4], x[5]),
        )
    }

    #[test]
    fn inertia_regressor_matches_mul() {
        let p = [1.3, 0.1, -0.2, 0.05, 0.3, 0.01, -0.02, 0.25, 0.03, 0.2];
        let i = RigidInertia::from_params(&p);
        let u = sv([0.3, -1.2, 0.7, 2.0, -0.4, 0.9]);
        let f = i.mul(&u);
        let y = inertia_regressor(&u) * nalgebra::SVector::<f64, 10>::from_row_slice(&p);
        for k in 0..3 {
            assert!((y[k] - f.a[k]).abs() < 1e-14);
            assert!((y[3 + k] - f.l[k]).abs() < 1e-14);
        }
        assert_eq!(i.to_params(), p);
    }

    #[test]
    fn inertia_regressor_transpose_mul_is_the_transpose() {
        let u = sv([0.3, -1.2, 0.7, 2.0, -0.4, 0.9]);
        let y = sv([-0.5, 0.2, 1.1, 0.3, 0.8, -0.6]);
        let want = inertia_regressor(&u).transpose()
            * nalgebra::Vector6::new(y.a.x, y.a.y, y.a.z, y.l.x, y.l.y, y.l.z);
        let got = inertia_regressor_transpose_mul(&u, &y);
        for k in 0..10 {
            assert!((got[k] - want[k]).abs() < 1e-14, "{k}: {got:?} vs {want:?}");
        }
    }

    #[test]
    fn to_parent_preserves_power() {
        // (X*ᵀ I X) u_p · w_p == I (X u_p) · (X w_p)
        let i =
            RigidInertia::from_params(&[1.3, 0.1, -0.2, 0.05, 0.3, 0.01, -0.02, 0.25, 0.03, 0.2]);
        let x = Transform {
            r: axis_rotation(&Vector3::new(0.6, 0.0, 0.8), 0.7),
            p: Vector3::new(0.2, -0.1, 0.4),
        };
        let u = sv([0.3, -1.2, 0.7, 2.0, -0.4, 0.9]);
        let w = sv([-0.5, 0.2, 1.1, 0.3, 0.8, -0.6]);
        let lhs = i.to_parent(&x).mul(&u).dot(&w);
        let rhs = i.mul(&x.motion_to_child(&u)).dot(&x.motion_to_child(&w));
        assert!((lhs - rhs).abs() < 1e-13, "{lhs} {rhs}");
        // and the force transform is the adjoint of the motion transform
        let f = sv([0.1, 0.2, -0.3, 0.4, -0.5, 0.6]);
        let a = x.force_to_parent(&f).dot(&u);
        let b = f.dot(&x.motion_to_child(&u));
        assert!((a - b).abs() < 1e-14);
    }
}
