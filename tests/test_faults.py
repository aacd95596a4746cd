"""Faults on both plants (docs/robustness.md): the marker lost 0.5 s and 3 s, 50 % dropped
frames, 1 px of pixel noise, 3 frames of latency, a +300 px outlier, a repeated and a
future-stamped frame, a wild joint sample (+3 rad) and a 1000 rad/s velocity spike — injected by
the scenario's ``[[faults]]`` / ``[camera]`` keys, the same code on the Rust plant and in the
PyBullet lab (rendered camera, ArUco detection).

Each run must finish without an exception or an abort, keep every torque and every joint within
its limits, and have its image error (true projection, the logs' ``error_px``) back under 1 px
within 3 s of the fault's end and below it from then on. A persistent condition (drops, noise,
latency) has no end: the run must succeed by its scenario's criterion instead (rms over the last
20 % < 1 px, limits respected).

The control laws are being made robust in parallel (issue 10): the cases that fail on this
branch are marked xfail (not strict); the lead removes the marks once the robust laws land.
"""

from __future__ import annotations

import numpy as np
import pytest

import uvs
import uvs.lab

DURATION_S = 10.0
FAULT_AT_S = 4.0
RECOVER_S = 3.0
LAW = pytest.mark.xfail(reason="issue 10: law robustness", strict=False)

#: case -> (scenario overrides, end of the fault (s) or None for a persistent condition)
CASES = {
    # the reference: the same check without a fault (a law that fails it fails every case)
    "no_fault": ({}, FAULT_AT_S),
    "marker_lost_0.5s": (
        {"faults": [{"kind": "occlusion", "start_s": FAULT_AT_S, "duration_s": 0.5}]},
        FAULT_AT_S + 0.5,
    ),
    "marker_lost_3s": (
        {"faults": [{"kind": "occlusion", "start_s": 3.0, "duration_s": 3.0}]},
        6.0,
    ),
    "drop_50pct": ({"camera": {"drop_rate": 0.5}}, None),
    "noise_1px": ({"camera": {"noise_px": 1.0}}, None),
    "latency_3_frames": ("latency", None),
    "outlier_300px": (
        {"faults": [{"kind": "outlier", "t_s": FAULT_AT_S, "offset_px": [300.0, 0.0]}]},
        FAULT_AT_S,
    ),
    "repeated_frame": ({"faults": [{"kind": "repeat_frame", "t_s": FAULT_AT_S}]}, FAULT_AT_S),
    "future_frame": (
        {"faults": [{"kind": "future_frame", "t_s": FAULT_AT_S, "ahead_s": 0.1}]},
        FAULT_AT_S,
    ),
    "wild_joint_3rad": (
        {"faults": [{"kind": "wild_joint", "t_s": FAULT_AT_S, "joint": 0, "offset_rad": 3.0}]},
        FAULT_AT_S,
    ),
    "velocity_spike_1000": (
        {"faults": [{"kind": "velocity_spike", "t_s": FAULT_AT_S, "joint": 0, "rad_s": 1000.0}]},
        FAULT_AT_S,
    ),
}

#: (plant, scenario, case) combinations that fail on the infra branch, measured on both plants
#: (issue 10). Leite: a 3-s occlusion, 1 px of noise and a +300 px outlier make it lose track
#: (rms 180-270 px, joints beyond their limits; on PyBullet the outlier run is back under 1 px
#: only at 9.0 s). Wang-Liu (wang-liu-circle) is not under 1 px in 7-10 s even without a fault
#: (2.7-2.8 px: its error rises again after about 5 s and settles late in the 60-s scenario), and
#: 1 px of noise (theta_hat non-finite, t = 3.1 s) and the outlier (a point behind the estimated
#: camera, t = 5.5-5.8 s) abort it. The repeated and future-stamped frame and the joint faults
#: change nothing on either law (the safety layer withholds them: the runs equal the no-fault
#: run).
#: With the robust Wang & Liu default (information filter, issue 11) nothing aborts any more,
#: but the fault-free run is still at 1.9 px at 7 s (it settles under 1 px after about 10.5 s of
#: the 60-s scenario), so every case fails the 7-10 s window on both plants and stays marked.
#: With the offset prior (R9a, issue 10) every Wang & Liu case passes on both plants, and so
#: do the PyBullet Leite noise and outlier cases (measured 2026-12-17, full suite: XPASS);
#: the 3-s occlusion still fails Leite on both plants.
#: With the robust Leite law (merged since) the Rust plant passes 1 px of noise and the +300 px
#: outlier; the 3-s occlusion still loses the track. The PyBullet marks stay (not strict) until
#: those runs are measured one by one.
#: The 3-s occlusion (marked until R8's minimum-jerk transition): the arm held, but R8's
#: exponential blend (T = 1 s) took 3.3 s to bring the 26 px the reference had moved during the
#: occlusion under 1 px (9.2 s on the Rust plant). With the quintic of finite duration the
#: error is under 1 px at 7.0 s on the Rust plant (docs/robustness.md, "Faults"). No case is
#: marked now; the mechanism stays for the next law.
FAILING: set[tuple[str, str, str]] = set()


def _scenario(name: str, case: str) -> dict:
    overrides, _ = CASES[case]
    if overrides == "latency":
        rate = uvs.scenarios.load(name)["camera"]["rate_hz"]
        overrides = {"camera": {"latency_s": 3.0 / rate}}
    return uvs.scenarios.load(name, overrides)


def _run(plant: str, sc: dict):
    if plant == "rust":
        return uvs.run_rust(sc, duration=DURATION_S)
    return uvs.lab.run_pybullet(sc, duration=DURATION_S, progress=False, with_logs=True)


def recovery_time(t: np.ndarray, err: np.ndarray, after: float, tol: float = 1.0) -> float:
    """The first logged time >= ``after`` from which the error stays below ``tol`` to the end
    of the run (inf if it is not below at the end)."""
    t, err = np.asarray(t), np.asarray(err)
    above = np.nonzero((t >= after) & ~(err < tol))[0]
    if above.size == 0:
        return float(t[t >= after][0]) if np.any(t >= after) else float("inf")
    last = above[-1]
    return float(t[last + 1]) if last + 1 < t.size else float("inf")


def test_recovery_time_is_measured_from_the_logs():
    t = np.arange(0.0, 10.0, 0.5)
    err = np.where((t > 4.0) & (t < 6.0), 5.0, 0.2)
    assert recovery_time(t, err, 4.0) == 6.0
    err[-1] = 2.0
    assert recovery_time(t, err, 4.0) == float("inf")
    assert recovery_time(t, np.full_like(t, 0.1), 4.0) == 4.0


def _params():
    out = []
    for plant in ("rust", "pybullet"):
        for name in ("leite-translation", "wang-liu-circle"):
            for case in CASES:
                marks = [LAW] if (plant, name, case) in FAILING else []
                out.append(
                    pytest.param(plant, name, case, marks=marks, id=f"{plant}-{name}-{case}")
                )
    return out


@pytest.mark.parametrize(("plant", "name", "case"), _params())
def test_fault(plant, name, case):
    sc = _scenario(name, case)
    logs, m = _run(plant, sc)  # no exception: a law that gives up is an aborted run
    assert m["aborted_at_s"] is None, m["failure_reason"]
    assert m["torque_within_limits"], m["failure_reason"]
    assert m["joints_within_limits"], (m["min_joint_margin"], m["failure_reason"])
    end = CASES[case][1]
    if end is None:
        assert m["success"], m["failure_reason"]
    else:
        rec = recovery_time(logs["t"], logs["error_px"], end)
        assert rec <= end + RECOVER_S, (
            f"error under 1 px only from t = {rec} s (fault ended at {end} s); "
            f"max after +3 s: {np.max(logs['error_px'][logs['t'] >= end + RECOVER_S]):.3f} px"
        )
    if plant == "rust" and case == "drop_50pct":
        assert 0.4 * m["frames"] < m["frames_dropped"] < 0.6 * m["frames"]
