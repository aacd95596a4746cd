"""Robot descriptions shipped with uvs: the Kinova Gen3 URDFs and the reduced 4-DoF arm.

* :func:`gen3_urdf` — path of the shipped Gen3 URDF (variant ``"kinova"`` or ``"seed"``), or of a
  derived URDF with some joints locked (turned into fixed joints).
* :data:`GEN3_ACTIVE`, :data:`GEN3_LOCKED` — the 4-DoF reduced arm of both papers.
* :func:`seed_to_urdf`, :func:`urdf_to_seed` — the joint-angle mapping between Leite–Lizarralde's
  Table 2 convention θ and the URDF angles q.

Joint convention. Every URDF joint turns about +z of its frame. Table 2 writes joints 4 and 6 as
``−θ + π``, so ``q4 = −θ4`` and ``q6 = −θ6`` while ``q1 = θ1, q2 = θ2, q3 = θ3, q5 = θ5,
q7 = θ7``, in both variants. In the ``"seed"`` variant the pose of ``target_link`` equals Table 2's
frame 7 exactly under this mapping; in the ``"kinova"`` variant it differs by Kinova's small
lateral offsets (about 1 cm) and rounded lengths (``tests/test_robots.py`` checks both).
"""

from __future__ import annotations

import hashlib
import math
import shutil
import tempfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from uvs import _core
from uvs.robots import gen3_params
from uvs.robots.urdf_tools import MARKER_LINK, builtin_names, lab_urdf, resolve_urdf

__all__ = [
    "MARKER_LINK",
    "builtin_names",
    "lab_urdf",
    "resolve_urdf",
    "GEN3_ACTIVE",
    "GEN3_LOCKED",
    "GEN3_JOINTS",
    "gen3_robot",
    "gen3_urdf",
    "seed_to_urdf",
    "urdf_to_seed",
    "gen3_params",
]

#: The seven Gen3 joints, base to wrist.
GEN3_JOINTS: tuple[str, ...] = gen3_params.JOINTS
#: Active joints of the 4-DoF reduced arm (the seed's θ = [θ1, θ2, θ4, θ6]).
GEN3_ACTIVE: tuple[str, ...] = ("joint_1", "joint_2", "joint_4", "joint_6")
#: Locked joints of the reduced arm: the URDF angles matching the seed's (θ3, θ5, θ7) = 0.
GEN3_LOCKED: dict[str, float] = {"joint_3": 0.0, "joint_5": 0.0, "joint_7": 0.0}

# sign of q relative to θ, per joint (URDF q_i = sign_i θ_i): the one definition is in Rust
# (`uvs_core::gen3::URDF_SIGN`, reduced joints θ1, θ2, θ4, θ6); joints 3, 5, 7 keep their sign.
_SIGN4 = np.array(_core.gen3_seed_to_urdf([1.0, 1.0, 1.0, 1.0]))
_SIGN7 = np.ones(7)
_SIGN7[[0, 1, 3, 5]] = _SIGN4


def _angles(name: str, value) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name}: expected an array of real numbers") from exc
    if arr.ndim != 1 or arr.shape[0] not in (4, 7):
        raise ValueError(f"{name}: expected shape (4,) or (7,), got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name}: contains a non-finite value")
    return arr


def seed_to_urdf(theta) -> np.ndarray:
    """URDF joint angles q from the seed's θ (Leite–Lizarralde Table 2 convention).

    ``theta`` is either the 4 active angles [θ1, θ2, θ4, θ6] (returns [q1, q2, q4, q6] =
    [θ1, θ2, −θ4, −θ6]) or all 7 angles (returns q with q4 = −θ4, q6 = −θ6). Same for both variants.
    """
    th = _angles("theta", theta)
    return th * (_SIGN4 if th.shape[0] == 4 else _SIGN7)


def urdf_to_seed(q) -> np.ndarray:
    """The seed's θ from URDF joint angles q (the inverse of :func:`seed_to_urdf`)."""
    qq = _angles("q", q)
    return qq * (_SIGN4 if qq.shape[0] == 4 else _SIGN7)


def _cache_dir() -> Path:
    return Path(tempfile.gettempdir()) / "uvs-urdf"


def gen3_urdf(variant: str = "kinova", *, locked: Mapping[str, float] | None = None) -> str:
    """Path of the shipped Gen3 URDF of ``variant`` (``"kinova"`` or ``"seed"``).

    With ``locked`` (joint name -> URDF angle in rad), writes a derived URDF in which those joints
    are fixed joints with the rotation baked into their origin, next to a copy of the plate mesh
    (so relative mesh paths resolve), in a cache directory under the system temporary directory,
    and returns its path. The derived file is rewritten atomically only if missing.
    """
    # imported here so that `python -m uvs.robots.generate` runs without a runpy warning
    from uvs.robots.generate import DATA_DIR, MESH_NAME, VARIANTS, urdf_text

    if variant not in VARIANTS:
        raise ValueError(f"variant: expected 'kinova' or 'seed', got {variant!r}")
    if not locked:
        return str(DATA_DIR / VARIANTS[variant])
    if not isinstance(locked, Mapping):
        raise ValueError("locked: expected a mapping joint name -> angle")
    values: dict[str, float] = {}
    for name, value in locked.items():
        if name not in GEN3_JOINTS:
            raise ValueError(f"locked: unknown joint {name!r}; expected one of {GEN3_JOINTS}")
        try:
            v = float(value)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"locked: angle of {name} is not a real number") from exc
        if not math.isfinite(v):
            raise ValueError(f"locked: angle of {name} is not finite")
        values[name] = v
    text = urdf_text(variant, values)
    digest = hashlib.sha256(text.encode()).hexdigest()[:16]
    folder = _cache_dir() / f"gen3_{variant}_{digest}"
    path = folder / VARIANTS[variant]
    if not path.exists() or path.read_text() != text:
        folder.mkdir(parents=True, exist_ok=True)
        mesh = folder / MESH_NAME
        if not mesh.exists():
            shutil.copyfile(DATA_DIR / MESH_NAME, mesh)
        tmp = folder / f".{path.name}.{digest}.tmp"
        tmp.write_text(text)
        tmp.replace(path)
    return str(path)


def gen3_robot(variant: str = "kinova", *, reduced: bool = False):
    """The :class:`uvs.Robot` of the shipped Gen3 URDF, base_link → target_link: 7-DoF, or with
    ``reduced=True`` the 4-DoF arm (active :data:`GEN3_ACTIVE`, locked :data:`GEN3_LOCKED`)."""
    from uvs.robot import Robot

    kw = {"active_joints": GEN3_ACTIVE, "locked": GEN3_LOCKED} if reduced else {}
    return Robot.from_urdf(gen3_urdf(variant), tip_link="target_link", **kw)
