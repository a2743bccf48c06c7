"""The fitted domain (engine.domain): padded as before for objects at rest, grown along where the
objects can go (velocity, the fall, a timeline's impulses and accelerations), explicit
sim.domain wins; the solvers use the same box; wall contacts are found and reported."""

from __future__ import annotations

from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from engine import domain as D
from engine.assemble import assemble_fields
from engine.control import StaticController
from engine.loader import load_scene
from engine.meshes import load_object_mesh
from engine.particles import fill_scene
from engine.rollout import rollout
from engine.simulation import make_simulation

G = 9.81


def _old_rule(lo, hi, ground):
    """The padding rule as it was written out in three places before engine.domain."""
    size = max(float(np.max(hi - lo)), 1e-3)
    out_lo, out_hi = lo - 0.35 * size, hi + 0.35 * size
    out_hi[2] = hi[2] + 0.25 * size
    if ground:
        out_lo[2] = min(0.0, float(lo[2]))
    return np.stack([out_lo, out_hi])


@pytest.mark.parametrize("ground", [True, False])
def test_objects_at_rest_get_the_old_padded_box(ground):
    rng = np.random.default_rng(1)
    lo = rng.uniform(-1, 0, 3)
    hi = lo + rng.uniform(0.1, 1, 3)
    assert np.array_equal(D.padded_box(lo, hi, ground), _old_rule(lo.copy(), hi.copy(), ground))
    b = np.stack([lo, hi])[None]
    assert np.array_equal(D.fit_domain(b, ground, swept=b), _old_rule(lo.copy(), hi.copy(), ground))


def test_sweep_slides_with_friction_and_stops_at_the_ground():
    lo, hi = np.array([-0.05, -0.05, 0.0]), np.array([0.05, 0.05, 0.1])
    m = D.Motion(velocity=np.array([2.0, 0.0, 0.0]), friction=0.5)
    box = D.sweep_box(lo, hi, m, (0, 0, -G), 2.0, True)
    reach = box[1, 0] - hi[0]
    share = D.SWEEP_FRICTION_SHARE
    assert reach == pytest.approx(4.0 / (2 * share * 0.5 * G), rel=0.03)
    assert box[0, 2] == pytest.approx(0.0)  # never below the ground
    free = D.sweep_box(lo, hi, D.Motion(velocity=np.array([2.0, 0, 0]), friction=0.0), (0, 0, -G), 2.0, True)
    assert free[1, 0] - hi[0] == pytest.approx(4.0, rel=0.01)  # no friction: v * T
    pinned = D.sweep_box(lo, hi, D.Motion(velocity=np.array([2.0, 0, 0]), pinned=True), (0, 0, -G), 2.0, True)
    assert np.array_equal(pinned, np.stack([lo, hi]))


def test_sweep_without_ground_falls_and_impulse_lifts():
    lo, hi = np.array([0, 0, 1.0]), np.array([0.1, 0.1, 1.1])
    box = D.sweep_box(lo, hi, D.Motion(velocity=np.zeros(3)), (0, 0, -G), 1.0, False)
    assert lo[2] - box[0, 2] == pytest.approx(0.5 * G, rel=0.02)
    up = D.Motion(velocity=np.zeros(3), impulses=((0.5, np.array([0, 0, 10.0])),))
    box = D.sweep_box(lo, hi, up, (0, 0, -G), 2.0, True)
    # from rest on ... falls from 1 m, at 0.5 s gets +10 m/s: rises well above its start
    assert box[1, 2] > hi[2] + 1.0


def _cube_scene(tmp_path: Path, extra_obj: str = "", sim: str = "") -> Path:
    trimesh.creation.box((0.1, 0.1, 0.1)).export(tmp_path / "cube.stl")
    p = tmp_path / "scene.yaml"
    p.write_text(
        "objects:\n"
        "  - name: cube\n"
        "    mesh: cube.stl\n"
        "    parts:\n"
        "      body: {material: rigid, E: 1.0e9, nu: 0.3, rho: 1000}\n"
        "    position: [0, 0, 0.05]\n"
        "    friction: 0.5\n" + extra_obj + sim
    )
    return p


def _filled(path: Path, timeline=None):
    scene = load_scene(path)
    meshes = [load_object_mesh(o) for o in scene.objects]
    return scene, meshes, fill_scene(scene, meshes, timeline=timeline, progress=False)


def test_thrown_object_widens_the_domain_and_explicit_domain_wins(tmp_path):
    _, _, rest = _filled(_cube_scene(tmp_path))
    _, _, thrown = _filled(_cube_scene(tmp_path, "    velocity: [2, 0, 0]\n"))
    assert thrown.domain[1, 0] > rest.domain[1, 0] + 0.5
    assert thrown.domain[0, 0] == pytest.approx(rest.domain[0, 0], abs=1e-6)  # only along the throw
    _, _, fixed = _filled(
        _cube_scene(tmp_path, "    velocity: [2, 0, 0]\n", "sim:\n  domain: [[-1, -1, 0], [1, 1, 1]]\n")
    )
    assert np.array_equal(fixed.domain, [[-1, -1, 0], [1, 1, 1]])


def test_timeline_impulse_and_acceleration_widen_the_domain(tmp_path):
    path = _cube_scene(tmp_path)
    _, _, rest = _filled(path)
    kick = SimpleNamespace(
        keyframes=(
            SimpleNamespace(
                t=0.5,
                t_end=None,
                when=None,
                duration=None,
                target="cube",
                impulse=(0, 3.0, 0),
                acceleration=None,
                gravity=None,
                pinned=None,
            ),
            SimpleNamespace(
                t=0.2,
                t_end=1.0,
                when=None,
                duration=None,
                target="*",
                impulse=None,
                acceleration=(0, 0, 20.0),
                gravity=None,
                pinned=None,
            ),
        )
    )
    _, _, moved = _filled(path, timeline=kick)
    assert moved.domain[1, 1] > rest.domain[1, 1] + 0.3  # the sideways kick
    assert moved.domain[1, 2] > rest.domain[1, 2] + 0.5  # pushed up for 0.8 s


def test_real_timeline_file_is_read(tmp_path):
    from timeline.loader import load_timeline

    path = _cube_scene(tmp_path)
    scene, _, rest = _filled(path)
    tl = tmp_path / "tl.yaml"
    tl.write_text("keyframes:\n  - t: 0.3\n    target: cube\n    impulse: [-4, 0, 0]\n")
    _, _, moved = _filled(path, timeline=load_timeline(tl, scene))
    assert moved.domain[0, 0] < rest.domain[0, 0] - 0.5


def test_solver_domain_rule_order():
    x = np.array([[0, 0, 0.0], [0.1, 0.1, 0.1]], np.float32)
    sc = SimpleNamespace(sim=SimpleNamespace(domain=None, ground=True))
    given = np.array([[-1, -1, 0], [1, 1, 1.0]])
    assert np.array_equal(D.solver_domain(x, 0.01, sc, given), given)
    fitted = D.solver_domain(x, 0.01, sc, None)
    assert np.allclose(fitted, _old_rule(np.array([-0.005] * 3), np.array([0.105] * 3), True))
    sc.sim.domain = ((0, 0, 0), (2, 2, 2))
    assert np.array_equal(D.solver_domain(x, 0.01, sc, given), [[0, 0, 0], [2, 2, 2]])


def test_wall_contacts_first_time_share_and_objects():
    dom = np.array([[-1, -1, 0], [1, 1, 1.0]])
    n = 10
    frames = np.zeros((3, n, 3), np.float32)
    frames[:, :, 2] = 0.0  # on the ground: a floor, not a wall
    assert D.wall_contacts(frames, [0, 0.1, 0.2], dom, np.zeros(n, int), ["a"], 0.01) is None
    frames[2, :3, 0] = 0.995  # three particles of object b reach x+ at frame 2
    obj = np.array([0] * 5 + [1] * 5)
    frames[2, 5:8, 0] = 0.999
    w = D.wall_contacts(frames, [0, 0.1, 0.2], dom, obj, ["a", "b"], 0.01)
    assert w["t"] == pytest.approx(0.2) and w["frame"] == 2
    assert w["share"] == pytest.approx(0.6) and w["objects"] == ["a", "b"] and w["walls"] == ["x+"]
    assert "x+" in D.wall_warning(w) and D.wall_warning(None) is None
    assert D.wall_contacts(frames, [0, 0.1, 0.2], None, obj, ["a", "b"], 0.01) is None


def _slide(tmp_path, extra_sim: str = ""):
    path = _cube_scene(tmp_path, "    velocity: [2, 0, 0]\n", extra_sim)
    scene, meshes, ps = _filled(path)
    fields = assemble_fields(scene, ps, None)
    sim = make_simulation(ps, fields, scene)
    res = rollout(sim, StaticController(ps, fields, scene), scene.sim.duration, scene.sim.fps)
    pos = np.asarray(res.positions)
    walls = D.wall_contacts(pos, res.times, ps.domain, ps.object, ps.object_names, ps.spacing)
    return pos, ps, walls


def test_sliding_cube_travels_v2_over_2_mu_g_with_default_settings(tmp_path):
    pos, ps, walls = _slide(tmp_path)
    travel = float(pos[-1, :, 0].mean() - pos[0, :, 0].mean())
    expected = 2.0**2 / (2 * 0.5 * G)  # 0.408 m
    assert travel == pytest.approx(expected, rel=0.05)
    assert walls is None
    assert 300 < ps.n < 20_000  # rigid-only: enough samples for contacts, not a fine MPM fill


def test_a_too_small_explicit_domain_is_reported(tmp_path):
    pos, ps, walls = _slide(tmp_path, "sim:\n  domain: [[-0.1, -0.1, 0], [0.2, 0.1, 0.2]]\n")
    assert walls is not None and walls["objects"] == ["cube"] and "x+" in walls["walls"]
    assert walls["t"] < 0.2 and 0 < walls["share"] <= 1


def test_grid_mode_keeps_spacing_and_cells_when_the_motion_widens_the_box(tmp_path):
    """With sim.grid, a timeline kick widens the box by whole cells: same spacing, same dx, grid
    nodes where they were, more cells."""
    path = _cube_scene(tmp_path, "", "sim:\n  grid: 32\n")
    text = path.read_text().replace("material: rigid", "material: elastic")
    path.write_text(text)
    scene, _, rest = _filled(path)
    kick = SimpleNamespace(
        keyframes=(
            SimpleNamespace(
                t=0.2,
                t_end=None,
                when=None,
                duration=None,
                target="cube",
                impulse=(2.0, 0, 0),
                acceleration=None,
                gravity=None,
                pinned=None,
            ),
        )
    )
    _, _, moved = _filled(path, timeline=kick)
    assert moved.spacing == rest.spacing and np.array_equal(moved.x, rest.x)
    dx = D.cell_size(rest.domain, rest.spacing, scene.sim, rest.x)
    assert D.cell_size(moved.domain, moved.spacing, scene.sim, moved.x) == dx
    assert dx == pytest.approx(D.grid_spacing(rest.domain, 32))
    shift = (moved.domain - rest.domain) / dx
    assert np.allclose(shift, np.round(shift), atol=1e-6) and shift[1, 0] > 10


def test_limit_and_snap():
    core = np.array([[0, 0, 0], [1, 1, 1.0]])
    huge = np.array([[0, 0, 0], [1000, 1, 1.0]])
    cut = D.limit_domain(huge, core, 0.01)
    assert (cut[1, 0] - cut[0, 0]) / 0.01 <= D.MAX_AUTO_CELLS_SIDE and np.array_equal(cut[0], core[0])
    assert np.array_equal(D.limit_domain(core, core, 0.01), core)
    s = D.snap_to_cells(np.array([[-0.015, 0, 0], [1.0, 1.031, 1.0]]), core, 0.01)
    assert np.allclose(s, [[-0.02, 0, 0], [1, 1.04, 1]])
