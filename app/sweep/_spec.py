"""The sweep file: reading, checking, and expanding it into variants (no Ray, no taichi here).

A sweep file names a base scene (and optionally a timeline) and ``vary:`` entries, each a path into
the scene or the timeline (``objects.jelly.parts.body.E``, ``keyframes[0].t``, ``sim.seed``,
``camera.position``) with the values it takes. The entries are combined as a grid (every
combination, the default), zipped (the i-th value of each), or drawn at random (``samples``
draws from ranges). Each variant is the base files with its values written in: its scene and
timeline texts are built here and checked by the same loaders ``physchoreo simulate`` uses, so a
bad value is rejected with the sweep file's line before any simulation starts.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
import re
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from engine.scene import CAMERA_KEYS, OBJECT_KEYS, PART_KEYS, SCENE_KEYS, SIM_KEYS
from engine.yamlio import Checker, InputError, Problem, field_name, load_yaml, show, suggest

SWEEP_KEYS = ("scene", "timeline", "mode", "samples", "seed", "vary", "outputs", "export")
MODES = ("grid", "zip", "random")
OUTPUTS = ("video", "rrd", "ply", "usd", "trajectory")
EXPORT_KEYS = ("frames", "fps", "size", "render")
#: Export settings of a variant's video unless the sweep file's ``export:`` says otherwise.
EXPORT_DEFAULTS: dict[str, Any] = {"frames": 49, "fps": 24.0, "size": [640, 352], "render": "both"}
#: Random draws: forms of a range.
DISTRIBUTIONS = ("range", "uniform", "log_uniform", "choice")
#: Keys whose ``range`` draws are log-uniform (scale quantities); others are uniform.
LOG_KEYS = ("E", "yield_stress", "viscosity")
#: Keys whose values are integers (random draws are rounded).
INT_KEYS = ("seed", "grid", "particles_per_cell", "max_particles")
MAX_VARIANTS = 10_000
#: Random draws keep this many significant digits (readable labels, stable ids).
DRAW_DIGITS = 4
TIMELINE_KEYS_ROOT = "keyframes"

_NAME = r"[A-Za-z0-9_-]+(?:\[\d+\])*"
_PATH = re.compile(rf"{_NAME}(?:\.{_NAME})*")


@dataclass(frozen=True)
class Axis:
    """One ``vary`` entry."""

    path: str  #: as written in the sweep file
    steps: tuple[Any, ...]  #: concrete path in the scene or timeline data (names resolved to indices)
    target: str  #: "scene" or "timeline"
    line: int | None
    values: tuple[Any, ...] = ()  #: grid, zip, random choice
    value_lines: tuple[int | None, ...] = ()
    dist: tuple[str, float, float] | None = None  #: random: ("uniform" | "log_uniform", lo, hi)

    @property
    def leaf(self) -> str:
        keys = [s for s in self.steps if isinstance(s, str)]
        return keys[-1] if keys else ""


@dataclass
class Variant:
    """One combination of values, ready to run."""

    id: str  #: stable hash of the values (also the folder name)
    values: dict[str, Any]  #: vary path (as written) -> value
    scene_text: str  #: the variant's scene YAML (mesh paths absolute)
    timeline_text: str | None  #: the variant's timeline YAML (None: no timeline)
    fingerprint: str = ""  #: hash of everything the outputs depend on (resume check)

    def label(self, width: int = 60) -> str:
        """``E=1e+04, t=0.2`` (the last key of each path), for the contact sheet."""
        parts = []
        for p, v in self.values.items():
            key = re.split(r"[.\[]", p.replace("]", ""))
            name = key[-1] if not key[-1].isdigit() else f"{key[-2]}[{key[-1]}]"
            parts.append(f"{name}={_short(v)}")
        text = ", ".join(parts)
        return text if len(text) <= width else text[: width - 3] + "..."


@dataclass
class Sweep:
    """A checked sweep file."""

    path: Path  #: as given (problems name it so)
    scene_path: Path
    timeline_path: Path | None
    mode: str
    samples: int | None
    seed: int
    axes: list[Axis]
    outputs: tuple[str, ...]
    export: dict[str, Any]
    variants: list[Variant] = field(default_factory=list)
    paint_path: Path | None = None  #: the base scene's paint sidecar, copied beside each variant


def _short(v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.3g}"
    if isinstance(v, list | tuple):
        return "[" + ",".join(_short(x) for x in v) + "]"
    return str(v)


def _num_key(v: Any) -> Any:
    """Values for hashing: every number a float, so 1000 and 1e3 are the same variant."""
    if isinstance(v, bool) or v is None or isinstance(v, str):
        return v
    if isinstance(v, int | float):
        return float(v)
    if isinstance(v, list | tuple):
        return [_num_key(x) for x in v]
    if isinstance(v, dict):
        return {str(k): _num_key(x) for k, x in sorted(v.items())}
    return str(v)


def variant_id(values: dict[str, Any]) -> str:
    """12 hex digits of the SHA-256 of the values (path order does not matter)."""
    blob = json.dumps(sorted((k, _num_key(v)) for k, v in values.items()), separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


# ---------------------------------------------------------------------------- vary paths
def parse_path(text: str) -> list[Any] | None:
    """``objects.jelly.parts.body.E`` -> ['objects', 'jelly', 'parts', 'body', 'E'];
    ``keyframes[0].t`` -> ['keyframes', 0, 't']. None when it is not a path."""
    if not isinstance(text, str) or not _PATH.fullmatch(text):
        return None
    out: list[Any] = []
    for seg in text.split("."):
        name, _, rest = seg.partition("[")
        out.append(name)
        if rest:
            out += [int(i) for i in rest.rstrip("]").split("][")]
    return out


def _keys_msg(word: str, allowed: tuple[str, ...] | list[str], what: str) -> str:
    return f"unknown {what} '{word}'{suggest(str(word), list(allowed))}; allowed: {', '.join(allowed)}"


def resolve(
    steps: list[Any], scene: dict, timeline: dict | None, has_timeline: bool
) -> tuple[str, tuple[Any, ...]]:
    """Check a parsed path against the base data and the allowed keys; returns (target,
    concrete steps with object names as indices). Raises ValueError with the reason."""
    root = steps[0]
    roots = (*SCENE_KEYS, TIMELINE_KEYS_ROOT)
    if not isinstance(root, str) or root not in roots:
        raise ValueError(_keys_msg(str(root), roots, "root"))
    if root == TIMELINE_KEYS_ROOT:
        if not has_timeline:
            raise ValueError("varies a keyframe, but the sweep names no timeline (add 'timeline:')")
        return "timeline", _resolve_timeline(steps, timeline or {})
    return "scene", _resolve_scene(steps, scene)


def _tail(steps: list[Any], i: int, done: tuple[Any, ...]) -> tuple[Any, ...]:
    """After a leaf key only list indices may follow (``position[0]``)."""
    rest = steps[i:]
    for s in rest:
        if not isinstance(s, int):
            raise ValueError(f"'{field_name(done)}' is a value: nothing but an index like [0] may follow it")
    return done + tuple(rest)


def _resolve_scene(steps: list[Any], scene: dict) -> tuple[Any, ...]:
    root = steps[0]
    if len(steps) < 2:
        raise ValueError(f"'{root}' alone is a section; name a value in it, e.g. {_example(root)}")
    if root == "sim":
        key = steps[1]
        if key not in SIM_KEYS:
            raise ValueError(_keys_msg(str(key), SIM_KEYS, "sim key"))
        return _tail(steps, 2, ("sim", key))
    if root == "camera":
        key = steps[1]
        if key not in CAMERA_KEYS:
            raise ValueError(_keys_msg(str(key), CAMERA_KEYS, "camera key"))
        return _tail(steps, 2, ("camera", key))
    # objects
    objs = scene.get("objects") if isinstance(scene, dict) else None
    objs = objs if isinstance(objs, list) else []
    names = [o.get("name") for o in objs if isinstance(o, dict)]
    sel = steps[1]
    if isinstance(sel, int):
        if sel >= len(objs):
            raise ValueError(f"objects[{sel}]: the scene has {len(objs)} objects")
        oi = sel
    else:
        if sel not in names:
            raise ValueError(_keys_msg(str(sel), [str(n) for n in names], "object"))
        oi = names.index(sel)
    if len(steps) < 3:
        raise ValueError("an object alone is not a value; name one of its keys, e.g. objects.NAME.position")
    key = steps[2]
    if key not in OBJECT_KEYS:
        raise ValueError(_keys_msg(str(key), OBJECT_KEYS, "object key"))
    if key in ("name", "mesh"):
        raise ValueError(f"'{key}' cannot be varied (it names the object or its file)")
    if key != "parts":
        return _tail(steps, 3, ("objects", oi, key))
    if len(steps) < 5 or not isinstance(steps[3], str):
        raise ValueError("name a part and one of its keys, e.g. objects.NAME.parts.PART.E")
    pkey = steps[4]
    if pkey not in PART_KEYS:
        raise ValueError(_keys_msg(str(pkey), PART_KEYS, "part key"))
    return _tail(steps, 5, ("objects", oi, "parts", steps[3], pkey))


def _resolve_timeline(steps: list[Any], timeline: dict) -> tuple[Any, ...]:
    from timeline.schema import KEYFRAME_KEYS, SET_KEYS, WHEN_KEYS

    kfs = timeline.get("keyframes") if isinstance(timeline, dict) else None
    kfs = kfs if isinstance(kfs, list) else []
    if len(steps) < 3 or not isinstance(steps[1], int):
        raise ValueError("name a keyframe by its index and one of its keys, e.g. keyframes[0].t")
    k = steps[1]
    if k >= len(kfs):
        raise ValueError(f"keyframes[{k}]: the timeline has {len(kfs)} keyframes")
    key = steps[2]
    if key not in KEYFRAME_KEYS:
        raise ValueError(_keys_msg(str(key), KEYFRAME_KEYS, "keyframe key"))
    if key in ("set", "when"):
        allowed = SET_KEYS if key == "set" else WHEN_KEYS
        if len(steps) < 4:
            raise ValueError(f"name a key of '{key}': {', '.join(allowed)}")
        if steps[3] not in allowed:
            raise ValueError(_keys_msg(str(steps[3]), allowed, f"'{key}' key"))
        return _tail(steps, 4, ("keyframes", k, key, steps[3]))
    return _tail(steps, 3, ("keyframes", k, key))


def _example(root: str) -> str:
    return {"sim": "sim.seed", "camera": "camera.position", "objects": "objects.NAME.parts.PART.E"}.get(
        root, "sim.seed"
    )


def apply_value(data: dict, steps: tuple[Any, ...], value: Any) -> None:
    """Write ``value`` at ``steps`` into ``data`` (in place), making the mappings on the way
    (``camera``, ``sim``, ``parts``, a part given as a prompt becomes ``{prompt: ...}``)."""
    node: Any = data
    for i, s in enumerate(steps[:-1]):
        nxt = steps[i + 1]
        if isinstance(s, int):
            if not isinstance(node, list) or s >= len(node):
                raise ValueError(f"{field_name(steps[: i + 1])}: no such item in the base file")
            if node[s] is None and not isinstance(nxt, int):
                node[s] = {}
            node = node[s]
            continue
        if not isinstance(node, dict):
            raise ValueError(f"{field_name(steps[:i])} is not a mapping in the base file")
        cur = node.get(s)
        if isinstance(nxt, int):
            if not isinstance(cur, list):
                raise ValueError(f"{field_name(steps[: i + 1])} is not a list in the base file")
        elif cur is None:
            node[s] = cur = {}
        elif isinstance(cur, str) and i == 3 and steps[0] == "objects" and steps[2] == "parts":
            node[s] = cur = {"prompt": cur}  # a part written as its prompt
        elif not isinstance(cur, dict):
            raise ValueError(f"{field_name(steps[: i + 1])} is not a mapping in the base file")
        node = cur
    last = steps[-1]
    if isinstance(last, int):
        if not isinstance(node, list) or last >= len(node):
            raise ValueError(f"{field_name(steps)}: no such item in the base file")
    elif not isinstance(node, dict):
        raise ValueError(f"{field_name(steps[:-1])} is not a mapping in the base file")
    node[last] = value


# ---------------------------------------------------------------------------- reading
def _rel(base: Path, p: str) -> Path:
    q = Path(p).expanduser()
    return (q if q.is_absolute() else base / q).resolve()


def _mesh_abs(scene_data: dict, folder: Path) -> None:
    for o in scene_data.get("objects") or []:
        if isinstance(o, dict) and isinstance(o.get("mesh"), str):
            o["mesh"] = str(_rel(folder, o["mesh"]))


def read_sweep(path: str | Path) -> Sweep:
    """Read and check a sweep file and every variant it makes; raises InputError with every
    problem (file, line, key, what is allowed) before anything is simulated."""
    path = Path(path)
    data, lines = load_yaml(path)
    ck = Checker(path, lines)
    if not isinstance(data, dict):
        ck.add((), f"the sweep file must be a mapping with keys {', '.join(SWEEP_KEYS)}, got {show(data)}")
        raise InputError(ck.problems)
    ck.keys(data, (), SWEEP_KEYS, required=("scene", "vary"))
    folder = path.resolve().parent
    scene_path = tl_path = None
    for key in ("scene", "timeline"):
        if key in data and data[key] is not None:
            v = ck.string(data[key], (key,))
            if v is not None:
                p = _rel(folder, v)
                if not p.is_file():
                    ck.add((key,), f"file not found: {p}")
                elif key == "scene":
                    scene_path = p
                else:
                    tl_path = p
    mode = data.get("mode", "grid")
    if mode not in MODES:
        ck.add(("mode",), f"must be one of {', '.join(MODES)}{suggest(str(mode), MODES)}, got {show(mode)}")
        mode = None
    samples = None
    if "samples" in data:
        samples = ck.number(data["samples"], ("samples",), ge=1, le=MAX_VARIANTS, integer=True)
        if mode in ("grid", "zip"):
            ck.add(("samples",), f"is for mode: random (this sweep is mode: {mode})")
    elif mode == "random":
        ck.add(("mode",), "mode: random needs 'samples: N' (how many variants to draw)")
    seed: float = 0
    if "seed" in data:
        seed = ck.number(data["seed"], ("seed",), ge=0, le=2**32 - 1, integer=True) or 0
    outputs = _outputs(ck, data.get("outputs", ["video"]))
    export = _export_settings(ck, data.get("export"))
    if scene_path is None:
        raise InputError(ck.problems)
    # the base files on their own, with their own lines
    from app.run import load_inputs

    try:
        load_inputs(scene_path, tl_path)
    except InputError as exc:
        raise InputError(ck.problems + exc.problems) from None
    scene_data, _ = load_yaml(scene_path)
    tl_data = load_yaml(tl_path)[0] if tl_path is not None else None
    axes = _axes(ck, data.get("vary"), mode, scene_data, tl_data, tl_path is not None)
    if ck.problems:
        raise InputError(_by_line(ck.problems))
    from engine.paint import paint_path

    pp = paint_path(scene_path)
    sweep = Sweep(
        path=path,
        scene_path=scene_path,
        timeline_path=tl_path,
        mode=str(mode),
        samples=int(samples) if samples is not None else None,
        seed=int(seed),
        axes=axes,
        outputs=outputs,
        export=export,
        paint_path=pp if pp.is_file() else None,
    )
    combos = _combinations(ck, sweep)
    if ck.problems:
        raise InputError(ck.problems)
    sweep.variants = _variants(ck, sweep, combos, scene_data, tl_data)
    if ck.problems:
        raise InputError(_by_line(ck.problems))
    return sweep


def _by_line(problems: list[Problem]) -> list[Problem]:
    return sorted(problems, key=lambda p: (p.file, p.line or 0))


def _outputs(ck: Checker, raw: Any) -> tuple[str, ...]:
    if isinstance(raw, str):
        raw = [raw]
    if not isinstance(raw, list) or not raw:
        ck.add(("outputs",), f"must be a list of {', '.join(OUTPUTS)}, got {show(raw)}")
        return ()
    out: list[str] = []
    for i, o in enumerate(raw):
        if o not in OUTPUTS:
            ck.add(
                ("outputs", i),
                f"must be one of {', '.join(OUTPUTS)}{suggest(str(o), OUTPUTS)}, got {show(o)}",
            )
        elif o not in out:
            out.append(o)
    return tuple(out)


def _export_settings(ck: Checker, raw: Any) -> dict[str, Any]:
    """``export: {frames, fps, size, render}`` for the videos (defaults: EXPORT_DEFAULTS)."""
    out = dict(EXPORT_DEFAULTS)
    if raw is None:
        return out
    if not isinstance(raw, dict):
        ck.add(("export",), f"must be a mapping with keys {', '.join(EXPORT_KEYS)}, got {show(raw)}")
        return out
    ck.keys(raw, ("export",), EXPORT_KEYS)
    size = raw.get("size", out["size"])
    if isinstance(size, str):
        try:
            size = [int(s) for s in size.lower().split("x")]
        except ValueError:
            size = [0, 0]
    if not (isinstance(size, list) and len(size) == 2):
        ck.add(("export", "size"), f"must be WIDTHxHEIGHT or [W, H], got {show(raw.get('size'))}")
        return out
    out.update({k: raw[k] for k in ("frames", "fps", "render") if k in raw})
    out["size"] = size
    from app.export import check_video_settings

    try:
        check_video_settings(out["frames"], out["fps"], tuple(size), out["render"])  # type: ignore[arg-type]
    except InputError as exc:
        for p in exc.problems:
            key = p.field.lstrip("-")
            ck.add(("export", key), p.message)
    return out


def _axes(ck: Checker, raw: Any, mode: Any, scene_data: Any, tl_data: Any, has_tl: bool) -> list[Axis]:
    p0: tuple = ("vary",)
    if not isinstance(raw, dict) or not raw:
        ck.add(p0, f"must be a mapping of paths to lists of values, e.g. sim.seed: [0, 1], got {show(raw)}")
        return []
    axes: list[Axis] = []
    for key, vals in raw.items():
        p = (*p0, key)
        steps = parse_path(key) if isinstance(key, str) else None
        if steps is None:
            ck.add(p, f"'{key}' is not a path such as objects.NAME.parts.PART.E, keyframes[0].t, sim.seed")
            continue
        try:
            target, concrete = resolve(
                steps, scene_data if isinstance(scene_data, dict) else {}, tl_data, has_tl
            )
        except ValueError as exc:
            ck.add(p, str(exc))
            continue
        line = ck.line(p)
        dist = None
        values: tuple = ()
        vlines: tuple = ()
        if isinstance(vals, dict):
            if mode != "random":
                ck.add(p, f"a range ({', '.join(DISTRIBUTIONS)}) needs mode: random; give a list of values")
                continue
            if len(vals) != 1 or next(iter(vals)) not in DISTRIBUTIONS:
                ck.add(
                    p,
                    f"must be a list or one of {', '.join(d + ': ...' for d in DISTRIBUTIONS)}, "
                    f"got {show(vals)}",
                )
                continue
            kind, arg = next(iter(vals.items()))
            if kind == "choice":
                vals = arg  # noqa: PLW2901  (a choice is a list of values)
            else:
                rp = (*p, kind)
                if not (isinstance(arg, list) and len(arg) == 2):
                    ck.add(rp, f"must be [low, high], got {show(arg)}")
                    continue
                lo = ck.number(arg[0], (*rp, 0))
                hi = ck.number(arg[1], (*rp, 1))
                if lo is None or hi is None:
                    continue
                if not hi >= lo:
                    ck.add(rp, f"high must be >= low, got {show(arg)}")
                    continue
                leaf = [s for s in concrete if isinstance(s, str)][-1]
                if kind == "range":
                    kind = "log_uniform" if leaf in LOG_KEYS else "uniform"
                if kind == "log_uniform" and not lo > 0:
                    ck.add(rp, f"log_uniform needs low > 0, got {show(arg)}")
                    continue
                dist = (kind, float(lo), float(hi))
        if dist is None:
            if not isinstance(vals, list) or not vals:
                ck.add(p, f"must be a non-empty list of values, got {show(vals)}")
                continue
            values = tuple(vals)
            vlines = tuple(ck.line((*p, i)) for i in range(len(vals)))
        axes.append(Axis(str(key), concrete, target, line, values, vlines, dist))
    if mode == "zip" and axes:
        n = {len(a.values) for a in axes}
        if len(n) > 1:
            ck.add(
                p0,
                "mode: zip needs lists of the same length, got "
                + ", ".join(f"{a.path}: {len(a.values)}" for a in axes),
            )
    return axes


def _round(v: float, integer: bool) -> Any:
    if integer:
        return int(round(v))
    if v == 0 or not math.isfinite(v):
        return float(v)
    return float(f"{v:.{DRAW_DIGITS}g}")


def _combinations(ck: Checker, sweep: Sweep) -> list[list[tuple[Axis, Any, int | None]]]:
    """Per variant: (axis, value, index of the value in the file or None for a draw)."""
    axes = sweep.axes
    if sweep.mode == "grid":
        n = math.prod(len(a.values) for a in axes)
        if n > MAX_VARIANTS:
            ck.add(("vary",), f"the grid makes {n} variants, more than {MAX_VARIANTS}")
            return []
        return [
            [(a, a.values[i], i) for a, i in zip(axes, idx, strict=True)]
            for idx in itertools.product(*[range(len(a.values)) for a in axes])
        ]
    if sweep.mode == "zip":
        n = len(axes[0].values)
        return [[(a, a.values[i], i) for a in axes] for i in range(n)]
    import numpy as np

    rng = np.random.default_rng(sweep.seed)
    out: list[list[tuple[Axis, Any, int | None]]] = []
    for _ in range(int(sweep.samples or 0)):
        row: list[tuple[Axis, Any, int | None]] = []
        for a in axes:
            integer = a.leaf in INT_KEYS
            if a.dist is None:
                i = int(rng.integers(len(a.values)))
                row.append((a, a.values[i], i))
            elif a.dist[0] == "log_uniform":
                lo, hi = math.log(a.dist[1]), math.log(a.dist[2])
                row.append((a, _round(math.exp(rng.uniform(lo, hi)), integer), None))
            else:
                row.append((a, _round(float(rng.uniform(a.dist[1], a.dist[2])), integer), None))
        out.append(row)
    return out


def _dump(data: Any) -> str:
    return yaml.safe_dump(data, sort_keys=False, default_flow_style=None, width=100)


def _file_stamp(p: Path) -> str:
    try:
        st = p.stat()
        return f"{p}:{st.st_size}:{st.st_mtime_ns}"
    except OSError:
        return f"{p}:missing"


def _variants(ck: Checker, sweep: Sweep, combos: list, scene_data: dict, tl_data: Any) -> list[Variant]:
    """Build each variant's files and check them with the simulate loaders."""
    from app.run import load_inputs

    base_scene = copy.deepcopy(scene_data)
    _mesh_abs(base_scene, sweep.scene_path.parent)
    meshes = sorted(
        {o["mesh"] for o in base_scene.get("objects") or [] if isinstance(o, dict) and "mesh" in o}
    )
    stamps = [_file_stamp(Path(m)) for m in meshes]
    if sweep.paint_path is not None:
        stamps.append(_file_stamp(sweep.paint_path))
    settings = json.dumps([list(sweep.outputs), sweep.export], sort_keys=True)
    out: list[Variant] = []
    seen: set[str] = set()
    reported: set[tuple] = set()
    with tempfile.TemporaryDirectory(prefix="physchoreo-sweep-check-") as tmp:
        tdir = Path(tmp)
        if sweep.paint_path is not None:
            import shutil

            shutil.copy2(sweep.paint_path, tdir / "scene.paint.npz")
        for row in combos:
            values = {a.path: v for a, v, _ in row}
            vid = variant_id(values)
            if vid in seen:
                continue
            seen.add(vid)
            sd = copy.deepcopy(base_scene)
            td = copy.deepcopy(tl_data) if tl_data is not None else None
            bad = False
            for a, v, _ in row:
                try:
                    apply_value(sd if a.target == "scene" else td or {}, a.steps, copy.deepcopy(v))
                except ValueError as exc:
                    key = (a.path, str(exc))
                    if key not in reported:
                        reported.add(key)
                        ck.add(("vary", a.path), str(exc))
                    bad = True
            if bad:
                continue
            s_text = _dump(sd)
            t_text = _dump(td if td is not None else {"keyframes": []}) if sweep.timeline_path else None
            (tdir / "scene.yaml").write_text(s_text)
            if t_text is not None:
                (tdir / "timeline.yaml").write_text(t_text)
            try:
                load_inputs(tdir / "scene.yaml", tdir / "timeline.yaml" if t_text is not None else None)
            except InputError as exc:
                for p in exc.problems:
                    _report_variant_problem(ck, sweep, row, p, reported)
                continue
            fp = hashlib.sha256("\n".join([s_text, t_text or "", settings, *stamps]).encode()).hexdigest()
            out.append(Variant(vid, values, s_text, t_text, fp))
    return out


def _report_variant_problem(ck: Checker, sweep: Sweep, row: list, p: Problem, reported: set) -> None:
    """A loader's problem with a variant's file, named by the sweep file's line of the value."""
    for a, v, i in row:
        fn = field_name(a.steps)
        if p.field == fn or p.field.startswith(fn + ".") or p.field.startswith(fn + "["):
            line = a.value_lines[i] if i is not None and i < len(a.value_lines) else a.line
            msg = f"the value {show(v)} makes {p.field} invalid: {p.message}"
            key = (line, a.path, msg)
            if key not in reported:
                reported.add(key)
                ck.problems.append(Problem(str(sweep.path), line, f"vary.{a.path}", msg))
            return
    values = ", ".join(f"{a.path}={show(v)}" for a, v, _ in row)
    msg = f"{p.field}: {p.message} (in the variant {values})"
    key = ("", "", msg)
    if key not in reported:
        reported.add(key)
        ck.problems.append(Problem(str(sweep.path), ck.line(("vary",)), "vary", msg))


def variant_files(folder: str | os.PathLike, v: Variant, sweep: Sweep) -> tuple[Path, Path | None]:
    """Write a variant's scene (and timeline, and a copy of the paint sidecar) into its folder;
    returns their paths."""
    from app.io import write_text_atomic

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    sp = write_text_atomic(folder / "scene.yaml", v.scene_text)
    tp = write_text_atomic(folder / "timeline.yaml", v.timeline_text) if v.timeline_text is not None else None
    if sweep.paint_path is not None:
        from app.io import write_bytes_atomic

        write_bytes_atomic(folder / "scene.paint.npz", sweep.paint_path.read_bytes())
    return sp, tp
