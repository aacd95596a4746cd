"""The figure of docs/identification.md: adaptive estimates against identified parameters.

    pip install ".[docs]"   # matplotlib
    python scripts/identification_figure.py [--out docs/identification.png]

1. Identifies the base parameters of the reduced Gen3 on the Rust plant from the default 20 s
   exciting trajectory with 1 % torque noise (estimate ± standard error).
2. Runs each built-in scenario whose controller adapts the dynamics (leite-translation,
   wang-liu-circle) on the same plant, logging φ̂(t), and projects it onto the same base
   parameters (K φ̂).
3. Plots (a) the relative distance ‖K φ̂(t) − β̂‖/‖β̂‖ over the rigid-body base parameters, and
   (b) every base parameter: identified (± 1.96 SE), adaptive initial and final, relative to the
   identified value. Prints the numbers quoted in the docs.
"""

from __future__ import annotations

import argparse

import numpy as np

import uvs
from uvs import identification as ident
from uvs.robots import gen3_robot

SCENARIOS = ("leite-translation", "wang-liu-circle")


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default="docs/identification.png")
    args = ap.parse_args(argv)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = gen3_robot(reduced=True)
    traj = ident.design_excitation(robot)
    log = ident.run_excitation_rust(traj, robot, duration=20.0)
    rng = np.random.default_rng(1)
    sd = 0.01 * np.sqrt(np.mean(log["tau"] ** 2, axis=0))
    noisy = dict(log, tau=log["tau"] + sd * rng.normal(size=log["tau"].shape))
    res = uvs.identify(noisy, robot, holdout=0.3, params_true=robot.parameters())
    k = res.projection[:, :40]
    rigid = np.abs(res.projection[:, 40:]).sum(axis=1) == 0
    scale = np.maximum(np.abs(res.beta), 1e-3 * np.abs(res.beta).max())
    print(
        f"identified: {res.rank} base parameters, cond {res.cond:.4g}, held-out torque error "
        f"{res.holdout_error_total:.3%}"
    )

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 8))
    idx = np.arange(res.rank)
    ax2.errorbar(
        idx,
        np.zeros(res.rank),
        yerr=1.96 * res.std_err / scale,
        fmt="k_",
        capsize=3,
        label="identified ± 1.96 SE",
    )
    for name, marker in zip(SCENARIOS, ("o", "s"), strict=True):
        run = ident.run_adaptive(name, phi_every=100)
        ba = run["phi_hat"] @ k.T
        dist = np.linalg.norm((ba - res.beta)[:, rigid], axis=1) / np.linalg.norm(res.beta[rigid])
        ax1.plot(run["phi_t"], dist, label=name)
        cmp = ident.compare_adaptive(res, robot, noisy, run["phi_hat"][-1])
        cmp0 = ident.compare_adaptive(res, robot, noisy, run["phi_hat"][0])
        print(
            f"{name}: relative distance initial {dist[0]:.3f} final {dist[-1]:.3f}; held-out "
            f"torque error of φ̂ initial {cmp0['holdout_error_total']:.2%} final "
            f"{cmp['holdout_error_total']:.2%}; final within ±1.96 SE: "
            f"{np.mean(np.abs(cmp['difference_in_std_err'][rigid]) <= 1.96):.0%} of the "
            f"rigid-body base parameters"
        )
        ax2.plot(
            idx[rigid],
            ((ba[-1] - res.beta) / scale)[rigid],
            marker,
            mfc="none",
            label=f"{name}: final K φ̂",
        )
        ax2.plot(
            idx[rigid],
            ((ba[0] - res.beta) / scale)[rigid],
            marker,
            ms=3,
            alpha=0.5,
            label=f"{name}: initial K φ̂",
        )
    ax1.set_xlabel("t (s)")
    ax1.set_ylabel("‖K φ̂(t) − β̂‖ / ‖β̂‖")
    ax1.set_title("(a) adaptive estimate vs identified base parameters (rigid body)")
    ax1.legend()
    ax1.grid(alpha=0.3)
    ax2.set_xlabel("base parameter index")
    ax2.set_ylabel("(β − β̂) / |β̂|")
    ax2.set_yscale("symlog", linthresh=0.01)
    ax2.set_title("(b) every base parameter, relative to the identified value")
    ax2.legend(fontsize=7, ncol=3, loc="upper center", bbox_to_anchor=(0.5, -0.15))
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(args.out, dpi=110)
    print(f"figure written to {args.out}")


if __name__ == "__main__":
    main()
