"""Offline identification of the dynamic parameters from a logged trajectory (Rust core).

``uvs.identify(logs, robot)`` answers the question adaptive control leaves open — are the
estimates the real parameters, or only something that tracks? — by batch least squares over a
logged, exciting trajectory with the same Slotine–Li regressor:

* the *base parameters* β = K π (the combinations of the 10-per-body inertial parameters π, plus
  joint friction, that the torques actually determine) are found by QR with column pivoting of
  the regressor stacked at random states;
* accelerations are the symmetric (zero-phase) second difference of the positions, after an
  optional zero-phase Butterworth low-pass (``cutoff_hz``) applied alike to q, q̇ and τ;
* β is estimated by two-step weighted least squares (per-joint weights from the residuals), with
  standard errors, the condition number of the stacked regressor, an optional ridge toward the
  nominal (URDF) parameters, the torque prediction error on held-out samples and a check of
  physical consistency;
* given the adaptive controller's final φ̂, the comparison projects it onto the same base
  parameters (K φ̂) and reports its own held-out torque prediction error.

Exciting trajectories (:func:`design_excitation`: finite Fourier series within the joint limits,
optimised for the condition number) can be run on the Rust plant (:func:`run_excitation_rust`)
or in PyBullet (:func:`run_excitation_pybullet`). Logs are dicts of NumPy arrays (``t`` (N,),
``q``, ``dq``, ``tau`` (N, dof), optionally ``phi_t``, ``phi_hat``) or Parquet files
(:func:`write_parquet`, :func:`read_parquet`; needs ``pyarrow``). See docs/identification.md.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from uvs import _core
from uvs.robot import Robot

__all__ = [
    "Identification",
    "FourierExcitation",
    "identify",
    "base_parameters",
    "design_excitation",
    "run_excitation_rust",
    "run_excitation_pybullet",
    "run_adaptive",
    "scenario_robot",
    "true_parameters",
    "write_parquet",
    "read_parquet",
    "Q_EXCITE",
]

#: Start pose of the built-in exciting trajectories (reduced Gen3, URDF angles of joint_1, 2, 4,
#: 6), well inside the joint limits.
Q_EXCITE = (0.0, 0.5, 0.5, 0.57)


def scenario_robot(scenario) -> Robot:
    """The arm of a scenario (a built-in name, a TOML path or a dict): its URDF chain
    ``base_link`` → ``tip_link`` with the scenario's active and locked joints and the URDF's
    inertial parameters (the nominal model; the Rust plant adds ``robot.payload_kg``)."""
    from uvs import scenarios

    sc = scenarios.load(scenario) if not isinstance(scenario, Mapping) else scenario
    r = sc["robot"]
    return Robot.from_urdf_string(
        scenarios.urdf_text(sc),
        tip_link=r["tip_link"],
        active_joints=r.get("active_joints"),
        locked=r.get("locked") or {},
        base_link=r.get("base_link"),
    )


def _default_robot(robot: Robot | None) -> Robot:
    if robot is None:
        from uvs.robots import gen3_robot

        return gen3_robot(reduced=True)
    if not isinstance(robot, Robot):
        raise ValueError("robot: expected a uvs.Robot (e.g. uvs.robots.gen3_robot(reduced=True))")
    return robot


@dataclass
class Identification:
    """The identified base parameters and their diagnostics (see :func:`identify`)."""

    names: list[str]
    beta: np.ndarray
    std_err: np.ndarray
    covariance: np.ndarray
    beta_nominal: np.ndarray
    projection: np.ndarray
    friction: str
    cond: float
    cond_scaled: float
    sigma: np.ndarray
    n_train: int
    n_holdout: int
    train_error: np.ndarray
    train_error_total: float
    holdout_error: np.ndarray
    holdout_error_total: float
    standard: np.ndarray
    physically_consistent: list[bool]
    adaptive: dict | None = None
    beta_true: np.ndarray | None = None
    options: dict = field(default_factory=dict)

    @property
    def rank(self) -> int:
        return len(self.beta)

    def to_dict(self) -> dict:
        """A JSON-ready dict (arrays as lists, NaN as None)."""

        def conv(v):
            if isinstance(v, np.ndarray):
                return conv(v.tolist())
            if isinstance(v, float):
                return None if not np.isfinite(v) else v
            if isinstance(v, list):
                return [conv(x) for x in v]
            if isinstance(v, dict):
                return {k: conv(x) for k, x in v.items()}
            return v

        out = {k: getattr(self, k) for k in self.__dataclass_fields__}
        out["rank"] = self.rank
        return conv(out)

    def to_json(self, path: str | os.PathLike) -> None:
        Path(path).write_text(json.dumps(self.to_dict(), indent=2) + "\n")


def _log_arrays(logs: Mapping, dof: int):
    for key in ("t", "q", "dq", "tau"):
        if key not in logs:
            raise ValueError(f"logs: missing channel {key!r} (need t, q, dq, tau)")
    t = np.asarray(logs["t"], np.float64).reshape(-1)
    arrs = []
    for key in ("q", "dq", "tau"):
        a = np.asarray(logs[key], np.float64)
        if a.ndim != 2 or a.shape != (t.size, dof):
            raise ValueError(f"logs: {key} must have shape ({t.size}, {dof}), got {a.shape}")
        arrs.append(a)
    return (t, *arrs)


def _final_phi(logs: Mapping) -> np.ndarray | None:
    ph = logs.get("phi_hat")
    if ph is None:
        return None
    ph = np.asarray(ph, np.float64)
    if ph.size == 0:
        return None
    return ph[-1] if ph.ndim == 2 else ph


def identify(
    logs: Mapping | str | os.PathLike,
    robot: Robot | None = None,
    *,
    friction: str = "viscous",
    cutoff_hz: float | None = None,
    stride: int = 1,
    holdout: float = 0.3,
    weighting="per-joint",
    ridge: float = 0.0,
    phi_hat=None,
    params_true=None,
) -> Identification:
    """Identifies the base parameters of ``robot`` (default: the reduced Gen3) from ``logs``.

    ``logs``: a dict with ``t`` (N,), ``q``, ``dq``, ``tau`` (N, dof) — e.g. from
    :func:`run_excitation_rust` or ``uvs.run_rust`` — or the path of a Parquet log
    (:func:`write_parquet`). ``friction``: ``"none"``, ``"viscous"`` or ``"viscous+coulomb"``.
    ``cutoff_hz``: zero-phase low-pass before differentiation (``None``: none — right for
    noise-free positions). ``stride``: decimation. ``holdout``: fraction of the samples, at the
    end, kept out of the fit to measure the torque prediction error. ``weighting``:
    ``"per-joint"`` (two-step WLS), ``"uniform"`` or per-joint noise standard deviations.
    ``ridge``: λ ≥ 0 toward the nominal parameters of ``robot``. ``phi_hat``: an adaptive
    controller's estimate (10 per body; default: the last row of ``logs["phi_hat"]`` if
    present) to compare with. ``params_true``: the true standard parameters, when known (sims),
    for the report. Raises ``ValueError`` naming the argument on bad input.
    """
    if isinstance(logs, str | os.PathLike):
        logs, meta = read_parquet(logs)
        if robot is None and meta.get("scenario_dict") is not None:
            robot = scenario_robot(meta["scenario_dict"])  # the run's own arm
        if params_true is None and meta.get("phi_true") is not None:
            params_true = true_parameters(meta, friction)
    robot = _default_robot(robot)
    if not isinstance(logs, Mapping):
        raise ValueError("logs: expected a mapping of channels or a Parquet path")
    if not isinstance(stride, int) or stride < 1:
        raise ValueError("stride: expected a positive integer")
    t, q, dq, tau = _log_arrays(logs, robot.dof)
    d = _core.identify_log(
        robot._m,
        t,
        q,
        dq,
        tau,
        friction=friction,
        cutoff_hz=cutoff_hz,
        stride=stride,
        holdout=float(holdout),
        weighting=weighting,
        ridge=float(ridge),
    )
    opts = {
        "friction": friction,
        "cutoff_hz": cutoff_hz,
        "stride": stride,
        "holdout": float(holdout),
        "weighting": weighting if isinstance(weighting, str) else np.asarray(weighting).tolist(),
        "ridge": float(ridge),
    }
    res = Identification(
        names=list(d["names"]),
        beta=d["beta"],
        std_err=d["std_err"],
        covariance=d["covariance"],
        beta_nominal=d["beta_nominal"],
        projection=d["projection"],
        friction=d["friction"],
        cond=d["cond"],
        cond_scaled=d["cond_scaled"],
        sigma=d["sigma"],
        n_train=d["n_train"],
        n_holdout=d["n_holdout"],
        train_error=d["train_error"],
        train_error_total=d["train_error_total"],
        holdout_error=d["holdout_error"],
        holdout_error_total=d["holdout_error_total"],
        standard=d["standard"],
        physically_consistent=list(d["physically_consistent"]),
        options=opts,
    )
    n_fric = res.projection.shape[1] - 10 * robot.dof
    if params_true is not None:
        pt = np.asarray(params_true, np.float64).reshape(-1)
        if pt.size == 10 * robot.dof:
            pt = np.concatenate([pt, np.zeros(n_fric)])
        if pt.size != res.projection.shape[1]:
            raise ValueError(f"params_true: expected {10 * robot.dof} or {pt.size} values")
        res.beta_true = res.projection @ pt
    if phi_hat is None:
        phi_hat = _final_phi(logs)
    if phi_hat is not None:
        res.adaptive = compare_adaptive(res, robot, logs, phi_hat)
    return res


def true_parameters(meta: Mapping, friction: str) -> np.ndarray:
    """The log's true standard parameters ``phi_true`` (10 per body) with the plant's viscous
    damping ``damping`` (the Rust plant's ``robot.damping``, PyBullet's ``jointDamping``) as the
    true viscous coefficients and zero Coulomb friction, for ``friction``."""
    pt = np.asarray(meta["phi_true"], np.float64).reshape(-1)
    dof = pt.size // 10
    damping = float(meta.get("damping", 0.0) or 0.0)
    if friction == "none" or "damping" not in meta:
        return pt
    fric = [np.full(dof, damping)]
    if friction == "viscous+coulomb":
        fric.append(np.zeros(dof))
    return np.concatenate([pt, *fric])


def compare_adaptive(res: Identification, robot: Robot, logs: Mapping, phi_hat) -> dict:
    """The adaptive estimate φ̂ projected onto the identified base parameters (β_a = K [φ̂; 0]):
    its difference from β̂ in standard errors and relative to |β̂|, the relative distance
    ``‖β_a − β̂‖/‖β̂‖`` over the rigid-body base parameters (friction is not adapted), and the
    held-out torque prediction error of φ̂ (zero friction: the controller's model) on the same
    samples as the identification's."""
    ph = np.asarray(phi_hat, np.float64).reshape(-1)
    if ph.size != 10 * robot.dof or not np.all(np.isfinite(ph)):
        raise ValueError(f"phi_hat: expected {10 * robot.dof} finite values, got {ph.size}")
    n_fric = res.projection.shape[1] - 10 * robot.dof
    full = np.concatenate([ph, np.zeros(n_fric)])
    beta_a = res.projection @ full
    t, q, dq, tau = _log_arrays(logs, robot.dof)
    o = res.options
    _, _, per, total = _core.identify_predict(
        robot._m,
        t,
        q,
        dq,
        tau,
        full,
        friction=o["friction"],
        cutoff_hz=o["cutoff_hz"],
        stride=o["stride"],
        holdout=o["holdout"],
    )
    scale = np.maximum(np.abs(res.beta), 1e-3 * np.max(np.abs(res.beta)))
    # Friction is not adapted: the distance is over the rigid-body base parameters only.
    rigid = np.abs(res.projection[:, 10 * robot.dof :]).sum(axis=1) == 0
    diff = (beta_a - res.beta)[rigid]
    return {
        "phi_hat": ph,
        "beta_adaptive": beta_a,
        "rigid_body": rigid,
        "difference_in_std_err": (beta_a - res.beta) / res.std_err,
        "relative_difference": (beta_a - res.beta) / scale,
        "relative_distance": float(np.linalg.norm(diff) / np.linalg.norm(res.beta[rigid])),
        "holdout_error": per,
        "holdout_error_total": float(total),
    }


def base_parameters(robot: Robot | None = None, friction: str = "viscous") -> dict:
    """The base parameters of ``robot``: rank, names, and the projection K (β = K π)."""
    return _core.identify_base_parameters(_default_robot(robot)._m, friction)


@dataclass
class FourierExcitation:
    """A finite Fourier series per joint (docs/identification.md), starting at rest at ``q0``."""

    period_s: float
    q0: np.ndarray
    a: np.ndarray
    b: np.ndarray
    cond: float = float("nan")
    cond_initial: float = float("nan")
    torque_ratio: float = float("nan")

    def __call__(self, t):
        """(q, dq, ddq), each (len(t), dof), at times ``t``."""
        return _core.identify_fourier_eval(
            self.period_s, self.q0, self.a, self.b, np.atleast_1d(np.asarray(t, np.float64))
        )

    def to_dict(self) -> dict:
        return {
            "kind": "excitation",
            "period_s": self.period_s,
            "q0": np.asarray(self.q0).tolist(),
            "a": np.asarray(self.a).tolist(),
            "b": np.asarray(self.b).tolist(),
            "cond": self.cond,
        }


def design_excitation(
    robot: Robot | None = None,
    q0=Q_EXCITE,
    *,
    period_s: float = 10.0,
    harmonics: int = 5,
    iterations: int = 300,
    samples: int = 100,
    seed: int = 7,
    friction: str = "viscous",
    margin: float = 0.1,
    velocity_fraction: float = 0.5,
    acceleration: float = 3.0,
    torque_fraction: float = 0.8,
) -> FourierExcitation:
    """An exciting trajectory for ``robot``: Fourier coefficients optimised for the condition
    number of the stacked base regressor, within the joint limits (minus ``margin``), a fraction
    of the velocity and effort limits and ``acceleration`` (rad/s²), starting at rest at ``q0``."""
    robot = _default_robot(robot)
    d = _core.identify_design_excitation(
        robot._m,
        np.asarray(q0, np.float64),
        period_s=float(period_s),
        harmonics=int(harmonics),
        samples=int(samples),
        iterations=int(iterations),
        seed=int(seed),
        friction=friction,
        margin=float(margin),
        velocity_fraction=float(velocity_fraction),
        acceleration=float(acceleration),
        torque_fraction=float(torque_fraction),
    )
    return FourierExcitation(
        d["period_s"], d["q0"], d["a"], d["b"], d["cond"], d["cond_initial"], d["torque_ratio"]
    )


def run_excitation_rust(
    traj: FourierExcitation,
    plant: Robot | None = None,
    nominal: Robot | None = None,
    *,
    duration: float = 20.0,
    dt: float = 1e-3,
    damping: float = 0.0,
    kp: float = 100.0,
    kd: float = 20.0,
) -> dict:
    """Runs ``traj`` on the Rust plant (true model ``plant``, default the reduced Gen3) under
    computed-torque tracking with ``nominal`` (default: ``plant``): {t, q, dq, tau}."""
    plant = _default_robot(plant)
    nominal = plant if nominal is None else _default_robot(nominal)
    return _core.identify_run_excitation(
        plant._m,
        nominal._m,
        traj.period_s,
        traj.q0,
        traj.a,
        traj.b,
        duration=float(duration),
        dt=float(dt),
        damping=float(damping),
        kp=float(kp),
        kd=float(kd),
    )


def run_excitation_pybullet(
    traj: FourierExcitation,
    nominal: Robot | None = None,
    *,
    variant: str = "kinova",
    duration: float = 20.0,
    dt: float = 1e-3,
    damping: float = 0.0,
    kp: float = 100.0,
    kd: float = 20.0,
) -> dict:
    """Runs ``traj`` on the reduced Gen3 in PyBullet (joint_3/5/7 fixed, torque control,
    ``uvs.sim.World``) under computed-torque tracking with ``nominal`` (default: the URDF's
    reduced Gen3): {t, q, dq, tau} with the torque applied at each logged state."""
    from uvs.robots import GEN3_ACTIVE, GEN3_LOCKED, gen3_robot, gen3_urdf
    from uvs.sim.world import World

    nominal = gen3_robot(variant, reduced=True) if nominal is None else _default_robot(nominal)
    steps = int(round(duration / dt)) + 1
    if steps < 3:
        raise ValueError("duration: too short")
    t = np.arange(steps) * dt
    qd, dqd, ddqd = traj(t)
    limits = nominal.joint_limits[:, 2]
    out = {k: np.empty((steps, nominal.dof)) for k in ("q", "dq", "tau")}
    with World(
        gen3_urdf(variant, locked=GEN3_LOCKED), active_joints=GEN3_ACTIVE, dt=dt, damping=damping
    ) as world:
        world.reset(np.asarray(traj.q0, np.float64))
        for k in range(steps):
            q, dq = world.state()
            v = ddqd[k] + kd * (dqd[k] - dq) + kp * (qd[k] - q)
            tau = np.clip(nominal.inverse_dynamics(q, dq, v), -limits, limits)
            out["q"][k], out["dq"][k], out["tau"][k] = q, dq, tau
            world.step(tau)
    return {"t": t, **out}


def run_adaptive(scenario="leite-translation", duration: float | None = None, phi_every=100):
    """Runs a scenario on the Rust plant logging {t, q, dq, tau} every period and the adaptive
    controller's dynamic-parameter estimate ``phi_hat`` (rows at ``phi_t``), with the plant's
    true parameters ``phi_true``."""
    from uvs import scenarios

    sc = scenarios.load(scenario)
    return _core.identify_run_adaptive(
        scenarios.native(sc), scenarios.urdf_text(sc), duration, int(phi_every)
    )


# --- Parquet ---------------------------------------------------------------------------------

_META_KEY = b"uvs"


def write_parquet(logs: Mapping, path: str | os.PathLike, metadata: Mapping | None = None):
    """Writes a joint log as Parquet: columns ``t``, ``q_i``, ``dq_i``, ``tau_i`` and, if the log
    has ``phi_hat`` rows at times ``phi_t``, ``phi_hat_k`` (NaN on the other rows); ``metadata``
    (JSON-able, e.g. ``{"phi_true": [...]}``) goes in the file's key-value metadata."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    t = np.asarray(logs["t"], np.float64).reshape(-1)
    dof = np.asarray(logs["q"]).shape[1]
    t, q, dq, tau = _log_arrays(logs, dof)
    cols = {"t": t}
    for name, arr in (("q", q), ("dq", dq), ("tau", tau)):
        for i in range(dof):
            cols[f"{name}_{i}"] = arr[:, i]
    ph = logs.get("phi_hat")
    if ph is not None and np.asarray(ph).size:
        ph = np.atleast_2d(np.asarray(ph, np.float64))
        pt = np.asarray(logs.get("phi_t", t[-1:]), np.float64).reshape(-1)
        if pt.size != ph.shape[0]:
            raise ValueError("logs: phi_t and phi_hat have different numbers of rows")
        rows = np.clip(np.searchsorted(t, pt - 1e-9), 0, t.size - 1)
        full = np.full((t.size, ph.shape[1]), np.nan)
        full[rows] = ph
        for k in range(ph.shape[1]):
            cols[f"phi_hat_{k}"] = full[:, k]
    meta = {"dof": dof, **(dict(metadata) if metadata else {})}
    table = pa.table(cols)
    table = table.replace_schema_metadata({_META_KEY: json.dumps(meta).encode()})
    pq.write_table(table, str(path))


def read_parquet(path: str | os.PathLike) -> tuple[dict, dict]:
    """Reads a log written by :func:`write_parquet`, or the ``--logs`` file of ``uvs run``
    (`uvs.results.save_logs`, named columns ``q.joint_1``, …): (logs, metadata)."""
    import pyarrow.parquet as pq

    from uvs import results

    p = Path(path)
    if not p.is_file():
        raise ValueError(f"logs: no such file: {p}")
    table = pq.read_table(str(p))
    raw = table.schema.metadata or {}
    if raw.get(b"uvs") == results.FORMAT.encode():
        run_logs, info = results.load_logs(p)
        missing = [c for c in ("t", "q", "dq", "tau") if c not in run_logs]
        if missing:
            raise ValueError(f"logs: {p} has no channel {missing[0]!r}")
        logs = {c: np.asarray(run_logs[c], np.float64) for c in ("t", "q", "dq", "tau")}
        meta = {"dof": logs["q"].shape[1], "run": info}
        sc = info.get("scenario")
        if isinstance(sc, Mapping) and isinstance(sc.get("robot"), Mapping):
            # the run's arm, and its truth when the plant's is the URDF's (no payload)
            meta["scenario"] = sc.get("name")
            meta["scenario_dict"] = sc
            if not float(sc["robot"].get("payload_kg", 0.0) or 0.0):
                try:
                    meta["phi_true"] = scenario_robot(sc).parameters().tolist()
                    meta["damping"] = float(sc["robot"].get("damping", 0.0) or 0.0)
                except (ValueError, OSError):
                    pass  # the URDF is not at hand: identify without a truth to compare
        return logs, meta
    meta = json.loads(raw.get(_META_KEY, b"{}"))
    names = table.column_names
    if "t" not in names:
        raise ValueError(f"logs: {p} has no column 't'")
    t = table.column("t").to_numpy().astype(np.float64)

    def block(prefix):
        ks = sorted(
            (int(c[len(prefix) + 1 :]) for c in names if c.startswith(prefix + "_")),
        )
        if not ks:
            return None
        return np.column_stack([table.column(f"{prefix}_{k}").to_numpy() for k in ks])

    logs = {"t": t}
    for name in ("q", "dq", "tau"):
        b = block(name)
        if b is None:
            raise ValueError(f"logs: {p} has no columns {name}_0, {name}_1, ...")
        logs[name] = b.astype(np.float64)
    ph = block("phi_hat")
    if ph is not None:
        rows = np.all(np.isfinite(ph), axis=1)
        logs["phi_t"] = t[rows]
        logs["phi_hat"] = ph[rows]
    return logs, meta
