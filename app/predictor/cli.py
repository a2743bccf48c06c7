"""`physchoreo train` and `physchoreo eval` handlers (argparse). torch is imported inside run_*."""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

from app.predictor import DEFAULT_CHECKPOINT

ASSETS = DEFAULT_CHECKPOINT.parent


def _env() -> None:
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")


def add_train_args(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--config",
        choices=("cpu", "paper"),
        default="cpu",
        help="model size: cpu (trains here in ~35 min) or paper (512-d, 6 layers, 8 heads; for a GPU)",
    )
    p.add_argument(
        "--out", type=Path, default=DEFAULT_CHECKPOINT, help="checkpoint path (default: the shipped one)"
    )
    p.add_argument("--seed", type=int, default=0, help="dataset and training seed")
    p.add_argument("--max-minutes", type=float, default=None, help="wall-clock budget of the predictor stage")
    p.add_argument("--max-epochs", type=int, default=None)
    p.add_argument("--samples-per-epoch", type=int, default=None)
    p.add_argument("--seg-steps", type=int, default=None, help="segmentation-prior pre-training steps")
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--threads", type=int, default=None, help="torch CPU threads (default 1)")
    p.add_argument(
        "--init-seg",
        type=Path,
        default=None,
        help="reuse the frozen segmentation prior of this checkpoint instead of pre-training one",
    )
    p.add_argument("--device", default=None, help="torch device: cpu (default) or cuda")
    p.add_argument(
        "--init-model", default=None, help="fine-tune from this checkpoint's weights (same model config)"
    )
    p.add_argument("--lr", type=float, default=None, help="peak learning rate (default 3e-4)")
    p.add_argument(
        "--p-region-full",
        type=float,
        default=None,
        help="share of training samples whose part regions are all given (default 0.45; 0.2 more get some)",
    )


def train_config_from_args(args):
    from app.predictor.model import ModelConfig
    from app.predictor.train import TrainConfig

    tc = TrainConfig(seed=args.seed)
    if args.config == "paper":
        tc.model = ModelConfig.paper()
        tc.max_epochs, tc.samples_per_epoch, tc.max_minutes, tc.seg_steps = 100, 7600, 600.0, 2000
    for name in (
        "max_minutes",
        "max_epochs",
        "samples_per_epoch",
        "seg_steps",
        "batch",
        "threads",
        "device",
        "init_model",
        "lr",
        "p_region_full",
    ):
        v = getattr(args, name, None)
        if v is not None:
            setattr(tc, name, v)
    return tc


def run_train(args) -> int:
    _env()
    from app.predictor.train import train, write_json

    tc = train_config_from_args(args)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    from app.predictor.dataset import cache_dir

    log_path = cache_dir() / f"train_{out.stem}.log"
    fh = open(log_path, "a", buffering=1)

    def log(msg: str) -> None:
        line = f"[{time.strftime('%H:%M:%S')}] {msg}"
        print(line, flush=True)
        fh.write(line + "\n")

    log(f"train config={args.config} out={out}")
    seg = None
    if getattr(args, "init_seg", None):
        from app.predictor.train import load_checkpoint

        seg = load_checkpoint(args.init_seg)[1]
        log(f"segmentation prior taken from {args.init_seg}")
    hist = train(tc, out, log=log, seg=seg)
    write_json(
        out.with_name(out.stem + "_config.json"),
        {
            "checkpoint": out.name,
            "size_bytes": out.stat().st_size,
            **hist["config"],
            "best_epoch": hist["best_epoch"],
            "best_val_loss": hist["best_val_loss"],
            "stop_reason": hist["stop_reason"],
            "wall_s": hist["wall_s"],
            "epochs": hist["epochs"],
        },
    )
    log(
        f"done: best epoch {hist['best_epoch']} ({hist['stop_reason']}), {hist['wall_s']:.0f}s, "
        f"{out.stat().st_size / 1e6:.2f} MB"
    )
    fh.close()
    return 0


def add_eval_args(p: argparse.ArgumentParser) -> None:
    p.add_argument("--checkpoint", type=Path, default=DEFAULT_CHECKPOINT)
    p.add_argument("--out", type=Path, default=ASSETS, help="folder for predictor_metrics.json / .md")
    p.add_argument("--max-samples", type=int, default=400, help="samples per split evaluated")
    p.add_argument(
        "--ablations",
        action="store_true",
        help="also train and score the Table 4-5 ablations on a reduced budget",
    )
    p.add_argument("--ablation-epochs", type=int, default=20, help="epochs (x 320 samples) per ablation")
    p.add_argument("--ablation-minutes", type=float, default=6.0, help="wall-clock cap per ablation")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--threads", type=int, default=2, help="torch CPU threads (1 on a busy machine)")
    p.add_argument(
        "--ablations-from",
        type=Path,
        default=None,
        help="take the ablation table from this predictor_metrics.json (an --ablations run on the same "
        "data and segmentation prior) instead of training the variants again",
    )
    p.add_argument(
        "--val-samples", type=int, default=400, help="validation samples used to tune the lookup blend"
    )
    p.add_argument(
        "--knowledge-only",
        action="store_true",
        help="recompute only the object-knowledge section (implicit / explicit / counterfactual prompts "
        "on the train, test and held-out categories of app/predictor/objects.py) of predictor_metrics",
    )
    p.add_argument(
        "--no-tune-blend",
        action="store_true",
        help="score the blend with the api.py defaults instead of tuning it on the validation split",
    )


def run_eval(args) -> int:
    _env()
    from app.predictor.evaluate import run_evaluation

    if not Path(args.checkpoint).exists():
        print(
            f"error: checkpoint {args.checkpoint} not found (train one with `physchoreo train`)",
            file=sys.stderr,
        )
        return 2
    if getattr(args, "knowledge_only", False):
        from app.predictor.evaluate import markdown, run_knowledge_only

        res = run_knowledge_only(Path(args.checkpoint), Path(args.out), seed=args.seed, threads=args.threads)
        print(markdown(res))
        return 0
    run_evaluation(
        Path(args.checkpoint),
        Path(args.out),
        max_samples=args.max_samples,
        ablations=args.ablations,
        ablation_minutes=args.ablation_minutes,
        ablation_epochs=args.ablation_epochs,
        seed=args.seed,
        tune=not args.no_tune_blend,
        val_samples=args.val_samples,
        threads=args.threads,
        ablations_from=args.ablations_from,
    )
    return 0


def main(argv=None) -> int:
    """Stand-alone entry (python -m app.predictor.cli train|eval ...) until app/cli.py wires these in."""
    ap = argparse.ArgumentParser(prog="physchoreo")
    sub = ap.add_subparsers(dest="cmd", required=True)
    add_train_args(sub.add_parser("train", help="train the predictor"))
    add_eval_args(sub.add_parser("eval", help="evaluate the predictor"))
    a = ap.parse_args(argv)
    return run_train(a) if a.cmd == "train" else run_eval(a)


if __name__ == "__main__":
    raise SystemExit(main())
