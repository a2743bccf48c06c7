"""Keyframe editing for the Timeline panel: the form's fields <-> timeline YAML mappings, the
list in time order, what an edit changes (for re-simulation), and the schedule plot data.

Keyframes are kept as the YAML-ready mappings of the timeline file (INTERFACES.md), checked with
``timeline.parse_timeline`` against the particles' parts (painted parts included).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from engine.materials import MATERIALS

#: What the "Kind" dropdown offers, and the keyframe each makes.
KINDS = ("set", "material", "impulse", "acceleration", "gravity", "pin", "unpin", "contact")
KIND_HELP = {
    "set": "set E / nu / rho with transition tau",
    "material": "material swap (at once)",
    "impulse": "velocity added at t",
    "acceleration": "extra acceleration over [t, t end]",
    "gravity": "global gravity from t (to t end when given)",
    "pin": "hold the target fixed",
    "unpin": "release the target",
    "contact": "on first contact: set material / E, nu, rho or an impulse",
}


def _num(v: Any) -> float | None:
    if v is None:
        return None
    if isinstance(v, str):
        v = v.strip()
        if not v:
            return None
    return float(v)


def parse_vector(text: str | None) -> list[float] | None:
    """ "0, 0, 3" or "[0 0 3]" -> [0.0, 0.0, 3.0]; empty -> None; anything else: ValueError."""
    if text is None or not str(text).strip():
        return None
    parts = str(text).replace("[", " ").replace("]", " ").replace(",", " ").split()
    if len(parts) != 3:
        raise ValueError(f"a vector needs 3 numbers, got {text!r}")
    return [float(p) for p in parts]


def make_keyframe(
    kind: str,
    t: float,
    target: str = "*",
    *,
    region: str = "all",
    E: Any = None,
    nu: Any = None,
    rho: Any = None,
    tau: Any = 0.0,
    material: str | None = None,
    vector: Any = None,
    t_end: Any = None,
    contact: str | None = None,
) -> dict:
    """The timeline mapping of one keyframe from the form's fields (strings or numbers).
    Raises ValueError with a message for the user when the fields do not make a keyframe."""
    if kind not in KINDS:
        raise ValueError(f"kind must be one of {', '.join(KINDS)}")
    t = round(float(t), 6)
    t_end = _num(t_end)
    vec = parse_vector(vector) if isinstance(vector, str) or vector is None else [float(x) for x in vector]
    tau = _num(tau) or 0.0
    d: dict[str, Any] = {}
    if kind == "contact":
        if not contact:
            raise ValueError("a contact event needs what is touched (ground or an object)")
        d["when"] = {"contact": contact}
    elif t_end is not None and kind in ("acceleration", "gravity", "pin", "unpin"):
        if not t_end > t:
            raise ValueError(f"t end ({t_end:g}) must be after t ({t:g})")
        d["t"] = [t, round(t_end, 6)]
    else:
        d["t"] = t
    if kind != "gravity":
        d["target"] = target or "*"
        if region and region != "all":
            d["region"] = region

    def props() -> dict:
        s = {}
        for k, v in (("E", E), ("nu", nu), ("rho", rho)):
            x = _num(v)
            if x is not None:
                s[k] = x
        return s

    if kind == "set":
        s = props()
        if not s:
            raise ValueError("give at least one of E, nu, rho")
        d["set"] = s
        if tau:
            d["tau"] = tau
    elif kind == "material":
        if material not in MATERIALS:
            raise ValueError(f"material must be one of {', '.join(MATERIALS)}")
        d["set"] = {"material": material}
    elif kind in ("impulse", "acceleration", "gravity"):
        if vec is None:
            raise ValueError(f"{kind} needs a vector x, y, z")
        d[kind] = vec
        if kind == "gravity" and tau:
            d["tau"] = tau
    elif kind in ("pin", "unpin"):
        d["pinned"] = kind == "pin"
    elif kind == "contact":
        s = props()
        if material in MATERIALS:
            s["material"] = material
        if s:
            d["set"] = s
            if tau and any(k in s for k in ("E", "nu", "rho")):
                d["tau"] = tau
        elif vec is not None:
            d["impulse"] = vec
        else:
            raise ValueError("a contact event needs a material, E / nu / rho, or an impulse vector")
    return d


def kind_of(kf: dict) -> str:
    """The form kind a keyframe mapping corresponds to (best match)."""
    if "when" in kf:
        return "contact"
    if "gravity" in kf:
        return "gravity"
    if "acceleration" in kf:
        return "acceleration"
    if "impulse" in kf:
        return "impulse"
    if "pinned" in kf:
        return "pin" if kf["pinned"] else "unpin"
    s = kf.get("set") or {}
    if set(s) == {"material"}:
        return "material"
    return "set"


def form_fields(kf: dict) -> dict:
    """The form's field values that reproduce `kf` (inverse of make_keyframe)."""
    t = kf.get("t")
    s = kf.get("set") or {}
    vec = kf.get("impulse") or kf.get("acceleration") or kf.get("gravity")
    return {
        "kind": kind_of(kf),
        "t": float(t[0]) if isinstance(t, list) else (float(t) if t is not None else 0.0),
        "t_end": float(t[1]) if isinstance(t, list) else None,
        "target": kf.get("target", "*"),
        "region": kf.get("region", "all"),
        "E": s.get("E"),
        "nu": s.get("nu"),
        "rho": s.get("rho"),
        "material": s.get("material"),
        "tau": float(kf.get("tau", 0.0)),
        "vector": list(vec) if vec is not None else None,
        "contact": (kf.get("when") or {}).get("contact"),
    }


def keyframe_time(kf: dict) -> float | None:
    """Start time of a timed keyframe; None for an event keyframe."""
    t = kf.get("t")
    if t is None:
        return None
    return float(t[0]) if isinstance(t, list) else float(t)


def sort_keyframes(kfs: list[dict]) -> list[dict]:
    """Time order (event keyframes last, in their order)."""

    def key(k: dict) -> float:
        t = keyframe_time(k)
        return math.inf if t is None else t

    return sorted(kfs, key=key)


def _g(v: float) -> str:
    return f"{v:g}"


def describe(kf: dict) -> str:
    """One line for the keyframe list: "0.50 s  knife/blade  set E=1e+04 tau=0.05"."""
    t = kf.get("t")
    if isinstance(t, list):
        when = f"{_g(t[0])}–{_g(t[1])} s"
    elif t is not None:
        when = f"{_g(float(t))} s"
    else:
        when = f"on contact {kf['when']['contact']}"
    what = []
    s = kf.get("set") or {}
    if s:
        what.append("set " + " ".join(f"{k}={_g(v) if not isinstance(v, str) else v}" for k, v in s.items()))
    if kf.get("tau"):
        what.append(f"tau={_g(kf['tau'])}")
    for a in ("impulse", "acceleration", "gravity"):
        if a in kf:
            what.append(f"{a} [{', '.join(_g(x) for x in kf[a])}]")
    if "pinned" in kf:
        what.append("pin" if kf["pinned"] else "unpin")
    target = kf.get("target", "*") if "gravity" not in kf else "(global)"
    region = f" ({kf['region']})" if kf.get("region", "all") != "all" else ""
    return f"{when}  {target}{region}  {' '.join(what)}"


# ---------------------------------------------------------------------------- schedule plot
class _NoContacts:
    """A stand-in simulation for previewing the schedule: nothing touches anything."""

    def __init__(self, n_objects: int):
        from engine.control import ContactInfo

        self._c = ContactInfo(ground=np.zeros(n_objects, bool), touching=[set() for _ in range(n_objects)])

    def contacts(self):
        return self._c


def schedule_series(
    timeline,
    particles,
    fields,
    scene,
    target: str,
    duration: float,
    fps: float,
    substeps: int = 4,
) -> dict[str, np.ndarray]:
    """The schedule preview for the plot: t, the user's E(t) (mean over the target's particles,
    before the bound), the solver's E'(t) (= s(t) E(t); with sim.bound: clamp, the target's own
    bounded E) and the bound's s(t) (clamp: the smallest particle scale), with fixed steps of
    1 / (fps * substeps) and no contacts (event keyframes do not fire in the preview)."""
    from timeline.schedule import TimelineController

    ctrl = TimelineController(timeline, particles, fields, scene)
    sim = _NoContacts(len(particles.object_names))
    sel = _target_mask(particles, target)
    n = int(round(duration * fps * substeps))
    dt = duration / max(n, 1)
    ts, e_user, e_eff, s = [], [], [], []
    t = 0.0
    for i in range(n + 1):
        ctrl.begin_step(t, sim)
        c = ctrl.control(t, dt)
        th = ctrl.smoothed()["E"] if hasattr(ctrl, "smoothed") else c.E / max(c.scale, 1e-30)
        ts.append(t)
        e_user.append(float(np.mean(np.asarray(th)[sel])) if sel.any() else float("nan"))
        e_eff.append(float(np.mean(np.asarray(c.E)[sel])) if sel.any() else float("nan"))
        s.append(float(c.scale))
        if i < n:
            ctrl.commit(t, dt)
            t = (i + 1) * dt
    return {"t": np.array(ts), "E": np.array(e_user), "E_eff": np.array(e_eff), "s": np.array(s)}


def _target_mask(particles, target: str) -> np.ndarray:
    if target in (None, "", "*"):
        return np.ones(particles.n, bool)
    if "/" in target:
        if target not in particles.part_names:
            return np.zeros(particles.n, bool)
        return particles.part == particles.part_names.index(target)
    if target not in particles.object_names:
        return np.zeros(particles.n, bool)
    return particles.object == particles.object_names.index(target)
