"""Export of a rollout: conditioning videos (tracking + depth), Rerun recording, PLY sequence.

Public surface: `export(...)`, the CLI glue `add_export_args(parser)` / `run_export(args)`, and
the readers used by tests and tools (`probe_video`, `read_rrd_summary`, `load_trajectory`).
"""

from ._export import check_video_settings, depth_video_path, export, part_palette
from ._rrd import read_rrd_column, read_rrd_summary
from ._trajectory import Trajectory, load_trajectory
from ._video import probe_video, read_video
from .cli import add_export_args, run_export

__all__ = [
    "Trajectory",
    "add_export_args",
    "check_video_settings",
    "depth_video_path",
    "export",
    "load_trajectory",
    "part_palette",
    "probe_video",
    "read_rrd_column",
    "read_rrd_summary",
    "read_video",
    "run_export",
]
