"""Edit values inside a YAML file's text, leaving everything else exactly as the user wrote it.

The viewer saves prompts back into the user's scene file. Re-dumping the parsed data would drop
comments, blank lines, quoting and flow mappings; instead the text is parsed once more with
PyYAML's composer (which keeps the start and end of every node: line, column and offset) and
only the characters of the edited value are replaced:

* an existing scalar is rewritten in place (its inline comment and the rest of its line stay);
  a quoted value keeps its quote style when it can;
* a missing key is inserted as a new line at the indentation of its mapping's keys, after the
  mapping's last line (or as ``, key: value`` inside a flow mapping ``{...}``); missing mappings
  on the way are created (``parts:`` + an indented key line, or ``{key: value}`` in flow style
  or in place of an empty value).

Every new scalar is written plain when it reads back as the same text with the project's YAML
reader (:mod:`engine.yamlio`: ``1e4`` is a number there, ``yes`` a word), else single-quoted,
else double-quoted with escapes, so prompts with quotes, colons or ``#`` round-trip.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from typing import Any

import yaml

from engine.yamlio import _scalar

__all__ = ["YamlText", "format_scalar"]

Path = Sequence[Any]


def _reads_back(candidate: str, flow: bool) -> str | None:
    """The text the loader reads from `candidate` written as a value, or None if it is not one
    scalar there (block context: ``k: VALUE  # c``; flow context: ``{k: VALUE, z: 0}``)."""
    doc = f"{{k: {candidate}, z: 0}}" if flow else f"k: {candidate}  # c\nz: 0\n"
    try:
        root = yaml.compose(doc, Loader=yaml.SafeLoader)
    except yaml.YAMLError:
        return None
    if not isinstance(root, yaml.MappingNode) or len(root.value) != 2:
        return None
    node = root.value[0][1]
    if not isinstance(node, yaml.ScalarNode) or node.tag != "tag:yaml.org,2002:str":
        return None  # also quote what other YAML readers take for a bool, null or date (yes, ~)
    v = _scalar(node)
    return v if isinstance(v, str) else None


def format_scalar(value: str, flow: bool = False, prefer: str | None = None) -> str:
    """`value` as a YAML scalar that reads back as exactly `value` (see the module text).
    `prefer`: the quote style to try first (``"'"`` or ``'"'``, as PyYAML names them)."""
    value = str(value)
    single = "'" + value.replace("'", "''") + "'"
    double = json.dumps(value, ensure_ascii=False)
    double_ascii = json.dumps(value, ensure_ascii=True)
    order = {None: [value, single, double, double_ascii], "'": [single, value, double, double_ascii]}
    order['"'] = [double, value, single, double_ascii]
    for cand in order.get(prefer, order[None]):
        if cand is value and (value != value.strip() or not value or "\n" in value or "\r" in value):
            continue
        if ("\n" in value or "\r" in value) and cand is single:
            continue  # a line break in single quotes folds to a space
        if _reads_back(cand, flow) == value:
            return cand
    return double_ascii  # JSON escapes read back in YAML double quotes


def _key_text(key: Any) -> str:
    return format_scalar(str(key))


class YamlText:
    """A YAML document's text with value edits applied in place (see the module text)."""

    indent_step = 2

    def __init__(self, text: str):
        self.text = text

    # ------------------------------------------------------------------ lookup
    def _root(self) -> yaml.Node | None:
        return yaml.compose(self.text, Loader=yaml.SafeLoader)

    @staticmethod
    def _child(node: yaml.Node, key: Any) -> yaml.Node | None:
        if isinstance(node, yaml.MappingNode) and not isinstance(key, int):
            for knode, vnode in node.value:  # own keys only: a merged key is overridden by a new one
                if isinstance(knode, yaml.ScalarNode) and knode.tag != "tag:yaml.org,2002:merge":
                    if knode.value == str(key):
                        return vnode
            return None
        if isinstance(node, yaml.SequenceNode) and isinstance(key, int):
            return node.value[key] if 0 <= key < len(node.value) else None
        return None

    def node(self, path: Path) -> yaml.Node | None:
        """The node at `path` (mapping keys and sequence indices), or None."""
        node = self._root()
        for key in path:
            if node is None:
                return None
            node = self._child(node, key)
        return node

    # ------------------------------------------------------------------ edits
    def set(self, path: Path, value: str) -> None:
        """Give the scalar at `path` the text `value`, creating the key (and the mappings on the
        way) when missing. Raises KeyError for a path through a list index that does not exist
        or through a non-empty scalar, and ValueError when `path` names a mapping or list."""
        path = list(path)
        if not path:
            raise ValueError("an empty path")
        node = self._root()
        if node is None:
            raise KeyError("the document is empty")
        for i, key in enumerate(path):
            child = self._child(node, key)
            if child is None:
                if isinstance(key, int) or not isinstance(node, yaml.MappingNode):
                    raise KeyError(f"no {key!r} at {path[:i]}")
                self._insert(node, path[i:], value)
                return
            if isinstance(child, yaml.ScalarNode) and i < len(path) - 1:
                if _scalar(child) is not None:
                    raise KeyError(f"{path[: i + 1]} is a value, not a mapping")
                if any(isinstance(k, int) for k in path[i + 1 :]):
                    raise KeyError(f"no list at {path[: i + 1]}")
                self._replace(child, self._flow_map(path[i + 1 :], value), space=True)
                return
            node = child
        if not isinstance(node, yaml.ScalarNode):
            raise ValueError(f"{path} is a mapping or a list, not a value")
        self._replace(node, format_scalar(value, self._in_flow(path), node.style), space=True)

    def _in_flow(self, path: Path) -> bool:
        node = self._root()
        for key in path[:-1]:
            node = self._child(node, key) if node is not None else None
            if getattr(node, "flow_style", False):
                return True
        return False

    def _replace(self, node: yaml.Node, new: str, space: bool = False) -> None:
        a, b = node.start_mark.index, node.end_mark.index
        old = self.text[a:b]
        if getattr(node, "style", None) in ("|", ">"):
            # a block scalar ends at the start of the line after it: keep the line break(s)
            trail = old[len(old.rstrip("\n")) :] or "\n"
            new += trail
        if space and a == b and a > 0 and self.text[a - 1] == ":":
            new = " " + new  # an empty value: `key:` -> `key: value`
        self.text = self.text[:a] + new + self.text[b:]

    def _flow_map(self, keys: Path, value: str) -> str:
        inner = format_scalar(value, flow=True)
        for key in reversed(list(keys)):
            inner = f"{{{_key_text(key)}: {inner}}}"
        return inner

    @staticmethod
    def _last_node(node: yaml.Node) -> yaml.Node:
        """The last node written inside a block collection (where its text ends)."""
        while not getattr(node, "flow_style", False) and node.value and not isinstance(node, yaml.ScalarNode):
            node = node.value[-1][1] if isinstance(node, yaml.MappingNode) else node.value[-1]
        return node

    def _insert(self, mapping: yaml.MappingNode, keys: Path, value: str) -> None:
        if mapping.flow_style or not mapping.value:
            inner = self._flow_map(keys, value)[1:-1]  # "key: value" (nested ones in braces)
            if mapping.value:
                at = mapping.value[-1][1].end_mark.index
                self.text = self.text[:at] + ", " + inner + self.text[at:]
            else:  # {}
                at = mapping.end_mark.index - 1
                self.text = self.text[:at] + inner + self.text[at:]
            return
        col = mapping.value[0][0].start_mark.column
        lines = []
        for depth, key in enumerate(keys):
            pad = " " * (col + depth * self.indent_step)
            if depth == len(keys) - 1:
                lines.append(f"{pad}{_key_text(key)}: {format_scalar(value)}")
            else:
                lines.append(f"{pad}{_key_text(key)}:")
        last = self._last_node(mapping)
        end = last.end_mark.index
        if end > 0 and self.text[end - 1] == "\n":
            at = end  # a block scalar: it ends at the start of the next line
        else:
            nl = self.text.find("\n", end)
            at = len(self.text) if nl < 0 else nl + 1
        block = "\n".join(lines) + "\n"
        if at == len(self.text) and self.text and not self.text.endswith("\n"):
            block = "\n" + block
        self.text = self.text[:at] + block + self.text[at:]
