"""Throughput of `uvs sweep` on the Rust plant (docs/benchmarks.md, "Sweeps").

    python benchmarks/bench_sweep.py [--n 1000] [--workers 2] [--ray] [--baseline 100] [--json FILE]

For each built-in scenario: its default envelope (20-s runs, the scenario's controller), ``n``
accepted draws on the local backend, timed end to end by the sweep itself (drawing and checking
every draw, the runs, writing Parquet). With ``--ray``, the same work on a local Ray cluster
(127.0.0.1), timed with and without starting the cluster. Prints runs per minute and the load
average before and after each measurement. ``--baseline K``: first, K 20-s runs of each scenario
through ``uvs.run_rust`` (one thread, full logs) for comparison.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import tempfile
import time
from pathlib import Path

from uvs import scenarios
from uvs.sweep import sweep
from uvs.sweep.envelope import ENVELOPE_DIR


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _load() -> str:
    return " ".join(f"{x:.2f}" for x in os.getloadavg())


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=1000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--ray", action="store_true")
    ap.add_argument("--only", help="one scenario")
    ap.add_argument("--baseline", type=int, default=0, help="also time this many uvs.run_rust")
    ap.add_argument("--json")
    args = ap.parse_args()
    # the scenarios with a default envelope (gen3-excitation, identification before servoing,
    # has no image task to sweep)
    swept = [n for n in scenarios.names() if (ENVELOPE_DIR / f"{n}.toml").is_file()]
    names = [args.only] if args.only else swept
    out = []
    if args.baseline:
        import uvs

        for name in names:
            sc = scenarios.load(name)
            before = _load()
            c0, t0 = _cpu(), time.perf_counter()
            errors = 0
            for i in range(args.baseline):
                try:
                    uvs.run_rust({**sc, "seed": i}, 20.0)
                except uvs.ControllerError:  # a run that fails is still a run
                    errors += 1
            wall, cpu = time.perf_counter() - t0, _cpu() - c0
            rec = {
                "scenario": name,
                "backend": "run_rust, one thread",
                "runs": args.baseline,
                "errors": errors,
                "runs_per_min": round(60 * args.baseline / wall),
                "cpu_ms_per_run": round(1e3 * cpu / args.baseline, 1),
                "load_before": before,
                "load_after": _load(),
            }
            print(json.dumps(rec), flush=True)
            out.append(rec)
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            before = _load()
            p = Path(tmp) / f"{name}-local.parquet"
            c0 = _cpu()
            s = sweep(name, n=args.n, seed=1, out=p, workers=args.workers)
            cpu = (_cpu() - c0) / s["ran"]
            rate = 60 * s["ran"] / s["wall_s"]
            rec = {
                "scenario": name,
                "backend": "local",
                "workers": args.workers,
                "runs": s["ran"],
                "draws": s["draws"],
                "rejected": s["rejected"],
                "wall_s": round(s["wall_s"], 2),
                "runs_per_min": round(rate),
                "cpu_ms_per_run": round(1e3 * cpu, 1),
                "runs_per_min_if_2_cores_free": round(120 / cpu),
                "load_before": before,
                "load_after": _load(),
            }
            print(json.dumps(rec), flush=True)
            out.append(rec)
        if args.ray:
            import ray

            from uvs.sweep.ray_backend import start_local

            t0 = time.perf_counter()
            start_local(num_cpus=args.workers)
            start = time.perf_counter() - t0
            try:
                for name in names:
                    before = _load()
                    p = Path(tmp) / f"{name}-ray.parquet"
                    s = sweep(name, n=args.n, seed=1, out=p, backend="ray")
                    rate = 60 * s["ran"] / s["wall_s"]
                    rec = {
                        "scenario": name,
                        "backend": "ray",
                        "cpus": args.workers,
                        "runs": s["ran"],
                        "wall_s": round(s["wall_s"], 2),
                        "runs_per_min": round(rate),
                        "cluster_start_s": round(start, 1),
                        "load_before": before,
                        "load_after": _load(),
                    }
                    print(json.dumps(rec), flush=True)
                    out.append(rec)
            finally:
                ray.shutdown()
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=2) + "\n")


if __name__ == "__main__":
    main()
