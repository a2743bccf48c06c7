"""Small particle sets built from numpy boxes (no meshes), with a matching Scene and Fields."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.materials import MATERIAL_ID
from engine.scene import ObjectSpec, PartSpec, Scene, SimConfig


def box_points(lo, hi, h):
    axes = [np.arange(a + h / 2, b, h) for a, b in zip(lo, hi, strict=True)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    return g.astype(np.float32)


def make_boxes(objects, h=0.02, sim=None, scene_path="/tmp/timeline_test_scene.yaml"):
    """objects: list of dicts {name, lo, hi, material, E, nu, rho, parts: optional list of
    (part_name, axis, split) -> two parts split along an axis; pinned, velocity}.

    Returns (particles, fields, scene). Surface = particles within one spacing of the box faces."""
    xs, obj, part, surf, mat, E, nu, rho = [], [], [], [], [], [], [], []
    part_names: list[str] = []
    specs = []
    for oi, o in enumerate(objects):
        x = box_points(o["lo"], o["hi"], h)
        lo, hi = np.asarray(o["lo"]), np.asarray(o["hi"])
        s = np.any((x - lo < h) | (hi - x < h), axis=1)
        names = o.get("parts", ["body"])
        if len(names) == 1:
            pid = np.zeros(len(x), np.int32)
        else:  # split along z: first name below the middle
            mid = 0.5 * (lo[2] + hi[2])
            pid = (x[:, 2] >= mid).astype(np.int32)
        base = len(part_names)
        part_names += [f"{o['name']}/{n}" for n in names]
        xs.append(x)
        obj.append(np.full(len(x), oi, np.int32))
        part.append(pid + base)
        surf.append(s)
        mat.append(np.full(len(x), MATERIAL_ID[o.get("material", "elastic")], np.int8))
        E.append(np.full(len(x), o.get("E", 1e5), np.float32))
        nu.append(np.full(len(x), o.get("nu", 0.3), np.float32))
        rho.append(np.full(len(x), o.get("rho", 1000.0), np.float32))
        specs.append(
            ObjectSpec(
                name=o["name"],
                mesh=Path("/nonexistent.glb"),
                parts=tuple(PartSpec(name=n) for n in names),
                velocity=tuple(o.get("velocity", (0.0, 0.0, 0.0))),
                pinned=o.get("pinned", False),
            )
        )
    x = np.concatenate(xs)
    n = len(x)
    particles = ParticleSet(
        x=x,
        volume=np.full(n, h**3, np.float32),
        object=np.concatenate(obj),
        object_names=[o["name"] for o in objects],
        part=np.concatenate(part),
        part_names=part_names,
        surface=np.concatenate(surf),
        normal=np.zeros((n, 3), np.float32),
        spacing=h,
    )
    z = np.zeros(n, np.float32)
    fields = Fields(
        material=np.concatenate(mat),
        E=np.concatenate(E),
        nu=np.concatenate(nu),
        rho=np.concatenate(rho),
        yield_stress=z.copy(),
        friction_angle=z + 30,
        viscosity=z.copy(),
        hardening=z.copy(),
    )
    scene = Scene(path=Path(scene_path), objects=tuple(specs), sim=sim or SimConfig())
    return particles, fields, scene


def two_blocks(**sim):
    """A jelly (elastic, two parts bottom/top) and a stiffer block, for schedule tests."""
    return make_boxes(
        [
            {
                "name": "jelly",
                "lo": (-0.1, -0.05, 0.0),
                "hi": (0.0, 0.05, 0.1),
                "parts": ["bottom", "top"],
                "E": 1e4,
            },
            {"name": "block", "lo": (0.05, -0.05, 0.0), "hi": (0.15, 0.05, 0.1), "E": 1e6, "rho": 2000.0},
        ],
        sim=SimConfig(**sim) if sim else None,
    )


def write(tmp_path, text, name="tl.yaml"):
    p = Path(tmp_path) / name
    p.write_text(text)
    return p


def targets_of(scene):
    return {o.name: [p.name for p in o.parts] for o in scene.objects}


from tests.conftest import FakeSim  # noqa: E402,F401  (the one fake simulation of the tests)


def run(ctrl, t_end, dt, sim=None, record=None):
    """Drive a controller like the rollout does, with a fixed dt; returns list of (t_end_of_step, control)."""
    t = 0.0
    out = []
    while t < t_end - 1e-12:
        h = min(dt, t_end - t)
        if sim is not None:
            sim.t = t
        ctrl.begin_step(t, sim)
        c = ctrl.control(t, h)
        ctrl.commit(t, h)
        t += h
        out.append((t, c))
    return out
