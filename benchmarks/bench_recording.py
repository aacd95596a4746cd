"""What recording costs the PyBullet loop (docs/benchmarks.md, "Recording overhead").

    python benchmarks/bench_recording.py [--duration 5] [--repeat 3]

Runs the demo scenario (leite-translation, rendered camera) ``repeat`` times without and with a
recording (--save), interleaved, and prints per run: the loop's wall time, the time the loop spent
in the dashboard's calls (``cost_s.logging``: the frame copy, the buffered series, the robot
poses; JPEG encoding and the image logging run on the dashboard's worker thread), and the
messages the dashboard sent to Rerun (``rr.log`` + ``rr.send_columns`` calls) against the
``rr.log`` calls one message per scalar — the logging before issue 12 — would have made.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
from pathlib import Path

import numpy as np

import uvs
from uvs.lab import run_pybullet
from uvs.viz import dashboard as dmod


class _Counting(dmod.Dashboard):
    """The dashboard, counting its messages and the scalars handed to log_scalars."""

    calls = {"log": 0, "send_columns": 0, "scalars": 0}

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        log, send = self.rec.log, self.rec.send_columns
        c = _Counting.calls

        def count_log(*x, **y):
            c["log"] += 1
            return log(*x, **y)

        def count_send(*x, **y):
            c["send_columns"] += 1
            return send(*x, **y)

        self.rec.log, self.rec.send_columns = count_log, count_send

    def log_scalars(self, t, values, names=None):
        _Counting.calls["scalars"] += sum(np.asarray(v).size for v in values.values())
        super().log_scalars(t, values, names)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    from uvs import viz

    viz.Dashboard = _Counting  # what uvs.lab._make_dashboard instantiates
    sc = uvs.scenarios.load(uvs.scenarios.DEMO_SCENARIO)
    walls = {"none": [], "save": []}
    shares = []
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for mode in ("none", "save"):
                save = str(Path(tmp) / "bench.rrd") if mode == "save" else None
                m = run_pybullet(sc, duration=args.duration, save=save, progress=False)
                walls[mode].append(m["wall_s"])
                if mode == "save":
                    shares.append(m["cost_s"]["logging"] / m["wall_s"])
                print(
                    f"{mode:<5} wall {m['wall_s']:6.2f} s  logging in the loop "
                    f"{m['cost_s']['logging']:5.2f} s  render {m['cost_s']['render']:5.2f} s"
                )
    c = _Counting.calls
    n = args.repeat
    med = {k: statistics.median(v) for k, v in walls.items()}
    print(f"median loop wall: {med['none']:.2f} s without, {med['save']:.2f} s with a recording")
    print(f"  difference {100 * (med['save'] / med['none'] - 1):+.1f} %")
    print(f"  logging inside the loop: median {100 * statistics.median(shares):.1f} % of its wall")
    msgs = (c["log"] + c["send_columns"]) / n
    per_scalar = c["scalars"] / n
    print(
        f"messages per run: {msgs:.0f} ({c['log'] / n:.0f} rr.log + {c['send_columns'] / n:.0f} "
        f"send_columns); the {per_scalar:.0f} scalars alone would have been {per_scalar:.0f} rr.log"
    )


if __name__ == "__main__":
    main()
