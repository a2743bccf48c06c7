"""Pinhole camera of the conditioning video: from the scene's `camera` block or a default framing.

World frame: z up, metres. Camera frame: x right, y up, looking along +forward; image rows grow
downwards. The field of view is vertical, in degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

#: Direction from the look-at point towards the default camera (front-right, above), unit after
#: normalisation; matches the example camera block of the scene file.
DEFAULT_VIEW_DIR = (1.5, -1.5, 1.0)
DEFAULT_FOV = 45.0


@dataclass(frozen=True)
class Camera:
    position: tuple[float, float, float]  #: m, world frame
    look_at: tuple[float, float, float]  #: m, world frame
    fov: float = DEFAULT_FOV  #: vertical field of view, degrees, in (0, 180)

    def basis(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(right, up, forward) unit vectors, each (3,) float64."""
        eye = np.asarray(self.position, dtype=np.float64)
        fwd = np.asarray(self.look_at, dtype=np.float64) - eye
        n = np.linalg.norm(fwd)
        if not n > 0:
            raise ValueError("camera position and look_at coincide")
        fwd /= n
        world_up = np.array([0.0, 0.0, 1.0])
        if abs(float(fwd @ world_up)) > 0.999:  # looking straight up or down
            world_up = np.array([0.0, 1.0, 0.0])
        right = np.cross(fwd, world_up)
        right /= np.linalg.norm(right)
        up = np.cross(right, fwd)
        return right, up, fwd

    def focal_px(self, height: int) -> float:
        """Focal length in pixels for an image `height` pixels tall."""
        return 0.5 * height / math.tan(math.radians(self.fov) * 0.5)

    def project(self, x: np.ndarray, width: int, height: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project world points x (..., 3) to pixel coordinates.

        Returns (u, v, z): column and row in pixels (float32; pixel centres at integer + 0.5),
        and depth along the view axis in metres (float32; <= 0 behind the camera).
        """
        right, up, fwd = self.basis()
        r = np.stack([right, up, fwd], axis=1).astype(np.float32)  # (3, 3) world -> camera
        xc = (np.asarray(x, dtype=np.float32) - np.asarray(self.position, dtype=np.float32)) @ r
        z = xc[..., 2]
        f = np.float32(self.focal_px(height))
        safe = np.where(z > 1e-6, z, np.float32(1e-6))
        u = np.float32(width * 0.5) + f * xc[..., 0] / safe
        v = np.float32(height * 0.5) - f * xc[..., 1] / safe
        return u, v, z


def default_camera(lo, hi, width: int, height: int, fov: float = DEFAULT_FOV) -> Camera:
    """A camera that sees the whole box [lo, hi] (m) from the front-right, above.

    The box's bounding sphere fits both the vertical and the horizontal field of view, with a
    10 % margin, so nothing leaves the frame.
    """
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    centre = 0.5 * (lo + hi)
    radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-3)
    half_v = math.radians(fov) * 0.5
    half_h = math.atan(math.tan(half_v) * width / height)
    dist = 1.1 * radius / math.sin(min(half_v, half_h))
    d = np.asarray(DEFAULT_VIEW_DIR, dtype=np.float64)
    d /= np.linalg.norm(d)
    eye = centre + dist * d
    return Camera(tuple(map(float, eye)), tuple(map(float, centre)), float(fov))  # type: ignore[arg-type]


def camera_from_scene(scene_path: str | Path) -> Camera | None:
    """Read only the optional `camera` block of a scene file (None when the scene has none).

    Raises engine.yamlio.InputError naming file, line and field for a malformed block.
    """
    from engine.yamlio import Checker, InputError, load_yaml

    data, lines = load_yaml(scene_path)
    if not isinstance(data, dict) or data.get("camera") is None:
        return None
    chk = Checker(scene_path, lines)
    cam = data["camera"]
    if not isinstance(cam, dict):
        chk.add(("camera",), "must be a mapping with position, look_at, fov")
        raise InputError(chk.problems)
    chk.keys(cam, ("camera",), ("position", "look_at", "fov"), required=("position",))
    pos = chk.vector(cam.get("position"), ("camera", "position")) if "position" in cam else None
    look = chk.vector(cam["look_at"], ("camera", "look_at")) if "look_at" in cam else (0.0, 0.0, 0.0)
    fov = chk.number(cam["fov"], ("camera", "fov"), gt=0, lt=180) if "fov" in cam else DEFAULT_FOV
    if pos is not None and look is not None and np.allclose(pos, look):
        chk.add(("camera", "look_at"), "must differ from camera.position")
    if chk.problems:
        raise InputError(chk.problems)
    return Camera(pos, look, float(fov))  # type: ignore[arg-type]
