"""Reference image: a shaded render of one rollout frame from the export camera.

The particles are drawn as splats in a plain material (each part a light tint of its palette
colour), lit by one light from the camera's upper left plus ambient; normals come from the
smoothed z-buffer. Behind them: a light-grey floor at z = 0 with a faint checker (when the
camera is above it and the particles stand on or over it), and a plain grey backdrop. Meant as
the first-frame / reference image of a video model when the user has no photo of the scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ._camera import Camera
from ._render import SPLAT_FRACTION, SplatRenderer

#: Direction towards the light in camera coordinates (x right, y up, z forward): upper left,
#: from the viewer's side.
LIGHT_DIR = (-0.45, 0.6, -0.66)
AMBIENT = 0.32
BACKDROP = np.array([214, 219, 226], dtype=np.float32)
FLOOR = np.array([170, 164, 154], dtype=np.float32)


def _smooth_depth(depth: np.ndarray, radius: int) -> np.ndarray:
    """Normalised box blur of the finite pixels of `depth` (H, W); empty pixels stay inf."""
    from scipy.ndimage import uniform_filter

    ok = np.isfinite(depth)
    if radius < 1 or not ok.any():
        return depth
    size = 2 * radius + 1
    num = uniform_filter(np.where(ok, depth, 0.0).astype(np.float64), size=size, mode="nearest")
    den = uniform_filter(ok.astype(np.float64), size=size, mode="nearest")
    out = np.where(ok & (den > 0), num / np.maximum(den, 1e-12), np.inf)
    return out.astype(np.float32)


def _normals(depth: np.ndarray, f: float) -> np.ndarray:
    """Camera-space unit normals (H, W, 3) from a z-buffer; pixels without neighbours face the
    camera."""
    H, W = depth.shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    z = np.where(np.isfinite(depth), depth, np.nan).astype(np.float64)
    X = (u + 0.5 - 0.5 * W) / f * z
    Y = -(v + 0.5 - 0.5 * H) / f * z
    P = np.stack([X, Y, z], axis=-1)
    du = np.gradient(P, axis=1)
    dv = np.gradient(P, axis=0)
    n = np.cross(dv, du)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    n = np.where(np.isfinite(norm) & (norm > 0), n / np.where(norm > 0, norm, 1.0), np.nan)
    n = np.where(n[..., 2:3] > 0, -n, n)  # face the camera (towards -z)
    bad = ~np.all(np.isfinite(n), axis=-1)
    n[bad] = (0.0, 0.0, -1.0)
    return n


def _background(
    camera: Camera, width: int, height: int, floor: bool, extent: float
) -> tuple[np.ndarray, np.ndarray]:
    """(rgb float32 (H, W, 3), floor depth (H, W) along the view axis, inf where no floor)."""
    right, up, fwd = camera.basis()
    f = camera.focal_px(height)
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    a = (u + 0.5 - 0.5 * width) / f
    b = -(v + 0.5 - 0.5 * height) / f
    d = a[..., None] * right + b[..., None] * up + fwd  # ray direction, forward component 1
    rows = np.linspace(1.08, 0.92, height)[:, None, None]
    rgb = np.broadcast_to(BACKDROP * rows, (height, width, 3)).astype(np.float32)
    zf = np.full((height, width), np.inf, dtype=np.float32)
    eye = np.asarray(camera.position, dtype=np.float64)
    if floor and eye[2] > 0:
        with np.errstate(divide="ignore", invalid="ignore"):
            t = np.where(d[..., 2] < -1e-9, -eye[2] / d[..., 2], np.inf)
        hit = np.isfinite(t)
        t = np.where(hit, t, 0.0)
        p = eye + t[..., None] * d
        cell = max(extent / 2.0, 1e-3)
        checker = (np.floor(p[..., 0] / cell) + np.floor(p[..., 1] / cell)) % 2 == 0
        dist = t * np.linalg.norm(d, axis=-1)
        reach = 4.0 * float(np.linalg.norm(eye - np.asarray(camera.look_at, dtype=np.float64)))
        fade = np.clip(dist / max(reach, 1e-3), 0.0, 1.0)[..., None] ** 1.5
        col = FLOOR * np.where(checker, 1.0, 0.9)[..., None]
        col = (1.0 - fade) * col + fade * BACKDROP
        rgb = np.where(hit[..., None], col, rgb).astype(np.float32)
        zf = np.where(hit, t, np.inf).astype(np.float32)  # forward component of d is 1: t is depth
    return rgb, zf


def render_reference(
    x: np.ndarray,
    part: np.ndarray,
    part_colors: np.ndarray,
    camera: Camera,
    width: int,
    height: int,
    spacing: float,
) -> np.ndarray:
    """Shaded image (H, W, 3) uint8 of particles x (N, 3) m with part indices (N,) and the
    palette part_colors (P, 3) uint8, seen by `camera`."""
    tint = 0.55 * np.asarray(part_colors, dtype=np.float32) + 0.45 * 235.0
    colors = np.clip(tint, 0, 255).astype(np.uint8)[np.clip(part, 0, len(tint) - 1)]
    renderer = SplatRenderer(camera, width, height, SPLAT_FRACTION * spacing)
    albedo, depth = renderer.render(x, colors)
    f = camera.focal_px(height)
    fin = np.all(np.isfinite(x), axis=1)
    xs = x[fin]
    extent = float(np.linalg.norm(xs.max(axis=0) - xs.min(axis=0))) if len(xs) else 1.0
    on_floor = bool(len(xs)) and float(xs[:, 2].min()) >= -2.0 * spacing
    bg, zf = _background(camera, width, height, on_floor, extent)
    # splat radius in pixels at the median depth, for the smoothing window
    zfin = depth[np.isfinite(depth)]
    rad = (
        int(np.clip(np.rint(f * SPLAT_FRACTION * spacing / float(np.median(zfin))), 1, 6)) if zfin.size else 1
    )
    n = _normals(_smooth_depth(depth, 2 * rad), f)  # splat discs are flat: smooth over two radii
    light = np.asarray(LIGHT_DIR, dtype=np.float64)
    light /= np.linalg.norm(light)
    lam = np.clip(n @ light, 0.0, 1.0)  # normals face the camera (-z), as the light does
    shade = AMBIENT + (1.0 - AMBIENT) * lam
    obj = np.isfinite(depth) & (depth <= zf)
    out = np.where(obj[..., None], albedo.astype(np.float32) * shade[..., None], bg)
    return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def write_png(path: str | Path, rgb: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG, atomically."""
    import io

    from PIL import Image

    from app.io import write_bytes_atomic

    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(rgb)).save(buf, format="PNG")
    write_bytes_atomic(path, buf.getvalue())
