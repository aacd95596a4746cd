"""The simulated world: a torque-controlled, fixed-base arm in PyBullet (DIRECT mode).

Every `World` owns its own PyBullet DIRECT client and passes ``physicsClientId`` on every call,
so several worlds (e.g. the main one and a render mirror) can coexist in one process.

Design (see docs/lab.md, "World"):

* the URDF is loaded on a fixed base with ``URDF_USE_INERTIA_FROM_FILE`` (PyBullet otherwise
  recomputes inertias from the collision shapes);
* locked joints are held *exactly* by loading a URDF in which they are ``fixed`` joints (for the
  Gen3, ``uvs.robots.gen3_urdf(variant, locked=GEN3_LOCKED)``); a movable joint that is not listed
  in ``active_joints`` is an error, so nothing is silently left floating or held by a soft motor;
* the default velocity motors of the active joints are replaced by a zero-target velocity motor
  whose maximum force is the configured Coulomb friction (0 by default, i.e. disabled), and torques
  are applied with ``TORQUE_CONTROL`` before every ``stepSimulation``;
* viscous joint damping is PyBullet's ``jointDamping`` (0 by default) and PyBullet's default
  link damping (0.04 linear and angular) is switched off, so that with the defaults the simulated
  arm follows the rigid-body equations of the URDF and nothing else.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pybullet as p

__all__ = ["World", "SceneBody"]


def _vec(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.isfinite(a).all():
        raise ValueError(f"{name} must be finite")
    return a


def _per_joint(x, n: int, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=np.float64)
    if a.ndim == 0:
        a = np.full(n, float(a))
    if a.shape != (n,):
        raise ValueError(f"{name} must be a scalar or have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)) or np.any(a < 0):
        raise ValueError(f"{name} must be finite and >= 0")
    return a


@dataclass
class SceneBody:
    """An extra body added to the world (recorded so a render mirror can rebuild the scene)."""

    kind: str  # "box" | "sphere"
    size: tuple[float, ...]  # half extents (box) or (radius,) (sphere)
    rgba: tuple[float, float, float, float]
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 1.0)
    body_id: int = field(default=-1, compare=False)


class World:
    """A fixed-base, torque-controlled robot in its own PyBullet DIRECT client.

    Parameters
    ----------
    urdf_path:
        URDF of the robot, with locked joints already turned into ``fixed`` joints.
    active_joints:
        Names of the torque-controlled joints, in the order used by `state`, `reset`, `step`.
        Every movable joint of the URDF must be listed.
    dt:
        Physics time step in seconds (1 ms by default: the Gen3's torque-loop rate).
    gravity:
        Gravity vector in the world frame, m/s².
    damping, friction:
        Viscous joint damping (N·m·s/rad) and Coulomb joint friction (N·m), a scalar or one value
        per active joint; zero by default.
    base_position, base_orientation:
        Pose of the robot's URDF root frame in the world (orientation as a quaternion x, y, z, w).
    """

    def __init__(
        self,
        urdf_path: str | Path,
        *,
        active_joints: Sequence[str],
        dt: float = 1e-3,
        gravity: Sequence[float] = (0.0, 0.0, -9.81),
        damping: float | Sequence[float] = 0.0,
        friction: float | Sequence[float] = 0.0,
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise ValueError(f"urdf_path: no such file: {urdf_path}")
        if not (isinstance(dt, int | float) and math.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a positive finite number, got {dt!r}")
        active_joints = [str(j) for j in active_joints]
        if not active_joints:
            raise ValueError("active_joints must name at least one joint")
        if len(set(active_joints)) != len(active_joints):
            raise ValueError(f"active_joints has duplicates: {active_joints}")
        self._gravity = _vec(gravity, 3, "gravity")
        self._base_position = _vec(base_position, 3, "base_position")
        q = _vec(base_orientation, 4, "base_orientation")
        if not np.isclose(np.linalg.norm(q), 1.0, atol=1e-6):
            raise ValueError("base_orientation must be a unit quaternion (x, y, z, w)")
        self._base_orientation = q
        self.urdf_path = urdf_path
        self.dt = float(dt)
        self.active_joints: list[str] = active_joints
        self.n = len(active_joints)
        self._damping = _per_joint(damping, self.n, "damping")
        self._friction = _per_joint(friction, self.n, "friction")
        self.scene: list[SceneBody] = []
        self.textures: list[tuple[str, str, bool]] = []  # apply_texture calls, for render mirrors
        self._vis_bounds: list | None = None
        self._vis_bounds_key: tuple = ()  # the client's bodies when _vis_bounds was computed
        self._cid = -1
        self._cid = p.connect(p.DIRECT)
        if self._cid < 0:
            raise RuntimeError("could not start a PyBullet DIRECT client")
        try:
            self._setup()
        except Exception:
            self.close()
            raise
        self._t0 = self.t = 0.0
        self.steps = 0

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        cid = self._cid
        p.resetSimulation(physicsClientId=cid)
        p.setTimeStep(self.dt, physicsClientId=cid)
        p.setGravity(*self._gravity.tolist(), physicsClientId=cid)
        self.robot = p.loadURDF(
            str(self.urdf_path),
            basePosition=self._base_position.tolist(),
            baseOrientation=self._base_orientation.tolist(),
            useFixedBase=True,
            flags=p.URDF_USE_INERTIA_FROM_FILE,
            physicsClientId=cid,
        )
        nj = p.getNumJoints(self.robot, physicsClientId=cid)
        self.joint_index: dict[str, int] = {}
        self.link_index: dict[str, int] = {}
        base_name = p.getBodyInfo(self.robot, physicsClientId=cid)[0].decode()
        self.base_link = base_name
        self.link_index[base_name] = -1
        movable: list[str] = []
        self.link_parent: dict[str, str] = {}
        names_by_index = {-1: base_name}
        for j in range(nj):
            info = p.getJointInfo(self.robot, j, physicsClientId=cid)
            jname, jtype, lname = info[1].decode(), info[2], info[12].decode()
            self.joint_index[jname] = j
            self.link_index[lname] = j
            names_by_index[j] = lname
            if jtype != p.JOINT_FIXED:
                movable.append(jname)
        for j in range(nj):
            parent = p.getJointInfo(self.robot, j, physicsClientId=cid)[16]
            self.link_parent[names_by_index[j]] = names_by_index[parent]
        self.link_names: list[str] = [names_by_index[i] for i in range(-1, nj)]
        for name in self.active_joints:
            if name not in self.joint_index:
                raise ValueError(
                    f"active_joints: unknown joint {name!r}; joints are {sorted(self.joint_index)}"
                )
            if name not in movable:
                raise ValueError(f"active_joints: joint {name!r} is fixed in {self.urdf_path}")
        loose = [j for j in movable if j not in self.active_joints]
        if loose:
            raise ValueError(
                f"movable joints {loose} are not in active_joints; lock them exactly by loading a "
                "URDF in which they are fixed joints (uvs.robots.gen3_urdf(..., locked=...))"
            )
        self._idx = [self.joint_index[n] for n in self.active_joints]
        # No link damping at all (PyBullet's default is 0.04 linear and angular).
        for li in range(-1, nj):
            p.changeDynamics(
                self.robot, li, linearDamping=0.0, angularDamping=0.0, physicsClientId=cid
            )
        for k, j in enumerate(self._idx):
            p.changeDynamics(
                self.robot, j, jointDamping=float(self._damping[k]), physicsClientId=cid
            )
        # Replace the default velocity motors: target velocity 0, max force = Coulomb friction
        # (0 -> motor disabled). TORQUE_CONTROL torques are applied on top of it every step.
        p.setJointMotorControlArray(
            self.robot,
            self._idx,
            p.VELOCITY_CONTROL,
            targetVelocities=[0.0] * self.n,
            forces=self._friction.tolist(),
            physicsClientId=cid,
        )
        lo, hi = [], []
        for j in self._idx:
            info = p.getJointInfo(self.robot, j, physicsClientId=cid)
            lo.append(info[8])
            hi.append(info[9])
        self.joint_lower = np.array(lo, dtype=np.float64)
        self.joint_upper = np.array(hi, dtype=np.float64)

    # ------------------------------------------------------------ properties
    @property
    def client(self) -> int:
        """The PyBullet physics client id owned by this world."""
        if self._cid < 0:
            raise RuntimeError("world is closed")
        return self._cid

    @property
    def damping(self) -> np.ndarray:
        return self._damping.copy()

    @property
    def friction(self) -> np.ndarray:
        return self._friction.copy()

    # ----------------------------------------------------------------- state
    def reset(
        self, q: Sequence[float], dq: Sequence[float] | None = None, *, t: float = 0.0
    ) -> None:
        """Set the active joints to ``q`` and velocities ``dq`` (default zero); time -> ``t``."""
        qv = _vec(q, self.n, "q")
        dqv = np.zeros(self.n) if dq is None else _vec(dq, self.n, "dq")
        for k, j in enumerate(self._idx):
            p.resetJointState(
                self.robot, j, float(qv[k]), float(dqv[k]), physicsClientId=self.client
            )
        self._t0 = self.t = float(t)
        self.steps = 0

    def step(self, tau: Sequence[float]) -> None:
        """Apply joint torques ``tau`` (N·m, active-joint order) for one step of ``dt``.

        Nothing is clamped: saturation is the controller's business.
        """
        tv = _vec(tau, self.n, "tau")
        cid = self.client
        p.setJointMotorControlArray(
            self.robot, self._idx, p.TORQUE_CONTROL, forces=tv.tolist(), physicsClientId=cid
        )
        p.stepSimulation(physicsClientId=cid)
        self.steps += 1
        self.t = self._t0 + self.steps * self.dt  # no accumulated rounding

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, dq) of the active joints, float64 arrays of shape (n,)."""
        st = p.getJointStates(self.robot, self._idx, physicsClientId=self.client)
        q = np.fromiter((s[0] for s in st), dtype=np.float64, count=self.n)
        dq = np.fromiter((s[1] for s in st), dtype=np.float64, count=self.n)
        return q, dq

    # ------------------------------------------------------------ kinematics
    def _link(self, name: str) -> int:
        try:
            return self.link_index[name]
        except KeyError:
            raise ValueError(f"unknown link {name!r}; links are {self.link_names}") from None

    def link_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the URDF frame of link ``name``: (position (3,), quaternion xyzw (4,))."""
        li = self._link(name)
        cid = self.client
        if li == -1:
            # PyBullet reports the base's inertial frame; undo the URDF inertial offset.
            pos, orn = p.getBasePositionAndOrientation(self.robot, physicsClientId=cid)
            dyn = p.getDynamicsInfo(self.robot, -1, physicsClientId=cid)
            ipos, iorn = p.invertTransform(dyn[3], dyn[4])
            pos, orn = p.multiplyTransforms(pos, orn, ipos, iorn)
        else:
            ls = p.getLinkState(self.robot, li, computeForwardKinematics=True, physicsClientId=cid)
            pos, orn = ls[4], ls[5]
        return np.array(pos, dtype=np.float64), np.array(orn, dtype=np.float64)

    def link_poses(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """World poses of every link frame, keyed by link name."""
        return {name: self.link_pose(name) for name in self.link_names}

    def point_world(self, link: str, local_point: Sequence[float]) -> np.ndarray:
        """World coordinates of a point given in the frame of ``link``; (3,) or (N, 3) input."""
        pts = np.asarray(local_point, dtype=np.float64)
        single = pts.ndim == 1
        pts = np.atleast_2d(pts)
        if pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
            raise ValueError(
                f"local_point must be finite with shape (3,) or (N, 3), got {pts.shape}"
            )
        pos, orn = self.link_pose(link)
        R = np.array(p.getMatrixFromQuaternion(orn.tolist()), dtype=np.float64).reshape(3, 3)
        out = pts @ R.T + pos
        return out[0] if single else out

    # ----------------------------------------------------------------- scene
    def add_box(
        self,
        half_extents: Sequence[float],
        position: Sequence[float],
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        rgba: Sequence[float] = (0.5, 0.5, 0.5, 1.0),
    ) -> int:
        """Add a static visual-only box (e.g. an occluder); returns its body id."""
        he = _vec(half_extents, 3, "half_extents")
        if np.any(he <= 0):
            raise ValueError("half_extents must be > 0")
        return self._add(
            SceneBody("box", tuple(he.tolist()), _rgba(rgba), _t3(position), _quat(orientation))
        )

    def add_sphere(
        self,
        radius: float,
        position: Sequence[float],
        rgba: Sequence[float] = (1.0, 0.0, 0.0, 1.0),
    ) -> int:
        """Add a static visual-only sphere; returns its body id."""
        if not (math.isfinite(radius) and radius > 0):
            raise ValueError("radius must be > 0")
        return self._add(SceneBody("sphere", (float(radius),), _rgba(rgba), _t3(position)))

    def _add(self, body: SceneBody) -> int:
        body.body_id = build_scene_body(self.client, body)
        self.scene.append(body)
        return body.body_id

    def set_body_pose(
        self,
        body_id: int,
        position: Sequence[float],
        orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        """Move an extra body (added with add_box/add_sphere)."""
        for b in self.scene:
            if b.body_id == body_id:
                b.position = _t3(position)
                b.orientation = _quat(orientation)
                p.resetBasePositionAndOrientation(
                    body_id, b.position, b.orientation, physicsClientId=self.client
                )
                return
        raise ValueError(f"body_id {body_id} is not an extra body of this world")

    def visual_meshes(self, link: str) -> list[tuple[int, Path]]:
        """(shape index, file) of the mesh visuals of ``link``, in PyBullet's shape order."""
        li = self._link(link)
        out = []
        k = 0
        for v in p.getVisualShapeData(self.robot, physicsClientId=self.client):
            if v[1] != li:
                continue
            if v[2] == p.GEOM_MESH:
                out.append((k, Path(v[4].decode())))
            k += 1
        return out

    def apply_texture(self, link: str, png_path: str | Path, *, hide_backing: bool = True) -> int:
        """Load a PNG with p.loadTexture and apply it to the (first) mesh visual of ``link``.

        Only the mesh is textured (the Gen3 target_link also has a plate box and a stalk). With
        ``hide_backing``, visual boxes of the same link whose top face lies less than 5 mm below
        the textured face are made invisible (alpha 0): the tiny renderer's depth test cannot
        separate two surfaces 1 mm apart and the backing box bleeds through the marker
        (z-fighting, see docs/lab.md). The textured face itself is unaffected.
        """
        meshes = self.visual_meshes(link)
        if not meshes:
            raise ValueError(f"link: {link!r} has no mesh visual to texture")
        li = self._link(link)
        cid = self.client
        tex = p.loadTexture(str(png_path), physicsClientId=cid)
        if tex < 0:
            raise ValueError(f"png_path: PyBullet could not load texture {png_path}")
        shape, mesh_file = meshes[0]
        p.changeVisualShape(
            self.robot,
            li,
            shapeIndex=shape,
            textureUniqueId=tex,
            rgbaColor=[1, 1, 1, 1],
            physicsClientId=cid,
        )
        if hide_backing:
            from uvs.sim.marker import mesh_face_z

            face_z = mesh_face_z(mesh_file)
            for k, v in enumerate(self._link_visuals(li)):
                if v[2] != p.GEOM_BOX or k == shape:
                    continue
                top = v[5][2] + v[3][2] / 2.0
                if abs(v[6][0]) + abs(v[6][1]) + abs(v[6][2]) < 1e-9 and 0 <= face_z - top < 5e-3:
                    p.changeVisualShape(
                        self.robot, li, shapeIndex=k, rgbaColor=[1, 1, 1, 0], physicsClientId=cid
                    )
        self.textures.append((link, str(png_path), bool(hide_backing)))
        return tex

    def visual_hull_points(self) -> np.ndarray | None:
        """World points (N, 3) whose convex hull contains every visual shape of the client at
        this instant: the eight corners of each shape's bounding box in its link frame (the
        robot's links, extra bodies, any other body of the client), at the current poses.
        ``None`` when a shape has no finite bound known here (a plane, a mesh that is neither
        OBJ nor STL): the caller must then assume the shapes can be anywhere. Used to render
        only the part of the image the scene can reach (`uvs.sim.PinholeCamera.window`)."""
        bounds = self._visual_bounds()
        if bounds is None:
            return None
        cid = self.client
        out = []
        for body, base_offset, links in bounds:
            moving = [li for li, _ in links if li >= 0]
            states = iter(
                p.getLinkStates(body, moving, computeForwardKinematics=True, physicsClientId=cid)
                if moving
                else ()
            )
            for li, corners in links:
                if li >= 0:
                    ls = next(states)
                    pos, orn = ls[4], ls[5]
                else:  # the base: PyBullet reports its inertial frame
                    pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=cid)
                    pos, orn = p.multiplyTransforms(pos, orn, *base_offset)
                R = np.array(p.getMatrixFromQuaternion(orn), dtype=np.float64).reshape(3, 3)
                out.append(corners @ R.T + np.asarray(pos))
        return np.concatenate(out) if out else np.zeros((0, 3))

    def _visual_bounds(self) -> list | None:
        """Per body of the client: the base's inertial-to-link offset and, per link, the
        bounding-box corners of its visual shapes in the link frame; cached until the client's
        set of bodies changes."""
        cid = self.client
        bodies = tuple(
            p.getBodyUniqueId(i, physicsClientId=cid)
            for i in range(p.getNumBodies(physicsClientId=cid))
        )
        if self._vis_bounds_key == bodies:
            return self._vis_bounds
        bounds: list | None = []
        for body in bodies:
            per_link: dict[int, list[np.ndarray]] = {}
            for v in p.getVisualShapeData(body, physicsClientId=cid):
                box = _shape_box(v[2], v[3], v[4].decode())
                if box is None:
                    bounds = None
                    break
                lo, hi = box
                c = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1])
                              for z in (lo[2], hi[2])])  # fmt: skip
                R = np.array(p.getMatrixFromQuaternion(v[6]), dtype=np.float64).reshape(3, 3)
                per_link.setdefault(v[1], []).append(c @ R.T + np.asarray(v[5]))
            if bounds is None:
                break
            dyn = p.getDynamicsInfo(body, -1, physicsClientId=cid)
            base_offset = p.invertTransform(dyn[3], dyn[4])
            links = [(li, np.concatenate(cs)) for li, cs in sorted(per_link.items())]
            bounds.append((body, base_offset, links))
        self._vis_bounds, self._vis_bounds_key = bounds, bodies
        return bounds

    def _link_visuals(self, li: int) -> list:
        return [
            v for v in p.getVisualShapeData(self.robot, physicsClientId=self.client) if v[1] == li
        ]

    # --------------------------------------------------------------- mirrors
    def description(self) -> dict:
        """A picklable description from which `from_description` rebuilds the same scene
        (robot, textures, extra bodies) in another client, e.g. a render worker."""
        return {
            "urdf_path": str(self.urdf_path),
            "active_joints": list(self.active_joints),
            "dt": self.dt,
            "gravity": self._gravity.tolist(),
            "damping": self._damping.tolist(),
            "friction": self._friction.tolist(),
            "base_position": self._base_position.tolist(),
            "base_orientation": self._base_orientation.tolist(),
            "textures": list(self.textures),
            "scene": [
                SceneBody(b.kind, b.size, b.rgba, b.position, b.orientation) for b in self.scene
            ],
        }

    @classmethod
    def from_description(cls, desc: dict) -> World:
        w = cls(
            desc["urdf_path"],
            active_joints=desc["active_joints"],
            dt=desc["dt"],
            gravity=desc["gravity"],
            damping=desc["damping"],
            friction=desc["friction"],
            base_position=desc["base_position"],
            base_orientation=desc["base_orientation"],
        )
        for link, png, hide in desc["textures"]:
            w.apply_texture(link, png, hide_backing=hide)
        for b in desc["scene"]:
            w._add(SceneBody(b.kind, b.size, b.rgba, b.position, b.orientation))
        return w

    def render_state(self) -> tuple[np.ndarray, list]:
        """What a render mirror needs to reproduce this instant: (q, extra-body poses)."""
        q, _ = self.state()
        return q, [(b.position, b.orientation) for b in self.scene]

    def apply_render_state(self, state: tuple[np.ndarray, list]) -> None:
        """Put a mirror into the instant captured by `render_state` of its original."""
        q, poses = state
        for k, j in enumerate(self._idx):
            p.resetJointState(self.robot, j, float(q[k]), 0.0, physicsClientId=self.client)
        if len(poses) != len(self.scene):
            raise ValueError("render state does not match this world's extra bodies")
        for b, (pos, orn) in zip(self.scene, poses, strict=True):
            if (pos, orn) != (b.position, b.orientation):
                b.position, b.orientation = pos, orn
                p.resetBasePositionAndOrientation(b.body_id, pos, orn, physicsClientId=self.client)

    # ------------------------------------------------------------- lifecycle
    def close(self) -> None:
        if self._cid >= 0:
            try:
                p.disconnect(physicsClientId=self._cid)
            finally:
                self._cid = -1

    def __enter__(self) -> World:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self) -> None:  # pragma: no cover - best effort
        try:
            self.close()
        except Exception:
            pass


def _t3(x) -> tuple[float, float, float]:
    return tuple(_vec(x, 3, "position").tolist())  # type: ignore[return-value]


def _quat(x) -> tuple[float, float, float, float]:
    q = _vec(x, 4, "orientation")
    nrm = np.linalg.norm(q)
    if not np.isclose(nrm, 1.0, atol=1e-6):
        raise ValueError("orientation must be a unit quaternion (x, y, z, w)")
    return tuple(q.tolist())  # type: ignore[return-value]


def _rgba(x) -> tuple[float, float, float, float]:
    c = _vec(x, 4, "rgba")
    if np.any(c < 0) or np.any(c > 1):
        raise ValueError("rgba components must be in [0, 1]")
    return tuple(c.tolist())  # type: ignore[return-value]


def _shape_box(geom: int, dims, mesh_file: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box (lo, hi) of a visual shape in its own frame, from `p.getVisualShapeData`'s
    geometry type and dimensions (box: full extents; sphere: radius; cylinder and capsule:
    length, radius along z; mesh: scale), or None when it has no finite bound known here."""
    d = np.asarray(dims, dtype=np.float64)
    if geom == p.GEOM_BOX:
        h = d[:3] / 2.0
    elif geom == p.GEOM_SPHERE:
        h = np.full(3, d[0])
    elif geom == p.GEOM_CYLINDER:
        h = np.array([d[1], d[1], d[0] / 2.0])
    elif geom == p.GEOM_CAPSULE:
        h = np.array([d[1], d[1], d[0] / 2.0 + d[1]])
    elif geom == p.GEOM_MESH:
        box = _mesh_box(mesh_file)
        if box is None:
            return None
        lo, hi = box[0] * d[:3], box[1] * d[:3]  # (a negative scale swaps the ends)
        return np.minimum(lo, hi), np.maximum(lo, hi)
    else:  # a plane (unbounded) or a type this code does not know
        return None
    return -h, h


_MESH_BOXES: dict[str, tuple[np.ndarray, np.ndarray] | None] = {}


def _mesh_box(path: str) -> tuple[np.ndarray, np.ndarray] | None:
    """Bounding box of the vertices of an OBJ or STL file (cached), None for other formats."""
    if path not in _MESH_BOXES:
        _MESH_BOXES[path] = _read_mesh_box(Path(path))
    return _MESH_BOXES[path]


def _read_mesh_box(path: Path) -> tuple[np.ndarray, np.ndarray] | None:
    suffix = path.suffix.lower()
    try:
        data = path.read_bytes()
    except OSError:
        return None
    if suffix == ".obj":
        rows = [ln.split()[1:4] for ln in data.decode(errors="replace").splitlines()
                if ln.startswith("v ")]  # fmt: skip
        v = np.array(rows, dtype=np.float64) if rows else np.zeros((0, 3))
    elif suffix == ".stl":
        if data[:5].lower() == b"solid" and b"facet" in data[:1024]:  # ASCII STL
            rows = [ln.split()[1:4] for ln in data.decode(errors="replace").splitlines()
                    if ln.strip().startswith("vertex")]  # fmt: skip
            v = np.array(rows, dtype=np.float64) if rows else np.zeros((0, 3))
        else:  # binary: 80-byte header, count, 50 bytes per facet (normal, 3 vertices, attr)
            n = int(np.frombuffer(data, dtype="<u4", count=1, offset=80)[0])
            rec = np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")])
            v = np.frombuffer(data, dtype=rec, count=n, offset=84)["v"].reshape(-1, 3)
    else:
        return None
    if len(v) == 0 or not np.all(np.isfinite(v)):
        return None
    return v.min(axis=0).astype(np.float64), v.max(axis=0).astype(np.float64)


def build_scene_body(cid: int, body: SceneBody) -> int:
    """Create the visual-only multibody described by ``body`` in client ``cid``."""
    if body.kind == "box":
        vs = p.createVisualShape(
            p.GEOM_BOX, halfExtents=list(body.size), rgbaColor=list(body.rgba), physicsClientId=cid
        )
    elif body.kind == "sphere":
        vs = p.createVisualShape(
            p.GEOM_SPHERE, radius=body.size[0], rgbaColor=list(body.rgba), physicsClientId=cid
        )
    else:  # pragma: no cover - SceneBody is only built here
        raise ValueError(f"unknown body kind {body.kind!r}")
    return p.createMultiBody(
        baseMass=0.0,
        baseCollisionShapeIndex=-1,
        baseVisualShapeIndex=vs,
        basePosition=list(body.position),
        baseOrientation=list(body.orientation),
        physicsClientId=cid,
    )
