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
_HEX = re.compile(r"^[-+]?0x[0-9a-fA-F][0-9a-fA-F_]*$")
_OCT = re.compile(r"^[-+]?0o[0-7][0-7_]*$")
_BIN = re.compile(r"^[-+]?0b[01][01_]*$")
_BOOL_WORDS = {"yes": True, "on": True, "true": True, "no": False, "off": False, "false": False}
MAX_DEPTH = 64  #: deepest nesting of lists and mappings a file may use
MAX_NODES = 200_000  #: most values a file may expand to (anchors and aliases included)
_MERGE_TAG = "tag:yaml.org,2002:merge"
_CORE_TAGS = {
    f"tag:yaml.org,2002:{t}"
    for t in ("null", "bool", "int", "float", "str", "seq", "map", "timestamp", "value")
}
MAX_FILE_BYTES = 20_000_000  #: larger YAML files are refused


def show(v: Any, limit: int = 60) -> str:
    """A value as a user wrote it in YAML, shortened: null, true, 'text', [1, 2]."""
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float) and v != v:
        return ".nan"
    if isinstance(v, float) and v in (float("inf"), float("-inf")):
        return "-.inf" if v < 0 else ".inf"
    if isinstance(v, tuple):
        v = list(v)
    if isinstance(v, list):
        text = "[" + ", ".join(show(x, limit) for x in v[:8]) + (", ..." if len(v) > 8 else "") + "]"
    elif isinstance(v, dict):
        items = list(v.items())[:6]
        text = (
            "{"
            + ", ".join(f"{k}: {show(x, limit)}" for k, x in items)
            + (", ..." if len(v) > 6 else "")
            + "}"
        )
    elif isinstance(v, int) and abs(v) > 10**30:
        text = f"an integer of about {int(abs(v).bit_length() * 0.30103) + 1} digits"
    else:
        text = repr(v)
    text = text.replace("\n", "\\n").replace("\r", "\\r")
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _num(x: float) -> str:
    """A bound as people write it: 4, 0.5, 4294967295, 1e+13."""
    if float(x).is_integer() and abs(x) < 1e10:
        return str(int(x))
    return f"{x:g}"


def _one_line(text: str) -> str:
    return " ".join(str(text).replace("\r\n", "\n").replace("\r", "\n").split("\n")).strip()


@dataclass(frozen=True)
class Problem:
    """One problem in an input file."""

    file: str
    line: int | None
    field: str
    message: str

    def __str__(self) -> str:  # always exactly one line
        loc = f"{self.file}:{self.line}" if self.line else self.file
        loc, field, message = _one_line(loc), _one_line(self.field), _one_line(self.message)
        if len(field) > 100:  # deeply nested junk: keep the line readable
            field = field[:60] + "..." + field[-30:]
        return f"{loc}: {field}: {message}" if field else f"{loc}: {message}"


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
        try:
            return int(v.replace("_", ""))
        except ValueError:  # more digits than Python converts: a number far too large for any field
            return float("-inf") if v.startswith("-") else float("inf")
    for rx, base in ((_HEX, 16), (_OCT, 8), (_BIN, 2)):
        if rx.match(v):
            sign = -1 if v.startswith("-") else 1
            try:
                return sign * int(v.lstrip("+-")[2:].replace("_", ""), base)
            except ValueError:
                return float("inf") * sign
    if _FLOAT.match(v) and any(c.isdigit() for c in v):
        return float(v.replace("_", ""))
    if _INF.match(v):
        return float("-inf") if v.startswith("-") else float("inf")
    if _NAN.match(v):
        return float("nan")
    return v


def _read_text(path: Path, fname: str) -> str:
    """The file's text, or InputError saying in one line why it cannot be read as UTF-8 YAML."""
    try:
        if path.is_dir():
            raise InputError(
                [Problem(fname, None, "", "is a folder, not a file; give the path of a YAML file")]
            )
        if path.exists() and not path.is_file():  # a device or pipe: reading could hang
            raise InputError(
                [Problem(fname, None, "", "is not a regular file; give the path of a YAML file")]
            )
        if path.is_file() and path.stat().st_size > MAX_FILE_BYTES:
            size = path.stat().st_size / 1e6
            raise InputError([Problem(fname, None, "", f"file is {size:.0f} MB, too large for a YAML file")])
        raw = path.read_bytes()
    except InputError:
        raise
    except FileNotFoundError:
        raise InputError([Problem(fname, None, "", "file not found")]) from None
    except PermissionError:
        raise InputError([Problem(fname, None, "", "cannot read file (permission denied)")]) from None
    except (OSError, ValueError) as exc:  # ValueError: a NUL byte in the path
        msg = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
        raise InputError([Problem(fname, None, "", f"cannot read file ({msg})")]) from None
    if raw.startswith(b"\xef\xbb\xbf"):
        raw = raw[3:]  # a UTF-8 byte order mark
    if raw.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise InputError([Problem(fname, None, "", "file is UTF-16 text; save it as UTF-8")])
    if b"\x00" in raw[:8192]:
        raise InputError([Problem(fname, None, "", "looks like a binary file, not YAML text")])
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        byte = raw[exc.start : exc.start + 1].hex()
        raise InputError(
            [
                Problem(
                    fname, line, "", f"file is not UTF-8 text (byte 0x{byte} on this line); save it as UTF-8"
                )
            ]
        ) from None


def _syntax_problem(fname: str, text: str, exc: Exception) -> Problem:
    """One line for a PyYAML error, with the line where it has one."""
    if isinstance(exc, yaml.reader.ReaderError):
        line = text[: exc.position].count("\n") + 1 if isinstance(exc.position, int) else None
        ch = exc.character
        what = f"U+{ch:04X}" if isinstance(ch, int) else repr(ch)
        return Problem(fname, line, "", f"YAML syntax error: character {what} is not allowed in YAML text")
    if isinstance(exc, yaml.MarkedYAMLError):
        mark = exc.problem_mark or exc.context_mark
        line = mark.line + 1 if mark else None
        problem = exc.problem or exc.context or ""
        if "another document" in str(exc.problem) or "expected a single document" in str(exc.context):
            return Problem(
                fname,
                line,
                "",
                "the file holds more than one YAML document ('---' here); a scene file holds one",
            )
        if "\t" in problem or "'\\t'" in problem:
            return Problem(
                fname, line, "", "YAML syntax error: a tab character; indent with spaces, not tabs"
            )
        ctx = f" ({exc.context})" if exc.context and exc.problem else ""
        return Problem(fname, line, "", f"YAML syntax error: {problem}{ctx}")
    return Problem(fname, None, "", f"YAML syntax error: {exc}")


def load_yaml(path: str | Path) -> tuple[Any, dict[PathKey, int]]:
    """Parse a YAML file. Raises InputError naming file and line on any syntax problem."""
    path = Path(path)
    fname = str(path)
    text = _read_text(path, fname)
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
    except RecursionError:
        raise InputError(
            [Problem(fname, None, "", f"nested too deeply (more than {MAX_DEPTH} levels)")]
        ) from None
    except yaml.YAMLError as exc:
        raise InputError([_syntax_problem(fname, text, exc)]) from None
    lines: dict[PathKey, int] = {}
    problems: list[Problem] = []
    budget = [MAX_NODES]

    def key_of(knode: yaml.Node, p: PathKey) -> Any:
        if not isinstance(knode, yaml.ScalarNode):
            kind = "a list" if isinstance(knode, yaml.SequenceNode) else "a mapping"
            problems.append(
                Problem(
                    fname, knode.start_mark.line + 1, field_name(p), f"a key must be a plain name, got {kind}"
                )
            )
            return None
        key = _scalar(knode)
        if isinstance(key, float | int | bool) or key is None:
            key = knode.value
        return key

    def pairs(node: yaml.MappingNode, p: PathKey, depth: int) -> list[tuple[yaml.Node, yaml.Node]]:
        """The node's (key, value) pairs with YAML merge keys (<<: *anchor) expanded."""
        merged: list[tuple[yaml.Node, yaml.Node]] = []
        own: list[tuple[yaml.Node, yaml.Node]] = []
        for knode, vnode in node.value:
            if knode.tag == _MERGE_TAG and isinstance(knode, yaml.ScalarNode):
                sources = vnode.value if isinstance(vnode, yaml.SequenceNode) else [vnode]
                for src in sources:
                    if not isinstance(src, yaml.MappingNode):
                        problems.append(
                            Problem(
                                fname,
                                knode.start_mark.line + 1,
                                field_name(p + ("<<",)),
                                "a merge key '<<' takes a mapping (e.g. *anchor) or a list of them",
                            )
                        )
                        continue
                    if depth > MAX_DEPTH:
                        continue
                    have = {k.value for k, _ in merged if isinstance(k, yaml.ScalarNode)}
                    for kn, vn in pairs(src, p, depth + 1):  # earlier sources win
                        if not (isinstance(kn, yaml.ScalarNode) and kn.value in have):
                            merged.append((kn, vn))
            else:
                own.append((knode, vnode))
        mine = {k.value for k, _ in own if isinstance(k, yaml.ScalarNode)}
        return [kv for kv in merged if not (isinstance(kv[0], yaml.ScalarNode) and kv[0].value in mine)] + own

    def conv(node: yaml.Node, p: PathKey, depth: int = 0) -> Any:
        lines[p] = node.start_mark.line + 1
        budget[0] -= 1
        if budget[0] < 0:
            if budget[0] == -1:
                problems.append(
                    Problem(
                        fname,
                        node.start_mark.line + 1,
                        field_name(p),
                        f"the file expands to more than {MAX_NODES} values (anchors and aliases?)",
                    )
                )
            return None
        if depth > MAX_DEPTH:
            problems.append(
                Problem(
                    fname,
                    node.start_mark.line + 1,
                    field_name(p),
                    f"nested too deeply (more than {MAX_DEPTH} levels)",
                )
            )
            return None
        short_tag = str(node.tag).replace("tag:yaml.org,2002:", "!!")
        if node.tag not in _CORE_TAGS and not (isinstance(node, yaml.ScalarNode) and node.tag == _MERGE_TAG):
            problems.append(
                Problem(
                    fname,
                    node.start_mark.line + 1,
                    field_name(p),
                    f"unsupported YAML tag '{short_tag}'; write plain values",
                )
            )
            return None
        if isinstance(node, yaml.ScalarNode):
            return _scalar(node)
        if isinstance(node, yaml.SequenceNode):
            return [conv(n, p + (i,), depth + 1) for i, n in enumerate(node.value)]
        if isinstance(node, yaml.MappingNode):
            out: dict[Any, Any] = {}
            for knode, vnode in pairs(node, p, depth):
                key = key_of(knode, p)
                if key is None:
                    continue
                if key in out:
                    problems.append(
                        Problem(fname, knode.start_mark.line + 1, field_name(p + (key,)), "duplicate key")
                    )
                out[key] = conv(vnode, p + (key,), depth + 1)
                lines[p + (key,)] = knode.start_mark.line + 1
            return out
        return None

    try:
        data = conv(root, ()) if root is not None else None
    except RecursionError:
        raise InputError(
            [Problem(fname, None, "", f"nested too deeply (more than {MAX_DEPTH} levels)")]
        ) from None
    if problems:
        raise InputError(problems)
    return data, lines


#: words people use for a key that has a short name here
_SYNONYMS = {
    "density": "rho",
    "young": "E",
    "youngs": "E",
    "young_modulus": "E",
    "youngs_modulus": "E",
    "modulus": "E",
    "stiffness": "E",
    "poisson": "nu",
    "poissons": "nu",
    "poisson_ratio": "nu",
    "poissons_ratio": "nu",
    "file": "mesh",
    "path": "mesh",
    "model": "mesh",
    "pos": "position",
    "location": "position",
    "rot": "rotation",
    "orientation": "rotation",
    "vel": "velocity",
    "fixed": "pinned",
    "pin": "pinned",
    "mat": "material",
    "resolution": "grid",
    "target": "look_at",
}


def suggest(word: str, allowed: list[str] | tuple[str, ...]) -> str:
    """' (did you mean 'x'?)' for the closest allowed word, or ''."""
    w = str(word).lower()
    syn = _SYNONYMS.get(w.replace("'", "").replace(" ", "_").replace("-", "_"))
    if syn in allowed:
        return f" (did you mean '{syn}'?)"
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
                ks = str(k) if len(str(k)) <= 40 else str(k)[:37] + "..."
                self.add(
                    path + (k,), f"unknown key '{ks}'{suggest(ks, allowed)}; allowed: {', '.join(allowed)}"
                )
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
            try:  # a quoted number such as "1e4" is still a number
                v = float(v.strip().replace("_", ""))
            except (ValueError, OverflowError):
                pass
        if isinstance(v, bool) or not isinstance(v, int | float):
            self.add(path, f"must be {kind}{what}, got {show(v)}")
            return None
        if integer and not (isinstance(v, int) or float(v).is_integer()):
            self.add(path, f"must be {kind}{what}, got {show(v)}")
            return None
        if isinstance(v, int) and abs(v) > 1e300:
            self.add(path, f"must be a finite number{what}, got {show(v)} (far too large)")
            return None
        if v != v or v in (float("inf"), float("-inf")):
            self.add(path, f"must be a finite number{what}, got {show(v)}")
            return None
        rng = []
        if gt is not None:
            rng.append(f"> {_num(gt)}")
        if ge is not None:
            rng.append(f">= {_num(ge)}")
        if lt is not None:
            rng.append(f"< {_num(lt)}")
        if le is not None:
            rng.append(f"<= {_num(le)}")
        bad = (
            (gt is not None and not v > gt)
            or (ge is not None and not v >= ge)
            or (lt is not None and not v < lt)
            or (le is not None and not v <= le)
        )
        if bad:
            self.add(path, f"must be {' and '.join(rng)}{what}, got {show(v)}")
            return None
        return int(v) if integer else float(v)

    def vector(
        self, v: Any, path: PathKey, n: int = 3, *, limit: float | None = None, what: str = ""
    ) -> tuple[float, ...] | None:
        """A list of n finite numbers (each within +-limit when given)."""
        if not isinstance(v, list) or len(v) != n:
            got = f"a list of {len(v)}: {show(v)}" if isinstance(v, list) else show(v)
            self.add(path, f"must be a list of {n} numbers{' [x, y, z]' if n == 3 else ''}{what}, got {got}")
            return None
        if limit is None:
            out = [self.number(x, path + (i,)) for i, x in enumerate(v)]
        else:
            out = [self.number(x, path + (i,), ge=-limit, le=limit, what=what) for i, x in enumerate(v)]
        if any(x is None for x in out):
            return None
        return tuple(float(x) for x in out)  # type: ignore[arg-type]

    def string(self, v: Any, path: PathKey) -> str | None:
        if not isinstance(v, str) or not v.strip():
            self.add(path, f"must be a non-empty text, got {show(v)}")
            return None
        return v

    def boolean(self, v: Any, path: PathKey) -> bool | None:
        """true or false (yes/no and on/off are read as YAML 1.1 does)."""
        if isinstance(v, str) and v.strip().lower() in _BOOL_WORDS:
            return _BOOL_WORDS[v.strip().lower()]
        if not isinstance(v, bool):
            self.add(path, f"must be true or false, got {show(v)}")
            return None
        return v
