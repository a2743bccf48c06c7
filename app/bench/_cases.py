"""Benchmark scenes built from numpy particle boxes (no meshes), and one runner for them.

A case is a list of boxes (object name, lo, hi, material, E, nu, rho, velocity, ...) plus
SimConfig values. Particles sit on a regular lattice at the given spacing (the cases use dx/2,
two per cell along each axis), so the particle count follows the grid. `build` makes the solver
once per layout through engine.simulation.make_simulation; `run` restores its initial state
(positions and velocities may be replaced), runs engine.rollout.rollout with a controller, and
measures kinetic and gravitational energy every frame.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.materials import MATERIAL_ID, derived_defaults
from engine.scene import ObjectSpec, Scene, SimConfig


@dataclass(frozen=True)
class Box:
    """An axis-aligned block of particles: one object with one part (or two along x when
    `split_x` is set, for pinning one end)."""

    name: str
    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    material: str = "elastic"
    E: float = 1e5
    nu: float = 0.3
    rho: float = 1000.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)
    friction: float = 0.5
    friction_angle: float = 30.0
    viscosity: float | None = None
    #: "box", or "ball": the sphere inscribed in the box (centre (lo + hi) / 2, radius the
    #: smallest half side); its particles share its exact volume
    shape: str = "box"
    #: remove this block's particles that lie inside any later block's shape (a pool with the
    #: floating or sinking body's room cut out); each kept particle keeps its lattice volume
    carve: bool = False
    #: drop the particles below this corner (after the shape; volumes unchanged): a quarter of a
    #: ball against two symmetry walls
    cut_below: tuple[float, float, float] | None = None


def lattice(lo, hi, spacing: float) -> np.ndarray:
    """(M, 3) float32 cell-centred lattice points filling the box [lo, hi] with this spacing."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    n = np.maximum(np.round((hi - lo) / spacing).astype(int), 1)
    axes = [lo[d] + (np.arange(n[d]) + 0.5) * (hi[d] - lo[d]) / n[d] for d in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return g.astype(np.float32)


def inside(b: Box, x: np.ndarray) -> np.ndarray:
    """(M,) bool: the points x (M, 3) inside block b's shape (box or inscribed ball)."""
    lo = np.asarray(b.lo, dtype=np.float64)
    hi = np.asarray(b.hi, dtype=np.float64)
    if b.shape == "ball":
        r = 0.5 * float(np.min(hi - lo))
        return np.linalg.norm(x - 0.5 * (lo + hi), axis=1) < r
    return np.all((x >= lo) & (x <= hi), axis=1)


def build_particles(boxes: list[Box], spacing: float) -> tuple[ParticleSet, Fields]:
    """Particles and fields of the boxes, each particle's volume spacing^3 (scaled per box to
    the box's exact volume)."""
    xs, vols, objs, mats, Es, nus, rhos, fang, visc, ys, hard = [], [], [], [], [], [], [], [], [], [], []
    for i, b in enumerate(boxes):
        x = lattice(b.lo, b.hi, spacing)
        vol = float(np.prod(np.asarray(b.hi) - np.asarray(b.lo))) / len(x)
        if b.shape == "ball":
            x = x[inside(b, x)]
            r = 0.5 * float(np.min(np.asarray(b.hi) - np.asarray(b.lo)))
            vol = 4.0 / 3.0 * np.pi * r**3 / max(len(x), 1)
        if b.carve:
            cut = np.zeros(len(x), bool)
            for other in boxes[i + 1 :]:
                cut |= inside(other, x)
            x = x[~cut]
        if b.cut_below is not None:
            x = x[np.all(x >= np.asarray(b.cut_below, dtype=np.float32), axis=1)]
        n = len(x)
        xs.append(x)
        vols.append(np.full(n, vol, np.float32))
        objs.append(np.full(n, i, np.int32))
        mats.append(np.full(n, MATERIAL_ID[b.material], np.int8))
        Es.append(np.full(n, b.E, np.float32))
        nus.append(np.full(n, b.nu, np.float32))
        rhos.append(np.full(n, b.rho, np.float32))
        d = derived_defaults(b.material, b.E, b.nu, b.rho)
        fang.append(np.full(n, b.friction_angle, np.float32))
        visc.append(np.full(n, d["viscosity"] if b.viscosity is None else b.viscosity, np.float32))
        ys.append(np.full(n, d["yield_stress"], np.float32))
        hard.append(np.full(n, d["hardening"], np.float32))
    x = np.concatenate(xs)
    obj = np.concatenate(objs)
    n = len(x)
    ps = ParticleSet(
        x=x,
        volume=np.concatenate(vols),
        object=obj,
        object_names=[b.name for b in boxes],
        part=obj.copy(),
        part_names=[f"{b.name}/body" for b in boxes],
        surface=np.zeros(n, bool),
        normal=np.zeros((n, 3), np.float32),
        spacing=float(spacing),
    )
    fields = Fields(
        material=np.concatenate(mats),
        E=np.concatenate(Es),
        nu=np.concatenate(nus),
        rho=np.concatenate(rhos),
        yield_stress=np.concatenate(ys),
        friction_angle=np.concatenate(fang),
        viscosity=np.concatenate(visc),
        hardening=np.concatenate(hard),
    )
    return ps, fields


def build_scene(boxes: list[Box], sim: SimConfig) -> Scene:
    objs = tuple(
        ObjectSpec(name=b.name, mesh=Path(f"{b.name}.box"), velocity=b.velocity, friction=b.friction)
        for b in boxes
    )
    return Scene(path=Path("bench.yaml"), objects=objs, sim=sim)


@dataclass
class Built:
    """A solver built once for a particle layout, reusable for many runs: each run restores
    `state0` (optionally changed) and brings its own controller. Kernels compile once per
    layout (the solver bakes grid, domain and particle count into them)."""

    sim: Any
    particles: ParticleSet
    fields: Fields
    scene: Scene
    state0: dict
    build_s: float
    compile_s: float

    def close(self) -> None:
        close = getattr(self.sim, "close", None)
        if close is not None:
            close()


@dataclass
class CaseResult:
    """One run. positions (F, N, 3) float32 m; times (F,) s; kinetic, potential (F,) J (potential
    -sum m g.x with the run's gravity); work (F,) J of the extra accelerations since t = 0."""

    times: np.ndarray
    positions: np.ndarray
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray
    mass: np.ndarray
    wall_s: float
    steps: int
    dt_min: float
    dt_max: float
    scale_min: float
    diverged: dict | None
    finite: bool
    domain: tuple[np.ndarray, np.ndarray]
    particles: int
    detail: dict | None = None  #: what the case measured (period, distance, ...)


def build(boxes: list[Box], sim_cfg: SimConfig, spacing: float, materials_used=None) -> Built:
    """Particles, fields and scene of the boxes, and the solver (make_simulation)."""
    from engine.simulation import make_simulation

    ps, fields = build_particles(boxes, spacing)
    scene = build_scene(boxes, sim_cfg)
    t0 = time.perf_counter()
    sim = make_simulation(ps, fields, scene, materials_used=materials_used, arch=sim_cfg.arch)
    build_s = time.perf_counter() - t0
    return Built(sim, ps, fields, scene, sim.get_state(), build_s, float(getattr(sim, "compile_s", build_s)))


def domain_of(sim: Any, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    dom = getattr(sim, "domain", None)
    if dom is None:
        d = (getattr(sim, "built", {}) or {}).get("domain")
        dom = (d[0], d[1]) if d else (pos.min(axis=(0, 1)), pos.max(axis=(0, 1)))
    return np.asarray(dom[0], dtype=np.float64), np.asarray(dom[1], dtype=np.float64)


def run(
    b: Built,
    duration: float,
    fps: float,
    controller=None,
    x0: np.ndarray | None = None,
    v0: np.ndarray | None = None,
    cfl: float | None = None,
    gravity=None,
    accel: np.ndarray | None = None,
    fields: Fields | None = None,
    F0: np.ndarray | None = None,
) -> CaseResult:
    """Run the built solver from its initial state (positions x0 / velocities v0 replaced when
    given) for `duration` s, frames at `fps`.

    controller: a Controller (default: StaticController of the scene, i.e. the wave-speed bound
    with scene.sim.c_max). cfl: CFL number of this run (the solver's `cfl`, restored after).
    gravity: for the energy (default the scene's). accel: (N, 3) constant extra acceleration of
    the controller, for the work bookkeeping. F0: (N, 3, 3) initial deformation gradients (a
    liquid started at its hydrostatic compression).
    """
    from engine.control import StaticController
    from engine.rollout import rollout

    sim = b.sim
    st = {k: (v.copy() if isinstance(v, np.ndarray) else v) for k, v in b.state0.items()}
    if x0 is not None:
        st["x"] = np.ascontiguousarray(x0, dtype=np.float32)
    if v0 is not None:
        st["v"] = np.ascontiguousarray(v0, dtype=np.float32)
    if F0 is not None:
        st["F"] = np.ascontiguousarray(F0, dtype=np.float32)
    sim.set_state(st)
    f = fields if fields is not None else b.fields
    ctrl = controller if controller is not None else StaticController(b.particles, f, b.scene)
    old_cfl = getattr(sim, "cfl", None)
    if cfl is not None and old_cfl is None and abs(cfl - b.scene.sim.cfl) > 1e-12:
        raise RuntimeError(f"{type(sim).__name__} has no CFL number to sweep")
    if cfl is not None and old_cfl is not None:
        sim.cfl = float(cfl)
    mass = f.rho.astype(np.float64) * b.particles.volume.astype(np.float64)
    g = np.asarray(b.scene.sim.gravity if gravity is None else gravity, dtype=np.float64)
    ke: list[float] = []
    pe: list[float] = []

    def energies(s) -> None:
        v = s.velocities().astype(np.float64)
        x = s.positions().astype(np.float64)
        ke.append(0.5 * float(np.sum(mass * np.sum(v * v, axis=1))))
        pe.append(-float(np.sum(mass * (x @ g))))

    energies(sim)
    try:
        res = rollout(sim, ctrl, duration, fps, on_frame=lambda fr, t, s: energies(s))
    finally:
        if cfl is not None and old_cfl is not None:
            sim.cfl = old_cfl
    pos = res.positions
    k = len(res.times)
    work = np.zeros(k)
    if accel is not None:
        a = np.asarray(accel, dtype=np.float64)
        xs = st["x"].astype(np.float64)
        for i in range(k):
            work[i] = float(np.sum(mass[:, None] * a * (pos[i].astype(np.float64) - xs)))
    stt = res.stats
    return CaseResult(
        times=np.asarray(res.times),
        positions=pos,
        kinetic=np.asarray(ke[:k]),
        potential=np.asarray(pe[:k]),
        work=work,
        mass=mass,
        wall_s=float(stt.get("wall_s", 0.0)),
        steps=int(stt.get("steps", 0)),
        dt_min=float(stt.get("dt_min", 0.0)),
        dt_max=float(stt.get("dt_max", 0.0)),
        scale_min=float(stt.get("scale_min", 1.0)),
        diverged=res.diverged,
        finite=bool(sim.finite()) and bool(np.all(np.isfinite(pos))),
        domain=domain_of(sim, pos),
        particles=b.particles.n,
    )


def with_c_max(scene: Scene, c_max: float | None) -> Scene:
    """The scene with another wave-speed bound (for a StaticController)."""
    return replace(scene, sim=replace(scene.sim, c_max=c_max))


def bench_arch() -> str:
    """Taichi backend of the benchmarks: $PHYSCHOREO_BENCH_ARCH (set by `bench --arch`), default cpu."""
    import os

    return os.environ.get("PHYSCHOREO_BENCH_ARCH", "cpu")


def sim_config(**kw) -> SimConfig:
    """SimConfig for benchmarks: the bench backend, no particle-count limit; keywords override."""
    base = SimConfig(arch=bench_arch(), max_particles=10_000_000)
    return replace(base, **kw)
