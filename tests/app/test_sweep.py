"""`physchoreo sweep`: the sweep file's checks, variant expansion, and real sweeps on a local Ray
instance (2 CPUs, no dashboard) with a tiny scene: records, resume, a diverging variant."""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]

SCENE = """objects:
  - name: cube
    mesh: box.obj
    parts:
      body: {material: elastic, E: 2.0e4, nu: 0.3, rho: 1000}
    position: [0, 0, 0.06]
sim: {duration: 0.1, fps: 20, grid: 12, c_max: null, domain: [[-0.15, -0.15, 0.0], [0.15, 0.15, 0.3]]}
"""
TIMELINE = """keyframes:
  - t: 0.05
    target: cube
    impulse: [0, 0, 0.5]
"""
#: Six variants, zipped; the last one (E = 1e13 Pa, rho = 1e-12 kg/m^3, no wave-speed bound) has a
#: wave speed whose CFL step is below the rollout's floor at once: it diverges, the others finish.
SWEEP = """scene: scene.yaml
timeline: timeline.yaml
mode: zip
vary:
  objects.cube.parts.body.E: [2.0e4, 3.0e4, 4.0e4, 5.0e4, 6.0e4, 1.0e13]
  objects.cube.parts.body.rho: [1000, 1000, 1000, 1000, 800, 1.0e-12]
  keyframes[0].t: [0.05, 0.05, 0.05, 0.05, 0.025, 0.05]
outputs: [video, trajectory]
export: {frames: 5, fps: 20, size: 64x48, render: tracking}
"""


def _env() -> None:
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")


def make_files(d: Path, sweep: str = SWEEP) -> Path:
    import trimesh

    d.mkdir(parents=True, exist_ok=True)
    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(d / "box.obj")
    (d / "scene.yaml").write_text(SCENE)
    (d / "timeline.yaml").write_text(TIMELINE)
    (d / "sweep.yaml").write_text(sweep)
    return d / "sweep.yaml"


def ray_children() -> list[str]:
    """Ray processes started by this test process (none may be left)."""
    import psutil

    out = []
    for c in psutil.Process().children(recursive=True):
        try:
            name = " ".join(c.cmdline())
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        if "ray" in name and c.is_running() and c.status() != psutil.STATUS_ZOMBIE:
            out.append(name[:120])
    return out


# ---------------------------------------------------------------------------- the file (no Ray)
def bad(tmp_path: Path, text: str, capsys) -> tuple[int, str]:
    from app.cli import main

    p = make_files(tmp_path, text)
    rc = main(["sweep", str(p), "--out", str(tmp_path / "out"), "--quiet"])
    return rc, capsys.readouterr().err


def test_bad_vary_path_is_exit_2_naming_it_before_any_work(tmp_path, capsys):
    import ray

    text = SWEEP.replace("objects.cube.parts.body.rho", "objects.cbe.parts.body.rho").replace(
        "keyframes[0].t", "keyframes[3].t"
    )
    rc, err = bad(tmp_path, text, capsys)
    assert rc == 2
    lines = err.strip().splitlines()
    assert any(
        ":6: vary.objects.cbe.parts.body.rho: unknown object 'cbe' (did you mean 'cube'?)" in s for s in lines
    ), err
    assert any(":7: vary.keyframes[3].t: keyframes[3]: the timeline has 1 keyframes" in s for s in lines), err
    assert not ray.is_initialized() and not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("edit", "line", "expect"),
    [
        (
            ("body.E:", "body.Ee:"),
            5,
            "unknown part key 'Ee' (did you mean 'E'?); allowed: prompt, material, E",
        ),
        (("mode: zip", "mode: zap"), 3, "mode: must be one of grid, zip, random"),
        (("800", "-5"), 6, "the value -5 makes objects[0].parts.body.rho invalid: must be >"),
        (("[video, trajectory]", "[video, gif]"), 8, "outputs[1]: must be one of video, rrd, ply, usd"),
        (("0.025", "0.5"), 7, "the value 0.5 makes keyframes[0].t invalid"),
        (("size: 64x48", "size: 60x48"), 9, "export.size: must be WIDTHxHEIGHT, both multiples of 16"),
        (("6.0e4, 1.0e13]", "6.0e4]"), 4, "mode: zip needs lists of the same length"),
        (("mode: zip", "mode: random"), 3, "mode: random needs 'samples: N'"),
    ],
)
def test_bad_sweep_files_name_file_line_and_key(tmp_path, capsys, edit, line, expect):
    rc, err = bad(tmp_path, SWEEP.replace(*edit), capsys)
    assert rc == 2, err
    want = f"{tmp_path / 'sweep.yaml'}:{line}: "
    assert any(s.startswith(want) and expect in s for s in err.splitlines()), err
    assert "Traceback" not in err


def test_grid_zip_random_and_stable_ids(tmp_path):
    from app.sweep import read_sweep, variant_id

    p = make_files(
        tmp_path,
        "scene: scene.yaml\nvary:\n  objects.cube.parts.body.E: [1.0e4, 2.0e4, 3.0e4]\n"
        "  sim.seed: [0, 1]\n  camera.position: [[0.5, -0.5, 0.3]]\n",
    )
    sw = read_sweep(p)
    assert len(sw.variants) == 6 and len({v.id for v in sw.variants}) == 6
    v = sw.variants[-1]
    assert v.values == {
        "objects.cube.parts.body.E": 3.0e4,
        "sim.seed": 1,
        "camera.position": [0.5, -0.5, 0.3],
    }
    assert "E: 30000.0" in v.scene_text and "position: [0.5, -0.5, 0.3]" in v.scene_text
    # the id is a function of the values only (key order and 1e4 vs 10000 do not matter)
    assert (
        variant_id({"sim.seed": 1, "objects.cube.parts.body.E": 30000, "camera.position": [0.5, -0.5, 0.3]})
        == v.id
    )
    assert read_sweep(p).variants[-1].id == v.id
    # random: log-uniform draws for E, inside the range, reproducible from the seed
    (tmp_path / "r.yaml").write_text(
        "scene: scene.yaml\nmode: random\nsamples: 40\nseed: 3\nvary:\n"
        "  objects.cube.parts.body.E: {range: [1.0e3, 1.0e6]}\n  sim.seed: {range: [0, 9]}\n"
    )
    r1, r2 = read_sweep(tmp_path / "r.yaml"), read_sweep(tmp_path / "r.yaml")
    es = np.array([v.values["objects.cube.parts.body.E"] for v in r1.variants])
    assert [v.id for v in r1.variants] == [v.id for v in r2.variants]
    assert np.all((es >= 1e3) & (es <= 1e6))
    assert 0.2 < np.mean(es < math.sqrt(1e3 * 1e6)) < 0.8  # log-uniform: half below the geometric mean
    seeds = {v.values["sim.seed"] for v in r1.variants}
    assert all(isinstance(s, int) and 0 <= s <= 9 for s in seeds)


# ---------------------------------------------------------------------------- real sweeps
@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """The six-variant sweep, run once on a local Ray instance."""
    _env()
    from app.sweep import run_sweep

    d = tmp_path_factory.mktemp("sweep")
    p = make_files(d)
    t0 = time.perf_counter()
    res = run_sweep(p, d / "out", progress=False, ray_init={"num_cpus": 2})
    res["test_wall_s"] = time.perf_counter() - t0
    return p, d / "out", res


def test_six_variants_one_diverges_the_others_finish(swept):
    import ray

    p, out, res = swept
    recs = json.loads((out / "sweep.json").read_text())
    assert isinstance(recs, list) and len(recs) == 6
    by = {r["values"]["objects.cube.parts.body.rho"]: r for r in recs}
    bad = by[1e-12]
    assert bad["status"] == "diverged" and "collapsed" in bad["reason"], bad
    done = [r for r in recs if r is not bad]
    assert all(r["status"] == "done" and r["reason"] is None for r in done), done
    assert res["exit_code"] == 3 and res["ran"] == 6 and res["resumed"] == 0
    for r in recs:
        for k in ("id", "values", "status", "reason", "wall_s", "steps", "particles", "scale_min", "dir"):
            assert k in r, k
        assert (out / r["dir"]).is_dir() and r["dir"] == r["id"]
    for r in done:
        z = np.load(out / r["paths"]["trajectory"])
        body = z["part"] == 0
        assert np.allclose(z["E"][0, body], r["values"]["objects.cube.parts.body.E"])
        assert z["positions"].shape[0] == 3 and r["steps"] > 0 and r["particles"] == z["positions"].shape[1]
        assert (out / r["paths"]["video"]).stat().st_size > 0
    # the timeline value reached the variant: the impulse fired at its own time
    early = next(r for r in done if r["values"]["keyframes[0].t"] == 0.025)
    rep = json.loads((out / early["id"] / "report.json").read_text())
    assert [round(e["t"], 6) for e in rep["events"]] == [0.025]
    assert not ray.is_initialized() and not ray_children()


def test_csv_and_contact_sheet(swept):
    from PIL import Image

    p, out, res = swept
    rows = list(csv.DictReader((out / "sweep.csv").open()))
    assert len(rows) == 6 and {r["status"] for r in rows} == {"done", "diverged"}
    assert "objects.cube.parts.body.E" in rows[0] and "wall_s" in rows[0]
    img = Image.open(out / "contact_sheet.png")
    assert img.width >= 200 and img.height >= 6 * 48  # one strip (and its label) per variant
    strip = np.asarray(Image.open(out / res["variants"][0]["paths"]["strip"]).convert("RGB"))
    assert strip.shape[1] > strip.shape[0] and strip.std() > 0  # frames side by side, not blank


def test_rerun_does_nothing_and_an_incomplete_variant_is_redone(swept, capsys):
    import ray

    from app.cli import main
    from app.sweep import run_sweep

    p, out, res = swept
    before = {r["id"]: r["wall_s"] for r in res["variants"]}
    rc = main(["sweep", str(p), "--out", str(out), "--quiet"])
    text = capsys.readouterr().out
    assert rc == 3 and "(0 run, 6 already complete)" in text, text
    assert not ray.is_initialized()
    # an output that is not what the variant wrote (here: cut short) is checked, not assumed
    victim = next(r for r in res["variants"] if r["status"] == "done")
    vid = out / victim["paths"]["video"]
    vid.write_bytes(vid.read_bytes()[:100])
    (out / res["variants"][1]["id"] / "variant.json").unlink()
    again = run_sweep(p, out, progress=False, ray_init={"num_cpus": 2})
    assert again["ran"] == 2 and again["resumed"] == 4 and again["exit_code"] == 3
    redone = {r["id"] for r in again["variants"] if not r["resumed"]}
    assert redone == {victim["id"], res["variants"][1]["id"]}
    assert vid.stat().st_size > 100
    assert {r["id"]: r["status"] for r in again["variants"]} == {
        r["id"]: r["status"] for r in res["variants"]
    }
    assert set(before) == {r["id"] for r in again["variants"]}
    assert not ray.is_initialized() and not ray_children()


# ---------------------------------------------------------------------------- clusters (slow)
def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _wait_for(log: Path, text: str, proc: subprocess.Popen, timeout: float = 120.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if log.is_file() and text in log.read_text(errors="replace"):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.5)
    raise AssertionError(f"`ray start` did not come up: {log.read_text(errors='replace')[-2000:]}")


@pytest.mark.slow
def test_sweep_on_a_two_node_cluster_started_here(tmp_path):
    """`ray start --head` on 127.0.0.1 plus one worker node (1 CPU each), stopped by their ids."""
    import tempfile

    _env()
    ray_bin = Path(sys.executable).parent / "ray"
    port = _free_port()
    temp = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))  # Ray's socket paths must stay short
    common = ["--num-cpus=1", "--block", "--disable-usage-stats", "--node-ip-address=127.0.0.1"]
    env = {**os.environ, "RAY_AUTH_MODE": "disabled"}
    procs: list[subprocess.Popen] = []

    def start(args: list[str], log: Path) -> subprocess.Popen:
        with log.open("w") as f:
            p = subprocess.Popen(
                [str(ray_bin), "start", *args, *common],
                env=env, stdout=f, stderr=subprocess.STDOUT, start_new_session=True,
            )  # fmt: skip
        procs.append(p)
        _wait_for(log, "Ray runtime started", p)
        return p

    try:
        start(
            ["--head", f"--port={port}", "--include-dashboard=false", f"--temp-dir={temp}"], temp / "head.log"
        )
        start([f"--address=127.0.0.1:{port}"], temp / "worker.log")
        p = make_files(tmp_path / "files")
        r = subprocess.run(
            [sys.executable, "-m", "app.cli", "sweep", str(p), "--out", str(tmp_path / "out"),
             "--address", f"127.0.0.1:{port}", "--quiet"],
            cwd=ROOT, env=env, capture_output=True, text=True, timeout=600, check=False,
        )  # fmt: skip
        assert r.returncode == 3, r.stderr[-3000:]
        recs = json.loads((tmp_path / "out" / "sweep.json").read_text())
        assert sorted(r["status"] for r in recs) == ["diverged"] + ["done"] * 5
    finally:
        for proc in reversed(procs):  # the worker node first, then the head
            if proc.poll() is None:
                proc.send_signal(signal.SIGTERM)  # `ray start --block` stops what it started
                try:
                    proc.wait(timeout=60)
                except subprocess.TimeoutExpired:
                    os.killpg(proc.pid, signal.SIGKILL)
                    proc.wait(timeout=10)
        shutil.rmtree(temp, ignore_errors=True)


@pytest.mark.slow
def test_a_worker_killed_mid_run_is_retried(tmp_path):
    """SIGKILL to the worker process running a variant: Ray re-runs the task, every variant ends."""
    import psutil

    _env()
    p = make_files(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "app.cli", "sweep", str(p), "--out", str(tmp_path / "out"), "--quiet"],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    killed = None
    try:
        deadline = time.time() + 300
        while killed is None and time.time() < deadline and proc.poll() is None:
            for c in psutil.Process(proc.pid).children(recursive=True):
                try:
                    if "physchoreo-variant" in " ".join(c.cmdline()) or "ray::run_variant" in c.name():
                        c.send_signal(signal.SIGKILL)
                        killed = c.pid
                        break
                except (psutil.NoSuchProcess, psutil.AccessDenied):
                    continue
            time.sleep(0.2)
        out, err = proc.communicate(timeout=600)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert killed is not None, "no worker was seen running a variant"
    assert proc.returncode == 3, err[-3000:]
    recs = json.loads((tmp_path / "out" / "sweep.json").read_text())
    assert sorted(r["status"] for r in recs) == ["diverged"] + ["done"] * 5
    assert all(killed != r.get("pid") for r in recs)
