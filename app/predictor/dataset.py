"""Text-part-physics dataset generated from trimesh primitives, reproducible by seed.

Each sample is one object of a category (knife, hammer, chair, ...) built from primitives with
randomized proportions and named parts; points are sampled on the surface with part labels;
each part gets a real material from ``materials_table.TABLE`` (a plausible one for the part, or
for 5 % of the samples a counterfactual one), values inside that material's handbook range
(vague words like "soft", "heavy" move them to the low / high end of the range), a part prompt
and the object a global description, both from varied templates.

Splits: ``train``, ``val``, ``test`` (training categories, training templates),
``heldout_phrase`` (training categories, templates never used in training) and ``heldout_cat``
(whole categories never seen in training).

numpy + trimesh only (no torch). The generated arrays are cached in ``.cache/predictor/``.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from app.predictor.materials_table import BY_NAME, MATERIAL_INDEX, TABLE

DATASET_VERSION = 3
MAX_PARTS = 5
SPLITS = ("train", "val", "test", "heldout_phrase", "heldout_cat")
DEFAULT_SIZES = {"train": 7600, "val": 500, "test": 800, "heldout_phrase": 600, "heldout_cat": 600}
COUNTERFACTUAL_RATE = 0.05


def cache_dir() -> Path:
    root = os.environ.get("PHYSCHOREO_CACHE")
    base = Path(root) if root else Path(__file__).resolve().parents[2] / ".cache"
    d = base / "predictor"
    d.mkdir(parents=True, exist_ok=True)
    return d


# --------------------------------------------------------------------------------------------
# Primitives: unit triangle soups (T, 3, 3), transformed by scale, rotation, translation.
# --------------------------------------------------------------------------------------------
_PRIMS: dict[str, np.ndarray] = {}


def _prims() -> dict[str, np.ndarray]:
    if not _PRIMS:
        import trimesh

        c = trimesh.creation
        _PRIMS["box"] = np.asarray(c.box(extents=(1.0, 1.0, 1.0)).triangles)
        _PRIMS["cyl"] = np.asarray(c.cylinder(radius=1.0, height=1.0, sections=20).triangles)
        _PRIMS["sphere"] = np.asarray(c.icosphere(subdivisions=2, radius=1.0).triangles)
        _PRIMS["cone"] = np.asarray(c.cone(radius=1.0, height=1.0, sections=20).triangles)
        _PRIMS["torus"] = np.asarray(
            c.torus(major_radius=1.0, minor_radius=0.25, major_sections=20, minor_sections=8).triangles
        )
    return _PRIMS


def _rot(rx: float = 0.0, ry: float = 0.0, rz: float = 0.0) -> np.ndarray:
    cx, sx, cy, sy, cz, sz = (
        math.cos(rx),
        math.sin(rx),
        math.cos(ry),
        math.sin(ry),
        math.cos(rz),
        math.sin(rz),
    )
    Rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    Ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    Rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def P(kind: str, scale, pos=(0.0, 0.0, 0.0), rot=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A primitive as triangles (T, 3, 3): unit shape scaled per axis, rotated (Euler XYZ, rad), moved."""
    tri = _prims()[kind]
    M = _rot(*rot) @ np.diag(np.asarray(scale, dtype=np.float64))
    return tri @ M.T + np.asarray(pos, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# Categories: geometry builders and per-part material priors.
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class PartDef:
    name: str  # canonical part name (the mesh part label)
    words: tuple[str, ...]  # how people name it in prompts
    materials: tuple[tuple[str, float], ...]  # plausible materials with weights


@dataclass(frozen=True)
class Category:
    name: str
    words: tuple[str, ...]
    parts: tuple[PartDef, ...]
    build: Callable[[Any], dict[str, list[Any]]]  # (rng) -> {part name: list of triangle arrays}
    same_material: tuple[tuple[str, ...], ...] = ()  # groups of parts often made of one material


def _u(rng, lo, hi):
    return float(rng.uniform(lo, hi))


def _knife(r):
    L, w, t, hl = _u(r, 0.12, 0.25), _u(r, 0.018, 0.04), _u(r, 0.002, 0.005), _u(r, 0.08, 0.13)
    return {
        "blade": [
            P("box", (L, w, t), (L / 2, 0, 0)),
            P("cone", (w / 2, t / 2 + 1e-3, w * 1.2), (L, 0, 0), (0, math.pi / 2, 0)),
        ],
        "handle": [P("box", (hl, w * _u(r, 0.6, 1.0), t * _u(r, 3, 6)), (-hl / 2, 0, 0))],
    }


def _hammer(r):
    hl, hr = _u(r, 0.22, 0.38), _u(r, 0.012, 0.02)
    head_l, head_r = _u(r, 0.08, 0.15), _u(r, 0.018, 0.035)
    return {
        "handle": [P("cyl", (hr, hr, hl), (0, 0, hl / 2))],
        "head": [P("cyl", (head_r, head_r, head_l), (0, 0, hl), (0, math.pi / 2, 0))],
    }


def _axe(r):
    hl, hr = _u(r, 0.4, 0.7), _u(r, 0.014, 0.022)
    bw, bh = _u(r, 0.08, 0.14), _u(r, 0.08, 0.15)
    return {
        "handle": [P("cyl", (hr, hr * 1.3, hl), (0, 0, hl / 2))],
        "head": [
            P("box", (bw, _u(r, 0.015, 0.03), bh), (bw / 2 - 0.01, 0, hl - bh / 2)),
            P("cone", (bh / 2, 0.008, 0.03), (bw, 0, hl - bh / 2), (0, math.pi / 2, 0)),
        ],
    }


def _chair(r):
    sw, sd, sh, lh = _u(r, 0.38, 0.5), _u(r, 0.38, 0.5), _u(r, 0.03, 0.07), _u(r, 0.38, 0.5)
    bh, lt = _u(r, 0.3, 0.55), _u(r, 0.025, 0.05)
    legs = [
        P("box", (lt, lt, lh), (x * (sw / 2 - lt), y * (sd / 2 - lt), lh / 2))
        for x in (-1, 1)
        for y in (-1, 1)
    ]
    return {
        "seat": [P("box", (sw, sd, sh), (0, 0, lh + sh / 2))],
        "back": [
            P("box", (sw, _u(r, 0.02, 0.05), bh), (0, -sd / 2, lh + sh + bh / 2), (_u(r, -0.25, 0), 0, 0))
        ],
        "legs": legs,
    }


def _bench(r):
    sw, sd, sh, lh, lt = (
        _u(r, 1.0, 1.8),
        _u(r, 0.3, 0.45),
        _u(r, 0.04, 0.08),
        _u(r, 0.38, 0.48),
        _u(r, 0.04, 0.08),
    )
    return {
        "seat": [P("box", (sw, sd, sh), (0, 0, lh + sh / 2))],
        "legs": [P("box", (lt, sd * 0.9, lh), (x * (sw / 2 - lt * 2), 0, lh / 2)) for x in (-1, 1)],
    }


def _table(r):
    tw, td, tt, lh, lr = (
        _u(r, 0.6, 1.6),
        _u(r, 0.5, 1.0),
        _u(r, 0.02, 0.06),
        _u(r, 0.6, 0.8),
        _u(r, 0.02, 0.04),
    )
    round_top = r.random() < 0.3
    top = (
        P("cyl", (tw / 2, tw / 2, tt), (0, 0, lh + tt / 2))
        if round_top
        else P("box", (tw, td, tt), (0, 0, lh + tt / 2))
    )
    d = tw / 2 * (0.6 if round_top else 1.0)
    e = td / 2 * (0.6 if round_top else 1.0)
    return {
        "top": [top],
        "legs": [
            P("cyl", (lr, lr, lh), (x * (d - lr * 2), y * (e - lr * 2), lh / 2))
            for x in (-1, 1)
            for y in (-1, 1)
        ],
    }


def _mug(r):
    rad, h = _u(r, 0.035, 0.05), _u(r, 0.08, 0.12)
    hr = _u(r, 0.025, 0.04)
    return {
        "body": [P("cyl", (rad, rad, h), (0, 0, h / 2))],
        "handle": [P("torus", (hr, hr, hr * 1.5), (rad + hr * 0.8, 0, h / 2), (math.pi / 2, 0, 0))],
    }


def _bottle(r):
    rad, h, nh = _u(r, 0.03, 0.05), _u(r, 0.15, 0.28), _u(r, 0.04, 0.08)
    nr = rad * _u(r, 0.3, 0.45)
    return {
        "body": [
            P("cyl", (rad, rad, h), (0, 0, h / 2)),
            P("cone", (rad, rad, nh), (0, 0, h)),
            P("cyl", (nr, nr, nh), (0, 0, h + nh / 2)),
        ],
        "cap": [P("cyl", (nr * 1.15, nr * 1.15, _u(r, 0.015, 0.03)), (0, 0, h + nh + 0.01))],
    }


def _flower(r):
    sh, sr = _u(r, 0.2, 0.4), _u(r, 0.003, 0.006)
    n, pr = int(r.integers(5, 9)), _u(r, 0.02, 0.04)
    petals = [
        P("sphere", (pr, pr * 0.45, pr * 0.12), (math.cos(a) * pr, math.sin(a) * pr, sh), (0, 0, a))
        for a in np.linspace(0, 2 * math.pi, n, endpoint=False)
    ]
    petals.append(P("sphere", (pr * 0.4,) * 3, (0, 0, sh)))
    leaf = _u(r, 0.03, 0.06)
    return {
        "stem": [P("cyl", (sr, sr, sh), (0, 0, sh / 2))],
        "petals": petals,
        "leaves": [
            P("sphere", (leaf, leaf * 0.35, leaf * 0.08), (leaf * 0.9, 0, sh * _u(r, 0.3, 0.6)), (0, -0.5, 0))
        ],
    }


def _lamp(r):
    br, bh, ph = _u(r, 0.06, 0.12), _u(r, 0.02, 0.05), _u(r, 0.25, 0.5)
    sr, sh = _u(r, 0.08, 0.16), _u(r, 0.1, 0.2)
    return {
        "base": [P("cyl", (br, br, bh), (0, 0, bh / 2))],
        "pole": [P("cyl", (0.008, 0.008, ph), (0, 0, bh + ph / 2))],
        "shade": [P("cone", (sr, sr, sh * 1.6), (0, 0, bh + ph - sh * 0.4))],
    }


def _sword(r):
    L, w, t = _u(r, 0.6, 0.95), _u(r, 0.03, 0.06), _u(r, 0.004, 0.008)
    gl, gr = _u(r, 0.12, 0.22), _u(r, 0.1, 0.2)
    return {
        "blade": [P("box", (w, t, L), (0, 0, L / 2)), P("cone", (w / 2, t / 2 + 1e-3, w * 1.5), (0, 0, L))],
        "guard": [P("box", (gl, _u(r, 0.02, 0.04), 0.02), (0, 0, -0.01))],
        "grip": [P("cyl", (0.014, 0.014, gr), (0, 0, -0.02 - gr / 2))],
        "pommel": [P("sphere", (0.022,) * 3, (0, 0, -0.02 - gr - 0.015))],
    }


def _spoon(r):
    hl, br = _u(r, 0.1, 0.16), _u(r, 0.018, 0.03)
    return {
        "handle": [P("box", (hl, _u(r, 0.008, 0.014), 0.003), (-hl / 2, 0, 0))],
        "bowl": [P("sphere", (br * 1.4, br, br * 0.35), (br * 1.3, 0, 0))],
    }


def _shovel(r):
    sl, bw, bl = _u(r, 0.7, 1.0), _u(r, 0.18, 0.26), _u(r, 0.22, 0.3)
    return {
        "blade": [P("box", (bw, 0.006, bl), (0, 0, bl / 2))],
        "shaft": [P("cyl", (0.016, 0.016, sl), (0, 0, bl + sl / 2))],
        "grip": [P("box", (0.12, 0.03, 0.03), (0, 0, bl + sl + 0.02))],
    }


def _candle(r):
    cr, ch = _u(r, 0.01, 0.035), _u(r, 0.08, 0.25)
    hr = cr * _u(r, 1.6, 2.5)
    return {
        "holder": [
            P("cyl", (hr, hr, 0.015), (0, 0, 0.0075)),
            P("cyl", (cr * 1.2, cr * 1.2, 0.03), (0, 0, 0.03)),
        ],
        "body": [P("cyl", (cr, cr, ch), (0, 0, 0.03 + ch / 2))],
    }


def _duck(r):
    b = _u(r, 0.04, 0.07)
    return {
        "body": [P("sphere", (b * 1.3, b, b * 0.8), (0, 0, b * 0.8))],
        "head": [P("sphere", (b * 0.55,) * 3, (b * 0.8, 0, b * 1.8))],
        "beak": [P("sphere", (b * 0.35, b * 0.2, b * 0.1), (b * 1.35, 0, b * 1.7))],
    }


def _ball(r):
    rad = _u(r, 0.03, 0.15)
    s = _u(r, 0.9, 1.1)
    return {"shell": [P("sphere", (rad, rad * s, rad), (0, 0, rad))]}


def _pan(r):
    pr, ph, hl = _u(r, 0.1, 0.15), _u(r, 0.03, 0.06), _u(r, 0.15, 0.22)
    return {
        "pan": [P("cyl", (pr, pr, ph), (0, 0, ph / 2))],
        "handle": [P("box", (hl, 0.025, 0.015), (pr + hl / 2, 0, ph * 0.8))],
    }


def _bucket(r):
    br, bh = _u(r, 0.12, 0.18), _u(r, 0.2, 0.3)
    fill = _u(r, 0.4, 0.9)
    return {
        "pail": [P("cone", (br, br, bh * 3), (0, 0, 0)) if False else P("cyl", (br, br, bh), (0, 0, bh / 2))],
        "handle": [P("torus", (br, br, br * 1.2), (0, 0, bh), (math.pi / 2, 0, 0))],
        "contents": [P("cyl", (br * 0.95, br * 0.95, bh * fill * 0.2), (0, 0, bh * (fill * 0.9)))],
    }


def _cup(r):
    cr, ch = _u(r, 0.03, 0.045), _u(r, 0.08, 0.14)
    fill = _u(r, 0.4, 0.9)
    return {
        "cup": [
            P("cyl", (cr, cr, ch), (0, 0, ch / 2)),
            P("cyl", (cr * 1.05, cr * 1.05, 0.004), (0, 0, 0.002)),
        ],
        "liquid": [P("cyl", (cr * 0.93, cr * 0.93, ch * fill * 0.25), (0, 0, ch * fill))],
    }


def _jar(r):
    jr, jh = _u(r, 0.035, 0.06), _u(r, 0.08, 0.15)
    return {
        "jar": [P("cyl", (jr, jr, jh), (0, 0, jh / 2))],
        "lid": [P("cyl", (jr * 1.05, jr * 1.05, 0.015), (0, 0, jh + 0.0075))],
        "contents": [P("cyl", (jr * 0.9, jr * 0.9, jh * 0.2), (0, 0, jh * _u(r, 0.5, 0.85)))],
    }


def _bowl(r):
    br, bh = _u(r, 0.07, 0.14), _u(r, 0.04, 0.08)
    return {
        "bowl": [P("sphere", (br, br, bh), (0, 0, bh))],
        "contents": [P("sphere", (br * 0.8, br * 0.8, bh * 0.3), (0, 0, bh * 1.6))],
    }


def _sandcastle(r):
    bw, bh = _u(r, 0.2, 0.4), _u(r, 0.06, 0.12)
    towers = []
    for x in (-1, 1):
        for y in (-1, 1):
            tr, th = _u(r, 0.025, 0.05), _u(r, 0.08, 0.16)
            towers.append(P("cyl", (tr, tr, th), (x * bw / 3, y * bw / 3, bh + th / 2)))
            towers.append(P("cone", (tr * 1.2, tr * 1.2, tr * 1.5), (x * bw / 3, y * bw / 3, bh + th)))
    return {"base": [P("box", (bw, bw, bh), (0, 0, bh / 2))], "towers": towers}


def _snowman(r):
    a, b, c = _u(r, 0.15, 0.25), _u(r, 0.1, 0.16), _u(r, 0.07, 0.11)
    return {
        "body": [P("sphere", (a,) * 3, (0, 0, a)), P("sphere", (b,) * 3, (0, 0, 2 * a + b * 0.7))],
        "head": [P("sphere", (c,) * 3, (0, 0, 2 * a + 1.6 * b + c * 0.7))],
        "nose": [
            P(
                "cone",
                (0.012, 0.012, _u(r, 0.05, 0.1)),
                (c * 0.9, 0, 2 * a + 1.6 * b + c * 0.8),
                (0, math.pi / 2, 0),
            )
        ],
        "hat": [P("cyl", (c * 0.7, c * 0.7, c * 0.8), (0, 0, 2 * a + 1.6 * b + c * 1.9))],
    }


def _dessert(r):
    pr = _u(r, 0.08, 0.14)
    dr, dh = pr * _u(r, 0.4, 0.7), _u(r, 0.04, 0.1)
    return {
        "plate": [P("cyl", (pr, pr, 0.01), (0, 0, 0.005))],
        "dessert": [
            P("cyl", (dr, dr, dh), (0, 0, 0.01 + dh / 2)),
            P("sphere", (dr, dr, dh * 0.4), (0, 0, 0.01 + dh)),
        ],
    }


def _block(r):
    s = _u(r, 0.05, 0.3)
    if r.random() < 0.5:
        return {"block": [P("box", (s, s * _u(r, 0.5, 2), s * _u(r, 0.3, 1.5)), (0, 0, s / 2))]}
    return {"block": [P("cyl", (s / 2, s / 2, s * _u(r, 0.5, 2)), (0, 0, s / 2))]}


def _sofa(r):
    w, d, h = _u(r, 1.4, 2.2), _u(r, 0.7, 0.95), _u(r, 0.15, 0.25)
    lh = _u(r, 0.08, 0.15)
    return {
        "frame": [
            P("box", (w, d, 0.12), (0, 0, lh + 0.06)),
            P("box", (w, 0.15, 0.45), (0, -d / 2 + 0.075, lh + 0.3)),
            P("box", (0.15, d, 0.3), (-w / 2 + 0.075, 0, lh + 0.25)),
            P("box", (0.15, d, 0.3), (w / 2 - 0.075, 0, lh + 0.25)),
        ],
        "cushion": [
            P("box", (w / 2 - 0.17, d - 0.2, h), (x * (w / 4 - 0.04), 0.05, lh + 0.12 + h / 2))
            for x in (-1, 1)
        ],
        "legs": [
            P("cyl", (0.02, 0.02, lh), (x * (w / 2 - 0.1), y * (d / 2 - 0.1), lh / 2))
            for x in (-1, 1)
            for y in (-1, 1)
        ],
    }


def _wheel(r):
    R, wdt = _u(r, 0.25, 0.4), _u(r, 0.12, 0.25)
    return {
        "tire": [P("torus", (R, R, wdt * 2.0), (0, 0, R), (math.pi / 2, 0, 0))],
        "rim": [P("cyl", (R * 0.7, R * 0.7, wdt * 0.8), (0, 0, R), (math.pi / 2, 0, 0))],
    }


def _bell(r):
    br, bh = _u(r, 0.05, 0.12), _u(r, 0.06, 0.15)
    return {
        "body": [
            P("cone", (br, br, bh * 1.5), (0, 0, 0)),
            P("sphere", (br * 0.5, br * 0.5, br * 0.3), (0, 0, bh)),
        ],
        "clapper": [
            P("sphere", (br * 0.2,) * 3, (0, 0, -br * 0.15)),
            P("cyl", (0.004, 0.004, bh * 0.6), (0, 0, bh * 0.3)),
        ],
    }


def _pencil(r):
    L, rad = _u(r, 0.12, 0.19), _u(r, 0.0035, 0.005)
    return {
        "body": [P("cyl", (rad, rad, L), (0, 0, L / 2)), P("cone", (rad, rad, 0.02), (0, 0, L))],
        "ferrule": [P("cyl", (rad * 1.05, rad * 1.05, 0.012), (0, 0, -0.006))],
        "eraser": [P("cyl", (rad, rad, 0.01), (0, 0, -0.017))],
    }


def _statue(r):
    pw, ph = _u(r, 0.15, 0.3), _u(r, 0.1, 0.3)
    fh = _u(r, 0.2, 0.5)
    return {
        "pedestal": [P("box", (pw, pw, ph), (0, 0, ph / 2))],
        "figure": [
            P("cyl", (pw * 0.2, pw * 0.25, fh * 0.6), (0, 0, ph + fh * 0.3)),
            P("sphere", (pw * 0.15,) * 3, (0, 0, ph + fh * 0.75)),
            P("box", (pw * 0.7, pw * 0.12, pw * 0.12), (0, 0, ph + fh * 0.5)),
        ],
    }


def _vase(r):
    vr, vh = _u(r, 0.05, 0.1), _u(r, 0.15, 0.35)
    return {
        "vase": [
            P("sphere", (vr, vr, vh * 0.5), (0, 0, vh * 0.5)),
            P("cyl", (vr * 0.45, vr * 0.45, vh * 0.3), (0, 0, vh * 0.95)),
        ],
        "water": [P("cyl", (vr * 0.4, vr * 0.4, vh * 0.05), (0, 0, vh * 0.85))],
    }


def _dough(r):
    bw = _u(r, 0.25, 0.45)
    dr = _u(r, 0.05, 0.1)
    return {
        "board": [P("box", (bw, bw * 0.7, 0.02), (0, 0, 0.01))],
        "dough": [P("sphere", (dr * 1.3, dr, dr * 0.6), (0, 0, 0.02 + dr * 0.5))],
    }


def _umbrella(r):
    cr, sl = _u(r, 0.4, 0.6), _u(r, 0.6, 0.9)
    return {
        "canopy": [P("cone", (cr, cr, cr * 0.5), (0, 0, sl))],
        "shaft": [P("cyl", (0.008, 0.008, sl), (0, 0, sl / 2))],
        "handle": [P("torus", (0.04, 0.04, 0.05), (0.04, 0, 0.0), (math.pi / 2, 0, 0))],
    }


def _wineglass(r):
    br, bh, sh = _u(r, 0.035, 0.05), _u(r, 0.06, 0.1), _u(r, 0.06, 0.12)
    return {
        "base": [P("cyl", (br * 1.1, br * 1.1, 0.005), (0, 0, 0.0025))],
        "stem": [P("cyl", (0.004, 0.004, sh), (0, 0, sh / 2))],
        "bowl": [P("sphere", (br, br, bh * 0.6), (0, 0, sh + bh * 0.5))],
    }


def _hourglass(r):
    fr, h = _u(r, 0.05, 0.08), _u(r, 0.15, 0.25)
    return {
        "frame": [
            P("cyl", (fr * 1.3, fr * 1.3, 0.015), (0, 0, 0.0075)),
            P("cyl", (fr * 1.3, fr * 1.3, 0.015), (0, 0, h)),
            *[
                P("cyl", (0.005, 0.005, h), (math.cos(a) * fr * 1.15, math.sin(a) * fr * 1.15, h / 2))
                for a in (0, 2.1, 4.2)
            ],
        ],
        "bulbs": [
            P("sphere", (fr, fr, h * 0.25), (0, 0, h * 0.27)),
            P("sphere", (fr, fr, h * 0.25), (0, 0, h * 0.73)),
        ],
        "sand": [P("cone", (fr * 0.8, fr * 0.8, h * 0.15), (0, 0, h * 0.06))],
    }


def _pd(name, words, mats):
    return PartDef(name, tuple(words), tuple(mats))


_HANDLE_WOODS = (("wood", 3), ("oak", 2), ("pine", 1), ("bamboo", 1))
_HARD_PLASTIC = (("abs plastic", 2), ("nylon", 1), ("polypropylene", 1))

CATEGORIES: tuple[Category, ...] = (
    Category(
        "knife",
        ("knife", "kitchen knife", "chef's knife", "pocket knife"),
        (
            _pd(
                "blade",
                ("blade", "cutting edge", "knife blade"),
                (("stainless steel", 4), ("steel", 3), ("titanium", 1), ("ceramic", 1)),
            ),
            _pd(
                "handle",
                ("handle", "grip", "knife handle"),
                (*_HANDLE_WOODS, *_HARD_PLASTIC, ("bone", 1), ("rubber", 1), ("stainless steel", 1)),
            ),
        ),
        _knife,
    ),
    Category(
        "hammer",
        ("hammer", "mallet", "claw hammer"),
        (
            _pd(
                "head",
                ("head", "hammer head", "striking head"),
                (("steel", 4), ("cast iron", 2), ("rubber", 1), ("wood", 1), ("brass", 1)),
            ),
            _pd(
                "handle",
                ("handle", "shaft", "grip", "haft"),
                (*_HANDLE_WOODS, ("carbon fiber", 1), ("steel", 1), ("abs plastic", 1)),
            ),
        ),
        _hammer,
    ),
    Category(
        "chair",
        ("chair", "dining chair", "stool with a backrest"),
        (
            _pd(
                "seat",
                ("seat", "sitting surface"),
                (
                    ("wood", 3),
                    ("oak", 1),
                    ("pine", 1),
                    ("abs plastic", 1),
                    ("leather", 1),
                    ("foam", 1),
                    ("plush fabric", 1),
                ),
            ),
            _pd(
                "back",
                ("back", "backrest", "chair back"),
                (("wood", 3), ("oak", 1), ("pine", 1), ("abs plastic", 1), ("leather", 1), ("bamboo", 1)),
            ),
            _pd(
                "legs",
                ("legs", "chair legs", "feet"),
                (("wood", 3), ("oak", 1), ("steel", 1), ("aluminium", 1), ("abs plastic", 1)),
            ),
        ),
        _chair,
        (("seat", "back", "legs"),),
    ),
    Category(
        "table",
        ("table", "dining table", "desk", "coffee table"),
        (
            _pd(
                "top",
                ("top", "tabletop", "table top", "surface"),
                (("wood", 3), ("oak", 2), ("glass", 1), ("marble", 1), ("pine", 1)),
            ),
            _pd(
                "legs",
                ("legs", "table legs", "supports"),
                (("wood", 2), ("oak", 1), ("steel", 2), ("aluminium", 1), ("cast iron", 1)),
            ),
        ),
        _table,
        (("top", "legs"),),
    ),
    Category(
        "mug",
        ("mug", "coffee mug", "tea cup"),
        (
            _pd(
                "body",
                ("body", "cup", "mug body"),
                (("ceramic", 5), ("glass", 1), ("stainless steel", 1), ("bamboo", 1)),
            ),
            _pd(
                "handle",
                ("handle", "loop", "mug handle"),
                (("ceramic", 5), ("glass", 1), ("stainless steel", 1)),
            ),
        ),
        _mug,
        (("body", "handle"),),
    ),
    Category(
        "bottle",
        ("bottle", "water bottle", "wine bottle"),
        (
            _pd(
                "body",
                ("body", "bottle", "container"),
                (("glass", 3), ("abs plastic", 1), ("polypropylene", 1), ("aluminium", 1)),
            ),
            _pd(
                "cap",
                ("cap", "lid", "stopper", "cork"),
                (("polypropylene", 2), ("aluminium", 1), ("cork", 2), ("abs plastic", 1)),
            ),
        ),
        _bottle,
    ),
    Category(
        "flower",
        ("flower", "rose", "tulip", "daisy"),
        (
            _pd(
                "petals",
                ("petals", "blossom", "flower head", "bloom"),
                (("plant tissue", 8), ("plush fabric", 1), ("abs plastic", 1)),
            ),
            _pd("stem", ("stem", "stalk"), (("plant tissue", 8), ("abs plastic", 1))),
            _pd("leaves", ("leaves", "leaf"), (("plant tissue", 8), ("plush fabric", 1))),
        ),
        _flower,
        (("petals", "stem", "leaves"),),
    ),
    Category(
        "lamp",
        ("lamp", "desk lamp", "table lamp"),
        (
            _pd(
                "base",
                ("base", "lamp base", "foot"),
                (("ceramic", 2), ("marble", 1), ("cast iron", 1), ("brass", 1), ("wood", 1)),
            ),
            _pd(
                "pole",
                ("pole", "stand", "rod", "neck"),
                (("steel", 2), ("brass", 1), ("aluminium", 1), ("wood", 1)),
            ),
            _pd(
                "shade",
                ("shade", "lampshade", "lamp shade"),
                (("plush fabric", 2), ("glass", 1), ("abs plastic", 1), ("aluminium", 1)),
            ),
        ),
        _lamp,
    ),
    Category(
        "sword",
        ("sword", "longsword", "katana", "sabre"),
        (
            _pd(
                "blade",
                ("blade", "sword blade", "edge"),
                (("steel", 5), ("bronze", 1), ("stainless steel", 1), ("wood", 1), ("foam", 1)),
            ),
            _pd("guard", ("guard", "crossguard", "hilt guard"), (("brass", 2), ("steel", 2), ("bronze", 1))),
            _pd("grip", ("grip", "hilt", "handle"), (("leather", 3), ("wood", 2), ("rubber", 1))),
            _pd("pommel", ("pommel", "knob"), (("brass", 2), ("steel", 2), ("bronze", 1))),
        ),
        _sword,
    ),
    Category(
        "spoon",
        ("spoon", "teaspoon", "soup spoon", "ladle"),
        (
            _pd(
                "bowl",
                ("bowl", "scoop", "spoon head"),
                (("stainless steel", 4), ("silver", 1), ("wood", 2), ("abs plastic", 1), ("silicone", 1)),
            ),
            _pd(
                "handle",
                ("handle", "stem", "spoon handle"),
                (("stainless steel", 4), ("silver", 1), ("wood", 2), ("abs plastic", 1)),
            ),
        ),
        _spoon,
        (("bowl", "handle"),),
    ),
    Category(
        "candle",
        ("candle", "candlestick", "pillar candle"),
        (
            _pd("body", ("candle", "body", "stick"), (("wax", 6),)),
            _pd(
                "holder",
                ("holder", "candle holder", "dish"),
                (("brass", 2), ("ceramic", 2), ("glass", 1), ("silver", 1)),
            ),
        ),
        _candle,
    ),
    Category(
        "duck",
        ("rubber duck", "toy duck", "bath duck", "duck toy"),
        (
            _pd(
                "body",
                ("body", "belly"),
                (("rubber", 4), ("silicone", 1), ("latex", 1), ("abs plastic", 1), ("foam", 1)),
            ),
            _pd("head", ("head",), (("rubber", 4), ("silicone", 1), ("latex", 1), ("abs plastic", 1))),
            _pd("beak", ("beak", "bill"), (("rubber", 4), ("silicone", 1), ("abs plastic", 1))),
        ),
        _duck,
        (("body", "head", "beak"),),
    ),
    Category(
        "ball",
        ("ball", "toy ball", "sports ball"),
        (
            _pd(
                "shell",
                ("ball", "shell", "surface"),
                (
                    ("rubber", 4),
                    ("leather", 2),
                    ("foam", 2),
                    ("latex", 1),
                    ("abs plastic", 1),
                    ("gummy candy", 1),
                ),
            ),
        ),
        _ball,
    ),
    Category(
        "pan",
        ("frying pan", "skillet", "pan", "saucepan"),
        (
            _pd(
                "pan",
                ("pan", "cooking surface", "base"),
                (("cast iron", 3), ("stainless steel", 3), ("aluminium", 2), ("copper", 1)),
            ),
            _pd(
                "handle",
                ("handle", "grip"),
                (("wood", 2), ("abs plastic", 2), ("stainless steel", 2), ("silicone", 1)),
            ),
        ),
        _pan,
    ),
    Category(
        "bucket",
        ("bucket", "pail", "sand bucket"),
        (
            _pd(
                "pail",
                ("pail", "bucket", "container"),
                (("abs plastic", 2), ("polypropylene", 1), ("steel", 1), ("aluminium", 1), ("wood", 1)),
            ),
            _pd("handle", ("handle", "bail"), (("steel", 2), ("abs plastic", 1), ("rope", 0))),
            _pd(
                "contents",
                ("contents", "filling", "load"),
                (("water", 3), ("sand", 2), ("wet sand", 1), ("soil", 1), ("gravel", 1), ("snow", 1)),
            ),
        ),
        _bucket,
    ),
    Category(
        "cup",
        ("glass of water", "cup", "drinking glass", "tumbler"),
        (
            _pd("cup", ("cup", "glass", "vessel"), (("glass", 4), ("abs plastic", 1), ("ceramic", 1))),
            _pd(
                "liquid",
                ("liquid", "drink", "contents"),
                (("water", 4), ("milk", 2), ("olive oil", 1), ("honey", 1), ("syrup", 1), ("seawater", 1)),
            ),
        ),
        _cup,
    ),
    Category(
        "jar",
        ("jar", "honey jar", "mason jar"),
        (
            _pd("jar", ("jar", "container", "pot"), (("glass", 4), ("ceramic", 1))),
            _pd(
                "lid",
                ("lid", "cap", "cover"),
                (("aluminium", 2), ("tin", 1), ("steel", 1), ("cork", 1), ("abs plastic", 1)),
            ),
            _pd(
                "contents",
                ("contents", "filling"),
                (("honey", 3), ("syrup", 1), ("rice", 1), ("sugar", 1), ("water", 1), ("sand", 1)),
            ),
        ),
        _jar,
    ),
    Category(
        "bowl",
        ("bowl", "soup bowl", "salad bowl"),
        (
            _pd(
                "bowl", ("bowl", "dish"), (("ceramic", 3), ("wood", 2), ("glass", 1), ("stainless steel", 1))
            ),
            _pd(
                "contents",
                ("contents", "food", "filling"),
                (("water", 2), ("milk", 1), ("rice", 2), ("sugar", 1), ("dough", 1), ("gelatin", 1)),
            ),
        ),
        _bowl,
    ),
    Category(
        "sandcastle",
        ("sandcastle", "sand castle"),
        (
            _pd("base", ("base", "foundation", "wall"), (("wet sand", 4), ("sand", 2))),
            _pd("towers", ("towers", "turrets", "spires"), (("wet sand", 4), ("sand", 2), ("snow", 1))),
        ),
        _sandcastle,
        (("base", "towers"),),
    ),
    Category(
        "snowman",
        ("snowman", "snow figure"),
        (
            _pd("body", ("body", "snowballs", "torso"), (("snow", 6),)),
            _pd("head", ("head",), (("snow", 6),)),
            _pd("nose", ("nose", "carrot nose"), (("plant tissue", 4), ("wood", 1))),
            _pd("hat", ("hat", "top hat"), (("plush fabric", 3), ("abs plastic", 1))),
        ),
        _snowman,
    ),
    Category(
        "dessert",
        ("dessert", "jelly dessert", "pudding on a plate"),
        (
            _pd("plate", ("plate", "dish", "saucer"), (("ceramic", 4), ("glass", 1))),
            _pd(
                "dessert",
                ("dessert", "pudding", "treat"),
                (("gelatin", 4), ("marshmallow", 1), ("gummy candy", 1), ("dough", 1)),
            ),
        ),
        _dessert,
    ),
    Category(
        "block",
        ("block", "cube", "brick", "cylinder", "chunk"),
        (
            _pd(
                "block",
                ("block", "piece", "body"),
                tuple(
                    (m, 1)
                    for m in (
                        "granite",
                        "concrete",
                        "wood",
                        "foam",
                        "clay",
                        "ice",
                        "gelatin",
                        "plasticine",
                        "rubber",
                        "steel",
                        "marble",
                        "wax",
                        "butter",
                        "silicone",
                        "cork",
                        "aluminium",
                    )
                ),
            ),
        ),
        _block,
    ),
    Category(
        "sofa",
        ("sofa", "couch", "loveseat"),
        (
            _pd("frame", ("frame", "body", "base"), (("wood", 3), ("pine", 1), ("oak", 1))),
            _pd(
                "cushion",
                ("cushions", "cushion", "seat cushions"),
                (("foam", 3), ("plush fabric", 2), ("leather", 1)),
            ),
            _pd("legs", ("legs", "feet"), (("wood", 2), ("steel", 1), ("aluminium", 1))),
        ),
        _sofa,
    ),
    Category(
        "wheel",
        ("wheel", "tyre", "car wheel", "bike wheel"),
        (
            _pd("tire", ("tire", "tyre", "tread"), (("rubber", 6),)),
            _pd("rim", ("rim", "hub", "wheel rim"), (("aluminium", 3), ("steel", 2), ("carbon fiber", 1))),
        ),
        _wheel,
    ),
    Category(
        "bell",
        ("bell", "church bell", "hand bell"),
        (
            _pd("body", ("body", "bell", "shell"), (("bronze", 4), ("brass", 2), ("steel", 1))),
            _pd("clapper", ("clapper", "tongue", "striker"), (("cast iron", 2), ("steel", 2), ("brass", 1))),
        ),
        _bell,
    ),
    Category(
        "pencil",
        ("pencil", "wooden pencil"),
        (
            _pd("body", ("body", "barrel", "shaft"), (("wood", 3), ("pine", 2), ("abs plastic", 1))),
            _pd("ferrule", ("ferrule", "metal band", "collar"), (("aluminium", 3), ("brass", 1))),
            _pd("eraser", ("eraser", "rubber tip"), (("rubber", 4), ("silicone", 1))),
        ),
        _pencil,
    ),
    Category(
        "statue",
        ("statue", "sculpture", "figurine", "bust"),
        (
            _pd(
                "pedestal",
                ("pedestal", "plinth", "base"),
                (("marble", 3), ("granite", 2), ("concrete", 1), ("wood", 1)),
            ),
            _pd(
                "figure",
                ("figure", "statue", "sculpture"),
                (
                    ("bronze", 3),
                    ("marble", 2),
                    ("clay", 1),
                    ("wax", 1),
                    ("plasticine", 1),
                    ("ceramic", 1),
                    ("ice", 1),
                ),
            ),
        ),
        _statue,
    ),
    Category(
        "vase",
        ("vase", "flower vase"),
        (
            _pd("vase", ("vase", "body"), (("ceramic", 3), ("glass", 3))),
            _pd("water", ("water", "liquid", "contents"), (("water", 6),)),
        ),
        _vase,
    ),
    Category(
        "dough",
        ("ball of dough", "dough on a board", "clay on a board"),
        (
            _pd("board", ("board", "cutting board", "base"), (("wood", 3), ("bamboo", 1), ("marble", 1))),
            _pd(
                "dough",
                ("dough", "lump", "ball"),
                (("dough", 3), ("plasticine", 1), ("clay", 1), ("butter", 1)),
            ),
        ),
        _dough,
    ),
    Category(
        "umbrella",
        ("umbrella", "parasol"),
        (
            _pd("canopy", ("canopy", "cover", "top"), (("plush fabric", 3), ("pvc", 1))),
            _pd("shaft", ("shaft", "pole", "rod"), (("steel", 2), ("aluminium", 2), ("wood", 1))),
            _pd("handle", ("handle", "grip", "crook"), (("wood", 2), ("abs plastic", 2), ("rubber", 1))),
        ),
        _umbrella,
    ),
    # ---- held-out categories (never in training)
    Category(
        "axe",
        ("axe", "hatchet", "woodcutter's axe"),
        (
            _pd("head", ("head", "axe head", "blade"), (("steel", 5), ("cast iron", 2), ("bronze", 1))),
            _pd("handle", ("handle", "haft", "shaft"), (*_HANDLE_WOODS, ("carbon fiber", 1), ("steel", 1))),
        ),
        _axe,
    ),
    Category(
        "wineglass",
        ("wine glass", "goblet", "champagne glass"),
        (
            _pd("bowl", ("bowl", "cup"), (("glass", 6), ("silver", 1), ("acrylic", 1))),
            _pd("stem", ("stem", "neck"), (("glass", 6), ("silver", 1), ("acrylic", 1))),
            _pd("base", ("base", "foot"), (("glass", 6), ("silver", 1), ("acrylic", 1))),
        ),
        _wineglass,
        (("bowl", "stem", "base"),),
    ),
    Category(
        "shovel",
        ("shovel", "spade", "garden shovel"),
        (
            _pd("blade", ("blade", "scoop", "spade"), (("steel", 4), ("aluminium", 2), ("abs plastic", 1))),
            _pd(
                "shaft",
                ("shaft", "handle", "pole"),
                (("wood", 3), ("ash wood", 0), ("carbon fiber", 1), ("steel", 1)),
            ),
            _pd(
                "grip", ("grip", "handle grip", "d-handle"), (("abs plastic", 2), ("wood", 2), ("rubber", 1))
            ),
        ),
        _shovel,
    ),
    Category(
        "bench",
        ("bench", "park bench", "garden bench"),
        (
            _pd(
                "seat",
                ("seat", "slats", "bench top"),
                (("wood", 3), ("oak", 1), ("concrete", 1), ("granite", 1), ("steel", 1)),
            ),
            _pd(
                "legs",
                ("legs", "supports", "frame"),
                (("cast iron", 2), ("steel", 2), ("concrete", 1), ("wood", 1)),
            ),
        ),
        _bench,
    ),
    Category(
        "hourglass",
        ("hourglass", "sand timer", "egg timer"),
        (
            _pd("frame", ("frame", "stand", "casing"), (("wood", 3), ("brass", 2), ("abs plastic", 1))),
            _pd("bulbs", ("bulbs", "glass", "chambers"), (("glass", 6), ("acrylic", 1))),
            _pd("sand", ("sand", "filling", "grains"), (("sand", 5), ("sugar", 1))),
        ),
        _hourglass,
    ),
)
HELDOUT_CATEGORIES = ("axe", "wineglass", "shovel", "bench", "hourglass")
CATEGORY_INDEX = {c.name: i for i, c in enumerate(CATEGORIES)}

# --------------------------------------------------------------------------------------------
# Text: templates (train / held-out), vague physical words.
# --------------------------------------------------------------------------------------------
# Vague words: which quantity they move and which end of the material's range.
#: Index of a modified quantity in the (log10 E, nu, log10 rho) value vectors.
QTY_INDEX = {"E": 0, "nu": 1, "rho": 2}
MODIFIERS = {
    "soft": ("E", -1, ("soft", "squishy", "pliable", "supple", "very flexible", "floppy", "tender")),
    "stiff": ("E", +1, ("stiff", "hard", "very rigid", "firm", "tough", "unyielding")),
    "heavy": ("rho", +1, ("heavy", "dense", "weighty", "hefty", "solid heavy")),
    "light": ("rho", -1, ("light", "lightweight", "airy", "feather-light", "low-density")),
}
HELDOUT_MODIFIER_WORDS = {
    "soft": ("mushy", "bendy"),
    "stiff": ("extra hard", "inflexible"),
    "heavy": ("massive", "leaden-heavy"),
    "light": ("featherweight", "weightless-feeling"),
}

# {a}: article + optional modifier + material as a prefix; {n}: modifier + noun material; {p}: part word.
PART_TEMPLATES_TRAIN = (
    "{a} {p}",
    "the {p} is made of {n}",
    "{p} made of {n}",
    "{n}",
    "{a} {p}",
    "a {p} of {n}",
    "{p}: {n}",
    "it has {a} {p}",
    "{p} crafted from {n}",
    "the {p}, {n}",
    "{a} {p}",
    "{n} {p}",
    "{p} built from {n}",
    "a {p} made from {n}",
    "{a} {p}",
    "{p}, {n}",
    "{n}",
    "{p} is {n}",
)
PART_TEMPLATES_HELDOUT = (
    "a {p} that is made out of {n}",
    "{n} was used for the {p}",
    "I want the {p} to be {n}",
    "{p} in {n}",
    "the {p} consists of {n}",
    "looks like {a} {p}",
    "the material of the {p} is {n}",
)
# Prompts that do not name a material (the part gets its usual material, typical values).
PART_TEMPLATES_NOMAT = ("the {p}", "a {p}", "{p}", "the {p} of the {c}")
GLOBAL_TEMPLATES_TRAIN = (
    "a {c}",
    "a {c} with {parts}",
    "{a} {c}",
    "a photo of a {c}",
    "{c} made of {n}",
    "an ordinary {c}",
    "a {c}; {parts}",
    "a {c} that has {parts}",
    "{c}",
    "a simple {c} with {parts}",
)
GLOBAL_TEMPLATES_HELDOUT = (
    "this is a {c} whose parts are {parts}",
    "picture of my {c}",
    "here we have a {c} featuring {parts}",
    "imagine a {c} made out of {n}",
)


def _article(word: str) -> str:
    return "an" if word[:1].lower() in "aeiou" else "a"


def _mat_phrases(mat, rng, modword: str | None):
    """(prefix phrase with article, noun phrase) for a material, with an optional vague word."""
    nouns = mat.all_names
    noun = nouns[0] if rng.random() < 0.45 else nouns[int(rng.integers(len(nouns)))]
    pre = noun
    if mat.adjectives and rng.random() < 0.35:
        pre = mat.adjectives[int(rng.integers(len(mat.adjectives)))]
    if modword:
        n = f"{modword} {noun}"
        pre = f"{modword} {pre}"
    else:
        n = noun
    return pre, n


def _sample_values(mat, rng, mod: str | None, typical: bool):
    """(log10 E, nu, log10 rho) inside the material's range; the vague word picks the range end."""
    lo_e, hi_e = math.log10(mat.E[0]), math.log10(mat.E[1])
    lo_r, hi_r = math.log10(mat.rho[0]), math.log10(mat.rho[1])

    def band(lo, hi, side):
        if typical:
            f = 0.5 + rng.uniform(-0.05, 0.05)
        elif side < 0:
            f = rng.uniform(0.0, 0.25)
        elif side > 0:
            f = rng.uniform(0.75, 1.0)
        else:
            f = rng.uniform(0.35, 0.65)
        return lo + f * (hi - lo)

    qty, side = (MODIFIERS[mod][0], MODIFIERS[mod][1]) if mod else (None, 0)
    le = band(lo_e, hi_e, side if qty == "E" else 0)
    lr = band(lo_r, hi_r, side if qty == "rho" else 0)
    nu = band(mat.nu[0], mat.nu[1], 0)
    return le, nu, lr


def _pick(rng, weighted):
    names = [n for n, w in weighted if w > 0 and n in BY_NAME]
    w = np.array([dict(weighted)[n] for n in names], dtype=np.float64)
    return names[int(rng.choice(len(names), p=w / w.sum()))]


def _sample_points(parts_tris: list[np.ndarray], n: int, rng, min_per_part: int = 12):
    """Area-uniform surface samples with part labels: (n, 3) float32, (n,) int8."""
    areas = []
    for tris in parts_tris:
        a = 0.5 * np.linalg.norm(np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]), axis=1)
        areas.append(a)
    tot = np.array([a.sum() for a in areas])
    counts = np.maximum(min_per_part, np.floor(n * tot / tot.sum()).astype(int))
    while counts.sum() > n:
        counts[np.argmax(counts)] -= 1
    while counts.sum() < n:
        counts[np.argmax(tot / counts)] += 1
    pts, lab = [], []
    for k, (tris, a) in enumerate(zip(parts_tris, areas, strict=True)):
        f = rng.choice(len(tris), size=counts[k], p=a / a.sum())
        u, v = rng.random(counts[k]), rng.random(counts[k])
        flip = u + v > 1
        u[flip], v[flip] = 1 - u[flip], 1 - v[flip]
        t = tris[f]
        pts.append(t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0]))
        lab.append(np.full(counts[k], k, dtype=np.int8))
    return np.concatenate(pts).astype(np.float32), np.concatenate(lab)


def normalize_points(x: np.ndarray) -> np.ndarray:
    """Centre on the bounding-box centre and scale into the unit ball: (N, 3) float32."""
    x = np.asarray(x, dtype=np.float32)
    c = 0.5 * (x.min(0) + x.max(0))
    y = x - c
    r = float(np.sqrt((y * y).sum(1)).max())
    return (y / max(r, 1e-9)).astype(np.float32)


def _gen_sample(cat: Category, rng, heldout_phrase: bool, counterfactual: bool, n_points: int):
    tris = cat.build(rng)
    part_names = [p.name for p in cat.parts]
    pts, lab = _sample_points([np.concatenate(tris[p]) for p in part_names], n_points, rng)
    # random pose: a turn about z and a small tilt, as users' meshes come
    R = _rot(rng.normal(0, 0.15), rng.normal(0, 0.15), rng.uniform(0, 2 * math.pi)).astype(np.float32)
    pts = normalize_points(pts @ R.T)
    ptemps = PART_TEMPLATES_HELDOUT if heldout_phrase else PART_TEMPLATES_TRAIN
    gtemps = GLOBAL_TEMPLATES_HELDOUT if heldout_phrase else GLOBAL_TEMPLATES_TRAIN

    # materials per part (shared material groups, counterfactual part)
    mats = {}
    for p in cat.parts:
        mats[p.name] = _pick(rng, p.materials)
    for group in cat.same_material:
        if rng.random() < 0.6:
            m = mats[group[0]]
            for g in group:
                mats[g] = m
    cf_part = None
    if counterfactual:
        cf_part = cat.parts[int(rng.integers(len(cat.parts)))]
        usual = {BY_NAME[n].tag for n, w in cf_part.materials if n in BY_NAME}
        choices = [m.name for m in TABLE if m.tag not in usual]
        mats[cf_part.name] = choices[int(rng.integers(len(choices)))]

    prompts, labels, phrases = [], [], []
    for p in cat.parts:
        mat = BY_NAME[mats[p.name]]
        pword = p.words[int(rng.integers(len(p.words)))]
        nomat = (not counterfactual) and rng.random() < 0.08 and mats[p.name] == _top(p)
        mod = None
        if not nomat and rng.random() < 0.3:
            mod = list(MODIFIERS)[int(rng.integers(4))]
        if mod:
            words = (
                HELDOUT_MODIFIER_WORDS[mod] if (heldout_phrase and rng.random() < 0.5) else MODIFIERS[mod][2]
            )
            modword = words[int(rng.integers(len(words)))]
        else:
            modword = None
        le, nu, lr = _sample_values(mat, rng, mod, typical=nomat)
        if nomat:
            t = PART_TEMPLATES_NOMAT[int(rng.integers(len(PART_TEMPLATES_NOMAT)))]
            text = t.format(p=pword, c=cat.words[0])
        else:
            pre, n = _mat_phrases(mat, rng, modword)
            t = ptemps[int(rng.integers(len(ptemps)))]
            text = t.format(a=f"{_article(pre)} {pre}", n=n, p=pword)
        prompts.append(text)
        phrases.append(f"{_mat_phrases(mat, rng, None)[0]} {pword}")
        labels.append((MATERIAL_INDEX[mat.name], mat.tag_id, le, nu, lr))

    cword = cat.words[int(rng.integers(len(cat.words)))]
    g = gtemps[int(rng.integers(len(gtemps)))]
    order = rng.permutation(len(phrases))
    parts_txt = " and ".join(f"{_article(phrases[i])} {phrases[i]}" for i in order[:3])
    main = BY_NAME[mats[cat.parts[0].name]]
    pre, n = _mat_phrases(main, rng, None)
    gtext = g.format(c=cword, parts=parts_txt, a=f"{_article(pre)} {pre}", n=n)
    return pts, lab, prompts, gtext, labels


def _top(p: PartDef) -> str:
    return max(p.materials, key=lambda t: t[1])[0]


# --------------------------------------------------------------------------------------------
# Whole dataset
# --------------------------------------------------------------------------------------------
@dataclass
class Dataset:
    """Arrays of one generated dataset (S samples, P points, up to MAX_PARTS parts each).

    points: (S, P, 3) float16, unit-ball normalized. part: (S, P) int8 part index per point.
    n_parts: (S,) int8. prompt_idx: (S, MAX_PARTS) int32 into ``strings`` (-1 unused).
    global_idx: (S,) int32 into ``strings``. table_idx, tag: (S, MAX_PARTS) int16 / int8 (-1 unused).
    values: (S, MAX_PARTS, 3) float32 (log10 E, nu, log10 rho). category: (S,) int16.
    split: (S,) int8 index into SPLITS. counterfactual: (S,) bool. strings: list[str].
    """

    points: np.ndarray
    part: np.ndarray
    n_parts: np.ndarray
    prompt_idx: np.ndarray
    global_idx: np.ndarray
    table_idx: np.ndarray
    tag: np.ndarray
    values: np.ndarray
    category: np.ndarray
    split: np.ndarray
    counterfactual: np.ndarray
    strings: list[str]

    def indices(self, split: str) -> np.ndarray:
        return np.nonzero(self.split == SPLITS.index(split))[0]

    def __len__(self) -> int:
        return len(self.split)


def generate(seed: int = 0, sizes: dict[str, int] | None = None, n_points: int = 1024) -> Dataset:
    """Generate the dataset (deterministic in seed, sizes, n_points)."""
    sizes = dict(DEFAULT_SIZES if sizes is None else sizes)
    train_cats = [c for c in CATEGORIES if c.name not in HELDOUT_CATEGORIES]
    held_cats = [c for c in CATEGORIES if c.name in HELDOUT_CATEGORIES]
    strings: dict[str, int] = {}

    def sid(s):
        if s not in strings:
            strings[s] = len(strings)
        return strings[s]

    rows = []
    for si, split in enumerate(SPLITS):
        n = sizes.get(split, 0)
        rng = np.random.default_rng([seed, si, DATASET_VERSION])
        cats = held_cats if split == "heldout_cat" else train_cats
        n_cf = int(round(n * COUNTERFACTUAL_RATE))
        cf_flags = np.zeros(n, dtype=bool)
        cf_flags[rng.choice(n, size=n_cf, replace=False)] = True
        for j in range(n):
            cat = cats[j % len(cats)] if rng.random() < 0.7 else cats[int(rng.integers(len(cats)))]
            srng = np.random.default_rng([seed, si, j, DATASET_VERSION])
            pts, lab, prompts, gtext, labels = _gen_sample(
                cat, srng, split == "heldout_phrase", bool(cf_flags[j]), n_points
            )
            rows.append(
                (
                    si,
                    CATEGORY_INDEX[cat.name],
                    pts,
                    lab,
                    [sid(p) for p in prompts],
                    sid(gtext),
                    labels,
                    cf_flags[j],
                )
            )

    S = len(rows)
    ds = Dataset(
        points=np.zeros((S, n_points, 3), np.float16),
        part=np.zeros((S, n_points), np.int8),
        n_parts=np.zeros(S, np.int8),
        prompt_idx=np.full((S, MAX_PARTS), -1, np.int32),
        global_idx=np.zeros(S, np.int32),
        table_idx=np.full((S, MAX_PARTS), -1, np.int16),
        tag=np.full((S, MAX_PARTS), -1, np.int8),
        values=np.zeros((S, MAX_PARTS, 3), np.float32),
        category=np.zeros(S, np.int16),
        split=np.zeros(S, np.int8),
        counterfactual=np.zeros(S, bool),
        strings=list(strings),
    )
    for i, (si, ci, pts, lab, pidx, gidx, labels, cf) in enumerate(rows):
        k = len(pidx)
        ds.points[i], ds.part[i], ds.n_parts[i] = pts, lab, k
        ds.prompt_idx[i, :k], ds.global_idx[i] = pidx, gidx
        for j, (ti, tg, le, nu, lr) in enumerate(labels):
            ds.table_idx[i, j], ds.tag[i, j] = ti, tg
            ds.values[i, j] = (le, nu, lr)
        ds.category[i], ds.split[i], ds.counterfactual[i] = ci, si, cf
    return ds


def _key(seed, sizes, n_points) -> str:
    """Cache key. Bump DATASET_VERSION whenever generation or the material table changes."""
    blob = json.dumps([DATASET_VERSION, seed, sorted((sizes or DEFAULT_SIZES).items()), n_points, len(TABLE)])
    return hashlib.sha1(blob.encode()).hexdigest()[:12]


def load_or_generate(seed: int = 0, sizes: dict[str, int] | None = None, n_points: int = 1024) -> Dataset:
    """The dataset from the cache, generating and caching it on first use."""
    path = cache_dir() / f"dataset_{_key(seed, sizes, n_points)}.npz"
    if path.exists():
        z = np.load(path, allow_pickle=False)
        kw = {k: z[k] for k in z.files if k != "strings"}
        return Dataset(**kw, strings=[str(s) for s in z["strings"]])
    ds = generate(seed, sizes, n_points)
    tmp = path.with_suffix(".tmp.npz")
    arrays = {k: getattr(ds, k) for k in ds.__dataclass_fields__ if k != "strings"}
    np.savez(tmp, **arrays, strings=np.array(ds.strings))
    os.replace(tmp, path)
    return ds
