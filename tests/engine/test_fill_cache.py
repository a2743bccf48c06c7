"""The fill kept on disk between runs: the same particles bit for bit, a new fill whenever what it
depends on changes, a broken file ignored, and no mesh reading (no trimesh import) on a hit."""

from __future__ import annotations

import dataclasses
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

from app.pipeline import prepare
from engine import fill_cache
from engine.loader import load_scene

ROOT = Path(__file__).resolve().parents[2]


def _scene_file(tmp_path: Path, prompt: str = "a wobbly jelly", position: str = "[0, 0, 0.05]") -> Path:
    mesh = tmp_path / "jelly.glb"
    if not mesh.exists():
        shutil.copy(ROOT / "assets" / "meshes" / "jelly.glb", mesh)
    p = tmp_path / "scene.yaml"
    p.write_text(
        "objects:\n"
        "  - name: jelly\n"
        "    mesh: jelly.glb\n"
        f"    prompt: {prompt}\n"
        "    parts:\n"
        "      body: {prompt: a soft gelatin jelly, material: elastic, E: 2.0e4, nu: 0.3, rho: 1000}\n"
        f"    position: {position}\n"
        "sim: {duration: 0.1, grid: 24}\n",
        encoding="utf-8",
    )
    return p


@pytest.fixture
def cache_on(tmp_path, monkeypatch):
    monkeypatch.setenv("PHYSCHOREO_CACHE", str(tmp_path / "cache"))
    monkeypatch.setenv("PHYSCHOREO_FILL_CACHE", "1")
    return tmp_path / "cache" / "fill"


def test_second_prepare_reads_the_same_particles_back(tmp_path, cache_on):
    scene = _scene_file(tmp_path)
    a = prepare(scene)
    b = prepare(scene)
    assert a.timings["fill_cached"] is False and b.timings["fill_cached"] is True
    for k in ("x", "volume", "object", "part", "surface", "normal", "domain"):
        va, vb = getattr(a.particles, k), getattr(b.particles, k)
        assert va.dtype == vb.dtype and np.array_equal(va, vb), k
    assert a.particles.part_names == b.particles.part_names
    assert a.particles.object_names == b.particles.object_names
    assert a.particles.spacing == b.particles.spacing
    assert a.particles.warnings == b.particles.warnings
    # the meshes are still there for whoever asks (the viewer draws them)
    assert len(b.meshes) == 1 and b.meshes[0].part_names == a.meshes[0].part_names
    assert len(list(cache_on.glob("*.npz"))) == 1


def test_the_key_follows_what_the_fill_depends_on(tmp_path, cache_on):
    base = fill_cache.fill_key(load_scene(_scene_file(tmp_path)))
    # prompts and materials do not change the particles
    assert fill_cache.fill_key(load_scene(_scene_file(tmp_path, prompt="a red jelly"))) == base
    # where the object is, the sim block, the timeline's pushes and the mesh's bytes do
    assert fill_cache.fill_key(load_scene(_scene_file(tmp_path, position="[0, 0, 0.06]"))) != base
    sc = load_scene(_scene_file(tmp_path))
    assert fill_cache.fill_key(dataclasses.replace(sc, sim=dataclasses.replace(sc.sim, grid=25))) != base
    push = SimpleNamespace(keyframes=[SimpleNamespace(t=0.05, target="jelly", impulse=[1.0, 0.0, 0.0])])
    assert fill_cache.fill_key(sc, push) != base
    mesh = tmp_path / "jelly.glb"
    mesh.write_bytes(mesh.read_bytes() + b"\0")
    assert fill_cache.fill_key(load_scene(_scene_file(tmp_path))) != base


def test_a_broken_cache_file_is_filled_anew(tmp_path, cache_on):
    scene = _scene_file(tmp_path)
    a = prepare(scene)
    (entry,) = cache_on.glob("*.npz")
    entry.write_bytes(b"not an npz file")
    b = prepare(scene)
    assert b.timings["fill_cached"] is False
    assert np.array_equal(a.particles.x, b.particles.x)
    assert prepare(scene).timings["fill_cached"] is True


def test_the_cache_can_be_turned_off(tmp_path, cache_on, monkeypatch):
    monkeypatch.setenv("PHYSCHOREO_FILL_CACHE", "0")
    scene = _scene_file(tmp_path)
    assert not prepare(scene).timings["fill_cached"] and not prepare(scene).timings["fill_cached"]
    assert not cache_on.exists() or not list(cache_on.iterdir())


def test_a_cached_run_reads_no_mesh(tmp_path, cache_on):
    """A fresh process with the fill cached: the scene's part names and particles come from the
    cache, so trimesh is never imported."""
    scene = _scene_file(tmp_path)
    code = (
        "import json, sys\n"
        "from app.pipeline import prepare\n"
        f"p = prepare({str(scene)!r})\n"
        "print(json.dumps({'cached': p.timings['fill_cached'], 'n': p.particles.n,\n"
        "  'trimesh': 'trimesh' in sys.modules}))\n"
    )
    runs = []
    for _ in range(2):
        out = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, timeout=300, check=True
        )
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[0] == {"cached": False, "n": runs[0]["n"], "trimesh": True}
    assert runs[1] == {"cached": True, "n": runs[0]["n"], "trimesh": False}


def test_the_cache_keeps_the_most_recent_entries(tmp_path, cache_on, monkeypatch):
    monkeypatch.setattr(fill_cache, "MAX_ENTRIES", 2)
    scene = _scene_file(tmp_path)
    ps = prepare(scene).particles
    for i in range(4):
        fill_cache.store(f"k{i}", ps)
        time.sleep(0.02)
    kept = sorted(p.stem for p in cache_on.glob("*.npz"))
    assert kept == ["k2", "k3"]
    assert fill_cache.load("k3") is not None and fill_cache.load("k0") is None


def test_a_gltf_is_keyed_by_its_external_buffers_too(tmp_path, cache_on):
    import trimesh

    files = trimesh.exchange.gltf.export_gltf(trimesh.creation.box(extents=(0.05, 0.05, 0.05)))
    for name, data in files.items():
        (tmp_path / name).write_bytes(data)
    gltf = tmp_path / "model.gltf"
    doc = json.loads(gltf.read_text(encoding="utf-8"))
    buf = next(b["uri"] for b in doc["buffers"] if not b["uri"].startswith("data:"))
    k1 = fill_cache.mesh_digest(gltf)
    (tmp_path / buf).write_bytes((tmp_path / buf).read_bytes() + b"\0")
    assert fill_cache.mesh_digest(gltf) != k1


def test_simulate_twice_reads_the_fill_back_and_moves_the_same(tmp_path, cache_on):
    """`physchoreo simulate` run again: report.json says the fill was cached, and the rollout is
    the same bit for bit."""
    from app.cli import main

    scene = _scene_file(tmp_path)
    runs = []
    for k in range(2):
        out = tmp_path / f"out{k}"
        assert main(["simulate", str(scene), "--out", str(out), "--quiet"]) == 0
        report = json.loads((out / "report.json").read_text(encoding="utf-8"))
        with np.load(out / "trajectory.npz") as z:
            runs.append((report["fill_cached"], z["positions"].copy()))
    assert [r[0] for r in runs] == [False, True]
    assert np.array_equal(runs[0][1], runs[1][1])
