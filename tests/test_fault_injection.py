"""Each ``[[faults]]`` kind and ``camera.drop_rate`` do what docs/robustness.md says in the
PyBullet lab — observed by a controller wrapper that records what the loop hands the law — and
the same as on the Rust plant (crates/uvs-core/tests/faults_runner.rs checks the Rust loop with a
recording law; here both plants are compared through their metrics and logs)."""

from __future__ import annotations

import numpy as np
import pytest

import uvs
from uvs.lab import LabRun


class Recording:
    """A `uvs.ScenarioController` that records (t, frame, q, dq) of every step and, instead of
    the law, holds the arm with a PD on q0: the motion does not depend on the frames, so a run
    with faults can be compared with one without, step by step."""

    def __init__(self, sc):
        self._c = uvs.ScenarioController(sc)
        self._q0 = np.asarray(sc["robot"]["initial_q"], float)
        self.seen: list = []

    def __getattr__(self, name):
        return getattr(self._c, name)

    @property
    def state(self):  # (the law does not run: a fixed desired point for the metrics)
        return {"vision_ok": True, "desired": np.array([320.0, 240.0])}

    def step(self, t, q, dq, frame=None):
        f = None if frame is None else (float(frame[0]), np.array(frame[1], dtype=float))
        self.seen.append((float(t), f, np.array(q, float), np.array(dq, float)))
        return -500.0 * (np.asarray(q) - self._q0) - 40.0 * np.asarray(dq)


def lab_run(sc, duration):
    ctl = Recording(sc)
    run = LabRun(sc, duration=duration, vision="ideal", controller=ctl)
    try:
        m = run.run(progress=False)
    finally:
        run.close()
    return ctl.seen, m, run.logs


def frames(seen):
    return [(t, f[0], f[1]) for t, f, _, _ in seen if f is not None]


SC = "wang-liu-circle"


def test_occlusion_hides_the_frames_exposed_in_its_interval():
    sc = uvs.scenarios.load(
        SC, {"faults": [{"kind": "occlusion", "start_s": 0.5, "duration_s": 0.5}]}
    )
    seen, m, _ = lab_run(sc, 1.5)
    stamps = [tc for _, tc, _ in frames(seen)]
    assert any(tc < 0.5 for tc in stamps) and any(tc >= 1.0 for tc in stamps)
    assert not any(0.5 - 1e-9 <= tc < 1.0 - 1e-9 for tc in stamps)
    rate = sc["camera"]["rate_hz"]
    assert m["frames_lost"] == round(0.5 * rate)
    _, mr = uvs.run_rust(sc, duration=1.5)
    assert mr["frames_lost"] == m["frames_lost"]


def test_frame_faults_alter_one_frame_each():
    clean = uvs.scenarios.load(SC)
    faulty = uvs.scenarios.load(
        SC,
        {
            "faults": [
                {"kind": "outlier", "t_s": 0.3, "offset_px": [300.0, -20.0]},
                {"kind": "repeat_frame", "t_s": 0.6},
                {"kind": "future_frame", "t_s": 0.9, "ahead_s": 0.5},
            ]
        },
    )
    a, _, _ = lab_run(clean, 1.2)
    b, m, _ = lab_run(faulty, 1.2)
    assert len(a) == len(b)
    kinds = []
    for i, ((t, fa, _, _), (_, fb, _, _)) in enumerate(zip(a, b, strict=True)):
        if fa is None and fb is None:
            continue
        if fa is None:  # the repeat: the previous step's frame again
            prev = b[i - 1][1]
            assert prev is not None and fb[0] == prev[0]
            np.testing.assert_array_equal(fb[1], prev[1])
            assert b[i - 1][0] >= 0.6
            kinds.append("repeat")
        elif fb[0] != fa[0]:
            assert t >= 0.9 and abs(fb[0] - (t + 0.5)) < 1e-12
            kinds.append("future")
        elif not np.array_equal(fa[1], fb[1]):
            assert fa[0] >= 0.3
            np.testing.assert_allclose(fb[1] - fa[1], [[300.0, -20.0]] * 4, atol=1e-9)
            kinds.append("outlier")
    assert sorted(kinds) == ["future", "outlier", "repeat"]
    # the first frame captured at/after 0.3 s is the outlier
    first = next(f for f in frames(b) if f[1] >= 0.3)
    base = next(f for f in frames(a) if f[1] >= 0.3)
    np.testing.assert_allclose(first[2] - base[2], [[300.0, -20.0]] * 4, atol=1e-9)


def test_joint_faults_corrupt_one_sample_not_the_plant():
    sc = uvs.scenarios.load(
        SC,
        {
            "faults": [
                {"kind": "wild_joint", "t_s": 0.5, "joint": "joint_4", "offset_rad": 3.0},
                {"kind": "velocity_spike", "t_s": 0.7, "joint": 0, "rad_s": 1000.0},
            ]
        },
    )
    seen, _, logs = lab_run(sc, 1.0)
    ts = np.array([s[0] for s in seen])
    q = np.array([s[2] for s in seen])
    dq = np.array([s[3] for s in seen])
    j4 = list(uvs.ScenarioController(sc).joint_names).index("joint_4")
    k = int(np.argmin(np.abs(ts - 0.5)))
    assert abs(ts[k] - 0.5) < 1e-9
    assert abs(q[k, j4] - q[k - 1, j4] - 3.0) < 0.1 and abs(q[k + 1, j4] - q[k - 1, j4]) < 0.1
    # the logs hold the plant's true state
    row = int(np.argmin(np.abs(logs["t"] - 0.5)))
    assert abs(logs["q"][row, j4] - q[k - 1, j4]) < 0.1
    assert np.sum(dq[:, 0] > 900.0) == 1 and dq[int(np.argmin(np.abs(ts - 0.7))), 0] > 900.0


def test_dropped_frames_are_the_same_on_both_plants():
    sc = uvs.scenarios.load(SC, {"camera": {"drop_rate": 0.5}})
    seen, m, logs = lab_run(sc, 2.0)
    logs_r, mr = uvs.run_rust(sc, duration=2.0)
    assert 0.35 * m["frames"] < m["frames_dropped"] < 0.65 * m["frames"]
    assert m["frames_dropped"] == mr["frames_dropped"] and m["frames"] == mr["frames"]
    # every exposed frame is dropped or delivered, but for those in flight (latency) at the end
    assert m["frames"] - 2 <= len(frames(seen)) + m["frames_dropped"] <= m["frames"]
    other = uvs.scenarios.load(SC, {"camera": {"drop_rate": 0.5}, "seed": sc["seed"] + 1})
    seen2, _, _ = lab_run(other, 2.0)
    assert [f[1] for f in frames(seen2)] != [f[1] for f in frames(seen)]


@pytest.mark.parametrize(
    ("fault", "key"),
    [
        ({"kind": "occlusion", "start_s": 1.0, "duration_s": -1.0}, "faults[0].duration_s"),
        ({"kind": "occlusoin", "start_s": 1.0, "duration_s": 1.0}, "occlusoin"),
        ({"kind": "outlier", "t_s": 1.0}, "offset_px"),
        ({"kind": "wild_joint", "t_s": 1.0, "joint": "joint_3", "offset_rad": 1.0}, "joint_3"),
    ],
)
def test_bad_faults_are_value_errors_naming_the_key(fault, key):
    with pytest.raises(ValueError, match=key.replace("[", r"\[").replace("]", r"\]")):
        uvs.ScenarioController(uvs.scenarios.load(SC, {"faults": [fault]}))


def test_drop_rate_and_success_are_validated():
    with pytest.raises(ValueError, match="drop_rate"):
        uvs.scenarios.load(SC, {"camera": {"drop_rate": 1.0}})
    with pytest.raises(ValueError, match="rms_px_max"):
        uvs.scenarios.load(SC, {"success": {"rms_px_max": -1.0}})
    sc = uvs.scenarios.load(SC)
    assert sc["success"] == {
        "rms_px_max": 1.0,
        "joint_rms_max": 0.01,
        "require_torques_within_limits": True,
        "require_joints_within_limits": True,
    }
    assert sc["camera"]["drop_rate"] == 0.0
