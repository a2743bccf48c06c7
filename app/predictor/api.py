"""Inference API used by the pipeline: ``predict_object``.

The checkpoint (default: the shipped ``assets/predictor/predictor.pt``) and the text encoder are
loaded once and cached across calls. Any number of points: the model sees a subsample of its
``n_points`` (every known part keeps some points), and the result is propagated to all points by
nearest neighbour, within the same known part where the part is known.
"""

from __future__ import annotations

import functools
import math
import os
import re
import threading
from pathlib import Path

import numpy as np

from app.predictor import DEFAULT_CHECKPOINT
from app.predictor.encoders import default_text_encoder

_LOCK = threading.Lock()
_MODELS: dict[tuple[str, float], tuple] = {}
NU_OUT_MAX = 0.499

# Blend of the model with the text lookup (see ``lookup_experts`` / ``blend``). The two knobs were
# tuned on the validation split only (`physchoreo eval --tune-blend`, grid in evaluate.py).
BLEND_TEMP = 0.05  # softmax temperature over cosine similarities to material names/synonyms
BLEND_ALPHA = 1.0  # weight of the lookup at full confidence
DEFAULT_MODE = "blend"  # "blend" or "model"
#: In blend mode, parts whose prompt names no material are grounded from object knowledge
#: (``grounding.ground_prompts``); False gives the phrase lookup alone for every prompt.
DEFAULT_GROUNDING = True
LOOKUP_ADJECTIVES = True  # the blend's lookup keys: names and noun synonyms, plus adjective forms
_LOOKUP: dict[int, tuple] = {}


def _lookup_table(enc) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Name/synonym embeddings, their material index, per-material raw (log10 E, nu, log10 rho), tag id."""
    from app.predictor.materials_table import TABLE, lookup_names

    key = id(enc)
    with _LOCK:
        if key not in _LOOKUP:
            names = lookup_names()
            if LOOKUP_ADJECTIVES:  # "golden", "wooden", "rubbery": material words too
                names = names + [(a, i) for i, m in enumerate(TABLE) for a in m.adjectives]
            keys = _material_key_embeddings(enc, [n for n, _ in names])
            mat = np.array([i for _, i in names], dtype=np.int64)
            vals = np.array(
                [[math.log10(m.center()[0]), m.center()[1], math.log10(m.center()[2])] for m in TABLE]
            )
            tags = np.array([m.tag_id for m in TABLE], dtype=np.int64)
            _LOOKUP.clear()
            _LOOKUP[key] = (keys, mat, vals, tags)
        return _LOOKUP[key]


def _material_key_embeddings(enc, names: list[str]) -> np.ndarray:
    """Embeddings of the material table's names, synonyms and adjectives: one small cache file in
    the project's cache folder keyed by a hash of those strings (a fresh process reads it instead
    of running the text encoder)."""
    import hashlib

    from app.predictor.grounding import _cached_encode

    h = hashlib.sha1("\0".join(names).encode()).hexdigest()[:16]
    return _cached_encode(enc, names, f"materials_{h}")


def lookup_experts(emb: np.ndarray | None, enc=None, temp: float = BLEND_TEMP, sims=None) -> dict:
    """The text lookup as a soft expert, per prompt embedding (P, Dt).

    Similarity of a prompt to a material = its best cosine over the material's name and synonyms;
    p(material) = softmax(sim / temp). Returns vals (P, 3) raw expected (log10 E, nu, log10 rho),
    probs (P, 6) class probabilities (p summed per simulator material), conf (P,) max p(material),
    p (P, n_materials). ``sims`` (P, n_names) replaces ``emb @ keys.T`` when given.
    """
    keys, mat, vals, tags = _lookup_table(enc or default_text_encoder())
    sims = np.asarray(emb, np.float32) @ keys.T if sims is None else sims  # (P, n_names)
    nm = len(vals)
    per_mat = np.full((len(sims), nm), -np.inf, np.float32)
    for m in range(nm):
        per_mat[:, m] = sims[:, mat == m].max(1)
    z = per_mat / temp
    z = z - z.max(1, keepdims=True)
    p = np.exp(z)
    p /= p.sum(1, keepdims=True)
    probs = np.zeros((len(p), 6))
    for t in range(6):
        probs[:, t] = p[:, tags == t].sum(1)
    return {"vals": p @ vals, "probs": probs, "conf": p.max(1), "p": p}


# ---- vague physical words in a prompt ("soft", "heavy"): what they mean for a known material
#: The words the lookup reads as a shift inside the named material's range: (quantity index in
#: (log10 E, nu, log10 rho), side). Built from the dataset's training vocabulary plus comparative
#: forms; the dataset's held-out vague words are deliberately not listed, so the heldout_phrase
#: split still measures how the encoder alone handles words it has not seen.
VAGUE_SHIFT = 0.375  # a vague word moves the quantity to 1/8 or 7/8 of the material's log range


def _vague_lexicon() -> list[tuple[str, int, int]]:
    from app.predictor.dataset import MODIFIERS, QTY_INDEX

    extra = {
        "soft": ("softer", "flexible", "very soft"),
        "stiff": ("stiffer", "harder", "rigid"),
        "heavy": ("heavier", "very heavy"),
        "light": ("lighter", "very light"),
    }
    out = []
    for key, (q, side, words) in MODIFIERS.items():
        for w in (*words, *extra.get(key, ())):
            out.append((w.lower(), QTY_INDEX[q], side))
    return sorted(set(out), key=lambda t: -len(t[0]))  # longest phrase first


_VAGUE: list[tuple[str, int, int]] = []


@functools.cache
def _material_names() -> frozenset[str]:
    from app.predictor.materials_table import lookup_names

    return frozenset(n.lower() for n, _ in lookup_names())


@functools.cache
def _log_ranges() -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi), each (n_materials, 3) of (log10 E, nu, log10 rho), in TABLE order."""
    from app.predictor.materials_table import TABLE

    return np.array([m.log_range()[0] for m in TABLE]), np.array([m.log_range()[1] for m in TABLE])


def split_vague(prompt: str) -> tuple[str, list[tuple[int, int]]]:
    """(the prompt without its vague words, [(quantity index, side), ...]).

    A word that is part of a material's own name ("soft silicone", "hard rubber", "rigid pvc")
    is left in place and is not a shift: the name already says which material it is.
    """
    if not _VAGUE:
        _VAGUE.extend(_vague_lexicon())
    names = _material_names()
    text = " " + " ".join(prompt.lower().replace(",", " , ").split()) + " "
    shifts: list[tuple[int, int]] = []
    for word, q, side in _VAGUE:
        while f" {word} " in text:
            i = text.index(f" {word} ")
            rest = text[i + 1 :]
            if any(rest.startswith(n + " ") for n in names if n.startswith(word + " ")):
                break  # part of a material name
            text = text[:i] + " " + text[i + len(word) + 2 :]
            if (q, side) not in shifts:
                shifts.append((q, side))
    stripped = " ".join(text.split())
    stripped = re.sub(r"\b(a|an|the) ,", r"\1", stripped)  # "a very soft, light foam" -> "a foam"
    stripped = re.sub(r"(, )+,", ",", stripped).replace(" ,", ",").strip(" ,")
    return (stripped or prompt), shifts


_PROMPT_LOOKUP: dict[tuple[int, str, float], tuple] = {}
_PHRASE_EMB: dict[tuple[int, str], np.ndarray] = {}
#: Words a phrase of a prompt may not start or end with (it would only dilute the phrase).
STOP_WORDS = frozenset(
    "a an the of is are was be to it its this that my our your made out from with and or in on "
    "for by as at i we want has have had like looks look used consists part whose which".split()
)


PHRASE_CLOSE = 0.9  # a phrase this close (cosine) to a material name counts as naming it
PHRASE_BONUS = 0.06  # per extra word of such a phrase


def prompt_phrases(prompt: str, max_words: int = 3) -> list[str]:
    """The prompt itself and its contiguous phrases of 1..max_words words without stop words at
    either end ("a lump of lead" -> "lump", "lead", "lump of lead", ...)."""
    words = re.findall(r"[a-z0-9][a-z0-9'\-]*", prompt.lower())
    out = [prompt]
    for n in range(1, max_words + 1):
        for i in range(len(words) - n + 1):
            w = words[i : i + n]
            if w[0] in STOP_WORDS or w[-1] in STOP_WORDS:
                continue
            out.append(" ".join(w))
    return list(dict.fromkeys(out))


def _phrase_embeddings(enc, phrases: list[str]) -> np.ndarray:
    todo = [p for p in dict.fromkeys(phrases) if (id(enc), p) not in _PHRASE_EMB]
    if todo:
        emb = enc.encode(todo).astype(np.float32)
        with _LOCK:
            for p, e in zip(todo, emb, strict=True):
                _PHRASE_EMB[(id(enc), p)] = e
    return np.stack([_PHRASE_EMB[(id(enc), p)] for p in phrases])


def lookup_prompts(prompts: list[str], enc=None, temp: float = BLEND_TEMP) -> dict:
    """The text lookup of each prompt string: material from its best phrase, vague words as shifts.

    The prompt's vague words are removed first (so "a soft rubber duck" is looked up as "a rubber
    duck"); a material's similarity is then the best cosine between any of the prompt's phrases
    (``prompt_phrases``, the whole prompt included) and the material's name, noun synonyms and
    adjective forms, so a material named inside a long sentence ("the blade is forged carbon
    steel") is found as surely as alone. Each vague word moves its quantity to the matching end of
    every candidate material's range (``VAGUE_SHIFT``). Same return as ``lookup_experts``.
    """
    enc = enc or default_text_encoder()
    keys, mat, vals, tags = _lookup_table(enc)
    todo = [p for p in dict.fromkeys(prompts) if (id(enc), p, temp) not in _PROMPT_LOOKUP]
    if todo:
        lo, hi = _log_ranges()
        split = [split_vague(p) for p in todo]
        phrases = [prompt_phrases(st) for st, _ in split]
        emb = _phrase_embeddings(enc, [q for ph in phrases for q in ph])
        sims, at = np.empty((len(todo), len(keys)), np.float32), 0
        for j, ph in enumerate(phrases):
            c = emb[at : at + len(ph)] @ keys.T  # (phrases, names)
            # a close match of a longer phrase wins over the shorter ones inside it: "stainless
            # steel" over "steel", "maple syrup" over "maple", "wet sand" over "sand"
            nw = np.array([len(q.split()) for q in ph], np.float32)[:, None]
            sims[j] = (c + PHRASE_BONUS * (nw - 1) * (c >= PHRASE_CLOSE)).max(0)
            at += len(ph)
        lk = lookup_experts(None, enc, temp=temp, sims=sims)
        for j, (p, (_, shifts)) in enumerate(zip(todo, split, strict=True)):
            v = lk["vals"][j]
            if shifts:
                # the expected shifted values: each candidate material moves inside its own range
                mv = vals.copy()
                for q, side in shifts:
                    mv[:, q] = 0.5 * (lo[:, q] + hi[:, q]) + side * VAGUE_SHIFT * (hi[:, q] - lo[:, q])
                v = lk["p"][j] @ mv
            with _LOCK:
                _PROMPT_LOOKUP[(id(enc), p, temp)] = (v, lk["probs"][j], lk["conf"][j], lk["p"][j])
    got = [_PROMPT_LOOKUP[(id(enc), p, temp)] for p in prompts]
    return {k: np.asarray([g[i] for g in got]) for i, k in enumerate(("vals", "probs", "conf", "p"))}


def blend(
    logits: np.ndarray,
    val: np.ndarray,
    assignment: np.ndarray,
    lk: dict,
    norm,
    alpha: float = BLEND_ALPHA,
) -> tuple[np.ndarray, np.ndarray]:
    """Per point: mix the model with the lookup expert of the point's prompt(s), weighted by confidence.

    logits (..., N, 6), val (..., N, 3) raw model values, assignment (..., N, K) (rows sum to 1);
    lk: lookup_experts of the K prompts, arrays with a leading (..., K) shape. With w = alpha * conf
    (carried to points through the assignment), values: z = (1 - w) z_model + w z_lookup in the
    normalized space; classes: a weighted product of experts,
    log p = (1 - w) log p_model + w log p_lookup. Returns (tag (..., N), val (..., N, 3)).
    """
    mean, std = np.asarray(norm.mean), np.asarray(norm.std)
    w = alpha * (assignment @ lk["conf"][..., None])  # (..., N, 1)
    zl = assignment @ ((lk["vals"] - mean) / std)
    zm = (val - mean) / std
    v = ((1 - w) * zm + w * zl) * std + mean
    lp = logits - logits.max(-1, keepdims=True)
    lp = lp - np.log(np.exp(lp).sum(-1, keepdims=True))
    ll = np.log(np.clip(assignment @ lk["probs"], 1e-6, 1.0))
    tag = ((1 - w) * lp + w * ll).argmax(-1)
    return tag, v


def _load(checkpoint) -> tuple:
    from app.predictor.train import load_checkpoint

    path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(f"predictor checkpoint {path} not found (train one with `physchoreo train`)")
    key = (str(path.resolve()), path.stat().st_mtime)
    with _LOCK:
        if key not in _MODELS:
            _MODELS.clear()
            _MODELS[key] = load_checkpoint(path)
        return _MODELS[key]


def _propagate(
    src_x: np.ndarray, src_part: np.ndarray, dst_x: np.ndarray, dst_part: np.ndarray
) -> np.ndarray:
    """Index of the nearest source point for each destination point, same known part when possible."""
    from scipy.spatial import cKDTree

    out = cKDTree(src_x).query(dst_x, k=1)[1].astype(np.int64)
    for k in np.unique(dst_part[dst_part >= 0]):
        s = np.nonzero(src_part == k)[0]
        d = np.nonzero(dst_part == k)[0]
        if len(s) and len(d):
            out[d] = s[cKDTree(src_x[s]).query(dst_x[d], k=1)[1]]
    return out


def network_outputs(
    x: np.ndarray,
    pi: np.ndarray,
    prompts: list[str],
    g: str,
    checkpoint=None,
    seed: int = 0,
) -> dict:
    """The network on a point subset: logits (n, 6), val (n, 3) raw, A (n, K), sub (n,) indices
    into x, xn (N, 3) normalized points, norm. Inputs as ``predict_object`` after its checks.

    Runs the numpy copy of the network (``infer.py``: no torch import) when ``infer.supported``
    accepts the checkpoint's network, else (with a warning) the checkpoint's torch modules;
    ``PHYSCHOREO_PREDICTOR_BACKEND=torch`` selects the torch modules. Both pick the same kNN
    neighbours and agree to ~1e-5."""
    from app.predictor import infer

    if infer.backend() == "torch":
        return _network_outputs_torch(x, pi, prompts, g, checkpoint, seed)
    from app.predictor.dataset import normalize_points

    path = Path(checkpoint) if checkpoint is not None else DEFAULT_CHECKPOINT
    if not path.exists():
        raise FileNotFoundError(f"predictor checkpoint {path} not found (train one with `physchoreo train`)")
    net, norm = infer.load_numpy(path)
    if net.unsupported is not None:
        import warnings

        warnings.warn(
            f"predictor {path.name}: {net.unsupported}; running the torch modules", RuntimeWarning, 2
        )
        return _network_outputs_torch(x, pi, prompts, g, checkpoint, seed)
    emb = default_text_encoder().encode(prompts + [g])
    K, N = len(prompts), len(x)
    xn = normalize_points(x)
    n = min(int(net.cfg.n_points), N)
    rng = np.random.default_rng(seed)
    sub = infer.stratified_subset(np.where(pi >= 0, pi, K), n, rng) if N > n else np.arange(N)
    xs = xn[sub]
    s = net.seg(xs) if (net.s is not None and net.cfg.use_seg_prior) else None
    out = net.forward(xs, s, emb[:K], emb[K], pi[sub])
    logits = out["logits"].astype(np.float64)
    val = norm.decode(out["reg"].astype(np.float32)).astype(np.float64)
    A = out["assignment"].astype(np.float32)
    return {"logits": logits, "val": val, "A": A, "sub": sub, "xn": xn, "norm": norm}


def _network_outputs_torch(
    x: np.ndarray,
    pi: np.ndarray,
    prompts: list[str],
    g: str,
    checkpoint=None,
    seed: int = 0,
) -> dict:
    """``network_outputs`` through the checkpoint's torch modules."""
    import torch

    from app.predictor.dataset import normalize_points
    from app.predictor.infer import stratified_subset

    model, seg, norm, _ = _load(checkpoint)
    enc = default_text_encoder()
    emb = enc.encode(prompts + [g])
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    K, N = len(prompts), len(x)
    xn = normalize_points(x)
    n = min(model.cfg.n_points, N)
    rng = np.random.default_rng(seed)
    sub = stratified_subset(np.where(pi >= 0, pi, K), n, rng) if N > n else np.arange(N)
    xs = torch.from_numpy(xn[sub]).unsqueeze(0)
    region = torch.from_numpy(pi[sub]).unsqueeze(0)
    T = torch.from_numpy(emb[:K]).unsqueeze(0)
    t0 = torch.from_numpy(emb[K]).unsqueeze(0)
    mask = torch.ones(1, K, dtype=torch.bool)
    # one object of n_points: torch's thread pool costs more than it gains (several times more
    # on a busy machine, where its spinning threads wait for a core)
    threads = torch.get_num_threads()
    want = inference_threads()
    if want != threads:
        torch.set_num_threads(want)
    try:
        with torch.no_grad():
            s = seg(xs) if (seg is not None and model.cfg.use_seg_prior) else None
            out = model(xs, s, T, mask, t0, region)
            logits = out["logits"][0].numpy().astype(np.float64)
            val = norm.decode(out["reg"][0]).numpy().astype(np.float64)
            A = out["assignment"][0].numpy().astype(np.float32)
    finally:
        if want != threads:
            torch.set_num_threads(threads)
    return {"logits": logits, "val": val, "A": A, "sub": sub, "xn": xn, "norm": norm}


def inference_threads() -> int:
    """Torch threads for one ``predict_object`` forward: $PHYSCHOREO_PREDICTOR_THREADS, default 1
    (the caller's setting is restored after)."""
    try:
        return max(1, int(os.environ.get("PHYSCHOREO_PREDICTOR_THREADS", "1")))
    except ValueError:
        return 1


def experts(
    prompts: list[str],
    global_prompt: str | None,
    grounding: bool = True,
    temp: float | None = None,
) -> tuple[dict, list[dict]]:
    """(the blend's expert per prompt as ``lookup_prompts`` returns it, per-prompt summary rows).

    With grounding, prompts that name no material get the object-knowledge expert
    (``grounding.ground_prompts``); prompts that name one keep the phrase lookup."""
    from app.predictor import grounding as gm

    enc = default_text_encoder()
    t = BLEND_TEMP if temp is None else temp
    if grounding:
        gr = gm.ground_prompts(prompts, global_prompt, enc, temp=t)
    else:
        lk = lookup_prompts(prompts, enc, temp=t)
        gr = [
            gm.Grounded("text", lk["vals"][j], lk["probs"][j], float(lk["conf"][j]), lk["p"][j])
            for j in range(len(prompts))
        ]
    return gm.as_lookup(gr), gm.summary(gr, prompts)


def predict_object(
    points: np.ndarray,
    part_index: np.ndarray,
    part_prompts: list[str],
    global_prompt: str | None = None,
    checkpoint: str | Path | None = None,
    seed: int = 0,
    mode: str | None = None,
    blend_temp: float | None = None,
    blend_alpha: float | None = None,
    grounding: bool | None = None,
) -> dict:
    """Per-point physics of one object.

    points: (N, 3) float32, any frame and scale (normalized internally).
    part_index: (N,) int32, the prompt index of each point's known part, -1 where unknown.
    part_prompts: K prompts (K >= 1; with K = 0 the global prompt describes the whole object).
    global_prompt: the object's description, or None.
    mode: "blend" (the model mixed with the confidence-weighted text lookup of each point's prompt,
    see ``blend``) or "model" (the network alone); None = DEFAULT_MODE. blend_temp / blend_alpha
    override BLEND_TEMP / BLEND_ALPHA. grounding (blend mode; None = DEFAULT_GROUNDING): prompts
    that name no material are grounded from what the object is (``grounding.py``).

    Returns dict: material (N,) int8 (engine.materials.MATERIALS order), E (N,) float32 Pa,
    nu (N,) float32, rho (N,) float32 kg/m^3, assignment (N, K) float32 (rows sum to 1),
    prompts (list[str], the K prompts used), parts (K dicts: prompt, source ("text", "knowledge",
    "object material" or "model"), material (TABLE name), model (simulator material),
    probability, model_probability, alternatives [(name, p), (name, p)], matched).
    """
    with blas_threads():
        return _predict_object(
            points,
            part_index,
            part_prompts,
            global_prompt,
            checkpoint,
            seed,
            mode,
            blend_temp,
            blend_alpha,
            grounding,
        )


def blas_threads():
    """A context that runs numpy's BLAS on ``inference_threads()`` threads (threadpoolctl, when
    installed): the predictor's matrix products are small, and a thread pool that has to wait
    for busy cores makes each one many times slower."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover (threadpoolctl comes with scipy's usual installs)
        import contextlib

        return contextlib.nullcontext()
    return threadpool_limits(inference_threads(), user_api="blas")


def _predict_object(
    points,
    part_index,
    part_prompts,
    global_prompt,
    checkpoint,
    seed,
    mode,
    blend_temp,
    blend_alpha,
    grounding,
) -> dict:
    x = np.asarray(points, dtype=np.float32)
    if x.ndim != 2 or x.shape[1] != 3 or len(x) == 0:
        raise ValueError(f"points must be (N, 3) with N > 0, got {x.shape}")
    N = len(x)
    pi = (
        np.full(N, -1, np.int64) if part_index is None else np.asarray(part_index, dtype=np.int64).reshape(-1)
    )
    if len(pi) != N:
        raise ValueError(f"part_index has {len(pi)} entries for {N} points")
    prompts = [str(p) for p in (part_prompts or [])]
    if not prompts:
        prompts = [global_prompt or "an object"]
        pi = np.where(pi >= 0, 0, -1)
    K = len(prompts)
    if pi.max(initial=-1) >= K or pi.min(initial=-1) < -1:
        raise ValueError(f"part_index values must lie in [-1, {K - 1}]")
    g = global_prompt if global_prompt else "; ".join(prompts)
    mode = DEFAULT_MODE if mode is None else mode
    if mode not in ("blend", "model"):
        raise ValueError(f"mode must be 'blend' or 'model', got {mode!r}")

    net = network_outputs(x, pi, prompts, g, checkpoint, seed)
    logits, val, A, sub, xn, norm = (net[k] for k in ("logits", "val", "A", "sub", "xn", "norm"))
    n = len(sub)
    if mode == "blend":
        use_g = DEFAULT_GROUNDING if grounding is None else bool(grounding)
        lk, parts = experts(prompts, global_prompt, use_g, blend_temp)
        tag, val = blend(
            logits,
            val,
            A.astype(np.float64),
            lk,
            norm,
            alpha=BLEND_ALPHA if blend_alpha is None else blend_alpha,
        )
        tag = tag.astype(np.int8)
    else:
        tag = logits.argmax(-1).astype(np.int8)
        parts = _model_parts(logits, A, prompts)
    nn_idx = _propagate(xn[sub], pi[sub], xn, pi) if N > n else np.arange(N)
    logE, nu, logrho = val[nn_idx, 0], val[nn_idx, 1], val[nn_idx, 2]
    A = A[nn_idx]
    A = A / np.maximum(A.sum(1, keepdims=True), 1e-12)
    return {
        "material": tag[nn_idx],
        "E": np.power(10.0, logE).astype(np.float32),
        "nu": np.clip(nu, -0.99, NU_OUT_MAX).astype(np.float32),
        "rho": np.power(10.0, logrho).astype(np.float32),
        "assignment": A.astype(np.float32),
        "prompts": prompts,
        "parts": parts,
    }


def _model_parts(logits: np.ndarray, A: np.ndarray, prompts: list[str]) -> list[dict]:
    """Per-prompt summary of the network alone: its assignment-weighted simulator-model probabilities."""
    from engine.materials import MATERIALS

    p = np.exp(logits - logits.max(-1, keepdims=True))
    p /= p.sum(-1, keepdims=True)
    rows = []
    for k, pr in enumerate(prompts):
        w = A[:, k].astype(np.float64)
        q = (w[:, None] * p).sum(0) / max(w.sum(), 1e-12)
        order = np.argsort(-q)
        rows.append(
            {
                "prompt": pr,
                "source": "model",
                "material": "",
                "model": MATERIALS[int(order[0])],
                "probability": float(q[order[0]]),
                "model_probability": float(q[order[0]]),
                "alternatives": [(MATERIALS[int(i)], float(q[int(i)])) for i in order[1:3]],
                "matched": "",
            }
        )
    return rows


def describe(result: dict, part_index: np.ndarray | None = None) -> list[dict]:
    """Per-part summary (median E, nu, rho and majority material) of a predict_object result."""
    from engine.materials import MATERIALS

    pi = np.zeros(len(result["E"]), np.int64) if part_index is None else np.asarray(part_index)
    rows = []
    for k in np.unique(pi):
        m = pi == k
        rows.append(
            {
                "part": int(k),
                "material": MATERIALS[
                    int(np.bincount(result["material"][m].astype(np.int64), minlength=6).argmax())
                ],
                "E": float(np.median(result["E"][m])),
                "nu": float(np.median(result["nu"][m])),
                "rho": float(np.median(result["rho"][m])),
                "log10E": float(math.log10(float(np.median(result["E"][m])))),
            }
        )
    return rows
