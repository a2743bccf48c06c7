"""Material table, elastic constants, wave speed and the wave-speed bound.

Pure numpy; no taichi. Everything is SI (Pa, kg/m^3, m/s).
"""

from __future__ import annotations

import numpy as np

#: The six simulator material models, always in this order (ids are the indices).
MATERIALS: tuple[str, ...] = ("elastic", "plastic", "metal", "sand", "fluid", "rigid")
MATERIAL_ID: dict[str, int] = {m: i for i, m in enumerate(MATERIALS)}
ELASTIC, PLASTIC, METAL, SAND, FLUID, RIGID = range(6)

#: Accepted input ranges (validate rejects values outside), and the safe ranges the solver clamps to.
E_MIN, E_MAX = 0.0, float("inf")  # E must be > 0
NU_MIN, NU_MAX = -1.0, 0.5  # open interval
RHO_MIN = 0.0  # rho must be > 0
#: The solver keeps nu below 0.5 - NU_DELTA (lambda is infinite at 0.5).
NU_DELTA = 1e-3
NU_SAFE_MAX = NU_MAX - NU_DELTA
NU_SAFE_MIN = -0.99
RHO_SAFE_MIN = 1e-2
E_SAFE_MIN = 1e-3

#: Default c_max (m/s) of the wave-speed bound. See README "Wave-speed bound".
DEFAULT_C_MAX = 30.0
#: How c_max bounds the stiffness (`sim.bound`): "shared", one scale s for every deformable
#: particle (the paper's rule: every ratio of stiffnesses kept); "clamp", each particle scaled
#: only as far as its own wave speed needs (soft materials keep their E next to stiff ones).
BOUND_MODES = ("shared", "clamp")
#: Small epsilon of the bound formula.
BOUND_EPS = 1e-12

#: Defaults for a material when neither the scene nor the predictor gives values.
DEFAULT_PROPS: dict[str, tuple[float, float, float]] = {
    "elastic": (1.0e5, 0.3, 1000.0),
    "plastic": (5.0e5, 0.35, 1500.0),
    "metal": (2.0e11, 0.29, 7850.0),
    "sand": (3.5e7, 0.3, 1600.0),
    "fluid": (2.0e6, 0.3, 1000.0),
    "rigid": (1.0e10, 0.3, 1000.0),
}


def check_values(material=None, E=None, nu=None, rho=None) -> None:
    """Raise ValueError unless each given value is allowed: material one of MATERIALS,
    E > 0, -1 < nu < 0.5, rho > 0 (None: not given, not checked)."""
    if material is not None and material not in MATERIALS:
        raise ValueError(f"material must be one of {', '.join(MATERIALS)}")
    if E is not None and not E > 0:
        raise ValueError("E must be > 0")
    if nu is not None and not -1.0 < nu < 0.5:
        raise ValueError("nu must be in (-1, 0.5)")
    if rho is not None and not rho > 0:
        raise ValueError("rho must be > 0")


def lame(E, nu):
    """Lamé parameters (mu, lambda) from Young's modulus E (Pa) and Poisson's ratio nu."""
    E = np.asarray(E, dtype=np.float64)
    nu = np.asarray(nu, dtype=np.float64)
    mu = E / (2.0 * (1.0 + nu))
    lam = E * nu / ((1.0 + nu) * (1.0 - 2.0 * nu))
    return mu, lam


def stiffness_factor(nu) -> np.ndarray:
    """(lambda + 2 mu) / E = (1 - nu) / ((1 + nu)(1 - 2 nu)), float64 (elementwise)."""
    nu = np.asarray(nu, dtype=np.float64)
    return (1.0 - nu) / ((1.0 + nu) * (1.0 - 2.0 * nu))


def wave_speed_sq(E, nu, rho, factor=None):
    """P-wave speed squared c^2 = (lambda + 2 mu) / rho = E (1 - nu) / ((1 + nu)(1 - 2 nu) rho),
    in m^2/s^2, float64 (elementwise). The one home of this formula: the MPM time step, the
    wave-speed bound (shared and clamp) and the timeline's schedule all use it. `factor`: a
    precomputed stiffness_factor(nu) (callers that keep nu fixed over many calls)."""
    f = stiffness_factor(nu) if factor is None else factor
    c2 = np.asarray(E, dtype=np.float64) * f
    c2 /= np.asarray(rho, dtype=np.float64)
    return c2


def max_wave_speed_sq(E, nu, rho, material=None, factor=None) -> float:
    """max_j c_j^2 (m^2/s^2) over the particles that carry stress on the MPM grid: rigid particles
    (material == RIGID) are left out; 0.0 when none is left."""
    E = np.asarray(E)
    if E.size == 0:
        return 0.0
    keep = None if material is None else np.asarray(material) != RIGID
    if keep is None or keep.all():
        return float(np.max(wave_speed_sq(E, nu, rho, factor)))
    if not keep.any():
        return 0.0
    # every particle's c^2 (a rigid particle's values may be anything), the max over the others:
    # the same value as over the others gathered, without the gathers (it runs every step of a
    # smoothing timeline)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        c2 = wave_speed_sq(E, nu, rho, factor)
    return float(np.max(c2, where=keep, initial=-np.inf))


def scale_for(c2, c_max: float):
    """min(1, c_max^2 / (c^2 + eps)): the stiffness scale that brings wave speed c down to c_max
    (elementwise on arrays)."""
    return np.minimum(1.0, c_max * c_max / (c2 + BOUND_EPS))


def clamp_scales(E, nu, rho, c_max: float, factor=None) -> np.ndarray:
    """Per-particle scales s_p = scale_for(c_p^2) of the "clamp" bound (float64). `factor`: a
    precomputed stiffness_factor(nu), as in wave_speed_sq."""
    nu64 = None if factor is not None else np.asarray(nu, dtype=np.float64)
    return scale_for(wave_speed_sq(np.asarray(E, dtype=np.float64), nu64, rho, factor), c_max)


def bound_scale(E, nu, rho, c_max: float | None) -> float:
    """The shared stiffness scale s = min(1, c_max^2 / (max_j c_j^2 + eps)); 1.0 when c_max is None."""
    if c_max is None:
        return 1.0
    E = np.asarray(E)
    if E.size == 0:
        return 1.0
    return float(scale_for(float(np.max(wave_speed_sq(E, nu, rho))), c_max))


def derived_defaults(material: str, E: float, nu: float, rho: float) -> dict[str, float]:
    """Documented defaults for the per-part extras, derived from E, nu, rho.

    - plastic: yield stress 1e-3·E (low: clay, dough deform permanently under small loads);
    - metal: yield stress 2e-3·E (about 400 MPa for steel), linear hardening 0.1;
    - sand: friction angle 30 degrees;
    - fluid: dynamic viscosity 1e-3 Pa·s (water) unless set.
    """
    out = {"yield_stress": 0.0, "friction_angle": 30.0, "viscosity": 0.0, "hardening": 0.0}
    if material == "plastic":
        out["yield_stress"] = 1e-3 * E
    elif material == "metal":
        out["yield_stress"] = 2e-3 * E
        out["hardening"] = 0.1
    elif material == "fluid":
        out["viscosity"] = 1e-3
    return out
