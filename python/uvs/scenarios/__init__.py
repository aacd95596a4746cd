"""Scenario files: one TOML document per experiment (robot, camera, controller and gains, initial
estimates, desired trajectory, seed). The schema lives in Rust (`uvs_core::sim::scenario`): every
load is validated there, and defaults are filled in.

* :func:`names` — the built-in scenarios; :func:`path` — the file of one.
* :func:`load` — a built-in name or a TOML path, with optional nested overrides, as a dict.
* :func:`to_toml` — a scenario dict as a complete TOML document.
"""

from __future__ import annotations

import copy
import json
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


def validate(scenario: Mapping) -> dict:
    """Validates a scenario dict in Rust and returns it with every default filled in."""
    try:
        text = json.dumps(scenario, allow_nan=False)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"scenario: not serialisable: {exc}") from exc
    return json.loads(_core.sim_scenario_normalize(text))


def load(name_or_path: str | Path | Mapping, overrides: Mapping | None = None) -> dict:
    """A scenario as a validated dict: a built-in name, a TOML file path, or a dict; ``overrides``
    is a nested dict merged on top (e.g. ``{"controller": {"k_xy": 4.0}, "duration_s": 10}``)."""
    if isinstance(name_or_path, Mapping):
        data = copy.deepcopy(dict(name_or_path))
    else:
        p = Path(name_or_path)
        if p.suffix != ".toml" and not p.exists():
            p = path(str(name_or_path))
        try:
            data = tomllib.loads(p.read_text())
        except FileNotFoundError as exc:
            raise ValueError(f"scenario: no such file {p}") from exc
        except tomllib.TOMLDecodeError as exc:
            raise ValueError(f"scenario: {p}: {exc}") from exc
        _resolve_relative_urdf(data, p.parent)
    if overrides:
        _merge(data, overrides)
    return validate(data)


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
    return _core.sim_scenario_to_toml(json.dumps(scenario, allow_nan=False))


def laws() -> list[tuple[str, str]]:
    """The registered control laws: (``controller.kind``, summary)."""
    return list(_core.sim_laws())


__all__ = [
    "DEMO_DURATION_S",
    "DEMO_SCENARIO",
    "laws",
    "load",
    "names",
    "native",
    "path",
    "to_toml",
    "urdf_text",
    "validate",
]
