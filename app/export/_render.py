"""Software point-splat renderer (numpy only: no GPU, no display).

Each particle is drawn as a screen-space disc whose radius follows its projected size; a
z-buffer keeps the nearest splat per pixel. One pass gives both images of a frame:

- the tracking image: each particle keeps one colour for the whole video, its initial 3D
  position normalised to the scene box (x -> red, y -> green, z -> blue), as in
  Diffusion-as-Shader tracking videos;
- the depth image: distance along the view axis per pixel (inf where nothing is drawn), turned
  into 8-bit grey by `depth_to_gray` with one near/far range for the whole video (near = bright).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._camera import Camera

#: Largest splat radius in pixels (a particle right in front of the camera stays a small disc).
MAX_RADIUS_PX = 6
#: Splat world radius as a fraction of the particle spacing (a bit over half: surfaces look closed).
SPLAT_FRACTION = 0.6
#: Points nearer than this (m) along the view axis are not drawn.
NEAR_CLIP = 1e-3


def _disc_offsets(r: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel offsets (dx, dy) of a disc of radius r (r = 0: the pixel itself), int32."""
    d = np.arange(-r, r + 1, dtype=np.int32)
    dx, dy = np.meshgrid(d, d)
    keep = dx * dx + dy * dy <= r * r + r
    return dx[keep], dy[keep]


_OFFSETS = [_disc_offsets(r) for r in range(MAX_RADIUS_PX + 1)]


def tracking_colors(x0: np.ndarray, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> np.ndarray:
    """(N, 3) uint8 colours from initial positions x0 (N, 3) normalised to the box [lo, hi]
    (default: the bounding box of x0). A flat axis maps to mid-grey."""
    x0 = np.asarray(x0, dtype=np.float64)
    finite = np.all(np.isfinite(x0), axis=1)
    ref = x0[finite] if finite.any() else np.zeros((1, 3))
    lo = ref.min(axis=0) if lo is None else np.asarray(lo, dtype=np.float64)
    hi = ref.max(axis=0) if hi is None else np.asarray(hi, dtype=np.float64)
    span = hi - lo
    t = np.where(span > 1e-12, (x0 - lo) / np.where(span > 1e-12, span, 1.0), 0.5)
    t = np.nan_to_num(t, nan=0.5, posinf=1.0, neginf=0.0)
    return np.clip(np.rint(255.0 * t), 0, 255).astype(np.uint8)


@dataclass
class SplatRenderer:
    """Renders point clouds seen by `camera` into width x height images.

    splat_radius: world radius of a splat in metres (typically SPLAT_FRACTION x spacing).
    background: RGB of empty pixels in the tracking image.
    """

    camera: Camera
    width: int
    height: int
    splat_radius: float
    background: tuple[int, int, int] = (0, 0, 0)

    def __post_init__(self) -> None:
        self._f = self.camera.focal_px(self.height)
        # padded z-buffer and winner buffer, kept between frames: each render resets only the
        # pixels its fragments touched, instead of filling two buffers of the whole frame
        self._pad = 2 * MAX_RADIUS_PX
        n = (self.width + 2 * self._pad) * (self.height + 2 * self._pad)
        self._zbuf = np.full(n, np.inf, dtype=np.float32)
        self._wbuf = np.full(n, -1, dtype=np.int64)
        # empty frames, copied for each render (a copy is a memcpy; filling an (H, W, 3) array
        # from a 3-byte colour goes pixel by pixel)
        self._depth0 = np.full((self.height, self.width), np.inf, dtype=np.float32)
        self._rgb0 = np.empty((self.height, self.width, 3), dtype=np.uint8)
        self._rgb0[...] = np.asarray(self.background, dtype=np.uint8)

    def render(self, x: np.ndarray, colors: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Render points x (N, 3) m with colours (N, 3) uint8.

        Returns (rgb, depth): (H, W, 3) uint8 and (H, W) float32 metres (inf: empty pixel).
        """
        W, H = self.width, self.height
        u, v, z = self.camera.project(x, W, H)
        ok = (z > NEAR_CLIP) & np.isfinite(u) & np.isfinite(v)
        # Cull points whose largest splat cannot touch the image.
        m = MAX_RADIUS_PX
        ok &= (u > -m) & (u < W + m) & (v > -m) & (v < H + m)
        idx = np.nonzero(ok)[0]
        z = z[idx]
        # Draw into a buffer padded by 2 x MAX_RADIUS_PX on each side (a kept point lies up to m
        # pixels outside the image and its splat reaches m further): no per-fragment bounds test,
        # and no splat wraps into the next row.
        pad = 2 * m
        Wp = W + 2 * pad
        base = (np.floor(v[idx]).astype(np.int64) + pad) * Wp + (np.floor(u[idx]).astype(np.int64) + pad)
        rad = np.clip(np.rint(self._f * self.splat_radius / z - 0.5), 0, MAX_RADIUS_PX).astype(np.int8)

        pix_parts, src_parts = [], []
        for r in np.unique(rad):
            sel = np.nonzero(rad == r)[0]
            dx, dy = _OFFSETS[int(r)]
            off = dy.astype(np.int64) * Wp + dx
            pix_parts.append((base[sel, None] + off[None, :]).ravel())
            src_parts.append(np.repeat(sel, off.size))
        depth = self._depth0.copy()
        rgb = self._rgb0.copy()
        if pix_parts:
            zbuf, wbuf = self._zbuf, self._wbuf
            pix = np.concatenate(pix_parts)
            src = np.concatenate(src_parts)
            zz = z[src]
            # Z-buffer: nearest depth per pixel, then a fragment that reaches it names the winner.
            np.minimum.at(zbuf, pix, zz)
            win = zz <= zbuf[pix]
            q = pix[win]
            wbuf[q] = idx[src[win]]
            # the won pixels inside the frame (several fragments may share one: same values)
            row, col = q // Wp - pad, q % Wp - pad
            inside = (row >= 0) & (row < H) & (col >= 0) & (col < W)
            q, row, col = q[inside], row[inside], col[inside]
            depth[row, col] = zbuf[q]
            rgb[row, col] = np.asarray(colors, dtype=np.uint8).reshape(-1, 3)[wbuf[q]]
            zbuf[pix] = np.inf
            wbuf[pix] = -1
        return rgb, depth


def depth_range(depths: np.ndarray) -> tuple[float, float]:
    """(near, far) in m for a whole video from sampled point depths (robust percentiles)."""
    d = np.asarray(depths, dtype=np.float64)
    d = d[np.isfinite(d) & (d > NEAR_CLIP)]
    if d.size == 0:
        return 0.1, 1.0
    near, far = np.percentile(d, [0.5, 99.5])
    if not far > near:
        far = near + 1e-3
    pad = 0.05 * (far - near)
    return float(max(near - pad, NEAR_CLIP)), float(far + pad)


def depth_to_gray(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """(H, W) depth in m -> (H, W, 3) uint8 grey: near = 255 (white), far = 1, empty = 0."""
    return np.repeat(depth_to_levels(depth, near, far)[..., None], 3, axis=2)


def depth_to_levels(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """(H, W) depth in m -> (H, W) uint8 grey levels, as one channel of ``depth_to_gray``."""
    t = (far - depth) / (far - near)
    g = np.clip(np.rint(1.0 + 254.0 * t), 1, 255)
    return np.where(np.isfinite(depth), g, 0).astype(np.uint8)
