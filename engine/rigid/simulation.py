"""XPBD rigid-body solver for scenes whose objects are all rigid (no MPM grid at all).

After Mueller et al. 2020, "Detailed Rigid Body Simulation with Extended Position Based
Dynamics". One body per object. Per step of length dt:

1. start-of-step control: pinned bodies (any particle pinned pins the body), density edits
   (mass, centre of mass and inertia recomputed), velocity impulses and body accelerations
   (reduced over the body's particles to a force and a torque about the centre of mass);
2. contact candidates, once per step (`_contacts`: bounds grown by 2 dt |v|);
3. n substeps of h = dt / n, each:
   - integrate: v += h (g + a), x += h v, omega += h I^-1 (tau - omega x I omega),
     q += h/2 [omega, 0] q, normalized;
   - positions: each penetrating contact c = n.(p_a - p_b) < 0, in turn (Gauss-Seidel), gets
     dlambda = -c / (w_a + w_b) with w = 1/m + (r x n)^T I^-1 (r x n) (rigid contact, alpha = 0);
     static friction then cancels the contact's tangential motion over the substep if the
     tangential multiplier stays below mu * lambda_n (each contact group -- a body against a
     plane or another body -- is pushed and held first at its centroid, then per contact);
   - recover v = (x - x_prev) / h, omega = 2 vec(q q_prev^-1) / h;
   - velocities, per contact group that pushed: restitution (at the group's centroid, so a face
     landing flat bounces without spin) dv = n (-v_n + max(-e v~_n, 0)) with
     v~_n the normal velocity before the substep and e = 0 when |v_n| <= 2 |g| h (our normal n
     points from b into a, so approaching is v_n < 0: the paper's min with its opposite sign);
     then dynamic friction dv = -v_t/|v_t| min(h mu |f_n|, |v_t|). The friction bound is
     applied to the impulse, as Coulomb's law for any mass: min(mu j_n, |v_t| / w_t), where
     j_n = lambda_n / h + (the restitution impulse just applied) is the contact's whole normal
     impulse of the substep (h |f_n| with f_n = lambda_n / h^2, plus the velocity pass's share,
     which carries part of the support when friction tilts a sliding body; leaving it out
     made sliding distances 4% (mu 0.3) to 9% (mu 0.6) too long).

Contact coefficients: a body against the ground or a wall uses its own `friction` and
`restitution`; two bodies use the average of the two objects' values. One coefficient serves
as both the static and the dynamic friction.

Time step: `max_dt` keeps every body point within half a particle spacing per step (so
nothing tunnels through a surface one spacing thick) and at most DT_CAP = 1/240 s.

Known limits: Gauss-Seidel passes converge slowly for a light body pressed between a heavy one
and the ground: with STACK_ITERATIONS passes a 10:1 stack creeps about 0.1 mm/s sideways with
friction 0.5, a 100:1 stack about 2 mm/s (more `iterations` reduce it); no joints (a pinned
part pins its whole body); no rolling or spinning resistance beyond what the facets of the
particle hull give.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from .. import domain as _domain
from ..control import ContactInfo as _ControlContactInfo
from ..fields import Fields, ParticleSet
from ..materials import MATERIALS, RIGID
from ..scene import Scene
from ..simulation import RigidState
from ._bodies import BodyGeometry, build_geometry, mass_properties, particle_masses
from ._contacts import (
    BODY,
    GROUND,
    MAX_PER_GROUP,
    PLANES,
    WALL,
    Candidates,
    empty_candidates,
    make_candidates,
    reduce_group,
    surface_candidates,
)
from ._quat import (
    omega_from_quats_py,
    quat_to_mat,
    quat_to_mat_py,
    rotate,
    rotate_by_small_angle,
)

#: Default substeps per step (the paper prefers substeps over iterations).
DEFAULT_SUBSTEPS = 10
#: Position passes per substep while two bodies touch (a stack): one Gauss-Seidel pass carries a
#: heavy body's load to the ground only over several substeps, and the light body between them
#: creeps sideways meanwhile (10:1: 2 mm/s with one pass, 0.1 mm/s with 8); a body alone on the
#: ground or against walls takes one pass.
STACK_ITERATIONS = 8
#: Largest step, s.
DT_CAP = 1.0 / 240.0
#: max_dt keeps every body point moving at most this many particle spacings per step.
MOTION_FRACTION = 0.5


class ContactPoint(NamedTuple):
    """One contact point of a group (a tuple: the solver's loops unpack it in this order)."""

    a: int  #: body index (the first body)
    b: int  #: the other body's index, or a plane's
    ra: tuple  #: contact point relative to a's centre of mass, m (world frame)
    rb: tuple  #: the same relative to b's centre
    n: tuple  #: unit normal, from b towards a
    mu: float  #: Coulomb friction of the pair
    e: float  #: restitution of the pair
    kind: int  #: BODY, GROUND or WALL


@dataclass
class ContactInfo(_ControlContactInfo):
    """Contacts of the last step, by object index; the same record as `engine.control.ContactInfo`
    (ground: (O,) bool, touched the plane z = 0 -- walls do not count; touching: O sets of the
    other objects each one touched) plus `pairs`, the same as {(i, j), i < j}. A contact counts
    when it pushed in any substep of the step."""

    @classmethod
    def from_pairs(cls, ground: np.ndarray, pairs: set[tuple[int, int]]) -> ContactInfo:
        touching: list[set[int]] = [set() for _ in range(len(ground))]
        for i, j in pairs:
            touching[i].add(j)
            touching[j].add(i)
        return cls(np.asarray(ground, dtype=bool).copy(), touching)

    @property
    def pairs(self) -> set[tuple[int, int]]:
        return {(i, j) for i, s in enumerate(self.touching) for j in s if i < j}


def _fitted_domain(x: np.ndarray, spacing: float, ground: bool) -> np.ndarray:
    """(2, 3) box fitted around the particles (bounds +- spacing/2) by engine.domain's rule, the
    one engine.mpm.sim.fit_domain and the fill use."""
    return _domain.fit_domain(_domain.particle_bounds(x, None, 1, spacing), ground)


class RigidSimulation:
    """XPBD rigid bodies, one per object; same driving interface as the MPM `Simulation`.

    particles: the scene's ParticleSet (every particle's material must be rigid).
    fields: its Fields (rho gives the masses). scene: the Scene (gravity, ground, domain, and per
    object friction, restitution, pinned, velocity).
    substeps: XPBD substeps per step. iterations: position passes per substep; None (default):
    one (the paper's choice, as it prefers substeps) unless two bodies touch, then
    STACK_ITERATIONS. domain: (2, 3) box whose faces are walls; default the
    scene's `sim.domain`, else the box `engine.mpm.sim.fit_domain` would fit (the same rule).
    walls: False to drop the domain walls (the ground stays if the scene has it).

    Pinned: a body is static (infinite mass) while any of its particles is pinned (the scene's
    `pinned`, then each step's control.pinned); unpinned, it starts from rest. Density edits in
    control.rho recompute mass, centre of mass and inertia (the particles stay where they are).
    Materials other than rigid are refused here (engine.simulation.make_simulation sends those
    scenes to the MPM solver), and control.material, E, nu and scale are not used.

    Body state (struct of arrays, float64, world frame): body_x (B, 3) centre of mass, m;
    body_q (B, 4) orientation (w, x, y, z) relative to the rest frame; body_v (B, 3) m/s;
    body_omega (B, 3) rad/s; body_pinned (B,) bool.
    """

    def __init__(
        self,
        particles: ParticleSet,
        fields: Fields,
        scene: Scene,
        *,
        substeps: int = DEFAULT_SUBSTEPS,
        iterations: int | None = None,
        domain: np.ndarray | None = None,
        walls: bool = True,
    ) -> None:
        mat = np.asarray(fields.material)
        if mat.size and np.any(mat != RIGID):
            others = sorted({MATERIALS[int(m)] for m in np.unique(mat) if int(m) != RIGID})
            raise ValueError(f"RigidSimulation needs every particle rigid; found {', '.join(others)}")
        if substeps < 1:
            raise ValueError("substeps must be >= 1")
        self.substeps = int(substeps)
        #: position passes per substep (None: 1, or STACK_ITERATIONS while two bodies touch)
        self.iterations = None if iterations is None else max(1, int(iterations))
        self.scene = scene
        self._n = particles.n
        self.spacing = float(particles.spacing)
        self.volume = np.asarray(particles.volume, dtype=np.float64)
        self.surface = np.asarray(particles.surface, dtype=bool)
        self.n_bodies = len(particles.object_names)
        self.object_names = list(particles.object_names)
        B = self.n_bodies
        x0 = np.asarray(particles.x, dtype=np.float64)
        obj = np.asarray(particles.object)
        rho = np.asarray(fields.rho, dtype=np.float64)
        self.gravity = np.asarray(scene.sim.gravity, dtype=np.float64)

        # ---- bodies: geometry in the rest frame (origin: initial centre of mass) ------------
        self.geom: list[BodyGeometry] = []
        self.friction = np.zeros(B)
        self.restitution = np.zeros(B)
        self.body_x = np.zeros((B, 3))
        self.body_q = np.tile(np.array([1.0, 0.0, 0.0, 0.0]), (B, 1))
        self.body_v = np.zeros((B, 3))
        self.body_omega = np.zeros((B, 3))
        self.body_pinned = np.zeros(B, dtype=bool)
        self.empty = np.zeros(B, dtype=bool)
        for b, name in enumerate(self.object_names):
            idx = np.flatnonzero(obj == b)
            mi = particle_masses(rho[idx], self.volume[idx], self.surface[idx], self.spacing)
            origin = (
                (mi[:, None] * x0[idx]).sum(axis=0) / mi.sum() if len(idx) and mi.sum() > 0 else np.zeros(3)
            )
            self.geom.append(
                build_geometry(
                    x0, idx, np.asarray(particles.surface), np.asarray(particles.normal), self.spacing, origin
                )
            )
            self.body_x[b] = origin
            spec = scene.object(name)
            if spec is not None:
                self.friction[b] = float(spec.friction)
                self.restitution[b] = float(spec.restitution)
                self.body_v[b] = np.asarray(spec.velocity, dtype=np.float64)
                self.body_pinned[b] = (
                    bool(spec.pinned) if isinstance(spec.pinned, bool) else len(spec.pinned) > 0
                )
            else:
                self.friction[b] = 0.5
            self.empty[b] = len(idx) == 0
        self.body_pinned |= self.empty
        self.body_v[self.body_pinned] = 0.0

        # mass properties (rest frame) from the density
        self.mass = np.zeros(B)
        self.com_rest = np.zeros((B, 3))
        self.inertia_body = np.tile(np.eye(3), (B, 1, 1))
        self.inertia_body_inv = np.tile(np.eye(3), (B, 1, 1))
        self.offsets: list[np.ndarray] = [g.rest.copy() for g in self.geom]
        self.radius = np.zeros(B)
        self.rho = rho.copy()
        self.particle_mass = np.zeros(self._n)  #: (N,) kg, see _bodies.particle_masses
        self._mass_from_rho(rho, move=False)

        # ---- planes: ground, then walls (n . p >= d) ----------------------------------------
        planes: list[tuple[np.ndarray, float, int]] = []
        self.domain: np.ndarray | None = None  #: (2, 3) walls box, m, or None
        if scene.sim.ground:
            planes.append((np.array([0.0, 0.0, 1.0]), 0.0, GROUND))
        if walls:
            given = domain if domain is not None else scene.sim.domain
            dom = np.asarray(given, dtype=np.float64) if given is not None else None
            if dom is None and particles.domain is not None:
                dom = np.asarray(particles.domain, dtype=np.float64)
            if dom is None and self._n:
                dom = _fitted_domain(x0, self.spacing, bool(scene.sim.ground))
            if dom is not None:
                self.domain = dom
                for ax in range(3):
                    nrm = np.zeros(3)
                    nrm[ax] = 1.0
                    if not (ax == 2 and scene.sim.ground and abs(dom[0, 2]) < 1e-9):
                        planes.append((nrm.copy(), float(dom[0, ax]), WALL))
                    planes.append((-nrm, -float(dom[1, ax]), WALL))
        self.planes = planes
        self._cand = empty_candidates()
        self._contact_ground = np.zeros(B, dtype=bool)
        self._contact_pairs: set[tuple[int, int]] = set()
        self.t = 0.0  #: simulated time, s
        self.steps = 0  #: steps taken
        self.compile_s = 0.0  #: nothing to compile (plain numpy); kept for report.json

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of particles."""
        return self._n

    @property
    def built(self) -> dict:
        """What was built: the XPBD solver, no MPM grid."""
        return {
            "solver": "xpbd",
            "materials": ["rigid"] if self._n else [],
            "mpm_grid": None,
            "bodies": int(self.n_bodies),
            "rigid_bodies": int(self.n_bodies),
            "substeps": int(self.substeps),
            "domain": None if self.domain is None else self.domain.tolist(),
            "backend": "numpy",
            "particles": int(self._n),
        }

    # ------------------------------------------------------------------ mass properties
    def _mass_from_rho(self, rho: np.ndarray, move: bool) -> None:
        """Mass, centre of mass and inertia of each body from per-particle density rho (N,).
        With move=True the bodies keep their particles where they are (the centre of mass moves
        inside the body) and keep the velocity of the material, not the momentum."""
        R = quat_to_mat(self.body_q)
        for b, g in enumerate(self.geom):
            if self.empty[b]:
                self.mass[b] = 0.0
                continue
            mi = particle_masses(rho[g.idx], self.volume[g.idx], self.surface[g.idx], self.spacing)
            self.particle_mass[g.idx] = mi
            M, com, inertia = mass_properties(g.rest, mi, self.spacing)
            if move:
                shift = R[b] @ (com - self.com_rest[b])
                self.body_x[b] += shift
                self.body_v[b] += np.cross(self.body_omega[b], shift)
            self.mass[b] = M
            self.com_rest[b] = com
            self.inertia_body[b] = inertia
            self.inertia_body_inv[b] = np.linalg.inv(inertia)
            self.offsets[b] = g.rest - com
            self.radius[b] = float(np.sqrt((self.offsets[b] ** 2).sum(axis=1).max()))
        self.rho = np.array(rho, dtype=np.float64, copy=True)

    # ------------------------------------------------------------------ interface
    def max_dt(self, control=None) -> float:
        """Largest step: no body point moves more than half a particle spacing, and <= 1/240 s."""
        speed = np.linalg.norm(self.body_v, axis=1) + np.linalg.norm(self.body_omega, axis=1) * self.radius
        imp = getattr(control, "impulse", None) if control is not None else None
        if imp is not None and len(imp):
            speed = speed + self._per_body_max(np.linalg.norm(np.asarray(imp, dtype=np.float64), axis=1))
        speed = speed[~self.body_pinned]
        vmax = float(speed.max()) if speed.size else 0.0
        if not math.isfinite(vmax):
            return DT_CAP
        if vmax <= 0.0:
            return DT_CAP
        return float(min(DT_CAP, MOTION_FRACTION * self.spacing / vmax))

    def _per_body_max(self, a: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_bodies)
        for b, g in enumerate(self.geom):
            if len(g.idx):
                out[b] = float(a[g.idx].max())
        return out

    def positions(self) -> np.ndarray:
        """(N, 3) float32 world particle positions, ParticleSet order."""
        out = np.zeros((self._n, 3), dtype=np.float32)
        R = quat_to_mat(self.body_q)
        for b, g in enumerate(self.geom):
            if len(g.idx):
                out[g.idx] = self.body_x[b] + self.offsets[b] @ R[b].T
        return out

    def velocities(self) -> np.ndarray:
        """(N, 3) float32 particle velocities v + omega x r."""
        out = np.zeros((self._n, 3), dtype=np.float32)
        R = quat_to_mat(self.body_q)
        for b, g in enumerate(self.geom):
            if len(g.idx):
                r = self.offsets[b] @ R[b].T
                out[g.idx] = self.body_v[b] + np.cross(self.body_omega[b], r)
        return out

    def contacts(self) -> ContactInfo:
        """What touched what during the last step."""
        return ContactInfo.from_pairs(self._contact_ground, self._contact_pairs)

    def finite(self) -> bool:
        return bool(
            np.isfinite(self.body_x).all()
            and np.isfinite(self.body_q).all()
            and np.isfinite(self.body_v).all()
            and np.isfinite(self.body_omega).all()
        )

    def get_state(self) -> RigidState:
        """Copies of the evolving state (engine.simulation.RigidState; reads like a dict too)."""
        pairs = np.array(sorted(self._contact_pairs), dtype=np.int32).reshape(-1, 2)
        return RigidState(
            t=np.array(self.t),
            steps=np.array(self.steps),
            body_x=self.body_x.copy(),
            body_q=self.body_q.copy(),
            body_v=self.body_v.copy(),
            body_omega=self.body_omega.copy(),
            body_pinned=self.body_pinned.copy(),
            rho=self.rho.astype(np.float32),
            contact_ground=self._contact_ground.copy(),
            contact_pairs=pairs,
        )

    def set_state(self, s: RigidState | dict) -> None:
        """Restore a state returned by get_state() (or a mapping with its keys)."""
        rho = np.asarray(s["rho"], dtype=np.float64)
        if not np.array_equal(rho.astype(np.float32), self.rho.astype(np.float32)):
            self._mass_from_rho(rho, move=False)
        self.t = float(s["t"])
        self.steps = int(s.get("steps", 0))
        self.body_x = np.array(s["body_x"], dtype=np.float64)
        self.body_q = np.array(s["body_q"], dtype=np.float64)
        self.body_v = np.array(s["body_v"], dtype=np.float64)
        self.body_omega = np.array(s["body_omega"], dtype=np.float64)
        self.body_pinned = np.array(s["body_pinned"], dtype=bool)
        self._contact_ground = np.array(s["contact_ground"], dtype=bool)
        self._contact_pairs = {(int(i), int(j)) for i, j in np.asarray(s["contact_pairs"]).reshape(-1, 2)}

    # ------------------------------------------------------------------ step
    def step(self, control, dt: float) -> None:
        """Advance by dt seconds under `control` (an engine.control.Control, or None: the scene's
        gravity and nothing else). No I/O."""
        dt = float(dt)
        if not dt > 0.0:
            return
        g = self.gravity
        if control is not None and getattr(control, "gravity", None) is not None:
            g = np.asarray(control.gravity, dtype=np.float64)
        self._apply_control(control)
        lin, tau = self._body_loads(control)
        self._cand = self._collect(
            dt, float(np.linalg.norm(g)) + float(np.abs(lin).sum(axis=1).max(initial=0.0))
        )
        self._contact_ground[:] = False
        self._contact_pairs = set()
        h = dt / self.substeps
        dyn = ~self.body_pinned
        self.body_v[~dyn] = 0.0
        self.body_omega[~dyn] = 0.0
        # plain-float state for the substeps (a handful of bodies: numpy calls cost more)
        self._X, self._Q = self.body_x.tolist(), self.body_q.tolist()
        self._V, self._W = self.body_v.tolist(), self.body_omega.tolist()
        self._dyn = dyn.tolist()
        self._IM = np.where(dyn, 1.0 / np.where(self.mass > 0, self.mass, 1.0), 0.0).tolist()
        self._v_rest = 2.0 * float(np.linalg.norm(g)) * h
        gl, ll, tl = g.tolist(), lin.tolist(), tau.tolist()
        Ib, Ibinv = self.inertia_body.tolist(), self.inertia_body_inv.tolist()
        for _ in range(self.substeps):
            self._substep(h, gl, ll, tl, Ib, Ibinv)
        self.body_x = np.array(self._X, dtype=np.float64).reshape(-1, 3)
        self.body_q = np.array(self._Q, dtype=np.float64).reshape(-1, 4)
        self.body_v = np.array(self._V, dtype=np.float64).reshape(-1, 3)
        self.body_omega = np.array(self._W, dtype=np.float64).reshape(-1, 3)
        self.t += dt
        self.steps += 1

    def _apply_control(self, control) -> None:
        if control is None:
            return
        pin = getattr(control, "pinned", None)
        if pin is not None:
            pin = np.asarray(pin, dtype=bool)
            new = np.array([bool(pin[g.idx].any()) for g in self.geom], dtype=bool) | self.empty
            changed = new != self.body_pinned
            if changed.any():
                self.body_v[changed] = 0.0
                self.body_omega[changed] = 0.0
            self.body_pinned = new
        rho = getattr(control, "rho", None)
        if rho is not None:
            rho = np.asarray(rho, dtype=np.float64)
            if rho.shape == self.rho.shape and not np.array_equal(rho, self.rho):
                self._mass_from_rho(rho, move=True)
        imp = getattr(control, "impulse", None)
        if imp is not None:
            imp = np.asarray(imp, dtype=np.float64)
            if imp.size and np.any(imp != 0.0):
                R = quat_to_mat(self.body_q)
                for b, gm in enumerate(self.geom):
                    if self.body_pinned[b]:
                        continue
                    d = imp[gm.idx]
                    if not np.any(d):
                        continue
                    mi = self.particle_mass[gm.idx]
                    r = self.offsets[b] @ R[b].T
                    P = (mi[:, None] * d).sum(axis=0)
                    L = (mi[:, None] * np.cross(r, d)).sum(axis=0)
                    Iw_inv = R[b] @ self.inertia_body_inv[b] @ R[b].T
                    self.body_v[b] += P / self.mass[b]
                    self.body_omega[b] += Iw_inv @ L

    def _body_loads(self, control) -> tuple[np.ndarray, np.ndarray]:
        """Per-body extra linear acceleration (B, 3) m/s^2 and torque (B, 3) N m from the
        per-particle accelerations control.accel (N, 3): force sum m_i a_i, torque sum r_i x m_i a_i."""
        B = self.n_bodies
        lin = np.zeros((B, 3))
        tau = np.zeros((B, 3))
        acc = getattr(control, "accel", None) if control is not None else None
        if acc is None:
            return lin, tau
        acc = np.asarray(acc, dtype=np.float64)
        if not acc.size or not np.any(acc):
            return lin, tau
        R = quat_to_mat(self.body_q)
        for b, gm in enumerate(self.geom):
            if self.body_pinned[b]:
                continue
            a = acc[gm.idx]
            mi = self.particle_mass[gm.idx]
            r = self.offsets[b] @ R[b].T
            lin[b] = (mi[:, None] * a).sum(axis=0) / self.mass[b]
            tau[b] = (mi[:, None] * np.cross(r, a)).sum(axis=0)
        return lin, tau

    # ------------------------------------------------------------------ contacts
    def _collect(self, dt: float, acc: float) -> Candidates:
        """Contact candidates of this step: every feature within reach of a body's motion over
        the step, 2 dt |v| + 2 dt^2 |acc| (acc: the largest acceleration, m/s^2), plus one spacing."""
        B = self.n_bodies
        R = quat_to_mat(self.body_q)
        sp = self.spacing
        speed = np.linalg.norm(self.body_v, axis=1) + np.linalg.norm(self.body_omega, axis=1) * self.radius
        grow = 2.0 * dt * speed + 2.0 * dt * dt * acc + sp
        parts: list[dict] = []
        lo = np.zeros((B, 3))
        hi = np.zeros((B, 3))
        for b, gm in enumerate(self.geom):
            if self.empty[b]:
                continue
            hull_off = self.offsets[b][gm.hull]
            pw = self.body_x[b] + hull_off @ R[b].T
            lo[b] = pw.min(axis=0) - grow[b]
            hi[b] = pw.max(axis=0) + grow[b]
            if self.body_pinned[b]:
                continue
            for k, (n, d, kind) in enumerate(self.planes):
                dist = pw @ n - d
                sel = np.flatnonzero(dist < grow[b])
                if not len(sel):
                    continue
                m = len(sel)
                proj = pw[sel] - dist[sel, None] * n
                parts.append(
                    {
                        "pb": np.full(m, b),
                        "rp": hull_off[sel],
                        "sb": np.full(m, -1),
                        "rs": np.repeat(proj[:, None, :], PLANES, axis=1),
                        "ns": np.tile(n, (m, PLANES, 1)),
                        "mu": np.full(m, self.friction[b]),
                        "e": np.full(m, self.restitution[b]),
                        "kind": np.full(m, kind, dtype=np.int8),
                        "group": np.full(m, b * (len(self.planes) + B) + k),
                    }
                )
        for i in range(B):
            for j in range(i + 1, B):
                if self.empty[i] or self.empty[j] or (self.body_pinned[i] and self.body_pinned[j]):
                    continue
                if np.any(lo[i] > hi[j]) or np.any(lo[j] > hi[i]):
                    continue
                mu = 0.5 * (self.friction[i] + self.friction[j])
                e = 0.5 * (self.restitution[i] + self.restitution[j])
                rel = grow[i] + grow[j] - sp
                for a, b in ((i, j), (j, i)):
                    ga, gb = self.geom[a], self.geom[b]
                    off = self.offsets[a][ga.surf]
                    pw = self.body_x[a] + off @ R[a].T
                    near = (pw >= lo[b] - grow[a]) & (pw <= hi[b] + grow[a])  # a's reach too
                    inside = np.flatnonzero(np.all(near, axis=1))
                    if not len(inside):
                        continue
                    u = (pw[inside] - self.body_x[b]) @ R[b] + self.com_rest[b]
                    mask, point, nrm = surface_candidates(
                        u, gb.tree, gb.rest[gb.surf], gb.surf_normal, sp, rel
                    )
                    m = int(mask.sum())
                    if not m:
                        continue
                    parts.append(
                        {
                            "pb": np.full(m, a),
                            "rp": off[inside[mask]],
                            "sb": np.full(m, b),
                            "rs": point - self.com_rest[b],
                            "ns": nrm,
                            "mu": np.full(m, mu),
                            "e": np.full(m, e),
                            "kind": np.full(m, BODY, dtype=np.int8),
                            "group": np.full(m, i * (len(self.planes) + B) + len(self.planes) + j),
                        }
                    )
        return make_candidates(parts)

    def _active(self, R: np.ndarray, x: np.ndarray) -> list[tuple]:
        """The candidates penetrating now, grouped per (body, plane) and per body pair.

        Each group is (centroid, contacts). contacts: at most MAX_PER_GROUP plain tuples
        (a, b, ra, rb, n, mu, e, kind): ra, rb body-frame arms (rb a world point for planes),
        n the world normal from b into a; a < b for pairs. centroid: (ra, rb, n) at the
        depth-weighted mean of *all* the group's penetrating points (a face pressed flat: the
        face centre; a sphere: its deepest point), where the group is pushed and bounced as a
        whole."""
        cd = self._cand
        if cd.k == 0:
            return []
        # separation of each point from each of its planes; the largest one counts
        isb = cd.sb >= 0
        sb = np.where(isb, cd.sb, 0)
        Rs = R[sb]
        pp = x[cd.pb] + np.matmul(R[cd.pb], cd.rp[:, :, None])[:, :, 0]
        RsT = np.swapaxes(Rs, 1, 2)
        ps = np.where(isb[:, None, None], x[sb][:, None, :] + np.matmul(cd.rs, RsT), cd.rs)
        ns = np.where(isb[:, None, None], np.matmul(cd.ns, RsT), cd.ns)
        cp = np.einsum("kpi,kpi->kp", pp[:, None, :] - ps, ns)
        jb = np.argmax(cp, axis=1)
        rows = np.arange(cd.k)
        c = cp[rows, jb]
        pen = c < 0.0
        if not pen.any():
            return []
        rs_best = cd.rs[rows, jb]
        n_best = ns[rows, jb]
        # one orientation per body pair (a < b): c = n . (p_a - p_b) is unchanged by the swap
        flip = isb & (cd.pb > cd.sb)
        A = np.where(flip, cd.sb, cd.pb)
        Bd = np.where(flip, cd.pb, cd.sb)
        RA = np.where(flip[:, None], rs_best, cd.rp)
        RB = np.where(flip[:, None], cd.rp, rs_best)
        N = np.where(flip[:, None], -n_best, n_best)
        pa = np.where(flip[:, None], ps[rows, jb], pp)
        act = np.flatnonzero(pen)
        g = cd.group[act]
        starts = np.flatnonzero(np.r_[True, g[1:] != g[:-1]])
        ends = np.r_[starts[1:], len(act)].tolist()
        # depth-weighted sums per group (candidates are sorted by group)
        w = -c[act]
        wsum = np.add.reduceat(w, starts)
        wn = np.add.reduceat(w[:, None] * N[act], starts)
        wra = np.add.reduceat(w[:, None] * RA[act], starts)
        wrb = np.add.reduceat(w[:, None] * RB[act], starts)
        ln = np.linalg.norm(wn, axis=1)
        out: list[tuple] = []
        for gi, (s, e) in enumerate(zip(starts.tolist(), ends, strict=True)):
            idx = act[s:e]
            centroid = None
            if e - s > 1 and ln[gi] > 0.0 and wsum[gi] > 0.0:
                centroid = (
                    tuple((wra[gi] / wsum[gi]).tolist()),
                    tuple((wrb[gi] / wsum[gi]).tolist()),
                    tuple((wn[gi] / ln[gi]).tolist()),
                )
            if e - s > MAX_PER_GROUP:
                idx = idx[reduce_group(pa[idx], c[idx], N[idx])]
            k0 = int(idx[0])
            a, b = int(A[k0]), int(Bd[k0])
            mu, ee, kind = float(cd.mu[k0]), float(cd.e[k0]), int(cd.kind[k0])
            ra, rb, nn = RA[idx].tolist(), RB[idx].tolist(), N[idx].tolist()
            grp = [
                ContactPoint(a, b, tuple(ra[q]), tuple(rb[q]), tuple(nn[q]), mu, ee, kind)
                for q in range(len(idx))
            ]
            out.append((centroid, grp))
        return out

    # ------------------------------------------------------------------ substep
    def _substep(self, h: float, g, lin, tau, Ib, Ibinv) -> None:
        """One XPBD substep on the plain-float body state self._X, _Q, _V, _W (lists of B)."""
        X, Q, V, W = self._X, self._Q, self._V, self._W
        dyn = self._dyn
        B = len(X)
        Xp = [x[:] for x in X]
        Qp = [q[:] for q in Q]
        Vp = [v[:] for v in V]
        Wp = [w[:] for w in W]

        # ---- integrate (XPBD Alg. 2, lines 4-9) -----------------------------------------
        for b in range(B):
            if not dyn[b]:
                continue
            v, x, w = V[b], X[b], W[b]
            la = lin[b]
            for d in range(3):
                v[d] += h * (g[d] + la[d])
                x[d] += h * v[d]
            # omega += h I^-1 (tau - omega x I omega), evaluated in the body frame
            R = quat_to_mat_py(Q[b])
            wb = [R[0][k] * w[0] + R[1][k] * w[1] + R[2][k] * w[2] for k in range(3)]
            tb = [R[0][k] * tau[b][0] + R[1][k] * tau[b][1] + R[2][k] * tau[b][2] for k in range(3)]
            I, Ii = Ib[b], Ibinv[b]
            Iw = [I[k][0] * wb[0] + I[k][1] * wb[1] + I[k][2] * wb[2] for k in range(3)]
            r = (
                tb[0] - (wb[1] * Iw[2] - wb[2] * Iw[1]),
                tb[1] - (wb[2] * Iw[0] - wb[0] * Iw[2]),
                tb[2] - (wb[0] * Iw[1] - wb[1] * Iw[0]),
            )
            dwb = [Ii[k][0] * r[0] + Ii[k][1] * r[1] + Ii[k][2] * r[2] for k in range(3)]
            for d in range(3):
                w[d] += h * (R[d][0] * dwb[0] + R[d][1] * dwb[1] + R[d][2] * dwb[2])
            Q[b] = rotate_by_small_angle(Q[b], (h * w[0], h * w[1], h * w[2]))

        # ---- positions (contacts + static friction) --------------------------------------
        contacts = []
        if self._cand.k:
            Rn = quat_to_mat(np.array(Q))
            contacts = self._active(Rn, np.array(X))
        if contacts:
            Iinv_w = np.einsum("bij,bjk,blk->bil", Rn, self.inertia_body_inv, Rn)
            Iinv_w[~np.asarray(dyn)] = 0.0
            II = Iinv_w.tolist()
            passes = self.iterations
            if passes is None:
                stacked = any(grp[0].kind == BODY for _cen, grp in contacts)
                passes = STACK_ITERATIONS if stacked else 1
            lam = _solve_positions(contacts, X, Q, Xp, Qp, self._IM, II, passes)

        # ---- velocities from positions -----------------------------------------------------
        inv_h = 1.0 / h
        for b in range(B):
            if dyn[b]:
                x, xp = X[b], Xp[b]
                V[b] = [(x[0] - xp[0]) * inv_h, (x[1] - xp[1]) * inv_h, (x[2] - xp[2]) * inv_h]
                W[b] = omega_from_quats_py(Q[b], Qp[b], h)
        if not contacts:
            return

        # ---- velocities: restitution and dynamic friction -------------------------------------
        _solve_velocities(contacts, lam, Q, V, W, Vp, Wp, self._IM, II, h, self._v_rest)
        for (_cen, grp), lk in zip(contacts, lam, strict=True):
            if max(lk) <= 0.0:
                continue
            a, b, kind = grp[0].a, grp[0].b, grp[0].kind
            if kind == GROUND:
                self._contact_ground[a] = True
            elif kind == BODY:
                self._contact_pairs.add((min(a, b), max(a, b)))


# ---------------------------------------------------------------------------------------------
# Sequential (Gauss-Seidel) constraint loops on plain Python floats: a handful of bodies and a
# few contacts each, where numpy's per-call overhead would cost more than the arithmetic.
# ---------------------------------------------------------------------------------------------


def _w(im: float, I, r, n) -> float:
    """Generalized inverse mass 1/m + (r x n)^T I^-1 (r x n) of a body at arm r along n."""
    cx = r[1] * n[2] - r[2] * n[1]
    cy = r[2] * n[0] - r[0] * n[2]
    cz = r[0] * n[1] - r[1] * n[0]
    return im + (
        cx * (I[0][0] * cx + I[0][1] * cy + I[0][2] * cz)
        + cy * (I[1][0] * cx + I[1][1] * cy + I[1][2] * cz)
        + cz * (I[2][0] * cx + I[2][1] * cy + I[2][2] * cz)
    )


def _apply_pos(i: int, p, r, X, Q, IM, II) -> None:
    """Positional impulse p (kg m) at arm r on body i: x += p/m, q += 1/2 [I^-1 (r x p), 0] q."""
    im = IM[i]
    if im == 0.0:
        return
    x = X[i]
    x[0] += p[0] * im
    x[1] += p[1] * im
    x[2] += p[2] * im
    I = II[i]
    cx = r[1] * p[2] - r[2] * p[1]
    cy = r[2] * p[0] - r[0] * p[2]
    cz = r[0] * p[1] - r[1] * p[0]
    Q[i] = rotate_by_small_angle(
        Q[i],
        (
            I[0][0] * cx + I[0][1] * cy + I[0][2] * cz,
            I[1][0] * cx + I[1][1] * cy + I[1][2] * cz,
            I[2][0] * cx + I[2][1] * cy + I[2][2] * cz,
        ),
    )


def _apply_vel(i: int, p, r, V, Wv, IM, II) -> None:
    """Velocity impulse p at arm r on body i: v += p/m, omega += I^-1 (r x p)."""
    im = IM[i]
    if im == 0.0:
        return
    v = V[i]
    v[0] += p[0] * im
    v[1] += p[1] * im
    v[2] += p[2] * im
    I = II[i]
    cx = r[1] * p[2] - r[2] * p[1]
    cy = r[2] * p[0] - r[0] * p[2]
    cz = r[0] * p[1] - r[1] * p[0]
    w = Wv[i]
    w[0] += I[0][0] * cx + I[0][1] * cy + I[0][2] * cz
    w[1] += I[1][0] * cx + I[1][1] * cy + I[1][2] * cz
    w[2] += I[2][0] * cx + I[2][1] * cy + I[2][2] * cz


def _arms(a, b, ra, rb, Q):
    """World arms of the contact points on a and b (b < 0: rb is a world point, arm None)."""
    Ra = rotate(Q[a], ra)
    Rb = rotate(Q[b], rb) if b >= 0 else None
    return Ra, Rb


def _points(a, b, ra, rb, X, Q):
    Ra, Rb = _arms(a, b, ra, rb, Q)
    xa = X[a]
    pa = (xa[0] + Ra[0], xa[1] + Ra[1], xa[2] + Ra[2])
    if b >= 0:
        xb = X[b]
        pb = (xb[0] + Rb[0], xb[1] + Rb[1], xb[2] + Rb[2])
    else:
        pb = rb
    return pa, pb, Ra, Rb


def _centroid(grp, weights, total):
    """Weighted mean arms (body frames; a plane's world point) and unit normal of a contact group."""
    ra = [0.0, 0.0, 0.0]
    rb = [0.0, 0.0, 0.0]
    n = [0.0, 0.0, 0.0]
    for (_a, _b, cra, crb, cn, *_), wk in zip(grp, weights, strict=True):
        f = wk / total
        for d in range(3):
            ra[d] += f * cra[d]
            rb[d] += f * crb[d]
            n[d] += f * cn[d]
    ln = math.sqrt(n[0] * n[0] + n[1] * n[1] + n[2] * n[2])
    if ln <= 0.0:
        return None
    return tuple(ra), tuple(rb), (n[0] / ln, n[1] / ln, n[2] / ln)


def _push(a, b, ra, rb, n, X, Q, IM, II) -> float:
    """The rigid contact constraint c = n.(p_a - p_b) >= 0 at arms ra, rb: dlambda = -c / (w_a + w_b)."""
    pa, pb, Ra, Rb = _points(a, b, ra, rb, X, Q)
    c = (pa[0] - pb[0]) * n[0] + (pa[1] - pb[1]) * n[1] + (pa[2] - pb[2]) * n[2]
    if c >= 0.0:
        return 0.0
    wsum = _w(IM[a], II[a], Ra, n) + (_w(IM[b], II[b], Rb, n) if b >= 0 else 0.0)
    if wsum <= 0.0:
        return 0.0
    dl = -c / wsum
    p = (dl * n[0], dl * n[1], dl * n[2])
    _apply_pos(a, p, Ra, X, Q, IM, II)
    if b >= 0:
        _apply_pos(b, (-p[0], -p[1], -p[2]), Rb, X, Q, IM, II)
    return dl


def _stick(a, b, ra, rb, n, budget, X, Q, Xp, Qp, IM, II) -> float:
    """Static friction at arms ra, rb: undo the contact points' relative tangential motion over
    the substep if that takes a tangential multiplier below `budget` (mu * lambda_n, less what
    earlier iterations used); returns the multiplier applied (0: it slips)."""
    pa, pb, Ra, Rb = _points(a, b, ra, rb, X, Q)
    qa, qb, _, _ = _points(a, b, ra, rb, Xp, Qp)
    dx = (pa[0] - qa[0]) - (pb[0] - qb[0])
    dy = (pa[1] - qa[1]) - (pb[1] - qb[1])
    dz = (pa[2] - qa[2]) - (pb[2] - qb[2])
    dn = dx * n[0] + dy * n[1] + dz * n[2]
    tx, ty, tz = dx - dn * n[0], dy - dn * n[1], dz - dn * n[2]
    L = math.sqrt(tx * tx + ty * ty + tz * tz)
    if L <= 1e-12:
        return 0.0
    t = (tx / L, ty / L, tz / L)
    wt = _w(IM[a], II[a], Ra, t) + (_w(IM[b], II[b], Rb, t) if b >= 0 else 0.0)
    if wt <= 0.0:
        return 0.0
    dlt = L / wt
    if dlt >= budget:
        return 0.0
    p = (-dlt * t[0], -dlt * t[1], -dlt * t[2])
    _apply_pos(a, p, Ra, X, Q, IM, II)
    if b >= 0:
        _apply_pos(b, (-p[0], -p[1], -p[2]), Rb, X, Q, IM, II)
    return dlt


def _solve_positions(groups, X, Q, Xp, Qp, IM, II, iterations: int = 1) -> list[list[float]]:
    """Gauss-Seidel passes over the contact groups; returns each contact's lambda_n (kg m).

    A group (one body against one plane or one other body) is first pushed once at its
    centroid (see `RigidSimulation._active`): a face landing flat moves as a whole, with no spin
    from the order in which its corners are visited; then each kept contact in turn takes what
    is left. Static friction likewise: first at the centroid with the whole group's budget
    mu * sum(lambda_n) (per contact, each corner of a block on a slope has a quarter of the
    load and none could hold the block alone: it would creep at g sin(theta) h), then per
    contact for what is left (twisting)."""
    lams = [[0.0] * len(grp) for _cen, grp in groups]
    lts = [[0.0] * (len(grp) + 1) for _cen, grp in groups]  # tangential multipliers used
    for _ in range(iterations):
        for (cen, grp), lam, lt in zip(groups, lams, lts, strict=True):
            m = len(grp)
            a, b, mu = grp[0].a, grp[0].b, grp[0].mu
            if cen is not None:
                dl = _push(a, b, cen[0], cen[1], cen[2], X, Q, IM, II) / m
                for k in range(m):
                    lam[k] += dl  # shared out evenly, for friction and the contact record
            for k, (_a, _b, ra, rb, n, *_rest) in enumerate(grp):
                lam[k] += _push(a, b, ra, rb, n, X, Q, IM, II)
            total = sum(lam)
            if total <= 0.0:
                continue
            if cen is not None:
                lt[m] += _stick(a, b, cen[0], cen[1], cen[2], mu * total - lt[m], X, Q, Xp, Qp, IM, II)
            for k, (_a, _b, ra, rb, n, *_rest) in enumerate(grp):
                if lam[k] > 0.0:
                    lt[k] += _stick(a, b, ra, rb, n, mu * lam[k] - lt[k], X, Q, Xp, Qp, IM, II)
    return lams


def _rel_velocity(a, b, Ra, Rb, V, W):
    """Velocity of the contact point on a relative to the one on b (world, m/s)."""
    va, wa = V[a], W[a]
    ux = va[0] + wa[1] * Ra[2] - wa[2] * Ra[1]
    uy = va[1] + wa[2] * Ra[0] - wa[0] * Ra[2]
    uz = va[2] + wa[0] * Ra[1] - wa[1] * Ra[0]
    if b >= 0:
        vb, wb = V[b], W[b]
        ux -= vb[0] + wb[1] * Rb[2] - wb[2] * Rb[1]
        uy -= vb[1] + wb[2] * Rb[0] - wb[0] * Rb[2]
        uz -= vb[2] + wb[0] * Rb[1] - wb[1] * Rb[0]
    return ux, uy, uz


def _restitute(a, b, cen, e, Q, V, Wv, Vp, Wp, IM, II, v_rest: float) -> float:
    """Normal velocity at arms and normal cen = (ra, rb, n) set to max(-e v~_n, 0) (v~_n: before
    the substep; e = 0 when |v_n| <= v_rest); returns the impulse applied along n, kg m/s."""
    ra, rb, n = cen
    Ra, Rb = _arms(a, b, ra, rb, Q)
    ux, uy, uz = _rel_velocity(a, b, Ra, Rb, V, Wv)
    vn = ux * n[0] + uy * n[1] + uz * n[2]
    px, py, pz = _rel_velocity(a, b, Ra, Rb, Vp, Wp)
    vn_prev = px * n[0] + py * n[1] + pz * n[2]
    ee = e if abs(vn) > v_rest else 0.0
    dvn = -vn + max(-ee * vn_prev, 0.0)  # n points from b into a: approaching is vn < 0
    wn = _w(IM[a], II[a], Ra, n) + (_w(IM[b], II[b], Rb, n) if b >= 0 else 0.0)
    if wn <= 0.0 or dvn == 0.0:
        return 0.0
    pn = dvn / wn
    p = (pn * n[0], pn * n[1], pn * n[2])
    _apply_vel(a, p, Ra, V, Wv, IM, II)
    if b >= 0:
        _apply_vel(b, (-p[0], -p[1], -p[2]), Rb, V, Wv, IM, II)
    return pn


def _solve_velocities(groups, lams, Q, V, Wv, Vp, Wp, IM, II, h: float, v_rest: float) -> None:
    """Restitution per group at its centroid (a flat face bounces without spin), then dynamic
    friction per contact, for the groups that pushed this substep."""
    for (cen0, grp), lam in zip(groups, lams, strict=True):
        total = sum(lam)
        if total <= 0.0:
            continue
        cen = cen0 if cen0 is not None else _centroid(grp, lam, total)
        if cen is None:
            continue
        a, b = grp[0].a, grp[0].b
        mu, e = grp[0].mu, grp[0].e
        pn = _restitute(a, b, cen, e, Q, V, Wv, Vp, Wp, IM, II, v_rest)
        # dynamic friction, bounded by mu times the contact's whole normal impulse of the substep
        # (positions: lambda_n / h; velocities: its share of pn, which carries part of the
        # support when friction tilts a sliding body)
        for k, (_a, _b, ra, rb, n, *_rest) in enumerate(grp):
            if lam[k] <= 0.0:
                continue
            jn = lam[k] / h + pn * lam[k] / total
            if jn <= 0.0:
                continue
            Ra, Rb = _arms(a, b, ra, rb, Q)
            ux, uy, uz = _rel_velocity(a, b, Ra, Rb, V, Wv)
            vn = ux * n[0] + uy * n[1] + uz * n[2]
            tx, ty, tz = ux - vn * n[0], uy - vn * n[1], uz - vn * n[2]
            vt = math.sqrt(tx * tx + ty * ty + tz * tz)
            if vt <= 1e-12:
                continue
            t = (tx / vt, ty / vt, tz / vt)
            wt = _w(IM[a], II[a], Ra, t) + (_w(IM[b], II[b], Rb, t) if b >= 0 else 0.0)
            if wt > 0.0:
                s = -min(mu * jn, vt / wt)
                p = (s * t[0], s * t[1], s * t[2])
                _apply_vel(a, p, Ra, V, Wv, IM, II)
                if b >= 0:
                    _apply_vel(b, (-p[0], -p[1], -p[2]), Rb, V, Wv, IM, II)
