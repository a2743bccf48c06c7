"""Benchmark scenes built from numpy particle boxes (no meshes), and one runner for them.

A case is a list of boxes (object name, lo, hi, material, E, nu, rho, velocity, ...) plus
SimConfig values. Particles sit on a regular lattice, `ppc` per cell along each axis, so the
particle count follows the grid. `run_case` builds the solver through
engine.simulation.make_simulation, runs engine.rollout.rollout with a controller, and measures
mechanical energy every frame.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.materials import MATERIAL_ID, RIGID, derived_defaults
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


def lattice(lo, hi, spacing: float) -> np.ndarray:
    """(M, 3) float32 cell-centred lattice points filling the box [lo, hi] with this spacing."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    n = np.maximum(np.round((hi - lo) / spacing).astype(int), 1)
    axes = [lo[d] + (np.arange(n[d]) + 0.5) * (hi[d] - lo[d]) / n[d] for d in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    return g.astype(np.float32)


def build_particles(boxes: list[Box], spacing: float) -> tuple[ParticleSet, Fields]:
    """Particles and fields of the boxes, each particle's volume spacing^3 (scaled per box to
    the box's exact volume)."""
    xs, vols, objs, mats, Es, nus, rhos, fang, visc, ys, hard = [], [], [], [], [], [], [], [], [], [], []
    for i, b in enumerate(boxes):
        x = lattice(b.lo, b.hi, spacing)
        vol = float(np.prod(np.asarray(b.hi) - np.asarray(b.lo))) / len(x)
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
class CaseResult:
    """What a benchmark run gives back. energy: (F,) kinetic + gravitational potential, J;
    work: (F,) work of the extra accelerations since t = 0, J (0 without them)."""

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray  # (F, N, 3) float32 (only when keep_velocities) else (0,)
    kinetic: np.ndarray
    potential: np.ndarray
    work: np.ndarray
    mass: np.ndarray
    wall_s: float
    compile_s: float
    steps: int
    dt_min: float
    dt_max: float
    scale_min: float
    diverged: dict | None
    finite: bool
    domain: tuple[np.ndarray, np.ndarray]
    particles: int
    extra: dict[str, Any] = field(default_factory=dict)


def run_case(
    boxes: list[Box],
    sim_cfg: SimConfig,
    spacing: float,
    controller_factory=None,
    materials_used=None,
    init_velocity=None,
    keep_velocities: bool = False,
    accel=None,
) -> CaseResult:
    """Build and run one case on the CPU backend (or the backend already started).

    controller_factory(particles, fields, scene) -> Controller (default StaticController).
    init_velocity: callable x (N,3) -> v (N,3) set on the state before the first step.
    accel: callable t -> (N,3) extra acceleration, for the work bookkeeping of the energy.
    """
    from engine.control import StaticController
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    ps, fields = build_particles(boxes, spacing)
    scene = build_scene(boxes, sim_cfg)
    t0 = time.perf_counter()
    sim = make_simulation(ps, fields, scene, materials_used=materials_used, arch=sim_cfg.arch)
    build_s = time.perf_counter() - t0
    if init_velocity is not None:
        st = sim.get_state()
        st["v"] = np.asarray(init_velocity(ps.x), dtype=np.float32)
        sim.set_state(st)
    ctrl = (controller_factory or StaticController)(ps, fields, scene)
    mass = (fields.rho.astype(np.float64) * ps.volume.astype(np.float64))
    g = np.asarray(sim_cfg.gravity, dtype=np.float64)
    ke, pe, vel = [], [], []
    x0 = ps.x.astype(np.float64)

    def energies(s) -> None:
        v = s.velocities().astype(np.float64)
        x = s.positions().astype(np.float64)
        ke.append(0.5 * float(np.sum(mass * np.sum(v * v, axis=1))))
        pe.append(-float(np.sum(mass * (x @ g))))
        if keep_velocities:
            vel.append(v.astype(np.float32))

    energies(sim)
    res = rollout(sim, ctrl, sim_cfg.duration, sim_cfg.fps, on_frame=lambda f, t, s: energies(s))
    pos = res.positions
    work = np.zeros(len(res.times))
    if accel is not None:
        for i, t in enumerate(res.times):
            a = np.asarray(accel(t), dtype=np.float64)
            work[i] = float(np.sum(mass[:, None] * a * (pos[i].astype(np.float64) - x0)))
    k = len(res.times)
    st = res.stats
    finite = bool(sim.finite()) and bool(np.all(np.isfinite(pos)))
    dom = getattr(sim, "domain", None)
    if dom is None:
        built = getattr(sim, "built", {}) or {}
        d = built.get("domain")
        dom = (np.asarray(d[0]), np.asarray(d[1])) if d else (pos.min(axis=(0, 1)), pos.max(axis=(0, 1)))
    out = CaseResult(
        times=np.asarray(res.times),
        positions=pos,
        velocities=np.asarray(vel[:k]) if keep_velocities else np.zeros(0),
        kinetic=np.asarray(ke[:k]),
        potential=np.asarray(pe[:k]),
        work=work,
        mass=mass,
        wall_s=float(st.get("wall_s", 0.0)),
        compile_s=float(getattr(sim, "compile_s", 0.0)) + 0.0 * build_s,
        steps=int(st.get("steps", 0)),
        dt_min=float(st.get("dt_min", 0.0)),
        dt_max=float(st.get("dt_max", 0.0)),
        scale_min=float(st.get("scale_min", 1.0)),
        diverged=res.diverged,
        finite=finite,
        domain=(np.asarray(dom[0], dtype=np.float64), np.asarray(dom[1], dtype=np.float64)),
        particles=ps.n,
        extra={"build_s": build_s, "fields": fields, "particles": ps},
    )
    close = getattr(sim, "close", None)
    if close is not None:
        close()
    return out


def sim_config(**kw) -> SimConfig:
    """SimConfig for benchmarks: CPU backend, no frame limit worries."""
    base = SimConfig(arch="cpu", max_particles=10_000_000)
    return replace(base, **kw)


def is_rigid(material: str) -> bool:
    return MATERIAL_ID[material] == RIGID


def fmt(v: float) -> str:
    """Compact number for settings strings."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "none"
    return f"{v:g}"
