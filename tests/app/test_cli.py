"""The command line: exit codes, clear messages, and no heavy imports for validate/--help."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DEFAULT = ROOT / "assets" / "scenes" / "default.yaml"


def run(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "app.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def test_validate_and_help_import_no_torch_or_taichi():
    code = (
        "import sys; from app.cli import main\n"
        f"rc = main(['validate', r'{DEFAULT}'])\n"
        "assert rc == 0, rc\n"
        "heavy = [m for m in ('torch', 'taichi') if m in sys.modules]\n"
        "assert not heavy, heavy\n"
        "try:\n    main(['--help'])\nexcept SystemExit:\n    pass\n"
        "assert 'torch' not in sys.modules and 'taichi' not in sys.modules\n"
        "print('light')\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert r.returncode == 0, r.stderr
    assert "light" in r.stdout


def test_validate_is_fast():
    t = time.perf_counter()
    r = run("validate", str(DEFAULT))
    wall = time.perf_counter() - t
    assert r.returncode == 0, r.stderr
    assert wall < 4.0, wall  # about 0.6 s on an idle machine; generous for a loaded CI box


def test_validate_bad_scene_exit_2_one_line_per_problem(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text(
        "objects:\n"
        "  - name: a\n"
        "    mesh: nothere.glb\n"
        "    parts: {x: {material: goo, nu: 0.7}}\n"
        "sim: {grd: 3}\n"
    )
    r = run("validate", str(p))
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln]
    assert len(lines) >= 3
    assert all(ln.startswith(str(p)) for ln in lines), lines
    assert "Traceback" not in r.stderr
    assert any("did you mean 'grid'" in ln for ln in lines)


def test_missing_scene_file_is_exit_2(tmp_path):
    r = run("validate", str(tmp_path / "none.yaml"))
    assert r.returncode == 2 and "file not found" in r.stderr and "Traceback" not in r.stderr


def test_help_lists_commands():
    r = run("--help")
    assert r.returncode == 0
    for c in ("view", "validate", "predict", "simulate", "export", "bench", "train", "eval"):
        assert c in r.stdout


def test_simulate_bad_scene_is_exit_2(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("objects: []\n")
    r = run("simulate", str(p), "--out", str(tmp_path / "o"))
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_demo_workspace_copies_the_default_scene(tmp_path):
    from app.cli import demo_workspace
    from engine.loader import read_scene

    scene = demo_workspace(tmp_path / "demo")
    assert scene.exists() and (tmp_path / "demo" / "meshes" / "knife.glb").exists()
    s, probs = read_scene(scene)
    assert not probs and str(tmp_path) in str(s.objects[0].mesh)
    scene.write_text(scene.read_text() + "\n# edited\n")
    assert "# edited" in demo_workspace(tmp_path / "demo").read_text()  # made once, then kept
