"""Evaluation of grounding from object knowledge: prompts as new users write them.

For every category of ``objects.py`` (per split: train, test, held-out) a few samples are drawn:
an object prompt ("a claw hammer", "a photo of my sledgehammer") and, per part, a prompt in one
style:

- ``implicit``: the part's name only ("the head", "handle", "the head of the hammer"); on the test
  split the held-out part names; the truth is the part's usual material, typical values.
- ``description``: a description without material words ("the part you hold").
- ``empty``: no part words at all ("").
- ``explicit``: the material named ("a rubber head", "the handle is made of bamboo"), any of the
  part's plausible materials; the truth is the named material.
- ``counterfactual``: the object prompt names a material no part is ever made of ("a hammer made
  of jelly"), part prompts "the <part>"; the truth is that material for every part.

Points come from a generic layout of primitives (one per part), so "parts unknown" measures the
network's assignment on shapes it never saw. Each sample is scored before (the phrase lookup blend
of ``predict_object(grounding=False)``) and after (object knowledge) with the same network outputs.
"""

from __future__ import annotations

import math
import time
import zlib
from typing import Any

import numpy as np

from app.predictor.objects import KNOWLEDGE_SPLITS, ObjectKnow, objects_in

STYLES = ("implicit", "description", "empty", "explicit", "counterfactual")
GLOBAL_TEMPLATES = ("a {c}", "a photo of a {c}", "my {c}", "this is a {c}", "an ordinary {c}", "the {c}")
NAME_TEMPLATES = ("the {p}", "{p}", "the {p} of the {c}", "its {p}", "a {p}")
EXPLICIT_TEMPLATES = ("{a} {m} {p}", "the {p} is made of {n}", "{p} made of {n}", "a {p} of {n}")
CF_TEMPLATES = ("a {c} made of {n}", "a {c} made out of {n}", "{a} {m} {c}")


def _article(w: str) -> str:
    return "an" if w[:1].lower() in "aeiou" else "a"


def _truth(name: str, shifts=()) -> tuple[int, np.ndarray]:
    from app.predictor.materials_table import BY_NAME

    m = BY_NAME[name]
    E, nu, rho = m.center()
    return m.tag_id, np.array([math.log10(E), nu, math.log10(rho)])


def generic_points(
    n_parts: int, rng: np.random.Generator, n_points: int = 512
) -> tuple[np.ndarray, np.ndarray]:
    """A generic object: one primitive per part stacked along z, random sizes, a random turn."""
    from app.predictor.dataset import P, _rot, _sample_points, normalize_points

    kinds = ("box", "cyl", "sphere")
    tris, z = [], 0.0
    for k in range(n_parts):
        s = rng.uniform(0.2, 0.6, 3) * (1.6 if k == 0 else 1.0)
        kind = kinds[int(rng.integers(3))]
        h = s[2] if kind != "sphere" else 2 * s[2]
        tris.append(P(kind, s, (rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), z + h / 2)))
        z += h
    pts, lab = _sample_points(tris, n_points, rng, min_per_part=24)
    R = _rot(rng.normal(0, 0.2), rng.normal(0, 0.2), rng.uniform(0, 2 * math.pi)).astype(np.float32)
    return normalize_points(pts @ R.T), lab.astype(np.int64)


def _word(rng, words):
    return words[int(rng.integers(len(words)))]


def _part_word(o: ObjectKnow, k: int, split: str, rng) -> str:
    p = o.parts[k]
    if split == "test" and p.heldout_words:
        return p.heldout_words[0]
    if split == "heldout":
        return _word(rng, (p.name, *p.words))
    return _word(rng, p.lookup_words)


def _material_words(name: str, rng) -> tuple[str, str]:
    """(prefix form, noun form) of a material: its name or a synonym, an adjective for the prefix."""
    from app.predictor.materials_table import BY_NAME

    m = BY_NAME[name]
    noun = m.name if rng.random() < 0.5 else _word(rng, m.all_names)
    pre = _word(rng, m.adjectives) if m.adjectives and rng.random() < 0.4 else noun
    return pre, noun


def build_samples(
    split: str, seed: int = 0, n_implicit: int = 2, max_categories: int | None = None
) -> list[dict]:
    """The evaluation samples of one knowledge split (deterministic in seed)."""
    from app.predictor.materials_table import BY_NAME, TABLE

    out = []
    objs = objects_in(split)[: max_categories or None]
    for o in objs:
        rng = np.random.default_rng([seed, zlib.crc32(o.name.encode())])
        usual = [p.usual for p in o.parts]
        tags_used = {BY_NAME[n].tag for p in o.parts for n, _ in p.materials}
        styles = ["implicit"] * n_implicit + ["description", "empty", "explicit", "counterfactual"]
        for style in styles:
            c = _word(rng, o.all_words)
            g = _word(rng, GLOBAL_TEMPLATES).format(c=c)
            truth = list(usual)
            if style == "implicit":
                prompts = [
                    _word(rng, NAME_TEMPLATES).format(p=_part_word(o, k, split, rng), c=c)
                    for k in range(len(o.parts))
                ]
            elif style == "description":
                prompts = [_word(rng, p.descriptions) if p.descriptions else f"the {p.name}" for p in o.parts]
            elif style == "empty":
                prompts = [""] * len(o.parts)
            elif style == "explicit":
                prompts = []
                for k, p in enumerate(o.parts):
                    mname = _word(rng, [n for n, _ in p.materials])
                    pre, noun = _material_words(mname, rng)
                    t = _word(rng, EXPLICIT_TEMPLATES)
                    pw = _part_word(o, k, split, rng)
                    prompts.append(t.format(a=_article(pre), m=pre, n=noun, p=pw))
                    truth[k] = mname
            else:  # counterfactual
                cands = [m.name for m in TABLE if m.tag not in tags_used]
                mname = _word(rng, cands)
                pre, noun = _material_words(mname, rng)
                g = _word(rng, CF_TEMPLATES).format(c=c, a=_article(pre), m=pre, n=noun)
                prompts = [f"the {_part_word(o, k, split, rng)}" for k in range(len(o.parts))]
                truth = [mname] * len(o.parts)
            pts, lab = generic_points(len(o.parts), rng)
            out.append(
                {
                    "category": o.name,
                    "style": style,
                    "global": g,
                    "prompts": prompts,
                    "truth": truth,
                    "points": pts,
                    "part": lab,
                    "seed": int(rng.integers(1 << 30)),
                }
            )
    return out


def _score(tag, val, s) -> np.ndarray:
    """[acc, |dlogE|, |dnu|, |dlogrho|] per point, averaged, for sample s (arrays on the subset)."""
    gt = [_truth(n) for n in s["truth"]]
    gt_tag = np.array([t for t, _ in gt])[s["_part_sub"]]
    gt_val = np.stack([v for _, v in gt])[s["_part_sub"]]
    return np.array(
        [float((tag == gt_tag).mean()), *np.abs(val - gt_val).mean(0).tolist()],
        np.float64,
    )


def evaluate_knowledge(
    checkpoint=None,
    splits=KNOWLEDGE_SPLITS,
    seed: int = 0,
    max_categories: int | None = None,
    log=print,
) -> dict[str, Any]:
    """Scores per split, style, parts known / unknown, before / after. Returns a JSON-able dict."""
    from app.predictor.api import BLEND_ALPHA, blend, experts, network_outputs

    t0 = time.time()
    res: dict[str, Any] = {"splits": {}, "examples": []}
    for split in splits:
        samples = build_samples(split, seed, max_categories=max_categories)
        rows: dict[tuple[str, str, str], list[np.ndarray]] = {}
        per_cat: dict[tuple[str, str, str, str], list[np.ndarray]] = {}
        for s in samples:
            lk_after, parts = experts(s["prompts"], s["global"], True)
            lk_before, _ = experts(s["prompts"], s["global"], False)
            for known in ("known", "unknown"):
                pi = s["part"] if known == "known" else np.full(len(s["part"]), -1, np.int64)
                net = network_outputs(s["points"], pi, s["prompts"], s["global"], checkpoint, s["seed"])
                s["_part_sub"] = s["part"][net["sub"]]
                for when, lk in (("before", lk_before), ("after", lk_after)):
                    tag, val = blend(
                        net["logits"], net["val"], net["A"].astype(np.float64), lk, net["norm"], BLEND_ALPHA
                    )
                    sc = _score(tag, val, s)
                    rows.setdefault((s["style"], known, when), []).append(sc)
                    per_cat.setdefault((s["category"], s["style"], known, when), []).append(sc)
            if (
                split == "heldout"
                and s["style"] in ("implicit", "counterfactual")
                and len(res["examples"]) < 40
            ):
                res["examples"].append(
                    {
                        "category": s["category"],
                        "global": s["global"],
                        "parts": [
                            {
                                "prompt": r["prompt"],
                                "truth": t,
                                "got": r["material"],
                                "model": r["model"],
                                "p": round(r["model_probability"], 3),
                                "source": r["source"],
                                "matched": r["matched"],
                            }
                            for r, t in zip(parts, s["truth"], strict=True)
                        ],
                    }
                )
        summ: dict[str, Any] = {}
        for (style, known, when), r in rows.items():
            m = np.mean(r, 0)
            summ.setdefault(style, {}).setdefault(known, {})[when] = {
                "acc": float(m[0]),
                "logE": float(m[1]),
                "nu": float(m[2]),
                "logrho": float(m[3]),
                "n": len(r),
            }
        res["splits"][split] = {
            "categories": len(objects_in(split)[: max_categories or None]),
            "styles": summ,
            "per_category": per_category(per_cat),
        }
        a = summ.get("implicit", {}).get("known", {}).get("after")
        log(f"knowledge {split}: {len(samples)} samples; implicit, parts known, after: {a}")
    res["wall_s"] = time.time() - t0
    return res


def per_category(per_cat: dict[tuple[str, str, str, str], list[np.ndarray]]) -> dict[str, Any]:
    """Per category and style, parts known: [Mat.Acc before, Mat.Acc after, log10 E error after,
    samples] (so a subset of categories can be scored from the metrics file)."""
    out: dict[str, Any] = {}
    for (cat, style, known, when), r in per_cat.items():
        if known != "known" or when != "after":
            continue
        before = per_cat[(cat, style, known, "before")]
        a = np.mean(r, 0)
        out.setdefault(cat, {})[style] = [
            round(float(np.mean(before, 0)[0]), 4),
            round(float(a[0]), 4),
            round(float(a[1]), 4),
            len(r),
        ]
    return out


def markdown_knowledge(k: dict) -> list[str]:
    """The report section of an ``evaluate_knowledge`` result."""
    lines = [
        "## Implicit prompts: grounding from object knowledge (`app/predictor/objects.py`)",
        "",
        "Object prompt + part prompts in one style per sample (implicit: part names only; description: "
        "no material or part words; empty: no part words; explicit: material named; counterfactual: the "
        "object prompt names a material no part is made of, parts 'the <part>'). Held-out categories are "
        "never in what the grounding looks up; test categories are, but are scored with held-out part "
        "names and were not used to choose the knobs; points are a generic layout of one primitive per "
        "part. before: the phrase-lookup blend (`grounding=False`); after: with object knowledge."
        + (f" Command: `{k['command']}`." if k.get("command") else ""),
        "",
        "| split (categories) | style | parts | Mat.Acc before → after | log10 E err | nu err "
        "| log10 rho err | samples |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for split, sp in k["splits"].items():
        for style in STYLES:
            for known in ("known", "unknown"):
                d = sp["styles"].get(style, {}).get(known)
                if not d:
                    continue
                b, a = d["before"], d["after"]
                lines.append(
                    f"| {split} ({sp['categories']}) | {style} | {known} "
                    f"| {b['acc']:.3f} → **{a['acc']:.3f}** "
                    f"| {b['logE']:.3f} → **{a['logE']:.3f}** | {b['nu']:.4f} → **{a['nu']:.4f}** "
                    f"| {b['logrho']:.3f} → **{a['logrho']:.3f}** | {a['n']} |"
                )
    lines.append("")
    if k.get("examples"):
        lines += [
            "Held-out examples (after): part prompt → predicted material (simulator model, its probability; "
            "the knowledge pair it leaned on most) vs the usual material.",
            "",
            "| object prompt | part prompt | truth | predicted | source, matched |",
            "| --- | --- | --- | --- | --- |",
        ]
        for e in k["examples"]:
            for p in e["parts"]:
                lines.append(
                    f"| {e['global']} | {p['prompt'] or '(empty)'} | {p['truth']} | {p['got']} "
                    f"({p['model']}, {p['p']:.2f}) | {p['source']}, {p['matched']} |"
                )
        lines.append("")
    return lines


#: The grid ``tune_knobs`` searches (leave-one-out on the train categories).
TUNE_GRID = {
    "obj_temp": (0.03, 0.05, 0.1),
    "part_temp": (0.02, 0.05),
    "joint_temp": (0.02, 0.05),
    "w_joint": (0.0, 0.5, 1.0, 2.0),
    "w_group": (0.0, 0.25, 0.5),
    "top_k": (3, 5, 10),
    "sharpen": (1.0, 2.0, 4.0),
}


def tune_knobs(seed: int = 1, log=print, grid: dict | None = None) -> dict[str, Any]:
    """Choose ``grounding.KNOBS`` on the TRAIN categories only, each left out of the lookup while
    its own implicit and description prompts are scored (so the knobs are chosen for objects the
    knowledge does not hold). Score: Mat.Acc - 0.1 x log10 E error. Returns best and the grid."""
    import itertools

    from app.predictor import grounding as gm
    from app.predictor.encoders import default_text_encoder

    enc = default_text_encoder()
    idx = gm.knowledge_index(enc)
    pre = []
    for s in build_samples("train", seed):
        if s["style"] not in ("implicit", "description"):
            continue
        g = s["global"]
        _, named = gm.material_sims([g], enc)
        osim = gm.object_sims(g, named[0], idx, enc)
        live = np.array([o.name != s["category"] for o in idx.objects], bool)
        for p, t in zip(s["prompts"], s["truth"], strict=True):
            ps = gm.part_sims(gm._without(p, g), idx, enc)
            js = gm.joint_sims(p, g, named[0], idx, enc)
            pre.append((osim, ps, js, live, _truth(t)))
    g0 = grid or TUNE_GRID
    keys = list(g0)
    rows = []
    for combo in itertools.product(*(g0[k] for k in keys)):
        kn = dict(zip(keys, combo, strict=True))
        acc, le = [], []
        for osim, ps, js, live, (tt, tv) in pre:
            pm, _ = gm.knowledge_prior(osim, ps, js, idx, kn, live)
            vals, probs = gm._expert_from_p(pm, [])
            acc.append(int(np.argmax(probs)) == tt)
            le.append(abs(vals[0] - tv[0]))
        a, e = float(np.mean(acc)), float(np.mean(le))
        rows.append({**kn, "acc": a, "logE": e, "score": a - 0.1 * e})
    best = max(rows, key=lambda r: r["score"])
    log(f"knobs tuned (train, leave-one-out, {len(pre)} part prompts): {best}")
    return {"best": best, "n": len(pre), "grid": rows}


def cv_probe(
    seed: int = 1,
    folds: int = 5,
    weight_decays: tuple[float, ...] = (1e-4, 1e-5),
    mixes: tuple[float, ...] = (0.0, 0.25, 0.5, 0.75, 1.0),
    log=print,
) -> dict[str, Any]:
    """Choose ``knowledge_probe.WEIGHT_DECAY`` and ``grounding.KNOBS["w_probe"]`` (the share for an
    object the knowledge does not hold) on the TRAIN categories only: the categories are dealt into
    folds; the probe is trained on the other folds'
    categories and scored on this fold's implicit and description prompts, mixed with the knowledge
    prior of a lookup that leaves the prompt's own category out. Score: Mat.Acc - 0.1 x log10 E
    error (as ``tune_knobs``). Returns the best pair and every row."""
    from app.predictor import grounding as gm
    from app.predictor import knowledge_probe as kp
    from app.predictor.api import split_vague
    from app.predictor.encoders import default_text_encoder

    enc = default_text_encoder()
    idx = gm.knowledge_index(enc)
    train = objects_in("train")
    fold_of = {o.name: zlib.crc32(("probe-fold:" + o.name).encode()) % folds for o in train}
    rows_q = []  # (category, knn prior, (object words, part words), truth)
    for s in build_samples("train", seed):
        if s["style"] not in ("implicit", "description"):
            continue
        g = s["global"]
        _, named = gm.material_sims([g], enc)
        osim = gm.object_sims(g, named[0], idx, enc)
        live = np.array([o.name != s["category"] for o in idx.objects], bool)
        oc = gm.object_words(g, named[0])
        for p, t in zip(s["prompts"], s["truth"], strict=True):
            ps = gm.part_sims(gm._without(p, g), idx, enc)
            js = gm.joint_sims(p, g, named[0], idx, enc)
            pm, _ = gm.knowledge_prior(osim, ps, js, idx, None, live)
            pc = gm._content(split_vague(gm._without(p, g))[0])
            w_known = gm.probe_weight(float(np.max(np.where(live, osim, -1.0))), {"w_probe": -1.0})
            rows_q.append((s["category"], pm, (oc, pc), _truth(t), w_known))
    pairs, y, cats = kp.training_pairs(train)
    x = kp.features(enc, pairs)
    xq = kp.features(enc, [r[2] for r in rows_q])
    fq = np.array([fold_of[r[0]] for r in rows_q])
    fk = np.array([fold_of[c] for c in cats])
    out = []
    for wd in weight_decays:
        pq = np.zeros((len(rows_q), y.shape[1]))
        for f in range(folds):
            w, b = kp.fit(x[fk != f], y[fk != f], wd)
            z = xq[fq == f] @ w + b
            z = np.exp(z - z.max(1, keepdims=True))
            pq[fq == f] = z / z.sum(1, keepdims=True)
        for a in mixes:
            acc, le = [], []
            for r, pp in zip(rows_q, pq, strict=True):
                share = a if r[4] < 0 else r[4]  # a near-synonym category is still looked up
                pm = (1 - share) * r[1] + share * pp if r[2][0] and r[2][1] else r[1]
                vals, probs = gm._expert_from_p(pm, [])
                acc.append(int(np.argmax(probs)) == r[3][0])
                le.append(abs(vals[0] - r[3][1][0]))
            am, em = float(np.mean(acc)), float(np.mean(le))
            out.append({"weight_decay": wd, "w_probe": a, "acc": am, "logE": em, "score": am - 0.1 * em})
            log(f"probe cv: weight decay {wd:g}, w_probe {a}: acc {am:.3f}, log10 E {em:.3f}")
    best = max(out, key=lambda r: r["score"])
    log(f"probe cv best ({len(rows_q)} part prompts, {folds} folds over the train categories): {best}")
    return {"best": best, "rows": out, "n": len(rows_q)}
