"""`physchoreo bench stability`: stiff and extreme cases, every one of which must end finite.

One particle layout (a cube of particles above the ground in a closed box) and one solver
built with every material compiled, reused for each case through set_state: each case sets its
own material, E (or one E per half of the cube, with either sim.bound), nu, rho, initial
velocity, gravity and extra acceleration, and may swap the material at once mid-run (a small
controller of ours; the values of the new material are its documented defaults for E and nu,
rho is kept so that masses stay put).

Row: finite (no NaN/inf anywhere, no divergence report), inside (every particle inside the domain
and above the ground), energy_growth = max over frames of (E(t) - E(0) - W(t)) / (E(0) + max|W|),
with E = kinetic + gravitational potential energy (ground as zero) and W the work of the extra
acceleration: 0 means the mechanical energy never rose above what was put in.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import time
from dataclasses import dataclass

import numpy as np

from engine.materials import DEFAULT_PROPS, MATERIAL_ID, MATERIALS

from ._cases import Box, Built, bench_arch, build, run, sim_config, with_c_max

DURATION = 0.15
FPS = 40.0
SWAP_T = 0.05
CUBE = 0.15


@dataclass(frozen=True)
class StabCase:
    name: str
    material: str = "elastic"
    E: float = 1e5
    nu: float = 0.3
    rho: float = 1000.0
    v0: tuple[float, float, float] = (0.0, 0.0, 0.0)
    z0: float = 0.03  #: bottom of the cube, m (it lands after about 0.08 s)
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)
    accel: tuple[float, float, float] = (0.0, 0.0, 0.0)
    swap_to: str | None = None
    c_max: float | None = 30.0
    duration: float = DURATION
    #: E of the cube's +x half (the -x half has E): a stiffness contrast inside one object
    E_half: float | None = None
    bound: str = "shared"  #: sim.bound: shared | clamp


def cases(quick: bool = False) -> list[StabCase]:
    out: list[StabCase] = []
    for E in (1e2, 1e4, 1e6, 1e8, 1e10, 1e12):
        out.append(StabCase(f"elastic E={E:.0e}".replace("e+0", "e").replace("e+", "e"), E=E))
    for nu in (0.0, 0.45, 0.49, 0.499):
        out.append(StabCase(f"elastic nu={nu:g}", nu=nu))
    out.append(StabCase("elastic rho=1", rho=1.0))
    out.append(StabCase("elastic rho=20000", rho=20000.0))
    out.append(StabCase("elastic rho=1 E=1e9", rho=1.0, E=1e9))
    out.append(StabCase("metal E=2e11 nu=0.499 rho=20000", material="metal", E=2e11, nu=0.499, rho=20000.0))
    for m in MATERIALS:
        E, nu, rho = DEFAULT_PROPS[m]
        out.append(StabCase(f"{m} impact 50 m/s", material=m, E=E, nu=nu, rho=rho, v0=(0.0, 0.0, -50.0)))
    out.append(StabCase("elastic 50 m/s into wall", E=1e6, v0=(50.0, 0.0, 0.0)))
    out.append(StabCase("accel 1e4 m/s2 down", E=1e6, accel=(0.0, 0.0, -1e4)))
    out.append(StabCase("accel 1e4 m/s2 sideways", E=1e6, accel=(1e4, 0.0, 0.0)))
    out.append(StabCase("gravity 1e3 m/s2", E=1e6, gravity=(0.0, 0.0, -1e3)))
    out.append(StabCase("unbounded E=1e7 (c_max none)", E=1e7, c_max=None, duration=0.04))
    for bound in ("shared", "clamp"):  # 1e2 Pa against 1e12 Pa in one cube
        out.append(StabCase(f"halves E=1e2|1e12 bound {bound}", E=1e2, E_half=1e12, bound=bound))
    for a, b in itertools.permutations(MATERIALS, 2):
        E, nu, rho = DEFAULT_PROPS[a]
        out.append(StabCase(f"swap {a}->{b}", material=a, E=E, nu=nu, rho=1000.0, z0=0.0, swap_to=b))
    if quick:
        keep = {
            "elastic E=1e12",
            "elastic nu=0.499",
            "elastic rho=1",
            "metal impact 50 m/s",
            "accel 1e4 m/s2 down",
            "swap elastic->fluid",
            "swap sand->rigid",
            "swap fluid->metal",
        }
        out = [c for c in out if c.name in keep]
    return out


def case_E(b: Built, case: StabCase, E: float) -> np.ndarray:
    """Per-particle E: `E`, and `case.E_half` on the cube's +x half when the case has one."""
    x = b.particles.x[:, 0]
    out = np.full(len(x), E, np.float64)
    if case.E_half is not None:
        out[x > 0.5 * (float(x.min()) + float(x.max()))] = case.E_half
    return out


class CaseController:
    """Constant values with the wave-speed bound, an optional constant extra acceleration, and an
    optional instantaneous material swap at SWAP_T (E, nu to the new material's defaults)."""

    def __init__(self, b: Built, case: StabCase):
        from engine.control import bounded_E, pinned_mask, safe_values

        n = b.particles.n
        self._pinned = pinned_mask(b.particles, b.scene)
        self._accel = np.tile(np.asarray(case.accel, np.float32), (n, 1))
        self._gravity = np.asarray(case.gravity, dtype=np.float64)
        self._zero = np.zeros((n, 3), np.float32)

        def make(material: str, E: float, nu: float):
            from engine.control import Control

            Ea, nua, rhoa = safe_values(case_E(b, case, E), np.full(n, nu), np.full(n, case.rho))
            mat = np.full(n, MATERIAL_ID[material], np.int8)
            Eb, s = bounded_E(Ea, nua, rhoa, mat, case.c_max, case.bound)
            return Control(
                E=Eb,
                nu=nua,
                rho=rhoa,
                material=mat,
                gravity=self._gravity,
                accel=self._accel,
                impulse=self._zero,
                pinned=self._pinned,
                scale=float(s),
            )

        self._before = make(case.material, case.E, case.nu)
        self._after = None
        if case.swap_to is not None:
            E2, nu2, _ = DEFAULT_PROPS[case.swap_to]
            self._after = make(case.swap_to, E2, nu2)
        self.swapped = False

    def begin_step(self, t: float, sim) -> None:
        if self._after is not None and t >= SWAP_T - 1e-12:
            self.swapped = True

    def control(self, t: float, dt: float):
        return self._after if self.swapped else self._before

    def commit(self, t: float, dt: float) -> None:
        return None

    def get_state(self) -> dict:
        return {"swapped": self.swapped}

    def set_state(self, s: dict) -> None:
        self.swapped = bool(s.get("swapped", False))


def layout(quick: bool):
    grid = 12 if quick else 20
    dom = ((-0.3, -0.3, 0.0), (0.3, 0.3, 0.6))
    cfg = sim_config(
        grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -9.81), duration=DURATION, fps=FPS
    )
    h = CUBE / 2
    boxes = [Box("cube", (-h, -h, 0.0), (h, h, CUBE), "elastic", 1e5, 0.3, 1000.0)]
    return boxes, cfg, 0.6 / grid / 2


def run_case(b: Built, case: StabCase) -> dict:
    from engine.fields import Fields

    x0 = b.particles.x.copy()
    x0[:, 2] += case.z0 + 1e-4
    n = b.particles.n
    v0 = np.tile(np.asarray(case.v0, np.float32), (n, 1))
    f = b.fields
    fields = Fields(
        material=np.full(n, MATERIAL_ID[case.material], np.int8),
        E=case_E(b, case, case.E).astype(np.float32),
        nu=np.full(n, case.nu, np.float32),
        rho=np.full(n, case.rho, np.float32),
        yield_stress=f.yield_stress,
        friction_angle=f.friction_angle,
        viscosity=f.viscosity,
        hardening=f.hardening,
    )
    ctrl = CaseController(b, case)
    scene = with_c_max(b.scene, case.c_max)
    scene = dataclasses.replace(scene, sim=dataclasses.replace(scene.sim, bound=case.bound))
    b2 = Built(b.sim, b.particles, fields, scene, b.state0, b.build_s, b.compile_s)
    t0 = time.perf_counter()
    r = run(
        b2,
        case.duration,
        FPS,
        controller=ctrl,
        x0=x0,
        v0=v0,
        gravity=case.gravity,
        accel=np.tile(np.asarray(case.accel), (n, 1)) if any(case.accel) else None,
        fields=fields,
    )
    wall = time.perf_counter() - t0
    lo, hi = r.domain
    tol = 1e-5 + 1e-3 * float(np.max(hi - lo))
    pos = r.positions
    inside = bool(
        np.all(np.isfinite(pos))
        and np.all(pos >= lo - tol)
        and np.all(pos <= hi + tol)
        and np.all(pos[..., 2] >= -tol)
    )
    # potential -sum m g.x: with gravity along -z it is m |g| z, zero at the ground
    energy = r.kinetic + r.potential
    scale = energy[0] + float(np.max(np.abs(r.work))) + 1e-12
    growth = float(np.max(energy - energy[0] - r.work) / scale) if len(energy) else math.nan
    finite = bool(r.finite and r.diverged is None and np.all(np.isfinite(energy)))
    return {
        "case": case.name,
        "finite": finite,
        "inside": inside,
        "energy_growth": growth,
        "energy_final_ratio": float((energy[-1] - r.work[-1]) / scale) if len(energy) else math.nan,
        "wall_s": wall,
        "steps": r.steps,
        "dt_min": r.dt_min,
        "scale_min": r.scale_min,
        "frames": int(len(r.times)),
        "diverged": r.diverged,
        "material": case.material,
        "swap_to": case.swap_to,
        "E": case.E,
        "nu": case.nu,
        "rho": case.rho,
        "c_max": case.c_max,
        "E_half": case.E_half,
        "bound": case.bound,
        # the solver's E' at the start: its smallest and largest value over the particles
        "E_eff_range": [float(ctrl._before.E.min()), float(ctrl._before.E.max())],
    }


def run_stability(quick: bool = False, log=print) -> dict:
    from engine.runtime import init_taichi

    backend = init_taichi(bench_arch())
    t_start = time.perf_counter()
    boxes, cfg, spacing = layout(quick)
    b = build(boxes, cfg, spacing, materials_used=list(MATERIALS))
    log(f"  layout: {b.particles.n} particles, grid {cfg.grid}, compile {b.compile_s:.1f} s")
    rows = []
    for case in cases(quick):
        row = run_case(b, case)
        rows.append(row)
        log(
            f"  {row['case']:34s} finite {str(row['finite']):5s} inside {str(row['inside']):5s} "
            f"energy_growth {row['energy_growth']:9.3g}  wall {row['wall_s']:6.2f} s  {row['steps']:5d} steps"
        )
    b.close()
    return {
        "backend": backend,
        "quick": quick,
        "rows": rows,
        "all_finite": all(r["finite"] for r in rows),
        "all_inside": all(r["inside"] for r in rows),
        "particles": b.particles.n,
        "grid": cfg.grid,
        "compile_s": b.compile_s,
        "total_s": time.perf_counter() - t_start,
    }


def table(report: dict) -> str:
    lines = [
        f"{'case':34s} {'finite':>6s} {'inside':>6s} {'energy_growth':>13s} {'E_end/E0':>8s} "
        f"{'wall_s':>7s} {'steps':>6s}"
    ]
    for r in report["rows"]:
        lines.append(
            f"{r['case']:34s} {str(r['finite']):>6s} {str(r['inside']):>6s} "
            f"{r['energy_growth']:13.3g} {r['energy_final_ratio']:8.3f} {r['wall_s']:7.2f} {r['steps']:6d}"
        )
    n_ok = sum(r["finite"] and r["inside"] for r in report["rows"])
    lines.append(f"{n_ok}/{len(report['rows'])} cases finite and inside")
    return "\n".join(lines)


def plot(report: dict, path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = report["rows"]
    fig, ax = plt.subplots(figsize=(9, max(4, 0.18 * len(rows) + 1)), dpi=110)
    y = np.arange(len(rows))
    g = [max(r["energy_growth"], 1e-6) if math.isfinite(r["energy_growth"]) else 1e3 for r in rows]
    colors = ["tab:green" if r["finite"] and r["inside"] else "tab:red" for r in rows]
    ax.barh(y, g, color=colors)
    ax.set_yticks(y, [r["case"] for r in rows], fontsize=6)
    ax.set_xscale("log")
    ax.invert_yaxis()
    ax.set_xlabel("energy growth (max (E - E0 - W) / (E0 + |W|)), floor 1e-6; green: finite and inside")
    ax.set_title("Stability cases", fontsize=10)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
