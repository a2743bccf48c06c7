"""Timeline YAML -> Timeline, every problem named by file, line, field and what is allowed.

No taichi, no torch: ``physchoreo validate --timeline`` imports only this module (and the scene
loader). Rules (README "Timeline files"):

- each keyframe has exactly one of ``t`` (seconds, a number or an interval ``[a, b]``) and
  ``when`` (``{contact: ground}`` or ``{contact: OBJECT}``);
- times must be >= 0 and not after the scene's duration (an error: the keyframe would never
  fire); an interval may end after the duration (it is cut at the end);
- ``target`` defaults to ``"*"``; it must be ``"*"``, an object of the scene or ``object/part``;
- E > 0, -1 < nu < 0.5, rho > 0 (else an error); values outside the solver's safe range
  (nu > 0.5 - 1e-3, nu < -0.99, rho < 1e-2, E < 1e-3) are limited to it with a warning;
- two keyframes with the same target and region that fire together (same ``t`` or same
  ``when``) and give the same property different values (or different tau) contradict: an error.
  Overlapping but different targets are not contradictory: the more specific one wins.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from engine.materials import (
    E_SAFE_MIN,
    MATERIALS,
    NU_SAFE_MAX,
    NU_SAFE_MIN,
    RHO_SAFE_MIN,
)
from engine.yamlio import Checker, InputError, Problem, load_yaml, suggest

from .schema import (
    ACTIONS,
    DEFAULT_REGION,
    DEFAULT_TARGET,
    DEFAULT_TAU,
    INTERVAL_ACTIONS,
    KEYFRAME_KEYS,
    REGIONS,
    SET_KEYS,
    SMOOTHED,
    TIMELINE_KEYS,
    WHEN_KEYS,
    Keyframe,
    Timeline,
    Trigger,
)

#: Object name -> its part names (without the object prefix).
Targets = dict[str, list[str]]

_UNCHECKED = "?"  # marker: the parts of this object are not known (mesh unreadable)


def scene_targets(scene: Any, particles: Any = None) -> Targets:
    """Objects and their parts, from the particles when given (authoritative), else from the
    scene (explicit parts and the mesh's named geometries, read with trimesh)."""
    if particles is not None:
        out: Targets = {n: [] for n in particles.object_names}
        for pn in particles.part_names:
            obj, _, part = pn.partition("/")
            out.setdefault(obj, []).append(part)
        return out
    out = {}
    for obj in scene.objects:
        names = [p.name for p in obj.parts]
        try:
            from engine.meshes import MeshError, part_names

            try:
                mesh_names = part_names(obj.mesh)
            except MeshError:
                mesh_names = None
        except ImportError:  # pragma: no cover - engine always ships meshes.py
            mesh_names = None
        if mesh_names is None:
            names = names + [_UNCHECKED]
        elif len(mesh_names) == 1 and len(names) == 1:
            pass  # a single-geometry mesh takes the scene's part name
        else:
            names = names + [m for m in mesh_names if m not in names]
        out[obj.name] = names
    return out


def _as_targets(scene: Any) -> tuple[Targets, float | None]:
    """Accept a Scene, a mapping object -> parts, or an iterable of target strings."""
    if hasattr(scene, "objects") and hasattr(scene, "sim"):
        return scene_targets(scene), float(scene.sim.duration)
    if isinstance(scene, Mapping):
        return {str(k): list(v) for k, v in scene.items()}, None
    out: Targets = {}
    for name in map(str, scene):
        if name == "*":
            continue
        obj, _, part = name.partition("/")
        out.setdefault(obj, [])
        if part:
            out[obj].append(part)
    return out, None


def known_target_names(targets: Targets) -> list[str]:
    """ "*", every object, every object/part (in scene order)."""
    out = ["*"]
    for obj, parts in targets.items():
        out.append(obj)
        out.extend(f"{obj}/{p}" for p in parts if p != _UNCHECKED)
    return out


def _check_target(ck: Checker, v: Any, path: tuple, targets: Targets) -> str | None:
    if not isinstance(v, str) or not v.strip():
        ck.add(path, f'must be "*", an object name or object/part, got {v!r}')
        return None
    known = known_target_names(targets)
    if v == "*" or v in known:
        return v
    obj, _, part = v.partition("/")
    if part and obj in targets and _UNCHECKED in targets[obj]:
        return v  # parts of this object cannot be checked without its mesh
    ck.add(path, f"unknown target '{v}'{suggest(v, known)}; known targets: {', '.join(known)}")
    return None


def _check_time(
    ck: Checker, v: Any, path: tuple, duration: float | None
) -> tuple[float | None, float | None, bool]:
    """(start, end, ok) of ``t``: a number or an interval [a, b]."""
    if isinstance(v, list):
        if len(v) != 2:
            ck.add(path, f"must be a time in seconds or an interval [start, end], got {v!r}")
            return None, None, False
        a = ck.number(v[0], path + (0,), ge=0, what=" (seconds)")
        b = ck.number(v[1], path + (1,), ge=0, what=" (seconds)")
        if a is None or b is None:
            return None, None, False
        if not b > a:
            ck.add(path, f"an interval must end after it starts, got [{a:g}, {b:g}]")
            return None, None, False
        if duration is not None and a > duration:
            ck.add(path, f"starts after the scene's duration ({duration:g} s), got {a:g}")
            return None, None, False
        return a, b, True
    a = ck.number(v, path, ge=0, what=" (seconds from the start)")
    if a is None:
        return None, None, False
    if duration is not None and a > duration:
        ck.add(path, f"is after the scene's duration ({duration:g} s): it would never fire, got {a:g}")
        return None, None, False
    return a, None, True


def _keyframe(
    ck: Checker,
    raw: Any,
    i: int,
    targets: Targets,
    duration: float | None,
    warnings: list[str],
) -> Keyframe | None:
    p: tuple = ("keyframes", i)
    if not isinstance(raw, dict):
        ck.add(p, f"each keyframe must be a mapping with keys {', '.join(KEYFRAME_KEYS)}, got {raw!r}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, KEYFRAME_KEYS)
    line = ck.line(p)

    def warn(path: tuple, msg: str) -> None:
        from engine.yamlio import field_name

        warnings.append(str(Problem(ck.file, ck.line(path), field_name(path), msg)))

    kw: dict[str, Any] = {"index": i, "line": line}
    has_t, has_when = raw.get("t") is not None, raw.get("when") is not None
    if has_t and has_when:
        ck.add(p, "give either t (a time) or when (an event), not both")
    elif not has_t and not has_when:
        ck.add(p, "missing t (seconds, or an interval [start, end]) or when (an event: {contact: ground})")
    interval = False
    if has_t and not has_when:
        a, b, ok = _check_time(ck, raw["t"], p + ("t",), duration)
        if ok:
            kw["t"], kw["t_end"] = a, b
            interval = b is not None
    if has_when and not has_t:
        w = raw["when"]
        wp = p + ("when",)
        if not isinstance(w, dict):
            ck.add(wp, f"must be a mapping such as {{contact: ground}} or {{contact: OBJECT}}, got {w!r}")
        else:
            ck.keys(w, wp, WHEN_KEYS, required=("contact",))
            c = w.get("contact")
            if "contact" in w:
                allowed = ["ground", *targets]
                if not isinstance(c, str) or c not in allowed:
                    ck.add(
                        wp + ("contact",),
                        f"unknown contact {c!r}{suggest(str(c), allowed)}; allowed: {', '.join(allowed)}",
                    )
                else:
                    kw["when"] = Trigger(contact=c)

    target = DEFAULT_TARGET
    if "target" in raw:
        tg = _check_target(ck, raw["target"], p + ("target",), targets)
        if tg is not None:
            target = tg
    kw["target"] = target
    if "region" in raw:
        r = raw["region"]
        if r not in REGIONS:
            msg = f"unknown region {r!r}{suggest(str(r), REGIONS)}; allowed: {', '.join(REGIONS)}"
            ck.add(p + ("region",), msg)
        else:
            kw["region"] = r
    if "tau" in raw:
        tau = ck.number(raw["tau"], p + ("tau",), ge=0, what=" (time constant in seconds; 0: at once)")
        if tau is not None:
            kw["tau"] = tau
    if "duration" in raw:
        d = ck.number(raw["duration"], p + ("duration",), gt=0, what=" (seconds)")
        if d is not None:
            if interval:
                ck.add(p + ("duration",), "give either an interval t: [start, end] or a duration, not both")
            elif kw.get("t") is not None:
                kw["t_end"] = kw["t"] + d
            else:
                kw["duration"] = d

    # --- actions ---
    if "set" in raw:
        s = raw["set"]
        sp = p + ("set",)
        if not isinstance(s, dict) or not s:
            ck.add(sp, f"must be a mapping of {', '.join(SET_KEYS)}, got {s!r}")
        else:
            ck.keys(s, sp, SET_KEYS)
            if "E" in s:
                E = ck.number(s["E"], sp + ("E",), gt=0, what=" (Young's modulus in Pa)")
                if E is not None and E < E_SAFE_MIN:
                    warn(sp + ("E",), f"E = {E:g} Pa is below the safe minimum; limited to {E_SAFE_MIN:g}")
                    E = E_SAFE_MIN
                kw["E"] = E
            if "nu" in s:
                nu = ck.number(s["nu"], sp + ("nu",), gt=-1, lt=0.5, what=" (Poisson's ratio)")
                if nu is not None and nu > NU_SAFE_MAX:
                    warn(sp + ("nu",), f"nu = {nu:g} is above the safe maximum; limited to {NU_SAFE_MAX:g}")
                    nu = NU_SAFE_MAX
                if nu is not None and nu < NU_SAFE_MIN:
                    warn(sp + ("nu",), f"nu = {nu:g} is below the safe minimum; limited to {NU_SAFE_MIN:g}")
                    nu = NU_SAFE_MIN
                kw["nu"] = nu
            if "rho" in s:
                rho = ck.number(s["rho"], sp + ("rho",), gt=0, what=" (density in kg/m^3)")
                if rho is not None and rho < RHO_SAFE_MIN:
                    msg = f"rho = {rho:g} kg/m^3 is below the safe minimum; limited to {RHO_SAFE_MIN:g}"
                    warn(sp + ("rho",), msg)
                    rho = RHO_SAFE_MIN
                kw["rho"] = rho
            if "material" in s:
                m = s["material"]
                if not isinstance(m, str) or m not in MATERIALS:
                    six = ", ".join(MATERIALS)
                    msg = f"unknown material {m!r}{suggest(str(m), MATERIALS)}; allowed: {six}"
                    ck.add(sp + ("material",), msg)
                else:
                    kw["material"] = m
    for key in ("impulse", "acceleration", "gravity"):
        if key in raw:
            v = ck.vector(raw[key], p + (key,))
            if v is not None:
                kw[key] = v
    if "pinned" in raw:
        b = ck.boolean(raw["pinned"], p + ("pinned",))
        if b is not None:
            kw["pinned"] = b

    present = [a for a in ACTIONS if a in raw]
    if not present:
        ck.add(p, f"the keyframe does nothing; give one of: {', '.join(ACTIONS)}")
    if "gravity" in raw and "target" in raw:
        ck.add(p + ("target",), "gravity is global and takes no target; use acceleration to push one target")
    if "gravity" in raw and "region" in raw:
        ck.add(p + ("region",), "gravity is global and takes no region")
    if "gravity" in raw and has_when:
        ck.add(p + ("when",), "gravity changes are global: give a time t, not an event")
    if interval or "duration" in raw:
        bad = [a for a in present if a not in INTERVAL_ACTIONS]
        if bad:
            ck.add(
                p + ("t",) if interval else p + ("duration",),
                f"an interval applies to {', '.join(INTERVAL_ACTIONS)} only, not to {', '.join(bad)}; "
                "use two keyframes",
            )
    if has_when and "target" in raw and kw.get("when") is not None and isinstance(raw["target"], str):
        obj = raw["target"].partition("/")[0]
        if obj == kw["when"].contact:
            ck.add(p + ("when", "contact"), f"an object cannot touch itself ('{obj}')")
    if "tau" in raw and not ({"set", "gravity"} & set(present)):
        warn(p + ("tau",), "tau applies to set and gravity only; ignored here")
    if "tau" in raw and "set" in raw and isinstance(raw["set"], dict):
        if not (set(raw["set"]) & set(SMOOTHED)):
            warn(p + ("tau",), "material swaps are at once; tau is ignored")
    if len(ck.problems) > n0:
        return None
    try:
        return Keyframe(**kw)
    except ValueError as exc:  # should not happen after the checks above
        ck.add(p, str(exc))
        return None


def _overlap(a: Keyframe, b: Keyframe) -> bool:
    return a.target == b.target and a.region == b.region


def _same_time(a: Keyframe, b: Keyframe) -> bool:
    if a.when is not None or b.when is not None:
        return a.when == b.when
    return a.t == b.t


def _contradictions(ck: Checker, kfs: list[Keyframe]) -> None:
    for j, b in enumerate(kfs):
        for a in kfs[:j]:
            if not _same_time(a, b):
                continue
            what = []
            if a.target == b.target and a.region == b.region:
                for prop in SMOOTHED:
                    va, vb = getattr(a, prop), getattr(b, prop)
                    if va is not None and vb is not None and (va != vb or a.tau != b.tau):
                        extra = f", tau {a.tau:g} vs {b.tau:g}" if a.tau != b.tau else ""
                        what.append(f"{prop} ({va:g} vs {vb:g}{extra})")
                if a.material is not None and b.material is not None and a.material != b.material:
                    what.append(f"material ({a.material} vs {b.material})")
                if a.pinned is not None and b.pinned is not None and a.pinned != b.pinned:
                    what.append(f"pinned ({a.pinned} vs {b.pinned})")
            if a.gravity is not None and b.gravity is not None and (a.gravity != b.gravity or a.tau != b.tau):
                what.append(f"gravity ({list(a.gravity)} vs {list(b.gravity)})")
            if what:
                when = f"t = {a.t:g} s" if a.when is None else f"when contact {a.when.contact}"
                ck.add(
                    ("keyframes", b.index),
                    f"contradicts keyframes[{a.index}] (line {a.line}): both act on '{b.target}' "
                    f"region {b.region} at {when} with different {', '.join(what)}",
                )


def read_timeline(
    path: str | Path, scene: Any, particles: Any = None
) -> tuple[Timeline | None, list[Problem], list[str]]:
    """Read and check a timeline: (timeline or None, problems, warnings).

    ``scene`` is a Scene, or (without one) a mapping object -> part names or a list of
    target names; ``particles`` (a ParticleSet) makes its part names the known targets."""
    path = Path(path)
    try:
        data, lines = load_yaml(path)
    except InputError as exc:
        return None, exc.problems, []
    if particles is not None:
        targets = scene_targets(scene, particles)
        duration = float(scene.sim.duration) if hasattr(scene, "sim") else None
    else:
        targets, duration = _as_targets(scene)
    return parse_timeline(data, lines, path, targets, duration)


def parse_timeline(
    data: Any,
    lines: dict | None,
    path: str | Path | None,
    targets: Targets,
    duration: float | None,
) -> tuple[Timeline | None, list[Problem], list[str]]:
    """Check parsed timeline data (as from YAML; the viewer passes its own dicts). ``lines``
    maps YAML paths to line numbers (None: no lines); ``targets`` is object -> part names
    (``scene_targets``); ``duration`` the scene's, s (None: not checked)."""
    ck = Checker(path if path is not None else "timeline", lines or {})
    tl_path = Path(path) if path is not None else None
    warnings: list[str] = []
    if data is None:
        return Timeline((), tl_path, duration, ()), [], []  # an empty file: no edits
    if not isinstance(data, dict):
        ck.add((), "the timeline must be a mapping with a 'keyframes' list")
        return None, ck.problems, warnings
    ck.keys(data, (), TIMELINE_KEYS)
    raw = data.get("keyframes")
    kfs: list[Keyframe] = []
    if raw is None:
        pass
    elif not isinstance(raw, list):
        ck.add(("keyframes",), f"must be a list of keyframes, got {raw!r}")
    else:
        for i, r in enumerate(raw):
            k = _keyframe(ck, r, i, targets, duration, warnings)
            if k is not None:
                kfs.append(k)
    _contradictions(ck, kfs)
    for k in kfs:
        if duration is not None and k.t is not None and k.t == duration and k.t_end is None:
            warnings.append(
                str(Problem(ck.file, k.line, f"keyframes[{k.index}].t", "fires at the very end: no effect"))
            )
    if ck.problems:
        return None, ck.problems, warnings
    return Timeline(tuple(kfs), tl_path, duration, tuple(warnings)), [], warnings


def validate_timeline(path: str | Path, scene: Any) -> list[Problem]:
    """Every problem of a timeline file against a scene (empty list: valid).

    ``scene``: a Scene, a mapping object -> part names, or a list of target names."""
    return read_timeline(path, scene)[1]


def load_timeline(path: str | Path, scene: Any, particles: Any = None) -> Timeline:
    """Load a timeline; raises InputError carrying every problem. Warnings: ``.warnings``."""
    tl, problems, _ = read_timeline(path, scene, particles)
    if problems or tl is None:
        raise InputError(problems)
    return tl


def empty_timeline(scene: Any = None) -> Timeline:
    """A timeline with no keyframes (the StaticController's behaviour, through the schedule)."""
    dur = float(scene.sim.duration) if scene is not None and hasattr(scene, "sim") else None
    return Timeline((), None, dur, ())


def timeline_to_data(tl: Timeline | Iterable[Keyframe]) -> dict:
    """The YAML-ready mapping of a timeline (inverse of the loader; the viewer saves with it)."""
    kfs = tl.keyframes if isinstance(tl, Timeline) else tuple(tl)
    out = []
    for k in kfs:
        d: dict[str, Any] = {}
        if k.when is not None:
            d["when"] = {"contact": k.when.contact}
        elif k.t_end is not None:
            d["t"] = [k.t, k.t_end]
        else:
            d["t"] = k.t
        if k.gravity is None or k.target != DEFAULT_TARGET:
            d["target"] = k.target
        if k.region != DEFAULT_REGION:
            d["region"] = k.region
        s = {p: getattr(k, p) for p in (*SMOOTHED, "material") if getattr(k, p) is not None}
        if s:
            d["set"] = s
        if k.tau != DEFAULT_TAU:
            d["tau"] = k.tau
        for a in ("impulse", "acceleration", "gravity"):
            if getattr(k, a) is not None:
                d[a] = list(getattr(k, a))
        if k.pinned is not None:
            d["pinned"] = k.pinned
        if k.duration is not None:
            d["duration"] = k.duration
        out.append(d)
    return {"keyframes": out}
