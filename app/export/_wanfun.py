"""Inputs for the video tools people already use: a folder VideoX-Fun's Wan2.2-Fun-5B-Control
script and ComfyUI's Wan 2.2 Fun Control nodes read as they are.

`export DIR --wan-fun FOLDER` writes there (the videos are rendered by `_export`):

    control_depth.mp4       depth control (near = white)
    control_tracking.mp4    tracking control (colour = initial position)
    control_trajectory.mp4  trajectory control (white Gaussian blobs on black)
    reference.png           shaded first frame from the same camera
    prompt.txt              a draft prompt from the scene's object prompts (edit it)
    videox_fun.json         the values to set in VideoX-Fun's script: sample_size = [H, W] ...
    README.md               the exact lines for VideoX-Fun and the ComfyUI node settings

VideoX-Fun's `sample_size` is [height, width] and its example default [1280, 704] is portrait;
the settings written here match the exported videos (landscape 1280x704 -> [704, 1280]).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from app.io import write_json_atomic, write_text_atomic

CONTROL_FILES = {
    "depth": "control_depth.mp4",
    "tracking": "control_tracking.mp4",
    "trajectory": "control_trajectory.mp4",
}
REFERENCE_FILE = "reference.png"
PROMPT_FILE = "prompt.txt"
SETTINGS_FILE = "videox_fun.json"
README_FILE = "README.md"
NEGATIVE_PROMPT = "blurry, distorted, deformed, static, frozen frame, text, subtitles, watermark, low quality"


def scene_prompt(scene_path: str | Path | None, object_names: list[str]) -> str:
    """A draft prompt from the scene file's object prompts (object names when it has none)."""
    prompts: list[str] = []
    if scene_path is not None and Path(scene_path).exists():
        try:
            from engine.yamlio import load_yaml

            data, _ = load_yaml(scene_path)
            for obj in (data or {}).get("objects", []) or []:
                if isinstance(obj, dict):
                    p = obj.get("prompt") or obj.get("name")
                    if isinstance(p, str) and p.strip():
                        prompts.append(p.strip())
        except Exception:  # noqa: BLE001 - a draft prompt never stops an export
            prompts = []
    if not prompts:
        prompts = [n.replace("_", " ") for n in object_names]
    if not prompts:
        return "An object moving on the ground, realistic lighting, static camera."
    body = prompts[0] if len(prompts) == 1 else ", ".join(prompts[:-1]) + " and " + prompts[-1]
    return f"{body[0].upper()}{body[1:]}, realistic materials and lighting, static camera."


def write_bundle_texts(
    folder: Path, prompt: str, frames: int, fps: float, size: tuple[int, int], control: str = "depth"
) -> dict[str, Any]:
    """Write prompt.txt, videox_fun.json and README.md into `folder` (videos already there).

    Returns the settings dict (also in videox_fun.json)."""
    W, H = size
    settings = {
        "sample_size": [H, W],
        "video_length": frames,
        "fps": fps,
        "control_video": CONTROL_FILES[control],
        "control_videos": dict(CONTROL_FILES),
        "ref_image": REFERENCE_FILE,
        "prompt": prompt,
        "negative_prompt": NEGATIVE_PROMPT,
        "note": "sample_size is [height, width] as VideoX-Fun reads it; paths are relative to this folder",
    }
    write_text_atomic(folder / PROMPT_FILE, prompt + "\n")
    write_json_atomic(folder / SETTINGS_FILE, settings)
    write_text_atomic(folder / README_FILE, readme_text(folder, settings))
    return settings


def readme_text(folder: Path, s: dict[str, Any]) -> str:
    """The README of a Wan-Fun folder: what each file is and the lines to use them."""
    H, W = s["sample_size"]
    here = folder.resolve()
    fps = s["fps"]
    fps_txt = f"{int(fps)}" if float(fps).is_integer() else f"{fps:g}"
    return f"""# Wan-Fun / ComfyUI inputs

Written by `physchoreo export --wan-fun`. {s["video_length"]} frames at {fps_txt} fps, {W}x{H}
(width x height), one camera for every file.

| file | what |
| --- | --- |
| `{CONTROL_FILES["depth"]}` | depth control (near = white, empty = black) |
| `{CONTROL_FILES["tracking"]}` | tracking control (each particle keeps the colour of its start position) |
| `{CONTROL_FILES["trajectory"]}` | trajectory control (white Gaussian blobs on black at tracked points) |
| `{REFERENCE_FILE}` | shaded first frame (reference / start image) |
| `{PROMPT_FILE}` | draft prompt from the scene's object prompts: edit it |
| `{SETTINGS_FILE}` | the same settings as JSON |

## VideoX-Fun, Wan2.2-Fun-5B-Control

In `examples/wan2.2_fun/predict_v2v_control_5b.py` set (sample_size is [height, width]):

```python
sample_size         = [{H}, {W}]
video_length        = {s["video_length"]}
fps                 = {fps_txt}
control_video       = "{here / s["control_video"]}"
ref_image           = "{here / s["ref_image"]}"   # or None
prompt              = open("{here / PROMPT_FILE}").read().strip()
```

then, from the VideoX-Fun checkout: `python examples/wan2.2_fun/predict_v2v_control_5b.py`.
For another control kind use `control_tracking.mp4` or `control_trajectory.mp4`.

## ComfyUI, Wan 2.2 Fun Control

Copy the control video and `{REFERENCE_FILE}` into ComfyUI's `input/` folder. Load Video ->
Get Video Components -> `control_video` of **Wan22FunControlToVideo**; Load Image ->
`ref_image`; on that node: width {W}, height {H}, length {s["video_length"]}, batch_size 1.
Save the result at {fps_txt} fps (Create Video / Save Video).
"""
