//! The two Slotine–Li products of an adaptive torque law, `τ = Y(q, q̇, q̇_r, q̈_r)·π` and
//! `Yᵀσ`, for a chain of a compile-time number of joints: one kinematic, one forward and one
//! backward pass on fixed-size arrays (no explicit regressor, nothing on the heap), the
//! recursive formulation of Niemeyer & Slotine ("Performance in adaptive manipulator control",
//! IJRR 10(2), 1991) with the Christoffel-consistent body force of
//! [`super::slotine_li`] (the same arithmetic as [`super::slotine_li_and_transpose_mul`], up to
//! rounding; tested against it and against the explicit [`super::regressor`]).
//!
//! Body i's quantities are in its own frame. Per joint the constant parts of the joint
//! transform are precomputed: with `R_t` the tree rotation and `K = [a]×` the joint axis,
//! `R_t·Rot(a, q) = R_t(I + K²) + cos q·(−R_t K²) + sin q·(R_t K)` (Rodrigues), so a joint
//! rotation costs one `sin_cos` and 18 multiply-adds. A per-joint sign map `q = sign ∘ θ` is
//! folded into the axes (`Rot(a, sθ) = Rot(s a, θ)`, `S q̇ = (s a) θ̇`, `s τ = (s a)ᵀ f`), so the
//! kernel works in the controller's joint convention directly.

// Index loops over the parallel per-joint arrays read better than zipped iterators.
#![allow(clippy::needless_range_loop)]

use super::Model;
use crate::error::{check_finite, check_len};
use crate::{Result, UvsError};

type V3 = [f64; 3];
/// Row-major 3×3: `m[r][c]`.
type M3 = [[f64; 3]; 3];

#[inline(always)]
fn cross(a: &V3, b: &V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[inline(always)]
fn dot(a: &V3, b: &V3) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
fn add(a: &V3, b: &V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
fn sub(a: &V3, b: &V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
fn scale(a: &V3, s: f64) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

/// `m·x`.
#[inline(always)]
fn mul(m: &M3, x: &V3) -> V3 {
    [dot(&m[0], x), dot(&m[1], x), dot(&m[2], x)]
}

/// `mᵀ·x`.
#[inline(always)]
fn tmul(m: &M3, x: &V3) -> V3 {
    [
        m[0][0] * x[0] + m[1][0] * x[1] + m[2][0] * x[2],
        m[0][1] * x[0] + m[1][1] * x[1] + m[2][1] * x[2],
        m[0][2] * x[0] + m[1][2] * x[1] + m[2][2] * x[2],
    ]
}

/// A joint's rotation `R` (child axes in parent coordinates) as the passes use it: `Rᵀx`
/// (parent → child coordinates) and `Rx` (child → parent).
trait Rot: Copy {
    fn to_child(&self, x: &V3) -> V3;
    fn to_parent(&self, x: &V3) -> V3;
}

impl Rot for M3 {
    #[inline(always)]
    fn to_child(&self, x: &V3) -> V3 {
        tmul(self, x)
    }
    #[inline(always)]
    fn to_parent(&self, x: &V3) -> V3 {
        mul(self, x)
    }
}

/// `R = Rx(α) Rz(q)` (a modified-DH joint: the tree rotation a rotation about x by the twist α,
/// the joint a rotation about its frame's z; the signed axis `±z` folded into `s = ±sin q`),
/// applied factor by factor: `Rᵀx = Rz(q)ᵀ(Rx(α)ᵀx)`, 12 flops instead of the 15 of the
/// assembled matrix, and no matrix to assemble (18 flops more per joint).
#[derive(Clone, Copy, Debug, Default)]
struct DhRot {
    /// `cos α`, `sin α` of the twist (the tree rotation's entries, exactly).
    ca: f64,
    sa: f64,
    /// `cos q`, `a_z sin q`.
    c: f64,
    s: f64,
}

impl Rot for DhRot {
    #[inline(always)]
    fn to_child(&self, x: &V3) -> V3 {
        // Rx(α)ᵀx = [x0, cα x1 + sα x2, −sα x1 + cα x2], then Rz(q)ᵀ.
        let y1 = self.ca * x[1] + self.sa * x[2];
        let y2 = self.ca * x[2] - self.sa * x[1];
        [self.c * x[0] + self.s * y1, self.c * y1 - self.s * x[0], y2]
    }
    #[inline(always)]
    fn to_parent(&self, x: &V3) -> V3 {
        // Rz(q)x = [c x0 − s x1, s x0 + c x1, x2], then Rx(α).
        let z0 = self.c * x[0] - self.s * x[1];
        let z1 = self.s * x[0] + self.c * x[1];
        [
            z0,
            self.ca * z1 - self.sa * x[2],
            self.sa * z1 + self.ca * x[2],
        ]
    }
}

/// A spatial motion or force vector `[angular; linear]` (Featherstone's convention, as
/// [`super::Sv`]).
#[derive(Clone, Copy, Debug, Default)]
struct S6 {
    a: V3,
    l: V3,
}

impl S6 {
    const ZERO: S6 = S6 {
        a: [0.0; 3],
        l: [0.0; 3],
    };

    /// Motion cross product `self × m` = `[ω×m_a ; ω×m_l + v×m_a]`.
    #[inline(always)]
    fn cross_motion(&self, m: &S6) -> S6 {
        S6 {
            a: cross(&self.a, &m.a),
            l: add(&cross(&self.a, &m.l), &cross(&self.l, &m.a)),
        }
    }

    /// Force cross product `self ×* f` = `[ω×f_a + v×f_l ; ω×f_l]`.
    #[inline(always)]
    fn cross_force(&self, f: &S6) -> S6 {
        S6 {
            a: add(&cross(&self.a, &f.a), &cross(&self.l, &f.l)),
            l: cross(&self.a, &f.l),
        }
    }
}

/// The constant parts of one joint (see the module documentation).
#[derive(Clone, Copy, Debug, Default)]
struct Joint {
    /// `R_t(I + K²)`, `−R_t K²`, `R_t K` with the signed axis.
    p0: M3,
    p1: M3,
    p2: M3,
    /// Joint frame origin in the parent body's frame.
    p: V3,
    /// Signed joint axis in the body frame.
    axis: V3,
    /// `(cos α, sin α)` of the twist when the tree rotation is exactly `Rx(α)` (see [`DhRot`];
    /// `(1, 0)` otherwise, unused then: the kernel is not [`SlotineLiKernel::dh_specialised`]).
    ca: f64,
    sa: f64,
}

/// One spatial vector per body, component-major (`a[k][i]`: component k of body i), so that a
/// loop over the bodies doing the same arithmetic on each is vectorised across bodies.
#[derive(Clone, Copy, Debug)]
struct Soa6<const N: usize> {
    a: [[f64; N]; 3],
    l: [[f64; N]; 3],
}

impl<const N: usize> Soa6<N> {
    const ZERO: Soa6<N> = Soa6 {
        a: [[0.0; N]; 3],
        l: [[0.0; N]; 3],
    };

    #[inline(always)]
    fn get(&self, i: usize) -> S6 {
        S6 {
            a: [self.a[0][i], self.a[1][i], self.a[2][i]],
            l: [self.l[0][i], self.l[1][i], self.l[2][i]],
        }
    }

    #[inline(always)]
    fn set(&mut self, i: usize, x: &S6) {
        for k in 0..3 {
            self.a[k][i] = x.a[k];
            self.l[k][i] = x.l[k];
        }
    }
}

/// The fused Slotine–Li kernel of an `N`-joint [`Model`] (see the module documentation).
#[derive(Clone, Debug)]
pub struct SlotineLiKernel<const N: usize> {
    joints: [Joint; N],
    /// Gravity acceleration in the base frame.
    gravity: V3,
    /// Every signed joint axis is `±z` of its joint frame (the Gen3's URDF): the passes then
    /// skip the zero axis components (the same values; see [`SlotineLiKernel::passes`]).
    z_axes: bool,
    /// Moreover every tree rotation is exactly a rotation about x (modified DH; the Gen3's
    /// URDF, whose twists are multiples of π/2): the joint rotations are applied as [`DhRot`].
    dh: bool,
}

/// The 3×3 entries of a nalgebra matrix, row-major.
fn m3(m: &nalgebra::Matrix3<f64>) -> M3 {
    let mut o = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            o[r][c] = m[(r, c)];
        }
    }
    o
}

/// `(cos α, sin α)` if `r` is exactly `Rx(α) = [1 0 0; 0 cα −sα; 0 sα cα]` (entry by entry,
/// no tolerance), else `None`.
fn x_twist(r: &M3) -> Option<(f64, f64)> {
    let (ca, sa) = (r[1][1], r[2][1]);
    let exact = r[0] == [1.0, 0.0, 0.0]
        && r[1][0] == 0.0
        && r[2][0] == 0.0
        && r[2][2] == ca
        && r[1][2] == -sa;
    exact.then_some((ca, sa))
}

/// `m·x` on a motion vector's parent coordinates → child coordinates: `ᶜXₚ m = [Rᵀm_a ;
/// Rᵀ(m_l − p×m_a)]` (Featherstone's motion transform, as [`super::Transform::motion_to_child`]).
#[inline(always)]
fn motion_to_child<R: Rot>(r: &R, p: &V3, m: &S6) -> S6 {
    S6 {
        a: r.to_child(&m.a),
        l: r.to_child(&sub(&m.l, &cross(p, &m.a))),
    }
}

/// Body i's block of `Yᵀσ` (Niemeyer & Slotine's `K_iᵀ w_i`, see
/// [`SlotineLiKernel::torque_and_gradient`]): `A(a')ᵀw − ½(A(v_r)ᵀ(v×w) + A(v)ᵀ(v_r×w))` with
/// `v = [ω; ν]`, `v_r = [ω_r; ν_r]`, `a' = a_r + ½ v×v_r`, reduced by `a×(b×c) = b(a·c) −
/// c(a·b)` and the Jacobi identity (the triple products of the two halves cancel):
///
/// * mass: `w_l · c` with `c = a_{r,l} + ω × ν_r`;
/// * first moment: `c × w_a − a_{r,a} × w_l + ω_r × (ω × w_l)`;
/// * rotational inertia: `sym(w_a ⊗ a'_a) − ½ sym((ω × w_a) ⊗ ω_r) − ½ sym((ω_r × w_a) ⊗ ω)`
///   (unchanged: only the angular parts of `v×w`, `v_r×w` enter).
///
/// The same values as the three terms `A(u)ᵀy = [y_l·u_l ; u_l×y_a − u_a×y_l ; y_a ⊗ u_a
/// (symmetrised)]` of [`super::spatial::inertia_regressor_transpose_mul`] to rounding, with
/// about a third fewer flops (tests against the slice-based fused pass and the explicit
/// regressor, ≤ 1e-12).
#[inline(always)]
fn gradient_block(v: &S6, vr: &S6, ar: &S6, a1: &S6, w: &S6) -> [f64; 10] {
    let c = add(&ar.l, &cross(&v.a, &vr.l));
    let h = add(
        &sub(&cross(&c, &w.a), &cross(&ar.a, &w.l)),
        &cross(&vr.a, &cross(&v.a, &w.l)),
    );
    let x = cross(&v.a, &w.a);
    let y = cross(&vr.a, &w.a);
    let sym = |p: &V3, u: &V3| {
        [
            p[0] * u[0],
            p[0] * u[1] + p[1] * u[0],
            p[0] * u[2] + p[2] * u[0],
            p[1] * u[1],
            p[1] * u[2] + p[2] * u[1],
            p[2] * u[2],
        ]
    };
    let (s0, s1, s2) = (sym(&w.a, &a1.a), sym(&x, &vr.a), sym(&y, &v.a));
    let mut g = [0.0; 10];
    g[0] = dot(&w.l, &c);
    g[1] = h[0];
    g[2] = h[1];
    g[3] = h[2];
    for k in 0..6 {
        g[4 + k] = s0[k] - 0.5 * (s1[k] + s2[k]);
    }
    g
}

/// `I·u = [I_o ω + h×v ; m v − h×ω]` for the 10 inertial parameters
/// `[m, h_x, h_y, h_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]` about the body origin
/// ([`super::RigidInertia::mul`]).
#[inline(always)]
fn inertia_mul(p: &[f64; 10], u: &S6) -> S6 {
    let h = [p[1], p[2], p[3]];
    let w = &u.a;
    let io_w = [
        p[4] * w[0] + p[5] * w[1] + p[6] * w[2],
        p[5] * w[0] + p[7] * w[1] + p[8] * w[2],
        p[6] * w[0] + p[8] * w[1] + p[9] * w[2],
    ];
    S6 {
        a: add(&io_w, &cross(&h, &u.l)),
        l: sub(&scale(&u.l, p[0]), &cross(&h, w)),
    }
}

use crate::error::all_finite_in;

impl<const N: usize> SlotineLiKernel<N> {
    /// The kernel of `model` (dof `N`) in the joint convention `q_model = sign ∘ θ` (entries
    /// ±1).
    pub fn new(model: &Model, sign: &[f64; N]) -> Result<Self> {
        check_len("model.dof", N, model.dof())?;
        if sign.iter().any(|s| *s != 1.0 && *s != -1.0) {
            return Err(UvsError::Domain {
                arg: "sign",
                reason: "entries must be +1 or -1",
            });
        }
        let mut joints = [Joint::default(); N];
        // Every tree rotation exactly a rotation about x (with the z axes below: the DH path).
        let mut x_twists = true;
        for i in 0..N {
            let a = model.axes[i] * sign[i];
            let xt = &model.x_tree[i];
            let k = super::spatial::skew(&a);
            let k2 = k * k;
            let rt = xt.r;
            let twist = x_twist(&m3(&rt));
            x_twists &= twist.is_some();
            let (ca, sa) = twist.unwrap_or((1.0, 0.0));
            joints[i] = Joint {
                p0: m3(&(rt + rt * k2)),
                p1: m3(&(-(rt * k2))),
                p2: m3(&(rt * k)),
                p: [xt.p.x, xt.p.y, xt.p.z],
                axis: [a.x, a.y, a.z],
                ca,
                sa,
            };
        }
        let g = model.gravity;
        let z_axes = joints
            .iter()
            .all(|j| j.axis[0] == 0.0 && j.axis[1] == 0.0 && j.axis[2].abs() == 1.0);
        let dh = z_axes && x_twists;
        Ok(SlotineLiKernel {
            joints,
            gravity: [g.x, g.y, g.z],
            z_axes,
            dh,
        })
    }

    /// Whether every signed joint axis is `±z` of its joint frame, so that the passes take the
    /// axis-specialised path (the same values as the general one).
    pub fn axis_specialised(&self) -> bool {
        self.z_axes
    }

    /// Joint i's rotation as [`DhRot`] from `(sin q_i, cos q_i)` (for a DH kernel).
    #[inline(always)]
    fn dh_rot(&self, i: usize, s: f64, c: f64) -> DhRot {
        let j = &self.joints[i];
        DhRot {
            ca: j.ca,
            sa: j.sa,
            c,
            s: j.axis[2] * s,
        }
    }

    /// Whether moreover every tree rotation is a rotation about x, so that
    /// [`SlotineLiKernel::torque_and_gradient`] applies the joint rotations as `Rx(α) Rz(q)`
    /// (the same values to rounding as the assembled matrices).
    pub fn dh_specialised(&self) -> bool {
        self.dh
    }

    /// Number of inertial parameters (10 per body).
    pub fn n_params(&self) -> usize {
        10 * N
    }

    /// `τ = Y(θ, θ̇, θ̇_r, θ̈_r)·π` into `tau` and `Yᵀσ` into `grad` (length 10N), with Y the
    /// Slotine–Li regressor of [`super::regressor`] (`Yπ = M θ̈_r + C(θ, θ̇) θ̇_r + g`, C
    /// Christoffel-consistent): Leite–Lizarralde Table 1 (`τ = Y_d â_d − K_D σ`,
    /// `â̇_d = −Γ_d Y_dᵀ σ`), Wang & Liu eqs. (10), (33)–(34).
    ///
    /// Forward (body frames, base acceleration `−g`): `v_i = X_i v_{i−1} + S_i θ̇_i`,
    /// `v_{r,i} = X_i v_{r,i−1} + S_i θ̇_{r,i}`, `a_{r,i} = X_i a_{r,i−1} + S_i θ̈_{r,i} +
    /// v_{r,i} × S_i θ̇_i`, `w_i = X_i w_{i−1} + S_i σ_i`. Backward: the body force
    /// `f_i = I_i a'_i + ½(v_i ×* I_i v_{r,i} + v_{r,i} ×* I_i v_i)` with
    /// `a'_i = a_{r,i} + ½ v_i × v_{r,i}`, plus the children's forces; `τ_i = S_iᵀ f_i`; and body
    /// i's block of `Yᵀσ`, `K_iᵀ w_i = A(a'_i)ᵀ w_i − ½(A(v_{r,i})ᵀ(v_i×w_i) + A(v_i)ᵀ(v_{r,i}×w_i))`
    /// (`I u = A(u)π`, `(u×*)ᵀ = −u×`), accumulated body by body without forming `K_i`.
    ///
    /// Fails (before writing anything) on a non-finite input or a wrong `params`/`grad` length;
    /// allocates nothing.
    #[allow(clippy::too_many_arguments)]
    pub fn torque_and_gradient(
        &self,
        q: &[f64; N],
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) -> Result<()> {
        self.torque_and_gradient_with_sin_cos(
            &[None; N], q, dq, dq_r, ddq_r, params, sigma, tau, grad,
        )
    }

    /// [`SlotineLiKernel::torque_and_gradient`] with some `(sin q_i, cos q_i)` already known
    /// (`known[i]`: `q[i]`'s sine and cosine to rounding, e.g. from Leite–Lizarralde §1.1's
    /// abbreviations of the same step, [`crate::gen3::Trig::joint_sin_cos`]), so that only the
    /// others are computed. With `known[i] = q[i].sin_cos()` exactly, the same result bit for
    /// bit; within a few ulp, the result moves by as much relative to the joint rotations.
    #[allow(clippy::too_many_arguments)]
    pub fn torque_and_gradient_with_sin_cos(
        &self,
        known: &[Option<(f64, f64)>; N],
        q: &[f64; N],
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) -> Result<()> {
        self.check(q, dq, dq_r, ddq_r, params, sigma, grad)?;
        // The joint angles' sines and cosines first: no call inside the passes (every vector
        // register is caller-saved, so a call there spills the whole state).
        let mut sc = [[0.0; 2]; N];
        for i in 0..N {
            let (s, c) = match known[i] {
                Some(k) => k,
                None => crate::sincos::sin_cos(q[i]),
            };
            sc[i] = [s, c];
        }
        if self.dh {
            let rotation = |i: usize| self.dh_rot(i, sc[i][0], sc[i][1]);
            self.run::<true, _>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        } else if self.z_axes {
            // Axis ±z: `I + K²` keeps only the third column and `K²`, `K` only the first two,
            // so the third column of `R_t Rot` is `R_t`'s and the other two are `c p1 + s p2`.
            let rotation = |i: usize| {
                let j = &self.joints[i];
                let [s, c] = sc[i];
                let mut r = [[0.0; 3]; 3];
                for a in 0..3 {
                    r[a][0] = c * j.p1[a][0] + s * j.p2[a][0];
                    r[a][1] = c * j.p1[a][1] + s * j.p2[a][1];
                    r[a][2] = j.p0[a][2];
                }
                r
            };
            self.run::<true, _>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        } else {
            let rotation = |i: usize| {
                let j = &self.joints[i];
                let [s, c] = sc[i];
                let mut r = [[0.0; 3]; 3];
                for a in 0..3 {
                    for b in 0..3 {
                        r[a][b] = j.p0[a][b] + c * j.p1[a][b] + s * j.p2[a][b];
                    }
                }
                r
            };
            self.run::<false, _>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        }
        Ok(())
    }

    /// [`SlotineLiKernel::torque_and_gradient`] with the joint rotations given: `rot[i]` is
    /// body i's rotation in its parent (child axes in parent coordinates, `R_t Rot(a_i, q_i)`),
    /// e.g. the workspace's kinematics at `q` ([`super::Data`], already computed for the point
    /// Jacobians of Wang & Liu eq. (6)), so that the kernel computes no `sin_cos` of its own.
    /// With a sign map the rotations are those of the model's own angles `sign ∘ q`
    /// (`Rot(s a, q) = Rot(a, s q)`); `q` is still checked as before.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn torque_and_gradient_with_rotations(
        &self,
        rot: &[super::Transform],
        q: &[f64; N],
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) -> Result<()> {
        self.check(q, dq, dq_r, ddq_r, params, sigma, grad)?;
        let rot: &[super::Transform; N] = rot.try_into().map_err(|_| UvsError::Shape {
            arg: "rot",
            expected: N,
            got: rot.len(),
        })?;
        let rotation = |i: usize| m3(&rot[i].r);
        if self.z_axes {
            self.run::<true, _>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        } else {
            self.run::<false, _>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        }
        Ok(())
    }

    /// Whether `σ = q̇ − q̇_r` exactly (as the Slotine–Li laws form it): then `w_i = v_i − v_{r,i}`
    /// (the velocity recursion is linear in the joint rates), which the passes use instead of
    /// a fourth forward recursion ([`SlotineLiKernel::passes`], `W`).
    pub fn sigma_is_velocity_error(dq: &[f64; N], dq_r: &[f64; N], sigma: &[f64; N]) -> bool {
        (0..N).fold(true, |ok, i| ok & (sigma[i] == dq[i] - dq_r[i]))
    }

    /// [`SlotineLiKernel::passes`] with `W` chosen by [`SlotineLiKernel::sigma_is_velocity_error`].
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn run<const Z: bool, R: Rot + Default>(
        &self,
        rotation: impl Fn(usize) -> R,
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) {
        if Self::sigma_is_velocity_error(dq, dq_r, sigma) {
            self.passes::<Z, true, R>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        } else {
            self.passes::<Z, false, R>(rotation, dq, dq_r, ddq_r, params, sigma, tau, grad);
        }
    }

    /// The three passes of [`SlotineLiKernel::torque_and_gradient`] (inputs checked), body i's
    /// rotation in its parent given by `rotation(i)`. `Z` (every axis `±z`, the field `z_axes`):
    /// `S q̇ = [0, 0, a_z q̇; 0]`, so the joint terms touch the third angular component only and
    /// `v_r × S q̇` is `[v_{r,y}, −v_{r,x}, 0] a_z q̇` — the general expressions with their zero
    /// products left out (the same values, up to the sign of a zero). `W` (`σ = q̇ − q̇_r`):
    /// `w_i = v_i − v_{r,i}` per body instead of its own recursion, the same vector to rounding
    /// (a few `ε(|v_i| + |v_{r,i}|)`; tests against the recursion).
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn passes<const Z: bool, const W: bool, R: Rot + Default>(
        &self,
        rotation: impl Fn(usize) -> R,
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) {
        // 1. Kinematics and forward pass (sequential along the chain): body i's rotation in
        // its parent, v, v_r, a_r and w, in body coordinates.
        let mut rot = [R::default(); N];
        let (mut sv, mut svr, mut sar, mut sw) = (
            Soa6::<N>::ZERO,
            Soa6::<N>::ZERO,
            Soa6::<N>::ZERO,
            Soa6::<N>::ZERO,
        );
        let (mut v, mut vr, mut ar, mut w) = (S6::ZERO, S6::ZERO, S6::ZERO, S6::ZERO);
        for i in 0..N {
            let j = &self.joints[i];
            let r = rotation(i);
            let ax = &j.axis;
            let vj = scale(ax, dq[i]);
            if i == 0 {
                // The base is at rest and accelerates at −g.
                let ag = S6 {
                    a: [0.0; 3],
                    l: scale(&self.gravity, -1.0),
                };
                ar = motion_to_child(&r, &j.p, &ag);
            } else {
                v = motion_to_child(&r, &j.p, &v);
                vr = motion_to_child(&r, &j.p, &vr);
                ar = motion_to_child(&r, &j.p, &ar);
                if !W {
                    w = motion_to_child(&r, &j.p, &w);
                }
            }
            if Z {
                let az = ax[2];
                let qz = vj[2];
                v.a[2] += qz;
                vr.a[2] += az * dq_r[i];
                if !W {
                    w.a[2] += az * sigma[i];
                }
                ar.a[0] += vr.a[1] * qz;
                ar.a[1] -= vr.a[0] * qz;
                ar.a[2] += az * ddq_r[i];
                ar.l[0] += vr.l[1] * qz;
                ar.l[1] -= vr.l[0] * qz;
            } else {
                v.a = add(&v.a, &vj);
                vr.a = add(&vr.a, &scale(ax, dq_r[i]));
                if !W {
                    w.a = add(&w.a, &scale(ax, sigma[i]));
                }
                // a_r += S q̈_r + v_r × (S q̇)   (S q̇ = [a q̇; 0])
                ar.a = add(&add(&ar.a, &scale(ax, ddq_r[i])), &cross(&vr.a, &vj));
                ar.l = add(&ar.l, &cross(&vr.l, &vj));
            }
            rot[i] = r;
            sv.set(i, &v);
            svr.set(i, &vr);
            sar.set(i, &ar);
            if !W {
                sw.set(i, &w);
            }
        }
        // 2. Every body's own terms (independent across bodies: one loop, vectorised across
        // them): the body force and body i's block of Yᵀσ.
        let mut pm = [[0.0; N]; 10];
        for i in 0..N {
            for k in 0..10 {
                pm[k][i] = params.get(10 * i + k).copied().unwrap_or(0.0);
            }
        }
        let mut sf = Soa6::<N>::ZERO;
        let mut gm = [[0.0; N]; 10];
        for i in 0..N {
            let (v, vr, ar) = (sv.get(i), svr.get(i), sar.get(i));
            let w = if W {
                S6 {
                    a: sub(&v.a, &vr.a),
                    l: sub(&v.l, &vr.l),
                }
            } else {
                sw.get(i)
            };
            let mut p = [0.0; 10];
            for k in 0..10 {
                p[k] = pm[k][i];
            }
            let hv = v.cross_motion(&vr);
            let a1 = S6 {
                a: add(&ar.a, &scale(&hv.a, 0.5)),
                l: add(&ar.l, &scale(&hv.l, 0.5)),
            };
            let fa = inertia_mul(&p, &a1);
            let g1 = v.cross_force(&inertia_mul(&p, &vr));
            let g2 = vr.cross_force(&inertia_mul(&p, &v));
            sf.set(
                i,
                &S6 {
                    a: add(&fa.a, &scale(&add(&g1.a, &g2.a), 0.5)),
                    l: add(&fa.l, &scale(&add(&g1.l, &g2.l), 0.5)),
                },
            );
            let g = gradient_block(&v, &vr, &ar, &a1, &w);
            for k in 0..10 {
                gm[k][i] = g[k];
            }
        }
        for i in 0..N {
            if let Some(out) = grad.get_mut(10 * i..10 * i + 10) {
                for k in 0..10 {
                    out[k] = gm[k][i];
                }
            }
        }
        // 3. Backward pass (sequential): f_i = body force + ᵢ₊₁X* f_{i+1}, τ_i = S_iᵀ f_i.
        let mut child = S6::ZERO;
        for i in (0..N).rev() {
            let mut f = sf.get(i);
            if i + 1 < N {
                f.a = add(&f.a, &child.a);
                f.l = add(&f.l, &child.l);
            }
            tau[i] = if Z {
                self.joints[i].axis[2] * f.a[2]
            } else {
                dot(&self.joints[i].axis, &f.a)
            };
            // Transported to the parent: ᵖX*꜀ f = [R f_a + p × R f_l ; R f_l].
            let r = &rot[i];
            let rf = r.to_parent(&f.l);
            child = S6 {
                a: add(&r.to_parent(&f.a), &cross(&self.joints[i].p, &rf)),
                l: rf,
            };
        }
    }

    /// [`SlotineLiKernel::torque_and_gradient`] with the `W` choice of
    /// [`SlotineLiKernel::passes`] forced (`w_from_v`; with `true`, `sigma` must be `dq − dq_r`)
    /// and the joint rotations as [`DhRot`] (`dh`, only for a [`SlotineLiKernel::dh_specialised`]
    /// kernel) or as assembled matrices: the tests compare them.
    #[cfg(test)]
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn torque_and_gradient_forced(
        &self,
        w_from_v: bool,
        dh: bool,
        q: &[f64; N],
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        tau: &mut [f64; N],
        grad: &mut [f64],
    ) {
        assert!(!dh || self.dh, "the DH path needs a DH kernel");
        let matrix = |i: usize| {
            let j = &self.joints[i];
            let (s, c) = crate::sincos::sin_cos(q[i]);
            let mut r = [[0.0; 3]; 3];
            for a in 0..3 {
                for b in 0..3 {
                    r[a][b] = j.p0[a][b] + c * j.p1[a][b] + s * j.p2[a][b];
                }
            }
            r
        };
        let dh_rot = |i: usize| {
            let (s, c) = crate::sincos::sin_cos(q[i]);
            self.dh_rot(i, s, c)
        };
        let x = (dq, dq_r, ddq_r, params, sigma);
        match (self.z_axes, w_from_v, dh) {
            (true, true, true) => {
                self.passes::<true, true, _>(dh_rot, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
            (true, false, true) => {
                self.passes::<true, false, _>(dh_rot, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
            (true, true, false) => {
                self.passes::<true, true, _>(matrix, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
            (true, false, false) => {
                self.passes::<true, false, _>(matrix, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
            (false, true, _) => {
                self.passes::<false, true, _>(matrix, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
            (false, false, _) => {
                self.passes::<false, false, _>(matrix, x.0, x.1, x.2, x.3, x.4, tau, grad)
            }
        }
    }

    /// The input checks of [`SlotineLiKernel::torque_and_gradient`], in the order and with the
    /// errors of [`super::slotine_li_and_transpose_mul`].
    #[allow(clippy::too_many_arguments)]
    #[inline]
    fn check(
        &self,
        q: &[f64; N],
        dq: &[f64; N],
        dq_r: &[f64; N],
        ddq_r: &[f64; N],
        params: &[f64],
        sigma: &[f64; N],
        grad: &[f64],
    ) -> Result<()> {
        if params.len() == 10 * N
            && grad.len() == 10 * N
            && all_finite_in([q, dq, dq_r, ddq_r, sigma, params])
        {
            return Ok(());
        }
        check_finite("sigma", sigma)?;
        check_len("params", 10 * N, params.len())?;
        check_finite("params", params)?;
        check_len("out", 10 * N, grad.len())?;
        check_finite("q", q)?;
        check_finite("dq", dq)?;
        check_finite("dq_r", dq_r)?;
        check_finite("ddq_r", ddq_r)?;
        Ok(())
    }
}

/// A [`SlotineLiKernel`] for a chain of 1 to 7 joints chosen at run time, on slices (the
/// point-feature laws take any arm of 1–7 joints).
// Built once per controller and never moved on the hot path: the variants stay inline (no
// pointer to follow each period).
#[allow(clippy::large_enum_variant)]
#[derive(Clone, Debug)]
pub enum ChainKernel {
    J1(SlotineLiKernel<1>),
    J2(SlotineLiKernel<2>),
    J3(SlotineLiKernel<3>),
    J4(SlotineLiKernel<4>),
    J5(SlotineLiKernel<5>),
    J6(SlotineLiKernel<6>),
    J7(SlotineLiKernel<7>),
}

/// `s` as a fixed-size array reference (`None` on another length).
#[inline(always)]
fn arr<const N: usize>(s: &[f64]) -> Option<&[f64; N]> {
    s.try_into().ok()
}

impl ChainKernel {
    /// The kernel of `model` in its own joint convention; `None` for more than 7 joints.
    pub fn new(model: &Model) -> Result<Option<ChainKernel>> {
        Ok(Some(match model.dof() {
            1 => ChainKernel::J1(SlotineLiKernel::new(model, &[1.0; 1])?),
            2 => ChainKernel::J2(SlotineLiKernel::new(model, &[1.0; 2])?),
            3 => ChainKernel::J3(SlotineLiKernel::new(model, &[1.0; 3])?),
            4 => ChainKernel::J4(SlotineLiKernel::new(model, &[1.0; 4])?),
            5 => ChainKernel::J5(SlotineLiKernel::new(model, &[1.0; 5])?),
            6 => ChainKernel::J6(SlotineLiKernel::new(model, &[1.0; 6])?),
            7 => ChainKernel::J7(SlotineLiKernel::new(model, &[1.0; 7])?),
            _ => return Ok(None),
        }))
    }

    /// [`SlotineLiKernel::torque_and_gradient`] on slices of the model's dof. Returns `None`
    /// (having written nothing) when a joint-space slice has another length, so that the caller
    /// reports the error of [`super::slotine_li_and_transpose_mul`].
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn torque_and_gradient(
        &self,
        q: &[f64],
        dq: &[f64],
        dq_r: &[f64],
        ddq_r: &[f64],
        params: &[f64],
        sigma: &[f64],
        tau: &mut [f64],
        grad: &mut [f64],
    ) -> Option<Result<()>> {
        self.dispatch(None, [q, dq, dq_r, ddq_r, sigma], params, tau, grad)
    }

    /// [`ChainKernel::torque_and_gradient`] with the joint rotations `rot` (body i in its
    /// parent at `q`, as [`SlotineLiKernel::torque_and_gradient_with_rotations`]); `None` as
    /// there on a slice (or a `rot`) of another length.
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub(crate) fn torque_and_gradient_with_rotations(
        &self,
        rot: &[super::Transform],
        q: &[f64],
        dq: &[f64],
        dq_r: &[f64],
        ddq_r: &[f64],
        params: &[f64],
        sigma: &[f64],
        tau: &mut [f64],
        grad: &mut [f64],
    ) -> Option<Result<()>> {
        self.dispatch(Some(rot), [q, dq, dq_r, ddq_r, sigma], params, tau, grad)
    }

    /// The dispatch on the number of joints of both methods above: `x = [q, q̇, q̇_r, q̈_r, σ]`,
    /// the kernel's own sin/cos when `rot` is `None`.
    #[inline]
    fn dispatch(
        &self,
        rot: Option<&[super::Transform]>,
        x: [&[f64]; 5],
        params: &[f64],
        tau: &mut [f64],
        grad: &mut [f64],
    ) -> Option<Result<()>> {
        fn run<const N: usize>(
            k: &SlotineLiKernel<N>,
            rot: Option<&[super::Transform]>,
            x: [&[f64]; 5],
            params: &[f64],
            tau: &mut [f64],
            grad: &mut [f64],
        ) -> Option<Result<()>> {
            let tau: &mut [f64; N] = tau.try_into().ok()?;
            let (q, dq, dq_r, ddq_r, sigma) =
                (arr(x[0])?, arr(x[1])?, arr(x[2])?, arr(x[3])?, arr(x[4])?);
            Some(match rot {
                None => k.torque_and_gradient(q, dq, dq_r, ddq_r, params, sigma, tau, grad),
                Some(rot) if rot.len() == N => k.torque_and_gradient_with_rotations(
                    rot, q, dq, dq_r, ddq_r, params, sigma, tau, grad,
                ),
                Some(_) => return None,
            })
        }
        match self {
            ChainKernel::J1(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J2(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J3(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J4(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J5(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J6(k) => run(k, rot, x, params, tau, grad),
            ChainKernel::J7(k) => run(k, rot, x, params, tau, grad),
        }
    }
}
