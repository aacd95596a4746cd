"""ArUco marker texture for the target plate on the end effector.

The plate (``target_link`` of the project's Gen3 URDF) is a 0.12 m square in its link's xy-plane,
face normal +z, textured over UV 0..1. The texture is a 0.10 m ArUco marker inside a 0.01 m white
border (0.12 m in all). Marker corner order, fixed and tested (tests/test_vision.py): the marker's
own top-left, top-right, bottom-right, bottom-left, which on the plate, seen from +z with x to the
right and y up, are (-h, +h), (+h, +h), (+h, -h), (-h, -h), h = marker_size / 2 (clockwise in the
image when the face is towards the camera). The texture orientation is fixed by flipping the
image (`TEXTURE_FLIP_ROWS`), never by reordering detected corners.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

__all__ = [
    "DICTIONARIES",
    "get_dictionary",
    "marker_image",
    "plate_image",
    "marker_texture_png",
    "plate_marker_corners",
    "mesh_face_z",
    "attach_marker",
    "AttachedMarker",
    "TEXTURE_FLIP_ROWS",
    "MARKER_SIZE",
    "PLATE_SIZE",
]

#: Marker side (black square, m) and plate side (marker + white border, m).
MARKER_SIZE = 0.10
PLATE_SIZE = 0.12

#: PyBullet maps image row 0 of a texture to v = 0 (the plate's -y edge with the project's UV
#: layout), so the PNG is written upside down; measured by tests/test_vision.py.
TEXTURE_FLIP_ROWS = False

DICTIONARIES = {
    name: getattr(cv2.aruco, name)
    for name in dir(cv2.aruco)
    if name.startswith("DICT_") and name == name.upper()
}


def get_dictionary(name: str):
    """cv2.aruco Dictionary by name, e.g. "DICT_4X4_50" or "DICT_APRILTAG_36H11"."""
    try:
        return cv2.aruco.getPredefinedDictionary(DICTIONARIES[name])
    except KeyError:
        raise ValueError(
            f"dictionary: unknown ArUco dictionary {name!r}; known: {sorted(DICTIONARIES)}"
        ) from None


def _check_id(marker_id: int, dictionary: str) -> None:
    d = get_dictionary(dictionary)
    n = d.bytesList.shape[0]
    if isinstance(marker_id, bool) or not isinstance(marker_id, int | np.integer):
        raise ValueError(f"marker_id must be an int, got {marker_id!r}")
    if not 0 <= marker_id < n:
        raise ValueError(f"marker_id must be in [0, {n}) for {dictionary}, got {marker_id}")


def marker_image(marker_id: int = 0, dictionary: str = "DICT_4X4_50", side_px: int = 600):
    """The bare marker (black border bits included), uint8 grayscale (side_px, side_px)."""
    _check_id(marker_id, dictionary)
    return cv2.aruco.generateImageMarker(
        get_dictionary(dictionary), int(marker_id), int(side_px), borderBits=1
    )


def plate_image(
    marker_id: int = 0,
    dictionary: str = "DICT_4X4_50",
    *,
    marker_size: float = MARKER_SIZE,
    plate_size: float = PLATE_SIZE,
    marker_px: int = 600,
) -> np.ndarray:
    """The plate as seen from its face: marker centred in a white border, uint8 grayscale."""
    if not 0 < marker_size < plate_size:
        raise ValueError("need 0 < marker_size < plate_size")
    border = int(round(marker_px * (plate_size - marker_size) / (2 * marker_size)))
    img = np.full((marker_px + 2 * border, marker_px + 2 * border), 255, np.uint8)
    img[border : border + marker_px, border : border + marker_px] = marker_image(
        marker_id, dictionary, marker_px
    )
    return img


def _cache_dir() -> Path:
    from uvs._cache import cache_dir

    return cache_dir("textures")


def marker_texture_png(
    marker_id: int = 0,
    dictionary: str = "DICT_4X4_50",
    *,
    marker_size: float = MARKER_SIZE,
    plate_size: float = PLATE_SIZE,
    marker_px: int = 600,
    cache_dir: str | Path | None = None,
) -> Path:
    """Write the plate texture PNG (RGB, oriented for PyBullet) to a cache dir; return its path.

    Default directory: the per-user cache (``uvs._cache``). The file is named after the SHA-256
    of its PNG bytes and reused only if it still holds exactly those bytes (a planted or stale
    file is replaced atomically; a symlink is replaced, never followed)."""
    img = plate_image(
        marker_id, dictionary, marker_size=marker_size, plate_size=plate_size, marker_px=marker_px
    )
    if TEXTURE_FLIP_ROWS:
        img = img[::-1, :]
    from uvs._cache import cached_file

    rgb = np.ascontiguousarray(np.repeat(img[:, :, None], 3, axis=2))
    ok, buf = cv2.imencode(".png", rgb)
    if not ok:
        raise OSError("could not encode the marker texture as PNG")
    data = buf.tobytes()
    key = hashlib.sha256(data).hexdigest()[:32]
    if cache_dir is not None:
        d = Path(cache_dir)
        d.mkdir(parents=True, exist_ok=True)
    else:
        d = _cache_dir()
    return cached_file(d, f"aruco_{dictionary}_{marker_id}_{key}.png", data)


def plate_marker_corners(marker_size: float = MARKER_SIZE, face_z: float = 0.0) -> np.ndarray:
    """Marker corners in the plate (target_link) frame, (4, 3), in detection order TL, TR, BR, BL.

    ``face_z`` is the height of the textured face above the link frame's xy-plane.
    """
    h = marker_size / 2.0
    return np.array([[-h, h, face_z], [h, h, face_z], [h, -h, face_z], [-h, -h, face_z]])


def mesh_face_z(obj_path: str | Path) -> float:
    """The common z of all vertices of a flat OBJ quad lying in a plane z = const."""
    zs = []
    for line in Path(obj_path).read_text().splitlines():
        parts = line.split()
        if len(parts) >= 4 and parts[0] == "v":
            zs.append(float(parts[3]))
    if not zs or max(zs) - min(zs) > 1e-9:
        raise ValueError(f"{obj_path}: not a flat mesh in a plane z = const")
    return zs[0]


@dataclass(frozen=True)
class AttachedMarker:
    """A marker textured onto a link: where its corners are and how to detect it."""

    link: str
    marker_id: int
    dictionary: str
    marker_size: float
    png: Path
    face_z: float = 0.0

    @property
    def corners_local(self) -> np.ndarray:
        return plate_marker_corners(self.marker_size, self.face_z)

    def corners_world(self, world) -> np.ndarray:
        """The marker's corners (4, 3) in the world frame, in detection order."""
        return world.point_world(self.link, self.corners_local)

    def center_world(self, world) -> np.ndarray:
        return world.point_world(self.link, np.array([0.0, 0.0, self.face_z]))


def attach_marker(
    world,
    link: str = "target_link",
    marker_id: int = 0,
    dictionary: str = "DICT_4X4_50",
    *,
    marker_size: float = MARKER_SIZE,
    plate_size: float = PLATE_SIZE,
    cache_dir: str | Path | None = None,
) -> AttachedMarker:
    """Texture ``link`` of ``world`` with the marker (p.loadTexture + p.changeVisualShape)."""
    png = marker_texture_png(
        marker_id, dictionary, marker_size=marker_size, plate_size=plate_size, cache_dir=cache_dir
    )
    meshes = world.visual_meshes(link)
    if not meshes:
        raise ValueError(f"link: {link!r} has no mesh visual to carry the marker")
    face_z = mesh_face_z(meshes[0][1])
    world.apply_texture(link, png)
    return AttachedMarker(link, int(marker_id), dictionary, float(marker_size), png, face_z)
