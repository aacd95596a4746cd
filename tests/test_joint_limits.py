"""Joint limits: the Rust plant stops a joint at its URDF limit the way PyBullet does
(docs/robustness.md, "Joint limits of the Rust plant"), and the metrics report limits and
margins on both plants."""

from __future__ import annotations

import numpy as np
import pybullet as p
import pytest

import uvs
from uvs import scenarios
from uvs._core import testing
from uvs.lab import LabRun
from uvs.robots import lab_urdf
from uvs.sim import World

#: Largest |q_rust − q_pybullet| (rad) over the 2-s pushes into a limit below: measured
#: 2.5e-10 rad (+3 N·m, upper limit at 27 rad/s), 1.6e-12 rad (−3 N·m, lower limit), and
#: |dq_rust − dq_pybullet| ≤ 1.3e-9 rad/s (docs/robustness.md).
Q_TOL = 1e-8


def _push(sc, joint: int, torque: float, steps: int):
    """PyBullet: a PD on q0 for every joint but ``joint``, which gets a constant torque; returns
    the torque rows applied and the joint states (steps + 1 rows)."""
    urdf, _ = lab_urdf(sc["robot"])
    ctl = uvs.ScenarioController(sc)
    w = World(urdf, active_joints=tuple(ctl.joint_names), dt=sc["dt"], damping=0.0)
    try:
        q0 = np.asarray(sc["robot"]["initial_q"], float)
        w.reset(q0)
        taus, qs, dqs = [], [], []
        for _ in range(steps):
            q, dq = w.state()
            qs.append(q)
            dqs.append(dq)
            tau = -200.0 * (q - q0) - 20.0 * dq
            tau[joint] = torque
            taus.append(tau)
            w.step(tau)
        q, dq = w.state()
        qs.append(q)
        dqs.append(dq)
        info = p.getJointInfo(w.robot, w._idx[joint], physicsClientId=w.client)
        return np.array(taus), np.array(qs), np.array(dqs), (info[8], info[9], info[11])
    finally:
        w.close()


@pytest.mark.parametrize("torque", [3.0, -3.0])
def test_the_same_torques_into_a_limit_give_the_same_motion_on_both_plants(torque):
    sc = scenarios.load("leite-translation", {"robot": {"damping": 0.0}})
    j6 = list(uvs.ScenarioController(sc).joint_names).index("joint_6")
    taus, q_pb, dq_pb, (lo, hi, vmax) = _push(sc, j6, torque, 2000)
    assert (lo, hi) == (-2.23, 2.23) and vmax > 1.0
    limit, sign = (hi, 1.0) if torque > 0 else (lo, -1.0)
    q_rs, dq_rs = testing.sim_plant_rollout(scenarios.native(sc), scenarios.urdf_text(sc), taus)
    # PyBullet: the joint reaches its stop fast (no velocity clamp), crosses it by dt·dq in one
    # step, then rests on it
    assert np.abs(dq_pb[:, j6]).max() > 4 * vmax
    assert (sign * (q_pb[:, j6] - limit)).max() > 1e-3 and abs(q_pb[-1, j6] - limit) < 1e-6
    err = np.abs(q_rs - q_pb).max()
    assert err < Q_TOL, f"max |q_rust - q_pybullet| = {err:.3g} rad"
    assert np.abs(dq_rs - dq_pb).max() < 100 * Q_TOL
    assert abs(q_rs[-1, j6] - limit) < 1e-6


def test_metrics_report_joint_limits_on_both_plants():
    """leite-translation (40 s) drives joint_6 to its lower limit after about 20 s (on this
    branch: the Leite law is made robust elsewhere): both plants stop it there (one step's travel
    beyond it at most) and report the closest approach and the verdict by the same metric. (Once
    the law loses track the two runs diverge, so they are not compared with each other here: the
    rollout test above compares the plants.)"""
    sc = scenarios.load("leite-translation")
    j6 = list(uvs.ScenarioController(sc).joint_names).index("joint_6")
    logs, m = uvs.run_rust(sc)  # the scenario's 40 s
    run = LabRun(sc, vision="ideal")
    try:
        mp = run.run(progress=False)
    finally:
        run.close()
    for lg, metrics in ((logs, m), (run.logs, mp)):
        q = lg["q"]
        # it used to reach -2.53 rad on the Rust plant; now at most one step's travel beyond
        step_travel = sc["dt"] * np.abs(lg["dq"][:, j6]).max()
        assert q[:, j6].min() > -2.23 - step_travel - 1e-9
        margin = np.minimum(q + np.array([np.inf, 2.41, 2.66, 2.23]), 2.23 - q)[:, j6].min()
        assert metrics["min_joint_margin"] <= margin + 1e-12
        assert metrics["joints_within_limits"] is (metrics["min_joint_margin"] >= -1e-4) or (
            "velocity" in metrics["failure_reason"]
        )
    if not m["joints_within_limits"]:
        assert "joint_6 left its limits" in m["failure_reason"] and not m["success"]
