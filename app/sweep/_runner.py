"""Running a sweep on Ray: one task per variant, resumable, every outcome recorded.

Without an address a local Ray instance is started for the command and stopped at its end
(``ray.init(address="local")``: always a fresh one, never someone else's cluster); with
``--address`` the driver joins an existing cluster (``ray start --head`` on one machine,
``ray start --address HEAD:PORT`` on the others) and leaves it running. The sweep folder and the
scene's meshes must be at the same path on every node (a shared file system), since each task
writes its variant's folder and reads the meshes by their absolute paths.
"""

from __future__ import annotations

import csv
import io
import json
import logging
import sys
import time
from pathlib import Path
from typing import Any

from ._spec import Sweep, Variant, read_sweep
from ._task import STRIP, check_complete, farewell, run_variant

#: Ray re-runs a task whose worker process died this many times before the variant counts as failed.
TASK_RETRIES = 3
#: The contact sheet shows at most this many variants (the first ones of the file).
MAX_SHEET_ROWS = 300
CSV_COLUMNS = ("id", "status", "reason", "wall_s", "steps", "particles", "scale_min", "dir")
EXIT_OK, EXIT_ERROR, EXIT_DIVERGED = 0, 1, 3


def exit_code(records: list[dict]) -> int:
    """0 when every variant is done, 3 when some diverged and none failed, 1 otherwise."""
    st = {r["status"] for r in records}
    if st <= {"done"}:
        return EXIT_OK
    if "failed" not in st:
        return EXIT_DIVERGED
    return EXIT_ERROR


def _public(rec: dict) -> dict:
    """A record as sweep.json keeps it (no traceback, no internal file sizes)."""
    keep = {k: v for k, v in rec.items() if k not in ("traceback", "sizes", "files", "fingerprint")}
    return keep


def write_tables(out: Path, sweep: Sweep, records: list[dict]) -> None:
    """DIR/sweep.json (a list of variant records) and DIR/sweep.csv (one row each), atomically."""
    from app.io import write_json_atomic, write_text_atomic

    recs = [_public(r) for r in records]
    write_json_atomic(out / "sweep.json", recs)
    paths = [a.path for a in sweep.axes]
    buf = io.StringIO()
    w = csv.writer(buf)
    w.writerow([*CSV_COLUMNS[:2], *paths, *CSV_COLUMNS[2:], "video", "trajectory"])
    for r in recs:
        vals = [
            json.dumps(r["values"].get(p)) if isinstance(r["values"].get(p), list) else r["values"].get(p)
            for p in paths
        ]
        row = [r["id"], r["status"], *vals, *[r.get(k) for k in CSV_COLUMNS[2:]]]
        row += [r.get("paths", {}).get("video", ""), r.get("paths", {}).get("trajectory", "")]
        w.writerow(["" if x is None else x for x in row])
    write_text_atomic(out / "sweep.csv", buf.getvalue())


def contact_sheet(out: Path, variants: list[Variant], records: list[dict]) -> Path:
    """DIR/contact_sheet.png: one strip of frames per variant, labelled with its values and
    status (a grey band for a variant without frames); the first MAX_SHEET_ROWS variants."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np
    from PIL import Image

    from app.io import write_bytes_atomic

    by_id = {r["id"]: r for r in records}
    more = len(variants) - MAX_SHEET_ROWS
    variants = variants[:MAX_SHEET_ROWS]
    strips = []
    for v in variants:
        p = out / v.id / STRIP
        img = None
        if p.is_file():
            try:
                img = np.asarray(Image.open(p).convert("RGB"))
            except OSError:
                img = None
        strips.append(img)
    wmax = max([s.shape[1] for s in strips if s is not None] or [600])
    hrow = max([s.shape[0] for s in strips if s is not None] or [96])
    dpi = 100
    label_h = 22
    footer = label_h if more > 0 else 0
    fig_h = (len(variants) * (hrow + label_h) + footer) / dpi + 0.1
    fig = plt.figure(figsize=(wmax / dpi, fig_h), dpi=dpi, facecolor="white")
    total = len(variants) * (hrow + label_h) + footer
    for i, (v, img) in enumerate(zip(variants, strips, strict=True)):
        top = 1 - (i * (hrow + label_h)) / total
        rec = by_id.get(v.id, {})
        status = rec.get("status", "?")
        color = {"done": "black", "diverged": "darkorange", "failed": "firebrick"}.get(status, "gray")
        fig.text(
            0.005, top - 0.3 * label_h / total, f"{v.id}  {v.label(90)}  [{status}]",
            fontsize=8, va="top", ha="left", color=color, family="monospace",
        )  # fmt: skip
        ax = fig.add_axes((0, top - (hrow + label_h) / total, 1, hrow / total))
        ax.set_axis_off()
        if img is not None:
            ax.imshow(img, extent=(0, img.shape[1], img.shape[0], 0), interpolation="nearest")
            ax.set_xlim(0, wmax)
            ax.set_ylim(hrow, 0)
        else:
            ax.set_xlim(0, wmax)
            ax.set_ylim(hrow, 0)
            ax.add_patch(plt.Rectangle((0, 0), wmax, hrow, color="0.85"))
            ax.text(8, hrow / 2, str(rec.get("reason") or "no frames")[:120], fontsize=7, va="center")
    if more > 0:
        note = f"... and {more} more variants (sweep.csv)"
        fig.text(0.5, 0.3 * footer / total, note, fontsize=8, ha="center")
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, facecolor="white")
    plt.close(fig)
    return write_bytes_atomic(out / "contact_sheet.png", buf.getvalue())


def _job(sweep: Sweep, v: Variant, out: Path, cpus: float) -> dict:
    return {
        "id": v.id,
        "dir": str((out / v.id).resolve()),
        "scene_text": v.scene_text,
        "timeline_text": v.timeline_text,
        "paint": sweep.paint_path.read_bytes() if sweep.paint_path is not None else None,
        "values": v.values,
        "outputs": list(sweep.outputs),
        "export": dict(sweep.export),
        "fingerprint": v.fingerprint,
        "cpus": max(1, int(round(cpus))) if cpus > 0 else 1,
    }


def _failed(v: Variant, out: Path, reason: str) -> dict:
    return {
        "id": v.id,
        "values": v.values,
        "status": "failed",
        "reason": reason,
        "wall_s": None,
        "steps": None,
        "particles": None,
        "scale_min": None,
        "dir": v.id,
        "paths": {},
    }


#: Seconds to wait for the worker processes to write Taichi's kernel cache and exit.
FAREWELL_WAIT_S = 20.0


def _farewell(ray: Any, records: dict[str, dict], cpus: float, gpus: float) -> None:
    """Let each worker process that ran a variant exit normally (writing the kernel cache)."""
    import socket

    ran = [r for r in records.values() if r.get("pid") and not r.get("resumed")]
    n = len({(r.get("host"), r.get("pid")) for r in ran})
    if n == 0:
        return
    fn = ray.remote(num_cpus=float(cpus), num_gpus=float(gpus), max_calls=1, max_retries=0)(farewell)
    try:
        gone = ray.get([fn.remote() for _ in range(n)], timeout=FAREWELL_WAIT_S)
    except Exception:  # noqa: BLE001  (only the cache is at stake)
        return
    here = socket.gethostname()
    deadline = time.perf_counter() + FAREWELL_WAIT_S
    for host, pid in gone:
        while host == here and _alive(pid) and time.perf_counter() < deadline:
            time.sleep(0.1)


def _alive(pid: int) -> bool:
    import os

    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def run_sweep(
    sweep_path: str | Path,
    out_dir: str | Path,
    *,
    address: str | None = None,
    cpus_per_task: float = 1.0,
    gpus_per_task: float = 0.0,
    progress: bool = True,
    ray_init: dict | None = None,
) -> dict:
    """Run every variant of a sweep file not already complete in ``out_dir``.

    Raises InputError for a bad sweep file (before Ray starts). ``ray_init``: extra arguments of
    the local ``ray.init`` (e.g. ``num_cpus``). Returns {"variants": records in sweep order,
    "exit_code", "ran", "resumed", "ray_start_s", "wall_s"}; DIR/sweep.json, sweep.csv and
    contact_sheet.png are written (sweep.json also after each finished variant)."""
    t_start = time.perf_counter()
    sweep = read_sweep(sweep_path)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    records: dict[str, dict] = {}
    todo: list[Variant] = []
    for v in sweep.variants:
        rec = check_complete(out / v.id, v.fingerprint)
        if rec is None:
            todo.append(v)
        else:
            rec = dict(rec)
            rec["resumed"] = True
            records[v.id] = rec
    ordered = lambda: [records[v.id] for v in sweep.variants if v.id in records]  # noqa: E731
    resumed = len(records)
    ray_start_s = 0.0
    bar = None
    if progress:
        try:
            from tqdm import tqdm

            bar = tqdm(
                total=len(sweep.variants),
                initial=resumed,
                unit="variant",
                desc="sweep",
                file=sys.stderr,
                dynamic_ncols=True,
            )
        except ImportError:  # pragma: no cover
            bar = None
    if todo:
        import ray

        t0 = time.perf_counter()
        own = address is None
        kw: dict[str, Any] = {
            "include_dashboard": False,
            "log_to_driver": False,
            "logging_level": logging.WARNING,
        }
        if own:
            kw.update(ray_init or {})
            ray.init(address="local", **kw)
        else:
            ray.init(address=address, log_to_driver=False, logging_level=logging.WARNING)
        ray_start_s = time.perf_counter() - t0
        try:
            remote = ray.remote(run_variant).options(
                num_cpus=float(cpus_per_task),
                num_gpus=float(gpus_per_task),
                max_retries=TASK_RETRIES,
                retry_exceptions=False,
                name="physchoreo-variant",
            )
            pending = {remote.remote(_job(sweep, v, out, cpus_per_task)): v for v in todo}
            while pending:
                done, _ = ray.wait(list(pending), num_returns=1)
                for ref in done:
                    v = pending.pop(ref)
                    try:
                        rec = ray.get(ref)
                    except Exception as exc:  # noqa: BLE001  (worker died past its retries, ...)
                        rec = _failed(v, out, f"{exc.__class__.__name__}: {' '.join(str(exc).split())[:300]}")
                    rec["resumed"] = False
                    records[v.id] = rec
                    write_tables(out, sweep, ordered())
                    if bar is not None:
                        bar.set_postfix_str(f"{v.id} {rec['status']}")
                        bar.update(1)
            _farewell(ray, records, cpus_per_task, gpus_per_task)
        finally:
            if bar is not None:
                bar.close()
            ray.shutdown()
    elif bar is not None:
        bar.close()
    recs = ordered()
    write_tables(out, sweep, recs)
    contact_sheet(out, sweep.variants, recs)
    return {
        "variants": recs,
        "exit_code": exit_code(recs),
        "ran": len(todo),
        "resumed": resumed,
        "ray_start_s": ray_start_s,
        "wall_s": time.perf_counter() - t_start,
        "sweep": sweep,
    }


# ---------------------------------------------------------------------------- command line
def add_sweep_args(p: Any) -> Any:
    """Arguments of `physchoreo sweep` (a subparser)."""
    p.add_argument("sweep", metavar="SWEEP.yaml", help="sweep file: base scene, vary, outputs")
    p.add_argument("--out", required=True, metavar="DIR", help="sweep folder (one sub-folder per variant)")
    p.add_argument(
        "--address",
        metavar="ADDR",
        help="an existing Ray cluster (HEAD:PORT, or 'auto'); default: a local Ray instance for this run",
    )
    p.add_argument(
        "--cpus-per-task", type=float, default=1.0, metavar="N", help="CPUs per variant (default 1)"
    )
    p.add_argument(
        "--gpus-per-task", type=float, default=0.0, metavar="N", help="GPUs per variant (default 0)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    return p


def run_sweep_cmd(args: Any) -> int:
    """`physchoreo sweep`: exit 0 all done, 3 some diverged (none failed), 1 some failed, 2 bad file."""
    if not args.cpus_per_task > 0 or args.gpus_per_task < 0:
        from engine.yamlio import InputError, Problem

        raise InputError(
            [
                Problem(
                    "command line", None, "--cpus-per-task/--gpus-per-task", "CPUs must be > 0 and GPUs >= 0"
                )
            ]
        )
    res = run_sweep(
        args.sweep,
        args.out,
        address=args.address,
        cpus_per_task=args.cpus_per_task,
        gpus_per_task=args.gpus_per_task,
        progress=not args.quiet,
    )
    recs = res["variants"]
    counts = {s: sum(r["status"] == s for r in recs) for s in ("done", "diverged", "failed")}
    out = Path(args.out)
    print(
        f"{len(recs)} variants: {counts['done']} done, {counts['diverged']} diverged, "
        f"{counts['failed']} failed "
        f"({res['ran']} run, {res['resumed']} already complete) in {res['wall_s']:.1f} s"
    )
    for r in recs:
        if r["status"] != "done":
            vals = ", ".join(f"{k}={v}" for k, v in r["values"].items())
            print(f"  {r['id']} {r['status']} ({vals}): {r.get('reason')}", file=sys.stderr)
    print(f"wrote {out / 'sweep.json'}, {out / 'sweep.csv'}, {out / 'contact_sheet.png'}")
    return int(res["exit_code"])
