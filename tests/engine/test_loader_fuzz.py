"""Fuzzing the scene loader: mutated scene files never make it raise, and the CLI never shows a traceback.

Starting from a good scene, hypothesis deletes and inserts characters and lines, swaps lines and
replaces values with awkward YAML (null, .nan, 0x10, yes, [], a huge integer, ...). Every result
must be either a scene or a list of one-line problems naming the file.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from engine.loader import read_scene
from engine.scene import Scene
from engine.yamlio import load_yaml

from .mesh_fixtures import knife_parts, write_glb, write_obj_groups
from .test_loader import GOOD as BASE_GOOD

ROOT = Path(__file__).resolve().parents[2]

# The loader tests' good scene plus a second mesh kind, a user-style number and a fixed domain.
GOOD = (
    BASE_GOOD.lstrip("\n")
    .replace(
        "sim:\n",
        "  - name: cube\n"
        "    mesh: meshes/cube.stl\n"
        "    parts:\n"
        "      body: {material: elastic, E: 2.0E+5, nu: 0.3, rho: 1_000}\n"
        "    scale: [1, 1, 2]\n"
        "  - name: duck\n"
        "    mesh: meshes/knife.obj\n"
        "sim:\n",
        1,
    )
    .replace("  grid: 32\n", "  grid: 32\n  domain: [[-0.5, -0.5, 0.0], [0.5, 0.5, 1.0]]\n", 1)
)

AWKWARD = [
    "null",
    "~",
    "",
    "''",
    '""',
    "yes",
    "no",
    "on",
    "off",
    "true",
    ".nan",
    "-.inf",
    ".inf",
    "0x10",
    "0o17",
    "1e400",
    "-1",
    "0",
    "1e4",
    "2.0E+11",
    "1_000",
    "'1e4'",
    "[]",
    "{}",
    "[1, 2]",
    "[[0, 0, 0]]",
    "{a: 1}",
    "*nope",
    "&a x",
    "!!python/object:os.system ls",
    "!foo 3",
    "- x",
    "x: y: z",
    "'unterminated",
    "[unclosed",
    "1" + "0" * 400,
    "meshes",
    "meshes/knife.glb",
    "/",
    "~/x.stl",
    "caf\u00e9",
    "\t",
    "\U0001f986",
    "?",
    "|",
    ">",
    "%",
    "@",
    "`",
    "<<: *a",
    "---",
    "...",
    "#",
    "a" * 300,
    "[" * 200,
    "-1" + "0" * 5000,
    "1e-300",
    '"meshes/cu\\0be.stl"',
    "x" * 3000 + ".glb",
]
CHARS = st.sampled_from(
    list(":-[]{},&*!|>'\"#%@`?~\t\n ") + list("aZ09._/\\") + ["\u00e9", "\u2028", "\ufeff"]
)


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("fuzz")
    (d / "meshes").mkdir()
    write_glb(d / "meshes" / "knife.glb", knife_parts())
    write_obj_groups(d / "meshes" / "knife.obj", knife_parts())
    trimesh.creation.box((0.1, 0.1, 0.1)).export(d / "meshes" / "cube.stl")
    return d


@st.composite
def mutated(draw) -> str:
    lines = GOOD.splitlines(keepends=True)
    for _ in range(draw(st.integers(1, 4))):
        ops = ["del_chars", "ins_chars", "del_line", "dup_line", "swap", "value", "value", "value", "indent"]
        op = draw(st.sampled_from(ops))
        i = draw(st.integers(0, len(lines) - 1))
        line = lines[i]
        if op == "del_chars" and line:
            a = draw(st.integers(0, len(line) - 1))
            b = draw(st.integers(a, min(len(line), a + 8)))
            lines[i] = line[:a] + line[b:]
        elif op == "ins_chars":
            a = draw(st.integers(0, len(line)))
            lines[i] = line[:a] + "".join(draw(st.lists(CHARS, min_size=1, max_size=4))) + line[a:]
        elif op == "del_line" and len(lines) > 1:
            del lines[i]
        elif op == "dup_line":
            lines.insert(i, line)
        elif op == "swap":
            j = draw(st.integers(0, len(lines) - 1))
            lines[i], lines[j] = lines[j], lines[i]
        elif op == "value" and ":" in line:
            key, _, _ = line.partition(":")
            lines[i] = f"{key}: {draw(st.sampled_from(AWKWARD))}\n"
        elif op == "indent":
            lines[i] = draw(st.sampled_from(["", " ", "  ", "\t", "      "])) + line.lstrip(" ")
    return "".join(lines)


def check(path: Path) -> list[str]:
    scene, problems = read_scene(path)  # must never raise
    assert (scene is None) == bool(problems), (scene, problems)
    if scene is not None:
        assert isinstance(scene, Scene) and scene.objects
        data, _ = load_yaml(path)  # no object is dropped without a problem
        assert len(scene.objects) == len(data["objects"])
        return []
    out = [str(p) for p in problems]
    for ln in out:
        assert "\n" not in ln and "\r" not in ln, ln
        assert ln.startswith(str(path)), ln
        assert "Traceback" not in ln, ln
    return out


@settings(
    max_examples=300,
    deadline=None,
    database=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(text=mutated())
def test_mutated_scenes_never_raise(folder, text):
    path = folder / "fuzz.yaml"
    path.write_text(text, encoding="utf-8")
    check(path)


@settings(
    max_examples=60, deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(data=st.binary(max_size=200), at=st.integers(0, len(GOOD)))
def test_random_bytes_never_raise(folder, data, at):
    path = folder / "bytes.yaml"
    raw = GOOD.encode()
    path.write_bytes(raw[:at] + data + raw[at:])
    check(path)


def test_good_scene_text_is_good(folder):
    path = folder / "good.yaml"
    path.write_text(GOOD)
    assert check(path) == []


CLI_TEXTS = [
    GOOD,
    GOOD.replace("grid: 32", "grid: 1" + "0" * 5000),
    GOOD.replace("objects:", "objects: " + "[" * 400, 1),
    GOOD.replace("E: 1.1e10", "E: .nan").replace("pinned: [handle]", "pinned: {x: [y]}"),
    "\x00\xff garbage",
    GOOD.replace("  - name: cube", "  - null\n  - name: cube").replace("meshes/cube.stl", "meshes"),
]


def _check_cli(path: Path, rc: int, out: str, err: str, good: bool) -> None:
    assert rc in (0, 2), (path, rc, err)
    assert "Traceback" not in err and "Traceback" not in out, err
    assert (rc == 0) == good, err
    for ln in err.strip().splitlines():
        assert ln.startswith(str(path)), ln


def test_cli_exit_codes_in_process(folder, capsys, monkeypatch):
    from app.cli import main

    monkeypatch.setattr(sys, "argv", ["physchoreo"])
    for k, text in enumerate(CLI_TEXTS):
        p = folder / f"cli{k}.yaml"
        p.write_text(text, encoding="utf-8")
        rc = main(["validate", str(p)])
        cap = capsys.readouterr()
        _check_cli(p, rc, cap.out, cap.err, k == 0)


def test_cli_exit_codes_in_a_real_process(folder):
    """Two real `physchoreo validate` runs (started together: each costs an interpreter start)."""
    runs = []
    for k in (0, 5):
        p = folder / f"proc{k}.yaml"
        p.write_text(CLI_TEXTS[k], encoding="utf-8")
        cmd = [sys.executable, "-m", "app.cli", "validate", str(p)]
        runs.append(
            (p, k, subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True))
        )
    for p, k, proc in runs:
        out, err = proc.communicate(timeout=120)
        _check_cli(p, proc.returncode, out, err, k == 0)
