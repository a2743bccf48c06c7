"""MPMSimulation: the numpy-facing side of the MPM solver (Model / State / Control).

Model: rest volume, object / part ids, per-particle friction, yield stress, hardening modulus,
Drucker–Prager alpha, viscosity, the grid. State: x, v, C, F, q (plastic state) and the material
the state was last stepped with. Control: engine.control.Control, uploaded only when it changed.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from .. import domain as _domain
from ..control import ContactInfo, Control, safe_values
from ..fields import Fields, ParticleSet
from ..materials import FLUID, MATERIAL_ID, MATERIALS, METAL, RIGID, max_wave_speed_sq, stiffness_factor
from ..runtime import init_taichi
from ..scene import Scene
from ..simulation import MPMState
from .slots import (
    EX_DP_ALPHA,
    EX_HARDENING,
    EX_VISCOSITY,
    EX_YIELD,
    EXTRA_SIZE,
    RED_BAD,
    RED_HI,
    RED_LO,
    RED_V2,
)

#: The term max_dt adds to the speeds so that a scene at rest gets a finite dt, m/s.
SPEED_EPS = 1e-12
#: Stands for "no bound" among advance()'s float64 arguments.
_FAR = 1e300
_ADV_NAMES = ("done", "bad", "collapsed", "limit", "event")


@dataclass(frozen=True)
class Advance:
    """What MPMSimulation.advance did: the time reached, the last dt (prev_dt when no step was
    taken), the steps taken, their smallest and largest dt, how it stopped ("done": t_next
    reached; "bad": the last step left a non-finite particle; "collapsed": the CFL dt fell to the
    floor, no step taken there; "limit": max_steps taken; "event": the controller has something
    to do at the next step's start, not taken), and each step's start time and dt (float64)."""

    t: float
    prev_dt: float | None
    steps: int
    dt_min: float
    dt_max: float
    status: str
    step_t: np.ndarray
    step_dt: np.ndarray


#: Fitted domain padding (fractions of the objects' largest extent): engine.domain's.
DOMAIN_PAD_SIDE = _domain.PAD_SIDE
DOMAIN_PAD_TOP = _domain.PAD_TOP
#: Default yield stress / E when a part gives none (engine.materials.derived_defaults).
DEFAULT_YIELD_STRAIN = {"plastic": 1e-3, "metal": 2e-3}


def fit_domain(
    x: np.ndarray, spacing: float, scene: Scene, domain: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """scene.sim.domain, else `domain` (the box the particles were filled for, ParticleSet.domain),
    else the box engine.domain fits around the particles (+- spacing/2): one rule, engine.domain."""
    box = _domain.solver_domain(x, spacing, scene, domain)
    return box[0], box[1]


#: Control arrays compared by value every step (one byte per particle: a memcmp-speed pass),
#: so that a material or pin switch made in place in a handed-over Control still takes effect.
_BY_VALUE = frozenset({"material", "pinned"})


def _equal(a, ref: np.ndarray) -> bool:
    """np.array_equal(a, ref), as one memcmp when the dtypes agree (about 15x faster at a few
    thousand particles: it runs every step for the material and the pins)."""
    a = np.asarray(a)
    if a.shape != ref.shape:
        return False
    if a.dtype == ref.dtype:
        return a.tobytes() == ref.tobytes()
    return bool(np.array_equal(a, ref))


def _identity_quats(n: int) -> np.ndarray:
    q = np.zeros((n, 4), np.float32)
    q[:, 0] = 1.0
    return q


def _dp_alpha(phi_deg: np.ndarray) -> np.ndarray:
    """Drucker–Prager cone coefficient alpha = sqrt(2/3) 2 sin(phi) / (3 - sin(phi))."""
    phi = np.where(phi_deg > 0, phi_deg, 30.0)
    s = np.sin(np.radians(phi))
    return (math.sqrt(2.0 / 3.0) * 2.0 * s / (3.0 - s)).astype(np.float32)


class MPMSimulation:
    """3D MLS-MPM simulation of one scene. See engine/simulation.py for the shared API."""

    def __init__(
        self,
        particles: ParticleSet,
        fields: Fields,
        scene: Scene,
        materials_used=None,
        arch: str = "auto",
    ):
        self.backend = init_taichi(arch)
        from .solver import PAD, MPMSolver

        self.particles = particles
        self.scene = scene
        self.n = particles.n
        if self.n == 0:
            raise ValueError("the scene has no particles")
        mats = {int(m) for m in np.unique(fields.material)}
        for m in materials_used or ():
            mats.add(MATERIAL_ID[m] if isinstance(m, str) else int(m))
        self.materials = mats
        self.cfl = float(scene.sim.cfl)
        x = np.ascontiguousarray(particles.x, dtype=np.float32)
        lo, hi = fit_domain(x, float(particles.spacing), scene, particles.domain)
        dx = _domain.cell_size(np.stack([lo, hi]), float(particles.spacing), scene.sim, x)
        cells = np.maximum(np.ceil((hi - lo) / dx - 1e-6).astype(int), 1)
        self.domain = (lo, lo + cells * dx)
        shape = tuple(int(c) + 2 * PAD + 1 for c in cells)
        origin = lo - PAD * dx
        self.dx = dx
        self.grid_shape = shape

        # Per-object values from the scene.
        n_obj = len(particles.object_names)
        friction = np.full(n_obj, 0.5, dtype=np.float32)
        velocity = np.zeros((n_obj, 3), dtype=np.float32)
        for i, name in enumerate(particles.object_names):
            spec = scene.object(name)
            if spec is not None:
                friction[i] = float(spec.friction)
                velocity[i] = np.asarray(spec.velocity, dtype=np.float32)
        obj = np.asarray(particles.object, dtype=np.int32)
        fric_p = friction[obj]
        uniform = float(fric_p[0]) if np.all(fric_p == fric_p[0]) else None

        # CPU: constitutive update in parallel, scatter on one thread without atomics (faster
        # there); GPU: one fused parallel P2G with atomics.
        self.solver = MPMSolver(
            self.n,
            shape,
            origin,
            dx,
            mats,
            n_obj,
            bool(scene.sim.ground),
            uniform,
            serial_scatter=self.backend == "cpu",
        )
        s = self.solver
        x = np.clip(x, np.asarray(s.x_min, np.float32), np.asarray(s.x_max, np.float32))
        s.x.from_numpy(x)
        s.v.from_numpy(np.ascontiguousarray(velocity[obj]))
        s.C.from_numpy(np.zeros((self.n, 3, 3), np.float32))
        s.F.from_numpy(np.tile(np.eye(3, dtype=np.float32), (self.n, 1, 1)))
        s.q.from_numpy(np.zeros(self.n, np.float32))
        s.rq.from_numpy(_identity_quats(self.n))
        s.vol0.from_numpy(np.ascontiguousarray(particles.volume, dtype=np.float32))
        s.fric.from_numpy(fric_p)
        s.body.from_numpy(obj)
        # Extras: yield stress and hardening modulus in Pa, from the fields (not scaled by the
        # wave-speed bound: under a given load the stress, not the strain, is what the bound keeps,
        # and an impact's stress rho c v drops with c, so yes/no-yield stays as in reality),
        # Drucker–Prager alpha, viscosity.
        E0 = np.maximum(np.asarray(fields.E, np.float64), 1e-12)
        ys = np.asarray(fields.yield_stress, np.float64)
        default_ys = np.where(
            fields.material == METAL, DEFAULT_YIELD_STRAIN["metal"], DEFAULT_YIELD_STRAIN["plastic"]
        )
        yield_stress = np.where(ys > 0, ys, default_ys * E0)
        extra = np.zeros((self.n, EXTRA_SIZE), np.float32)
        extra[:, EX_YIELD] = yield_stress
        extra[:, EX_HARDENING] = np.asarray(fields.hardening, np.float64) * E0
        extra[:, EX_DP_ALPHA] = _dp_alpha(np.asarray(fields.friction_angle, np.float64))
        extra[:, EX_VISCOSITY] = np.maximum(np.asarray(fields.viscosity, np.float64), 0.0)
        s.extra.from_numpy(extra)
        self._viscosity = extra[:, EX_VISCOSITY].copy()
        s.acc.from_numpy(np.zeros((self.n, 3), np.float32))
        s.imp.from_numpy(np.zeros((self.n, 3), np.float32))
        s.pin.from_numpy(np.zeros(self.n, np.int32))

        self._mat_last = np.asarray(fields.material, dtype=np.int8).copy()
        s.mat.from_numpy(self._mat_last.astype(np.int32))
        E, nu, rho = safe_values(fields.E, fields.nu, fields.rho)
        s.prm.from_numpy(np.ascontiguousarray(np.stack([E, nu, rho], axis=1)))
        self._n_rigid = int(np.count_nonzero(self._mat_last == RIGID))
        # Control cache: the last uploaded arrays (uploads happen only on change).
        self._c_raw: dict[str, np.ndarray | None] = {"E": None, "nu": None, "rho": None}
        self._c2 = 0.0  # max P-wave speed^2 over stress-carrying particles, m^2/s^2
        self._pending_c2: tuple | None = None  # ((E, nu, rho, material), safe values, c2) of max_dt
        self._fac: tuple | None = None  # (a control's nu array, stiffness factor of its safe values)
        self._visc_limit = math.inf
        self._pin_raw: np.ndarray | None = None
        self._ident: dict[str, object] = {}  # key -> the array object known to hold those values
        self._g_obj: object = None
        self._g3 = (0.0, 0.0, 0.0)
        self._gn_obj: object = None  # max_dt: the gravity array whose norm _gn is
        self._gn = 0.0
        self._has_pin = 0
        self._acc_raw: np.ndarray | None = None
        self._has_accel = 0
        self._acc_max = 0.0
        self._update_wave_speed(E, nu, rho, self._mat_last)
        self._box = (0, 0, 0, 1, 1, 1)
        self._v2 = 0.0
        self._bad = False
        s.read_reductions()
        s.reduce_all()
        self._read()
        self.steps = 0
        # Compile (or load from the offline cache) every kernel of a step now: a step with
        # dt = 0, the state restored after.
        t0 = time.perf_counter()
        saved = self.get_state()
        warm = Control(
            E=E,
            nu=nu,
            rho=rho,
            material=self._mat_last.copy(),
            gravity=np.zeros(3),
            accel=np.zeros((self.n, 3), np.float32),
            impulse=np.zeros((self.n, 3), np.float32),
            pinned=np.zeros(self.n, bool),
            scale=1.0,
        )
        self.step(warm, 0.0)
        self.set_state(saved)
        self.steps = 0
        self.compile_s = time.perf_counter() - t0
        self.built = {
            "solver": "mpm",
            "materials": [MATERIALS[m] for m in sorted(mats)],
            "mpm_grid": list(shape),
            "dx": dx,
            "domain": [self.domain[0].tolist(), self.domain[1].tolist()],
            "rigid_bodies": int(len(np.unique(obj[self._mat_last == RIGID]))),
            "backend": self.backend,
            "particles": self.n,
            "p2g": "parallel stress + serial scatter" if self.backend == "cpu" else "fused parallel",
        }

    # ------------------------------------------------------------------ control upload
    def _update_wave_speed(self, E, nu, rho, material, c2: float | None = None, factor=None) -> None:
        """The largest wave speed (c2 when max_dt already found it) and the viscous limit.
        factor: stiffness_factor(nu) when known (see _nu_factor)."""
        self._c2 = max_wave_speed_sq(E, nu, rho, material, factor) if c2 is None else c2
        fl = material == FLUID
        if np.any(fl) and np.any(self._viscosity[fl] > 0):
            nu_k = self._viscosity[fl] / rho[fl]
            self._visc_limit = float(self.dx * self.dx / (6.0 * np.max(nu_k)))
        else:
            self._visc_limit = math.inf

    def _nu_factor(self, nu_obj, nus) -> np.ndarray:
        """stiffness_factor(nus) for nus = the safe values of the control's nu array nu_obj, kept
        while controls hand that same array again (a Control's arrays are not changed in place):
        a timeline that smooths E or rho leaves nu as it is, and its wave speed is then found
        without recomputing the factor each step."""
        k = self._fac
        if k is not None and k[0] is nu_obj:
            return k[1]
        f = stiffness_factor(nus)
        self._fac = (nu_obj, f)
        return f

    def _unchanged(self, key: str, arr, ref) -> bool:
        """True when `arr` holds the values `ref` the solver has for `key`: either the very array
        object last found (or uploaded) so, or equal values (then that object is remembered).
        A Control's arrays are not changed in place once handed to the simulation, so a
        controller that hands the same arrays again costs no pass over the particles."""
        if ref is None:
            return False
        if key not in _BY_VALUE and self._ident.get(key) is arr:
            return True
        if _equal(arr, ref):
            self._ident[key] = arr
            return True
        return False

    def _apply_control(self, c: Control) -> None:
        s = self.solver
        mat_changed = not self._unchanged("material", c.material, self._mat_last)
        if mat_changed:
            self._switch_materials(np.asarray(c.material, dtype=np.int8))
            self._ident["material"] = c.material
        changed = mat_changed
        for k in ("E", "nu", "rho"):
            if not self._unchanged(k, getattr(c, k), self._c_raw[k]):
                changed = True
        if changed:
            for k in ("E", "nu", "rho"):
                # kept by reference: a Control's arrays are not changed in place (see Control)
                self._c_raw[k] = getattr(c, k)
                self._ident[k] = getattr(c, k)
            pend = self._pending_c2
            if pend is not None and all(
                a is b for a, b in zip(pend[0], (c.E, c.nu, c.rho, c.material), strict=True)
            ):
                (E, nu, rho), c2 = pend[1], pend[2]  # max_dt saw this very control
            else:
                E, nu, rho = safe_values(c.E, c.nu, c.rho)
                c2 = None
            self._pending_c2 = None
            E, nu, rho = (np.ascontiguousarray(a, dtype=np.float32) for a in (E, nu, rho))
            s.set_prm(E, nu, rho)
            c2 = c2 if not mat_changed else None
            f = self._nu_factor(c.nu, nu) if c2 is None else None
            self._update_wave_speed(E, nu, rho, self._mat_last, c2, f)
        if not self._unchanged("pinned", c.pinned, self._pin_raw):
            self._pin_raw = np.array(c.pinned, dtype=bool, copy=True)
            self._ident["pinned"] = c.pinned
            self._has_pin = int(np.any(self._pin_raw))
            s.pin.from_numpy(self._pin_raw.astype(np.int32))
        if not self._unchanged("accel", c.accel, self._acc_raw):
            self._acc_raw = np.array(c.accel, dtype=np.float32, copy=True).reshape(self.n, 3)
            self._ident["accel"] = c.accel
            self._has_accel = int(np.any(self._acc_raw))
            self._acc_max = (
                float(np.sqrt(np.max(np.sum(self._acc_raw**2, axis=1)))) if self._has_accel else 0.0
            )
            if self._has_accel:
                s.acc.from_numpy(self._acc_raw)

    def _impulse_zero(self, imp) -> bool:
        """True when the step's impulse is zero (remembered per array object, as above)."""
        if self._ident.get("impulse0") is imp:
            return True
        if not np.any(imp):
            self._ident["impulse0"] = imp
            return True
        return False

    def _switch_materials(self, new: np.ndarray) -> None:
        """Keep the state consistent when particles change material between steps."""
        bad = set(int(m) for m in np.unique(new)) - self.materials
        if bad:
            names = ", ".join(MATERIALS[m] for m in sorted(bad))
            raise ValueError(f"material(s) {names} were not compiled: pass them in materials_used")
        s = self.solver
        old = self._mat_last
        changed = old != new
        F = s.F.to_numpy()
        q = s.q.to_numpy()
        idx = np.nonzero(changed)[0]
        nm = new[idx]
        I = np.eye(3, dtype=np.float32)
        # fluid: F -> J^(1/3) I (volume kept, shear forgotten)
        k = idx[nm == FLUID]
        if k.size:
            J = np.clip(np.linalg.det(F[k]), 0.2, 1.0)
            F[k] = np.cbrt(J)[:, None, None] * I
        # elastic and rigid: the current shape becomes the rest shape
        k = idx[(nm == MATERIAL_ID["elastic"]) | (nm == RIGID)]
        if k.size:
            F[k] = I
        # plastic / metal / sand keep F: the next step's return mapping projects it onto the
        # yield surface. From rigid, F is already I.
        q[idx] = 0.0
        s.F.from_numpy(F)
        s.q.from_numpy(q)
        if k.size:
            rot = s.rq.to_numpy()
            rot[k] = (1.0, 0.0, 0.0, 0.0)
            s.rq.from_numpy(rot)
        s.mat.from_numpy(new.astype(np.int32))
        self._mat_last = new.copy()
        self._n_rigid = int(np.count_nonzero(new == RIGID))
        if np.any(nm == RIGID):
            # the new rigid bodies start with the rigid part of their current motion
            s.rigid(0.0, self._has_pin)

    # ------------------------------------------------------------------ API
    def max_dt(self, control: Control) -> float:
        """CFL dt = cfl dx / (c + vmax), c the largest P-wave speed of the control's effective
        values (rigid particles carry no stress and are left out), vmax the largest over the
        particles of max(|v|, dx |C|_F), so that dt |C| <= cfl too and the update
        F <- (I + dt C) F never inverts F; also keeps the displacement from gravity and accel
        within cfl dx per step and the viscous diffusion limit."""
        c2, cap = self._cfl_terms(control)
        vmax = math.sqrt(max(self._v2, 0.0))
        dt = self.cfl * self.dx / (math.sqrt(c2) + vmax + SPEED_EPS)
        return float(min(dt, cap))

    def _cfl_terms(self, control: Control) -> tuple[float, float]:
        """(c^2, the bound on dt from gravity, accel and viscosity) of max_dt."""
        E, nu, rho = control.E, control.nu, control.rho
        same = all(self._unchanged(k, getattr(control, k), self._c_raw[k]) for k in ("E", "nu", "rho"))
        same = same and self._unchanged("material", control.material, self._mat_last)
        if same:
            c2 = self._c2
        else:
            Es, nus, rhos = safe_values(E, nu, rho)
            c2 = max_wave_speed_sq(Es, nus, rhos, control.material, self._nu_factor(nu, nus))
            # the step that follows with this very control reuses the safe values and c2
            self._pending_c2 = ((E, nu, rho, control.material), (Es, nus, rhos), c2)
        g = control.gravity
        if self._gn_obj is not g:
            self._gn_obj, self._gn = g, float(np.linalg.norm(np.asarray(g, dtype=np.float64)))
        acc = self._gn
        if self._unchanged("accel", control.accel, self._acc_raw):
            acc += self._acc_max
        else:
            acc += float(np.sqrt(np.max(np.sum(np.asarray(control.accel) ** 2, axis=1))))
        cap = math.sqrt(2.0 * self.cfl * self.dx / acc) if acc > 0 else math.inf
        return c2, min(cap, self._visc_limit)

    def _gravity(self, control: Control) -> tuple[float, float, float]:
        g = control.gravity
        if self._g_obj is not g:
            gg = np.asarray(g, dtype=np.float64).reshape(3)
            self._g_obj, self._g3 = g, (float(gg[0]), float(gg[1]), float(gg[2]))
        return self._g3

    def step(self, control: Control, dt: float) -> None:
        """Advance by dt seconds with this step's control: one kernel launch (engine/mpm/solver.py
        `step`), which also returns the reductions the next max_dt needs. No I/O. A state with
        a non-finite particle (finite() False) is not stepped: FloatingPointError."""
        self._check_finite()
        s = self.solver
        self._apply_control(control)
        dt = float(dt)
        imp = control.impulse
        has_imp = not self._impulse_zero(imp)
        if has_imp:
            s.imp.from_numpy(np.ascontiguousarray(imp, dtype=np.float32).reshape(self.n, 3))
        g3 = self._gravity(control)
        has_rigid = int(s.has_rigid and self._n_rigid > 0)
        r = s.step(dt, g3, self._box, self._has_accel, self._has_pin, has_rigid, has_imp)
        self._read(r)
        self.steps += 1

    def _check_finite(self) -> None:
        """A particle at a NaN position has no grid cell: stepping it would write outside the
        grid."""
        if self._bad:
            raise FloatingPointError(
                "the state has a non-finite particle position or velocity (finite() is False): "
                "it cannot be stepped; restore a finite state (set_state) first"
            )

    def can_advance(self, control: Control) -> bool:
        """Whether advance() runs with this control: the one-thread CPU step (engine/mpm/solver.py
        `steps`) and no impulse."""
        return self.solver.can_advance() and self._impulse_zero(control.impulse)

    def advance(
        self,
        control: Control,
        t: float,
        t_next: float,
        prev_dt: float | None,
        *,
        growth: float,
        dt_floor: float,
        split_eps: float,
        end_tol: float,
        max_steps: int | None = None,
        t_limit: float = math.inf,
        time_tol: float = 0.0,
        watch: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Advance:
        """Steps with this one control from t towards t_next in one launch, each dt chosen on the
        device as engine/rollout.py chooses it on the host (the trial min(t_next - t, growth x
        the last dt) split evenly over the time left, and the CFL dt of max_dt where smaller; the
        same float64 operations, so the same steps). Stops at t_next, after a step that leaves
        a non-finite particle (status "bad"), before a step whose CFL dt is at or below dt_floor
        ("collapsed": no step there), or after max_steps ("limit"; None and at most: the
        solver's STEPS_LOG).
        It also stops before a step ("event") that would start at or past t_limit (t_limit <=
        t + time_tol max(1, |t|)), and, with watch = (allow_pair (O, O) bool, allow_ground (O,)
        bool) over the scene's O objects, before a step whose start finds a contact (as
        contacts() gives it) of objects a and b with allow_pair[a, b] False or of object b with
        the ground with allow_ground[b] False. The steps' start times and dts come back in
        step_t, step_dt. Only where can_advance(control)."""
        from .solver import (
            ADV_DT_MAX,
            ADV_DT_MIN,
            ADV_PREV_DT,
            ADV_RED,
            ADV_STATUS,
            ADV_STEPS,
            ADV_T,
            STEPS_LOG,
        )

        self._check_finite()
        s = self.solver
        self._apply_control(control)
        c2, cap = self._cfl_terms(control)
        has_rigid = int(s.has_rigid and self._n_rigid > 0)
        allow = None
        if watch is not None:
            nb, n_obj = s.n_bodies, len(self.particles.object_names)
            pair = np.ones((nb, nb), np.int32)
            pair[:n_obj, :n_obj] = np.asarray(watch[0], dtype=bool)
            ground = np.ones(nb, np.int32)
            ground[:n_obj] = np.asarray(watch[1], dtype=bool)
            allow = (pair, ground)
        r = s.advance(
            self._gravity(control), self._box, self._has_accel, self._has_pin, has_rigid,
            self._v2, float(t), float(t_next), -1.0 if prev_dt is None else float(prev_dt), -1.0,
            self.cfl * self.dx, math.sqrt(c2), min(cap, _FAR), float(dt_floor), float(growth),
            float(split_eps), SPEED_EPS, float(end_tol), STEPS_LOG if max_steps is None else int(max_steps),
            False, min(float(t_limit), _FAR), float(time_tol), allow, self._z_touch(),
            bool(self.scene.sim.ground),
        )  # fmt: skip
        k = int(r[ADV_STEPS])
        if k:
            self._read(r[ADV_RED : ADV_RED + 8])
            self.steps += k
        status = _ADV_NAMES[int(r[ADV_STATUS])]
        step_t, step_dt = s.step_log(k)
        return Advance(
            t=float(r[ADV_T]),
            prev_dt=float(r[ADV_PREV_DT]) if k else prev_dt,
            steps=k,
            dt_min=float(r[ADV_DT_MIN]) if k else math.inf,
            dt_max=float(r[ADV_DT_MAX]) if k else 0.0,
            status=status,
            step_t=step_t,
            step_dt=step_dt,
        )

    def _read(self, r=None) -> None:
        """Active box, max speed and the non-finite flag from the reductions r (read them from
        the device when None)."""
        if r is None:
            r = self.solver.read_reductions()
        shape = self.grid_shape
        lo = [max(int(r[RED_LO + d]) - 1, 0) for d in range(3)]
        hi = [min(int(r[RED_HI + d]) + 4, shape[d]) for d in range(3)]
        if any(h <= l for l, h in zip(lo, hi, strict=True)):
            lo, hi = [0, 0, 0], list(shape)
        self._box = (lo[0], lo[1], lo[2], hi[0], hi[1], hi[2])
        self._v2 = float(r[RED_V2])
        self._bad = bool(r[RED_BAD] > 0) or not math.isfinite(self._v2)

    def get_state(self) -> MPMState:
        """Copies of the state arrays (engine.simulation.MPMState: x, v, C, F, q, rot, material)."""
        s = self.solver
        return MPMState(
            x=s.x.to_numpy(),
            v=s.v.to_numpy(),
            C=s.C.to_numpy(),
            F=s.F.to_numpy(),
            q=s.q.to_numpy(),
            rot=s.rq.to_numpy(),
            material=self._mat_last.copy(),
        )

    def set_state(self, state: MPMState | Mapping) -> None:
        """Restore a state returned by get_state() (or a mapping with its keys)."""
        if not isinstance(state, MPMState):
            state = MPMState.from_mapping(state)
        s = self.solver
        s.x.from_numpy(np.ascontiguousarray(state.x, dtype=np.float32))
        s.v.from_numpy(np.ascontiguousarray(state.v, dtype=np.float32))
        s.C.from_numpy(np.ascontiguousarray(state.C, dtype=np.float32))
        s.F.from_numpy(np.ascontiguousarray(state.F, dtype=np.float32))
        s.q.from_numpy(np.ascontiguousarray(state.q, dtype=np.float32))
        s.rq.from_numpy(np.ascontiguousarray(state.rot, dtype=np.float32))
        mat = np.asarray(state.material, dtype=np.int8)
        if not np.array_equal(mat, self._mat_last):
            self._mat_last = mat.copy()
            s.mat.from_numpy(mat.astype(np.int32))
            self._n_rigid = int(np.count_nonzero(mat == RIGID))
            self._c_raw = {"E": None, "nu": None, "rho": None}
            self._ident.clear()
        s.read_reductions()
        s.reduce_all()
        self._read()

    def positions(self) -> np.ndarray:
        """(N, 3) float32 particle positions, m."""
        return self.solver.x.to_numpy()

    def velocities(self) -> np.ndarray:
        """(N, 3) float32 particle velocities, m/s."""
        return self.solver.v.to_numpy()

    def finite(self) -> bool:
        """False once a position or velocity is NaN/inf (checked in every G2P)."""
        return not self._bad

    def _z_touch(self) -> float:
        """Height below which a particle touches the ground, m: dx + spacing / 2."""
        return self.dx + 0.5 * float(self.particles.spacing)

    def contacts(self) -> ContactInfo:
        """Per object: touching the ground (a particle within dx + spacing/2 of z = 0) and the
        objects whose particles are within about two grid cells. A state with a non-finite
        particle (finite() False) touches nothing: its cells are not defined."""
        n_obj = len(self.particles.object_names)
        if self._bad:
            return ContactInfo(ground=np.zeros(n_obj, bool), touching=[set() for _ in range(n_obj)])
        s = self.solver
        touch_all, ground_all = s.contacts(self._z_touch())
        ground = ground_all[:n_obj].astype(bool)
        if not self.scene.sim.ground:
            ground[:] = False
        touch = touch_all[:n_obj, :n_obj]
        touch = (touch + touch.T) > 0
        np.fill_diagonal(touch, False)
        return ContactInfo(
            ground=ground, touching=[set(np.nonzero(touch[i])[0].tolist()) for i in range(n_obj)]
        )

    def close(self) -> None:
        """Drop the Taichi arrays (the simulation cannot be used afterwards)."""
        self.solver.destroy()
