"""PLY sequence: one binary little-endian point-cloud file per stored rollout frame.

Vertex properties: x, y, z (float32, m); red, green, blue (uint8, the part colour); E (Pa),
nu, rho (kg/m^3) (float32, effective values of that frame); material (uint8, index into
``engine.materials.MATERIALS``); part, object (int32, indices into the names listed in the
header comments and in ``frames.json``). ``frames.json`` beside the files lists each file
with its time.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from app.io import write_bytes_atomic, write_json_atomic

from ._trajectory import Trajectory, material_names

FRAME_NAME = "frame_{:05d}.ply"

_VERTEX_DTYPE = np.dtype(
    [
        ("x", "<f4"),
        ("y", "<f4"),
        ("z", "<f4"),
        ("red", "u1"),
        ("green", "u1"),
        ("blue", "u1"),
        ("E", "<f4"),
        ("nu", "<f4"),
        ("rho", "<f4"),
        ("material", "u1"),
        ("part", "<i4"),
        ("object", "<i4"),
    ]
)
_PLY_TYPES = {"<f4": "float", "u1": "uchar", "<i4": "int"}


def _header(n: int, comments: list[str]) -> bytes:
    lines = ["ply", "format binary_little_endian 1.0"]
    lines += [f"comment {c}" for c in comments]
    lines.append(f"element vertex {n}")
    for name in _VERTEX_DTYPE.names or ():
        lines.append(f"property {_PLY_TYPES[_VERTEX_DTYPE[name].str.lstrip('|')]} {name}")
    lines.append("end_header")
    return ("\n".join(lines) + "\n").encode("ascii")


def write_ply_sequence(traj: Trajectory, folder: str | Path, part_colors: np.ndarray) -> dict:
    """Write FOLDER/frame_00000.ply ... one per stored frame (atomic each), and frames.json.

    Older frame files beyond this rollout's count are removed so the folder holds one sequence.
    part_colors: (P, 3) uint8. Returns {"folder", "files", "frames"}.
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    F, N = traj.n_frames, traj.n
    col = np.asarray(part_colors, dtype=np.uint8)[traj.part]
    comments = [
        "PhysChoreo Studio rollout frame",
        "materials " + ",".join(material_names()),
        "parts " + ",".join(n.replace(" ", "_") for n in traj.part_names),
        "objects " + ",".join(n.replace(" ", "_") for n in traj.object_names),
    ]
    v = np.empty(N, dtype=_VERTEX_DTYPE)
    v["red"], v["green"], v["blue"] = col[:, 0], col[:, 1], col[:, 2]
    v["part"], v["object"] = traj.part, traj.object
    files = []
    for f in range(F):
        p = traj.positions[f]
        v["x"], v["y"], v["z"] = p[:, 0], p[:, 1], p[:, 2]
        v["E"], v["nu"], v["rho"] = traj.E[f], traj.nu[f], traj.rho[f]
        v["material"] = traj.material[f].astype(np.uint8)
        name = FRAME_NAME.format(f)
        write_bytes_atomic(folder / name, _header(N, comments + [f"time {traj.times[f]:.9g}"]) + v.tobytes())
        files.append({"file": name, "time": float(traj.times[f])})
    for stale in folder.glob("frame_*.ply"):
        try:
            idx = int(stale.stem.split("_", 1)[1])
        except ValueError:
            continue
        if idx >= F:
            stale.unlink()
    write_json_atomic(
        folder / "frames.json",
        {
            "frames": files,
            "materials": material_names(),
            "parts": traj.part_names,
            "objects": traj.object_names,
        },
    )
    return {"folder": str(folder), "files": F, "frames": F}
