"""Scene loading and validation: every kind of bad input gives one clear problem line."""

from __future__ import annotations

import textwrap
from pathlib import Path

import numpy as np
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


def test_bound_mode_defaults_to_shared(folder):
    assert load_scene(write(folder, GOOD)).sim.bound == "shared"
    s = load_scene(write(folder, GOOD.replace("c_max: 30.0", "c_max: 30.0\n  bound: clamp")))
    assert s.sim.bound == "clamp"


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
        (
            ("  c_max: 30.0", "  c_max: 30.0\n  bound: clmp"),
            ["sim.bound", "shared, clamp", "did you mean 'clamp'"],
        ),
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
    text = (
        GOOD.replace("E: 1.1e10", "E: -1").replace("nu: 0.35", "nu: 0.9").replace("  grid: 32", "  grid: x")
    )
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
        (
            "objects:\n  - name: a\n    mesh: meshes/cube.stl\nsim: {domain: [[0, 0, 0], [1, -1, 1]]}\n",
            "max must exceed",
        ),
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


# --------------------------------------------------------------------------------------------
# Messy real-world input: every problem is one line "FILE:LINE: field: message", never a raise.

H = "objects:\n  - name: a\n    mesh: meshes/cube.stl\n"
K = "objects:\n  - name: k\n    mesh: meshes/knife.glb\n"


def _m(mesh: str, extra: str = "") -> str:
    return f"objects:\n  - name: a\n    mesh: {mesh}\n" + extra


@pytest.fixture()
def messy(folder: Path) -> Path:
    m = folder / "meshes"
    trimesh.PointCloud(np.random.default_rng(0).random((40, 3))).export(m / "cloud.ply")
    (m / "verts.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n")
    (m / "zero.obj").write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    (m / "empty.stl").write_bytes(b"")
    (m / "trunc.stl").write_text(
        "solid x\nfacet normal 0 0 1\nouter loop\nvertex 0 0 0\nvertex 1 0 0\nendloop\n"
    )
    (m / "bad.gltf").write_text("{not json")
    (m / "folder.glb").mkdir()
    box = trimesh.creation.box((0.1, 0.1, 0.1))
    box.export(m / "cube.ply")
    box.export(m / "ascii.stl", file_type="stl_ascii")
    s = trimesh.Scene()
    for name, part in knife_parts().items():
        s.add_geometry(part, node_name=name, geom_name=name)
    files = s.export(file_type="gltf")
    (m / "nobuf.gltf").write_bytes(files["model.gltf"])  # its .bin buffers are not written
    (m / "ext").mkdir()
    for k, v in files.items():
        (m / "ext" / k).write_bytes(v)
    nested = trimesh.Scene()
    parts = knife_parts()
    nested.add_geometry(parts["blade"], node_name="blade", geom_name="blade_g")
    nested.graph.update(frame_to="group", frame_from="world")
    nested.add_geometry(parts["handle"], node_name="handle", geom_name="handle_g", parent_node_name="group")
    nested.export(m / "nested.glb")
    lines, off = ["o knife"], 1
    for name, part in knife_parts().items():
        lines.append(f"g {name}")
        lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in part.vertices]
        lines += [f"f {a} {b} {c}" for a, b, c in (part.faces + off)]
        off += len(part.vertices)
    (m / "og.obj").write_text("\n".join(lines) + "\n")
    return folder


BAD = [
    # YAML oddities
    ("objects:\n\t- name: a\n", ["tab", "spaces"]),
    (H + "---\n" + H, ["more than one YAML document"]),
    ("objects: " + "[" * 300 + "]" * 300 + "\n", ["nested too deeply"]),
    ("objects: &a [*a]\n", ["nested too deeply"]),
    (H + "    scale: 1" + "0" * 5000 + "\n", ["objects[0].scale", "finite"]),
    (H + "    scale: 1" + "0" * 400 + "\n", ["objects[0].scale", "finite"]),
    (H + "    scale: .nan\n", ["scale", "finite"]),
    (H + "    position: [0, 0, -.inf]\n", ["position[2]", "finite"]),
    (H + "    scale: yes\n", ["scale", "number"]),
    (H + "    friction: off\n", ["friction", "number"]),
    (H + "    ? [a, b]\n    : x\n", ["key must be a plain name"]),
    (H + "    ? {a: 1}\n    : x\n", ["key must be a plain name"]),
    (H + "    1: x\n", ["unknown key '1'"]),
    (H + "    <<: 5\n", ["merge key"]),
    (H + "    prompt: !!python/object:os.system ls\n", ["unsupported YAML tag"]),
    (H + "    scale: !foo 3\n", ["unsupported YAML tag"]),
    ("hello\n", ["must be a mapping"]),
    ("---\n", ["empty"]),
    # nulls and empty values
    ("objects:\n  - name: null\n    mesh: meshes/cube.stl\n", ["objects[0].name", "letters, digits"]),
    ("objects:\n  - name:\n    mesh:\n", ["objects[0].name", "objects[0].mesh"]),
    ("objects:\n  - null\n", ["objects[0]", "mapping"]),
    ("objects:\n  -\n  - name: a\n    mesh: meshes/cube.stl\n", ["objects[0]", "mapping"]),
    ("objects: null\n", ["non-empty list"]),
    (H + "sim: {grid: null}\n", ["sim.grid", "null", "default 64"]),
    (H + "sim: {duration: null, ground: null}\n", ["sim.duration", "sim.ground"]),
    # wrong types
    ("objects:\n  - name: [a]\n    mesh: meshes/cube.stl\n", ["objects[0].name"]),
    ("objects:\n  - name: a\n    mesh: [meshes/cube.stl]\n", ["objects[0].mesh", ".glb"]),
    ("objects: {name: a, mesh: meshes/cube.stl}\n", ["non-empty list"]),
    (H + "    position: '0, 0, 0'\n", ["position", "3 numbers"]),
    (H + "    position: [[0, 0, 0]]\n", ["position", "3 numbers"]),
    (H + "    position: [null, 0, 0]\n", ["position[0]", "null"]),
    (H + "    velocity: fast\n", ["velocity", "3 numbers"]),
    (H + "    prompt: [a, b]\n", ["prompt", "text"]),
    (H + "sim: [1, 2]\n", ["sim", "mapping"]),
    (H + "camera: top\n", ["camera", "mapping"]),
    (H + "sim: {ground: 1}\n", ["sim.ground", "true or false"]),
    (H + "sim: {arch: CPU}\n", ["sim.arch", "auto, cpu, cuda"]),
    (H + "sim: {seed: 99999999999999999999999}\n", ["sim.seed", "<= 4294967295"]),
    # physical ranges
    (K + "    parts: {blade: {E: 1e308}}\n", ["parts.blade.E", "<= 1e+13"]),
    (K + "    parts: {blade: {E: 1e-300}}\n", ["parts.blade.E", ">= 1e-30"]),
    (K + "    parts: {blade: {rho: '750 kg/m3'}}\n", ["parts.blade.rho", "number"]),
    (K + "    parts: {blade: {nu: .nan}}\n", ["parts.blade.nu", "finite"]),
    (
        K + "    parts: {blade: {material: [metal]}}\n",
        ["material", "elastic, plastic, metal, sand, fluid, rigid"],
    ),
    (H + "    position: [1e300, 0, 0]\n", ["position[0]", "<= 1000000"]),
    (H + "    scale: 1e-300\n", ["scale", ">= 1e-09"]),
    (H + "    scale: [1, 0, 2]\n", ["scale", "> 0"]),
    (H + "    scale: [1, 2]\n", ["scale", "3 numbers"]),
    # parts
    (K + "    parts: [blade, handle]\n", ["objects[0].parts", "e.g. parts:"]),
    (
        K + "    parts:\n      - blade: steel\n      - handle: wood\n",
        ["objects[0].parts", "without the leading '- '"],
    ),
    (K + "    parts: blade\n", ["objects[0].parts", "must map part names"]),
    (K + "    parts: {blad: x}\n", ["did you mean 'blade'", "the mesh has: ", "handle"]),
    (K + "    parts:\n      blade: x\n      blade: y\n", ["parts.blade", "duplicate key"]),
    (K + "    parts: {blade: 5}\n", ["parts.blade", "part prompt"]),
    (H + "    parts: {a: x, b: y}\n", ["single geometry", "one part"]),
    # pinned
    (K + "    pinned: hndle\n", ["pinned: part", "did you mean 'handle'"]),
    (K + "    pinned: [handle, handle]\n", ["pinned[1]", "listed twice"]),
    (K + "    pinned: [null]\n", ["pinned[0]", "part name"]),
    (K + "    pinned: {handle: true}\n", ["pinned", "true, false or a list"]),
    (H + "    pinned: [shell]\n", ["pinned[0]", "the mesh has: body"]),
    # camera and sim blocks
    (H + "camera: {position: [0, 0, 0.2], look_at: [0, 0, 0.2]}\n", ["camera", "must differ"]),
    (H + "camera: {position: [0, 0, 0]}\n", ["camera", "must differ"]),
    (H + "camera: {positon: [1, 1, 1]}\n", ["did you mean 'position'", "missing required key 'position'"]),
    (H + "sim: {grid: 100000}\n", ["sim.grid", "<= 512"]),
    (H + "sim: {grid: 3}\n", ["sim.grid", ">= 4"]),
    (H + "sim: {domain: [-1, -1, 0, 1, 1, 1]}\n", ["sim.domain", "[[xmin, ymin, zmin], [xmax, ymax, zmax]]"]),
    (H + "sim: {domain: [[0, 0], [1, 1]]}\n", ["sim.domain[0]", "3 numbers"]),
    (H + "sim: {domain: [null, [1, 1, 1]]}\n", ["sim.domain[0]"]),
    (H + "sim: {domain: {min: [0, 0, 0], max: [1, 1, 1]}}\n", ["sim.domain"]),
    (H + "sim: {domain: [[0, 0, 0], [1, 0, 1]]}\n", ["max must exceed"]),
    # unknown keys written the way people name them
    (K + "    parts: {blade: {density: 7850}}\n", ["unknown key 'density'", "did you mean 'rho'"]),
    (K + "    parts: {blade: {youngs_modulus: 1e9}}\n", ["did you mean 'E'"]),
    (K + "    parts: {blade: {poisson: 0.3}}\n", ["did you mean 'nu'"]),
    (K + "    fixed: true\n", ["unknown key 'fixed'", "did you mean 'pinned'"]),
    # duplicate names
    ("objects:\n  - &o {name: a, mesh: meshes/cube.stl}\n  - *o\n", ["duplicate object name 'a'"]),
    # mesh files
    (_m("meshes/cloud.ply"), ["objects[0].mesh", "no triangles"]),
    (_m("meshes/verts.obj"), ["objects[0].mesh", "no triangles"]),
    (_m("meshes/zero.obj"), ["objects[0].mesh", "zero surface area"]),
    (_m("meshes/empty.stl"), ["objects[0].mesh", "empty (0 bytes)"]),
    (_m("meshes/trunc.stl"), ["objects[0].mesh", "trunc.stl: "]),
    (_m("meshes/bad.gltf"), ["objects[0].mesh", "not a valid glTF"]),
    (_m("meshes/nobuf.gltf"), ["objects[0].mesh", "missing external buffer", "gltf_buffer_0.bin"]),
    (_m("meshes/folder.glb"), ["objects[0].mesh", "is a folder"]),
    (_m("meshes/Cube.stl"), ["not found", "did you mean 'cube.stl'"]),
    (_m("nowhere/cube.stl"), ["not found", "does not exist"]),
    (_m("~/surely-not-here-3f9a.stl"), ["not found", str(Path.home())]),
    (_m('"meshes/cu\\0be.stl"'), ["objects[0].mesh", "not a usable path"]),
    (_m("x" * 5000 + ".stl"), ["objects[0].mesh", "not a usable path"]),
]


@pytest.mark.parametrize("text, expect", BAD, ids=[f"bad{i}" for i in range(len(BAD))])
def test_messy_bad_inputs_one_line_each(messy, text, expect):
    path = messy / "scene.yaml"
    path.write_text(text)
    scene, probs = read_scene(path)  # must not raise
    assert scene is None and probs, text
    lines = [str(p) for p in probs]
    joined = "\n".join(lines)
    for ln in lines:
        assert "\n" not in ln and ln.startswith(str(path)), ln
        assert "Traceback" not in ln
    for e in expect:
        assert e in joined, joined
    with pytest.raises(InputError):
        load_scene(path)


def test_bad_bytes_and_odd_files(messy):
    def probs_of(name: str, data: bytes) -> list[str]:
        p = messy / name
        p.write_bytes(data)
        return [str(x) for x in read_scene(p)[1]]

    (latin,) = probs_of("latin.yaml", (H + "    prompt: caf\xe9\n").encode("latin-1"))
    assert "not UTF-8" in latin and "latin.yaml:4:" in latin
    assert "binary" in probs_of("bin.yaml", bytes(range(256)) * 4)[0]
    assert "UTF-16" in probs_of("u16.yaml", H.encode("utf-16"))[0]
    (folder_problem,) = [str(x) for x in read_scene(messy / "meshes")[1]]
    assert "is a folder" in folder_problem
    assert "not found" in str(read_scene(messy / "none.yaml")[1][0])
    assert "regular file" in str(read_scene("/dev/null")[1][0])


@pytest.mark.parametrize(
    "text",
    [
        "\ufeff" + H,  # byte order mark
        H.replace("\n", "\r\n"),  # Windows line ends
        H.replace("\n", "\r"),  # old Mac line ends
        "%YAML 1.1\n---\n" + H + "...\n",
        H + "sim: {grid: 0x20, seed: 0o17, fps: 1_000}\n",  # hex, octal, underscores
        H + "sim: {ground: yes}\n",
        H + "sim: {ground: off}\n",
        H + "    pinned: yes\n",
        H + "    scale: [1, 2, 0.5]\n",
        H + "    rotation: [720, -3600, 1e5]\n",
        H + "    parts: {body: {E: 2.0E+11, nu: '0.3', rho: \"7850\"}}\n",
        H + "    parts: {body: {E: +1e4, rho: 1_000}}\n",
        H + "    parts: {body: {E: ' 1e4 '}}\n",
        H + "    prompt: |\n      a rubber\n      cube\n",
        H + "    prompt: a \U0001f986 duck\n",
        H + "sim: {c_max: null, domain: null}\n",
        "objects: [{name: a, mesh: meshes/cube.stl}]\n",
        "objects:\n- name: a\n  mesh: meshes/cube.stl\n  position: [0, 0, 0.1]  # a comment\n",
    ],
)
def test_unusual_but_good_scenes_load(messy, text):
    path = messy / "scene.yaml"
    path.write_bytes(text.encode("utf-8"))  # byte for byte: CR and CRLF line ends stay
    scene, probs = read_scene(path)
    assert not probs, [str(p) for p in probs]
    assert scene.objects[0].name == "a"


def test_numbers_as_users_write_them(messy):
    s = load_scene(
        write(
            messy,
            H + "    parts: {body: {E: 2.0E+11, nu: '0.3', rho: 1_000}}\nsim: {grid: 0x20, ground: yes}\n",
        )
    )
    b = s.objects[0].parts[0]
    assert b.E == pytest.approx(2e11) and b.nu == pytest.approx(0.3) and b.rho == 1000.0
    assert s.sim.grid == 32 and s.sim.ground is True


def test_merge_keys_and_anchors(messy):
    text = (
        "objects:\n"
        "  - &base {name: a, mesh: meshes/cube.stl, friction: 0.9, position: [0, 0, 1]}\n"
        "  - <<: *base\n"
        "    name: b\n"
        "  - <<: [*base]\n"
        "    name: c\n"
        "    friction: 0.1\n"
    )
    s = load_scene(write(messy, text))
    a, b, c = s.objects
    assert (b.name, b.friction, b.position) == ("b", 0.9, (0.0, 0.0, 1.0))
    assert (c.name, c.friction) == ("c", 0.1)


def test_alias_bomb_is_refused_quickly(messy):
    text = 'a: &a ["x","x","x","x","x","x","x","x","x"]\n'
    prev = "a"
    for n in "bcdefghi":
        text += f"{n}: &{n} [" + ",".join([f"*{prev}"] * 9) + "]\n"
        prev = n
    probs = problems(write(messy, text + "objects: *i\n"))
    assert any("expands to more than" in p for p in probs)


def test_unusual_meshes_give_their_parts(messy):
    def names(mesh: str, extra: str = "") -> list[str]:
        s = load_scene(write(messy, _m(mesh, extra)))
        return sorted(p.name for p in s.objects[0].parts)

    assert names("meshes/nested.glb", "    parts: {blade: x, handle: y}\n    pinned: [handle]\n") == [
        "blade",
        "handle",
    ]
    assert names("meshes/og.obj", "    parts: {blade: x, handle: y}\n") == [
        "blade",
        "handle",
    ]  # o + g: the groups
    assert names("meshes/ext/model.gltf", "    parts: {blade: x, handle: y}\n") == ["blade", "handle"]
    assert names("meshes/cube.ply", "    parts: {shell: rubber}\n") == ["shell"]
    assert names("meshes/ascii.stl", "    pinned: [body]\n") == []  # single part 'body', even in ASCII STL
    abs_mesh = str((messy / "meshes" / "cube.stl").resolve())
    assert load_scene(write(messy, _m(abs_mesh))).objects[0].mesh == Path(abs_mesh)


def test_single_part_pin_by_name(messy):
    s = load_scene(write(messy, K + "    pinned: handle\n"))
    assert s.objects[0].pinned == ("handle",)


def test_unexpected_errors_inside_mesh_inspection_become_problems(messy, monkeypatch):
    import engine.loader as loader

    def boom(path):
        raise RuntimeError("something deep inside trimesh\nwith two lines")

    monkeypatch.setattr(loader, "part_names", boom)
    loader._NAMES_CACHE.clear()
    (p,) = read_scene(write(messy, H))[1]
    assert p.field == "objects[0].mesh" and "RuntimeError" in p.message and "\n" not in str(p)
    loader._NAMES_CACHE.clear()


def test_unexpected_errors_anywhere_become_problems(messy, monkeypatch):
    import engine.loader as loader

    def boom(*a, **k):
        raise ZeroDivisionError("oops")

    monkeypatch.setattr(loader, "_read_scene", boom)
    scene, (p,) = read_scene(write(messy, H))
    assert scene is None and "ZeroDivisionError" in str(p)


def test_unreadable_mesh_file(messy, monkeypatch):
    import engine.loader as loader

    monkeypatch.setattr(loader.os, "access", lambda *a, **k: False)
    (p,) = read_scene(write(messy, H))[1]
    assert "permission denied" in p.message


def test_scene_never_comes_back_empty(messy):
    s, probs = read_scene(write(messy, "objects:\n  - {name: null, mesh: meshes/cube.stl}\n"))
    assert s is None and probs
