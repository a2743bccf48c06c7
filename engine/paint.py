"""The paint sidecar: parts painted in the viewer, an input file beside the scene.

``SCENE.paint.npz`` next to ``SCENE.yaml`` (numpy ``.npz``) is read by ``validate``, ``predict``,
``simulate``, ``sweep`` and the viewer, so a painted part is a part everywhere (a timeline may
target it, the predictor reads its prompt):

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

Numpy only (scipy for the nearest-point transfer); the writer lives with the viewer
(``app.viewer.files.save_paint``), which writes :func:`paint_arrays` atomically.
"""

from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .yamlio import InputError, Problem

PAINT_FORMAT = "physchoreo-paint-1"

__all__ = [
    "PAINT_FORMAT",
    "Paint",
    "apply_paint",
    "load_paint",
    "paint_arrays",
    "paint_path",
    "scene_with_paint",
    "scene_with_painted",
    "transfer_labels",
]


def paint_path(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE.paint.npz beside it."""
    p = Path(scene_path)
    return p.with_name(p.stem + ".paint.npz")


@dataclass
class Paint:
    """Painted labels as stored in the sidecar."""

    points: np.ndarray  #: (N, 3) float32, m
    part: np.ndarray  #: (N,) int32 index into part_names
    part_names: list[str]  #: "object/part"
    painted: dict[str, str]  #: painted part name -> prompt


def paint_arrays(points: Any, part: Any, part_names: Any, painted: dict[str, str]) -> dict[str, np.ndarray]:
    """The sidecar's arrays (keys as in the module docstring), ready for ``np.savez``."""
    names = list(painted)
    return {
        "format": np.array(PAINT_FORMAT),
        "points": np.asarray(points, np.float32),
        "part": np.asarray(part, np.int32),
        "part_names": np.array(list(part_names), dtype=str),
        "painted": np.array(names, dtype=str),
        "painted_prompts": np.array([painted[n] for n in names], dtype=str),
    }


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
    """Per particle of `x` (N, 3) the index into `names` of its stored label; particles whose
    stored name is unknown keep `current` (N,)."""
    if len(paint.points) == len(x) and np.allclose(paint.points, x, atol=1e-6):
        src = np.arange(len(x))
    else:
        from scipy.spatial import cKDTree

        _, src = cKDTree(paint.points).query(x, k=1)
    lut = np.array([names.index(n) if n in names else -1 for n in paint.part_names], dtype=np.int64)
    lab = lut[paint.part[src]] if len(lut) else np.full(len(x), -1)
    return np.where(lab >= 0, lab, current).astype(np.int32)


def apply_paint(ps: Any, paint: Paint) -> dict[str, str]:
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


def scene_with_painted(scene: Any, painted: dict[str, str]) -> Any:
    """The scene with each painted part added to its object as a part with its prompt."""
    from .scene import PartSpec

    objs = []
    for o in scene.objects:
        extra = tuple(
            PartSpec(name=full.split("/", 1)[1], prompt=prompt or None)
            for full, prompt in painted.items()
            if full.split("/", 1)[0] == o.name and o.part(full.split("/", 1)[1]) is None
        )
        objs.append(dataclasses.replace(o, parts=o.parts + extra) if extra else o)
    return dataclasses.replace(scene, objects=tuple(objs))


def scene_with_paint(scene: Any) -> tuple[Any, Paint | None]:
    """The scene with the painted parts of its sidecar (when there is one) as parts, and the
    sidecar. What a timeline may target before any particle is filled."""
    paint = load_paint(paint_path(scene.path))
    if paint is None:
        return scene, None
    return scene_with_painted(scene, paint.painted), paint
