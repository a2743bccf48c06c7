"""Scene loading and validation: every kind of bad input gives one clear problem line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import pytest
import trimesh

from engine.loader import load_scene, read_scene
from engine.yamlio import InputError

from .mesh_fixtures import knife_parts, write_glb, write_obj_groups


@pytest.fixture()
def folder(tmp_path: Path) -> Path:
    (tmp_path / "meshes").mkdir()
    (tmp_path / "meshes" / "knife.fbx").write_bytes(b"FBX")
    write_glb(tmp_path / "meshes" / "knife.glb", knife_parts())
    write_obj_groups(tmp_path / "meshes" / "knife.obj", knife_parts())
    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "meshes" / "cube.stl")
    (tmp_path / "meshes" / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage-not-a-mesh")
    return tmp_path


def write(folder: Path, text: str, name: str = "scene.yaml") -> Path:
    p = folder / name
    p.write_text(textwrap.dedent(text).lstrip("\n"))
    return p


GOOD = """
objects:
  - name: knife
    mesh: meshes/knife.glb
    prompt: a kitchen knife
    parts:
      blade: a stainless steel blade
      handle: {prompt: an oak handle, material: rigid, E: 1.1e10, nu: 0.35, rho: 750}
    position: [0, 0, 0.2]
    rotation: [0, 0, 90]
    scale: 1.0
    velocity: [0, 0, 0]
    pinned: [handle]
    friction: 0.5
    restitution: 0.1
sim:
  duration: 1.0
  fps: 24
  grid: 32
  gravity: [0, 0, -9.81]
  ground: true
  c_max: 30.0
  seed: 0
camera:
  position: [1.5, -1.5, 1.0]
  look_at: [0, 0, 0.2]
  fov: 45
"""


def problems(path: Path) -> list[str]:
    return [str(p) for p in read_scene(path)[1]]


def test_good_scene_loads_with_typed_values(folder):
    s = load_scene(write(folder, GOOD))
    knife = s.objects[0]
    handle = knife.part("handle")
    assert handle.material == "rigid" and handle.E == pytest.approx(1.1e10) and isinstance(handle.E, float)
    assert handle.explicit and not knife.part("blade").explicit
    assert knife.pinned == ("handle",)
    assert s.sim.grid == 32 and s.sim.c_max == 30.0
    assert s.camera.fov == 45


def test_user_style_numbers_are_numbers(folder):
    text = GOOD.replace("E: 1.1e10", "E: 1.1E10").replace("c_max: 30.0", "c_max: 3e1")
    s = load_scene(write(folder, text))
    assert s.objects[0].part("handle").E == pytest.approx(1.1e10)
    assert s.sim.c_max == pytest.approx(30.0)


def test_c_max_null_means_no_bound(folder):
    s = load_scene(write(folder, GOOD.replace("c_max: 30.0", "c_max: null")))
    assert s.sim.c_max is None


@pytest.mark.parametrize(
    "edit, expect",
    [
        (("E: 1.1e10", "E: -5"), ["objects[0].parts.handle.E", "> 0"]),
        (("E: 1.1e10", "E: 0"), ["parts.handle.E", "> 0"]),
        (("nu: 0.35", "nu: 0.5"), ["parts.handle.nu", "< 0.5"]),
        (("nu: 0.35", "nu: -1.2"), ["parts.handle.nu", "> -1"]),
        (("rho: 750", "rho: 0"), ["parts.handle.rho", "> 0"]),
        (("material: rigid", "material: jello"), ["material", "elastic, plastic, metal, sand, fluid, rigid"]),
        (("material: rigid", "material: rigd"), ["did you mean 'rigid'"]),
        (("blade: a stainless", "blad: a stainless"), ["not in the mesh", "blade", "handle"]),
        (("    friction: 0.5", "    frction: 0.5"), ["unknown key 'frction'", "did you mean 'friction'"]),
        (("  grid: 32", "  grid: many"), ["sim.grid", "integer"]),
        (("  grid: 32", "  grid: 2.5"), ["sim.grid", "integer"]),
        (("  duration: 1.0", "  duration: -1"), ["sim.duration", "> 0"]),
        (("position: [0, 0, 0.2]", "position: [0, 0]"), ["position", "3 numbers"]),
        (("position: [0, 0, 0.2]", "position: [0, zero, 0.2]"), ["position[1]", "number"]),
        (("scale: 1.0", "scale: -2"), ["scale", "> 0"]),
        (("restitution: 0.1", "restitution: 1.5"), ["restitution", "<= 1"]),
        (("pinned: [handle]", "pinned: [hande]"), ["pinned[0]", "did you mean 'handle'"]),
        (("pinned: [handle]", "pinned: 3"), ["pinned", "true, false or a list"]),
        (("  ground: true", "  ground: maybe"), ["sim.ground", "true or false"]),
        (("  c_max: 30.0", "  c_max: -3"), ["sim.c_max", "> 0"]),
        (("  fov: 45", "  fov: 200"), ["camera.fov", "< 180"]),
        (("mesh: meshes/knife.glb", "mesh: meshes/missing.glb"), ["objects[0].mesh", "not found"]),
        (("mesh: meshes/knife.glb", "mesh: meshes/broken.glb"), ["objects[0].mesh", "cannot read mesh"]),
        (("mesh: meshes/knife.glb", "mesh: meshes/knife.fbx"), ["unsupported mesh format", ".glb"]),
        (("mesh: meshes/knife.glb", "mesh: meshes/missing.fbx"), ["not found"]),
        (("name: knife", "name: my knife"), ["objects[0].name", "letters, digits"]),
        (("sim:", "simulation:"), ["unknown key 'simulation'", "did you mean 'sim'"]),
    ],
)
def test_bad_inputs_name_file_line_field(folder, edit, expect):
    old, new = edit
    assert old in GOOD
    path = write(folder, GOOD.replace(old, new, 1))
    probs = problems(path)
    assert probs, f"no problem reported for {new!r}"
    joined = "\n".join(probs)
    assert str(path) in probs[0]
    for e in expect:
        assert e in joined, joined
    # a line number is given: "file:LINE: ..."
    assert any(p.split(str(path) + ":", 1)[1].split(":")[0].strip().isdigit() for p in probs), joined


def test_line_number_points_at_the_bad_value(folder):
    path = write(folder, GOOD.replace("nu: 0.35", "nu: 0.7"))
    (p,) = read_scene(path)[1]
    line = GOOD.lstrip("\n").splitlines()[p.line - 1]
    assert "nu:" in line.replace("0.35", "0.7") or "handle" in line


def test_yaml_syntax_error_has_line(folder):
    path = write(folder, "objects:\n  - name: a\n    mesh: [unclosed\n")
    (p,) = read_scene(path)[1]
    assert "YAML syntax error" in p.message and p.line is not None


def test_empty_scene_and_empty_objects(folder):
    assert "empty" in problems(write(folder, "\n", "empty.yaml"))[0]
    assert "non-empty list" in problems(write(folder, "objects: []\n", "e2.yaml"))[0]
    assert "missing required key 'objects'" in problems(write(folder, "sim: {fps: 24}\n", "e3.yaml"))[0]


def test_duplicate_object_names(folder):
    text = """
    objects:
      - {name: a, mesh: meshes/cube.stl}
      - {name: a, mesh: meshes/cube.stl}
    """
    assert any("duplicate object name 'a'" in p for p in problems(write(folder, text)))


def test_duplicate_keys(folder):
    text = "objects:\n  - name: a\n    name: b\n    mesh: meshes/cube.stl\n"
    assert any("duplicate key" in p for p in problems(write(folder, text)))


def test_missing_required_keys(folder):
    ps = problems(write(folder, "objects:\n  - prompt: a thing\n"))
    assert any("'name'" in p for p in ps) and any("'mesh'" in p for p in ps)


def test_all_problems_reported_at_once(folder):
    text = GOOD.replace("E: 1.1e10", "E: -1").replace("nu: 0.35", "nu: 0.9").replace("  grid: 32", "  grid: x")
    assert len(problems(write(folder, text))) >= 3


def test_obj_groups_are_parts(folder):
    text = GOOD.replace("meshes/knife.glb", "meshes/knife.obj")
    s = load_scene(write(folder, text))
    assert {p.name for p in s.objects[0].parts} == {"blade", "handle"}


def test_single_geometry_mesh_takes_the_scene_part_name(folder):
    text = "objects:\n  - name: c\n    mesh: meshes/cube.stl\n    parts: {shell: a rubber cube}\n"
    s = load_scene(write(folder, text))
    assert s.objects[0].parts[0].name == "shell"


def test_load_scene_raises_input_error(folder):
    with pytest.raises(InputError) as ei:
        load_scene(write(folder, GOOD.replace("rho: 750", "rho: -3")))
    assert "rho" in str(ei.value)


def test_bundled_default_scene_is_valid():
    root = Path(__file__).resolve().parents[2]
    scene, probs = read_scene(root / "assets" / "scenes" / "default.yaml")
    assert not probs, probs
    assert len(scene.objects) >= 4
    assert sum(len(o.parts) for o in scene.objects) >= 6


def test_quoted_numbers_are_accepted(folder):
    s = load_scene(write(folder, GOOD.replace("E: 1.1e10", 'E: "1.1e10"')))
    assert s.objects[0].part("handle").E == pytest.approx(1.1e10)


@pytest.mark.parametrize(
    "text, expect",
    [
        ("- just\n- a list\n", "must be a mapping"),
        ("objects:\n\t- name: a\n", "YAML syntax error"),
        ("objects:\n  - name: a\n    mesh: meshes\n", "not found"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\n    prompt: 5\n", "non-empty text"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\n    parts: [a, b]\n", "must map part names"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\nsim: {c_max: .inf}\n", "finite"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\nsim: {domain: [[0, 0, 0], [1, -1, 1]]}\n", "max must exceed"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\nsim: {arch: tpu}\n", "auto, cpu, cuda"),
        ("objects:\n  - name: a\n    mesh: meshes/cube.stl\ncamera: {look_at: [0, 0, 0]}\n", "'position'"),
        ("objects: 3\n", "non-empty list"),
        ("objects:\n  - 7\n", "must be a mapping"),
    ],
)
def test_more_bad_inputs(folder, text, expect):
    probs = problems(write(folder, text))
    assert probs and any(expect in p for p in probs), probs


def test_empty_mesh_file(folder):
    (folder / "meshes" / "empty.obj").write_text("")
    probs = problems(write(folder, "objects:\n  - name: a\n    mesh: meshes/empty.obj\n"))
    assert probs and "objects[0].mesh" in probs[0]
