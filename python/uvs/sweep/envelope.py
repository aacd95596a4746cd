"""Envelope files: distributions over scenario fields on top of a base scenario, the geometric
draws plain key sampling cannot express, and the rejection of draws that cannot be run.

An envelope is a TOML document (see ``docs/sweeps.md``)::

    base = "leite-translation"          # a built-in scenario, or a TOML path relative to this file
    duration_s = 20.0                   # run length of every draw (default: the base's)

    [params]                            # any scalar key of the scenario schema
    camera.noise_px = { uniform = [0.0, 1.0] }
    estimates.camera_error = { uniform = [-0.6, 0.6] }
    camera.rate_hz = { choice = [30.0, 60.0, 120.0] }
    robot.payload_kg = { log_uniform = [0.01, 1.0] }
    estimates.camera_rotation_deg = { normal = { mean = 0.0, std = 10.0, min = -30, max = 30 } }
    trajectory.amplitude_px = { uniform = [0.5, 1.75], scale = true }   # × the base value
    camera.latency_frames = { uniform = [0.0, 3.0] }                    # latency_s = frames / rate

    [geometry]
    orbit_rad = { uniform = [0.0, 0.5] }      # rotation about the target, random horizontal axis
    distance_scale = { uniform = [0.8, 1.2] } # camera moved closer / further from the target
    roll_rad = { uniform = [-3.141592653589793, 3.141592653589793] }   # about the optical axis
    focal_scale = { uniform = [0.7, 1.3] }    # fx, fy × this
    principal_point_px = { uniform = [-20.0, 20.0] }   # cx, cy offsets, drawn independently
    start_offset_px = { uniform = [0.0, 30.0] }        # start off the trajectory, random direction

    [reject]
    margin_px = 0.0       # the marker must stay this far inside the image
    path_samples = 8      # path points checked for reachability (the image check uses 4x more)

    [controllers.ibvs]    # gains of a controller other than the base's (default: its built-in)
    ...

Every draw is a pure function of ``(seed, draw_id)``: each parameter has its own random stream
seeded by ``(seed, draw_id, name)``, so adding a parameter does not move the others, and
nothing depends on how runs are scheduled.
"""

from __future__ import annotations

import copy
import hashlib
import json
import math
import pickle
import tomllib
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any

import numpy as np

from uvs import scenarios

ENVELOPE_DIR = Path(scenarios.__file__).resolve().parent / "envelopes"

#: Keys announced for the scenario schema but maybe not accepted yet: draws on them are made
#: (so the other draws do not change when they land) and applied once `validate` accepts them.
PENDING_KEYS = ("camera.fx", "camera.fy", "camera.cx", "camera.cy")

#: Keys that are not schema fields but are converted into one.
DERIVED_KEYS = {"camera.latency_frames": "camera.latency_s = frames / camera.rate_hz"}

GEOMETRY_KEYS = (
    "orbit_rad",
    "distance_scale",
    "roll_rad",
    "focal_scale",
    "principal_point_px",
    "start_offset_px",
)

CONTROLLER_KINDS = ("leite", "wang-liu", "ibvs", "ibvs-uncalibrated")
#: Named variants of a law: (its kind, the keys set on top of its gains). "ibvs-uncalibrated"
#: is the IBVS baseline inverting the adaptive laws' initial wrong camera (the same
#: ``estimates.camera_error`` and ``camera_rotation_deg``), the comparison the robustness
#: figures report beside the adaptive laws; "ibvs" is the calibrated (trackability) baseline.
VARIANTS = {"ibvs-uncalibrated": ("ibvs", {"camera_estimate": "initial-estimate"})}


def law_kind(name: str) -> str:
    """The registry kind of a sweep controller name (a kind, or a variant of one)."""
    return VARIANTS.get(name, (name, {}))[0]


#: The built-in scenario whose gains a controller gets when the envelope gives none.
_CANONICAL = {"leite": "leite-translation", "wang-liu": "wang-liu-circle", "ibvs": "ibvs-baseline"}
_KIND_ALIASES = {"wang_liu": "wang-liu", "wangliu": "wang-liu"}

REJECT_CAUSES = ("out_of_view", "path_leaves_image", "unreachable")

# q = SEED_SIGN * theta (uvs_core::sim::runner::SEED_SIGN).
_SEED_SIGN = np.array([1.0, 1.0, -1.0, -1.0])


def _copy(d):
    """A deep copy of a scenario dict (plain data), faster than copy.deepcopy."""
    return pickle.loads(pickle.dumps(d, protocol=pickle.HIGHEST_PROTOCOL))


def _err(msg: str) -> ValueError:
    return ValueError(f"envelope: {msg}")


# --- distributions ---------------------------------------------------------------------------


@dataclass(frozen=True)
class Dist:
    """One distribution: ``uniform``, ``normal`` (optionally truncated to [min, max]),
    ``log_uniform`` or ``choice``; ``scale``: the draw multiplies the base value."""

    kind: str
    args: tuple
    scale: bool = False

    @staticmethod
    def parse(name: str, spec: Any) -> Dist:
        if not isinstance(spec, Mapping):
            raise _err(f"{name}: expected a table such as {{ uniform = [lo, hi] }}, got {spec!r}")
        kinds = [k for k in ("uniform", "normal", "log_uniform", "choice") if k in spec]
        extra = set(spec) - {"uniform", "normal", "log_uniform", "choice", "scale"}
        if extra:
            raise _err(
                f"{name}: unknown field(s) {sorted(extra)} (expected one of uniform, "
                "normal, log_uniform, choice, and optionally scale)"
            )
        if len(kinds) != 1:
            raise _err(f"{name}: give exactly one of uniform, normal, log_uniform, choice")
        kind = kinds[0]
        scale = spec.get("scale", False)
        if not isinstance(scale, bool):
            raise _err(f"{name}: scale must be true or false")
        v = spec[kind]

        def real(x, what):
            if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
                raise _err(f"{name}: {what} must be a finite number, got {x!r}")
            return float(x)

        if kind in ("uniform", "log_uniform"):
            if not isinstance(v, list) or len(v) != 2:
                raise _err(f"{name}: {kind} expects [lo, hi], got {v!r}")
            lo, hi = real(v[0], "lo"), real(v[1], "hi")
            if lo > hi:
                raise _err(f"{name}: impossible range {kind} = [{lo:g}, {hi:g}] (lo > hi)")
            if kind == "log_uniform" and lo <= 0.0:
                raise _err(f"{name}: log_uniform needs 0 < lo <= hi, got [{lo:g}, {hi:g}]")
            return Dist(kind, (lo, hi), scale)
        if kind == "normal":
            if not isinstance(v, Mapping) or not {"mean", "std"} <= set(v):
                raise _err(f"{name}: normal expects {{ mean = m, std = s }} (min, max optional)")
            unknown = set(v) - {"mean", "std", "min", "max"}
            if unknown:
                raise _err(f"{name}: normal: unknown field(s) {sorted(unknown)}")
            mean, std = real(v["mean"], "mean"), real(v["std"], "std")
            lo = real(v["min"], "min") if "min" in v else -math.inf
            hi = real(v["max"], "max") if "max" in v else math.inf
            if std < 0.0:
                raise _err(f"{name}: normal std must be non-negative, got {std:g}")
            if lo > hi:
                raise _err(f"{name}: impossible range: normal min {lo:g} > max {hi:g}")
            return Dist(kind, (mean, std, lo, hi), scale)
        if not isinstance(v, list) or not v:
            raise _err(f"{name}: choice expects a non-empty list, got {v!r}")
        if all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
            if any(isinstance(x, float) for x in v):
                v = [real(x, "choice value") for x in v]
        elif not all(isinstance(x, str) for x in v) and not all(isinstance(x, bool) for x in v):
            raise _err(f"{name}: choice values must be all numbers, all strings or all booleans")
        if scale and not all(isinstance(x, int | float) for x in v):
            raise _err(f"{name}: scale = true needs numeric choices")
        return Dist(kind, tuple(v), scale)

    def sample(self, rng: Stream):
        if self.kind == "uniform":
            lo, hi = self.args
            return float(lo + (hi - lo) * rng.random())
        if self.kind == "log_uniform":
            lo, hi = self.args
            return float(math.exp(math.log(lo) + (math.log(hi) - math.log(lo)) * rng.random()))
        if self.kind == "normal":
            mean, std, lo, hi = self.args
            for _ in range(1000):
                x = mean + std * float(rng.standard_normal())
                if lo <= x <= hi:
                    return x
            return float(min(max(mean, lo), hi))
        return self.args[int(rng.integers(len(self.args)))]

    def extremes(self) -> list:
        """Values probed against the schema: the range's ends (a normal without bounds: ±4σ)."""
        if self.kind in ("uniform", "log_uniform"):
            return list(self.args)
        if self.kind == "normal":
            mean, std, lo, hi = self.args
            return [max(lo, mean - 4 * std), min(hi, mean + 4 * std)]
        return list(self.args)

    def describe(self) -> str:
        s = " (× base)" if self.scale else ""
        if self.kind == "normal":
            mean, std, lo, hi = self.args
            b = "" if (lo, hi) == (-math.inf, math.inf) else f" in [{lo:g}, {hi:g}]"
            return f"normal(mean {mean:g}, std {std:g}){b}{s}"
        if self.kind == "choice":
            return f"choice {list(self.args)}{s}"
        return f"{self.kind} [{self.args[0]:g}, {self.args[1]:g}]{s}"


class Stream:
    """The random stream of one parameter of one draw: uniforms from BLAKE2b of
    ``(seed, draw_id, name, k)`` — cheap to create, identical on every platform and version."""

    __slots__ = ("_key", "_k")

    def __init__(self, seed: int, draw_id: int, name: str):
        self._key = f"{seed}/{draw_id}/{name}/".encode()
        self._k = 0

    def random(self) -> float:
        """Uniform in [0, 1)."""
        h = hashlib.blake2b(self._key + str(self._k).encode(), digest_size=8).digest()
        self._k += 1
        return (int.from_bytes(h, "little") >> 11) / 9007199254740992.0

    def uniform(self, lo: float, hi: float) -> float:
        return lo + (hi - lo) * self.random()

    def standard_normal(self) -> float:
        u1 = max(self.random(), 1e-300)
        return math.sqrt(-2.0 * math.log(u1)) * math.cos(2.0 * math.pi * self.random())

    def integers(self, n: int) -> int:
        return min(int(self.random() * n), n - 1)


def _stream(seed: int, draw_id: int, name: str) -> Stream:
    return Stream(seed, draw_id, name)


def run_seed(seed: int, draw_id: int) -> int:
    """The scenario seed of a draw (estimate signs, pixel noise): the same for every controller."""
    ss = np.random.SeedSequence([seed, draw_id, 0x5EED])
    return int(ss.generate_state(1, np.uint64)[0] >> np.uint64(1))


# --- scenario dict helpers -------------------------------------------------------------------


_MISSING = object()


def _get(d: Mapping, key: str):
    node: Any = d
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            return _MISSING
        node = node[part]
    return node


def _set(d: dict, key: str, value) -> None:
    parts = key.split(".")
    node = d
    for p in parts[:-1]:
        nxt = node.get(p)
        if not isinstance(nxt, dict):
            nxt = node[p] = {}
        node = nxt
    node[parts[-1]] = value


def _flatten_params(table: Mapping, prefix: str = "") -> dict[str, Any]:
    """``[params]`` with dotted or quoted keys: leaves are the distribution tables."""
    out: dict[str, Any] = {}
    dist_fields = {"uniform", "normal", "log_uniform", "choice", "scale"}
    for k, v in table.items():
        name = f"{prefix}{k}"
        nested = isinstance(v, Mapping) and v and all(isinstance(x, Mapping) for x in v.values())
        if nested and not (set(v) & dist_fields):
            out.update(_flatten_params(v, name + "."))
        else:
            out[name] = v
    return out


#: Keys the schema may require together (a probe sets the whole group).
_KEY_GROUPS = {
    "camera.fx": ("camera.fx", "camera.fy"),
    "camera.fy": ("camera.fx", "camera.fy"),
    "camera.cx": ("camera.cx", "camera.cy"),
    "camera.cy": ("camera.cx", "camera.cy"),
}
_PROBE_VALUES = {
    "camera.fx": 500.0,
    "camera.fy": 500.0,
    "camera.cx": 320.0,
    "camera.cy": 240.0,
    "camera.drop_rate": 0.1,
}


@cache
def schema_supports(key: str) -> bool:
    """Whether `uvs.scenarios.validate` accepts ``key`` (e.g. ``camera.cx`` once the schema
    gains explicit intrinsics), probed on a built-in scenario with the keys it goes with."""
    base = scenarios.load("wang-liu-circle")
    for k in _KEY_GROUPS.get(key, (key,)):
        _set(base, k, _PROBE_VALUES.get(k, 1.0))
    try:
        scenarios.validate(base)
    except ValueError:
        return False
    return True


# --- cameras ---------------------------------------------------------------------------------


def _unit(v):
    v = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(v))
    return v / n if n > 0 else v


def _rot(axis, angle: float) -> np.ndarray:
    """Rodrigues rotation matrix."""
    k = _unit(axis)
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * kx + (1 - math.cos(angle)) * (kx @ kx)


@dataclass
class Camera:
    """The true pinhole camera of a scenario (OpenCV convention, as uvs_core's PinholeCamera)."""

    fx: float
    fy: float
    cx: float
    cy: float
    r_cw: np.ndarray
    t_cw: np.ndarray
    width: int
    height: int

    @staticmethod
    def from_config(c: Mapping) -> Camera:
        p = np.asarray(c["position"], float)
        z = _unit(np.asarray(c["look_at"], float) - p)
        x = _unit(np.cross(z, np.asarray(c["up"], float)))
        y = np.cross(z, x)
        r = np.array([x, y, z])
        w, h = int(c["width"]), int(c["height"])
        f = 0.5 * h / math.tan(0.5 * math.radians(float(c["fov_deg"])))
        fx = c.get("fx") if c.get("fx") is not None else f
        fy = c.get("fy") if c.get("fy") is not None else f
        cx = c.get("cx") if c.get("cx") is not None else 0.5 * w
        cy = c.get("cy") if c.get("cy") is not None else 0.5 * h
        return Camera(float(fx), float(fy), float(cx), float(cy), r, -(r @ p), w, h)

    def to_cam(self, p: np.ndarray) -> np.ndarray:
        return p @ self.r_cw.T + self.t_cw

    def project(self, p: np.ndarray) -> np.ndarray:
        """Pixels of world points (n, 3); NaN behind the camera."""
        pc = self.to_cam(np.atleast_2d(p))
        z = np.where(pc[:, 2] > 1e-9, pc[:, 2], np.nan)
        return np.stack([self.fx * pc[:, 0] / z + self.cx, self.fy * pc[:, 1] / z + self.cy], 1)

    def inside(self, px: np.ndarray, margin: float = 0.0) -> np.ndarray:
        px = np.atleast_2d(px)
        with np.errstate(invalid="ignore"):
            return (
                np.isfinite(px).all(1)
                & (px[:, 0] >= margin)
                & (px[:, 1] >= margin)
                & (px[:, 0] <= self.width - margin)
                & (px[:, 1] <= self.height - margin)
            )


# --- the robot of a scenario -----------------------------------------------------------------


@dataclass
class Arm:
    """The scenario's kinematic chain (uvs.Robot), start configuration and marker geometry."""

    robot: Any
    link: str
    q0: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    marker_local: np.ndarray  # (5, 3): centre then corners TL, TR, BR, BL, in the link frame
    normal_local: np.ndarray  # (3,): the marker face's normal in the link frame

    def faces(self, q, cam: Camera) -> bool:
        """Whether the marker's face is turned towards the camera at ``q``."""
        t = self.robot.fk(q, self.link)
        p = t[:3, :3] @ self.marker_local[0] + t[:3, 3]
        centre = -(cam.r_cw.T @ cam.t_cw)
        return float((t[:3, :3] @ self.normal_local) @ (centre - p)) > 0.0

    def marker_world(self, q) -> np.ndarray:
        t = self.robot.fk(q, self.link)
        return self.marker_local @ t[:3, :3].T + t[:3, 3]


@cache
def _robot(urdf_path: str, base: str | None, link: str, active: tuple | None, locked: tuple):
    from uvs.robot import Robot

    return Robot.from_urdf(
        urdf_path,
        tip_link=link,
        base_link=base,
        active_joints=None if active is None else list(active),
        locked=dict(locked),
    )


def _rpy(r: float, p: float, y: float) -> np.ndarray:
    """URDF roll-pitch-yaw: Rz(y) Ry(p) Rx(r) (nalgebra's from_euler_angles)."""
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


def _urdf_path(r: Mapping) -> str:
    """The URDF file of ``[robot]`` (``urdf``: a built-in name or a path)."""
    from uvs.robots.urdf_tools import resolve_urdf

    name = r.get("urdf")
    if name is None:  # a scenario written before `urdf` (normalisation folds `variant` into it)
        name = "gen3-seed" if r.get("variant") == "seed" else "gen3"
    return str(resolve_urdf(name))


def arm_of(sc: Mapping) -> Arm:
    """The arm of a scenario, from ``[robot]``: the canonical keys (``urdf``, ``base_link``,
    ``tip_link``, ``active_joints``, ``locked``, ``initial_q``, ``marker_offset``,
    ``marker_rpy``) and the earlier ones they replace (``variant``, ``target_link``,
    ``initial_theta``, ``marker_z``)."""
    from uvs.robots import GEN3_ACTIVE, GEN3_LOCKED

    r = sc["robot"]
    link = str(r.get("tip_link") or r.get("target_link") or "target_link")
    urdf = _urdf_path(r)
    gen3 = r.get("urdf") in (None, "gen3", "gen3-seed")
    active = r.get("active_joints") or (GEN3_ACTIVE if gen3 else None)
    locked = r.get("locked") if r.get("locked") is not None else (GEN3_LOCKED if gen3 else {})
    robot = _robot(
        urdf,
        r.get("base_link"),
        link,
        None if active is None else tuple(active),
        tuple(sorted(dict(locked).items())),
    )
    if r.get("initial_q") is not None:
        q0 = np.asarray(r["initial_q"], float)
    else:
        q0 = _SEED_SIGN * np.asarray(r["initial_theta"], float)
    lim = np.asarray(robot.joint_limits)
    h = 0.5 * float(r.get("marker_side", 0.1))
    off = r.get("marker_offset")
    if off is None:
        z = r.get("marker_z")
        off = [0.0, 0.0, 0.001 if z is None else float(z)]
    rot = _rpy(*[float(a) for a in r.get("marker_rpy", [0.0, 0.0, 0.0])])
    flat = np.array([[0, 0, 0], [-h, h, 0], [h, h, 0], [h, -h, 0], [-h, -h, 0]], float)
    local = flat @ rot.T + np.asarray(off, float)
    return Arm(robot, link, q0, lim[:, 0], lim[:, 1], local, rot[:, 2].copy())


# --- the envelope ----------------------------------------------------------------------------


@dataclass
class Draw:
    """One draw: its id, the drawn values (flat, by column name), the scenario of each
    controller (or ``None`` when rejected) and the rejection cause."""

    draw_id: int
    values: dict[str, Any]
    scenarios: dict[str, dict] = field(default_factory=dict)
    rejected: str | None = None
    detail: str = ""


@dataclass
class Envelope:
    name: str
    source: str  # the envelope text (hashed into the sweep's fingerprint)
    base: dict  # validated base scenario
    duration_s: float
    params: dict[str, Dist]
    geometry: dict[str, Dist]
    margin_px: float
    path_samples: int
    controller_sections: dict[str, dict]
    unapplied: list[str] = field(default_factory=list)
    _builtin_sections: dict[str, dict] = field(default_factory=dict, repr=False)

    # -- construction

    @staticmethod
    def load(source: str | Path) -> Envelope:
        """An envelope file, or the name of a built-in scenario (its default envelope)."""
        p = Path(source)
        if not p.is_file():
            builtin = ENVELOPE_DIR / f"{source}.toml"
            if not builtin.is_file():
                known = ", ".join(sorted(q.stem for q in ENVELOPE_DIR.glob("*.toml")))
                raise _err(
                    f"no envelope file {source!r} and no built-in envelope of that name "
                    f"(built-in: {known})"
                )
            p = builtin
        text = p.read_text()
        try:
            data = tomllib.loads(text)
        except tomllib.TOMLDecodeError as exc:
            raise _err(f"{p}: {exc}") from exc
        return Envelope.from_dict(data, name=p.stem, source=text, root=p.parent)

    @staticmethod
    def from_dict(
        data: Mapping,
        *,
        name: str = "envelope",
        source: str | None = None,
        root: Path | None = None,
    ) -> Envelope:
        allowed = {
            "base",
            "duration_s",
            "description",
            "params",
            "geometry",
            "reject",
            "controllers",
        }
        unknown = set(data) - allowed
        if unknown:
            raise _err(f"unknown top-level key(s) {sorted(unknown)} (allowed: {sorted(allowed)})")
        if "base" not in data:
            raise _err("missing `base` (a built-in scenario name or a scenario TOML path)")
        base_src = str(data["base"])
        if root is not None and (root / base_src).is_file():
            base_src = str(root / base_src)
        try:
            base = scenarios.load(base_src)
        except ValueError as exc:
            raise _err(f"base: {exc}") from exc
        duration = data.get("duration_s", base["duration_s"])
        if (
            isinstance(duration, bool)
            or not isinstance(duration, int | float)
            or not (math.isfinite(duration) and duration > 0)
        ):
            raise _err(f"duration_s must be a positive number, got {duration!r}")
        params_raw = data.get("params", {})
        if not isinstance(params_raw, Mapping):
            raise _err("[params] must be a table")
        params = {k: Dist.parse(f"params.{k}", v) for k, v in _flatten_params(params_raw).items()}
        geo_raw = data.get("geometry", {})
        if not isinstance(geo_raw, Mapping):
            raise _err("[geometry] must be a table")
        bad = set(geo_raw) - set(GEOMETRY_KEYS)
        if bad:
            raise _err(
                f"geometry: unknown key(s) {sorted(bad)} (known: {', '.join(GEOMETRY_KEYS)})"
            )
        geometry = {k: Dist.parse(f"geometry.{k}", v) for k, v in geo_raw.items()}
        rej = data.get("reject", {})
        if not isinstance(rej, Mapping) or set(rej) - {"margin_px", "path_samples"}:
            raise _err("[reject] accepts margin_px and path_samples only")
        margin = rej.get("margin_px", 0.0)
        samples = rej.get("path_samples", 8)
        if not isinstance(margin, int | float) or isinstance(margin, bool) or not margin >= 0:
            raise _err(f"reject.margin_px must be a non-negative number, got {margin!r}")
        if not isinstance(samples, int) or isinstance(samples, bool) or not 1 <= samples <= 1000:
            raise _err(f"reject.path_samples must be an integer in [1, 1000], got {samples!r}")
        ctl_raw = data.get("controllers", {})
        if not isinstance(ctl_raw, Mapping):
            raise _err("[controllers] must hold tables [controllers.KIND]")
        sections = {}
        for kind, sec in ctl_raw.items():
            k = normalize_kind(kind)
            if not isinstance(sec, Mapping):
                raise _err(f"controllers.{kind} must be a table of gains")
            sections[k] = {**dict(sec), "kind": law_kind(k)}
        env = Envelope(
            name=name,
            source=source if source is not None else json.dumps(data, sort_keys=True),
            base=base,
            duration_s=float(duration),
            params=params,
            geometry=geometry,
            margin_px=float(margin),
            path_samples=samples,
            controller_sections=sections,
        )
        env._check_geometry()
        return env

    def _check_geometry(self) -> None:
        g = self.geometry
        checks = {
            "orbit_rad": (lambda v: abs(v) <= math.pi / 2, "|angle| <= pi/2"),
            "distance_scale": (lambda v: v > 0, "positive"),
            "roll_rad": (lambda v: abs(v) <= 2 * math.pi, "|angle| <= 2 pi"),
            "focal_scale": (lambda v: v > 0, "positive"),
            "principal_point_px": (lambda v: abs(v) < 1e4, "a pixel offset"),
            "start_offset_px": (lambda v: v >= 0, "non-negative"),
        }
        for k, d in g.items():
            ok, what = checks[k]
            if d.scale:
                raise _err(f"geometry.{k}: scale is not meaningful here")
            for v in d.extremes():
                if not isinstance(v, int | float) or isinstance(v, bool) or not ok(float(v)):
                    raise _err(
                        f"geometry.{k}: impossible range {d.describe()}: values must be {what}"
                    )
        if "principal_point_px" in g and not (
            schema_supports("camera.cx") and schema_supports("camera.cy")
        ):
            self.unapplied.append("geometry.principal_point_px (the schema has no camera.cx/cy)")

    # -- controllers

    def controller_section(self, kind: str) -> dict:
        kind = normalize_kind(kind)
        if kind in self.controller_sections:
            return _copy(self.controller_sections[kind])
        if kind in VARIANTS:
            law, extra = VARIANTS[kind]
            return {**self.controller_section(law), **extra}
        if self.base["controller"]["kind"] == kind:
            return _copy(self.base["controller"])
        if kind in self._builtin_sections:
            return _copy(self._builtin_sections[kind])
        for n in [_CANONICAL[kind], *scenarios.names()]:
            sc = scenarios.load(n)
            if sc["controller"]["kind"] == kind:
                self._builtin_sections[kind] = sc["controller"]
                return _copy(sc["controller"])
        raise _err(f"controllers: no gains for {kind!r}; add a [controllers.{kind}] table")

    def scenario_for(self, kind: str) -> dict:
        sc = copy.deepcopy(self.base)
        sc["controller"] = self.controller_section(kind)
        return sc

    def check(self, controllers: list[str]) -> None:
        """Every key, range and controller of the sweep against the schema, before any run:
        raises ``ValueError`` naming the first problem."""
        traj = self.base["trajectory"]["kind"]
        for kind in controllers:
            if kind == "leite" and traj != "translation":
                raise ValueError(
                    f"controllers: 'leite' needs a translation trajectory (centroid and area); "
                    f"the envelope's base {self.base['name']!r} has a {traj!r} trajectory"
                )
        bases = {}
        for kind in controllers:
            try:
                bases[kind] = scenarios.validate(self.scenario_for(kind))
            except ValueError as exc:
                raise ValueError(f"controllers.{kind}: {exc}") from exc
        for key, dist in self.params.items():
            self._check_param(key, dist, bases)

    def _check_param(self, key: str, dist: Dist, bases: dict[str, dict]) -> None:
        if key in DERIVED_KEYS:
            if (
                dist.scale
                or dist.kind == "choice"
                and not all(isinstance(v, int | float) for v in dist.args)
            ):
                raise _err(f"params.{key}: expects a plain numeric distribution")
            if min(dist.extremes()) < 0:
                raise _err(f"params.{key}: impossible range {dist.describe()}: must be >= 0")
            targets = {k: {**b} for k, b in bases.items()}
            for v in dist.extremes():
                for kind, b in targets.items():
                    sc = copy.deepcopy(b)
                    sc["camera"]["latency_s"] = float(v) / sc["camera"]["rate_hz"]
                    self._probe(key, v, sc, kind)
            return
        if key.startswith("controller."):
            has = [k for k, b in bases.items() if _get(b, key) is not _MISSING]
            if not has:
                raise _err(
                    f"params.{key}: unknown key: none of the controllers {sorted(bases)} has it"
                )
            targets = {k: bases[k] for k in has}
        else:
            targets = bases
        for kind, b in targets.items():
            base_v = _get(b, key)
            if base_v is _MISSING:
                if key in PENDING_KEYS:
                    if not schema_supports(key):
                        note = f"params.{key} (not in the scenario schema yet)"
                        if note not in self.unapplied:
                            self.unapplied.append(note)
                        return
                else:
                    sec = key.split(".")[0]
                    known = sorted(b[sec]) if isinstance(b.get(sec), dict) else sorted(b)
                    raise _err(
                        f"params.{key}: unknown scenario key (known in "
                        f"{sec if isinstance(b.get(sec), dict) else 'the top level'}: "
                        f"{', '.join(known)})"
                    )
            elif isinstance(base_v, Mapping):
                raise _err(f"params.{key}: is a section, not a value")
            if dist.scale:
                if base_v is _MISSING or base_v is None:
                    raise _err(f"params.{key}: scale = true needs a base value")
                vals = base_v if isinstance(base_v, list) else [base_v]
                if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in vals):
                    raise _err(f"params.{key}: scale = true needs a numeric base value")
            elif isinstance(base_v, list):
                raise _err(f"params.{key}: is a vector; use scale = true to scale it")
            elif isinstance(base_v, str) and not all(isinstance(v, str) for v in dist.extremes()):
                raise _err(f'params.{key}: is a string; use choice = ["..."]')
            for v in dist.extremes():
                sc = copy.deepcopy(b)
                _apply_value(sc, key, v, dist.scale)
                self._probe(key, v, sc, kind)

    @staticmethod
    def _probe(key: str, v, sc: dict, kind: str) -> None:
        try:
            scenarios.validate(sc)
        except ValueError as exc:
            raise _err(
                f"params.{key}: impossible range: the value {v!r} gives an invalid "
                f"{kind} scenario: {exc}"
            ) from exc

    # -- fingerprint

    def fingerprint(self, seed: int, plant: str) -> str:
        """Identifies the draws and runs of a sweep (a resumed sweep must match it)."""
        h = hashlib.sha256()
        for part in (
            self.source,
            json.dumps(self.base, sort_keys=True),
            str(seed),
            plant,
            repr(self.duration_s),
            json.dumps(self.controller_sections, sort_keys=True),
        ):
            h.update(part.encode())
            h.update(b"\0")
        return h.hexdigest()[:16]

    # -- columns

    def param_columns(self) -> list[str]:
        cols = []
        for k, d in self.params.items():
            cols.append(f"{k}:scale" if d.scale else k)
        for k in self.geometry:
            if k == "principal_point_px":
                cols += ["geometry.cx_offset_px", "geometry.cy_offset_px"]
            elif k == "orbit_rad":
                cols += ["geometry.orbit_rad", "geometry.orbit_axis_rad"]
            elif k == "start_offset_px":
                cols += ["geometry.start_offset_px", "geometry.start_offset_dir_rad"]
            else:
                cols.append(f"geometry.{k}")
        return cols

    def unapplied_columns(self) -> list[str]:
        """Columns of draws that are recorded but not applied (the schema lacks their key)."""
        out = []
        for note in self.unapplied:
            key = note.split(" ")[0]
            if key == "geometry.principal_point_px":
                out += ["geometry.cx_offset_px", "geometry.cy_offset_px"]
            elif key.startswith("params."):
                k = key[len("params.") :]
                out.append(f"{k}:scale" if self.params[k].scale else k)
        return out

    # -- drawing

    def draw(self, seed: int, draw_id: int, controllers: list[str]) -> Draw:
        """Draw ``draw_id`` of the sweep seeded ``seed``: the scenario of each controller, or the
        rejection cause. Deterministic in (seed, draw_id)."""
        values: dict[str, Any] = {}
        sc = _copy(self.base)
        sc["seed"] = run_seed(seed, draw_id)
        sc["duration_s"] = self.duration_s
        ctl_values: dict[str, Any] = {}
        latency_frames = None
        for key, dist in self.params.items():
            v = dist.sample(_stream(seed, draw_id, key))
            values[f"{key}:scale" if dist.scale else key] = v
            if key == "camera.latency_frames":
                latency_frames = float(v)
            elif key.startswith("controller."):
                ctl_values[key] = v
            elif not any(key in u for u in self.unapplied):
                _apply_value(sc, key, v, dist.scale)
        if latency_frames is not None:
            sc["camera"]["latency_s"] = latency_frames / float(sc["camera"]["rate_hz"])
        arm = arm_of(sc)
        marker0 = arm.marker_world(arm.q0)
        self._apply_geometry(sc, seed, draw_id, values, marker0[0])
        cam = Camera.from_config(sc["camera"])
        d = Draw(draw_id, values)
        px0 = cam.project(marker0)
        if not cam.inside(px0[1:], self.margin_px).all():
            d.rejected, d.detail = "out_of_view", "the marker is not in view at the start"
            return d
        if not arm.faces(arm.q0, cam):
            d.rejected, d.detail = "out_of_view", "the marker turns its back to the camera"
            return d
        self._apply_start_offset(sc, seed, draw_id, values, px0)
        path = self._desired_path(sc, px0)
        cause = self._check_path(sc, cam, arm, px0, path)
        if cause is not None:
            d.rejected, d.detail = cause
            return d
        for kind in controllers:
            s = _copy(sc)
            s["controller"] = self.controller_section(kind)
            for key, v in ctl_values.items():
                if _get(s, key) is not _MISSING:
                    _apply_value(s, key, v, self.params[key].scale)
            d.scenarios[kind] = s
        return d

    def _apply_geometry(self, sc, seed, draw_id, values, target) -> None:
        g = self.geometry
        c = sc["camera"]
        pos = np.asarray(c["position"], float)
        look = np.asarray(c["look_at"], float)
        up = np.asarray(c["up"], float)
        if "orbit_rad" in g:
            ang = float(g["orbit_rad"].sample(_stream(seed, draw_id, "geometry.orbit_rad")))
            psi = float(_stream(seed, draw_id, "geometry.orbit_axis_rad").uniform(0, 2 * math.pi))
            values["geometry.orbit_rad"], values["geometry.orbit_axis_rad"] = ang, psi
            r = _rot([math.cos(psi), math.sin(psi), 0.0], ang)
            pos, look, up = target + r @ (pos - target), target + r @ (look - target), r @ up
        if "distance_scale" in g:
            s = float(g["distance_scale"].sample(_stream(seed, draw_id, "geometry.distance_scale")))
            values["geometry.distance_scale"] = s
            new = target + s * (pos - target)
            look, pos = look + (new - pos), new
        if "roll_rad" in g:
            a = float(g["roll_rad"].sample(_stream(seed, draw_id, "geometry.roll_rad")))
            values["geometry.roll_rad"] = a
            up = _rot(look - pos, a) @ up
        c["position"], c["look_at"], c["up"] = pos.tolist(), look.tolist(), up.tolist()
        if "focal_scale" in g:
            s = float(g["focal_scale"].sample(_stream(seed, draw_id, "geometry.focal_scale")))
            values["geometry.focal_scale"] = s
            cam = Camera.from_config(c)
            if schema_supports("camera.fx") and schema_supports("camera.fy"):
                c["fx"], c["fy"] = cam.fx * s, cam.fy * s
            else:  # square pixels: the same projection through the vertical field of view
                c["fov_deg"] = math.degrees(2.0 * math.atan(0.5 * c["height"] / (cam.fy * s)))
        if "principal_point_px" in g:
            d = g["principal_point_px"]
            dx = float(d.sample(_stream(seed, draw_id, "geometry.cx_offset_px")))
            dy = float(d.sample(_stream(seed, draw_id, "geometry.cy_offset_px")))
            values["geometry.cx_offset_px"], values["geometry.cy_offset_px"] = dx, dy
            if not any("principal_point" in u for u in self.unapplied):
                cam = Camera.from_config(c)
                c["cx"], c["cy"] = cam.cx + dx, cam.cy + dy

    def _apply_start_offset(self, sc, seed, draw_id, values, px0) -> None:
        """Start offset: the desired trajectory is placed so that its t = 0 point lies the drawn
        distance from the marker's image at the start, in a random direction (the robot always
        starts from the scenario's initial configuration)."""
        if "start_offset_px" not in self.geometry:
            return
        rho = float(
            self.geometry["start_offset_px"].sample(
                _stream(seed, draw_id, "geometry.start_offset_px")
            )
        )
        a = float(_stream(seed, draw_id, "geometry.start_offset_dir_rad").uniform(0, 2 * math.pi))
        values["geometry.start_offset_px"], values["geometry.start_offset_dir_rad"] = rho, a
        y0 = _centroid(px0[1:]) + rho * np.array([math.cos(a), math.sin(a)])
        tr = sc["trajectory"]
        if tr["kind"] == "translation":
            tr["center_px"] = y0.tolist()  # p_d(0) = centre
        elif tr["kind"] == "circle":
            tr["center_px"] = [float(y0[0]), float(y0[1] + tr["radius_px"])]  # y_d(0) = c - (0, r)
        else:  # a trajectory kind this tool does not know yet
            raise _err(f"geometry.start_offset_px: unsupported trajectory kind {tr['kind']!r}")

    def _desired_path(self, sc, px0, n: int | None = None) -> dict:
        """Desired centroid (n, 2) and area (n,) (NaN when the trajectory has none) at n times
        in [0, duration]."""
        n = n or 4 * self.path_samples + 1
        t = np.linspace(0.0, self.duration_s, n)
        tr = sc["trajectory"]
        area0 = _area(px0[1:])
        if tr["kind"] == "translation":
            c = np.asarray(tr.get("center_px") or _centroid(px0[1:]), float)
            amp = np.asarray(tr["amplitude_px"], float)
            w = 2 * math.pi / tr["period_s"]
            xy = np.stack([c[0] + amp[0] * np.sin(w * t), c[1] + amp[1] * (1 - np.cos(w * t))], 1)
            a = (tr.get("area_px2") or area0) * (1 + tr["area_ratio"] * np.sin(0.5 * w * t))
        elif tr["kind"] == "circle":
            c = np.asarray(tr["center_px"], float)
            r, om = tr["radius_px"], tr["omega"]
            xy = np.stack([r * np.sin(om * t) + c[0], -r * np.cos(om * t) + c[1]], 1)
            a = np.full(n, np.nan)
        else:
            raise _err(f"unsupported trajectory kind {tr['kind']!r}")
        return {"t": t, "xy": xy, "area": a, "area0": area0}

    def _check_path(self, sc, cam: Camera, arm: Arm, px0, path):
        ctr0 = _centroid(px0[1:])
        extent0 = float(np.max(np.linalg.norm(px0[1:] - ctr0, axis=1)))
        area = path["area"]
        if np.isfinite(area).any():
            if not (area > 0).all():
                return "path_leaves_image", "the desired area is not positive"
            extent = extent0 * np.sqrt(area / path["area0"])
        else:
            extent = np.full(len(area), extent0)
        xy = path["xy"]
        ok = cam.inside(xy, 0.0)
        ok &= xy[:, 0] - extent >= self.margin_px
        ok &= xy[:, 1] - extent >= self.margin_px
        ok &= xy[:, 0] + extent <= cam.width - self.margin_px
        ok &= xy[:, 1] + extent <= cam.height - self.margin_px
        if not ok.all():
            i = int(np.argmin(ok))
            return (
                "path_leaves_image",
                f"the desired marker leaves the image at t = {path['t'][i]:.2f} s "
                f"(centre {xy[i, 0]:.0f}, {xy[i, 1]:.0f} px)",
            )
        step = max(1, (len(xy) - 1) // self.path_samples)
        idx = list(range(0, len(xy), step))
        z0 = float(cam.to_cam(arm.marker_world(arm.q0)[:1])[0, 2])
        q = arm.q0.copy()
        for i in idx:
            zd = z0 * math.sqrt(path["area0"] / area[i]) if np.isfinite(area[i]) else None
            q_new, res = _ik(arm, cam, q, xy[i], zd)
            if res <= 1.0 and not arm.faces(q_new, cam):
                res = math.inf
            if res > 1.0:  # a local method: try again from the start and spread configurations
                for q_try in _restarts(arm):
                    q_new, res = _ik(arm, cam, q_try, xy[i], zd, iters=80)
                    if res <= 1.0 and arm.faces(q_new, cam):
                        break
                    res = max(res, 1.0 + 1e-9) if res <= 1.0 else res
            q = q_new
            if res > 1.0:
                return (
                    "unreachable",
                    f"no configuration within the joint limits reaches the desired point at "
                    f"t = {path['t'][i]:.2f} s with the marker facing the camera (IK residual "
                    f"{res:.1f} px)",
                )
        return None


#: Restarts of the reachability IK: the start configuration, then configurations spread over
#: the joint ranges (a fixed low-discrepancy set: the check is deterministic).
IK_RESTARTS = 16


def _restarts(arm: Arm):
    yield arm.q0.copy()
    lo = np.where(np.isfinite(arm.lower), arm.lower, -math.pi)
    hi = np.where(np.isfinite(arm.upper), arm.upper, math.pi)
    n = len(lo)
    # Halton sequence (bases 2, 3, 5, 7, 11, ...), shrunk 10 % away from the limits.
    primes = [2, 3, 5, 7, 11, 13, 17, 19, 23, 29, 31, 37][:n]
    for k in range(1, IK_RESTARTS):
        u = np.empty(n)
        for j, b in enumerate(primes):
            f, x, i = 1.0, 0.0, k
            while i:
                f /= b
                x += f * (i % b)
                i //= b
            u[j] = x
        yield lo + (0.05 + 0.9 * u) * (hi - lo)


def _ik(arm: Arm, cam: Camera, q, yd, zd, iters: int = 40):
    """Damped least squares on the marker centre's pixel (and its depth, expressed in pixels,
    when ``zd`` is given), projected onto the joint limits. Returns (q, residual px)."""
    lo = arm.lower + 1e-3
    hi = arm.upper - 1e-3
    local = arm.marker_local[0]
    r = cam.r_cw
    fx, fy, cx, cy = cam.fx, cam.fy, cam.cx, cam.cy
    lam2 = 4.0
    res = math.inf
    for _ in range(iters):
        t = arm.robot.fk(q, arm.link)
        pc = r @ (t[:3, :3] @ local + t[:3, 3]) + cam.t_cw
        x, y, z = float(pc[0]), float(pc[1]), float(pc[2])
        if z <= 1e-6:
            return q, math.inf
        e0 = fx * x / z + cx - yd[0]
        e1 = fy * y / z + cy - yd[1]
        jc = r @ arm.robot.point_jacobian(q, arm.link, local)
        j0 = fx * (jc[0] * z - x * jc[2]) / (z * z)
        j1 = fy * (jc[1] * z - y * jc[2]) / (z * z)
        if zd is None:
            res = math.hypot(e0, e1)
            if res < 0.5:
                return q, res
            # (J J^T + lam2 I)^-1 e by Cramer's rule (2 x 2)
            a, b, d = j0 @ j0 + lam2, j0 @ j1, j1 @ j1 + lam2
            det = a * d - b * b
            w0, w1 = (d * e0 - b * e1) / det, (a * e1 - b * e0) / det
            dq = -(j0 * w0 + j1 * w1)
        else:
            wz = 0.5 * fy / z  # ~px per m at the marker (half weight)
            e2 = wz * (z - zd)
            j2 = wz * jc[2]
            res = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
            if res < 0.5:
                return q, res
            # (J J^T + lam2 I)^-1 e by Cramer's rule (3 x 3, symmetric)
            a00, a01, a02 = float(j0 @ j0) + lam2, float(j0 @ j1), float(j0 @ j2)
            a11, a12, a22 = float(j1 @ j1) + lam2, float(j1 @ j2), float(j2 @ j2) + lam2
            c00 = a11 * a22 - a12 * a12
            c01 = a02 * a12 - a01 * a22
            c02 = a01 * a12 - a02 * a11
            det = a00 * c00 + a01 * c01 + a02 * c02
            c11 = a00 * a22 - a02 * a02
            c12 = a01 * a02 - a00 * a12
            c22 = a00 * a11 - a01 * a01
            w0 = (c00 * e0 + c01 * e1 + c02 * e2) / det
            w1 = (c01 * e0 + c11 * e1 + c12 * e2) / det
            w2 = (c02 * e0 + c12 * e1 + c22 * e2) / det
            dq = -(j0 * w0 + j1 * w1 + j2 * w2)
        n = float(np.sqrt(dq @ dq))
        if n > 0.3:
            dq *= 0.3 / n
        q_new = np.minimum(np.maximum(q + dq, lo), hi)
        if float(np.abs(q_new - q).max()) < 1e-7:
            return q, res
        q = q_new
    return q, res


def _centroid(c: np.ndarray) -> np.ndarray:
    """Diagonal intersection of the quad TL, TR, BR, BL (as uvs_core's quad_centroid)."""
    p, r = c[0], c[2] - c[0]
    q, s = c[1], c[3] - c[1]
    den = r[0] * s[1] - r[1] * s[0]
    if abs(den) < 1e-12:
        return c.mean(0)
    t = ((q - p)[0] * s[1] - (q - p)[1] * s[0]) / den
    return p + r * t


def _area(c: np.ndarray) -> float:
    x, y = c[:, 0], c[:, 1]
    return float(0.5 * abs(np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))))


def _apply_value(sc: dict, key: str, v, scale: bool) -> None:
    if scale:
        base = _get(sc, key)
        if isinstance(base, list):
            _set(sc, key, [float(x) * float(v) for x in base])
        else:
            _set(sc, key, float(base) * float(v))
    else:
        _set(sc, key, v)


def normalize_kind(kind: str) -> str:
    k = _KIND_ALIASES.get(str(kind).strip().lower(), str(kind).strip().lower())
    if k not in CONTROLLER_KINDS:
        raise ValueError(
            f"controllers: unknown controller {kind!r} (known: {', '.join(CONTROLLER_KINDS)})"
        )
    return k


def builtin_envelopes() -> list[str]:
    return sorted(p.stem for p in ENVELOPE_DIR.glob("*.toml"))
