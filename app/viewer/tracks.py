"""The Timeline panel's model, without a browser: lanes of keyframe handles, retiming, the
transport (playhead, play, loop, speed), the undo/redo stack and the hotkey table.

Lanes: one per keyframe target ("*", each object, each object/part), in the order of
``Studio.targets()``. A timed keyframe is one handle at its time; an interval keyframe
(``t: [t0, t1]``) is two handles, its start and its end, with the span between them; a
contact-event keyframe has no handle (its time is not the user's to drag) and is drawn where it
fired in the last rollout, or listed as "not fired". Global gravity keyframes sit on the "*" lane.

The viewer draws each lane as a viser multi-slider whose handle values are the lane's handle
times (sorted); :func:`moved_handle` tells which handle a drag moved, :func:`retime` makes the
edited keyframe.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from .keyframes import describe, kind_of

#: Labels of the keyframe kinds on the lanes (short, they sit under the handles).
SHORT = {
    "set": "set",
    "material": "mat",
    "impulse": "imp",
    "acceleration": "acc",
    "gravity": "grav",
    "pin": "pin",
    "unpin": "unpin",
    "contact": "contact",
}


def lane_of(kf: dict) -> str:
    """The lane (target) a keyframe mapping sits on: its target; global gravity on "*"."""
    if "gravity" in kf:
        return "*"
    return str(kf.get("target", "*") or "*")


@dataclass(frozen=True)
class Handle:
    """One draggable handle: keyframe `index` (time-ordered list), its start or its end."""

    index: int
    t: float
    end: bool = False


@dataclass(frozen=True)
class Span:
    index: int
    t0: float
    t1: float


@dataclass(frozen=True)
class EventMark:
    """A contact-event keyframe: `fired` is the time it fired in the last rollout (None: it did
    not fire, or there is no rollout yet)."""

    index: int
    contact: str
    fired: float | None


@dataclass
class Lane:
    target: str
    handles: list[Handle] = field(default_factory=list)
    spans: list[Span] = field(default_factory=list)
    events: list[EventMark] = field(default_factory=list)

    def values(self) -> tuple[float, ...]:
        """The multi-slider's value: the handle times, sorted (the handles are kept sorted)."""
        return tuple(h.t for h in self.handles)

    def marks(self, keyframes: list[dict]) -> tuple[tuple[float, str], ...]:
        """Labels under the track: each handle's kind (an interval's end is "kind ]"), and
        "⚡ contact" where an event fired."""
        out: list[tuple[float, str]] = []
        for h in self.handles:
            k = SHORT.get(kind_of(keyframes[h.index]), "?")
            out.append((h.t, f"{k} ]" if h.end else (f"[ {k}" if self._interval(h.index) else k)))
        for e in self.events:
            if e.fired is not None:
                out.append((e.fired, f"⚡ {e.contact}"))
        return tuple(out)

    def _interval(self, index: int) -> bool:
        return any(s.index == index for s in self.spans)

    def indices(self) -> list[int]:
        """Keyframe indices on this lane (each once, time order)."""
        seen: list[int] = []
        for i in [h.index for h in self.handles] + [e.index for e in self.events]:
            if i not in seen:
                seen.append(i)
        return seen


def build_lanes(
    keyframes: list[dict],
    targets: list[str],
    fired: Callable[[int], float | None] | None = None,
) -> list[Lane]:
    """One lane per target (targets' order; a keyframe on a target not in `targets` gets a lane
    at the end). `fired(i)`: when event keyframe i fired in the last rollout (None: it did not)."""
    lanes = {t: Lane(t) for t in targets}
    for i, kf in enumerate(keyframes):
        name = lane_of(kf)
        lane = lanes.setdefault(name, Lane(name))
        t = kf.get("t")
        if t is None:
            when = kf.get("when") or {}
            lane.events.append(EventMark(i, str(when.get("contact", "?")), fired(i) if fired else None))
        elif isinstance(t, list):
            t0, t1 = float(t[0]), float(t[1])
            lane.handles += [Handle(i, t0), Handle(i, t1, end=True)]
            lane.spans.append(Span(i, t0, t1))
        else:
            lane.handles.append(Handle(i, float(t)))
    for lane in lanes.values():
        lane.handles.sort(key=lambda h: (h.t, h.end, h.index))  # stable: a start before its end
    return list(lanes.values())


def moved_handle(old: tuple[float, ...], new: tuple[float, ...], tol: float = 1e-9) -> int | None:
    """Which handle a drag moved (the one that changed most; None when none did or the number of
    handles differs)."""
    if len(old) != len(new):
        return None
    best, arg = tol, None
    for j, (a, b) in enumerate(zip(old, new, strict=True)):
        if abs(float(a) - float(b)) > best:
            best, arg = abs(float(a) - float(b)), j
    return arg


def snap(t: float, fps: float) -> float:
    """`t` on the nearest frame boundary (6 decimals, as the timeline file writes times)."""
    return round(round(float(t) * fps) / fps, 6)


def retime(kf: dict, t: float, end: bool = False, duration: float = math.inf, gap: float = 0.0) -> dict:
    """A copy of keyframe `kf` moved to time `t` (clamped to [0, duration]). For an interval
    keyframe `end` says which edge the handle is: the other edge stays, and the start stays at
    least `gap` before the end. An event keyframe has no time: ValueError."""
    out = copy.deepcopy(kf)
    cur = kf.get("t")
    if cur is None:
        raise ValueError("a contact-event keyframe has no time to move (it fires on contact)")
    t = min(max(float(t), 0.0), float(duration))
    if isinstance(cur, list):
        t0, t1 = float(cur[0]), float(cur[1])
        if end:
            t1 = max(t, t0 + gap) if gap > 0 else max(t, t0)
        else:
            t0 = min(t, t1 - gap) if gap > 0 else min(t, t1)
        if not t1 > t0:
            raise ValueError(f"an interval needs its end after its start ({t0:g} – {t1:g} s)")
        out["t"] = [round(t0, 6), round(t1, 6)]
    else:
        out["t"] = round(t, 6)
    return out


def shifted(kf: dict, t: float, target: str | None = None) -> dict:
    """A copy of `kf` for paste / duplicate: starting at `t` (an interval keeps its length; an
    event keyframe keeps its trigger), on `target` when given (gravity has none)."""
    out = copy.deepcopy(kf)
    cur = kf.get("t")
    if isinstance(cur, list):
        out["t"] = [round(float(t), 6), round(float(t) + float(cur[1]) - float(cur[0]), 6)]
    elif cur is not None:
        out["t"] = round(float(t), 6)
    if target and "gravity" not in out:
        out["target"] = target
    return out


def lane_text(lane: Lane, keyframes: list[dict]) -> str:
    """A lane's keyframes as text (for the hint of its slider and the panel's list)."""
    rows = [describe(keyframes[i]) for i in lane.indices()]
    for e in lane.events:
        if e.fired is None:
            rows.append(f"contact {e.contact}: did not fire in the last rollout")
    return "; ".join(rows) or "no keyframes (K adds one at the playhead)"


# ---------------------------------------------------------------------------- transport
@dataclass
class Transport:
    """Playhead and playback: frame in [0, n_frames - 1], loop, speed (× real time)."""

    n_frames: int = 1
    frame: int = 0
    playing: bool = False
    loop: bool = True
    speed: float = 1.0

    def clamp(self, i: int) -> int:
        return max(0, min(int(i), max(self.n_frames - 1, 0)))

    def seek(self, i: int) -> int:
        self.frame = self.clamp(i)
        return self.frame

    def step(self, d: int) -> int:
        return self.seek(self.frame + d)

    def home(self) -> int:
        return self.seek(0)

    def end(self) -> int:
        return self.seek(self.n_frames - 1)

    def toggle(self) -> bool:
        self.playing = not self.playing and self.n_frames > 1
        if self.playing and self.frame >= self.n_frames - 1 and self.loop:
            self.frame = 0  # play from the end: start over
        return self.playing

    def advance(self) -> int | None:
        """The next frame of playback; at the end: frame 0 when looping, else stop (None)."""
        if self.frame + 1 < self.n_frames:
            return self.seek(self.frame + 1)
        if self.loop and self.n_frames > 1:
            return self.seek(0)
        self.playing = False
        return None

    def interval(self, fps: float) -> float:
        """Seconds between two shown frames at this speed."""
        return 1.0 / max(float(fps) * max(float(self.speed), 1e-3), 1e-3)


# ---------------------------------------------------------------------------- undo / redo
@dataclass
class Step:
    """One undoable edit: the state before and after it (whatever the owner snapshots)."""

    label: str
    before: Any
    after: Any
    merge: Any = None  #: edits with the same key in quick succession are one step
    at: float = 0.0  #: when the step was pushed (monotonic s)


class UndoStack:
    """Linear history: a new edit drops what was undone after it. At most `limit` steps."""

    def __init__(self, limit: int = 200, merge_s: float = 1.5):
        self.limit = int(limit)
        self.merge_s = float(merge_s)
        self.done: list[Step] = []
        self.undone: list[Step] = []

    def push(self, label: str, before: Any, after: Any, merge: Any = None, now: float | None = None) -> None:
        """Record an edit. With a `merge` key equal to the last step's, pushed within `merge_s`
        of it (and nothing undone since), the edit extends that step: one drag that the viewer
        committed in pieces is undone at once."""
        now = time.monotonic() if now is None else float(now)
        last = self.done[-1] if self.done else None
        if merge is not None and last is not None and last.merge == merge and now - last.at <= self.merge_s:
            last.after, last.at = after, now
            self.undone.clear()
            return
        self.done.append(Step(label, before, after, merge, now))
        del self.done[: max(len(self.done) - self.limit, 0)]
        self.undone.clear()

    def undo(self) -> Step | None:
        if not self.done:
            return None
        s = self.done.pop()
        self.undone.append(s)
        return s

    def redo(self) -> Step | None:
        if not self.undone:
            return None
        s = self.undone.pop()
        self.done.append(s)
        return s

    @property
    def can_undo(self) -> bool:
        return bool(self.done)

    @property
    def can_redo(self) -> bool:
        return bool(self.undone)

    def labels(self) -> tuple[list[str], list[str]]:
        """(undoable labels, oldest first; redoable labels, next first)."""
        return [s.label for s in self.done], [s.label for s in reversed(self.undone)]


# ---------------------------------------------------------------------------- hotkeys
@dataclass(frozen=True)
class Hotkey:
    action: str  #: the name the app dispatches on
    key: str  #: a viser HotkeyKey ("space", "K", "arrowleft", ...)
    modifier: str | None  #: a viser KeyModifier ("cmd/ctrl", "cmd/ctrl+shift") or None
    label: str  #: what the shortcut list shows


#: Every shortcut of the app (registered as viser commands; listed in the Timeline panel).
HOTKEYS: tuple[Hotkey, ...] = (
    Hotkey("play", "space", None, "Play / pause"),
    Hotkey("prev", "arrowleft", None, "Previous frame"),
    Hotkey("next", "arrowright", None, "Next frame"),
    Hotkey("home", "home", None, "First frame"),
    Hotkey("end", "end", None, "Last frame"),
    Hotkey("key", "K", None, "Add a keyframe for the selected target at the playhead"),
    Hotkey("delete", "delete", None, "Delete the selected keyframe"),
    Hotkey("delete", "backspace", None, "Delete the selected keyframe"),
    Hotkey("undo", "Z", "cmd/ctrl", "Undo"),
    Hotkey("redo", "Z", "cmd/ctrl+shift", "Redo"),
    Hotkey("redo", "Y", "cmd/ctrl", "Redo"),
    Hotkey("copy", "C", "cmd/ctrl", "Copy the selected keyframe"),
    Hotkey("paste", "V", "cmd/ctrl", "Paste it at the playhead, on the selected target"),
    Hotkey("duplicate", "D", "cmd/ctrl", "Duplicate the selected keyframe at the playhead"),
)

_KEY_NAMES = {
    "space": "Space",
    "arrowleft": "←",
    "arrowright": "→",
    "home": "Home",
    "end": "End",
    "delete": "Delete",
    "backspace": "Backspace",
}


def key_text(h: Hotkey) -> str:
    """ "Ctrl+Shift+Z" style text of a shortcut."""
    mods = {"cmd/ctrl": "Ctrl", "shift": "Shift", "alt": "Alt"}
    parts = [mods[m] for m in (h.modifier or "").split("+") if m]
    return "+".join([*parts, _KEY_NAMES.get(h.key, h.key)])


def shortcut_markdown() -> str:
    """The shortcut list of the panel (one row per action; keys of the same action joined)."""
    rows: dict[str, list[str]] = {}
    labels: dict[str, str] = {}
    for h in HOTKEYS:
        rows.setdefault(h.action, []).append(f"`{key_text(h)}`")
        labels.setdefault(h.action, h.label)
    lines = ["| keys | does |", "| --- | --- |"]
    lines += [f"| {' / '.join(k)} | {labels[a]} |" for a, k in rows.items()]
    lines.append("| drag a handle | retime its keyframe (saved, re-simulated from the checkpoint before) |")
    return "\n".join(lines)


def dispatch(key: str, modifier: str | None, actions: dict[str, Callable[[], Any]]) -> str | None:
    """Run the action bound to (key, modifier), if any; returns its name."""
    for h in HOTKEYS:
        if h.key.lower() == key.lower() and (h.modifier or None) == (modifier or None):
            fn = actions.get(h.action)
            if fn is not None:
                fn()
                return h.action
            return None
    return None
