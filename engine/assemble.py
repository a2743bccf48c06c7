"""Per-particle fields from the scene's explicit part values plus predictions for the rest."""

from __future__ import annotations

import numpy as np

from .fields import Fields, ParticleSet
from .materials import DEFAULT_PROPS, MATERIAL_ID, MATERIALS, derived_defaults
from .scene import PartSpec, Scene
from .yamlio import InputError, Problem


def part_specs(scene: Scene, particles: ParticleSet) -> list[PartSpec]:
    """The PartSpec of every part name "object/part" of the particle set (empty spec if unnamed)."""
    out = []
    for full in particles.part_names:
        oname, pname = full.split("/", 1)
        obj = scene.object(oname)
        spec = obj.part(pname) if obj is not None else None
        if (
            spec is None
            and obj is not None
            and len(obj.parts) == 1
            and sum(1 for n in particles.part_names if n.startswith(oname + "/")) == 1
        ):
            spec = obj.parts[0]
        out.append(spec if spec is not None else PartSpec(name=pname))
    return out


def needs_prediction(scene: Scene, particles: ParticleSet) -> list[str]:
    """Names "object/part" whose material or properties the scene leaves open."""
    specs = part_specs(scene, particles)
    return [n for n, s in zip(particles.part_names, specs, strict=True) if not s.explicit]


def part_prompts(scene: Scene, particles: ParticleSet) -> dict[str, list[str]]:
    """Per object: the prompt of each of its parts (part prompt, else the global prompt, else the name)."""
    specs = part_specs(scene, particles)
    out: dict[str, list[str]] = {}
    for full, spec in zip(particles.part_names, specs, strict=True):
        oname, pname = full.split("/", 1)
        obj = scene.object(oname)
        glob = obj.prompt if obj is not None else None
        out.setdefault(oname, []).append(spec.prompt or glob or pname.replace("_", " "))
    return out


def assemble_fields(
    scene: Scene,
    particles: ParticleSet,
    predicted: dict[str, np.ndarray] | None = None,
) -> Fields:
    """Explicit scene values win; what is left open comes from `predicted` (per-particle arrays
    material, E, nu, rho). Raises InputError naming the parts when a prediction is needed and missing."""
    n = particles.n
    specs = part_specs(scene, particles)
    material = np.zeros(n, np.int8)
    E = np.zeros(n, np.float32)
    nu = np.zeros(n, np.float32)
    rho = np.zeros(n, np.float32)
    extra_keys = ("yield_stress", "friction_angle", "viscosity", "hardening")
    extras = {k: np.zeros(n, np.float32) for k in extra_keys}
    missing = []
    for k, spec in enumerate(specs):
        sel = particles.part == k
        if not sel.any():
            continue
        if not spec.explicit and predicted is None:
            missing.append(particles.part_names[k])
            continue
        if spec.material is not None:
            material[sel] = MATERIAL_ID[spec.material]
        else:
            assert predicted is not None  # explicit parts never reach here without values
            material[sel] = predicted["material"][sel]
        for arr, val, key in ((E, spec.E, "E"), (nu, spec.nu, "nu"), (rho, spec.rho, "rho")):
            if val is not None:
                arr[sel] = val
            elif predicted is not None:
                arr[sel] = predicted[key][sel]
            else:  # fluid with E or nu left out: defaults of the fluid model
                d = DEFAULT_PROPS[MATERIALS[int(material[sel][0])]]
                arr[sel] = {"E": d[0], "nu": d[1], "rho": d[2]}[key]
        # per-part extras: scene value, else the documented default from E, nu, rho of the part
        mat = MATERIALS[int(np.bincount(material[sel]).argmax())]
        med = [float(np.median(a[sel])) for a in (E, nu, rho)]
        dflt = derived_defaults(mat, *med)
        for key, arr in extras.items():
            v = getattr(spec, key)
            arr[sel] = dflt[key] if v is None else v
    if missing:
        raise InputError(
            [
                Problem(
                    str(scene.path),
                    None,
                    f"objects.{m.split('/')[0]}.parts.{m.split('/', 1)[1]}",
                    "needs a material and E, nu, rho (no prediction available); "
                    "give them or run `physchoreo predict`",
                )
                for m in missing
            ]
        )
    return Fields(material=material, E=E, nu=nu, rho=rho, **extras)
