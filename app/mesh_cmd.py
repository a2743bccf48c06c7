"""`physchoreo mesh FILE`: what the tool sees in a mesh file, and the scene lines to paste.

Prints the parts (triangles, closed or not, bounds), the whole mesh's bounds in the world frame
(after the up axis), a units guess from its size, and a scene-file block with `mesh`, `up`,
`size` and `parts`. Exit 0, or 2 with one line naming the file and what is wrong.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

#: Units guess: longest side (file units) -> (unit name, metres per unit), first match wins.
UNIT_GUESS = (
    (5.0, "metres", 1.0),
    (300.0, "centimetres", 0.01),
    (float("inf"), "millimetres", 0.001),
)
#: Formats that CAD tools and scanners write, in millimetres when not in metres.
MM_FORMATS = (".stl", ".3mf", ".ply", ".off")
_METRES_PER = {"metres": 1.0, "centimetres": 0.01, "millimetres": 0.001}
#: Below this longest side the file is taken as metres of a very small object.
TINY_SIDE = 0.005


def add_mesh_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("file", help="mesh file (.glb .gltf .obj .ply .stl .3mf .off)")
    parser.add_argument(
        "--up",
        choices=("y", "z"),
        default=None,
        help="the file's up axis (default: y for .glb/.gltf, z otherwise)",
    )
    parser.add_argument(
        "--name", default=None, help="object name for the scene lines (default: from the file)"
    )
    return parser


def guess_units(side: float, suffix: str = "") -> tuple[str, float]:
    """(unit name, metres per file unit) guessed from the longest side in file units: metres up to
    5; beyond, millimetres for CAD and scan formats (STL, 3MF, PLY, OFF), else centimetres up to
    300 and millimetres above."""
    if side > UNIT_GUESS[0][0] and suffix.lower() in MM_FORMATS:
        return "millimetres", 0.001
    for top, name, m in UNIT_GUESS:
        if side <= top:
            return name, m
    return "metres", 1.0  # pragma: no cover


def _fmt(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def describe(path: str | Path, up: str | None = None, name: str | None = None) -> dict:
    """What `physchoreo mesh` prints, as a dict (raises engine.meshes.MeshError)."""
    from engine.meshes import read_parts, up_matrix
    from engine.particles import is_closed
    from engine.scene import Y_UP_SUFFIXES

    path = Path(path)
    names, raw = read_parts(path)
    up_axis = up or ("y" if path.suffix.lower() in Y_UP_SUFFIXES else "z")
    u = up_matrix(up_axis)
    parts: list[dict] = []
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for pname, (_, t, geom) in zip(names, raw, strict=True):
        v = np.asarray(geom.vertices, np.float64) @ t[:3, :3].T + t[:3, 3]
        v = v @ u.T
        plo, phi = v.min(axis=0), v.max(axis=0)
        lo, hi = np.minimum(lo, plo), np.maximum(hi, phi)
        parts.append(
            {
                "name": pname,
                "triangles": int(len(geom.faces)),
                "closed": is_closed(geom),
                "bounds": [plo.tolist(), phi.tolist()],
            }
        )
    side = float(np.max(hi - lo))
    unit, per = guess_units(side, path.suffix)
    size_m = side * per
    obj_name = name or re.sub(r"[^A-Za-z0-9_-]+", "_", path.stem).strip("_") or "object"
    return {
        "file": str(path),
        "format": path.suffix.lower().lstrip("."),
        "up": up_axis,
        "parts": parts,
        "triangles": int(sum(p["triangles"] for p in parts)),
        "bounds": [lo.tolist(), hi.tolist()],
        "longest_side": side,
        "units": unit,
        "size_m": size_m,
        "name": obj_name,
        "tiny": side < TINY_SIDE,
    }


def scene_lines(d: dict) -> list[str]:
    """The scene-file block for the mesh (objects: list entry)."""
    size = float(f"{d['size_m']:.3g}")
    z0 = -d["bounds"][0][2] * (size / d["longest_side"]) if d["longest_side"] > 0 else 0.0
    lines = [
        f"  - name: {d['name']}",
        f"    mesh: {Path(d['file']).name}",
        f"    up: {d['up']}",
        f"    size: {size:g}             # longest side in m ({d['units']} guessed; change to taste)",
        f"    position: [0, 0, {max(0.0, z0) + 0.001:.3g}]   # resting just above the ground",
        "    prompt: describe the object",
        "    parts:",
    ]
    for p in d["parts"]:
        lines.append(f"      {p['name']}: describe this part")
    return lines


def report_text(d: dict) -> str:
    n = len(d["parts"])
    out = [
        f"{Path(d['file']).name}: {d['format']}, {n} part{'s' if n != 1 else ''}, "
        f"{d['triangles']} triangles, up: {d['up']}"
    ]
    w = max(8, *(len(p["name"]) for p in d["parts"]))
    out.append(f"  {'part':{w}s} {'triangles':>9s}  {'closed':6s}  bounds (file units, z up)")
    for p in d["parts"]:
        out.append(
            f"  {p['name']:{w}s} {p['triangles']:9d}  {'yes' if p['closed'] else 'no':6s}  "
            f"{_fmt(p['bounds'][0])} .. {_fmt(p['bounds'][1])}"
        )
    lo, hi = np.asarray(d["bounds"][0]), np.asarray(d["bounds"][1])
    out.append(
        f"bounds: {_fmt(lo)} .. {_fmt(hi)}; extent {_fmt(hi - lo)}; longest side {d['longest_side']:.4g}"
    )
    if d["tiny"]:
        out.append(
            f"units: the longest side is {d['longest_side']:.3g}; taken as metres (a very small object?) "
            "- set size to the real longest side in m"
        )
    elif d["units"] == "metres":
        out.append(f"units: probably metres (the object is {d['size_m']:.3g} m long)")
    else:
        other = "centimetres" if d["units"] == "millimetres" else "millimetres"
        alt = d["longest_side"] * _METRES_PER[other]
        out.append(
            f"units: not metres (longest side {d['longest_side']:.4g}); probably {d['units']} "
            f"({d['size_m']:.3g} m long), or {other} ({alt:.3g} m): set size to the real length"
        )
    open_parts = [p["name"] for p in d["parts"] if not p["closed"]]
    if open_parts:
        out.append(
            f"note: not closed: {', '.join(open_parts)}; the fill takes their inside from the winding "
            "number (sheets with no inside become surface particles)"
        )
    out.append("scene lines (under objects:):")
    out += scene_lines(d)
    return "\n".join(out)


def run_mesh(args: argparse.Namespace) -> int:
    from engine.meshes import MeshError

    path = Path(args.file).expanduser()
    try:
        if not path.exists():
            raise MeshError("mesh file not found")
        d = describe(path, up=args.up, name=args.name)
    except MeshError as exc:
        print(f"{path}: {exc}", file=sys.stderr)
        return 2
    print(report_text(d))
    return 0


__all__ = ["add_mesh_args", "describe", "guess_units", "report_text", "run_mesh", "scene_lines"]
