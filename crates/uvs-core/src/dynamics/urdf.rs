//! Building a [`Model`] from a URDF (parsed with the `urdf-rs` crate). Construction allocates;
//! the algorithms do not.

use std::collections::HashMap;
use std::path::Path;

use nalgebra::{Matrix3, Vector3};
use urdf_rs::JointType;

use super::spatial::{axis_rotation, skew, RigidInertia, Transform};
use super::{JointLimits, LinkFrame, Model};
use crate::{Result, UvsError};

fn err(msg: String) -> UvsError {
    UvsError::Model(msg)
}

/// URDF rpy (R = Rz(yaw)·Ry(pitch)·Rx(roll)) and xyz as a [`Transform`].
fn pose(p: &urdf_rs::Pose) -> Transform {
    let [r, pi, y] = p.rpy.0;
    let rot = axis_rotation(&Vector3::z(), y)
        * axis_rotation(&Vector3::y(), pi)
        * axis_rotation(&Vector3::x(), r);
    Transform {
        r: rot,
        p: Vector3::new(p.xyz.0[0], p.xyz.0[1], p.xyz.0[2]),
    }
}

/// How strictly [`Model::from_urdf_str_with`] checks a document.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct UrdfOptions {
    /// Refuse inertial parameters that no rigid body has (default `true`): a negative mass, a
    /// rotational inertia without mass, or an inertia about the centre of mass that is not
    /// positive semi-definite or breaks the triangle inequalities of its principal moments
    /// (`I₁ + I₂ ≥ I₃`). Non-finite numbers are refused whatever this says.
    pub check_inertia: bool,
}

impl Default for UrdfOptions {
    fn default() -> Self {
        UrdfOptions {
            check_inertia: true,
        }
    }
}

/// Relative tolerance of the physical-consistency checks (URDF numbers are often rounded).
const INERTIA_TOL: f64 = 1e-9;

/// `what` (e.g. "joint 'j1': the origin") names the pose in the error.
fn check_finite_pose(what: &str, p: &urdf_rs::Pose) -> Result<()> {
    if p.xyz.0.iter().chain(p.rpy.0.iter()).all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(err(format!("{what} (xyz, rpy) holds a non-finite number")))
    }
}

/// A rigid body's mass and rotational inertia about its centre of mass can be real: m ≥ 0, and
/// for m > 0 principal moments ≥ 0 satisfying the triangle inequalities; for m = 0 no inertia.
fn check_physical(link: &str, m: f64, ic: &Matrix3<f64>) -> Result<()> {
    let hint = "(load it anyway with check_inertia=False / UrdfOptions { check_inertia: false })";
    if m < 0.0 {
        return Err(err(format!("link '{link}': negative mass {m} kg {hint}")));
    }
    let scale = ic.amax();
    if m == 0.0 {
        if scale > 0.0 {
            return Err(err(format!(
                "link '{link}': rotational inertia without mass (mass 0, largest inertia entry {scale}) {hint}"
            )));
        }
        return Ok(());
    }
    let ev = ic.symmetric_eigen().eigenvalues;
    let tol = INERTIA_TOL * scale.max(f64::MIN_POSITIVE);
    let (a, b, c) = (ev[0], ev[1], ev[2]);
    if a < -tol || b < -tol || c < -tol {
        return Err(err(format!(
            "link '{link}': the inertia about the centre of mass is not positive semi-definite (principal moments {a:.6e}, {b:.6e}, {c:.6e}) {hint}"
        )));
    }
    if a + b < c - tol || b + c < a - tol || a + c < b - tol {
        return Err(err(format!(
            "link '{link}': the principal moments of inertia {a:.6e}, {b:.6e}, {c:.6e} break the triangle inequality (each at most the sum of the other two) {hint}"
        )));
    }
    Ok(())
}

/// Every number of a link's inertial block is finite.
fn check_link_finite(link: &urdf_rs::Link) -> Result<()> {
    let ine = &link.inertial;
    let i = &ine.inertia;
    let vals = [ine.mass.value, i.ixx, i.ixy, i.ixz, i.iyy, i.iyz, i.izz];
    if !vals.iter().all(|v| v.is_finite()) {
        return Err(err(format!(
            "link '{}': the mass or the inertia holds a non-finite number",
            link.name
        )));
    }
    check_finite_pose(
        &format!("link '{}': the inertial origin", link.name),
        &ine.origin,
    )
}

/// The spatial inertia of a URDF link about its own frame origin.
fn link_inertia(link: &urdf_rs::Link, opts: &UrdfOptions) -> Result<RigidInertia> {
    check_link_finite(link)?;
    let ine = &link.inertial;
    let i = &ine.inertia;
    let ic_frame = Matrix3::new(
        i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
    );
    if opts.check_inertia {
        check_physical(&link.name, ine.mass.value, &ic_frame)?;
    } else if ine.mass.value < 0.0 {
        // even unchecked, a negative mass breaks the algorithms' assumptions (M(q) ≻ 0)
        return Err(err(format!(
            "link '{}': negative mass {} kg",
            link.name, ine.mass.value
        )));
    }
    let o = pose(&ine.origin);
    let ic = o.r * ic_frame * o.r.transpose();
    let m = ine.mass.value;
    let c = o.p;
    Ok(RigidInertia {
        m,
        h: c * m,
        io: ic - skew(&c) * skew(&c) * m,
    })
}

fn is_movable(t: &JointType) -> bool {
    !matches!(t, JointType::Fixed)
}

/// The transform of a joint at a locked value: origin ∘ motion(value).
fn locked_transform(j: &urdf_rs::Joint, value: f64) -> Result<Transform> {
    let o = pose(&j.origin);
    let axis = unit_axis(j)?;
    match j.joint_type {
        JointType::Revolute | JointType::Continuous => Ok(o.compose(&Transform {
            r: axis_rotation(&axis, value),
            p: Vector3::zeros(),
        })),
        JointType::Prismatic => Ok(o.compose(&Transform {
            r: Matrix3::identity(),
            p: axis * value,
        })),
        _ => Err(err(format!(
            "joint '{}': only revolute, continuous and prismatic joints can be locked",
            j.name
        ))),
    }
}

fn unit_axis(j: &urdf_rs::Joint) -> Result<Vector3<f64>> {
    let a = Vector3::new(j.axis.xyz.0[0], j.axis.xyz.0[1], j.axis.xyz.0[2]);
    let n = a.norm();
    if !n.is_finite() || n < 1e-12 {
        return Err(err(format!(
            "joint '{}': the axis must be a non-zero finite vector",
            j.name
        )));
    }
    Ok(a / n)
}

impl Model {
    /// Builds the model of the chain `base_link → tip_link` of a URDF document.
    ///
    /// * `active_joints`: the joints that move, in chain order (revolute or continuous joints on
    ///   the chain). `None`: every movable joint of the chain that is not in `locked`.
    /// * `locked`: joints held at a value (rad or m); must cover every movable joint of the chain
    ///   that is not active, and every movable joint branching off the chain (the model is a
    ///   serial chain: anything hanging off it must be rigid).
    ///
    /// Links rigidly attached to a moving body (fixed or locked joints, including links beyond
    /// the tip) merge into that body's composite inertia. Errors name the offending link or joint.
    pub fn from_urdf_str(
        xml: &str,
        base_link: &str,
        tip_link: &str,
        active_joints: Option<&[&str]>,
        locked: &[(&str, f64)],
    ) -> Result<Model> {
        Model::from_urdf_str_with(
            xml,
            base_link,
            tip_link,
            active_joints,
            locked,
            &UrdfOptions::default(),
        )
    }

    /// [`Model::from_urdf_str`] with explicit [`UrdfOptions`] (e.g. to load a document whose
    /// inertial parameters are not physically consistent).
    pub fn from_urdf_str_with(
        xml: &str,
        base_link: &str,
        tip_link: &str,
        active_joints: Option<&[&str]>,
        locked: &[(&str, f64)],
        opts: &UrdfOptions,
    ) -> Result<Model> {
        let robot = urdf_rs::read_from_string(xml)
            .map_err(|e| err(format!("urdf: cannot parse the document: {e}")))?;
        Model::from_robot_with(&robot, base_link, tip_link, active_joints, locked, opts)
    }

    /// [`Model::from_urdf_str`] on the contents of a file.
    pub fn from_urdf_file(
        path: impl AsRef<Path>,
        base_link: &str,
        tip_link: &str,
        active_joints: Option<&[&str]>,
        locked: &[(&str, f64)],
    ) -> Result<Model> {
        let path = path.as_ref();
        let xml = std::fs::read_to_string(path)
            .map_err(|e| err(format!("urdf: cannot read '{}': {e}", path.display())))?;
        Model::from_urdf_str(&xml, base_link, tip_link, active_joints, locked)
    }

    /// The root link of a URDF document (the link that is nobody's child).
    pub fn urdf_root_link(xml: &str) -> Result<String> {
        let robot = urdf_rs::read_from_string(xml)
            .map_err(|e| err(format!("urdf: cannot parse the document: {e}")))?;
        let children: std::collections::HashSet<&str> =
            robot.joints.iter().map(|j| j.child.link.as_str()).collect();
        let roots: Vec<&str> = robot
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !children.contains(l))
            .collect();
        match roots.as_slice() {
            [r] => Ok((*r).to_string()),
            _ => Err(err(format!(
                "urdf: expected exactly one root link, found {roots:?}"
            ))),
        }
    }

    /// Builds the model from an already parsed `urdf_rs::Robot` (see [`Model::from_urdf_str`]).
    pub fn from_robot(
        robot: &urdf_rs::Robot,
        base_link: &str,
        tip_link: &str,
        active_joints: Option<&[&str]>,
        locked: &[(&str, f64)],
    ) -> Result<Model> {
        Model::from_robot_with(
            robot,
            base_link,
            tip_link,
            active_joints,
            locked,
            &UrdfOptions::default(),
        )
    }

    /// [`Model::from_robot`] with explicit [`UrdfOptions`].
    pub fn from_robot_with(
        robot: &urdf_rs::Robot,
        base_link: &str,
        tip_link: &str,
        active_joints: Option<&[&str]>,
        locked: &[(&str, f64)],
        opts: &UrdfOptions,
    ) -> Result<Model> {
        let link_idx: HashMap<&str, usize> = robot
            .links
            .iter()
            .enumerate()
            .map(|(i, l)| (l.name.as_str(), i))
            .collect();
        if link_idx.len() != robot.links.len() {
            return Err(err("urdf: duplicate link names".into()));
        }
        let joint_idx: HashMap<&str, usize> = robot
            .joints
            .iter()
            .enumerate()
            .map(|(i, j)| (j.name.as_str(), i))
            .collect();
        if joint_idx.len() != robot.joints.len() {
            return Err(err("urdf: duplicate joint names".into()));
        }
        for name in [("base_link", base_link), ("tip_link", tip_link)] {
            if !link_idx.contains_key(name.1) {
                return Err(err(format!("{}: unknown link '{}'", name.0, name.1)));
            }
        }
        // parent joint of every link; child joints of every link
        let mut parent_joint: HashMap<&str, usize> = HashMap::new();
        let mut child_joints: HashMap<&str, Vec<usize>> = HashMap::new();
        for (ji, j) in robot.joints.iter().enumerate() {
            check_finite_pose(&format!("joint '{}': the origin", j.name), &j.origin)?;
            let lim = &j.limit;
            if [lim.lower, lim.upper, lim.effort, lim.velocity]
                .iter()
                .any(|v| v.is_nan())
            {
                return Err(err(format!("joint '{}': a limit is NaN", j.name)));
            }
            for l in [&j.parent.link, &j.child.link] {
                if !link_idx.contains_key(l.as_str()) {
                    return Err(err(format!("joint '{}': unknown link '{}'", j.name, l)));
                }
            }
            if parent_joint.insert(j.child.link.as_str(), ji).is_some() {
                return Err(err(format!(
                    "urdf: not a tree: link '{}' is the child of two joints",
                    j.child.link
                )));
            }
            child_joints
                .entry(j.parent.link.as_str())
                .or_default()
                .push(ji);
        }
        // the path base -> tip
        let mut path: Vec<usize> = Vec::new();
        let mut cur = tip_link;
        while cur != base_link {
            let Some(&ji) = parent_joint.get(cur) else {
                return Err(err(format!(
                    "tip_link: link '{tip_link}' is not below base_link '{base_link}'"
                )));
            };
            if path.contains(&ji) {
                return Err(err("urdf: the joint graph has a cycle".into()));
            }
            path.push(ji);
            cur = robot.joints[ji].parent.link.as_str();
        }
        path.reverse();
        let on_path = |ji: usize| path.iter().position(|&p| p == ji);

        // locked joints: known, movable, finite, unique
        let mut locked_map: HashMap<&str, f64> = HashMap::new();
        for &(name, value) in locked {
            let Some(&ji) = joint_idx.get(name) else {
                return Err(err(format!("locked: unknown joint '{name}'")));
            };
            if !is_movable(&robot.joints[ji].joint_type) {
                return Err(err(format!("locked: joint '{name}' is fixed already")));
            }
            if !value.is_finite() {
                return Err(err(format!(
                    "locked: the value of joint '{name}' is not finite"
                )));
            }
            if locked_map.insert(name, value).is_some() {
                return Err(err(format!("locked: joint '{name}' given twice")));
            }
        }
        // active joints, in chain order
        let active: Vec<usize> = match active_joints {
            Some(names) => {
                let mut out = Vec::with_capacity(names.len());
                let mut last: Option<usize> = None;
                for &name in names {
                    let Some(&ji) = joint_idx.get(name) else {
                        return Err(err(format!("active_joints: unknown joint '{name}'")));
                    };
                    let Some(pos) = on_path(ji) else {
                        return Err(err(format!(
                            "active_joints: joint '{name}' is not on the chain from '{base_link}' to '{tip_link}'"
                        )));
                    };
                    if locked_map.contains_key(name) {
                        return Err(err(format!("active_joints: joint '{name}' is also locked")));
                    }
                    if let Some(l) = last {
                        if pos <= l {
                            return Err(err(format!(
                                "active_joints: joint '{name}' is out of chain order or repeated (give them base to tip)"
                            )));
                        }
                    }
                    last = Some(pos);
                    out.push(ji);
                }
                out
            }
            None => path
                .iter()
                .copied()
                .filter(|&ji| {
                    is_movable(&robot.joints[ji].joint_type)
                        && !locked_map.contains_key(robot.joints[ji].name.as_str())
                })
                .collect(),
        };
        for &ji in &active {
            let j = &robot.joints[ji];
            if !matches!(j.joint_type, JointType::Revolute | JointType::Continuous) {
                return Err(err(format!(
                    "active_joints: joint '{}' is {:?}; only revolute and continuous joints can be active",
                    j.name, j.joint_type
                )));
            }
        }
        for &ji in &path {
            let j = &robot.joints[ji];
            if is_movable(&j.joint_type)
                && !active.contains(&ji)
                && !locked_map.contains_key(j.name.as_str())
            {
                return Err(err(format!(
                    "joint '{}' on the chain is neither active nor locked",
                    j.name
                )));
            }
        }
        if active.is_empty() {
            return Err(err(
                "active_joints: the model needs at least one active joint".into(),
            ));
        }

        // walk the base's subtree: every link gets (body, offset in the body frame)
        let n = active.len();
        let mut x_tree = vec![Transform::IDENTITY; n];
        let mut axes = vec![Vector3::z(); n];
        let mut inertias = vec![RigidInertia::ZERO; n];
        let mut limits = Vec::with_capacity(n);
        let mut links: Vec<LinkFrame> = Vec::new();
        let mut stack: Vec<(&str, Option<usize>, Transform)> =
            vec![(base_link, None, Transform::IDENTITY)];
        while let Some((lname, body, offset)) = stack.pop() {
            if links.len() > robot.links.len() {
                return Err(err("urdf: the joint graph has a cycle".into()));
            }
            let link = &robot.links[link_idx[lname]];
            if let Some(b) = body {
                inertias[b] = inertias[b].add(&link_inertia(link, opts)?.to_parent(&offset));
            } else {
                // What the fixed base carries never enters the dynamics: its numbers must be
                // finite, but many URDFs give the base a placeholder inertia (e.g. pybullet's
                // iiwa: mass 0 with inertia 0.06), so the physical check is not applied to it.
                check_link_finite(link)?;
            }
            links.push(LinkFrame {
                name: lname.to_string(),
                body,
                offset,
            });
            for &ji in child_joints.get(lname).map(|v| v.as_slice()).unwrap_or(&[]) {
                let j = &robot.joints[ji];
                let child = j.child.link.as_str();
                if let Some(b) = active.iter().position(|&a| a == ji) {
                    x_tree[b] = offset.compose(&pose(&j.origin));
                    axes[b] = unit_axis(j)?;
                    let (lower, upper, effort, velocity) = match j.joint_type {
                        JointType::Continuous => (
                            f64::NEG_INFINITY,
                            f64::INFINITY,
                            j.limit.effort,
                            j.limit.velocity,
                        ),
                        _ => (
                            j.limit.lower,
                            j.limit.upper,
                            j.limit.effort,
                            j.limit.velocity,
                        ),
                    };
                    limits.push((
                        b,
                        JointLimits {
                            lower,
                            upper,
                            effort,
                            velocity,
                        },
                    ));
                    stack.push((child, Some(b), Transform::IDENTITY));
                } else if !is_movable(&j.joint_type) {
                    stack.push((child, body, offset.compose(&pose(&j.origin))));
                } else if let Some(&v) = locked_map.get(j.name.as_str()) {
                    stack.push((child, body, offset.compose(&locked_transform(j, v)?)));
                } else if on_path(ji).is_some() {
                    return Err(err(format!(
                        "joint '{}' on the chain is neither active nor locked",
                        j.name
                    )));
                } else {
                    return Err(err(format!(
                        "urdf: not a serial chain: movable joint '{}' branches off the chain at link '{}' (lock it)",
                        j.name, lname
                    )));
                }
            }
        }
        // a body's parent must be the previous body (serial chain): body b's joint hangs from a
        // link of body b − 1 (or of the base for b = 0). True by construction of the path order,
        // verified here.
        for (b, &ji) in active.iter().enumerate() {
            let parent = robot.joints[ji].parent.link.as_str();
            let pb = links.iter().find(|l| l.name == parent).and_then(|l| l.body);
            if pb != b.checked_sub(1) {
                return Err(err(format!(
                    "urdf: not a serial chain at joint '{}'",
                    robot.joints[ji].name
                )));
            }
        }
        limits.sort_by_key(|(b, _)| *b);
        let limits: Vec<JointLimits> = limits.into_iter().map(|(_, l)| l).collect();
        let params: Vec<f64> = inertias.iter().flat_map(|i| i.to_params()).collect();
        let mut locked_list: Vec<(String, f64)> =
            locked.iter().map(|&(k, v)| (k.to_string(), v)).collect();
        locked_list.sort_by(|a, b| a.0.cmp(&b.0));
        Ok(Model {
            n,
            base_link: base_link.to_string(),
            tip_link: tip_link.to_string(),
            joint_names: active
                .iter()
                .map(|&ji| robot.joints[ji].name.clone())
                .collect(),
            locked: locked_list,
            axes,
            x_tree,
            inertias,
            params,
            links,
            limits,
            gravity: Vector3::new(0.0, 0.0, -9.81),
            kin_id: super::next_kin_id(),
        })
    }
}
