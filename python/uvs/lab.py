"""Closed-loop scenario runs in the PyBullet lab (``uvs run --plant pybullet``, ``uvs demo``).

`run_pybullet` turns a scenario (the dict of ``uvs.scenarios.load``) into

* a `uvs.sim.World` with the scenario's Gen3 variant, joint_3/5/7 locked as fixed joints,
  torque control at ``dt`` (1 kHz), viscous damping ``robot.damping``, reset to
  ``robot.initial_theta`` (seed convention, mapped with `uvs.robots.seed_to_urdf`);
* the ArUco marker on ``robot.target_link`` and a `uvs.sim.CameraStream` from the ``[camera]``
  table (rate, latency, pixel noise), rendered with PyBullet's tiny renderer and detected with
  OpenCV: the controller sees *only* the detected corners;
* the scenario's controller and desired trajectory, built in Rust (`uvs.ScenarioController`,
  exactly as the Rust runner builds them);
* metrics from the *true* projection of the marker (PyBullet link state and the exact camera
  model), and optionally a Rerun recording / live viewer.

Image coordinates. The scenario (and the Rust plant, and therefore the controller and its
desired trajectory) use the pinhole ``cx = W/2, cy = H/2`` with integer pixel coordinates at
pixel centres. The tiny renderer's pixel grid is offset from that by the measured
(o_u, o_v) = (0, −1) px (docs/lab.md): its images have the principal point at (W/2, H/2 − 1).
The loop therefore converts every detected corner into the scenario's image frame by adding
``pp_shift = (W/2 − cx_render, H/2 − cy_render) = (0, +1)`` px before the controller sees it, and
the metrics project the true marker with the scenario's camera model. The controller's picture
of the camera is then exactly what the scenario says (the same image frame as on the Rust plant)
and the only differences from the Rust plant are the rendering/detection error and PyBullet's
dynamics. The dashboard draws over the rendered image, i.e. in the renderer's pixel frame
(scenario coordinates minus ``pp_shift``).
"""

from __future__ import annotations

import json
import logging
import math
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from uvs.scenarios import DEMO_DURATION_S, DEMO_SCENARIO

__all__ = [
    "run_pybullet",
    "LabRun",
    "IdealCameraStream",
    "DEMO_SCENARIO",
    "DEMO_DURATION_S",
    "demo",
]

_log = logging.getLogger("uvs.lab")

#: Fraction of the run at the end over which the tracking metrics are computed (as on the Rust
#: plant: the last 20 %).
LAST_FRACTION = 0.2


class _Timer:
    """Accumulated wall time of a callable (for the cost split)."""

    def __init__(self, fn: Callable):
        self.fn = fn
        self.seconds = 0.0
        self.calls = 0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.seconds += time.perf_counter() - t0
            self.calls += 1


class _TimedDetector:
    def __init__(self, detector):
        self._detector = detector
        self.detect = _Timer(detector.detect)

    def __getattr__(self, name):
        return getattr(self._detector, name)


class IdealCameraStream:
    """The `CameraStream` timing (frame k captured at the first step at or after k / rate_hz,
    delivered latency_s later, Gaussian corner noise drawn at delivery) with the exact projection
    of the marker's corners instead of rendering and detection: no image, no detection error.

    Corners are given in the *renderer's* pixel frame, like the detections of a `CameraStream`,
    so the loop treats both alike. A frame in which a corner is behind the camera or outside the
    image is "not found". Used to separate the vision error from the plant (tests compare the
    PyBullet plant driven this way with the Rust plant) and for quick runs.
    """

    def __init__(self, spec, world, marker, *, seed: int = 0) -> None:
        from uvs import _core
        from uvs.sim import PinholeCamera

        self.spec, self.world, self.marker = spec, world, marker
        self.camera = PinholeCamera(spec, renderer="tiny")
        self._clock = _core.FrameClock(
            spec.rate_hz, spec.latency_s, spec.noise_px, int(seed), spec.drop_rate
        )
        self._pending: list = []
        self.frames_captured = 0
        self.frames_lost = 0
        self.frames_dropped = 0
        self.events: list[tuple[float, str]] = []
        self._visible: bool | None = None
        self.detector = None
        #: set by the loop while an occluder hides the marker
        self.hidden = False

    def update(self, t: float | None = None) -> list:
        from uvs.sim.vision import Detection

        t = self.world.t if t is None else float(t)
        if self._clock.due(t):
            idx, t_deliver, noise, dropped = self._clock.expose(t)
            self.frames_captured += 1
            if dropped:
                self.frames_dropped += 1
            else:
                px = self.camera.project(self.marker.corners_world(self.world))
                ok = not self.hidden and bool(
                    np.all(self.camera.in_view(self.marker.corners_world(self.world)))
                )
                det = Detection.from_corners(self.marker.marker_id, px) if ok else None
                self._pending.append((t_deliver, idx, t, det, noise))
        out = []
        while self._pending and self._clock.deliverable(self._pending[0][0], t):
            out.append(self._deliver(*self._pending.pop(0)))
        return out

    def _deliver(self, t_deliver, idx, t_capture, clean, noise):
        from uvs.sim.camera import Frame
        from uvs.sim.vision import Detection

        det = clean
        if clean is not None and self.spec.noise_px > 0:
            det = Detection.from_corners(clean.marker_id, clean.corners + noise)
        visible = det is not None
        if not visible:
            self.frames_lost += 1
        if visible != self._visible:
            self.events.append((t_capture, "marker found" if visible else "marker not found"))
            self._visible = visible
        return Frame(idx, t_capture, t_deliver, None, det, clean)

    def close(self) -> None:
        self._pending.clear()


def _section(scenario: Mapping[str, Any], name: str) -> Mapping[str, Any]:
    sec = scenario.get(name)
    if not isinstance(sec, Mapping):
        raise ValueError(f"scenario: missing [{name}] table")
    return sec


def _positive(x, name: str) -> float:
    try:
        v = float(x)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a positive number, got {x!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be a positive number, got {x!r}")
    return v


class LabRun:
    """One closed-loop run in the PyBullet lab (`run_pybullet` builds, runs and closes it).

    Attributes after `run`: ``metrics`` (dict), ``events`` (list of (t, text)), ``logs`` (dict of
    arrays at the log rate, the channels and shapes of `uvs.run_rust`'s logs, see `uvs.results`).
    Ctrl-C (SIGINT) during `run` ends the loop at the current step: the metrics then
    cover the steps run (``interrupted`` True, ``steps`` the steps done).

    ``worker``, ``render_window`` and ``detect_window`` are `uvs.sim.CameraStream`'s ``worker``,
    ``window`` and ``detect_window`` (rendering and detection only where the scene can be);
    ``marker_window`` passes the marker as its ``focus`` (render only around the marker while
    no dashboard records the images).
    """

    def __init__(
        self,
        scenario: Mapping[str, Any],
        *,
        duration: float | None = None,
        seed: int | None = None,
        controller=None,
        occlude: Sequence[tuple[float, float]] = (),
        worker: str = "none",
        vision: str = "render",
        render_window: bool = True,
        detect_window: bool = True,
        marker_window: bool = True,
    ) -> None:
        import uvs
        from uvs.robots import lab_urdf
        from uvs.sim import CameraSpec, CameraStream, World, attach_marker
        from uvs.sim.marker import MARKER_SIZE

        if vision not in ("render", "ideal"):
            raise ValueError(f"vision must be 'render' or 'ideal', got {vision!r}")
        self.vision = vision
        if not isinstance(scenario, Mapping):
            raise ValueError(f"scenario must be a dict, got {type(scenario).__name__}")
        scenario = uvs.scenarios.validate(scenario)  # the canonical keys, defaults filled in
        self.scenario = scenario
        robot = _section(scenario, "robot")
        cam_cfg = _section(scenario, "camera")
        self.name = str(scenario.get("name", "scenario"))
        self.dt = _positive(scenario.get("dt", 1e-3), "scenario.dt")
        self.duration = _positive(
            scenario.get("duration_s") if duration is None else duration, "duration"
        )
        self.steps = int(round(self.duration / self.dt))
        if self.steps < 1:
            raise ValueError(f"duration: {self.duration} s is shorter than one step")
        self.log_every = int(scenario.get("log_every", 10))
        if self.log_every < 1:
            raise ValueError("scenario.log_every must be >= 1")
        self.seed = int(scenario.get("seed", 0) if seed is None else seed)
        if float(robot.get("payload_kg", 0.0)) != 0.0:
            raise ValueError(
                "robot.payload_kg: the PyBullet plant has no payload model yet (use --plant rust)"
            )
        marker_side = float(robot.get("marker_side", MARKER_SIZE))
        if abs(marker_side - MARKER_SIZE) > 1e-12:
            raise ValueError(
                f"robot.marker_side: the lab's marker texture is {MARKER_SIZE} m, got {marker_side}"
            )
        if controller is None:
            controller = uvs.ScenarioController(scenario)
        self.ctl = controller
        # The scenario's own law gives the joints, limits and metrics when a user's controller
        # object does not (it only needs step, state, kind and points).
        ref = (
            controller
            if hasattr(controller, "metrics_accumulator")
            else uvs.ScenarioController(scenario)
        )
        self._metrics_source = ref
        self._fault_source = ref
        # the controller whose event counts the metrics report
        self._events_source = (
            controller if hasattr(controller, "native_controller") else ref
        ).native_controller
        self.active = tuple(ref.joint_names)
        n = len(self.active)
        self.tau_limit = np.asarray(ref.tau_limit, np.float64)
        if self.tau_limit.shape != (n,):
            raise ValueError(f"robot.tau_limit must hold {n} values")
        self.q0 = np.asarray(robot["initial_q"], dtype=np.float64)
        self.urdf, marker_link = lab_urdf(robot)
        self.occlude = [(float(a), float(b)) for a, b in occlude]
        for a, b in self.occlude:
            if not (0 <= a < b):
                raise ValueError(f"occlude: intervals must satisfy 0 <= start < end, got {(a, b)}")

        self.world = World(
            self.urdf,
            active_joints=self.active,
            dt=self.dt,
            damping=float(robot.get("damping", 0.0)),
        )
        self.cam = None
        try:
            self.marker = attach_marker(self.world, marker_link)
            if marker_link == "target_link":  # the Gen3's own plate: the scenario must match it
                off = np.asarray(robot.get("marker_offset") or (0, 0, self.marker.face_z))
                rpy = np.asarray(robot.get("marker_rpy") or (0, 0, 0))
                if np.abs(off - (0, 0, self.marker.face_z)).max() > 1e-9 or np.abs(rpy).max():
                    raise ValueError(
                        f"robot.marker_offset: the Gen3 plate puts the marker face at "
                        f"(0, 0, {self.marker.face_z}) m, unrotated; the scenario says "
                        f"{off.tolist()}, rpy {rpy.tolist()}"
                    )
            self.world.reset(self.q0)
            self.spec = CameraSpec.from_dict(dict(cam_cfg))
            if vision == "render":
                self.cam = CameraStream(
                    self.spec,
                    self.world,
                    worker=worker,
                    seed=self.seed,
                    window=render_window,
                    detect_window=detect_window,
                    focus=self.marker if marker_window else None,
                )
            else:
                self.cam = IdealCameraStream(self.spec, self.world, self.marker, seed=self.seed)
            self.camera = self.cam.camera
            self._occluder = None
            if self.occlude:
                # a dark 8 cm cube, parked out of sight until an occlusion interval begins
                self._occluder = self.world.add_box(
                    (0.04, 0.04, 0.04), self._parking, rgba=(0.15, 0.15, 0.2, 1.0)
                )
            kind = getattr(controller, "controller_kind", None) or getattr(controller, "kind", None)
            if not isinstance(kind, str):
                raise ValueError(f"controller: unknown kind {kind!r}")
            self.kind = str(kind)
            self.points = int(getattr(controller, "points", 1))
            # a joint-space law (joint-tracking): features are the joint positions, no image
            self.joint_space = bool(getattr(controller, "joint_space", False))
            # The scenario's principal point (the controller's image frame) vs the renderer's.
            if hasattr(controller, "camera"):
                K = np.asarray(controller.camera()["K"], dtype=np.float64)
                self.scenario_pp = K[:2, 2].copy()
            else:
                self.scenario_pp = np.array([self.spec.width / 2.0, self.spec.height / 2.0])
            self.pp_shift = self.scenario_pp - np.array([self.camera.cx, self.camera.cy])
        except Exception:
            self.close()
            raise
        # timers for the cost split (render and detect inside CameraStream.update)
        if vision == "render" and worker == "none":
            self._t_render = _Timer(self.camera.render)
            self.camera.render = self._t_render  # instance attribute shadows the method
            self.cam.detector = _TimedDetector(self.cam.detector)
        else:
            self._t_render = None
        self._est0: np.ndarray | None = None
        self._est_names: list[str] | None = None
        self.metrics: dict[str, Any] = {}
        self.events: list[tuple[float, str]] = []
        self.logs: dict[str, np.ndarray] = {}

    _parking = (0.0, 0.0, -50.0)

    def _occluder_position(self) -> np.ndarray:
        """30 cm in front of the lens on the line of sight to the marker: at that distance the
        cube covers about ±7.6° around it, the marker (≈1.3 m away) about ±2.2°."""
        pos = np.asarray(self.spec.position)
        d = self.marker.center_world(self.world) - pos
        return pos + 0.3 * d / np.linalg.norm(d)

    # ------------------------------------------------------------------------------- truth
    def true_corners_px(self) -> np.ndarray:
        """The marker's corners (4, 2) projected with the exact camera, scenario image frame."""
        return self.camera.project(self.marker.corners_world(self.world)) + self.pp_shift

    # ---------------------------------------------------------------------------- the loop
    def run(
        self,
        *,
        dashboard=None,
        progress: bool = True,
        log_image_hz: float = 30.0,
        log_robot_hz: float = 30.0,
    ) -> dict[str, Any]:
        from uvs.sim import diagonal_intersection

        w, cam, ctl = self.world, self.cam, self.ctl
        kind = self.kind
        steps = self.steps
        n = len(self.active)
        last_from = int(steps * (1.0 - LAST_FRACTION))
        # The Rust plant's metrics, computed by the same code (uvs_core::sim::metrics).
        acc = self._metrics_source.metrics_accumulator(steps)
        rec = _LogRows(n)  # rows appended as logged (no pre-allocation)
        px = self.true_corners_px()
        desired = np.asarray(ctl.state["desired"], dtype=np.float64)
        t_phys = t_ctl = t_cam = t_log = t_truth = 0.0
        img_period = 1.0 / log_image_hz if log_image_hz > 0 else math.inf
        rob_period = 1.0 / log_robot_hz if log_robot_hz > 0 else math.inf
        next_img, next_rob = 0.0, 0.0
        occluded = False
        frames_delivered = 0
        last_print = 0.0
        desired_px = None
        if dashboard is not None:
            dashboard.log_robot_model(self.urdf)
            dashboard.log_camera_frustum(self.spec, self.camera)
            dashboard.log_event(0.0, f"{self.name}: {kind} controller, PyBullet plant")
        if hasattr(cam, "keep_rgb"):  # frames carry their image only when it is recorded
            cam.keep_rgb = dashboard is not None
        wall0 = time.perf_counter()
        # the scenario's [[faults]], applied where the Rust runner applies them
        faults = self._fault_source.fault_injector()
        ideal = isinstance(cam, IdealCameraStream)  # (rendered: the occluder hides the marker)
        cam.hidden = faults.hidden(w.t)
        t0 = time.perf_counter()
        pending = cam.update()
        t_cam += time.perf_counter() - t0
        steps_done = 0
        abort: str | None = None
        stop = self._stop = _StopOnSigint()  # Ctrl-C ends the loop at the next step
        for step in range(steps):
            if stop.requested:
                break
            t = w.t
            # occluder in front of the lens during the requested intervals
            if self._occluder is not None:
                want = any(a <= t < b for a, b in self.occlude)
                if want != occluded:
                    w.set_body_pose(
                        self._occluder, self._occluder_position() if want else self._parking
                    )
                    occluded = want
                    self._event(t, "occluder in" if want else "occluder out", dashboard)
            # the newest delivered frame (older ones in the same step are dropped, as a driver)
            frame = None
            for f in pending:
                frames_delivered += 1
                if f.detection is not None:
                    frame = (f.t_capture, f.detection.corners + self.pp_shift)
                else:
                    frame = None
            frame = faults.frame(t, frame)
            q, dq = w.state()
            if not (np.isfinite(q).all() and np.isfinite(dq).all()):
                abort = "plant state: not finite"
                break
            acc.record_joints(q, dq)
            qm, dqm = faults.joints(t, q, dq)
            t0 = time.perf_counter()
            try:
                tau = np.asarray(ctl.step(t, qm, dqm, frame), dtype=np.float64)
            except (ValueError, RuntimeError) as exc:  # the law gave up (ControllerError)
                self._event(t, f"controller error: {exc}", dashboard)
                abort = f"the {kind} controller failed: {exc}"
                break
            t_ctl += time.perf_counter() - t0
            if tau.shape != (n,) or not np.isfinite(tau).all():
                abort = f"controller returned a bad torque {tau!r}"
                break
            is_log = step % self.log_every == 0
            if step >= last_from or is_log:
                t0 = time.perf_counter()
                px = self.true_corners_px()
                st = ctl.state
                desired = np.asarray(st["desired"], dtype=np.float64)
                err, area_err = acc.record(step, px, desired, tau)
                if is_log:  # (only the log and the dashboard use the centre)
                    centre = diagonal_intersection(px)
                    des_pts = None if self.joint_space else _desired(st, kind, self.points)[0]
                t_truth += time.perf_counter() - t0
                if is_log:
                    rec.append(self, t, q, dq, tau, st, centre, px, err, area_err, frame)
                    desired_px = des_pts
                    if dashboard is not None:
                        t0 = time.perf_counter()
                        self._log_scalars(dashboard, t, st, centre, des_pts, err, area_err, tau)
                        if t + 1e-9 >= next_rob:
                            next_rob += rob_period
                            # trails of the marker centre (true) and the desired point, drawn
                            # over the image in the renderer's pixel frame
                            if des_pts is not None:
                                dashboard.log_features(
                                    t,
                                    centre - self.pp_shift,
                                    des_pts.mean(axis=0) - self.pp_shift,
                                )
                            dashboard.log_robot(
                                t,
                                w.link_poses(),
                                joint_positions=dict(zip(self.active, q, strict=True)),
                            )
                            dashboard.log_points3d(
                                t, "marker_corners", self.marker.corners_world(w)
                            )
                        t_log += time.perf_counter() - t0
            else:
                # torque statistics (the tracking error counts only in the last 20 %)
                acc.record(step, px, desired, tau)
            # frames for the dashboard (decimated), drawn in the renderer's pixel frame
            if dashboard is not None and pending:
                t0 = time.perf_counter()
                for f in pending:
                    if f.t_capture + 1e-9 >= next_img:
                        next_img = max(next_img + img_period, f.t_capture + 0.5 * img_period)
                        des = None if desired_px is None else desired_px - self.pp_shift
                        dashboard.log_camera_frame(f.t_capture, f.rgb, f.detection, desired=des)
                t_log += time.perf_counter() - t0
            t0 = time.perf_counter()
            w.step(tau)
            t_phys += time.perf_counter() - t0
            steps_done = step + 1
            if step + 1 < steps:  # (no frame after the last step: nobody would use it)
                t0 = time.perf_counter()
                cam.hidden = (occluded and ideal) or faults.hidden(w.t)
                pending = cam.update()
                t_cam += time.perf_counter() - t0
            if progress and (step & 255) == 0:
                now = time.perf_counter()
                if now - last_print > 0.5:
                    last_print = now
                    _progress(self.name, w.t, self.duration, now - wall0)
        wall = time.perf_counter() - wall0
        interrupted = stop.close()
        if interrupted:
            self._event(w.t, "interrupted (Ctrl-C)", dashboard)
            abort = "interrupted (Ctrl-C)"
        aborted_at = None
        if abort is not None:
            aborted_at = w.t
            acc.abort(steps_done, w.t, abort)
            if not interrupted:
                self._event(w.t, f"run aborted: {abort}", dashboard)
        acc.set_events(self._events_source)
        if progress:
            _progress(self.name, w.t, self.duration, wall)
            sys.stderr.write("\n")
        for tc, text in cam.events:
            self.events.append((tc, text))
        self.logs = rec.arrays(self.points)
        render_s = self._t_render.seconds if self._t_render is not None else float("nan")
        detect_s = (
            self.cam.detector.detect.seconds
            if isinstance(self.cam.detector, _TimedDetector)
            else float("nan")
        )
        core = acc.summary(wall, self.duration)
        reached_last = steps_done > last_from
        m = {
            "scenario": self.name,
            "plant": "pybullet",
            "controller": kind,
            "duration_s": self.duration,
            # None when the run was interrupted before its last 20 %
            "rms_px_last": core["rms_px_last"] if reached_last else None,
            "max_px_last": core["max_px_last"] if reached_last else None,
            "joint_space": core["joint_space"],
            "joint_rms_last": core["joint_rms_last"] if reached_last else None,
            "joint_max_last": core["joint_max_last"] if reached_last else None,
            "area_err_rel_last": (
                core["area_err_rel_last"] if kind == "leite" and reached_last else None
            ),
            "max_abs_torque": core["max_abs_torque"],
            "torque_within_limits": core["torque_within_limits"],
            "saturated_steps": core["saturated_steps"],
            "steps": steps_done,
            "interrupted": interrupted,
            "frames": cam.frames_captured,
            "frames_delivered": frames_delivered,
            "frames_lost": cam.frames_lost,
            "frames_dropped": cam.frames_dropped,
            "joints_within_limits": core["joints_within_limits"],
            "min_joint_margin": core["min_joint_margin"],
            **{k: v for k, v in core.items() if k.startswith("events.")},
            "success": core["success"],
            "failure_reason": core["failure_reason"],
            "aborted_at_s": aborted_at,
            "error": core["error"],
            "marker_events": [[tc, text] for tc, text in cam.events],
            "wall_s": wall,
            "realtime_factor": steps_done * self.dt / wall if wall > 0 else math.inf,
            "cost_s": {
                "physics": t_phys,
                "render": render_s,
                "detect": detect_s,
                "camera_other": t_cam - render_s - detect_s,
                "control": t_ctl,
                "metrics": t_truth,
                "logging": t_log,
                "other": wall - t_phys - t_cam - t_ctl - t_truth - t_log,
            },
            "pp_shift_px": self.pp_shift.tolist(),
        }
        self.metrics = m
        return m

    def _event(self, t: float, text: str, dashboard) -> None:
        self.events.append((t, text))
        _log.info("t=%.3f s: %s", t, text)
        if dashboard is not None:
            dashboard.log_event(t, text)

    def _log_scalars(self, dash, t, st, centre, des_pts, err, area_err, tau) -> None:
        vals: dict[str, Any] = {"torque": tau}
        names: dict[str, list[str]] = {"torque": list(self.active)}
        if self.joint_space:  # the error is ‖q_d − q‖ (rad), not in the image
            vals["joint_error/norm"] = err
        else:
            vals["image_error/norm"] = err
        if des_pts is not None and des_pts.shape[0] == 1:
            e = centre - des_pts[0]
            vals["image_error/u"] = float(e[0])
            vals["image_error/v"] = float(e[1])
        if self.kind == "leite":
            vals["area_error/relative"] = area_err
        est = st.get("estimates")
        if est is not None and len(est):
            est = np.asarray(est, dtype=np.float64)
            if self._est0 is None:
                self._est0 = np.where(np.abs(est) > 1e-12, est, np.nan)
            norm = est / self._est0  # 1 at the start: the drift of each estimate
            vals["estimates/normalised"] = np.nan_to_num(norm, nan=1.0)
            if self._est_names is None:
                given = st.get("estimate_names")
                self._est_names = (
                    [str(x) for x in given]
                    if given is not None and len(given) == est.size
                    else _estimate_names(self.kind, est.size)
                )
            names["estimates/normalised"] = self._est_names
        for key, group in _STATE_SCALARS:
            if key in st and st[key] is not None:
                v = np.asarray(st[key], dtype=np.float64)
                if v.size and np.all(np.isfinite(v)):
                    vals[f"{group}/{key}"] = v if v.ndim else float(v)
                    if key == "observer_error" and v.size == 2:
                        names[f"{group}/{key}"] = ["u", "v"]
        if "vision_ok" in st:
            vals["vision/ok"] = float(bool(st["vision_ok"]))
        dash.log_scalars(t, vals, names)

    def close(self) -> None:
        if getattr(self, "_stop", None) is not None:
            self._stop.close()  # (a run that raised) give SIGINT its previous handler back
        if self.cam is not None:
            self.cam.close()
            self.cam = None
        if getattr(self, "world", None) is not None:
            self.world.close()


def _estimate_names(kind: str, n: int) -> list[str]:
    """Legend names of the camera estimates (those of the log's columns, `uvs.results`)."""
    from uvs.results import channel_columns

    return [c.split(".", 1)[1] for c in channel_columns("estimates", (1, n), kind)]


class _StopOnSigint:
    """While alive (in the main thread), the first SIGINT only sets ``requested``: the loop stops
    at its next step and the run ends normally (metrics of the steps run, recording closed). A
    second SIGINT raises KeyboardInterrupt as usual. `close` restores the previous handler."""

    def __init__(self) -> None:
        import signal
        import threading

        self.requested = False
        self._prev = None
        if threading.current_thread() is threading.main_thread():
            self._prev = signal.signal(signal.SIGINT, self._handle)

    def _handle(self, signum, frame) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def close(self) -> bool:
        import signal

        if self._prev is not None:
            signal.signal(signal.SIGINT, self._prev)
            self._prev = None
        return self.requested


class _LogRows:
    """The run's log, one row per logged step, in the channels (and shapes) of `run_rust`'s."""

    def __init__(self, n_joints: int) -> None:
        self.n = n_joints
        self.rows: dict[str, list] = {k: [] for k in _LOG_CHANNELS}

    def append(self, run, t, q, dq, tau, st, centre, px, err, area_err, frame) -> None:
        from uvs.sim import polygon_area

        r = self.rows
        r["t"].append(t)
        r["q"].append(np.array(q, dtype=np.float64))
        r["dq"].append(np.array(dq, dtype=np.float64))
        r["tau"].append(np.array(tau, dtype=np.float64))
        if run.joint_space:
            r["features"].append(np.array(q, dtype=np.float64))
        elif run.kind == "leite":
            r["features"].append([centre[0], centre[1], polygon_area(px)])
        elif run.points == 1:
            r["features"].append([centre[0], centre[1]])
        else:
            r["features"].append(np.asarray(px, dtype=np.float64).reshape(-1))
        r["desired"].append(np.asarray(st["desired"], dtype=np.float64).reshape(-1))
        r["error_px"].append(err)
        r["area_error"].append(area_err)
        est = st.get("estimates")
        r["estimates"].append(np.zeros(0) if est is None else np.asarray(est, np.float64))
        r["estimate_error"].append(float(st.get("estimate_error") or 0.0))
        r["lyapunov"].append(float(st.get("lyapunov") or 0.0))
        r["vision_ok"].append(float(bool(st.get("vision_ok", frame is not None))))
        r["corners"].append(np.asarray(px, dtype=np.float64).reshape(8))
        eo = st.get("observer_error")
        r["observer_error"].append(np.zeros(2) if eo is None else np.asarray(eo, np.float64))

    def arrays(self, points: int) -> dict[str, np.ndarray]:
        out = {}
        for k, v in self.rows.items():
            if v:
                out[k] = np.asarray(v, dtype=np.float64)
            else:  # no row logged: empty arrays of the right width
                w = {"q": self.n, "dq": self.n, "tau": self.n, "corners": 8}.get(k)
                w = 2 if k == "observer_error" else w
                out[k] = np.zeros((0, w)) if w else np.zeros(0)
        return out


#: Channels of the run log (those of `uvs.run_rust`, same order and shapes).
_LOG_CHANNELS = (
    "t", "q", "dq", "tau", "features", "desired", "error_px", "area_error", "estimates",
    "estimate_error", "lyapunov", "vision_ok", "corners", "observer_error",
)  # fmt: skip


#: Controller state entries logged as time series: (key in ScenarioController.state, plot group).
_STATE_SCALARS = (
    ("lyapunov", "lyapunov"),
    ("estimate_error", "estimates"),
    ("observer_error", "observer_error"),
)


def _desired(st: Mapping[str, Any], kind: str, k: int) -> tuple[np.ndarray, float]:
    """Desired image points (k, 2) and (Leite) desired area from the controller state."""
    d = np.asarray(st["desired"], dtype=np.float64)
    if kind == "leite":
        d = d.reshape(-1)
        return d[:2][None, :], float(d[2])
    return d.reshape(-1, 2), 0.0


def _progress(name: str, t: float, total: float, wall: float) -> None:
    frac = min(1.0, t / total) if total > 0 else 1.0
    bar = "#" * int(round(24 * frac))
    rtf = t / wall if wall > 0 else float("inf")
    sys.stderr.write(
        f"\r{name} [{bar:<24}] {100 * frac:5.1f} %  sim {t:6.2f}/{total:.2f} s  "
        f"wall {wall:6.1f} s  {rtf:5.2f}x real time"
    )
    sys.stderr.flush()


#: Feature trail length (samples at the robot/trail rate, 30 Hz by default: 10 s).
_TRAIL = 300


def _make_dashboard(viewer, serve: bool, save, grpc_port=None, web_port=None):
    from uvs.viz import Dashboard

    if viewer not in (None, "spawn"):
        raise ValueError(f"viewer must be None or 'spawn', got {viewer!r}")
    if viewer == "spawn":
        return Dashboard("spawn", save if save is not None else "uvs.rrd", trail=_TRAIL)
    if serve:
        ports = {"grpc_port": grpc_port, "web_port": web_port}
        return Dashboard("serve", trail=_TRAIL, **{k: v for k, v in ports.items() if v is not None})
    if save is not None:
        return Dashboard("save", save, trail=_TRAIL)
    return None


def run_pybullet(
    scenario: Mapping[str, Any] | str | Path,
    *,
    duration: float | None = None,
    viewer: str | None = None,
    serve: bool = False,
    save: str | Path | None = None,
    progress: bool = True,
    seed: int | None = None,
    metrics_path: str | Path | None = None,
    occlude: Sequence[tuple[float, float]] = (),
    log_image_hz: float = 30.0,
    controller=None,
    vision: str = "render",
    with_logs: bool = False,
    summary: bool | None = None,
    grpc_port: int | None = None,
    web_port: int | None = None,
    render_window: bool = True,
    detect_window: bool = True,
    worker: str = "none",
    marker_window: bool = True,
) -> dict[str, Any] | tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Run ``scenario`` (a dict from ``uvs.scenarios.load``, or a built-in name / TOML path) in
    closed loop in the PyBullet lab.

    Parameters
    ----------
    duration:
        Sim seconds (default: the scenario's ``duration_s``).
    viewer:
        ``"spawn"``: stream to a native Rerun viewer (without a display: records to ``save``,
        default ``uvs.rrd``, and says so).
    serve:
        Serve the Rerun web viewer on 127.0.0.1 (the URL is printed to stderr); from an
        interactive terminal the viewer stays up after the run until Ctrl-C. ``grpc_port`` and
        ``web_port`` choose its ports (default 9876 and 9090; 0: free ones); a port already in use
        is refused with ``OSError``.
    save:
        Record to this .rrd file.
    progress:
        Print a progress line to stderr while running.
    summary:
        Print a summary (with the real-time factor) to stderr at the end (default: ``progress``).
    with_logs:
        Return ``(logs, metrics)`` like `uvs.run_rust` (logs: channel -> array, one row per logged
        step; see `uvs.results`) instead of the metrics alone.
    seed:
        Seed of the camera's pixel noise (default: the scenario's ``seed``).
    metrics_path:
        Write the metrics as JSON to this file.
    occlude:
        (start, end) sim-time intervals during which a box sits in front of the lens (the marker
        is hidden): a robustness check.
    log_image_hz:
        Rate (sim time) at which camera images are recorded (frames between are still used by
        the controller).
    vision:
        ``"render"`` (default): the controller sees the marker corners detected in rendered
        images; ``"ideal"``: the exact projection with the camera's timing and noise (no
        rendering; isolates the plant from the vision error).
    controller:
        A controller object with ``step(t, q, dq, frame) -> tau``, ``state``, ``kind``,
        ``points`` (default: ``uvs.ScenarioController(scenario)``).
    render_window, detect_window:
        Render (and search for the marker in) only the part of the image the scene's visual
        shapes can reach (default; `uvs.sim.CameraStream`'s ``window`` / ``detect_window``):
        the whole-image frames up to the renderer's rounding (one grey level, a few edge
        pixels; corners within 0.05 px, the window search adds at most 0.001 px) at about a
        third of the render time at 640×480. ``False``: the whole image, as before issue 13.
    marker_window:
        While no dashboard records the images (``save``, ``viewer`` and ``serve`` unset), render
        only the marker and a band of the scene around it (`uvs.sim.camera.render_world`'s
        ``focus``): the detector reads the same pixels, the detections are those of the scene
        window (tests/test_lab.py), the rest of each frame is background. ``False``: the scene
        window. Ignored when ``render_window`` is false.
    worker:
        ``"none"`` (default): render and detect in the loop's process; ``"process"``: in a
        worker process while physics and control run (`uvs.sim.CameraStream`; the same frames,
        docs/benchmarks.md has what it buys).

    Returns the metrics dict: ``rms_px_last``, ``max_px_last`` (image error of the true marker
    projection against the desired trajectory over the last 20 % of the run, px),
    ``area_err_rel_last`` (Leite), ``max_abs_torque``, ``torque_within_limits``, ``steps``,
    ``frames``, ``frames_lost``, ``frames_dropped``, ``joints_within_limits``,
    ``min_joint_margin``, ``events.<name>`` (the controller's event counts), ``success``,
    ``failure_reason``, ``aborted_at_s`` and ``error`` (a controller error or a non-finite state
    mid-run ends the run early with these set, it does not raise), ``wall_s``,
    ``realtime_factor``, ``cost_s`` (wall-time split), ``interrupted`` (True when Ctrl-C ended
    the run early: the metrics cover the steps run, the recording is complete).
    """
    if isinstance(scenario, str | Path):
        import uvs

        scenario = uvs.scenarios.load(scenario)
    from uvs.scenarios import run_steps

    if isinstance(scenario, Mapping):
        run_steps(scenario, duration)  # bounded before anything is built
    run = LabRun(
        scenario,
        duration=duration,
        seed=seed,
        controller=controller,
        occlude=occlude,
        vision=vision,
        render_window=render_window,
        detect_window=detect_window,
        worker=worker,
        marker_window=marker_window,
    )
    dash = None
    try:
        dash = _make_dashboard(viewer, serve, save, grpc_port, web_port)
        if dash is not None and dash.url is not None:
            print(f"Rerun web viewer: {dash.web_url}", file=sys.stderr)
        m = run.run(dashboard=dash, progress=progress, log_image_hz=log_image_hz)
        if (
            dash is not None
            and dash.url is not None
            and sys.stdin.isatty()
            and not m["interrupted"]
        ):
            _keep_serving(dash)
    finally:
        if dash is not None:
            dash.close()
        run.close()
    if dash is not None and dash.path is not None:
        m["recording"] = str(dash.path)
    if progress if summary is None else summary:
        _summary(m)
    if metrics_path is not None:
        Path(metrics_path).parent.mkdir(parents=True, exist_ok=True)
        Path(metrics_path).write_text(json.dumps(m, indent=2) + "\n")
    return (run.logs, m) if with_logs else m


def _keep_serving(dash) -> None:
    """Interactive ``serve``: keep the web viewer up after the run until Ctrl-C."""
    dash.flush()
    print(
        f"run finished; the web viewer stays at {dash.web_url} — press Ctrl-C to stop it",
        file=sys.stderr,
    )
    try:
        while True:
            time.sleep(0.5)
    except KeyboardInterrupt:
        pass


def _summary(m: Mapping[str, Any]) -> None:
    lines = [
        f"{m['scenario']} ({m['controller']}, PyBullet): {m['duration_s']:.1f} s sim in "
        f"{m['wall_s']:.1f} s wall, real-time factor {m['realtime_factor']:.2f}",
    ]
    if m.get("joint_space") and m.get("joint_rms_last") is not None:
        lines.append(
            f"  joint tracking error, last 20 %: rms {m['joint_rms_last']:.3g} rad, "
            f"max {m['joint_max_last']:.3g} rad"
        )
    elif m["rms_px_last"] is None and m.get("joint_rms_last") is None:
        lines.append("  interrupted before the last 20 % of the run: no tracking metrics")
    elif m["rms_px_last"] is not None:
        lines.append(
            f"  image error, last 20 %: rms {m['rms_px_last']:.3f} px, "
            f"max {m['max_px_last']:.3f} px"
        )
    if m.get("area_err_rel_last") is not None:
        lines.append(f"  area error, last 20 %: max {100 * m['area_err_rel_last']:.2f} %")
    lines.append(
        f"  max |tau| {m['max_abs_torque']:.2f} N·m (within limits: {m['torque_within_limits']});"
        f" frames {m['frames']}, marker not found in {m['frames_lost']}"
    )
    if m.get("recording"):
        lines.append(f"  recording: {m['recording']}  (open it with: rerun {m['recording']})")
    lines.append("  " + success_line(m))
    print("\n".join(lines), file=sys.stderr)


def success_line(m: Mapping[str, Any]) -> str:
    """``success`` or ``FAILED: <every failed criterion>`` (the metrics' own verdict)."""
    return "success" if m.get("success") else f"FAILED: {m.get('failure_reason') or 'unknown'}"


def demo(
    *,
    scenario: str = DEMO_SCENARIO,
    duration: float = DEMO_DURATION_S,
    save: str | Path = "uvs-demo.rrd",
    viewer: str | None = None,
    serve: bool = False,
    progress: bool = True,
) -> dict[str, Any]:
    """``uvs demo``: run the demo scenario in the PyBullet lab and record it to ``save``."""
    import uvs

    sc = uvs.scenarios.load(scenario)
    return run_pybullet(
        sc, duration=duration, save=save, viewer=viewer, serve=serve, progress=progress
    )
