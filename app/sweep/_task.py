"""One variant of a sweep: simulate + export into its folder. Runs inside a Ray worker (or any
process): it takes plain data and returns a plain record, never raising for a failed variant.

The folder is complete only once ``variant.json`` is written, last, after every output (each
written atomically); a rerun checks that file and the outputs it lists (:func:`check_complete`)
before it skips a variant.
"""

from __future__ import annotations

import io
import json
import os
import socket
import sys
import time
import traceback
import zipfile
from pathlib import Path
from typing import Any

import numpy as np

MARKER = "variant.json"
STRIP = "strip.png"
#: Frames of a variant's strip on the contact sheet, and the height of each, px.
STRIP_FRAMES = 4
STRIP_HEIGHT = 96
THREAD_VARS = (
    "OMP_NUM_THREADS",
    "MKL_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "NUMEXPR_NUM_THREADS",
    "TI_CPU_MAX_NUM_THREADS",  # read by ti.init (cpu_max_num_threads)
)


def set_threads(n: int) -> None:
    """Threads of Taichi, torch and the BLAS pools follow the task's CPUs. Taichi reads its
    setting when it starts (the first variant of a worker process); torch is set now if loaded."""
    n = max(1, int(n))
    for k in THREAD_VARS:
        os.environ[k] = str(n)
    if "torch" in sys.modules:
        try:
            sys.modules["torch"].set_num_threads(n)
        except Exception:  # noqa: BLE001  (best effort: an odd torch build)
            pass


def output_paths(outputs: tuple[str, ...] | list[str], render: str) -> dict[str, str]:
    """Output kind -> file or folder name inside the variant folder."""
    out = {"trajectory": "trajectory.npz", "report": "report.json"}
    if "video" in outputs:
        out["video"] = "control.mp4"
        if render == "both":
            out["depth_video"] = "control_depth.mp4"
    if "rrd" in outputs:
        out["rrd"] = "rollout.rrd"
    if "ply" in outputs:
        out["ply"] = "ply"
    if "usd" in outputs:
        out["usd"] = "rollout.usdc"
    return out


def _sizes(folder: Path, paths: dict[str, str]) -> dict[str, int]:
    """Bytes of each output (a folder: the sum of its files)."""
    out = {}
    for k, rel in paths.items():
        p = folder / rel
        if p.is_dir():
            out[k] = int(sum(f.stat().st_size for f in p.iterdir() if f.is_file()))
        elif p.is_file():
            out[k] = int(p.stat().st_size)
    return out


def check_complete(folder: str | os.PathLike, fingerprint: str) -> dict | None:
    """The record of a finished variant (done or diverged) whose outputs are all there, from the
    same inputs (``fingerprint``); None when it must be (re)done. Checked: the marker, the
    report, the trajectory's arrays, and the size of every output against the marker's."""
    folder = Path(folder)
    try:
        rec = json.loads((folder / MARKER).read_text())
        if rec.get("fingerprint") != fingerprint or rec.get("status") not in ("done", "diverged"):
            return None
        rep = json.loads((folder / "report.json").read_text())
        if int(rep.get("frames", -1)) < 1:
            return None
        with zipfile.ZipFile(folder / "trajectory.npz") as z:
            names = set(z.namelist())
        if not {"positions.npy", "times.npy", "material.npy"} <= names:
            return None
        sizes = _sizes(folder, {k: v for k, v in rec.get("files", {}).items()})
        if sizes != rec.get("sizes"):
            return None
        if not (folder / STRIP).is_file():
            return None
        return rec
    except (OSError, ValueError, KeyError, TypeError, zipfile.BadZipFile):
        return None


def _strip_from_video(path: Path) -> np.ndarray | None:
    from app.export import read_video

    frames = list(read_video(path))
    if not frames:
        return None
    idx = np.linspace(0, len(frames) - 1, STRIP_FRAMES).round().astype(int)
    return np.concatenate([_thumb(frames[i]) for i in idx], axis=1)


def _thumb(img: np.ndarray) -> np.ndarray:
    """Downscale an (H, W, 3) image to STRIP_HEIGHT rows (nearest pixel)."""
    h, w = img.shape[:2]
    nh = min(STRIP_HEIGHT, h)
    nw = max(1, round(w * nh / h))
    rows = (np.arange(nh) * h / nh).astype(int)
    cols = (np.arange(nw) * w / nw).astype(int)
    return img[rows][:, cols]


def _strip_from_trajectory(path: Path) -> np.ndarray:
    """Side views (x right, z up) of a few frames, particles coloured by part."""
    from app.export import part_palette

    with np.load(path) as z:
        pos = np.asarray(z["positions"], np.float32)
        part = np.asarray(z["part"])
        n_parts = len(z["part_names"])
    h = STRIP_HEIGHT
    w = int(h * 1.6)
    pal = part_palette(max(n_parts, 1))
    finite: Any = np.isfinite(pos).all(axis=2)  # (F, N) bool
    pts = pos[finite] if finite.any() else np.zeros((1, 3), np.float32)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    span = max(float(hi[0] - lo[0]), float(hi[2] - lo[2]), 1e-6) * 1.1
    cx, cz = 0.5 * (lo[0] + hi[0]), 0.5 * (lo[2] + hi[2])
    scale = (h - 4) / span
    tiles = []
    for f in np.linspace(0, len(pos) - 1, STRIP_FRAMES).round().astype(int):
        img = np.full((h, w, 3), 24, np.uint8)
        ok = finite[f]
        u = ((pos[f, ok, 0] - cx) * scale + w / 2).astype(int)
        v = (h / 2 - (pos[f, ok, 2] - cz) * scale).astype(int)
        keep = (u >= 0) & (u < w) & (v >= 0) & (v < h)
        img[v[keep], u[keep]] = pal[np.clip(part[ok][keep], 0, len(pal) - 1)]
        tiles.append(img)
    return np.concatenate(tiles, axis=1)


def write_strip(folder: Path, paths: dict[str, str]) -> None:
    """DIR/<id>/strip.png: a few frames of the variant (from its video when it has one)."""
    from PIL import Image

    from app.io import write_bytes_atomic

    strip = None
    if "video" in paths and (folder / paths["video"]).is_file():
        try:
            strip = _strip_from_video(folder / paths["video"])
        except Exception:  # noqa: BLE001  (fall back to the side view)
            strip = None
    if strip is None:
        strip = _strip_from_trajectory(folder / "trajectory.npz")
    buf = io.BytesIO()
    Image.fromarray(np.ascontiguousarray(strip)).save(buf, format="PNG")
    write_bytes_atomic(folder / STRIP, buf.getvalue())


def run_variant(job: dict) -> dict:
    """Simulate and export one variant. ``job``: id, dir, scene_text, timeline_text, paint
    (bytes or None), values, outputs, export {frames, fps, size, render}, fingerprint, cpus.
    Returns the variant's record (also written to DIR/<id>/variant.json unless it failed
    before its folder existed)."""
    t0 = time.perf_counter()
    os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")
    os.environ.setdefault("HF_HUB_OFFLINE", "1")
    os.environ.setdefault("TOKENIZERS_PARALLELISM", "false")
    set_threads(job.get("cpus", 1))
    folder = Path(job["dir"])
    rec: dict[str, Any] = {
        "id": job["id"],
        "values": job["values"],
        "status": "failed",
        "reason": None,
        "wall_s": None,
        "steps": None,
        "particles": None,
        "scale_min": None,
        "dir": folder.name,
        "paths": {},
        "host": socket.gethostname(),
        "pid": os.getpid(),
        "fingerprint": job["fingerprint"],
    }
    try:
        from app.io import write_bytes_atomic, write_json_atomic, write_text_atomic
        from app.run import simulate

        folder.mkdir(parents=True, exist_ok=True)
        (folder / MARKER).unlink(missing_ok=True)  # being (re)done: not complete until the end
        scene = write_text_atomic(folder / "scene.yaml", job["scene_text"])
        tl = None
        if job.get("timeline_text") is not None:
            tl = write_text_atomic(folder / "timeline.yaml", job["timeline_text"])
        if job.get("paint") is not None:
            write_bytes_atomic(folder / "scene.paint.npz", job["paint"])
        report = simulate(
            scene,
            folder,
            timeline_path=tl,
            progress=False,
            source="physchoreo sweep",
            extra={"sweep_variant": job["id"], "sweep_values": job["values"]},
        )
        rec.update(
            steps=int(report["steps"]),
            particles=int(report["particles"]),
            scale_min=report.get("scale_min"),
            backend=report.get("backend"),
            frames=int(report["frames"]),
        )
        paths = output_paths(job["outputs"], job["export"]["render"])
        kinds = {k for k in ("video", "rrd", "ply", "usd") if k in paths}
        d = report.get("diverged")
        export_error = None
        try:
            if kinds:
                _export(folder, paths, kinds, job["export"], scene)
        except Exception as exc:  # noqa: BLE001  (a diverged rollout may be too short to export)
            if not d:
                raise
            export_error = _reason(exc)
        if export_error:
            paths = {k: v for k, v in paths.items() if (folder / v).exists()}
        write_strip(folder, paths)
        if d:
            rec["status"] = "diverged"
            rec["reason"] = (
                f"diverged at t = {float(d.get('time', 0)):.4g} s (step {d.get('step')}): {d.get('reason')}"
            )
            if export_error:
                rec["reason"] += f"; export skipped: {export_error}"
        else:
            rec["status"] = "done"
        rec["files"] = paths
        rec["sizes"] = _sizes(folder, paths)
        rec["paths"] = {k: f"{folder.name}/{v}" for k, v in paths.items()}
        rec["paths"]["strip"] = f"{folder.name}/{STRIP}"
        rec["wall_s"] = time.perf_counter() - t0
        write_json_atomic(folder / MARKER, rec)
    except Exception as exc:  # noqa: BLE001  (a failed variant is recorded; the others go on)
        rec["status"] = "failed"
        rec["reason"] = _reason(exc)
        rec["wall_s"] = time.perf_counter() - t0
        rec["traceback"] = traceback.format_exc(limit=8)
        try:
            from app.io import write_json_atomic

            write_json_atomic(folder / MARKER, rec)
        except Exception:  # noqa: BLE001  (the record still goes back to the driver)
            pass
    return rec


def _export(folder: Path, paths: dict[str, str], kinds: set, ex: dict, scene: Path) -> None:
    from app.export import export

    export(
        folder,
        video=folder / paths["video"] if "video" in kinds else None,
        rrd=folder / paths["rrd"] if "rrd" in kinds else None,
        ply=folder / paths["ply"] if "ply" in kinds else None,
        usd=folder / paths["usd"] if "usd" in kinds else None,
        frames=int(ex["frames"]),
        fps=float(ex["fps"]),
        size=(int(ex["size"][0]), int(ex["size"][1])),
        render=str(ex["render"]),
        scene_path=scene,
    )


def farewell() -> tuple[str, int]:
    """Run once by each worker process at the end of a sweep, with ``max_calls=1`` so that Ray
    lets the process exit normally afterwards: its exit handlers then write the kernels Taichi
    compiled to the offline cache (``ray.shutdown`` kills idle workers without them, and the
    next sweep would compile everything again)."""
    return socket.gethostname(), os.getpid()


def _reason(exc: BaseException) -> str:
    from engine.yamlio import InputError

    if isinstance(exc, InputError):
        return "; ".join(str(p) for p in exc.problems) or "bad input"
    text = " ".join(str(exc).split())
    return f"{exc.__class__.__name__}: {text[:300]}" if text else exc.__class__.__name__
