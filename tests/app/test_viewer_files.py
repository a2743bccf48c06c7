"""The viewer's saves keep the user's files: only the edited values change in the scene YAML
(comments, blank lines, key order, quoting and flow mappings stay), prompts with quotes, colons
or '#' are quoted so that they read back, and the timeline keeps its comments where it can."""

from __future__ import annotations

import difflib
import shutil
from pathlib import Path

import pytest

from app.viewer import files
from app.viewer.yamledit import YamlText, format_scalar
from engine.yamlio import load_yaml
from tests.app.viewer_util import ASSETS

COMMENTED = """\
# A scene with comments everywhere.

objects:   # what falls
  # the cube first
  - name: jelly
    mesh: jelly.glb   # the bundled cube
    prompt: "a wobbly jelly"  # double-quoted on purpose
    parts:
      body: a soft rubber block # inline after a plain value


  # between the objects (two blank lines above)
  - name: block
    mesh: jelly.glb
    parts:
      body: {prompt: an oak block, material: rigid, E: 1.0e10, nu: 0.3, rho: 700}   # flow map
    position: [0.3, 0.0, 0.08]
    scale: 0.5
sim:
  duration: 0.25   # s
  fps: 24
  grid: 20
  domain: [[-0.3, -0.3, 0.0], [0.5, 0.3, 0.4]]
  c_max: 30.0
# trailing comment
"""


@pytest.fixture
def commented(tmp_path) -> Path:
    shutil.copy(ASSETS / "meshes" / "jelly.glb", tmp_path / "jelly.glb")
    p = tmp_path / "scene.yaml"
    p.write_text(COMMENTED)
    return p


def _changed_lines(a: str, b: str) -> list[tuple[str, str]]:
    """(old line, new line) for each replaced line; fails on inserted or removed lines."""
    out = []
    for tag, i1, i2, j1, j2 in difflib.SequenceMatcher(None, a.splitlines(), b.splitlines()).get_opcodes():
        if tag == "equal":
            continue
        assert tag == "replace" and i2 - i1 == j2 - j1, (tag, a.splitlines()[i1:i2], b.splitlines()[j1:j2])
        out += list(zip(a.splitlines()[i1:i2], b.splitlines()[j1:j2], strict=True))
    return out


def _without(data: dict, *edits) -> dict:
    import copy

    d = copy.deepcopy(data)
    for path, v in edits:
        node = d
        for k in path[:-1]:
            node = node[k]
        node[path[-1]] = v
    return d


def test_prompt_edit_changes_only_that_value(commented):
    before, _ = load_yaml(commented)
    assert files.save_scene_prompts(
        commented, {"jelly": "a wobbly jelly"}, {"jelly/body": "a soft gelatin jelly"}
    )
    text = commented.read_text()
    assert _changed_lines(COMMENTED, text) == [
        (
            "      body: a soft rubber block # inline after a plain value",
            "      body: a soft gelatin jelly # inline after a plain value",
        )
    ]
    after, _ = load_yaml(commented)
    assert after == _without(before, (("objects", 0, "parts", "body"), "a soft gelatin jelly"))
    # nothing differs now: the file is not touched
    assert not files.save_scene_prompts(commented, {}, {"jelly/body": "a soft gelatin jelly"})
    assert commented.read_text() == text


def test_flow_map_and_quoted_prompts_keep_their_style(commented):
    tricky = 'a "hard" oak: grade #1'
    files.save_scene_prompts(commented, {"jelly": "it's a jelly"}, {"block/body": tricky})
    text = commented.read_text()
    changes = _changed_lines(COMMENTED, text)
    assert len(changes) == 2
    assert changes[0][1] == '    prompt: "it\'s a jelly"  # double-quoted on purpose'
    assert changes[1][1].startswith("      body: {prompt: ") and changes[1][1].endswith(
        ", material: rigid, E: 1.0e10, nu: 0.3, rho: 700}   # flow map"
    )
    data, _ = load_yaml(commented)
    assert data["objects"][1]["parts"]["body"]["prompt"] == tricky
    assert data["objects"][0]["prompt"] == "it's a jelly"
    from engine.loader import load_scene

    scene = load_scene(commented)
    assert scene.object("block").part("body").prompt == tricky
    assert scene.object("block").part("body").E == 1.0e10


def test_missing_keys_are_inserted_as_lines(commented):
    files.save_scene_prompts(commented, {"block": "a wooden block"}, {})
    text = commented.read_text()
    a, b = COMMENTED.splitlines(), text.splitlines()
    # exactly one line added, at the block's key indentation, after its last line
    assert len(b) == len(a) + 1
    i = b.index("    prompt: a wooden block")
    assert b[:i] + b[i + 1 :] == a and b[i - 1] == "    scale: 0.5"
    assert load_yaml(commented)[0]["objects"][1]["prompt"] == "a wooden block"


@pytest.mark.parametrize(
    "prompt",
    [
        'say "hi"',
        "it's",
        "a: b",
        "a #1 pick",
        "#hashtag",
        "yes",
        "1e4",
        "null",
        "- dash",
        "[x]",
        "{a}",
        "  spaced  ",
        "tab\there",
        "ünïcödé ✓",
        "%percent",
        "@at",
        "`tick`",
        "a, b",
        "key: value # c",
    ],
)
def test_prompt_text_round_trips(tmp_path, prompt):
    for flow in (False, True):
        src = "x: {p: old, q: 1}  # c\n" if flow else "x:\n  p: old  # c\n  q: 1\n"
        doc = YamlText(src)
        doc.set(("x", "p"), prompt)
        (tmp_path / "a.yaml").write_text(doc.text)
        data, _ = load_yaml(tmp_path / "a.yaml")
        assert data == {"x": {"p": prompt, "q": 1}}, doc.text
        assert doc.text.endswith("# c\n" if flow else "  q: 1\n")
    assert format_scalar("plain words") == "plain words"


def test_new_keys_and_mappings_are_created(tmp_path):
    src = "a:\n  b: 1   # keep\n  c:\n    - 1\n    - 2\n# tail\nd:\ne: {}\n"
    doc = YamlText(src)
    doc.set(("a", "n", "m"), "deep")
    doc.set(("d", "k"), "v")
    doc.set(("e", "k"), "w")
    (tmp_path / "a.yaml").write_text(doc.text)
    data, _ = load_yaml(tmp_path / "a.yaml")
    assert data == {"a": {"b": 1, "c": [1, 2], "n": {"m": "deep"}}, "d": {"k": "v"}, "e": {"k": "w"}}
    assert "  b: 1   # keep\n" in doc.text and "# tail\n" in doc.text
    assert "  n:\n    m: deep\n" in doc.text
    with pytest.raises(KeyError):
        doc.set(("a", "b", "x"), "no: b is a value")


def test_studio_saves_keep_scene_comments(commented):
    from app.viewer.studio import Studio
    from tests.app.test_viewer import _counting_predictor

    st = Studio(commented, predictor=_counting_predictor([]))
    st.set_prompt("jelly/body", "a jelly: soft # really")
    text = commented.read_text()
    assert [new for _, new in _changed_lines(COMMENTED, text)] == [
        "      body: 'a jelly: soft # really' # inline after a plain value"
    ]
    assert Studio(commented, predictor=_counting_predictor([])).part_prompts["jelly/body"] == (
        "a jelly: soft # really"
    )


TIMELINE = """\
# my timeline
# (hand-written)
keyframes:   # in time order
  # soften the jelly early
  - t: 0.1   # early
    target: jelly/body
    set: {E: 2e4}
    tau: 0.02

  # a kick upwards
  - t: 0.2
    target: jelly
    impulse: [0, 0, 1]   # up
# end of file
"""


def test_timeline_keeps_comments(tmp_path):
    p = tmp_path / "s.timeline.yaml"
    p.write_text(TIMELINE)
    old = files.load_timeline_data(p)
    files.save_timeline_data(p, old)
    assert p.read_text() == TIMELINE  # unchanged keyframes: the file as it was
    new = [old[0], {"t": 0.15, "target": "*", "gravity": [0, 0, -1.0]}, old[1]]
    files.save_timeline_data(p, new)
    text = p.read_text()
    assert files.load_timeline_data(p) == new
    for line in TIMELINE.splitlines():
        assert line in text.splitlines()
    # an edited keyframe keeps the comment lines above it; a deleted one takes its own along
    edited = {"t": 0.2, "target": "jelly", "impulse": [0, 0, 2.0]}
    files.save_timeline_data(p, [edited])
    text = p.read_text()
    assert files.load_timeline_data(p) == [edited]
    assert "# a kick upwards" in text and "# soften" not in text and "# early" not in text
    assert text.startswith("# my timeline\n# (hand-written)\nkeyframes:   # in time order\n")
    assert text.endswith("# end of file\n")
    files.save_timeline_data(p, [])
    assert files.load_timeline_data(p) == [] and "# end of file" in p.read_text()
    # a new file gets the header
    q = tmp_path / "new.timeline.yaml"
    files.save_timeline_data(q, new)
    assert q.read_text().startswith("# PhysChoreo timeline") and files.load_timeline_data(q) == new
