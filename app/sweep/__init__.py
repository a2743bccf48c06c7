"""`physchoreo sweep`: batch variations of a scene as Ray tasks (see docs/sweep.md).

Public surface: :func:`read_sweep` (check a sweep file, expand its variants), :func:`run_sweep`
(run them, resumable), :func:`run_variant` (one variant, what each Ray task runs),
:func:`check_complete`, and the CLI glue ``add_sweep_args`` / ``run_sweep_cmd``.
Importing this package does not import Ray, taichi or torch.
"""

from ._runner import add_sweep_args, contact_sheet, exit_code, run_sweep, run_sweep_cmd, write_tables
from ._spec import Axis, Sweep, Variant, parse_path, read_sweep, variant_id
from ._task import check_complete, run_variant

__all__ = [
    "Axis",
    "Sweep",
    "Variant",
    "add_sweep_args",
    "check_complete",
    "contact_sheet",
    "exit_code",
    "parse_path",
    "read_sweep",
    "run_sweep",
    "run_sweep_cmd",
    "run_variant",
    "variant_id",
    "write_tables",
]
