"""`physchoreo generate`: video from a rollout's control video through diffusers' Wan VACE
pipeline (optional dependency group `generate`).

Public surface: `generate(...)`, `resolve_model(...)`, the CLI glue `add_generate_args(parser)` /
`run_generate(args)`. Importing this package imports neither torch nor diffusers.
"""

from ._generate import CONTROLS, check_settings, generate, render_control
from ._model import KNOWN_MODELS, ModelInfo, resolve_model
from .cli import add_generate_args, run_generate

__all__ = [
    "CONTROLS",
    "KNOWN_MODELS",
    "ModelInfo",
    "add_generate_args",
    "check_settings",
    "generate",
    "render_control",
    "resolve_model",
    "run_generate",
]
