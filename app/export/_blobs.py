"""Wan-Fun "trajectory" control video: white Gaussian blobs on black, one per tracked point.

A sparse, well-spread set of surface particles is picked once: farthest-point sampling, on the
screen, among the surface particles the camera sees in frame 0, keeping points at least two blob
radii apart (up to TRACK_POINTS). Every video frame draws each of them where the export camera
projects it. The blobs are sized with the frame the way VideoX-Fun's trajectory node draws
them: radius 50 px at 1280x720, scaled with the square root of the pixel count, a Gaussian of
standard deviation 0.4 x radius cut off at the radius, peak white. A point hidden behind nearer
particles in that frame (its depth beyond the frame's z-buffer by more than a couple of
particle spacings) or outside the frame is not drawn in that frame.
"""

from __future__ import annotations

import math

import numpy as np

from ._camera import Camera
from ._render import NEAR_CLIP

#: Most tracked points (fewer when the object covers little of the frame).
TRACK_POINTS = 16
#: Blob radius in pixels at 1280x720 (scaled with sqrt(width x height)); sigma = 0.4 x radius.
BLOB_RADIUS_720P = 50
BLOB_SIGMA_OF_RADIUS = 0.4
#: A point is visible when its depth is within this many particle spacings of the z-buffer.
VISIBLE_SPACINGS = 2.5


def blob_radius_px(width: int, height: int) -> int:
    """Blob radius in pixels for a width x height frame (at least 2)."""
    return max(2, int(BLOB_RADIUS_720P * math.sqrt(int(width) * int(height) / (1280 * 720))))


def blob_sigma_px(width: int, height: int) -> float:
    """Gaussian sigma in pixels for a width x height frame."""
    return BLOB_SIGMA_OF_RADIUS * blob_radius_px(width, height)


def visible_points(
    camera: Camera, x: np.ndarray, depth: np.ndarray, spacing: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Project points x (K, 3) m; returns (u, v, visible): pixel column/row (float32) and a (K,)
    bool mask of points inside the frame, in front of the camera and not occluded in `depth`
    ((H, W) float32 m z-buffer of the same frame, inf where empty)."""
    H, W = depth.shape
    u, v, z = camera.project(x, W, H)
    ok = (z > NEAR_CLIP) & np.isfinite(u) & np.isfinite(v) & (u >= 0) & (u < W) & (v >= 0) & (v < H)
    ok &= np.all(np.isfinite(x), axis=1)
    iu = np.clip(np.floor(np.nan_to_num(u)).astype(np.int64), 0, W - 1)
    iv = np.clip(np.floor(np.nan_to_num(v)).astype(np.int64), 0, H - 1)
    front = depth[iv, iu]
    ok &= z <= front + VISIBLE_SPACINGS * float(spacing)
    return u, v, ok


def pick_track_points(
    uv: np.ndarray, candidates: np.ndarray, min_sep: float, n: int = TRACK_POINTS
) -> np.ndarray:
    """Farthest-point sampling on the screen: up to n of `candidates` (indices, int64) whose
    pixel positions uv (len(candidates), 2) are pairwise at least min_sep apart. Deterministic:
    starts from the candidate farthest from the candidates' centroid."""
    cand = np.asarray(candidates, dtype=np.int64)
    if cand.size == 0 or n <= 0:
        return np.zeros(0, dtype=np.int64)
    p = np.asarray(uv, dtype=np.float64)
    first = int(np.argmax(np.linalg.norm(p - p.mean(axis=0), axis=1)))
    chosen = [first]
    d = np.linalg.norm(p - p[first], axis=1)
    while len(chosen) < min(n, cand.size):
        k = int(np.argmax(d))
        if d[k] < min_sep:
            break
        chosen.append(k)
        d = np.minimum(d, np.linalg.norm(p - p[k], axis=1))
    return cand[np.asarray(chosen, dtype=np.int64)]


class TrajectoryDrawer:
    """Draws the trajectory control frames for a fixed set of tracked particles.

    camera, width, height: the export camera and frame size; track: (K,) int64 particle
    indices; spacing: particle spacing in m (for the occlusion tolerance).
    """

    def __init__(self, camera: Camera, width: int, height: int, track: np.ndarray, spacing: float) -> None:
        self.camera = camera
        self.width, self.height = int(width), int(height)
        self.track = np.asarray(track, dtype=np.int64)
        self.spacing = float(spacing)
        self.radius = blob_radius_px(width, height)
        self.sigma = blob_sigma_px(width, height)
        self._d = np.arange(-self.radius, self.radius + 1, dtype=np.float32)

    def draw(self, x: np.ndarray, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One frame from all positions x (N, 3) and that frame's z-buffer (H, W).

        Returns (rgb, visible): (H, W, 3) uint8 white blobs on black, and the (K,) bool mask of
        the tracked points drawn.
        """
        W, H, r = self.width, self.height, self.radius
        u, v, vis = visible_points(self.camera, x[self.track], depth, self.spacing)
        img = np.zeros((H + 2 * r, W + 2 * r), dtype=np.float32)
        two_s2 = 2.0 * self.sigma * self.sigma
        for k in np.nonzero(vis)[0]:
            cu, cv = float(u[k]), float(v[k])
            iu, iv = int(np.floor(cu)), int(np.floor(cv))
            # pixel centres sit at integer + 0.5; the blob is cut off at its radius
            dx = iu + 0.5 + self._d - cu
            dy = iv + 0.5 + self._d - cv
            r2 = dy[:, None] ** 2 + dx[None, :] ** 2
            patch = np.where(r2 <= r * r, np.exp(-r2 / two_s2), 0.0)
            sl = img[iv : iv + 2 * r + 1, iu : iu + 2 * r + 1]
            np.maximum(sl, patch, out=sl)
        g = np.rint(255.0 * img[r : r + H, r : r + W]).astype(np.uint8)
        return np.repeat(g[..., None], 3, axis=2), vis
