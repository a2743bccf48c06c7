"""The learned part prior (app/predictor/knowledge_probe.py) and the added knowledge
(app/predictor/objects_more.py): no held-out words in what it learns from, the shipped weights
match the knowledge, the fit learns, the gate between known and unknown objects."""

from __future__ import annotations

import os

import numpy as np
import pytest

os.environ.setdefault("HF_HUB_OFFLINE", "1")


def test_training_rows_hold_no_heldout_category_or_part_name():
    from app.predictor.knowledge_probe import training_pairs
    from app.predictor.objects import OBJECTS, lookup_objects, objects_in

    pairs, y, cats = training_pairs(lookup_objects())
    assert len(pairs) == len(cats) == y.shape[0] > 1000
    np.testing.assert_allclose(y.sum(1), 1.0)
    held = {o.name for o in objects_in("heldout")}
    assert not held & set(cats)
    by_name = {o.name: o for o in OBJECTS}
    for (ow, pw), c in zip(pairs, cats, strict=True):
        o = by_name[c]
        assert ow in o.all_words
        # a part's held-out name never appears as that part's training word
        part_of_row = [p for p in o.parts if pw in (*p.lookup_words, *p.descriptions)]
        assert part_of_row, (c, pw)
        for p in part_of_row:
            assert pw not in p.heldout_words or pw in p.lookup_words, (c, pw)


def test_added_knowledge_keeps_the_original_heldout_and_every_family_looked_up():
    from app.predictor import objects_more
    from app.predictor.objects import FAMILIES, OBJECTS, split_of

    names = {o.name for o in OBJECTS}
    assert len(OBJECTS) >= 300
    for fam in objects_more.FAMILIES:
        assert set(fam) <= names
    for fam in FAMILIES:
        assert any(split_of(n) != "heldout" for n in fam), fam
    # categories of the first table that the issue names stay held out
    for n in ("claw hammer", "soda can", "copper pipe", "fishing sinker", "thermometer", "spatula"):
        assert split_of(n) == "heldout"


def test_fit_learns_a_linear_rule():
    from app.predictor.knowledge_probe import fit

    rng = np.random.default_rng(0)
    x = rng.normal(size=(400, 16)).astype(np.float32)
    true_w = rng.normal(size=(16, 4))
    lab = np.argmax(x @ true_w, 1)
    y = np.eye(4)[lab]
    w, b = fit(x[:300], y[:300], weight_decay=1e-4)
    acc = float((np.argmax(x[300:] @ w + b, 1) == lab[300:]).mean())
    assert acc > 0.85


def test_probe_weight_gate():
    from app.predictor.grounding import KNOBS, PROBE_KNOWN_SIM, probe_weight

    assert probe_weight(PROBE_KNOWN_SIM + 0.01) == KNOBS["w_probe_known"]
    assert probe_weight(PROBE_KNOWN_SIM - 0.2) == KNOBS["w_probe"]
    assert KNOBS["w_probe"] > KNOBS["w_probe_known"]
    assert probe_weight(0.1, {"w_probe": 0.0}) == 0.0


def test_shipped_weights_match_the_knowledge_and_predict():
    """If this fails after an edit of objects.py / objects_more.py: python -m app.predictor.knowledge_probe"""
    from app.predictor.encoders import default_text_encoder
    from app.predictor.knowledge_probe import SHIPPED, _load, probe_prior
    from app.predictor.materials_table import TABLE

    enc = default_text_encoder()
    wb = _load(SHIPPED, enc)
    assert wb is not None, "assets/predictor/knowledge_probe.npz is stale or missing"
    w, b = wb
    assert w.shape == (2 * 384, len(TABLE)) and b.shape == (len(TABLE),)
    p = probe_prior(enc, "frying pan", "handle")
    assert p is not None and p.shape == (len(TABLE),) and p.sum() == pytest.approx(1.0)
    assert probe_prior(enc, "", "handle") is None
    # what the probe learned carries to a part it reads from the words alone
    tags = np.array([m.tag for m in TABLE])
    q = probe_prior(enc, "stuffed toy", "stuffing")
    assert q is not None
    by_tag = {t: float(q[tags == t].sum()) for t in set(tags)}
    assert max(by_tag, key=by_tag.get) == "elastic"


def test_prompt_arrays_and_the_fields_tab_table():
    from app.predictor.grounding import describe, prompt_arrays
    from app.viewer.colors import summary_markdown

    rows = [
        {
            "prompt": "the head",
            "source": "knowledge",
            "material": "steel",
            "model": "metal",
            "probability": 0.5,
            "model_probability": 0.55,
            "alternatives": [("cast iron", 0.2), ("wood", 0.1)],
        },
        {},  # a prompt the predictor gave no row for
    ]
    a = prompt_arrays(rows)
    assert a["prompt_material"].tolist() == ["steel", ""]
    assert a["prompt_alternatives"].shape == (2, 2) and a["prompt_alternatives"][0, 1] == "wood"
    np.testing.assert_allclose(a["prompt_alternative_probability"][0], [0.2, 0.1])
    assert a["prompt_model_probability"][1] == 0.0
    assert describe(rows[0]) == "steel 0.50 (metal 0.55); next: cast iron 0.20, wood 0.10"
    summ = [{"part": "hammer/head", "particles": 10, "material": "metal", "E": 2e11, "nu": 0.3, "rho": 7800}]
    md = summary_markdown(summ, {"hammer/head": rows[0]})
    assert "predicted (p); next" in md and "cast iron 0.20" in md
    assert "predicted" not in summary_markdown(summ)


def test_predict_writes_per_prompt_confidence(tmp_path):
    from pathlib import Path

    from app.pipeline import predict

    scene = Path(__file__).resolve().parents[2] / "assets" / "scenes" / "default.yaml"
    out = tmp_path / "fields.npz"
    predict(scene, out)
    z = np.load(out)
    k = len(z["prompts"])
    assert k >= 2
    assert z["prompt_material"].shape == (k,) and z["prompt_alternatives"].shape == (k, 2)
    p = z["prompt_probability"]
    assert np.all((p > 0) & (p <= 1))
    # the usual material is more probable than its alternatives
    assert np.all(z["prompt_alternative_probability"][:, 0] <= p + 1e-6)
    assert set(z["prompt_source"].tolist()) <= {"text", "knowledge", "object material", "network", "model"}
