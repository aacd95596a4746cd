"""uvs.lab: the scenarios in closed loop in PyBullet, seen through the rendered camera.

Acceptance (issue 5): with the rendered camera and ArUco detection, leite-translation and
wang-liu-circle track (rms image error over the last 20 % below 1.5 px, from the true projection);
the recording verifies and holds the dashboard's data; hiding the marker for 0.5 s is survived and
tracking recovers; ``uvs demo`` writes a recording. The PyBullet plant itself is checked against
the Rust plant with ideal vision (same controller object, same numbers).
"""

from __future__ import annotations

import importlib.util
import json
import re
import subprocess
import sys

import numpy as np
import pytest
from rerun.chunk import RrdReader

import uvs
from uvs.lab import LabRun, demo, run_pybullet
from uvs.robots import GEN3_ACTIVE
from uvs.viz import PATHS, TIMELINE

LEITE_S = 10.0  # sim seconds of the Leite acceptance run (the transient is over by ~5 s)
WL_S = 12.0  # Wang & Liu: its adaptation transient lasts ~9 s from the scenario's estimates


def _read(path):
    """entity path -> {column -> values} (as tests/test_viz.py)."""
    out: dict[str, dict[str, list]] = {}
    for ch in RrdReader(path).stream():
        cols = out.setdefault(ch.entity_path, {})
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if name.startswith("rerun.controls") or name == "log_time":
                continue
            cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    return out


def _verify(path) -> None:
    r = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verified without error" in r.stdout + r.stderr


@pytest.fixture(scope="module")
def leite_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("lab")
    rrd, mpath = d / "leite.rrd", d / "leite.json"
    m = run_pybullet(
        uvs.scenarios.load("leite-translation"),
        duration=LEITE_S,
        save=rrd,
        progress=False,
        metrics_path=mpath,
    )
    return m, rrd, mpath


@pytest.mark.parametrize("name", uvs.scenarios.names())
def test_pybullet_plant_matches_rust_plant_with_ideal_vision(name):
    """The same ScenarioController on both plants, frames from the exact projection: PyBullet's
    arm (URDF inertias, locked joints fixed, torque control) and the Rust plant agree over 3 s,
    for every built-in scenario (every arm: the reduced and the full Gen3, the iiwa, the 3-DoF
    arm): the tracking metric to 1e-4 px, every logged error sample to 5e-4 px (the largest
    sample differences measured are 2.6e-4 px, arm3 behind its 1806-px lens, and 1.6e-4 px, the
    7-DoF Gen3's light wrist; the two engines integrate differently)."""
    sc = uvs.scenarios.load(name)
    run = LabRun(sc, duration=3.0, vision="ideal")
    try:
        m = run.run(progress=False)
    finally:
        run.close()
    logs, mr = uvs.run_rust(sc, duration=3.0)
    n = len(run.logs["t"])
    assert n == len(logs["t"]) == int(round(3.0 / sc["dt"])) // sc["log_every"]
    np.testing.assert_allclose(run.logs["t"], logs["t"], atol=1e-12)
    np.testing.assert_allclose(run.logs["q"], logs["q"], atol=1e-5)
    np.testing.assert_allclose(run.logs["tau"], logs["tau"], atol=1e-2)
    if m["joint_space"]:
        # gen3-excitation: the joint-tracking law needs no image; its error is ‖q_d − q‖ (rad)
        assert np.ptp(run.logs["q"], axis=0).min() > 0.01  # every joint moves
        np.testing.assert_allclose(run.logs["error_px"], logs["error_px"], atol=2e-5)
        np.testing.assert_allclose(run.logs["desired"], logs["desired"], atol=1e-12)
        assert m["rms_px_last"] is None and mr["rms_px_last"] is None
        assert abs(m["joint_rms_last"] - mr["joint_rms_last"]) < 2e-5
        assert m["success"] and mr["success"], (m["failure_reason"], mr["failure_reason"])
        assert m["frames"] == mr["frames"]
        return
    # the arm moves (the error varies by a fraction of a pixel or more): agreement to 1e-4 px
    # is not a coincidence
    assert np.ptp(run.logs["error_px"]) > 0.3
    np.testing.assert_allclose(run.logs["error_px"], logs["error_px"], atol=5e-4)
    assert abs(m["rms_px_last"] - mr["rms_px_last"]) < 1e-4
    assert m["frames"] == mr["frames"] and m["frames_lost"] == 0


@pytest.mark.parametrize("name", ["ibvs-baseline", "leite-translation"])
def test_both_plants_draw_the_same_camera_noise(name):
    """Frame timing and pixel noise come from one clock (uvs_core::sim::camera::FrameClock) on
    both plants: with 0.2 px of noise and 20 ms of latency the ideal-vision PyBullet run still
    reproduces the Rust plant to 1e-4 px, sample by sample."""
    sc = uvs.scenarios.load(name, {"camera": {"noise_px": 0.2, "latency_s": 0.02}})
    run = LabRun(sc, duration=2.0, vision="ideal")
    try:
        m = run.run(progress=False)
    finally:
        run.close()
    logs, mr = uvs.run_rust(sc, duration=2.0)
    np.testing.assert_allclose(run.logs["error_px"], logs["error_px"], atol=1e-4)
    assert abs(m["rms_px_last"] - mr["rms_px_last"]) < 1e-5
    # and the noise is really there: without it the run differs
    clean = uvs.scenarios.load(name, {"camera": {"latency_s": 0.02}})
    logs0, _ = uvs.run_rust(clean, duration=2.0)
    assert np.abs(logs0["error_px"] - logs["error_px"]).max() > 1e-2


def test_detections_are_converted_to_the_scenario_image_frame():
    """The tiny renderer's principal point is (W/2, H/2 - 1); the scenario's (the controller's)
    is (W/2, H/2). Detected corners + pp_shift must match the scenario camera's projection M."""
    sc = uvs.scenarios.load("leite-translation")
    run = LabRun(sc, duration=0.1)
    try:
        np.testing.assert_allclose(run.pp_shift, [0.0, 1.0], atol=1e-9)
        X = run.marker.corners_world(run.world)  # the frame of t = 0 shows this state
        frames = run.cam.update()
        assert len(frames) == (1 if sc["camera"]["latency_s"] == 0 else 0)
        while not frames:
            run.world.step(np.zeros(4))
            frames = run.cam.update()
        det = frames[0].detection
        assert det is not None
        M = run.ctl.camera()["M"]
        h = np.hstack([X, np.ones((4, 1))]) @ M.T
        truth = h[:, :2] / h[:, 2:]
        err = det.corners + run.pp_shift - truth
        assert np.sqrt(np.mean(err**2)) < 0.6, err
        assert np.all(np.abs(err.mean(axis=0)) < 0.35), err
        raw = det.corners - truth
        assert -1.4 < raw[:, 1].mean() < -0.6, raw  # without the shift: a pixel off in v
    finally:
        run.close()


@pytest.mark.parametrize(
    "name", ["leite-translation", "iiwa-ibvs", "arm3-wang-liu", "gen3-7dof-wang-liu"]
)
def test_render_window_holds_every_drawn_pixel_of_each_arm(name):
    """Each arm's scene (primitives, the iiwa's OBJ meshes, the marker plate, the occluder
    box): every pixel the renderer draws lies in `PinholeCamera.window` without margin."""
    run = LabRun(uvs.scenarios.load(name), duration=0.1, occlude=[(0.0, 0.1)])
    try:
        w, cam = run.world, run.camera
        rng = np.random.default_rng(5)
        for k in range(4):
            w.reset(run.q0 + rng.normal(0.0, 0.3, run.q0.shape))
            pos = run._occluder_position() if k % 2 else run._parking
            w.set_body_pose(run._occluder, pos)
            _, seg = cam.render(w.client, segmentation=True)
            win = cam.window(w.visual_hull_points(), margin=0)
            assert win is not None
            x0, y0, x1, y1 = win
            ys, xs = np.nonzero(seg >= 0)
            assert len(xs) > 100
            assert x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1
    finally:
        run.close()


def _recording(update, frames: list):
    """`CameraStream.update` that also appends the delivered frames to ``frames``."""

    def recorded(t=None):
        out = update(t)
        frames.extend(out)
        return out

    return recorded


def test_window_frames_match_whole_image_frames_along_a_run(monkeypatch):
    """What the lab's speed rests on (issue 13), at every capture of a closed-loop run of
    leite-translation: the window render is the whole-image render up to the tiny renderer's
    rounding (one grey level, a few edge pixels), the marker is found in both, and the
    corners agree within 0.05 px, with the window detection too (the rendered corners' own
    error is ~0.3 px RMS). The frames are captured and delivered on the camera's clock, as
    with whole-image rendering: same count, same instants."""
    import uvs.sim.camera as camera_mod
    from uvs.sim.vision import MarkerDetector

    det = MarkerDetector()
    seen = []
    render_world = camera_mod.render_world

    def both(camera, world, *, window=True, focus=None):  # focus: the marker-window test's
        full, _ = render_world(camera, world, window=False)
        part, win = render_world(camera, world, window=True)
        diff = np.abs(part.astype(int) - full.astype(int)).max(axis=2)
        a, b, c = det.detect(full), det.detect(part), det.detect(part, roi=win)
        assert a is not None and b is not None and c is not None
        seen.append(
            (
                int(np.count_nonzero(diff > 1)),
                not diff.any(),
                float(np.abs(a.corners - b.corners).max()),
                float(np.abs(a.corners - c.corners).max()),
            )
        )
        return part, win

    monkeypatch.setattr(camera_mod, "render_world", both)
    sc = uvs.scenarios.load("leite-translation")
    times = {}
    for mode in ("window", "whole"):
        run = LabRun(sc, duration=2.0, render_window=mode == "window")
        frames: list = []
        run.cam.update = _recording(run.cam.update, frames)
        try:
            m = run.run(progress=False)
        finally:
            run.close()
        times[mode] = [(f.index, f.t_capture, f.t_deliver) for f in frames]
        assert m["frames_lost"] == 0
    assert times["window"] == times["whole"] and len(times["window"]) == 120
    edge, exact, d_render, d_detect = (np.array(v) for v in zip(*seen, strict=True))
    assert edge.max() <= 4 and exact.mean() > 0.5
    assert d_render.max() < 0.05 and d_detect.max() < 0.05


def test_marker_window_frames_match_scene_window_frames_along_a_run(monkeypatch):
    """The marker window (`render_world`'s ``focus``, the default while nothing records the
    images) at every capture of closed-loop runs with a 0.3-s occlusion by the lab's cube: it
    is no larger than the scene window, holds the marker with its margin, is rendered as the
    scene window is there (up to the renderer's rounding), the marker is found in one exactly
    when it is found in the other, and the corners agree within 0.05 px."""
    import uvs.sim.camera as camera_mod
    from uvs.sim.camera import FOCUS_MARGIN_PX
    from uvs.sim.vision import MarkerDetector

    det = MarkerDetector()
    seen = []
    render_world = camera_mod.render_world

    def both(camera, world, *, window=True, focus=None):
        assert focus is not None  # the default lab path passes the marker
        scene, swin = render_world(camera, world, window=True)
        part, win = render_world(camera, world, window=True, focus=focus)
        assert swin is not None and win is not None
        x0, y0, x1, y1 = win
        sx0, sy0, sx1, sy1 = swin
        # chosen only when smaller; where it leaves the scene window both are background
        assert (x1 - x0) * (y1 - y0) <= (sx1 - sx0) * (sy1 - sy0)
        assert (x1 - x0) * camera.height == (y1 - y0) * camera.width  # the image's shape
        uv = camera.project(focus.corners_world(world))
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        W, H = camera.width, camera.height
        assert lo[0] - FOCUS_MARGIN_PX >= x0 or x0 == 0
        assert lo[1] - FOCUS_MARGIN_PX >= y0 or y0 == 0
        assert hi[0] + FOCUS_MARGIN_PX < x1 or x1 == W
        assert hi[1] + FOCUS_MARGIN_PX < y1 or y1 == H
        diff = np.abs(part.astype(int) - scene.astype(int)).max(axis=2)[y0:y1, x0:x1]
        a, b = det.detect(scene, roi=swin), det.detect(part, roi=win)
        assert (a is None) == (b is None)
        seen.append(
            (
                (x1 - x0) * (y1 - y0) / ((sx1 - sx0) * (sy1 - sy0)),
                int(np.count_nonzero(diff > 1)),
                a is None,
                0.0 if a is None else float(np.abs(a.corners - b.corners).max()),
            )
        )
        return part, win

    monkeypatch.setattr(camera_mod, "render_world", both)
    for name in ("leite-translation", "wang-liu-circle"):
        sc = uvs.scenarios.load(name)
        run = LabRun(sc, duration=1.5, occlude=[(0.5, 0.8)])
        try:
            m = run.run(progress=False)
        finally:
            run.close()
        assert m["frames"] > 0
    ratio, edge, lost, d = (np.array(v) for v in zip(*seen, strict=True))
    assert lost.any() and not lost.all()  # the occlusion hid the marker in some frames
    assert edge.max() <= 4
    assert d.max() < 0.05
    assert np.median(ratio) < 0.8  # it is smaller than the scene window


def test_camera_stream_refuses_a_focus_without_corners():
    from uvs.sim import CameraStream

    run = LabRun(uvs.scenarios.load("leite-translation"), duration=0.01)
    try:
        with pytest.raises(ValueError, match="focus"):
            CameraStream(run.spec, run.world, focus=object())
    finally:
        run.close()


def test_leite_translation_tracks_through_the_rendered_camera(leite_run):
    m, _, mpath = leite_run
    assert m["rms_px_last"] < 1.5, m
    assert m["max_px_last"] < 2.0, m
    assert m["area_err_rel_last"] < 0.05, m
    assert m["torque_within_limits"] and m["max_abs_torque"] <= 39.0
    assert m["frames_lost"] == 0 and m["frames"] == int(LEITE_S * 60)
    assert m["steps"] == int(LEITE_S * 1000)
    assert m["wall_s"] > 0 and m["realtime_factor"] == pytest.approx(LEITE_S / m["wall_s"])
    assert json.loads(mpath.read_text()) == json.loads(json.dumps(m))


def test_wang_liu_circle_tracks_through_the_rendered_camera():
    sc = uvs.scenarios.load("wang-liu-circle")  # as written: 120 Hz camera
    m = run_pybullet(sc, duration=WL_S, progress=False)
    assert m["controller"] == "wang-liu"
    assert m["rms_px_last"] < 1.5, m
    assert m["torque_within_limits"], m
    assert m["frames_lost"] == 0


def test_wang_liu_paper_tracks_through_the_rendered_camera():
    """The published experiment (issue 11): the paper's camera, initial estimate and 13-ms
    sampling on arm3 in PyBullet, rendered camera and ArUco detection; converged within 20 s
    (docs/lab.md: 0.325 px over the last 12 s of 60 s)."""
    sc = uvs.scenarios.load("wang-liu-paper")
    assert sc["dt"] == 0.013
    m = run_pybullet(sc, duration=20.0, progress=False)
    assert m["success"] and m["rms_px_last"] < 1.0, m
    assert m["frames_lost"] == 0 and m["steps"] == round(20.0 / 0.013)


def test_recording_verifies_and_holds_the_dashboard(leite_run):
    m, rrd, _ = leite_run
    _verify(rrd)
    data = _read(rrd)
    # the camera image, at the 30 Hz recording rate, on the sim timeline, with detections
    img = data["/" + PATHS["image"]]
    assert TIMELINE in img
    assert abs(len(img["EncodedImage:blob"]) - 30 * LEITE_S) <= 2
    corners = data["/" + PATHS["corners"]]["Points2D:positions"]
    assert len(corners) == len(img["EncodedImage:blob"])
    assert np.array(corners[-1]).shape == (4, 2)
    # features: desired point drawn over the image and both trails
    assert "Points2D:positions" in data["/" + PATHS["desired"]]
    for key in ("trail_actual", "trail_desired"):
        assert "LineStrips2D:strips" in data["/" + PATHS[key]]
    # error series at the 100 Hz log rate; the last 20 % agree with the metrics
    norm = np.array([v[0] for v in data["/plots/image_error/norm"]["Scalars:scalars"]])
    assert len(norm) == int(LEITE_S * 100)
    assert norm[-int(0.2 * len(norm)) :].max() <= m["max_px_last"] + 1e-9
    # the transient is in the recording (the robust Leite law keeps it near 2 px; printed: > 3)
    assert norm.max() > 1.0
    for p in ("image_error/u", "image_error/v", "area_error/relative", "torque", "vision/ok"):
        assert "Scalars:scalars" in data[f"/plots/{p}"], p
    assert "Scalars:scalars" in data["/plots/lyapunov/lyapunov"]
    # named series: u / v, joint names, parameter names
    assert data["/plots/image_error/u"]["SeriesLines:names"] == [["u"]]
    assert data["/plots/torque"]["SeriesLines:names"] == [list(GEN3_ACTIVE)]
    assert data["/plots/observer_error/observer_error"]["SeriesLines:names"] == [["u", "v"]]
    est_names = data["/plots/estimates/normalised"]["SeriesLines:names"][0]
    assert est_names[0] == "a_perp_1" and est_names[-1] == "a_z_3"
    est = np.array(data["/plots/estimates/normalised"]["Scalars:scalars"])
    assert est.shape[1] == 9
    assert est[0, 0] == pytest.approx(1.0) and abs(est[-1, 0] - 1.0) > 1e-3  # they adapt
    # events panel: the run's start is in the event log
    assert any("PyBullet plant" in t[0] for t in data["/events"]["TextLog:text"])
    # the robot: URDF, moving joint transforms at 30 Hz, PyBullet link frames, camera frustum
    assert any(p.startswith("/world/robot/gen3_kinova/visual_geometries/") for p in data)
    for j in GEN3_ACTIVE:
        q = data[f"/{PATHS['joints']}/{j}"]["Transform3D:quaternion"]
        assert abs(len(q) - 30 * LEITE_S) <= 2
    assert "Transform3D:translation" in data[f"/{PATHS['links']}/target_link"]
    cam = data["/" + PATHS["camera"]]
    assert "Pinhole:image_from_camera" in cam and "Transform3D:mat3x3" in cam


def test_hidden_marker_is_survived_and_tracking_recovers(tmp_path):
    """A box in front of the lens for 0.5 s mid-run: the marker is lost for those frames, the
    controller keeps going within its torque limits, and the error is small again afterwards."""
    sc = uvs.scenarios.load("leite-translation")
    m = run_pybullet(sc, duration=8.0, progress=False, occlude=[(4.0, 4.5)])
    assert 28 <= m["frames_lost"] <= 32, m
    ev = m["marker_events"]
    assert [e[1] for e in ev] == ["marker found", "marker not found", "marker found"]
    assert 4.0 <= ev[1][0] <= 4.05 and 4.5 <= ev[2][0] <= 4.55
    assert m["torque_within_limits"], m
    assert m["rms_px_last"] < 1.5 and m["max_px_last"] < 2.0, m  # 6.4 s .. 8 s: recovered


def test_hidden_marker_degrades_tracking_while_hidden():
    """The occlusion is real: with ideal vision the same run's error grows while hidden."""
    sc = uvs.scenarios.load("leite-translation")
    runs = {}
    for occ in ((), ((4.0, 4.5),)):
        run = LabRun(sc, duration=5.0, vision="ideal", occlude=occ)
        try:
            runs[bool(occ)] = (run.run(progress=False), run.logs)
        finally:
            run.close()
    (m0, l0), (m1, l1) = runs[False], runs[True]
    # vision counts as lost once no frame was accepted for the scenario's sample_timeout
    lost_from = 4.0 + sc["controller"]["sample_timeout"] + 0.05
    hidden = (l1["t"] >= lost_from) & (l1["t"] < 4.5)
    assert hidden.sum() >= 10
    assert np.all(l1["vision_ok"][hidden] == 0) and np.all(l0["vision_ok"][hidden] == 1)
    assert l1["error_px"][hidden].max() > 2.0 * l0["error_px"][hidden].max()
    assert m1["frames_lost"] == 30 and m0["frames_lost"] == 0


def test_demo_writes_a_recording(tmp_path, capsys):
    path = tmp_path / "uvs-demo.rrd"
    m = demo(duration=1.0, save=path)
    assert path.stat().st_size > 100_000 and m["recording"] == str(path)
    err = capsys.readouterr().err
    assert "real-time factor" in err and f"rerun {path}" in err
    _verify(path)


@pytest.mark.skipif(importlib.util.find_spec("uvs.cli") is None, reason="uvs.cli not merged yet")
def test_cli_demo(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "uvs.cli", "demo", "--duration", "2"],
        capture_output=True,
        text=True,
        timeout=300,
        cwd=tmp_path,
    )
    # exit 0 when the run meets its [success] criterion, 1 (with the reason) when it does not
    verdict = r.stdout.splitlines()[-1].split(None, 1)
    assert verdict[0] == "success", r.stdout + r.stderr
    assert r.returncode == (0 if verdict[1] == "yes" else 1), r.stdout + r.stderr
    assert verdict[1] == "yes" or verdict[1].startswith("NO: ")
    assert any(p.suffix == ".rrd" and p.stat().st_size > 0 for p in tmp_path.iterdir())


def test_bad_arguments(tmp_path):
    sc = uvs.scenarios.load("leite-translation")
    with pytest.raises(ValueError, match="viewer"):
        run_pybullet(sc, duration=0.01, viewer="window", progress=False)
    with pytest.raises(ValueError, match="duration"):
        run_pybullet(sc, duration=-1.0, progress=False)
    with pytest.raises(ValueError, match="vision"):
        run_pybullet(sc, duration=0.01, vision="perfect", progress=False)
    with pytest.raises(ValueError, match="occlude"):
        run_pybullet(sc, duration=0.01, occlude=[(1.0, 0.5)], progress=False)
    heavy = uvs.scenarios.load("leite-translation", {"robot": {"payload_kg": 0.5}})
    with pytest.raises(ValueError, match="payload_kg"):
        run_pybullet(heavy, duration=0.01, progress=False)
    with pytest.raises(ValueError, match="scenario"):
        run_pybullet(42, duration=0.01, progress=False)
    with pytest.raises(ValueError, match="scenario"):
        run_pybullet("no-such-scenario", duration=0.01, progress=False)


def test_spawn_without_display_records_instead(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "spawned.rrd"
    sc = uvs.scenarios.load("leite-translation")
    with pytest.warns(UserWarning, match="no display"):
        m = run_pybullet(sc, duration=0.05, viewer="spawn", save=path, progress=False)
    assert m["recording"] == str(path) and path.stat().st_size > 0
    assert m["steps"] == 50 and m["frames"] == 3


class _Failing:
    """A controller that gives up after 20 steps (as Wang & Liu does when its estimated depth
    turns negative)."""

    controller_kind = "wang-liu"
    points = 1

    def __init__(self):
        self.n = 0
        self.state = {"vision_ok": True, "desired": np.array([265.0, 130.0])}

    def camera(self):
        return uvs.ScenarioController(uvs.scenarios.load("wang-liu-circle")).camera()

    def step(self, t, q, dq, frame):
        self.n += 1
        if self.n > 20:
            raise ValueError("x: feature point behind the estimated camera")
        return np.zeros(4)


def test_controller_failure_ends_the_run_and_keeps_the_recording(tmp_path):
    path = tmp_path / "failed.rrd"
    sc = uvs.scenarios.load("wang-liu-circle")
    # the run stops at the failing step and still gives its metrics (and the recording)
    m = run_pybullet(sc, duration=1.0, save=path, progress=False, controller=_Failing())
    assert m["aborted_at_s"] == pytest.approx(0.020) and m["steps"] == 20
    assert m["success"] is False and m["rms_px_last"] is None
    assert re.match(r"aborted at t = 0\.020 s: .*behind the estimated", m["failure_reason"])
    assert "behind the estimated" in m["error"]
    _verify(path)
    assert any("controller error" in t[0] for t in _read(path)["/events"]["TextLog:text"])
