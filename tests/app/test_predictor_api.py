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
