"""`physchoreo generate DIR --model PATH_OR_ID --prompt TEXT [--control depth|tracking|trajectory]
[--reference IMAGE|auto] [--frames N] [--size WxH] [--steps N] [--seed S] [--device auto|cuda|cpu]
[--out F.mp4]` and the extra knobs below."""

from __future__ import annotations

import argparse
import sys
import warnings


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().replace("×", "x").split("x")
    try:
        if len(parts) == 2:
            return int(parts[0]), int(parts[1])
    except ValueError:
        pass
    raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT (e.g. 832x480), got {text!r}")


def add_generate_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the generate command's arguments to `parser` (a subparser)."""
    from ._generate import (
        CONTROLS,
        DEFAULT_FPS,
        DEFAULT_FRAMES,
        DEFAULT_GUIDANCE,
        DEFAULT_SIZE,
        DEFAULT_STEPS,
        DEVICES,
        NEGATIVE_PROMPT,
        REFERENCE_MODES,
    )

    parser.add_argument("dir", metavar="DIR", help="rollout folder with trajectory.npz (from `simulate`)")
    parser.add_argument(
        "--model",
        required=True,
        metavar="PATH_OR_ID",
        help="diffusers-format WanVACEPipeline folder, or a Hugging Face id already in the local cache "
        "(e.g. Wan-AI/Wan2.1-VACE-1.3B-diffusers); nothing is downloaded",
    )
    parser.add_argument("--prompt", required=True, metavar="TEXT", help="what the video shows")
    parser.add_argument(
        "--control", choices=CONTROLS, default="depth", help="control video kind (default depth)"
    )
    parser.add_argument(
        "--reference",
        metavar="IMAGE",
        help="reference image; `auto`: the shaded first frame from the export camera",
    )
    parser.add_argument(
        "--reference-mode",
        choices=REFERENCE_MODES,
        default="reference",
        help="reference: VACE reference image (appearance); first-frame: kept as frame 0 (default reference)",
    )
    parser.add_argument(
        "--frames", type=int, default=DEFAULT_FRAMES, help=f"frames, 4k+1 (default {DEFAULT_FRAMES})"
    )
    parser.add_argument(
        "--size",
        type=_size,
        default=DEFAULT_SIZE,
        metavar="WxH",
        help=f"width x height, multiples of 16 for Wan (default {DEFAULT_SIZE[0]}x{DEFAULT_SIZE[1]})",
    )
    parser.add_argument(
        "--fps", type=float, default=DEFAULT_FPS, help=f"frame rate (default {DEFAULT_FPS:g})"
    )
    parser.add_argument(
        "--steps", type=int, default=DEFAULT_STEPS, help=f"denoising steps (default {DEFAULT_STEPS})"
    )
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--device", choices=DEVICES, default="auto", help="auto: CUDA when present")
    parser.add_argument(
        "--out",
        metavar="F.mp4",
        help="generated video (default DIR/generated.mp4); F_preview.mp4, "
        "F_control.mp4 and F.json go beside it",
    )
    parser.add_argument("--negative-prompt", default=NEGATIVE_PROMPT, metavar="TEXT", help="what to avoid")
    parser.add_argument(
        "--guidance",
        type=float,
        default=DEFAULT_GUIDANCE,
        help=f"guidance scale (default {DEFAULT_GUIDANCE:g})",
    )
    parser.add_argument(
        "--conditioning-scale", type=float, default=1.0, help="strength of the control (default 1)"
    )
    parser.add_argument(
        "--control-video", metavar="F.mp4", help="use this control video instead of rendering one"
    )
    parser.add_argument("--scene", metavar="SCENE", help="scene file for the camera (default: report.json's)")
    parser.add_argument("--stretch", action="store_true", help="spread the whole rollout over the frames")
    parser.add_argument(
        "--offload", action="store_true", help="CUDA: keep idle parts of the model in CPU memory"
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    return parser


def run_generate(args: argparse.Namespace) -> int:
    """Run the generate command; returns the exit code (0 done, 2 bad input, 1 other failure)."""
    from engine.yamlio import InputError

    from ._generate import generate

    def log(msg: str) -> None:
        if not args.quiet:
            print(msg, file=sys.stderr, flush=True)

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            rec = generate(
                args.dir,
                model=args.model,
                prompt=args.prompt,
                control=args.control,
                reference=args.reference,
                frames=args.frames,
                size=tuple(args.size),
                steps=args.steps,
                seed=args.seed,
                device=args.device,
                out=args.out,
                fps=args.fps,
                negative_prompt=args.negative_prompt,
                guidance_scale=args.guidance,
                conditioning_scale=args.conditioning_scale,
                reference_mode=args.reference_mode,
                control_video=args.control_video,
                scene_path=args.scene,
                stretch=args.stretch,
                offload=args.offload,
                show_progress=not args.quiet,
                log=log,
            )
    except InputError as exc:
        for p in exc.problems:
            print(f"error: {p}", file=sys.stderr)
        return 2
    for w in rec["warnings"]:
        print(f"warning: {w}", file=sys.stderr)
    v, pv, t = rec["outputs"]["video"], rec["outputs"]["preview"], rec["timings_s"]
    print(f"video: {v['path']}  {v['frames']} frames, {v['fps']:g} fps, {v['width']}x{v['height']}")
    print(f"preview: {pv['path']}  (control | generated, {pv['width']}x{pv['height']})")
    print(f"settings: {rec['outputs']['json']}")
    print(
        f"generate done in {t['total']:.1f} s (load {t['load']:.1f} s, "
        f"{rec['steps']} steps {t['denoise']:.1f} s on {rec['device_used']})"
    )
    del caught
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (python -m app.generate)."""
    parser = add_generate_args(argparse.ArgumentParser(prog="physchoreo generate"))
    return run_generate(parser.parse_args(argv))
