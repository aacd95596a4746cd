"""The controllers, driven one control period at a time, and batch runs on the Rust plant.

:class:`ScenarioController` builds whichever controller a scenario names — Leite–Lizarralde
(``"leite"``), Wang & Liu (``"wang-liu"``) or the calibrated IBVS baseline (``"ibvs"``) — with
its desired trajectory and initial estimates, exactly as the Rust plant's runner does. The
PyBullet lab drives the same object. :class:`LeiteController`, :class:`WangLiuController` and
:class:`IbvsController` are the same thing restricted to one kind, built from a scenario and
explicit gains.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np

from uvs import _core, scenarios

#: Raised by a controller that cannot continue from valid arguments (a subclass of RuntimeError).
ControllerError = _core.ControllerError
ControllerError.__module__ = "uvs"

#: Raised by :func:`run_rust` on Ctrl-C (a subclass of KeyboardInterrupt): its ``logs`` and
#: ``metrics`` attributes hold the results of what was simulated.
RunInterrupted = _core.RunInterrupted
RunInterrupted.__module__ = "uvs"


class ScenarioController:
    """One scenario's controller (1 kHz, allocation-free in Rust).

    ``step(t, q, dq, frame=None)`` takes the time, the URDF angles and velocities of the
    scenario's active joints (``robot.active_joints``; for the reduced Gen3 joint_1, joint_2,
    joint_4, joint_6) and the newest camera frame — ``None``, or ``(t_capture, corners)`` with the
    marker's corners (4, 2) in px, ordered top-left, top-right, bottom-right, bottom-left — and
    returns the saturated joint torques (n,). Bad arguments raise ``ValueError``; a law that
    cannot continue raises :class:`ControllerError`.
    """

    kind: str | None = None

    def __init__(self, scenario: str | Path | Mapping, *, gains: Mapping | None = None):
        sc = scenarios.load(scenario, {"controller": dict(gains)} if gains else None)
        if self.kind is not None and sc["controller"]["kind"] != self.kind:
            raise ValueError(
                f"scenario: controller kind is {sc['controller']['kind']!r}, expected {self.kind!r}"
            )
        self.scenario = sc
        self.native = scenarios.native(sc)
        self._c = _core.SimController(self.native, scenarios.urdf_text(sc))

    def step(self, t: float, q, dq, frame=None) -> np.ndarray:
        """Joint torques (n,) for one control period."""
        return self._c.step(t, q, dq, frame)

    @property
    def state(self) -> dict:
        """vision_ok, saturated, desired, estimates (and estimate_names), estimate_error,
        lyapunov, tau (and the observer for Leite)."""
        return self._c.state()

    @property
    def dof(self) -> int:
        """Number of active joints."""
        return self._c.dof

    @property
    def joint_names(self) -> list[str]:
        """The active joints (URDF names), in order."""
        return self._c.joint_names

    @property
    def q0(self) -> np.ndarray:
        """The scenario's initial joint angles (URDF convention)."""
        return self._c.q0

    @property
    def tau_limit(self) -> np.ndarray:
        """Torque limits of the active joints (``robot.tau_limit`` or the URDF efforts)."""
        return self._c.tau_limit

    def metrics_accumulator(self, steps: int):
        """The closed-loop metrics of a run of ``steps`` periods (the Rust plant's own)."""
        return self._c.metrics_accumulator(steps)

    def events(self) -> dict[str, int]:
        """What the controller handled without stopping so far: {name: count}
        (`uvs_core::control::servo::Events`)."""
        return self._c.events()

    def fault_injector(self):
        """A fresh injector of the scenario's ``[[faults]]`` (`uvs._core.FaultInjector`)."""
        return self._c.fault_injector()

    @property
    def native_controller(self):
        """The `uvs._core.SimController` behind this object."""
        return self._c

    @property
    def controller_kind(self) -> str:
        return self._c.kind

    @property
    def points(self) -> int:
        """Image points used: 1 (the marker centre) or 4 (its corners); 0 for a joint-space law."""
        return self._c.points

    @property
    def joint_space(self) -> bool:
        """Whether the law tracks joint positions (``joint-tracking``), not image features."""
        return self._c.joint_space

    def joint_trajectory(self) -> dict | None:
        """The exciting trajectory designed for ``[trajectory] kind = "excitation"`` (period_s,
        harmonics, q0, a, b: the Fourier coefficients of docs/identification.md), or None."""
        return self._c.joint_trajectory()

    @property
    def dt(self) -> float:
        return self._c.dt

    def camera(self) -> dict:
        """The scenario's camera model: K, R_cw, t_cw and M = K[R|t]."""
        k, r, t, m = self._c.camera()
        return {"K": k, "R_cw": r, "t_cw": t, "M": m}


class LeiteController(ScenarioController):
    """Leite–Lizarralde Table 1 (scenario kind ``"leite"``)."""

    kind = "leite"

    def __init__(self, scenario="leite-translation", *, gains=None):
        super().__init__(scenario, gains=gains)


class WangLiuController(ScenarioController):
    """Wang & Liu eqs. (11)–(34) (scenario kind ``"wang-liu"``)."""

    kind = "wang-liu"

    def __init__(self, scenario="wang-liu-circle", *, gains=None):
        super().__init__(scenario, gains=gains)


class IbvsController(ScenarioController):
    """Calibrated IBVS + computed torque (scenario kind ``"ibvs"``)."""

    kind = "ibvs"

    def __init__(self, scenario="ibvs-baseline", *, gains=None):
        super().__init__(scenario, gains=gains)


def run_rust(scenario: str | Path | Mapping, duration: float | None = None):
    """Runs a scenario on the Rust plant (true Gen3 dynamics, ideal camera with rate, latency
    and noise). Returns ``(logs, metrics)``: logs maps channel names (t, q, dq, tau, features,
    desired, error_px, area_error, estimates, estimate_error, lyapunov, vision_ok, corners,
    observer_error) to arrays with one row per logged step.

    ``duration`` (default: the scenario's ``duration_s``) must cover at least one control period
    and at most ``uvs.scenarios.MAX_STEPS`` of them (``ValueError`` naming it otherwise). The
    logs grow with the run (one row every ``log_every`` periods), nothing is allocated up front.

    Ctrl-C (SIGINT, in the main thread) stops the run within about 0.1 s and raises
    :class:`RunInterrupted`, a ``KeyboardInterrupt`` whose ``logs`` and ``metrics`` hold the
    results of what was simulated: ``interrupted`` True, ``success`` False, ``steps`` the periods
    run, ``aborted_at_s`` the simulated time reached and ``failure_reason`` ``"aborted at t = …
    s: interrupted (Ctrl-C)"`` (the conventions of an interrupted PyBullet run). Uncaught, it
    stops a script like any Ctrl-C::

        try:
            logs, metrics = uvs.run_rust("wang-liu-circle", 600.0)
        except uvs.RunInterrupted as stop:
            logs, metrics = stop.logs, stop.metrics
    """
    sc = scenarios.load(scenario)
    scenarios.run_steps(sc, duration)
    return _core.sim_run(scenarios.native(sc), scenarios.urdf_text(sc), duration)


__all__ = [
    "ControllerError",
    "IbvsController",
    "LeiteController",
    "RunInterrupted",
    "ScenarioController",
    "WangLiuController",
    "run_rust",
]
