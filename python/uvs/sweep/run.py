"""The sweep driver: draws, runs every accepted draw with every requested controller, and
writes one Parquet row per run (and one per rejected draw).

Backends:

* ``local`` + Rust plant — batches of runs go to ``uvs._core.sim_run_batch`` (a rayon pool of
  ``workers`` threads, the GIL released once per batch, metrics only) from one background thread
  while the main thread prepares the next batch;
* ``local`` + PyBullet plant — a pool of ``workers`` processes, one run per task;
* ``ray`` — one Ray task per batch (retried if its worker dies); ``RAY_ADDRESS`` or a local
  cluster.

Output: ``OUT`` (Parquet, rows sorted by ``draw_id`` then ``controller``) and, while a sweep is
running, ``OUT.parts/`` (one Parquet file per flush). Re-running into the same ``OUT`` skips every
run already there; an interrupted sweep (Ctrl-C, a crash) keeps every flushed part.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import math
import os
import shutil
import sys
import time
from collections import Counter
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from uvs import _core
from uvs.sweep.envelope import (
    REJECT_CAUSES,
    Draw,
    Envelope,
    normalize_kind,
)

#: The default ``[success]`` threshold of a scenario (``success.rms_px_max``); the success of a
#: run is the metrics' own ``success`` (uvs_core::sim::metrics::evaluate_success).
RMS_SUCCESS_PX = 1.0

#: Event counters of the controller (uvs_core::control::servo::Events::NAMES), one column each.
EVENT_NAMES = tuple(_core.EVENT_NAMES)

#: Columns that depend on the machine's timing, not on the draw (excluded from determinism).
WALL_CLOCK_COLUMNS = ("wall_s", "realtime_factor")

_ID_COLUMNS = (
    "draw_id",
    "controller",
    "status",
    "success",
    "cause",
    "error",
    "scenario",
    "run_seed",
    "wall_s",
)
_METADATA_KEY = b"uvs.sweep"

RUST_METRICS = {
    "rms_px_last": "float64",
    "max_px_last": "float64",
    "area_err_rel_last": "float64",
    "max_abs_torque": "float64",
    "torque_within_limits": "bool",
    "saturated_steps": "int64",
    "steps": "int64",
    "frames": "int64",
    "frames_lost": "int64",
    "frames_dropped": "int64",
    "joints_within_limits": "bool",
    "min_joint_margin": "float64",
    "aborted_at_s": "float64",
    "failure_reason": "string",
    **{f"events.{k}": "int64" for k in EVENT_NAMES},
}

#: Failure causes of a run, from the parts of its ``failure_reason`` (in report order).
FAILURE_CAUSES = (
    ("error", "error (no metrics)"),
    ("aborted", "aborted at t = "),
    ("rms", "rms_px_last"),
    ("torque limits", "torques beyond"),
    ("joint position limits", "left its limits"),
    ("joint velocity limits", "exceeded its velocity limit"),
)


def failure_causes(reason: str | None) -> list[str]:
    """The causes (`FAILURE_CAUSES` names) of a run's ``failure_reason``, in report order."""
    parts = [p for p in (reason or "").split("; ") if p]
    return [name for name, pat in FAILURE_CAUSES if any(pat in p for p in parts)]


def _success(status: str, m: dict) -> tuple[bool, str | None]:
    """The run's own verdict (the metrics' ``success``); the cause: its failure causes."""
    if status == "error":
        return False, "error"
    if m.get("success"):
        return True, None
    return False, ", ".join(failure_causes(m.get("failure_reason"))) or "unknown"


def _run_row(draw: Draw, kind: str, result: Any, base_name: str) -> dict:
    row: dict[str, Any] = {
        "draw_id": draw.draw_id,
        "controller": kind,
        "scenario": base_name,
        "run_seed": draw.scenarios[kind]["seed"],
    }
    row.update(draw.values)
    if isinstance(result, dict):
        m = {k: v for k, v in result.items() if k not in ("wall_s", "realtime_factor")}
        m = {
            k: v
            for k, v in m.items()
            if isinstance(v, int | float | bool) or v is None or k in ("failure_reason", "error")
        }
        row.update(m)
        row["wall_s"] = float(result.get("wall_s", math.nan))
        # a run stopped mid-run by an error still has its metrics
        row["status"] = "aborted" if result.get("aborted_at_s") is not None else "ok"
        row["error"] = result.get("error")
    else:
        row["status"] = "error"
        row["error"] = str(result)
        row["wall_s"] = math.nan
    ok, cause = _success(row["status"], row)
    row["success"], row["cause"] = ok, cause
    return row


def _rejected_row(draw: Draw, base_name: str) -> dict:
    row = {
        "draw_id": draw.draw_id,
        "controller": None,
        "scenario": base_name,
        "run_seed": None,
        "status": "rejected",
        "success": None,
        "cause": draw.rejected,
        "error": draw.detail,
        "wall_s": None,
    }
    row.update(draw.values)
    return row


# --- Parquet ---------------------------------------------------------------------------------


def _pa():
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError as exc:  # pragma: no cover - a declared dependency
        raise ImportError("uvs sweep writes Parquet through pyarrow: pip install pyarrow") from exc
    return pa, pq


def _table(rows: list[dict], columns: list[str], meta: dict):
    pa, _ = _pa()
    types = {
        "draw_id": pa.int64(),
        "controller": pa.string(),
        "status": pa.string(),
        "success": pa.bool_(),
        "cause": pa.string(),
        "error": pa.string(),
        "scenario": pa.string(),
        "run_seed": pa.int64(),
        "wall_s": pa.float64(),
    }
    types.update(
        {
            k: getattr(
                pa,
                {"float64": "float64", "bool": "bool_", "int64": "int64", "string": "string"}[v],
            )()
            for k, v in RUST_METRICS.items()
        }
    )
    arrays, names = [], []
    extra = sorted({k for r in rows for k in r} - set(columns))
    for col in columns + extra:
        vals = [r.get(col) for r in rows]
        t = types.get(col)
        if t is None:
            non_null = [v for v in vals if v is not None]
            if non_null and all(isinstance(v, str) for v in non_null):
                t = pa.string()
            elif non_null and all(isinstance(v, bool) for v in non_null):
                t = pa.bool_()
            elif all(isinstance(v, int | float) and not isinstance(v, bool) for v in non_null):
                t = pa.float64()
                vals = [None if v is None else float(v) for v in vals]
            else:
                t = pa.string()
                vals = [None if v is None else str(v) for v in vals]
        arrays.append(pa.array(vals, type=t))
        names.append(col)
    table = pa.Table.from_arrays(arrays, names=names)
    return table.replace_schema_metadata({_METADATA_KEY: json.dumps(meta, sort_keys=True)})


def _read_meta(path: Path) -> dict | None:
    _, pq = _pa()
    md = pq.read_schema(path).metadata or {}
    raw = md.get(_METADATA_KEY)
    return json.loads(raw) if raw else None


def _parts_dir(out: Path) -> Path:
    return out.with_name(out.name + ".parts")


def read_results(out: str | Path):
    """The sweep's rows so far (``OUT`` plus any unmerged parts) as one pyarrow Table, sorted."""
    pa, pq = _pa()
    out = Path(out)
    tables = []
    if out.is_file():
        tables.append(pq.read_table(out))
    parts = _parts_dir(out)
    if parts.is_dir():
        tables += [pq.read_table(p) for p in sorted(parts.glob("part-*.parquet"))]
    if not tables:
        return None
    meta = tables[0].schema.metadata
    t = pa.concat_tables(
        [x.replace_schema_metadata(None) for x in tables], promote_options="permissive"
    )
    # Canonical column order and row order: independent of how runs were batched.
    lead = [c for c in _ID_COLUMNS if c in t.column_names]
    rest = sorted(c for c in t.column_names if c not in lead)
    t = t.select(lead + rest)
    if t.num_rows:
        t = t.sort_by([("draw_id", "ascending"), ("controller", "ascending")])
        # A crash between writing OUT and removing the parts leaves rows twice: keep one.
        keys = list(
            zip(t.column("draw_id").to_pylist(), t.column("controller").to_pylist(), strict=True)
        )
        keep = [i for i in range(len(keys)) if i == 0 or keys[i] != keys[i - 1]]
        if len(keep) < len(keys):
            t = t.take(keep)
    return t.replace_schema_metadata(meta)


def _merge(out: Path, meta: dict) -> None:
    """Folds the parts into ``OUT`` (atomically) and removes them."""
    _, pq = _pa()
    t = read_results(out)
    if t is None:
        return
    t = t.replace_schema_metadata({_METADATA_KEY: json.dumps(meta, sort_keys=True)})
    tmp = out.with_name(out.name + ".tmp")
    pq.write_table(t, tmp)
    os.replace(tmp, out)
    shutil.rmtree(_parts_dir(out), ignore_errors=True)


# --- the sweep -------------------------------------------------------------------------------


def _parse_controllers(controllers, env: Envelope) -> list[str]:
    if controllers is None:
        return [env.base["controller"]["kind"]]
    if isinstance(controllers, str):
        controllers = [c for c in controllers.split(",") if c.strip()]
    out = []
    for c in controllers:
        k = normalize_kind(c)
        if k not in out:
            out.append(k)
    if not out:
        raise ValueError("controllers: give at least one controller")
    return out


def sweep(
    envelope: str | Path | Envelope,
    *,
    n: int,
    seed: int,
    out: str | Path,
    controllers: str | list[str] | None = None,
    plant: str = "rust",
    backend: str = "local",
    workers: int | None = None,
    batch_size: int | None = None,
    progress: bool = False,
    on_batch: Callable[[int], None] | None = None,
    ray_address: str | None = None,
    _fault: str | None = None,
) -> dict:
    """Runs ``n`` accepted draws of ``envelope`` (a file, a built-in name or an
    :class:`Envelope`), each with every controller, and writes the rows to ``out`` (Parquet).

    Draw ids start at 0; a draw that cannot be run (target out of view at the start, desired
    path leaving the image, path out of reach) is a ``rejected`` row and the next id is drawn,
    until ``n`` draws are accepted (at most ``50 n + 1000`` ids). Runs already in ``out`` are
    skipped. ``workers``: threads (Rust plant) or processes (PyBullet) of the local backend,
    default the machine's cores. ``on_batch(runs_done)`` is called after each finished batch.

    Returns a summary: draws, accepted, rejected (by cause), runs run now, runs skipped,
    interrupted. Raises ``ValueError`` (naming the argument or envelope key) before any run on
    bad input; a run that fails is a row with status ``"error"``, never an exception. Ctrl-C
    stops cleanly: finished runs are written to ``out`` and ``KeyboardInterrupt`` is re-raised.
    """
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise ValueError(f"n: expected a positive integer, got {n!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ValueError(f"seed: expected a non-negative integer, got {seed!r}")
    if plant not in ("rust", "pybullet"):
        raise ValueError(f"plant: expected 'rust' or 'pybullet', got {plant!r}")
    if backend not in ("local", "ray"):
        raise ValueError(f"backend: expected 'local' or 'ray', got {backend!r}")
    if workers is not None and (
        isinstance(workers, bool) or not isinstance(workers, int) or workers < 1
    ):
        raise ValueError(f"workers: expected a positive integer, got {workers!r}")
    if batch_size is not None and (not isinstance(batch_size, int) or batch_size < 1):
        raise ValueError(f"batch_size: expected a positive integer, got {batch_size!r}")
    out = Path(out)
    if out.suffix != ".parquet":
        raise ValueError(f"out: expected a .parquet path, got {str(out)!r}")
    if out.exists() and not out.is_file():
        raise ValueError(f"out: {str(out)!r} is not a file")
    env = envelope if isinstance(envelope, Envelope) else Envelope.load(envelope)
    kinds = _parse_controllers(controllers, env)
    env.check(kinds)
    workers = workers or os.cpu_count() or 1
    fp = env.fingerprint(seed, plant)
    meta = {
        "envelope": env.name,
        "fingerprint": fp,
        "seed": seed,
        "plant": plant,
        "duration_s": env.duration_s,
        "n": n,
        "base": env.base["name"],
        "params": env.param_columns(),
        "unapplied": env.unapplied,
        "unapplied_columns": env.unapplied_columns(),
        "success": "the scenario's [success]: not aborted, rms_px_last < success.rms_px_max, "
        "torques and joints within their limits",
    }

    done_runs: set[tuple[int, str]] = set()
    rejected_ids: dict[int, str] = {}
    existing = read_results(out)
    if existing is not None:
        old = json.loads((existing.schema.metadata or {}).get(_METADATA_KEY, b"{}"))
        if old.get("fingerprint") != fp:
            raise ValueError(
                f"out: {str(out)!r} holds another sweep (envelope {old.get('envelope')!r}, seed "
                f"{old.get('seed')}, plant {old.get('plant')}); resume needs the same envelope, "
                "seed and plant — choose another --out"
            )
        meta["n"] = max(n, int(old.get("n", n)))
        for d, c, s, cause in zip(
            existing.column("draw_id").to_pylist(),
            existing.column("controller").to_pylist(),
            existing.column("status").to_pylist(),
            existing.column("cause").to_pylist(),
            strict=True,
        ):
            if s == "rejected":
                rejected_ids[d] = cause
            else:
                done_runs.add((d, c))
    columns = list(_ID_COLUMNS) + env.param_columns()
    parts = _parts_dir(out)
    stats = {"draws": 0, "accepted": 0, "rejected": Counter(), "ran": 0, "skipped": 0}

    def draws() -> Iterator[tuple[Draw, list[str]]]:
        max_ids = 50 * n + 1000
        did = 0
        while stats["accepted"] < n and did < max_ids:
            if did in rejected_ids:
                stats["draws"] += 1
                stats["rejected"][rejected_ids[did]] += 1
                did += 1
                continue
            missing = [k for k in kinds if (did, k) not in done_runs]
            if not missing:
                stats["draws"] += 1
                stats["accepted"] += 1
                stats["skipped"] += len(kinds)
                did += 1
                continue
            d = env.draw(seed, did, kinds)
            stats["draws"] += 1
            if d.rejected:
                stats["rejected"][d.rejected] += 1
                if stats["accepted"] == 0 and stats["draws"] >= 200:
                    raise ValueError(
                        f"envelope: the first {stats['draws']} draws were all rejected "
                        f"({dict(stats['rejected'])}): the ranges cannot produce a runnable "
                        "scenario"
                    )
                yield d, []
            else:
                stats["accepted"] += 1
                stats["skipped"] += len(kinds) - len(missing)
                yield d, missing
            did += 1
        stats["exhausted"] = stats["accepted"] < n

    if batch_size is None:
        batch_size = 32 if backend == "ray" else max(4, 16 * workers) if plant == "rust" else 1
    writer = _PartWriter(parts, columns, meta)
    bar = _progress(progress, n * len(kinds))
    t0 = time.perf_counter()
    gen = _batches(draws(), batch_size, env.base["name"], writer, stats)
    # Pre-flight: the first batch is drawn and checked before any run starts (an envelope that
    # rejects everything fails here, writing nothing).
    try:
        first = next(gen, None)
    except ValueError:
        if bar is not None:
            bar.close()
        raise
    pending = [first] if first is not None else []
    runner = (
        _make_runner(plant, backend, workers, env, ray_address, _fault)
        if first is not None
        else _Runner(env)
    )
    interrupted = False
    try:
        for rows in runner.run(pending, gen):
            writer.add(rows)
            stats["ran"] += len(rows)
            if bar is not None:
                bar.n = stats["ran"] + stats["skipped"]
                bar.set_postfix(rejected=sum(stats["rejected"].values()), refresh=False)
                bar.refresh()
            if on_batch is not None:
                on_batch(stats["ran"])
    except KeyboardInterrupt:
        interrupted = True
    finally:
        runner.close()
        if bar is not None:
            bar.close()
        writer.flush()
        _merge(out, meta)
    summary = {
        "out": str(out),
        "draws": stats["draws"],
        "accepted": stats["accepted"],
        "rejected": dict(sorted(stats["rejected"].items())),
        "ran": stats["ran"],
        "skipped": stats["skipped"],
        "exhausted": bool(stats.get("exhausted", False)),
        "interrupted": interrupted,
        "wall_s": time.perf_counter() - t0,
    }
    if interrupted:
        raise KeyboardInterrupt(summary)
    return summary


class _PartWriter:
    """Buffers rows and writes a part file every few seconds (and at the end)."""

    def __init__(self, parts: Path, columns: list[str], meta: dict, every_s: float = 5.0):
        self.parts, self.columns, self.meta, self.every_s = parts, columns, meta, every_s
        self.rows: list[dict] = []
        self.last = time.monotonic()
        self.count = len(list(parts.glob("part-*.parquet"))) if parts.is_dir() else 0

    def add(self, rows: list[dict]) -> None:
        self.rows += rows
        if time.monotonic() - self.last > self.every_s or len(self.rows) >= 20000:
            self.flush()

    def flush(self) -> None:
        self.last = time.monotonic()
        if not self.rows:
            return
        _, pq = _pa()
        self.parts.mkdir(parents=True, exist_ok=True)
        t = _table(self.rows, self.columns, self.meta)
        path = self.parts / f"part-{os.getpid()}-{self.count:06d}.parquet"
        tmp = path.with_suffix(".tmp")
        pq.write_table(t, tmp)
        os.replace(tmp, path)
        self.count += 1
        self.rows = []


def _batches(draws, size: int, base_name: str, writer: _PartWriter, stats) -> Iterator[list]:
    """Groups accepted runs into batches of ``size`` jobs ``(draw, kind, scenario)``; rejected
    draws are written directly."""
    batch: list = []
    for d, kinds in draws:
        if d.rejected:
            writer.add([_rejected_row(d, base_name)])
            continue
        for k in kinds:
            batch.append((d, k))
            if len(batch) >= size:
                yield batch
                batch = []
    if batch:
        yield batch


def _progress(enabled: bool, total: int):
    if not enabled:
        return None
    try:
        from tqdm import tqdm
    except ImportError:  # pragma: no cover - a declared dependency
        return None
    return tqdm(total=total, unit="run", file=sys.stderr, dynamic_ncols=True)


# --- runners ---------------------------------------------------------------------------------


def _urdf_text(sc: dict) -> str:
    """The URDF text of a scenario's robot (``robot.urdf``: a built-in name or a path)."""
    from uvs.scenarios import urdf_text

    return urdf_text(sc)


def _rust_batch(jsons: list[str], urdfs: list[str], duration: float, threads: int) -> list:
    """One batch on the Rust plant; a batch the binding refuses (a scenario it cannot parse)
    falls back to one call per run so that only the bad runs become errors."""
    try:
        return _core.sim_run_batch(jsons, urdfs, duration, threads)
    except ValueError:
        out = []
        for j, u in zip(jsons, urdfs, strict=True):
            try:
                out += _core.sim_run_batch([j], [u], duration, 1)
            except ValueError as exc:
                out.append(str(exc))
        return out


def _pybullet_one(args) -> Any:
    sc, duration = args
    try:
        from uvs.lab import run_pybullet

        return run_pybullet(sc, duration=duration, progress=False)
    except Exception as exc:  # a failed run is a row, never a crashed sweep
        return f"{type(exc).__name__}: {exc}"


def _execute(jobs: list[tuple[str, str | None]], duration: float, plant: str, threads: int) -> list:
    """Runs a batch of ``(scenario JSON, URDF text or None: read it here)`` jobs."""
    if plant == "rust":
        jobs = [(j, u if u is not None else _urdf_text(json.loads(j))) for j, u in jobs]
        return _rust_batch([j for j, _ in jobs], [u for _, u in jobs], duration, threads)
    return [_pybullet_one((json.loads(j), duration)) for j, _ in jobs]


class _Runner:
    def __init__(self, env: Envelope):
        self.env = env
        self._urdf: dict[str, str] = {}

    def jobs(self, batch) -> list[tuple[str, str]]:
        out = []
        for d, k in batch:
            sc = d.scenarios[k]
            key = f"{sc['robot'].get('variant')}|{sc['robot'].get('urdf')}"
            if key not in self._urdf:
                self._urdf[key] = _urdf_text(sc)
            out.append((json.dumps(sc, allow_nan=False), self._urdf[key]))
        return out

    def rows(self, batch, results) -> list[dict]:
        return [
            _run_row(d, k, r, self.env.base["name"])
            for (d, k), r in zip(batch, results, strict=True)
        ]

    def run(self, pending, gen):
        return iter(())

    def close(self) -> None:
        pass


class _LocalRust(_Runner):
    """A background thread calls the batch entry point (GIL released inside) while the main
    thread prepares the next batch: at most two batches in flight."""

    def __init__(self, env, workers):
        super().__init__(env)
        self.workers = workers
        self.pool = cf.ThreadPoolExecutor(max_workers=1, thread_name_prefix="uvs-sweep")

    def run(self, pending, gen):
        inflight: list = []
        source = iter(pending)

        def submit(batch):
            jobs = self.jobs(batch)
            fut = self.pool.submit(_execute, jobs, self.env.duration_s, "rust", self.workers)
            inflight.append((batch, fut))

        for b in source:
            submit(b)
        for b in gen:
            submit(b)
            while len(inflight) >= 2:
                batch, fut = inflight.pop(0)
                yield self.rows(batch, _wait(fut))
        while inflight:
            batch, fut = inflight.pop(0)
            yield self.rows(batch, _wait(fut))

    def close(self):
        # Finished or running batches complete (they cannot be cancelled mid-run; a batch is a
        # fraction of a second); nothing new starts.
        self.pool.shutdown(wait=True, cancel_futures=True)


def _wait(fut):
    while True:
        try:
            return fut.result(timeout=0.2)
        except cf.TimeoutError:
            continue


def _ignore_sigint():
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)


class _LocalProcesses(_Runner):
    """PyBullet runs on a pool of worker processes (one run per task)."""

    def __init__(self, env, workers):
        super().__init__(env)
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=ctx, initializer=_ignore_sigint
        )
        self.workers = workers

    def run(self, pending, gen):
        inflight: dict = {}

        def submit(batch):
            jobs = self.jobs(batch)
            fut = self.pool.submit(_execute, jobs, self.env.duration_s, "pybullet", 1)
            inflight[fut] = batch

        it = iter([*pending])
        for b in it:
            submit(b)
        exhausted = False
        while inflight or not exhausted:
            while not exhausted and len(inflight) < 2 * self.workers:
                b = next(gen, None)
                if b is None:
                    exhausted = True
                    break
                submit(b)
            if not inflight:
                break
            done, _ = cf.wait(list(inflight), timeout=0.5, return_when=cf.FIRST_COMPLETED)
            for fut in done:
                batch = inflight.pop(fut)
                try:
                    res = fut.result()
                except Exception as exc:  # the worker process died: the batch's runs are errors
                    res = [f"worker failed: {type(exc).__name__}: {exc}"] * len(batch)
                yield self.rows(batch, res)

    def close(self):
        self.pool.shutdown(wait=False, cancel_futures=True)


def _make_runner(plant, backend, workers, env, ray_address, fault):
    if backend == "ray":
        from uvs.sweep.ray_backend import RayRunner

        return RayRunner(env, plant, ray_address, fault)
    if plant == "rust":
        return _LocalRust(env, workers)
    return _LocalProcesses(env, workers)


__all__ = [
    "EVENT_NAMES",
    "FAILURE_CAUSES",
    "REJECT_CAUSES",
    "RMS_SUCCESS_PX",
    "WALL_CLOCK_COLUMNS",
    "failure_causes",
    "read_results",
    "sweep",
]
