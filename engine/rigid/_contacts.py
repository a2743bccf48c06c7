"""Contact candidates (once per step) and the active contacts of a substep.

Geometry, all in the bodies' rest frames (see `_bodies`):
- planes (the ground z = 0 and the domain walls) against each body's convex-hull vertices;
- body A against body B: A's surface samples against B's surface, where B's surface near a
  point is the tangent plane of the B sample (nearby, laterally within one spacing) that gives
  the largest signed distance -- the local signed distance of a convex patch, so points near
  an edge see the face they are above rather than the side face below it.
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
#: A B sample's tangent plane serves A points laterally within this many spacings of it; a
#: little over 1, so that on lattices the next row of samples, one spacing away, is always in
#: (float rounding must not decide between mirror-image rows).
LATERAL = 1.001
#: Contacts kept per (body, plane) or (body, body) group each substep.
MAX_PER_GROUP = 4


@dataclass
class Candidates:
    """K contact candidates of one step (struct of arrays), sorted by group.

    a: (K,) int64 one body; ra: (K, 3) the contact point on it, body frame relative to its
    centre of mass, m. b: (K,) int64 the other body (a < b), or -1 for a plane. rb: (K, 3) the
    matching point on b (body frame, relative to b's centre of mass) or on the plane (world).
    nb: (K, 3) unit normal pointing from b into a, in the body frame of body `nframe` (K,) int64
    (-1: world). mu, e: (K,) friction and restitution. kind: (K,) int8 GROUND / WALL / BODY.
    group: (K,) int64, one id per (body, plane) and per body pair; starts, ends: (G,) slices of
    the groups.
    """

    a: np.ndarray
    ra: np.ndarray
    b: np.ndarray
    rb: np.ndarray
    nb: np.ndarray
    nframe: np.ndarray
    mu: np.ndarray
    e: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    starts: np.ndarray
    ends: np.ndarray

    @property
    def k(self) -> int:
        return int(self.a.shape[0])


FIELDS = ("a", "ra", "b", "rb", "nb", "nframe", "mu", "e", "kind", "group")


def make_candidates(parts: list[dict]) -> Candidates:
    """Concatenate per-feature blocks (dicts of FIELDS arrays) and sort them by group."""
    if not parts:
        return empty_candidates()
    cols = {f: np.concatenate([p[f] for p in parts]) for f in FIELDS}
    order = np.argsort(cols["group"], kind="stable")
    cols = {f: v[order] for f, v in cols.items()}
    g = cols["group"]
    starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
    ends = np.r_[starts[1:], len(g)]
    for f in ("a", "b", "nframe", "group"):
        cols[f] = cols[f].astype(np.int64)
    return Candidates(**cols, starts=starts, ends=ends)


def empty_candidates() -> Candidates:
    z3 = np.zeros((0, 3))
    zi = np.zeros(0, dtype=np.int64)
    zf = np.zeros(0)
    return Candidates(zi, z3, zi, z3, z3, zi, zf, zf, np.zeros(0, dtype=np.int8), zi, zi, zi)


def reduce_group(p: np.ndarray, c: np.ndarray, n: np.ndarray) -> list[int]:
    """Up to MAX_PER_GROUP of the penetrating points p (m, 3) with separations c (m,) and
    normals n (m, 3): the deepest, the farthest from it, and the farthest on either side of the
    line through those two (a quadrilateral spanning the contact patch)."""
    m = len(c)
    if m <= MAX_PER_GROUP:
        return list(range(m))
    i1 = int(np.argmin(c))
    d = p - p[i1]
    i2 = int(np.argmax(np.einsum("ij,ij->i", d, d)))
    u = d[i2]
    nm = n.sum(axis=0)
    side = d @ np.array([nm[1] * u[2] - nm[2] * u[1], nm[2] * u[0] - nm[0] * u[2], nm[0] * u[1] - nm[1] * u[0]])
    return sorted({i1, i2, int(np.argmax(side)), int(np.argmin(side))})


def surface_candidates(
    pa_rest_b: np.ndarray, tree, surf_pos: np.ndarray, surf_normal: np.ndarray, spacing: float, grow: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points of A given in B's rest frame (m, 3): (mask (m,), contact point on B's surface
    (m', 3) rest frame, normal (m', 3) rest frame) of the points within `grow` of B's surface
    (or inside it, to a depth of 1.5 spacings plus `grow`).

    B's surface near a point is the tangent plane, among B's samples within 1.5 spacings plus
    `grow` and laterally within LATERAL spacings, that gives the largest signed distance. A
    radius search (not k nearest) keeps the choice free of the order in which equidistant samples
    come back, so mirror-symmetric contacts stay symmetric."""
    m = len(pa_rest_b)
    if m == 0 or tree is None:
        return np.zeros(m, dtype=bool), np.zeros((0, 3)), np.zeros((0, 3))
    from scipy.spatial import cKDTree

    pairs = tree.sparse_distance_matrix(cKDTree(pa_rest_b), 1.5 * spacing + grow, output_type="ndarray")
    if not len(pairs):
        return np.zeros(m, dtype=bool), np.zeros((0, 3)), np.zeros((0, 3))
    cols = pairs["i"].astype(np.int64)  # B sample
    rows = pairs["j"].astype(np.int64)  # A point
    dv = pa_rest_b[rows] - surf_pos[cols]
    ns = surf_normal[cols]
    dn = (dv * ns).sum(axis=1)
    tang = dv - dn[:, None] * ns
    ok = (tang * tang).sum(axis=1) <= (LATERAL * spacing) ** 2
    rows, cols, dn = rows[ok], cols[ok], dn[ok]
    if not len(rows):
        return np.zeros(m, dtype=bool), np.zeros((0, 3)), np.zeros((0, 3))
    # per row, the largest dn (ties: the lowest sample index, for determinism)
    order = np.lexsort((cols, -dn, rows))
    rows, cols, dn = rows[order], cols[order], dn[order]
    first = np.r_[True, rows[1:] != rows[:-1]]
    rows, cols, dn = rows[first], cols[first], dn[first]
    keep = (dn < grow) & (dn > -(1.5 * spacing + grow))
    rows, cols, dn = rows[keep], cols[keep], dn[keep]
    mask = np.zeros(m, dtype=bool)
    mask[rows] = True
    nrm = surf_normal[cols]
    point = pa_rest_b[rows] - dn[:, None] * nrm  # projection onto B's tangent plane
    return mask, point, nrm
