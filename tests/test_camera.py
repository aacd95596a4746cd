"""uvs.sim camera: spec table, exact pinhole model from PyBullet's matrices, renders, timing."""

from __future__ import annotations

import math
import pkgutil

import numpy as np
import pybullet as p
import pytest

from uvs.robots import GEN3_ACTIVE, GEN3_LOCKED, gen3_urdf
from uvs.sim import CameraSpec, CameraStream, PinholeCamera, World, attach_marker, select_renderer
from uvs.sim.camera import PIXEL_OFFSET

SPEC = CameraSpec(position=(1.5, 0.3, 1.0), look_at=(0.0, 0.0, 0.6), fov_deg=60.0)
Q_VIEW = [
    0.0,
    0.5,
    0.5,
    0.57,
]  # plate at (0.83, 0, 0.82) m facing +x, in view of the default camera


@pytest.fixture(scope="module")
def gen3_path() -> str:
    return gen3_urdf("kinova", locked=GEN3_LOCKED)


def _pybullet_pixels(cam: PinholeCamera, pts: np.ndarray, offset) -> np.ndarray:
    """PyBullet's pipeline: clip = P V X, NDC = clip / w, window coordinates, + pixel offset."""
    Xh = np.c_[pts, np.ones(len(pts))]
    clip = (cam.P @ cam.V @ Xh.T).T
    ndc = clip[:, :3] / clip[:, 3:4]
    u = (ndc[:, 0] + 1.0) / 2.0 * cam.width + offset[0]
    v = (1.0 - ndc[:, 1]) / 2.0 * cam.height + offset[1]
    return np.c_[u, v]


def test_spec_table_round_trip_and_validation():
    d = SPEC.to_dict()
    assert d["position"] == [1.5, 0.3, 1.0] and d["width"] == 640
    assert CameraSpec.from_dict(d) == SPEC
    # the keys of the scenario schema (crates/uvs-core/src/sim/scenario.rs, CameraConfig)
    assert set(d) == {
        "position",
        "look_at",
        "up",
        "fov_deg",
        "width",
        "height",
        "rate_hz",
        "latency_s",
        "noise_px",
        "drop_rate",
    }
    clip = CameraSpec(near=0.2, far=5.0)
    assert CameraSpec.from_dict(clip.to_dict()) == clip and clip.to_dict()["near"] == 0.2
    assert CameraSpec.from_dict({"fov_deg": 40}).fov_deg == 40.0
    with pytest.raises(ValueError, match="unknown keys \\['fov'\\]"):
        CameraSpec.from_dict({"fov": 40})
    bad = [
        ({"rate_hz": 0}, "rate_hz"),
        ({"latency_s": -0.01}, "latency_s"),
        ({"noise_px": -1}, "noise_px"),
        ({"width": 640.5}, "width"),
        ({"position": [1, 2]}, "position"),
        ({"look_at": [1.5, 0.3, 1.0], "position": [1.5, 0.3, 1.0]}, "look_at"),
        ({"up": [1.0, 0.2, 0.0], "position": [0, 0, 0], "look_at": [2.0, 0.4, 0.0]}, "up"),
        ({"near": 2.0, "far": 1.0}, "near"),
        ({"fov_deg": 180}, "fov_deg"),
    ]
    for kw, name in bad:
        with pytest.raises(ValueError, match=name):
            CameraSpec.from_dict(kw)


def test_intrinsics_extrinsics_are_exact():
    cam = PinholeCamera(SPEC)
    # a proper rotation; optical centre at the spec position; optical axis towards look_at
    np.testing.assert_allclose(cam.R_cw @ cam.R_cw.T, np.eye(3), atol=1e-6)
    assert np.linalg.det(cam.R_cw) == pytest.approx(1.0, abs=1e-6)
    np.testing.assert_allclose(cam.position, SPEC.position, atol=1e-5)
    axis = np.subtract(SPEC.look_at, SPEC.position)
    np.testing.assert_allclose(cam.R_wc[:, 2], axis / np.linalg.norm(axis), atol=1e-6)
    # image y (down) points against world up
    assert cam.R_wc[:, 1] @ np.array(SPEC.up) < 0
    # fy from the vertical field of view, square pixels
    f = SPEC.height / 2 / math.tan(math.radians(SPEC.fov_deg) / 2)
    assert cam.fy == pytest.approx(f, rel=1e-6) and cam.fx == pytest.approx(f, rel=1e-6)
    o = PIXEL_OFFSET["tiny"]
    assert (cam.cx, cam.cy) == pytest.approx((SPEC.width / 2 + o[0], SPEC.height / 2 + o[1]))
    # the look-at point projects onto the principal point
    np.testing.assert_allclose(cam.project(np.array(SPEC.look_at)), [cam.cx, cam.cy], atol=1e-4)
    # project == PyBullet's own clip/NDC/window pipeline, and == M = K [R | t]
    rng = np.random.default_rng(0)
    pts = np.array(SPEC.look_at) + rng.uniform(-0.4, 0.4, (50, 3))
    uv = cam.project(pts)
    np.testing.assert_allclose(uv, _pybullet_pixels(cam, pts, o), atol=1e-9)
    h = (cam.M @ np.c_[pts, np.ones(50)].T).T
    np.testing.assert_allclose(h[:, :2] / h[:, 2:], uv, atol=1e-9)
    assert cam.M.shape == (3, 4)
    # behind the camera -> NaN, never a wrong pixel
    behind = np.array(SPEC.position) - axis
    assert np.all(np.isnan(cam.project(behind)))


def _sphere_centroid_errors(cam: PinholeCamera, client: int, pts: np.ndarray) -> np.ndarray:
    ids = []
    for pt in pts:
        vs = p.createVisualShape(
            p.GEOM_SPHERE, radius=0.01, rgbaColor=[1, 0, 0, 1], physicsClientId=client
        )
        ids.append(p.createMultiBody(0, -1, vs, basePosition=pt.tolist(), physicsClientId=client))
    _, seg = cam.render(client, segmentation=True)
    err = []
    for b, uv in zip(ids, cam.project(pts), strict=True):
        vs, us = np.nonzero(seg == b)
        assert len(us) >= 5, "sphere not rendered"
        err.append([us.mean() - uv[0], vs.mean() - uv[1]])
    return np.array(err)


@pytest.mark.parametrize("size", [(640, 480, 60.0), (321, 243, 45.0)])
def test_rendered_points_match_projection_tiny(size):
    """Small spheres at known points: pixel centroid == project(), sub-pixel.

    This also pins down the pixel-centre convention of ER_TINY_RENDERER: column c samples
    u = c and row r samples v = r + 1 of the continuous image (offset (0, -1)); with the
    OpenGL convention (-0.5, -0.5) or none (0, 0) the mean error would be 0.5 px or 1 px.
    """
    w_, h_, fov = size
    spec = CameraSpec(
        position=SPEC.position, look_at=SPEC.look_at, width=w_, height=h_, fov_deg=fov
    )
    cam = PinholeCamera(spec, renderer="tiny")
    cid = p.connect(p.DIRECT)
    try:
        rng = np.random.default_rng(1)
        pts = np.array(spec.look_at) + rng.uniform(-0.25, 0.25, (30, 3))
        err = _sphere_centroid_errors(cam, cid, pts)
    finally:
        p.disconnect(cid)
    mean = err.mean(axis=0)
    assert np.all(np.abs(mean) < 0.1), mean
    assert np.sqrt((err**2).mean()) < 0.25
    assert np.abs(err).max() < 0.6


def test_rendered_points_match_projection_egl():
    """The EGL path (Mesa llvmpipe here): OpenGL pixel centres at half-integers."""
    if pkgutil.get_loader("eglRenderer") is None:
        pytest.skip("no eglRenderer plugin in this pybullet build")
    cid = p.connect(p.DIRECT)
    try:
        if select_renderer(cid, "egl") != "egl":
            pytest.skip("EGL plugin did not load")
        cam = PinholeCamera(SPEC, renderer="egl")
        rng = np.random.default_rng(2)
        pts = np.array(SPEC.look_at) + rng.uniform(-0.25, 0.25, (30, 3))
        err = _sphere_centroid_errors(cam, cid, pts)
    finally:
        p.disconnect(cid)
    assert np.all(np.abs(err.mean(axis=0)) < 0.1)
    assert np.sqrt((err**2).mean()) < 0.25


def test_renderer_selection():
    cid = p.connect(p.DIRECT)
    try:
        assert select_renderer(cid, "tiny") == "tiny"
        with pytest.raises(ValueError, match="renderer"):
            select_renderer(cid, "vulkan")
    finally:
        p.disconnect(cid)
    with pytest.raises(ValueError, match="renderer"):
        PinholeCamera(SPEC, renderer="vulkan")


def _run(stream: CameraStream, world: World, seconds: float):
    frames = stream.update()  # frame 0 at t = 0, before the first step
    for _ in range(int(round(seconds / world.dt))):
        world.step(np.zeros(world.n))
        frames += stream.update()
    return frames


def test_stream_timing_latency_and_noise(gen3_path):
    spec = CameraSpec(rate_hz=30.0, latency_s=0.05, noise_px=0.0)
    with World(gen3_path, active_joints=GEN3_ACTIVE, gravity=(0, 0, 0)) as w:
        attach_marker(w)
        w.reset(Q_VIEW)
        with CameraStream(spec, w, keep_rgb=False) as s:
            frames = _run(s, w, 1.0)
        # frames are captured at the first step at or after k/30 s and delivered 50 ms later
        caps = np.array([f.t_capture for f in frames])
        k = np.arange(len(frames))
        np.testing.assert_allclose(caps, np.ceil(k / 30.0 / 1e-3 - 1e-6) * 1e-3, atol=1e-9)
        dels = np.array([f.t_deliver for f in frames])
        np.testing.assert_allclose(dels - caps, 0.05, atol=1e-12)
        # delivered frames are those with t_capture + latency <= 1 s: k/30 <= 0.95
        assert len(frames) == math.floor(0.95 * 30) + 1
        assert all(f.detection is not None for f in frames)
        clean = np.array([f.detection.corners for f in frames])
        # the arm is still (no gravity, no torque): every frame sees the same corners
        assert np.abs(clean - clean[0]).max() < 1e-9

        # noisy features: corner noise of the requested std, seeded and reproducible
        spec_n = CameraSpec(rate_hz=120.0, latency_s=0.0, noise_px=0.7)
        runs = []
        for _ in range(2):
            w.reset(Q_VIEW)
            with CameraStream(spec_n, w, keep_rgb=False, seed=7) as s:
                runs.append(_run(s, w, 1.0))
        a, b = runs
        assert len(a) == 121  # t = 0, 1/120, ..., 1 s
        noise = np.array([f.detection.corners - f.detection_clean.corners for f in a])
        assert np.std(noise) == pytest.approx(0.7, rel=0.1)
        assert abs(np.mean(noise)) < 0.1
        np.testing.assert_array_equal(
            [f.detection.corners for f in a], [f.detection.corners for f in b]
        )
        f0 = a[0].detection
        from uvs.sim import diagonal_intersection, polygon_area

        assert f0.area == pytest.approx(polygon_area(f0.corners))
        np.testing.assert_allclose(f0.centroid, diagonal_intersection(f0.corners))


def test_stream_rate_above_physics_rate_takes_one_frame_per_step(gen3_path):
    with World(gen3_path, active_joints=GEN3_ACTIVE, dt=0.01) as w:
        attach_marker(w)
        w.reset(Q_VIEW)
        with CameraStream(CameraSpec(rate_hz=250.0), w, keep_rgb=False) as s:
            frames = _run(s, w, 0.1)
        assert len(frames) == 11  # one per step, t = 0, 0.01, ..., 0.1 s
        assert np.all(np.diff([f.t_capture for f in frames]) > 0)


def test_thread_worker_gives_identical_frames(gen3_path):
    spec = CameraSpec(rate_hz=60.0, latency_s=0.02)
    out = {}
    with World(gen3_path, active_joints=GEN3_ACTIVE) as w:
        attach_marker(w)
        for mode in ("none", "thread"):
            w.reset(Q_VIEW)
            with CameraStream(spec, w, worker=mode, keep_rgb=True) as s:
                out[mode] = _run(s, w, 0.3)  # the arm falls under gravity: frames differ
    a, b = out["none"], out["thread"]
    assert len(a) == len(b) > 10
    for fa, fb in zip(a, b, strict=True):
        assert fa.t_capture == fb.t_capture
        np.testing.assert_array_equal(fa.rgb, fb.rgb)
        if fa.detection is None:
            assert fb.detection is None
        else:
            np.testing.assert_array_equal(fa.detection.corners, fb.detection.corners)
    assert not np.array_equal(a[0].rgb, a[-1].rgb)


@pytest.mark.parametrize("workers", [1, 2])
def test_process_worker_gives_identical_frames(gen3_path, workers):
    """The worker processes' mirrors render and detect the very frames of the loop's own
    client (images bit for bit: only the rendered window travels back, pasted into the
    background), captured and delivered at the same instants."""
    spec = CameraSpec(rate_hz=30.0, latency_s=0.05)
    out = {}
    with World(gen3_path, active_joints=GEN3_ACTIVE) as w:
        attach_marker(w)
        for mode in ("none", "process"):
            w.reset(Q_VIEW)
            with CameraStream(spec, w, worker=mode, workers=workers, keep_rgb=True) as s:
                out[mode] = _run(s, w, 0.25)
    a, b = out["none"], out["process"]
    assert len(a) == len(b) >= 6
    for fa, fb in zip(a, b, strict=True):
        assert fa.t_capture == fb.t_capture and fa.t_deliver == fb.t_deliver
        np.testing.assert_array_equal(fa.detection.corners, fb.detection.corners)
        np.testing.assert_array_equal(fa.rgb, fb.rgb)
    assert not np.array_equal(a[0].rgb, a[-1].rgb)


def test_stream_argument_errors(gen3_path):
    with World(gen3_path, active_joints=GEN3_ACTIVE) as w:
        with pytest.raises(ValueError, match="worker"):
            CameraStream(SPEC, w, worker="gpu")
        with pytest.raises(ValueError, match="workers"):
            CameraStream(SPEC, w, workers=0)


# --- window rendering (issue 13): only the part of the image the scene can reach ----------------


def _lab_scene(gen3_path):
    """The Gen3 with its marker plus an extra box and sphere (visual-only bodies)."""
    w = World(gen3_path, active_joints=GEN3_ACTIVE)
    attach_marker(w)
    box = w.add_box([0.05, 0.08, 0.03], [0.9, 0.2, 0.7], rgba=(0.2, 0.6, 0.3, 1))
    ball = w.add_sphere(0.04, [0.8, -0.3, 0.9])
    return w, box, ball


def test_window_contains_every_drawn_pixel(gen3_path):
    """The rectangle of the projected bounding boxes holds every pixel the renderer draws
    (segmentation mask >= 0), with no margin, over random poses and moved extra bodies."""
    rng = np.random.default_rng(13)
    w, box, ball = _lab_scene(gen3_path)
    with w:
        cam = PinholeCamera(SPEC)
        for k in range(12):
            w.reset(np.asarray(Q_VIEW) + rng.normal(0.0, 0.4, 4))
            w.set_body_pose(box, [0.9, 0.2 + 0.05 * k, 0.7], p.getQuaternionFromEuler([k, 0, 1]))
            w.set_body_pose(ball, [0.8, -0.3, 0.9 - 0.03 * k])
            _, seg = cam.render(w.client, segmentation=True)
            x0, y0, x1, y1 = cam.window(w.visual_hull_points(), margin=0)
            assert (x1 - x0) * cam.height == (y1 - y0) * cam.width  # the image's aspect ratio
            ys, xs = np.nonzero(seg >= 0)
            assert len(xs) > 500
            assert x0 <= xs.min() and xs.max() < x1 and y0 <= ys.min() and ys.max() < y1


def test_window_render_matches_the_whole_image(gen3_path):
    """Along a motion of the arm, the window render is the whole-image render up to the
    renderer's rounding: pixels differ by at most one grey level, except a few edge pixels, and
    the detected corners agree to 0.05 px (the detector's error is ~0.3 px RMS)."""
    from uvs.sim.camera import render_world
    from uvs.sim.vision import MarkerDetector

    det = MarkerDetector()
    w, _, _ = _lab_scene(gen3_path)
    with w:
        cam = PinholeCamera(SPEC)
        exact = found = 0
        for k in range(40):
            w.reset(np.asarray(Q_VIEW) + 0.15 * np.sin(0.3 * k + np.arange(4)))
            full, win_none = render_world(cam, w, window=False)
            part, win = render_world(cam, w)
            assert win_none is None and win is not None and win != (0, 0, cam.width, cam.height)
            diff = np.abs(part.astype(int) - full.astype(int)).max(axis=2)
            assert np.count_nonzero(diff > 1) <= 4
            exact += not diff.any()
            a, b = det.detect(full), det.detect(part)
            assert (a is None) == (b is None)
            if a is not None:
                found += 1
                assert np.abs(a.corners - b.corners).max() < 0.05
        assert found >= 30
        assert exact >= 10  # many frames are bit-identical


def test_window_edge_cases(gen3_path):
    with World(gen3_path, active_joints=GEN3_ACTIVE) as w:
        attach_marker(w)
        w.reset(Q_VIEW)
        cam = PinholeCamera(SPEC)
        pts = w.visual_hull_points()
        assert pts.shape[1] == 3 and len(pts) % 8 == 0
        # a point behind the camera: the hull may cover any pixel, render everything
        assert cam.window(np.vstack([pts, cam.position - cam.R_wc[:, 2]])) is None
        # the scene entirely out of view: nothing to render, a white image (as rendered)
        away = PinholeCamera(CameraSpec(position=(-3.0, 0.0, 0.5), look_at=(0.0, 3.0, 0.5)))
        assert away.window(pts) == (0, 0, 0, 0)
        np.testing.assert_array_equal(
            away.render(w.client, window=(0, 0, 0, 0)), away.render(w.client)
        )
        # a body without a finite bound (a plane), even one added behind the World's back:
        # no hull, and render_world renders the whole image
        plane = p.createVisualShape(p.GEOM_PLANE, physicsClientId=w.client)
        p.createMultiBody(0, -1, plane, [0, 0, -1], physicsClientId=w.client)
        assert w.visual_hull_points() is None
        from uvs.sim.camera import render_world

        assert render_world(cam, w)[1] is None
