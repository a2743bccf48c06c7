"""Edit a timeline after a rollout and re-simulate only what the edit changes.

    python docs/examples/timeline_edit.py [--out DIR] [--grid 16] [--duration 0.3]

What it shows: a timeline written as YAML (a sideways impulse at a set time, and a softening
that fires when the box touches the ground), a rollout that keeps frame checkpoints, and the
same timeline edited (the impulse moved later). `resimulate_from` restarts from the last
checkpoint before the first change: the frames before it are kept as they were, and the rest
matches a rollout of the edited timeline from the start. This is what the viewer does on every
keyframe edit.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("TI_SKIP_VERSION_CHECK", "ON")  # before anything imports taichi
sys.path.insert(0, str(Path(__file__).resolve().parent))  # the sibling example's scene writer

from drop_box import write_scene  # noqa: E402

TIMELINE = """\
keyframes:
  - t: {t_push}
    target: box
    impulse: [0.8, 0, 0]          # m/s added sideways
  - when: {{contact: ground}}     # fires in the first step the box touches the ground
    target: box
    set: {{E: 2.0e4}}             # ten times softer: it squashes on landing
    tau: 0.02
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="folder for the scene and timelines (default: a temp folder)")
    ap.add_argument("--grid", type=int, default=16)
    ap.add_argument("--duration", type=float, default=0.3)
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="timeline_edit_"))

    from app.pipeline import fields_for, prepare
    from engine import make_simulation
    from timeline import load_timeline, resimulate_from, run_with_checkpoints

    prep = prepare(write_scene(out, args.grid, args.duration))
    fields, _ = fields_for(prep)
    scene, particles = prep.scene, prep.particles
    (out / "push_early.yaml").write_text(TIMELINE.format(t_push=0.1))
    (out / "push_late.yaml").write_text(TIMELINE.format(t_push=0.2))
    early = load_timeline(out / "push_early.yaml", scene)  # every problem at once, as InputError
    late = load_timeline(out / "push_late.yaml", scene)

    sim = make_simulation(particles, fields, scene, materials_used=early.materials_used(), arch="cpu")
    res_a, store = run_with_checkpoints(sim, early, particles, fields, scene)
    res_b, store, frame = resimulate_from(store, sim, late, particles, fields, scene)
    print(f"{particles.n} particles; first rollout {len(res_a.times)} frames, {res_a.stats['steps']} steps")
    print(f"after the edit: re-simulated from frame {frame} (t = {res_b.times[frame]:.3f} s)")

    kept = bool(np.array_equal(res_a.positions[: frame + 1], res_b.positions[: frame + 1]))
    print(f"frames 0..{frame} kept unchanged: {kept}")
    x_a, x_b = res_a.positions[:, :, 0].mean(axis=1), res_b.positions[:, :, 0].mean(axis=1)
    E_a, E_b = res_a.E.mean(axis=1), res_b.E.mean(axis=1)
    for t, xa, xb, ea, eb in zip(res_a.times, x_a, x_b, E_a, E_b, strict=True):
        print(f"t {t:5.3f} s  centre x {xa:7.4f} -> {xb:7.4f} m   mean E {ea:8.0f} -> {eb:8.0f} Pa")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
