"""Meshes as assets come: glTF node hierarchies, instancing and unnamed primitives, OBJ groups,
STL/PLY/OFF/3MF single parts, the up axis and `size`, and `physchoreo mesh`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from app.mesh_cmd import describe, guess_units, report_text, run_mesh
from engine.loader import read_scene
from engine.meshes import load_object_mesh, part_names
from engine.scene import ObjectSpec

from .mesh_fixtures import knife_parts, write_glb, write_obj_groups


def _gltf_with_hierarchy(folder: Path) -> Path:
    """A .gltf: a named parent 'car' (translated) with an unnamed child instancing mesh 0, a
    node 'wheel' with mesh 0 (instancing), an unnamed node whose mesh has two primitives."""
    s = trimesh.Scene()
    s.add_geometry(trimesh.creation.box((1, 1, 1)), node_name="wheel", geom_name="wheelmesh")
    s.add_geometry(trimesh.creation.icosphere(radius=0.5), node_name="body", geom_name="bodymesh")
    files = trimesh.exchange.gltf.export_gltf(s)
    doc = json.loads(files.pop("model.gltf"))
    body = next(i for i, n in enumerate(doc["nodes"]) if n.get("name") == "body")
    doc["nodes"][body].pop("name")  # unnamed node ...
    for m in doc["meshes"]:
        m.pop("name", None)  # ... with an unnamed mesh of two primitives
    mesh_of_body = doc["nodes"][body]["mesh"]
    wheel_mesh = next(n["mesh"] for n in doc["nodes"] if n.get("name") == "wheel")
    doc["meshes"][mesh_of_body]["primitives"].append(dict(doc["meshes"][wheel_mesh]["primitives"][0]))
    child = len(doc["nodes"])
    doc["nodes"].append({"mesh": wheel_mesh, "translation": [3, 0, 0]})
    doc["nodes"].append({"name": "car", "children": [child], "translation": [0, 0, 5]})
    doc["scenes"][0]["nodes"].append(child + 1)
    path = folder / "car.gltf"
    path.write_text(json.dumps(doc))
    for k, v in files.items():
        (folder / k).write_bytes(v)
    return path


def test_gltf_hierarchy_instancing_and_readable_names(tmp_path):
    path = _gltf_with_hierarchy(tmp_path)
    names = part_names(path)
    assert len(names) == 4 and len(set(names)) == 4
    assert "wheel" in names
    # no random hashes: every generated name is node<index> or <owner>_<primitive index>
    assert all(n == "wheel" or n.startswith("node") for n in names), names
    prims = sorted(n for n in names if n.count("_") == 1 and n.split("_")[1].isdigit())
    assert len(prims) == 2 and prims[0].endswith("_0") and prims[1].endswith("_1")
    om = load_object_mesh(ObjectSpec(name="car", mesh=path, up="z"))
    centres = {n: p.bounds.mean(axis=0) for n, p in zip(om.part_names, om.parts, strict=True)}
    # the child of 'car' has its parent's translation (0, 0, 5) and its own (3, 0, 0)
    child = [n for n, c in centres.items() if np.allclose(c, [3, 0, 5], atol=1e-6)]
    assert len(child) == 1
    # the same box is used by two nodes (instancing): two parts, at different places
    boxes = [n for n, p in zip(om.part_names, om.parts, strict=True) if len(p.faces) == 12]
    assert len(boxes) == 3  # wheel, the child of car, and the second primitive


def test_gltf_default_up_is_y_and_up_z_keeps_the_file(tmp_path):
    tall = trimesh.creation.box((0.1, 0.1, 0.4))  # tall along the file's z
    raw = write_glb(tmp_path / "raw.glb", {"post": tall}, y_up=False)
    as_y = load_object_mesh(ObjectSpec(name="a", mesh=raw))
    as_z = load_object_mesh(ObjectSpec(name="a", mesh=raw, up="z"))
    assert as_y.bounds[1][1] - as_y.bounds[0][1] == pytest.approx(0.4)  # file z -> world -y
    assert as_z.bounds[1][2] - as_z.bounds[0][2] == pytest.approx(0.4)
    # a y-up file (as glTF specifies) stands up with the default
    yup = write_glb(tmp_path / "yup.glb", {"post": tall})
    om = load_object_mesh(ObjectSpec(name="a", mesh=yup))
    assert om.bounds[1][2] - om.bounds[0][2] == pytest.approx(0.4)


def test_up_is_applied_before_rotation(tmp_path):
    tall = trimesh.creation.box((0.1, 0.1, 0.4))
    yup = write_glb(tmp_path / "yup.glb", {"post": tall})
    om = load_object_mesh(ObjectSpec(name="a", mesh=yup, rotation=(0.0, 90.0, 0.0)))
    ext = om.bounds[1] - om.bounds[0]
    assert ext[0] == pytest.approx(0.4)  # stood up first, then turned about y onto its side


def test_other_formats_default_z_up_and_one_part(tmp_path):
    tall = trimesh.creation.box((0.1, 0.1, 0.4))
    for ext in ("stl", "ply", "off", "obj"):
        p = tmp_path / f"post.{ext}"
        tall.export(p)
        assert part_names(p) == ["body"], ext
        om = load_object_mesh(ObjectSpec(name="a", mesh=p))
        assert om.bounds[1][2] - om.bounds[0][2] == pytest.approx(0.4, rel=1e-5), ext


def test_3mf_where_trimesh_reads_it(tmp_path):
    p = tmp_path / "post.3mf"
    try:
        trimesh.creation.box((0.1, 0.1, 0.4)).export(p)
        trimesh.load_scene(p)
    except Exception as exc:  # pragma: no cover - depends on trimesh's optional 3MF support
        pytest.skip(f"trimesh cannot write or read 3MF here: {exc}")
    names = part_names(p)
    assert len(names) == 1
    om = load_object_mesh(ObjectSpec(name="a", mesh=p))
    assert np.max(om.bounds[1] - om.bounds[0]) == pytest.approx(0.4, rel=1e-4)


def test_obj_groups_are_parts(tmp_path):
    p = write_obj_groups(tmp_path / "k.obj", knife_parts())
    assert sorted(part_names(p)) == ["blade", "handle"]


def test_size_scales_the_longest_side(tmp_path):
    p = tmp_path / "mm.stl"
    trimesh.creation.box((300.0, 100.0, 50.0)).export(p)  # millimetres
    om = load_object_mesh(ObjectSpec(name="a", mesh=p, size=0.3))
    ext = om.bounds[1] - om.bounds[0]
    assert ext == pytest.approx([0.3, 0.1, 0.05])


def _scene_file(tmp_path, obj_lines: str) -> Path:
    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "c.stl")
    p = tmp_path / "s.yaml"
    p.write_text("objects:\n  - name: c\n    mesh: c.stl\n" + obj_lines)
    return p


def test_size_and_scale_together_is_one_clear_problem(tmp_path):
    sc, probs = read_scene(_scene_file(tmp_path, "    size: 0.3\n    scale: 2\n"))
    assert sc is None and len(probs) == 1
    line = probs[0].format() if hasattr(probs[0], "format") else str(probs[0])
    assert "size" in line and "scale" in line and "not both" in line


@pytest.mark.parametrize(
    "lines, ok",
    [
        ("    up: y\n", True),
        ("    up: Z\n", True),
        ("    up: x\n", False),
        ("    size: 0\n", False),
        ("    size: -1\n", False),
        ("    size: 0.25\n", True),
    ],
)
def test_up_and_size_values(tmp_path, lines, ok):
    sc, probs = read_scene(_scene_file(tmp_path, lines))
    assert (sc is not None) == ok, probs
    if ok:
        o = sc.objects[0]
        assert o.up_axis in ("y", "z")


def test_mesh_command_describes_parts_units_and_lines(tmp_path, capsys):
    p = write_glb(tmp_path / "knife.glb", knife_parts())
    d = describe(p)
    assert d["up"] == "y" and sorted(q["name"] for q in d["parts"]) == ["blade", "handle"]
    assert all(q["closed"] for q in d["parts"]) and d["triangles"] == 24
    assert d["units"] == "metres" and d["size_m"] == pytest.approx(0.26, rel=1e-3)
    text = report_text(d)
    for s in ("blade", "handle", "up: y", "size: 0.26", "parts:"):
        assert s in text
    # millimetres are recognised and the size line gives metres
    mm = tmp_path / "part.stl"
    trimesh.creation.box((1200.0, 400.0, 300.0)).export(mm)
    d = describe(mm)
    assert d["units"] == "millimetres" and d["size_m"] == pytest.approx(1.2)
    assert guess_units(0.3)[0] == "metres" and guess_units(30, ".obj")[0] == "centimetres"
    assert guess_units(30, ".stl")[0] == "millimetres" and guess_units(900, ".glb")[0] == "millimetres"


def test_mesh_command_exit_codes(tmp_path, capsys):
    class A:
        up = None
        name = None

    a = A()
    a.file = str(tmp_path / "missing.obj")
    assert run_mesh(a) == 2
    err = capsys.readouterr().err
    assert "missing.obj" in err and "not found" in err and len(err.strip().splitlines()) == 1
    (tmp_path / "e.stl").write_bytes(b"")
    a.file = str(tmp_path / "e.stl")
    assert run_mesh(a) == 2
    assert "empty" in capsys.readouterr().err
    p = write_glb(tmp_path / "k.glb", knife_parts())
    a.file = str(p)
    assert run_mesh(a) == 0
    assert "scene lines" in capsys.readouterr().out


def test_bundled_meshes_are_y_up_and_stand_up():
    root = Path(__file__).resolve().parents[2] / "assets" / "meshes"
    duck = load_object_mesh(ObjectSpec(name="duck", mesh=root / "duck.glb"))
    head = duck.parts[duck.part_names.index("head")]
    body = duck.parts[duck.part_names.index("body")]
    assert head.bounds.mean(axis=0)[2] > body.bounds.mean(axis=0)[2] + 0.03  # head on top
