"""Benchmarks: quick mode of each command writes its JSON + PNG with the documented rows, and
the measured figures make physical sense (the bound's price on the bar is the predicted one,
our solver and the reference kernel move the particles alike, every stability case is finite)."""

import argparse
import json
import math

import numpy as np
import pytest

from app.bench import add_bench_args, run_bench
from app.bench.accuracy import BAR_C, _crossing_period, bound_price
from app.bench.stability import cases

PNG = b"\x89PNG\r\n\x1a\n"


def _run(tmp_path, which, capsys):
    args = add_bench_args(argparse.ArgumentParser()).parse_args([which, "--out", str(tmp_path), "--quick"])
    rc = run_bench(args)
    out = capsys.readouterr().out
    report = json.loads((tmp_path / f"{which}.json").read_text())
    assert (tmp_path / f"{which}.png").read_bytes()[:8] == PNG
    return rc, report, out


def test_accuracy_quick(tmp_path, capsys):
    rc, rep, out = _run(tmp_path, "accuracy", capsys)
    assert rc == 0
    rows = rep["rows"]
    assert {"case", "setting", "error", "wall_s"} <= set(rows[0])
    assert len({r["case"] for r in rows}) >= 3
    for case in {r["case"] for r in rows}:
        sweeps = {r["sweep"] for r in rows if r["case"] == case}
        assert sweeps == ({"grid"} if case == "sliding_rigid_xpbd" else {"grid", "c_max", "cfl"})
        unb = [r for r in rows if r["case"] == case and r["c_max"] is None]
        assert all(r["error"] is not None and r["error"] < 0.2 for r in unb), unb
    # price of the bound on the bar: the period grows by c / c_max, so the error is c / c_max - 1
    bar = next(p for p in rep["bound_price"] if p["case"] == "axial_bar" and p["c_max"] == 15.0)
    assert bar["error"] == pytest.approx(BAR_C / 15.0 - 1.0, abs=0.1)
    assert bar["steps"] < bar["steps_unbounded"]
    assert "price of the wave-speed bound" in out
    # Coulomb friction at the grid's ground takes mu times the net normal force: the stiff block
    # slides its closed-form distance (friction from each ground node's own push, which ignored
    # the pull of the nodes inside the ground, made it 1 % short at this grid, 6 % at grid 36)
    slide = next(r for r in rows if r["case"] == "sliding_block" and r["sweep"] == "grid")
    assert slide["error"] < 0.005, slide["detail"]
    assert all("error_experiment" in r for r in rows)


def test_stability_quick_all_finite(tmp_path, capsys):
    rc, rep, out = _run(tmp_path, "stability", capsys)
    rows = rep["rows"]
    assert {"case", "finite", "inside", "energy_growth", "wall_s"} <= set(rows[0])
    bad = [r["case"] for r in rows if not (r["finite"] and r["inside"])]
    assert bad == [] and rc == 0
    assert all(r["energy_growth"] < 0.05 for r in rows), [(r["case"], r["energy_growth"]) for r in rows]


def test_stability_case_list_covers_the_extremes():
    cs = cases()
    assert len(cs) >= 20
    assert min(c.E for c in cs) <= 1e2 and max(c.E for c in cs) >= 1e12
    assert min(c.nu for c in cs) == 0.0 and max(c.nu for c in cs) >= 0.499
    assert min(c.rho for c in cs) <= 1 and max(c.rho for c in cs) >= 20000
    assert any(max(abs(v) for v in c.v0) >= 50 for c in cs)
    assert any(max(abs(a) for a in c.accel) >= 1e4 for c in cs)
    swaps = {(c.material, c.swap_to) for c in cs if c.swap_to}
    assert len(swaps) == 30  # every ordered pair of the six materials


def test_speed_quick(tmp_path, capsys):
    rc, rep, out = _run(tmp_path, "speed", capsys)
    assert rc == 0
    row = rep["rows"][0]
    assert row["ours_throughput"] > 0 and row["reference_throughput"] > 0
    assert rep["ratio_vs_reference"] == pytest.approx(row["ours_throughput"] / row["reference_throughput"])
    # same particles, grid and dt: the two solvers move the block the same way
    assert row["max_position_difference_m"] < 1e-4
    assert row["field_bytes_per_particle"] is None or row["field_bytes_per_particle"] > 50
    # one thread against the pool: both ran, the same block to float rounding
    (th,) = rep["threads"]
    assert th["one_thread_ms_per_step"] > 0 and th["pool_ms_per_step"] > 0
    ratio = th["one_thread_ms_per_step"] / th["pool_ms_per_step"]
    assert th["ratio_one_thread_to_pool"] == pytest.approx(ratio)
    assert th["max_position_difference_m"] < 1e-5


def test_crossing_period_of_a_sine():
    t = np.linspace(0, 0.25, 400)
    u = 0.01 * np.sin(2 * np.pi * t / 0.1)
    assert _crossing_period(t, u) == pytest.approx(0.1, rel=1e-3)
    assert math.isnan(_crossing_period(t[:10], u[:10]))


def test_bound_price_rows():
    rows = [
        {"case": "a", "sweep": "c_max", "c_max": None, "error": 0.01, "wall_s": 4.0, "steps": 400},
        {"case": "a", "sweep": "c_max", "c_max": 10.0, "error": 0.05, "wall_s": 1.0, "steps": 100},
        {"case": "a", "sweep": "grid", "c_max": None, "error": 0.02, "wall_s": 2.0, "steps": 200},
    ]
    (p,) = bound_price(rows)
    assert p["speedup"] == 4.0 and p["error_added"] == pytest.approx(0.04)


def test_table_lists_the_dam_break_fronts():
    """The table gives the dam break's front Z per run beside Martin & Moyce and the reference."""
    from app.bench.accuracy import MARTIN_MOYCE, table

    T = [t for t, _ in MARTIN_MOYCE]
    z = [1.1, 2.2, 4.2, 7.0, 10.0]
    row = {
        "case": "dam_break",
        "sweep": "grid",
        "setting": "grid=28 c_max=none cfl=0.4",
        "error": 0.05,
        "error_experiment": 0.02,
        "wall_s": 1.0,
        "steps": 10,
        "particles": 100,
        "c_max": None,
        "detail": {"T": T, "Z": z},
    }
    ref = {"case": "dam_break", "setting": "grid=56 c_max=none cfl=0.4", "grid": 56, "T": T, "Z": z}
    ref.update(particles=800, steps=20, wall_s=2.0)
    text = table({"rows": [row], "bound_price": [], "references": [ref]})
    assert "(vs experiment 2 %)" in text
    assert "1.100 / 2.200 / 4.200 / 7.000 / 10.000" in text
    assert "1.217 / 2.292 / 4.134 / 6.980 / 9.986" in text


@pytest.mark.slow
def test_accuracy_error_falls_with_run_time(tmp_path):
    """Full sweep (about 2.5 minutes on 2 cores): along the grid sweep of every case the error
    falls at every refinement (the dam break's error is against its fine-grid reference run)."""
    from app.bench.accuracy import CASES, run_accuracy

    rep = run_accuracy(quick=False, log=lambda s: None, repeats=1)
    assert {r["case"] for r in rep["rows"]} == set(CASES)
    for case in CASES:
        g = sorted(
            (r for r in rep["rows"] if r["case"] == case and r["sweep"] == "grid"), key=lambda r: r["grid"]
        )
        errs = [r["error"] for r in g]
        assert len(errs) >= 3 and all(b < a for a, b in zip(errs, errs[1:], strict=False)), (case, errs)


def test_fill_quick(tmp_path, capsys):
    """bench fill: every kind of generated mesh is filled, the rows and the goal are in the JSON, and
    the particle sweep's counts grow with the target (the spacing follows it)."""
    rc, rep, out = _run(tmp_path, "fill", capsys)
    assert rc == 0
    kinds = {r["kind"] for r in rep["rows_triangles"]}
    assert kinds == {"closed", "open", "soup", "multibody"}
    assert all(r["particles"] > 0 and r["fill_s"] > 0 for r in rep["rows_triangles"] + rep["rows_particles"])
    counts = [r["particles"] for r in rep["rows_particles"]]
    assert counts == sorted(counts) and counts[-1] > 2.5 * counts[0]
    g = rep["goal"]
    assert g["limit_s"] == 3.0 and isinstance(g["met"], bool) and g["fill_s"] > 0
    assert "goal: open" in out


def test_accuracy_cases_option():
    from app.bench import accuracy_cases
    from app.bench.accuracy import LIQUID_CASES
    from engine.yamlio import InputError

    assert accuracy_cases(None) == (None, None)
    assert accuracy_cases("liquids") == ("liquids", LIQUID_CASES)
    assert accuracy_cases("free_fall, axial_bar") == (None, ("free_fall", "axial_bar"))
    with pytest.raises(InputError, match="unknown case nope; allowed: liquids"):
        accuracy_cases("free_fall,nope")


def test_speed_sweep_section_two_variants_one_worker(capsys):
    """bench speed's sweep section on a 2-variant sweep, one worker: every variant done, the
    figures consistent with one another, the section rendered, no Ray process left."""
    import psutil

    from app.bench.report_md import _speed
    from app.bench.speed import sweep_section, table

    sec = sweep_section(n_variants=2, workers=(1,))
    print(json.dumps({k: v for k, v in sec.items() if k != "runs"}))
    (run,) = sec["runs"]
    print(json.dumps({k: v for k, v in run.items() if k != "rows"}))
    assert run["variants"] == 2 and run["done"] == 2 and run["exit_code"] == 0
    assert run["worker_processes"] == 1
    assert run["variants_per_minute"] == pytest.approx(120.0 / run["wall_s"])
    assert 0 < run["ray_start_s"] < run["wall_s"]
    assert run["variants_per_minute_after_start"] == pytest.approx(
        120.0 / (run["wall_s"] - run["ray_start_s"])
    )
    # the task does more than simulate (imports, folder, strip), and a process compiles once
    assert run["task_overhead_s"] > 0
    assert run["first_variant_compile_s"] >= run["later_variant_compile_s"]
    assert run["first_variant_extra_s"] == pytest.approx(
        run["first_variant_compile_s"] - run["later_variant_compile_s"]
    )
    for r in run["rows"]:
        assert r["task_wall_s"] > r["simulate_wall_s"] >= r["compile_s"] > 0
    assert sec["ratio"] is None  # a single worker count: no ratio
    line = table({"rows": [], "ratio_at_particles": 0, "ratio_vs_reference": 1.0, "sweep": sec})
    assert "sweep of 2 variants" in line and f"{run['variants_per_minute']:.1f}" in line
    md = "\n".join(_speed({"sweep": sec}))
    assert "| workers | variants |" in md and "physchoreo sweep" in md
    left = []
    for c in psutil.Process().children(recursive=True):
        try:
            if "ray" in " ".join(c.cmdline()) and c.status() != psutil.STATUS_ZOMBIE:
                left.append(c.pid)
        except psutil.NoSuchProcess:
            continue
    assert left == [], left
