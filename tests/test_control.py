"""The controllers from Python: scenarios, ScenarioController, batch runs, the CLI."""

import json
import tomllib

import numpy as np
import pytest

import uvs
from uvs import cli, scenarios

Q0 = uvs.robots.seed_to_urdf([0.2, 0.3, -1.8, 2.1])


def test_builtin_scenarios_load_and_round_trip_through_toml():
    assert {"leite-translation", "wang-liu-circle", "ibvs-baseline"} <= set(scenarios.names())
    for name in scenarios.names():
        sc = scenarios.load(name)
        assert scenarios.load(tomllib.loads(scenarios.to_toml(sc))) == sc


def test_overrides_merge_and_are_validated():
    sc = scenarios.load("leite-translation", {"controller": {"k_xy": 5.0}, "duration_s": 3})
    assert sc["controller"]["k_xy"] == 5.0 and sc["duration_s"] == 3
    assert sc["controller"]["k_a"] == scenarios.load("leite-translation")["controller"]["k_a"]
    with pytest.raises(ValueError, match="dt"):
        scenarios.load("leite-translation", {"dt": 0.0})
    with pytest.raises(ValueError, match="unknown"):
        scenarios.load("no-such-scenario")
    with pytest.raises(ValueError, match="scenario"):
        scenarios.load("leite-translation", {"camera": {"not_a_field": 1}})


@pytest.mark.parametrize(
    "name, limit",
    [
        # the Rust plant stops joints at their limits (as PyBullet); the robust Leite law keeps
        # joint_6 inside them for the whole 40 s
        ("leite-translation", 0.5),
        ("wang-liu-circle", 0.5),
    ],
)
def test_adaptive_controllers_track_on_the_rust_plant(name, limit):
    logs, m = uvs.run_rust(name)
    assert m["rms_px_last"] < limit
    assert m["torque_within_limits"] and m["max_abs_torque"] <= 39.0
    assert m["steps"] == round(scenarios.load(name)["duration_s"] / 1e-3)
    assert logs["tau"].shape == (len(logs["t"]), 4)
    if name == "leite-translation":
        assert m["area_err_rel_last"] < 0.01
        # observer error and the kinematic Lyapunov function settle
        assert np.abs(logs["observer_error"][-100:]).max() < 0.5


def test_miscalibrated_baseline_is_measurably_worse():
    _, adaptive = uvs.run_rust("wang-liu-circle")
    _, base = uvs.run_rust("ibvs-baseline")
    assert base["rms_px_last"] > 2 * adaptive["rms_px_last"]
    _, calibrated = uvs.run_rust(
        scenarios.load("ibvs-baseline", {"estimates": {"focal_error": 0.0}})
    )
    assert calibrated["rms_px_last"] < base["rms_px_last"]


#: Ctrl-C (a SIGINT sent to the process itself after 1.5 s) during `uvs.run_rust`, then a
#: signal handler that raises something else (a timeout), in a fresh interpreter.
_INTERRUPT = """
import json, os, signal, sys, threading, time
import numpy as np
import uvs

sent = []


def sigint():
    sent.append(time.monotonic())
    os.kill(os.getpid(), signal.SIGINT)


threading.Timer(1.5, sigint).start()
try:
    uvs.run_rust("wang-liu-circle", 3000.0)
    sys.exit("not interrupted")
except uvs.RunInterrupted as stop:
    latency = time.monotonic() - sent[0]
    assert isinstance(stop, KeyboardInterrupt)
    logs, m = stop.logs, stop.metrics
    full, _ = uvs.run_rust("wang-liu-circle", m["steps"] * 1e-3)
    same = all(np.array_equal(logs[k], full[k]) for k in full)
    out = {"latency": latency, "message": str(stop), "same": same, "rows": len(logs["t"])}
    out.update({k: m[k] for k in ("steps", "success", "interrupted", "aborted_at_s",
                                   "failure_reason", "rms_px_last")})


def timeout(signum, frame):
    raise TimeoutError("run took too long")


signal.signal(signal.SIGALRM, timeout)
signal.setitimer(signal.ITIMER_REAL, 0.5)
t0 = time.monotonic()
try:
    uvs.run_rust("wang-liu-circle", 3000.0)
except TimeoutError as exc:
    out["timeout"] = [str(exc), time.monotonic() - t0]
print(json.dumps(out))
"""


def test_ctrl_c_stops_run_rust_with_the_partial_results():
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-c", _INTERRUPT], capture_output=True, text=True, timeout=300
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["latency"] < 0.5, out  # one chunk is about 0.1 s of wall time
    assert out["interrupted"] is True and out["success"] is False
    assert 0 < out["steps"] < 3_000_000
    assert out["aborted_at_s"] == pytest.approx(out["steps"] * 1e-3)
    t = out["aborted_at_s"]
    assert out["failure_reason"] == f"aborted at t = {t:.3f} s: interrupted (Ctrl-C)"
    assert out["message"].startswith(f"interrupted at t = {t:.3f} s")
    assert out["rms_px_last"] is None
    # the partial logs are exactly those of a run of the simulated length
    assert out["rows"] == -(-out["steps"] // 10) and out["same"] is True
    # another exception raised by a signal handler propagates as it is, as promptly
    msg, seconds = out["timeout"]
    assert msg == "run took too long" and seconds < 1.0


def test_controller_classes_check_their_kind():
    assert uvs.LeiteController().controller_kind == "leite"
    assert uvs.WangLiuController().points == 1
    assert uvs.IbvsController().dt == 1e-3
    with pytest.raises(ValueError, match="kind"):
        uvs.LeiteController("wang-liu-circle")
    c = uvs.LeiteController(gains={"k_xy": 4.0})
    assert c.scenario["controller"]["k_xy"] == 4.0


def _frame(ctl, q, t):
    """The marker corners in the scenario camera at joint state q (exact projection)."""
    robot = uvs.robots.gen3_robot("kinova", reduced=True)
    pose = robot.fk(q, "target_link")
    h = 0.05
    local = np.array([[-h, h, 0.001], [h, h, 0.001], [h, -h, 0.001], [-h, -h, 0.001]])
    world = local @ pose[:3, :3].T + pose[:3, 3]
    cam = ctl.camera()
    pc = world @ cam["R_cw"].T + cam["t_cw"]
    uv = pc[:, :2] / pc[:, 2:3]
    k = cam["K"]
    return (t, np.column_stack([k[0, 0] * uv[:, 0] + k[0, 2], k[1, 1] * uv[:, 1] + k[1, 2]]))


def test_step_drives_a_python_plant_in_closed_loop():
    """ScenarioController.step against uvs.Robot's forward dynamics, camera at 50 Hz."""
    ctl = uvs.LeiteController()
    robot = uvs.robots.gen3_robot("kinova", reduced=True)
    q, dq = Q0.copy(), np.zeros(4)
    errs = []
    for k in range(6000):
        t = k * 1e-3
        frame = _frame(ctl, q, t) if k % 20 == 0 else None
        tau = ctl.step(t, q, dq, frame)
        assert np.all(np.abs(tau) <= np.array([39, 39, 39, 9]) + 1e-9)
        dq = dq + 1e-3 * robot.forward_dynamics(q, dq, tau)
        q = q + 1e-3 * dq
        st = ctl.state
        if frame is not None:
            centre = np.array(frame[1]).mean(axis=0)
            errs.append(np.linalg.norm(centre - st["desired"][:2]))
    assert st["vision_ok"] and len(st["estimates"]) == 9
    assert max(errs[-50:]) < 2.0, max(errs[-50:])


@pytest.mark.parametrize(
    "kwargs, arg",
    [
        (dict(q=np.zeros(3), dq=np.zeros(4)), "q"),
        (dict(q=Q0, dq=[0, 0, np.nan, 0]), "dq"),
        (dict(q=Q0, dq=np.zeros(4), frame=(0.0, np.zeros((3, 2)))), "frame"),
        (dict(q=Q0, dq=np.zeros(4), frame=(np.inf, np.zeros((4, 2)))), "frame"),
        (dict(q=Q0, dq=np.zeros(4), frame="corners"), "frame"),
        (dict(q=Q0, dq=np.zeros(4), frame=(0.0, np.zeros((4, 2)))), "frame"),
    ],
)
def test_step_rejects_bad_input_with_value_error(kwargs, arg):
    ctl = uvs.LeiteController()
    with pytest.raises(ValueError, match=f"^{arg}"):
        ctl.step(0.0, **kwargs)


def test_cli_lists_shows_and_runs(tmp_path, capsys):
    assert cli.main(["scenarios"]) == 0
    assert "wang-liu-circle" in capsys.readouterr().out
    assert cli.main(["config", "show", "wang-liu-circle"]) == 0
    shown = tomllib.loads(capsys.readouterr().out)
    assert scenarios.load(shown) == scenarios.load("wang-liu-circle")
    out = tmp_path / "m.json"
    argv = ["run", "wang-liu-circle", "--plant", "rust", "--duration", "5", "--metrics", str(out)]
    argv += ["--set", "success.rms_px_max=1e9"]  # (5 s: not yet under 1 px; exit 0 wanted here)
    assert cli.main(argv) == 0
    m = json.loads(out.read_text())
    for key in ("rms_px_last", "max_px_last", "max_abs_torque", "steps", "wall_s"):
        assert key in m
    assert m["steps"] == 5000 and m["realtime_factor"] > 0
    assert cli.main(["run", "no-such", "--plant", "rust"]) == 2
    assert cli.main(["run", "--plant", "rust"]) == 2
