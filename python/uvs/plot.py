"""Figures of a run (``uvs plot run.parquet --out DIR``), drawn with matplotlib (Agg backend).

:func:`plot_logs` writes, as PNG:

* ``image_trajectory.png`` — the features in the image plane (u right, v down, as the camera
  sees them) against the desired trajectory;
* ``errors.png`` — image error (px) and, for Leite–Lizarralde, the relative area error;
* ``torques.png`` — joint torques, one line per joint;
* ``estimates.png`` — every camera estimate normalised by its initial value;
* ``lyapunov.png`` — the Lyapunov function V;

for a joint-space law (``joint-tracking``, identification before servoing) ``joint_trajectory.png``
— each joint's q against q_d over time — replaces the image trajectory, and ``errors.png`` shows
``‖q_d − q‖`` (rad); each with sim time on the x axis where it applies, and returns their paths.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["FIGURES", "plot_logs", "plot_file"]

#: The figures :func:`plot_logs` writes (file stem -> what it shows).
FIGURES = {
    "image_trajectory": "features in the image plane vs the desired trajectory (a joint-space "
    "law: joint_trajectory, q and q_d over time)",
    "errors": "image error and relative area error over time",
    "torques": "joint torques over time",
    "estimates": "camera estimates normalised by their initial value",
    "lyapunov": "the Lyapunov function V over time",
}


def _pyplot():
    import matplotlib

    matplotlib.use("Agg", force=True)
    import matplotlib.pyplot as plt

    return plt


def plot_logs(
    logs: Mapping[str, Any],
    out_dir: str | os.PathLike,
    *,
    columns: Mapping[str, list[str]] | None = None,
    title: str = "",
    dpi: int = 150,
    joint_space: bool = False,
) -> list[Path]:
    """Write the figures of :data:`FIGURES` for ``logs`` into ``out_dir`` (created if missing;
    its parent must exist). ``columns``: component names per channel (as from
    `uvs.results.load_logs`) for the legends. ``joint_space``: the logs of a joint-space law
    (features and desired are q and q_d): ``joint_trajectory.png`` instead of the image
    trajectory."""
    from uvs.results import channel_columns

    plt = _pyplot()
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise ValueError(f"out_dir: {out} is not a directory")
    if not out.parent.is_dir():
        raise ValueError(f"out_dir: directory {out.parent} does not exist")
    out.mkdir(exist_ok=True)
    for key in ("t", "tau", "error_px"):
        if key not in logs:
            raise ValueError(f"logs: missing channel {key!r}")
    arr = {k: np.asarray(v, dtype=np.float64) for k, v in logs.items()}
    t = arr["t"]
    if t.size == 0:
        raise ValueError("logs: no rows to plot")
    prefix = f"{title}: " if title else ""

    def names(ch: str) -> list[str]:
        cols = (columns or {}).get(ch) or channel_columns(ch, arr[ch].shape)
        return [c.split(".", 1)[1] if "." in c else c for c in cols]

    paths: list[Path] = []

    def save(fig, stem: str) -> None:
        fig.tight_layout()
        p = out / f"{stem}.png"
        fig.savefig(p, dpi=dpi)
        plt.close(fig)
        paths.append(p)

    if joint_space and "features" in arr and "desired" in arr:
        # joint trajectory: q (solid) against q_d (dashed), per joint
        fig, ax = plt.subplots(figsize=(6.5, 3.8))
        f, d = arr["features"].reshape(len(t), -1), arr["desired"].reshape(len(t), -1)
        for j, n in enumerate(names("features")):
            (line,) = ax.plot(t, f[:, j], lw=1.2, label=n)
            ax.plot(t, d[:, j], "--", lw=1.0, color=line.get_color())
        ax.set(xlabel="t (s)", ylabel="q (rad)", title=f"{prefix}joint trajectory (dashed: q_d)")
        ax.legend(fontsize=8, ncol=2)
        save(fig, "joint_trajectory")
    else:
        # image trajectory: u, v pairs of features and desired
        fig, ax = plt.subplots(figsize=(5.5, 4.5))
        if "features" in arr and "desired" in arr:
            f, d = arr["features"], arr["desired"]
            npts = 1 if f.shape[1] == 3 else f.shape[1] // 2
            for i in range(npts):
                lab = "" if npts == 1 else f" {i}"
                ax.plot(f[:, 2 * i], f[:, 2 * i + 1], lw=1.2, label=f"actual{lab}")
                ax.plot(d[:, 2 * i], d[:, 2 * i + 1], "--", lw=1.0, label=f"desired{lab}")
                ax.plot(f[0, 2 * i], f[0, 2 * i + 1], "o", ms=4, color="k")
        elif "corners" in arr:
            c = arr["corners"].reshape(len(t), -1, 2).mean(axis=1)
            ax.plot(c[:, 0], c[:, 1], lw=1.2, label="marker centre")
        ax.invert_yaxis()  # image v grows downwards
        ax.set_aspect("equal", adjustable="datalim")
        ax.set(xlabel="u (px)", ylabel="v (px)", title=f"{prefix}image trajectory")
        ax.legend(fontsize=8)
        save(fig, "image_trajectory")

    # errors: the norm, and for one image point its components (Wang & Liu's Fig. 3b)
    has_area = "area_error" in arr and np.any(arr["area_error"] != 0)
    one_point = (
        not joint_space
        and "features" in arr
        and "desired" in arr
        and arr["features"].reshape(len(t), -1).shape[1] == 2
    )
    rows = 1 + int(has_area) + int(one_point)
    fig, axes = plt.subplots(rows, 1, sharex=True, figsize=(6.5, 2.2 + 1.6 * rows))
    axes = np.atleast_1d(axes)
    axes[0].plot(t, arr["error_px"], lw=1.0)
    ylabel = "joint error ‖q_d − q‖ (rad)" if joint_space else "image error (px)"
    axes[0].set(ylabel=ylabel, title=f"{prefix}tracking errors")
    axes[0].set_yscale("log" if np.all(arr["error_px"] > 0) else "linear")
    row = 1
    if has_area:
        axes[row].plot(t, 100 * arr["area_error"], lw=1.0)
        axes[row].set(ylabel="area error (%)")
        row += 1
    if one_point:
        e = arr["features"].reshape(len(t), 2) - arr["desired"].reshape(len(t), 2)
        axes[row].plot(t, e[:, 0], lw=1.0, label="u − u_d")
        axes[row].plot(t, e[:, 1], lw=1.0, label="v − v_d")
        axes[row].set(ylabel="error (px)")
        axes[row].legend(fontsize=8)
    axes[-1].set(xlabel="t (s)")
    save(fig, "errors")

    # torques
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    tau = arr["tau"].reshape(len(t), -1)
    for j, n in enumerate(names("tau")):
        ax.plot(t, tau[:, j], lw=1.0, label=n)
    ax.set(xlabel="t (s)", ylabel="τ (N·m)", title=f"{prefix}joint torques")
    ax.legend(fontsize=8, ncol=2)
    save(fig, "torques")

    # estimates, normalised by the initial value
    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    est = arr.get("estimates")
    if est is not None and est.size:
        est = est.reshape(len(t), -1)
        e0 = np.where(np.abs(est[0]) > 1e-12, est[0], np.nan)
        for j, n in enumerate(names("estimates")):
            if np.isfinite(e0[j]):
                ax.plot(t, est[:, j] / e0[j], lw=1.0, label=n)
        ax.legend(fontsize=7, ncol=3)
    else:
        ax.text(0.5, 0.5, "no estimates (calibrated controller)", ha="center", va="center")
    ax.set(xlabel="t (s)", ylabel="estimate / initial", title=f"{prefix}parameter estimates")
    save(fig, "estimates")

    # Lyapunov function
    fig, ax = plt.subplots(figsize=(6.5, 3.5))
    if "lyapunov" in arr:
        v = arr["lyapunov"]
        ax.plot(t, v, lw=1.0)
        if np.all(v > 0):
            ax.set_yscale("log")
    ax.set(xlabel="t (s)", ylabel="V", title=f"{prefix}Lyapunov function")
    save(fig, "lyapunov")
    return paths


def plot_file(path: str | os.PathLike, out_dir: str | os.PathLike) -> list[Path]:
    """The figures of a Parquet log written by `uvs.results.save_logs` (``uvs run --logs``)."""
    from uvs.results import load_logs

    logs, info = load_logs(path)
    sc = info.get("scenario") or {}
    title = f"{sc.get('name', Path(path).stem)} ({info.get('plant') or '?'})"
    joint_space = bool((info.get("metrics") or {}).get("joint_space"))
    return plot_logs(logs, out_dir, columns=info["columns"], title=title, joint_space=joint_space)
