"""Every edit kind through `physchoreo simulate` (app.pipeline.simulate), read back from
trajectory.npz: the effective E, nu, rho and material per frame, and the motion."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from engine.materials import MATERIAL_ID, wave_speed_sq

ROOT = Path(__file__).resolve().parents[2]
C_MAX = 30.0

SCENE = """
objects:
  - name: jelly
    mesh: box.obj
    parts: {body: {material: elastic, E: 2.0e4, nu: 0.3, rho: 1000}}
    position: [-0.09, 0.0, 0.09]
  - name: block
    mesh: box.obj
    parts: {body: {material: elastic, E: 1.0e5, nu: 0.3, rho: 1000}}
    position: [0.0, 0.0, 0.031]
  - name: ball
    mesh: box.obj
    parts: {body: {material: elastic, E: 5.0e4, nu: 0.3, rho: 1000}}
    position: [0.09, 0.0, 0.15]
sim:
  duration: 0.3
  fps: 40
  grid: 32
  c_max: 30.0
  domain: [[-0.2, -0.1, 0.0], [0.2, 0.1, 0.4]]
"""

TIMELINE = """
keyframes:
  - t: 0.04
    target: block
    set: {E: 2.0e5, nu: 0.35}
    tau: 0.03
  - t: 0.2
    target: block
    region: interior
    set: {rho: 10, E: 2000}
  - when: {contact: ground}
    target: jelly
    set: {material: fluid}
  - t: 0.1
    target: block
    impulse: [0, 0, 1.5]
  - t: [0.05, 0.15]
    target: ball
    pinned: true
  - t: [0.0, 0.1]
    target: jelly
    acceleration: [2.0, 0, 0]
  - t: 0.2
    gravity: [0, 0, -1.0]
"""


@pytest.fixture(scope="module")
def out(tmp_path_factory):
    import trimesh

    from app.pipeline import simulate

    d = tmp_path_factory.mktemp("cli")
    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(d / "box.obj")
    (d / "scene.yaml").write_text(SCENE)
    (d / "tl.yaml").write_text(TIMELINE)
    report = simulate(d / "scene.yaml", d / "out", timeline_path=d / "tl.yaml")
    z = np.load(d / "out" / "trajectory.npz")
    return {k: z[k] for k in z.files}, report, d


def sel(tr, name):
    return tr["object"] == list(tr["object_names"]).index(name)


def test_report_and_trajectory_keys(out):
    tr, report, d = out
    for k in ("positions", "times", "material", "E", "nu", "rho", "surface", "part_names", "material_names"):
        assert k in tr
    assert report["diverged"] is False
    assert report["c_max"] == C_MAX
    on_disk = json.loads((d / "out" / "report.json").read_text())
    assert on_disk["scale_min"] <= 1.0
    fired = on_disk.get("events", [])
    assert any(e["index"] == 2 for e in fired)  # the contact event was reported


def test_set_with_tau_follows_the_law(out):
    tr, _, _ = out
    s = sel(tr, "block") & tr["surface"]
    for q, v0, v1 in (("E", 1e5, 2e5), ("nu", 0.3, 0.35)):
        vals = tr[q][:, s][:, 0]
        for t, v in zip(tr["times"], vals, strict=True):
            want = v0 if t < 0.04 else v1 + (v0 - v1) * math.exp(-(t - 0.04) / 0.03)
            if q == "E":  # the bound may scale E; it is inactive for these values
                c2 = wave_speed_sq(v1, 0.35, 1000.0)
                assert c2 < C_MAX**2
            assert v == pytest.approx(want, rel=1e-4), (q, t)


def test_bound_every_frame(out):
    tr, _, _ = out
    c2 = wave_speed_sq(tr["E"].astype(np.float64), tr["nu"], tr["rho"])
    assert np.all(c2[tr["material"] != MATERIAL_ID["rigid"]] <= C_MAX**2 * (1 + 1e-6))


def test_material_swap_on_contact(out):
    tr, report, _ = out
    m = tr["material"][:, sel(tr, "jelly")]
    assert np.all(m[0] == MATERIAL_ID["elastic"])
    assert np.all(m[-1] == MATERIAL_ID["fluid"])
    # the swap happened when it reached the ground, not at once
    first = int(np.argmax(np.all(m == MATERIAL_ID["fluid"], axis=1)))
    zmin = tr["positions"][:, sel(tr, "jelly"), 2].min(axis=1)
    assert first >= 2 and zmin[first] < 0.02 and zmin[first - 2] > 0.01


def test_region_interior_density(out):
    tr, _, _ = out
    inner = sel(tr, "block") & ~tr["surface"]
    outer = sel(tr, "block") & tr["surface"]
    assert inner.any()
    i = int(np.searchsorted(tr["times"], 0.2))
    assert np.allclose(tr["rho"][i - 1][inner], 1000.0)
    assert np.allclose(tr["rho"][-1][inner], 10.0) and np.allclose(tr["rho"][-1][outer], 1000.0)


def test_impulse_pin_acceleration_gravity(out):
    tr, _, _ = out
    t, x = tr["times"], tr["positions"]
    dt = t[1] - t[0]
    zb = x[:, sel(tr, "block"), 2].mean(axis=1)
    i = int(np.searchsorted(t, 0.1))
    assert abs(zb[i] - zb[0]) < 0.005 and zb[i + 2] > zb[i] + 0.02  # impulse at 0.1
    ball = x[:, sel(tr, "ball")]
    frozen = np.nonzero((t > 0.05 + 1e-9) & (t < 0.15 - 1e-9))[0]
    for k in frozen:
        np.testing.assert_allclose(ball[k], ball[frozen[0]], atol=1e-6)  # pinned over the interval
    zball = ball[:, :, 2].mean(axis=1)
    j = int(np.searchsorted(t, 0.2))
    assert zball[j] < zball[frozen[-1]] - 0.005  # released
    acc = (zball[j + 3] - 2 * zball[j + 2] + zball[j + 1]) / dt**2
    assert -3.0 < acc < 0.5  # gravity -1 after 0.2 s
    xj = x[:, sel(tr, "jelly"), 0].mean(axis=1)
    k = int(np.searchsorted(t, 0.075))
    assert xj[k] > xj[0] + 0.002  # pushed along +x while falling (2 m/s^2 for 0.075 s: 5.6 mm)


def test_cli_validate_bad_timeline_exit_2(tmp_path):
    import trimesh

    trimesh.creation.box(extents=(0.06, 0.06, 0.06)).export(tmp_path / "box.obj")
    (tmp_path / "scene.yaml").write_text(SCENE)
    (tmp_path / "bad.yaml").write_text("keyframes:\n  - t: 0.1\n    target: jely\n    set: {nu: 0.5}\n")
    exe = ROOT / ".venv" / "bin" / "physchoreo"
    cmd = [str(exe)] if exe.exists() else [sys.executable, "-m", "app.cli"]
    r = subprocess.run(
        [*cmd, "validate", str(tmp_path / "scene.yaml"), "--timeline", str(tmp_path / "bad.yaml")],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=ROOT,
        check=False,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 2 and "Traceback" not in r.stderr
    assert "bad.yaml:3: keyframes[0].target: unknown target 'jely'" in lines[0]
    assert "nu" in lines[1]
