"""Reading a rollout folder (trajectory.npz + report.json) and resampling it in time."""

from __future__ import annotations

import json
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from engine.materials import MATERIALS

REQUIRED_KEYS = ("positions", "times")


@dataclass
class Trajectory:
    """A rollout as stored in trajectory.npz (see INTERFACES.md), plus report.json.

    positions (F, N, 3) float32 m; times (F,) float64 s; object/part (N,) int32 with their
    names; surface (N,) bool; material (F, N) int8; E, nu, rho (F, N) float32. Keys missing
    from an older or partial file get neutral defaults (one object, one part, elastic).
    extra: any other arrays of the npz (e.g. per-frame `dt`, `energy`, `volume`).
    """

    positions: np.ndarray
    times: np.ndarray
    object: np.ndarray
    object_names: list[str]
    part: np.ndarray
    part_names: list[str]
    surface: np.ndarray
    material: np.ndarray
    E: np.ndarray
    nu: np.ndarray
    rho: np.ndarray
    report: dict[str, Any] = field(default_factory=dict)
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    folder: Path | None = None

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n(self) -> int:
        return int(self.positions.shape[1])

    @property
    def duration(self) -> float:
        return float(self.times[-1] - self.times[0]) if self.times.size else 0.0


def _per_frame(a: np.ndarray | None, F: int, N: int, default: float, dtype) -> np.ndarray:
    if a is None:
        return np.full((F, N), default, dtype=dtype)
    a = np.asarray(a)
    if a.ndim == 1:
        a = np.broadcast_to(a[None, :], (F, N))
    return np.asarray(a, dtype=dtype)


def load_trajectory(folder: str | Path) -> Trajectory:
    """Load DIR/trajectory.npz (and DIR/report.json when present).

    Raises engine.yamlio.InputError when the folder or the file is missing or malformed.
    """
    from engine.yamlio import InputError, Problem

    folder = Path(folder)
    if folder.suffix == ".npz" or folder.is_file():
        npz, folder = folder, folder.parent
    else:
        npz = folder / "trajectory.npz"
    if not npz.exists():
        raise InputError(
            [Problem(str(npz), None, "", "file not found (run `physchoreo simulate ... --out DIR` first)")]
        )
    try:
        z = np.load(npz, allow_pickle=False)
        data = {k: z[k] for k in z.files}
    except Exception as exc:  # noqa: BLE001 - any unreadable file is bad input here
        raise InputError([Problem(str(npz), None, "", f"not a readable npz file ({exc})")]) from None
    missing = [k for k in REQUIRED_KEYS if k not in data]
    if missing:
        raise InputError([Problem(str(npz), None, k, "missing array") for k in missing])
    pos = np.asarray(data.pop("positions"), dtype=np.float32)
    times = np.asarray(data.pop("times"), dtype=np.float64)
    if pos.ndim != 3 or pos.shape[2] != 3 or pos.shape[0] < 1 or times.shape != (pos.shape[0],):
        raise InputError(
            [
                Problem(
                    str(npz),
                    None,
                    "positions",
                    f"must be (F, N, 3) with times (F,); got {pos.shape} and {times.shape}",
                )
            ]
        )
    if np.any(np.diff(times) <= 0):
        raise InputError([Problem(str(npz), None, "times", "must increase strictly")])
    F, N = pos.shape[:2]
    obj = np.asarray(data.pop("object", np.zeros(N)), dtype=np.int32)
    obj_names = [str(s) for s in data.pop("object_names", np.array(["object"]))]
    part = np.asarray(data.pop("part", obj), dtype=np.int32)
    part_names = [str(s) for s in data.pop("part_names", np.array([f"{n}/all" for n in obj_names]))]
    surface = np.asarray(data.pop("surface", np.ones(N, bool)), dtype=bool)
    data.pop("material_names", None)
    traj = Trajectory(
        positions=pos,
        times=times,
        object=obj,
        object_names=obj_names,
        part=part,
        part_names=part_names,
        surface=surface,
        material=_per_frame(data.pop("material", None), F, N, 0, np.int8),
        E=_per_frame(data.pop("E", None), F, N, np.nan, np.float32),
        nu=_per_frame(data.pop("nu", None), F, N, np.nan, np.float32),
        rho=_per_frame(data.pop("rho", None), F, N, np.nan, np.float32),
        extra=data,
        folder=folder,
    )
    rep = folder / "report.json"
    if rep.exists():
        try:
            traj.report = json.loads(rep.read_text(encoding="utf-8"))
        except (OSError, ValueError):
            warnings.warn(f"{rep}: unreadable report.json, ignored", stacklevel=2)
    return traj


def estimate_spacing(traj: Trajectory) -> float:
    """Particle spacing in m: report.json's `spacing` when present, else the median distance to
    the nearest neighbour in frame 0 (on a subsample)."""
    sp = traj.report.get("spacing")
    if isinstance(sp, int | float) and sp > 0:
        return float(sp)
    x = traj.positions[0]
    x = x[np.all(np.isfinite(x), axis=1)]
    if len(x) < 2:
        return 0.01
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(0)
    q = x[rng.choice(len(x), size=min(len(x), 4000), replace=False)]
    d, _ = cKDTree(x).query(q, k=2)
    s = float(np.median(d[:, 1]))
    return s if s > 0 else 0.01


def output_times(n_frames: int, fps: float) -> np.ndarray:
    """Times (s) of the video frames: k / fps for k = 0 .. n_frames - 1."""
    return np.arange(n_frames, dtype=np.float64) / float(fps)


def sample_indices(times: np.ndarray, t_out: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Linear interpolation weights: frame t_out[k] = (1 - w[k]) x[i0[k]] + w[k] x[i1[k]].

    Times past the end of the rollout hold its last frame; times before its start hold the first.
    """
    t = np.clip(t_out, times[0], times[-1])
    i1 = np.clip(np.searchsorted(times, t, side="right"), 1, max(len(times) - 1, 1))
    i0 = i1 - 1
    if len(times) == 1:
        return np.zeros_like(i0), np.zeros_like(i0), np.zeros(len(t))
    span = times[i1] - times[i0]
    w = np.clip((t - times[i0]) / span, 0.0, 1.0)
    return i0, i1, w


def positions_at(traj: Trajectory, t: float) -> np.ndarray:
    """Positions (N, 3) float32 at time t (linear in time between stored frames)."""
    i0, i1, w = sample_indices(traj.times, np.array([t]))
    a, b, ww = traj.positions[i0[0]], traj.positions[i1[0]], np.float32(w[0])
    return a + ww * (b - a)


def nearest_frame(traj: Trajectory, t: float) -> int:
    """Index of the stored frame at or just before t (for per-frame values that do not blend)."""
    i0, i1, w = sample_indices(traj.times, np.array([t]))
    return int(i1[0] if w[0] >= 1.0 else i0[0])


def material_names() -> list[str]:
    return list(MATERIALS)
