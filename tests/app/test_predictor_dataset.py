"""Dataset and material table: determinism, label ranges, splits (fast, no torch)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from app.predictor import dataset as D
from app.predictor.materials_table import BY_NAME, TABLE
from engine.materials import MATERIAL_ID, MATERIALS

SMALL = {"train": 60, "val": 10, "test": 20, "heldout_phrase": 20, "heldout_cat": 20}


@pytest.fixture(scope="module")
def small():
    return D.generate(seed=3, sizes=SMALL, n_points=256)


def test_table_size_and_tags():
    assert len(TABLE) >= 40
    assert {m.tag for m in TABLE} == set(MATERIALS)
    expect = {
        "steel": "metal",
        "stainless steel": "metal",
        "oak": "rigid",
        "glass": "rigid",
        "ice": "rigid",
        "abs plastic": "rigid",
        "rubber": "elastic",
        "gelatin": "elastic",
        "cork": "elastic",
        "clay": "plastic",
        "wax": "plastic",
        "dough": "plastic",
        "sand": "sand",
        "snow": "sand",
        "honey": "fluid",
        "water": "fluid",
    }
    for name, tag in expect.items():
        assert BY_NAME[name].tag == tag, name
    names = {n for m in TABLE for n in m.all_names}
    assert {"jelly", "stainless steel", "oak", "honey", "wet sand"} <= names


def test_table_matches_handbook_figures():
    # REFERENCES.md: steel 200 GPa / 0.29 / 7850, aluminium 69 GPa / 0.33 / 2700, glass 70 GPa / 0.22 / 2500
    for name, (E, nu, rho) in {
        "steel": (200e9, 0.29, 7850),
        "aluminium": (69e9, 0.33, 2700),
        "glass": (70e9, 0.22, 2500),
        "copper": (117e9, 0.34, 8960),
        "honey": (None, None, 1420),
        "olive oil": (None, None, 910),
    }.items():
        m = BY_NAME[name]
        if E is not None:
            assert m.E[0] <= E <= m.E[1] and m.nu[0] <= nu <= m.nu[1], name
        assert m.rho[0] <= rho <= m.rho[1], name


def test_deterministic_by_seed(small):
    again = D.generate(seed=3, sizes=SMALL, n_points=256)
    for k in ("points", "part", "values", "tag", "prompt_idx", "category", "counterfactual"):
        np.testing.assert_array_equal(getattr(small, k), getattr(again, k))
    assert small.strings == again.strings
    other = D.generate(seed=4, sizes=SMALL, n_points=256)
    assert not np.array_equal(other.points, small.points)


def test_labels_inside_material_ranges(small):
    S = len(small)
    for i in range(S):
        for j in range(small.n_parts[i]):
            m = TABLE[small.table_idx[i, j]]
            le, nu, lr = small.values[i, j]
            assert small.tag[i, j] == MATERIAL_ID[m.tag]
            assert math.log10(m.E[0]) - 1e-4 <= le <= math.log10(m.E[1]) + 1e-4
            assert m.nu[0] - 1e-5 <= nu <= m.nu[1] + 1e-5
            assert math.log10(m.rho[0]) - 1e-4 <= lr <= math.log10(m.rho[1]) + 1e-4


def test_points_parts_and_splits(small):
    assert len(D.CATEGORIES) >= 24 + len(D.HELDOUT_CATEGORIES)
    held = {D.CATEGORY_INDEX[c] for c in D.HELDOUT_CATEGORIES}
    for split in D.SPLITS:
        cats = set(small.category[small.indices(split)].tolist())
        assert (cats <= held) if split == "heldout_cat" else not (cats & held)
    assert np.abs(small.points.astype(np.float32)).max() <= 1.0 + 1e-3
    for i in range(len(small)):
        assert set(np.unique(small.part[i])) == set(range(small.n_parts[i]))  # every part has points


def test_counterfactual_rate_and_vague_words():
    ds = D.generate(seed=0, sizes={"train": 400}, n_points=64)
    assert abs(ds.counterfactual.mean() - D.COUNTERFACTUAL_RATE) < 0.01
    # "soft" moves E to the low end of the range, "stiff" to the high end
    lo, hi = [], []
    for i in range(len(ds)):
        for j in range(ds.n_parts[i]):
            text = ds.strings[ds.prompt_idx[i, j]]
            m = TABLE[ds.table_idx[i, j]]
            f = (ds.values[i, j, 0] - math.log10(m.E[0])) / max(1e-9, math.log10(m.E[1] / m.E[0]))
            if any("soft" in n or "stiff" in n for n in m.all_names):
                continue  # "soft silicone" is a material name, not a vague word
            if " soft " in f" {text} ":
                lo.append(f)
            if " stiff " in f" {text} ":
                hi.append(f)
    assert lo and hi and max(lo) <= 0.25 + 1e-6 and min(hi) >= 0.75 - 1e-6


def test_heldout_templates_disjoint():
    assert not set(D.PART_TEMPLATES_TRAIN) & set(D.PART_TEMPLATES_HELDOUT)
    assert not set(D.GLOBAL_TEMPLATES_TRAIN) & set(D.GLOBAL_TEMPLATES_HELDOUT)
