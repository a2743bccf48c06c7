"""`physchoreo bench accuracy`: error against run time on cases with known answers.

Cases (each swept over grid resolution, c_max and the CFL number, one parameter at a time
around a base setting):

- ``axial_bar``: first axial mode of an elastic bar (nu = 0, so the 3D bar is the 1D one). A
  free-free bar of length 2L vibrating antisymmetrically has a node at its midplane, so each half
  is a fixed-free bar of length L: period T = 4L / c, c = sqrt(E / rho) (no pinning artefacts).
  Error: |T_measured / T - 1|, T_measured from the zero crossings of the tip displacement.
- ``free_fall``: a block in vacuum above the ground; drop after t is g t^2 / 2. Error: relative
  error of the centre-of-mass drop.
- ``sliding_block``: a block launched at v0 along the ground with Coulomb friction mu stops after
  v0^2 / (2 mu g). Error: relative error of the centre-of-mass travel. ``sliding_block`` is an
  elastic block on the MPM grid, stiff (E = 2 MPa) because the closed form is that of a rigid
  block: a soft block's own dynamics (it settles from its unstressed start and rocks under the
  friction moment, which changes the normal force's history) shorten the slide by an amount
  that falls as 1/E, not with the grid (measured 0.65-0.87 % at E = 0.2 MPa on every grid from
  12 to 48, 0.15-0.24 % at 2 MPa). ``sliding_rigid_xpbd`` is the same block made rigid, which
  make_simulation hands to the XPBD rigid solver: only its particle resolution is swept (rigid
  bodies are left out of the wave-speed bound, and XPBD takes its step from the motion, not
  from the CFL number).
- ``dam_break``: a water column of width a and height 2a against a wall, released along a slip
  floor; front position Z = x / a (the farthest particle) against T = t sqrt(2 g / a) at the
  times of Martin & Moyce (1952) (REFERENCES.md, read as (T, Z) pairs). The error that must fall
  with resolution is the discretisation error, so in the usual split of verification (against
  a reference solution of the same equations) and validation (against an experiment) the row's
  ``error`` is the mean relative deviation of Z from a reference run of the same scene on a grid
  twice the finest of the sweep (base c_max and CFL number; it is run once per report and
  reported in ``references``), and ``error_experiment`` is the mean relative deviation from
  Martin & Moyce. The latter cannot fall to zero: the experiment's front lags an inviscid,
  slip-floor front (the gate is pulled in a finite time, and the real floor and fluid have
  friction and viscosity), and the simulated front, a thin tongue along the floor, converges
  only slowly (first order) to one that runs ahead of the experiment (measured: 17 % behind on
  the coarsest grid, a crossing near grid 56, 9 % ahead at grid 168). The farthest particle is
  a fair front: it is a whole row of particles across the tank (the farthest and the n-th
  farthest, n particles across, give Z within 0.3 % on every grid), not a few detached ones. A time
  shift fitted to the experiment (for the gate) would add a fitted parameter and still leave
  the drift with resolution. Each row keeps the Z values of the run, the experiment and the
  reference.

Liquids (issue 19; grid and c_max sweeps, no CFL sweep; the liquid starts at its hydrostatic
compression under the run's bounded bulk modulus, so no pressure wave starts the run):

- ``floating_box`` / ``floating_box_rigid``: a flat block (2:1, stable upright) of density
  rho_b = 0.3, 0.5, 0.8 rho_w released with its bottom at the surface of a slab of water (4 cells
  thick between slip walls); Archimedes: submerged fraction rho_b / rho_w. Error: the largest
  relative error of the submerged depth over the three, time-averaged over the last 0.5 s of 1.5 s.
- ``sinking_ball`` / ``_rigid`` / ``_metal`` (metal under ``sim.bound: clamp``: the shared bound
  would scale the water's K by steel's s): a quarter ball (two symmetry walls through its centre)
  of 2, 4, 8 rho_w released at rest 6 R above the floor of a pool 8 R wide and deep; the time to
  sink to 2.5 R against the drag law with added mass (``sink_time``). Error: the largest
  |t / t_drag - 1| over the three.
- ``settling_stokes`` / ``_rigid``: a ball (R 1 cm, twice the liquid's density) in a
  honey-like liquid (rho 1400, viscosity 10 Pa s; Re about 0.05) on the axis of a square duct
  8 R wide, 6 R above the floor and below the surface; its terminal velocity (slope of its height
  after 0.08 s, some ten relaxation times) against Stokes' law with the retardation of the
  duct's slip walls, slip floor and free surface (``stokes_velocity``: the ball's images in
  them, to first order in its radius). Error: |v / v_expected - 1|.
- ``hydrostatic``: a water column at rest; mean |p - rho g h| / (rho g H) over the particles,
  p = K' (1 - J), h the liquid above each particle's start (the weight above it); the largest
  displacement in detail.

wall_s is the rollout's own time (kernel compilation and a short warm-up run excluded: they are
reported once per layout as compile_s and warmup_s). On a shared machine wall times are noisy;
each row also gives its step count, which is not. The c_max sweep is the price of the
wave-speed bound: its rows give the error and the wall time against the unbounded run of the
same grid and CFL number (``bound_price``).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from ._cases import Box, Built, bench_arch, build, run, sim_config, with_c_max

G = 9.81
BASE_CFL = 0.4
CFLS = (0.2, 0.4, 0.8)

#: Martin & Moyce (1952), column height 2a: (T, Z) pairs, T = t sqrt(2g/a), Z = x_front / a.
MARTIN_MOYCE = ((0.832, 1.217), (1.997, 2.292), (3.345, 4.134), (5.091, 6.980), (6.822, 9.986))


@dataclass
class CaseDef:
    name: str
    grids: tuple[int, ...]  #: full mode; the middle one is the base of the c_max / CFL sweeps
    quick_grids: tuple[int, ...]
    c_maxes: tuple[float | None, ...]  #: the first is the base (None: no bound)
    quick_c_maxes: tuple[float | None, ...]
    wave_speed: float  #: the unbounded P-wave speed of the case, m/s (for the report)
    sweeps: tuple[str, ...] = ("grid", "c_max", "cfl")  #: those that apply to the case's solver
    #: reference(grid) -> dict: a reference solution run once per report on the grid
    #: reference_factor x the finest grid of the sweep; measure then gets it as `reference`.
    reference: Any = None
    reference_factor: int = 2


# ---------------------------------------------------------------- axial bar
BAR_L, BAR_W, BAR_E, BAR_RHO = 0.5, 0.1, 1.0e6, 1000.0
BAR_C = math.sqrt(BAR_E / BAR_RHO)
BAR_T = 4.0 * BAR_L / BAR_C
BAR_V0 = 0.01 * BAR_C  # 1 % strain amplitude


def _bar_layout(grid: int) -> tuple[list[Box], Any, float]:
    dom = ((-BAR_L - 0.1, -0.1, -0.1), (BAR_L + 0.1, 0.1, 0.1))
    cfg = sim_config(grid=grid, domain=dom, ground=False, gravity=(0.0, 0.0, 0.0), c_max=None, cfl=BASE_CFL)
    boxes = [
        Box(
            "bar",
            (-BAR_L, -BAR_W / 2, -BAR_W / 2),
            (BAR_L, BAR_W / 2, BAR_W / 2),
            "elastic",
            BAR_E,
            0.0,
            BAR_RHO,
        )
    ]
    dx = (2 * BAR_L + 0.2) / grid
    return boxes, cfg, dx / 2


def _crossing_period(t: np.ndarray, u: np.ndarray) -> float:
    """Period from the zero crossings of u(t) = A sin(2 pi t / T) after t = 0 (k-th at k T / 2)."""
    s = np.sign(u[1:])
    idx = np.nonzero(s[1:] * s[:-1] < 0)[0] + 1  # sign changes between samples idx and idx + 1
    if idx.size == 0:
        return math.nan
    tc = []
    for i in idx:
        a, b = u[1:][i - 1], u[1:][i]
        ta, tb = t[1:][i - 1], t[1:][i]
        tc.append(ta + (tb - ta) * a / (a - b))
    k = np.arange(1, len(tc) + 1)
    return float(2.0 * np.sum(k * np.asarray(tc)) / np.sum(k * k))  # least squares tc = k T/2


def bar_error(b: Built, c_max, cfl) -> tuple[float, Any]:
    x = b.particles.x
    v0 = np.zeros_like(x)
    v0[:, 0] = BAR_V0 * np.sin(0.5 * np.pi * x[:, 0] / BAR_L)
    duration = 2.2 * BAR_T
    ctrl = _static(b, c_max)
    r = run(b, duration, 40.0 / BAR_T, controller=ctrl, v0=v0, cfl=cfl)
    tip = x[:, 0] > BAR_L - 0.1 * BAR_L
    u = r.positions[:, tip, 0].mean(axis=1) - r.positions[0, tip, 0].mean()
    T = _crossing_period(r.times, u)
    r.detail = {"period_s": T, "period_exact_s": BAR_T}
    return abs(T / BAR_T - 1.0), r


# ---------------------------------------------------------------- block: free fall, sliding
BLK, BLK_E, BLK_RHO, MU, V0 = 0.08, 2.0e5, 1000.0, 0.5, 0.7
FALL_T, FALL_Z0 = 0.15, 0.22
SLIDE_D = V0 * V0 / (2 * MU * G)
SLIDE_T = 1.4 * V0 / (MU * G)
BLK_C = math.sqrt(BLK_E * (1 - 0.3) / ((1 + 0.3) * (1 - 0.6)) / BLK_RHO)
SLIDE_E = 2.0e6  #: the sliding block's E (nearly rigid: see the module docstring)
SLIDE_C = math.sqrt(SLIDE_E * (1 - 0.3) / ((1 + 0.3) * (1 - 0.6)) / BLK_RHO)


def _block_layout(grid: int) -> tuple[list[Box], Any, float]:
    dom = ((-0.04, -0.08, 0.0), (0.28, 0.08, 0.32))
    cfg = sim_config(grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL)
    boxes = [
        Box(
            "block",
            (0.0, -BLK / 2, 0.0),
            (BLK, BLK / 2, BLK),
            "elastic",
            BLK_E,
            0.3,
            BLK_RHO,
            velocity=(V0, 0.0, 0.0),
            friction=MU,
        )
    ]
    return boxes, cfg, 0.32 / grid / 2


def _slide_layout(grid: int) -> tuple[list[Box], Any, float]:
    """The block of _block_layout, stiffer (SLIDE_E), for the sliding case."""
    boxes, cfg, spacing = _block_layout(grid)
    return [replace(boxes[0], E=SLIDE_E)], cfg, spacing


def _rigid_block_layout(grid: int) -> tuple[list[Box], Any, float]:
    """The sliding block made rigid: make_simulation gives it to the XPBD rigid solver."""
    boxes, cfg, spacing = _slide_layout(grid)
    b = boxes[0]
    rigid = Box(b.name, b.lo, b.hi, "rigid", 1e10, 0.3, BLK_RHO, velocity=b.velocity, friction=b.friction)
    return [rigid], cfg, spacing


def fall_error(b: Built, c_max, cfl) -> tuple[float, Any]:
    x0 = b.particles.x.copy()
    x0[:, 2] += FALL_Z0
    r = run(b, FALL_T, 20.0, controller=_static(b, c_max), x0=x0, v0=np.zeros_like(x0), cfl=cfl)
    drop = float(x0[:, 2].mean() - r.positions[-1][:, 2].mean())
    exact = 0.5 * G * r.times[-1] ** 2
    r.detail = {"drop_m": drop, "drop_exact_m": exact}
    return abs(drop / exact - 1.0), r


def slide_error(b: Built, c_max, cfl) -> tuple[float, Any]:
    r = run(b, SLIDE_T, 24.0, controller=_static(b, c_max), cfl=cfl)
    d = float(r.positions[-1][:, 0].mean() - r.positions[0][:, 0].mean())
    r.detail = {"distance_m": d, "distance_exact_m": SLIDE_D}
    return abs(d / SLIDE_D - 1.0), r


# ---------------------------------------------------------------- dam break
DAM_A, DAM_E, DAM_RHO = 0.05, 2.0e5, 1000.0
DAM_C = math.sqrt(DAM_E * (1 - 0.3) / ((1 + 0.3) * (1 - 0.6)) / DAM_RHO)


def _dam_layout(grid: int) -> tuple[list[Box], Any, float]:
    dom = ((0.0, 0.0, 0.0), (0.56, 0.02, 0.12))
    cfg = sim_config(grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL)
    boxes = [
        Box("water", (0.0, 0.0, 0.0), (DAM_A, 0.02, 2 * DAM_A), "fluid", DAM_E, 0.3, DAM_RHO, friction=0.0)
    ]
    return boxes, cfg, 0.56 / grid / 2


def _dam_front(b: Built, c_max, cfl) -> tuple[list[float], Any]:
    """Run the dam break; Z = x_front / a (the farthest particle) at the Martin & Moyce times
    the run reaches."""
    scale = math.sqrt(2 * G / DAM_A)
    t_end = MARTIN_MOYCE[-1][0] / scale
    r = run(b, t_end * 1.02, 60.0, controller=_static(b, c_max), cfl=cfl)
    front = r.positions[:, :, 0].max(axis=1) / DAM_A
    T = r.times * scale
    z = [float(np.interp(Tm, T, front)) for Tm, _ in MARTIN_MOYCE if Tm <= T[-1] + 1e-9]
    return z, r


def dam_reference(grid: int) -> dict:
    """The reference run of the dam break (base c_max and CFL number) on this grid."""
    boxes, cfg, spacing = _dam_layout(grid)
    b = build(boxes, cfg, spacing)
    try:
        z, r = _dam_front(b, None, BASE_CFL)
    finally:
        b.close()
    return {
        "case": "dam_break",
        "setting": setting_name(grid, None, BASE_CFL),
        "grid": grid,
        "Z": z,
        "T": [Tm for Tm, _ in MARTIN_MOYCE[: len(z)]],
        "particles": r.particles,
        "steps": r.steps,
        "wall_s": r.wall_s,
        "compile_s": b.compile_s,
    }


def dam_error(b: Built, c_max, cfl, reference: dict | None = None) -> tuple[float, Any]:
    """Error against the reference run (mean |Z / Z_ref - 1|) when one is given, else against
    Martin & Moyce; detail and error_experiment keep the comparison with the experiment."""
    z, r = _dam_front(b, c_max, cfl)
    mm = MARTIN_MOYCE[: len(z)]
    err_exp = (
        float(np.mean([abs(zi / Zm - 1.0) for zi, (_, Zm) in zip(z, mm, strict=True)])) if z else math.nan
    )
    detail: dict[str, Any] = {
        "T": [Tm for Tm, _ in mm],
        "Z": z,
        "Z_martin_moyce": [Zm for _, Zm in mm],
        "error_experiment": err_exp,
    }
    err = err_exp
    if reference is not None:
        zr = reference["Z"][: len(z)]
        err = float(np.mean([abs(zi / zri - 1.0) for zi, zri in zip(z, zr, strict=True)])) if z else math.nan
        detail.update({"Z_reference": zr, "reference_grid": reference["grid"]})
    detail["error_against"] = "reference" if reference is not None else "martin_moyce"
    r.detail = detail
    return err, r


def _static(b: Built, c_max, fields=None):
    from engine.control import StaticController

    return StaticController(b.particles, b.fields if fields is None else fields, with_c_max(b.scene, c_max))


# ---------------------------------------------------------------- liquids (issue 19)
LIQ_RHO, LIQ_E, LIQ_NU = 1000.0, 2.0e6, 0.3  #: water as the `fluid` default
LIQ_C = math.sqrt(LIQ_E * (1 - LIQ_NU) / ((1 + LIQ_NU) * (1 - 2 * LIQ_NU)) / LIQ_RHO)
WATER_MU = 1.0e-3  #: Pa s
FLUID_ID = 4  # engine.materials.FLUID


def _with_rho(fields, mask: np.ndarray, rho: float):
    """The fields with density rho on the particles of mask."""
    r = fields.rho.copy()
    r[mask] = rho
    return replace(fields, rho=r)


def _hydrostatic_F(b: Built, ctrl, surface: float, rho: float = LIQ_RHO) -> np.ndarray:
    """(N, 3, 3) F with the liquid particles at their hydrostatic compression under the bounded
    bulk modulus K' = E' / (3 (1 - 2 nu)) of the controller (J = 1 - rho g (surface - z) / K'),
    the others at rest: a liquid started in equilibrium, not by a pressure wave from the floor."""
    c = ctrl.control(0.0, 1e-4)
    x = b.particles.x.astype(np.float64)
    F = np.tile(np.eye(3, dtype=np.float32), (b.particles.n, 1, 1))
    liq = np.asarray(c.material) == FLUID_ID
    K = np.asarray(c.E, np.float64) / (3.0 * (1.0 - 2.0 * np.asarray(c.nu, np.float64)))
    J = np.clip(1.0 - rho * G * np.maximum(surface - x[:, 2], 0.0) / np.maximum(K, 1e-9), 0.2, 1.0)
    F[liq] = (np.cbrt(J[liq])[:, None, None] * np.eye(3)).astype(np.float32)
    return F


def _sum_runs(runs: list) -> Any:
    """One CaseResult for a setting that ran several scenes: the last, with the wall time and
    the step count of all."""
    r = runs[-1]
    r.wall_s = float(sum(q.wall_s for q in runs))
    r.steps = int(sum(q.steps for q in runs))
    r.dt_min = float(min(q.dt_min for q in runs))
    r.dt_max = float(max(q.dt_max for q in runs))
    r.scale_min = float(min(q.scale_min for q in runs))
    r.diverged = next((q.diverged for q in runs if q.diverged), None)
    return r


# floating: a slab of water (4 cells thick between slip walls: a 2D problem), a flat block (2:1,
# stable upright at every density ratio: metacentric height > 0 needs w^2 / h^2 > 6 f (1 - f))
# released with its bottom at the surface
FLOAT_W, FLOAT_TOP, FLOAT_D = 0.16, 0.12, 0.06  #: domain width and height, water depth, m
FLOAT_BW, FLOAT_BH = 0.06, 0.03  #: block width and height, m
FLOAT_RATIOS = (0.3, 0.5, 0.8)
FLOAT_T, FLOAT_AVG = 1.5, 0.5  #: run, and the averaging window at its end, s
FLOAT_E = 1.0e6  #: the elastic block's E


def _float_layout(grid: int, material: str = "elastic") -> tuple[list[Box], Any, float]:
    dx = FLOAT_W / grid
    T = 4 * dx
    dom = ((-FLOAT_W / 2, 0.0, 0.0), (FLOAT_W / 2, T, FLOAT_TOP))
    cfg = sim_config(grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL)
    water = Box(
        "water", (-FLOAT_W / 2, 0.0, 0.0), (FLOAT_W / 2, T, FLOAT_D), "fluid", LIQ_E, LIQ_NU, LIQ_RHO,
        friction=0.0, carve=True,
    )  # fmt: skip
    E = 1e10 if material == "rigid" else FLOAT_E
    block = Box(
        "block", (-FLOAT_BW / 2, 0.0, FLOAT_D), (FLOAT_BW / 2, T, FLOAT_D + FLOAT_BH), material, E, 0.3,
        0.5 * LIQ_RHO, friction=0.0,
    )  # fmt: skip
    return [water, block], cfg, dx / 2


def _float_rigid_layout(grid: int) -> tuple[list[Box], Any, float]:
    return _float_layout(grid, "rigid")


def _float_depth(b: Built, pos: np.ndarray) -> float:
    """Submerged depth of the block in one frame: the water surface away from the block (the median
    over columns of the highest particle, + spacing / 2) minus the block's bottom (the mean of its
    lowest layer's worth of particles, - spacing / 2)."""
    s = b.particles.spacing
    obj = b.particles.object
    w = pos[obj == 0]
    far = np.abs(w[:, 0]) > FLOAT_BW
    xs = w[far, 0]
    bins = np.floor((xs + FLOAT_W / 2) / (2 * s)).astype(int)
    tops = np.full(bins.max() + 1, -np.inf)
    np.maximum.at(tops, bins, w[far, 2])
    surface = float(np.median(tops[np.isfinite(tops)])) + 0.5 * s
    z = np.sort(pos[obj == 1, 2])
    layer = max(1, int(round(len(z) * s / FLOAT_BH)))  # particles in one layer of the block
    bottom = float(np.mean(z[:layer])) - 0.5 * s
    return surface - bottom


def float_error(b: Built, c_max, cfl, ratios=FLOAT_RATIOS, duration: float = FLOAT_T) -> tuple[float, Any]:
    """Archimedes: submerged fraction rho_b / rho_w, for each of FLOAT_RATIOS; the error is the
    largest relative error of the submerged depth (time-averaged over the last FLOAT_AVG s)."""
    block = b.particles.object == 1
    runs: list = []
    detail: dict[str, list] = {"ratio": [], "fraction": [], "fraction_exact": [], "error": []}
    for ratio in ratios:
        f = _with_rho(b.fields, block, ratio * LIQ_RHO)
        ctrl = _static(b, c_max, f)
        F0 = _hydrostatic_F(b, ctrl, FLOAT_D)
        r = run(b, duration, 40.0, controller=ctrl, fields=f, F0=F0, cfl=cfl)
        late = r.times >= r.times[-1] - FLOAT_AVG
        d = float(np.mean([_float_depth(b, r.positions[i]) for i in np.nonzero(late)[0]]))
        frac = d / FLOAT_BH
        detail["ratio"].append(ratio)
        detail["fraction"].append(frac)
        detail["fraction_exact"].append(ratio)
        detail["error"].append(abs(frac / ratio - 1.0))
        runs.append(r)
    r = _sum_runs(runs)
    r.detail = detail
    return float(max(detail["error"])), r


# sinking: a ball on the axis of a square pool 8 R wide and 8 R deep, released at rest with its
# centre 6 R above the floor; the time its centre takes to reach 2.5 R (1.5 R above the floor)
# against the drag law
SINK_R = 0.02
SINK_RATIOS = (2.0, 4.0, 8.0)
SINK_Z0, SINK_Z1 = 6.0 * SINK_R, 2.5 * SINK_R
SINK_E = 1.0e6  #: the elastic ball's E (metal: steel's E with sim.bound clamp)


def sphere_cd(re: float) -> float:
    """Drag coefficient of a sphere (Clift & Gauvin 1970), 0 < Re < 3e5."""
    re = max(re, 1e-9)
    return 24.0 / re * (1.0 + 0.15 * re**0.687) + 0.42 / (1.0 + 4.25e4 * re**-1.16)


def sink_time(
    ratio: float, r: float = SINK_R, drop: float = SINK_Z0 - SINK_Z1, mu: float = WATER_MU
) -> float:
    """Time for a ball of density ratio * rho_w, released at rest, to sink by `drop` in an unbounded
    liquid: (rho_b + rho_w / 2) V dv/dt = (rho_b - rho_w) V g - rho_w Cd(Re) pi r^2 v^2 / 2 (added
    mass of a sphere, Clift & Gauvin drag, Re = 2 r v rho_w / mu); RK4 in time."""
    rw = LIQ_RHO
    rb = ratio * rw
    V = 4.0 / 3.0 * math.pi * r**3
    A = math.pi * r * r
    m = (rb + 0.5 * rw) * V

    def acc(v):
        re = 2.0 * r * abs(v) * rw / mu
        return ((rb - rw) * V * G - 0.5 * rw * sphere_cd(re) * A * v * abs(v)) / m

    t, z, v, h = 0.0, 0.0, 0.0, 1e-5
    while z < drop:
        k1v, k1z = acc(v), v
        k2v, k2z = acc(v + 0.5 * h * k1v), v + 0.5 * h * k1v
        k3v, k3z = acc(v + 0.5 * h * k2v), v + 0.5 * h * k2v
        k4v, k4z = acc(v + h * k3v), v + h * k3v
        dz = h * (k1z + 2 * k2z + 2 * k3z + k4z) / 6.0
        if z + dz >= drop:
            return t + h * (drop - z) / dz
        z += dz
        v += h * (k1v + 2 * k2v + 2 * k3v + k4v) / 6.0
        t += h
    return t


def _sink_layout(grid: int, material: str = "elastic", quarter: bool = False) -> tuple[list[Box], Any, float]:
    """grid: nodes over the domain height 9 R (18, 27, 36: R = 2, 3, 4 cells). The whole ball in
    the whole pool; ``quarter``: a quarter of both against two symmetry walls through the ball's
    centre (a quarter of the particles, for the tests: at grid 18 the elastic ball takes 2.14 /
    1.55 / 1.29 times the drag law's time against 2.00 / 1.46 / 1.25 whole, the rigid one 2.18 /
    1.67 / 1.36 against 2.50 or more / 2.02 / 1.47, a rigid quarter ball being free to turn)."""
    R = SINK_R
    w0 = 0.0 if quarter else -4 * R
    dom = ((w0, w0, 0.0), (4 * R, 4 * R, 9 * R))
    bound = "clamp" if material == "metal" else "shared"
    cfg = sim_config(
        grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL, bound=bound
    )
    water = Box(
        "water", (w0, w0, 0.0), (4 * R, 4 * R, 8 * R), "fluid", LIQ_E, LIQ_NU, LIQ_RHO, friction=0.0,
        carve=True,
    )  # fmt: skip
    E = {"rigid": 1e10, "metal": 2.0e11}.get(material, SINK_E)
    ball = Box(
        "ball", (-R, -R, SINK_Z0 - R), (R, R, SINK_Z0 + R), material, E, 0.3, 3 * LIQ_RHO, friction=0.0,
        shape="ball", cut_below=(0.0, 0.0, 0.0) if quarter else None,
    )  # fmt: skip
    return [water, ball], cfg, 9 * R / grid / 2


def _sink_rigid_layout(grid: int) -> tuple[list[Box], Any, float]:
    return _sink_layout(grid, "rigid")


def _sink_metal_layout(grid: int) -> tuple[list[Box], Any, float]:
    return _sink_layout(grid, "metal")


def sink_error(b: Built, c_max, cfl, ratios=SINK_RATIOS) -> tuple[float, Any]:
    """Time for the ball's centre to sink from 6 R to 2.5 R above the floor, for each density ratio
    of SINK_RATIOS, against `sink_time`; the error is the largest |t / t_drag - 1| (a ball that
    never gets there counts with the run's duration, a lower bound)."""
    ball = b.particles.object == 1
    runs: list = []
    detail: dict[str, list] = {"ratio": [], "time_s": [], "time_drag_law_s": [], "reached": [], "error": []}
    for ratio in ratios:
        t_ref = sink_time(ratio)
        f = _with_rho(b.fields, ball, ratio * LIQ_RHO)
        ctrl = _static(b, c_max, f)
        F0 = _hydrostatic_F(b, ctrl, 8 * SINK_R)
        dur = 2.5 * t_ref
        r = run(b, dur, 400.0, controller=ctrl, fields=f, F0=F0, cfl=cfl)
        z = r.positions[:, ball, 2].mean(axis=1)
        below = np.nonzero(z <= SINK_Z1)[0]
        if below.size:
            i = int(below[0])
            t = float(
                r.times[i - 1] + (r.times[i] - r.times[i - 1]) * (z[i - 1] - SINK_Z1) / (z[i - 1] - z[i])
            )
        else:
            t = float(r.times[-1])
        detail["ratio"].append(ratio)
        detail["time_s"].append(t)
        detail["time_drag_law_s"].append(t_ref)
        detail["reached"].append(bool(below.size))
        detail["error"].append(abs(t / t_ref - 1.0))
        runs.append(r)
    r = _sum_runs(runs)
    r.detail = detail
    return float(max(detail["error"])), r


# hydrostatics: a column of water at rest (started at its hydrostatic compression); the pressure
# K' (1 - J) of each particle against rho g times the height of liquid above its starting point
# (the weight above a particle is that of the mass above it, whatever the compression)
HYD_W, HYD_H, HYD_TOP = 0.04, 0.12, 0.16
HYD_T, HYD_AVG = 0.5, 0.2


def _hydro_layout(grid: int) -> tuple[list[Box], Any, float]:
    dom = ((0.0, 0.0, 0.0), (HYD_W, HYD_W, HYD_TOP))
    cfg = sim_config(grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL)
    water = Box(
        "water", (0.0, 0.0, 0.0), (HYD_W, HYD_W, HYD_H), "fluid", LIQ_E, LIQ_NU, LIQ_RHO, friction=0.0
    )
    return [water], cfg, HYD_TOP / grid / 2


def hydro_error(b: Built, c_max, cfl) -> tuple[float, Any]:
    """Mean |p - rho g h| / (rho g H) over the particles at the end of the run (p from each
    particle's J and the bounded K'), with the drift (largest displacement, m) in detail."""
    ctrl = _static(b, c_max)
    F0 = _hydrostatic_F(b, ctrl, HYD_H)
    x0 = b.particles.x.astype(np.float64)
    r = run(b, HYD_T, 50.0, controller=ctrl, F0=F0, cfl=cfl)
    c = ctrl.control(0.0, 1e-4)
    K = np.asarray(c.E, np.float64) / (3.0 * (1.0 - 2.0 * np.asarray(c.nu, np.float64)))
    J = np.linalg.det(b.sim.get_state()["F"].astype(np.float64))
    p = K * (1.0 - J)
    p_exact = LIQ_RHO * G * (HYD_H - x0[:, 2])
    scale = LIQ_RHO * G * HYD_H
    err = float(np.mean(np.abs(p - p_exact)) / scale)
    drift = float(np.max(np.linalg.norm(r.positions[-1].astype(np.float64) - x0, axis=1)))
    v = b.sim.velocities().astype(np.float64)
    e = (p - p_exact) / scale
    layer = np.round(x0[:, 2] / b.particles.spacing - 0.5).astype(int)
    layer_mean = [float(np.mean(e[layer == k])) for k in np.unique(layer)]
    r.detail = {
        "pressure_error": err,
        # the error split: the bias (signed mean), the particle-to-particle scatter (std) and the
        # largest error of a layer's mean (the bottom layer's, next to the floor, in practice)
        "pressure_bias": float(np.mean(e)),
        "pressure_scatter": float(np.std(e)),
        "pressure_layer_max_error": float(np.max(np.abs(layer_mean))),
        "pressure_bottom_pa": float(np.mean(p[x0[:, 2] < x0[:, 2].min() + 1e-6])),
        "pressure_bottom_exact_pa": float(np.mean(p_exact[x0[:, 2] < x0[:, 2].min() + 1e-6])),
        "max_displacement_m": drift,
        "max_speed_end_m_s": float(np.max(np.linalg.norm(v, axis=1))),
    }
    return err, r


# settling (Stokes): a small ball in a honey-like liquid (viscosity STK_MU) on the axis of a
# square duct, far from the floor and the surface; its terminal velocity against Stokes' law
# with the retardation of the duct's slip walls, its slip floor and its free surface
# (``stokes_velocity``)
STK_R = 0.01
STK_RHO_W, STK_RHO_B, STK_MU = 1400.0, 2800.0, 10.0  #: honey-like liquid, ball of twice its density
STK_HALF_W, STK_DEPTH, STK_Z0 = 4 * STK_R, 12 * STK_R, 6 * STK_R  #: duct half width, liquid depth, ball
STK_TOP = 13 * STK_R
STK_T, STK_T1 = 0.25, 0.08  #: run, and the start of the fit window (many relaxation times), s


def slip_box_factor(
    r: float = STK_R,
    half_width: float = STK_HALF_W,
    h_floor: float = STK_Z0,
    h_surface: float = STK_DEPTH - STK_Z0,
    columns: int = 8,
    images: int = 2000,
) -> float:
    """v / v_Stokes of a small sphere settling on the axis of a square duct whose walls and floor
    let the liquid slip, under a free surface, to first order in the radius.

    A plane the liquid slips along (no normal velocity, no shear) is a mirror for Stokes flow:
    the flow is that of the sphere's images, point forces of the same sign in the side walls (a
    square lattice of period 2 half_width) and of the opposite sign in the floor and the surface
    (period 2 (h_floor + h_surface) in z). The sphere moves with the velocity the images induce
    at its centre besides its own: v / v_Stokes = 1 + (3 r / 4) sum_k s_k (1/d_k + dz_k^2 / d_k^3)
    (the Oseen tensor's vertical component; a free surface alone gives 1 - 3 r / (4 h)). Summed
    over (2 columns + 1)^2 columns of 2 images + 1 a column each way (converged to 1e-5 here)."""
    import numpy as np

    L = 2.0 * half_width
    P = 2.0 * (h_floor + h_surface)
    m = np.arange(-images, images + 1, dtype=np.float64)
    i = np.arange(-columns, columns + 1, dtype=np.float64) * L
    X, Y = np.meshgrid(i, i, indexing="ij")
    rho2 = (X * X + Y * Y).ravel()[:, None]
    total = 0.0
    for dz, sign in ((P * m, 1.0), (-2.0 * h_floor + P * m, -1.0)):
        d2 = rho2 + (dz * dz)[None, :]
        d2 = np.where(d2 == 0.0, np.inf, d2)  # the sphere itself
        total += sign * float(np.sum(1.0 / np.sqrt(d2) + (dz * dz)[None, :] / d2**1.5))
    return 1.0 + 0.75 * r * total


def stokes_velocity(
    r: float = STK_R,
    rho_b: float = STK_RHO_B,
    rho_w: float = STK_RHO_W,
    mu: float = STK_MU,
    half_width: float = STK_HALF_W,
    h_floor: float = STK_Z0,
    h_surface: float = STK_DEPTH - STK_Z0,
) -> tuple[float, float]:
    """(Stokes' v = 2 (rho_b - rho_w) g r^2 / (9 mu), the velocity expected in the duct): the
    domain's walls and the frictionless ground let the liquid slip, so the retardation is that of
    ``slip_box_factor`` (0.634 of v here; the walls' no-slip retardation, Faxen's factor of a
    cylinder and Lorentz's of the floor, would give 0.474)."""
    v = 2.0 * (rho_b - rho_w) * G * r * r / (9.0 * mu)
    return v, v * slip_box_factor(r, half_width, h_floor, h_surface)


def _stokes_layout(grid: int, material: str = "elastic") -> tuple[list[Box], Any, float]:
    """grid: nodes over the domain height 13 R (26, 39, 52: R = 2, 3, 4 cells). The whole ball in
    the whole duct: a quarter ball against two symmetry walls settled far slower (0.48 of the
    expected speed at R = 2 cells, elastic or rigid, against 0.91 and 0.73 for the whole ball),
    the walls being no mirror for a ball of a few cells, and a rigid quarter ball free to turn."""
    R = STK_R
    W = STK_HALF_W
    dom = ((-W, -W, 0.0), (W, W, STK_TOP))
    cfg = sim_config(grid=grid, domain=dom, ground=True, gravity=(0.0, 0.0, -G), c_max=None, cfl=BASE_CFL)
    honey = Box(
        "honey", (-W, -W, 0.0), (W, W, STK_DEPTH), "fluid", LIQ_E, LIQ_NU, STK_RHO_W,
        friction=0.0, carve=True, viscosity=STK_MU,
    )  # fmt: skip
    E = 1e10 if material == "rigid" else SINK_E
    ball = Box(
        "ball", (-R, -R, STK_Z0 - R), (R, R, STK_Z0 + R), material, E, 0.3, STK_RHO_B, friction=0.0,
        shape="ball",
    )  # fmt: skip
    return [honey, ball], cfg, STK_TOP / grid / 2


def _stokes_rigid_layout(grid: int) -> tuple[list[Box], Any, float]:
    return _stokes_layout(grid, "rigid")


def stokes_error(
    b: Built, c_max, cfl, duration: float = STK_T, rho_b: float = STK_RHO_B
) -> tuple[float, Any]:
    """Terminal velocity (least-squares slope of the ball's centre height after STK_T1) of a ball
    of density rho_b against `stokes_velocity`; the error is |v / v_expected - 1|."""
    ball = b.particles.object == 1
    f = _with_rho(b.fields, ball, rho_b)
    ctrl = _static(b, c_max, f)
    F0 = _hydrostatic_F(b, ctrl, STK_DEPTH, rho=STK_RHO_W)
    r = run(b, duration, 200.0, controller=ctrl, fields=f, F0=F0, cfl=cfl)
    z = r.positions[:, ball, 2].astype(np.float64).mean(axis=1)
    late = r.times >= STK_T1
    v = -float(np.polyfit(r.times[late], z[late], 1)[0]) if np.count_nonzero(late) >= 3 else math.nan
    v_stokes, v_ref = stokes_velocity(rho_b=rho_b)
    re = 2.0 * STK_R * abs(v) * STK_RHO_W / STK_MU
    r.detail = {
        "velocity_m_s": v,
        "velocity_expected_m_s": v_ref,
        "velocity_stokes_unbounded_m_s": v_stokes,
        "reynolds": re,
        "drop_m": float(z[0] - z[-1]),
    }
    err = abs(v / v_ref - 1.0) if math.isfinite(v) else math.nan
    return err, r


CASES: dict[str, tuple[CaseDef, Any, Any]] = {
    "axial_bar": (
        CaseDef("axial_bar", (16, 32, 64), (16,), (None, 30.0, 15.0, 7.5), (None, 15.0), BAR_C),
        _bar_layout,
        bar_error,
    ),
    "free_fall": (
        CaseDef("free_fall", (12, 24, 36), (12,), (None, 8.0, 4.0, 2.0), (None, 4.0), BLK_C),
        _block_layout,
        fall_error,
    ),
    "sliding_block": (
        CaseDef("sliding_block", (12, 24, 36), (12,), (None, 30.0, 15.0, 8.0), (None, 15.0), SLIDE_C),
        _slide_layout,
        slide_error,
    ),
    "sliding_rigid_xpbd": (
        CaseDef("sliding_rigid_xpbd", (12, 24, 36), (12, 24), (None,), (None,), 0.0, sweeps=("grid",)),
        _rigid_block_layout,
        slide_error,
    ),
    "dam_break": (
        CaseDef(
            "dam_break",
            (28, 56, 84),
            (28,),
            (None, 8.0, 4.0, 2.0),
            (None, 4.0),
            DAM_C,
            reference=dam_reference,
        ),
        _dam_layout,
        dam_error,
    ),
    "floating_box": (
        CaseDef(
            "floating_box", (16, 32, 48), (16,), (10.0, 20.0, 5.0), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _float_layout,
        float_error,
    ),
    "floating_box_rigid": (
        CaseDef(
            "floating_box_rigid",
            (16, 32, 48),
            (16,),
            (10.0, 20.0, 5.0),
            (10.0,),
            LIQ_C,
            sweeps=("grid", "c_max"),
        ),
        _float_rigid_layout,
        float_error,
    ),
    "sinking_ball": (
        CaseDef(
            "sinking_ball", (18, 27, 36), (18,), (10.0, 20.0, 5.0), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _sink_layout,
        sink_error,
    ),
    "sinking_ball_rigid": (
        CaseDef(
            "sinking_ball_rigid", (18, 27, 36), (18,), (10.0, 20.0), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _sink_rigid_layout,
        sink_error,
    ),
    "sinking_ball_metal": (
        CaseDef(
            "sinking_ball_metal", (18, 27, 36), (18,), (10.0, 20.0), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _sink_metal_layout,
        sink_error,
    ),
    "hydrostatic": (
        CaseDef(
            "hydrostatic", (16, 32, 48), (16,), (10.0, 30.0, None), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _hydro_layout,
        hydro_error,
    ),
    "settling_stokes": (
        CaseDef(
            "settling_stokes", (26, 39, 52), (26,), (10.0, 20.0), (10.0,), LIQ_C, sweeps=("grid", "c_max")
        ),
        _stokes_layout,
        stokes_error,
    ),
    "settling_stokes_rigid": (
        CaseDef(
            "settling_stokes_rigid",
            (26, 39, 52),
            (26,),
            (10.0, 20.0),
            (10.0,),
            LIQ_C,
            sweeps=("grid", "c_max"),
        ),
        _stokes_rigid_layout,
        stokes_error,
    ),
}
QUICK_CASES = ("axial_bar", "free_fall", "sliding_block", "sliding_rigid_xpbd")
#: the liquid cases (issue 19), `bench accuracy --cases` names them
LIQUID_CASES = (
    "floating_box",
    "floating_box_rigid",
    "sinking_ball",
    "sinking_ball_rigid",
    "sinking_ball_metal",
    "hydrostatic",
    "settling_stokes",
    "settling_stokes_rigid",
)


def _settings(cd: CaseDef, quick: bool) -> list[tuple[str, int, float | None, float]]:
    grids = cd.quick_grids if quick else cd.grids
    cms = cd.quick_c_maxes if quick else cd.c_maxes
    cfls = (0.4, 0.8) if quick else CFLS
    g0 = grids[len(grids) // 2]
    out: list[tuple[str, int, float | None, float]] = []
    seen = set()
    for sweep, items in (
        ("grid", [(g, cms[0], BASE_CFL) for g in grids]),
        ("c_max", [(g0, c, BASE_CFL) for c in cms]),
        ("cfl", [(g0, cms[0], c) for c in cfls]),
    ):
        if sweep not in cd.sweeps:
            continue
        for g, c, f in items:
            key = (g, c, f)
            out.append((sweep, g, c, f))
            seen.add(key)
    return out


def setting_name(grid: int, c_max, cfl: float) -> str:
    return f"grid={grid} c_max={'none' if c_max is None else f'{c_max:g}'} cfl={cfl:g}"


def run_accuracy(
    quick: bool = False, cases: tuple[str, ...] | None = None, log=print, repeats: int | None = None
) -> dict:
    """Run the sweeps; returns {"rows": [...], "bound_price": [...], "layouts": [...],
    "references": [...]} (references: the reference runs of the cases that have one).

    repeats: runs per setting; wall_s is the fastest (default 2, quick mode 1)."""
    if repeats is None:
        repeats = 1 if quick else 2
    from engine.runtime import init_taichi

    backend = init_taichi(bench_arch())
    names = cases or (QUICK_CASES if quick else tuple(CASES))
    rows: list[dict] = []
    layouts: list[dict] = []
    built_cache: dict[tuple[str, int], Built] = {}
    references: list[dict] = []
    t_start = time.perf_counter()
    for name in names:
        cd, layout, measure_case = CASES[name]
        grids = cd.quick_grids if quick else cd.grids
        g0 = grids[len(grids) // 2]
        results: dict[tuple[int, Any, float], dict] = {}
        extra: dict[str, Any] = {}
        if cd.reference is not None:
            g_ref = cd.reference_factor * max(grids)
            ref = cd.reference(g_ref)
            references.append(ref)
            extra["reference"] = ref
            log(
                f"  {name:14s} reference {ref['setting']:26s} Z {' '.join(f'{z:.3f}' for z in ref['Z'])}  "
                f"wall {ref['wall_s']:7.2f} s  {ref['steps']:6d} steps  {ref['particles']:6d} particles"
            )

        def measure(b, c_max, cfl, _m=measure_case, _x=extra):
            return _m(b, c_max, cfl, **_x)

        for sweep, grid, c_max, cfl in _settings(cd, quick):
            key = (grid, c_max, cfl)
            if key in results:
                rows.append({**results[key], "sweep": sweep})
                continue
            boxes, cfg, spacing = layout(grid)
            lkey = (layout.__name__, grid)
            if lkey not in built_cache:
                b = build(boxes, cfg, spacing)
                built_cache[lkey] = b
                t_warm = time.perf_counter()
                run(b, 0.004, 500.0)  # first-call work (kernel loading) kept out of the timed runs
                if grid == g0 and not quick:
                    # The first few hundred steps on a new layout run slower (measured about 1.4x);
                    # the base layout of the c_max and CFL sweeps gets one untimed run first.
                    measure(b, cd.c_maxes[0], BASE_CFL)
                t_warm = time.perf_counter() - t_warm
                layouts.append(
                    {
                        "layout": layout.__name__.strip("_"),
                        "grid": grid,
                        "particles": b.particles.n,
                        "compile_s": b.compile_s,
                        "build_s": b.build_s,
                        "warmup_s": t_warm,
                    }
                )
            b = built_cache[lkey]
            err, r = measure(b, c_max, cfl)
            walls = [r.wall_s]
            for _ in range(repeats - 1):  # wall time: the best of a few runs (shared machines are noisy)
                walls.append(measure(b, c_max, cfl)[1].wall_s)
            r.wall_s = min(walls)
            row = {
                "case": name,
                "setting": setting_name(grid, c_max, cfl),
                "error": float(err) if math.isfinite(err) else None,
                "wall_s": r.wall_s,
                "grid": grid,
                "c_max": c_max,
                "cfl": cfl,
                "particles": r.particles,
                "steps": r.steps,
                "dt_min": r.dt_min,
                "dt_max": r.dt_max,
                "scale_min": r.scale_min,
                "diverged": r.diverged,
                "error_experiment": (getattr(r, "detail", None) or {}).get("error_experiment"),
                "detail": getattr(r, "detail", None),
            }
            results[key] = row
            rows.append({**row, "sweep": sweep})
            exp = (
                "" if row["error_experiment"] is None else f"  vs experiment {_pct(row['error_experiment'])}"
            )
            log(
                f"  {name:14s} {row['setting']:32s} error {_pct(row['error']):>9s}  wall {r.wall_s:7.2f} s  "
                f"{r.steps:6d} steps  {r.particles:6d} particles{exp}"
            )
        # free the layouts of this case that no later case shares
        for lk in [k for k in built_cache if k[0] == layout.__name__]:
            later = [n for n in names[names.index(name) + 1 :] if CASES[n][1] is layout]
            if not later:
                built_cache.pop(lk).close()
    for b in built_cache.values():
        b.close()
    return {
        "backend": backend,
        "quick": quick,
        "rows": rows,
        "bound_price": bound_price(rows),
        "layouts": layouts,
        "references": references,
        "wave_speeds": {n: CASES[n][0].wave_speed for n in names},
        "total_s": time.perf_counter() - t_start,
        "repeats": repeats,
    }


def bound_price(rows: list[dict]) -> list[dict]:
    """Per case, each c_max row against the unbounded row of the same grid and CFL: the error it
    adds and the wall time it saves."""
    out = []
    for r in rows:
        if r["sweep"] != "c_max" or r["c_max"] is None:
            continue
        ref = next(
            (q for q in rows if q["case"] == r["case"] and q["sweep"] == "c_max" and q["c_max"] is None), None
        )
        if ref is None:
            continue
        e, e0 = r["error"], ref["error"]
        out.append(
            {
                "case": r["case"],
                "c_max": r["c_max"],
                "error": e,
                "error_unbounded": e0,
                "error_added": None if e is None or e0 is None else e - e0,
                "wall_s": r["wall_s"],
                "wall_s_unbounded": ref["wall_s"],
                "speedup": ref["wall_s"] / r["wall_s"] if r["wall_s"] > 0 else None,
                "step_speedup": ref["steps"] / r["steps"] if r["steps"] else None,
                "steps": r["steps"],
                "steps_unbounded": ref["steps"],
                "steps_saved": 1.0 - r["steps"] / ref["steps"] if ref["steps"] else None,
            }
        )
    return out


def _pct(e) -> str:
    return "diverged" if e is None else f"{100 * e:.3g} %"


def table(report: dict) -> str:
    lines = [
        f"{'case':18s} {'sweep':6s} {'setting':30s} {'error':>10s} {'wall_s':>8s} {'steps':>7s} "
        f"{'particles':>9s}"
    ]
    for r in report["rows"]:
        exp = r.get("error_experiment")
        lines.append(
            f"{r['case']:18s} {r['sweep']:6s} {r['setting']:30s} {_pct(r['error']):>10s} "
            f"{r['wall_s']:8.2f} {r['steps']:7d} {r['particles']:9d}"
            + ("" if exp is None else f"  (vs experiment {_pct(exp)})")
        )
    for ref in report.get("references", []):
        lines.append("")
        lines.append(
            f"{ref['case']}: error against the reference run {ref['setting']} ({ref['particles']} particles, "
            f"{ref['steps']} steps, {ref['wall_s']:.1f} s); front Z at T = "
            + " / ".join(f"{t:g}" for t in ref["T"])
            + ":"
        )
        mm = [Zm for _, Zm in MARTIN_MOYCE[: len(ref["Z"])]]
        lines.append(f"  {'Martin & Moyce':44s} " + " / ".join(f"{z:.3f}" for z in mm))
        lines.append(f"  {'reference ' + ref['setting']:44s} " + " / ".join(f"{z:.3f}" for z in ref["Z"]))
        seen = set()
        for r in report["rows"]:
            d = r.get("detail") or {}
            if r["case"] != ref["case"] or r["setting"] in seen or "Z" not in d:
                continue
            seen.add(r["setting"])
            lines.append(f"  {r['setting']:44s} " + " / ".join(f"{z:.3f}" for z in d["Z"]))
    if report["bound_price"]:
        lines.append("")
        lines.append("price of the wave-speed bound (against c_max = none, same grid and CFL):")
        lines.append(
            f"{'case':18s} {'c_max':>6s} {'error':>10s} {'unbounded':>10s} {'steps':>13s} "
            f"{'fewer steps':>11s} {'wall speedup':>12s}"
        )
        for p in report["bound_price"]:
            sp = "-" if p["speedup"] is None else f"{p['speedup']:.2f}x"
            lines.append(
                f"{p['case']:18s} {p['c_max']:6g} {_pct(p['error']):>10s} {_pct(p['error_unbounded']):>10s} "
                f"{p['steps']:>6d}/{p['steps_unbounded']:<6d} {p['step_speedup']:10.2f}x {sp:>12s}"
            )
    return "\n".join(lines)


def _has_reference(rows: list[dict]) -> bool:
    return any((r.get("detail") or {}).get("error_against") == "reference" for r in rows)


def plot(report: dict, path) -> None:
    """Log-log error against wall time (left) and against particle-steps (right, the machine-
    independent cost): one colour per case, marker per sweep; the grid sweep joined by a line,
    c_max points labelled with their value; a case's grid sweep against an experiment, where it
    has one, dashed with open markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(13, 5.5), dpi=110, sharey=True)
    markers = {"grid": "o", "c_max": "s", "cfl": "^"}
    cases = list(dict.fromkeys(r["case"] for r in report["rows"]))
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, xkey in zip(axes, ("wall", "work"), strict=True):
        for i, case in enumerate(cases):
            col = colors[i % len(colors)]
            for sweep, mk in markers.items():
                pts = [r for r in report["rows"] if r["case"] == case and r["sweep"] == sweep and r["error"]]
                if not pts:
                    continue
                if xkey == "wall":
                    xs = [max(r["wall_s"], 1e-3) for r in pts]
                else:
                    xs = [max(r["steps"] * r["particles"], 1) for r in pts]
                e = [max(r["error"], 1e-6) for r in pts]
                ax.plot(
                    xs,
                    e,
                    marker=mk,
                    color=col,
                    linestyle="-" if sweep == "grid" else "none",
                    label=(case + (" vs reference run" if _has_reference(pts) else ""))
                    if sweep == "grid"
                    else None,
                    markerfacecolor=col if sweep != "c_max" else "white",
                )
                if sweep == "c_max":
                    for r, xi, ei in zip(pts, xs, e, strict=True):
                        ax.annotate(
                            "none" if r["c_max"] is None else f"{r['c_max']:g}",
                            (xi, ei),
                            fontsize=7,
                            xytext=(3, 3),
                            textcoords="offset points",
                            color=col,
                        )
            exp = [
                r
                for r in report["rows"]
                if r["case"] == case and r["sweep"] == "grid" and r.get("error_experiment")
            ]
            if exp:  # the grid sweep's error against the experiment, dashed (validation, not verification)
                xs = [
                    max(r["wall_s"], 1e-3) if xkey == "wall" else max(r["steps"] * r["particles"], 1)
                    for r in exp
                ]
                ax.plot(
                    xs,
                    [max(r["error_experiment"], 1e-6) for r in exp],
                    marker="o",
                    color=col,
                    linestyle="--",
                    markerfacecolor="white",
                    label=f"{case} vs experiment",
                )
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
        ax.set_xlabel(
            "wall time of the rollout (s)" if xkey == "wall" else "particle-steps (particles x steps)"
        )
    axes[0].set_ylabel("relative error")
    axes[0].legend(fontsize=8)
    fig.suptitle(
        "Error against run time: o grid sweep (line), \u25a1 c_max sweep (label: c_max in m/s), "
        "\u25b3 CFL sweep",
        fontsize=10,
    )
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
