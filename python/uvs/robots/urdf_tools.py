"""Any arm from its URDF: built-in names, locked joints turned into fixed joints, the marker plate.

* :func:`resolve_urdf` — the file of a scenario's ``robot.urdf``: a built-in name (``"gen3"``,
  ``"gen3-seed"``, ``"iiwa"`` — the KUKA LBR iiwa shipped with PyBullet's ``pybullet_data`` —,
  ``"arm3"`` — the 3-DoF arm of the Wang & Liu experiment, ``"arm3-paper"`` — arm3 on a mount in
  the frame of the paper's camera estimate) or a path.
* :func:`lab_urdf` — the URDF the PyBullet lab loads for a scenario's ``[robot]``: the scenario's
  locked joints become ``fixed`` joints with their angle (or offset) baked into the origin, so the
  engine holds them exactly as the Rust model does, and, for arms other than the Gen3 (whose
  ``target_link`` carries the marker plate), a massless ``uvs_marker`` link carrying the plate
  mesh is fixed to the tip link at the scenario's ``marker_offset`` / ``marker_rpy``.

Derived files are written atomically to a content-addressed cache directory, with every mesh
path made absolute so that they resolve from there.
"""

from __future__ import annotations

import hashlib
import math
import os
import xml.etree.ElementTree as ET
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

DATA_DIR = Path(__file__).resolve().parent / "data"

#: The link the lab adds to carry the marker plate on arms other than the Gen3.
MARKER_LINK = "uvs_marker"

_BUILTIN_FILES = {
    "gen3": DATA_DIR / "gen3.urdf",
    "gen3-seed": DATA_DIR / "gen3_seed.urdf",
    "arm3": DATA_DIR / "arm3.urdf",
    "arm3-paper": DATA_DIR / "arm3_paper.urdf",
}


def builtin_names() -> list[str]:
    """The built-in URDF names."""
    return sorted([*_BUILTIN_FILES, "iiwa"])


def resolve_urdf(
    name_or_path: str | os.PathLike, base_dir: str | os.PathLike | None = None
) -> Path:
    """The URDF file of a built-in name or a path (relative paths against ``base_dir``)."""
    name = str(name_or_path)
    if name in _BUILTIN_FILES:
        return _BUILTIN_FILES[name]
    if name == "iiwa":
        try:
            import pybullet_data
        except ImportError as exc:  # pragma: no cover - pybullet is a dependency
            raise ValueError(
                "robot.urdf: 'iiwa' needs pybullet_data (pip install pybullet)"
            ) from exc
        return Path(pybullet_data.getDataPath()) / "kuka_iiwa" / "model.urdf"
    p = Path(name).expanduser()
    if not p.is_absolute() and base_dir is not None:
        p = Path(base_dir) / p
    if p.suffix.lower() != ".urdf" and not p.is_file():
        raise ValueError(
            f"robot.urdf: {name!r} is neither a built-in robot ({', '.join(builtin_names())}) "
            "nor a URDF file"
        )
    if not p.is_file():
        raise ValueError(f"robot.urdf: no such file: {p}")
    return p


def is_gen3(name: str) -> bool:
    return str(name) in ("gen3", "gen3-seed")


# ------------------------------------------------------------------------------ rotations
def rpy_to_matrix(rpy: Sequence[float]) -> np.ndarray:
    """URDF roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = (
        math.cos(r),
        math.sin(r),
        math.cos(p),
        math.sin(p),
        math.cos(y),
        math.sin(y),
    )
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def matrix_to_rpy(m: np.ndarray) -> tuple[float, float, float]:
    """The inverse of :func:`rpy_to_matrix` (pitch in [−π/2, π/2])."""
    sp = -float(m[2, 0])
    sp = max(-1.0, min(1.0, sp))
    p = math.asin(sp)
    if abs(sp) < 1.0 - 1e-12:
        r = math.atan2(m[2, 1], m[2, 2])
        y = math.atan2(m[1, 0], m[0, 0])
    else:  # gimbal lock: put everything in yaw
        r = 0.0
        y = math.atan2(-m[0, 1], m[1, 1])
    return r, p, y


def axis_angle_matrix(axis: Sequence[float], angle: float) -> np.ndarray:
    a = np.asarray(axis, dtype=np.float64)
    a = a / np.linalg.norm(a)
    k = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * (k @ k)


def _floats(text: str | None, n: int, default: float = 0.0) -> list[float]:
    if text is None:
        return [default] * n
    vals = [float(v) for v in text.split()]
    if len(vals) != n:
        raise ValueError(f"urdf: expected {n} numbers, got {text!r}")
    return vals


def _fmt(v: Sequence[float]) -> str:
    return " ".join(repr(float(x)) for x in v)


# ------------------------------------------------------------------------- derived URDFs
def _write_cached(text: str, stem: str) -> Path:
    """The derived URDF in the per-user cache (`uvs._cache`: private, content addressed, written
    atomically, never through a symlink)."""
    from uvs._cache import cache_dir, cached_file

    digest = hashlib.sha256(text.encode()).hexdigest()[:20]
    return cached_file(cache_dir("urdf"), f"{stem}-{digest}.urdf", text.encode())


def lock_joints(root: ET.Element, locked: Mapping[str, float]) -> None:
    """Turns each joint of ``locked`` (name → angle in rad, or offset in m) into a fixed joint
    whose origin includes the motion: ``T_origin · Rot(axis, q)`` (revolute, continuous) or
    ``T_origin · Trans(axis · q)`` (prismatic)."""
    joints = {j.get("name"): j for j in root.findall("joint")}
    for name, value in locked.items():
        j = joints.get(name)
        if j is None:
            raise ValueError(f"robot.locked: no joint {name!r} in the URDF")
        kind = j.get("type")
        v = float(value)
        if not math.isfinite(v):
            raise ValueError(f"robot.locked: the value of {name!r} is not finite")
        if kind == "fixed":
            continue
        origin = j.find("origin")
        if origin is None:
            origin = ET.SubElement(j, "origin")
        xyz = np.array(_floats(origin.get("xyz"), 3))
        rot = rpy_to_matrix(_floats(origin.get("rpy"), 3))
        ax = j.find("axis")
        axis = np.array(_floats(ax.get("xyz") if ax is not None else None, 3, 0.0))
        if ax is None:
            axis = np.array([1.0, 0.0, 0.0])
        if kind in ("revolute", "continuous"):
            rot = rot @ axis_angle_matrix(axis, v)
        elif kind == "prismatic":
            xyz = xyz + rot @ (axis / np.linalg.norm(axis) * v)
        else:
            raise ValueError(f"robot.locked: joint {name!r} of type {kind!r} cannot be locked")
        origin.set("xyz", _fmt(xyz))
        origin.set("rpy", _fmt(matrix_to_rpy(rot)))
        j.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration"):
            for e in j.findall(tag):
                j.remove(e)


def absolute_meshes(root: ET.Element, base: Path) -> None:
    """Makes every relative mesh filename absolute against ``base`` (the URDF's folder)."""
    for mesh in root.iter("mesh"):
        fn = mesh.get("filename")
        if not fn or "://" in fn or os.path.isabs(fn):
            continue
        mesh.set("filename", str((base / fn).resolve()))


def add_marker_link(
    root: ET.Element,
    tip_link: str,
    offset: Sequence[float],
    rpy: Sequence[float],
    face_z: float,
) -> None:
    """Adds :data:`MARKER_LINK` (massless, the plate mesh as its visual) fixed to ``tip_link`` so
    that the marker's face (the mesh's plane ``z = face_z``) lies at ``offset`` with orientation
    ``rpy`` in the tip link's frame."""
    if not any(link.get("name") == tip_link for link in root.findall("link")):
        raise ValueError(f"robot.tip_link: no link {tip_link!r} in the URDF")
    rot = rpy_to_matrix(rpy)
    origin = np.asarray(offset, dtype=np.float64) - rot @ np.array([0.0, 0.0, face_z])
    link = ET.SubElement(root, "link", name=MARKER_LINK)
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz="0 0 0", rpy="0 0 0")
    ET.SubElement(inertial, "mass", value="1e-9")
    ET.SubElement(
        inertial, "inertia", ixx="1e-12", ixy="0", ixz="0", iyy="1e-12", iyz="0", izz="1e-12"
    )
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
    geom = ET.SubElement(visual, "geometry")
    ET.SubElement(geom, "mesh", filename=str(DATA_DIR / "marker_plate.obj"))
    joint = ET.SubElement(root, "joint", name=f"{MARKER_LINK}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=tip_link)
    ET.SubElement(joint, "child", link=MARKER_LINK)
    ET.SubElement(joint, "origin", xyz=_fmt(origin), rpy=_fmt(rpy))


def lab_urdf(robot: Mapping, base_dir: str | os.PathLike | None = None) -> tuple[Path, str]:
    """The URDF file the PyBullet lab loads for a normalised ``[robot]`` table, and the link
    that carries the marker. See the module documentation."""
    from uvs.robots import gen3_urdf
    from uvs.sim.marker import mesh_face_z

    name = str(robot.get("urdf", "gen3"))
    locked = dict(robot.get("locked") or {})
    if is_gen3(name):
        variant = "kinova" if name == "gen3" else "seed"
        # The Gen3's own plate (target_link) carries the marker; the generator bakes the locks.
        tip = str(robot.get("tip_link", "target_link"))
        if tip != "target_link":
            raise ValueError("robot.tip_link: the Gen3's marker plate is on target_link")
        return Path(gen3_urdf(variant, locked=locked or None)), tip
    src = resolve_urdf(name, base_dir)
    tree = ET.parse(src)
    root = tree.getroot()
    lock_joints(root, locked)
    absolute_meshes(root, src.parent)
    face_z = mesh_face_z(DATA_DIR / "marker_plate.obj")
    add_marker_link(
        root,
        str(robot["tip_link"]),
        robot.get("marker_offset") or (0.0, 0.0, 0.001),
        robot.get("marker_rpy") or (0.0, 0.0, 0.0),
        face_z,
    )
    text = ET.tostring(root, encoding="unicode")
    return _write_cached(text, Path(src).stem), MARKER_LINK
