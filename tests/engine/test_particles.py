"""Particle fill: closed, open and thin meshes; parts from GLB and OBJ; determinism."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh

from engine.meshes import load_object_mesh, part_names
from engine.particles import fill_object, fill_scene, scene_domain, winding_number
from engine.scene import ObjectSpec, PartSpec, Scene, SimConfig

from .mesh_fixtures import holed_sphere, knife_parts, open_box, sphere, write_glb, write_obj_groups


def scene_of(tmp_path: Path, parts: dict, grid: int = 48, seed: int = 0, name: str = "obj", **kw) -> Scene:
    mesh = write_glb(tmp_path / f"{name}.glb", parts)
    obj = ObjectSpec(name=name, mesh=mesh, parts=tuple(PartSpec(n) for n in parts), **kw)
    return Scene(path=tmp_path / "scene.yaml", objects=(obj,), sim=SimConfig(grid=grid, seed=seed))


def fill(scene: Scene):
    meshes = [load_object_mesh(o) for o in scene.objects]
    return fill_scene(scene, meshes), meshes


def lattice_volume(om, h):
    x, n, p, s, v, w = fill_object(om, h, np.random.default_rng(0))
    return x, s, v, w


@pytest.mark.parametrize("shape", ["sphere", "box", "cylinder"])
def test_closed_mesh_filled_volume_within_5_percent(tmp_path, shape):
    mesh = {
        "sphere": sphere(0.1),
        "box": trimesh.creation.box((0.2, 0.15, 0.1)),
        "cylinder": trimesh.creation.cylinder(radius=0.08, height=0.2),
    }[shape]
    scene = scene_of(tmp_path, {"body": mesh})
    om = load_object_mesh(scene.objects[0])
    h = 0.01
    # the lattice inside the mesh measures the filled volume independently of the volume split
    lo, hi = om.bounds
    counts = np.maximum(1, np.floor((hi - lo) / h).astype(int))
    start = lo + 0.5 * ((hi - lo) - (counts - 1) * h)
    g = np.stack(np.meshgrid(*[start[i] + h * np.arange(counts[i]) for i in range(3)], indexing="ij"), -1)
    g = g.reshape(-1, 3)
    filled = om.parts[0].contains(g).sum() * h**3
    assert filled == pytest.approx(mesh.volume, rel=0.05)
    x, s, v, w = lattice_volume(om, h)
    assert v.sum() == pytest.approx(mesh.volume, rel=1e-4)  # mass is exact for closed meshes
    assert (~s).sum() > 0.5 * filled / h**3  # most of the inside is interior fill
    assert not w


def test_interior_points_are_inside_and_surface_on_surface(tmp_path):
    scene = scene_of(tmp_path, {"body": sphere(0.1)})
    ps, meshes = fill(scene)
    m = meshes[0].parts[0]
    assert m.contains(ps.x[~ps.surface]).all()
    d = np.abs(trimesh.proximity.signed_distance(m, ps.x[ps.surface][:200]))
    assert d.max() < 1e-4
    # surface samples carry outward normals
    c = m.centroid
    nrm = ps.normal[ps.surface]
    assert np.mean(np.einsum("ij,ij->i", nrm, ps.x[ps.surface] - c) > 0) > 0.99


def test_open_top_box_is_still_filled_with_warning(tmp_path):
    scene = scene_of(tmp_path, {"cup": open_box(0.2)})
    ps, _ = fill(scene)
    interior = ps.x[~ps.surface]
    assert len(interior) > 0
    assert any("not closed" in w for w in ps.warnings)
    # the lower part of the box is solidly filled
    h = ps.spacing
    low = interior[interior[:, 2] < 0.1]
    expected_low = (0.2 / h) ** 2 * (0.1 / h)
    assert len(low) > 0.6 * expected_low


def test_holed_sphere_filled(tmp_path):
    scene = scene_of(tmp_path, {"ball": holed_sphere(0.1)})
    ps, _ = fill(scene)
    n_int = (~ps.surface).sum()
    full = 4 / 3 * np.pi * 0.1**3 / ps.spacing**3
    assert n_int > 0.6 * full
    assert any("not closed" in w for w in ps.warnings)


def test_winding_number_inside_outside():
    m = sphere(0.1)
    w = winding_number(m, np.array([[0, 0, 0.1], [0, 0, 0.5], [0.3, 0.0, 0.1]]))
    # libigl's fast winding number is an approximation (far field by series): within 1e-2
    assert w[0] == pytest.approx(1.0, abs=1e-2) and abs(w[1]) < 1e-2 and abs(w[2]) < 1e-2


def test_thin_blade_is_never_empty(tmp_path):
    scene = scene_of(tmp_path, knife_parts(), grid=32)
    ps, _ = fill(scene)
    blade = ps.part_names.index("obj/blade")
    assert ps.spacing > 0.003 * 2  # the blade is thinner than the spacing
    assert (ps.part == blade).sum() >= 20


def test_tiny_part_warns(tmp_path):
    tiny = trimesh.creation.icosphere(radius=0.004)
    tiny.apply_translation([0.3, 0, 0.1])
    big = trimesh.creation.box((0.4, 0.4, 0.2))
    big.apply_translation([0, 0, 0.1])
    scene = scene_of(tmp_path, {"big": big, "tiny": tiny}, grid=32)
    ps, _ = fill(scene)
    assert any("obj/tiny" in w and "particles" in w for w in ps.warnings)
    assert (ps.part == ps.part_names.index("obj/tiny")).sum() >= 1


def test_huge_object_against_domain_is_clipped_with_warning(tmp_path):
    big = trimesh.creation.box((2.0, 2.0, 0.5))
    big.apply_translation([0, 0, 0.25])
    mesh = write_glb(tmp_path / "big.glb", {"slab": big})
    obj = ObjectSpec(name="slab", mesh=mesh, parts=(PartSpec("slab"),))
    sc = Scene(tmp_path / "s.yaml", (obj,), SimConfig(grid=16, domain=((-0.5, -0.5, 0.0), (0.5, 0.5, 1.0))))
    ps, _ = fill(sc)
    assert np.all(ps.x >= -0.5) and np.all(ps.x <= 0.5)
    assert any("outside sim.domain" in w for w in ps.warnings)


def test_parts_from_glb_nodes_and_obj_groups(tmp_path):
    glb = write_glb(tmp_path / "k.glb", knife_parts())
    assert sorted(part_names(glb)) == ["blade", "handle"]
    for kw in ("g", "o"):
        obj = write_obj_groups(tmp_path / f"k_{kw}.obj", knife_parts(), keyword=kw)
        assert sorted(part_names(obj)) == ["blade", "handle"]
    stl = tmp_path / "c.stl"
    trimesh.creation.box((0.1, 0.1, 0.1)).export(stl)
    assert part_names(stl) == ["body"]


def test_every_particle_knows_object_part_and_surface(tmp_path):
    scene = scene_of(tmp_path, knife_parts(), grid=40)
    ps, _ = fill(scene)
    assert ps.x.dtype == np.float32 and ps.x.shape == (ps.n, 3)
    assert ps.object.shape == ps.part.shape == ps.surface.shape == (ps.n,)
    assert set(np.unique(ps.part)) == {0, 1}
    assert ps.surface.any() and (~ps.surface).any()
    # interior particles inherit the part of nearby surface samples
    from scipy.spatial import cKDTree

    tree = cKDTree(ps.x[ps.surface])
    _, nn = tree.query(ps.x[~ps.surface])
    agree = np.mean(ps.part[ps.surface][nn] == ps.part[~ps.surface])
    assert agree > 0.95


def test_transform_applied(tmp_path):
    scene = scene_of(
        tmp_path, {"b": trimesh.creation.box((0.1, 0.1, 0.1))}, position=(0.3, 0.0, 0.5), scale=2.0
    )
    ps, _ = fill(scene)
    assert np.allclose(ps.x.mean(axis=0), [0.3, 0, 0.5], atol=0.01)
    assert ps.x[:, 0].max() - ps.x[:, 0].min() == pytest.approx(0.2, abs=0.01)


def test_spacing_follows_grid(tmp_path):
    scene = scene_of(tmp_path, {"b": sphere(0.1)}, grid=40)
    ps, meshes = fill(scene)
    box = scene_domain(scene, meshes)  # the fitted box the spacing is measured in
    dx = np.max(box[1] - box[0]) / 40
    assert ps.spacing == pytest.approx(dx / 2)


def test_same_seed_same_particles(tmp_path):
    a, _ = fill(scene_of(tmp_path, knife_parts(), seed=3))
    b, _ = fill(scene_of(tmp_path, knife_parts(), seed=3))
    c, _ = fill(scene_of(tmp_path, knife_parts(), seed=4))
    assert np.array_equal(a.x, b.x) and np.array_equal(a.part, b.part)
    assert not np.array_equal(a.x, c.x) if a.x.shape == c.x.shape else True
