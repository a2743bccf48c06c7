"""MiniLM against all-mpnet-base-v2 as the knowledge matching's encoder, in one run.

The object-knowledge evaluation of ``eval_knowledge`` (same splits, samples and scoring), with the
network's outputs computed once per sample and three lookups blended with them: the phrase lookup
alone ("before"), the grounding with MiniLM, and the grounding whose knowledge matching
(object, part and "the <part> of a <object>" similarities, the learned part prior) uses mpnet
(``knowledge_encoder``; the material phrase lookup keeps MiniLM). The network checkpoint stays
the MiniLM one; the learned part prior is trained for mpnet on the lookup categories only (as for MiniLM), so
held-out categories and held-out part names are never looked up nor learned from.

    python -m app.predictor.eval_mpnet [--max-categories N] [--train-categories N] [--splits ...]
"""

from __future__ import annotations

import argparse
import contextlib
import time
from typing import Any

import numpy as np

from app.predictor.eval_knowledge import _score, build_samples

STYLES = ("implicit", "description", "explicit", "counterfactual", "empty")
ENCODERS = ("minilm", "mpnet")


#: the grounding functions that match against the knowledge; their encoder argument is swapped
KNOWLEDGE_FUNCTIONS = (
    "knowledge_index",
    "_not_in_object_name",
    "object_sims",
    "part_sims",
    "joint_sims",
    "mix_probe",
)


@contextlib.contextmanager
def knowledge_encoder(name: str):
    """Within the block, ``grounding.ground_prompts`` matches the knowledge with ``name``'s encoder
    ("minilm": unchanged; "mpnet": all-mpnet-base-v2) while the material phrase lookup keeps
    MiniLM. For this measurement only: the predictor itself is not changed."""
    from app.predictor import grounding as gm

    if name == "minilm":
        yield
        return
    from app.predictor.encoder_mpnet import mpnet_encoder

    kenc = mpnet_encoder()
    saved = {f: getattr(gm, f) for f in KNOWLEDGE_FUNCTIONS}

    def swap(fn, pos):
        def wrapped(*args, **kw):
            args = list(args)
            args[pos] = kenc
            return fn(*args, **kw)

        return wrapped

    positions = {
        "knowledge_index": 0,
        "_not_in_object_name": 4,
        "object_sims": 3,
        "part_sims": 2,
        "joint_sims": 4,
        "mix_probe": 4,
    }
    try:
        for f in KNOWLEDGE_FUNCTIONS:
            setattr(gm, f, swap(saved[f], positions[f]))
        yield
    finally:
        for f, fn in saved.items():
            setattr(gm, f, fn)


def compare(
    splits=("heldout", "test", "train"),
    seed: int = 0,
    max_categories: dict[str, int | None] | None = None,
    checkpoint=None,
    log=print,
) -> dict[str, Any]:
    """{split: {(style, known, which): [acc, logE, nu, logrho, n]}} with which in
    ("before", "minilm", "mpnet")."""
    from app.predictor.api import BLEND_ALPHA, blend, experts, network_outputs

    out: dict[str, Any] = {}
    for split in splits:
        t0 = time.time()
        mc = (max_categories or {}).get(split)
        samples = build_samples(split, seed, max_categories=mc)
        rows: dict[tuple[str, str, str], list[np.ndarray]] = {}
        for s in samples:
            lks = {"before": experts(s["prompts"], s["global"], False)[0]}
            for e in ENCODERS:
                with knowledge_encoder(e):
                    lks[e] = experts(s["prompts"], s["global"], True)[0]
            for known in ("known", "unknown"):
                pi = s["part"] if known == "known" else np.full(len(s["part"]), -1, np.int64)
                net = network_outputs(s["points"], pi, s["prompts"], s["global"], checkpoint, s["seed"])
                s["_part_sub"] = s["part"][net["sub"]]
                for which, lk in lks.items():
                    tag, val = blend(
                        net["logits"], net["val"], net["A"].astype(np.float64), lk, net["norm"], BLEND_ALPHA
                    )
                    rows.setdefault((s["style"], known, which), []).append(_score(tag, val, s))
        out[split] = {
            "categories": len({s["category"] for s in samples}),
            "rows": {k: [*np.mean(v, 0).tolist(), len(v)] for k, v in rows.items()},
            "wall_s": time.time() - t0,
        }
        log(f"{split}: {len(samples)} samples, {out[split]['wall_s']:.0f} s")
    return out


def table(res: dict[str, Any]) -> str:
    """A markdown table: per split, style and parts known/unknown, before / MiniLM / mpnet."""
    lines = [
        "| split (cat.) | prompts | parts | n | Mat.Acc before / MiniLM / mpnet | log10 E MiniLM / mpnet "
        "| nu MiniLM / mpnet | log10 rho MiniLM / mpnet |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for split, r in res.items():
        for style in STYLES:
            for known in ("known", "unknown"):
                g = {w: r["rows"].get((style, known, w)) for w in ("before", *ENCODERS)}
                if any(v is None for v in g.values()):
                    continue
                b, m, p = g["before"], g["minilm"], g["mpnet"]
                lines.append(
                    f"| {split} ({r['categories']}) | {style} | {known} | {int(m[4])} "
                    f"| {b[0]:.3f} / {m[0]:.3f} / {p[0]:.3f} | {m[1]:.3f} / {p[1]:.3f} "
                    f"| {m[2]:.3f} / {p[2]:.3f} | {m[3]:.3f} / {p[3]:.3f} |"
                )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--splits", nargs="+", default=["heldout", "test", "train"])
    ap.add_argument("--max-categories", type=int, default=None, help="categories per split (all by default)")
    ap.add_argument("--train-categories", type=int, default=None, help="categories of the train split")
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    mc = {s: a.max_categories for s in a.splits}
    if a.train_categories:
        mc["train"] = a.train_categories
    res = compare(a.splits, a.seed, mc)
    print(table(res))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
