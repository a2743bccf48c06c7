"""PhysChoreo timeline: keyframed physics edits compiled into a smoothed, bounded schedule.

Cheap to import (no taichi, no torch): the loader and the model are imported here; the
schedule and the checkpoints are imported on first use.
"""

from __future__ import annotations

from typing import Any

from .loader import (
    empty_timeline,
    known_target_names,
    load_timeline,
    parse_timeline,
    read_timeline,
    scene_targets,
    timeline_to_data,
    validate_timeline,
)
from .schema import REGIONS, Keyframe, Timeline, Trigger

_LAZY = {
    "TimelineController": "schedule",
    "make_controller": "schedule",
    "relax": "schedule",
    "CheckpointStore": "checkpoints",
    "Checkpoint": "checkpoints",
    "change_time": "checkpoints",
    "resimulate_from": "checkpoints",
    "run_with_checkpoints": "checkpoints",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        mod = importlib.import_module(f".{_LAZY[name]}", __name__)
        return getattr(mod, name)
    raise AttributeError(name)


__all__ = [
    "REGIONS",
    "Keyframe",
    "Timeline",
    "Trigger",
    "empty_timeline",
    "known_target_names",
    "load_timeline",
    "parse_timeline",
    "read_timeline",
    "scene_targets",
    "timeline_to_data",
    "validate_timeline",
    "TimelineController",
    "make_controller",
    "relax",
    "CheckpointStore",
    "Checkpoint",
    "change_time",
    "resimulate_from",
    "run_with_checkpoints",
]
