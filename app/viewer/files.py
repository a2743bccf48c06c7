"""What the viewer reads and writes: path checks, the scene's prompts, the timeline, the paint sidecar.

Every write is atomic (app.io). Paths a browser asks for are resolved against the scene's folder
and refused when they leave it (:func:`safe_path`).

Paint sidecar ``SCENE.paint.npz`` (next to ``SCENE.yaml``), written with ``np.savez``:

===================  ==================  ===================================================
key                  shape, dtype        meaning
===================  ==================  ===================================================
``format``           () str              ``"physchoreo-paint-1"``
``points``           (N, 3) float32      rest positions of the particles when they were painted
``part``             (N,) int32          part of each particle, index into ``part_names``
``part_names``       (P,) str            ``object/part`` names (mesh parts and painted parts)
``painted``          (Q,) str            the parts made by painting, ``object/part``
``painted_prompts``  (Q,) str            their prompts (mesh parts keep theirs in the YAML)
===================  ==================  ===================================================

When the scene is refilled with the same particles the labels are used as they are; otherwise each
particle takes the label of its nearest stored point (same scene, another sampling).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from app.io import write_npz_atomic, write_text_atomic
from engine.yamlio import InputError, Problem

PAINT_FORMAT = "physchoreo-paint-1"


class PathRefused(InputError):
    """A path a browser asked for lies outside the scene's folder."""


def safe_path(root: str | os.PathLike, requested: str | os.PathLike, what: str = "path") -> Path:
    """`requested` (relative to `root`, or absolute) resolved; raises PathRefused unless it lies
    inside `root` (symlinks resolved, `..` collapsed)."""
    root_p = Path(root).resolve()
    text = str(requested).strip()
    if not text or "\x00" in text:
        raise PathRefused([Problem(what, None, "", "an empty or invalid path")])
    p = Path(text).expanduser()
    p = (p if p.is_absolute() else root_p / p).resolve()
    if p != root_p and not p.is_relative_to(root_p):
        raise PathRefused(
            [Problem(what, None, "", f"refused: {text!r} is outside the scene's folder {root_p}")]
        )
    return p


def paint_path(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE.paint.npz beside it."""
    p = Path(scene_path)
    return p.with_name(p.stem + ".paint.npz")


def default_timeline_path(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE.timeline.yaml beside it (used when no --timeline is given)."""
    p = Path(scene_path)
    return p.with_name(p.stem + ".timeline.yaml")


def default_output_dir(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE_out/ beside it (rollouts and exports)."""
    p = Path(scene_path)
    return p.with_name(p.stem + "_out")


# ---------------------------------------------------------------------------- paint sidecar
@dataclass
class Paint:
    """Painted labels as stored in the sidecar."""

    points: np.ndarray  #: (N, 3) float32
    part: np.ndarray  #: (N,) int32
    part_names: list[str]
    painted: dict[str, str]  #: painted part name -> prompt


def save_paint(path: str | os.PathLike, points, part, part_names, painted: dict[str, str]) -> Path:
    names = list(painted)
    return write_npz_atomic(
        path,
        format=np.array(PAINT_FORMAT),
        points=np.asarray(points, np.float32),
        part=np.asarray(part, np.int32),
        part_names=np.array(list(part_names), dtype=str),
        painted=np.array(names, dtype=str),
        painted_prompts=np.array([painted[n] for n in names], dtype=str),
    )


def load_paint(path: str | os.PathLike) -> Paint | None:
    """The sidecar, or None when there is none. A damaged file raises InputError."""
    path = Path(path)
    if not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            if str(z["format"]) != PAINT_FORMAT:
                raise ValueError(f"unknown format {z['format']!s}")
            names = [str(s) for s in z["painted"]]
            prompts = [str(s) for s in z["painted_prompts"]]
            return Paint(
                points=np.asarray(z["points"], np.float32),
                part=np.asarray(z["part"], np.int32),
                part_names=[str(s) for s in z["part_names"]],
                painted=dict(zip(names, prompts, strict=True)),
            )
    except InputError:
        raise
    except Exception as exc:  # noqa: BLE001  (any damage: one clear message)
        raise InputError([Problem(str(path), None, "", f"not a paint sidecar ({exc})")]) from None


def transfer_labels(paint: Paint, x: np.ndarray, names: list[str], current: np.ndarray) -> np.ndarray:
    """Per particle of `x` the index into `names` of its stored label; particles whose stored
    name is unknown keep `current`."""
    if len(paint.points) == len(x) and np.allclose(paint.points, x, atol=1e-6):
        src = np.arange(len(x))
    else:
        from scipy.spatial import cKDTree

        _, src = cKDTree(paint.points).query(x, k=1)
    lut = np.array([names.index(n) if n in names else -1 for n in paint.part_names], dtype=np.int64)
    lab = lut[paint.part[src]] if len(lut) else np.full(len(x), -1)
    return np.where(lab >= 0, lab, current).astype(np.int32)


def apply_paint(ps, paint: Paint) -> dict[str, str]:
    """Give the particle set `ps` (in place) the sidecar's labels: painted parts are appended to
    `ps.part_names`, each particle takes its stored label (never one of another object).
    Returns the painted parts present, name -> prompt."""
    names = list(ps.part_names)
    for full in paint.painted:
        if full.split("/", 1)[0] in ps.object_names and full not in names:
            names.append(full)
    labels = transfer_labels(paint, ps.x, names, ps.part)
    owner = np.array([ps.object_names.index(n.split("/", 1)[0]) for n in names])
    ps.part = np.where(owner[labels] == ps.object, labels, ps.part).astype(np.int32)
    ps.part_names = names
    return {full: prompt for full, prompt in paint.painted.items() if full in names}


def scene_with_painted(scene, painted: dict[str, str]):
    """The scene with each painted part added to its object as a part with its prompt."""
    import dataclasses

    from engine.scene import PartSpec

    objs = []
    for o in scene.objects:
        extra = tuple(
            PartSpec(name=full.split("/", 1)[1], prompt=prompt or None)
            for full, prompt in painted.items()
            if full.split("/", 1)[0] == o.name and o.part(full.split("/", 1)[1]) is None
        )
        objs.append(dataclasses.replace(o, parts=o.parts + extra) if extra else o)
    return dataclasses.replace(scene, objects=tuple(objs))


# ---------------------------------------------------------------------------- scene prompts
def _leading_comments(text: str) -> str:
    out = []
    for line in text.splitlines():
        if line.startswith("#"):
            out.append(line)
        else:
            break
    return "\n".join(out) + ("\n" if out else "")


def save_scene_prompts(
    scene_path: str | os.PathLike, object_prompts: dict[str, str | None], part_prompts: dict[str, str]
) -> bool:
    """Write the edited prompts into the scene YAML (atomically). `part_prompts` maps
    "object/part" -> prompt for the mesh's parts. Returns False when nothing differs (the file,
    comments included, is left as it is). Other keys and values are kept; comments other than
    the file's leading block are not."""
    from engine.yamlio import load_yaml

    path = Path(scene_path)
    data, _ = load_yaml(path)
    changed = False
    for obj in data.get("objects", []):
        name = obj.get("name")
        if (
            name in object_prompts
            and object_prompts[name] is not None
            and obj.get("prompt") != object_prompts[name]
        ):
            obj["prompt"] = object_prompts[name]
            changed = True
        for full, prompt in part_prompts.items():
            oname, pname = full.split("/", 1)
            if oname != name:
                continue
            parts = obj.get("parts")
            if parts is None:
                parts = obj["parts"] = {}
            cur = parts.get(pname)
            if isinstance(cur, dict):
                if cur.get("prompt") != prompt:
                    cur["prompt"] = prompt
                    changed = True
            elif cur != prompt:
                parts[pname] = prompt
                changed = True
    if not changed:
        return False
    text = _leading_comments(path.read_text(encoding="utf-8"))
    text += yaml.safe_dump(_plain(data), sort_keys=False, allow_unicode=True, width=110)
    write_text_atomic(path, text)
    return True


def _plain(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_plain(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    return o


def save_timeline_data(path: str | os.PathLike, keyframes: list[dict]) -> Path:
    """Write a timeline file (atomically) from YAML-ready keyframe mappings."""
    text = "# PhysChoreo timeline (written by `physchoreo view`)\n"
    text += yaml.safe_dump(
        {"keyframes": _plain(keyframes)}, sort_keys=False, default_flow_style=None, width=110
    )
    return write_text_atomic(path, text)


def load_timeline_data(path: str | os.PathLike) -> list[dict]:
    """The keyframe mappings of a timeline file (numbers as users write them); [] when missing."""
    from engine.yamlio import load_yaml

    path = Path(path)
    if not path.is_file():
        return []
    data, _ = load_yaml(path)
    if data is None:
        return []
    if not isinstance(data, dict) or not isinstance(data.get("keyframes", []), list):
        raise InputError([Problem(str(path), None, "keyframes", "must be a list of keyframes")])
    return [dict(k) for k in data.get("keyframes") or []]
