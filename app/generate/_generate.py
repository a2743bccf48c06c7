"""`generate(...)`: a rollout's control video through diffusers' WanVACEPipeline.

Steps: check every setting (before any heavy import), render the control video of the rollout
from the export camera (or read the one given), load the checkpoint, denoise, and write the
generated mp4, a side-by-side preview (control | generated) and a JSON of every setting used.
torch and diffusers are imported only here, inside the function.
"""

from __future__ import annotations

import importlib.util
import math
import platform
import sys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from app.io import atomic_path, write_json_atomic
from engine.yamlio import InputError, Problem

from ._model import ModelInfo, resolve_model

CONTROLS = ("depth", "tracking", "trajectory")
DEVICES = ("auto", "cuda", "cpu")
REFERENCE_MODES = ("reference", "first-frame")
#: Wan2.1 VACE's native setting (480p): 81 frames at 16 fps, 832x480.
DEFAULT_FRAMES = 81
DEFAULT_FPS = 16.0
DEFAULT_SIZE = (832, 480)
DEFAULT_STEPS = 50
DEFAULT_GUIDANCE = 5.0
NEGATIVE_PROMPT = (
    "blurry, distorted, deformed, flickering, static, frozen frame, text, subtitles, watermark, "
    "low quality, jpeg artifacts"
)
W = "command line"


def _nearest_frames(n: int, t: int) -> str:
    lo = max(t + 1, ((n - 1) // t) * t + 1)
    hi = lo + t if lo < n else lo
    vals = sorted({lo, hi} - {n}) or [lo]
    return " or ".join(str(v) for v in vals)


def _nearest_multiple(x: int, m: int) -> list[int]:
    lo = max(m, (x // m) * m)
    hi = lo if lo >= x else lo + m
    return sorted({lo, hi})


def check_settings(
    frames: int,
    size: tuple[int, int],
    steps: int,
    fps: float,
    control: str,
    device: str,
    reference_mode: str,
    prompt: str,
    spatial: int = 16,
    temporal: int = 4,
) -> None:
    """Raise InputError listing every bad setting, with the nearest valid values."""
    probs: list[Problem] = []
    if not isinstance(prompt, str) or not prompt.strip():
        probs.append(Problem(W, None, "--prompt", "must be a non-empty text"))
    if (
        isinstance(frames, bool)
        or not isinstance(frames, int)
        or frames < temporal + 1
        or (frames - 1) % temporal
    ):
        near = (
            _nearest_frames(frames, temporal)
            if isinstance(frames, int) and frames > 0
            else str(temporal * 20 + 1)
        )
        probs.append(
            Problem(
                W,
                None,
                "--frames",
                f"must be {temporal}k+1 and >= {temporal + 1} for this model (e.g. 49, 81, 121), "
                f"got {frames!r}; nearest: {near}",
            )
        )
    w, h = (int(size[0]), int(size[1])) if len(size) == 2 else (0, 0)
    if w <= 0 or h <= 0 or w % spatial or h % spatial:
        ws = _nearest_multiple(max(w, 1), spatial)
        hs = _nearest_multiple(max(h, 1), spatial)
        near = " or ".join(f"{a}x{b}" for a in ws for b in hs if (a, b) != (w, h))
        probs.append(
            Problem(
                W,
                None,
                "--size",
                f"width and height must be positive multiples of {spatial} for this model, "
                f"got {w}x{h}; nearest: {near}",
            )
        )
    if isinstance(steps, bool) or not isinstance(steps, int) or steps < 1:
        probs.append(Problem(W, None, "--steps", f"must be an integer >= 1, got {steps!r}"))
    if not (isinstance(fps, int | float) and math.isfinite(fps) and fps > 0):
        probs.append(Problem(W, None, "--fps", f"must be a number > 0, got {fps!r}"))
    if control not in CONTROLS:
        probs.append(Problem(W, None, "--control", f"must be one of {', '.join(CONTROLS)}, got {control!r}"))
    if device not in DEVICES:
        probs.append(Problem(W, None, "--device", f"must be one of {', '.join(DEVICES)}, got {device!r}"))
    if reference_mode not in REFERENCE_MODES:
        probs.append(
            Problem(
                W,
                None,
                "--reference-mode",
                f"must be one of {', '.join(REFERENCE_MODES)}, got {reference_mode!r}",
            )
        )
    if probs:
        raise InputError(probs)


def _require_diffusers() -> None:
    missing = [
        m
        for m in ("torch", "diffusers", "transformers", "accelerate", "ftfy")
        if importlib.util.find_spec(m) is None
    ]
    if missing:
        raise InputError(
            [
                Problem(
                    "setup",
                    None,
                    "generate",
                    f"needs the optional group `generate` ({', '.join(missing)} not installed): "
                    "`.venv/bin/pip install -e '.[generate]'`",
                )
            ]
        )


def _read_reference(path: str | Path) -> np.ndarray:
    from PIL import Image

    p = Path(path)
    if not p.exists():
        raise InputError([Problem(str(p), None, "--reference", "image file not found")])
    try:
        with Image.open(p) as im:
            return np.asarray(im.convert("RGB"))
    except Exception as exc:  # noqa: BLE001 - an unreadable image is bad input
        raise InputError([Problem(str(p), None, "--reference", f"not a readable image ({exc})")]) from None


def _resize(frames: np.ndarray, size: tuple[int, int]) -> np.ndarray:
    """(F, h, w, 3) uint8 -> (F, H, W, 3) uint8 (bilinear, aspect not kept)."""
    from PIL import Image

    W_, H_ = size
    if frames.shape[1:3] == (H_, W_):
        return frames
    bilinear = Image.Resampling.BILINEAR
    return np.stack([np.asarray(Image.fromarray(f).resize((W_, H_), bilinear)) for f in frames])


def _read_control_video(path: str | Path, frames: int, size: tuple[int, int]) -> np.ndarray:
    from app.export import read_video

    p = Path(path)
    if not p.exists():
        raise InputError([Problem(str(p), None, "--control-video", "file not found")])
    try:
        got = []
        for f in read_video(p):
            got.append(f)
            if len(got) == frames:
                break
    except Exception as exc:  # noqa: BLE001 - an undecodable video is bad input
        raise InputError(
            [Problem(str(p), None, "--control-video", f"not a readable video ({exc})")]
        ) from None
    if len(got) < frames:
        raise InputError(
            [Problem(str(p), None, "--control-video", f"has {len(got)} frames, fewer than --frames {frames}")]
        )
    return _resize(np.stack(got), size)


def render_control(
    rollout_dir: str | Path,
    kind: str,
    path: Path,
    frames: int,
    fps: float,
    size: tuple[int, int],
    scene_path: str | Path | None = None,
    stretch: bool = False,
) -> dict[str, Any]:
    """Render the rollout's `kind` control video (depth, tracking or trajectory) to `path` from the
    export camera (what `physchoreo export` writes for the same settings). Returns a summary with
    the camera and any warnings."""
    from app.export._export import choose_camera, render_videos
    from app.export._trajectory import estimate_spacing, load_trajectory

    traj = load_trajectory(rollout_dir)
    out: dict[str, Any] = {"warnings": []}
    need = (frames - 1) / float(fps)
    if not stretch and traj.duration + 1e-9 < need:
        out["warnings"].append(
            f"rollout lasts {traj.duration:.3g} s, shorter than the video's {need:.3g} s "
            f"({frames} frames at {fps:g} fps): the last frame is held (or pass --stretch)"
        )
    camera, source = choose_camera(traj, scene_path, *size)
    spacing = estimate_spacing(traj)
    kw: dict[str, Any] = {"stretch": stretch}
    if kind == "depth":
        info = render_videos(traj, path, path, frames, fps, size, camera, spacing, tracking=False, **kw)
    elif kind == "tracking":
        info = render_videos(traj, path, None, frames, fps, size, camera, spacing, tracking=True, **kw)
    else:
        info = render_videos(
            traj, path, None, frames, fps, size, camera, spacing, tracking=False, trajectory_video=path, **kw
        )
    out["camera"] = {
        "position": list(camera.position),
        "look_at": list(camera.look_at),
        "fov": camera.fov,
        "source": source,
    }
    out["render_s"] = info["render_s"] + info["encode_s"]
    out["_traj"] = traj
    out["_camera"] = camera
    out["_spacing"] = spacing
    return out


def _pick_device(device: str, model: ModelInfo) -> str:
    import torch

    has_cuda = bool(torch.cuda.is_available())
    if device == "cuda" and not has_cuda:
        raise InputError(
            [
                Problem(
                    W,
                    None,
                    "--device",
                    "cuda asked for but torch sees no CUDA GPU (torch.cuda.is_available() is False)",
                )
            ]
        )
    chosen = "cuda" if device == "cuda" or (device == "auto" and has_cuda) else "cpu"
    if chosen == "cpu" and device == "auto" and model.large:
        raise InputError(
            [
                Problem(
                    W,
                    None,
                    "--device",
                    f"no CUDA GPU found and {model.given} is a large model "
                    f"({model.transformer_bytes / 2**30:.1f} GiB of transformer weights): it needs a GPU "
                    "(run on a CUDA machine, or force the CPU with --device cpu: hours per video)",
                )
            ]
        )
    return chosen


def generate(
    rollout_dir: str | Path,
    model: str,
    prompt: str,
    control: str = "depth",
    reference: str | Path | None = None,
    frames: int = DEFAULT_FRAMES,
    size: tuple[int, int] = DEFAULT_SIZE,
    steps: int = DEFAULT_STEPS,
    seed: int = 0,
    device: str = "auto",
    out: str | Path | None = None,
    fps: float = DEFAULT_FPS,
    negative_prompt: str = NEGATIVE_PROMPT,
    guidance_scale: float = DEFAULT_GUIDANCE,
    conditioning_scale: float = 1.0,
    reference_mode: str = "reference",
    control_video: str | Path | None = None,
    scene_path: str | Path | None = None,
    stretch: bool = False,
    offload: bool = False,
    show_progress: bool = True,
    log: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Generate a video from a rollout folder with a WanVACEPipeline checkpoint.

    rollout_dir: folder with trajectory.npz; model: diffusers-format folder or cached hub id;
    control: which control video conditions the model (rendered from the rollout at `frames`,
    `fps`, `size` from the export camera, or read from `control_video`); reference: an image, or
    "auto" for the shaded first frame (`export --reference-image`), passed as VACE's
    reference image (reference_mode "reference") or as the kept first frame ("first-frame").
    out: the generated mp4 (default DIR/generated.mp4); beside it OUT_preview.mp4 (control |
    generated), OUT_control.mp4 (the control as fed) and OUT.json (every setting, versions,
    timings). Raises InputError for bad settings, a missing model or no GPU for a large model.
    Returns the JSON's dict.
    """
    t_start = time.perf_counter()
    say = log or (lambda m: None)
    size = (int(size[0]), int(size[1]))
    check_settings(frames, size, steps, fps, control, device, reference_mode, prompt)
    _require_diffusers()
    info = resolve_model(model)
    check_settings(
        frames,
        size,
        steps,
        fps,
        control,
        device,
        reference_mode,
        prompt,
        info.spatial_factor,
        info.temporal_factor,
    )
    rollout = Path(rollout_dir)
    from app.export._trajectory import load_trajectory

    load_trajectory(rollout)  # a missing rollout is reported before the model is loaded
    out_path = Path(out) if out is not None else rollout / "generated.mp4"
    if out_path.suffix.lower() != ".mp4":
        raise InputError([Problem(W, None, "--out", f"must end in .mp4, got {str(out_path)!r}")])
    ref_img = None
    if str(reference) == "auto" and control_video is not None:
        raise InputError(
            [Problem(W, None, "--reference", "auto renders from the rollout: not with --control-video")]
        )
    if reference is not None and str(reference) != "auto":
        ref_img = _read_reference(reference)
    dev = _pick_device(device, info)  # no GPU for a large model: said before any work
    stem = out_path.with_suffix("")
    control_path = Path(f"{stem}_control.mp4")
    preview_path = Path(f"{stem}_preview.mp4")
    json_path = Path(f"{stem}.json")

    warns: list[str] = []
    t0 = time.perf_counter()
    if control_video is not None:
        ctrl = _read_control_video(control_video, frames, size)
        ctrl_info: dict[str, Any] = {"source": str(control_video)}
    else:
        say(f"rendering the {control} control video ({frames} frames, {size[0]}x{size[1]}, {fps:g} fps)")
        r = render_control(rollout, control, control_path, frames, fps, size, scene_path, stretch)
        warns += r["warnings"]
        from app.export import read_video

        ctrl = np.stack(list(read_video(control_path)))[:frames]
        ctrl_info = {"source": f"rendered from {rollout}", "camera": r["camera"]}
        if str(reference) == "auto":
            from app.export._export import part_palette
            from app.export._reference import render_reference

            traj = r["_traj"]
            ref_img = render_reference(
                traj.positions[0],
                traj.part,
                part_palette(len(traj.part_names)),
                r["_camera"],
                *size,
                r["_spacing"],
            )
    t_control = time.perf_counter() - t0

    t0 = time.perf_counter()
    import torch
    from diffusers import WanVACEPipeline
    from diffusers.utils import logging as dlogging
    from PIL import Image
    from transformers.utils import logging as tlogging

    t_import = time.perf_counter() - t0
    if not show_progress:  # --quiet: no loading bars either
        dlogging.disable_progress_bar()
        tlogging.disable_progress_bar()

    if dev == "cpu" and info.large:
        warns.append(
            f"{info.given} is large ({info.transformer_bytes / 2**30:.1f} GiB); on the CPU this is very slow"
        )
    dtype = torch.bfloat16 if dev == "cuda" else torch.float32
    say(f"loading {info.given} ({info.source}: {info.path}) on {dev} ({str(dtype).replace('torch.', '')})")
    t0 = time.perf_counter()
    dlogging.set_verbosity_error()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            pipe = WanVACEPipeline.from_pretrained(str(info.path), torch_dtype=dtype)
    except (OSError, ValueError, KeyError, RuntimeError) as exc:
        raise InputError(
            [Problem(str(info.path), None, "--model", f"could not be loaded as WanVACEPipeline ({exc})")]
        ) from None
    pipe.vae.to(torch.float32)  # the Wan VAE is run in float32 (bf16 decoding bands)
    if offload and dev == "cuda":
        pipe.enable_model_cpu_offload()
    else:
        pipe.to(dev)
    pipe.set_progress_bar_config(desc="denoising", disable=not show_progress, file=sys.stderr)
    t_load = time.perf_counter() - t0

    H = size[1]
    Wd = size[0]
    video_frames = [Image.fromarray(f) for f in ctrl]
    mask = None
    ref_list = None
    if ref_img is not None:
        ref_pil = Image.fromarray(ref_img).resize((Wd, H), Image.Resampling.BILINEAR)
        if reference_mode == "first-frame":
            video_frames[0] = ref_pil
            mask = [Image.new("L", (Wd, H), 0)] + [Image.new("L", (Wd, H), 255) for _ in range(frames - 1)]
        else:
            ref_list = [ref_pil]
    generator = torch.Generator(device="cpu").manual_seed(int(seed))
    say(f"denoising {steps} steps")
    t0 = time.perf_counter()
    try:
        with torch.inference_mode():
            result = pipe(
                prompt=prompt,
                negative_prompt=negative_prompt,
                video=video_frames,
                mask=mask,
                reference_images=ref_list,
                conditioning_scale=float(conditioning_scale),
                height=H,
                width=Wd,
                num_frames=frames,
                num_inference_steps=steps,
                guidance_scale=float(guidance_scale),
                generator=generator,
                output_type="np",
            )
    except torch.cuda.OutOfMemoryError:
        raise RuntimeError(
            "the GPU ran out of memory: try --offload, a smaller --size or fewer --frames"
        ) from None
    t_denoise = time.perf_counter() - t0
    gen = np.asarray(result.frames[0])
    gen = np.clip(np.rint(gen * 255.0), 0, 255).astype(np.uint8)

    from app.export import probe_video
    from app.export._video import VideoWriter

    def write(path: Path, arr: np.ndarray) -> None:
        with atomic_path(path) as tmp:
            w = VideoWriter(tmp, arr.shape[2], arr.shape[1], fps)
            try:
                for f in arr:
                    w.write(np.ascontiguousarray(f))
            finally:
                w.close()

    write(out_path, gen)
    n = min(len(ctrl), len(gen))
    write(preview_path, np.concatenate([ctrl[:n], gen[:n]], axis=2))
    if control_video is not None:
        write(control_path, ctrl)

    import diffusers

    record: dict[str, Any] = {
        "rollout": str(rollout),
        "model": {
            "given": info.given,
            "path": str(info.path),
            "source": info.source,
            "pipeline": type(pipe).__name__,
            "experts": info.experts,
            "transformer_bytes": info.transformer_bytes,
            "spatial_factor": info.spatial_factor,
            "temporal_factor": info.temporal_factor,
        },
        "prompt": prompt,
        "negative_prompt": negative_prompt,
        "control": control,
        "control_video": {"path": str(control_path), **ctrl_info},
        "reference": None if reference is None else str(reference),
        "reference_mode": reference_mode if reference is not None else None,
        "frames": frames,
        "size": [Wd, H],
        "fps": float(fps),
        "steps": steps,
        "seed": int(seed),
        "guidance_scale": float(guidance_scale),
        "conditioning_scale": float(conditioning_scale),
        "device": device,
        "device_used": dev,
        "dtype": str(dtype).replace("torch.", ""),
        "offload": bool(offload and dev == "cuda"),
        "stretch": bool(stretch),
        "scheduler": type(pipe.scheduler).__name__,
        "versions": {
            "diffusers": diffusers.__version__,
            "torch": torch.__version__,
            "python": platform.python_version(),
        },
        "gpu": torch.cuda.get_device_name(0) if dev == "cuda" else None,
        "timings_s": {
            "control": t_control,
            "import": t_import,
            "load": t_load,
            "denoise": t_denoise,
            "total": time.perf_counter() - t_start,
        },
        "outputs": {
            "video": {"path": str(out_path), **probe_video(out_path)},
            "preview": {"path": str(preview_path), **probe_video(preview_path)},
        },
        "warnings": warns,
    }
    write_json_atomic(json_path, record)
    record["outputs"]["json"] = str(json_path)
    return record
