"""The bundled default scene (knife, jelly, rubber duck, sand heap) without meshes or predictor:
its filled particles and fields, stored in tests/engine/data/default_cut.npz with the positions
a rollout of its first ``ref_duration`` seconds gave when the file was written."""

from __future__ import annotations

from pathlib import Path

import numpy as np

DATA = Path(__file__).parent / "data" / "default_cut.npz"
FIELD_KEYS = ("material", "E", "nu", "rho", "yield_stress", "friction_angle", "viscosity", "hardening")


def _vec3(a) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


def load(path: Path = DATA) -> dict:
    with np.load(path, allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def build(data: dict):
    """(ParticleSet, Fields, Scene) of the stored default scene."""
    from engine.fields import Fields, ParticleSet
    from engine.scene import ObjectSpec, PartSpec, Scene, SimConfig

    n = len(data["x"])
    names = [str(s) for s in data["object_names"]]
    particles = ParticleSet(
        x=np.asarray(data["x"], np.float32),
        volume=np.asarray(data["volume"], np.float32),
        object=np.asarray(data["object"], np.int32),
        object_names=names,
        part=np.asarray(data["part"], np.int32),
        part_names=[str(s) for s in data["part_names"]],
        surface=np.zeros(n, bool),
        normal=np.zeros((n, 3), np.float32),
        spacing=float(data["spacing"]),
        domain=np.asarray(data["domain"], np.float64),
    )
    fields = Fields(**{k: np.asarray(data["f_" + k]).copy() for k in FIELD_KEYS})
    specs = tuple(
        ObjectSpec(
            name=name,
            mesh=Path("/dev/null"),
            parts=(PartSpec(name="body"),),
            velocity=_vec3(data["obj_velocity"][i]),
            friction=float(data["obj_friction"][i]),
        )
        for i, name in enumerate(names)
    )
    sim = SimConfig(
        duration=1.0,
        fps=float(data["sim_fps"]),
        grid=int(data["sim_grid"]),
        gravity=_vec3(data["sim_gravity"]),
        ground=True,
        c_max=float(data["sim_cmax"]),
        bound=str(data["sim_bound"]),
        cfl=float(data["sim_cfl"]),
    )
    scene = Scene(path=Path("/tmp/default_cut.yaml"), objects=specs, sim=sim)
    return particles, fields, scene


def run(particles, fields, scene, duration: float, arch: str = "cpu"):
    """(simulation, RolloutResult) of `duration` seconds without a timeline."""
    from engine.control import StaticController
    from engine.rollout import rollout
    from engine.simulation import make_simulation

    sim = make_simulation(particles, fields, scene, arch=arch)
    res = rollout(sim, StaticController(particles, fields, scene), duration, scene.sim.fps)
    return sim, res
