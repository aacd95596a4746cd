//! The dynamics algorithms. Every function here is allocation-free and panic-free: sizes and
//! finiteness of the inputs are checked first and reported as [`UvsError`].

// Index loops over the parallel per-body arrays of Model and Data read better than zipped iterators.
#![allow(clippy::needless_range_loop)]

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::spatial::{
    column, inertia_regressor, inertia_regressor_transpose_mul, set_column, RigidInertia, Sv,
    Transform,
};
use super::{Data, Model};
use crate::error::{check_finite, check_len};
use crate::{Result, UvsError};

/// Where the entries of a joint-space vector come from in one recursive pass.
#[derive(Clone, Copy)]
enum Src<'a> {
    Slice(&'a [f64]),
    Unit(usize),
    Zero,
}

impl Src<'_> {
    #[inline]
    fn at(&self, i: usize) -> f64 {
        match self {
            Src::Slice(s) => s.get(i).copied().unwrap_or(0.0),
            Src::Unit(k) => {
                if *k == i {
                    1.0
                } else {
                    0.0
                }
            }
            Src::Zero => 0.0,
        }
    }
}

fn check_data(model: &Model, data: &Data) -> Result<()> {
    if data.n != model.n || data.xrel.len() != model.n || data.mass.len() != model.n * model.n {
        return Err(UvsError::Domain {
            arg: "data",
            reason: "the workspace was built for another model",
        });
    }
    Ok(())
}

fn check_vec(arg: &'static str, v: &[f64], n: usize) -> Result<()> {
    check_len(arg, n, v.len())?;
    check_finite(arg, v)
}

fn check_out(arg: &'static str, v: &[f64], n: usize) -> Result<()> {
    check_len(arg, n, v.len())
}

#[inline]
fn motion_subspace(model: &Model, i: usize) -> Sv {
    Sv::new(
        model.axes.get(i).copied().unwrap_or_else(Vector3::zeros),
        Vector3::zeros(),
    )
}

#[inline]
fn params_of(model: &Model, params: Option<&[f64]>, i: usize) -> RigidInertia {
    if let Some(p) = params {
        if let Some(chunk) = p
            .get(10 * i..10 * i + 10)
            .and_then(|s| <&[f64; 10]>::try_from(s).ok())
        {
            return RigidInertia::from_params(chunk);
        }
    }
    model.inertias.get(i).copied().unwrap_or(RigidInertia::ZERO)
}

/// `Some(a_z)` when the joint axis `a` is exactly `±z` of its joint frame (`a = [0, 0, ±1]`,
/// every joint of the Gen3's URDF), for [`z_joint_rotation`]; `None` otherwise.
#[inline]
pub(crate) fn z_axis(a: &Vector3<f64>) -> Option<f64> {
    (a.x == 0.0 && a.y == 0.0 && a.z.abs() == 1.0).then_some(a.z)
}

/// Body i's rotation in its parent, `R_t Rot(a_z z, q)`, for an axis `±z` (`a_z = ±1`): the
/// general `R_t (I + s K + (1 − c) K²)` of [`super::spatial::axis_rotation`] with its zero
/// products left out. With `K = [a_z z]×`, `I + s K + (1 − c) K²` is `[[c', −a_z s, 0],
/// [a_z s, c', 0], [0, 0, 1]]` where `c' = 1 − (1 − c)` is the diagonal as Rodrigues' formula
/// rounds it, so the columns of the product are `c' r₀ + a_z s r₁`, `c' r₁ − a_z s r₀` and `r₂`
/// (`r_j` the columns of `R_t`): the same values as the general path, up to the sign of a zero
/// (tests: `z_axis_kinematics_equal_the_general_path`).
#[inline]
pub(crate) fn z_joint_rotation(rt: &Matrix3<f64>, az: f64, q: f64) -> Matrix3<f64> {
    let (s, c) = crate::sincos::sin_cos(q);
    let cd = 1.0 - (1.0 - c);
    let s = az * s;
    let mut r = Matrix3::zeros();
    for a in 0..3 {
        let (r0, r1) = (rt[(a, 0)], rt[(a, 1)]);
        r[(a, 0)] = r0 * cd + r1 * s;
        r[(a, 1)] = r1 * cd - r0 * s;
        r[(a, 2)] = rt[(a, 2)];
    }
    r
}

/// Joint transforms and base-frame poses of every body at q (q already validated). Skipped when
/// `data` already holds them for this model and exactly this q (same bits): a controller period
/// that needs the feature-point Jacobians and the Slotine–Li products computes them once.
fn kinematics(model: &Model, data: &mut Data, q: &[f64]) {
    if data.kin_id == model.kin_id && data.kin_q.len() == q.len() {
        let mut same = true;
        for i in 0..q.len() {
            if data.kin_q[i].to_bits() != q[i].to_bits() {
                same = false;
                break;
            }
        }
        if same {
            return;
        }
    }
    data.kin_id = 0;
    for i in 0..model.n {
        let xt = &model.x_tree[i];
        let a = &model.axes[i];
        let r = match z_axis(a) {
            Some(az) => z_joint_rotation(&xt.r, az, q[i]),
            None => xt.r * super::spatial::axis_rotation(a, q[i]),
        };
        let x = Transform { r, p: xt.p };
        data.xrel[i] = x;
        data.xworld[i] = if i == 0 {
            x
        } else {
            data.xworld[i - 1].compose(&x)
        };
    }
    if data.kin_q.len() == q.len() {
        data.kin_q.copy_from_slice(q);
        data.kin_id = model.kin_id;
    }
}

/// The workspace's joint transforms (body i in its parent) if it holds the kinematics of
/// `model` at exactly `q` (bit for bit, as [`kinematics`] reuses them), else `None`.
pub(crate) fn cached_joint_transforms<'a>(
    model: &Model,
    data: &'a Data,
    q: &[f64],
) -> Option<&'a [Transform]> {
    if data.kin_id != model.kin_id || data.kin_q.len() != q.len() || data.xrel.len() != model.n {
        return None;
    }
    for i in 0..q.len() {
        if data.kin_q[i].to_bits() != q[i].to_bits() {
            return None;
        }
    }
    Some(&data.xrel)
}

/// Forward pass of the Slotine–Li recursion: actual velocities v, reference velocities v_r and
/// reference accelerations a_r of every body (base acceleration −g when `with_gravity`).
fn forward_pass(
    model: &Model,
    data: &mut Data,
    dq: Src,
    dq_r: Src,
    ddq_r: Src,
    with_gravity: bool,
) {
    let g = if with_gravity {
        model.gravity
    } else {
        Vector3::zeros()
    };
    for i in 0..model.n {
        let x = data.xrel[i];
        let s = motion_subspace(model, i);
        let (vp, vrp, arp) = if i == 0 {
            (Sv::ZERO, Sv::ZERO, Sv::new(Vector3::zeros(), -g))
        } else {
            (data.v[i - 1], data.vr[i - 1], data.ar[i - 1])
        };
        let vj = s.scale(dq.at(i));
        let v = x.motion_to_child(&vp).add(&vj);
        let vr = x.motion_to_child(&vrp).add(&s.scale(dq_r.at(i)));
        let ar = x
            .motion_to_child(&arp)
            .add(&s.scale(ddq_r.at(i)))
            .add(&vr.cross_motion(&vj));
        data.v[i] = v;
        data.vr[i] = vr;
        data.ar[i] = ar;
    }
}

/// The body force of the Slotine–Li recursion,
/// `f = I·(a_r + ½ v×v_r) + ½ (v ×* I·v_r + v_r ×* I·v)`, i.e. `I·a_r + B(v)·v_r` with the
/// skew-symmetric `B(v) = ½ (v×*·I + I·v× + (I·v)×̄*)` that makes C Christoffel-consistent.
#[inline]
fn body_force(inertia: &RigidInertia, v: &Sv, vr: &Sv, ar: &Sv) -> Sv {
    let a = ar.add(&v.cross_motion(vr).scale(0.5));
    let f = inertia.mul(&a);
    let g1 = v.cross_force(&inertia.mul(vr));
    let g2 = vr.cross_force(&inertia.mul(v));
    f.add(&g1.add(&g2).scale(0.5))
}

/// The 6×10 body regressor `K` with `body_force(I(π), v, v_r, a_r) = K·π`.
#[inline]
fn body_regressor(v: &Sv, vr: &Sv, ar: &Sv) -> SMatrix<f64, 6, 10> {
    let a = ar.add(&v.cross_motion(vr).scale(0.5));
    let mut k = inertia_regressor(&a);
    let av = inertia_regressor(v);
    let avr = inertia_regressor(vr);
    for c in 0..10 {
        let g = v
            .cross_force(&column(&avr, c))
            .add(&vr.cross_force(&column(&av, c)))
            .scale(0.5);
        let kc = column(&k, c).add(&g);
        set_column(&mut k, c, &kc);
    }
    k
}

/// `K(v, v_r, a_r)ᵀ·w` of [`body_regressor`] without forming K:
/// `A(a_r + ½ v×v_r)ᵀ w − ½ (A(v_r)ᵀ (v×w) + A(v)ᵀ (v_r×w))`, using `(u×*)ᵀ = −u×`.
#[inline]
fn body_regressor_transpose_mul(v: &Sv, vr: &Sv, ar: &Sv, w: &Sv) -> [f64; 10] {
    let a = ar.add(&v.cross_motion(vr).scale(0.5));
    let mut out = inertia_regressor_transpose_mul(&a, w);
    let p = inertia_regressor_transpose_mul(vr, &v.cross_motion(w));
    let r = inertia_regressor_transpose_mul(v, &vr.cross_motion(w));
    for k in 0..10 {
        out[k] -= 0.5 * (p[k] + r[k]);
    }
    out
}

/// Backward pass: joint torques `τ_i = S_iᵀ f_i` with `f_{i−1} += X*ᵀ f_i`.
fn backward_pass(model: &Model, data: &mut Data, params: Option<&[f64]>, tau: &mut [f64]) {
    for i in 0..model.n {
        let ine = params_of(model, params, i);
        data.f[i] = body_force(&ine, &data.v[i], &data.vr[i], &data.ar[i]);
    }
    for i in (0..model.n).rev() {
        let s = motion_subspace(model, i);
        tau[i] = s.dot(&data.f[i]);
        if i > 0 {
            let fp = data.xrel[i].force_to_parent(&data.f[i]);
            data.f[i - 1] = data.f[i - 1].add(&fp);
        }
    }
}

fn check_params(model: &Model, params: Option<&[f64]>) -> Result<()> {
    if let Some(p) = params {
        check_vec("params", p, 10 * model.n)?;
    }
    Ok(())
}

/// Base-frame pose of every moving body at q (kept in `data`); returns nothing else.
pub fn forward_kinematics(model: &Model, data: &mut Data, q: &[f64]) -> Result<()> {
    check_data(model, data)?;
    check_vec("q", q, model.n)?;
    kinematics(model, data, q);
    Ok(())
}

/// Base-frame pose of link `link` (an index from [`Model::link_index`]) at q.
pub fn link_pose(model: &Model, data: &mut Data, q: &[f64], link: usize) -> Result<Transform> {
    forward_kinematics(model, data, q)?;
    let lf = model.links.get(link).ok_or(UvsError::Domain {
        arg: "link",
        reason: "link index out of range",
    })?;
    Ok(match lf.body {
        Some(b) => data.xworld[b].compose(&lf.offset),
        None => lf.offset,
    })
}

/// Base-frame poses of every link of the model at q, in the order of [`Model::links`]
/// (`out.len()` must equal `model.links().len()`).
pub fn link_poses(model: &Model, data: &mut Data, q: &[f64], out: &mut [Transform]) -> Result<()> {
    check_len("out", model.links.len(), out.len())?;
    forward_kinematics(model, data, q)?;
    for (o, lf) in out.iter_mut().zip(&model.links) {
        *o = match lf.body {
            Some(b) => data.xworld[b].compose(&lf.offset),
            None => lf.offset,
        };
    }
    Ok(())
}

/// The 3×n point Jacobian (base frame, row-major into `j_out`) of the point `point` given in
/// the frame of link `link`: `ṗ = J(q)·q̇`.
pub fn point_jacobian(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    link: usize,
    point: &[f64; 3],
    j_out: &mut [f64],
) -> Result<()> {
    check_out("j_out", j_out, 3 * model.n)?;
    check_finite("point", point)?;
    let pose = link_pose(model, data, q, link)?;
    let pw = pose.apply_point(&Vector3::new(point[0], point[1], point[2]));
    let last = model.links.get(link).and_then(|l| l.body);
    let n = model.n;
    for j in 0..n {
        let col = match last {
            Some(b) if j <= b => {
                let xw = &data.xworld[j];
                (xw.r * model.axes[j]).cross(&(pw - xw.p))
            }
            _ => Vector3::zeros(),
        };
        for r in 0..3 {
            j_out[r * n + j] = col[r];
        }
    }
    Ok(())
}

/// Base-frame positions `x_i` and 3×n point Jacobians `J_i` (`ẋ_i = J_i q̇`, written into the
/// first n columns of each `j_out[i]`, the other `C − n` columns zeroed) of the points
/// `points[i]` given in the frame of link `link`, from one kinematic pass: the same values as
/// [`link_pose`] + [`point_jacobian`] per point (bit for bit), with each joint's base-frame axis
/// computed once for all points.
pub fn link_points_jacobians<const C: usize>(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    link: usize,
    points: &[[f64; 3]],
    x_out: &mut [Vector3<f64>],
    j_out: &mut [SMatrix<f64, 3, C>],
) -> Result<()> {
    let n = model.n;
    check_len("x_out", points.len(), x_out.len())?;
    check_len("j_out", points.len(), j_out.len())?;
    if C < n {
        return Err(UvsError::Domain {
            arg: "j_out",
            reason: "fewer Jacobian columns than joints",
        });
    }
    for p in points {
        check_finite("point", p)?;
    }
    let pose = link_pose(model, data, q, link)?;
    let last = model.links.get(link).and_then(|l| l.body);
    let mut axes = [Vector3::zeros(); C];
    for j in 0..n {
        if matches!(last, Some(b) if j <= b) {
            axes[j] = data.xworld[j].r * model.axes[j];
        }
    }
    for ((p, x), jac) in points.iter().zip(x_out.iter_mut()).zip(j_out.iter_mut()) {
        let pw = pose.apply_point(&Vector3::new(p[0], p[1], p[2]));
        *x = pw;
        jac.as_mut_slice().fill(0.0);
        for j in 0..n {
            if matches!(last, Some(b) if j <= b) {
                let col = axes[j].cross(&(pw - data.xworld[j].p));
                jac.set_column(j, &col);
            }
        }
    }
    Ok(())
}

/// Inverse dynamics by the recursive Newton–Euler algorithm: `τ = M(q)q̈ + C(q,q̇)q̇ + g(q)`.
pub fn rnea(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    ddq: &[f64],
    tau: &mut [f64],
) -> Result<()> {
    check_data(model, data)?;
    let n = model.n;
    check_vec("q", q, n)?;
    check_vec("dq", dq, n)?;
    check_vec("ddq", ddq, n)?;
    check_out("tau", tau, n)?;
    kinematics(model, data, q);
    forward_pass(
        model,
        data,
        Src::Slice(dq),
        Src::Slice(dq),
        Src::Slice(ddq),
        true,
    );
    backward_pass(model, data, None, tau);
    Ok(())
}

/// The Slotine–Li torque `τ = M(q)·q̈_r + C(q, q̇)·q̇_r + g(q)` in one recursive pass (without
/// forming Y), for the parameters `params` (10 per body, see [`super::inertial`]) or the model's
/// own when `None`. This is `Y(q, q̇, q̇_r, q̈_r)·π` of Leite–Lizarralde Table 1 (`Y_d`) and
/// Wang & Liu eqs. (10), (33)–(34) (`F`), with the Christoffel-consistent C of
/// [`coriolis_matrix`].
#[allow(clippy::too_many_arguments)]
pub fn slotine_li(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dq_r: &[f64],
    ddq_r: &[f64],
    params: Option<&[f64]>,
    tau: &mut [f64],
) -> Result<()> {
    let n = model.n;
    check_params(model, params)?;
    check_out("tau", tau, n)?;
    reference_pass(model, data, q, dq, dq_r, ddq_r)?;
    backward_pass(model, data, params, tau);
    Ok(())
}

/// Joint-space mass matrix M(q) by the composite-rigid-body algorithm (n×n row-major).
pub fn mass_matrix(model: &Model, data: &mut Data, q: &[f64], m_out: &mut [f64]) -> Result<()> {
    check_data(model, data)?;
    check_vec("q", q, model.n)?;
    check_out("m_out", m_out, model.n * model.n)?;
    kinematics(model, data, q);
    crba(model, data);
    m_out.copy_from_slice(&data.mass);
    Ok(())
}

/// CRBA on the kinematics already in `data`, into `data.mass`, in base coordinates: with `J_k`
/// the base-frame motion axis of joint k and `I^c_m` the composite inertia of body m and its
/// descendants (base frame), `M_lm = J_lᵀ I^c_m J_m` for `l ≤ m` (one backward pass of
/// inertia sums and n(n+1)/2 six-dimensional dot products).
fn crba(model: &Model, data: &mut Data) {
    let n = model.n;
    world_axes(model, data);
    for i in 0..n {
        data.cor[i].iw = model.inertias[i].to_parent(&data.xworld[i]);
    }
    for i in (1..n).rev() {
        let child = data.cor[i].iw;
        data.cor[i - 1].iw = data.cor[i - 1].iw.add(&child);
    }
    for m in 0..n {
        let f = data.cor[m].iw.mul(&data.cor[m].j);
        for l in 0..=m {
            let v = data.cor[l].j.dot(&f);
            data.mass[l * n + m] = v;
            data.mass[m * n + l] = v;
        }
    }
}

/// The base-frame motion axis `J_k = [a; p × a]` of every joint (into `data.cor[k].j`), from the
/// poses in `data.xworld`.
fn world_axes(model: &Model, data: &mut Data) {
    for i in 0..model.n {
        let x = &data.xworld[i];
        let a = x.r * model.axes[i];
        data.cor[i].j = Sv::new(a, x.p.cross(&a));
    }
}

/// The Christoffel-consistent Coriolis matrix C(q, q̇) (n×n row-major):
/// `C_ij = Σ_k Γ_ijk q̇_k` with `Γ_ijk = ½(∂M_ij/∂q_k + ∂M_ik/∂q_j − ∂M_jk/∂q_i)`, so that
/// `Ṁ − 2C` is skew-symmetric and `C(q, x)·y = C(q, y)·x`: the C of the Slotine–Li torque
/// ([`slotine_li`] with `q̈_r = 0`, no gravity, is `C·q̇_r`).
///
/// Computed in O(n²) by one forward and one backward pass in base coordinates
/// ([`coriolis_matrix_by_columns`] is the n-pass reference it is tested against). With `J_k` the
/// base-frame motion axis of joint k, `v_k` the spatial velocity of body k, `J̇_k = v_{k−1}×J_k`,
/// and per body `A_i = ½(v_i×*I_i − I_i v_i× + (I_i v_i)×̄*)` (the Slotine–Li body term `B_i`
/// minus `I_i v_i×`), the composite sums `A^c_m`, `I^c_m` over the subtree of body m give
/// `C_lk = J_lᵀ (A^c_m J_k + I^c_m J̇_k)`, `m = max(l, k)` (docs/theory.md, "Coriolis matrix").
pub fn coriolis_matrix(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    c_out: &mut [f64],
) -> Result<()> {
    check_data(model, data)?;
    let n = model.n;
    check_vec("q", q, n)?;
    check_vec("dq", dq, n)?;
    check_out("c_out", c_out, n * n)?;
    kinematics(model, data, q);
    world_axes(model, data);
    let mut v_prev = Sv::ZERO;
    for i in 0..n {
        let x = &data.xworld[i];
        let j = data.cor[i].j;
        let v = v_prev.add(&j.scale(dq[i]));
        let iw = model.inertias[i].to_parent(x);
        let b = &mut data.cor[i];
        b.dj = v_prev.cross_motion(&j);
        b.set_body(&iw, &v);
        b.iw = iw;
        v_prev = v;
    }
    for i in (1..n).rev() {
        let (lo, hi) = data.cor.split_at_mut(i);
        lo[i - 1].accumulate(&hi[0]);
    }
    for m in 0..n {
        let b = &data.cor[m];
        // Column m above the diagonal (l <= m): J_l · (A^c_m J_m + I^c_m J̇_m).
        let f = b.apply(&b.j).add(&b.iw.mul(&b.dj));
        for l in 0..=m {
            c_out[l * n + m] = data.cor[l].j.dot(&f);
        }
        // Row m left of the diagonal (k < m): (A^c_mᵀ J_m)·J_k + (I^c_m J_m)·J̇_k.
        let g = b.apply_transpose(&b.j);
        let h = b.iw.mul(&b.j);
        for k in 0..m {
            let ck = &data.cor[k];
            c_out[m * n + k] = g.dot(&ck.j) + h.dot(&ck.dj);
        }
    }
    Ok(())
}

/// [`coriolis_matrix`] column by column: column k is the Slotine–Li torque with `q̇_r = e_k`,
/// `q̈_r = 0` and no gravity (n recursive passes). The reference the O(n²) algorithm is tested
/// against.
pub fn coriolis_matrix_by_columns(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    c_out: &mut [f64],
) -> Result<()> {
    check_data(model, data)?;
    let n = model.n;
    check_vec("q", q, n)?;
    check_vec("dq", dq, n)?;
    check_out("c_out", c_out, n * n)?;
    kinematics(model, data, q);
    let mut col = std::mem::take(&mut data.tmp);
    for k in 0..n {
        forward_pass(model, data, Src::Slice(dq), Src::Unit(k), Src::Zero, false);
        backward_pass(model, data, None, &mut col);
        for i in 0..n {
            c_out[i * n + k] = col[i];
        }
    }
    data.tmp = col;
    Ok(())
}

/// Validates the state and references of a Slotine–Li evaluation and runs the kinematic and
/// forward passes shared by [`slotine_li`], [`regressor`], [`regressor_transpose_mul`] and
/// [`slotine_li_and_transpose_mul`].
fn reference_pass(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dq_r: &[f64],
    ddq_r: &[f64],
) -> Result<()> {
    check_data(model, data)?;
    let n = model.n;
    check_vec("q", q, n)?;
    check_vec("dq", dq, n)?;
    check_vec("dq_r", dq_r, n)?;
    check_vec("ddq_r", ddq_r, n)?;
    kinematics(model, data, q);
    forward_pass(
        model,
        data,
        Src::Slice(dq),
        Src::Slice(dq_r),
        Src::Slice(ddq_r),
        true,
    );
    Ok(())
}

/// Gravity torque g(q).
pub fn gravity(model: &Model, data: &mut Data, q: &[f64], g_out: &mut [f64]) -> Result<()> {
    check_data(model, data)?;
    check_vec("q", q, model.n)?;
    check_out("g_out", g_out, model.n)?;
    kinematics(model, data, q);
    // One backward pass over composite masses and first moments in base coordinates:
    // τ_i = −a_i · ((h^c_i − m^c_i p_i) × g), with a_i, p_i the joint's axis and origin, m^c_i
    // and h^c_i = Σ m_j c_j the mass and first moment of the bodies it carries (∂V/∂q_i for
    // V = −Σ m_j gᵀc_j; checked against RNEA and ∂V/∂q in the tests).
    let g = model.gravity;
    let mut mc = 0.0;
    let mut hc = Vector3::zeros();
    for i in (0..model.n).rev() {
        let x = &data.xworld[i];
        let ine = &model.inertias[i];
        mc += ine.m;
        hc += x.r * ine.h + x.p * ine.m;
        let a = x.r * model.axes[i];
        g_out[i] = -a.dot(&(hc - x.p * mc).cross(&g));
    }
    Ok(())
}

/// The Slotine–Li regressor `Y(q, q̇, q̇_r, q̈_r)` (n × 10n, row-major into `y_out`) with
/// `Y·π = M(q)·q̈_r + C(q, q̇)·q̇_r + g(q)` for every parameter vector π (10 per moving body, body
/// b in columns 10b..10b+10, order of [`super::inertial`]). Leite–Lizarralde Table 1 `Y_d`;
/// Wang & Liu eqs. (10), (33)–(34) `F`. Upper block-triangular: τ_j depends only on bodies ≥ j.
pub fn regressor(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dq_r: &[f64],
    ddq_r: &[f64],
    y_out: &mut [f64],
) -> Result<()> {
    let n = model.n;
    let cols = 10 * n;
    check_out("y_out", y_out, n * cols)?;
    reference_pass(model, data, q, dq, dq_r, ddq_r)?;
    world_axes(model, data);
    y_out.fill(0.0);
    // Block (j, i), j ≤ i: S_jᵀ (ⁱX*₀ K_i) = (ᵢX₀ S_j)ᵀ K_i — the pairing of a motion and a
    // force is invariant, so either the 10 columns of body i's regressor K_i go to base
    // coordinates (10 force transforms) or the i + 1 joint axes S_j (base coordinates) come to
    // body i's (i + 1 motion transforms): the cheaper one, i.e. the axes while i + 1 < 10.
    for i in 0..n {
        let mut k = body_regressor(&data.v[i], &data.vr[i], &data.ar[i]);
        let x = &data.xworld[i];
        let axes_to_body = regressor_axes_to_body(i);
        if !axes_to_body {
            for c in 0..10 {
                let fc = x.force_to_parent(&column(&k, c));
                set_column(&mut k, c, &fc);
            }
        }
        for j in 0..=i {
            let jj = if axes_to_body {
                x.motion_to_child(&data.cor[j].j)
            } else {
                data.cor[j].j
            };
            let row = &mut y_out[j * cols + 10 * i..j * cols + 10 * i + 10];
            block_row(&jj, &k, row);
        }
    }
    Ok(())
}

/// Whether [`regressor`] brings the joint axes to body `i`'s coordinates (`i + 1` motion
/// transforms) rather than the body's 10 regressor columns to base coordinates: a cost choice
/// only — both give the same block up to rounding (the test models have up to 12 joints, so
/// both branches run), hence its mutants are equivalent (docs/testing.md).
#[inline]
fn regressor_axes_to_body(i: usize) -> bool {
    i + 1 < 10
}

/// `row[c] = s · k_c` for the 10 columns `k_c` of a body regressor (a motion vector paired
/// with forces given in the same coordinates).
#[inline]
fn block_row(s: &Sv, k: &SMatrix<f64, 6, 10>, row: &mut [f64]) {
    for (c, r) in row.iter_mut().enumerate() {
        *r = s.a.x * k[(0, c)]
            + s.a.y * k[(1, c)]
            + s.a.z * k[(2, c)]
            + s.l.x * k[(3, c)]
            + s.l.y * k[(4, c)]
            + s.l.z * k[(5, c)];
    }
}

/// `Y(q, q̇, q̇_r, q̈_r)ᵀ·σ` (length 10n) without forming Y, for adaptation laws such as
/// `π̂̇ = −Γ Yᵀ s`: block b is `K_bᵀ·w_b` with `w_b = Σ_{j≤b} ᵇX_j S_j σ_j` propagated outward.
#[allow(clippy::too_many_arguments)]
pub fn regressor_transpose_mul(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dq_r: &[f64],
    ddq_r: &[f64],
    sigma: &[f64],
    out: &mut [f64],
) -> Result<()> {
    let n = model.n;
    check_vec("sigma", sigma, n)?;
    check_out("out", out, 10 * n)?;
    reference_pass(model, data, q, dq, dq_r, ddq_r)?;
    transpose_mul_tail(model, data, sigma, out);
    Ok(())
}

/// `Yᵀσ` from the forward quantities already in `data` (after `forward_pass`).
fn transpose_mul_tail(model: &Model, data: &Data, sigma: &[f64], out: &mut [f64]) {
    let mut w = Sv::ZERO;
    for i in 0..model.n {
        w = data.xrel[i]
            .motion_to_child(&w)
            .add(&motion_subspace(model, i).scale(sigma[i]));
        let kt = body_regressor_transpose_mul(&data.v[i], &data.vr[i], &data.ar[i], &w);
        out[10 * i..10 * i + 10].copy_from_slice(&kt);
    }
}

/// The two products an adaptive Slotine–Li law needs, from one kinematic and one forward pass:
/// `τ = Y(q, q̇, q̇_r, q̈_r) π` (as [`slotine_li`]) and `Yᵀσ` (as [`regressor_transpose_mul`]).
#[allow(clippy::too_many_arguments)]
pub fn slotine_li_and_transpose_mul(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    dq_r: &[f64],
    ddq_r: &[f64],
    params: Option<&[f64]>,
    sigma: &[f64],
    tau: &mut [f64],
    out: &mut [f64],
) -> Result<()> {
    let n = model.n;
    check_vec("sigma", sigma, n)?;
    check_params(model, params)?;
    check_out("tau", tau, n)?;
    check_out("out", out, 10 * n)?;
    reference_pass(model, data, q, dq, dq_r, ddq_r)?;
    backward_pass(model, data, params, tau);
    transpose_mul_tail(model, data, sigma, out);
    Ok(())
}

/// Forward dynamics `q̈ = M(q)⁻¹ (τ − C(q,q̇)q̇ − g(q))` by CRBA and an in-place Cholesky
/// factorisation (for a Rust-side plant).
pub fn forward_dynamics(
    model: &Model,
    data: &mut Data,
    q: &[f64],
    dq: &[f64],
    tau: &[f64],
    ddq_out: &mut [f64],
) -> Result<()> {
    check_data(model, data)?;
    let n = model.n;
    check_vec("q", q, n)?;
    check_vec("dq", dq, n)?;
    check_vec("tau", tau, n)?;
    check_out("ddq_out", ddq_out, n)?;
    kinematics(model, data, q);
    forward_pass(model, data, Src::Slice(dq), Src::Slice(dq), Src::Zero, true);
    let mut bias = std::mem::take(&mut data.tmp);
    backward_pass(model, data, None, &mut bias);
    for i in 0..n {
        ddq_out[i] = tau[i] - bias[i];
    }
    data.tmp = bias;
    crba(model, data);
    data.chol.copy_from_slice(&data.mass);
    cholesky_in_place(&mut data.chol, n)?;
    cholesky_solve(&data.chol, n, ddq_out);
    Ok(())
}

/// Solves `M(q) x = b` in place (`b` becomes x) with the mass matrix factorised by the last
/// [`forward_dynamics`] call on `data` (allocation-free; for constraint impulses of a plant).
pub fn solve_last_mass(model: &Model, data: &Data, b: &mut [f64]) -> Result<()> {
    check_data(model, data)?;
    check_out("b", b, model.n)?;
    cholesky_solve(&data.chol, model.n, b);
    Ok(())
}

/// Lower Cholesky factor of an n×n row-major SPD matrix, in place (upper part left as is).
fn cholesky_in_place(a: &mut [f64], n: usize) -> Result<()> {
    for j in 0..n {
        let mut d = a[j * n + j];
        for k in 0..j {
            d -= a[j * n + k] * a[j * n + k];
        }
        if !d.is_finite() || d <= 0.0 {
            return Err(UvsError::Singular {
                what: "mass matrix is not positive definite",
            });
        }
        let d = d.sqrt();
        a[j * n + j] = d;
        for i in j + 1..n {
            let mut s = a[i * n + j];
            for k in 0..j {
                s -= a[i * n + k] * a[j * n + k];
            }
            a[i * n + j] = s / d;
        }
    }
    Ok(())
}

/// Solves `L Lᵀ x = b` in place (`b` becomes x) with the factor of [`cholesky_in_place`].
fn cholesky_solve(l: &[f64], n: usize, b: &mut [f64]) {
    for i in 0..n {
        let mut s = b[i];
        for k in 0..i {
            s -= l[i * n + k] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
    for i in (0..n).rev() {
        let mut s = b[i];
        for k in i + 1..n {
            s -= l[k * n + i] * b[k];
        }
        b[i] = s / l[i * n + i];
    }
}
