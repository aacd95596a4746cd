"""uvs.sim vision: ArUco texture on the Gen3 plate, detection accuracy, not-found cases."""

from __future__ import annotations

import logging

import cv2
import numpy as np
import pytest

from uvs.robots import GEN3_ACTIVE, GEN3_LOCKED, gen3_urdf
from uvs.sim import (
    Q_FACING_CAMERA,
    CameraSpec,
    CameraStream,
    MarkerDetector,
    PinholeCamera,
    World,
    attach_marker,
    diagonal_intersection,
    gen3_lab,
    polygon_area,
)
from uvs.sim.marker import plate_image, plate_marker_corners

SPEC = CameraSpec()  # the default camera: (2, 0, 0.9) m looking at (0.6, 0, 0.75) m, 50 deg
Q_VIEW = np.array([0.0, 0.5, 0.5, 0.57])


@pytest.fixture(scope="module", params=["kinova", "seed"])
def lab(request):
    w = World(gen3_urdf(request.param, locked=GEN3_LOCKED), active_joints=GEN3_ACTIVE)
    marker = attach_marker(w)
    yield w, marker, PinholeCamera(SPEC)
    w.close()


def _facing(w, marker, cam) -> float:
    c = marker.center_world(w)
    n = w.point_world(marker.link, [0.0, 0.0, 1.0]) - w.point_world(marker.link, [0.0, 0.0, 0.0])
    to_cam = cam.position - c
    return float(n @ to_cam / np.linalg.norm(to_cam))


def _poses(w, marker, cam, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        q = Q_VIEW + rng.uniform([-0.4, -0.3, -0.3, -0.5], [0.4, 0.3, 0.3, 0.5])
        w.reset(q)
        if _facing(w, marker, cam) > 0.6 and cam.in_view(marker.corners_world(w), 15).all():
            out.append(q)
    return out


def test_geometry_helpers():
    sq = np.array([[0, 0], [2, 0], [2, 3], [0, 3]], float)
    assert polygon_area(sq) == 6.0 and polygon_area(sq[::-1]) == 6.0
    np.testing.assert_allclose(diagonal_intersection(sq), [1.0, 1.5])
    quad = np.array([[0, 0], [4, 0], [2, 2], [0, 2]], float)  # diagonals meet off the mean
    np.testing.assert_allclose(diagonal_intersection(quad), [4 / 3, 4 / 3])


def test_plate_texture_layout():
    img = plate_image(0, "DICT_4X4_50", marker_px=500)
    assert img.shape == (600, 600)  # 0.10 m marker + 0.01 m white border each side = 0.12 m
    assert img[:50].min() == 255 and img[:, -50:].min() == 255  # white border
    assert img[50:60, 50:60].max() == 0  # black marker border
    det = MarkerDetector(0).detect(img)
    assert det is not None
    # texture order: TL, TR, BR, BL of the image
    np.testing.assert_allclose(
        det.corners, [[49.5, 49.5], [549.5, 49.5], [549.5, 549.5], [49.5, 549.5]], atol=0.6
    )
    with pytest.raises(ValueError, match="marker_id"):
        plate_image(50, "DICT_4X4_50")
    with pytest.raises(ValueError, match="dictionary"):
        plate_image(0, "DICT_9X9_1")


def test_centroid_is_the_projected_marker_centre(lab):
    w, marker, cam = lab
    w.reset(Q_VIEW + [0.3, 0.1, -0.2, 0.3])
    uv = cam.project(marker.corners_world(w))
    np.testing.assert_allclose(
        diagonal_intersection(uv), cam.project(marker.center_world(w)), atol=1e-9
    )


def test_corners_match_true_projection(lab):
    """Acceptance: detected corners vs projected plate corners, < 0.5 px RMS, same order."""
    w, marker, cam = lab
    det = MarkerDetector(marker.marker_id, marker.dictionary)
    errs = []
    for q in _poses(w, marker, cam, 10, seed=3):
        w.reset(q)
        d = det.detect(cam.render(w.client))
        assert d is not None, f"marker not found at q={q}"
        true = cam.project(marker.corners_world(w))
        e = d.corners - true
        assert np.abs(e).max() < 2.0, f"corner order or texture orientation wrong at q={q}: {e}"
        errs.append(e)
        assert d.area == pytest.approx(polygon_area(true), rel=0.03)
        np.testing.assert_allclose(d.centroid, cam.project(marker.center_world(w)), atol=0.5)
    E = np.array(errs)
    rms = float(np.sqrt((E**2).mean()))
    print(f"corner RMS {rms:.3f} px, max {np.abs(E).max():.3f} px over {len(E)} poses")
    assert rms < 0.5, rms
    assert np.all(np.abs(E.reshape(-1, 2).mean(axis=0)) < 0.15)  # no bias: pixel convention


def test_detection_in_a_region_of_interest_matches_the_whole_image(lab):
    """``detect(img, roi=window)`` on a window render (background outside the window) finds the
    same marker as the whole-image detection, corners within the sub-pixel refinement's
    stopping accuracy (0.001 px); an empty region finds nothing."""
    from uvs.sim.camera import render_world

    w, marker, cam = lab
    det = MarkerDetector(marker.marker_id, marker.dictionary)
    for q in _poses(w, marker, cam, 10, seed=5):
        w.reset(q)
        rgb, win = render_world(cam, w)
        assert win is not None and (win[2] - win[0]) < cam.width
        a, b = det.detect(rgb), det.detect(rgb, roi=win)
        assert a is not None and b is not None
        assert np.abs(a.corners - b.corners).max() <= 1e-3
    assert det.detect(rgb, roi=(0, 0, 0, 0)) is None


def test_not_found_cases(lab):
    w, marker, cam = lab
    det = MarkerDetector(marker.marker_id, marker.dictionary)
    w.reset(Q_VIEW)
    assert det.detect(cam.render(w.client)) is not None
    # another id is not our marker
    other = MarkerDetector(marker.marker_id + 1, marker.dictionary)
    assert other.detect(cam.render(w.client)) is None
    # plate turned away from the camera (back face)
    w.reset(Q_VIEW + [np.pi, 0, 0, 0])
    assert _facing(w, marker, cam) < 0
    assert det.detect(cam.render(w.client)) is None
    # out of view: camera looking elsewhere
    away = PinholeCamera(CameraSpec(position=SPEC.position, look_at=(2.0, 2.0, 0.9)))
    w.reset(Q_VIEW)
    assert not away.in_view(marker.corners_world(w)).any()
    assert det.detect(away.render(w.client)) is None
    # too small: far away
    far = PinholeCamera(CameraSpec(position=(12.0, 0.0, 0.9), look_at=(0.6, 0.0, 0.8), far=20))
    assert det.detect(far.render(w.client)) is None
    # blank and noise images; wrong image types are a ValueError
    assert det.detect(np.zeros((480, 640, 3), np.uint8)) is None
    rng = np.random.default_rng(0)
    assert det.detect(rng.integers(0, 256, (480, 640), dtype=np.uint8)) is None
    with pytest.raises(ValueError, match="image must be uint8"):
        det.detect(np.zeros((480, 640, 3), np.float32))
    with pytest.raises(ValueError, match="image must be uint8"):
        det.detect(np.zeros((480, 640, 2), np.uint8))


def test_occluder_hides_marker(lab):
    w, marker, cam = lab
    det = MarkerDetector(marker.marker_id, marker.dictionary)
    w.reset(Q_VIEW)
    c = marker.center_world(w)
    box = w.add_box([0.02, 0.15, 0.15], (c + cam.position) / 2, rgba=(0.3, 0.3, 0.8, 1))
    try:
        assert det.detect(cam.render(w.client)) is None
    finally:
        w.set_body_pose(box, [0.0, 5.0, -5.0])  # park it out of sight for the other tests
    assert det.detect(cam.render(w.client)) is not None


def test_marker_hidden_mid_run_keeps_going(caplog):
    """Acceptance: hide the marker mid-run; no exception, 'not found' reported and logged."""
    with World(gen3_urdf("kinova", locked=GEN3_LOCKED), active_joints=GEN3_ACTIVE) as w:
        attach_marker(w)
        cam = PinholeCamera(SPEC)
        w.reset(Q_VIEW)
        # a board 0.3 m in front of the lens hides the marker wherever the (sagging) arm holds it
        axis = cam.R_wc[:, 2]
        in_front = cam.position + 0.3 * axis
        box = w.add_box([0.01, 0.4, 0.4], [0.0, 5.0, -5.0], rgba=(0.3, 0.3, 0.8, 1))
        spec = CameraSpec(rate_hz=60.0, latency_s=0.02)
        got = []
        with caplog.at_level(logging.INFO, logger="uvs.sim.camera"):
            for worker in ("none", "thread"):
                w.reset(Q_VIEW)
                w.set_body_pose(box, [0.0, 5.0, -5.0])
                with CameraStream(spec, w, worker=worker, keep_rgb=False) as s:
                    frames = s.update()
                    for k in range(600):
                        if k == 200:
                            w.set_body_pose(box, in_front)
                        if k == 400:
                            w.set_body_pose(box, [0.0, 5.0, -5.0])
                        q, dq = w.state()
                        w.step(100.0 * (Q_VIEW - q) - 3.0 * dq)  # joint PD (stable at 1 kHz)
                        frames += s.update()
                    got.append([(f.t_capture, f.detection is not None) for f in frames])
                    assert [e for _, e in s.events] == [
                        "marker found",
                        "marker not found",
                        "marker found",
                    ]
                    assert s.frames_lost > 0
        assert got[0] == got[1]  # same result with the render worker
        seen = dict(got[0])
        assert all(v for t, v in seen.items() if t < 0.2 - 1e-9)
        assert not any(v for t, v in seen.items() if 0.2 + 1e-9 < t < 0.4 - 1e-9)
        assert all(v for t, v in seen.items() if t > 0.4 + 1e-9)
        assert any("marker not found" in r.getMessage() for r in caplog.records)


def test_gen3_lab_sees_marker_with_default_camera():
    w, marker = gen3_lab("seed", marker_id=3)
    with w:
        cam = PinholeCamera(CameraSpec())
        assert w.active_joints == list(GEN3_ACTIVE)
        np.testing.assert_allclose(w.state()[0], Q_FACING_CAMERA)
        d = MarkerDetector(3).detect(cam.render(w.client))
        assert d is not None and d.marker_id == 3
        assert MarkerDetector(0).detect(cam.render(w.client)) is None


def test_plate_corners_order_is_clockwise_facing_viewer():
    c = plate_marker_corners(0.1, 0.001)
    assert c.shape == (4, 3) and np.all(c[:, 2] == 0.001)
    # seen from +z (x right, y up): TL, TR, BR, BL -> clockwise, i.e. negative signed area
    x, y = c[:, 0], c[:, 1]
    assert 0.5 * (np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))) < 0
    params = MarkerDetector()._detector.getDetectorParameters()
    assert params.cornerRefinementMethod == cv2.aruco.CORNER_REFINE_SUBPIX
