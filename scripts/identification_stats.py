"""Calibration of the identification's standard errors over noise seeds (docs/identification.md).

    python scripts/identification_stats.py [--seeds 50] [--noise 0.01] [--pybullet]

Designs the default exciting trajectory, runs it for 20 s on the Rust plant (reduced Gen3, URDF
parameters, viscous damping 0.1 N·m·s/rad), checks the noise-free recovery, then adds Gaussian
torque noise of ``--noise`` × each joint's RMS torque for every seed and identifies again. Prints,
per base parameter, the fraction of seeds whose estimate lies within ±1 and ±1.96 reported
standard errors of the truth, and the mean of z² = ((β̂ − β)/SE)² (1 if calibrated). With
``--pybullet``, also runs the trajectory in PyBullet (jointDamping 0.1) and reports the held-out
torque prediction error without and with the torque noise.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import uvs
from uvs import identification as ident
from uvs.robots import gen3_robot


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=50)
    ap.add_argument("--noise", type=float, default=0.01)
    ap.add_argument("--pybullet", action="store_true")
    args = ap.parse_args(argv)
    robot = gen3_robot(reduced=True)
    damping = 0.1
    traj = ident.design_excitation(robot)
    print(f"exciting trajectory: cond {traj.cond:.4g} (best random start {traj.cond_initial:.4g})")
    log = ident.run_excitation_rust(traj, robot, duration=20.0, damping=damping)
    truth = np.concatenate([robot.parameters(), np.full(robot.dof, damping)])
    clean = uvs.identify(log, robot, holdout=0.3, params_true=truth)
    floor = 1e-3 * np.max(np.abs(clean.beta_true))
    rel = np.abs(clean.beta - clean.beta_true) / np.maximum(np.abs(clean.beta_true), floor)
    print(
        f"noise-free: {clean.rank} base parameters, cond {clean.cond:.4g}, largest relative "
        f"error {rel.max():.2e}, held-out torque error {clean.holdout_error_total:.2e}"
    )
    rng = np.random.default_rng(2024)
    sd = args.noise * np.sqrt(np.mean(log["tau"] ** 2, axis=0))
    z = []
    t0 = time.perf_counter()
    for _ in range(args.seeds):
        noisy = dict(log, tau=log["tau"] + sd * rng.normal(size=log["tau"].shape))
        res = uvs.identify(noisy, robot, holdout=0.0, params_true=truth)
        z.append((res.beta - res.beta_true) / res.std_err)
    z = np.array(z)
    wall = time.perf_counter() - t0
    in1 = np.mean(np.abs(z) <= 1.0, axis=0)
    in2 = np.mean(np.abs(z) <= 1.96, axis=0)
    print(f"{args.seeds} seeds, torque noise {args.noise:.1%} of each joint's RMS ({wall:.1f} s)")
    print(f"{'base parameter':<60} {'±1 SE':>6} {'±1.96 SE':>8} {'E[z²]':>6}")
    for name, a, b, m in zip(clean.names, in1, in2, np.mean(z**2, axis=0), strict=True):
        print(f"{name[:60]:<60} {a:6.0%} {b:8.0%} {m:6.2f}")
    print(
        f"all parameters: within ±1 SE {np.mean(np.abs(z) <= 1):.1%} (nominal 68.3 %), "
        f"within ±1.96 SE {np.mean(np.abs(z) <= 1.96):.1%} (nominal 95 %), "
        f"worst parameter within ±1.96 SE in {in2.min():.0%} of the seeds, mean z² "
        f"{np.mean(z**2):.3f} (nominal 1)"
    )

    if args.pybullet:
        pb = ident.run_excitation_pybullet(traj, robot, duration=20.0, damping=damping)
        res = uvs.identify(pb, robot, holdout=0.3, params_true=truth)
        err = np.abs(res.beta - res.beta_true) / np.maximum(np.abs(res.beta_true), floor)
        print(
            f"PyBullet, noise-free: held-out torque error {res.holdout_error_total:.2e}, largest "
            f"relative error vs the URDF (+ jointDamping) {err.max():.2e}"
        )
        sd = args.noise * np.sqrt(np.mean(pb["tau"] ** 2, axis=0))
        noisy = dict(pb, tau=pb["tau"] + sd * rng.normal(size=pb["tau"].shape))
        res = uvs.identify(noisy, robot, holdout=0.3)
        per = ", ".join(f"{e:.2%}" for e in res.holdout_error)
        print(
            f"PyBullet, {args.noise:.1%} torque noise: held-out torque error "
            f"{res.holdout_error_total:.2%} (per joint {per})"
        )


if __name__ == "__main__":
    main()
