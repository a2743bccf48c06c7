"""Colour modes of the Fields panel, their legends, and the per-part summary (numpy only)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from engine.materials import MATERIALS

COLOR_MODES = ("part", "material", "E", "nu", "rho", "assignment")
#: Continuous modes drawn on a log scale.
LOG_MODES = ("E", "rho")
UNITS = {"E": "Pa", "nu": "", "rho": "kg/m³"}
MATERIAL_COLORS = np.array(
    [
        (80, 170, 255),  # elastic
        (250, 150, 60),  # plastic
        (170, 175, 190),  # metal
        (225, 195, 110),  # sand
        (40, 110, 230),  # fluid
        (150, 95, 60),  # rigid
    ],
    dtype=np.uint8,
)
#: Viridis sampled at 9 stops (the legend's gradient and the colour map, interpolated).
_STOPS = np.array(
    [
        (68, 1, 84),
        (71, 44, 122),
        (59, 81, 139),
        (44, 113, 142),
        (33, 144, 141),
        (39, 173, 129),
        (92, 200, 99),
        (170, 220, 50),
        (253, 231, 37),
    ],
    dtype=np.float64,
)


def palette(n: int) -> np.ndarray:
    """(n, 3) uint8 part colours, the same as the export's (golden-ratio hues)."""
    from app.export import part_palette

    return part_palette(n)


def colormap(t: np.ndarray) -> np.ndarray:
    """Values in [0, 1] -> (N, 3) uint8 (viridis)."""
    t = np.clip(np.nan_to_num(np.asarray(t, np.float64), nan=0.0), 0.0, 1.0) * (len(_STOPS) - 1)
    i = np.minimum(t.astype(np.int64), len(_STOPS) - 2)
    f = (t - i)[:, None]
    return (_STOPS[i] * (1 - f) + _STOPS[i + 1] * f).round().astype(np.uint8)


@dataclass
class Legend:
    """What the legend shows: categories with colours, or a continuous range."""

    title: str
    entries: list[tuple[str, tuple[int, ...]]] = field(default_factory=list)
    lo: float | None = None
    hi: float | None = None
    log: bool = False
    unit: str = ""

    def ticks(self, n: int = 5) -> list[float]:
        if self.lo is None or self.hi is None:
            return []
        if self.log:
            return [float(v) for v in np.geomspace(self.lo, self.hi, n)]
        return [float(v) for v in np.linspace(self.lo, self.hi, n)]

    def to_html(self) -> str:
        if self.entries:
            items = "".join(
                f'<div style="display:flex;align-items:center;gap:6px;font-size:12px">'
                f'<span style="width:12px;height:12px;border-radius:2px;background:rgb{tuple(c)}"></span>'
                f"{_esc(lbl)}</div>"
                for lbl, c in self.entries
            )
            return (
                f'<div style="padding:2px 8px"><b style="font-size:12px">{_esc(self.title)}</b>{items}</div>'
            )
        grad = ",".join(f"rgb({int(r)},{int(g)},{int(b)})" for r, g, b in _STOPS)
        ticks = "".join(f"<span>{_fmt(v)}</span>" for v in self.ticks())
        scale = "log scale" if self.log else "linear"
        unit = f" [{self.unit}]" if self.unit else ""
        return (
            f'<div style="padding:2px 8px;font-size:12px"><b>{_esc(self.title)}{unit}</b> ({scale})'
            f'<div style="height:12px;border-radius:2px;background:linear-gradient(to right,{grad})"></div>'
            f'<div style="display:flex;justify-content:space-between">{ticks}</div></div>'
        )

    def to_text(self) -> str:
        if self.entries:
            return f"{self.title}: " + ", ".join(lbl for lbl, _ in self.entries)
        scale = "log" if self.log else "linear"
        return f"{self.title} {_fmt(self.lo)} .. {_fmt(self.hi)} {self.unit} ({scale})".strip()


def _esc(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def _fmt(v: float | None) -> str:
    if v is None:
        return ""
    a = abs(v)
    return f"{v:.3g}" if 1e-2 <= a < 1e4 or a == 0 else f"{v:.2e}"


def value_range(values: np.ndarray, log: bool) -> tuple[float, float]:
    """(lo, hi) of finite (and, on a log scale, positive) values; a degenerate range is widened."""
    v = np.asarray(values, np.float64).ravel()
    v = v[np.isfinite(v)]
    if log:
        v = v[v > 0]
    if v.size == 0:
        return (1.0, 10.0) if log else (0.0, 1.0)
    lo, hi = float(v.min()), float(v.max())
    if hi <= lo:
        lo, hi = (lo / 2, lo * 2) if log else (lo - 0.5, lo + 0.5)
    return lo, hi


def scalar_colors(values: np.ndarray, lo: float, hi: float, log: bool) -> np.ndarray:
    v = np.asarray(values, np.float64)
    if log:
        v = np.log10(np.maximum(v, 1e-30))
        lo, hi = np.log10(lo), np.log10(hi)
    return colormap((v - lo) / (hi - lo))


def colorize(
    mode: str,
    *,
    part: np.ndarray,
    part_names: list[str],
    material: np.ndarray,
    E: np.ndarray,
    nu: np.ndarray,
    rho: np.ndarray,
    assignment: np.ndarray | None = None,
    prompts: list[str] | None = None,
    value_range_of: np.ndarray | None = None,
) -> tuple[np.ndarray, Legend]:
    """(N, 3) uint8 colours and the legend for one colour mode. `value_range_of` (any shape)
    fixes the continuous range (e.g. every frame of a rollout), else the values themselves."""
    if mode not in COLOR_MODES:
        raise ValueError(f"colour mode must be one of {', '.join(COLOR_MODES)}")
    if mode == "part":
        pal = palette(len(part_names))
        return pal[np.asarray(part)], Legend(
            "part", [(n, tuple(int(c) for c in pal[i])) for i, n in enumerate(part_names)]
        )
    if mode == "material":
        used = sorted(set(np.unique(material).tolist()))
        return MATERIAL_COLORS[np.asarray(material, np.int64)], Legend(
            "material", [(MATERIALS[m], tuple(int(c) for c in MATERIAL_COLORS[m])) for m in used]
        )
    if mode == "assignment":
        if assignment is None or assignment.size == 0 or not prompts:
            c, leg = colorize(
                "part", part=part, part_names=part_names, material=material, E=E, nu=nu, rho=rho
            )
            leg.title = "prompt assignment (not predicted yet: parts shown)"
            return c, leg
        k = np.argmax(assignment, axis=1)
        conf = np.max(assignment, axis=1)
        pal = palette(len(prompts))
        c = pal[k].astype(np.float64) * (0.35 + 0.65 * np.clip(conf, 0, 1))[:, None]
        return c.round().astype(np.uint8), Legend(
            "prompt assignment (dark: unsure)",
            [(p, tuple(int(x) for x in pal[i])) for i, p in enumerate(prompts)],
        )
    vals = {"E": E, "nu": nu, "rho": rho}[mode]
    log = mode in LOG_MODES
    lo, hi = value_range(vals if value_range_of is None else value_range_of, log)
    return scalar_colors(vals, lo, hi, log), Legend(mode, lo=lo, hi=hi, log=log, unit=UNITS[mode])


def part_summary(part_names: list[str], part: np.ndarray, material, E, nu, rho) -> list[dict]:
    """Per part: particles, the most common material, mean E, nu, rho."""
    rows = []
    part = np.asarray(part)
    for k, name in enumerate(part_names):
        sel = part == k
        n = int(sel.sum())
        if n == 0:
            rows.append({"part": name, "particles": 0, "material": "-", "E": None, "nu": None, "rho": None})
            continue
        m = int(np.bincount(np.asarray(material)[sel].astype(np.int64)).argmax())
        rows.append(
            {
                "part": name,
                "particles": n,
                "material": MATERIALS[m],
                "E": float(np.mean(np.asarray(E, np.float64)[sel])),
                "nu": float(np.mean(np.asarray(nu, np.float64)[sel])),
                "rho": float(np.mean(np.asarray(rho, np.float64)[sel])),
            }
        )
    return rows


def summary_markdown(rows: list[dict], predictions: dict[str, dict] | None = None) -> str:
    """The Fields tab's per-part table; with ``predictions`` (``Studio.part_predictions``) a column
    with the predicted material, its probability and the next two alternatives."""
    if not predictions:
        lines = ["| part | n | material | E [Pa] | nu | rho [kg/m³] |", "|---|---|---|---|---|---|"]
    else:
        lines = [
            "| part | n | material | E [Pa] | nu | rho [kg/m³] | predicted (p); next |",
            "|---|---|---|---|---|---|---|",
        ]
    for r in rows:
        line = (
            f"| {r['part']} | {r['particles']} | {r['material']} | {_fmt(r['E'])} | {_fmt(r['nu'])} "
            f"| {_fmt(r['rho'])} |"
        )
        if predictions:
            from app.predictor.grounding import describe

            p = predictions.get(r["part"])
            line += f" {describe(p) if p else '(given)'} |"
        lines.append(line)
    return "\n".join(lines)
