"""YAML reading with line numbers, user-style numbers, and problem reporting.

`load_yaml` returns plain Python data plus a map from each value's path (a tuple of keys and
indices) to its 1-based line, so that every problem can name file, line and field.
Plain scalars such as ``1e4`` or ``2.0E11`` are numbers here (PyYAML's resolver reads them as
strings); quoted scalars stay strings.
"""

from __future__ import annotations

import difflib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

_INT = re.compile(r"^[-+]?[0-9][0-9_]*$")
_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*\.?[0-9_]*|\.[0-9]+)(?:[eE][-+]?[0-9]+)?$")
_INF = re.compile(r"^[-+]?\.?(?:inf|Inf|INF)$")
_NAN = re.compile(r"^\.?(?:nan|NaN|NAN)$")


@dataclass(frozen=True)
class Problem:
    """One problem in an input file."""

    file: str
    line: int | None
    field: str
    message: str

    def __str__(self) -> str:
        loc = f"{self.file}:{self.line}" if self.line else self.file
        return f"{loc}: {self.field}: {self.message}" if self.field else f"{loc}: {self.message}"


class InputError(Exception):
    """Bad user input; carries every problem found."""

    def __init__(self, problems: list[Problem]):
        self.problems = list(problems)
        super().__init__("\n".join(str(p) for p in self.problems))


PathKey = tuple[Any, ...]


def field_name(path: PathKey) -> str:
    """Render a path such as ('objects', 0, 'parts', 'blade') as objects[0].parts.blade."""
    out = ""
    for p in path:
        if isinstance(p, int):
            out += f"[{p}]"
        else:
            out += ("." if out else "") + str(p)
    return out


def _scalar(node: yaml.ScalarNode) -> Any:
    v = node.value
    if node.style is not None:  # quoted or block scalar: a string
        return v
    if v in ("", "~", "null", "Null", "NULL"):
        return None
    if v in ("true", "True", "TRUE"):
        return True
    if v in ("false", "False", "FALSE"):
        return False
    if _INT.match(v):
        return int(v.replace("_", ""))
    if _FLOAT.match(v) and any(c.isdigit() for c in v):
        return float(v.replace("_", ""))
    if _INF.match(v):
        return float("-inf") if v.startswith("-") else float("inf")
    if _NAN.match(v):
        return float("nan")
    return v


def load_yaml(path: str | Path) -> tuple[Any, dict[PathKey, int]]:
    """Parse a YAML file. Raises InputError naming file and line on any syntax problem."""
    path = Path(path)
    fname = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError([Problem(fname, None, "", "file not found")]) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError([Problem(fname, None, "", f"cannot read file ({exc.__class__.__name__}: {exc})")]) from None
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except yaml.MarkedYAMLError as exc:
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        msg = f"YAML syntax error: {exc.problem or exc.context}"
        raise InputError([Problem(fname, line, "", msg)]) from None
    except yaml.YAMLError as exc:
        raise InputError([Problem(fname, None, "", f"YAML syntax error: {exc}")]) from None
    lines: dict[PathKey, int] = {}
    problems: list[Problem] = []

    def conv(node: yaml.Node, p: PathKey) -> Any:
        lines[p] = node.start_mark.line + 1
        if isinstance(node, yaml.ScalarNode):
            return _scalar(node)
        if isinstance(node, yaml.SequenceNode):
            return [conv(n, p + (i,)) for i, n in enumerate(node.value)]
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for knode, vnode in node.value:
                key = _scalar(knode) if isinstance(knode, yaml.ScalarNode) else None
                if isinstance(key, float | int | bool) or key is None:
                    key = knode.value if isinstance(knode, yaml.ScalarNode) else str(key)
                if key in out:
                    problems.append(
                        Problem(fname, knode.start_mark.line + 1, field_name(p + (key,)), "duplicate key")
                    )
                out[key] = conv(vnode, p + (key,))
                lines[p + (key,)] = knode.start_mark.line + 1
            return out
        return None

    data = conv(root, ()) if root is not None else None
    if problems:
        raise InputError(problems)
    return data, lines


def suggest(word: str, allowed: list[str] | tuple[str, ...]) -> str:
    """' (did you mean 'x'?)' for the closest allowed word, or ''."""
    w = str(word).lower()
    close = difflib.get_close_matches(w, [a.lower() for a in allowed], n=1, cutoff=0.5)
    if close:
        close = [a for a in allowed if a.lower() == close[0]]
    else:
        close = [a for a in allowed if len(a) >= 2 and (w.startswith(a.lower()) or a.lower().startswith(w))]
    return f" (did you mean '{close[0]}'?)" if close else ""


class Checker:
    """Collects problems while reading a parsed YAML document."""

    def __init__(self, file: str | Path, lines: dict[PathKey, int]):
        self.file = str(file)
        self.lines = lines
        self.problems: list[Problem] = []

    def line(self, path: PathKey) -> int | None:
        while path:
            if path in self.lines:
                return self.lines[path]
            path = path[:-1]
        return self.lines.get(())

    def add(self, path: PathKey, message: str) -> None:
        self.problems.append(Problem(self.file, self.line(path), field_name(path), message))

    def keys(self, d: dict, path: PathKey, allowed: tuple[str, ...], required: tuple[str, ...] = ()) -> None:
        for k in d:
            if k not in allowed:
                self.add(path + (k,), f"unknown key '{k}'{suggest(k, allowed)}; allowed: {', '.join(allowed)}")
        for k in required:
            if k not in d:
                self.add(path, f"missing required key '{k}'")

    def number(
        self,
        v: Any,
        path: PathKey,
        *,
        gt: float | None = None,
        ge: float | None = None,
        lt: float | None = None,
        le: float | None = None,
        integer: bool = False,
        what: str = "",
    ) -> float | None:
        """Check v is a finite number in range; returns it as float (or int) or None after a problem."""
        kind = "an integer" if integer else "a number"
        if isinstance(v, str) and _FLOAT.match(v.strip()) and any(c.isdigit() for c in v):
            v = float(v.strip().replace("_", ""))  # a quoted number such as "1e4" is still a number
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.add(path, f"must be {kind}{what}, got {v!r}")
            return None
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            self.add(path, f"must be {kind}{what}, got {v!r}")
            return None
        if v != v or v in (float("inf"), float("-inf")):
            self.add(path, f"must be a finite number{what}, got {v!r}")
            return None
        rng = []
        if gt is not None:
            rng.append(f"> {gt:g}")
        if ge is not None:
            rng.append(f">= {ge:g}")
        if lt is not None:
            rng.append(f"< {lt:g}")
        if le is not None:
            rng.append(f"<= {le:g}")
        bad = (
            (gt is not None and not v > gt)
            or (ge is not None and not v >= ge)
            or (lt is not None and not v < lt)
            or (le is not None and not v <= le)
        )
        if bad:
            self.add(path, f"must be {' and '.join(rng)}{what}, got {v!r}")
            return None
        return int(v) if integer else float(v)

    def vector(self, v: Any, path: PathKey, n: int = 3) -> tuple[float, ...] | None:
        if not isinstance(v, list) or len(v) != n:
            self.add(path, f"must be a list of {n} numbers, got {v!r}")
            return None
        out = [self.number(x, path + (i,)) for i, x in enumerate(v)]
        if any(x is None for x in out):
            return None
        return tuple(float(x) for x in out)  # type: ignore[arg-type]

    def string(self, v: Any, path: PathKey) -> str | None:
        if not isinstance(v, str) or not v.strip():
            self.add(path, f"must be a non-empty text, got {v!r}")
            return None
        return v

    def boolean(self, v: Any, path: PathKey) -> bool | None:
        if not isinstance(v, bool):
            self.add(path, f"must be true or false, got {v!r}")
            return None
        return v
