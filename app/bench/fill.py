"""`physchoreo bench fill`: interior-fill time against triangles and particles.

The bench makes its own meshes (no downloads): a closed sphere, the same sphere with a cap cut
off (open), an open sphere whose triangles are shuffled, partly flipped and overlaid with a
rotated copy (a self-intersecting soup), and a cluster of small closed spheres in one part
(multi-body). Each is filled through engine.particles.fill_object, the code `simulate` runs.

Two sweeps: triangles (each kind at a fixed particle target) and particles (the open mesh at
GOAL_TRIANGLES triangles, particle targets up to twice GOAL_PARTICLES). The goal: the open
GOAL_TRIANGLES mesh filled to GOAL_PARTICLES in at most GOAL_S seconds, and fill time growing
about linearly in particles (the log-log slope is reported).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

GOAL_TRIANGLES = 100_000
GOAL_PARTICLES = 50_000
GOAL_S = 3.0
KINDS = ("closed", "open", "soup", "multibody")


def _sphere(triangles: float, radius: float = 0.1):
    """A UV sphere with about `triangles` triangles."""
    import trimesh

    count = max(8, int(round(np.sqrt(triangles / 4.0))))  # a UV sphere has about 4 count^2
    return trimesh.creation.uv_sphere(radius=radius, count=[count, count])


def make_mesh(kind: str, triangles: int, seed: int = 0):
    """One benchmark mesh of about `triangles` triangles (within a few per cent), centred near the
    origin (a 0.2 m ball)."""
    m = _make_mesh(kind, triangles, seed)
    if abs(len(m.faces) / triangles - 1.0) > 0.03:  # one correction of the size
        m = _make_mesh(kind, triangles * triangles / len(m.faces), seed)
    return m


def _make_mesh(kind: str, triangles: float, seed: int = 0):
    import trimesh

    rng = np.random.default_rng(seed)
    if kind == "closed":
        return _sphere(triangles)
    if kind == "open":
        s = _sphere(triangles)
        keep = s.triangles_center[:, 2] < 0.08  # a cap cut off: a hole at the top
        return trimesh.Trimesh(s.vertices, s.faces[keep], process=False)
    if kind == "soup":
        half = _sphere(triangles / 2)
        keep = half.triangles_center[:, 2] < 0.085
        tri = half.triangles[keep]
        rot = trimesh.transformations.rotation_matrix(0.4, [1, 1, 0])[:3, :3]
        tri = np.concatenate([tri, (tri.reshape(-1, 3) @ rot.T * 0.97).reshape(-1, 3, 3)])
        flip = rng.random(len(tri)) < 0.2
        tri[flip] = tri[flip][:, ::-1]
        tri = tri[rng.permutation(len(tri))]
        return trimesh.Trimesh(**trimesh.triangles.to_kwargs(tri), process=False)
    if kind == "multibody":
        n_bodies = 8
        parts = []
        for i in range(n_bodies):
            b = _sphere(triangles / n_bodies, radius=0.04)
            ang = 2 * np.pi * i / n_bodies
            b.apply_translation([0.09 * np.cos(ang), 0.09 * np.sin(ang), 0.03 * (i % 2)])
            parts.append(b)
        return trimesh.util.concatenate(parts)
    raise ValueError(f"unknown kind {kind!r}; one of {', '.join(KINDS)}")


def _spacing_for(mesh, particles: int) -> float:
    """Spacing that fills about `particles` particles into the mesh's volume."""
    try:
        vol = abs(float(mesh.volume)) if mesh.is_watertight else 0.0
    except Exception:
        vol = 0.0
    if not vol > 0:
        vol = abs(float(mesh.convex_hull.volume))
    return float((vol / particles) ** (1.0 / 3.0))


def fill_once(kind: str, triangles: int, particles: int, repeat: int = 1) -> dict:
    """Fill one mesh; the best of `repeat` runs."""
    from engine.meshes import ObjectMesh
    from engine.particles import fill_object

    mesh = make_mesh(kind, triangles)
    h = _spacing_for(mesh, particles)
    best = None
    n = 0
    for _ in range(repeat):
        m = mesh.copy()  # cold caches each run (ray tree, adjacency)
        om = ObjectMesh(kind, ["body"], [m])
        t0 = time.perf_counter()
        x, *_rest = fill_object(om, h, np.random.default_rng(0), progress=False)
        dt = time.perf_counter() - t0
        n = len(x)
        best = dt if best is None else min(best, dt)
    return {
        "kind": kind,
        "triangles": int(len(mesh.faces)),
        "target_particles": int(particles),
        "particles": int(n),
        "spacing_mm": 1000 * h,
        "fill_s": float(best or 0.0),
    }


def _slope(rows: list[dict]) -> float | None:
    """Log-log slope of fill time against particles (1: linear)."""
    xs = np.log([r["particles"] for r in rows if r["particles"] > 0 and r["fill_s"] > 0])
    ys = np.log([r["fill_s"] for r in rows if r["particles"] > 0 and r["fill_s"] > 0])
    if len(xs) < 2:
        return None
    return float(np.polyfit(xs, ys, 1)[0])


def run_fill(quick: bool = False, log: Callable[[str], None] = print) -> dict:
    """Both sweeps; returns the report dict (rows_triangles, rows_particles, goal, slope)."""
    import logging

    logging.getLogger("trimesh").setLevel(logging.ERROR)
    if quick:
        tri_sweep, tri_particles = [500, 4000], 3000
        p_tri, p_sweep = 8000, [1500, 3000, 6000]
        goal_tri, goal_p = 8000, 3000
    else:
        tri_sweep, tri_particles = [1000, 10_000, 100_000], 20_000
        p_tri, p_sweep = GOAL_TRIANGLES, [12_500, 25_000, 50_000, 100_000]
        goal_tri, goal_p = GOAL_TRIANGLES, GOAL_PARTICLES
    repeat = 1 if quick else 2  # the best of two runs: the machine may be shared
    fill_once("closed", 500, 500)  # warm up imports and the libraries' first-call costs
    rows_t = []
    for kind in KINDS:
        for tri in tri_sweep:
            r = fill_once(kind, tri, tri_particles, repeat=repeat)
            log(f"  {kind:9s} {r['triangles']:8d} tri {r['particles']:8d} particles {r['fill_s']:7.3f} s")
            rows_t.append(r)
    rows_p = []
    for n in p_sweep:
        r = fill_once("open", p_tri, n, repeat=repeat)
        log(f"  open      {r['triangles']:8d} tri {r['particles']:8d} particles {r['fill_s']:7.3f} s")
        rows_p.append(r)
    goal_row = min(rows_p, key=lambda r: abs(r["target_particles"] - goal_p))
    if goal_row["target_particles"] != goal_p:
        goal_row = fill_once("open", goal_tri, goal_p, repeat=repeat)
    return {
        "bench": "fill",
        "quick": quick,
        "rows_triangles": rows_t,
        "rows_particles": rows_p,
        "goal": {
            "triangles": goal_row["triangles"],
            "particles": goal_row["particles"],
            "fill_s": goal_row["fill_s"],
            "limit_s": GOAL_S,
            "met": bool(goal_row["fill_s"] <= GOAL_S),
        },
        "slope_particles": _slope(rows_p),
    }


def table(report: dict) -> str:
    lines = [f"{'mesh':10s} {'triangles':>9s} {'particles':>9s} {'spacing_mm':>10s} {'fill_s':>7s}"]
    for r in report["rows_triangles"] + report["rows_particles"]:
        lines.append(
            f"{r['kind']:10s} {r['triangles']:9d} {r['particles']:9d} "
            f"{r['spacing_mm']:10.2f} {r['fill_s']:7.3f}"
        )
    g = report["goal"]
    slope = report.get("slope_particles")
    lines.append(
        f"goal: open {g['triangles']} triangles -> {g['particles']} particles in {g['fill_s']:.2f} s "
        f"(limit {g['limit_s']:.0f} s): {'met' if g['met'] else 'NOT met'}; "
        f"time ~ particles^{slope:.2f}"
        if slope is not None
        else ""
    )
    return "\n".join(lines)


def plot(report: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.2), dpi=110)
    for kind in KINDS:
        rows = [r for r in report["rows_triangles"] if r["kind"] == kind]
        if rows:
            a.loglog([r["triangles"] for r in rows], [r["fill_s"] for r in rows], "o-", label=kind)
    n_t = report["rows_triangles"][0]["target_particles"] if report["rows_triangles"] else 0
    a.set_xlabel("triangles")
    a.set_ylabel("fill time, s")
    a.set_title(f"fill time against triangles (~{n_t} particles)")
    a.legend()
    a.grid(True, which="both", alpha=0.3)
    rows = report["rows_particles"]
    xs = np.array([r["particles"] for r in rows], float)
    ys = np.array([r["fill_s"] for r in rows], float)
    b.loglog(xs, ys, "o-", label="open mesh")
    if len(xs):
        b.loglog(xs, ys[0] * xs / xs[0], "k:", label="linear")
    g = report["goal"]
    b.axhline(g["limit_s"], color="tab:red", ls="--", label=f"goal {g['limit_s']:.0f} s")
    b.set_xlabel("particles")
    b.set_ylabel("fill time, s")
    tri = rows[0]["triangles"] if rows else 0
    b.set_title(f"fill time against particles ({tri} triangles, open)")
    b.legend()
    b.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, format="png")
    plt.close(fig)
