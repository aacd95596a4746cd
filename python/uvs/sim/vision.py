"""Marker detection: rendered frame -> 4 corners, centroid, area (the controllers' features).

Pixel coordinates follow OpenCV: u to the right, v down, integer values at pixel centres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from uvs.sim.marker import get_dictionary

__all__ = ["Detection", "MarkerDetector", "polygon_area", "diagonal_intersection"]


def polygon_area(corners) -> float:
    """Area (px²) of the polygon with vertices ``corners`` (N, 2), by the shoelace formula."""
    c = np.asarray(corners, dtype=np.float64).reshape(-1, 2).tolist()
    n = len(c)
    twice = 0.0
    for i in range(n):  # plain floats: a frame's four corners, no array temporaries
        (x0, y0), (x1, y1) = c[i], c[(i + 1) % n]
        twice += x0 * y1 - x1 * y0
    return 0.5 * abs(twice)


def diagonal_intersection(corners) -> np.ndarray:
    """Intersection of the diagonals (c0, c2) and (c1, c3) of a quadrilateral.

    A perspective projection preserves incidence, so this is exactly the image of the centre of
    the square marker (the mean of the corners is not, under perspective). Falls back to the mean
    for a degenerate quadrilateral.
    """
    c = np.asarray(corners, dtype=np.float64).reshape(4, 2)
    (ax, ay), (bx, by), (cx, cy), (dx, dy) = c.tolist()
    # c0 + s (c2 - c0) = c1 + t (c3 - c1): the 2×2 system by Cramer's rule
    d1x, d1y, d2x, d2y = cx - ax, cy - ay, dx - bx, dy - by
    det = -d1x * d2y + d2x * d1y
    if abs(det) < 1e-12:
        return c.mean(axis=0)
    rx, ry = bx - ax, by - ay
    s = (-rx * d2y + d2x * ry) / det
    return np.array([ax + s * d1x, ay + s * d1y])


@dataclass(frozen=True)
class Detection:
    """One detected marker.

    corners: (4, 2) pixel coordinates, in the marker's own order top-left, top-right,
    bottom-right, bottom-left (see uvs.sim.marker.plate_marker_corners for the 3-D counterpart);
    centroid: (2,) image of the marker centre (intersection of the diagonals);
    area: polygon area of the corners, px² (shoelace); marker_id: the ArUco id.
    """

    marker_id: int
    corners: np.ndarray
    centroid: np.ndarray
    area: float

    @classmethod
    def from_corners(cls, marker_id: int, corners) -> Detection:
        c = np.array(corners, dtype=np.float64).reshape(4, 2)
        c.setflags(write=False)
        m = diagonal_intersection(c)
        m.setflags(write=False)
        return cls(int(marker_id), c, m, polygon_area(c))

    @property
    def features(self) -> np.ndarray:
        """(u, v, area) of the centroid: the seed's p_v = [p_xy; a_v]."""
        return np.array([self.centroid[0], self.centroid[1], self.area])


class MarkerDetector:
    """OpenCV ArUco detector with sub-pixel corner refinement for one marker id.

    ``detect(rgb)`` returns a `Detection`, or ``None`` when the marker is not found (absent,
    occluded, out of view, another id, or smaller than ``min_area_px``) — never an exception for
    an image of the right shape.
    """

    def __init__(
        self,
        marker_id: int = 0,
        dictionary: str = "DICT_4X4_50",
        *,
        min_area_px: float = 36.0,
        refine_win: int = 3,
    ) -> None:
        self.marker_id = int(marker_id)
        self.dictionary = dictionary
        if not (min_area_px >= 0):
            raise ValueError("min_area_px must be >= 0")
        if not (isinstance(refine_win, int) and refine_win >= 1):
            raise ValueError("refine_win must be an int >= 1")
        self.min_area_px = float(min_area_px)
        self.refine_win = refine_win
        self._detector = cv2.aruco.ArucoDetector(get_dictionary(dictionary), self._params())
        self._roi_detector = cv2.aruco.ArucoDetector(get_dictionary(dictionary), self._params())

    def _params(self, scale: tuple[int, int] | None = None):
        """ArUco's parameters: sub-pixel corner refinement (window ``refine_win``, 100
        iterations, 0.001 px). ``scale`` = (full, part): for a part of the image whose larger
        side is ``part`` px instead of ``full``; ArUco's perimeter limits are rates of the
        image's larger side truncated to whole pixels (``int(rate * max(W, H))``), and the
        part's rates give the same whole numbers."""
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.cornerRefinementWinSize = self.refine_win
        params.cornerRefinementMaxIterations = 100
        params.cornerRefinementMinAccuracy = 0.001
        if scale is not None:
            full, part = scale
            for name in ("minMarkerPerimeterRate", "maxMarkerPerimeterRate"):
                px = math.floor(getattr(params, name) * full)
                setattr(params, name, (px + 0.5) / part)
        return params

    def detect(self, image, *, roi=None) -> Detection | None:
        """The marker in ``image`` (uint8 (H, W), (H, W, 3) RGB or (H, W, 4) RGBA), or None.

        ``roi`` = (x0, y0, x1, y1): the caller knows the image is uniform background outside
        that rectangle (a window render, `uvs.sim.PinholeCamera.window`). The detector then
        works on the rectangle grown by `ROI_MARGIN_PX`, with its perimeter limits rescaled
        to the same pixel values as on the whole image: the same candidates (thresholding sees
        the same background across the cut), and corners that differ from the whole-image
        detection only by the sub-pixel refinement's stopping accuracy (0.001 px), at a
        fraction of the cost.
        """
        img = np.asarray(image)
        if (
            img.dtype != np.uint8
            or img.ndim not in (2, 3)
            or (img.ndim == 3 and img.shape[2] not in (3, 4))
        ):
            raise ValueError(
                f"image must be uint8 (H, W), (H, W, 3) or (H, W, 4), got {img.dtype} {img.shape}"
            )
        offset = (0, 0)
        detector = self._detector
        if roi is not None:
            H, W = img.shape[:2]
            m = ROI_MARGIN_PX
            x0, y0, x1, y1 = (int(v) for v in roi)
            x0, y0, x1, y1 = max(x0 - m, 0), max(y0 - m, 0), min(x1 + m, W), min(y1 + m, H)
            if x1 <= x0 or y1 <= y0:
                return None  # nothing but background
            if (x1 - x0, y1 - y0) != (W, H):
                img = img[y0:y1, x0:x1]
                offset = (x0, y0)
                detector = self._roi_detector
                detector.setDetectorParameters(self._params((max(W, H), max(x1 - x0, y1 - y0))))
        if img.ndim == 3:
            code = cv2.COLOR_RGB2GRAY if img.shape[2] == 3 else cv2.COLOR_RGBA2GRAY
            gray = cv2.cvtColor(np.ascontiguousarray(img), code)
        else:
            gray = np.ascontiguousarray(img)
        corners, ids, _ = detector.detectMarkers(gray)
        if ids is None:
            return None
        for c, i in zip(corners, ids.ravel(), strict=True):
            if int(i) != self.marker_id:
                continue
            xy = np.asarray(c, dtype=np.float64).reshape(4, 2) + offset
            det = Detection.from_corners(int(i), xy)
            if det.area < self.min_area_px or not np.all(np.isfinite(det.corners)):
                return None
            return det
        return None


#: Background pixels kept around the region of interest of `MarkerDetector.detect`: more than
#: ArUco's minimum distance of a marker to the image border (3 px), so a marker is never
#: rejected for being near the cut.
ROI_MARGIN_PX = 16
