"""Live / recorded Rerun dashboard of an experiment (rerun-sdk 0.41).

Modes:

* ``"save"`` — write an .rrd file (``path``; the default when there is no display);
* ``"spawn"`` — start the native viewer and stream to it; needs a display (``DISPLAY`` or
  ``WAYLAND_DISPLAY``): without one the dashboard falls back to ``"save"`` and says so;
* ``"serve"`` — a gRPC server bound to 127.0.0.1 plus the web viewer (its URL in ``self.url``).

Sim time is the timeline (``sim``, a duration in seconds). Pixel coordinates handed to the
dashboard follow OpenCV (integer at pixel centres); Rerun puts pixel centres at half-integers, so
the dashboard adds 0.5 when drawing over the image and in the Pinhole's principal point.
"""

from __future__ import annotations

import contextlib
import logging
import os
import queue
import signal
import socket
import subprocess
import sys
import threading
import time
import warnings
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import rerun as rr

from uvs.viz.blueprint import PATHS, PLOT_GROUPS, TIMELINE, make_blueprint

__all__ = ["Dashboard", "has_display"]

_log = logging.getLogger("uvs.viz")

_GREEN = (40, 220, 60)
_RED = (240, 60, 40)
_BLUE = (60, 140, 255)
_PLOT_GROUPS = {sub for _, sub in PLOT_GROUPS}


def has_display() -> bool:
    """True when a native window can be opened (X11 or Wayland display present)."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _wait_listening(host: str, port: int, proc: subprocess.Popen, timeout: float = 20.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if proc.poll() is not None:
            _stop_group(proc)
            raise RuntimeError(
                f"rerun server exited with code {proc.returncode} (port {port} busy?)"
            )
        with socket.socket() as s:
            s.settimeout(0.2)
            if s.connect_ex((host, port)) == 0:
                time.sleep(0.1)  # the listener must be our child: it has not died on bind
                if proc.poll() is None:
                    return
                continue
        time.sleep(0.1)
    _stop_group(proc)
    raise RuntimeError(f"rerun server did not listen on {host}:{port} within {timeout} s")


def _claim_port(port: int, what: str) -> int:
    """``port`` if nothing listens on 127.0.0.1:port (0: a free port picked by the OS), else
    ``OSError`` in one line: the recording must not stream to someone else's server."""
    if not (isinstance(port, int) and not isinstance(port, bool) and 0 <= port <= 65535):
        raise ValueError(f"{what}: expected a port number in [0, 65535], got {port!r}")
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        try:
            s.bind(("127.0.0.1", port))
        except OSError:
            raise OSError(
                f"{what}: port {port} on 127.0.0.1 is already in use; choose another port "
                f"(0 picks a free one)"
            ) from None
        return s.getsockname()[1]


def _rerun_cli() -> list[str]:
    """Command of the rerun CLI shipped with rerun-sdk (its binary when it can be found)."""
    try:
        import rerun_cli

        exe = Path(rerun_cli.__file__).parent / "rerun"
        if exe.is_file() and os.access(exe, os.X_OK):
            return [str(exe)]
    except ImportError:  # pragma: no cover - rerun-sdk ships rerun_cli
        pass
    return [sys.executable, "-m", "rerun"]  # pragma: no cover


def _stop_group(proc: subprocess.Popen) -> None:
    """End the server child and its own process group (started with start_new_session)."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


class _Batch:
    """Pending rows of one entity, sent as one ``rr.send_columns`` message: ``build(rows)``
    turns the buffered rows into the component columns."""

    __slots__ = ("width", "times", "rows", "build")

    def __init__(self, width: int, build) -> None:
        self.width = width
        self.times: list[float] = []
        self.rows: list = []
        self.build = build


def _time_column(seconds) -> rr.TimeColumn:
    """Sim times (s) as a duration column, rounded to whole nanoseconds (as ``set_time`` does;
    a float array would be truncated, 2.05 s becoming 2.049999999 s)."""
    ns = np.round(np.asarray(seconds, dtype=np.float64) * 1e9).astype(np.int64)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _scalar_columns(rows):
    a = np.asarray(rows, dtype=np.float64)
    cols = rr.Scalars.columns(scalars=a.reshape(-1))
    return cols.partition(lengths=np.full(a.shape[0], a.shape[1])) if a.shape[1] > 1 else cols


def _pose_columns(rows):
    a = np.asarray(rows, dtype=np.float64)
    return rr.Transform3D.columns(translation=a[:, :3], quaternion=a[:, 3:])


def _strip_columns(rows):
    return rr.LineStrips2D.columns(strips=[np.asarray(r, np.float32) for r in rows])


def _points_columns(rows):
    a = np.asarray(rows, dtype=np.float64)
    cols = rr.Points3D.columns(positions=a.reshape(-1, 3))
    return cols.partition(lengths=np.full(a.shape[0], a.shape[1]))


def _path_part(name: str) -> str:
    return rr.escape_entity_path_part(str(name))


class Dashboard:
    """Log an experiment to Rerun: camera, features, robot, scalars, events.

    Parameters
    ----------
    mode:
        "save", "spawn" or "serve" (see the module docstring).
    path:
        .rrd file for "save" (required) and for the "spawn" fallback (default ``uvs.rrd``).
    app_id:
        Rerun application id.
    grpc_port, web_port, open_browser:
        For "serve": ports of the gRPC server and of the web viewer, both bound to 127.0.0.1
        (a ``python -m rerun --serve-web --bind 127.0.0.1`` child process, ended by `close`).
        A port something already listens on is refused (``OSError``, one line); 0 picks a free
        port (the ports used are in ``grpc_port`` / ``web_port`` and in ``web_url``).
    trail:
        Number of past feature positions drawn as trails over the image.
    jpeg_quality:
        Camera frames are stored as JPEG of this quality (about 40 kB instead of 900 kB a frame
        at 640×480); None stores raw RGB.
    batch_rows:
        Time-series rows buffered per entity before they are sent as one column batch.
    threaded:
        Encode and log camera frames on a worker thread (default); False does it inline.
    """

    def __init__(
        self,
        mode: str = "save",
        path: str | Path | None = None,
        *,
        app_id: str = "uvs",
        recording_id: str | None = None,
        grpc_port: int = 9876,
        web_port: int = 9090,
        open_browser: bool = False,
        trail: int = 300,
        jpeg_quality: int | None = 90,
        batch_rows: int = 256,
        threaded: bool = True,
    ) -> None:
        if mode not in ("save", "spawn", "serve"):
            raise ValueError(f"mode must be 'save', 'spawn' or 'serve', got {mode!r}")
        if not (isinstance(trail, int) and trail >= 2):
            raise ValueError(f"trail must be an int >= 2, got {trail!r}")
        if jpeg_quality is not None and not (
            isinstance(jpeg_quality, int) and 1 <= jpeg_quality <= 100
        ):
            raise ValueError(
                f"jpeg_quality must be None or an int in [1, 100], got {jpeg_quality!r}"
            )
        if not (isinstance(batch_rows, int) and batch_rows >= 1):
            raise ValueError(f"batch_rows must be an int >= 1, got {batch_rows!r}")
        self.batch_rows = batch_rows
        self._batches: dict[str, _Batch] = {}
        self._t = 0.0
        self._worker_error: Exception | None = None
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        if threaded:
            self._queue = queue.Queue(maxsize=64)  # bounded: a slow disk slows the loop down
            self._thread = threading.Thread(target=self._work, name="uvs-dashboard", daemon=True)
            self._thread.start()
        self.jpeg_quality = jpeg_quality
        self.requested_mode = mode
        self.url: str | None = None
        self.path: Path | None = None
        self.trail = trail
        self._trails: dict[str, list[np.ndarray]] = {"actual": [], "desired": []}
        self._urdf_tree = None
        self._joints: dict[str, Any] = {}
        self._closed = False
        self._server: subprocess.Popen | None = None
        if mode == "spawn" and not has_display():
            fallback = Path(path) if path is not None else Path("uvs.rrd")
            msg = f"no display for --viewer spawn: recording to {fallback} instead"
            warnings.warn(msg, stacklevel=2)
            _log.warning(msg)
            mode, path = "save", fallback
        if mode == "save" and path is None:
            raise ValueError("path: an .rrd path is required in 'save' mode")
        self.mode = mode
        self.rec = rr.RecordingStream(app_id, recording_id=recording_id)
        blueprint = make_blueprint()
        if mode == "save":
            self.path = Path(path)
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(self.path, default_blueprint=blueprint)
        elif mode == "spawn":
            self.rec.spawn(default_blueprint=blueprint)
        else:
            # rr.serve_web_viewer binds 0.0.0.0; the rerun CLI takes --bind, so it hosts both the
            # gRPC proxy and the web viewer on 127.0.0.1 and this recording connects to it.
            # The rerun binary itself is our child (so that waiting for it means its sockets are
            # closed); `python -m rerun` would run it as a grandchild. Own session either way.
            # Both ports are checked free first: never stream to a foreign listener.
            grpc_port = _claim_port(grpc_port, "grpc_port")
            web_port = _claim_port(web_port, "web_port")
            if grpc_port == web_port:
                raise ValueError(f"web_port: must differ from grpc_port ({grpc_port})")
            self._server = subprocess.Popen(
                [
                    *_rerun_cli(),
                    "--serve-web",
                    "--bind",
                    "127.0.0.1",
                    "--port",
                    str(int(grpc_port)),
                    "--web-viewer-port",
                    str(int(web_port)),
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
                start_new_session=True,
            )
            _wait_listening("127.0.0.1", int(grpc_port), self._server)
            self.grpc_port, self.web_port = int(grpc_port), int(web_port)
            self.url = f"rerun+http://127.0.0.1:{int(grpc_port)}/proxy"
            self.web_url = f"http://127.0.0.1:{int(web_port)}/?url={self.url}"
            self.rec.connect_grpc(self.url, default_blueprint=blueprint)
            _log.info("dashboard: web viewer at %s", self.web_url)
            if open_browser:
                import webbrowser

                webbrowser.open(self.web_url)
        self.rec.log("/", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)

    # ------------------------------------------------------------------------------- time
    def set_time(self, t: float) -> None:
        """Set the sim-time cursor (seconds) for the following logs."""
        t = float(t)
        if not np.isfinite(t):
            raise ValueError("t must be finite")
        self._t = t
        self.rec.set_time(TIMELINE, duration=t)

    def _stamp(self, t: float) -> None:
        """The time of the following batched rows (no Rerun call: batches carry their times)."""
        t = float(t)
        if not np.isfinite(t):
            raise ValueError("t must be finite")
        self._t = t

    # ----------------------------------------------------------------------------- static
    def log_robot_model(
        self,
        urdf_path: str | Path,
        base_position: Sequence[float] = (0.0, 0.0, 0.0),
        base_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
    ) -> None:
        """Log the URDF once (Rerun's built-in URDF loader) and attach its root to the world."""
        urdf_path = Path(urdf_path)
        if not urdf_path.is_file():
            raise ValueError(f"urdf_path: no such file {urdf_path}")
        self.rec.log_file_from_path(urdf_path, entity_path_prefix=PATHS["robot"], static=True)
        tree = rr.urdf.UrdfTree.from_file_path(urdf_path)
        self._urdf_tree = tree
        self._joints = {j.name: j for j in tree.joints() if j.joint_type != "fixed"}
        root = tree.root_link().name
        self.rec.log(
            PATHS["base"],
            rr.Transform3D(
                translation=np.asarray(base_position, dtype=np.float64),
                quaternion=rr.Quaternion(xyzw=np.asarray(base_orientation, dtype=np.float64)),
                parent_frame=f"tf#/{PATHS['world']}",
                child_frame=root,
            ),
            static=True,
        )

    def log_camera_frustum(self, spec, pinhole) -> None:
        """Log the camera's extrinsics and intrinsics (static): the frustum in the 3-D view."""
        K = np.array(pinhole.K, dtype=np.float64)
        K_rr = K.copy()
        K_rr[0, 2] += 0.5  # OpenCV -> Rerun pixel-centre convention
        K_rr[1, 2] += 0.5
        self.rec.log(
            PATHS["camera"],
            rr.Transform3D(translation=pinhole.position, mat3x3=pinhole.R_wc),
            rr.Pinhole(
                image_from_camera=K_rr,
                resolution=[spec.width, spec.height],
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3,
            ),
            static=True,
        )

    # ---------------------------------------------------------------------------- temporal
    def log_robot(
        self,
        t: float,
        link_poses: Mapping[str, tuple[Any, Any]] | None = None,
        *,
        joint_positions: Mapping[str, float] | None = None,
    ) -> None:
        """Robot state at sim time ``t``.

        ``link_poses`` (link name -> (position, quaternion xyzw), e.g. ``World.link_poses()``)
        logs PyBullet's link frames as axes under world/links; ``joint_positions`` (joint name ->
        rad) moves the URDF model logged by `log_robot_model` through its joint transforms.
        """
        self._stamp(t)
        if joint_positions:
            if self._urdf_tree is None:
                raise ValueError("joint_positions: log_robot_model() must be called first")
            for name, value in joint_positions.items():
                joint = self._joints.get(name)
                if joint is None:
                    raise ValueError(f"joint_positions: {name!r} is not a movable URDF joint")
                v = float(value)
                if not np.isfinite(v):
                    raise ValueError(f"joint_positions: {name!r} is not finite")
                path = f"{PATHS['joints']}/{_path_part(name)}"
                b = self._batches.get(path)
                if b is None:
                    b = self._batches[path] = _Batch(
                        1, lambda rows, j=joint: j.compute_transform_columns(rows, clamp=False)
                    )
                self._push(path, b, v)
        if link_poses:
            for name, (pos, quat) in link_poses.items():
                path = f"{PATHS['links']}/{_path_part(name)}"
                b = self._batches.get(path)
                if b is None:
                    self.rec.log(path, rr.TransformAxes3D(0.05), static=True)
                    b = self._batches[path] = _Batch(7, _pose_columns)
                row = np.concatenate([np.asarray(pos, np.float64), np.asarray(quat, np.float64)])
                self._push(path, b, row)

    def _push(self, path: str, batch: _Batch, row) -> None:
        batch.times.append(self._t)
        batch.rows.append(row)
        if len(batch.times) >= self.batch_rows:
            self._send(path, batch)

    def _send(self, path: str, batch: _Batch) -> None:
        if not batch.times:
            return
        self.rec.send_columns(
            path,
            indexes=[_time_column(batch.times)],
            columns=batch.build(batch.rows),
        )
        batch.times.clear()
        batch.rows.clear()

    def _flush_batches(self) -> None:
        for path, batch in self._batches.items():
            self._send(path, batch)

    def log_camera_frame(
        self,
        t: float,
        rgb: np.ndarray | None,
        detection=None,
        desired: np.ndarray | None = None,
    ) -> None:
        """A camera frame at sim time ``t`` (its capture time): image, detected corners,
        outline and centroid (or a "marker not found" event), desired corners/centroid.

        The JPEG encoding and the logging run on the dashboard's worker thread (OpenCV releases
        the GIL while encoding), so the caller's loop only pays for a copy of the frame."""
        t = float(t)
        if not np.isfinite(t):
            raise ValueError("t must be finite")
        img = None
        if rgb is not None:
            img = np.asarray(rgb)
            if img.dtype != np.uint8 or img.ndim != 3 or img.shape[2] != 3:
                raise ValueError(f"rgb must be uint8 (H, W, 3), got {img.dtype} {img.shape}")
            img = img.copy()  # the caller may reuse its buffer
        d = None
        if desired is not None:
            d = np.atleast_2d(np.asarray(desired, dtype=np.float64)) + 0.5
            if d.shape[1] != 2:
                raise ValueError(f"desired must be (2,) or (N, 2) pixels, got {d.shape}")
        corners = centroid = None
        if detection is not None:
            corners = np.asarray(detection.corners, dtype=np.float64) + 0.5
            centroid = np.asarray(detection.centroid, dtype=np.float64)[None] + 0.5
        self._submit(self._write_frame, t, img, corners, centroid, d)

    def _write_frame(self, t, img, corners, centroid, desired) -> None:
        self.rec.set_time(TIMELINE, duration=t)  # (the time cursor is per thread)
        if img is not None:
            if self.jpeg_quality is None:
                self.rec.log(PATHS["image"], rr.Image(img))
            else:
                ok, buf = cv2.imencode(
                    ".jpg", img[:, :, ::-1], [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality]
                )
                if not ok:  # pragma: no cover - OpenCV always encodes a uint8 image
                    raise RuntimeError("JPEG encoding failed")
                self.rec.log(
                    PATHS["image"], rr.EncodedImage(contents=buf.tobytes(), media_type="image/jpeg")
                )
        if corners is None:
            self.rec.log(PATHS["corners"], rr.Clear(recursive=False))
            self.rec.log(PATHS["outline"], rr.Clear(recursive=False))
            self.rec.log(PATHS["centroid"], rr.Clear(recursive=False))
            self.rec.log(PATHS["events"], rr.TextLog("marker not found", level="WARN"))
        else:
            c = corners
            self.rec.log(
                PATHS["corners"],
                rr.Points2D(c, radii=2.5, colors=_GREEN, labels=["0", "1", "2", "3"]),
            )
            self.rec.log(PATHS["outline"], rr.LineStrips2D([np.vstack([c, c[:1]])], colors=_GREEN))
            self.rec.log(PATHS["centroid"], rr.Points2D(centroid, radii=3.5, colors=_GREEN))
        if desired is not None:
            self.rec.log(PATHS["desired"], rr.Points2D(desired, radii=3.5, colors=_RED))

    # ------------------------------------------------------------------------- the worker
    def _submit(self, fn, *args) -> None:
        if self._worker_error is not None:
            err, self._worker_error = self._worker_error, None
            raise RuntimeError(f"dashboard: logging failed: {err}") from err
        if self._queue is None:
            fn(*args)
            return
        self._queue.put((fn, args))

    def _work(self) -> None:
        while True:
            item = self._queue.get()
            try:
                if item is None:
                    return
                fn, args = item
                fn(*args)
            except Exception as exc:  # reported to the caller at the next submit / close
                self._worker_error = exc
            finally:
                self._queue.task_done()

    def _drain(self) -> None:
        if self._queue is not None:
            self._queue.join()

    def log_features(self, t: float, actual=None, desired=None) -> None:
        """Feature points (2,) at sim time ``t``; appended to the actual/desired trails."""
        self._stamp(t)
        for key, value, color in (("actual", actual, _GREEN), ("desired", desired, _RED)):
            if value is None:
                continue
            v = np.asarray(value, dtype=np.float64).reshape(-1)
            if v.shape != (2,) or not np.all(np.isfinite(v)):
                raise ValueError(f"{key} must be 2 finite pixel coordinates, got {value!r}")
            trail = self._trails[key]
            trail.append(v + 0.5)
            del trail[: max(0, len(trail) - self.trail)]
            if len(trail) >= 2:
                path = PATHS[f"trail_{key}"]
                b = self._batches.get(path)
                if b is None:
                    self.rec.log(path, rr.LineStrips2D.from_fields(colors=[color]), static=True)
                    b = self._batches[path] = _Batch(0, _strip_columns)
                self._push(path, b, np.array(trail))

    def log_scalars(
        self,
        t: float,
        values: Mapping[str, Any],
        names: Mapping[str, Sequence[str]] | None = None,
    ) -> None:
        """Scalars at sim time ``t``: key "group/name" -> entity plots/group/name.

        Groups of the layout: image_error, area_error, observer_error, estimates, torque,
        lyapunov, vision (other groups are logged too, and show up in the viewer's auto views).
        A vector value is one entity holding one series per component; ``names`` (key -> one name
        per component) labels them in the legend (default: the key's last part for a scalar,
        ``name[i]`` for a vector). Labels and width are fixed by the first call for a key.

        Rows are buffered and sent in columns (``rr.send_columns``, one message per entity per
        `batch_rows` rows) — about two orders of magnitude fewer messages than one ``rr.log`` per
        scalar; `flush` and `close` send what is pending.
        """
        self._stamp(t)
        for key, value in values.items():
            parts = [p for p in str(key).split("/") if p]
            if not parts:
                raise ValueError(f"values: empty key {key!r}")
            path = "/".join([PATHS["plots"], *(_path_part(p) for p in parts)])
            arr = np.asarray(value, dtype=np.float64).reshape(-1)
            b = self._batches.get(path)
            if b is None:
                labels = list((names or {}).get(key) or [])
                if not labels:
                    labels = (
                        [parts[-1]]
                        if arr.size == 1
                        else [f"{parts[-1]}[{i}]" for i in range(arr.size)]
                    )
                if len(labels) != arr.size:
                    raise ValueError(
                        f"names: {key!r} has {arr.size} components, got {len(labels)} names"
                    )
                self.rec.log(path, rr.SeriesLines(names=[str(x) for x in labels]), static=True)
                b = self._batches[path] = _Batch(arr.size, _scalar_columns)
            elif arr.size != b.width:
                raise ValueError(f"values: {key!r} had {b.width} components, now {arr.size}")
            self._push(path, b, arr)

    def log_logs(
        self,
        logs: Mapping[str, Any],
        *,
        kind: str | None = None,
        joints: Sequence[str] | None = None,
    ) -> None:
        """A whole run's logs at once (the channels of `uvs.run_rust`, see `uvs.results`), as
        the PyBullet loop logs them live: the dashboard's time series (named) and, when
        `log_robot_model` was called and ``joints`` name the columns of ``q``, the moving arm.
        Everything goes out in columns (one message per entity)."""
        from uvs.results import channel_columns

        t = np.asarray(logs["t"], dtype=np.float64)
        if t.ndim != 1 or not np.all(np.isfinite(t)):
            raise ValueError("logs: t must be a finite 1-D array")
        n = t.shape[0]
        if n == 0:
            return

        def col(name):
            a = np.asarray(logs[name], dtype=np.float64)
            if a.shape[0] != n:
                raise ValueError(f"logs: {name} has {a.shape[0]} rows, t has {n}")
            return a.reshape(n, -1)

        def comps(name, a):
            return [c.split(".", 1)[-1] for c in channel_columns(name, (n, a.shape[1]), kind)]

        series: dict[str, tuple[np.ndarray, list[str]]] = {}
        if "error_px" in logs:
            series["image_error/norm"] = (col("error_px"), ["norm"])
        if "features" in logs and "desired" in logs:
            f, d = col("features"), col("desired")
            if f.shape[1] in (2, 3) and d.shape == f.shape:
                series["image_error/u"] = ((f - d)[:, :1], ["u"])
                series["image_error/v"] = ((f - d)[:, 1:2], ["v"])
        if kind == "leite" and "area_error" in logs:
            series["area_error/relative"] = (col("area_error"), ["relative"])
        if "tau" in logs:
            a = col("tau")
            series["torque"] = (a, list(joints) if joints else comps("tau", a))
        if "estimates" in logs and col("estimates").shape[1]:
            a = col("estimates")
            e0 = np.where(np.abs(a[0]) > 1e-12, a[0], np.nan)
            series["estimates/normalised"] = (np.nan_to_num(a / e0, nan=1.0), comps("estimates", a))
        for name, key in (
            ("estimate_error", "estimates/estimate_error"),
            ("lyapunov", "lyapunov/lyapunov"),
            ("observer_error", "observer_error/observer_error"),
            ("vision_ok", "vision/ok"),
        ):
            if name in logs:
                a = col(name)
                series[key] = (a, ["u", "v"] if a.shape[1] == 2 else [key.rsplit("/", 1)[-1]])
        times = [_time_column(t)]
        for key, (a, labels) in series.items():
            path = "/".join([PATHS["plots"], *(_path_part(p) for p in key.split("/"))])
            self.rec.log(path, rr.SeriesLines(names=labels), static=True)
            self.rec.send_columns(path, indexes=times, columns=_scalar_columns(a))
        if joints and "q" in logs and self._urdf_tree is not None:
            q = col("q")
            for j, name in enumerate(joints):
                joint = self._joints.get(name)
                if joint is None:
                    raise ValueError(f"joints: {name!r} is not a movable URDF joint")
                self.rec.send_columns(
                    f"{PATHS['joints']}/{_path_part(name)}",
                    indexes=times,
                    columns=joint.compute_transform_columns(q[:, j].tolist(), clamp=False),
                )

    def log_points3d(self, t: float, name: str, points, color=_BLUE) -> None:
        """3-D points of interest (e.g. the true marker corners) under world/targets/<name>."""
        self._stamp(t)
        pts = np.atleast_2d(np.asarray(points, dtype=np.float64))
        if pts.shape[1] != 3:
            raise ValueError(f"points: expected shape (N, 3), got {pts.shape}")
        path = f"{PATHS['targets']}/{_path_part(name)}"
        b = self._batches.get(path)
        if b is None:
            self.rec.log(path, rr.Points3D.from_fields(colors=[color], radii=0.004), static=True)
            b = self._batches[path] = _Batch(pts.shape[0], _points_columns)
        elif pts.shape[0] != b.width:
            raise ValueError(f"points: {name!r} had {b.width} points, now {pts.shape[0]}")
        self._push(path, b, pts)

    def log_event(self, t: float, text: str, level: str = "INFO") -> None:
        self.set_time(t)
        self.rec.log(PATHS["events"], rr.TextLog(str(text), level=level))

    # ---------------------------------------------------------------------------- lifecycle
    def flush(self) -> None:
        """Send the buffered series and flush the recording stream."""
        self._drain()
        self._flush_batches()
        self.rec.flush()

    def close(self) -> None:
        """Flush and finish the recording (the .rrd is complete after this)."""
        if self._closed:
            return
        self._closed = True
        if self._queue is not None:
            self._drain()
            self._queue.put(None)
            self._thread.join()
            self._queue = None
        self._flush_batches()
        self.rec.flush()
        self.rec.disconnect()
        if self._server is not None:
            _stop_group(self._server)
            self._server = None
        if self._worker_error is not None:
            err, self._worker_error = self._worker_error, None
            raise RuntimeError(f"dashboard: logging failed: {err}") from err

    def __enter__(self) -> Dashboard:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
