"""Finding a WanVACEPipeline checkpoint and reading what it needs, without importing torch.

A model is a diffusers-format folder (model_index.json naming WanVACEPipeline, with vae/,
transformer/ (and transformer_2/ for the two-expert Wan2.2 models), text_encoder/, tokenizer/,
scheduler/) or a Hugging Face hub id already in the local cache: downloads are off
(HF_HUB_OFFLINE=1), so an id that is not cached is bad input with the command to fetch it.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass
from pathlib import Path

from engine.yamlio import InputError, Problem

PIPELINE_CLASS = "WanVACEPipeline"
#: diffusers-format checkpoints this command is meant for (hub ids).
KNOWN_MODELS = (
    "Wan-AI/Wan2.1-VACE-1.3B-diffusers",
    "Wan-AI/Wan2.1-VACE-14B-diffusers",
    "linoyts/Wan2.2-VACE-Fun-14B-diffusers",
)
#: Transformer weights above this many bytes are a "large model": refused on CPU under --device auto.
LARGE_MODEL_BYTES = 1 << 30
_HUB_ID = re.compile(r"^[A-Za-z0-9][\w.-]*/[\w.-]+$")


@dataclass(frozen=True)
class ModelInfo:
    """What `generate` needs to know about a checkpoint before loading it."""

    given: str  #: --model as typed
    path: Path  #: local folder (the cache snapshot for a hub id)
    source: str  #: "folder" or "hub cache"
    spatial_factor: int  #: VAE spatial downsampling x transformer patch: sizes must be multiples
    temporal_factor: int  #: VAE temporal downsampling: frames must be k * factor + 1
    transformer_bytes: int  #: size of the transformer weights on disk (both experts)
    experts: int  #: 1, or 2 for Wan2.2 A14B (transformer + transformer_2)

    @property
    def large(self) -> bool:
        return self.transformer_bytes > LARGE_MODEL_BYTES


def hub_cache_dir() -> str:
    """Where the Hugging Face hub cache is looked for (HF_HUB_CACHE, HF_HOME/hub, ~/.cache/...)."""
    if os.environ.get("HF_HUB_CACHE"):
        return os.environ["HF_HUB_CACHE"]
    home = os.environ.get("HF_HOME") or os.path.join(os.path.expanduser("~"), ".cache", "huggingface")
    return os.path.join(home, "hub")


def _bad(msg: str, field: str = "--model", where: str = "command line") -> InputError:
    return InputError([Problem(where, None, field, msg)])


def _read_json(path: Path) -> dict:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise _bad(f"unreadable ({exc})", where=str(path)) from None
    if not isinstance(data, dict):
        raise _bad("must be a JSON object", where=str(path))
    return data


def _weights_bytes(folder: Path) -> int:
    if not folder.is_dir():
        return 0
    return sum(f.stat().st_size for f in folder.iterdir() if f.suffix in (".safetensors", ".bin", ".pt"))


def resolve_model(model: str) -> ModelInfo:
    """Find the checkpoint `model` (folder or cached hub id) and read its factors.

    Raises InputError with what to download and where it is looked for when it is missing or is
    not a WanVACEPipeline checkpoint."""
    text = str(model).strip()
    if not text:
        raise _bad("must be a model folder or a Hugging Face id, e.g. " + KNOWN_MODELS[0])
    p = Path(text).expanduser()
    if p.exists():
        folder, source = p, "folder"
    elif _HUB_ID.match(text) and not text.startswith((".", "~")):
        try:
            from huggingface_hub import snapshot_download

            folder = Path(snapshot_download(repo_id=text, local_files_only=True))
        except Exception:  # noqa: BLE001 - any miss in the cache is the same message
            raise _bad(
                f"{text!r} is not in the Hugging Face cache ({hub_cache_dir()}) and downloads are off "
                f"(HF_HUB_OFFLINE=1). Download it on a machine with network: `hf download {text}` "
                "(set HF_HOME to share the cache), or pass --model FOLDER of a diffusers-format "
                f"checkpoint ({', '.join(KNOWN_MODELS)})"
            ) from None
        source = "hub cache"
    else:
        raise _bad(
            f"model folder {text!r} not found (looked for {p.resolve()}); pass a diffusers-format "
            f"checkpoint folder or a cached Hugging Face id such as {KNOWN_MODELS[0]}"
        )
    index = folder / "model_index.json"
    if not folder.is_dir() or not index.exists():
        raise _bad(
            f"{text!r}: no model_index.json in {folder}; --model must be a diffusers-format "
            f"{PIPELINE_CLASS} checkpoint (e.g. {KNOWN_MODELS[0]}), not a single weights file or "
            "a VideoX-Fun/ComfyUI folder"
        )
    meta = _read_json(index)
    cls = meta.get("_class_name")
    if cls != PIPELINE_CLASS:
        raise _bad(f"{text!r} is a {cls or 'unknown'} checkpoint; this command runs {PIPELINE_CLASS} models")
    vae_cfg = _read_json(folder / "vae" / "config.json") if (folder / "vae" / "config.json").exists() else {}
    down = vae_cfg.get("temperal_downsample", [False, True, True])
    spatial_vae = 2 ** len(down)
    temporal = 2 ** sum(bool(d) for d in down)
    patch = 2
    experts = 0
    size = 0
    for sub in ("transformer", "transformer_2"):
        cfg = folder / sub / "config.json"
        if meta.get(sub) and meta[sub][0] is not None and cfg.exists():
            ps = _read_json(cfg).get("patch_size", [1, 2, 2])
            patch = int(ps[1]) if isinstance(ps, list) and len(ps) == 3 else patch
            experts += 1
            size += _weights_bytes(folder / sub)
    if experts == 0:
        raise _bad(f"{text!r}: the checkpoint has no transformer/ folder with a config.json")
    return ModelInfo(
        given=text,
        path=folder,
        source=source,
        spatial_factor=spatial_vae * patch,
        temporal_factor=temporal,
        transformer_bytes=size,
        experts=experts,
    )
