"""A learned part prior: what a part is made of, read off the MiniLM embeddings of its words.

The nearest-neighbour experts of ``grounding.knowledge_prior`` only know what the knowledge says
about objects whose names MiniLM finds close. This expert is a linear softmax over the materials
of ``materials_table.TABLE`` on two embeddings concatenated: the part's words and "the <part> of
a <object>" (``grounding.joint_phrase``); the object's words alone are left out (with them the
fit leans on the categories' names rather than on what their parts are made of: 5-fold Mat.Acc
0.63 with them, 0.645 without). It is trained on the knowledge of ``objects.lookup_objects()``
(train and test categories, the lookup part names only: held-out categories and held-out part
names never enter it), with the part's material weights as soft targets, so directions of the
embedding space that go with metal, wood or foam generalise to objects and part names the table
does not hold.

The weights ship as ``assets/predictor/knowledge_probe.npz`` (float16, about 100 kB) under the
knowledge digest and the encoder's name; when either differs (the knowledge was edited) they are
trained again (about a minute on one CPU core) and kept in the project's cache folder.
``python -m app.predictor.knowledge_probe`` rewrites the shipped file. The weight decay
(``WEIGHT_DECAY``), the features and the expert's share for an object the knowledge does not
hold (``grounding.KNOBS["w_probe"]``) were chosen by 5-fold cross-validation over the train
categories (``eval_knowledge.cv_probe``); for one it holds the share is 0 (chosen on the train
categories' own prompts).
"""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np

from app.predictor.objects import ObjectKnow, knowledge_digest, lookup_objects

SHIPPED = Path(__file__).resolve().parents[2] / "assets" / "predictor" / "knowledge_probe.npz"
WEIGHT_DECAY = 1e-4
MAX_ITER = 300
_LOCK = threading.Lock()
_PROBES: dict[tuple[int, str], tuple[np.ndarray, np.ndarray]] = {}


def _prior(p) -> np.ndarray:
    from app.predictor.materials_table import BY_NAME, MATERIAL_INDEX, TABLE

    pr = np.zeros(len(TABLE))
    for name, w in p.materials:
        pr[MATERIAL_INDEX[BY_NAME[name].name]] += w
    return pr / pr.sum()


def training_pairs(objects: tuple[ObjectKnow, ...]) -> tuple[list[tuple[str, str]], np.ndarray, list[str]]:
    """((object words, part words) per row, soft targets (rows, n_materials), category per row):
    up to five names of each category times up to five lookup names of each part and up to three
    of its descriptions."""
    rows: list[tuple[str, str]] = []
    ys: list[np.ndarray] = []
    cats: list[str] = []
    for o in objects:
        for p in o.parts:
            y = _prior(p)
            for ow in o.all_words[:5]:
                for pw in (*p.lookup_words[:5], *p.descriptions[:3]):
                    rows.append((ow, pw))
                    ys.append(y)
                    cats.append(o.name)
    return rows, np.stack(ys), cats


def features(enc, pairs: list[tuple[str, str]]) -> np.ndarray:
    """(rows, 2 D) float32: [part words, "the <part> of a <object>"] embeddings."""
    from app.predictor.api import _phrase_embeddings
    from app.predictor.grounding import joint_phrase

    if not pairs:
        return np.zeros((0, 0), np.float32)
    strings = [s for oc, pc in pairs for s in (pc, joint_phrase(pc, oc))]
    e = _phrase_embeddings(enc, strings)
    return e.reshape(len(pairs), -1).astype(np.float32)


def fit(x: np.ndarray, y: np.ndarray, weight_decay: float = WEIGHT_DECAY) -> tuple[np.ndarray, np.ndarray]:
    """Softmax regression with soft targets and an L2 penalty (L-BFGS, deterministic)."""
    import torch

    xt = torch.tensor(x, dtype=torch.float32)
    yt = torch.tensor(y, dtype=torch.float32)
    w = torch.zeros(x.shape[1], y.shape[1], requires_grad=True)
    b = torch.zeros(y.shape[1], requires_grad=True)
    opt = torch.optim.LBFGS([w, b], max_iter=MAX_ITER, line_search_fn="strong_wolfe")

    def closure():
        opt.zero_grad()
        loss = -(yt * torch.log_softmax(xt @ w + b, 1)).sum(1).mean() + weight_decay * (w**2).sum()
        loss.backward()
        return loss

    opt.step(closure)
    return w.detach().numpy().astype(np.float32), b.detach().numpy().astype(np.float32)


def train(enc, objects: tuple[ObjectKnow, ...] | None = None, weight_decay: float = WEIGHT_DECAY):
    """(W, b) trained on ``objects`` (default: the lookup categories)."""
    objs = lookup_objects() if objects is None else objects
    pairs, y, _ = training_pairs(objs)
    return fit(features(enc, pairs), y, weight_decay)


def _save(path: Path, w: np.ndarray, b: np.ndarray, enc) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + f".{os.getpid()}.tmp.npz")
    np.savez(
        tmp,
        W=w.astype(np.float16),
        b=b.astype(np.float32),
        digest=np.array(knowledge_digest()),
        encoder=np.array(getattr(enc, "name", "enc")),
        weight_decay=np.array(WEIGHT_DECAY),
    )
    os.replace(tmp, path)


def _load(path: Path, enc) -> tuple[np.ndarray, np.ndarray] | None:
    try:
        z = np.load(path, allow_pickle=False)
        if str(z["digest"]) != knowledge_digest() or str(z["encoder"]) != getattr(enc, "name", "enc"):
            return None
        return z["W"].astype(np.float32), z["b"].astype(np.float32)
    except (OSError, ValueError, KeyError):
        return None


def probe(enc) -> tuple[np.ndarray, np.ndarray]:
    """The weights for the current knowledge and encoder: shipped, cached, or trained now."""
    from app.predictor.dataset import cache_dir

    key = (id(enc), knowledge_digest())
    with _LOCK:
        if key in _PROBES:
            return _PROBES[key]
    cached = cache_dir() / f"knowledge_probe_{knowledge_digest()}_{getattr(enc, 'name', 'enc')}.npz"
    wb = _load(SHIPPED, enc) or _load(cached, enc)
    if wb is None:
        wb = train(enc)
        _save(cached, wb[0], wb[1], enc)
    with _LOCK:
        _PROBES[key] = wb
    return wb


def probe_prior(enc, object_words: str, part_words: str) -> np.ndarray | None:
    """p over TABLE materials (n_materials,) for one (object words, part words) pair; None when
    either is empty."""
    if not object_words or not part_words:
        return None
    w, b = probe(enc)
    z = features(enc, [(object_words, part_words)])[0] @ w + b
    z = np.exp(z - z.max())
    return (z / z.sum()).astype(np.float64)


def main() -> int:
    """Train on the lookup categories and write the shipped weights."""
    from app.predictor.encoders import default_text_encoder

    enc = default_text_encoder()
    w, b = train(enc)
    _save(SHIPPED, w, b, enc)
    print(f"wrote {SHIPPED} ({SHIPPED.stat().st_size / 1e3:.0f} kB, digest {knowledge_digest()})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
