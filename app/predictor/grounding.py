"""Grounding from object knowledge: what a part is made of when its prompt does not say.

``ground_prompts(part_prompts, global_prompt)`` gives, per part prompt, a soft expert in the same
form as ``api.lookup_prompts`` (vals, probs, conf, p) plus where the answer came from:

- ``text``: the part prompt names a material ("a forged carbon steel head"): the existing phrase
  lookup, unchanged.
- ``object material``: the object prompt names a material ("a hammer made of jelly", "a copper
  pipe", "a glass of milk"). With "made of / out of / from ..." it applies to every part whose
  prompt names none; otherwise to the parts for which the material is plausible (the milk goes to
  the glass's contents, not to the glass); when it is plausible for no part (a counterfactual
  object) it applies to all of them.
- ``knowledge``: the object's usual materials (``objects.py``). The object prompt and the part
  prompt are matched, with the MiniLM text encoder, against the names of the known categories and
  of their parts (and the parts' descriptions); every known (category, part) pair gets the weight
  softmax(sim_object / OBJ_TEMP + sim_part / PART_TEMP), and the part's material distribution is
  the weighted mix of the pairs' material priors. An object that is not in the knowledge borrows
  from similar ones ("claw hammer" from "sledgehammer" and "mallet"), and a part name alone still
  says a lot ("the head" of a tool, "the blade", "the handle").

Only the train and test categories of ``objects.py`` are looked up; held-out categories never are.
The knowledge embeddings are cached in the project's cache folder, keyed by the encoder name and a
hash of the knowledge text and the material table.

numpy only (the text encoder brings its own torch when it has to run).
"""

from __future__ import annotations

import math
import os
import re
import threading
from dataclasses import dataclass

import numpy as np

from app.predictor.materials_table import TABLE
from app.predictor.objects import ObjectKnow, knowledge_digest, lookup_objects

EXPLICIT_SIM = 0.85  # a phrase this close (cosine) to a material name names that material
OBJ_TEMP = 0.05  # temperature of the object similarity in the (category, part) softmax
PART_TEMP = 0.05  # temperature of the part similarity
#: The knowledge experts' knobs (see ``knowledge_prior``), chosen by leave-one-out on the train
#: categories only (each train category left out of the lookup while its own prompts are scored).
KNOBS = {
    "top_k": 5,
    "obj_temp": OBJ_TEMP,
    "part_temp": 0.02,
    "joint_temp": 0.05,
    "w_object": 1.0,
    "w_joint": 2.0,
    "w_group": 0.25,
    "sharpen": 4.0,
    # the learned part prior's share (``knowledge_probe``) for an object the knowledge does not
    # hold (no category name within PROBE_KNOWN_SIM), chosen by 5-fold cross-validation over the
    # train categories (``eval_knowledge.cv_probe``), and for one it holds (chosen on the train
    # categories' own prompts)
    "w_probe": 1.0,
    "w_probe_known": 0.0,
}
OBJECT_SUBPHRASES = True  # match the object prompt's 1-3 word phrases too (noisier: "hand" of "hand trowel")
WHOLE_PROMPT_PENALTY = 0.05  # the whole object prompt competes with its phrases, a little lower
COMPAT_P = 0.1  # a named material is plausible for a part when the part's prior gives it this much
COMPAT_TAG = 0.5  # ... or gives its simulator model this much (and the material itself >= 2 %)
KNOWN_OBJECT_SIM = 0.8  # the object prompt is (nearly) the name of a category the knowledge holds
#: ... and for the learned part prior's share: every train category's own prompts reach it, four
#: in five train prompts with their own category left out do not (measured on the train split)
PROBE_KNOWN_SIM = 0.9
PART_WORD_SIM = 0.95  # "the lead" of a pencil: a part name that is also a material name
MAIN_PART_BONUS = 0.02  # with no part words, the object's first (main) part counts a little more
MADE_OF = re.compile(
    r"\b(made (entirely |wholly |completely )?(of|from|out of)|out of|carved (from|out of)|"
    r"built (from|of)|crafted (from|of)|formed (from|of)|consisting of|composed of|cast in)\b"
)
_ARTICLES = re.compile(r"^(the|a|an|its|his|her|my|our|their|this|that)\s+")

_LOCK = threading.Lock()
_INDEX: dict[tuple[int, str], KnowledgeIndex] = {}


@dataclass
class KnowledgeIndex:
    """Embedded knowledge: object keys, (object, part) keys, priors over TABLE materials."""

    objects: tuple[ObjectKnow, ...]
    obj_keys: np.ndarray  # (n_obj_keys, D)
    obj_of_key: np.ndarray  # (n_obj_keys,) object index
    pair_obj: np.ndarray  # (n_pairs,) object index of each (object, part) pair
    pair_part: np.ndarray  # (n_pairs,) part index inside the object
    pair_first: np.ndarray  # (n_pairs,) bool: the object's first part
    part_keys: np.ndarray  # (n_part_keys, D)
    pair_of_key: np.ndarray  # (n_part_keys,) pair index
    part_key_words: list[str]  # the part key strings (names and descriptions)
    prior: np.ndarray  # (n_pairs, n_materials), rows sum to 1
    joint_keys: np.ndarray  # (n_joint_keys, D): "<part> of a <object>" phrases
    pair_of_joint: np.ndarray  # (n_joint_keys,) pair index


def _table_arrays() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(tag id (n,), typical values (n, 3), log range lo (n, 3), hi (n, 3)) of TABLE."""
    tags = np.array([m.tag_id for m in TABLE], np.int64)
    vals = np.array([[math.log10(m.center()[0]), m.center()[1], math.log10(m.center()[2])] for m in TABLE])
    lo = np.array([m.log_range()[0] for m in TABLE])
    hi = np.array([m.log_range()[1] for m in TABLE])
    return tags, vals, lo, hi


def _cached_encode(enc, strings: list[str], tag: str) -> np.ndarray:
    """Embeddings of a fixed list of strings, cached in one file keyed by ``tag`` (a content hash)."""
    from app.predictor.dataset import cache_dir

    path = cache_dir() / f"{tag}_{getattr(enc, 'name', 'enc')}.npz"
    if path.exists():
        try:
            z = np.load(path, allow_pickle=False)
            if [str(s) for s in z["strings"]] == strings:
                return z["emb"].astype(np.float32)
        except (OSError, ValueError, KeyError):
            pass  # rebuilt below
    emb = np.asarray(enc.encode(strings), np.float32)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
    np.savez(tmp, strings=np.array(strings), emb=emb)
    os.replace(tmp, path)
    return emb


def knowledge_index(enc, objects: tuple[ObjectKnow, ...] | None = None) -> KnowledgeIndex:
    """The embedded knowledge of ``objects`` (default: ``objects.lookup_objects()``), cached."""
    from app.predictor.materials_table import BY_NAME, MATERIAL_INDEX

    objs = lookup_objects() if objects is None else tuple(objects)
    sig = knowledge_digest() + "-" + str(abs(hash(tuple(o.name for o in objs))) % 10**8)
    key = (id(enc), sig)
    with _LOCK:
        if key in _INDEX:
            return _INDEX[key]
    obj_words: list[str] = []
    obj_of: list[int] = []
    pair_obj: list[int] = []
    pair_part: list[int] = []
    pair_first: list[bool] = []
    priors: list[np.ndarray] = []
    part_words: list[str] = []
    pair_of: list[int] = []
    joint_words: list[str] = []
    joint_of: list[int] = []
    for oi, o in enumerate(objs):
        for w in o.all_words:
            obj_words.append(w)
            obj_of.append(oi)
        for pi, p in enumerate(o.parts):
            j = len(pair_obj)
            pair_obj.append(oi)
            pair_part.append(pi)
            pair_first.append(pi == 0)
            pr = np.zeros(len(TABLE))
            for name, wt in p.materials:
                pr[MATERIAL_INDEX[BY_NAME[name].name]] += wt
            priors.append(pr / pr.sum())
            for w in (*p.lookup_words, *p.descriptions):
                part_words.append(w)
                pair_of.append(j)
            for pw in p.lookup_words[:3]:
                for ow in o.all_words[:2]:
                    joint_words.append(joint_phrase(pw, ow))
                    joint_of.append(j)
    strings = list(dict.fromkeys(obj_words + part_words + joint_words))
    emb = _cached_encode(enc, strings, f"knowledge_{knowledge_digest()}")
    row = {s: i for i, s in enumerate(strings)}
    idx = KnowledgeIndex(
        objects=objs,
        obj_keys=emb[[row[s] for s in obj_words]],
        obj_of_key=np.array(obj_of, np.int64),
        pair_obj=np.array(pair_obj, np.int64),
        pair_part=np.array(pair_part, np.int64),
        pair_first=np.array(pair_first, bool),
        part_keys=emb[[row[s] for s in part_words]],
        pair_of_key=np.array(pair_of, np.int64),
        part_key_words=part_words,
        prior=np.stack(priors),
        joint_keys=emb[[row[s] for s in joint_words]],
        pair_of_joint=np.array(joint_of, np.int64),
    )
    with _LOCK:
        _INDEX[key] = idx
    return idx


def _group_max(values: np.ndarray, seg: np.ndarray, n: int) -> np.ndarray:
    """values (K,), seg (K,) -> (n,) max per group (-inf where empty)."""
    out = np.full(n, -np.inf, np.float32)
    np.maximum.at(out, seg, values.astype(np.float32))
    return out


def material_sims(texts: list[str], enc) -> tuple[np.ndarray, list[list[tuple[str, int]]]]:
    """Per text: best phrase cosine to each TABLE material (n_texts, n_materials), and per text the
    phrases that name a material (phrase, material index), closest first."""
    from app.predictor.api import (
        PHRASE_BONUS,
        PHRASE_CLOSE,
        _lookup_table,
        _phrase_embeddings,
        prompt_phrases,
        split_vague,
    )

    keys, mat, _, _ = _lookup_table(enc)
    nm = len(TABLE)
    out = np.full((len(texts), nm), -1.0, np.float32)
    named: list[list[tuple[str, int]]] = []
    for j, t in enumerate(texts):
        ph = prompt_phrases(split_vague(t)[0])
        c = _phrase_embeddings(enc, ph) @ keys.T  # (phrases, names)
        nw = np.array([len(q.split()) for q in ph], np.float32)[:, None]
        c = c + PHRASE_BONUS * (nw - 1) * (c >= PHRASE_CLOSE)
        best = c.max(0)
        out[j] = _group_max(best, mat, nm)
        hits = []
        for i, q in enumerate(ph):
            if i == 0 and len(ph) > 1:
                continue  # the whole prompt is not a phrase of it
            k = int(c[i].argmax())
            if c[i, k] >= EXPLICIT_SIM:
                hits.append((q, int(mat[k]), float(c[i, k])))
        hits.sort(key=lambda h: -h[2])
        named.append([(q, m) for q, m, _ in hits])
    return out, named


FILLER = frozenset(
    "photo picture image render model drawing ordinary simple typical regular usual normal "
    "standard plain common basic here imagine nice old new big small little".split()
)


_PART_CLAUSE = re.compile(r"(\s(with|that|which|whose|featuring|having|has|and)\s|[;,:])")


def joint_phrase(part: str, obj: str) -> str:
    """The phrase a (category, part) pair is matched by as a whole: "the head of a claw hammer"."""
    return f"the {part} of a {obj}"


def object_words(g: str | None, named: list[tuple[str, int]] = ()) -> str:  # type: ignore[assignment]
    """The object prompt's content words: no articles, filler ("a photo of"), material words."""
    if not g:
        return ""
    from app.predictor.api import STOP_WORDS

    mat_words = {w for q, _ in named for w in q.split()}
    words = re.findall(r"[a-z0-9][a-z0-9'\-]*", g.lower())
    # "a photo of a claw hammer" -> "claw hammer"; "a hammer made of jelly" -> "hammer"
    low = g.lower()
    cut = MADE_OF.search(low)
    if cut:
        low = low[: cut.start()]
    # the object's name comes before what is said about its parts: "a knife with a steel blade"
    tail = _PART_CLAUSE.search(low)
    if tail and tail.start() > 0:
        low = low[: tail.start()]
    words = re.findall(r"[a-z0-9][a-z0-9'\-]*", low) or words
    kept = [w for w in words if w not in FILLER and w not in mat_words]
    while kept and kept[0] in STOP_WORDS:
        kept.pop(0)
    if "of" in kept and kept[0] in STOP_WORDS | {"of"}:
        pass
    out = " ".join(
        w for w in kept if w not in ("is", "this", "that", "my", "our", "your", "here", "we", "have")
    )
    out = re.sub(r"^(a|an|the)\s+", "", out)
    return out.strip() or " ".join(w for w in words if w not in FILLER)


def joint_sims(part: str, g: str | None, named, idx: KnowledgeIndex, enc) -> np.ndarray | None:
    """Similarity of "the <part> of a <object>" (from the two prompts) to every pair (n_pairs,)."""
    from app.predictor.api import _phrase_embeddings, split_vague

    pc = _content(split_vague(_without(part, g))[0]) if part else ""
    oc = object_words(g, named)
    if not pc or not oc:
        return None
    e = _phrase_embeddings(enc, [joint_phrase(pc, oc)])[0]
    return _group_max(idx.joint_keys @ e, idx.pair_of_joint, len(idx.pair_obj))


def _without(part: str, g: str | None) -> str:
    """The part prompt without the object prompt's own words ("the head of the claw hammer" with
    "a claw hammer" -> "the head"), unless nothing would be left."""
    if not g or not part:
        return part
    from app.predictor.api import STOP_WORDS

    gw = {w for w in object_words(g, []).split() if w not in STOP_WORDS}
    words = part.split()
    kept = [w for w in words if w.lower().strip(".,;:") not in gw]
    while kept and kept[-1].lower() in STOP_WORDS:  # "the head of the" -> "the head"
        kept.pop()
    return " ".join(kept) if any(w.lower() not in STOP_WORDS for w in kept) else part


def _not_in_object_name(
    g: str | None, named: list[tuple[str, int]], idx: KnowledgeIndex, live: np.ndarray, enc
) -> list[tuple[str, int]]:
    """Material phrases of the object prompt that are not part of a known object's name: in "a wood
    saw", "a dough roller", "a water bottle" the material word says what the object is for."""
    if not g or not named:
        return named
    from app.predictor.api import _phrase_embeddings

    core = object_words(g, [])
    if not core:
        return named
    e = _phrase_embeddings(enc, [core])[0]
    s = np.where(live[idx.obj_of_key], idx.obj_keys @ e, -np.inf)
    j = int(np.argmax(s))
    if s[j] < OBJECT_NAME_SIM:
        return named
    key_words = set(_KEY_WORDS(idx)[j].split())
    return [(q, m) for q, m in named if not set(q.split()) <= key_words]


OBJECT_NAME_SIM = 0.9  # the object prompt is this close to a known object name


def _KEY_WORDS(idx: KnowledgeIndex) -> list[str]:
    if not hasattr(idx, "_obj_key_words"):
        words = [w for o in idx.objects for w in o.all_words]
        object.__setattr__(idx, "_obj_key_words", [w.lower() for w in words])
    return idx._obj_key_words  # type: ignore[attr-defined]


#: Words that name a simulator model without naming a material ("the liquid", "the metal part").
CLASS_WORDS = {
    "liquid": "fluid",
    "fluid": "fluid",
    "liquids": "fluid",
    "metal": "metal",
    "metallic": "metal",
    "grains": "sand",
    "granular": "sand",
    "powder": "sand",
}


def _class_word(prompt: str, pm: np.ndarray, lookup_p: np.ndarray) -> np.ndarray:
    """A knowledge prior kept to the simulator model a class word of the prompt names; the phrase
    lookup's materials of that model where the knowledge has none."""
    from engine.materials import MATERIAL_ID

    words = set(re.findall(r"[a-z]+", prompt.lower()))
    hit = [CLASS_WORDS[w] for w in words if w in CLASS_WORDS]
    if not hit:
        return pm
    tags, _, _, _ = _table_arrays()
    mask = tags == MATERIAL_ID[hit[0]]
    q = np.where(mask, pm, 0.0)
    if q.sum() < 1e-3:
        q = np.where(mask, lookup_p, 0.0)
    return q / q.sum() if q.sum() > 0 else pm


def object_tail(g: str) -> str:
    """The object prompt from its first article on ("this is a knife with ..." -> "a knife with ...")."""
    return g.lower()


def _material_before_part(g: str, named: list[tuple[str, int]], part: str) -> int | None:
    """The material the object prompt puts right before one of the part prompt's words, if any."""
    from app.predictor.api import STOP_WORDS

    pw = {w for w in re.findall(r"[a-z0-9][a-z0-9'\-]*", part.lower()) if w not in STOP_WORDS}
    if not pw:
        return None
    low = " ".join(g.lower().split())
    for q, m in named:
        for hit in re.finditer(r"\b" + re.escape(q) + r"\b", low):
            nxt = re.findall(r"[a-z0-9][a-z0-9'\-]*", low[hit.end() :])[:2]
            if nxt and (nxt[0] in pw or (len(nxt) > 1 and nxt[1] in pw)):
                return m
    return None


def _content(text: str) -> str:
    t = " ".join(text.lower().split())
    return _ARTICLES.sub("", t).strip(" .,;:")


def object_sims(
    global_prompt: str | None, named: list[tuple[str, int]], idx: KnowledgeIndex, enc
) -> np.ndarray:
    """Similarity of the object prompt to every known category (n_objects,), 0 where no prompt.

    The best cosine between any phrase of the prompt and any name of the category; phrases made of
    the material words the prompt names are left out ("a hammer made of jelly" is matched as a
    hammer), and the whole prompt competes a little lower (WHOLE_PROMPT_PENALTY)."""
    from app.predictor.api import _phrase_embeddings, prompt_phrases

    n = len(idx.objects)
    if not global_prompt or not global_prompt.strip():
        return np.zeros(n, np.float32)
    ph = prompt_phrases(global_prompt)
    mat_words = {w for q, _ in named for w in q.split()}
    cand = [q for q in ph[1:] if not (set(q.split()) & (mat_words | FILLER))] if OBJECT_SUBPHRASES else []
    core = object_words(global_prompt, named)
    if core:
        cand.append(core)
    e = _phrase_embeddings(enc, [ph[0], *cand])
    s = e @ idx.obj_keys.T  # (1 + cand, keys)
    s[0] -= WHOLE_PROMPT_PENALTY
    best = s.max(0)
    return _group_max(best, idx.obj_of_key, n)


def part_sims(prompt: str, idx: KnowledgeIndex, enc) -> np.ndarray | None:
    """Similarity of a part prompt to every known (category, part) pair (n_pairs,); None when the
    prompt carries no part words (empty)."""
    from app.predictor.api import _phrase_embeddings, prompt_phrases, split_vague

    text = _content(split_vague(prompt)[0]) if prompt else ""
    if not text:
        return None
    ph = prompt_phrases(text)
    s = (_phrase_embeddings(enc, ph) @ idx.part_keys.T).max(0)
    return _group_max(s, idx.pair_of_key, len(idx.pair_obj))


def knowledge_prior(
    osim: np.ndarray,
    psim: np.ndarray | None,
    jsim: np.ndarray | None,
    idx: KnowledgeIndex,
    knobs: dict | None = None,
    live: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """(p over TABLE materials (n_materials,), pair weights (n_pairs,)): three experts mixed.

    - object: the TOP_K categories most similar to the object prompt, softmax(sim / obj_temp),
      each lending its parts by softmax(part sim / part_temp) inside the category (a similar
      object lends its best-matching part; an unrelated one cannot take over through a part name);
    - joint: softmax(sim / joint_temp) of "the <part> of a <object>" against every known pair;
    - group: softmax(part sim / part_temp) over the parts of the categories in the groups (tools,
      kitchenware, ...) of the three most similar objects ("the head" of a tool).
    Weights w_object, w_joint, w_group (``KNOBS``). ``live`` (n_objects,) bool leaves categories
    out (leave-one-out tuning)."""
    k = dict(KNOBS, **(knobs or {}))
    n_obj = len(idx.objects)
    live = np.ones(n_obj, bool) if live is None else live
    so = np.where(live, osim, -np.inf)
    top = np.argsort(-so)[: int(k["top_k"])]
    zo = np.full(n_obj, -np.inf)
    zo[top] = so[top] / k["obj_temp"]
    wo = np.exp(zo - zo.max())
    wo /= wo.sum()
    if psim is None:
        zp = (MAIN_PART_BONUS / k["part_temp"]) * idx.pair_first.astype(np.float64)
    else:
        zp = psim.astype(np.float64) / k["part_temp"]
    zp = np.where(live[idx.pair_obj], zp, -np.inf)
    ex = np.exp(zp - zp[np.isfinite(zp)].max())
    tot = np.bincount(idx.pair_obj, weights=ex, minlength=n_obj)
    w_obj = wo[idx.pair_obj] * ex / np.maximum(tot[idx.pair_obj], 1e-300)
    parts = [(k["w_object"], w_obj)]
    if psim is not None and k["w_group"] > 0:
        groups = {idx.objects[int(i)].group for i in top[:3]}
        ing = np.array([idx.objects[int(o)].group in groups for o in idx.pair_obj]) & live[idx.pair_obj]
        eg = np.where(ing, ex, 0.0)
        if eg.sum() > 0:
            parts.append((k["w_group"], eg / eg.sum()))
    if jsim is not None and k["w_joint"] > 0:
        zj = np.where(live[idx.pair_obj], jsim.astype(np.float64) / k["joint_temp"], -np.inf)
        ej = np.exp(zj - zj.max())
        parts.append((k["w_joint"], ej / ej.sum()))
    tw = sum(a for a, _ in parts)
    w = np.asarray(sum(a * v for a, v in parts) / tw)
    pr = idx.prior ** float(k["sharpen"])  # the usual material weighs more than the alternatives
    pr = pr / pr.sum(1, keepdims=True)
    return w @ pr, w


def probe_weight(osim_max: float, knobs: dict | None = None) -> float:
    """The learned part prior's share: larger for an object the knowledge does not hold."""
    k = dict(KNOBS, **(knobs or {}))
    return float(k["w_probe_known"] if osim_max >= PROBE_KNOWN_SIM else k["w_probe"])


def mix_probe(pm: np.ndarray, part: str, g: str | None, named, enc, w: float) -> np.ndarray:
    """The knowledge prior mixed with the learned part prior (``knowledge_probe``) of the part's
    and the object's words, ``w`` its share; unchanged when either is empty or ``w`` is 0."""
    from app.predictor.api import split_vague
    from app.predictor.knowledge_probe import probe_prior

    if w <= 0 or not part:
        return pm
    pp = probe_prior(enc, object_words(g, named), _content(split_vague(_without(part, g))[0]))
    return pm if pp is None else (1.0 - w) * pm + w * pp


@dataclass
class Grounded:
    """One part prompt's grounding: an expert for ``api.blend`` plus where it came from."""

    source: str  # "text", "knowledge" or "object material"
    vals: np.ndarray  # (3,) raw (log10 E, nu, log10 rho)
    probs: np.ndarray  # (6,) simulator-model probabilities
    conf: float  # the expert's weight in the blend
    p: np.ndarray  # (n_materials,) material probabilities
    matched: str = ""  # the best (category / part) pair, for the report


def _expert_from_p(p: np.ndarray, shifts: list[tuple[int, int]]) -> tuple[np.ndarray, np.ndarray]:
    """(vals, probs) of a material distribution: the most probable simulator model, values the
    p-weighted mean over that model's materials (so tag and values agree); vague words move each
    material inside its own range."""
    from app.predictor.api import VAGUE_SHIFT

    tags, vals, lo, hi = _table_arrays()
    probs = np.bincount(tags, weights=p, minlength=6).astype(np.float64)
    t = int(probs.argmax())
    q = np.where(tags == t, p, 0.0)
    q = q / max(q.sum(), 1e-12)
    mv = vals.copy()
    for qi, side in shifts:
        mv[:, qi] = 0.5 * (lo[:, qi] + hi[:, qi]) + side * VAGUE_SHIFT * (hi[:, qi] - lo[:, qi])
    return q @ mv, probs


def ground_prompts(
    part_prompts: list[str],
    global_prompt: str | None,
    enc=None,
    objects: tuple[ObjectKnow, ...] | None = None,
    temp: float | None = None,
    exclude: frozenset[str] = frozenset(),
    knobs: dict | None = None,
) -> list[Grounded]:
    """The grounding of each part prompt (see the module docstring). ``temp``: the text lookup's
    temperature for prompts that name a material (default ``api.BLEND_TEMP``). ``exclude``:
    category names left out of the lookup (leave-one-out tuning)."""
    from app.predictor.api import BLEND_TEMP, lookup_prompts, split_vague
    from app.predictor.encoders import default_text_encoder

    enc = enc or default_text_encoder()
    idx = knowledge_index(enc, objects)
    prompts = [str(p) for p in part_prompts]
    g = global_prompt if global_prompt and global_prompt.strip() else None
    msims, named = material_sims(prompts + ([g] if g else []), enc)
    g_named = named[-1] if g else []
    live = np.array([o.name not in exclude for o in idx.objects], bool)
    g_named = _not_in_object_name(g, g_named, idx, live, enc)
    osim = object_sims(g, g_named, idx, enc)
    if g is None:  # no object prompt: the part prompts say what the object is, if anything
        joined = "; ".join(p for p in prompts if p.strip())
        osim = object_sims(joined, [], idx, enc) if joined else osim
    lk = lookup_prompts(prompts, enc, temp=BLEND_TEMP if temp is None else temp)
    made_of = bool(g and MADE_OF.search(g.lower()))
    top_obj = np.argsort(-np.where(live, osim, -np.inf))[:3]

    out: list[Grounded | None] = []
    implicit: list[int] = []
    for j, p in enumerate(prompts):
        explicit = bool(msims[j].max() >= EXPLICIT_SIM)
        if explicit:
            # a part name that is also a material name ("the lead" of a pencil, "the cork")
            c = _content(split_vague(p)[0])
            known = top_obj[osim[top_obj] >= KNOWN_OBJECT_SIM]  # only for an object the knowledge holds
            if c and len(c.split()) == 1 and len(known):
                names = {
                    idx.objects[int(o)].parts[int(q)].name
                    for o, q in zip(idx.pair_obj, idx.pair_part, strict=True)
                    if o in known
                }
                if c in names:
                    explicit = False
        if explicit:
            out.append(Grounded("text", lk["vals"][j], lk["probs"][j], float(lk["conf"][j]), lk["p"][j]))
        else:
            out.append(None)
            implicit.append(j)
    if not implicit:
        return [o for o in out if o is not None]

    # the knowledge prior of every implicit part
    priors: dict[int, tuple[np.ndarray, str]] = {}
    for j in implicit:
        p = prompts[j]
        same_as_global = g is not None and p.strip() == g.strip()
        ps = None if same_as_global else part_sims(_without(p, g), idx, enc)
        js = None if same_as_global else joint_sims(p, g, g_named, idx, enc)
        pm, w = knowledge_prior(osim, ps, js, idx, knobs, live)
        if not same_as_global:
            w_pr = probe_weight(float(np.max(np.where(live, osim, -1.0))), knobs)
            pm = mix_probe(pm, p, g, g_named, enc, w_pr)
        pm = _class_word(p, pm, lk["p"][j])
        b = int(w.argmax())
        o = idx.objects[idx.pair_obj[b]]
        priors[j] = (pm, f"{o.name} / {o.parts[idx.pair_part[b]].name}")

    # materials the object prompt names: which parts they go to
    assign: dict[int, int] = {}
    clause = bool(g and _PART_CLAUSE.search(object_tail(g)))
    if g and g_named and clause:
        # the object prompt names the parts' materials itself: "a pencil with ... an aluminum collar"
        for j in implicit:
            m = _material_before_part(g, g_named, prompts[j])
            if m is not None:
                assign[j] = m
    elif g_named:
        mats = list(dict.fromkeys(m for _, m in g_named))
        tags, _, _, _ = _table_arrays()
        compat = {}
        for j in implicit:
            pm = priors[j][0]
            tp = np.bincount(tags, weights=pm, minlength=6)
            ok = [m for m in mats if pm[m] >= COMPAT_P or (tp[tags[m]] >= COMPAT_TAG and pm[m] >= 0.02)]
            if ok:
                compat[j] = max(ok, key=lambda m: (pm[m], tp[tags[m]]))
        if made_of:
            for j in implicit:
                assign[j] = mats[0]
        elif compat:
            assign.update(compat)
        else:  # plausible for no part: the object itself is made of it
            for j in implicit:
                assign[j] = mats[0]

    for j in implicit:
        shifts = split_vague(prompts[j])[1] if prompts[j] else []
        if j in assign:
            p1 = np.zeros(len(TABLE))
            p1[assign[j]] = 1.0
            vals, probs = _expert_from_p(p1, shifts)
            out[j] = Grounded("object material", vals, probs, 1.0, p1, TABLE[assign[j]].name)
        elif not _content(prompts[j]) and not (g is not None and prompts[j].strip() == g.strip()):
            # no part words at all: nothing tells the parts apart, the network decides (as before)
            out[j] = Grounded("network", lk["vals"][j], lk["probs"][j], float(lk["conf"][j]), lk["p"][j])
        else:
            pm, matched = priors[j]
            vals, probs = _expert_from_p(pm, shifts)
            out[j] = Grounded("knowledge", vals, probs, 1.0, pm, matched)
    return [o for o in out if o is not None]


def as_lookup(gr: list[Grounded]) -> dict:
    """Stack groundings into the ``lookup_prompts`` dict that ``api.blend`` takes."""
    return {
        "vals": np.stack([g.vals for g in gr]),
        "probs": np.stack([g.probs for g in gr]),
        "conf": np.array([g.conf for g in gr]),
        "p": np.stack([g.p for g in gr]),
    }


def summary(gr: list[Grounded], prompts: list[str], n_alt: int = 2) -> list[dict]:
    """Per part prompt: the predicted material, its probability and the next alternatives."""
    from engine.materials import MATERIALS

    rows = []
    for g, pr in zip(gr, prompts, strict=True):
        order = np.argsort(-g.p)
        top = int(order[0])
        rows.append(
            {
                "prompt": pr,
                "source": g.source,
                "material": TABLE[top].name,
                "model": MATERIALS[int(np.argmax(g.probs))],
                "probability": float(g.p[top]),
                "model_probability": float(np.max(g.probs)),
                "alternatives": [(TABLE[int(i)].name, float(g.p[int(i)])) for i in order[1 : 1 + n_alt]],
                "matched": g.matched,
            }
        )
    return rows


#: A part whose simulator-model probability is below this is shown as low confidence (viewer's
#: Parts tab): the sign to write the material into its prompt.
LOW_CONFIDENCE = 0.6


def prompt_arrays(rows: list[dict], n_alt: int = 2) -> dict[str, np.ndarray]:
    """``predict_object``'s per-prompt rows (``parts``) as arrays aligned with its prompts, for
    ``fields.npz``: prompt_material (K,) TABLE name, prompt_probability (K,), prompt_model (K,)
    simulator material, prompt_model_probability (K,), prompt_alternatives (K, n_alt) names,
    prompt_alternative_probability (K, n_alt), prompt_source (K,)."""
    k = len(rows)
    alt = np.full((k, n_alt), "", dtype=object)
    altp = np.zeros((k, n_alt), np.float32)
    for i, r in enumerate(rows):
        for j, (name, p) in enumerate(list(r.get("alternatives") or [])[:n_alt]):
            alt[i, j] = str(name)
            altp[i, j] = float(p)
    return {
        "prompt_material": np.array([str(r.get("material", "")) for r in rows], dtype=str),
        "prompt_probability": np.array([float(r.get("probability", 0.0)) for r in rows], np.float32),
        "prompt_model": np.array([str(r.get("model", "")) for r in rows], dtype=str),
        "prompt_model_probability": np.array(
            [float(r.get("model_probability", 0.0)) for r in rows], np.float32
        ),
        "prompt_alternatives": alt.astype(str).reshape(k, n_alt),
        "prompt_alternative_probability": altp,
        "prompt_source": np.array([str(r.get("source", "")) for r in rows], dtype=str),
    }


def describe(row: dict) -> str:
    """One line for a person: "steel 0.62 (metal 0.80); next: cast iron 0.20, wood 0.05"."""
    alts = ", ".join(f"{n} {p:.2f}" for n, p in list(row.get("alternatives") or []))
    s = (
        f"{row.get('material', '?')} {float(row.get('probability', 0.0)):.2f} "
        f"({row.get('model', '?')} {float(row.get('model_probability', 0.0)):.2f})"
    )
    return s + (f"; next: {alts}" if alts else "")
