"""Picking particles on screen: project them with the browser's camera, then test a rectangle or
a brush disc. Point clouds have no click events in viser; the scene's rect-select and click
events give screen positions and the client camera gives the projection, so selection is math.

Conventions (viser's): the camera pose is ``P_world = R p_cam + t`` with R from ``wxyz`` and t the
position, camera frame OpenCV-style (+z forward, +x right, +y down); ``fov`` is vertical in
radians; ``aspect`` = width / height; screen coordinates run 0..1 from the top-left corner.

:class:`SelectionMixin` is the Studio's selection: the particle indices picked so far, changed
by a rectangle, a brush click or a list of indices.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class CameraView:
    """What selection needs of a client camera."""

    wxyz: tuple[float, ...]  #: (w, x, y, z)
    position: tuple[float, ...]  #: (x, y, z), m
    fov: float  #: vertical, radians
    aspect: float  #: width / height

    @classmethod
    def from_client(cls, camera) -> CameraView:
        return cls(
            tuple(map(float, camera.wxyz)),
            tuple(map(float, camera.position)),
            float(camera.fov),
            float(camera.aspect),
        )

    @classmethod
    def look_at(
        cls, position, target, up=(0.0, 0.0, 1.0), fov: float = 0.8, aspect: float = 1.0
    ) -> CameraView:
        """A camera at `position` looking at `target` with `up` roughly up on screen."""
        pos = np.asarray(position, float)
        fwd = np.asarray(target, float) - pos
        fwd /= np.linalg.norm(fwd)
        right = np.cross(fwd, np.asarray(up, float))
        right /= np.linalg.norm(right)
        down = np.cross(fwd, right)
        R = np.stack([right, down, fwd], axis=1)
        return cls(tuple(rotation_to_wxyz(R)), tuple(pos), fov, aspect)


def wxyz_to_rotation(q) -> np.ndarray:
    qa = np.asarray(q, float)
    w, x, y, z = qa / np.linalg.norm(qa)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotation_to_wxyz(R: np.ndarray) -> np.ndarray:
    R = np.asarray(R, float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q: list[float] = [0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0] * 4
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    qa = np.array(q)
    return qa / np.linalg.norm(qa)


def project(points: np.ndarray, cam: CameraView) -> tuple[np.ndarray, np.ndarray]:
    """(uv (N, 2) screen coordinates 0..1 from the top-left, depth (N,) along the view axis in
    m; depth <= 0: behind the camera)."""
    R = wxyz_to_rotation(cam.wxyz)
    pc = (np.asarray(points, np.float64) - np.asarray(cam.position)) @ R  # = R^T (p - t)
    z = pc[:, 2]
    zs = np.where(z > 1e-9, z, np.nan)
    th = np.tan(0.5 * cam.fov)
    u = 0.5 + pc[:, 0] / zs / (2.0 * th * cam.aspect)
    v = 0.5 + pc[:, 1] / zs / (2.0 * th)
    return np.stack([u, v], axis=1), z


def visible_mask(uv: np.ndarray, depth: np.ndarray, tol: float, cells: int = 160) -> np.ndarray:
    """Points not hidden behind others: a coarse depth buffer of `cells` x `cells` screen bins;
    a point is visible when it lies within `tol` (m) of the nearest depth in its bin."""
    ok = np.isfinite(uv).all(axis=1) & (depth > 0)
    out = np.zeros(len(depth), bool)
    if not ok.any():
        return out
    idx = np.flatnonzero(ok)
    b = np.floor(uv[idx] * cells).astype(np.int64)
    inside = (b >= 0).all(axis=1) & (b < cells).all(axis=1)
    idx, b = idx[inside], b[inside]
    key = b[:, 1] * cells + b[:, 0]
    zmin = np.full(cells * cells, np.inf)
    np.minimum.at(zmin, key, depth[idx])
    out[idx] = depth[idx] <= zmin[key] + tol
    return out


def depth_cells(cam: CameraView, depth: np.ndarray, spacing: float) -> int:
    """Bins of the depth buffer: about 1.5 particle spacings wide at the nearest surface, so
    every bin of a surface holds a surface particle (no see-through holes)."""
    z = depth[depth > 0]
    if z.size == 0 or spacing <= 0:
        return 160
    near = float(np.percentile(z, 2))
    proj = spacing / max(near, 1e-6) / (2.0 * np.tan(0.5 * cam.fov))  # spacing in screen heights
    return int(np.clip(1.0 / (1.5 * proj), 8, 2048))


def rect_select(
    points: np.ndarray, cam: CameraView, lo, hi, visible_only: bool = True, spacing: float = 0.01
) -> np.ndarray:
    """Indices of the points whose projection falls in the screen rectangle [lo, hi] (0..1);
    with visible_only, those not hidden behind others (`spacing`: the particle spacing, m)."""
    uv, z = project(points, cam)
    a, b = np.asarray(lo, float), np.asarray(hi, float)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    with np.errstate(invalid="ignore"):
        m = (z > 0) & np.all((uv >= lo) & (uv <= hi), axis=1)
    if visible_only:
        m &= visible_mask(uv, z, 1.5 * spacing, depth_cells(cam, z, spacing))
    return np.flatnonzero(m)


def brush_select(
    points: np.ndarray,
    cam: CameraView,
    center,
    radius: float,
    visible_only: bool = True,
    spacing: float = 0.01,
) -> np.ndarray:
    """Indices of the points within `radius` (fraction of the screen height) of `center`."""
    uv, z = project(points, cam)
    d = uv - np.asarray(center, float)
    d[:, 0] *= cam.aspect  # distances in units of the screen height
    with np.errstate(invalid="ignore"):
        m = (z > 0) & (np.hypot(d[:, 0], d[:, 1]) <= radius)
    if visible_only:
        m &= visible_mask(uv, z, 1.5 * spacing, depth_cells(cam, z, spacing))
    return np.flatnonzero(m)


class SelectionMixin:
    """The selected particles (part of :class:`~app.viewer.studio.Studio`): ``selection`` holds
    their indices, sorted and unique."""

    lock: Any
    particles: Any
    selection: np.ndarray

    def select(self, idx: np.ndarray, mode: str = "add") -> int:
        """Change the selection: mode "replace", "add" or "remove". Returns its size."""
        idx = np.unique(np.asarray(idx, np.int64))
        with self.lock:
            if mode == "replace":
                self.selection = idx
            elif mode == "remove":
                self.selection = np.setdiff1d(self.selection, idx)
            else:
                self.selection = np.union1d(self.selection, idx)
            return int(self.selection.size)

    def select_rect(self, cam: CameraView, lo, hi, mode: str = "add", visible_only: bool = True) -> int:
        sp = self.particles.spacing
        return self.select(rect_select(self.particles.x, cam, lo, hi, visible_only, sp), mode)

    def select_brush(
        self, cam: CameraView, center, radius: float, mode: str = "add", visible_only: bool = True
    ) -> int:
        sp = self.particles.spacing
        return self.select(brush_select(self.particles.x, cam, center, radius, visible_only, sp), mode)

    def clear_selection(self) -> None:
        with self.lock:
            self.selection = np.zeros(0, np.int64)
