"""`physchoreo` command line. Every subcommand imports its module lazily, so `--help` and
`validate` never import torch or taichi."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

EXIT_OK, EXIT_ERROR, EXIT_INPUT, EXIT_DIVERGED = 0, 1, 2, 3
DEFAULT_SCENE = Path(__file__).resolve().parent.parent / "assets" / "scenes" / "default.yaml"


def _env() -> None:
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")


def _print_problems(problems) -> None:
    for p in problems:
        print(str(p), file=sys.stderr)


def cmd_validate(args) -> int:
    from engine.loader import read_scene

    scene, problems = read_scene(args.scene)
    if args.timeline:
        if scene is None:
            problems = list(problems)
        else:
            from engine.paint import scene_with_paint
            from timeline.loader import read_timeline

            scene, _ = scene_with_paint(scene)  # painted parts are targets too
            _, tl_problems, tl_warnings = read_timeline(args.timeline, scene)
            problems = list(problems) + list(tl_problems)
            for w in tl_warnings:
                print(f"warning: {w}", file=sys.stderr)
    if problems or scene is None:
        _print_problems(problems)
        return EXIT_INPUT
    n_parts = sum(max(1, len(o.parts)) for o in scene.objects)  # type: int
    msg = f"{args.scene}: ok ({len(scene.objects)} objects, {n_parts} parts"
    print(msg + (f"; timeline {args.timeline}: ok)" if args.timeline else ")"))
    return EXIT_OK


def cmd_predict(args) -> int:
    from app.pipeline import predict

    predict(args.scene, args.out, arch=None)
    print(f"wrote {args.out}")
    return EXIT_OK


def cmd_simulate(args) -> int:
    from app.pipeline import simulate

    report = simulate(
        args.scene,
        out_dir=args.out,
        timeline_path=args.timeline,
        fields_path=args.fields,
        arch=args.arch,
        progress=not args.quiet,
    )
    d = report.get("diverged")
    if d:
        print(
            f"diverged at step {d.get('step')} (t = {d.get('time', 0):.4f} s): {d.get('reason')}",
            file=sys.stderr,
        )
        print(f"frames so far written to {args.out}", file=sys.stderr)
        return EXIT_DIVERGED
    print(
        f"wrote {Path(args.out) / 'trajectory.npz'}: {report['frames']} frames, "
        f"{report['particles']} particles, "
        f"{report['steps']} steps in {report['wall_s']:.1f} s ({report['backend']})"
    )
    return EXIT_OK


def demo_workspace(root: Path | None = None) -> Path:
    """A copy of the bundled default scene (and its meshes) under ./out/demo, made once, so the
    viewer's edits, autosaves and rollouts never touch the repository's own assets."""
    import shutil

    root = Path(root) if root is not None else Path.cwd() / "out" / "demo"
    assets = DEFAULT_SCENE.parent.parent
    scene = root / "scenes" / DEFAULT_SCENE.name
    if not scene.exists():
        (root / "scenes").mkdir(parents=True, exist_ok=True)
        shutil.copytree(assets / "meshes", root / "meshes", dirs_exist_ok=True)
        shutil.copy2(DEFAULT_SCENE, scene)
    return scene


def cmd_view(args) -> int:
    from app.viewer import run_viewer

    scene = args.scene
    if scene is None:
        scene = str(demo_workspace())
        print(f"default scene: working copy at {scene}")
    return run_viewer(scene, timeline=args.timeline, host=args.host, port=args.port)


def _add_lazy(sub, name: str, help_: str, module: str, add: str, run: str):
    """A subcommand whose arguments and handler live in another module (imported only when used)."""
    p = sub.add_parser(name, help=help_, description=help_)
    first = next((a for a in sys.argv[1:] if not a.startswith("-")), None)
    if first == name:
        mod = __import__(module, fromlist=[add, run])
        getattr(mod, add)(p)
        p.set_defaults(func=getattr(mod, run))
    else:
        p.set_defaults(func=None)
    return p


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="physchoreo",
        description=(
            "PhysChoreo Studio: part-aware physics fields, editable simulation, conditioning video export."
        ),
    )
    ap.add_argument("--debug", action="store_true", help="show tracebacks of unexpected errors")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")

    p = sub.add_parser(
        "view", help="browser viewer (viser)", description="Open the authoring app in a browser."
    )
    p.add_argument("scene", nargs="?", help="scene YAML (default: the bundled default scene)")
    p.add_argument("--timeline", help="timeline YAML")
    p.add_argument("--host", default="127.0.0.1", help="address to bind (default 127.0.0.1)")
    p.add_argument("--port", type=int, default=8080)
    p.set_defaults(func=cmd_view)

    p = sub.add_parser(
        "validate", help="check scene (and timeline) files", description="Check files only (fast)."
    )
    p.add_argument("scene")
    p.add_argument("--timeline")
    p.set_defaults(func=cmd_validate)

    p = sub.add_parser("predict", help="part-aware physics prediction", description="Predict fields.npz.")
    p.add_argument("scene")
    p.add_argument("--out", required=True, help="FIELDS.npz to write")
    p.set_defaults(func=cmd_predict)

    p = sub.add_parser(
        "simulate", help="fill, predict what is missing, simulate", description="Run a rollout."
    )
    p.add_argument("scene")
    p.add_argument("--timeline")
    p.add_argument("--fields", help="fields.npz from `physchoreo predict` (else predicted as needed)")
    p.add_argument("--out", required=True, help="output folder (trajectory.npz, report.json)")
    p.add_argument(
        "--arch", choices=("auto", "cpu", "cuda"), default=None, help="Taichi backend (default: sim.arch)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_simulate)

    _add_lazy(
        sub,
        "export",
        "conditioning video, Rerun recording, PLY sequence",
        "app.export.cli",
        "add_export_args",
        "run_export",
    )
    _add_lazy(
        sub, "bench", "accuracy, stability, speed, fill reports", "app.bench", "add_bench_args", "run_bench"
    )
    _add_lazy(
        sub,
        "mesh",
        "what the tool sees in a mesh file, and scene lines",
        "app.mesh_cmd",
        "add_mesh_args",
        "run_mesh",
    )
    _add_lazy(sub, "train", "train the physics predictor", "app.predictor.cli", "add_train_args", "run_train")
    _add_lazy(sub, "eval", "evaluate the physics predictor", "app.predictor.cli", "add_eval_args", "run_eval")
    _add_lazy(
        sub, "sweep", "variants of a scene as Ray tasks", "app.sweep", "add_sweep_args", "run_sweep_cmd"
    )
    _add_lazy(
        sub,
        "generate",
        "video from a rollout's control video through diffusers' Wan VACE pipeline",
        "app.generate.cli",
        "add_generate_args",
        "run_generate",
    )
    return ap


def main(argv: list[str] | None = None) -> int:
    _env()
    if argv is not None:
        sys.argv = [sys.argv[0], *argv]
    ap = build_parser()
    args = ap.parse_args(argv)
    if not getattr(args, "command", None) or getattr(args, "func", None) is None:
        ap.print_help()
        return EXIT_INPUT if getattr(args, "command", None) is None else EXIT_ERROR
    from engine.yamlio import InputError

    try:
        return int(args.func(args) or 0)
    except InputError as exc:
        _print_problems(exc.problems)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:  # a clear line, never a traceback (unless --debug)
        if args.debug or os.environ.get("PHYSCHOREO_DEBUG"):
            raise
        print(f"error: {exc.__class__.__name__}: {exc}", file=sys.stderr)
        return EXIT_ERROR


if __name__ == "__main__":
    sys.exit(main())
