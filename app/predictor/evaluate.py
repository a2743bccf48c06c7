"""Evaluation: the Table-1-style table on our splits, baselines on the same points, and ablations.

Metrics are per point (each sample's fixed point subset), averaged per sample then over samples:
Mat.Acc (simulator material), mean absolute error of log10 E, nu and log10 rho, and their sum
("Total Err.", as in Tables 4-5).
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import torch

from app.predictor.api import BLEND_ALPHA, BLEND_TEMP, blend, lookup_prompts
from app.predictor.dataset import CATEGORIES, SPLITS, cache_dir, load_or_generate
from app.predictor.encoders import default_text_encoder
from app.predictor.losses import LossWeights
from app.predictor.materials_table import TABLE, lookup_names
from app.predictor.model import ModelConfig
from app.predictor.train import Data, TrainConfig, load_checkpoint, make_batch, run_model, train, write_json
from app.predictor.user_prompts import score_user_prompts

PAPER = {"acc": 0.789, "logE": 0.661, "nu": 0.061, "logrho": 0.249}
EVAL_SPLITS = ("test", "heldout_cat", "heldout_phrase", "counterfactual")


def _metric(pred_tag, pred_val, gt_tag, gt_val) -> np.ndarray:
    """Per-sample rows [acc, |dlogE|, |dnu|, |dlogrho|] from per-point arrays (B,N), (B,N,3)."""
    acc = (pred_tag == gt_tag).mean(1)
    err = np.abs(pred_val - gt_val).mean(1)
    return np.concatenate([acc[:, None], err], 1)


def _summ(rows: list[np.ndarray]) -> dict:
    m = np.concatenate(rows).mean(0)
    return {
        "acc": float(m[0]),
        "logE": float(m[1]),
        "nu": float(m[2]),
        "logrho": float(m[3]),
        "total": float(m[1] + m[2] + m[3]),
        "n": int(sum(len(r) for r in rows)),
    }


def split_indices(ds, max_samples: int) -> dict[str, np.ndarray]:
    out = {s: ds.indices(s)[:max_samples] for s in ("test", "heldout_cat", "heldout_phrase")}
    cf = np.concatenate(
        [ds.indices(s)[ds.counterfactual[ds.indices(s)]] for s in ("test", "heldout_cat", "heldout_phrase")]
    )
    out["counterfactual"] = cf
    return out


@torch.no_grad()
def collect_model(
    model, seg, norm, data: Data, idx: np.ndarray, region: str, prompts: str, seed: int = 7
) -> list[dict]:
    """Raw model outputs per batch (logits, decoded values, assignment, prompt embeddings, truth)."""
    model.eval()
    rng = np.random.default_rng(seed)
    outs = []
    for s in range(0, len(idx), 64):
        b = make_batch(
            data, idx[s : s + 64], model.cfg.n_points, rng, None, mode={"region": region, "prompts": prompts}
        )
        out = run_model(model, seg, b, norm)
        outs.append(
            {
                "logits": out["logits"].double().numpy(),
                "val": norm.decode(out["reg"]).double().numpy(),
                "A": out["assignment"].double().numpy(),
                "T": b["T"].numpy(),
                "prompts": [data.ds.strings[i] for i in b["T_idx"].reshape(-1).tolist()],
                "labels": b["labels"].numpy(),
                "target": b["target_phys"].numpy(),
                "globals": [data.ds.strings[int(data.ds.global_idx[i])] for i in idx[s : s + 64]],
                "n_parts": [int(data.ds.n_parts[i]) for i in idx[s : s + 64]],
            }
        )
    return outs


def score_collected(
    outs: list[dict], norm, mode: str = "model", temp: float = 0.05, alpha: float = 0.75
) -> dict:
    """Table metrics of collected outputs: the model alone, or blended with the text lookup."""
    rows = []
    for o in outs:
        if mode == "model":
            pt, pv = o["logits"].argmax(-1), o["val"]
        elif mode == "ground":  # the lookup for prompts that name a material, object knowledge else
            from app.predictor.api import experts

            B, K, _ = o["T"].shape
            lks = []
            for b in range(B):
                pr = o["prompts"][b * K : (b + 1) * K]
                k = o["n_parts"][b]
                lk, _ = experts(pr[:k], o["globals"][b], True, temp)
                # padded prompt slots (beyond the sample's parts) repeat the first part's expert
                lks.append({key: np.concatenate([v, np.repeat(v[:1], K - k, 0)]) for key, v in lk.items()})
            lk = {key: np.stack([x[key] for x in lks]) for key in lks[0]}
            pt, pv = blend(o["logits"], o["val"], o["A"], lk, norm, alpha=alpha)
        else:
            B, K, _ = o["T"].shape
            lk = lookup_prompts(o["prompts"], temp=temp)  # the API's lookup of the prompt strings
            lk = {k: v.reshape(B, K, *v.shape[1:]) for k, v in lk.items()}
            pt, pv = blend(o["logits"], o["val"], o["A"], lk, norm, alpha=alpha)
        rows.append(_metric(pt, pv, o["labels"], o["target"]))
    return _summ(rows)


def selection_score(m: dict) -> float:
    """The blend's selection metric: mean of the errors normalized by the target scales
    (log10 E / 2.5, nu / 0.08, log10 rho / 0.5, the model's Normalizer) plus (1 - Mat.Acc);
    lower is better."""
    return (m["logE"] / 2.5 + m["nu"] / 0.08 + m["logrho"] / 0.5) / 3.0 + (1.0 - m["acc"])


BLEND_TEMPS = (0.01, 0.02, 0.05, 0.1, 0.2)
BLEND_ALPHAS = (0.0, 0.25, 0.5, 0.75, 0.9, 1.0)


def tune_blend(model, seg, norm, data: Data, val_idx: np.ndarray, log=print) -> dict:
    """Grid over (temperature, alpha) on the VALIDATION split, parts known; returns the best and the grid."""
    outs = collect_model(model, seg, norm, data, val_idx, "full", "part")
    grid = []
    for t in BLEND_TEMPS:
        for a in BLEND_ALPHAS:
            m = score_collected(outs, norm, "blend", t, a)
            grid.append({"temp": t, "alpha": a, "score": selection_score(m), **m})
    best = min(grid, key=lambda g: g["score"])
    log(
        f"blend tuned on val ({len(val_idx)} samples): temp {best['temp']} alpha {best['alpha']} "
        f"score {best['score']:.4f}"
    )
    return {
        "temp": best["temp"],
        "alpha": best["alpha"],
        "split": "val",
        "n": int(len(val_idx)),
        "grid": grid,
    }


def eval_model(
    model, seg, norm, data: Data, idx: np.ndarray, region: str, prompts: str, seed: int = 7
) -> dict:
    return score_collected(collect_model(model, seg, norm, data, idx, region, prompts, seed), norm)


class PriorBaseline:
    """Category-and-part-name prior that ignores the text: the majority material and median values of
    (category, part) in the train split; unseen categories fall back to the part name, then to all."""

    def __init__(self, ds) -> None:
        tr = ds.indices("train")
        by_cp: dict[tuple, list] = {}
        by_p: dict[str, list] = {}
        allv = []
        for i in tr:
            cat = CATEGORIES[ds.category[i]]
            for j in range(ds.n_parts[i]):
                rec = (int(ds.tag[i, j]), ds.values[i, j])
                by_cp.setdefault((cat.name, cat.parts[j].name), []).append(rec)
                by_p.setdefault(cat.parts[j].name, []).append(rec)
                allv.append(rec)
        self.cp = {k: self._stat(v) for k, v in by_cp.items()}
        self.p = {k: self._stat(v) for k, v in by_p.items()}
        self.all = self._stat(allv)

    @staticmethod
    def _stat(recs):
        tags = np.array([r[0] for r in recs])
        vals = np.stack([r[1] for r in recs])
        return int(np.bincount(tags, minlength=6).argmax()), np.median(vals, 0)

    def part(self, cat: str, part: str):
        return self.cp.get((cat, part)) or self.p.get(part) or self.all


class TextLookupBaseline:
    """Nearest material name (or synonym) by MiniLM cosine similarity to the prompt; its typical values."""

    def __init__(self, encoder=None) -> None:
        self.enc = encoder or default_text_encoder()
        names = lookup_names()
        self.keys = self.enc.encode([n for n, _ in names])
        self.mat = np.array([i for _, i in names])

    def predict(self, emb: np.ndarray):
        j = self.mat[np.argmax(emb @ self.keys.T, axis=1)]
        out = []
        for i in j:
            m = TABLE[i]
            E, nu, rho = m.center()
            out.append((m.tag_id, np.array([math.log10(E), nu, math.log10(rho)])))
        return out


def eval_baselines(ds, data: Data, idx: np.ndarray, prior: PriorBaseline, lookup: TextLookupBaseline) -> dict:
    rows_p: list[np.ndarray] = []
    rows_t: list[np.ndarray] = []
    for i in idx:
        cat = CATEGORIES[ds.category[i]]
        part = data.part[i].numpy()
        gt_tag = data.tag[i].numpy()[part]
        gt_val = data.values[i].numpy()[part]
        k = int(ds.n_parts[i])
        pri = [prior.part(cat.name, cat.parts[j].name) for j in range(k)]
        emb = data.emb[data.prompt_idx[i, :k]].numpy()
        lk = lookup.predict(emb)
        for preds, rows in ((pri, rows_p), (lk, rows_t)):
            tag = np.array([p[0] for p in preds])[part]
            val = np.stack([p[1] for p in preds])[part]
            rows.append(_metric(tag[None], val[None], gt_tag[None], gt_val[None]))
    return {"prior": _summ(rows_p), "lookup": _summ(rows_t)}


def _fmt_row(name: str, m: dict) -> str:
    cells = f"{m['acc']:.3f} | {m['logE']:.3f} | {m['nu']:.4f} | {m['logrho']:.3f} | {m['total']:.3f}"
    return f"| {name} | {cells} | {m['n']} |"


def markdown(res: dict) -> str:
    lines = [
        "# Predictor evaluation",
        "",
        f"checkpoint: `{res['checkpoint']}`; command: `{res['command']}`",
        "",
    ]
    head = "| method | Mat.Acc ↑ | log10 E err ↓ | nu err ↓ | log10 rho err ↓ | total ↓ | samples |"
    sep = "| --- | --- | --- | --- | --- | --- | --- |"
    for split in [x for x in EVAL_SPLITS if x in res.get("splits", {})]:
        lines += [f"## {split}", "", head, sep]
        for name, m in res["splits"][split].items():
            lines.append(_fmt_row(name, m))
        lines.append("")
    lines += ["Paper (Table 1, their data): Mat.Acc 0.789, log E 0.661, nu 0.061, log rho 0.249.", ""]
    if "blend" in res:
        b = res["blend"]
        lines += [
            "## Blend (ours + lookup)",
            "",
            "Per point, the model's normalized (log10 E, nu, log10 rho) is mixed with the text lookup of the "
            "point's prompt (`api.lookup_prompts`): its vague words ('soft', 'heavy', ...) are set aside, "
            "p(material) = softmax(best cosine between any phrase of the prompt (1-3 words, or the whole "
            "prompt; a close match of a longer phrase ranks above the shorter ones inside it) and the "
            "material's name, noun synonyms and adjective forms such as 'golden' / temp), "
            "lookup values = expected handbook typical values, moved by each vague word to the matching "
            "end of the material's range, w = alpha * max p (through the assignment); "
            "z = (1 - w) z_model + w z_lookup; classes by a weighted product of experts "
            "log p = (1 - w) log p_model + w log p_lookup. "
            f"Tuned on the {b['split']} split ({b['n']} samples, parts known): temp {b['temp']}, "
            f"alpha {b['alpha']}; selection metric: mean of the normalized errors (log10 E / 2.5, nu / 0.08, "
            "log10 rho / 0.5) plus (1 - Mat.Acc), lower is better.",
            "",
        ]
        if b.get("grid"):
            lines += [
                "| temp | alpha | score (val) | Mat.Acc | log10 E | nu | log10 rho |",
                "| --- | --- | --- | --- | --- | --- | --- |",
            ]
            for gr in b["grid"]:
                lines.append(
                    f"| {gr['temp']} | {gr['alpha']} | {gr['score']:.4f} | {gr['acc']:.3f} "
                    f"| {gr['logE']:.3f} "
                    f"| {gr['nu']:.4f} | {gr['logrho']:.3f} |"
                )
            lines.append("")
        sel = []
        for split in ("heldout_cat", "heldout_phrase"):
            sp = res["splits"][split]
            for a, c in (("ours, parts known (named mesh parts)", "ours + lookup blend, parts known"),):
                if a in sp and c in sp:
                    sel.append(
                        f"{split}: model {selection_score(sp[a]):.4f}, blend {selection_score(sp[c]):.4f}"
                    )
        if sel:
            lines += ["Selection metric on the held-out splits (parts known): " + "; ".join(sel) + ".", ""]
    if res.get("user_prompts"):
        up = res["user_prompts"]
        lines += [
            "## Realistic user prompts (`app/predictor/user_prompts.py`: sentences as users write them, "
            "handbook values as truth; `predict_object` on a unit box of 2000 points, the part prompt "
            "covering every point)",
            "",
            "A vague word moves the truth of its quantity to 1/8 or 7/8 of the material's log range. "
            "in range: predicted E and rho both inside the material's handbook range.",
            "",
            "| mode | Mat.Acc ↑ | log10 E err ↓ | nu err ↓ | log10 rho err ↓ | in range ↑ | prompts |",
            "| --- | --- | --- | --- | --- | --- | --- |",
        ]
        for mode, m in up["summary"].items():
            lines.append(
                f"| {mode} | {m['acc']:.3f} | {m['logE']:.3f} | {m['nu']:.4f} | {m['logrho']:.3f} "
                f"| {m['in_range']:.3f} | {m['n']} |"
            )
        lines += [
            "",
            "| global prompt | part prompt | handbook (material: tag, E Pa, rho kg/m3) | blend: tag, E, rho "
            "| model only: tag, E, rho |",
            "| --- | --- | --- | --- | --- |",
        ]
        for u in up["rows"]:
            cells = [
                f"{u[m]['tag']}, {u[m]['E']:.2g}, {u[m]['rho']:.0f}" + ("" if u[m]["in_range"] else " (out)")
                for m in ("blend", "model")
            ]
            vague = f" ({u['vague']})" if u["vague"] else ""
            lines.append(
                f"| {u['global']} | {u['part'] or '(none: global only)'} | {u['truth']}{vague}: "
                f"{u['truth_tag']}, {u['truth_E']:.2g}, {u['truth_rho']:.0f} | {cells[0]} | {cells[1]} |"
            )
        lines.append("")
    if res.get("knowledge"):
        from app.predictor.eval_knowledge import markdown_knowledge

        lines += markdown_knowledge(res["knowledge"])
    if "ablations" in res and res["ablations"].get("invalid"):
        lines += [
            "## Ablations: INVALID (under budget), kept only as a record",
            "",
            "These rows are from an earlier run and are not comparable: each variant trained for only 70-680 "
            "steps on 2 shared CPU cores under varying load (a wall-clock budget), against ~520 for the "
            "shipped "
            "model. They were not rerun with this evaluation; do not read module or loss effects from them. "
            "(The text-lookup baseline row above uses names and noun synonyms only, as before.)",
            "",
        ]
    if "ablations" in res:
        a = res["ablations"]
        capped = [n for n, r in a["runs"].items() if r.get("stop_reason") == "time_budget"]
        budget = a.get("budget") or (
            f"{a.get('epochs')} epochs x 320 samples = {(a.get('epochs') or 0) * 10} steps each, no early "
            "stopping, the best validation epoch kept; a safety cap of "
            f"{a['minutes']} min per variant, "
            + (f"reached by {', '.join(capped)}: those rows are NOT comparable" if capped else "not reached")
        )
        lines += [
            f"## Ablations (reduced budget: {budget}; same data, seed and frozen seg prior; "
            "no region given: the assignment alone decides)",
            "",
            "| variant | split | Mat.Acc ↑ | log10 E err ↓ | nu err ↓ | log10 rho err ↓ | total ↓ "
            "| best epoch | steps run |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for name, r in a["runs"].items():
            for split in ("test", "heldout_cat"):
                m = r[split]
                lines.append(
                    f"| {name} | {split} | {m['acc']:.3f} | {m['logE']:.3f} | {m['nu']:.4f} | "
                    f"{m['logrho']:.3f} | {m['total']:.3f} | {r['best_epoch']} ({r['stop_reason']}) "
                    f"| {r.get('steps', '')} |"
                )
        lines.append("")
    return "\n".join(lines)


ABLATIONS: dict[str, dict[str, dict[str, Any]]] = {
    # Table 4 (one module removed from the full model) and (a): no text at all
    "full (reduced budget)": {},
    "(a) no text": {"model": {"use_text": False, "use_cross_attn": False, "use_assignment": False}},
    "no cross-attention": {"model": {"use_cross_attn": False}},
    "no dual stage": {"model": {"dual_stage": False}},
    "no assignment": {"model": {"use_assignment": False}},
    "no seg prior": {"model": {"use_seg_prior": False}},
    "no retrieval feature (paper's model)": {"model": {"use_retrieval": False}},
    # Table 5 (one loss removed)
    "w/o L_assign": {"weights": {"assign": 0.0}},
    "w/o L_smooth": {"weights": {"smooth": 0.0}},
    "w/o L_con": {"weights": {"con": 0.0}},
}


def run_ablations(
    ds,
    data: Data,
    seg,
    base_cfg: ModelConfig,
    minutes: float,
    idx: dict,
    seed: int,
    log=print,
    tmp_dir: Path | None = None,
    eval_samples: int = 200,
    epochs: int = 20,
    on_run=None,
    threads: int = 2,
) -> dict:
    tmp_dir = tmp_dir or cache_dir() / "ablations"
    tmp_dir.mkdir(parents=True, exist_ok=True)
    runs = {}
    for name, ch in ABLATIONS.items():
        mc = replace(base_cfg, **ch.get("model", {}))
        w = replace(LossWeights(), **ch.get("weights", {}))
        tc = TrainConfig(
            seed=seed,
            model=mc,
            weights=w,
            max_minutes=minutes,  # a safety cap only: the budget is the fixed number of epochs
            max_epochs=epochs,
            patience=epochs + 1,  # no early stopping: every variant runs the same steps
            samples_per_epoch=320,
            val_samples=128,
            threads=threads,
        )
        path = tmp_dir / ("abl_" + "".join(c if c.isalnum() else "_" for c in name) + ".pt")
        t0 = time.time()
        hist = train(tc, path, dataset=ds, data=data, seg=seg, log=lambda m, n=name: log(f"[{n}] {m}"))
        model, _, norm, _ = load_checkpoint(path)
        r = {
            "best_epoch": hist["best_epoch"],
            "stop_reason": hist["stop_reason"],
            "wall_s": time.time() - t0,
            "steps": len(hist["epochs"]) * (tc.samples_per_epoch // tc.batch),
        }
        for split in ("test", "heldout_cat"):
            i = idx[split][:eval_samples]
            r[split] = eval_model(model, seg, norm, data, i, region="none", prompts="part")
        log(f"ablation {name}: test {r['test']} heldout_cat {r['heldout_cat']}")
        runs[name] = r
        if on_run is not None:
            on_run({"minutes": minutes, "epochs": epochs, "runs": runs})
    return {"minutes": minutes, "epochs": epochs, "runs": runs}


def run_evaluation(
    checkpoint: Path,
    out_dir: Path,
    max_samples: int = 400,
    ablations: bool = False,
    ablation_minutes: float = 6.0,
    ablation_epochs: int = 20,
    seed: int = 0,
    log=print,
    tune: bool = True,
    val_samples: int = 400,
    threads: int = 2,
    ablations_from: Path | None = None,
    knowledge: bool = True,
) -> dict:
    torch.set_num_threads(threads)
    t0 = time.time()
    model, seg, norm, ck = load_checkpoint(checkpoint)
    ds = load_or_generate(seed)
    data = Data(ds, model.cfg.n_points, seed=seed, knn=LossWeights().knn)
    idx = split_indices(ds, max_samples)
    if seg is not None:
        need = np.concatenate(list(idx.values()))
        if ablations:
            need = np.concatenate([need, ds.indices("train"), ds.indices("val")])
        data.attach_seg(seg, log, indices=need)
    val_idx = ds.indices("val")[:val_samples]
    if seg is not None:
        data.attach_seg(seg, log, indices=val_idx)
    prior, lookup = PriorBaseline(ds), TextLookupBaseline()
    old = None
    old_path = Path(out_dir) / "predictor_metrics.json"
    if ablations_from is not None:  # a finished ablation run of the same data and seg prior
        old = json.loads(Path(ablations_from).read_text())["ablations"]
    elif not ablations and old_path.exists():
        try:
            old = json.loads(old_path.read_text()).get("ablations")
        except (OSError, ValueError):
            old = None
    if tune:
        bl = tune_blend(model, seg, norm, data, val_idx, log)
    else:
        bl = {"temp": BLEND_TEMP, "alpha": BLEND_ALPHA, "split": "api defaults", "n": 0, "grid": []}
    res: dict[str, Any] = {
        "checkpoint": _shown_path(checkpoint),
        "command": f"physchoreo eval --max-samples {max_samples}"
        + (f" --ablations --ablation-epochs {ablation_epochs}" if ablations else "")
        + (f" --ablations-from {ablations_from}" if ablations_from else ""),
        "paper": PAPER,
        "blend": bl,
        "splits": {},
        "splits_sizes": {s: int(len(ds.indices(s))) for s in SPLITS},
    }
    for split in EVAL_SPLITS:
        i = idx[split]
        known = collect_model(model, seg, norm, data, i, "full", "part")
        unknown = collect_model(model, seg, norm, data, i, "none", "part")
        r: dict[str, Any] = {
            "ours, parts known (named mesh parts)": score_collected(known, norm),
            "ours, parts unknown (assignment alone)": score_collected(unknown, norm),
            "global prompt alone (ours, no part prompts)": eval_model(
                model, seg, norm, data, i, "none", "global"
            ),
            "ours + lookup blend, parts known": score_collected(
                known, norm, "blend", bl["temp"], bl["alpha"]
            ),
            "ours + lookup blend, parts unknown": score_collected(
                unknown, norm, "blend", bl["temp"], bl["alpha"]
            ),
            "ours + lookup + object knowledge, parts known": score_collected(
                known, norm, "ground", bl["temp"], bl["alpha"]
            ),
            "ours + lookup + object knowledge, parts unknown": score_collected(
                unknown, norm, "ground", bl["temp"], bl["alpha"]
            ),
        }
        r.update({"category+part prior (no text)": None, "text lookup (nearest material name)": None})
        b = eval_baselines(ds, data, i, prior, lookup)
        r["category+part prior (no text)"] = b["prior"]
        r["text lookup (nearest material name)"] = b["lookup"]
        res["splits"][split] = r
        log(f"{split}: " + json.dumps({k: {kk: round(vv, 4) for kk, vv in v.items()} for k, v in r.items()}))
    res["user_prompts"] = score_user_prompts(checkpoint, blend_temp=bl["temp"], blend_alpha=bl["alpha"])
    if knowledge:
        from app.predictor.eval_knowledge import evaluate_knowledge

        res["knowledge"] = evaluate_knowledge(checkpoint, seed=seed, log=log)
    if old is not None:
        old = dict(old)
        if ablations_from is None:
            old["invalid"] = True  # kept from an earlier evaluation: not rerun with this one
        else:
            old["source"] = str(ablations_from)
        res["ablations"] = old
    res["wall_s"] = time.time() - t0
    _write(res, Path(out_dir))
    if ablations:

        def partial(a):
            res["ablations"] = a
            _write(res, Path(out_dir))

        res["ablations"] = run_ablations(
            ds,
            data,
            seg,
            model.cfg,
            ablation_minutes,
            idx,
            seed,
            log,
            epochs=ablation_epochs,
            on_run=partial,
            threads=threads,
        )
        res["wall_s"] = time.time() - t0
        _write(res, Path(out_dir))
    print(markdown(res))
    return res


def _write(res: dict, out_dir: Path) -> None:
    write_json(out_dir / "predictor_metrics.json", res)
    tmp = out_dir / "predictor_metrics.md.tmp"
    tmp.write_text(markdown(res))
    tmp.replace(out_dir / "predictor_metrics.md")


def _shown_path(path: Path) -> str:
    """A checkpoint path as the metrics files show it: relative to the repository when inside it
    (so a committed metrics file names no machine's folders), else as given."""
    root = Path(__file__).resolve().parents[2]
    try:
        return Path(path).resolve().relative_to(root).as_posix()
    except ValueError:
        return str(path)


def run_knowledge_only(checkpoint: Path, out_dir: Path, seed: int = 0, threads: int = 2, log=print) -> dict:
    """Recompute only the object-knowledge section of an existing predictor_metrics.json."""
    from app.predictor.eval_knowledge import evaluate_knowledge

    torch.set_num_threads(threads)
    path = Path(out_dir) / "predictor_metrics.json"
    res: dict[str, Any] = (
        json.loads(path.read_text())
        if path.exists()
        else {"checkpoint": _shown_path(checkpoint), "splits": {}}
    )
    res.setdefault("command", "physchoreo eval")
    res["knowledge"] = evaluate_knowledge(checkpoint, seed=seed, log=log)
    res["knowledge"]["command"] = "physchoreo eval --knowledge-only"
    _write(res, Path(out_dir))
    return res
