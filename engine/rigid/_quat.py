"""Unit quaternions (w, x, y, z).

`quat_to_mat` is vectorized ((..., 4) float64 arrays); the rest are plain-float versions used in
the substeps and the sequential (Gauss-Seidel) constraint loops, where numpy's per-call overhead
would cost more than the arithmetic for a handful of bodies.
"""

from __future__ import annotations

import math

import numpy as np


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """(..., 4) unit quaternions to (..., 3, 3) rotation matrices."""
    q = np.asarray(q, dtype=np.float64)
    w, x, y, z = q[..., 0], q[..., 1], q[..., 2], q[..., 3]
    m = np.empty(q.shape[:-1] + (3, 3))
    m[..., 0, 0] = 1 - 2 * (y * y + z * z)
    m[..., 0, 1] = 2 * (x * y - w * z)
    m[..., 0, 2] = 2 * (x * z + w * y)
    m[..., 1, 0] = 2 * (x * y + w * z)
    m[..., 1, 1] = 1 - 2 * (x * x + z * z)
    m[..., 1, 2] = 2 * (y * z - w * x)
    m[..., 2, 0] = 2 * (x * z - w * y)
    m[..., 2, 1] = 2 * (y * z + w * x)
    m[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return m


# ---- scalar helpers (tuples / lists of floats) for the sequential constraint loops ----------


def rotate(q, v):
    """Rotate 3-vector v by unit quaternion q = (w, x, y, z): v + 2w (u x v) + 2 u x (u x v)."""
    w, ux, uy, uz = q
    vx, vy, vz = v
    tx = 2.0 * (uy * vz - uz * vy)
    ty = 2.0 * (uz * vx - ux * vz)
    tz = 2.0 * (ux * vy - uy * vx)
    return (
        vx + w * tx + (uy * tz - uz * ty),
        vy + w * ty + (uz * tx - ux * tz),
        vz + w * tz + (ux * ty - uy * tx),
    )


def rotate_by_small_angle(q, a):
    """q + 1/2 [a, 0] q, normalized, for a small rotation vector a (rad): the XPBD pose update."""
    w, x, y, z = q
    ax, ay, az = a
    nw = w + 0.5 * (-ax * x - ay * y - az * z)
    nx = x + 0.5 * (ax * w + ay * z - az * y)
    ny = y + 0.5 * (-ax * z + ay * w + az * x)
    nz = z + 0.5 * (ax * y - ay * x + az * w)
    n = math.sqrt(nw * nw + nx * nx + ny * ny + nz * nz)
    return [nw / n, nx / n, ny / n, nz / n]


def quat_to_mat_py(q):
    """Rotation matrix (3 rows, plain floats) of unit quaternion q = (w, x, y, z)."""
    w, x, y, z = q
    return (
        (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def omega_from_quats_py(q, qp, h: float):
    """2 vec(q qp^-1) / h, the short way round (plain floats)."""
    w, x, y, z = q
    pw, px, py, pz = qp[0], -qp[1], -qp[2], -qp[3]
    dw = w * pw - x * px - y * py - z * pz
    dx = w * px + x * pw + y * pz - z * py
    dy = w * py - x * pz + y * pw + z * px
    dz = w * pz + x * py - y * px + z * pw
    s = (-2.0 if dw < 0.0 else 2.0) / h
    return [s * dx, s * dy, s * dz]
