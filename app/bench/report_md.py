"""Benchmark pages in markdown, rendered from the JSON files the benchmarks wrote.

Figures in the docs are never typed in by hand: every ``physchoreo bench NAME --out DIR`` ends by
writing ``DIR/benchmarks.md`` from all the bench JSON files in DIR, and
``physchoreo bench docs --from DIR --out docs/benchmarks.md`` renders a folder of them into the
repository's page. Each section carries the command, date and machine stored in its JSON.

Public surface: :func:`machine` (a short description of this computer, stored in each report),
:func:`render` (reports -> markdown text) and :func:`write_benchmarks_md` (folder -> file).
Numpy only; nothing here imports taichi or torch.
"""

from __future__ import annotations

import json
import math
import os
import platform
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

#: Known benchmarks in the order the page shows them; other JSON files with ``rows`` follow.
ORDER = ("accuracy", "liquids", "stability", "speed", "fill")
#: Keys of a report that describe the run rather than its results.
RUN_KEYS = ("command", "date", "machine", "wall_s", "backend", "quick", "table")


# ----------------------------------------------------------------------------- machine


def machine(load: float | None = None, ticks0: tuple[int, int] | None = None) -> dict[str, Any]:
    """This computer as a benchmark report records it: CPU model, logical cores, memory, OS,
    Python, GPU names (from nvidia-smi when it is installed), the 1-minute load average (`load`,
    taken when the run started; now when None) and, given the CPU ticks of the start (`ticks0`,
    from :func:`cpu_ticks`), the share of the CPU time the hypervisor gave to others over the
    run (``steal_share``: a virtual machine's stolen time, which slows every figure)."""
    info: dict[str, Any] = {
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "memory_gib": _memory_gib(),
        "os": f"{platform.system()} {platform.release()} {platform.machine()}",
        "python": platform.python_version(),
        "gpus": _gpus(),
    }
    info["load_1min"] = load_1min() if load is None else load
    ticks1 = cpu_ticks()
    if ticks0 is not None and ticks1 is not None and ticks1[1] > ticks0[1]:
        info["steal_share"] = round((ticks1[0] - ticks0[0]) / (ticks1[1] - ticks0[1]), 3)
    return info


def load_1min() -> float | None:
    """The 1-minute load average, None where the platform has none."""
    try:
        return round(os.getloadavg()[0], 2)
    except (OSError, AttributeError):
        return None


def cpu_ticks() -> tuple[int, int] | None:
    """(stolen, total) CPU ticks since boot, all CPUs (Linux /proc/stat), None elsewhere."""
    try:
        with open("/proc/stat", encoding="ascii") as f:
            fields = f.readline().split()
    except OSError:
        return None
    if not fields or fields[0] != "cpu" or len(fields) < 9:
        return None
    # user nice system idle iowait irq softirq steal [guest guest_nice]: guest time is also
    # counted in user, so the total is the first eight
    ticks = [int(v) for v in fields[1:9]]
    return ticks[7], sum(ticks)


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as f:
            for line in f:
                if line.lower().startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def _memory_gib() -> float | None:
    try:
        with open("/proc/meminfo", encoding="utf-8") as f:
            for line in f:
                if line.startswith("MemTotal:"):
                    return round(int(line.split()[1]) / 2**20, 1)
    except (OSError, ValueError, IndexError):
        pass
    return None


def _gpus() -> list[str]:
    import shutil
    import subprocess

    exe = shutil.which("nvidia-smi")
    if exe is None:
        return []
    try:
        p = subprocess.run(
            [exe, "--query-gpu=name", "--format=csv,noheader"],
            capture_output=True,
            text=True,
            timeout=10,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return []
    return [s.strip() for s in p.stdout.splitlines() if s.strip()] if p.returncode == 0 else []


def machine_line(m: Any) -> str:
    """One line for a report's ``machine`` entry (a dict from :func:`machine`, or text)."""
    if not m:
        return "not recorded"
    if isinstance(m, str):
        return m
    parts = [f"{m.get('cpu', 'unknown CPU')}, {m.get('cores', '?')} logical cores"]
    if m.get("memory_gib") is not None:
        parts.append(f"{m['memory_gib']:g} GiB")
    if m.get("gpus"):
        parts.append("GPU " + " + ".join(m["gpus"]))
    else:
        parts.append("no GPU")
    if m.get("os"):
        parts.append(m["os"])
    if m.get("python"):
        parts.append(f"Python {m['python']}")
    if m.get("load_1min") is not None:
        parts.append(f"load average {m['load_1min']:g} at the start")
    if m.get("steal_share") is not None:
        parts.append(f"{100 * m['steal_share']:.0f} % of the CPU time stolen by the hypervisor over the run")
    return "; ".join(parts)


# ----------------------------------------------------------------------------- formatting


def _num(v: Any, digits: int = 3) -> str:
    """A table cell: numbers to `digits` significant figures, None as a dash."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}" if abs(v) >= 1000 else str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            return str(v)
        if v != 0 and (abs(v) >= 1e6 or abs(v) < 1e-3):
            return f"{v:.{digits - 1}e}"
        return f"{v:.{digits}g}"
    if isinstance(v, (list, tuple)):
        return " / ".join(_num(x, digits) for x in v)
    return _cell(str(v))


def _pct(v: Any) -> str:
    return "diverged" if v is None else f"{100 * float(v):.3g} %"


def _table(header: Iterable[str], rows: Iterable[Iterable[Any]]) -> list[str]:
    header = [_cell(h) for h in header]
    out = ["| " + " | ".join(header) + " |", "|" + " --- |" * len(header)]
    for r in rows:
        out.append("| " + " | ".join(_cell(c) if isinstance(c, str) else _num(c) for c in r) + " |")
    return out


def _cell(text: str) -> str:
    """Text for a table cell: a '|' would end the cell."""
    return text.replace("|", "\\|")


def _figure(name: str, image: str | None) -> list[str]:
    return [f"![{name}]({image})", ""] if image else []


# ----------------------------------------------------------------------------- sections


def _accuracy(rep: dict) -> list[str]:
    rows = rep.get("rows", [])
    lines: list[str] = []
    cases = list(dict.fromkeys(r["case"] for r in rows))
    sweeps = list(dict.fromkeys(r.get("sweep", "grid") for r in rows))
    speeds = rep.get("wave_speeds", {})
    for sweep in sweeps:
        sel = [r for r in rows if r.get("sweep", "grid") == sweep]
        if not sel:
            continue
        lines += [f"Sweep over **{sweep}** (the other settings at the base value):", ""]
        with_exp = any(r.get("error_experiment") is not None for r in sel)
        head = ["case", "setting", "particles", "steps", "wall_s", "error"]
        lines += _table(
            head + (["error vs experiment"] if with_exp else []),
            (
                [
                    r["case"],
                    r["setting"],
                    r.get("particles"),
                    r.get("steps"),
                    r.get("wall_s"),
                    _pct(r["error"]),
                ]
                + (
                    [_pct(r["error_experiment"]) if r.get("error_experiment") is not None else "-"]
                    if with_exp
                    else []
                )
                for r in sel
            ),
        )
        lines.append("")
    for ref in rep.get("references", []):
        case = ref["case"]
        T = ref.get("T", [])
        lines += [
            f"{case}: front Z against T = {_num(T, 4)}; the rows' error is against the reference run "
            f"{ref['setting']} ({_num(ref.get('particles'))} particles, {_num(ref.get('steps'))} steps, "
            f"{_num(ref.get('wall_s'))} s).",
            "",
        ]
        table_rows: list[list[Any]] = []
        seen: set[str] = set()
        for r in rows:
            d = r.get("detail") or {}
            if r["case"] != case or "Z" not in d:
                continue
            if not table_rows and d.get("Z_martin_moyce"):
                table_rows.append(["experiment (Martin & Moyce 1952)", _num(d["Z_martin_moyce"], 4)])
            if r["setting"] in seen:
                continue
            seen.add(r["setting"])
            table_rows.append([r["setting"], _num(d["Z"], 4)])
        table_rows.append([f"reference {ref['setting']}", _num(ref.get("Z", []), 4)])
        lines += _table(["run", "Z"], table_rows)
        lines.append("")
    price = rep.get("bound_price", [])
    if price:
        lines += ["Price of the wave-speed bound (each c_max against c_max none, same grid and CFL):", ""]
        lines += _table(
            [
                "case (unbounded wave speed)",
                "c_max (m/s)",
                "error",
                "error unbounded",
                "steps",
                "fewer steps",
                "wall speedup",
            ],
            (
                [
                    f"{p['case']} ({_num(speeds.get(p['case']))} m/s)" if p["case"] in speeds else p["case"],
                    p["c_max"],
                    _pct(p["error"]),
                    _pct(p["error_unbounded"]),
                    f"{p['steps']} / {p['steps_unbounded']}",
                    "-" if p.get("step_speedup") is None else f"{p['step_speedup']:.2f}x",
                    "-" if p.get("speedup") is None else f"{p['speedup']:.2f}x",
                ]
                for p in price
            ),
        )
        lines.append("")
    if cases and not rows:
        lines.append("(no rows)")
    return lines


def _stability(rep: dict) -> list[str]:
    rows = rep.get("rows", [])
    n_ok = sum(bool(r.get("finite")) and bool(r.get("inside")) for r in rows)
    growth = [r["energy_growth"] for r in rows if isinstance(r.get("energy_growth"), (int, float))]
    lines = [
        f"**{n_ok} / {len(rows)} cases finite and inside**; largest energy growth "
        f"{_num(max(growth) if growth else None)} ({_num(rep.get('particles'))} particles, grid "
        f"{_num(rep.get('grid'))}).",
        "",
    ]
    lines += _table(
        [
            "case",
            "finite",
            "inside",
            "energy_growth",
            "E_end/E0",
            "steps",
            "dt_min (s)",
            "scale_min",
            "E′ min / max (Pa)",
            "wall_s",
        ],
        (
            [
                r["case"],
                r.get("finite"),
                r.get("inside"),
                r.get("energy_growth"),
                r.get("energy_final_ratio"),
                r.get("steps"),
                r.get("dt_min"),
                r.get("scale_min"),
                r.get("E_eff_range"),
                r.get("wall_s"),
            ]
            for r in rows
        ),
    )
    lines.append("")
    return lines


def _speed(rep: dict) -> list[str]:
    rows = rep.get("rows", [])
    lines = _table(
        [
            "particles",
            "ours (M particle-steps/s)",
            "reference (M/s)",
            "ratio",
            "solver fields (B/particle)",
            "peak RSS growth (B/particle)",
            "max |x_ours - x_ref| (m)",
            "steps",
        ],
        (
            [
                r.get("particles"),
                r["ours_throughput"] / 1e6 if r.get("ours_throughput") is not None else None,
                r["reference_throughput"] / 1e6 if r.get("reference_throughput") is not None else None,
                r.get("ratio_vs_reference"),
                r.get("field_bytes_per_particle"),
                r.get("peak_memory_bytes_per_particle"),
                r.get("max_position_difference_m"),
                r.get("steps"),
            ]
            for r in rows
        ),
    )
    lines.append("")
    if rep.get("ratio_vs_reference") is not None:
        lines += [
            f"`ratio_vs_reference` at {_num(rep.get('ratio_at_particles'))} particles: "
            f"**{rep['ratio_vs_reference']:.2f}**.",
            "",
        ]
    if rep.get("ratio_vs_reference_5k") is not None:
        lines += [
            f"`ratio_vs_reference_5k` at {_num(rep.get('ratio_5k_at_particles'))} particles: "
            f"**{rep['ratio_vs_reference_5k']:.2f}**.",
            "",
        ]
    for scene, sw in (rep.get("scaling") or {}).items():
        if not isinstance(sw, dict):
            continue
        per_k = sw.get("ms_per_1k_particles")
        lines += [
            f"Time per step, scene `{scene}`: host overhead (fitted intercept) "
            f"**{_num(sw.get('host_overhead_ms'))} ms/step**"
            + ("" if per_k is None else f", {_num(per_k)} ms per 1,000 particles")
            + ":",
            "",
            *_rows_table(sw.get("rows") or []),
        ]
    th = [r for r in rep.get("threads") or [] if isinstance(r, dict)]
    if th:
        lines += [
            "The uniform block with every loop of a step on the launching thread against Taichi's "
            "thread pool (both in one process, rounds in turn, best round of each; CPU scenes "
            "of up to 12,000 particles take the first):",
            "",
            *_table(
                ["particles", "one thread (ms/step)", "thread pool (ms/step)", "ratio", "max |dx| (m)"],
                (
                    [
                        r.get("particles"),
                        r.get("one_thread_ms_per_step"),
                        r.get("pool_ms_per_step"),
                        r.get("ratio_one_thread_to_pool"),
                        r.get("max_position_difference_m"),
                    ]
                    for r in th
                ),
            ),
            "",
        ]
    d = rep.get("end_to_end")
    if d and "total_s" in d:
        r = d.get("report", {})
        anew = d.get("fill_anew") or {}
        cached = " (kernels and particle fill cached, as when a run is repeated after an edit)"
        reps = d.get("repeats_total_s") or []
        median_of = f", the median of {len(reps)} repeats (" + ", ".join(f"{x:.1f}" for x in reps) + " s)"
        lines += [
            f"End to end (the bundled demo: simulate with prediction, then export; fresh process)"
            f"{cached if r.get('fill_cached') else ''}{median_of if reps else ''}: "
            f"**{d['total_s']:.1f} s** — simulate {d['simulate_s']:.1f} s (compile "
            f"{r.get('compile_s') or 0:.1f} s, predict {r.get('predict_s') or 0:.1f} s, "
            f"{_num(r.get('steps'))} steps of {_num(r.get('particles'))} particles), export "
            f"{d['export_s']:.1f} s."
            + (
                f" Filling the particles anew (kernels cached): {anew['total_s']:.1f} s."
                if "total_s" in anew
                else ""
            ),
            "",
        ]
    elif d:
        lines += ["End to end: failed (see the JSON's `end_to_end.error`).", ""]
    tl = rep.get("timeline")
    if isinstance(tl, dict) and "ms_per_step" in tl:
        lines += [
            f"The demo with `{tl['timeline']}` for {tl['duration_s']:g} s through the viewer's checkpointed "
            f"run (contacts looked at every step; fresh process, kernels cached): **{tl['ms_per_step']:.3f} "
            f"ms a step** over {_num(tl.get('steps'))} steps, one `contacts()` call "
            f"{tl['contacts_us']:.0f} us; the same scene without the timeline (the steps to each frame in "
            f"one launch; the duck stays rubber) {tl['no_timeline_ms_per_step']:.3f} ms a step.",
            "",
        ]
    elif isinstance(tl, dict):
        lines += ["Timeline run: failed (see the JSON's `timeline.error`).", ""]
    sw = rep.get("sweep")
    if isinstance(sw, dict) and sw.get("runs"):
        ratio = sw.get("ratio")
        lines += [
            f"`physchoreo sweep` of {_num(sw.get('variants'))} variants "
            f"({sw.get('scene', 'a tiny scene')}) on a local Ray instance, 1 CPU per task"
            + (
                ""
                if ratio is None
                else f": **{ratio:.2f}x** variants per minute with {sw['ratio_workers'][1]} workers "
                f"against {sw['ratio_workers'][0]}"
            )
            + (
                ""
                if sw.get("ratio_after_start") is None
                else f" ({sw['ratio_after_start']:.2f}x without the Ray start)"
            )
            + ". Task overhead is the task's wall time less the variant's own simulate wall time; "
            "first variant is the extra compile time of a worker process's first variant (kernel "
            "cache warm); scheduling is the sweep's wall time less the Ray start and the busiest "
            "worker's task time, per variant.",
            "",
        ]
        lines += _table(
            [
                "workers",
                "variants",
                "done",
                "wall_s",
                "variants/min",
                "after Ray start",
                "Ray start (s)",
                "task overhead (s)",
                "first variant (+s)",
                "scheduling (s/variant)",
                "simulate (s, mean)",
            ],
            (
                [
                    r.get("workers"),
                    r.get("variants"),
                    r.get("done"),
                    r.get("wall_s"),
                    r.get("variants_per_minute"),
                    r.get("variants_per_minute_after_start"),
                    r.get("ray_start_s"),
                    r.get("task_overhead_s"),
                    r.get("first_variant_extra_s"),
                    r.get("scheduling_s"),
                    r.get("mean_simulate_wall_s"),
                ]
                for r in sw["runs"]
            ),
        )
        lines.append("")
    elif isinstance(sw, dict) and sw.get("error"):
        lines += [f"Sweep: failed ({sw['error'][:200]}).", ""]
    return lines


def _scalar(v: Any) -> bool:
    return v is None or isinstance(v, (int, float, str, bool))


def _rows_table(rows: list) -> list[str]:
    """A list of row dicts as a table of the columns that are scalar in every row."""
    rows = [r for r in rows if isinstance(r, dict)]
    if not rows:
        return []
    cols = [k for k in dict.fromkeys(k for r in rows for k in r) if all(_scalar(r.get(k)) for r in rows)]
    return [*_table(cols, ([r.get(k) for k in cols] for r in rows)), ""]


def _row_lists(rep: dict) -> list[str]:
    """The keys of a report that hold its result rows: ``rows``, ``rows_<what>``."""
    return [k for k, v in rep.items() if (k == "rows" or k.startswith("rows_")) and isinstance(v, list)]


def _generic(rep: dict) -> list[str]:
    """Any report: its scalar values and small mappings of scalars, then each list of rows."""
    lines: list[str] = []
    keys = _row_lists(rep)
    scalars = {
        k: v for k, v in rep.items() if k not in RUN_KEYS and k not in keys and k != "bench" and _scalar(v)
    }
    if scalars:
        lines += [", ".join(f"`{k}` {_num(v)}" for k, v in scalars.items()), ""]
    for k, v in rep.items():
        if isinstance(v, dict) and k not in RUN_KEYS and v and all(_scalar(x) for x in v.values()):
            lines += [f"`{k}`: " + ", ".join(f"{kk} {_num(x)}" for kk, x in v.items()), ""]
    for k in keys:
        if len(keys) > 1:
            lines += [f"`{k}`:", ""]
        lines += _rows_table(rep[k])
    return lines


def _fill(rep: dict) -> list[str]:
    lines: list[str] = []
    g = rep.get("goal") or {}
    if g:
        met = "met" if g.get("met") else "**not met**"
        lines += [
            f"Goal: an open mesh of {_num(g.get('triangles'))} triangles filled with "
            f"{_num(g.get('particles'))} particles in **{_num(g.get('fill_s'))} s** (limit "
            f"{_num(g.get('limit_s'))} s): {met}."
            + (
                f" Fill time grows as particles^{rep['slope_particles']:.2f}."
                if isinstance(rep.get("slope_particles"), (int, float))
                else ""
            ),
            "",
        ]
    for key, title in (("rows_triangles", "against triangles"), ("rows_particles", "against particles")):
        if rep.get(key):
            lines += [f"Fill time {title}:", ""]
            lines += _rows_table(rep[key])
    return lines


#: What each benchmark measures (prose only: every figure on the page comes from the JSON).
INTRO = {
    "accuracy": (
        "Cases with known answers, each swept over grid resolution, `c_max` and the CFL number "
        "around a base setting (middle grid, no bound, CFL 0.4); each is described in "
        "`app/bench/accuracy.py`. Among them: `axial_bar`: first axial mode of "
        "a free-free bar (E 1e6 Pa, nu 0, rho 1000), two fixed-free bars of length L joined at the "
        "nodal plane, T = 4L/c; `free_fall`: drop of a block against g t²/2; `sliding_block`: a "
        "stiff elastic block launched along the ground stops after v²/(2 mu g) (centre-of-mass "
        "travel), and `sliding_rigid_xpbd` the same block on the rigid solver; `dam_break`: the "
        "front Z = x/a of a water column (a wide, 2a high, slip floor) at the times T = t "
        "sqrt(2g/a) of Martin & Moyce (1952). The dam break's `error` is against a reference run "
        "on twice the finest grid (the discretisation error); its error against the experiment "
        "is given beside it and cannot fall to zero (the experiment's front lags an inviscid "
        "one). `wall_s` excludes compilation; step counts do not depend on the machine."
    ),
    "stability": (
        "One layout (a cube of particles above the ground in a closed box, every material "
        "compiled) and many cases: E from 1e2 to 1e12 Pa, nu up to 0.499, rho 1 and 20,000, "
        "50 m/s impacts into the ground and a wall, large extra accelerations and gravity, a cube "
        "whose halves differ by ten orders of magnitude in E under each `sim.bound`, and "
        "instantaneous swaps between every ordered pair of materials. `finite`: no NaN/inf and no "
        "divergence; `inside`: every particle in the domain and above the ground; `energy_growth` "
        "= max over frames of (E(t) - E0 - W(t)) / (E0 + max|W|), E kinetic plus gravitational "
        "energy and W the work of the extra acceleration (0: never more than was put in)."
    ),
    "speed": (
        "An elastic block falling in a box that fits it (2 particles per cell and axis), our "
        "solver against a minimal single-material MLS-MPM kernel (`app/bench/_reference.py`: "
        "textbook atomic P2G, full-grid update, G2P) on the same particles, grid and dt, each "
        "size in its own process, timed in interleaved rounds (best round). `ratio` is the "
        "reference's time over ours; `max |x_ours - x_ref|` shows both move the block alike. "
        "Peak RSS growth includes the kernels' JIT memory, which dominates at small sizes."
    ),
    "fill": (
        "Interior fill (`engine.particles.fill_object`, what `simulate` runs) of meshes the bench "
        "makes itself: a closed sphere, an open one, a self-intersecting triangle soup and a "
        "cluster of small spheres in one part; against triangle count at a fixed particle target, "
        "and against particle count for the open mesh."
    ),
}
#: Keys each section renders itself; any other list of rows in a report is shown after it.
HANDLED = {
    "accuracy": {"rows", "bound_price", "references", "layouts"},
    "liquids": {"rows", "bound_price", "references", "layouts"},
    "stability": {"rows"},
    "speed": {"rows", "scaling", "threads"},
    "fill": {"rows_triangles", "rows_particles"},
}

SECTIONS: dict[str, tuple[str, Callable[[dict], list[str]]]] = {
    "accuracy": ("Accuracy: error against run time", _accuracy),
    "liquids": ("Liquids: floating, sinking and hydrostatics (bench accuracy --cases liquids)", _accuracy),
    "stability": ("Stability: extreme parameters, impacts and material swaps", _stability),
    "speed": ("Speed: throughput against a minimal MLS-MPM kernel", _speed),
    "fill": ("Fill: interior-fill time against triangles and particles", _fill),
}


def _extras(rep: dict, handled: set[str]) -> list[str]:
    """Lists of rows a section does not know (added to a benchmark after this page was written)."""
    lines: list[str] = []
    for k, v in rep.items():
        if k in handled or k in RUN_KEYS or not isinstance(v, list) or not v:
            continue
        if all(isinstance(r, dict) for r in v):
            lines += [f"`{k}`:", "", *_rows_table(v)]
    return lines


def render(reports: dict[str, dict], images: dict[str, str] | None = None, command: str | None = None) -> str:
    """Markdown for `reports` (name -> the bench's JSON), known benchmarks first. `images` maps
    a name to the link of its PNG; `command` is the one that writes the page (said at the top)."""
    images = images or {}
    names = [n for n in ORDER if n in reports] + sorted(n for n in reports if n not in ORDER)
    lines = ["# Benchmarks", ""]
    lines += [
        "This page is generated from the benchmarks' JSON files; do not edit it by hand"
        + (f" (regenerate: `{command}`)." if command else "."),
        "Each section gives the command that measured it, when and on which machine. Wall times depend "
        "on the machine and its load; step counts and errors do not.",
        "",
    ]
    for n in names:
        rep = reports[n]
        title, fn = SECTIONS.get(n, (n, _generic))
        lines += [f"## {title}", ""]
        lines += [
            f"- command: `{rep.get('command', f'physchoreo bench {n}')}`",
            f"- date: {rep.get('date', 'not recorded')}"
            + (f"; {rep['wall_s']:.0f} s in all" if isinstance(rep.get("wall_s"), (int, float)) else ""),
            f"- machine: {machine_line(rep.get('machine'))}"
            + (f"; Taichi backend {rep['backend']}" if rep.get("backend") else ""),
        ]
        if rep.get("quick"):
            lines.append("- `--quick`: tiny grids and few cases (a smoke test, not the full benchmark)")
        lines.append("")
        if n in INTRO:
            lines += [INTRO[n], ""]
        lines += _figure(n, images.get(n))
        lines += fn(rep)
        if n in HANDLED:
            lines += _extras(rep, HANDLED[n])
    return "\n".join(lines).rstrip() + "\n"


def load_reports(folder: str | Path) -> dict[str, dict]:
    """Every ``NAME.json`` in `folder` that a benchmark wrote (a dict with ``rows`` or
    ``rows_<what>`` lists)."""
    out: dict[str, dict] = {}
    for p in sorted(Path(folder).glob("*.json")):
        try:
            data = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            continue
        if isinstance(data, dict) and _row_lists(data):
            out[p.stem] = data
    return out


def write_benchmarks_md(
    folder: str | Path, out: str | Path | None = None, command: str | None = None
) -> Path:
    """Render every bench JSON in `folder` to `out` (default ``folder/benchmarks.md``), atomically;
    images are linked relative to the page. Returns the path written."""
    from app.io import write_text_atomic

    folder = Path(folder)
    out = Path(out) if out is not None else folder / "benchmarks.md"
    reports = load_reports(folder)
    images = {}
    for n in reports:
        png = folder / f"{n}.png"
        if png.exists():
            images[n] = Path(os.path.relpath(png.resolve(), out.resolve().parent)).as_posix()
    out.parent.mkdir(parents=True, exist_ok=True)
    write_text_atomic(out, render(reports, images, command))
    return out


def run_docs(args: Any) -> int:
    """`physchoreo bench docs --from DIR --out FILE.md`; a folder without any bench JSON is bad
    input (InputError: exit 2)."""
    from engine.yamlio import InputError, Problem

    src = getattr(args, "from_dir", None) or "."
    if not load_reports(src):
        msg = "no benchmark JSON here (NAME.json from `physchoreo bench NAME --out DIR`)"
        raise InputError([Problem(str(src), None, "--from", msg)])
    out = write_benchmarks_md(src, args.out, command=f"physchoreo bench docs --from {src} --out {args.out}")
    print(f"wrote {out}")
    return 0


__all__ = ["load_reports", "machine", "machine_line", "render", "run_docs", "write_benchmarks_md"]
