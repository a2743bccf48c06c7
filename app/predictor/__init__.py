"""Part-aware physics predictor: dataset, encoders, model, training, evaluation, inference.

Importing this package is cheap (no torch): the heavy modules (``model``, ``train``, ``api``,
``evaluate``) import torch themselves and are imported only by the functions that need them.
"""

from __future__ import annotations

from pathlib import Path

#: The checkpoint that ships with the project (used by ``predict_object`` by default).
DEFAULT_CHECKPOINT = Path(__file__).resolve().parents[2] / "assets" / "predictor" / "predictor.pt"


def predict_object(*args, **kwargs):
    """See ``app.predictor.api.predict_object`` (imported lazily: it needs torch)."""
    from app.predictor.api import predict_object as _p

    return _p(*args, **kwargs)


__all__ = ["DEFAULT_CHECKPOINT", "predict_object"]
