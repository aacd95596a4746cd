"""Real-time factor of the PyBullet lab by camera mode (docs/benchmarks.md, "issue 13").

    python benchmarks/bench_lab.py [--scenario leite-translation] [--duration 10] [--repeat 3]
                                   [--modes full,window+detect,marker]

Runs the scenario (rendered camera, ArUco detection, no recording) ``repeat`` times in each mode,
interleaved, and prints per run the loop's real-time factor (sim s / wall s), the render and
detection time per frame and the tracking metrics; then the medians and the machine's load
average. Modes:

* ``full``: the whole 640×480 image rendered and searched every frame (the lab before issue 13,
  with the RGBA→RGB copy done by OpenCV);
* ``window``: only the image window the scene's visual shapes can reach is rendered
  (`uvs.sim.PinholeCamera.window`), the marker searched in the whole image;
* ``window+detect``: the marker is also searched in that window only (``--scene-window``);
* ``marker``: the default, only the marker window is rendered and searched (the marker and a
  band of the scene around it, `uvs.sim.camera.render_world`'s ``focus``);
* ``process``: as the default, rendering and detection in a worker process.
"""

from __future__ import annotations

import argparse
import os
import statistics

import uvs
from uvs.lab import run_pybullet

MODES = {
    "full": {"render_window": False, "detect_window": False},
    "window": {"render_window": True, "detect_window": False, "marker_window": False},
    "window+detect": {"marker_window": False},
    "marker": {},  # the default: the marker window while nothing records the images
    "process": {"worker": "process"},
}


def _run(sc, duration: float, mode: str) -> dict:
    kw = dict(MODES[mode])
    worker = kw.pop("worker", None)
    if worker is None:
        return run_pybullet(sc, duration=duration, progress=False, summary=False, **kw)
    from uvs.lab import LabRun

    run = LabRun(sc, duration=duration, worker=worker, **kw)
    try:
        run.cam.keep_rgb = False  # nothing records the images
        return run.run(progress=False)
    finally:
        run.close()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="leite-translation")
    ap.add_argument("--duration", type=float, default=10.0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--modes", default="full,window+detect,marker")
    args = ap.parse_args()
    modes = args.modes.split(",")
    unknown = [m for m in modes if m not in MODES]
    if unknown:
        ap.error(f"unknown modes {unknown}; known: {sorted(MODES)}")
    sc = uvs.scenarios.load(args.scenario)
    rtf: dict[str, list[float]] = {m: [] for m in modes}
    loads = [os.getloadavg()[0]]
    for _ in range(args.repeat):
        for mode in modes:
            m = _run(sc, args.duration, mode)
            rtf[mode].append(m["realtime_factor"])
            c, n = m["cost_s"], max(m["frames"], 1)
            print(
                f"{mode:<14} {m['realtime_factor']:5.2f}x real time  wall {m['wall_s']:6.2f} s  "
                f"render {1e3 * c['render'] / n:5.2f} ms/frame  "
                f"detect {1e3 * c['detect'] / n:5.2f} ms/frame  "
                f"rms_px_last {m['rms_px_last']:.4f}  max {m['max_px_last']:.4f}  "
                f"success {m['success']}",
                flush=True,
            )
            loads.append(os.getloadavg()[0])
    print(f"load average (1 min) during the runs: {min(loads):.2f}-{max(loads):.2f}")
    for mode in modes:
        print(f"median {mode:<14} {statistics.median(rtf[mode]):5.2f}x real time")


if __name__ == "__main__":
    main()
