"""The scene model: frozen, typed configuration read from a scene YAML file.

Every default of the scene file lives here, in one place (the README's "Scene defaults"
table mirrors this module). Units are SI; z points up; the ground is the plane z = 0.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from .materials import BOUND_MODES, DEFAULT_C_MAX, check_values

#: Keys allowed in each block of the scene file.
SCENE_KEYS = ("objects", "sim", "camera")
OBJECT_KEYS = (
    "name",
    "mesh",
    "prompt",
    "parts",
    "position",
    "rotation",
    "scale",
    "velocity",
    "pinned",
    "friction",
    "restitution",
    "size",
    "up",
)
PART_KEYS = (
    "prompt",
    "material",
    "E",
    "nu",
    "rho",
    "yield_stress",
    "friction_angle",
    "viscosity",
    "hardening",
)
SIM_KEYS = (
    "duration",
    "fps",
    "grid",
    "domain",
    "gravity",
    "ground",
    "c_max",
    "bound",
    "seed",
    "cfl",
    "particles_per_cell",
    "max_particles",
    "arch",
    "spacing",
)
CAMERA_KEYS = ("position", "look_at", "fov")
MESH_SUFFIXES = (".glb", ".gltf", ".obj", ".ply", ".stl", ".3mf", ".off")
#: Mesh formats whose up axis is +y by their specification (glTF); the others are taken as +z up.
Y_UP_SUFFIXES = (".glb", ".gltf")
UP_AXES = ("y", "z")


@dataclass(frozen=True)
class PartSpec:
    """A named part of an object and what the scene says about it (None: to be predicted)."""

    name: str
    prompt: str | None = None
    material: str | None = None
    E: float | None = None  #: Young's modulus, Pa, > 0
    nu: float | None = None  #: Poisson's ratio, in (-1, 0.5)
    rho: float | None = None  #: density, kg/m^3, > 0
    yield_stress: float | None = None  #: Pa; plastic and metal (default derived from E)
    friction_angle: float | None = None  #: degrees; sand (default 30)
    viscosity: float | None = None  #: Pa·s; fluid (default 1e-3)
    hardening: float | None = None  #: dimensionless; metal (default 0.1)

    def __post_init__(self) -> None:
        check_values(self.material, self.E, self.nu, self.rho)

    @property
    def explicit(self) -> bool:
        """True when the scene fixes the material and every property it needs (nothing to predict)."""
        if self.material is None or self.rho is None:
            return False
        if self.material == "fluid":
            return True
        return self.E is not None and self.nu is not None


@dataclass(frozen=True)
class ObjectSpec:
    """One object of the scene."""

    name: str  #: unique; letters, digits, _ and -
    mesh: Path  #: absolute path of the mesh file
    prompt: str | None = None  #: global description
    parts: tuple[PartSpec, ...] = ()  #: empty: one part per named geometry of the mesh
    position: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: m
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: Euler XYZ, degrees
    scale: float | tuple[float, float, float] = 1.0
    velocity: tuple[float, float, float] = (0.0, 0.0, 0.0)  #: m/s initial velocity
    pinned: bool | tuple[str, ...] = False  #: whole object, or the parts held fixed
    friction: float = 0.5  #: Coulomb coefficient of this object's contacts
    restitution: float = 0.0  #: for rigid contacts, in [0, 1]
    size: float | None = None  #: m, longest side after scaling to it (instead of scale); None: scale
    up: str | None = None  #: the mesh's up axis, y or z; None: the format's (y for glTF, z otherwise)

    @property
    def up_axis(self) -> str:
        """The mesh's up axis: `up`, or y for .glb/.gltf and z for other formats."""
        if self.up is not None:
            return self.up
        return "y" if Path(self.mesh).suffix.lower() in Y_UP_SUFFIXES else "z"

    def part(self, name: str) -> PartSpec | None:
        for p in self.parts:
            if p.name == name:
                return p
        return None


@dataclass(frozen=True)
class SimConfig:
    """The `sim` block."""

    duration: float = 2.0  #: s
    fps: float = 24.0  #: frames per second of the trajectory
    grid: int = 64  #: cells along the longest side of the domain
    domain: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None  #: None: fit scene
    gravity: tuple[float, float, float] = (0.0, 0.0, -9.81)  #: m/s^2
    ground: bool = True  #: the plane z = 0 is a floor
    c_max: float | None = DEFAULT_C_MAX  #: wave-speed bound in m/s; None: no bound
    bound: str = "shared"  #: how c_max bounds stiffness: shared | clamp (BOUND_MODES)
    seed: int = 0
    cfl: float = 0.4  #: CFL number: dt <= cfl * dx / (c + |v|max)
    particles_per_cell: int = 2  #: particles per cell along each axis
    max_particles: int = 400_000  #: refuse scenes that would fill more
    arch: str = "auto"  #: auto | cpu | cuda
    spacing: float | None = None  #: m, particle spacing; None: from grid, or from the objects
    #: True: the spacing follows the objects' sizes (set by the loader when the file gives
    #: neither grid nor spacing); False: dx = the domain's longest side / grid
    fit_spacing: bool = False

    def __post_init__(self) -> None:
        if not self.duration > 0:
            raise ValueError("duration must be > 0")
        if not self.fps > 0:
            raise ValueError("fps must be > 0")
        if self.grid < 4:
            raise ValueError("grid must be >= 4")
        if self.c_max is not None and not self.c_max > 0:
            raise ValueError("c_max must be > 0 or null")
        if self.bound not in BOUND_MODES:
            raise ValueError(f"bound must be one of {', '.join(BOUND_MODES)}")
        if self.spacing is not None and not self.spacing > 0:
            raise ValueError("spacing must be > 0 or None")

    @property
    def n_frames(self) -> int:
        """Frames in a rollout, frame 0 (the initial state) included."""
        return int(round(self.duration * self.fps)) + 1


@dataclass(frozen=True)
class CameraSpec:
    """The view of the conditioning video."""

    position: tuple[float, float, float]
    look_at: tuple[float, float, float] = (0.0, 0.0, 0.0)
    fov: float = 45.0  #: vertical, degrees


@dataclass(frozen=True)
class Scene:
    """A whole scene file."""

    path: Path  #: the scene file
    objects: tuple[ObjectSpec, ...]
    sim: SimConfig = field(default_factory=SimConfig)
    camera: CameraSpec | None = None

    def object(self, name: str) -> ObjectSpec | None:
        for o in self.objects:
            if o.name == name:
                return o
        return None

    @property
    def folder(self) -> Path:
        return self.path.parent
