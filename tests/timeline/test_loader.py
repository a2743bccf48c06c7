"""Timeline validation: one test per kind of bad input, plus the good file and its model."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from engine.yamlio import InputError
from timeline import load_timeline, timeline_to_data, validate_timeline
from timeline.loader import parse_timeline, read_timeline

from .tl_util import two_blocks, write

ROOT = Path(__file__).resolve().parents[2]
TARGETS = {"jelly": ["bottom", "top"], "block": ["body"]}


def problems(tmp_path, text, scene=None):
    if scene is None:
        _, _, scene = two_blocks()
    return [str(p) for p in validate_timeline(write(tmp_path, text), scene)]


def one(tmp_path, text, *needles, scene=None):
    out = problems(tmp_path, text, scene)
    assert len(out) >= 1, out
    joined = "\n".join(out)
    for n in needles:
        assert n in joined, joined
    return out


GOOD = """
keyframes:
  - t: 0.5
    target: jelly/top
    region: surface
    set: {E: 1.0e4, nu: 0.3, rho: 500, material: fluid}
    tau: 0.05
  - t: 1.0
    target: jelly
    impulse: [0, 0, 3]
  - t: [0.2, 1.5]
    target: "*"
    acceleration: [2, 0, 0]
  - t: 0.8
    gravity: [0, 0, -1.0]
  - t: 1.2
    target: block
    pinned: false
  - when: {contact: ground}
    target: jelly
    set: {material: fluid}
  - when: {contact: block}
    target: jelly/bottom
    acceleration: [0, 0, 5]
    duration: 0.1
"""


def test_good_timeline_loads(tmp_path):
    p, f, s = two_blocks()
    tl = load_timeline(write(tmp_path, GOOD), s)
    assert len(tl) == 7 and tl.warnings == ()
    k = tl.keyframes
    assert (
        k[0].target == "jelly/top"
        and k[0].region == "surface"
        and k[0].sets == {"E": 1e4, "nu": 0.3, "rho": 500}
    )
    assert k[0].material == "fluid" and k[0].tau == 0.05
    assert k[2].t == 0.2 and k[2].t_end == 1.5 and k[2].target == "*"
    assert k[3].gravity == (0.0, 0.0, -1.0) and k[3].tau == 0.0
    assert k[5].when is not None and k[5].when.contact == "ground" and k[5].t is None
    assert k[6].duration == 0.1
    assert tl.materials_used() == {"fluid"}
    # round trip through the YAML-ready mapping
    tl2, pr, _ = parse_timeline(timeline_to_data(tl), None, "x.yaml", TARGETS, 2.0)
    assert not pr and [a.content_key() for a in tl2.keyframes] == [b.content_key() for b in tl.keyframes]


def test_numbers_as_users_write_them(tmp_path):
    p, f, s = two_blocks()
    tl = load_timeline(write(tmp_path, "keyframes:\n  - t: 5e-1\n    target: jelly\n    set: {E: 2E5}\n"), s)
    assert tl.keyframes[0].t == 0.5 and tl.keyframes[0].E == 2e5


def test_empty_file_is_an_empty_timeline(tmp_path):
    p, f, s = two_blocks()
    assert len(load_timeline(write(tmp_path, ""), s)) == 0
    assert len(load_timeline(write(tmp_path, "keyframes: []\n"), s)) == 0


def test_unknown_target_lists_known_and_suggests(tmp_path):
    out = one(
        tmp_path,
        "keyframes:\n  - t: 0.1\n    target: jely/top\n    impulse: [0, 0, 1]\n",
        "unknown target 'jely/top'",
    )
    assert (
        "did you mean 'jelly/top'" in out[0]
        and "known targets: *, jelly, jelly/bottom, jelly/top, block" in out[0]
    )
    assert ":3:" in out[0] and "keyframes[0].target" in out[0]


def test_unknown_part_of_known_object(tmp_path):
    text = "keyframes:\n  - t: 0.1\n    target: jelly/handle\n    impulse: [0, 0, 1]\n"
    one(tmp_path, text, "unknown target", scene=TARGETS)
    # parts given by the particle set (authoritative) are checked too
    p, f, s = two_blocks()
    _, pr, _ = read_timeline(write(tmp_path, text), s, p)
    assert pr and "known targets: *, jelly, jelly/bottom, jelly/top, block, block/body" in str(pr[0])


def test_negative_time(tmp_path):
    one(
        tmp_path,
        "keyframes:\n  - t: -0.1\n    target: jelly\n    impulse: [0, 0, 1]\n",
        "keyframes[0].t",
        ">= 0",
    )


def test_time_past_duration_is_an_error(tmp_path):
    one(
        tmp_path,
        "keyframes:\n  - t: 2.5\n    target: jelly\n    impulse: [0, 0, 1]\n",
        "after the scene's duration (2 s)",
    )
    one(tmp_path, "keyframes:\n  - t: [2.5, 3]\n    target: jelly\n    acceleration: [0, 0, 1]\n", "duration")


def test_interval_may_end_after_duration(tmp_path):
    assert (
        problems(tmp_path, "keyframes:\n  - t: [1.5, 3]\n    target: jelly\n    acceleration: [0, 0, 1]\n")
        == []
    )


def test_bad_interval(tmp_path):
    one(
        tmp_path,
        "keyframes:\n  - t: [0.5, 0.2]\n    target: jelly\n    acceleration: [1, 0, 0]\n",
        "end after it starts",
    )
    one(
        tmp_path,
        "keyframes:\n  - t: [0.1, 0.2, 0.3]\n    target: jelly\n    acceleration: [1, 0, 0]\n",
        "interval",
    )
    one(
        tmp_path,
        "keyframes:\n  - t: [0.1, 0.2]\n    target: jelly\n    set: {E: 1e4}\n",
        "acceleration, gravity, pinned only",
    )
    one(
        tmp_path,
        "keyframes:\n  - t: [0.1, 0.2]\n    target: jelly\n    impulse: [1, 0, 0]\n",
        "not to impulse",
    )


@pytest.mark.parametrize(
    "setv, needle",
    [
        ("{E: 0}", "E: must be > 0"),
        ("{E: -1e4}", "E: must be > 0"),
        ("{nu: 0.5}", "nu: must be > -1 and < 0.5"),
        ("{nu: 0.7}", "nu: must be > -1 and < 0.5"),
        ("{nu: -1}", "nu: must be > -1"),
        ("{rho: 0}", "rho: must be > 0"),
        ("{rho: -5}", "rho: must be > 0"),
        ("{E: .nan}", "finite"),
        ("{E: .inf}", "finite"),
    ],
)
def test_invalid_values(tmp_path, setv, needle):
    one(tmp_path, f"keyframes:\n  - t: 0.1\n    target: jelly\n    set: {setv}\n", needle)


def test_unknown_material_lists_the_six(tmp_path):
    out = one(
        tmp_path,
        "keyframes:\n  - t: 0.1\n    target: jelly\n    set: {material: liquid}\n",
        "unknown material 'liquid'",
    )
    assert "allowed: elastic, plastic, metal, sand, fluid, rigid" in out[0]


def test_unknown_keys(tmp_path):
    one(
        tmp_path,
        "keyframes:\n  - t: 0.1\n    target: jelly\n    impulse: [0, 0, 1]\n    impuls: 2\n",
        "unknown key 'impuls'",
    )
    one(
        tmp_path,
        "keyframes:\n  - t: 0.1\n    target: jelly\n    set: {E: 1e4, young: 3}\n",
        "unknown key 'young'",
    )
    one(tmp_path, "keyframe:\n  - t: 0.1\n", "unknown key 'keyframe'", "did you mean 'keyframes'")
    one(
        tmp_path,
        "keyframes:\n  - when: {contact: ground, after: 1}\n    target: jelly\n    pinned: true\n",
        "unknown key 'after'",
    )


def test_contradictory_keyframes(tmp_path):
    text = (
        "keyframes:\n  - t: 0.4\n    target: jelly\n    set: {E: 1e4}\n"
        "  - t: 0.4\n    target: jelly\n    set: {E: 2e4}\n"
    )
    out = one(tmp_path, text, "contradicts keyframes[0] (line 2)", "E (10000 vs 20000)")
    assert "keyframes[1]" in out[0]
    one(
        tmp_path,
        text.replace(
            "E: 2e4",
            "material: sand}\n    tau: 0.1\n  - t: 0.4\n    target: jelly\n    set: {material: fluid",
        ),
        "material (sand vs fluid)",
    )
    grav = "keyframes:\n  - t: 0.4\n    gravity: [0, 0, -1]\n  - t: 0.4\n    gravity: [0, 0, -2]\n"
    one(tmp_path, grav, "gravity")
    pins = (
        "keyframes:\n  - t: 0.4\n    target: block\n    pinned: true\n"
        "  - t: 0.4\n    target: block\n    pinned: false\n"
    )
    one(tmp_path, pins, "pinned (True vs False)")
    ev = (
        "keyframes:\n  - when: {contact: ground}\n    target: jelly\n    set: {rho: 10}\n"
        "  - when: {contact: ground}\n    target: jelly\n    set: {rho: 20}\n"
    )
    one(tmp_path, ev, "contradicts", "when contact ground")


def test_not_contradictory(tmp_path):
    kf = "  - t: 0.4\n    target: jelly\n    set: {E: 1e4}\n"
    same = "keyframes:\n" + kf + kf
    assert problems(tmp_path, same) == []
    other_time = same.replace(
        "t: 0.4\n    target: jelly\n    set: {E: 1e4}\n", "t: 0.5\n    target: jelly\n    set: {E: 2e4}\n", 1
    )
    assert problems(tmp_path, other_time) == []
    specific = (
        "keyframes:\n  - t: 0.4\n    target: '*'\n    set: {E: 1e4}\n"
        "  - t: 0.4\n    target: jelly\n    set: {E: 2e4}\n"
    )
    assert problems(tmp_path, specific) == []  # the more specific target wins, by design
    regions = (
        "keyframes:\n  - t: 0.4\n    target: jelly\n    region: surface\n    set: {E: 1e4}\n"
        "  - t: 0.4\n    target: jelly\n    region: interior\n    set: {E: 2e4}\n"
    )
    assert problems(tmp_path, regions) == []


def test_wrong_types(tmp_path):
    one(tmp_path, "keyframes:\n  - t: soon\n    target: jelly\n    impulse: [0, 0, 1]\n", "must be a number")
    one(tmp_path, "keyframes:\n  - t: 0.5\n    target: jelly\n    impulse: 3\n", "list of 3 numbers")
    one(tmp_path, "keyframes:\n  - t: 0.5\n    target: jelly\n    impulse: [0, up, 1]\n", "must be a number")
    one(tmp_path, "keyframes:\n  - t: 0.5\n    target: jelly\n    pinned: 1\n", "true or false")
    one(tmp_path, "keyframes:\n  - t: 0.5\n    target: 3\n    pinned: true\n", "target")
    one(tmp_path, "keyframes:\n  - t: 0.5\n    target: jelly\n    set: 1e4\n", "set: must be a mapping")
    one(
        tmp_path,
        "keyframes:\n  - t: 0.5\n    target: jelly\n    set: {E: 1e4}\n    tau: fast\n",
        "tau: must be a number",
    )
    one(
        tmp_path,
        "keyframes:\n  - t: 0.5\n    target: jelly\n    region: outside\n    set: {E: 1e4}\n",
        "unknown region",
        "all, surface, interior",
    )
    one(tmp_path, "keyframes: {t: 1}\n", "must be a list")
    one(tmp_path, "- t: 1\n", "must be a mapping")
    one(tmp_path, "keyframes:\n  - 0.5\n", "each keyframe must be a mapping")
    one(
        tmp_path,
        "keyframes:\n  - t: 0.5\n    target: jelly\n    set: {E: 1e4}\n    tau: -1\n",
        "tau: must be >= 0",
    )


def test_missing_or_both_t_and_when(tmp_path):
    one(tmp_path, "keyframes:\n  - target: jelly\n    impulse: [0, 0, 1]\n", "missing t", "or when")
    one(
        tmp_path,
        "keyframes:\n  - t: 0.2\n    when: {contact: ground}\n    target: jelly\n    impulse: [0, 0, 1]\n",
        "not both",
    )


def test_bad_events(tmp_path):
    one(
        tmp_path,
        "keyframes:\n  - when: {contact: lava}\n    target: jelly\n    impulse: [0, 0, 1]\n",
        "unknown contact 'lava'",
        "ground, jelly, block",
    )
    one(
        tmp_path,
        "keyframes:\n  - when: {contact: jelly}\n    target: jelly/top\n    impulse: [0, 0, 1]\n",
        "cannot touch itself",
    )
    one(
        tmp_path,
        "keyframes:\n  - when: ground\n    target: jelly\n    impulse: [0, 0, 1]\n",
        "when: must be a mapping",
    )
    one(tmp_path, "keyframes:\n  - when: {contact: ground}\n    gravity: [0, 0, 0]\n", "give a time t")


def test_keyframe_without_action_and_gravity_with_target(tmp_path):
    one(tmp_path, "keyframes:\n  - t: 0.2\n    target: jelly\n", "does nothing")
    one(tmp_path, "keyframes:\n  - t: 0.2\n    target: jelly\n    gravity: [0, 0, 0]\n", "gravity is global")


def test_extreme_values_are_limited_with_a_warning(tmp_path):
    p, f, s = two_blocks()
    text = "keyframes:\n  - t: 0.2\n    target: jelly\n    set: {nu: 0.49999, rho: 1e-6, E: 1e-9}\n"
    tl, pr, warns = read_timeline(write(tmp_path, text), s)
    assert pr == [] and len(warns) == 3
    k = tl.keyframes[0]
    assert k.nu == pytest.approx(0.499) and k.rho == pytest.approx(1e-2) and k.E == pytest.approx(1e-3)
    assert any("limited to 0.499" in w for w in warns)


def test_all_problems_reported_at_once_with_lines(tmp_path):
    text = "keyframes:\n  - t: -1\n    target: nope\n    set: {nu: 0.6}\n  - t: 9\n    impulse: [1, 2]\n"
    out = problems(tmp_path, text)
    assert len(out) == 5
    assert all(":" in o.split(" ")[0] for o in out)  # file:line first


def test_load_raises_input_error(tmp_path):
    p, f, s = two_blocks()
    with pytest.raises(InputError) as ei:
        load_timeline(write(tmp_path, "keyframes:\n  - t: -1\n    target: jelly\n    pinned: true\n"), s)
    assert "keyframes[0].t" in str(ei.value)
    with pytest.raises(InputError):
        load_timeline(tmp_path / "missing.yaml", s)
    with pytest.raises(InputError) as ei:
        load_timeline(write(tmp_path, "keyframes: [\n"), s)
    assert "YAML syntax error" in str(ei.value)


def test_targets_as_mapping_or_names(tmp_path):
    path = write(tmp_path, "keyframes:\n  - t: 0.1\n    target: jelly/top\n    pinned: true\n")
    assert validate_timeline(path, TARGETS) == []
    assert validate_timeline(path, ["*", "jelly", "jelly/top"]) == []
    assert len(validate_timeline(path, ["*", "block"])) == 1


def test_validate_imports_no_heavy_modules():
    code = (
        "import sys\n"
        "from engine.loader import read_scene\n"
        "from timeline import validate_timeline\n"
        "import timeline.loader\n"
        "bad = [m for m in ('taichi', 'torch') if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    r = subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60, check=False
    )
    assert r.returncode == 0, r.stderr
