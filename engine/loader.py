"""Scene YAML -> Scene, with every problem named by file, line, field and what is allowed."""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

from .materials import MATERIALS
from .meshes import MeshError, part_names
from .scene import (
    CAMERA_KEYS,
    MESH_SUFFIXES,
    OBJECT_KEYS,
    PART_KEYS,
    SCENE_KEYS,
    SIM_KEYS,
    CameraSpec,
    ObjectSpec,
    PartSpec,
    Scene,
    SimConfig,
)
from .yamlio import Checker, InputError, Problem, load_yaml, suggest

NAME_RE = re.compile(r"^[A-Za-z0-9_-]+$")
ARCHES = ("auto", "cpu", "cuda")
MAX_GRID = 512


def _part(ck: Checker, name: str, raw: Any, p: tuple) -> PartSpec | None:
    if isinstance(raw, str):
        return PartSpec(name=name, prompt=raw) if raw.strip() else PartSpec(name=name)
    if raw is None:
        return PartSpec(name=name)
    if not isinstance(raw, dict):
        ck.add(p, f"must be a part prompt (text) or a mapping with keys {', '.join(PART_KEYS)}, got {raw!r}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, PART_KEYS)
    kw: dict[str, Any] = {"name": name}
    if "prompt" in raw and raw["prompt"] is not None:
        kw["prompt"] = ck.string(raw["prompt"], p + ("prompt",))
    if raw.get("material") is not None:
        m = raw["material"]
        if not isinstance(m, str) or m not in MATERIALS:
            ck.add(p + ("material",), f"unknown material {m!r}{suggest(str(m), MATERIALS)}; allowed: {', '.join(MATERIALS)}")
        else:
            kw["material"] = m
    if raw.get("E") is not None:
        kw["E"] = ck.number(raw["E"], p + ("E",), gt=0, what=" (Young's modulus in Pa)")
    if raw.get("nu") is not None:
        kw["nu"] = ck.number(raw["nu"], p + ("nu",), gt=-1, lt=0.5, what=" (Poisson's ratio)")
    if raw.get("rho") is not None:
        kw["rho"] = ck.number(raw["rho"], p + ("rho",), gt=0, what=" (density in kg/m^3)")
    if raw.get("yield_stress") is not None:
        kw["yield_stress"] = ck.number(raw["yield_stress"], p + ("yield_stress",), gt=0, what=" (Pa)")
    if raw.get("friction_angle") is not None:
        kw["friction_angle"] = ck.number(raw["friction_angle"], p + ("friction_angle",), gt=0, lt=90, what=" (degrees)")
    if raw.get("viscosity") is not None:
        kw["viscosity"] = ck.number(raw["viscosity"], p + ("viscosity",), ge=0, what=" (Pa·s)")
    if raw.get("hardening") is not None:
        kw["hardening"] = ck.number(raw["hardening"], p + ("hardening",), ge=0)
    if len(ck.problems) > n0:
        return None
    return PartSpec(**kw)


def _object(ck: Checker, raw: Any, i: int, folder: Path, check_mesh: bool) -> ObjectSpec | None:
    p: tuple = ("objects", i)
    if not isinstance(raw, dict):
        ck.add(p, f"each object must be a mapping with keys {', '.join(OBJECT_KEYS)}, got {raw!r}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, OBJECT_KEYS, required=("name", "mesh"))
    kw: dict[str, Any] = {}
    name = raw.get("name")
    if name is not None:
        if not isinstance(name, str) or not NAME_RE.match(name):
            ck.add(p + ("name",), f"must use only letters, digits, _ and -, got {name!r}")
        else:
            kw["name"] = name
    mesh_names: list[str] | None = None
    if raw.get("mesh") is not None:
        m = raw["mesh"]
        if not isinstance(m, str) or not m.strip():
            ck.add(p + ("mesh",), f"must be a path to a mesh file ({' '.join(MESH_SUFFIXES)}), got {m!r}")
        else:
            mp = (folder / m).resolve()
            if not mp.is_file():
                ck.add(p + ("mesh",), f"mesh file not found: {mp}")
            elif mp.suffix.lower() not in MESH_SUFFIXES:
                ck.add(p + ("mesh",), f"unsupported mesh format '{mp.suffix}'; allowed: {', '.join(MESH_SUFFIXES)}")
            else:
                kw["mesh"] = mp
                if check_mesh:
                    try:
                        mesh_names = part_names(mp)
                    except MeshError as exc:
                        ck.add(p + ("mesh",), f"{mp.name}: {exc}")
    elif "mesh" in raw:
        ck.add(p + ("mesh",), "must be a path to a mesh file")
    if raw.get("prompt") is not None:
        kw["prompt"] = ck.string(raw["prompt"], p + ("prompt",))
    parts: list[PartSpec] = []
    rp = raw.get("parts")
    if rp is not None:
        if not isinstance(rp, dict):
            ck.add(p + ("parts",), f"must map part names to prompts or part mappings, got {rp!r}")
        else:
            single_ok = mesh_names is not None and len(mesh_names) == 1 and len(rp) == 1
            for pname, praw in rp.items():
                pp = p + ("parts", pname)
                if mesh_names is not None and pname not in mesh_names and not single_ok:
                    ck.add(pp, f"part '{pname}' is not in the mesh{suggest(pname, mesh_names)}; the mesh has: {', '.join(mesh_names)}")
                    continue
                spec = _part(ck, str(pname), praw, pp)
                if spec is not None:
                    parts.append(spec)
    kw["parts"] = tuple(parts)
    for key in ("position", "rotation", "velocity"):
        if raw.get(key) is not None:
            kw[key] = ck.vector(raw[key], p + (key,))
    if raw.get("scale") is not None:
        s = raw["scale"]
        if isinstance(s, list):
            v = ck.vector(s, p + ("scale",))
            if v is not None and min(v) <= 0:
                ck.add(p + ("scale",), f"every scale factor must be > 0, got {s!r}")
            kw["scale"] = v
        else:
            kw["scale"] = ck.number(s, p + ("scale",), gt=0)
    if raw.get("pinned") is not None:
        pin = raw["pinned"]
        if isinstance(pin, bool):
            kw["pinned"] = pin
        elif isinstance(pin, list) and all(isinstance(x, str) for x in pin):
            known = mesh_names if mesh_names is not None else [q.name for q in parts]
            if len(known) == 1 and len(parts) == 1:
                known = [parts[0].name]
            for j, x in enumerate(pin):
                if known and x not in known:
                    ck.add(p + ("pinned", j), f"part '{x}' is not in the mesh{suggest(x, known)}; the mesh has: {', '.join(known)}")
            kw["pinned"] = tuple(pin)
        else:
            ck.add(p + ("pinned",), f"must be true, false or a list of part names, got {pin!r}")
    if raw.get("friction") is not None:
        kw["friction"] = ck.number(raw["friction"], p + ("friction",), ge=0, what=" (Coulomb coefficient)")
    if raw.get("restitution") is not None:
        kw["restitution"] = ck.number(raw["restitution"], p + ("restitution",), ge=0, le=1)
    if len(ck.problems) > n0 or "name" not in kw or "mesh" not in kw:
        return None
    return ObjectSpec(**kw)


def _sim(ck: Checker, raw: Any) -> SimConfig | None:
    p: tuple = ("sim",)
    if raw is None:
        return SimConfig()
    if not isinstance(raw, dict):
        ck.add(p, f"must be a mapping with keys {', '.join(SIM_KEYS)}, got {raw!r}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, SIM_KEYS)
    kw: dict[str, Any] = {}
    if "duration" in raw:
        kw["duration"] = ck.number(raw["duration"], p + ("duration",), gt=0, le=600, what=" (seconds)")
    if "fps" in raw:
        kw["fps"] = ck.number(raw["fps"], p + ("fps",), gt=0, le=1000)
    if "grid" in raw:
        kw["grid"] = ck.number(raw["grid"], p + ("grid",), ge=4, le=MAX_GRID, integer=True, what=" (cells along the longest side)")
    if raw.get("domain") is not None:
        d = raw["domain"]
        if not (isinstance(d, list) and len(d) == 2):
            ck.add(p + ("domain",), f"must be [[xmin, ymin, zmin], [xmax, ymax, zmax]], got {d!r}")
        else:
            lo = ck.vector(d[0], p + ("domain", 0))
            hi = ck.vector(d[1], p + ("domain", 1))
            if lo is not None and hi is not None:
                if any(b <= a for a, b in zip(lo, hi, strict=True)):
                    ck.add(p + ("domain",), f"every max must exceed its min, got {d!r}")
                else:
                    kw["domain"] = (lo, hi)
    if "gravity" in raw:
        kw["gravity"] = ck.vector(raw["gravity"], p + ("gravity",))
    if "ground" in raw:
        kw["ground"] = ck.boolean(raw["ground"], p + ("ground",))
    if "c_max" in raw:
        kw["c_max"] = None if raw["c_max"] is None else ck.number(raw["c_max"], p + ("c_max",), gt=0, what=" (m/s) or null")
        if raw["c_max"] is not None and kw["c_max"] is None:
            pass
    if "seed" in raw:
        kw["seed"] = ck.number(raw["seed"], p + ("seed",), ge=0, integer=True)
    if "cfl" in raw:
        kw["cfl"] = ck.number(raw["cfl"], p + ("cfl",), gt=0, le=1)
    if "particles_per_cell" in raw:
        kw["particles_per_cell"] = ck.number(raw["particles_per_cell"], p + ("particles_per_cell",), ge=1, le=4, integer=True)
    if "max_particles" in raw:
        kw["max_particles"] = ck.number(raw["max_particles"], p + ("max_particles",), ge=1, integer=True)
    if "arch" in raw:
        a = raw["arch"]
        if a not in ARCHES:
            ck.add(p + ("arch",), f"must be one of {', '.join(ARCHES)}, got {a!r}")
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
        ck.add(p, f"must be a mapping with keys {', '.join(CAMERA_KEYS)}, got {raw!r}")
        return None
    n0 = len(ck.problems)
    ck.keys(raw, p, CAMERA_KEYS, required=("position",))
    kw: dict[str, Any] = {}
    if "position" in raw:
        kw["position"] = ck.vector(raw["position"], p + ("position",))
    if "look_at" in raw:
        kw["look_at"] = ck.vector(raw["look_at"], p + ("look_at",))
    if "fov" in raw:
        kw["fov"] = ck.number(raw["fov"], p + ("fov",), gt=0, lt=180, what=" (vertical, degrees)")
    if len(ck.problems) > n0 or kw.get("position") is None:
        return None
    cam = CameraSpec(**kw)
    if tuple(cam.position) == tuple(cam.look_at):
        ck.add(p, "position and look_at must differ")
        return None
    return cam


def read_scene(path: str | Path, check_mesh: bool = True) -> tuple[Scene | None, list[Problem]]:
    """Read and check a scene file: (scene or None, problems)."""
    path = Path(path)
    try:
        data, lines = load_yaml(path)
    except InputError as exc:
        return None, exc.problems
    ck = Checker(path, lines)
    if data is None:
        ck.add((), "the scene is empty; it needs an 'objects' list")
        return None, ck.problems
    if not isinstance(data, dict):
        ck.add((), f"the scene must be a mapping with keys {', '.join(SCENE_KEYS)}")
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
                        ck.add(("objects", i, "name"), f"duplicate object name '{nm}' (also objects[{seen[nm]}])")
                    else:
                        seen[nm] = i
                if spec is not None:
                    objects.append(spec)
    sim = _sim(ck, data.get("sim"))
    cam = _camera(ck, data.get("camera"))
    if ck.problems:
        return None, ck.problems
    return Scene(path=path.resolve(), objects=tuple(objects), sim=sim or SimConfig(), camera=cam), []


def validate_scene(path: str | Path) -> list[Problem]:
    """Every problem of a scene file (empty list: valid)."""
    return read_scene(path)[1]


def load_scene(path: str | Path) -> Scene:
    """Load a scene file; raises InputError carrying every problem."""
    scene, problems = read_scene(path)
    if problems or scene is None:
        raise InputError(problems)
    return scene
