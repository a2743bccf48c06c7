"""USD point cache: one layer with a time-sampled ``UsdGeom.Points`` prim per object.

Layout (Z up, metres)::

    /World                       Xform, the default prim
    /World/<object>              Points: points (time-sampled), widths, ids, extent (time-sampled)
    /World/<object>/<part>       GeomSubset (elementType point, familyName "part")

Time codes are stored-frame indices 0 .. F-1. ``timeCodesPerSecond`` (and ``framesPerSecond``)
is the rollout's frame rate, so time code k plays at t0 + k / fps; a rollout with uneven frame
times gets its mean rate. The exact time (s) of every frame is in the layer's customLayerData
(``physchoreo:times``), with the part, object and material names.

Per-point primvars (vertex interpolation): ``displayColor`` (part colour, linear RGB), ``part``
(int, index into ``physchoreo:parts``), ``E`` (Pa), ``nu``, ``rho`` (kg/m^3) (float) and
``material`` (int, index into ``physchoreo:materials``). E, nu, rho and material are
time-sampled only when they change during the rollout (a timeline edit), else a single value;
the samples kept are the first and last frame of every run of equal values, so every time code
reads back exactly. ``widths`` is the particle spacing (one diameter per point, constant) and
``ids`` the particle's index in trajectory.npz.

``pxr`` (usd-core) is imported only when a cache is written.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import numpy as np

from app.io import atomic_path

from ._trajectory import Trajectory, estimate_spacing, material_names

USD_SUFFIXES = (".usd", ".usda", ".usdc")


def check_usd_path(path: str | Path, where: str = "command line") -> None:
    """Raise InputError unless `path` ends in .usd, .usda or .usdc."""
    from engine.yamlio import InputError, Problem

    suffix = Path(path).suffix.lower()
    if suffix not in USD_SUFFIXES or not Path(path).stem:
        raise InputError(
            [
                Problem(
                    where,
                    None,
                    "--usd",
                    f"must be a file ending in {', '.join(USD_SUFFIXES)} "
                    f"(.usd/.usdc: binary crate, .usda: text), got {str(path)!r}",
                )
            ]
        )


def _import_pxr() -> Any:
    try:
        from pxr import Usd
    except ImportError:
        from engine.yamlio import InputError, Problem

        raise InputError(
            [
                Problem(
                    "command line",
                    None,
                    "--usd",
                    "needs the usd-core package (`make setup`, or `pip install usd-core==26.11`)",
                )
            ]
        ) from None
    return Usd


def srgb_to_linear(rgb_u8: np.ndarray) -> np.ndarray:
    """uint8 sRGB -> float32 linear RGB in [0, 1] (USD's displayColor is linear)."""
    c = np.asarray(rgb_u8, dtype=np.float64) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin.astype(np.float32)


def _unique_identifiers(names: list[str]) -> list[str]:
    """Valid, distinct USD prim names for `names` (Tf.MakeValidIdentifier, then _2, _3 ...)."""
    from pxr import Tf

    out: list[str] = []
    seen: set[str] = set()
    for name in names:
        base = Tf.MakeValidIdentifier(name or "object")
        cand, k = base, 2
        while cand in seen or cand == "World":
            cand, k = f"{base}_{k}", k + 1
        seen.add(cand)
        out.append(cand)
    return out


def sample_frames(values: np.ndarray) -> list[int]:
    """Frames to keep as time samples for a per-frame array (F, n): the first and the last
    frame of every run of equal rows, so linear interpolation reproduces every frame exactly.
    Returns [] when every frame equals the first (store one constant value)."""
    F = values.shape[0]
    if F <= 1:
        return []
    a = values.reshape(F, -1)
    # NaN == NaN here: a missing value that stays missing is not a change
    eq = a[1:] == a[:-1]
    if a.dtype.kind == "f":
        eq |= np.isnan(a[1:]) & np.isnan(a[:-1])
    same = np.all(eq, axis=1)
    if same.all():
        return []
    change = ~same  # change[f] : frame f+1 differs from frame f
    keep = np.zeros(F, bool)
    keep[0] = keep[-1] = True
    keep[1:] |= change  # first frame of a new run
    keep[:-1] |= change  # last frame of the run before it
    return np.nonzero(keep)[0].tolist()


def _frame_rate(times: np.ndarray) -> tuple[float, bool]:
    """(time codes per second, whether the frames are evenly spaced)."""
    if len(times) < 2:
        return 24.0, True
    d = np.diff(times)
    rate = (len(times) - 1) / float(times[-1] - times[0])
    even = bool(np.allclose(d, d.mean(), rtol=1e-6, atol=1e-12))
    # a rate within 1e-6 of an integer (24, 30, 60 ...) is stored as that integer
    if abs(rate - round(rate)) < 1e-6 * max(rate, 1.0):
        rate = float(round(rate))
    return rate, even


def write_usd(
    traj: Trajectory, path: str | Path, part_colors: np.ndarray, spacing: float | None = None
) -> dict[str, Any]:
    """Write the rollout as a USD point cache to `path` (.usd/.usdc binary crate, .usda text),
    atomically. part_colors: (P, 3) uint8 sRGB; spacing: particle spacing in m, the point
    widths (default: `estimate_spacing(traj)`).

    Returns {"path", "frames", "prims", "time_codes": [0, F-1], "time_codes_per_second",
    "even_frames", "time_sampled": [names of the primvars that change], "bytes"}.
    """
    check_usd_path(path)
    Usd = _import_pxr()
    from pxr import Gf, Sdf, UsdGeom, Vt

    path = Path(path)
    F, N = traj.n_frames, traj.n
    rate, even = _frame_rate(traj.times)
    colors = srgb_to_linear(np.asarray(part_colors, dtype=np.uint8))
    if spacing is None:
        spacing = estimate_spacing(traj)
    width = float(spacing) if spacing > 0 else 0.01

    stage = Usd.Stage.CreateInMemory()
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    stage.SetStartTimeCode(0.0)
    stage.SetEndTimeCode(float(max(F - 1, 0)))
    stage.SetTimeCodesPerSecond(rate)
    stage.SetFramesPerSecond(rate)
    world = UsdGeom.Xform.Define(stage, "/World")
    stage.SetDefaultPrim(world.GetPrim())
    layer = stage.GetRootLayer()
    layer.documentation = (
        "PhysChoreo Studio rollout point cache; time code k = stored frame k "
        "(real time in customLayerData physchoreo:times, seconds)"
    )
    layer.customLayerData = {
        "physchoreo:times": Vt.DoubleArray([float(t) for t in traj.times]),
        "physchoreo:evenFrames": even,
        "physchoreo:spacing": width,
        "physchoreo:materials": Vt.StringArray(material_names()),
        "physchoreo:parts": Vt.StringArray(list(traj.part_names)),
        "physchoreo:objects": Vt.StringArray(list(traj.object_names)),
        "physchoreo:source": str(traj.folder) if traj.folder is not None else "",
    }

    n_obj = max(len(traj.object_names), int(traj.object.max()) + 1 if N else 0)
    names = [traj.object_names[i] if i < len(traj.object_names) else f"object_{i}" for i in range(n_obj)]
    prim_names = _unique_identifiers(names)
    part_names = list(traj.part_names)
    varying: set[str] = set()
    prims = 0
    half = np.float32(width / 2)

    for o in range(n_obj):
        idx = np.nonzero(traj.object == o)[0]
        if idx.size == 0:
            continue
        prims += 1
        pts = UsdGeom.Points.Define(stage, f"/World/{prim_names[o]}")
        prim = pts.GetPrim()
        prim.SetCustomDataByKey("physchoreo:object", names[o])
        pos = np.ascontiguousarray(traj.positions[:, idx, :], dtype=np.float32)
        pattr, eattr = pts.CreatePointsAttr(), pts.CreateExtentAttr()
        for f in range(F):
            tc = Usd.TimeCode(float(f))
            pattr.Set(Vt.Vec3fArray.FromNumpy(pos[f]), tc)
            ok = np.all(np.isfinite(pos[f]), axis=1)
            if ok.any():
                lo, hi = pos[f][ok].min(axis=0) - half, pos[f][ok].max(axis=0) + half
            else:
                lo = hi = np.zeros(3, np.float32)
            eattr.Set(Vt.Vec3fArray([Gf.Vec3f(*map(float, lo)), Gf.Vec3f(*map(float, hi))]), tc)
        pts.CreateWidthsAttr(Vt.FloatArray.FromNumpy(np.full(idx.size, width, np.float32)))
        pts.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
        pts.CreateIdsAttr(Vt.Int64Array.FromNumpy(idx.astype(np.int64)))

        api = UsdGeom.PrimvarsAPI(prim)
        part = traj.part[idx]
        col = colors[np.clip(part, 0, len(colors) - 1)] if len(colors) else np.ones((idx.size, 3), np.float32)
        api.CreatePrimvar("displayColor", Sdf.ValueTypeNames.Color3fArray, UsdGeom.Tokens.vertex).Set(
            Vt.Vec3fArray.FromNumpy(np.ascontiguousarray(col))
        )
        api.CreatePrimvar("part", Sdf.ValueTypeNames.IntArray, UsdGeom.Tokens.vertex).Set(
            Vt.IntArray.FromNumpy(part.astype(np.int32))
        )
        for name, arr, vtype, vt in (
            ("E", traj.E, Sdf.ValueTypeNames.FloatArray, Vt.FloatArray),
            ("nu", traj.nu, Sdf.ValueTypeNames.FloatArray, Vt.FloatArray),
            ("rho", traj.rho, Sdf.ValueTypeNames.FloatArray, Vt.FloatArray),
            ("material", traj.material, Sdf.ValueTypeNames.IntArray, Vt.IntArray),
        ):
            vals = np.ascontiguousarray(arr[:, idx])
            vals = vals.astype(np.float32 if vt is Vt.FloatArray else np.int32)
            pv = api.CreatePrimvar(name, vtype, UsdGeom.Tokens.vertex)
            keep = sample_frames(vals)
            if not keep:
                pv.Set(vt.FromNumpy(vals[0]))
            else:
                varying.add(name)
                for f in keep:
                    pv.Set(vt.FromNumpy(vals[f]), Usd.TimeCode(float(f)))

        # one point subset per part of this object (Houdini: point groups; usdview: selectable)
        here = [int(p) for p in np.unique(part)]
        labels = [part_names[p].split("/")[-1] if 0 <= p < len(part_names) else f"part_{p}" for p in here]
        for p, pname in zip(here, _unique_identifiers(labels), strict=True):
            sel = np.nonzero(part == p)[0]
            sub = UsdGeom.Subset.Define(stage, pts.GetPath().AppendChild(pname))
            sub.CreateElementTypeAttr(UsdGeom.Tokens.point)
            sub.CreateFamilyNameAttr("part")
            sub.CreateIndicesAttr(Vt.IntArray.FromNumpy(sel.astype(np.int32)))
            if 0 <= p < len(part_names):
                sub.GetPrim().SetCustomDataByKey("physchoreo:part", part_names[p])

    with atomic_path(path) as tmp:
        # the temp name ends in the same suffix, so Export picks the same file format
        if not layer.Export(os.fspath(tmp)):
            raise OSError(f"USD could not write {tmp}")
    return {
        "path": str(path),
        "frames": F,
        "prims": prims,
        "time_codes": [0, max(F - 1, 0)],
        "time_codes_per_second": rate,
        "even_frames": even,
        "time_sampled": sorted(varying),
        "bytes": path.stat().st_size,
    }
