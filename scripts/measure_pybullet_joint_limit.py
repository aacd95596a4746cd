"""What PyBullet does with a URDF joint limit in the lab's setup (docs/robustness.md): joint_6 of
the reduced Gen3 (the lab URDF of leite-translation, `uvs.sim.World`, torque control at 1 kHz)
pushed into its upper limit by a constant torque while a PD holds the other joints.

    python scripts/measure_pybullet_joint_limit.py [TORQUE_NM]

Prints the joints' URDF limits as PyBullet reads them (getJointInfo: lower, upper, effort,
max velocity), the largest speed reached (is the URDF velocity enforced?), and q, dq around the
impact (how far the joint crosses the limit, how it comes back: the ERP of the constraint).
"""

import sys

import numpy as np
import pybullet as p

import uvs
from uvs.robots import lab_urdf
from uvs.sim import World

torque = float(sys.argv[1]) if len(sys.argv) > 1 else 3.0
sc = uvs.scenarios.load("leite-translation")
urdf, _ = lab_urdf(sc["robot"])
active = tuple(uvs.ScenarioController(sc).joint_names)
w = World(urdf, active_joints=active, dt=1e-3, damping=0.0)
for j in w._idx:
    info = p.getJointInfo(w.robot, j, physicsClientId=w.client)
    print(
        f"{info[1].decode()}: lower {info[8]} upper {info[9]} effort {info[10]} "
        f"max velocity {info[11]}"
    )
q0 = np.asarray(sc["robot"]["initial_q"], float)
w.reset(q0)
j6 = active.index("joint_6")
rows = []
for _ in range(3000):
    q, dq = w.state()
    tau = -200.0 * (q - q0) - 20.0 * dq
    tau[j6] = torque
    rows.append((w.t, q[j6], dq[j6]))
    w.step(tau)
w.close()
t, q, dq = np.array(rows).T
hi = 2.23
k = int(np.argmax(q > hi))
print(f"max |dq| {np.abs(dq).max():.4f} rad/s; max q {q.max():.7f} (limit {hi})")
for i in range(k - 2, k + 8):
    pen = q[i] - hi
    ratio = -dq[i + 1] * 1e-3 / pen if pen > 0 else float("nan")
    print(f"t={t[i]:.3f} q={q[i]:.7f} dq={dq[i]:+.5f}  penetration {pen:+.2e}  erp {ratio:.4f}")
print(f"at the end: q={q[-1]:.9f} dq={dq[-1]:.2e}")
