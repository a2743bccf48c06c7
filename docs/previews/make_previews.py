"""Image strips of the example timelines for the README (docs/previews/<name>.png).

Usage: python docs/previews/make_previews.py TRAJ.npz [TRAJ.npz ...]  (trajectory.npz files,
or npz files with the same keys: positions, times, object, material). Each strip shows six
frames of the rollout seen from the default scene's camera side, particles coloured by material.
"""

from __future__ import annotations

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

MATERIALS = ("elastic", "plastic", "metal", "sand", "fluid", "rigid")
COLORS = np.array(
    [
        [0.90, 0.30, 0.35],  # elastic: red
        [0.60, 0.40, 0.80],  # plastic: violet
        [0.55, 0.60, 0.65],  # metal: steel grey
        [0.85, 0.70, 0.35],  # sand: ochre
        [0.25, 0.55, 0.95],  # fluid: blue
        [0.30, 0.30, 0.30],  # rigid: dark grey
    ]
)


#: Panel times (s) that show each effect best (default: evenly spread over the rollout).
PANEL_TIMES = {
    "liquefy_on_collision": [0.0, 0.12, 0.2, 0.3, 0.6, 2.0],
    "collapse_on_landing": [0.0, 0.1, 0.15, 0.25, 0.5, 2.0],
    "counter_intuitive_bounce": [0.0, 0.17, 0.4, 0.6, 0.9, 1.3],
    "hollow_deflate": [0.0, 0.4, 0.6, 0.9, 1.4, 2.0],
    "bullet_time": [0.0, 0.1, 0.4, 0.8, 1.1, 1.5],
    "transform_midflight": [0.0, 0.08, 0.12, 0.2, 0.5, 1.5],
}


def strip(path: Path, out: Path, n_panels: int = 6, title: str | None = None, times=None) -> None:
    z = np.load(path)
    x, t, mat = z["positions"], z["times"], z["material"]
    if times is None:
        idx = np.linspace(0, len(t) - 1, n_panels).round().astype(int)
    else:
        idx = np.array([int(np.argmin(np.abs(t - ti))) for ti in times])
        n_panels = len(idx)
    lo, hi = x.reshape(-1, 3).min(0), x.reshape(-1, 3).max(0)
    fig = plt.figure(figsize=(2.4 * n_panels, 2.6), dpi=90)
    for j, f in enumerate(idx):
        ax = fig.add_subplot(1, n_panels, j + 1, projection="3d")
        ax.scatter(
            x[f, :, 0], x[f, :, 1], x[f, :, 2], s=1.2, c=COLORS[mat[f]], depthshade=False, linewidths=0
        )
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_zlim(0, hi[2])
        ax.set_box_aspect(hi - np.array([lo[0], lo[1], 0.0]))
        ax.view_init(elev=22, azim=-55)
        ax.set_axis_off()
        ax.set_title(f"t = {t[f]:.2f} s", fontsize=9, pad=-4)
    used = sorted(set(np.unique(mat).tolist()))
    handles = [plt.Line2D([], [], ls="", marker="o", color=COLORS[m], label=MATERIALS[m]) for m in used]
    fig.legend(handles=handles, loc="lower center", ncol=len(used), fontsize=8, frameon=False)
    fig.text(0.005, 0.04, title or out.stem.replace("_", " "), fontsize=10, weight="bold")
    fig.subplots_adjust(left=0, right=1, bottom=0.08, top=0.9, wspace=0)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)


if __name__ == "__main__":
    here = Path(__file__).resolve().parent
    for arg in sys.argv[1:]:
        p = Path(arg)
        name = p.parent.name if p.name == "trajectory.npz" else p.stem
        strip(p, here / f"{name}.png", times=PANEL_TIMES.get(name))
        print(here / f"{name}.png")
