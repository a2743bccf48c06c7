"""Scene YAML -> Scene, with every problem named by file, line, field and what is allowed."""

from __future__ import annotations

import difflib
import os
import re
from pathlib import Path
from typing import Any

from . import fill_cache
from .materials import BOUND_MODES, MATERIALS
from .meshes import MeshError, part_names
from .scene import (
    CAMERA_KEYS,
    MESH_SUFFIXES,
    OBJECT_KEYS,
    PART_KEYS,
    SCENE_KEYS,
    SIM_KEYS,
    UP_AXES,
    CameraSpec,
    ObjectSpec,
    PartSpec,
    Scene,
    SimConfig,
)
from .yamlio import Checker, InputError, Problem, load_yaml, show, suggest

NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
ARCHES = ("auto", "cpu", "cuda")
MAX_GRID = 512
MAX_NAME = 128  #: longest object name
MAX_E = 1e13  #: Pa; stiffer than any real material (diamond is about 1.2e12)
MAX_RHO = 1e6  #: kg/m^3; denser than any real material (osmium is about 2.3e4)
TINY = 1e-30  #: smaller positive values underflow in single precision
MAX_COORD = 1e6  #: m; largest position or domain coordinate
MAX_SPEED = 1e5  #: m/s; largest initial velocity component
MIN_SCALE, MAX_SCALE = 1e-9, 1e9
MAX_SEED = 2**32 - 1
_BOOL_WORDS = {"yes": True, "on": True, "true": True, "no": False, "off": False, "false": False}


def _positive(ck: Checker, v: Any, path: tuple, top: float, what: str) -> float | None:
    """A positive physical value no larger than `top` and not so small that float32 reads it as 0."""
    x = ck.number(v, path, gt=0, le=top, what=what)
    if x is not None and x < TINY:
        ck.add(path, f"must be >= {TINY:g}{what} (smaller values are 0 in single precision), got {show(v)}")
        return None
    return x


def _part(ck: Checker, name: str, raw: Any, p: tuple) -> PartSpec | None:
    if isinstance(raw, str):
        return PartSpec(name=name, prompt=raw) if raw.strip() else PartSpec(name=name)
    if raw is None:
        return PartSpec(name=name)
    if not isinstance(raw, dict):
        ck.add(
            p, f"must be a part prompt (text) or a mapping with keys {', '.join(PART_KEYS)}, got {show(raw)}"
        )
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, PART_KEYS)
    kw: dict[str, Any] = {"name": name}
    if "prompt" in raw and raw["prompt"] is not None:
        kw["prompt"] = ck.string(raw["prompt"], p + ("prompt",))
    if raw.get("material") is not None:
        m = raw["material"]
        if not isinstance(m, str) or m not in MATERIALS:
            hint = suggest(m, MATERIALS) if isinstance(m, str) else ""
            ck.add(p + ("material",), f"unknown material {show(m)}{hint}; allowed: {', '.join(MATERIALS)}")
        else:
            kw["material"] = m
    if raw.get("E") is not None:
        kw["E"] = _positive(ck, raw["E"], p + ("E",), MAX_E, " (Young's modulus in Pa)")
    if raw.get("nu") is not None:
        kw["nu"] = ck.number(raw["nu"], p + ("nu",), gt=-1, lt=0.5, what=" (Poisson's ratio)")
    if raw.get("rho") is not None:
        kw["rho"] = _positive(ck, raw["rho"], p + ("rho",), MAX_RHO, " (density in kg/m^3)")
    if raw.get("yield_stress") is not None:
        kw["yield_stress"] = _positive(ck, raw["yield_stress"], p + ("yield_stress",), MAX_E, " (Pa)")
    if raw.get("friction_angle") is not None:
        kw["friction_angle"] = ck.number(
            raw["friction_angle"], p + ("friction_angle",), gt=0, lt=90, what=" (degrees)"
        )
    if raw.get("viscosity") is not None:
        kw["viscosity"] = ck.number(raw["viscosity"], p + ("viscosity",), ge=0, what=" (Pa·s)")
    if raw.get("hardening") is not None:
        kw["hardening"] = ck.number(raw["hardening"], p + ("hardening",), ge=0)
    if len(ck.problems) > n0:
        return None
    return PartSpec(**kw)


def _mesh_path(ck: Checker, m: Any, path: tuple, folder: Path) -> Path | None:
    """The mesh file named by `m` (relative to the scene's folder; ~ and absolute paths work)."""
    allowed = " ".join(MESH_SUFFIXES)
    if not isinstance(m, str) or not m.strip():
        ck.add(path, f"must be a path to a mesh file ({allowed}), got {show(m)}")
        return None
    try:
        mp = (folder / Path(m.strip()).expanduser()).resolve()
        is_dir, is_file = mp.is_dir(), mp.is_file()
        if not (is_dir or is_file) and "\\" in m:  # a Windows-style path: meshes\\knife.glb
            alt = (folder / Path(m.strip().replace("\\", "/")).expanduser()).resolve()
            if alt.is_file():
                mp, is_file = alt, True
    except (OSError, ValueError, RuntimeError) as exc:  # NUL byte, name too long, symlink loop
        why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        ck.add(path, f"not a usable path ({why}), got {show(m)}")
        return None
    if is_dir:
        ck.add(path, f"mesh file not found: {mp} is a folder; name a mesh file in it ({allowed})")
        return None
    if not is_file:
        ck.add(path, f"mesh file not found: {mp}{_near_file(mp)}")
        return None
    if mp.suffix.lower() not in MESH_SUFFIXES:
        ck.add(path, f"unsupported mesh format '{mp.suffix}'; allowed: {', '.join(MESH_SUFFIXES)}")
        return None
    if not os.access(mp, os.R_OK):
        ck.add(path, f"cannot read mesh file (permission denied): {mp}")
        return None
    return mp


_NAMES_CACHE: dict[tuple[str, int, int], list[str]] = {}


def _cached_part_names(mp: Path) -> list[str]:
    """part_names, read once per file version (a scene may use one mesh for many objects)."""
    st = mp.stat()
    key = (str(mp), st.st_mtime_ns, st.st_size)
    if key not in _NAMES_CACHE:
        if len(_NAMES_CACHE) > 64:
            _NAMES_CACHE.clear()
        names = fill_cache.load_part_names(mp)  # kept from an earlier run: no mesh reading
        if names is None:
            names = part_names(mp)
            fill_cache.store_part_names(mp, names)
        _NAMES_CACHE[key] = names
    return list(_NAMES_CACHE[key])


def _near_file(mp: Path) -> str:
    """' (did you mean NAME?)' for a file of the same folder with a close name, or ''."""
    try:
        if not mp.parent.is_dir():
            return f" (the folder {mp.parent} does not exist)"
        names = []
        for i, f in enumerate(mp.parent.iterdir()):
            if i > 2000:
                break
            if f.suffix.lower() in MESH_SUFFIXES:
                names.append(f.name)
    except (OSError, ValueError):
        return ""
    same = [n for n in names if n.lower() == mp.name.lower()]
    close = same or difflib.get_close_matches(mp.name, names, n=1, cutoff=0.75)
    return f" (did you mean '{close[0]}'?)" if close else ""


def _pinned(ck: Checker, pin: Any, p: tuple, known: list[str]) -> bool | tuple[str, ...] | None:
    """true/false, a list of part names, or one part name."""
    pp = p + ("pinned",)
    if isinstance(pin, bool):
        return pin
    if (
        isinstance(pin, str)
        and pin.strip()
        and pin.strip() not in known
        and pin.strip().lower() in _BOOL_WORDS
    ):
        return _BOOL_WORDS[pin.strip().lower()]
    one = isinstance(pin, str) and bool(pin.strip())
    if one:
        pin = [pin]  # a single part name
    if not isinstance(pin, list):
        ck.add(pp, f"must be true, false or a list of part names, got {show(pin)}")
        return None
    out: list[str] = []
    ok = True
    for j, x0 in enumerate(pin):
        x = str(x0) if isinstance(x0, int | float) and not isinstance(x0, bool) and str(x0) in known else x0
        if not isinstance(x, str) or not x.strip():
            ck.add(
                (pp if one else pp + (j,)),
                f"must be a part name (text), got {show(x)}; pinned takes true, false or a list of parts",
            )
            ok = False
            continue
        if known and x not in known:
            ck.add(
                (pp if one else pp + (j,)),
                f"part '{x}' is not in the mesh{suggest(x, known)}; the mesh has: {', '.join(known)}",
            )
            ok = False
            continue
        if x in out:
            ck.add((pp if one else pp + (j,)), f"part '{x}' is listed twice")
            ok = False
            continue
        out.append(x)
    return tuple(out) if ok else None


def _object(ck: Checker, raw: Any, i: int, folder: Path, check_mesh: bool) -> ObjectSpec | None:
    p: tuple = ("objects", i)
    if not isinstance(raw, dict):
        ck.add(p, f"each object must be a mapping with keys {', '.join(OBJECT_KEYS)}, got {show(raw)}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, OBJECT_KEYS, required=("name", "mesh"))
    kw: dict[str, Any] = {}
    if "name" in raw:
        name = raw["name"]
        if not isinstance(name, str) or not NAME_RE.match(name):
            ck.add(p + ("name",), f"must be a name of letters, digits, _ and - (unique), got {show(name)}")
        elif len(name) > MAX_NAME:
            ck.add(p + ("name",), f"must be at most {MAX_NAME} characters, got {len(name)}")
        else:
            kw["name"] = name
    mesh_names: list[str] | None = None
    if "mesh" in raw:
        mp = _mesh_path(ck, raw["mesh"], p + ("mesh",), folder)
        if mp is not None:
            kw["mesh"] = mp
            if check_mesh:
                try:
                    mesh_names = _cached_part_names(mp)
                except MeshError as exc:
                    ck.add(p + ("mesh",), f"{mp.name}: {exc}")
                except (KeyboardInterrupt, SystemExit):
                    raise
                except BaseException as exc:  # anything else inside mesh inspection is a problem line too
                    msg = " ".join(str(exc).split())[:120]
                    ck.add(p + ("mesh",), f"{mp.name}: cannot inspect mesh ({exc.__class__.__name__}: {msg})")
    if raw.get("prompt") is not None:
        kw["prompt"] = ck.string(raw["prompt"], p + ("prompt",))
    parts: list[PartSpec] = []
    rp = raw.get("parts")
    if rp is not None:
        if not isinstance(rp, dict):
            hint = ""
            if isinstance(rp, list) and rp and all(isinstance(x, dict) and len(x) == 1 for x in rp):
                hint = " (write 'blade: a steel blade' lines without the leading '- ')"
            elif isinstance(rp, list):
                hint = " (e.g. parts: {blade: a steel blade, handle: an oak handle})"
            ck.add(p + ("parts",), f"must map part names to prompts or part mappings{hint}, got {show(rp)}")
        else:
            single = mesh_names is not None and len(mesh_names) == 1
            if mesh_names is not None and single and len(rp) > 1:
                ck.add(
                    p + ("parts",),
                    f"the mesh has a single geometry, so it has one part (give it any one name, e.g. "
                    f"'{mesh_names[0]}'); got {len(rp)} parts: {', '.join(map(str, rp))}",
                )
            for pname, praw in rp.items():
                pp = p + ("parts", pname)
                if not isinstance(pname, str) or not pname.strip():
                    ck.add(pp, f"a part name must be text, got {show(pname)}")
                    continue
                if mesh_names is not None and pname not in mesh_names and not single:
                    ck.add(
                        pp,
                        f"part '{pname}' is not in the mesh{suggest(pname, mesh_names)}; "
                        f"the mesh has: {', '.join(mesh_names)}",
                    )
                    continue
                spec = _part(ck, str(pname), praw, pp)
                if spec is not None:
                    parts.append(spec)
    kw["parts"] = tuple(parts)
    if raw.get("position") is not None:
        kw["position"] = ck.vector(raw["position"], p + ("position",), limit=MAX_COORD, what=" (m)")
    if raw.get("rotation") is not None:
        kw["rotation"] = ck.vector(raw["rotation"], p + ("rotation",), what=" (Euler XYZ, degrees)")
    if raw.get("velocity") is not None:
        kw["velocity"] = ck.vector(raw["velocity"], p + ("velocity",), limit=MAX_SPEED, what=" (m/s)")
    if raw.get("scale") is not None:
        s = raw["scale"]
        if isinstance(s, list):
            v = ck.vector(s, p + ("scale",))
            if v is not None and not all(MIN_SCALE <= x <= MAX_SCALE for x in v):
                ck.add(
                    p + ("scale",),
                    f"every scale factor must be > 0 (from {MIN_SCALE:g} to {MAX_SCALE:g}), got {show(s)}",
                )
            kw["scale"] = v
        else:
            kw["scale"] = ck.number(
                s, p + ("scale",), gt=0, le=MAX_SCALE, what=" (a factor, or [sx, sy, sz])"
            )
            if kw["scale"] is not None and kw["scale"] < MIN_SCALE:
                ck.add(p + ("scale",), f"must be >= {MIN_SCALE:g}, got {show(s)}")
    if raw.get("size") is not None:
        if raw.get("scale") is not None:
            ck.add(
                p + ("size",),
                f"give either size (longest side in m) or scale (a factor), not both; got size "
                f"{show(raw['size'])} and scale {show(raw['scale'])}",
            )
        else:
            kw["size"] = ck.number(
                raw["size"], p + ("size",), gt=0, le=MAX_COORD, what=" (longest side of the object in m)"
            )
            if kw["size"] is not None and kw["size"] < MIN_SCALE:
                ck.add(p + ("size",), f"must be >= {MIN_SCALE:g} m, got {show(raw['size'])}")
    if raw.get("up") is not None:
        u = raw["up"]
        u = u.strip().lower() if isinstance(u, str) else u
        u = {"+y": "y", "+z": "z"}.get(u, u) if isinstance(u, str) else u
        if u not in UP_AXES:
            ck.add(
                p + ("up",),
                "must be y or z (the mesh's up axis; default y for .glb/.gltf, z otherwise), "
                f"got {show(raw['up'])}",
            )
        else:
            kw["up"] = u
    if raw.get("pinned") is not None:
        if mesh_names is not None:
            known = [parts[0].name] if len(mesh_names) == 1 and len(parts) == 1 else mesh_names
        else:
            known = [q.name for q in parts]
        kw["pinned"] = _pinned(ck, raw["pinned"], p, known)
    if raw.get("friction") is not None:
        kw["friction"] = ck.number(raw["friction"], p + ("friction",), ge=0, what=" (Coulomb coefficient)")
    if raw.get("restitution") is not None:
        kw["restitution"] = ck.number(raw["restitution"], p + ("restitution",), ge=0, le=1)
    if len(ck.problems) > n0:
        return None
    if "name" not in kw or "mesh" not in kw:  # never drop an object without saying why
        for key in ("name", "mesh"):
            if key not in kw:
                ck.add(
                    p + (key,),
                    "missing: every object needs a name (letters, digits, _ and -) and a mesh file",
                )
        return None
    return ObjectSpec(**kw)


def _sim(ck: Checker, raw: Any) -> SimConfig | None:
    p: tuple = ("sim",)
    if raw is None:
        return SimConfig(fit_spacing=True)
    if not isinstance(raw, dict):
        ck.add(p, f"must be a mapping with keys {', '.join(SIM_KEYS)}, got {show(raw)}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, SIM_KEYS)
    kw: dict[str, Any] = {}
    defaults = SimConfig()
    for (
        key
    ) in SIM_KEYS:  # null means "no bound" for c_max and "fit the scene" for domain; elsewhere it is a slip
        if key in raw and raw[key] is None and key not in ("c_max", "domain"):
            ck.add(
                p + (key,),
                f"has no value (null); give one, or leave the key out for the default "
                f"{show(getattr(defaults, key))}",
            )
    raw = {k: v for k, v in raw.items() if not (v is None and k not in ("c_max", "domain"))}
    if "duration" in raw:
        kw["duration"] = ck.number(raw["duration"], p + ("duration",), gt=0, le=600, what=" (seconds)")
    if "fps" in raw:
        kw["fps"] = ck.number(raw["fps"], p + ("fps",), gt=0, le=1000)
    if "grid" in raw:
        kw["grid"] = ck.number(
            raw["grid"],
            p + ("grid",),
            ge=4,
            le=MAX_GRID,
            integer=True,
            what=" (cells along the longest side)",
        )
    if raw.get("domain") is not None:
        d = raw["domain"]
        if not (isinstance(d, list) and len(d) == 2):
            ck.add(
                p + ("domain",),
                f"must be [[xmin, ymin, zmin], [xmax, ymax, zmax]] in m (or null), got {show(d)}",
            )
        else:
            lo = ck.vector(d[0], p + ("domain", 0), limit=MAX_COORD, what=" (m)")
            hi = ck.vector(d[1], p + ("domain", 1), limit=MAX_COORD, what=" (m)")
            if lo is not None and hi is not None:
                if any(b <= a for a, b in zip(lo, hi, strict=True)):
                    ck.add(p + ("domain",), f"every max must exceed its min, got {show(d)}")
                else:
                    kw["domain"] = (lo, hi)
    if "gravity" in raw:
        kw["gravity"] = ck.vector(raw["gravity"], p + ("gravity",), limit=1e4, what=" (m/s^2)")
    if "ground" in raw:
        kw["ground"] = ck.boolean(raw["ground"], p + ("ground",))
    if "c_max" in raw:
        kw["c_max"] = (
            None
            if raw["c_max"] is None
            else ck.number(raw["c_max"], p + ("c_max",), gt=0, what=" (m/s) or null")
        )
        if raw["c_max"] is not None and kw["c_max"] is None:
            pass
    if "bound" in raw:
        b = raw["bound"]
        if b not in BOUND_MODES:
            ck.add(
                p + ("bound",),
                f"must be one of {', '.join(BOUND_MODES)} (how c_max bounds stiffness: one shared "
                f"scale, or each particle clamped){suggest(str(b), BOUND_MODES)}, got {show(b)}",
            )
        else:
            kw["bound"] = b
    if "seed" in raw:
        kw["seed"] = ck.number(raw["seed"], p + ("seed",), ge=0, le=MAX_SEED, integer=True)
    if "cfl" in raw:
        kw["cfl"] = ck.number(raw["cfl"], p + ("cfl",), gt=0, le=1)
    if "particles_per_cell" in raw:
        kw["particles_per_cell"] = ck.number(
            raw["particles_per_cell"], p + ("particles_per_cell",), ge=1, le=4, integer=True
        )
    if "max_particles" in raw:
        kw["max_particles"] = ck.number(raw["max_particles"], p + ("max_particles",), ge=1, integer=True)
    if "spacing" in raw:
        kw["spacing"] = ck.number(
            raw["spacing"], p + ("spacing",), gt=0, le=MAX_COORD, what=" (particle spacing in m)"
        )
    kw["fit_spacing"] = "grid" not in raw and "spacing" not in raw
    if "arch" in raw:
        a = raw["arch"]
        if a not in ARCHES:
            ck.add(
                p + ("arch",),
                f"must be one of {', '.join(ARCHES)}{suggest(str(a), ARCHES)}, got {show(a)}",
            )
        else:
            kw["arch"] = a
    if len(ck.problems) > n0:
        return None
    return SimConfig(**kw)


def _camera(ck: Checker, raw: Any) -> CameraSpec | None:
    p: tuple = ("camera",)
    if raw is None:
        return None
    if not isinstance(raw, dict):
        ck.add(p, f"must be a mapping with keys {', '.join(CAMERA_KEYS)}, got {show(raw)}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, CAMERA_KEYS, required=("position",))
    kw: dict[str, Any] = {}
    if "position" in raw:
        kw["position"] = ck.vector(raw["position"], p + ("position",), limit=MAX_COORD, what=" (m)")
    if "look_at" in raw:
        kw["look_at"] = ck.vector(raw["look_at"], p + ("look_at",), limit=MAX_COORD, what=" (m)")
    if "fov" in raw:
        kw["fov"] = ck.number(raw["fov"], p + ("fov",), gt=0, lt=180, what=" (vertical, degrees)")
    if len(ck.problems) > n0 or kw.get("position") is None:
        return None
    cam = CameraSpec(**kw)
    if sum((a - b) ** 2 for a, b in zip(cam.position, cam.look_at, strict=True)) < 1e-12:
        ck.add(
            p,
            f"position and look_at must differ (both {show(list(cam.position))}; look_at default: [0, 0, 0])",
        )
        return None
    return cam


def read_scene(path: str | Path, check_mesh: bool = True) -> tuple[Scene | None, list[Problem]]:
    """Read and check a scene file: (scene or None, problems). Never raises on bad input: anything
    unexpected while reading becomes a problem line too."""
    try:
        return _read_scene(Path(path), check_mesh)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as exc:
        msg = " ".join(str(exc).split())[:160]
        return None, [
            Problem(str(path), None, "", f"cannot read the scene ({exc.__class__.__name__}: {msg})")
        ]


def _read_scene(path: Path, check_mesh: bool) -> tuple[Scene | None, list[Problem]]:
    try:
        data, lines = load_yaml(path)
    except InputError as exc:
        return None, exc.problems
    ck = Checker(path, lines)
    if data is None:
        ck.add((), "the scene is empty; it needs an 'objects' list")
        return None, ck.problems
    if not isinstance(data, dict):
        ck.add((), f"the scene must be a mapping with keys {', '.join(SCENE_KEYS)}, got {show(data)}")
        return None, ck.problems
    ck.keys(data, (), SCENE_KEYS, required=("objects",))
    objs_raw = data.get("objects")
    objects: list[ObjectSpec] = []
    if "objects" in data:
        if not isinstance(objs_raw, list) or not objs_raw:
            ck.add(("objects",), "must be a non-empty list of objects")
        else:
            seen: dict[str, int] = {}
            for i, o in enumerate(objs_raw):
                spec = _object(ck, o, i, path.parent, check_mesh)
                nm = o.get("name") if isinstance(o, dict) else None
                if isinstance(nm, str):
                    if nm in seen:
                        ck.add(
                            ("objects", i, "name"), f"duplicate object name '{nm}' (also objects[{seen[nm]}])"
                        )
                    else:
                        seen[nm] = i
                if spec is not None:
                    objects.append(spec)
    sim = _sim(ck, data.get("sim"))
    cam = _camera(ck, data.get("camera"))
    if not ck.problems and not objects:  # never hand back an empty scene without a reason
        ck.add(("objects",), "the scene has no usable objects")
    if ck.problems:
        return None, ck.problems
    return Scene(
        path=path.resolve(), objects=tuple(objects), sim=sim or SimConfig(fit_spacing=True), camera=cam
    ), []


def validate_scene(path: str | Path) -> list[Problem]:
    """Every problem of a scene file (empty list: valid)."""
    return read_scene(path)[1]


def load_scene(path: str | Path) -> Scene:
    """Load a scene file; raises InputError carrying every problem."""
    scene, problems = read_scene(path)
    if problems or scene is None:
        raise InputError(problems)
    return scene
