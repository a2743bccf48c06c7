"""Rigid bodies built from particles: mass, centre of mass, inertia, contact features.

Each object of the particle set becomes one body. The body's *rest frame* is the world frame of
the initial particle positions, translated so that the initial centre of mass is the origin;
its orientation is the world orientation at t = 0 (the body quaternion starts at identity).
If the density changes later (a timeline edit), the centre of mass moves inside the rest frame
and `mass_properties` recomputes everything from the same rest coordinates.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class BodyGeometry:
    """What never changes for one body during a rollout.

    idx: (n,) int64 particle indices (ParticleSet order). rest: (n, 3) float64 rest-frame
    particle coordinates, m. hull: (k,) int64 indices into `rest` of the convex hull vertices
    (the only points that can touch a plane first). surf: (s,) int64 indices into `rest` of the
    surface samples used for body-body contact, with outward unit normals `surf_normal` (s, 3)
    in the rest frame. tree: scipy cKDTree over rest[surf] (None for an empty body).
    """

    idx: np.ndarray
    rest: np.ndarray
    hull: np.ndarray
    surf: np.ndarray
    surf_normal: np.ndarray
    tree: object | None


def _convex_hull_vertices(p: np.ndarray) -> np.ndarray:
    """Indices of the convex hull vertices of points p (n, 3); all points if the hull is degenerate."""
    if len(p) < 5:
        return np.arange(len(p))
    from scipy.spatial import ConvexHull, QhullError

    try:
        return np.asarray(ConvexHull(p).vertices, dtype=np.int64)
    except (QhullError, ValueError):
        # flat or collinear point sets: every point is a candidate (still cheap for planes)
        return np.arange(len(p))


def _estimate_normals(p: np.ndarray, which: np.ndarray, spacing: float) -> np.ndarray:
    """Outward normals of points p[which]: from the mean of their neighbours (within 2.5 spacings)
    towards the point, falling back to the direction from the body's centroid."""
    from scipy.spatial import cKDTree

    tree = cKDTree(p)
    centre = p.mean(axis=0)
    out = np.zeros((len(which), 3))
    nbrs = tree.query_ball_point(p[which], r=2.5 * spacing)
    for k, (i, nb) in enumerate(zip(which, nbrs, strict=True)):
        d = p[i] - p[nb].mean(axis=0)
        if np.linalg.norm(d) < 1e-3 * spacing:
            d = p[i] - centre
        n = np.linalg.norm(d)
        out[k] = d / n if n > 0 else (0.0, 0.0, 1.0)
    return out


def build_geometry(
    x: np.ndarray,
    idx: np.ndarray,
    surface: np.ndarray,
    normal: np.ndarray,
    spacing: float,
    origin: np.ndarray,
) -> BodyGeometry:
    """Contact features of one body from its particles (world positions x[idx] at t = 0)."""
    from scipy.spatial import cKDTree

    rest = np.asarray(x[idx], dtype=np.float64) - origin
    if len(idx) == 0:
        e = np.zeros(0, dtype=np.int64)
        return BodyGeometry(idx, rest, e, e, np.zeros((0, 3)), None)
    hull = _convex_hull_vertices(rest)
    surf = np.flatnonzero(surface[idx])
    if len(surf) == 0:
        surf = hull.copy()
    n = np.asarray(normal[idx][surf], dtype=np.float64)
    norm = np.linalg.norm(n, axis=1)
    bad = norm < 0.5
    if bad.any():
        n[bad] = _estimate_normals(rest, surf[bad], spacing)
        norm = np.linalg.norm(n, axis=1)
    n = n / norm[:, None]
    return BodyGeometry(idx, rest, hull, surf, n, cKDTree(rest[surf]))


def mass_properties(
    rest: np.ndarray, mass_i: np.ndarray, spacing: float
) -> tuple[float, np.ndarray, np.ndarray]:
    """(M, com (3,), I (3, 3) about the com) of point masses mass_i (n,) kg at rest (n, 3) m.

    Each particle also carries its own inertia as a small cube of side `spacing`
    (m a^2 / 6 about every axis), so single particles, rods and sheets have a regular tensor.
    """
    M = float(mass_i.sum())
    if M <= 0.0:
        return 0.0, np.zeros(3), np.eye(3)
    com = (mass_i[:, None] * rest).sum(axis=0) / M
    r = rest - com
    r2 = (r * r).sum(axis=1)
    inertia = np.eye(3) * float((mass_i * r2).sum()) - np.einsum("i,ij,ik->jk", mass_i, r, r)
    inertia += np.eye(3) * M * spacing * spacing / 6.0
    return M, com, inertia


def particle_masses(rho: np.ndarray, volume: np.ndarray, surface: np.ndarray, spacing: float) -> np.ndarray:
    """(n,) kg masses of one body's particles for its rigid mass properties.

    The total is sum(rho * volume), as given. How it is spread matters for the centre of mass
    and the inertia: engine/particles.py gives every particle the same volume, but its interior
    lattice points each stand for one cell (spacing^3) while the surface samples, many and close
    together, share only the thin shell left over. So interior particles weigh rho * spacing^3
    and surface samples rho * (shell volume / count), then all are scaled to the given total.
    (Without this, a filled box's inertia comes out about 20% high.) Lattice sets whose surface
    points are cells like the others come out unchanged.
    """
    rho = np.asarray(rho, dtype=np.float64)
    volume = np.asarray(volume, dtype=np.float64)
    total = float((rho * volume).sum())
    n_surf = int(surface.sum())
    n_int = len(volume) - n_surf
    if total <= 0.0 or n_surf == 0 or n_int == 0:
        return rho * volume
    V = float(volume.sum())
    cell = spacing**3
    shell = V - n_int * cell
    w = np.empty(len(volume))
    if shell > 0.0:
        w[~surface] = cell
        w[surface] = shell / n_surf
    else:  # the lattice alone overfills the volume: keep a thin shell on the surface samples
        w[surface] = 0.1 * V / len(volume)
        w[~surface] = (V - n_surf * w[surface][0]) / n_int
    m = rho * w
    return m * (total / float(m.sum()))
