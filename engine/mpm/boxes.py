"""Box scenes built directly from numpy (no meshes): for tests and benchmarks."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from engine.fields import Fields, ParticleSet
from engine.materials import MATERIAL_ID, derived_defaults
from engine.scene import ObjectSpec, PartSpec, Scene, SimConfig


def box_points(lo, hi, spacing):
    """Grid of points filling [lo, hi] at the given spacing (cell centres)."""
    lo = np.asarray(lo, np.float64)
    hi = np.asarray(hi, np.float64)
    n = np.maximum(np.round((hi - lo) / spacing).astype(int), 1)
    axes = [lo[d] + (np.arange(n[d]) + 0.5) * (hi[d] - lo[d]) / n[d] for d in range(3)]
    g = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    vol = float(np.prod((hi - lo) / n))
    return g.astype(np.float32), vol


def make_scene(boxes, spacing, sim=None, **obj_kw):
    """boxes: list of dicts {name, lo, hi, material, E, nu, rho, velocity?, pinned?, friction?,
    extras...}. Returns (particles, fields, scene)."""
    xs, vols, objs, parts = [], [], [], []
    fields = {
        k: []
        for k in ("material", "E", "nu", "rho", "yield_stress", "friction_angle", "viscosity", "hardening")
    }
    specs = []
    for i, b in enumerate(boxes):
        x, vol = box_points(b["lo"], b["hi"], spacing)
        n = len(x)
        xs.append(x)
        vols.append(np.full(n, vol, np.float32))
        objs.append(np.full(n, i, np.int32))
        parts.append(np.full(n, i, np.int32))
        mat = b.get("material", "elastic")
        E, nu, rho = b.get("E", 1e5), b.get("nu", 0.3), b.get("rho", 1000.0)
        d = derived_defaults(mat, E, nu, rho)
        for k in ("yield_stress", "friction_angle", "viscosity", "hardening"):
            d[k] = b.get(k, d[k])
        fields["material"].append(np.full(n, MATERIAL_ID[mat], np.int8))
        fields["E"].append(np.full(n, E, np.float32))
        fields["nu"].append(np.full(n, nu, np.float32))
        fields["rho"].append(np.full(n, rho, np.float32))
        for k in ("yield_stress", "friction_angle", "viscosity", "hardening"):
            fields[k].append(np.full(n, d[k], np.float32))
        specs.append(
            ObjectSpec(
                name=b["name"],
                mesh=Path("/dev/null"),
                parts=(PartSpec(name="body", material=mat, E=E, nu=nu, rho=rho),),
                velocity=tuple(b.get("velocity", (0.0, 0.0, 0.0))),
                pinned=b.get("pinned", False),
                friction=b.get("friction", 0.5),
            )
        )
    x = np.concatenate(xs)
    n = len(x)
    particles = ParticleSet(
        x=x,
        volume=np.concatenate(vols),
        object=np.concatenate(objs),
        object_names=[b["name"] for b in boxes],
        part=np.concatenate(parts),
        part_names=[f"{b['name']}/body" for b in boxes],
        surface=np.zeros(n, bool),
        normal=np.zeros((n, 3), np.float32),
        spacing=float(spacing),
    )
    f = Fields(**{k: np.concatenate(v) for k, v in fields.items()})
    scene = Scene(path=Path("/tmp/test_scene.yaml"), objects=tuple(specs), sim=sim or SimConfig())
    return particles, f, scene
