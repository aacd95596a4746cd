"""Scenario files: one TOML document per experiment (robot, camera, controller and gains, initial
estimates, desired trajectory, seed). The schema lives in Rust (`uvs_core::sim::scenario`): every
load is validated there, and defaults are filled in.

* :func:`names` — the built-in scenarios; :func:`path` — the file of one.
* :func:`load` — a built-in name or a TOML path, with optional nested overrides, as a dict.
* :func:`to_toml` — a scenario dict as a complete TOML document.
* :func:`run_steps` — the number of control periods of a run, bounded (:data:`MAX_STEPS`).

Errors are ``ValueError``s that name the file, the line and the key when the scenario came from a
TOML file (``scenario: my.toml:12: robot.foo: unknown field ...``).
"""

from __future__ import annotations

import copy
import json
import math
import re
import tomllib
from collections.abc import Mapping
from pathlib import Path

from uvs import _core

_DIR = Path(__file__).resolve().parent

#: The scenario `uvs demo` runs, and for how long (s): one period of its trajectory.
DEMO_SCENARIO = "leite-translation"
DEMO_DURATION_S = 20.0


def names() -> list[str]:
    """Names of the built-in scenarios."""
    return sorted(p.stem for p in _DIR.glob("*.toml"))


def path(name: str) -> Path:
    """The TOML file of a built-in scenario."""
    p = _DIR / f"{name}.toml"
    if not p.is_file():
        raise ValueError(f"scenario: unknown scenario {name!r}; built-in: {', '.join(names())}")
    return p


def _merge(base: dict, over: Mapping) -> dict:
    for key, value in over.items():
        if isinstance(value, Mapping) and isinstance(base.get(key), dict):
            _merge(base[key], value)
        else:
            base[key] = copy.deepcopy(value)
    return base


#: Longest run, in control periods: one hour at the default dt of 1 ms. Both plants keep their
#: logs in memory (the Rust runner allocates them up front), so a run is bounded before it starts.
MAX_STEPS = 3_600_000


def run_steps(scenario: Mapping, duration: float | None = None) -> int:
    """Control periods of a run of ``duration`` s (default: the scenario's ``duration_s``):
    ``round(duration / dt)``. Raises ``ValueError`` naming ``duration`` unless it is finite, at
    least one period ``dt`` and at most :data:`MAX_STEPS` periods."""
    dt = float(scenario.get("dt", 1e-3))
    src = "duration" if duration is not None else "duration_s"
    raw = scenario.get("duration_s") if duration is None else duration
    try:
        d = float(raw)
    except (TypeError, ValueError):
        raise ValueError(f"{src}: expected a number of seconds, got {raw!r}") from None
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f"{src}: must be a positive, finite number of seconds, got {raw!r}")
    if d < dt * (1 - 1e-9):
        raise ValueError(f"{src}: {d:g} s is shorter than one control period (dt = {dt:g} s)")
    steps = round(d / dt)
    if steps > MAX_STEPS:
        raise ValueError(
            f"{src}: {d:g} s is {steps:.3g} control periods of {dt:g} s; at most {MAX_STEPS} "
            f"({MAX_STEPS * dt:g} s) per run"
        )
    return int(steps)


def _json_lines(obj) -> tuple[str, list[tuple]]:
    """JSON text with one value (or key) per line, and the key path of every line (1-based line
    i has path ``paths[i - 1]``): serde's "at line L" then names the key."""
    lines: list[list] = []

    def emit(v, path: tuple, prefix: str) -> None:
        if isinstance(v, Mapping) or isinstance(v, list | tuple):
            items = list(v.items()) if isinstance(v, Mapping) else list(enumerate(v))
            o, c = ("{", "}") if isinstance(v, Mapping) else ("[", "]")
            lines.append([prefix + o, path])
            for i, (k, x) in enumerate(items):
                emit(x, (*path, k), json.dumps(str(k)) + ": " if isinstance(v, Mapping) else "")
                if i + 1 < len(items):
                    lines[-1][0] += ","
            lines.append([c, path])
        else:
            lines.append([prefix + json.dumps(v, allow_nan=False), path])

    emit(obj, (), "")
    return "\n".join(t for t, _ in lines), [p for _, p in lines]


def _dotted(path: tuple) -> str:
    return "".join(f"[{p}]" if isinstance(p, int) else (f".{p}" if i else str(p))
                   for i, p in enumerate(path))  # fmt: skip


def _toml_line(text: str, path: tuple) -> int | None:
    """1-based line of the key ``path`` (or of its table) in TOML ``text``, when written there."""
    keys = [p for p in path if not isinstance(p, int)]
    if not keys:
        return None
    table: list[str] = []
    best = None
    key_re = re.compile(r'^\s*("?)([A-Za-z0-9_\-.]+)\1\s*=')
    for i, raw in enumerate(text.splitlines(), 1):
        line = raw.strip()
        m = re.match(r"^\[\[?\s*([^\]]+?)\s*\]\]?", line)
        if m:
            table = [k.strip().strip('"') for k in m.group(1).split(".")]
            if table == keys and best is None:
                best = i  # the table itself: kept unless the key is found below
            continue
        m = key_re.match(raw)
        if m:
            full = table + [k.strip() for k in m.group(2).split(".")]
            if full == keys[: len(full)] and len(full) == len(keys):
                return i
            if full == keys[: len(full)] and best is None:
                best = i  # an inline table or array holding the key
    return best


def _in(tree, path: tuple) -> bool:
    for k in path:
        if not isinstance(tree, Mapping) or k not in tree:
            return False
        tree = tree[k]
    return True


def _explain(
    exc: ValueError, data: Mapping, source: Path | None, text: str | None, overrides=None
) -> ValueError:
    """The Rust error ``exc`` mapped back to the file, line and key of the scenario."""
    msg = str(exc)
    if msg.startswith("scenario: "):
        msg = msg[len("scenario: ") :]
    path: tuple | None = None
    m = re.search(r" at line (\d+) column \d+$", msg)
    if m:
        _, paths = _json_lines(data)
        line = int(m.group(1))
        msg = msg[: m.start()]
        if 1 <= line <= len(paths):
            path = paths[line - 1]
        u = re.match(r"unknown field `([^`]+)`", msg)
        if u and path is not None and (not path or path[-1] != u.group(1)):
            path = (*path, u.group(1))
    else:
        sections = "robot|camera|controller|estimates|trajectory"
        k = re.match(rf"({sections})[.:]\s*([A-Za-z_]+)?", msg)
        top = re.match(r"(duration_s|dt|log_every|seed|name)\b", msg)
        if k:
            path = (k.group(1),) + ((k.group(2),) if k.group(2) and "." in msg[: k.end()] else ())
        elif top:
            path = (top.group(1),)
    where = ""
    if path and overrides and _in(overrides, tuple(p for p in path if not isinstance(p, int))):
        where = "(override) "
    elif source is not None:
        line = _toml_line(text or "", path) if path else None
        where = f"{source}:{line}: " if line else f"{source}: "
    key = f"{_dotted(path)}: " if path else ""
    if key and msg.startswith(_dotted(path)):
        key = ""
    return ValueError(f"scenario: {where}{key}{msg}")


def validate(
    scenario: Mapping,
    *,
    _source: Path | None = None,
    _text: str | None = None,
    _overrides: Mapping | None = None,
) -> dict:
    """Validates a scenario dict in Rust and returns it with every default filled in."""
    try:
        text, _ = _json_lines(scenario)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"scenario: not serialisable: {exc}") from exc
    try:
        return json.loads(_core.Scenario.from_json(text).to_json())
    except ValueError as exc:
        raise _explain(exc, scenario, _source, _text, _overrides) from None


def load(name_or_path: str | Path | Mapping, overrides: Mapping | None = None) -> dict:
    """A scenario as a validated dict: a built-in name, a TOML file path, or a dict; ``overrides``
    is a nested dict merged on top (e.g. ``{"controller": {"k_xy": 4.0}, "duration_s": 10}``)."""
    source: Path | None = None
    text: str | None = None
    if isinstance(name_or_path, Mapping):
        data = copy.deepcopy(dict(name_or_path))
    else:
        p = Path(name_or_path)
        if p.suffix != ".toml" and not p.exists():
            p = path(str(name_or_path))
        if p.is_dir():
            raise ValueError(f"scenario: {p} is a directory, not a TOML file")
        try:
            text = p.read_text()
            data = tomllib.loads(text)
        except FileNotFoundError:
            raise ValueError(f"scenario: no such file {p}") from None
        except (OSError, UnicodeDecodeError) as exc:
            raise ValueError(f"scenario: cannot read {p}: {exc}") from None
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"scenario: {p}: {exc}") from None
        source = p
        _resolve_relative_urdf(data, p.parent)
    if overrides:
        _merge(data, overrides)
    return validate(data, _source=source, _text=text, _overrides=overrides)


def _resolve_relative_urdf(data: dict, base: Path) -> None:
    """A ``robot.urdf`` path relative to the scenario file becomes absolute."""
    robot = data.get("robot")
    if not isinstance(robot, dict) or not isinstance(robot.get("urdf"), str):
        return
    from uvs.robots.urdf_tools import builtin_names

    name = robot["urdf"]
    if name in builtin_names():
        return
    q = Path(name).expanduser()
    if not q.is_absolute():
        robot["urdf"] = str((base / q).resolve())


def native(scenario: Mapping) -> _core.Scenario:
    """The scenario parsed and validated once by Rust (what the controllers and runs take)."""
    if isinstance(scenario, _core.Scenario):
        return scenario
    try:
        text = json.dumps(scenario, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"scenario: not serialisable: {exc}") from exc
    return _core.Scenario.from_json(text)


def urdf_text(scenario: Mapping) -> str:
    """The text of the scenario's URDF (``robot.urdf``: a built-in name or a path)."""
    from uvs.robots.urdf_tools import resolve_urdf

    return resolve_urdf(scenario["robot"].get("urdf", "gen3")).read_text()


def to_toml(scenario: Mapping) -> str:
    """The scenario as a complete TOML document (defaults included)."""
    return _core.Scenario.from_json(json.dumps(scenario, allow_nan=False)).to_toml()


def laws() -> list[tuple[str, str]]:
    """The registered control laws: (``controller.kind``, summary)."""
    return list(_core.sim_laws())


__all__ = [
    "DEMO_DURATION_S",
    "DEMO_SCENARIO",
    "MAX_STEPS",
    "laws",
    "load",
    "names",
    "native",
    "path",
    "run_steps",
    "to_toml",
    "urdf_text",
    "validate",
]
