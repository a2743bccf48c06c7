"""Objects to simulation particles: even surface samples plus volumetric completion.

Surface-to-interior propagation (paper Sec. 3.3): each object is sampled evenly on its surface
(every sample knows its part and outward normal); the inside is filled with a lattice at the
particle spacing, found by an inside test on each part: embree ray parity along the lattice's
columns for closed parts, libigl's fast winding number (Barill et al. 2018; robust to holes, open
tops, self-intersections and triangle soups) for the others; each interior particle inherits the
part of its nearest surface particles (k-nearest-neighbour vote), so properties carry from the
boundary into the volume. Parts with no inside (a sheet, a flat mesh) keep their surface samples.

The spacing: `sim.spacing` when given; with `sim.grid` given, the fitted box's longest side over
grid cells over particles_per_cell; otherwise from the objects' sizes (spacing_for_objects).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from . import domain as _domain
from .fields import ParticleSet
from .meshes import ObjectMesh
from .scene import Scene
from .yamlio import InputError, Problem

#: Warn when a part gets fewer particles than this.
MIN_PART_PARTICLES = 50
#: Voting neighbours for the interior label inheritance.
KNN = 4
#: Spacing from the objects: cells along the smallest object's longest side (MPM scenes)...
CELLS_PER_OBJECT = 8
#: ... and particles along it for scenes of rigid objects only (the XPBD solver needs samples
#: for contacts; mass and inertia come from the mesh volume the particles share).
RIGID_PARTICLES_PER_OBJECT = 10
#: Spacing from the objects: the most particles it aims for (coarser spacing above it).
AUTO_PARTICLES = 100_000
#: Inside queries per fast-winding-number call (progress and cancel are checked between calls).
#: libigl holds Python's lock during a call, so this also bounds how long a viewer thread waits:
#: 50k points keep pauses near 0.2 s here for ~10% more fill time than 250k.
FWN_CHUNK = 50_000
#: A fill that runs longer than this many seconds shows a progress bar (stderr).
PROGRESS_DELAY_S = 2.0

#: progress(fraction_done in [0, 1], what) -> False to cancel (anything else goes on).
Progress = Callable[[float, str], Any]

grid_spacing = _domain.grid_spacing


class FillCancelled(Exception):
    """The fill's progress callback asked to stop."""


def scene_domain(scene: Scene, meshes: list[ObjectMesh], timeline: Any = None) -> np.ndarray:
    """(2, 3) box the fill starts from: `sim.domain`, or engine.domain.scene_domain around the
    meshes' bounds swept by the objects' motion (timeline: an optional timeline.schema.Timeline)."""
    return _domain.scene_domain(scene, np.array([m.bounds for m in meshes]), timeline)


# ----------------------------------------------------------------------------- inside tests


def _fwn(mesh, points: np.ndarray) -> np.ndarray:
    import igl

    v = np.ascontiguousarray(mesh.vertices, dtype=np.float64)
    f = np.ascontiguousarray(mesh.faces, dtype=np.int64)
    q = np.ascontiguousarray(points, dtype=np.float64)
    return np.asarray(igl.fast_winding_number(v, f, q), dtype=np.float64)


def winding_number(mesh, points: np.ndarray, tick: Callable[[int], None] | None = None) -> np.ndarray:
    """Generalized winding number of `points` w.r.t. a triangle mesh (libigl's fast winding
    number): about 1 inside, 0 outside, in between near holes; (M,) float64. tick(n) is called
    after each chunk of n points."""
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) <= FWN_CHUNK:
        out = _fwn(mesh, points) if len(points) else np.zeros(0)
        if tick is not None:
            tick(len(points))
        return out
    out = np.empty(len(points))
    for s in range(0, len(points), FWN_CHUNK):
        out[s : s + FWN_CHUNK] = _fwn(mesh, points[s : s + FWN_CHUNK])
        if tick is not None:
            tick(len(out[s : s + FWN_CHUNK]))
    return out


def is_closed(mesh) -> bool:
    """Watertight, consistently wound, with positive volume: ray parity decides inside."""
    try:
        return bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)
    except Exception:
        return False


def _column_parity(mesh, lattice_axes: list[np.ndarray], sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Embree ray parity on lattice columns: one ray per (x, y) column upward from below the mesh;
    a lattice point is inside when an odd number of hits lie below it. Returns (inside, unsure):
    unsure marks points of columns with an odd number of hits (a ray grazed an edge)."""
    ax, ay, az = lattice_axes
    ny, nz = len(ay), len(az)
    idx = np.flatnonzero(sel)
    ix, rem = np.divmod(idx, ny * nz)
    iy, iz = np.divmod(rem, nz)
    cols, inv = np.unique(ix * ny + iy, return_inverse=True)
    cx, cy = np.divmod(cols, ny)
    ext = float(np.max(mesh.extents))
    # a tiny offset, different in x and y, keeps the rays off edges the lattice lines up with
    jit = np.array([1.37e-7, 0.91e-7]) * max(ext, 1e-9)
    z0 = float(mesh.bounds[0, 2]) - 0.01 * max(ext, 1e-9)
    origins = np.stack([ax[cx] + jit[0], ay[cy] + jit[1], np.full(len(cols), z0)], axis=1)
    dirs = np.tile([0.0, 0.0, 1.0], (len(cols), 1))
    locs, ray_idx, _ = mesh.ray.intersects_location(origins, dirs, multiple_hits=True)
    order = np.lexsort((locs[:, 2], ray_idx)) if len(ray_idx) else np.zeros(0, int)
    ray_idx, hz = ray_idx[order], locs[order, 2] if len(order) else np.zeros(0)
    counts = np.bincount(ray_idx, minlength=len(cols)) if len(ray_idx) else np.zeros(len(cols), int)
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    pz = az[iz]
    unsure = (counts[inv] % 2) == 1
    # hits of all columns in one sorted key (column, z): searchsorted counts those below each point
    zmin = min(float(hz.min()) if len(hz) else z0, float(pz.min()), z0)
    span = max(float(hz.max()) if len(hz) else z0, float(pz.max())) - zmin + 1.0
    key_h = ray_idx * span + (hz - zmin)
    key_p = inv * span + (pz - zmin)
    below = np.searchsorted(key_h, key_p) - starts[inv]
    return (below % 2) == 1, unsure


def _inside_part(
    mesh, lattice: np.ndarray, axes: list[np.ndarray], sel: np.ndarray, tick
) -> tuple[np.ndarray, str]:
    """Inside test of the lattice points `sel` (bool mask over lattice) for one part; returns
    (mask over sel's points, kind) with kind closed | open (fast winding number)."""
    pts = lattice[sel]
    if is_closed(mesh):
        try:
            inside, unsure = _column_parity(mesh, axes, sel)
        except Exception:  # no ray engine: winding number for all
            inside, unsure = np.zeros(len(pts), bool), np.ones(len(pts), bool)
        if unsure.any():
            inside[unsure] = winding_number(mesh, pts[unsure]) > 0.5
        tick(len(pts))
        return inside, "closed"
    m = mesh
    if not mesh.is_winding_consistent:
        import trimesh

        m = mesh.copy()
        try:
            trimesh.repair.fix_winding(m)
        except Exception:
            m = mesh
    w = winding_number(m, pts, tick)
    return np.abs(w) > 0.5, "open"


# ----------------------------------------------------------------------------- spacing


def _all_rigid(scene: Scene) -> bool:
    """Every part of every object is explicitly rigid (the XPBD solver runs the scene)."""
    objs = scene.objects
    return bool(objs) and all(o.parts and all(p.material == "rigid" for p in o.parts) for o in objs)


def estimate_count(meshes: list[ObjectMesh], h: float) -> float:
    """Rough particle count at spacing h: each object's box volume over h^3 plus its area over h^2
    (an upper bound for solids, right for sheets)."""
    n = 0.0
    for om in meshes:
        ext = np.maximum(om.bounds[1] - om.bounds[0], h)
        n += float(np.prod(ext)) / h**3 + float(sum(p.area for p in om.parts)) / h**2
    return n


def spacing_for_objects(scene: Scene, meshes: list[ObjectMesh], box: np.ndarray) -> tuple[float, str]:
    """Particle spacing from the objects: the smallest object's longest side over
    CELLS_PER_OBJECT * particles_per_cell (RIGID_PARTICLES_PER_OBJECT for rigid-only scenes),
    made coarser when the scene would fill more than min(AUTO_PARTICLES, sim.max_particles) or its
    grid on `box` would be too large. Returns (h, why) with why '' or a note for the warnings."""
    sides = [float(np.max(om.bounds[1] - om.bounds[0])) for om in meshes]
    smallest = max(min(sides), 1e-6)
    if _all_rigid(scene):
        h = smallest / RIGID_PARTICLES_PER_OBJECT
    else:
        h = smallest / (CELLS_PER_OBJECT * scene.sim.particles_per_cell)
    why = ""
    budget = min(AUTO_PARTICLES, int(scene.sim.max_particles))
    for _ in range(60):
        n = estimate_count(meshes, h)
        if n <= budget:
            break
        h *= min(2.0, max(1.02, (n / budget) ** (1.0 / 3.0)))
        why = f"coarser spacing to stay near {budget} particles"
    if not _all_rigid(scene):
        h_grid = _domain.min_cell_size(box) / scene.sim.particles_per_cell
        if h_grid > h:
            h = h_grid
            why = "coarser spacing to keep the grid within bounds (a large domain)"
    return float(h), why


def fill_spacing(scene: Scene, meshes: list[ObjectMesh], box: np.ndarray) -> tuple[float, str]:
    """The fill's spacing h and a note: sim.spacing; else from the objects (sim.fit_spacing); else
    the box's longest side over sim.grid over particles_per_cell."""
    if scene.sim.spacing:
        return float(scene.sim.spacing), ""
    if scene.sim.fit_spacing:
        return spacing_for_objects(scene, meshes, box)
    return grid_spacing(box, scene.sim.grid) / scene.sim.particles_per_cell, ""


# ----------------------------------------------------------------------------- filling


def _surface_samples(mesh, h: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    import trimesh

    area = float(mesh.area)
    count = max(8, int(np.ceil(area / (h * h))))
    pts, fidx = trimesh.sample.sample_surface_even(mesh, count, radius=0.8 * h, seed=rng)
    if len(pts) < min(8, count):  # tiny or degenerate: plain area-weighted samples
        pts, fidx = trimesh.sample.sample_surface(mesh, max(8, count), seed=rng)
    normals = np.asarray(mesh.face_normals)[fidx]
    return np.asarray(pts, dtype=np.float64), np.asarray(normals, dtype=np.float64)


class _Ticker:
    """Progress over a known amount of work; raises FillCancelled when the callback says stop."""

    def __init__(self, total: float, progress: Progress | None | bool, label: str = "fill"):
        self.total = max(float(total), 1.0)
        self.done = 0.0
        self.cb = progress if callable(progress) else None
        self.bar = None
        self.t0 = time.perf_counter()
        self.use_bar = progress is None
        self.label = label

    def __call__(self, n: float, what: str = "") -> None:
        self.done = min(self.total, self.done + float(n))
        frac = self.done / self.total
        if self.cb is not None and self.cb(frac, what or self.label) is False:
            raise FillCancelled("the fill was cancelled")
        if self.use_bar and self.bar is None and time.perf_counter() - self.t0 > PROGRESS_DELAY_S:
            try:
                from tqdm import tqdm

                self.bar = tqdm(
                    total=100,
                    desc="fill",
                    file=sys.stderr,
                    leave=False,
                    dynamic_ncols=True,
                    bar_format="{desc}: {percentage:3.0f}%|{bar}| {elapsed}<{remaining}",
                )
            except ImportError:  # pragma: no cover
                self.use_bar = False
        if self.bar is not None:
            self.bar.n = int(100 * frac)
            self.bar.set_description(f"fill {what}"[:40])
            self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _lattice(lo: np.ndarray, hi: np.ndarray, h: float) -> tuple[list[np.ndarray], np.ndarray]:
    counts = np.maximum(1, np.floor((hi - lo) / h).astype(int))
    start = lo + 0.5 * ((hi - lo) - (counts - 1) * h)  # lattice centred in the bounding box
    axes = [start[i] + h * np.arange(counts[i]) for i in range(3)]
    lattice = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return axes, lattice


def fill_object(
    om: ObjectMesh,
    h: float,
    rng: np.random.Generator,
    progress: Progress | None | bool | _Ticker = False,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Particles of one object: (x, normal, part_local, surface, volume, warnings).

    progress: a callback (fraction, what) -> False to cancel, None for a progress bar after
    PROGRESS_DELAY_S, False for none."""
    from scipy.spatial import cKDTree

    warnings: list[str] = []
    lo, hi = om.bounds
    axes, lattice = _lattice(lo, hi, h)
    sels = []
    for m in om.parts:
        pb = m.bounds
        sels.append(np.all((lattice >= pb[0] - 1e-9) & (lattice <= pb[1] + 1e-9), axis=1))
    tick = (
        progress
        if isinstance(progress, _Ticker)
        else _Ticker(sum(int(s.sum()) for s in sels) + len(om.parts), progress)
    )
    try:
        sx, sn, sp = [], [], []
        for k, m in enumerate(om.parts):
            pts, nrm = _surface_samples(m, h, rng)
            sx.append(pts)
            sn.append(nrm)
            sp.append(np.full(len(pts), k, dtype=np.int32))
            tick(1, f"{om.name}/{om.part_names[k]} surface")
        surf_x = np.concatenate(sx)
        surf_n = np.concatenate(sn)
        surf_p = np.concatenate(sp)

        inside = np.zeros(len(lattice), dtype=bool)
        open_parts, flat_parts = [], []
        for name, m, sel0 in zip(om.part_names, om.parts, sels, strict=True):
            sel = sel0 & ~inside
            if not sel.any():
                tick(int(sel0.sum()), f"{om.name}/{name}")
                continue
            mask, kind = _inside_part(m, lattice, axes, sel, lambda n, _w=f"{om.name}/{name}": tick(n, _w))
            tick(int(sel0.sum()) - int(sel.sum()), f"{om.name}/{name}")
            if kind == "open":
                open_parts.append(name)
            idx = np.flatnonzero(sel)
            inside[idx[mask]] = True
            if not mask.any() and not is_closed(m):
                flat_parts.append(name)
    finally:
        if not isinstance(progress, _Ticker):
            tick.close()
    solid_open = [p for p in open_parts if p not in flat_parts]
    if solid_open:
        warnings.append(
            f"{om.name}: part(s) {', '.join(solid_open)} are not closed (holes, open tops or a "
            "triangle soup); their inside was taken from the fast winding number"
        )
    if flat_parts:
        warnings.append(
            f"{om.name}: part(s) {', '.join(flat_parts)} enclose no volume (flat or a sheet); "
            "simulated as surface particles only"
        )
    lattice_inside = lattice[inside]
    n_lattice = len(lattice_inside)
    tree = cKDTree(surf_x)
    if n_lattice:  # lattice points closer than h/2 to a surface sample are left out
        d, _ = tree.query(lattice_inside, k=1, distance_upper_bound=0.5 * h, workers=-1)
        interior = lattice_inside[d > 0.5 * h]
    else:
        interior = np.zeros((0, 3))
    if len(interior) and len(om.parts) == 1:
        int_p = np.zeros(len(interior), dtype=np.int32)
    elif len(interior):
        k = min(KNN, len(surf_x))
        _, nn = tree.query(interior, k=k, workers=-1)
        nn = nn.reshape(len(interior), k)
        votes = surf_p[nn]
        n_parts = len(om.parts)
        # majority of the k nearest surface samples, ties to the nearest
        tally = np.zeros((len(interior), n_parts), dtype=np.int32)
        for j in range(k):
            np.add.at(tally, (np.arange(len(interior)), votes[:, j]), 1)
        best = tally.argmax(axis=1)
        nearest = votes[:, 0]
        rows = np.arange(len(interior))
        int_p = np.where(tally[rows, nearest] >= tally[rows, best], nearest, best).astype(np.int32)
    else:
        int_p = np.zeros(0, dtype=np.int32)

    x = np.concatenate([surf_x, interior])
    normal = np.concatenate([surf_n, np.zeros_like(interior)])
    part = np.concatenate([surf_p, int_p])
    surface = np.concatenate([np.ones(len(surf_x), bool), np.zeros(len(interior), bool)])
    # Volume: the mesh volume when every part is closed, else the lattice estimate (a shell
    # of one spacing for sheets with no inside at all), spread evenly over the particles.
    closed = not open_parts and all(is_closed(m) for m in om.parts)
    if closed:
        vol_total = float(sum(abs(m.volume) for m in om.parts))
    else:
        vol_total = n_lattice * h**3 if n_lattice else float(sum(m.area for m in om.parts)) * h
    volume = np.full(len(x), vol_total / len(x))
    return x, normal, part, surface, volume, warnings


def fill_scene(
    scene: Scene,
    meshes: list[ObjectMesh],
    spacing: float | None = None,
    timeline: Any = None,
    progress: Progress | None | bool = None,
) -> ParticleSet:
    """Fill every object of a scene.

    spacing: overrides the scene's (fill_spacing). timeline: a timeline.schema.Timeline whose
    impulses and accelerations the fitted domain makes room for. progress: a callback
    (fraction_done, what) -> False to cancel (raises FillCancelled); None: a progress bar on
    stderr when the fill runs past PROGRESS_DELAY_S; False: silent.

    The returned ParticleSet's domain is the simulation box: `sim.domain`, else fitted around the
    particles (each object's +- spacing/2) and where they can go (engine.domain), which the
    solvers use."""
    box = scene_domain(scene, meshes, timeline)  # where the objects can go
    note = ""
    if spacing:
        h = float(spacing)
    elif scene.sim.fit_spacing and not scene.sim.spacing:
        h, note = fill_spacing(scene, meshes, box)
    else:  # sim.grid counts cells along the objects' padded box at rest, as without the sweep
        h, note = fill_spacing(scene, meshes, static_domain(scene, meshes))
    auto = not spacing and not scene.sim.spacing and scene.sim.fit_spacing
    for _attempt in range(4):
        ps = _fill(scene, meshes, h, box, progress)
        if not auto or ps.n <= scene.sim.max_particles:
            break
        h *= 1.03 * (ps.n / scene.sim.max_particles) ** (1.0 / 3.0)
        note = f"coarser spacing to stay within sim.max_particles = {scene.sim.max_particles}"
    if note:
        ps.warnings.append(f"particle spacing {h * 1000:.3g} mm: {note}")
    if scene.sim.domain is None and ps.n:
        pb = _domain.particle_bounds(ps.x, ps.object, len(meshes), h)
        swept = _domain.scene_domain(scene, pb, timeline)
        core = _domain.fit_domain(pb, bool(scene.sim.ground))
        dx = _domain.cell_size(swept, h, scene.sim, ps.x)
        limited = _domain.limit_domain(swept, core, dx)
        ps.domain = _domain.snap_to_cells(limited, core, dx)
        if not np.array_equal(limited, swept):
            ps.warnings.append(
                f"the fitted domain was cut to {_domain.MAX_AUTO_CELLS_SIDE} cells a side "
                f"({_domain.MAX_AUTO_CELLS} in all) at dx = {dx * 1000:.3g} mm: the objects' motion "
                "would reach further; set sim.domain, or a coarser sim.grid or sim.spacing"
            )
    return ps


def static_domain(scene: Scene, meshes: list[ObjectMesh]) -> np.ndarray:
    """(2, 3) `sim.domain`, or the box fitted around the objects where they are (no motion)."""
    if scene.sim.domain is not None:
        return np.array(scene.sim.domain, dtype=np.float64)
    return _domain.fit_domain(np.array([m.bounds for m in meshes]), bool(scene.sim.ground))


def _fill(scene: Scene, meshes: list[ObjectMesh], h: float, domain: np.ndarray, progress) -> ParticleSet:
    rng = np.random.default_rng(scene.sim.seed)
    xs, ns, objs, parts, surfs, vols = [], [], [], [], [], []
    part_names: list[str] = []
    warnings: list[str] = []
    grid_given = not scene.sim.fit_spacing and not scene.sim.spacing
    total = 0
    for om in meshes:
        for m in om.parts:
            total += int(np.prod(np.maximum(1, np.floor(m.extents / h)))) + 1
    tick = _Ticker(total, progress)
    try:
        for oi, om in enumerate(meshes):
            try:
                x, n, p, s, v, w = fill_object(om, h, rng, progress=tick)
            except FillCancelled:
                raise
            except (KeyboardInterrupt, SystemExit):
                raise
            except Exception as exc:  # a mesh the fill cannot use: one line naming it, exit 2
                spec = scene.object(om.name)
                mesh = spec.mesh.name if spec is not None else om.name
                msg = " ".join(str(exc).split())[:160]
                raise InputError(
                    [
                        Problem(
                            str(scene.path),
                            None,
                            f"objects[{oi}].mesh",
                            f"{mesh}: cannot fill the mesh with particles ({exc.__class__.__name__}: {msg})",
                        )
                    ]
                ) from None
            warnings += w
            inside = np.all((x >= domain[0]) & (x <= domain[1]), axis=1)
            if not inside.all():
                warnings.append(
                    f"{om.name}: {int((~inside).sum())} particles outside sim.domain were dropped"
                )
                x, n, p, s, v = x[inside], n[inside], p[inside], s[inside], v[inside]
            base = len(part_names)
            part_names += [f"{om.name}/{pn}" for pn in om.part_names]
            for k, pn in enumerate(om.part_names):
                cnt = int(np.sum(p == k))
                if cnt < MIN_PART_PARTICLES:
                    hint = "raise sim.grid" if grid_given else "set a smaller sim.spacing"
                    warnings.append(
                        f"{om.name}/{pn}: only {cnt} particles at spacing {h * 1000:.1f} mm; "
                        f"{hint} for more detail"
                    )
            xs.append(x)
            ns.append(n)
            objs.append(np.full(len(x), oi, dtype=np.int32))
            parts.append(p.astype(np.int32) + base)
            surfs.append(s)
            vols.append(v)
    finally:
        tick.close()
    return ParticleSet(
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
        domain=np.asarray(domain, dtype=np.float64),
    )
