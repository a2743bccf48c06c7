"""Rerun recording (.rrd) of a rollout, for rerun-sdk 0.41.

Entities, all on the timeline "time" (seconds, a duration):

- ``particles``: Points3D per stored frame, coloured by part (class ids = part index, with an
  AnnotationContext naming each part), plus per-point values ``E`` (Pa), ``nu``, ``rho``
  (kg/m^3) and ``material`` (index into MATERIALS) as AnyValues of the same entity;
- ``energy/kinetic``, ``energy/potential``, ``energy/total`` (J) scalars: from the rollout when
  trajectory.npz stores them, otherwise estimated from the frames (velocities by finite
  differences, masses rho x volume);
- ``stats/dt`` (s) scalar: the solver step of each frame when trajectory.npz has ``dt``
  (F,), otherwise the mean step (frame interval x frames / steps) from report.json;
- ``events``: a TextLog line at each timeline event of report.json (described from the timeline
  file it names: target, set, impulse, ...) and at a divergence.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from app.io import atomic_path

from ._trajectory import Trajectory, material_names

APP_ID = "physchoreo"


def estimate_energy(traj: Trajectory, spacing: float, gravity: float = 9.81) -> dict[str, np.ndarray]:
    """Kinetic, potential (m g z) and total energy per frame in J, each (F,) float64.

    Masses are rho(frame 0) x volume, with volume from trajectory.npz (`volume`) or spacing^3.
    Velocities are central differences of the stored frames (one-sided at the ends).
    """
    vol = traj.extra.get("volume")
    vol = np.asarray(vol, dtype=np.float64) if vol is not None else np.full(traj.n, spacing**3)
    rho0 = np.nan_to_num(traj.rho[0].astype(np.float64), nan=1000.0)
    m = rho0 * vol
    x = traj.positions.astype(np.float64)
    if traj.n_frames >= 2:
        v = np.gradient(x, traj.times, axis=0)
        ke = 0.5 * np.einsum("n,fnk,fnk->f", m, v, v)
    else:
        ke = np.zeros(traj.n_frames)
    pe = gravity * np.einsum("n,fn->f", m, x[:, :, 2])
    return {"kinetic": ke, "potential": pe, "total": ke + pe}


def _timeline_keyframes(report: dict[str, Any]) -> list:
    """The keyframes of the rollout's timeline file (report.json "timeline"), [] if unreadable."""
    path = report.get("timeline")
    if not path:
        return []
    try:
        from engine.yamlio import load_yaml

        data, _ = load_yaml(path)
        kfs = data.get("keyframes") if isinstance(data, dict) else None
        return kfs if isinstance(kfs, list) else []
    except Exception:  # noqa: BLE001 (a label detail: the event is logged without it)
        return []


def _describe(kf: dict) -> str:
    parts = []
    for key in ("target", "region", "set", "impulse", "acceleration", "gravity", "pinned", "tau", "when"):
        if key in kf:
            parts.append(f"{key} {kf[key]}")
    return ", ".join(parts)


def _events(report: dict[str, Any]) -> list[tuple[float, str]]:
    """(t, text) of the timeline events (report.json "events": {"index", "line", "t"}, described
    from the timeline file when it can be read) and of a divergence."""
    out: list[tuple[float, str]] = []
    kfs = _timeline_keyframes(report)
    for key in ("events", "keyframes"):
        for ev in report.get(key) or []:
            if not (isinstance(ev, dict) and isinstance(ev.get("t"), int | float)):
                continue
            i = ev.get("index")
            label = f"keyframe {i}" if isinstance(i, int) else "event"
            if isinstance(ev.get("line"), int):
                label += f" (line {ev['line']})"
            if isinstance(i, int) and 0 <= i < len(kfs) and isinstance(kfs[i], dict):
                text = _describe(kfs[i])
            else:
                text = ", ".join(f"{k} {v}" for k, v in ev.items() if k not in ("t", "index", "line"))
            out.append((float(ev["t"]), f"{label}: {text}" if text else label))
    div = report.get("diverged")
    if isinstance(div, dict):
        t = div.get("time", div.get("t"))
        if isinstance(t, int | float):
            out.append((float(t), f"diverged: {div.get('reason', div)}"))
    return sorted(out, key=lambda e: e[0])


def write_rrd(
    traj: Trajectory,
    path: str | Path,
    part_colors: np.ndarray,
    spacing: float,
    recording_id: str | None = None,
) -> dict:
    """Write the recording to `path` atomically. Returns {"path", "frames", "bytes"}."""
    import rerun as rr

    F, N = traj.n_frames, traj.n
    lengths = np.full(F, N, dtype=np.int64)
    time_col = rr.TimeColumn("time", duration=traj.times)
    path = Path(path)
    with atomic_path(path) as tmp:
        rec = rr.RecordingStream(APP_ID, recording_id=recording_id or path.stem, send_properties=False)
        rec.save(tmp)
        rec.log(
            "particles",
            rr.AnnotationContext(
                [(i, name, tuple(int(c) for c in part_colors[i])) for i, name in enumerate(traj.part_names)]
            ),
            static=True,
        )
        rec.log("particles", rr.Points3D.from_fields(radii=[0.5 * spacing]), static=True)
        rec.log(
            "particles/legend",
            rr.TextDocument(
                "materials: "
                + ", ".join(f"{i}={m}" for i, m in enumerate(material_names()))
                + "\nparts: "
                + ", ".join(f"{i}={p}" for i, p in enumerate(traj.part_names))
            ),
            static=True,
        )
        colors = np.asarray(part_colors, dtype=np.uint8)[traj.part]
        rec.send_columns(
            "particles",
            indexes=[time_col],
            columns=[
                *rr.Points3D.columns(
                    positions=traj.positions.reshape(-1, 3),
                    colors=np.broadcast_to(colors[None], (F, N, 3)).reshape(-1, 3),
                    class_ids=np.broadcast_to(traj.part[None], (F, N)).reshape(-1).astype(np.uint16),
                ).partition(lengths),
                *rr.AnyValues.columns(
                    E=_rows(traj.E, np.float32),
                    nu=_rows(traj.nu, np.float32),
                    rho=_rows(traj.rho, np.float32),
                    material=_rows(traj.material, np.uint8),
                ),
            ],
        )
        if all(k in traj.extra for k in ("kinetic", "potential")):
            ke = np.asarray(traj.extra["kinetic"], float)
            pe = np.asarray(traj.extra["potential"], float)
            energy = {"kinetic": ke, "potential": pe, "total": ke + pe}
        else:
            g = traj.report.get("gravity")
            gz = abs(float(g[2])) if isinstance(g, list | tuple) and len(g) == 3 else 9.81
            energy = estimate_energy(traj, spacing, gz)
        for name, vals in energy.items():
            rec.send_columns(f"energy/{name}", indexes=[time_col], columns=rr.Scalars.columns(scalars=vals))
        dt = _frame_dt(traj)
        if dt is not None:
            rec.send_columns("stats/dt", indexes=[time_col], columns=rr.Scalars.columns(scalars=dt))
        for t, text in _events(traj.report):
            rec.set_time("time", duration=t)
            rec.log("events", rr.TextLog(text, level="INFO"))
        rec.flush()
        rec.disconnect()
        del rec
    return {"path": str(path), "frames": F, "bytes": path.stat().st_size}


def _rows(a: np.ndarray, dtype) -> Any:
    """(F, N) array -> an Arrow list array with one row (a list of N values) per frame; passing
    Arrow directly keeps rerun from converting element by element in Python."""
    import pyarrow as pa

    a = np.ascontiguousarray(a, dtype=dtype)
    F, N = a.shape
    offsets = pa.array(np.arange(F + 1, dtype=np.int32) * N)
    return pa.ListArray.from_arrays(offsets, pa.array(a.reshape(-1)))


def _frame_dt(traj: Trajectory) -> np.ndarray | None:
    """Solver step per frame (F,) s, or None when the rollout says nothing about it."""
    if "dt" in traj.extra and np.asarray(traj.extra["dt"]).shape == (traj.n_frames,):
        return np.asarray(traj.extra["dt"], dtype=np.float64)
    steps = traj.report.get("steps")
    if isinstance(steps, int | float) and steps > 0 and traj.n_frames > 1:
        return np.full(traj.n_frames, traj.duration / float(steps))
    return None


def read_rrd_summary(path: str | Path) -> dict[str, Any]:
    """Read a recording back: {entity path: {"rows": int, "columns": [names]}} (for tests and checks)."""
    from rerun.chunk import RrdReader

    out: dict[str, Any] = {}
    for chunk in RrdReader(str(path)).stream():
        e = out.setdefault(chunk.entity_path, {"rows": 0, "columns": set()})
        e["rows"] += chunk.num_rows
        e["columns"].update(chunk.to_record_batch().schema.names)
    return {k: {"rows": v["rows"], "columns": sorted(v["columns"])} for k, v in out.items()}


def read_rrd_column(path: str | Path, entity: str, column: str) -> list[np.ndarray]:
    """Read back one component of one entity: a list with one numpy array per logged row, in
    time order (static rows first)."""
    from rerun.chunk import RrdReader

    rows: list[tuple[float, np.ndarray]] = []
    want = entity if entity.startswith("/") else "/" + entity
    for chunk in RrdReader(str(path)).stream():
        if chunk.entity_path != want:
            continue
        rb = chunk.to_record_batch()
        if column not in rb.schema.names:
            continue
        col = rb.column(column)
        times = rb.column("time").to_numpy() if "time" in rb.schema.names else None
        for i in range(rb.num_rows):
            v = _to_numpy(col[i].values) if col[i].is_valid else np.empty(0)
            t = (
                -1.0
                if times is None
                else float(np.asarray(times[i], dtype="timedelta64[ns]").astype(np.int64))
            )
            rows.append((t, v))
    rows.sort(key=lambda r: r[0])
    return [v for _, v in rows]


def _to_numpy(values: Any) -> np.ndarray:
    import pyarrow as pa

    if pa.types.is_fixed_size_list(values.type):
        n = values.type.list_size
        return values.flatten().to_numpy(zero_copy_only=False).reshape(-1, n)
    return values.to_numpy(zero_copy_only=False)
