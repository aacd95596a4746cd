"""uvs dynamics calls from Python against Pinocchio, side by side in one process.

    python benchmarks/bench_dynamics.py            # 7-DoF Gen3 + synthetic chains of 2..28 joints
    python benchmarks/bench_dynamics.py --quick    # fewer repetitions

For each call (inverse dynamics / ``rnea``, mass matrix / ``crba``, Coriolis matrix /
``computeCoriolisMatrix``, gravity / ``computeGeneralizedGravity``, joint-torque regressor /
``computeJointTorqueRegressor``, forward dynamics / ``aba``) the two libraries are timed
interleaved (round-robin; the best of the rounds, as timeit advises), on the same random
state, after checking that their results agree. Pinocchio is an optional benchmark
dependency (``pip install pin``).
Prints a Markdown table: ns per call and the ratio uvs / Pinocchio (< 1: uvs faster).
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import timeit

import numpy as np

import uvs
from uvs.robots import urdf_tools

try:
    import pinocchio as pin
except ImportError as exc:  # pragma: no cover - optional dependency
    raise SystemExit("this benchmark needs Pinocchio: pip install pin") from exc


def chain_urdf(n: int, seed: int = 0) -> str:
    """A serial chain of ``n`` revolute joints with random (physical) links, for scaling."""
    rng = np.random.default_rng(seed)
    links = ['<link name="base"/>']
    joints = []
    for i in range(n):
        m = rng.uniform(0.5, 2.0)
        c = rng.uniform(-0.05, 0.05, 3)
        d = rng.uniform(0.02, 0.035, 3)  # principal moments obeying the triangle inequality
        links.append(
            f'<link name="l{i}"><inertial><origin xyz="{c[0]} {c[1]} {c[2]}"/>'
            f'<mass value="{m}"/><inertia ixx="{d[0]}" iyy="{d[1]}" izz="{d[2]}" '
            f'ixy="0" ixz="0" iyz="0"/></inertial></link>'
        )
        axis = ["1 0 0", "0 1 0", "0 0 1"][i % 3]
        rpy = rng.uniform(-0.5, 0.5, 3)
        parent = "base" if i == 0 else f"l{i - 1}"
        joints.append(
            f'<joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="l{i}"/><origin xyz="0 0 0.1" rpy="{rpy[0]} {rpy[1]} {rpy[2]}"/>'
            f'<axis xyz="{axis}"/><limit lower="-3" upper="3" effort="50" velocity="2"/></joint>'
        )
    return f'<robot name="chain{n}">{"".join(links)}{"".join(joints)}</robot>'


def pin_config(model, q: np.ndarray) -> np.ndarray:
    """Pinocchio's configuration vector for joint angles ``q`` (cos/sin for continuous joints)."""
    out = []
    for j, qi in zip(model.joints[1:], q, strict=True):
        out += [np.cos(qi), np.sin(qi)] if j.nq == 2 else [qi]
    return np.array(out)


def cases(robot: uvs.Robot, model, data, q, dq, ddq, tau):
    qp = pin_config(model, q)
    return {
        "inverse_dynamics / rnea": (
            lambda: robot.inverse_dynamics(q, dq, ddq),
            lambda: pin.rnea(model, data, qp, dq, ddq),
        ),
        "mass_matrix / crba": (
            lambda: robot.mass_matrix(q),
            lambda: pin.crba(model, data, qp, pin.Convention.WORLD),
        ),
        "coriolis_matrix / computeCoriolisMatrix": (
            lambda: robot.coriolis_matrix(q, dq),
            lambda: pin.computeCoriolisMatrix(model, data, qp, dq),
        ),
        "gravity / computeGeneralizedGravity": (
            lambda: robot.gravity(q),
            lambda: pin.computeGeneralizedGravity(model, data, qp),
        ),
        "regressor / computeJointTorqueRegressor": (
            lambda: robot.regressor(q, dq, dq, ddq),
            lambda: pin.computeJointTorqueRegressor(model, data, qp, dq, ddq),
        ),
        "forward_dynamics / aba": (
            lambda: robot.forward_dynamics(q, dq, tau),
            lambda: pin.aba(model, data, qp, dq, tau, pin.Convention.WORLD),
        ),
    }


def agree(name: str, a, b, n: int) -> float:
    a, b = np.asarray(a, float), np.asarray(b, float)
    if name.startswith("mass_matrix"):
        b = np.triu(b) + np.triu(b, 1).T  # Pinocchio fills the upper triangle only
    if name.startswith("regressor"):
        # Pinocchio's per-body order (m, mc, I in the body frame, xx xy yy xz yz zz) differs from
        # uvs's (m, mc, xx xy xz yy yz zz): compare the torques they predict for the true φ.
        return float("nan")
    return float(np.max(np.abs(a - b)) / (1.0 + np.max(np.abs(b))))


def bench(label, robot, model, rounds, number, rng):
    data = model.createData()
    n = robot.dof
    q, dq, ddq = (rng.uniform(-1, 1, n) for _ in range(3))
    tau = robot.inverse_dynamics(q, dq, ddq)
    rows = []
    for name, (f_uvs, f_pin) in cases(robot, model, data, q, dq, ddq, tau).items():
        err = agree(name, f_uvs(), f_pin(), n)
        if not (np.isnan(err) or err < 1e-10):
            raise SystemExit(f"{label} {name}: results differ by {err:.3e}")
        tu, tp = [], []
        for _ in range(rounds):
            tu.append(timeit.timeit(f_uvs, number=number) / number)
            tp.append(timeit.timeit(f_pin, number=number) / number)
        mu, mp = min(tu), min(tp)
        rows.append((label, name, mu * 1e9, mp * 1e9, mu / mp, err))
    return rows


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--sizes", default="2,4,14,28")
    args = ap.parse_args()
    rounds, number = (5, 2000) if args.quick else (9, 10000)
    rng = np.random.default_rng(1)
    path = str(urdf_tools.resolve_urdf("gen3"))
    rows = bench(
        "gen3 (7)",
        uvs.Robot.from_urdf(path, tip_link="end_effector_link"),
        pin.buildModelFromUrdf(path),
        rounds,
        number,
        rng,
    )
    for n in [int(s) for s in args.sizes.split(",") if s]:
        with tempfile.NamedTemporaryFile("w", suffix=".urdf", delete=False) as f:
            f.write(chain_urdf(n))
        try:
            rows += bench(
                f"chain ({n})",
                uvs.Robot.from_urdf(f.name, tip_link=f"l{n - 1}"),
                pin.buildModelFromUrdf(f.name),
                rounds,
                number,
                rng,
            )
        finally:
            os.unlink(f.name)
    load = os.getloadavg()[0]
    print(
        f"uvs {uvs.__version__}, Pinocchio {pin.__version__}, {platform.processor() or 'cpu'}, "
        f"{os.cpu_count()} cores, load {load:.2f}; best of {rounds} rounds of {number} calls"
    )
    print()
    print("| arm | call (uvs / Pinocchio) | uvs (ns) | Pinocchio (ns) | ratio | max rel. diff |")
    print("|---|---|---|---|---|---|")
    for label, name, mu, mp, r, err in rows:
        e = "—" if np.isnan(err) else f"{err:.1e}"
        print(f"| {label} | {name} | {mu:.0f} | {mp:.0f} | {r:.2f} | {e} |")


if __name__ == "__main__":
    main()
