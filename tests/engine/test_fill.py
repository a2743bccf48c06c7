"""The interior fill on meshes as they come (open, soup, multi-body, flat, huge), its progress and
cancel callback, the spacing from the objects' sizes, and an answer for every broken file."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from app.cli import main as cli_main
from engine.loader import load_scene, read_scene
from engine.meshes import ObjectMesh, load_object_mesh
from engine.particles import (
    AUTO_PARTICLES,
    FillCancelled,
    fill_object,
    fill_scene,
    winding_number,
)

from .mesh_fixtures import big_sphere, flat_square, holed_sphere, soup, sphere, two_bodies, write_broken


def _om(mesh, name="o"):
    return ObjectMesh(name, ["body"], [mesh])


def _fill(mesh, h):
    return fill_object(_om(mesh), h, np.random.default_rng(0), progress=False)


def _interior_volume(x, surf, h):
    return (~surf).sum() * h**3


def test_open_mesh_is_filled_by_the_winding_number():
    h = 0.008
    x, _, _, s, v, w = _fill(holed_sphere(0.1), h)
    full = 4 / 3 * np.pi * 0.1**3
    assert 0.6 * full < _interior_volume(x, s, h) < 1.05 * full
    assert any("not closed" in m and "winding number" in m for m in w)
    assert np.isclose(v.sum(), (s.size - s.sum() + 0) * 0 + v.sum())  # finite volumes
    assert np.all(np.isfinite(v)) and np.all(v > 0)


def test_self_intersecting_soup_with_flipped_triangles_is_filled():
    h = 0.008
    x, _, _, s, _, w = _fill(soup(0.1), h)
    full = 4 / 3 * np.pi * 0.1**3
    assert _interior_volume(x, s, h) > 0.6 * full
    inside_ball = np.linalg.norm(x[~s] - [0, 0, 0.1], axis=1) < 0.1 + 2 * h
    assert inside_ball.mean() > 0.97


def test_multibody_part_fills_every_body():
    h = 0.006
    x, _, _, s, v, _ = _fill(two_bodies(0.05), h)
    left, right = (x[~s][:, 0] < 0).sum(), (x[~s][:, 0] > 0).sum()
    assert left > 100 and right > 100 and abs(left - right) < 0.1 * (left + right)
    assert v.sum() == pytest.approx(2 * 4 / 3 * np.pi * 0.05**3, rel=0.06)  # mesh volume


def test_flat_mesh_gives_surface_particles_and_a_warning():
    x, _, _, s, v, w = _fill(flat_square(0.2), 0.01)
    assert s.all() and len(x) > 100
    assert np.all(v > 0)
    assert any("enclose no volume" in m and "surface particles" in m for m in w)


def test_winding_number_agrees_with_ray_parity_on_a_closed_mesh():
    m = sphere(0.1)
    pts = np.random.default_rng(0).uniform([-0.12, -0.12, -0.02], [0.12, 0.12, 0.22], (4000, 3))
    d = np.abs(np.linalg.norm(pts - [0, 0, 0.1], axis=1) - 0.1)
    pts = pts[d > 0.005]
    assert np.mean((winding_number(m, pts) > 0.5) == m.contains(pts)) > 0.999


def test_closed_fill_matches_the_mesh_volume():
    h = 0.006
    x, _, _, s, v, w = _fill(sphere(0.1), h)
    assert not w
    assert v.sum() == pytest.approx(4 / 3 * np.pi * 0.1**3, rel=0.02)
    assert _interior_volume(x, s, h) == pytest.approx(4 / 3 * np.pi * 0.1**3, rel=0.25)


def test_progress_callback_reports_and_cancels():
    seen = []
    fill_object(
        _om(holed_sphere(0.1)), 0.006, np.random.default_rng(0), progress=lambda f, what: seen.append(f)
    )
    assert (
        seen and seen[-1] == pytest.approx(1.0) and all(b >= a for a, b in zip(seen, seen[1:], strict=False))
    )
    with pytest.raises(FillCancelled):
        fill_object(_om(holed_sphere(0.1)), 0.006, np.random.default_rng(0), progress=lambda f, what: False)


def test_fill_time_grows_about_linearly_in_particles():
    m = big_sphere(20_000)
    ts, ns = [], []
    for h in (0.008, 0.004):
        t0 = time.perf_counter()
        x = _fill(m, h)[0]
        ts.append(time.perf_counter() - t0)
        ns.append(len(x))
    assert ns[1] > 6 * ns[0]
    # 8x the particles costs well under 8^1.5 (the old winding number was points x triangles)
    assert ts[1] / ts[0] < 0.5 * (ns[1] / ns[0]) ** 1.5


@pytest.mark.slow
def test_a_million_triangles_fill_without_hanging():
    m = big_sphere(1_000_000)
    t0 = time.perf_counter()
    x, *_ = _fill(m, 0.01)
    assert len(x) > 1000 and time.perf_counter() - t0 < 120


# ----------------------------------------------------------------------------- spacing from objects


def _scene(tmp_path: Path, objects: list[tuple[str, trimesh.Trimesh, str]], sim: str = "") -> Path:
    lines = ["objects:"]
    for name, mesh, extra in objects:
        mesh.export(tmp_path / f"{name}.stl")
        lines += [
            f"  - name: {name}",
            f"    mesh: {name}.stl",
            "    parts:",
            "      body: {material: elastic, E: 1.0e5, nu: 0.3, rho: 1000}",
        ]
        lines += [f"    {e}" for e in extra.split(";") if e]
    p = tmp_path / "scene.yaml"
    p.write_text("\n".join(lines) + "\n" + sim)
    return p


def _ps(path: Path):
    scene = load_scene(path)
    return scene, fill_scene(scene, [load_object_mesh(o) for o in scene.objects], progress=False)


def _box(a, z=None):
    b = trimesh.creation.box((a, a, a))
    b.apply_translation([0, 0, a / 2 if z is None else z])
    return b


def test_lone_small_object_fills_a_sensible_count(tmp_path):
    _, ps = _ps(_scene(tmp_path, [("cube", _box(0.1), "")]))
    assert 2_000 < ps.n < 20_000
    _, tiny = _ps(_scene(tmp_path, [("cube", _box(0.01), "")]))
    assert 2_000 < tiny.n < 20_000  # the same count whatever the size


def test_thrown_object_does_not_coarsen_or_refuse(tmp_path):
    _, rest = _ps(_scene(tmp_path, [("cube", _box(0.1), "")]))
    _, thrown = _ps(_scene(tmp_path, [("cube", _box(0.1), "velocity: [3, 0, 2]")]))
    assert thrown.spacing == pytest.approx(rest.spacing)
    assert thrown.n == pytest.approx(rest.n, rel=0.05)
    assert thrown.domain[1, 0] - thrown.domain[0, 0] > 3 * (rest.domain[1, 0] - rest.domain[0, 0])


def test_big_and_small_object_stay_within_the_budget(tmp_path):
    _, ps = _ps(_scene(tmp_path, [("big", _box(2.0), ""), ("small", _box(0.05), "position: [1.5, 0, 0]")]))
    assert ps.n <= 1.2 * AUTO_PARTICLES
    assert (ps.object == 1).sum() >= 8  # the small one is still there
    assert any("coarser spacing" in w for w in ps.warnings)


def test_max_particles_coarsens_the_automatic_spacing_but_refuses_an_explicit_one(tmp_path):
    sc, ps = _ps(_scene(tmp_path, [("cube", _box(0.1), "")], "sim:\n  max_particles: 1000\n"))
    assert 300 < ps.n <= 1000 and any("coarser spacing" in w for w in ps.warnings)
    sc, ps = _ps(
        _scene(tmp_path, [("cube", _box(0.1), "")], "sim:\n  spacing: 0.002\n  max_particles: 1000\n")
    )
    assert ps.spacing == pytest.approx(0.002) and ps.n > 1000  # what was asked for (prepare refuses it)


def test_explicit_grid_keeps_the_old_rule(tmp_path):
    from engine.particles import grid_spacing, scene_domain

    sc, ps = _ps(_scene(tmp_path, [("cube", _box(0.1), "")], "sim:\n  grid: 32\n"))
    meshes = [load_object_mesh(o) for o in sc.objects]
    assert not sc.sim.fit_spacing
    assert ps.spacing == pytest.approx(grid_spacing(scene_domain(sc, meshes), 32) / 2)


def test_rigid_only_scene_needs_fewer_samples(tmp_path):
    path = _scene(tmp_path, [("cube", _box(0.1), "")])
    _, soft = _ps(path)
    path.write_text(path.read_text().replace("material: elastic", "material: rigid"))
    _, rigid = _ps(path)
    assert rigid.n < soft.n / 2
    assert rigid.volume.sum() == pytest.approx(0.1**3, rel=1e-4)  # mass from the mesh volume


# ----------------------------------------------------------------------------- broken inputs


@pytest.mark.parametrize(
    "name, words",
    [
        ("empty", ["empty"]),
        ("points", ["no triangles"]),
        ("wireframe", ["no triangles"]),
        ("degenerate", ["zero surface area"]),
        ("garbage", ["cannot read mesh"]),
        ("truncated", ["cannot read mesh"]),
    ],
)
def test_every_broken_file_is_one_line_and_exit_2(tmp_path, capsys, name, words):
    files = write_broken(tmp_path / "m")
    scene = tmp_path / "s.yaml"
    scene.write_text(f"objects:\n  - name: a\n    mesh: m/{files[name].name}\n")
    rc = cli_main(["simulate", str(scene), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert rc == 2, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "Traceback" not in err
    assert files[name].name in lines[0] and all(w in lines[0] for w in words), lines[0]


def test_nan_vertices_are_dropped_or_refused(tmp_path, capsys):
    """trimesh drops vertices that are not finite (and their triangles) while reading; what is left
    simulates (here a single triangle: surface particles) or the file is refused with one line."""
    files = write_broken(tmp_path / "m")
    scene = tmp_path / "s.yaml"
    scene.write_text(
        f"objects:\n  - name: a\n    mesh: m/{files['nan'].name}\n"
        "    parts:\n      body: {material: rigid, E: 1.0e9, nu: 0.3, rho: 500}\nsim: {duration: 0.1}\n"
    )
    rc = cli_main(["simulate", str(scene), "--out", str(tmp_path / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert "Traceback" not in err
    if rc == 2:
        assert files["nan"].name in err and len(err.strip().splitlines()) == 1
    else:
        assert rc == 0 and (tmp_path / "out" / "report.json").exists() and "surface particles" in err


def test_odd_but_usable_meshes_load_with_warnings(tmp_path):
    objs = [
        ("sheet", flat_square(0.2), ""),
        ("soup", soup(0.05), "position: [0.3, 0, 0]"),
        ("pair", two_bodies(0.03), "position: [-0.3, 0, 0]"),
    ]
    sc, problems = read_scene(_scene(tmp_path, objs))
    assert not problems
    ps = fill_scene(sc, [load_object_mesh(o) for o in sc.objects], progress=False)
    assert all((ps.object == i).sum() > 50 for i in range(3))
    assert any("sheet" in w and "surface particles" in w for w in ps.warnings)
    assert any("soup" in w and "not closed" in w for w in ps.warnings)
    assert np.all(np.isfinite(ps.x)) and np.all(ps.volume > 0)
