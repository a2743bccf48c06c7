"""Measured reports: `physchoreo bench accuracy|stability|speed --out DIR [--quick]`.

Each command writes DIR/<name>.json and DIR/<name>.png (matplotlib, Agg) atomically and prints
a table. --quick runs tiny grids and few cases (seconds to tens of seconds, for tests). Each run
also writes DIR/benchmarks.md from every bench JSON in DIR; `physchoreo bench docs --from DIR
--out FILE.md` renders a folder of them (app.bench.report_md).
Public surface: add_bench_args(parser), run_bench(args) -> exit code, and run_report(name, out,
quick) -> the report dict.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any

BENCHES = ("accuracy", "stability", "speed", "fill")


def add_bench_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Add the bench command's arguments to `parser` (a subparser)."""
    parser.add_argument(
        "which", choices=(*BENCHES, "docs"), help="which report (docs: render JSON to markdown)"
    )
    parser.add_argument(
        "--out",
        required=True,
        metavar="DIR",
        help="folder for <which>.json and <which>.png (docs: the .md file)",
    )
    parser.add_argument("--from", dest="from_dir", metavar="DIR", help="docs: folder of bench JSON files")
    parser.add_argument("--quick", action="store_true", help="tiny grids, few cases (for tests)")
    parser.add_argument(
        "--cases",
        metavar="NAMES",
        help="accuracy: comma-separated case names, or 'liquids' for the liquid validations "
        "(written as liquids.json/.png; they take tens of minutes on a CPU); default: the other cases",
    )
    parser.add_argument(
        "--arch", choices=("cpu", "cuda", "auto"), default="cpu", help="Taichi backend (default cpu)"
    )
    return parser


def accuracy_cases(spec: str | None) -> tuple[str | None, tuple[str, ...] | None]:
    """`--cases` of bench accuracy -> (report name, case names); (None, None) for the default.
    Raises InputError naming the allowed cases."""
    if not spec:
        return None, None
    from engine.yamlio import InputError, Problem

    from .accuracy import CASES, LIQUID_CASES

    if spec.strip() == "liquids":
        return "liquids", LIQUID_CASES
    names = tuple(n.strip() for n in spec.split(",") if n.strip())
    bad = [n for n in names if n not in CASES]
    if bad or not names:
        allowed = "liquids, or any of " + ", ".join(CASES)
        raise InputError(
            [
                Problem(
                    "--cases", None, "cases", f"unknown case {', '.join(bad) or '(none)'}; allowed: {allowed}"
                )
            ]
        )
    return None, names


def run_report(name: str, out: str | Path, quick: bool = False, log=print, cases: str | None = None) -> dict:
    """Run one benchmark, write out/<name>.json and out/<name>.png; returns the report.
    cases: bench accuracy's --cases (the liquid set writes out/liquids.json)."""
    import os

    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    from app.io import atomic_path, write_json_atomic

    from .report_md import cpu_ticks, load_1min, machine, write_benchmarks_md

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    load0, ticks0 = load_1min(), cpu_ticks()
    import importlib

    if name not in BENCHES:
        raise ValueError(f"unknown benchmark {name!r}; one of {', '.join(BENCHES)}")
    mod: Any = importlib.import_module(f"app.bench.{name}")
    stem = name
    if name == "accuracy":
        alias, names = accuracy_cases(cases)
        stem = alias or name
        if names is None:  # the default: every case but the long liquid validations
            names = tuple(n for n in mod.CASES if n not in mod.LIQUID_CASES) if not quick else None
        report = mod.run_accuracy(quick=quick, cases=names, log=log)
    elif name == "stability":
        report = mod.run_stability(quick=quick, log=log)
    elif name == "fill":
        report = mod.run_fill(quick=quick, log=log)
    else:
        report = mod.run_speed(quick=quick, out=out, log=log)
    report["command"] = (
        f"physchoreo bench {name} --out {out}"
        + (f" --cases {cases}" if cases else "")
        + (" --quick" if quick else "")
    )
    report["wall_s"] = time.perf_counter() - t0
    report["date"] = time.strftime("%Y-%m-%d %H:%M:%S %Z")
    report["machine"] = machine(load=load0, ticks0=ticks0)
    write_json_atomic(out / f"{stem}.json", report)
    with atomic_path(out / f"{stem}.png") as tmp:
        mod.plot(report, tmp)
    write_benchmarks_md(out)  # DIR/benchmarks.md from every bench JSON in DIR
    report["table"] = mod.table(report)
    report["stem"] = stem
    return report


def run_bench(args: argparse.Namespace) -> int:
    """Run the bench command; exit 0 done, 1 when a stability case ends non-finite or outside."""
    import os

    if args.which == "docs":
        from .report_md import run_docs

        return run_docs(args)
    os.environ["PHYSCHOREO_BENCH_ARCH"] = getattr(args, "arch", "cpu") or "cpu"
    if getattr(args, "cases", None) and args.which != "accuracy":
        print(f"error: --cases: only bench accuracy takes it, not {args.which}", file=sys.stderr)
        return 2
    report = run_report(  # a bad --cases raises InputError: the CLI's exit 2
        args.which, args.out, quick=args.quick, log=lambda s: print(s, flush=True), cases=args.cases
    )
    print(report["table"])
    out = Path(args.out)
    stem = report.get("stem", args.which)  # bench accuracy --cases liquids writes liquids.json
    print(f"wrote {out / (stem + '.json')} and {out / (stem + '.png')} in {report['wall_s']:.0f} s")
    if args.which == "stability" and not (report["all_finite"] and report["all_inside"]):
        bad = [r["case"] for r in report["rows"] if not (r["finite"] and r["inside"])]
        print(f"error: {len(bad)} case(s) did not end finite and inside: {', '.join(bad)}", file=sys.stderr)
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    """Stand-alone entry (python -m app.bench) until the CLI wires the subcommand."""
    return run_bench(add_bench_args(argparse.ArgumentParser(prog="physchoreo bench")).parse_args(argv))


__all__ = ["BENCHES", "add_bench_args", "main", "run_bench", "run_report"]
