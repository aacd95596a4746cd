"""Run logs as files a researcher keeps: one Parquet table per run, every channel in named columns.

Both plants return their logs as a dict of NumPy arrays with one row per logged step (`run_rust`,
`uvs.lab.run_pybullet`): ``t`` (s), ``q``, ``dq`` (rad, rad/s), ``tau`` (N·m) per active joint,
``features`` and ``desired`` (Leite: centroid u, v and area in px / px²; Wang & Liu: u, v of each
point; joint-tracking: q and q_d per joint, rad), ``error_px`` (joint-tracking: ‖q_d − q‖ in
rad), ``area_error``, ``estimates`` (Leite: â⊥ 6 and â_z 3; Wang & Liu: θ̂ 11),
``estimate_error``, ``lyapunov``, ``vision_ok``, ``corners`` (4 marker corners, u, v each) and
``observer_error`` (u, v).

:func:`save_logs` writes them as a Parquet table whose columns are named after the channel and
the component, e.g. ``q.joint_1``, ``features.u``, ``estimates.a_perp_1``, ``corners.c2.v`` (a
1-wide channel keeps its own name, ``t``, ``error_px``). The table's metadata holds the scenario,
the metrics and the shape of every channel, so :func:`load_logs` returns exactly what was saved.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["channel_columns", "save_logs", "load_logs", "FORMAT"]

#: Format tag written into the Parquet metadata (key ``uvs``).
FORMAT = "uvs-logs/1"

_JOINTS = ("joint_1", "joint_2", "joint_4", "joint_6")


def _component_names(
    channel: str, width: int, kind: str | None, joints: Sequence[str]
) -> list[str]:
    """Names of the ``width`` components of ``channel`` (index strings when unknown)."""
    if channel in ("q", "dq", "tau") and width == len(joints):
        return list(joints)
    if channel in ("features", "desired"):
        if kind == "joint-tracking" and width == len(joints):  # joint positions, rad
            return list(joints)
        if kind == "leite" and width == 3:
            return ["u", "v", "area"]
        if width == 2:
            return ["u", "v"]
        if width % 2 == 0:
            return [f"p{i}.{c}" for i in range(width // 2) for c in ("u", "v")]
    if channel == "corners" and width == 8:
        return [f"c{i}.{c}" for i in range(4) for c in ("u", "v")]
    if channel == "observer_error" and width == 2:
        return ["u", "v"]
    if channel == "estimates":
        if kind == "leite" and width == 9:
            return [f"a_perp_{i + 1}" for i in range(6)] + [f"a_z_{i + 1}" for i in range(3)]
        if kind == "wang-liu" and width == 11:
            return [f"theta_{i + 1}" for i in range(11)]
    return [str(i) for i in range(width)]


def channel_columns(
    channel: str, shape: Sequence[int], kind: str | None = None, joints: Sequence[str] = _JOINTS
) -> list[str]:
    """Column names of a channel with array ``shape`` (rows first): ``[channel]`` for a 1-wide
    channel, else ``channel.component`` for each component (row-major over trailing axes)."""
    width = int(np.prod(shape[1:])) if len(shape) > 1 else 1
    if len(shape) == 1:
        return [channel]
    return [f"{channel}.{c}" for c in _component_names(channel, width, kind, joints)]


def _check_output(path: Path, what: str) -> None:
    if path.is_dir():
        raise ValueError(f"{what}: {path} is a directory")
    parent = path.parent if str(path.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"{what}: directory {parent} does not exist")
    if not os.access(parent, os.W_OK):
        raise ValueError(f"{what}: directory {parent} is not writable")


def save_logs(
    path: str | os.PathLike,
    logs: Mapping[str, Any],
    *,
    scenario: Mapping[str, Any] | None = None,
    metrics: Mapping[str, Any] | None = None,
    plant: str | None = None,
) -> Path:
    """Write ``logs`` (channel -> array with one row per logged step) as a Parquet table."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    _check_output(path, "path")
    if not logs:
        raise ValueError("logs: no channels")
    kind = None
    joints: Sequence[str] = _JOINTS
    if scenario is not None:
        kind = scenario.get("controller", {}).get("kind")
        joints = scenario.get("robot", {}).get("active_joints") or _JOINTS
    arrays = {k: np.asarray(v, dtype=np.float64) for k, v in logs.items()}
    rows = {a.shape[0] if a.ndim else -1 for a in arrays.values()}
    if len(rows) != 1 or -1 in rows:
        raise ValueError(f"logs: channels must share their number of rows, got {sorted(rows)}")
    columns: dict[str, np.ndarray] = {}
    layout: dict[str, dict] = {}
    for name, a in arrays.items():
        cols = channel_columns(name, a.shape, kind, joints)
        flat = a.reshape(a.shape[0], -1)
        for j, c in enumerate(cols):
            columns[c] = np.ascontiguousarray(flat[:, j])
        layout[name] = {"shape": list(a.shape[1:]), "columns": cols}
    meta = {
        "uvs": FORMAT,
        "uvs.layout": json.dumps(layout),
        "uvs.plant": json.dumps(plant),
        "uvs.scenario": json.dumps(scenario, default=str),
        "uvs.metrics": json.dumps(metrics, default=str),
    }
    table = pa.table(columns).replace_schema_metadata(meta)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        pq.write_table(table, tmp)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def load_logs(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Read a table written by :func:`save_logs`: ``(logs, info)`` with the channels in their
    original shapes and ``info`` = {"plant", "scenario", "metrics", "columns"}."""
    import pyarrow.parquet as pq

    path = Path(path)
    if not path.is_file():
        raise ValueError(f"path: no such file {path}")
    try:
        table = pq.read_table(path)
    except Exception as exc:  # pyarrow raises several types for a file that is not Parquet
        raise ValueError(f"path: {path} is not a Parquet file: {exc}") from None
    meta = {k.decode(): v.decode() for k, v in (table.schema.metadata or {}).items()}
    if meta.get("uvs") != FORMAT:
        raise ValueError(f"path: {path} was not written by uvs (no {FORMAT} metadata)")
    layout = json.loads(meta["uvs.layout"])
    logs: dict[str, np.ndarray] = {}
    n = table.num_rows
    for name, spec in layout.items():
        cols = [table.column(c).to_numpy() for c in spec["columns"]]
        if not cols:  # a channel of width 0 (e.g. the estimates of a law that estimates none)
            logs[name] = np.zeros((n, *spec["shape"]), dtype=np.float64)
            continue
        a = np.stack(cols, axis=1) if len(cols) > 1 or spec["shape"] else cols[0]
        logs[name] = np.asarray(a, dtype=np.float64).reshape(n, *spec["shape"])
    info = {
        "plant": json.loads(meta.get("uvs.plant", "null")),
        "scenario": json.loads(meta.get("uvs.scenario", "null")),
        "metrics": json.loads(meta.get("uvs.metrics", "null")),
        "columns": {k: v["columns"] for k, v in layout.items()},
    }
    return logs, info
