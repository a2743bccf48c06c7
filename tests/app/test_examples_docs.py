"""The scripts in docs/examples run as documented and show what their docstrings promise.

Each is run through its main() with its own command-line arguments (a tiny grid and a short
drop, a few seconds each); the printed figures are checked against the closed forms the scripts
quote, and the first example is run twice to check that a CPU rollout repeats exactly."""

from __future__ import annotations

import importlib.util
import re
import sys
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[2] / "docs" / "examples"
ARGS = ["--grid", "12", "--duration", "0.3"]


def _load(name: str):
    spec = importlib.util.spec_from_file_location(f"docs_example_{name}", EXAMPLES / f"{name}.py")
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _run(name: str, out: Path, capsys, *extra: str) -> str:
    assert _load(name).main([*ARGS, "--out", str(out), *extra]) == 0
    return capsys.readouterr().out


def _mm(pattern: str, text: str) -> float:
    m = re.search(pattern + r" (-?[0-9.]+) mm", text)
    assert m, text
    return float(m.group(1))


def test_every_example_has_a_test():
    assert {p.stem for p in EXAMPLES.glob("*.py")} == {"drop_box", "timeline_edit", "custom_controller"}


def test_drop_box_falls_freely_lands_and_repeats(tmp_path, capsys):
    out = _run("drop_box", tmp_path / "a", capsys)
    assert _mm("free-fall error before landing:", out) < 3.0  # of a 0.3 m drop
    pos = np.load(tmp_path / "a" / "positions.npy")
    assert pos.shape[0] == 10 and np.all(np.isfinite(pos))
    assert pos[:, :, 2].min() > -1e-3  # the ground holds it
    assert pos[-1, :, 2].mean() < pos[0, :, 2].mean() - 0.15  # it did fall
    _run("drop_box", tmp_path / "b", capsys)
    assert np.array_equal(pos, np.load(tmp_path / "b" / "positions.npy"))  # CPU rollouts repeat


def test_timeline_edit_keeps_the_frames_before_the_change(tmp_path, capsys):
    out = _run("timeline_edit", tmp_path, capsys)
    m = re.search(r"re-simulated from frame (\d+) \(t = ([0-9.]+) s\)", out)
    assert m, out
    assert int(m.group(1)) == 3 and float(m.group(2)) == pytest.approx(0.1)  # the early push's time
    assert "frames 0..3 kept unchanged: True" in out
    rows = re.findall(r"centre x +(-?[0-9.]+) -> +(-?[0-9.]+) m +mean E +([0-9]+) -> +([0-9]+) Pa", out)
    assert len(rows) == 10
    xa, xb = float(rows[-1][0]), float(rows[-1][1])
    assert xa > xb + 0.05  # pushed 0.1 s earlier: farther by about 0.8 m/s x 0.1 s
    assert float(rows[-1][3]) < 0.5 * float(rows[0][3])  # the contact event softened the box


def test_custom_controller_wind_drift_matches_closed_form(tmp_path, capsys):
    out = _run("custom_controller", tmp_path, capsys, "--wind", "3")
    assert _mm("wind drift error before landing:", out) < 1.0
    assert re.search(r"\d+ steps through WindController", out)
    calm = _run("custom_controller", tmp_path, capsys, "--wind", "0")
    assert _mm("wind drift error before landing:", calm) < 0.1  # no wind, no drift


@pytest.fixture(autouse=True)
def _restore_sys_path():
    before = list(sys.path)
    yield
    sys.path[:] = before
