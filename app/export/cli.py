"""`physchoreo export DIR [--video F.mp4] [--rrd F.rrd] [--ply FOLDER] [--usd F.usdc]
[--trajectory F.mp4] [--reference-image F.png] [--wan-fun FOLDER] [--prompt TEXT] [--frames 121]
[--fps 24] [--size 1280x704] [--render both|tracking|depth] [--scene SCENE] [--stretch]`."""

from __future__ import annotations

import argparse
import sys
import warnings


def _size(text: str) -> tuple[int, int]:
    parts = text.lower().replace("×", "x").split("x")
    if len(parts) != 2:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT (e.g. 1280x704), got {text!r}")
    try:
        return int(parts[0]), int(parts[1])
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be WIDTHxHEIGHT (e.g. 1280x704), got {text!r}") from None


def add_export_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the export command's arguments to `parser` (a subparser)."""
    parser.add_argument("dir", metavar="DIR", help="rollout folder with trajectory.npz (and report.json)")
    parser.add_argument(
        "--video",
        metavar="F.mp4",
        help="tracking video (h264, yuv420p); the depth video goes beside it as F_depth.mp4",
    )
    parser.add_argument("--rrd", metavar="F.rrd", help="Rerun recording")
    parser.add_argument("--ply", metavar="FOLDER", help="PLY sequence, one file per rollout frame")
    parser.add_argument(
        "--usd",
        metavar="F.usdc",
        help="USD point cache, one time-sampled Points prim per object (.usd/.usdc binary, .usda text)",
    )
    parser.add_argument(
        "--trajectory",
        metavar="F.mp4",
        help="Wan-Fun trajectory control video: white Gaussian blobs on black at tracked surface points",
    )
    parser.add_argument(
        "--reference-image",
        metavar="F.png",
        help="shaded render of the first frame from the export camera (a video model's reference image)",
    )
    parser.add_argument(
        "--wan-fun",
        metavar="FOLDER",
        help="inputs for VideoX-Fun's Wan2.2-Fun-5B-Control and ComfyUI: the three control videos, "
        "reference.png, prompt.txt, videox_fun.json, README.md",
    )
    parser.add_argument(
        "--prompt", metavar="TEXT", help="prompt for --wan-fun (default: drafted from the scene's prompts)"
    )
    parser.add_argument("--frames", type=int, default=121, help="video frames, 4k+1 (default 121)")
    parser.add_argument("--fps", type=float, default=24.0, help="video frame rate (default 24)")
    parser.add_argument(
        "--size",
        type=_size,
        default=(1280, 704),
        metavar="WxH",
        help="video size, multiples of 16 (default 1280x704)",
    )
    parser.add_argument(
        "--render",
        choices=("both", "tracking", "depth"),
        default="both",
        help="both: F.mp4 tracking + F_depth.mp4 depth (default); tracking; depth (into F.mp4)",
    )
    parser.add_argument(
        "--scene", metavar="SCENE", help="scene file for the camera (default: report.json's scene)"
    )
    parser.add_argument(
        "--stretch",
        action="store_true",
        help="spread the whole rollout over the frames instead of real time at --fps",
    )
    return parser


def run_export(args: argparse.Namespace) -> int:
    """Run the export command; returns the exit code (0 done, 2 bad input, 1 other failure)."""
    from engine.yamlio import InputError

    from ._export import export

    def progress(k: int, n: int) -> None:
        if sys.stderr.isatty():
            print(f"\rrendering frame {k}/{n}", end="" if k < n else "\n", file=sys.stderr, flush=True)

    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            summary = export(
                args.dir,
                video=args.video,
                rrd=args.rrd,
                ply=args.ply,
                usd=getattr(args, "usd", None),
                trajectory=getattr(args, "trajectory", None),
                reference_image=getattr(args, "reference_image", None),
                wan_fun=getattr(args, "wan_fun", None),
                prompt=getattr(args, "prompt", None),
                frames=args.frames,
                fps=args.fps,
                size=tuple(args.size),
                render=args.render,
                scene_path=args.scene,
                stretch=args.stretch,
                progress=progress,
            )
    except InputError as exc:
        for p in exc.problems:
            print(f"error: {p}", file=sys.stderr)
        return 2
    for w in caught:
        if not issubclass(w.category, ResourceWarning):
            print(f"warning: {w.message}", file=sys.stderr)
    sys.stderr.flush()
    for key in ("video", "depth_video"):
        if key in summary:
            v = summary[key]
            print(
                f"{key}: {v['path']}  {v['frames']} frames, {v['fps']:g} fps, {v['width']}x{v['height']}, "
                f"{v['codec']} {v['pix_fmt'].split('(')[0]}"
            )
    if "trajectory_video" in summary:
        v = summary["trajectory_video"]
        print(
            f"trajectory_video: {v['path']}  {v['frames']} frames, {v['fps']:g} fps, "
            f"{v['width']}x{v['height']}, {v['points']} tracked points (blob radius {v['radius_px']} px)"
        )
    if "reference_image" in summary:
        r = summary["reference_image"]
        print(f"reference_image: {r['path']}  {r['width']}x{r['height']}, frame {r['frame']}")
    if "wan_fun" in summary:
        w = summary["wan_fun"]
        d = w["videos"]["depth"]
        print(
            f"wan_fun: {w['folder']}  control_depth/tracking/trajectory.mp4 ({d['frames']} frames, "
            f"{d['fps']:g} fps, {d['width']}x{d['height']}), reference.png, prompt.txt, "
            f"videox_fun.json (sample_size {w['settings']['sample_size']}), README.md"
        )
    if "render" in summary:
        r = summary["render"]
        print(
            f"render {r['render_s']:.1f} s, encode {r['encode_s']:.1f} s; "
            f"camera: {summary['camera']['source']}"
        )
    if "rrd" in summary:
        print(
            f"rrd: {summary['rrd']['path']}  {summary['rrd']['frames']} frames, "
            f"{summary['rrd']['bytes']} bytes"
        )
    if "ply" in summary:
        print(f"ply: {summary['ply']['folder']}  {summary['ply']['files']} files")
    if "usd" in summary:
        u = summary["usd"]
        print(
            f"usd: {u['path']}  {u['frames']} frames (time codes {u['time_codes'][0]}..{u['time_codes'][1]} "
            f"at {u['time_codes_per_second']:g}/s), {u['prims']} prims, {u['bytes']} bytes"
        )
    print(f"export done in {summary['wall_s']:.1f} s ({summary['particles']} particles)")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (python -m app.export) until the CLI wires the subcommand."""
    parser = add_export_args(argparse.ArgumentParser(prog="physchoreo export"))
    return run_export(parser.parse_args(argv))
