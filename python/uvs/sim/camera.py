"""Fixed pinhole camera: spec, exact intrinsics/extrinsics from PyBullet's matrices, rendering.

The camera model is *derived* from the two matrices PyBullet renders with (see docs/lab.md,
"Camera model"):

* ``V = computeViewMatrix(eye, target, up)`` maps world points to OpenGL eye coordinates
  (x right, y up, z backwards);
* ``P = computeProjectionMatrixFOV(fov, aspect, near, far)`` maps eye coordinates to clip
  coordinates; NDC = clip.xyz / clip.w with clip.w = -z_eye.

With the OpenCV camera frame (x right, y down, z forward) ``X_c = S V X_w``, S = diag(1, -1, -1),
and pixel indices (u right, v down, integer u at the centre of column u):

    u = W/2 · P00 · X/Z + W/2 · (1 - P02) + o_u
    v = H/2 · P11 · Y/Z + H/2 · (1 + P12) + o_v

so fx = W/2·P00, fy = H/2·P11, cx = W/2·(1 - P02) + o_u, cy = H/2·(1 + P12) + o_v, where
(o_u, o_v) is the renderer's pixel-centre offset, measured by test (tests/test_camera.py):
(0, -1) for ER_TINY_RENDERER (column c samples the continuous image at u = c, row r at v = r + 1)
and (-0.5, -0.5) for the OpenGL/EGL renderer (pixel centres at half-integers).
"""

from __future__ import annotations

import collections
import concurrent.futures
import logging
import math
import os
import pkgutil
import warnings
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
import pybullet as p

__all__ = [
    "CameraSpec",
    "PinholeCamera",
    "PIXEL_OFFSET",
    "select_renderer",
    "render_rgb",
    "CameraStream",
    "Frame",
    "egl_available",
]

#: Pixels added around the image of the scene's bounding boxes when only that window is
#: rendered (`PinholeCamera.window`): the boxes already contain the shapes, the margin covers the
#: renderer's single-precision arithmetic.
WINDOW_MARGIN_PX = 2
#: The marker window (`focus_points`): the marker's corners scaled about its centre by this
#: factor (1.2 is the plate's white border; 1.5 keeps a band of the scene around the plate)...
FOCUS_SCALE = 1.5
#: ... and grown by this many pixels: more than the reach of anything ArUco reads around a
#: candidate (its largest adaptive-threshold window is 23 px, i.e. 11 px either side).
FOCUS_MARGIN_PX = 16

#: Pixel-centre offset (o_u, o_v) of each renderer, measured by tests/test_camera.py.
PIXEL_OFFSET: dict[str, tuple[float, float]] = {
    "tiny": (0.0, -1.0),
    "egl": (-0.5, -0.5),
}


def _vec3(x: Any, name: str) -> tuple[float, float, float]:
    a = np.asarray(x, dtype=np.float64)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"camera.{name} must be 3 finite numbers, got {x!r}")
    return (float(a[0]), float(a[1]), float(a[2]))


@dataclass(frozen=True)
class CameraSpec:
    """The scenario's ``[camera]`` table.

    position, look_at, up: world frame (m); fov_deg: *vertical* field of view (PyBullet's
    convention); width, height: pixels; rate_hz: frame rate (sim time); latency_s: delay from
    capture to delivery of the features; noise_px: std-dev of Gaussian noise added to the detected
    corners (px); near, far: clipping planes (m).
    """

    position: tuple[float, float, float] = (2.0, 0.0, 0.9)
    look_at: tuple[float, float, float] = (0.6, 0.0, 0.75)
    up: tuple[float, float, float] = (0.0, 0.0, 1.0)
    fov_deg: float = 50.0
    width: int = 640
    height: int = 480
    rate_hz: float = 30.0
    latency_s: float = 0.0
    noise_px: float = 0.0
    #: probability that an exposed frame is lost (drawn by the camera's clock)
    drop_rate: float = 0.0
    near: float = 0.05
    far: float = 10.0
    #: Explicit intrinsics (px): when given they take precedence over ``fov_deg`` (non-square
    #: pixels, any principal point), as in the Rust scenario schema.
    fx: float | None = None
    fy: float | None = None
    cx: float | None = None
    cy: float | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec3(self.position, "position"))
        object.__setattr__(self, "look_at", _vec3(self.look_at, "look_at"))
        object.__setattr__(self, "up", _vec3(self.up, "up"))
        fwd = np.subtract(self.look_at, self.position)
        if np.linalg.norm(fwd) < 1e-9:
            raise ValueError("camera.look_at must differ from camera.position")
        if np.linalg.norm(np.cross(fwd, self.up)) < 1e-9 * np.linalg.norm(fwd):
            raise ValueError("camera.up must not be parallel to the viewing direction")
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 8 <= v <= 8192:
                raise ValueError(f"camera.{name} must be an integer in [8, 8192], got {v!r}")
            object.__setattr__(self, name, int(v))
        for name in ("fov_deg", "rate_hz", "latency_s", "noise_px", "drop_rate", "near", "far"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"camera.{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        for name in ("fx", "fy", "cx", "cy"):
            v = getattr(self, name)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
                raise ValueError(f"camera.{name} must be a finite number, got {v!r}")
            object.__setattr__(self, name, float(v))
        if (self.fx is None) != (self.fy is None):
            raise ValueError("camera: give both fx and fy (or neither)")
        if self.fx is not None and not (self.fx > 0 and self.fy > 0):
            raise ValueError("camera.fx and camera.fy must be positive (px)")
        if not 1.0 < self.fov_deg < 179.0:
            raise ValueError(f"camera.fov_deg must be in (1, 179), got {self.fov_deg}")
        if not 0.0 < self.rate_hz <= 1000.0:
            raise ValueError(f"camera.rate_hz must be in (0, 1000], got {self.rate_hz}")
        if self.latency_s < 0.0:
            raise ValueError(f"camera.latency_s must be >= 0, got {self.latency_s}")
        if self.noise_px < 0.0:
            raise ValueError(f"camera.noise_px must be >= 0, got {self.noise_px}")
        if not 0.0 <= self.drop_rate < 1.0:
            raise ValueError(f"camera.drop_rate must be in [0, 1), got {self.drop_rate}")
        if not 0.0 < self.near < self.far:
            raise ValueError(
                f"camera.near/far must satisfy 0 < near < far, got {self.near}, {self.far}"
            )

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> CameraSpec:
        """Build from a ``[camera]`` table (unknown keys: error; missing keys: defaults)."""
        if not isinstance(d, Mapping):
            raise ValueError(f"camera table must be a mapping, got {type(d).__name__}")
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"camera: unknown keys {unknown}; known keys are {sorted(known)}")
        return cls(**dict(d))

    def to_dict(self) -> dict[str, Any]:
        """The ``[camera]`` table. near/far appear only when they differ from the defaults, so
        the table stays within the Rust scenario schema (which has no clipping planes)."""
        d = asdict(self)
        for k in ("position", "look_at", "up"):
            d[k] = list(d[k])
        for k in ("fx", "fy", "cx", "cy"):
            if d[k] is None:
                del d[k]
        for k in ("near", "far"):
            if d[k] == _DEFAULT_CLIP[k]:
                del d[k]
        return d


_DEFAULT_CLIP = {"near": 0.05, "far": 10.0}


def egl_available() -> bool:
    """True when a GPU device node exists (the only case where EGL beats the tiny renderer)."""
    if os.environ.get("UVS_NO_EGL"):
        return False
    return any(os.path.exists(f"/dev/nvidia{i}") for i in range(4))


def select_renderer(client: int, renderer: str = "auto") -> str:
    """Choose and prepare the renderer for ``client``: "tiny" or "egl".

    "auto" uses EGL only when a GPU is present (Mesa's llvmpipe EGL works but is slower than the
    tiny renderer on a CPU). "egl" loads PyBullet's eglRenderer plugin into ``client`` and falls
    back to "tiny" with a warning when the plugin does not load.
    """
    if renderer not in ("auto", "tiny", "egl"):
        raise ValueError(f"renderer must be 'auto', 'tiny' or 'egl', got {renderer!r}")
    if renderer == "tiny" or (renderer == "auto" and not egl_available()):
        return "tiny"
    loader = pkgutil.get_loader("eglRenderer")
    plugin = -1
    if loader is not None:
        plugin = p.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=client)
    if plugin < 0:
        warnings.warn("EGL renderer plugin did not load; using ER_TINY_RENDERER", stacklevel=2)
        return "tiny"
    return "egl"


class PinholeCamera:
    """A fixed pinhole camera whose model is read off PyBullet's view/projection matrices.

    Attributes: ``K`` (3×3), ``fx, fy, cx, cy``, ``R_cw`` (3×3) and ``t_cw`` (3,) with
    X_cam = R_cw X_world + t_cw in the OpenCV camera frame, ``M = K [R_cw | t_cw]`` (3×4),
    ``view_matrix`` and ``projection_matrix`` (PyBullet's flat column-major lists).
    """

    def __init__(self, spec: CameraSpec, *, renderer: str = "tiny") -> None:
        if renderer not in PIXEL_OFFSET:
            raise ValueError(f"renderer must be one of {sorted(PIXEL_OFFSET)}, got {renderer!r}")
        self.spec = spec
        self.renderer = renderer
        self.width, self.height = spec.width, spec.height
        self.view_matrix = list(p.computeViewMatrix(spec.position, spec.look_at, spec.up))
        if spec.fx is not None or spec.cx is not None or spec.cy is not None:
            self.projection_matrix = self.projection_from_intrinsics(spec, PIXEL_OFFSET[renderer])
        else:
            self.projection_matrix = list(
                p.computeProjectionMatrixFOV(
                    spec.fov_deg, spec.width / spec.height, spec.near, spec.far
                )
            )
        # PyBullet returns column-major 4x4 matrices.
        V = np.array(self.view_matrix, dtype=np.float64).reshape(4, 4).T
        P = np.array(self.projection_matrix, dtype=np.float64).reshape(4, 4).T
        self.V, self.P = V, P
        self.K, self.R_cw, self.t_cw = self.intrinsics_extrinsics(
            V, P, spec.width, spec.height, PIXEL_OFFSET[renderer]
        )
        self.fx, self.fy = float(self.K[0, 0]), float(self.K[1, 1])
        self.cx, self.cy = float(self.K[0, 2]), float(self.K[1, 2])

        self.M = self.K @ np.hstack([self.R_cw, self.t_cw[:, None]])
        self.light_direction = (np.subtract(spec.position, spec.look_at)).tolist()
        #: camera orientation and optical centre in the world frame (X_w = R_wc X_c + position)
        self.R_wc = self.R_cw.T
        self.position = -self.R_cw.T @ self.t_cw

    @staticmethod
    def projection_from_intrinsics(spec: CameraSpec, offset: tuple[float, float]) -> list[float]:
        """The OpenGL projection matrix (PyBullet's flat column-major list) whose rendered image
        has exactly the intrinsics ``fx, fy, cx, cy`` of ``spec`` (the inverse of the model in the
        module documentation, with the renderer's pixel-centre ``offset``); missing entries fall
        back to the ``fov_deg`` camera's."""
        w, h = spec.width, spec.height
        f_fov = 0.5 * h / math.tan(math.radians(spec.fov_deg) / 2.0)
        fx = spec.fx if spec.fx is not None else f_fov
        fy = spec.fy if spec.fy is not None else f_fov
        cx = spec.cx if spec.cx is not None else w / 2.0 + offset[0]
        cy = spec.cy if spec.cy is not None else h / 2.0 + offset[1]
        n, f = spec.near, spec.far
        P = np.zeros((4, 4))
        P[0, 0] = 2.0 * fx / w
        P[1, 1] = 2.0 * fy / h
        P[0, 2] = 1.0 - 2.0 * (cx - offset[0]) / w
        P[1, 2] = 2.0 * (cy - offset[1]) / h - 1.0
        P[2, 2] = -(f + n) / (f - n)
        P[2, 3] = -2.0 * f * n / (f - n)
        P[3, 2] = -1.0
        return [float(v) for v in P.T.reshape(-1)]

    @staticmethod
    def intrinsics_extrinsics(
        V: np.ndarray, P: np.ndarray, width: int, height: int, offset: tuple[float, float]
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """K, R_cw, t_cw from PyBullet's view matrix V and projection matrix P (4×4, row-major).

        Derivation in docs/lab.md: S = diag(1, -1, -1) turns OpenGL eye axes into OpenCV camera
        axes; fx = W/2·P00, fy = H/2·P11, cx = W/2·(1 - P02) + o_u, cy = H/2·(1 + P12) + o_v,
        skew = -W/2·P01 (zero for computeProjectionMatrixFOV).
        """
        if abs(P[3, 2] + 1.0) > 1e-12 or np.any(np.abs(P[3, :2]) > 1e-12) or abs(P[3, 3]) > 1e-12:
            raise ValueError("projection matrix is not a perspective matrix with w = -z_eye")
        if abs(P[1, 0]) > 1e-12 or abs(P[0, 3]) > 1e-12 or abs(P[1, 3]) > 1e-12:
            raise ValueError("projection matrix has terms a pinhole camera cannot represent")
        S = np.diag([1.0, -1.0, -1.0])
        R_cw = S @ V[:3, :3]
        t_cw = S @ V[:3, 3]
        W2, H2 = width / 2.0, height / 2.0
        K = np.array(
            [
                [W2 * P[0, 0], -W2 * P[0, 1], W2 * (1.0 - P[0, 2]) + offset[0]],
                [0.0, H2 * P[1, 1], H2 * (1.0 + P[1, 2]) + offset[1]],
                [0.0, 0.0, 1.0],
            ]
        )
        return K, R_cw, t_cw

    def to_camera(self, points_world: Any) -> np.ndarray:
        """World points (N, 3) -> OpenCV camera-frame points (N, 3)."""
        X = np.atleast_2d(np.asarray(points_world, dtype=np.float64))
        if X.ndim != 2 or X.shape[1] != 3:
            raise ValueError(f"points_world must have shape (N, 3) or (3,), got {X.shape}")
        return X @ self.R_cw.T + self.t_cw

    def project(self, points_world: Any) -> np.ndarray:
        """Pixel coordinates (N, 2) of world points (N, 3) (or (2,) for a single (3,) point).

        Points at or behind the camera plane give NaN.
        """
        single = np.asarray(points_world).ndim == 1
        Xc = self.to_camera(points_world)
        Z = Xc[:, 2]
        if (Z > 0).all():
            x = Xc[:, :2] / Z[:, None]
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                x = np.where(Z[:, None] > 0, Xc[:, :2] / Z[:, None], np.nan)
        uv = x @ self.K[:2, :2].T + self.K[:2, 2]
        return uv[0] if single else uv

    def depth(self, points_world: Any) -> np.ndarray:
        """Depth Z (m) of world points along the optical axis."""
        return self.to_camera(points_world)[:, 2]

    def in_view(self, points_world: Any, margin: float = 0.0) -> np.ndarray:
        """Boolean mask: projected inside the image (with ``margin`` px) and in front."""
        uv = np.atleast_2d(self.project(points_world))
        Z = self.depth(points_world)
        return (
            (Z > self.spec.near)
            & (uv[:, 0] >= margin - 0.5)
            & (uv[:, 0] <= self.width - 0.5 - margin)
            & (uv[:, 1] >= margin - 0.5)
            & (uv[:, 1] <= self.height - 0.5 - margin)
        )

    def window(self, points_world: Any, margin: int = WINDOW_MARGIN_PX):
        """The pixel rectangle (x0, y0, x1, y1) (columns x0..x1-1, rows y0..y1-1) of the image
        that contains the image of the convex hull of ``points_world`` (N, 3) grown by
        ``margin`` px, with the image's own aspect ratio, inside the image; ``(0, 0, 0, 0)``
        when the hull is entirely outside the view. ``None`` (render the whole image) when a
        point is not in front of the near plane: the hull may then cover any pixel.

        A perspective map sends the hull of the points to the hull of their images as long as
        every point is in front of the camera, so no pixel outside the rectangle can be drawn.
        The aspect ratio is kept because the tiny renderer's shading depends on the ratio of the
        projection's x and y scales (a window of another shape shades the same surfaces up to
        ±24 grey levels differently); with the image's ratio a window render differs from the
        full render only in the rounding of a few edge pixels (tests/test_camera.py).
        """
        X = np.asarray(points_world, dtype=np.float64).reshape(-1, 3)
        W, H = self.width, self.height
        if len(X) and not np.all(self.depth(X) > self.spec.near):
            return None
        uv = self.project(X) if len(X) else np.zeros((0, 2))
        if not np.all(np.isfinite(uv)):
            return None
        # pixel (c, r) of this camera samples the continuous point (c, r) of `project`
        lo = np.floor(uv.min(axis=0, initial=np.inf)) - margin
        hi = np.ceil(uv.max(axis=0, initial=-np.inf)) + margin + 1
        x0, y0 = max(lo[0], 0.0), max(lo[1], 0.0)
        x1, y1 = min(hi[0], float(W)), min(hi[1], float(H))
        if not (x1 > x0 and y1 > y0):
            return (0, 0, 0, 0)
        # the smallest rectangle of the image's shape (a·m × b·m px) around it
        g = math.gcd(W, H)
        a, b = W // g, H // g
        m = max(math.ceil((x1 - x0) / a), math.ceil((y1 - y0) / b))
        w, h = a * m, b * m
        if w >= W or h >= H:
            return (0, 0, W, H)
        cx, cy = int(x0 + x1) // 2, int(y0 + y1) // 2
        X0 = min(max(cx - w // 2, 0), W - w)
        Y0 = min(max(cy - h // 2, 0), H - h)
        return (X0, Y0, X0 + w, Y0 + h)

    def window_projection(self, window: tuple[int, int, int, int]) -> list[float]:
        """The projection matrix (PyBullet's flat column-major list) that renders the pixel
        rectangle ``window`` = (x0, y0, x1, y1) of this camera's image as an image of its own:
        the NDC of the full image scaled and shifted so that the window fills [-1, 1]²."""
        x0, y0, x1, y1 = window
        w, h = x1 - x0, y1 - y0
        sx, sy = self.width / w, self.height / h
        P = self.P.copy()
        # clip coordinates: x' = sx x + (sx - 2 x0 / w - 1) w_clip, likewise for y (v down)
        P[0] = sx * self.P[0] + (sx - 2.0 * x0 / w - 1.0) * self.P[3]
        P[1] = sy * self.P[1] + (1.0 - sy + 2.0 * y0 / h) * self.P[3]
        return [float(v) for v in P.T.reshape(-1)]

    def render(self, client: int, *, segmentation: bool = False, window=None):
        """Render the scene of PyBullet ``client``: rgb (H, W, 3) uint8 (and seg (H, W) int32).

        With ``window`` = (x0, y0, x1, y1) only that rectangle is rendered (see `window`): the
        rest of the image is the renderer's background (white, segmentation -1), which is
        what the full render gives there when no geometry can reach it."""
        return render_rgb(self, client, segmentation=segmentation, window=window)


def render_rgb(cam: PinholeCamera, client: int, *, segmentation: bool = False, window=None):
    """p.getCameraImage with the camera's matrices (of the pixel rectangle ``window`` only,
    when given: `PinholeCamera.window`).

    The light sits at the camera (a ring light: light direction = position - look_at, ambient
    0.5, diffuse 0.5, no specular, no shadows) so that a marker facing the camera shows a white
    border and full contrast; PyBullet's default light leaves the border grey and costs corner
    accuracy (docs/lab.md). For "egl" the renderer must have been prepared for ``client`` with
    `select_renderer` (the EGL plugin replaces the renderer of its client).
    """
    H, W = cam.height, cam.width
    if window is None or tuple(window) == (0, 0, W, H):
        rgb, seg = _render(cam, client, W, H, cam.projection_matrix, segmentation)
        return (rgb, seg) if segmentation else rgb
    if cam.renderer != "tiny":
        raise ValueError("window: only the tiny renderer's background is known (white)")
    x0, y0, x1, y1 = (int(v) for v in window)
    out = np.full((H, W, 3), 255, dtype=np.uint8)  # the tiny renderer's clear colour
    seg_out = np.full((H, W), -1, dtype=np.int32) if segmentation else None
    if x1 > x0 and y1 > y0:
        P = cam.window_projection(window)
        rgb, seg = _render(cam, client, x1 - x0, y1 - y0, P, segmentation)
        out[y0:y1, x0:x1] = rgb
        if segmentation:
            seg_out[y0:y1, x0:x1] = seg
    return (out, seg_out) if segmentation else out


def _render(cam: PinholeCamera, client: int, w: int, h: int, projection, segmentation: bool):
    import cv2

    flags = 0 if segmentation else p.ER_NO_SEGMENTATION_MASK
    ren = p.ER_TINY_RENDERER if cam.renderer == "tiny" else p.ER_BULLET_HARDWARE_OPENGL
    img = p.getCameraImage(
        w,
        h,
        cam.view_matrix,
        projection,
        renderer=ren,
        flags=flags,
        shadow=0,
        lightDirection=cam.light_direction,
        lightAmbientCoeff=0.5,
        lightDiffuseCoeff=0.5,
        lightSpecularCoeff=0.0,
        physicsClientId=client,
    )
    rgba = np.asarray(img[2], dtype=np.uint8).reshape(h, w, 4)  # a view (PyBullet with NumPy)
    rgb = cv2.cvtColor(rgba, cv2.COLOR_RGBA2RGB)  # one fast pass (NumPy's strided copy: ~3 ms)
    seg = np.asarray(img[4], dtype=np.int32).reshape(h, w) if segmentation else None
    return rgb, seg


# ---------------------------------------------------------------------------------------------
# Camera timing: frames at rate_hz (sim time), delivered latency_s later, optional noise, and an
# optional render worker.
# ---------------------------------------------------------------------------------------------

_EPS = 1e-9
_log = logging.getLogger("uvs.sim.camera")


@dataclass(frozen=True)
class Frame:
    """One camera frame: captured (rendered) at ``t_capture``, delivered at ``t_deliver``.

    ``detection`` is what the controller gets (with pixel noise when noise_px > 0), ``None`` when
    the marker was not found; ``detection_clean`` is the detector's output before noise.
    """

    index: int
    t_capture: float
    t_deliver: float
    rgb: np.ndarray | None
    detection: Any
    detection_clean: Any


class _Mirror:
    """A render-only copy of a World (its own DIRECT client) plus camera and detector."""

    def __init__(
        self,
        world_desc: dict,
        spec: CameraSpec,
        renderer: str,
        det_args: dict,
        window: bool,
        detect_window: bool,
        focus=None,
    ):
        from uvs.sim.vision import MarkerDetector
        from uvs.sim.world import World

        self.world = World.from_description(world_desc)
        self.renderer = select_renderer(self.world.client, renderer)
        self.camera = PinholeCamera(spec, renderer=self.renderer)
        self.detector = MarkerDetector(**det_args)
        self.window = window
        self.detect_window = detect_window
        self.focus = focus

    def job(self, state, scene, keep_rgb: bool):
        """(rgb or None, detection) of the instant ``state`` (`World.render_state`)."""
        rgb, win, det = self.render_detect(state, scene, keep_rgb)
        return (rgb if keep_rgb else None), det

    def render_detect(self, state, scene, keep_rgb: bool = True):
        w = self.world
        for b in scene[len(w.scene) :]:
            w._add(type(b)(b.kind, b.size, b.rgba, b.position, b.orientation))
        w.apply_render_state(state)
        focus = None if keep_rgb else self.focus
        rgb, win = render_world(self.camera, w, window=self.window, focus=focus)
        det = self.detector.detect(rgb, roi=win if self.detect_window else None)
        return rgb, win, det


def focus_points(focus, world) -> np.ndarray:
    """World points whose image bounds the marker window of ``focus`` (an object with
    ``corners_world(world)``, e.g. `uvs.sim.AttachedMarker`): the marker's corners scaled
    about their centre by `FOCUS_SCALE` (the plate and a band of the scene around it)."""
    c = np.asarray(focus.corners_world(world), dtype=np.float64).reshape(-1, 3)
    centre = c.mean(axis=0)
    return centre + FOCUS_SCALE * (c - centre)


def render_world(camera: PinholeCamera, world, *, window: bool = True, focus=None):
    """``camera.render`` of ``world``'s client: ``(rgb, win)``. With ``window`` (tiny renderer)
    only the rectangle ``win`` that the world's visual shapes can reach is rendered
    (`PinholeCamera.window`, `World.visual_hull_points`); ``win`` is None when the whole image
    was rendered.

    With ``focus`` (the marker, an object with ``corners_world(world)``) as well, only the
    marker window is rendered when it is the smaller: the rectangle around the marker and a
    band of the scene about it (`focus_points`, grown by `FOCUS_MARGIN_PX`). Every
    pixel in it is the pixel of the scene-window render (the same projection and the same
    geometry, clipped to a smaller viewport), and it holds everything the marker detector reads
    to find and refine this marker; the rest is background. For frames whose only consumer is
    the detector (nothing records the image): tests/test_lab.py checks the detections against
    the scene window's along closed-loop runs.
    """
    win = None
    if window and camera.renderer == "tiny":
        pts = world.visual_hull_points()
        win = None if pts is None else camera.window(pts)
        if focus is not None and win != (0, 0, 0, 0):
            near = camera.window(focus_points(focus, world), margin=FOCUS_MARGIN_PX)
            if near is not None and (win is None or _area(near) < _area(win)):
                win = near
    return camera.render(world.client, window=win), win


def _area(win) -> int:
    return (win[2] - win[0]) * (win[3] - win[1])


def _worker_main(conn, mirror_args) -> None:
    """A render worker process: build the mirror, then answer each (state, scene, keep_rgb)
    with (ok, (window, pixels, detection)) — only the rendered window's pixels travel."""
    try:
        mirror = _Mirror(*mirror_args)
    except Exception as exc:  # reported to the parent, which raises it
        conn.send((False, f"{type(exc).__name__}: {exc}"))
        return
    conn.send((True, None))
    try:
        while True:
            try:
                msg = conn.recv()
            except EOFError:
                break
            if msg is None:
                break
            state, scene, keep_rgb = msg
            try:
                rgb, win, det = mirror.render_detect(state, scene, keep_rgb)
                pixels = None
                if keep_rgb:
                    x0, y0, x1, y1 = win if win is not None else (0, 0, rgb.shape[1], rgb.shape[0])
                    pixels = rgb[y0:y1, x0:x1]
                conn.send((True, (win, pixels, det)))
            except Exception as exc:
                conn.send((False, f"{type(exc).__name__}: {exc}"))
    finally:
        mirror.world.close()


class _WorkerProcesses:
    """``n`` spawned render workers, each with its own mirror client, fed over a pipe in turn.

    No executor threads: a frame is one ``send`` at capture and one ``recv`` at delivery, in
    capture order (each pipe answers its requests in the order they came)."""

    def __init__(self, n: int, mirror_args: tuple, width: int, height: int) -> None:
        import multiprocessing as mp

        ctx = mp.get_context("spawn")
        self.width, self.height = width, height
        self._conns, self._procs = [], []
        self._outstanding: list[int] = []
        self._next = 0
        try:
            for _ in range(n):
                parent, child = ctx.Pipe()
                proc = ctx.Process(target=_worker_main, args=(child, mirror_args), daemon=True)
                proc.start()
                child.close()
                self._conns.append(parent)
                self._procs.append(proc)
                self._outstanding.append(0)
            for conn in self._conns:
                ok, err = conn.recv()
                if not ok:
                    raise RuntimeError(f"render worker: {err}")
        except BaseException:
            self.close()
            raise

    def submit(self, state, scene, keep_rgb: bool) -> _Reply:
        k = self._next
        self._next = (k + 1) % len(self._conns)
        self._conns[k].send((state, scene, keep_rgb))
        self._outstanding[k] += 1
        return _Reply(self, k)

    def receive(self, k: int):
        self._outstanding[k] -= 1
        return self._conns[k].recv()

    def close(self) -> None:
        for k, conn in enumerate(self._conns):
            try:
                while self._outstanding[k] > 0:  # answers nobody collected (end of a run)
                    self.receive(k)
                conn.send(None)
            except (OSError, EOFError, ValueError):
                pass
        for proc in self._procs:
            proc.join(timeout=5)
            if proc.is_alive():  # pragma: no cover - a stuck worker
                proc.terminate()
                proc.join()
        for conn in self._conns:
            conn.close()
        self._conns, self._procs = [], []


class _Reply:
    """A worker's answer for one frame: (rgb or None, detection), like a future's result."""

    def __init__(self, workers: _WorkerProcesses, k: int) -> None:
        self._workers, self._k = workers, k

    def result(self):
        ok, value = self._workers.receive(self._k)
        if not ok:
            raise RuntimeError(f"render worker: {value}")
        win, pixels, det = value
        if pixels is None:
            return None, det
        if win is None:
            return pixels, det
        w, h = self._workers.width, self._workers.height
        rgb = np.full((h, w, 3), 255, dtype=np.uint8)  # the tiny renderer's background
        x0, y0, x1, y1 = win
        rgb[y0:y1, x0:x1] = pixels
        return rgb, det


class _Immediate:
    """A finished 'future' for the synchronous path."""

    def __init__(self, value):
        self._value = value

    def result(self):
        return self._value


class CameraStream:
    """Frames of a fixed camera looking at ``world``, on the camera's own clock.

    Call `update()` once after every physics step: it captures a frame when one is due and
    returns the frames whose delivery time t_capture + latency_s has come (usually none,
    sometimes one). The timing and the noise come from the Rust plant's own clock
    (`uvs._core.FrameClock`, `uvs_core::sim::camera::FrameClock`): frame k is exposed at the first
    step at or after k / rate_hz (sim time), delivered latency_s later, and its detected corners
    carry the Gaussian noise (std ``noise_px`` per coordinate) that the clock drew for that frame
    (seeded with the scenario's ``seed``), with centroid and area recomputed from the noisy
    corners.

    worker:
      * ``"none"``: render in the world's own client, synchronously;
      * ``"thread"``: render in a mirror client on a worker thread;
      * ``"process"``: render in ``workers`` worker processes, each with a mirror client.
    The delivered frames are identical in all modes (a frame is waited for when it is due, so the
    result never depends on the wall clock); a worker only lets rendering overlap with physics
    and control, and with other frames when the latency spans several frame periods.

    window:
      with the tiny renderer, render only the part of the image that the scene's visual shapes
      can reach (`PinholeCamera.window`, from `World.visual_hull_points`) and fill the rest with
      the renderer's white background: the same image up to the rounding of a few edge pixels
      (tests/test_camera.py), at a fraction of the cost. ``False``: always the whole image.
    focus:
      the marker (`uvs.sim.AttachedMarker`, anything with ``corners_world(world)``): while
      ``keep_rgb`` is false (nothing records the images) render only the marker window, the
      marker and a band of the scene around it (`render_world`); the frames' detections are
      those of the scene window (tests/test_lab.py). ``None``: the scene window.
    detect_window:
      detect the marker in that window only (`MarkerDetector.detect`'s ``roi``): the same
      markers, corners within the sub-pixel refinement's accuracy (0.001 px) of a whole-image
      detection. ``False``: detect in the whole image.
    """

    def __init__(
        self,
        spec: CameraSpec,
        world,
        *,
        marker_id: int = 0,
        dictionary: str = "DICT_4X4_50",
        worker: str = "none",
        workers: int = 1,
        renderer: str = "auto",
        seed: int = 0,
        keep_rgb: bool = True,
        min_area_px: float = 36.0,
        window: bool = True,
        detect_window: bool = True,
        focus=None,
    ) -> None:
        from uvs.sim.vision import MarkerDetector

        if worker not in ("none", "thread", "process"):
            raise ValueError(f"worker must be 'none', 'thread' or 'process', got {worker!r}")
        if not (isinstance(workers, int) and workers >= 1):
            raise ValueError(f"workers must be an int >= 1, got {workers!r}")
        self.spec = spec
        self.world = world
        self.worker = worker
        self.keep_rgb = bool(keep_rgb)
        self.window = bool(window)
        self.detect_window = bool(detect_window)
        if focus is not None and not callable(getattr(focus, "corners_world", None)):
            raise ValueError("focus must have a corners_world(world) method (an AttachedMarker)")
        self.focus = focus
        self.period = 1.0 / spec.rate_hz
        self._det_args = {
            "marker_id": marker_id,
            "dictionary": dictionary,
            "min_area_px": min_area_px,
        }
        self.detector = MarkerDetector(**self._det_args)
        self.renderer = (
            select_renderer(world.client, renderer)
            if worker == "none"
            else ("tiny" if renderer == "auto" and not egl_available() else renderer)
        )
        from uvs import _core

        self._clock = _core.FrameClock(
            spec.rate_hz, spec.latency_s, spec.noise_px, int(seed), spec.drop_rate
        )
        self._pending: collections.deque = collections.deque()
        self.frames_captured = 0
        self.frames_lost = 0
        self.frames_dropped = 0
        #: set by the loop while a fault hides the marker: frames exposed then see no marker
        self.hidden = False
        self.events: list[tuple[float, str]] = []
        self._visible: bool | None = None
        self._pool = None
        if worker in ("thread", "process"):
            args = (
                world.description(),
                spec,
                self.renderer,
                self._det_args,
                self.window,
                self.detect_window,
                focus,
            )
            if worker == "thread":
                self._mirror = _Mirror(*args)
                self.renderer = self._mirror.renderer
                self._pool = concurrent.futures.ThreadPoolExecutor(max_workers=1)
            else:
                self._pool = _WorkerProcesses(workers, args, spec.width, spec.height)
        self.camera = PinholeCamera(spec, renderer=self.renderer)

    # -------------------------------------------------------------------------------------
    def update(self, t: float | None = None) -> list[Frame]:
        """Capture if a frame is due at sim time ``t`` (default: world.t); return due frames."""
        t = self.world.t if t is None else float(t)
        if self._clock.due(t):
            self._capture(t)
        out = []
        while self._pending and self._clock.deliverable(self._pending[0][0], t):
            out.append(self._deliver(*self._pending.popleft()))
        return out

    def _capture(self, t: float) -> None:
        idx, t_deliver, noise, dropped = self._clock.expose(t)
        self.frames_captured += 1
        if dropped:  # lost by the camera: never delivered (nothing rendered)
            self.frames_dropped += 1
            return
        if self.hidden:  # the marker is not seen: no detection (nothing rendered)
            fut = _Immediate((None, None))
        elif self.worker == "none":
            focus = None if self.keep_rgb else self.focus
            rgb, win = render_world(self.camera, self.world, window=self.window, focus=focus)
            det = self.detector.detect(rgb, roi=win if self.detect_window else None)
            fut = _Immediate(((rgb if self.keep_rgb else None), det))
        elif self.worker == "thread":
            state = self.world.render_state()
            scene = list(self.world.description()["scene"])
            fut = self._pool.submit(self._mirror.job, state, scene, self.keep_rgb)
        else:
            state = self.world.render_state()
            scene = self.world.description()["scene"]
            fut = self._pool.submit(state, scene, self.keep_rgb)
        self._pending.append((t_deliver, idx, t, fut, noise))

    def _deliver(self, t_deliver: float, idx: int, t_capture: float, fut, noise) -> Frame:
        from uvs.sim.vision import Detection

        rgb, clean = fut.result()
        det = clean
        if clean is not None and self.spec.noise_px > 0:
            det = Detection.from_corners(clean.marker_id, clean.corners + noise)
        visible = det is not None
        if not visible:
            self.frames_lost += 1
        if visible != self._visible:
            event = "marker found" if visible else "marker not found"
            self.events.append((t_capture, event))
            _log.info("t=%.4f s: %s (frame %d)", t_capture, event, idx)
            self._visible = visible
        return Frame(idx, t_capture, t_deliver, rgb, det, clean)

    def flush(self) -> list[Frame]:
        """Deliver every pending frame now (end of a run)."""
        out = []
        while self._pending:
            out.append(self._deliver(*self._pending.popleft()))
        return out

    def close(self) -> None:
        if isinstance(self._pool, _WorkerProcesses):
            self._pool.close()
            self._pool = None
        elif self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None
        if self.worker == "thread" and getattr(self, "_mirror", None) is not None:
            self._mirror.world.close()
            self._mirror = None

    def __enter__(self) -> CameraStream:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
