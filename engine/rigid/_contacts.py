"""Contact candidates (once per step) and the active contacts of a substep.

Geometry, all in the bodies' rest frames (see `_bodies`):
- planes (the ground z = 0 and the domain walls) against each body's convex-hull vertices;
- body A against body B: A's surface samples against B's surface, where B's surface near a
  point is the tangent plane, among B's samples within SEARCH spacings, that gives the largest
  signed distance. For a convex patch that is its signed distance (exact inside, never the
  wrong sign outside), so points near an edge see the face they are above rather than the side
  face below it, whatever the sampling; in concave corners it can miss a contact within SEARCH
  spacings of the corner. The radius is wide enough for the gaps of even surface sampling
  (trimesh's sample_surface_even at 0.8 spacing leaves holes of about 2 spacings).
Surface samples lie on the object surface (engine/particles.py), so contacts have no skin.

A candidate is a point of one body with up to PLANES tangent planes of the other (or one plane
of the world), fixed in the body frames for the whole step; each substep re-evaluates the
separation c = max over its planes of n . (p - s) with the current poses (Mueller et al. 2020,
Sec. 3.5: pairs collected once per step, constraints evaluated every substep). Keeping several
planes lets a point that slides from beside a face to under it (a block sliding on a ramp
passes over the ramp's samples) switch planes within the step instead of being pushed back by
the side face it started next to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

GROUND, WALL, BODY = 0, 1, 2
#: Search radius for B's surface samples around an A point, in spacings (plus the step's
#: growth). Not a lattice distance (1, 1.41, 2, 2.24, 2.83): float rounding must not decide
#: between mirror-image rows of a lattice.
SEARCH = 2.5
#: Tangent planes kept per candidate point (the best one, then the best ones whose normals
#: differ from those kept by more than PLANE_ANGLE): enough for a box edge or corner.
PLANES = 3
PLANE_COS = float(np.cos(np.radians(30.0)))
#: Contacts kept per (body, plane) or (body, body) group each substep.
MAX_PER_GROUP = 4


@dataclass
class Candidates:
    """K contact candidates of one step (struct of arrays), sorted by group.

    Each is a point of body `pb` against the surface of body `sb` (-1: a plane), given by up
    to PLANES tangent planes; each substep the plane giving the largest separation is the one
    used (so a point sliding from beside a face to under it changes plane within the step).

    pb: (K,) int64; rp: (K, 3) the point, pb's body frame relative to its centre of mass, m.
    sb: (K,) int64; rs: (K, PLANES, 3) a point of each plane, sb's body frame relative to its
    centre of mass (world for a plane); ns: (K, PLANES, 3) the planes' unit normals, outward
    from sb, in sb's body frame (world for a plane). mu, e: (K,) friction and restitution.
    kind: (K,) int8 GROUND / WALL / BODY. group: (K,) int64, one id per (body, plane) and per
    unordered body pair; starts, ends: (G,) slices of the groups.
    """

    pb: np.ndarray
    rp: np.ndarray
    sb: np.ndarray
    rs: np.ndarray
    ns: np.ndarray
    mu: np.ndarray
    e: np.ndarray
    kind: np.ndarray
    group: np.ndarray
    starts: np.ndarray
    ends: np.ndarray

    @property
    def k(self) -> int:
        return int(self.pb.shape[0])


FIELDS = ("pb", "rp", "sb", "rs", "ns", "mu", "e", "kind", "group")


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
    for f in ("pb", "sb", "group"):
        cols[f] = cols[f].astype(np.int64)
    return Candidates(**cols, starts=starts, ends=ends)


def empty_candidates() -> Candidates:
    z3 = np.zeros((0, 3))
    zp = np.zeros((0, PLANES, 3))
    zi = np.zeros(0, dtype=np.int64)
    zf = np.zeros(0)
    return Candidates(zi, z3, zi, zp, zp, zf, zf, np.zeros(0, dtype=np.int8), zi, zi, zi)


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
    side = d @ np.array(
        [nm[1] * u[2] - nm[2] * u[1], nm[2] * u[0] - nm[0] * u[2], nm[0] * u[1] - nm[1] * u[0]]
    )
    return sorted({i1, i2, int(np.argmax(side)), int(np.argmin(side))})


def surface_candidates(
    pa_rest_b: np.ndarray, tree, surf_pos: np.ndarray, surf_normal: np.ndarray, spacing: float, grow: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For points of A given in B's rest frame (m, 3): (mask (m,), points (m', PLANES, 3) and
    normals (m', PLANES, 3) of the tangent planes, B's rest frame) of the points within `grow`
    of B's surface (or inside it, to a depth of 1.5 spacings plus `grow`).

    B's surface near a point is the tangent plane, among B's samples within SEARCH spacings plus
    `grow`, that gives the largest signed distance (see the module docstring). A radius search
    (not k nearest) keeps the choice free of the order in which equidistant samples come back,
    so mirror-symmetric contacts stay symmetric."""
    m = len(pa_rest_b)
    if m == 0 or tree is None:
        return np.zeros(m, dtype=bool), np.zeros((0, PLANES, 3)), np.zeros((0, PLANES, 3))
    from scipy.spatial import cKDTree

    pairs = tree.sparse_distance_matrix(cKDTree(pa_rest_b), SEARCH * spacing + grow, output_type="ndarray")
    if not len(pairs):
        return np.zeros(m, dtype=bool), np.zeros((0, PLANES, 3)), np.zeros((0, PLANES, 3))
    cols = pairs["i"].astype(np.int64)  # B sample
    rows = pairs["j"].astype(np.int64)  # A point
    dv = pa_rest_b[rows] - surf_pos[cols]
    dn = np.einsum("ij,ij->i", dv, surf_normal[cols])
    # per row: the largest dn, then the largest among normals > 30 degrees from those kept
    order = np.lexsort((cols, -dn, rows))
    rows, cols, dn = rows[order], cols[order], dn[order]
    first = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    best_rows = rows[first]
    keep = (dn[first] < grow) & (dn[first] > -(1.5 * spacing + grow))
    if not keep.any():
        return np.zeros(m, dtype=bool), np.zeros((0, PLANES, 3)), np.zeros((0, PLANES, 3))
    slot = np.full(m, -1, dtype=np.int64)  # row -> kept candidate index
    slot[best_rows[keep]] = np.arange(int(keep.sum()))
    kept = slot[rows] >= 0
    rows, cols, dn = rows[kept], cols[kept], dn[kept]
    nrm = surf_normal[cols]
    k = int(keep.sum())
    planes = np.zeros((k, PLANES), dtype=np.int64)  # pair index of each plane
    start = np.flatnonzero(np.r_[True, rows[1:] != rows[:-1]])
    planes[:, 0] = start
    free = np.ones(len(rows), dtype=bool)
    for q in range(1, PLANES):
        prev = planes[slot[rows], q - 1]
        free &= np.einsum("ij,ij->i", nrm, nrm[prev]) < PLANE_COS
        idx = np.flatnonzero(free)
        sel_rows, at = np.unique(rows[idx], return_index=True)
        planes[:, q] = planes[:, q - 1]  # none left: repeat the last plane
        planes[slot[sel_rows], q] = idx[at]
    mask = np.zeros(m, dtype=bool)
    mask[rows[start]] = True
    p_rows = pa_rest_b[rows[start]]
    n_pl = nrm[planes]  # (k, PLANES, 3)
    point = p_rows[:, None, :] - dn[planes][..., None] * n_pl  # projections onto each plane
    return mask, point, n_pl
