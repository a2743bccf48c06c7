"""What the viewer reads and writes: path checks, the scene's prompts, the timeline, the paint sidecar.

Every write is atomic (app.io). Paths a browser asks for are resolved against the scene's folder
and refused when they leave it (:func:`safe_path`).

The paint sidecar's format and reader live in :mod:`engine.paint`; this module writes it.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from app.io import write_npz_atomic, write_text_atomic
from engine.paint import (  # noqa: F401  (re-exported: the viewer's paint sidecar API)
    PAINT_FORMAT,
    Paint,
    apply_paint,
    load_paint,
    paint_arrays,
    paint_path,
    scene_with_painted,
    transfer_labels,
)
from engine.yamlio import InputError, Problem


def user_error(msg: str, field_: str = "") -> InputError:
    """An InputError with one problem of the viewer (shown in the panel, never a traceback)."""
    return InputError([Problem("viewer", None, field_, msg)])


class PathRefused(InputError):
    """A path a browser asked for lies outside the scene's folder."""


def safe_path(root: str | os.PathLike, requested: str | os.PathLike, what: str = "path") -> Path:
    """`requested` (relative to `root`, or absolute) resolved; raises PathRefused unless it lies
    inside `root` (symlinks resolved, `..` collapsed)."""
    root_p = Path(root).resolve()
    text = str(requested).strip()
    if not text or "\x00" in text:
        raise PathRefused([Problem(what, None, "", "an empty or invalid path")])
    p = Path(text).expanduser()
    p = (p if p.is_absolute() else root_p / p).resolve()
    if p != root_p and not p.is_relative_to(root_p):
        raise PathRefused(
            [Problem(what, None, "", f"refused: {text!r} is outside the scene's folder {root_p}")]
        )
    return p


def default_timeline_path(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE.timeline.yaml beside it (used when no --timeline is given)."""
    p = Path(scene_path)
    return p.with_name(p.stem + ".timeline.yaml")


def default_output_dir(scene_path: str | os.PathLike) -> Path:
    """SCENE.yaml -> SCENE_out/ beside it (rollouts and exports)."""
    p = Path(scene_path)
    return p.with_name(p.stem + "_out")


# ---------------------------------------------------------------------------- paint sidecar
# The sidecar is an input of every command: its reader is engine/paint.py (re-exported above).


def save_paint(path: str | os.PathLike, points, part, part_names, painted: dict[str, str]) -> Path:
    """Write the paint sidecar atomically (format: engine/paint.py)."""
    arrays = paint_arrays(points, part, part_names, painted)
    return write_npz_atomic(path, **arrays)  # type: ignore[arg-type]  # array keys only, never `compressed`


# ---------------------------------------------------------------------------- scene prompts
def _leading_comments(text: str) -> str:
    out = []
    for line in text.splitlines():
        if line.startswith("#"):
            out.append(line)
        else:
            break
    return "\n".join(out) + ("\n" if out else "")


def _write_checked(path: Path, text: str, expect: Any, fallback) -> str:
    """Write `text` to `path` atomically after checking that the project's YAML reader reads it
    as `expect`; if it does not (a file shape the in-place editor does not handle), write
    `fallback()` instead (same data, fewer comments). Returns "kept" or "rewritten"."""
    import tempfile

    from engine.yamlio import load_yaml

    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.check.", suffix=".yaml", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        try:
            got, _ = load_yaml(tmp)
            ok = _plain(got) == _plain(expect)
        except InputError:
            ok = False
    finally:
        os.unlink(tmp)
    write_text_atomic(path, text if ok else fallback())
    return "kept" if ok else "rewritten"


def save_scene_prompts(
    scene_path: str | os.PathLike, object_prompts: dict[str, str | None], part_prompts: dict[str, str]
) -> bool:
    """Write the edited prompts into the scene YAML (atomically). `part_prompts` maps
    "object/part" -> prompt for the mesh's parts. Returns False when nothing differs (the file is
    left as it is). Only the edited values change in the file: each is rewritten in place on its
    line, or a missing key is added as a new line (see :mod:`.yamledit`); comments, blank lines,
    key order, quoting and flow mappings stay as the user wrote them."""
    import copy

    from engine.yamlio import load_yaml

    path = Path(scene_path)
    data, _ = load_yaml(path)
    expect = copy.deepcopy(data)
    edits: list[tuple[tuple, str]] = []  # (YAML path, new text)
    for oi, obj in enumerate(expect.get("objects", []) if isinstance(expect, dict) else []):
        if not isinstance(obj, dict):
            continue
        name = obj.get("name")
        op = ("objects", oi)
        want = object_prompts.get(name) if name in object_prompts else None
        if want is not None and obj.get("prompt") != want:
            obj["prompt"] = want
            edits.append((op + ("prompt",), want))
        for full, prompt in part_prompts.items():
            oname, pname = full.split("/", 1)
            if oname != name:
                continue
            parts = obj.get("parts")
            if parts is None:
                parts = obj["parts"] = {}
            if not isinstance(parts, dict):
                continue  # a broken scene would not have loaded; never guess
            cur = parts.get(pname)
            if isinstance(cur, dict):
                if cur.get("prompt") != prompt:
                    cur["prompt"] = prompt
                    edits.append((op + ("parts", pname, "prompt"), prompt))
            elif cur != prompt:
                parts[pname] = prompt
                edits.append((op + ("parts", pname), prompt))
    return _apply_scene_edits(path, expect, edits)


def save_scene_value(scene_path: str | os.PathLike, ypath: tuple, value: str) -> bool:
    """Set one string value of the scene YAML (e.g. ("sim", "bound")) in place, atomically, as
    `save_scene_prompts` does; a missing key is added. Returns False when it already has it."""
    import copy

    from engine.yamlio import load_yaml

    path = Path(scene_path)
    data, _ = load_yaml(path)
    expect = copy.deepcopy(data) if isinstance(data, dict) else {}
    node = expect
    for key in ypath[:-1]:
        if not isinstance(node.get(key), dict):
            node[key] = {}
        node = node[key]
    if node.get(ypath[-1]) == value:
        return False
    node[ypath[-1]] = value
    return _apply_scene_edits(path, expect, [(tuple(ypath), value)])


def _apply_scene_edits(path: Path, expect: Any, edits: list[tuple[tuple, str]]) -> bool:
    """Write `edits` (YAML path, new text) into the file's own text, checked to read back as
    `expect`; else the whole document is written afresh (leading comments kept)."""
    from .yamledit import YamlText

    if not edits:
        return False
    original = path.read_text(encoding="utf-8")
    doc = YamlText(original)
    try:
        for ypath, value in edits:
            doc.set(ypath, value)
        text = doc.text
    except (KeyError, ValueError, yaml.YAMLError):
        text = ""  # the checked write below falls back to a full rewrite

    def redump() -> str:
        return _leading_comments(original) + yaml.safe_dump(
            _plain(expect), sort_keys=False, allow_unicode=True, width=110
        )

    _write_checked(path, text, expect, redump)
    return True


def _plain(o: Any) -> Any:
    if isinstance(o, dict):
        return {str(k): _plain(v) for k, v in o.items()}
    if isinstance(o, list | tuple):
        return [_plain(v) for v in o]
    if isinstance(o, np.generic):
        return o.item()
    return o


TIMELINE_HEADER = "# PhysChoreo timeline (written by `physchoreo view`)\n"


def _fresh_timeline(keyframes: list[dict], header: str = TIMELINE_HEADER) -> str:
    return header + yaml.safe_dump(
        {"keyframes": _plain(keyframes)}, sort_keys=False, default_flow_style=None, width=110
    )


def _keyframe_text(kf: dict, col: int) -> str:
    body = yaml.safe_dump([_plain(kf)], sort_keys=False, default_flow_style=None, width=110)
    return "".join(" " * col + line + "\n" for line in body.splitlines())


def _identity(kf: Any) -> tuple:
    if not isinstance(kf, dict):
        return ()
    return (str(kf.get("target", "*")), repr(kf.get("t")), repr(kf.get("when")))


def _timeline_preserving(text: str, old: list, keyframes: list[dict]) -> str | None:
    """The timeline text with `keyframes` written into the user's file: everything before the
    list and after it is kept; each keyframe equal to one in the file keeps its own lines
    verbatim (comments inside it and the comment lines above it); an edited keyframe (same
    target and time as an old one) keeps the comment lines above the old one and is written
    afresh; a new one is written afresh. None when the file's shape is not one handled here."""
    root = yaml.compose(text, Loader=yaml.SafeLoader)
    if not isinstance(root, yaml.MappingNode) or root.flow_style:
        return None
    pair = [(k, v) for k, v in root.value if isinstance(k, yaml.ScalarNode) and k.value == "keyframes"]
    if len(pair) != 1:
        return None
    knode, seq = pair[0]
    lines = text.splitlines(keepends=True)
    if not lines[-1].endswith("\n"):
        lines[-1] += "\n"

    def end_line(node: yaml.Node) -> int:  # 0-based last line holding the node's text
        from .yamledit import YamlText

        last = YamlText._last_node(node)
        m = last.end_mark
        return m.line - 1 if m.column == 0 and m.line > last.start_mark.line else m.line

    if not isinstance(seq, yaml.SequenceNode) or seq.flow_style or not seq.value:
        # no list yet (`keyframes:` or `keyframes: []`): keep the lines around it
        if not keyframes:
            return text
        head = "".join(lines[: knode.start_mark.line])
        tail = "".join(lines[end_line(seq) + 1 :])
        col = knode.start_mark.column
        if col:
            return None
        return head + "keyframes:\n" + "".join(_keyframe_text(k, 0) for k in keyframes) + tail
    if len(seq.value) != len(old):
        return None
    col = seq.start_mark.column  # the column of the items' '-'
    starts, ends = [], []
    for item in seq.value:
        dash = text.rfind("-", 0, item.start_mark.index + 1)
        starts.append(text.count("\n", 0, dash))
        ends.append(end_line(item))
    if any(lines[a][:col].strip() or lines[a][col : col + 1] != "-" for a in starts):
        return None
    segs, leads = [], []
    for i, (a, b) in enumerate(zip(starts, ends, strict=True)):
        if i == 0:
            lead_from = a
            while lead_from > knode.start_mark.line + 1 and lines[lead_from - 1].lstrip().startswith("#"):
                lead_from -= 1
        else:
            lead_from = ends[i - 1] + 1
        leads.append("".join(lines[lead_from:a]))
        segs.append("".join(lines[a : b + 1]))
    head_end = starts[0] - leads[0].count("\n")
    head = "".join(lines[:head_end])
    tail = "".join(lines[ends[-1] + 1 :])
    if not keyframes:  # every keyframe deleted: `keyframes: []`, the comments around it stay
        at = knode.end_mark.index
        if text[at : at + 1] != ":":
            return None
        return text[: at + 1] + " []" + text[at + 1 :][: len(head) - at - 1] + tail
    used = [False] * len(old)
    out: list[str | None] = [None] * len(keyframes)
    for j, kf in enumerate(keyframes):  # unchanged keyframes: their own lines
        for i, o in enumerate(old):
            if not used[i] and _plain(o) == _plain(kf):
                used[i] = True
                out[j] = leads[i] + segs[i]
                break
    for j, kf in enumerate(keyframes):  # edited ones: the comments above the old version
        if out[j] is not None:
            continue
        lead = ""
        for i, o in enumerate(old):
            if not used[i] and _identity(o) == _identity(kf):
                used[i] = True
                lead = leads[i]
                break
        out[j] = lead + _keyframe_text(kf, col)
    return head + "".join(out) + tail  # type: ignore[arg-type]


def save_timeline_data(path: str | os.PathLike, keyframes: list[dict]) -> Path:
    """Write a timeline file (atomically) from YAML-ready keyframe mappings. An existing file
    keeps its comments where it can (:func:`_timeline_preserving`: the lines before and after
    the list, every unchanged keyframe's own lines, the comment lines above an edited one); a
    new file gets a one-line header."""
    from engine.yamlio import load_yaml

    path = Path(path)
    if not path.is_file():
        return write_text_atomic(path, _fresh_timeline(keyframes))
    original = path.read_text(encoding="utf-8")
    header = _leading_comments(original) or TIMELINE_HEADER
    text = ""
    try:
        data, _ = load_yaml(path)
        old = data.get("keyframes") if isinstance(data, dict) else None
        text = _timeline_preserving(original, old if isinstance(old, list) else [], keyframes) or ""
    except (InputError, yaml.YAMLError, ValueError, IndexError):
        text = ""
    _write_checked(path, text, {"keyframes": list(keyframes)}, lambda: _fresh_timeline(keyframes, header))
    return path


def load_timeline_data(path: str | os.PathLike) -> list[dict]:
    """The keyframe mappings of a timeline file (numbers as users write them); [] when missing."""
    from engine.yamlio import load_yaml

    path = Path(path)
    if not path.is_file():
        return []
    data, _ = load_yaml(path)
    if data is None:
        return []
    if not isinstance(data, dict) or not isinstance(data.get("keyframes", []), list):
        raise InputError([Problem(str(path), None, "keyframes", "must be a list of keyframes")])
    return [dict(k) for k in data.get("keyframes") or []]
