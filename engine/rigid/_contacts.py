"""Contact candidates (once per step) and the active contacts of a substep.

Geometry, all in the bodies' rest frames (see `_bodies`):
- planes (the ground z = 0 and the domain walls) against each body's convex-hull vertices;
- body A against body B: A's surface samples against B's surface, where B's surface near a
  point is the tangent plane of the B sample (among the 6 nearest, laterally within one spacing)
  that gives the largest signed distance -- the local signed distance of a convex patch, so
  points near an edge see the face they are above rather than the side face below it.
Surface samples lie on the object surface (engine/particles.py), so contacts have no skin.

A candidate is a (point on a, point on b or on a plane, normal) triple, fixed in the body
frames for the whole step; each substep re-evaluates its separation c = n . (p_a - p_b) with the
current poses (Mueller et al. 2020, Sec. 3.5: pairs collected once per step, constraints
evaluated every substep).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUND, WALL, BODY = 0, 1, 2
#: Nearest B samples searched per A point.
K_NEAREST = 6
#: Contacts kept per (body, plane) or (body, body) group each substep.
MAX_PER_GROUP = 4


@dataclass
class Candidates:
    """K contact candidates of one step (struct of arrays).

    a: (K,) int64 body owning the point; ra: (K, 3) that point, body frame relative to a's centre
    of mass, m. b: (K,) int64 other body, -1 for a plane. rb: (K, 3) the matching point on b
    (body frame relative to b's centre of mass) or on the plane (world). nb: (K, 3) unit normal,
    pointing from b into a, in b's body frame (world for planes). mu, e: (K,) friction and
    restitution of the contact. kind: (K,) int8 GROUND / WALL / BODY. group: (K,) int64.
    """

    a: np.ndarray
    ra: np.ndarray
    b: np.ndarray
    rb: np.ndarray
    nb: np.ndarray
    mu: np.ndarray
    e: np.ndarray
    kind: np.ndarray
    group: np.ndarray

    @property
    def k(self) -> int:
        return int(self.a.shape[0])


def empty_candidates() -> Candidates:
    z3 = np.zeros((0, 3))
    zi = np.zeros(0, dtype=np.int64)
    zf = np.zeros(0)
    return Candidates(zi, z3, zi, z3, z3, zf, zf, np.zeros(0, dtype=np.int8), zi)


def reduce_group(p: np.ndarray, c: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Up to MAX_PER_GROUP of the penetrating points p (m, 3) with separations c (m,) and
    normals n (m, 3): the deepest, the farthest from it, and the farthest on either side of the
    line through those two (a quadrilateral spanning the contact patch)."""
    m = len(c)
    if m <= MAX_PER_GROUP:
        return np.arange(m)
    i1 = int(np.argmin(c))
    d = p - p[i1]
    i2 = int(np.argmax((d * d).sum(axis=1)))
    u = p[i2] - p[i1]
    nu = np.linalg.norm(u)
    if nu <= 0.0:
        return np.array([i1])
    s = np.cross(u / nu, d) @ n.mean(axis=0)
    keep = [i1, i2, int(np.argmax(s)), int(np.argmin(s))]
    return np.unique(np.array(keep))


def surface_candidates(
    pa_rest_b: np.ndarray, tree, surf_pos: np.ndarray, surf_normal: np.ndarray, spacing: float, grow: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points of A given in B's rest frame (m, 3): (mask (m,), contact point on B's surface
    (m', 3) rest frame, normal (m', 3) rest frame) of the points within `grow` of B's surface
    (or inside it, to a depth of 1.5 spacings plus `grow`)."""
    m = len(pa_rest_b)
    if m == 0 or tree is None:
        return np.zeros(m, dtype=bool), np.zeros((0, 3)), np.zeros((0, 3))
    k = min(K_NEAREST, len(surf_pos))
    dist, j = tree.query(pa_rest_b, k=k, distance_upper_bound=2.0 * spacing + grow)
    dist = dist.reshape(m, k)
    j = j.reshape(m, k)
    ok = np.isfinite(dist)
    jj = np.where(ok, j, 0)
    s = surf_pos[jj]  # (m, k, 3)
    ns = surf_normal[jj]
    dv = pa_rest_b[:, None, :] - s
    dn = (dv * ns).sum(axis=2)
    tang = dv - dn[..., None] * ns
    ok &= (tang * tang).sum(axis=2) <= spacing * spacing
    score = np.where(ok, dn, -np.inf)
    best = np.argmax(score, axis=1)
    rows = np.arange(m)
    dn_b = score[rows, best]
    mask = np.isfinite(dn_b) & (dn_b < grow) & (dn_b > -(1.5 * spacing + grow))
    rsel = rows[mask]
    bsel = best[mask]
    nrm = ns[rsel, bsel]
    point = pa_rest_b[rsel] - dn_b[mask][:, None] * nrm  # projection onto B's tangent plane
    return mask, point, nrm
