"""The speed benchmark's predictor section: a fresh process to the first prediction, then per 10k
points."""

from __future__ import annotations

from app.bench.speed import predictor_section, table


def test_predictor_section_numpy_backend_without_torch():
    r = predictor_section(timeout=240, backends=("numpy",))
    d = r["backends"]["numpy"]
    assert "error" not in d, d
    assert d["torch_imported"] is False  # the numpy network and cached embeddings: no torch
    assert 0 < d["import_s"] < d["first_prediction_s"] <= d["ready_s"] < d["process_wall_s"]
    assert d["per_10k_s"] > 0 and len(d["per_10k_runs_s"]) == 3
    assert r["backend"] == "numpy" and r["ready_s"] == d["ready_s"] and r["points"] == 10_000
    rep = {"rows": [], "ratio_at_particles": 0, "ratio_vs_reference": 0.0, "predictor": r}
    assert "predictor (numpy), fresh process: first prediction" in table(rep)
