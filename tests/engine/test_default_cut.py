"""The bundled default scene's first 0.25 s (knife rigid in MPM, jelly, rubber duck with a rigid
beak, sand heap; 5,888 particles, grid 64, clamp bound) against the positions the engine gave
before the step was made faster (tests/engine/data/default_cut.npz, see default_cut.py).

Tolerances: the knife, jelly and duck within 5e-5 m. The reference was made with an elastic
rotation extraction converged to its tolerance only linearly; the exact rotation (full SVD of
every elastic F) moves the duck by 2.6e-5 m from it in 0.25 s, and the Newton-step extraction
now in use by 2.6e-5 m too (3.0e-6 m from the exact one). The sand heap (which
moves up to 4 mm in that time) within 1 mm at most and 0.15 mm on average (measured 0.57 mm and
0.06 mm): the heap amplifies the float32 SVD's own rounding — the old engine with its sand SVD
done in float64 instead of float32 moves the sand by 0.56 mm (0.10 mm on average) too.
"""

from __future__ import annotations

import numpy as np

from .default_cut import build, load, run

OTHER_ATOL = 5e-5
SAND_MAX = 1e-3
SAND_MEAN = 1.5e-4


def test_default_scene_matches_reference():
    data = load()
    p, f, sc = build(data)
    sim, res = run(p, f, sc, float(data["ref_duration"]))
    assert res.diverged is None
    assert res.stats["steps"] == int(data["ref_steps"])
    ref = data["ref_positions"]
    x = res.positions[data["ref_frames"]]
    err = np.linalg.norm(x - ref, axis=2)  # (frames, N)
    sand = data["object_names"].tolist().index("sand")
    is_sand = data["object"] == sand
    moved = np.linalg.norm(ref[-1] - data["x"], axis=1)
    print(
        f"default cut: {res.stats['steps']} steps; others max {err[:, ~is_sand].max():.2e} m, "
        f"sand max {err[:, is_sand].max():.2e} m, mean {err[:, is_sand].mean():.2e} m "
        f"(largest motion {moved.max():.3f} m)"
    )
    assert moved[~is_sand].max() > 0.05 and moved[is_sand].max() > 0.003  # it moves
    assert err[:, ~is_sand].max() <= OTHER_ATOL
    assert err[:, is_sand].max() <= SAND_MAX
    assert err[:, is_sand].mean() <= SAND_MEAN


def test_default_scene_repeats_bit_for_bit():
    """Two runs from the same state give the same bits (the rigid sums run in a fixed order)."""
    data = load()
    p, f, sc = build(data)
    from engine.control import StaticController
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    sim = make_simulation(p, f, sc, arch="cpu")
    s0 = sim.get_state()
    out = []
    for _ in range(2):
        sim.set_state(s0)
        res = rollout(sim, StaticController(p, f, sc), 0.05, sc.sim.fps)
        out.append((res.positions, sim.get_state()))
    np.testing.assert_array_equal(out[0][0], out[1][0])
    for k in ("v", "C", "F", "q", "rot"):
        np.testing.assert_array_equal(out[0][1][k], out[1][1][k], err_msg=k)
