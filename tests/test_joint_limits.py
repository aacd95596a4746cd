"""Joint limits: the Rust plant stops a joint at its URDF limit the way PyBullet does
(docs/robustness.md, "Joint limits of the Rust plant"), and the metrics report limits and
margins on both plants."""

from __future__ import annotations

import numpy as np
import pybullet as p

import uvs
from uvs import _core, scenarios
from uvs.robots import lab_urdf
from uvs.sim import World

#: Largest |q_rust − q_pybullet| (rad) over the 2-s push into the limit below (measured: see
#: docs/robustness.md).
Q_TOL = 1e-4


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


def test_the_same_torques_into_a_limit_give_the_same_motion_on_both_plants():
    sc = scenarios.load("leite-translation", {"robot": {"damping": 0.0}})
    j6 = list(uvs.ScenarioController(sc).joint_names).index("joint_6")
    taus, q_pb, dq_pb, (lo, hi, vmax) = _push(sc, j6, 3.0, 2000)
    assert (lo, hi) == (-2.23, 2.23) and vmax > 1.0
    q_rs, dq_rs = _core.sim_plant_rollout(scenarios.native(sc), scenarios.urdf_text(sc), taus)
    # PyBullet: the joint reaches its stop fast (no velocity clamp), crosses it by dt·dq in one
    # step, then rests on it
    assert np.abs(dq_pb[:, j6]).max() > 10 * vmax
    assert q_pb[:, j6].max() > hi and abs(q_pb[-1, j6] - hi) < 1e-6
    err = np.abs(q_rs - q_pb).max()
    assert err < Q_TOL, f"max |q_rust - q_pybullet| = {err:.3g} rad"
    assert abs(q_rs[:, j6].max() - q_pb[:, j6].max()) < Q_TOL
    assert abs(q_rs[-1, j6] - hi) < 1e-6


def test_metrics_report_joint_limits_on_both_plants():
    # leite-translation used to drive joint_6 to -2.53 rad on the Rust plant (limit -2.23)
    sc = scenarios.load("leite-translation")
    logs, m = uvs.run_rust(sc, duration=20.0)
    j6 = list(uvs.ScenarioController(sc).joint_names).index("joint_6")
    assert logs["q"][:, j6].min() > -2.23 - 0.03  # at most one step's penetration
    margin = np.minimum(logs["q"] - (-2.23), 2.23 - logs["q"])[:, j6].min()
    assert m["min_joint_margin"] <= margin + 1e-9
    assert (
        m["joints_within_limits"] == (m["min_joint_margin"] >= -1e-4)
        or not m["joints_within_limits"]
    )
    if not m["joints_within_limits"]:
        assert "left its limits" in m["failure_reason"] or "velocity" in m["failure_reason"]
        assert not m["success"]
