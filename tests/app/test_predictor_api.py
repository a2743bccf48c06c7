"""predict_object on the shipped checkpoint (skipped when it is absent)."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from app.predictor import DEFAULT_CHECKPOINT
from app.predictor import dataset as D
from engine.materials import MATERIAL_ID

needs_ckpt = pytest.mark.skipif(not DEFAULT_CHECKPOINT.exists(), reason="no shipped predictor checkpoint")


def _object(category: str, n: int = 2000, seed: int = 0):
    cat = D.CATEGORIES[D.CATEGORY_INDEX[category]]
    rng = np.random.default_rng(seed)
    tris = cat.build(rng)
    pts, lab = D._sample_points([np.concatenate(tris[p.name]) for p in cat.parts], n, rng)
    return pts * 2.0 + np.array([0.3, -0.1, 0.5], np.float32), lab.astype(np.int32)  # any frame and scale


def _majority(res, mask):
    return int(np.bincount(res["material"][mask].astype(np.int64), minlength=6).argmax())


def test_package_import_is_light():
    code = (
        "import sys, app.predictor, app.predictor.cli, app.predictor.materials_table, app.predictor.dataset; "
        "print('torch' in sys.modules)"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, timeout=120, check=False
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


@needs_ckpt
def test_knife_parts_follow_their_prompts():
    from app.predictor.api import predict_object

    pts, lab = _object("knife")
    res = predict_object(pts, lab, ["a stainless steel blade", "an oak handle"], "a kitchen knife")
    assert res["material"].shape == (len(pts),) and res["material"].dtype == np.int8
    for k in ("E", "nu", "rho"):
        assert res[k].shape == (len(pts),) and res[k].dtype == np.float32 and np.isfinite(res[k]).all()
    assert res["assignment"].shape == (len(pts), 2)
    np.testing.assert_allclose(res["assignment"].sum(1), 1.0, atol=1e-4)
    assert _majority(res, lab == 0) == MATERIAL_ID["metal"]
    assert _majority(res, lab == 1) == MATERIAL_ID["rigid"]
    blade_E = np.median(res["E"][lab == 0])
    assert 5e10 < blade_E < 5e11  # steel ~200 GPa
    assert 5000 < np.median(res["rho"][lab == 0]) < 10000
    # swapping the prompts swaps the materials: the text decides, not the geometry
    sw = predict_object(pts, lab, ["an oak blade", "a stainless steel handle"], "a knife")
    assert _majority(sw, lab == 0) == MATERIAL_ID["rigid"] and _majority(sw, lab == 1) == MATERIAL_ID["metal"]


@needs_ckpt
@pytest.mark.parametrize(
    "category,prompt,material",
    [
        ("ball", "honey", "fluid"),
        ("block", "wet sand", "sand"),
        ("duck", "a soft rubber duck", "elastic"),
        ("block", "a lump of modeling clay", "plastic"),
        ("block", "a stainless steel block", "metal"),
        ("block", "a glass brick", "rigid"),
    ],
)
def test_single_prompt_objects(category, prompt, material):
    from app.predictor.api import predict_object

    pts, lab = _object(category, 800)
    res = predict_object(pts, np.full(len(pts), -1, np.int32), [], prompt)
    assert _majority(res, np.ones(len(pts), bool)) == MATERIAL_ID[material]
    assert res["assignment"].shape == (len(pts), 1)


@needs_ckpt
def test_unknown_regions_and_many_points():
    from app.predictor.api import predict_object

    pts, lab = _object("hammer", 10000)
    res = predict_object(
        pts, np.full(len(pts), -1, np.int32), ["a steel head", "a wooden handle"], "a hammer"
    )
    assert res["E"].shape == (10000,)
    np.testing.assert_allclose(res["assignment"].sum(1), 1.0, atol=1e-4)
    assert np.isfinite(res["rho"]).all() and (res["rho"] > 0).all()
    assert (res["nu"] < 0.5).all()


@needs_ckpt
@pytest.mark.benchmark
def test_inference_time_10k_points():
    from app.predictor.api import predict_object

    pts, lab = _object("chair", 10000)
    prompts = ["an oak seat", "a leather back", "steel legs"]
    predict_object(pts, lab, prompts, "a chair")  # warm: model and text cached
    t = time.perf_counter()
    predict_object(pts, lab, prompts, "a chair")
    assert time.perf_counter() - t < 2.0


# ---------------------------------------------------------------- model + text-lookup blend
def test_blend_limits_and_product_of_experts():
    from app.predictor.api import blend
    from app.predictor.model import Normalizer

    norm = Normalizer()
    rng = np.random.default_rng(0)
    N, K = 50, 2
    logits = rng.normal(size=(N, 6))
    val = np.stack([rng.uniform(4, 11, N), rng.uniform(0.2, 0.45, N), rng.uniform(2, 4, N)], 1)
    A = np.zeros((N, K))
    A[:25, 0] = 1.0
    A[25:, 1] = 1.0
    probs = np.zeros((K, 6))
    probs[0, 1] = 1.0  # prompt 0: the lookup is sure of class 1
    probs[1, 4] = 1.0
    lk = {"vals": np.array([[11.3, 0.3, 3.9], [6.0, 0.45, 3.0]]), "probs": probs, "conf": np.ones(K)}
    tag0, v0 = blend(logits, val, A, lk, norm, alpha=0.0)  # alpha 0: the model alone
    np.testing.assert_array_equal(tag0, logits.argmax(-1))
    np.testing.assert_allclose(v0, val, atol=1e-9)
    tag1, v1 = blend(logits, val, A, lk, norm, alpha=1.0)  # full confidence, alpha 1: the lookup
    assert (tag1[:25] == 1).all() and (tag1[25:] == 4).all()
    np.testing.assert_allclose(v1[:25], np.broadcast_to(lk["vals"][0], (25, 3)), atol=1e-9)
    # half weight lies in between (in the normalized space, i.e. linearly in log10 E)
    _, vh = blend(logits, val, A, lk, norm, alpha=0.5)
    np.testing.assert_allclose(vh[:25], 0.5 * (val[:25] + lk["vals"][0]), atol=1e-9)
    # zero confidence leaves the model untouched whatever alpha
    lk0 = dict(lk, conf=np.zeros(K))
    tagz, vz = blend(logits, val, A, lk0, norm, alpha=1.0)
    np.testing.assert_array_equal(tagz, logits.argmax(-1))
    np.testing.assert_allclose(vz, val, atol=1e-9)


def test_lookup_experts_confidence_and_temperature():
    from app.predictor.api import lookup_experts
    from app.predictor.encoders import default_text_encoder

    enc = default_text_encoder()
    emb = enc.encode(["stainless steel", "honey", "a thing"])
    sharp = lookup_experts(emb, enc, temp=0.01)
    soft = lookup_experts(emb, enc, temp=0.2)
    for lk in (sharp, soft):
        np.testing.assert_allclose(lk["probs"].sum(1), 1.0, atol=1e-5)
        assert ((lk["conf"] > 0) & (lk["conf"] <= 1)).all()
    assert (sharp["conf"] >= soft["conf"]).all()
    assert (
        sharp["probs"][0].argmax() == MATERIAL_ID["metal"]
        and sharp["probs"][1].argmax() == MATERIAL_ID["fluid"]
    )
    assert 11.0 < sharp["vals"][0, 0] < 11.6 and 3.85 < sharp["vals"][0, 2] < 3.95  # ~2e11 Pa, ~7900 kg/m3


@needs_ckpt
def test_predict_modes_and_realistic_prompts():
    from app.predictor.api import DEFAULT_MODE, predict_object

    pts = np.random.default_rng(1).random((1500, 3)).astype(np.float32)
    one = np.zeros(len(pts), np.int32)
    with pytest.raises(ValueError):
        predict_object(pts, one, ["honey"], mode="lookup")
    m = predict_object(pts, one, ["a wobbly gelatin jelly"], "a dessert", mode="model")
    b = predict_object(pts, one, ["a wobbly gelatin jelly"], "a dessert", mode="blend")
    d = predict_object(pts, one, ["a wobbly gelatin jelly"], "a dessert")
    assert not np.allclose(m["E"], b["E"])  # the two modes really differ
    np.testing.assert_array_equal(d["E"], (b if DEFAULT_MODE == "blend" else m)["E"])
    assert _majority(b, one >= 0) == MATERIAL_ID["elastic"] and 1e3 < np.median(b["E"]) < 1e5
    knife = predict_object(pts, one, ["a stainless steel kitchen knife"], "a kitchen knife", mode="blend")
    assert _majority(knife, one >= 0) == MATERIAL_ID["metal"]
    assert 1e11 < np.median(knife["E"]) < 4e11 and 6500 < np.median(knife["rho"]) < 9000
    oak = predict_object(pts, one, ["an oak handle"], "a tool", mode="blend")
    assert _majority(oak, one >= 0) == MATERIAL_ID["rigid"] and 500 < np.median(oak["rho"]) < 1000


# ---------------------------------------------------------------- vague words, phrases, user prompts
@pytest.mark.parametrize(
    "prompt, stripped, shifts",
    [
        ("a soft rubber duck", "a rubber duck", [(0, -1)]),
        ("a heavy oak block", "a oak block", [(2, 1)]),
        ("a very flexible, light foam", "a foam", [(0, -1), (2, -1)]),
        ("soft silicone", "soft silicone", []),  # a material's own name, not a shift
        ("hard rubber", "hard rubber", []),
        ("honey", "honey", []),
    ],
)
def test_split_vague(prompt, stripped, shifts):
    from app.predictor.api import split_vague

    assert split_vague(prompt) == (stripped, shifts)


def test_prompt_phrases_skip_stop_words():
    from app.predictor.api import prompt_phrases

    ph = prompt_phrases("a lump of lead")
    assert ph[0] == "a lump of lead" and "lead" in ph and "lump of lead" in ph
    assert not any(q.split()[0] in ("a", "of") or q.split()[-1] in ("a", "of") for q in ph[1:])


def test_lookup_prompts_longer_phrase_and_vague_shift():
    from app.predictor.api import lookup_prompts
    from app.predictor.materials_table import TABLE

    names = [m.name for m in TABLE]
    lk = lookup_prompts(
        ["a stainless steel kitchen knife", "maple syrup", "a rubber duck", "a soft rubber duck"], temp=0.02
    )
    best = [names[int(i)] for i in lk["p"].argmax(1)]
    assert best == ["stainless steel", "syrup", "rubber", "rubber"]
    assert lk["conf"][0] > 0.8 and lk["conf"][1] > 0.8
    rubber = TABLE[names.index("rubber")]
    lo, hi = np.log10(rubber.E)
    # "soft" moves log E to 1/8 of the range, the density stays typical
    assert abs(lk["vals"][3, 0] - (lo + 0.125 * (hi - lo))) < 0.05
    assert abs(lk["vals"][3, 2] - lk["vals"][2, 2]) < 1e-6


@needs_ckpt
def test_user_prompts_blend_inside_handbook_ranges():
    from app.predictor.user_prompts import score_user_prompts

    r = score_user_prompts(modes=("blend",), n_points=600)
    s = r["summary"]["blend"]
    bad = [
        (x["part"], x["blend"]) for x in r["rows"] if not (x["blend"]["tag_ok"] and x["blend"]["in_range"])
    ]
    # the shipped checkpoint at the validation-tuned temperature: acc 1.000, in range 0.828,
    # log E 0.026, log rho 0.007 (narrow ranges such as mercury's 13500-13550 count as misses)
    assert s["acc"] >= 0.95 and s["in_range"] >= 0.75, bad
    assert s["logE"] < 0.1 and s["logrho"] < 0.03
