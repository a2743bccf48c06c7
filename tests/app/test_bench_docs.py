"""docs/benchmarks.md is rendered from the benchmarks' JSON: every figure on the page comes from a
file a bench wrote, with its command, date and machine."""

from __future__ import annotations

import json
import sys
import types

import pytest

import app.bench as bench
from app.bench import report_md
from app.cli import main

MACHINE = {"cpu": "Test CPU 9000", "cores": 2, "memory_gib": 7.5, "os": "Linux", "python": "3.11", "gpus": []}


def _write(folder, name, data):
    (folder / f"{name}.json").write_text(json.dumps(data))


def _accuracy():
    rows = [
        {
            "case": "axial_bar",
            "sweep": "grid",
            "setting": "grid=16 c_max=none cfl=0.4",
            "error": 0.00645,
            "wall_s": 0.23,
            "particles": 243,
            "steps": 176,
            "error_experiment": None,
            "detail": None,
        },
        {
            "case": "dam_break",
            "sweep": "grid",
            "setting": "grid=28 c_max=none cfl=0.4",
            "error": 0.237,
            "wall_s": 0.61,
            "particles": 100,
            "steps": 778,
            "error_experiment": 0.169,
            "detail": {"T": [0.832, 1.997], "Z": [1.055, 1.821], "Z_martin_moyce": [1.217, 2.292]},
        },
        {
            "case": "axial_bar",
            "sweep": "c_max",
            "setting": "grid=16 c_max=15 cfl=0.4",
            "error": 1.11,
            "wall_s": 0.1,
            "particles": 243,
            "steps": 88,
            "error_experiment": None,
            "detail": None,
        },
    ]
    price = [
        {
            "case": "axial_bar",
            "c_max": 15.0,
            "error": 1.11,
            "error_unbounded": 0.00645,
            "steps": 88,
            "steps_unbounded": 176,
            "step_speedup": 2.0,
            "speedup": 1.45,
        }
    ]
    refs = [
        {
            "case": "dam_break",
            "setting": "grid=56 c_max=none cfl=0.4",
            "Z": [1.317, 2.577],
            "T": [0.832, 1.997],
            "particles": 800,
            "steps": 1565,
            "wall_s": 1.27,
        }
    ]
    return {
        "rows": rows,
        "bound_price": price,
        "references": refs,
        "wave_speeds": {"axial_bar": 31.62},
        "command": "physchoreo bench accuracy --out X",
        "date": "2026-01-02 03:04:05 UTC",
        "machine": MACHINE,
        "backend": "cpu",
        "wall_s": 160.0,
        "quick": False,
    }


def test_render_every_bench_from_its_json(tmp_path, capsys):
    src = tmp_path / "bench"
    src.mkdir()
    _write(src, "accuracy", _accuracy())
    (src / "accuracy.png").write_bytes(b"\x89PNG\r\n\x1a\n")
    _write(
        src,
        "stability",
        {
            "rows": [
                {
                    "case": "E_1e12",
                    "finite": True,
                    "inside": True,
                    "energy_growth": 0.0,
                    "energy_final_ratio": 0.5,
                    "steps": 77,
                    "dt_min": 1e-4,
                    "scale_min": 1e-8,
                    "E_eff_range": [6.7e-5, 100.0],
                    "wall_s": 0.3,
                },
                {
                    "case": "halves E=1e2|1e12",
                    "finite": True,
                    "inside": False,
                    "energy_growth": 0.25,
                    "energy_final_ratio": 0.9,
                    "steps": 12,
                    "dt_min": 2e-4,
                    "scale_min": 1.0,
                    "wall_s": 0.2,
                },
            ],
            "particles": 1000,
            "grid": 20,
            "command": "physchoreo bench stability --out X",
            "date": "d1",
        },
    )
    _write(
        src,
        "speed",
        {
            "rows": [
                {
                    "particles": 50653,
                    "ours_throughput": 5.6e6,
                    "reference_throughput": 1.47e6,
                    "ratio_vs_reference": 3.81,
                    "field_bytes_per_particle": 240,
                    "peak_memory_bytes_per_particle": 945.0,
                    "max_position_difference_m": 6e-8,
                    "steps": 120,
                }
            ],
            "ratio_vs_reference": 3.81,
            "ratio_at_particles": 50653,
            "ratio_vs_reference_5k": 1.5,
            "ratio_5k_at_particles": 4913,
            "scaling": {
                "mixed": {
                    "rows": [
                        {"particles": 1000, "ms_per_step": 0.8},
                        {"particles": 5000, "ms_per_step": 1.6},
                    ],
                    "host_overhead_ms": 0.6,
                    "ms_per_1k_particles": 0.2,
                }
            },
            "end_to_end": {
                "total_s": 58.1,
                "simulate_s": 54.7,
                "export_s": 3.4,
                "report": {"compile_s": 2.6, "predict_s": 1.9, "steps": 8089, "particles": 5888},
                "repeats_total_s": [60.2, 58.1, 57.9],
            },
            "timeline": {
                "timeline": "collapse_on_landing.yaml",
                "duration_s": 1.0,
                "steps": 4143,
                "ms_per_step": 2.4872,
                "contacts_us": 149.8,
                "no_timeline_ms_per_step": 1.7208,
            },
        },
    )
    row = {"kind": "open", "triangles": 69451, "particles": 50000, "spacing_mm": 2.5, "fill_s": 1.25}
    _write(
        src,
        "fill",
        {
            "bench": "fill",
            "rows_triangles": [{**row, "sample_list": [1, 2]}],
            "rows_particles": [row, {**row, "particles": 100000, "fill_s": 2.5}],
            "goal": {"triangles": 69451, "particles": 100000, "fill_s": 2.5, "limit_s": 5.0, "met": True},
            "slope_particles": 1.0,
        },
    )
    _write(src, "newbench", {"rows_a": [{"n": 1}], "rows_b": [{"m": 2.5}], "note": "x", "g": {"k": 3}})
    _write(src, "not_a_bench", {"hello": 1})  # no rows: not a report, left out
    out = tmp_path / "docs" / "benchmarks.md"

    assert main(["bench", "docs", "--from", str(src), "--out", str(out)]) == 0
    assert "wrote" in capsys.readouterr().out
    md = out.read_text()
    # order, titles, header lines from each JSON
    assert md.index("## Accuracy") < md.index("## Stability") < md.index("## Speed") < md.index("## Fill")
    assert "`physchoreo bench accuracy --out X`" in md and "2026-01-02 03:04:05 UTC" in md
    assert "Test CPU 9000, 2 logical cores" in md and "no GPU" in md
    assert "machine: not recorded" in md  # stability.json had none
    assert f"regenerate: `physchoreo bench docs --from {src} --out {out}`" in md
    # figures come from the JSON
    assert "| axial_bar | grid=16 c_max=none cfl=0.4 | 243 | 176 | 0.23 | 0.645 % |" in md
    assert "| experiment (Martin & Moyce 1952) | 1.217 / 2.292 |" in md
    assert "| reference grid=56 c_max=none cfl=0.4 | 1.317 / 2.577 |" in md
    assert "| axial_bar (31.6 m/s) | 15 | 111 % | 0.645 % | 88 / 176 | 2.00x | 1.45x |" in md
    assert "**1 / 2 cases finite and inside**" in md
    assert "| halves E=1e2\\|1e12 | yes |" in md  # a '|' in a case name stays inside its cell
    assert "| 1.00e-08 | 6.70e-05 / 100 | 0.3 |" in md  # the solver's E' range of a case
    assert "max \\|x_ours - x_ref\\| (m)" in md
    assert "median of 3 repeats (60.2, 58.1, 57.9 s)" in md
    assert "`collapse_on_landing.yaml` for 1 s" in md and "**2.487 ms a step** over 4,143 steps" in md
    assert "call 150 us" in md and "without the timeline" in md and "1.721 ms a step" in md
    assert "**3.81**" in md and "**58.1 s**" in md and "| 50,653 | 5.6 | 1.47 | 3.81 |" in md
    assert "at 4,913 particles: **1.50**" in md
    assert "scene `mixed`: host overhead (fitted intercept) **0.6 ms/step**, 0.2 ms per 1,000" in md
    assert "| 5,000 | 1.6 |" in md
    assert "| open | 69,451 | 50,000 | 2.5 | 1.25 |" in md and "sample_list" not in md  # list column dropped
    assert "in **2.5 s** (limit 5 s): met. Fill time grows as particles^1.00." in md
    # a bench this page does not know yet: every list of rows and its scalars
    assert md.index("## Fill") < md.index("## newbench")
    assert "`note` x" in md and "`g`: k 3" in md and "| n |" in md and "| m |" in md and "| 2.5 |" in md
    assert "not_a_bench" not in md
    # the picture is linked relative to the page
    assert "![accuracy](../bench/accuracy.png)" in md
    assert "![stability]" not in md  # no PNG beside stability.json


def test_docs_from_an_empty_folder_is_bad_input(tmp_path, capsys):
    assert main(["bench", "docs", "--from", str(tmp_path), "--out", str(tmp_path / "b.md")]) == 2
    err = capsys.readouterr().err
    assert "--from" in err and "no benchmark JSON" in err and "Traceback" not in err
    assert not (tmp_path / "b.md").exists()


def test_each_bench_run_writes_benchmarks_md(tmp_path, monkeypatch):
    """run_report stores the machine in the JSON and writes DIR/benchmarks.md beside it (a stand-in
    benchmark module, so no physics runs here)."""
    fake = types.ModuleType("app.bench.fakebench")

    def run_speed(quick=False, out=None, log=print):
        return {"rows": [{"size": 7, "seconds": 0.125}], "quick": quick}

    fake.run_speed = run_speed  # type: ignore[attr-defined]
    fake.plot = lambda report, path: path.write_bytes(b"\x89PNG\r\n\x1a\n")  # type: ignore[attr-defined]
    fake.table = lambda report: "table"  # type: ignore[attr-defined]
    monkeypatch.setitem(sys.modules, "app.bench.fakebench", fake)
    monkeypatch.setattr(bench, "BENCHES", (*bench.BENCHES, "fakebench"))
    _write(tmp_path, "accuracy", _accuracy())  # an earlier run's report in the same folder

    bench.run_report("fakebench", tmp_path, quick=True)
    rep = json.loads((tmp_path / "fakebench.json").read_text())
    assert rep["machine"]["cores"] >= 1 and rep["machine"]["cpu"]
    md = (tmp_path / "benchmarks.md").read_text()
    assert "## fakebench" in md and "| 7 | 0.125 |" in md and "![fakebench](fakebench.png)" in md
    assert "## Accuracy" in md  # every JSON of the folder, not only this run's
    assert "`--quick`" in md
    assert report_md.machine_line(rep["machine"]) in md


@pytest.mark.skipif(sys.platform != "linux", reason="/proc/stat")
def test_machine_records_the_stolen_share_over_the_run():
    """A virtual machine's stolen CPU time slows every figure, so a report records its share
    between the start's ticks and now, and the page says it."""
    ticks0 = report_md.cpu_ticks()
    assert ticks0 is not None and 0 <= ticks0[0] <= ticks0[1]
    sum(i * i for i in range(300_000))  # some CPU time between the two readings
    m = report_md.machine(load=1.5, ticks0=ticks0)
    assert m["load_1min"] == 1.5
    assert 0.0 <= m["steal_share"] <= 1.0
    line = report_md.machine_line({**m, "steal_share": 0.6})
    assert "load average 1.5 at the start" in line
    assert "60 % of the CPU time stolen by the hypervisor over the run" in line
    assert "stolen" not in report_md.machine_line(MACHINE)  # older reports have no share


@pytest.mark.parametrize(
    ("value", "text"),
    [(None, "-"), (True, "yes"), (12345, "12,345"), (2.5e-5, "2.50e-05"), (0.1234, "0.123")],
)
def test_cells(value, text):
    assert report_md._num(value) == text
