"""Objects to simulation particles: even surface samples plus volumetric completion.

Surface-to-interior propagation (paper Sec. 3.3): each object is sampled evenly on its surface
(every sample knows its part and outward normal); the inside is filled with a lattice at the
particle spacing, found by an inside test on each part (ray-casting `contains` for watertight
parts; the generalized winding number, robust to holes and open tops, otherwise); each interior
particle inherits the part of its nearest surface particle (k-nearest-neighbour search), so
properties carry seamlessly from the boundary into the volume.
"""

from __future__ import annotations

import numpy as np

from .fields import ParticleSet
from .meshes import ObjectMesh
from .scene import Scene

#: Warn when a part gets fewer particles than this.
MIN_PART_PARTICLES = 50
#: Voting neighbours for the interior label inheritance.
KNN = 4


def scene_domain(scene: Scene, meshes: list[ObjectMesh]) -> np.ndarray:
    """(2, 3) simulation box: the scene's `sim.domain`, or one fitted around the objects.

    The fitted box pads the objects' bounds by 35% of their largest extent sideways and 25% above
    (room to fall, splash and spread), and starts at the ground (z = 0) when there is one.
    """
    if scene.sim.domain is not None:
        return np.array(scene.sim.domain, dtype=np.float64)
    b = np.array([m.bounds for m in meshes])
    lo, hi = b[:, 0].min(axis=0), b[:, 1].max(axis=0)
    size = float(np.max(hi - lo))
    pad = 0.35 * size
    lo = lo - pad
    hi = hi + pad
    hi[2] = b[:, 1, 2].max() + 0.25 * size
    if scene.sim.ground:
        lo[2] = min(0.0, float(b[:, 0, 2].min()))
    return np.stack([lo, hi])


def grid_spacing(domain: np.ndarray, grid: int) -> float:
    """Cell size dx: the longest side of the domain over `grid` cells."""
    return float(np.max(domain[1] - domain[0]) / grid)


def winding_number(mesh, points: np.ndarray, chunk: int = 2048) -> np.ndarray:
    """Generalized winding number of `points` w.r.t. a triangle mesh (Jacobson et al. 2013).

    About 1 inside, 0 outside, and in between near holes; (M,) float64.
    """
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    out = np.empty(len(points))
    for s in range(0, len(points), chunk):
        p = points[s : s + chunk, None, None, :]
        v = tri[None] - p  # (c, T, 3, 3)
        a, b, c = v[:, :, 0], v[:, :, 1], v[:, :, 2]
        la, lb, lc = (np.linalg.norm(x, axis=-1) for x in (a, b, c))
        det = np.einsum("ctk,ctk->ct", a, np.cross(b, c))
        den = (
            la * lb * lc
            + np.einsum("ctk,ctk->ct", a, b) * lc
            + np.einsum("ctk,ctk->ct", b, c) * la
            + np.einsum("ctk,ctk->ct", c, a) * lb
        )
        out[s : s + chunk] = np.arctan2(det, den).sum(axis=1) / (2.0 * np.pi)
    return out


def cap_holes(mesh):
    """A copy of `mesh` with every boundary loop closed by a fan around the loop's centroid."""
    import trimesh

    try:
        outline = mesh.outline()
    except Exception:
        return None
    verts = [np.asarray(mesh.vertices)]
    faces = [np.asarray(mesh.faces)]
    nv = len(mesh.vertices)
    for ent in outline.entities:
        loop = np.asarray(outline.vertices[ent.points])
        idx = mesh.kdtree.query(loop)[1] if hasattr(mesh, "kdtree") else None
        if idx is None or len(loop) < 3:
            continue
        if idx[0] == idx[-1]:
            idx = idx[:-1]
        c = loop.mean(axis=0)
        verts.append(c[None])
        ring = np.stack([idx, np.roll(idx, -1), np.full(len(idx), nv)], axis=1)
        faces.append(ring)
        nv += 1
    capped = trimesh.Trimesh(np.concatenate(verts), np.concatenate(faces), process=True)
    trimesh.repair.fix_normals(capped)
    return capped


def _inside(mesh, points: np.ndarray) -> tuple[np.ndarray, bool]:
    """Inside test; returns (mask, mesh_was_open).

    Closed meshes use ray-cast `contains`; open ones are capped (each hole closed by a fan)
    and then ray-cast, or, where capping does not give a closed surface, decided by the
    generalized winding number (evaluated on at most ~20k points, nearest-neighbour elsewhere).
    """
    if len(points) == 0:
        return np.zeros(0, dtype=bool), False
    if mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0:
        return np.asarray(mesh.contains(points), dtype=bool), False
    capped = cap_holes(mesh)
    if capped is not None and capped.is_watertight and capped.volume > 0:
        return np.asarray(capped.contains(points), dtype=bool), True
    budget = 20_000
    if len(points) <= budget:
        return winding_number(mesh, points) > 0.5, True
    from scipy.spatial import cKDTree

    sub = np.random.default_rng(0).choice(len(points), budget, replace=False)
    w = winding_number(mesh, points[sub]) > 0.5
    _, nn = cKDTree(points[sub]).query(points, k=1)
    return w[nn], True


def _surface_samples(mesh, h: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    area = float(mesh.area)
    count = max(8, int(np.ceil(area / (h * h))))
    pts, fidx = trimesh.sample.sample_surface_even(mesh, count, radius=0.8 * h, seed=rng)
    if len(pts) < min(8, count):  # tiny or degenerate: plain area-weighted samples
        pts, fidx = trimesh.sample.sample_surface(mesh, max(8, count), seed=rng)
    normals = np.asarray(mesh.face_normals)[fidx]
    return np.asarray(pts, dtype=np.float64), np.asarray(normals, dtype=np.float64)


def fill_object(
    om: ObjectMesh, h: float, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Particles of one object: (x, normal, part_local, surface, volume, warnings)."""
    from scipy.spatial import cKDTree

    warnings: list[str] = []
    sx, sn, sp = [], [], []
    for k, m in enumerate(om.parts):
        pts, nrm = _surface_samples(m, h, rng)
        sx.append(pts)
        sn.append(nrm)
        sp.append(np.full(len(pts), k, dtype=np.int32))
    surf_x = np.concatenate(sx)
    surf_n = np.concatenate(sn)
    surf_p = np.concatenate(sp)

    lo, hi = om.bounds
    counts = np.maximum(1, np.floor((hi - lo) / h).astype(int))
    start = lo + 0.5 * ((hi - lo) - (counts - 1) * h)  # lattice centred in the bounding box
    axes = [start[i] + h * np.arange(counts[i]) for i in range(3)]
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    inside = np.zeros(len(lattice), dtype=bool)
    open_parts = []
    for name, m in zip(om.part_names, om.parts, strict=True):
        pb = m.bounds
        sel = np.all((lattice >= pb[0] - 1e-9) & (lattice <= pb[1] + 1e-9), axis=1) & ~inside
        if not sel.any():
            continue
        mask, used_wn = _inside(m, lattice[sel])
        if used_wn:
            open_parts.append(name)
        idx = np.flatnonzero(sel)
        inside[idx[mask]] = True
    if open_parts:
        warnings.append(
            f"{om.name}: part(s) {', '.join(open_parts)} are not closed (holes or open tops); "
            "holes were capped for the fill"
        )
    lattice_inside = lattice[inside]
    n_lattice = len(lattice_inside)
    tree = cKDTree(surf_x)
    if n_lattice:
        d, _ = tree.query(lattice_inside, k=1)
        interior = lattice_inside[d > 0.5 * h]
    else:
        interior = np.zeros((0, 3))
    if len(interior):
        k = min(KNN, len(surf_x))
        _, nn = tree.query(interior, k=k)
        nn = nn.reshape(len(interior), k)
        votes = surf_p[nn]
        # majority of the k nearest surface samples, ties to the nearest
        int_p = np.array([np.bincount(v, minlength=len(om.parts)).argmax() if k > 1 else v[0] for v in votes])
        nearest = votes[:, 0]
        counts_best = np.array([np.sum(v == b) for v, b in zip(votes, int_p, strict=True)])
        counts_near = np.array([np.sum(v == b) for v, b in zip(votes, nearest, strict=True)])
        int_p = np.where(counts_near >= counts_best, nearest, int_p).astype(np.int32)
    else:
        int_p = np.zeros(0, dtype=np.int32)

    x = np.concatenate([surf_x, interior])
    normal = np.concatenate([surf_n, np.zeros_like(interior)])
    part = np.concatenate([surf_p, int_p])
    surface = np.concatenate([np.ones(len(surf_x), bool), np.zeros(len(interior), bool)])
    # Volume: the mesh volume when every part is closed, else the lattice estimate (a shell
    # of one spacing for sheets with no inside at all), spread evenly over the particles.
    closed = not open_parts and all(m.is_watertight for m in om.parts)
    if closed:
        vol_total = float(sum(abs(m.volume) for m in om.parts))
    else:
        vol_total = n_lattice * h**3 if n_lattice else float(sum(m.area for m in om.parts)) * h
    volume = np.full(len(x), vol_total / len(x))
    return x, normal, part, surface, volume, warnings


def fill_scene(scene: Scene, meshes: list[ObjectMesh], spacing: float | None = None) -> ParticleSet:
    """Fill every object of a scene. Spacing defaults to dx / particles_per_cell."""
    domain = scene_domain(scene, meshes)
    dx = grid_spacing(domain, scene.sim.grid)
    h = float(spacing) if spacing else dx / scene.sim.particles_per_cell
    rng = np.random.default_rng(scene.sim.seed)
    xs, ns, objs, parts, surfs, vols = [], [], [], [], [], []
    part_names: list[str] = []
    warnings: list[str] = []
    for oi, om in enumerate(meshes):
        x, n, p, s, v, w = fill_object(om, h, rng)
        warnings += w
        inside = np.all((x >= domain[0]) & (x <= domain[1]), axis=1)
        if not inside.all():
            warnings.append(f"{om.name}: {int((~inside).sum())} particles outside sim.domain were dropped")
            x, n, p, s, v = x[inside], n[inside], p[inside], s[inside], v[inside]
        base = len(part_names)
        part_names += [f"{om.name}/{pn}" for pn in om.part_names]
        for k, pn in enumerate(om.part_names):
            cnt = int(np.sum(p == k))
            if cnt < MIN_PART_PARTICLES:
                warnings.append(
                    f"{om.name}/{pn}: only {cnt} particles at spacing {h * 1000:.1f} mm; "
                    "raise sim.grid for more detail"
                )
        xs.append(x)
        ns.append(n)
        objs.append(np.full(len(x), oi, dtype=np.int32))
        parts.append(p.astype(np.int32) + base)
        surfs.append(s)
        vols.append(v)
    ps = ParticleSet(
        x=np.concatenate(xs).astype(np.float32),
        volume=np.concatenate(vols).astype(np.float32),
        object=np.concatenate(objs),
        object_names=[m.name for m in meshes],
        part=np.concatenate(parts),
        part_names=part_names,
        surface=np.concatenate(surfs),
        normal=np.concatenate(ns).astype(np.float32),
        spacing=h,
        warnings=warnings,
        domain=domain.astype(np.float64),
    )
    return ps
