//! Rigid-body dynamics of a serial chain built from a URDF.
//!
//! * [`Model`] — immutable: the chain from a base link to a tip link, with a chosen set of active
//!   (revolute) joints; every other joint of the chain, and every joint branching off it, is
//!   locked at a given value, and the links it carries merge into the composite body of the
//!   nearest active joint. One moving body per active joint, its frame the joint's child frame.
//! * [`Data`] — the preallocated workspace; every algorithm takes `(&Model, &mut Data, …)` and
//!   allocates nothing.
//! * Algorithms (all allocation-free, all returning [`crate::Result`]):
//!   [`forward_kinematics`], [`link_pose`], [`link_poses`], [`point_jacobian`], [`rnea`], [`mass_matrix`],
//!   [`coriolis_matrix`], [`gravity`], [`slotine_li`], [`regressor`],
//!   [`regressor_transpose_mul`], [`forward_dynamics`]; [`SlotineLiKernel`] — the two products
//!   of an adaptive Slotine–Li law for a fixed number of joints, on stack arrays.
//! * [`inertial`] — the 10 inertial parameters per body ↔ (mass, centre of mass, inertia), and the
//!   physical-consistency test.
//!
//! Conventions: joint vectors are in chain order of the active joints; matrices are written
//! row-major into caller slices; the parameter vector π stacks 10 numbers per moving body,
//! `[m, m·c_x, m·c_y, m·c_z, I_xx, I_xy, I_xz, I_yy, I_yz, I_zz]` about the body frame origin
//! (see [`inertial`]). The Slotine–Li identity
//! `Y(q, q̇, q̇_r, q̈_r)·π = M(q)·q̈_r + C(q, q̇)·q̇_r + g(q)` holds with the Christoffel-consistent C
//! (`Ṁ − 2C` skew-symmetric), as the adaptive laws of Leite–Lizarralde (Table 1, `Y_d`) and
//! Wang & Liu (eqs. 10, 33, 34, `F`) require.

mod algorithms;
mod fused;
pub mod inertial;
pub mod spatial;
#[cfg(test)]
mod tests;
mod urdf;
pub use urdf::UrdfOptions;

pub(crate) use algorithms::cached_joint_transforms;
pub use algorithms::{
    coriolis_matrix, coriolis_matrix_by_columns, forward_dynamics, forward_kinematics, gravity,
    link_points_jacobians, link_pose, link_poses, mass_matrix, point_jacobian, regressor,
    regressor_transpose_mul, rnea, slotine_li, slotine_li_and_transpose_mul, solve_last_mass,
};
#[cfg(test)]
use algorithms::{z_axis, z_joint_rotation};
pub use fused::{ChainKernel, SlotineLiKernel};
pub use inertial::{is_physically_consistent, pseudo_inertia, Inertial};
pub use spatial::{RigidInertia, Sv, Transform};

use nalgebra::Vector3;

use crate::{Result, UvsError};

/// Limits of an active joint as read from the URDF (`±∞` for a continuous joint's position).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    pub lower: f64,
    pub upper: f64,
    pub effort: f64,
    pub velocity: f64,
}

/// A link of the model: the moving body it belongs to (`None`: fixed to the base) and its pose
/// in that body's frame (or in the base frame).
#[derive(Clone, Debug, PartialEq)]
pub struct LinkFrame {
    pub name: String,
    pub body: Option<usize>,
    pub offset: Transform,
}

/// The immutable dynamic model of a serial chain (see the module documentation).
#[derive(Clone, Debug)]
pub struct Model {
    pub(crate) n: usize,
    pub(crate) base_link: String,
    pub(crate) tip_link: String,
    pub(crate) joint_names: Vec<String>,
    pub(crate) locked: Vec<(String, f64)>,
    pub(crate) axes: Vec<Vector3<f64>>,
    /// Pose of joint frame i (zero angle) in the frame of body i − 1 (body 0: the base).
    pub(crate) x_tree: Vec<Transform>,
    pub(crate) inertias: Vec<RigidInertia>,
    pub(crate) params: Vec<f64>,
    pub(crate) links: Vec<LinkFrame>,
    pub(crate) limits: Vec<JointLimits>,
    pub(crate) gravity: Vector3<f64>,
    /// Identity of the kinematic structure (`axes`, `x_tree`): unique per constructed model,
    /// shared by its clones, so that a [`Data`] can tell whether the joint transforms it holds
    /// were computed for this model.
    pub(crate) kin_id: u64,
}

/// A fresh [`Model::kin_id`].
pub(crate) fn next_kin_id() -> u64 {
    use std::sync::atomic::{AtomicU64, Ordering};
    static NEXT: AtomicU64 = AtomicU64::new(1);
    NEXT.fetch_add(1, Ordering::Relaxed)
}

impl Model {
    /// Number of active joints (degrees of freedom).
    pub fn dof(&self) -> usize {
        self.n
    }

    /// Number of moving bodies (one per active joint).
    pub fn n_bodies(&self) -> usize {
        self.n
    }

    /// The inertial parameters π of the model read from the URDF: 10 per moving body (composite
    /// of the body's link and every link rigidly attached to it), in the order of [`inertial`].
    pub fn parameters(&self) -> &[f64] {
        &self.params
    }

    /// Names of the active joints, in chain order (the order of q).
    pub fn joint_names(&self) -> &[String] {
        &self.joint_names
    }

    /// The locked joints and their values.
    pub fn locked_joints(&self) -> &[(String, f64)] {
        &self.locked
    }

    /// Limits of the active joints (URDF `limit` elements).
    pub fn joint_limits(&self) -> &[JointLimits] {
        &self.limits
    }

    /// Every link of the model (the base's subtree that the chain carries).
    pub fn links(&self) -> &[LinkFrame] {
        &self.links
    }

    pub fn base_link(&self) -> &str {
        &self.base_link
    }

    pub fn tip_link(&self) -> &str {
        &self.tip_link
    }

    /// Joint axis (unit) of active joint i in its body frame.
    pub fn joint_axis(&self, i: usize) -> Option<Vector3<f64>> {
        self.axes.get(i).copied()
    }

    /// Index of a link by name (no allocation).
    pub fn link_index(&self, name: &str) -> Result<usize> {
        self.links
            .iter()
            .position(|l| l.name == name)
            .ok_or(UvsError::Domain {
                arg: "link",
                reason: "no link of that name in the model",
            })
    }

    /// Gravity acceleration in the base frame (default `(0, 0, −9.81)` m/s²).
    pub fn gravity_vector(&self) -> Vector3<f64> {
        self.gravity
    }

    /// The same kinematics with other inertial parameters (10 per moving body, see [`inertial`]),
    /// e.g. an estimate for a simulated plant. Fails on a wrong length or non-finite values.
    pub fn with_parameters(mut self, params: &[f64]) -> Result<Model> {
        crate::error::check_len("params", 10 * self.n, params.len())?;
        crate::error::check_finite("params", params)?;
        for (i, chunk) in params.chunks_exact(10).enumerate() {
            let mut p = [0.0; 10];
            p.copy_from_slice(chunk);
            self.inertias[i] = RigidInertia::from_params(&p);
        }
        self.params = params.to_vec();
        Ok(self)
    }

    /// The same model with another gravity vector (base frame, m/s²).
    pub fn with_gravity(mut self, g: [f64; 3]) -> Result<Model> {
        crate::error::check_finite("gravity", &g)?;
        self.gravity = Vector3::new(g[0], g[1], g[2]);
        Ok(self)
    }
}

/// The preallocated workspace of the algorithms, sized for one [`Model`].
#[derive(Clone, Debug)]
pub struct Data {
    pub(crate) n: usize,
    /// Pose of body i in body i − 1 (body 0: in the base).
    pub(crate) xrel: Vec<Transform>,
    /// Pose of body i in the base.
    pub(crate) xworld: Vec<Transform>,
    pub(crate) v: Vec<Sv>,
    pub(crate) vr: Vec<Sv>,
    pub(crate) ar: Vec<Sv>,
    pub(crate) f: Vec<Sv>,
    pub(crate) mass: Vec<f64>,
    pub(crate) chol: Vec<f64>,
    pub(crate) tmp: Vec<f64>,
    /// Per-body terms of the O(n²) Coriolis algorithm.
    pub(crate) cor: Vec<spatial::CoriolisBody>,
    /// The model ([`Model::kin_id`]) and configuration `kin_q` that `xrel`/`xworld` hold
    /// (0: none yet): the kinematics are computed once per configuration and reused by every
    /// algorithm called on this workspace with the same q (bit for bit).
    pub(crate) kin_id: u64,
    pub(crate) kin_q: Vec<f64>,
}

impl Data {
    /// A workspace for `model` (the only allocation of the dynamics).
    pub fn new(model: &Model) -> Data {
        let n = model.n;
        Data {
            n,
            xrel: vec![Transform::IDENTITY; n],
            xworld: vec![Transform::IDENTITY; n],
            v: vec![Sv::ZERO; n],
            vr: vec![Sv::ZERO; n],
            ar: vec![Sv::ZERO; n],
            f: vec![Sv::ZERO; n],
            mass: vec![0.0; n * n],
            chol: vec![0.0; n * n],
            tmp: vec![0.0; n],
            cor: vec![spatial::CoriolisBody::default(); n],
            kin_id: 0,
            kin_q: vec![0.0; n],
        }
    }
}
