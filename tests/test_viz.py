"""uvs.viz: record a short session, verify the .rrd with the rerun CLI, read it back."""

from __future__ import annotations

import socket
import subprocess
import sys

import numpy as np
import pytest
from rerun.chunk import RrdReader

from uvs.robots import GEN3_ACTIVE, GEN3_LOCKED, gen3_urdf
from uvs.sim import CameraSpec, CameraStream, World, attach_marker
from uvs.viz import PATHS, TIMELINE, Dashboard, make_blueprint

Q_VIEW = np.array([0.0, 0.5, 0.5, 0.57])
DESIRED = np.array([320.0, 240.0])


def _read(path):
    """entity path -> {column name -> list of python values}, temporal rows only per column."""
    out: dict[str, dict[str, list]] = {}
    reader = RrdReader(path)
    for ch in reader.stream():
        cols = out.setdefault(ch.entity_path, {})
        rb = ch.to_record_batch()
        for name in rb.schema.names:
            if name.startswith("rerun.controls") or name == "log_time":
                continue
            cols.setdefault(name, []).extend(rb.column(name).to_pylist())
    return out, reader


@pytest.fixture(scope="module")
def session(tmp_path_factory):
    """A 0.3 s closed-loop-like session (joint PD, camera at 60 Hz) logged to an .rrd."""
    path = tmp_path_factory.mktemp("viz") / "session.rrd"
    urdf = gen3_urdf("kinova", locked=GEN3_LOCKED)
    logged = {"frames": 0, "found": 0, "scalars": [], "corners": []}
    with World(urdf, active_joints=GEN3_ACTIVE) as w:
        attach_marker(w)
        w.reset(Q_VIEW)
        spec = CameraSpec(rate_hz=60.0, latency_s=0.02)
        with CameraStream(spec, w) as cam, Dashboard("save", path) as dash:
            dash.log_robot_model(urdf)
            dash.log_camera_frustum(spec, cam.camera)
            for k in range(300):
                q, dq = w.state()
                q_ref = Q_VIEW + np.array([0.3 * np.sin(k / 50.0), 0.0, 0.0, 0.0])
                tau = 100.0 * (q_ref - q) - 3.0 * dq  # joint PD, stable at 1 kHz
                w.step(tau)
                for f in cam.update():
                    logged["frames"] += 1
                    dash.log_camera_frame(f.t_capture, f.rgb, f.detection, desired=DESIRED)
                    if f.detection is not None:
                        logged["found"] += 1
                        logged["corners"].append(f.detection.corners)
                        err = f.detection.centroid - DESIRED
                        dash.log_features(f.t_capture, f.detection.centroid, DESIRED)
                        dash.log_scalars(
                            f.t_capture, {"image_error/u": err[0], "image_error/v": err[1]}
                        )
                        logged["scalars"].append(err[0])
                if k % 10 == 0:
                    dash.log_robot(
                        w.t, w.link_poses(), joint_positions=dict(zip(GEN3_ACTIVE, q, strict=True))
                    )
                    dash.log_scalars(w.t, {"torque": tau, "lyapunov/V": float(q @ q)})
    return path, logged


def test_rrd_verifies(session):
    path, _ = session
    r = subprocess.run(
        [sys.executable, "-m", "rerun", "rrd", "verify", str(path)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "verified without error" in r.stdout + r.stderr


def test_rrd_contents(session):
    path, logged = session
    data, reader = _read(path)
    assert len(reader.recordings()) == 1 and len(reader.blueprints()) == 1
    assert logged["frames"] >= 15 and logged["found"] == logged["frames"]
    # the camera image, one per frame, on the sim timeline
    img = data["/" + PATHS["image"]]
    assert len(img["EncodedImage:blob"]) == logged["frames"]
    assert TIMELINE in img
    # the features: detected corners drawn in Rerun's pixel convention (+0.5)
    corners = data["/" + PATHS["corners"]]["Points2D:positions"]
    np.testing.assert_allclose(np.array(corners[0]), logged["corners"][0] + 0.5, atol=1e-4)
    assert "LineStrips2D:strips" in data["/" + PATHS["trail_actual"]]
    assert "Points2D:positions" in data["/" + PATHS["desired"]]
    # the error series
    u = [x[0] for x in data["/plots/image_error/u"]["Scalars:scalars"]]
    np.testing.assert_allclose(u, logged["scalars"])
    # a vector is one entity with one named series per component, sent in columns
    torque = data["/plots/torque"]
    assert [len(row) for row in torque["Scalars:scalars"]] == [4] * 30
    assert torque["SeriesLines:names"] == [["torque[0]", "torque[1]", "torque[2]", "torque[3]"]]
    assert "Scalars:scalars" in data["/plots/lyapunov/V"]
    # the robot: URDF geometry, static joint tree, moving joint transforms, PyBullet link frames
    assert any(p.startswith("/world/robot/gen3_kinova/visual_geometries/") for p in data)
    moving = {
        (c[0], p[0])
        for j in GEN3_ACTIVE
        for c, p in zip(
            data[f"/{PATHS['joints']}/{j}"]["Transform3D:child_frame"],
            data[f"/{PATHS['joints']}/{j}"]["Transform3D:parent_frame"],
            strict=True,
        )
    }
    assert ("shoulder_link", "base_link") in moving and (
        "forearm_link",
        "half_arm_2_link",
    ) in moving
    assert len(data[f"/{PATHS['joints']}/joint_1"]["Transform3D:quaternion"]) == 30
    assert "Transform3D:translation" in data[f"/{PATHS['links']}/target_link"]
    # the camera frustum
    cam = data["/" + PATHS["camera"]]
    assert "Pinhole:image_from_camera" in cam and "Transform3D:mat3x3" in cam


def test_series_are_batched_and_named(tmp_path):
    """Time series go out in columns: one send_columns per entity per batch_rows rows, against
    one rr.log per scalar before (issue 12: about 170x fewer messages)."""
    path = tmp_path / "batched.rrd"
    calls = {"log": 0, "send_columns": 0}
    with Dashboard("save", path, batch_rows=100) as d:
        log, send = d.rec.log, d.rec.send_columns

        def count(name, fn):
            def wrapper(*a, **k):
                calls[name] += 1
                return fn(*a, **k)

            return wrapper

        d.rec.log, d.rec.send_columns = count("log", log), count("send_columns", send)
        names = {"torque": ["joint_1", "joint_2", "joint_4", "joint_6"]}
        for k in range(1000):
            d.log_scalars(k * 0.125, {"torque": np.arange(4.0) + k, "lyapunov/V": float(k)}, names)
    # 2 static SeriesLines + 10 batches of 100 rows for each of the 2 entities
    assert calls == {"log": 2, "send_columns": 20}
    data, _ = _read(path)
    t = data["/plots/torque"]
    assert t["SeriesLines:names"] == [names["torque"]]
    np.testing.assert_allclose(
        np.array(t["Scalars:scalars"]), np.arange(4.0) + np.arange(1000)[:, None]
    )
    np.testing.assert_allclose([x.total_seconds() for x in t[TIMELINE]], np.arange(1000) * 0.125)
    assert data["/plots/lyapunov/V"]["SeriesLines:names"] == [["V"]]
    with Dashboard("save", tmp_path / "x.rrd") as d:
        with pytest.raises(ValueError, match="names"):
            d.log_scalars(0.0, {"torque": np.zeros(4)}, {"torque": ["a"]})
        d.log_scalars(0.0, {"torque": np.zeros(4)})
        with pytest.raises(ValueError, match="components"):
            d.log_scalars(0.1, {"torque": np.zeros(3)})


def test_not_found_frame_is_logged(tmp_path):
    path = tmp_path / "lost.rrd"
    with Dashboard("save", path, jpeg_quality=None) as d:
        d.log_camera_frame(0.5, np.zeros((48, 64, 3), np.uint8), None, desired=[10.0, 20.0])
    data, _ = _read(path)
    assert "Image:buffer" in data["/" + PATHS["image"]]
    assert data["/events"]["TextLog:text"] == [["marker not found"]]


def test_spawn_without_display_falls_back_to_save(tmp_path, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "fallback.rrd"
    with pytest.warns(UserWarning, match="no display"):
        d = Dashboard("spawn", path)
    assert d.mode == "save" and d.path == path
    d.log_scalars(0.0, {"lyapunov/V": 1.0})
    d.close()
    assert path.stat().st_size > 0


def _listening_addresses(port: int) -> set[str]:
    """Local addresses with a LISTEN socket on ``port`` (from /proc/net/tcp and tcp6)."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = open(table).read().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            fields = line.split()
            addr, p = fields[1].split(":")
            if int(p, 16) == port and fields[3] == "0A":
                found.add(addr)
    return found


def test_serve_binds_loopback_only():
    grpc_port, web_port = _free_port(), _free_port()
    d = Dashboard("serve", grpc_port=grpc_port, web_port=web_port)
    try:
        assert d.url == f"rerun+http://127.0.0.1:{grpc_port}/proxy"
        d.log_scalars(0.0, {"lyapunov/V": 1.0})
        d.flush()
        for port in (grpc_port, web_port):
            addrs = _listening_addresses(port)
            assert addrs == {"0100007F"}, (port, addrs)  # 127.0.0.1, nothing else
    finally:
        d.close()
    assert not _listening_addresses(grpc_port) and not _listening_addresses(web_port)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_bad_arguments(tmp_path):
    with pytest.raises(ValueError, match="mode"):
        Dashboard("show")
    with pytest.raises(ValueError, match="path"):
        Dashboard("save")
    with Dashboard("save", tmp_path / "x.rrd") as d:
        with pytest.raises(ValueError, match="rgb must be uint8"):
            d.log_camera_frame(0.0, np.zeros((4, 4, 3), np.float32))
        with pytest.raises(ValueError, match="log_robot_model"):
            d.log_robot(0.0, joint_positions={"joint_1": 0.0})
        with pytest.raises(ValueError, match="actual"):
            d.log_features(0.0, actual=[1.0, np.nan])
        with pytest.raises(ValueError, match="t must be finite"):
            d.set_time(float("inf"))


def _views(container):
    for item in container.contents:
        if hasattr(item, "origin"):
            yield item
        else:
            yield from _views(item)


def test_blueprint_layout():
    """Camera image, 3-D scene and the six time-series panels the issue asks for."""
    views = {
        v.name: (type(v).__name__, str(v.origin)) for v in _views(make_blueprint().root_container)
    }
    assert views["Camera"] == ("Spatial2DView", PATHS["image"])
    assert views["Scene"] == ("Spatial3DView", "/")
    series = {o for kind, o in views.values() if kind == "TimeSeriesView"}
    assert series == {
        f"plots/{g}"
        for g in (
            "image_error",
            "area_error",
            "observer_error",
            "estimates",
            "torque",
            "lyapunov",
            "vision",
        )
    }
    assert views["Events"] == ("TextLogView", PATHS["events"])
