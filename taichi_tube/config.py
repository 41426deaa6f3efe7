"""YAML scene -> validated, typed :class:`Scene`; every problem becomes one :class:`ConfigError`.

Key names echo SPlisHSPlasH's scene vocabulary in snake_case, with strings instead of magic
ints (``boundary: {method: tube_maps}``).  All models forbid unknown keys and are frozen: the
solver reads them, never writes them.  Shapes and motions are discriminated unions on
``shape`` / ``type``.

Use :func:`load_scene` (file + ``key.path=value`` overrides) or :func:`validate` (the CLI's
human summary).  Derived values (support radius, particle mass, domain, particle counts) are
methods of :class:`Scene`; :meth:`Scene.resolved_dict` is what a run's manifest records.

A :class:`ConfigError` message names the file, the key path (``solids[1].radius``) and the fix::

    scene.yaml: 2 problems:
      solids[1].radius: must be > 0 (got -0.1)
      simulation.end_tme: unknown key; did you mean 'end_time'?
"""
from __future__ import annotations

import difflib
import math
import re
import types
import typing
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

import numpy as np
import yaml
from pydantic import (AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, PrivateAttr,
                      ValidationError, ValidationInfo, field_validator, model_validator)
from pydantic_core import PydanticCustomError

# Particle volume V = factor (2r)^3, m = rho0 V. 1.0 as in SPlisHSPlasH 2.19 (2.16 used 0.8, "to
# prevent pressure at the beginning"): on the initial lattice (spacing 2r, h = 4r) the cubic-spline
# sum is sum_j (2r)^3 W_ij = 0.9997, so the fluid starts at rest density, consistent with the
# implicit boundary, whose rho_B counts the solid as fluid at rho0. With 0.8 the interior starts at
# 0.8 rho0 while particles at a wall see the full wall contribution (1.12 rho0 at a face, 1.8 rho0
# in a corner, measured) and a column at rest does not stay at rest.
PARTICLE_VOLUME_FACTOR = 1.0
SUPPORT_RADIUS_FACTOR = 4.0              # DESIGN.md: h = 4 r (cubic spline support radius)
INSIDE_CHECK_SAMPLES = 5                 # lattice points per axis tested against a solid's SDF


class ConfigError(Exception):
    """Bad scene input.  ``problems`` is a list of ``(where, what)``: ``where`` is a key path
    (``solids[1].radius``), a YAML position (``line 3``) or '' for the whole file."""

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = str(source)
        self.problems = list(problems)
        lines = [f"{w}: {m}" if w else m for w, m in self.problems]
        if len(lines) == 1:
            text = f"{self.source}: {lines[0]}"
        else:
            text = f"{self.source}: {len(lines)} problems:\n" + "\n".join("  " + s for s in lines)
        super().__init__(text)


def _problems(*items: tuple[str, str]) -> PydanticCustomError:
    """Error for checks that span fields: ``items`` are (path relative to the model, message)."""
    summary = "; ".join(f"{p}: {m}" if p else m for p, m in items)
    return PydanticCustomError("config", "{summary}", {"summary": summary, "problems": list(items)})


# ----------------------------------------------------------------------------- small types

def _three_numbers(value):
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return value
    raise PydanticCustomError("vec3", "expected a list of 3 numbers [x, y, z]")


def _nonzero(v):
    if not any(v):
        raise PydanticCustomError("zero_vector", "must not be the zero vector; give a direction such as [0, 1, 0]")
    return v


def _positive_components(v):
    if min(v) <= 0.0:
        raise PydanticCustomError("positive_vec3", "all three components must be > 0")
    return v


def _safe_name(v: str) -> str:
    # names become file names (outputs/<scene>/, <solid>_00000.vtu)
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", v):
        raise PydanticCustomError("safe_name", "use only letters, digits, '_', '-' and '.', starting with a "
                                  "letter or digit, since it names output files")
    return v


Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_three_numbers)]
Direction = Annotated[Vec3, AfterValidator(_nonzero)]
Extents = Annotated[Vec3, AfterValidator(_positive_components)]
Name = Annotated[str, AfterValidator(_safe_name)]
ZERO3 = (0.0, 0.0, 0.0)


def rotation_matrix_xyz_deg(angles_deg) -> np.ndarray:
    """Euler angles in degrees, extrinsic x then y then z (R = Rz Ry Rx): x_world = R @ x_body."""
    ax, ay, az = np.radians(np.asarray(angles_deg, dtype=np.float64))
    cx, sx, cy, sy, cz, sz = np.cos(ax), np.sin(ax), np.cos(ay), np.sin(ay), np.cos(az), np.sin(az)
    rx = np.array([[1, 0, 0], [0, cx, -sx], [0, sx, cx]])
    ry = np.array([[cy, 0, sy], [0, 1, 0], [-sy, 0, cy]])
    rz = np.array([[cz, -sz, 0], [sz, cz, 0], [0, 0, 1]])
    return rz @ ry @ rx


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


# ----------------------------------------------------------------------------- simulation

class TimeStepConfig(_Model):
    initial: float = Field(1e-3, gt=0)
    min: float = Field(1e-5, gt=0)
    max: float = Field(5e-3, gt=0)
    cfl: float = Field(0.4, gt=0, le=1)        # dt <= cfl * particle_diameter / max speed
    adaptive: bool = True

    @model_validator(mode="after")
    def _ordered(self):
        if not self.min <= self.initial <= self.max:
            raise _problems(("initial", f"need min <= initial <= max (got {self.min} <= {self.initial} "
                                        f"<= {self.max}); change one of the three"))
        return self


class SolverConfig(_Model):
    method: Literal["dfsph"] = "dfsph"
    max_iterations: int = Field(100, ge=1)     # density (constant-density) solver
    max_error: float = Field(0.05, gt=0)       # percent of rho0, average density error
    max_iterations_v: int = Field(100, ge=1)   # divergence solver
    max_error_v: float = Field(0.1, gt=0)      # percent of rho0 per second, divergence error
    divergence_solver: bool = True
    warm_start: bool = True


class ViscosityConfig(_Model):
    method: Literal["xsph", "none"] = "xsph"
    coefficient: float = Field(0.01, ge=0)


class _Corners(_Model):
    """An axis-aligned box given by its min and max corners."""
    min: Vec3
    max: Vec3

    @model_validator(mode="after")
    def _ordered(self):
        bad = [f"{'xyz'[i]}: {lo} >= {hi}" for i, (lo, hi) in enumerate(zip(self.min, self.max)) if lo >= hi]
        if bad:
            raise _problems(("max", f"must be > min in every axis ({', '.join(bad)}); fix the corners"))
        return self


class DomainConfig(_Corners):
    pass


class SimulationConfig(_Model):
    particle_radius: float = Field(gt=0)
    end_time: float = Field(gt=0)
    time_step: TimeStepConfig = TimeStepConfig()
    gravity: Vec3 = (0.0, -9.81, 0.0)
    precision: Literal["f32", "f64"] = "f32"
    arch: Literal["cpu", "cuda"] = "cpu"
    domain: Optional[DomainConfig] = None      # None: derived, see Scene.domain_bounds
    solver: SolverConfig = SolverConfig()
    viscosity: ViscosityConfig = ViscosityConfig()
    sort_every: int = Field(100, ge=0)         # steps between particle sorts by cell; 0: never
    # Damped settling steps before t = 0, velocities zeroed after each (Simulation.relax): the
    # initial lattice creeps into hydrostatic balance against the walls. 0: start as configured.
    relax_steps: int = Field(0, ge=0)


# ----------------------------------------------------------------------------- fluid

class FluidBlockConfig(_Corners):
    velocity: Vec3 = ZERO3


class FluidParticleConfig(_Model):
    position: Vec3
    velocity: Vec3 = ZERO3


class FluidConfig(_Model):
    density0: float = Field(1000.0, gt=0)
    blocks: list[FluidBlockConfig] = []
    particles: list[FluidParticleConfig] = []   # single particles (e.g. the rolling-particle scene)

    @model_validator(mode="after")
    def _some_fluid(self):
        if not self.blocks and not self.particles:
            raise _problems(("blocks", "no fluid: add at least one block {min: [x, y, z], max: [x, y, z]} "
                                       "(or single particles)"))
        return self


# ----------------------------------------------------------------------------- motion

class StaticMotion(_Model):
    type: Literal["static"]


class TranslateMotion(_Model):
    type: Literal["translate"]
    velocity: Vec3


class RotateMotion(_Model):
    type: Literal["rotate"]
    axis: Direction
    angular_velocity: float                   # rad/s, right-handed about axis
    center: Vec3


class KeyframeConfig(_Model):
    time: float = Field(ge=0)
    translation: Vec3 = ZERO3
    rotation_deg: Vec3 = ZERO3                # Euler xyz, see rotation_matrix_xyz_deg


class KeyframeMotion(_Model):
    """Pose at time t: x -> R(t) (x - center) + center + translation(t), for x on the solid as
    configured; R from the interpolated ``rotation_deg``.  Held at the first/last key outside."""
    type: Literal["keyframes"]
    keys: list[KeyframeConfig] = Field(min_length=1)
    interpolation: Literal["linear"] = "linear"
    center: Vec3 = ZERO3                      # pivot of the keyed rotations

    @model_validator(mode="after")
    def _increasing(self):
        for i in range(1, len(self.keys)):
            if self.keys[i].time <= self.keys[i - 1].time:
                raise _problems((f"keys[{i}].time", f"key times must increase ({self.keys[i].time} <= "
                                                    f"{self.keys[i - 1].time} at keys[{i - 1}])"))
        return self


Motion = Annotated[Union[StaticMotion, TranslateMotion, RotateMotion, KeyframeMotion],
                   Field(discriminator="type")]


# ----------------------------------------------------------------------------- solids

class _SolidBase(_Model):
    name: Name
    container: bool = False                   # True: the fluid is inside the shape
    motion: Optional[Motion] = None           # None: static

    def build_shape(self, support_radius: float | None = None):
        """The analytic shape (``taichi_tube.geometry.shapes``) in its configured pose, Phi < 0
        inside the solid.  ``support_radius`` is only used by boxes (their ``sharp_band``)."""
        from taichi_tube.geometry import shapes
        return self._make(shapes, support_radius)

    def _make(self, shapes, support_radius):
        raise NotImplementedError

    def bounds(self, near_lo: np.ndarray, near_hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Axis-aligned box holding the solid; an unbounded solid gives the part of its surface
        nearest the box ``near`` (used to derive the simulation domain)."""
        raise NotImplementedError

    def in_solid(self, points: np.ndarray) -> np.ndarray:
        """Bool per point (N, 3): in the solid's material, Phi < 0 (outside a container)."""
        return self.build_shape().phi(points) < 0.0


def _corners(lo, hi) -> np.ndarray:
    return np.array([[(lo, hi)[(k >> a) & 1][a] for a in range(3)] for k in range(8)], dtype=np.float64)


class PlaneSolid(_SolidBase):
    shape: Literal["plane"]
    point: Vec3
    normal: Direction                         # points from the solid into the fluid

    def _make(self, shapes, support_radius):
        return shapes.Plane(point=self.point, normal=self.normal, container=self.container)

    def bounds(self, near_lo, near_hi):
        n, c = _unit(self.normal), _corners(near_lo, near_hi)
        proj = c - ((c - np.asarray(self.point)) @ n)[:, None] * n   # corners projected onto the plane
        return proj.min(axis=0), proj.max(axis=0)


class SphereSolid(_SolidBase):
    shape: Literal["sphere"]
    center: Vec3
    radius: float = Field(gt=0)

    def _make(self, shapes, support_radius):
        return shapes.Sphere(center=self.center, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        c = np.asarray(self.center)
        return c - self.radius, c + self.radius


class CylinderSolid(_SolidBase):
    """Infinite cylinder about the line through ``center`` along ``axis``."""
    shape: Literal["cylinder"]
    center: Vec3
    axis: Direction
    radius: float = Field(gt=0)

    def _make(self, shapes, support_radius):
        return shapes.Cylinder(center=self.center, axis=self.axis, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        a, p, c = _unit(self.axis), np.asarray(self.center), _corners(near_lo, near_hi)
        on_axis = p + ((c - p) @ a)[:, None] * a
        return on_axis.min(axis=0) - self.radius, on_axis.max(axis=0) + self.radius


class _TorusRadii(_Model):
    major_radius: float = Field(gt=0)
    minor_radius: float = Field(gt=0)

    @model_validator(mode="after")
    def _not_self_intersecting(self):
        if self.minor_radius >= self.major_radius:
            raise _problems(("minor_radius", f"must be < major_radius ({self.minor_radius} >= "
                                             f"{self.major_radius}); a torus cannot self-intersect"))
        return self


class TorusSolid(_SolidBase, _TorusRadii):
    shape: Literal["torus"]
    center: Vec3
    axis: Direction

    def _make(self, shapes, support_radius):
        return shapes.Torus(center=self.center, axis=self.axis, major_radius=self.major_radius,
                            minor_radius=self.minor_radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        # the core circle reaches R sqrt(1 - a_i^2) along world axis i, plus the tube radius
        a, c = _unit(self.axis), np.asarray(self.center)
        ext = self.minor_radius + self.major_radius * np.sqrt(np.clip(1.0 - a * a, 0.0, 1.0))
        return c - ext, c + ext


class CapsuleSolid(_SolidBase):
    shape: Literal["capsule"]
    a: Vec3
    b: Vec3
    radius: float = Field(gt=0)

    @model_validator(mode="after")
    def _has_axis(self):
        if self.a == self.b:
            raise _problems(("b", "must differ from a (zero-length capsule); use shape: sphere instead"))
        return self

    def _make(self, shapes, support_radius):
        return shapes.Capsule(a=self.a, b=self.b, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        ends = np.array([self.a, self.b])
        return ends.min(axis=0) - self.radius, ends.max(axis=0) + self.radius


class BoxSolid(_SolidBase):
    shape: Literal["box"]
    center: Vec3
    half_extents: Extents
    rotation_deg: Optional[Vec3] = None       # Euler xyz, see rotation_matrix_xyz_deg

    def rotation(self) -> np.ndarray:
        return np.eye(3) if self.rotation_deg is None else rotation_matrix_xyz_deg(self.rotation_deg)

    def _make(self, shapes, support_radius):
        return shapes.Box(center=self.center, half_extents=self.half_extents, rotation=self.rotation(),
                          container=self.container, sharp_band=support_radius or 0.0)

    def bounds(self, near_lo, near_hi):
        ext = np.abs(self.rotation()) @ np.asarray(self.half_extents)
        c = np.asarray(self.center)
        return c - ext, c + ext


def _scale3(value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return value
    raise PydanticCustomError("scale", "expected a number or a list of 3 numbers [sx, sy, sz]")


def _count_pair(value):
    if isinstance(value, int) and not isinstance(value, bool):
        return (value, value)
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return value
    raise PydanticCustomError("count_pair", "expected a whole number or a list of 2 whole numbers")


Scale = Annotated[Vec3, BeforeValidator(_scale3), AfterValidator(_positive_components)]
Segments = Annotated[int, Field(ge=3)]
SegmentPair = Annotated[tuple[Segments, Segments], BeforeValidator(_count_pair)]


class _ProceduralBase(_Model):
    """A ``taichi_tube.io.meshes.procedural_mesh`` shape, centred at the origin, axis along z;
    the mesh solid's scale / rotation_deg / translation place it."""

    def build(self):
        from taichi_tube.io.meshes import procedural_mesh
        return procedural_mesh(self.kind, **self.model_dump(exclude={"kind"}))


class IcosphereMesh(_ProceduralBase):
    kind: Literal["icosphere"]
    radius: float = Field(gt=0)
    subdivisions: int = Field(3, ge=0, le=7)          # 20 * 4^s faces


class UVSphereMesh(_ProceduralBase):
    kind: Literal["uv_sphere"]
    radius: float = Field(gt=0)
    count: SegmentPair = (32, 32)                     # latitude, longitude segments


class CapsuleMesh(_ProceduralBase):
    kind: Literal["capsule"]
    radius: float = Field(gt=0)
    height: float = Field(gt=0)                       # between the hemisphere centres
    count: SegmentPair = (32, 32)


class CylinderMesh(_ProceduralBase):
    kind: Literal["cylinder"]
    radius: float = Field(gt=0)
    height: float = Field(gt=0)
    sections: Segments = 32


class TorusMesh(_ProceduralBase, _TorusRadii):
    kind: Literal["torus"]
    sections: SegmentPair = (32, 32)                  # around the axis, around the tube


class BoxMesh(_ProceduralBase):
    kind: Literal["box"]
    extents: Extents                                  # full side lengths


ProceduralMesh = Annotated[Union[IcosphereMesh, UVSphereMesh, CapsuleMesh, CylinderMesh, TorusMesh, BoxMesh],
                           Field(discriminator="kind")]


class MeshGridConfig(_Model):
    """The narrow-band grid a mesh's distance / curvature (and, for boundary_values: grid, the
    Tube Map values) are sampled on; it covers |Phi| < h (1 + 1/factor) + margin.  None: the defaults of
    solids/mesh_set.py (spacing 0.5 h, margin one spacing), which owns them."""
    spacing: Optional[float] = Field(None, gt=0)
    margin: Optional[float] = Field(None, ge=0)


class _Loaded:
    """Holds what a config loads from disk (a mesh); left out of the config's equality, since
    pydantic compares private attributes and numpy arrays have no truth value."""
    __slots__ = ("value",)

    def __init__(self):
        self.value = None

    def __eq__(self, other):
        return isinstance(other, _Loaded)


class MeshSolid(_SolidBase):
    """A triangle mesh: ``file`` (OBJ/STL/PLY; relative to the scene file's folder) or
    ``procedural``, placed by x -> R(rotation_deg) (scale * x) + translation.  It must be
    closed, manifold and outward-wound (``repair: true`` lets taichi_tube.io.meshes fix what it
    can); it is loaded and checked when the scene validates.  No analytic shape: use
    :meth:`load` for (vertices, faces)."""
    shape: Literal["mesh"]
    file: Optional[Path] = None
    procedural: Optional[ProceduralMesh] = None
    scale: Scale = (1.0, 1.0, 1.0)                    # a number or 3 factors, all > 0
    rotation_deg: Optional[Vec3] = None               # Euler xyz, see rotation_matrix_xyz_deg
    translation: Vec3 = ZERO3
    repair: bool = False
    grid: MeshGridConfig = MeshGridConfig()
    # per_particle: the closed form per particle from interpolated d, n, H, K (paper, option (a));
    # grid: Tube Map values cached at the grid nodes and interpolated (option (b)).
    boundary_values: Literal["per_particle", "grid"] = "per_particle"
    # true: distance corrected toward the smooth surface the mesh approximates; false: to the flat faces
    smooth_distance: bool = True
    cache: bool = True                                # static-mesh grids cached on disk (mesh hash, spacing, h)
    _mesh: _Loaded = PrivateAttr(default_factory=_Loaded)

    @field_validator("file")
    @classmethod
    def _resolve_file(cls, v: Optional[Path], info: ValidationInfo):
        """Relative to the scene file's folder (load_scene passes it as context['scene_dir'];
        without it, to the working directory)."""
        if v is None:
            return v
        base = (info.context or {}).get("scene_dir")
        path = (Path(base) / v.expanduser() if base is not None else v.expanduser()).resolve()
        if not path.is_file():
            raise _problems(("", f"mesh file not found: {path} (relative paths are resolved against the "
                                 f"scene file's folder); check the path"))
        return path

    @model_validator(mode="after")
    def _load_mesh(self):
        from taichi_tube.io.meshes import MeshError
        if (self.file is None) == (self.procedural is None):
            raise _problems(("file" if self.file is None else "procedural",
                             "give exactly one of file: path/to/mesh.obj and procedural: {kind: icosphere, "
                             "radius: 0.5}" + (" (both are set)" if self.file is not None else "")))
        try:
            self.load()
        except MeshError as e:
            raise _problems(("file" if self.file is not None else "procedural", str(e)))
        return self

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """The placed mesh: (vertices float64 (V, 3), faces int32 (F, 3)), read-only arrays,
        loaded once per validated config (a model_copy(update=...) keeps it: validate anew)."""
        if self._mesh.value is None:
            from taichi_tube.io import meshes
            if self.file is not None:
                vertices, faces = meshes.load_mesh(self.file, self.scale, self.rotation_deg, self.translation,
                                                   repair=self.repair)
            else:
                local, faces = self.procedural.build()
                vertices = meshes.transform_vertices(local, self.scale, self.rotation_deg, self.translation)
            vertices.setflags(write=False)
            faces.setflags(write=False)
            self._mesh.value = (vertices, faces)
        return self._mesh.value

    def build_shape(self, support_radius: float | None = None):
        raise TypeError(f"solid {self.name!r} is a mesh and has no analytic shape; use its load() for "
                        f"(vertices, faces)")

    def bounds(self, near_lo, near_hi):
        vertices, _ = self.load()
        return vertices.min(axis=0), vertices.max(axis=0)

    def in_solid(self, points):
        from taichi_tube.io.meshes import contains
        return contains(*self.load(), points) != self.container


SolidConfig = Annotated[Union[PlaneSolid, SphereSolid, CylinderSolid, TorusSolid, CapsuleSolid, BoxSolid,
                              MeshSolid], Field(discriminator="shape")]


# ----------------------------------------------------------------------------- boundary, output

class BoundaryConfig(_Model):
    method: Literal["tube_maps"] = "tube_maps"        # later: planar, density_map, volume_map, akinci
    order: Literal[0, 1, 2] = 2
    curvature_threshold: float = Field(1.0, gt=0)     # drop orders > 0 where |kappa|_max h exceeds it
    factor: float = Field(5.0, gt=0)                  # gamma(s) = 1 - factor s / h (DESIGN.md)
    # Box containers become their six faces as planes (solids/solid_set.py: entries_of).
    sharp_solids: Literal["planes"] = "planes"


OutputField = Literal["velocity", "density", "pressure", "rho_b", "grad_rho_b"]


class OutputConfig(_Model):
    directory: Optional[str] = None           # None: outputs/<name>; relative paths are from the cwd
    fps: float = Field(25.0, gt=0)
    fields: list[OutputField] = ["velocity", "density", "pressure", "rho_b"]
    write_solids: bool = True

    @model_validator(mode="after")
    def _unique(self):
        dup = sorted({f for f in self.fields if self.fields.count(f) > 1})
        if dup:
            raise _problems(("fields", f"lists {', '.join(dup)} more than once; keep one of each"))
        return self


# ----------------------------------------------------------------------------- scene

class Scene(_Model):
    name: Name                                # load_scene defaults it to the file stem
    simulation: SimulationConfig
    fluid: FluidConfig
    solids: list[SolidConfig] = []
    boundary: BoundaryConfig = BoundaryConfig()
    output: OutputConfig = OutputConfig()
    _source: str = PrivateAttr(default="<dict>")

    # -- derived values ------------------------------------------------------
    @property
    def source(self) -> str:
        """The YAML file this scene came from (mesh files are resolved against its folder)."""
        return self._source

    @property
    def support_radius(self) -> float:
        return SUPPORT_RADIUS_FACTOR * self.simulation.particle_radius

    @property
    def particle_diameter(self) -> float:
        return 2.0 * self.simulation.particle_radius

    @property
    def particle_volume(self) -> float:
        return PARTICLE_VOLUME_FACTOR * self.particle_diameter ** 3

    @property
    def particle_mass(self) -> float:
        return self.fluid.density0 * self.particle_volume

    @property
    def output_directory(self) -> Path:
        return Path(self.output.directory) if self.output.directory else Path("outputs") / self.name

    def block_particle_counts(self) -> list[tuple[int, int, int]]:
        """Particles per axis of each block, sampled as SPlisHSPlasH does (denseMode 0,
        SimulatorBase.cpp): round(extent / 2r) - 1 particles at min + 2r (1 + j), so the lattice
        keeps about 2r from the block's faces (near a wall's rest distance, see scene.py)."""
        d = self.particle_diameter
        return [tuple(max(int(round((hi - lo) / d)) - 1, 0) for lo, hi in zip(b.min, b.max))
                for b in self.fluid.blocks]

    def n_fluid_particles(self) -> int:
        return sum(nx * ny * nz for nx, ny, nz in self.block_particle_counts()) + len(self.fluid.particles)

    def _fluid_box(self) -> tuple[np.ndarray, np.ndarray]:
        pts = [np.array(b.min) for b in self.fluid.blocks] + [np.array(b.max) for b in self.fluid.blocks]
        r = self.simulation.particle_radius
        for p in self.fluid.particles:
            pts += [np.array(p.position) - r, np.array(p.position) + r]
        pts = np.array(pts)
        return pts.min(axis=0), pts.max(axis=0)

    def domain_bounds(self) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
        """simulation.domain, or derived: the box around the fluid and every solid (unbounded
        solids: their surface part nearest the fluid), padded by max(2 h, 10% of its largest
        extent).  Set simulation.domain when the fluid will travel farther than that."""
        d = self.simulation.domain
        if d is not None:
            return d.min, d.max
        flo, fhi = self._fluid_box()
        boxes = [(flo, fhi)] + [s.bounds(flo, fhi) for s in self.solids]
        lo = np.min([b[0] for b in boxes], axis=0)
        hi = np.max([b[1] for b in boxes], axis=0)
        pad = max(2.0 * self.support_radius, 0.1 * float(np.max(hi - lo)))
        return tuple(float(v) for v in lo - pad), tuple(float(v) for v in hi + pad)

    def time_step_estimate(self) -> float:
        """A first dt: CFL (dt = cfl 2r / v) with v the largest speed free fall can reach in the
        domain, v^2 = v0^2 + 2 |g| H (energy; H the domain height along g), clamped to
        [time_step.min, time_step.max].  Moving solids can push faster: adaptivity handles it."""
        ts = self.simulation.time_step
        speeds = [np.linalg.norm(b.velocity) for b in self.fluid.blocks]
        speeds += [np.linalg.norm(p.velocity) for p in self.fluid.particles]
        g = np.asarray(self.simulation.gravity)
        lo, hi = (np.asarray(v) for v in self.domain_bounds())
        g_norm = float(np.linalg.norm(g))
        height = float(np.abs(g / g_norm) @ (hi - lo)) if g_norm > 0 else 0.0
        v = math.sqrt(max(speeds) ** 2 + 2.0 * g_norm * height)
        if v == 0.0:
            return ts.max
        return float(np.clip(ts.cfl * self.particle_diameter / v, ts.min, ts.max))

    def resolved_dict(self) -> dict:
        """The config with defaults filled in, plus derived values: JSON-serialisable, for the
        run manifest."""
        lo, hi = self.domain_bounds()
        out = self.model_dump(mode="json")
        out["source"] = self.source
        out["derived"] = {
            "support_radius": self.support_radius,
            "particle_diameter": self.particle_diameter,
            "particle_volume": self.particle_volume,
            "particle_mass": self.particle_mass,
            "domain": {"min": list(lo), "max": list(hi), "derived": self.simulation.domain is None},
            "block_particle_counts": [list(c) for c in self.block_particle_counts()],
            "n_fluid_particles": self.n_fluid_particles(),
            "time_step_estimate": self.time_step_estimate(),
            "output_directory": str(self.output_directory),
        }
        return out

    # -- checks that need several sections or geometry --------------------------
    @model_validator(mode="after")
    def _semantics(self):
        problems = self._empty_blocks() + self._duplicate_names() + self._outside_domain()
        if not problems:
            problems = self._fluid_inside_solids()
        if problems:
            raise _problems(*problems)
        return self

    def _empty_blocks(self) -> list[tuple[str, str]]:
        d = self.particle_diameter
        out = []
        for i, (b, counts) in enumerate(zip(self.fluid.blocks, self.block_particle_counts())):
            for axis, n in enumerate(counts):
                if n == 0:
                    out.append((f"fluid.blocks[{i}]", f"empty fluid block: its extent {b.max[axis] - b.min[axis]:g} m "
                                f"along {'xyz'[axis]} holds no particle (it needs at least 1.5 particle diameters, "
                                f"{1.5 * d:g} m); enlarge "
                                f"the block or reduce simulation.particle_radius"))
                    break
        return out

    def _duplicate_names(self) -> list[tuple[str, str]]:
        first: dict[str, int] = {}
        out = []
        for i, s in enumerate(self.solids):
            if s.name in first:
                out.append((f"solids[{i}].name", f"duplicate solid name {s.name!r} (also solids[{first[s.name]}]); "
                                                 f"solid names must be unique"))
            first.setdefault(s.name, i)
        return out

    def _outside_domain(self) -> list[tuple[str, str]]:
        d = self.simulation.domain
        if d is None:
            return []
        lo, hi = np.array(d.min), np.array(d.max)
        items = [(f"fluid.blocks[{i}]", b.min, b.max) for i, b in enumerate(self.fluid.blocks)]
        items += [(f"fluid.particles[{i}]", p.position, p.position) for i, p in enumerate(self.fluid.particles)]
        return [(where, "lies (partly) outside simulation.domain; enlarge the domain or move the fluid")
                for where, a, b in items if np.any(np.array(a) < lo) or np.any(np.array(b) > hi)]

    def _fluid_inside_solids(self) -> list[tuple[str, str]]:
        """A block whose sampled lattice points all lie in one solid's material (Phi < 0, see
        in_solid) lies inside it (for a container: outside it).  Sampling a few points per axis
        keeps this cheap."""
        if not self.solids:
            return []
        r, d = self.simulation.particle_radius, self.particle_diameter
        samples = []
        for i, (b, counts) in enumerate(zip(self.fluid.blocks, self.block_particle_counts())):
            axes = [np.linspace(lo + r, lo + r + (n - 1) * d, min(n, INSIDE_CHECK_SAMPLES))
                    for lo, n in zip(b.min, counts)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
            samples.append((f"fluid.blocks[{i}]", "block", grid))
        samples += [(f"fluid.particles[{i}]", "particle", np.array([p.position]))
                    for i, p in enumerate(self.fluid.particles)]
        points = np.concatenate([pts for _, _, pts in samples])
        ends = np.cumsum([len(pts) for _, _, pts in samples])
        out = []
        for j, solid in enumerate(self.solids):
            covered = np.split(solid.in_solid(points), ends[:-1])
            where_solid = "outside container" if solid.container else "inside solid"
            for (where, what, _), inside in zip(samples, covered):
                if np.all(inside):
                    extent = "entirely " if what == "block" else ""
                    out.append((where, f"the fluid {what} lies {extent}{where_solid} {solid.name!r} "
                                       f"(solids[{j}]); move the {what} or the solid"))
        return out


# ----------------------------------------------------------------------------- loading

class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects a key given twice in one mapping (PyYAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, typing.Hashable):
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1}); keep one",
                        key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def _yaml_problem(err: yaml.YAMLError, what: str) -> tuple[str, str]:
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    text = f"{what}: {problem}" + (f" ({context})" if context else "")
    return (f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "", text)


_SEGMENT = re.compile(r"([A-Za-z_][A-Za-z0-9_]*|\d+)((?:\[\d+\])*)")


def _parse_key_path(key: str) -> list[str | int]:
    """'solids[1].radius' or 'solids.1.radius' -> ['solids', 1, 'radius']."""
    out: list[str | int] = []
    for seg in key.split("."):
        m = _SEGMENT.fullmatch(seg)
        if m is None:
            raise ValueError(f"bad key path {key!r}; write it like simulation.end_time or solids[1].radius")
        out.append(int(m.group(1)) if m.group(1).isdigit() else m.group(1))
        out += [int(i) for i in re.findall(r"\[(\d+)\]", m.group(2))]
    return out


def _format_path(parts) -> str:
    text = ""
    for p in parts:
        text += f"[{p}]" if isinstance(p, int) else (f".{p}" if text else p)
    return text


def _apply_override(data: dict, override: str) -> str:
    """Set one ``key.path=value`` (value parsed as YAML) in ``data``; returns the key path."""
    key, sep, raw = override.partition("=")
    if not sep or not key.strip():
        raise ValueError("expected key.path=value, e.g. simulation.end_time=0.5")
    parts = _parse_key_path(key.strip())
    try:
        value = yaml.load(raw, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as e:
        raise ValueError(f"value {raw!r} is not valid YAML: {getattr(e, 'problem', e)}") from None
    node = data
    for depth, part in enumerate(parts):
        here = _format_path(parts[:depth]) or "the scene"
        last = depth == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ValueError(f"{here} is not a list, so [{part}] cannot index it")
            if part >= len(node):
                raise ValueError(f"{here} has {len(node)} entries, so index {part} is out of range")
        elif not isinstance(node, dict):
            raise ValueError(f"{here} is not a mapping, so it has no key {part!r}")
        elif not last and part not in node:
            node[part] = {}
        if last:
            node[part] = value
        else:
            node = node[part]
    return _format_path(parts)


def load_scene(path, overrides: list[str] | None = None) -> Scene:
    """Read, override and validate a YAML scene; raise :class:`ConfigError` on any problem.

    ``overrides``: ``key.path=value`` strings applied to the parsed YAML before validation,
    values parsed as YAML (``simulation.end_time=0.5``, ``boundary.order=1``,
    ``solids[0].radius=0.2``, ``simulation.gravity=[0,0,-9.81]``).  Missing mappings on the
    way are created.  ``name`` defaults to the file's stem.
    """
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(src, [("", f"file not found (cwd: {Path.cwd()}); check the path")]) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(src, [("", f"cannot read the file ({e}); check the path and that it is UTF-8 text")]) \
            from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as e:
        what = "YAML error" if isinstance(e, yaml.constructor.ConstructorError) else "YAML syntax error"
        raise ConfigError(src, [_yaml_problem(e, what)]) from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ConfigError(src, [("", f"expected a mapping with sections simulation, fluid, solids, ... (got {got})")])
    overridden: dict[str, str] = {}
    for item in overrides or []:
        try:
            overridden[_apply_override(data, item)] = item
        except ValueError as e:
            raise ConfigError(src, [(f"override {item!r}", str(e))]) from None
    data.setdefault("name", path.stem)
    try:
        # mesh files are relative to the scene's folder (MeshSolid._resolve_file)
        scene = Scene.model_validate(data, context={"scene_dir": path.absolute().parent})
    except ValidationError as e:
        raise ConfigError(src, _validation_problems(e, overridden)) from None
    scene._source = src
    return scene


# ----------------------------------------------------------------------------- error messages

def _short(value, limit: int = 60) -> str:
    text = repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _unwrap(tp):
    """Strip Annotated / Optional wrappers from a type hint."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def _union_tags(tp) -> dict:
    """Tag -> member model of a discriminated union type ({} for any other type)."""
    members = [m for m in typing.get_args(tp) if isinstance(m, type) and issubclass(m, BaseModel)]
    if typing.get_origin(tp) not in (Union, types.UnionType) or not members:
        return {}
    literal = [{k for k, f in m.model_fields.items() if typing.get_origin(f.annotation) is Literal} for m in members]
    key = next(iter(set.intersection(*literal)), None)     # the discriminator: a Literal in every member
    return {tag: m for m in members if key for tag in typing.get_args(m.model_fields[key].annotation)}


def _walk(loc) -> tuple[str, object]:
    """A pydantic error location -> (key path as a user writes it, type found there).  Union
    tags in the location ('solids', 1, 'sphere', 'radius') are not keys and are dropped."""
    tp, parts = Scene, []
    for elem in loc:
        tp = _unwrap(tp)
        if isinstance(elem, int):
            parts.append(elem)
            args = typing.get_args(tp)
            tp = args[0] if typing.get_origin(tp) in (list, tuple) and args else None
            continue
        member = _union_tags(tp).get(elem)
        if member is not None:
            tp = member
            continue
        parts.append(elem)
        fields = tp.model_fields if isinstance(tp, type) and issubclass(tp, BaseModel) else {}
        tp = fields[elem].annotation if elem in fields else None
    return _format_path(parts), _unwrap(tp)


def _choices(expected: str) -> list[str]:
    quoted = re.findall(r"'([^']*)'", expected)
    return quoted or [c.strip() for c in re.split(r",| or ", expected) if c.strip()]


def _did_you_mean(word, options) -> str:
    close = difflib.get_close_matches(str(word), [str(o) for o in options], n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


_BOUNDS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
           "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}
_EXPECTED = {"float_parsing": "a number", "float_type": "a number", "int_parsing": "a whole number",
             "int_type": "a whole number", "int_from_float": "a whole number", "bool_parsing": "true or false",
             "bool_type": "true or false", "string_type": "a string", "list_type": "a list",
             "tuple_type": "a list", "model_type": "a mapping of keys", "dict_type": "a mapping of keys",
             "model_attributes_type": "a mapping of keys", "finite_number": "a finite number"}


def _describe(err: dict, valid_keys, tags) -> str:
    kind, ctx, got = err["type"], err.get("ctx") or {}, _short(err.get("input"))
    if kind == "missing":
        return "required key is missing; add it"
    if kind == "extra_forbidden":
        key = err["loc"][-1]
        return (f"unknown key; {_did_you_mean(key, valid_keys)}valid keys here: {', '.join(valid_keys)}"
                if valid_keys else "unknown key; remove it")
    if kind in _BOUNDS:
        op, name = _BOUNDS[kind]
        return f"must be {op} {ctx[name]} (got {got})"
    if kind in _EXPECTED:
        return f"expected {_EXPECTED[kind]} (got {got})"
    if kind == "literal_error":
        options = _choices(ctx.get("expected", ""))
        return f"{_did_you_mean(err.get('input'), options)}use one of {', '.join(options)} (got {got})"
    if kind == "union_tag_not_found":
        return f"missing; choose one of {', '.join(tags)}"
    if kind == "union_tag_invalid":
        return f"unknown value {ctx['tag']!r}; {_did_you_mean(ctx['tag'], tags)}use one of {', '.join(tags)}"
    if kind == "too_short":
        return f"needs at least {ctx.get('min_length')} entries (got {got})"
    return f"{err['msg']} (got {got})"


def _validation_problems(exc: ValidationError, overridden: dict[str, str] | None = None) -> list[tuple[str, str]]:
    problems = []
    for err in exc.errors():
        loc = err["loc"]
        if err["type"] == "config":
            base, _ = _walk(loc)
            for rel, msg in err["ctx"]["problems"]:
                problems.append(((f"{base}.{rel}" if base and rel else base or rel), msg))
            continue
        tags = []
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            tags = list(_union_tags(_walk(loc)[1]))
            loc = loc + (err["ctx"]["discriminator"].strip("'"),)
        _, parent_tp = _walk(loc[:-1])
        valid = list(parent_tp.model_fields) if isinstance(parent_tp, type) and issubclass(parent_tp, BaseModel) else []
        problems.append((_walk(loc)[0], _describe(err, valid, tags)))
    def related(path, key):
        return path == key or path.startswith((key + ".", key + "[")) or key.startswith((path + ".", path + "["))

    out = []
    for path, msg in problems:
        items = [repr(item) for key, item in (overridden or {}).items() if related(path, key)]
        out.append((path, f"{msg} (set by override {', '.join(items)})" if items else msg))
    return out


# ----------------------------------------------------------------------------- CLI summary

def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


def _describe_motion(motion) -> str:
    if motion is None or motion.type == "static":
        return "static"
    if motion.type == "translate":
        return f"translate v={_vec(motion.velocity)} m/s"
    if motion.type == "rotate":
        return f"rotate {motion.angular_velocity:g} rad/s about {_vec(motion.axis)} through {_vec(motion.center)}"
    return f"keyframes ({len(motion.keys)} keys, {motion.keys[0].time}..{motion.keys[-1].time} s)"


def _describe_shape(solid) -> str:
    if solid.shape != "mesh":
        return solid.shape
    origin = str(solid.file) if solid.file is not None else f"procedural {solid.procedural.kind}"
    return f"mesh {origin} ({len(solid.load()[1])} triangles)"


def validate(path, overrides: list[str] | None = None) -> str:
    """Load the scene and return a human summary; raises :class:`ConfigError` like load_scene."""
    s = load_scene(path, overrides)
    sim = s.simulation
    lo, hi = s.domain_bounds()
    lines = [
        f"{s.source}: scene {s.name!r} is valid",
        f"  particles: radius {sim.particle_radius:g} m, support radius h {s.support_radius:g} m, "
        f"mass {s.particle_mass:g} kg (rho0 {s.fluid.density0:g} kg/m^3), ~{s.n_fluid_particles()} fluid particles",
        f"  time: end {sim.end_time:g} s, dt {sim.time_step.initial:g} s"
        f"{' adaptive' if sim.time_step.adaptive else ''} (CFL estimate {s.time_step_estimate():g} s), "
        f"{sim.precision} on {sim.arch}",
        f"  domain: {_vec(lo)} .. {_vec(hi)} ({'derived' if sim.domain is None else 'given'})",
    ]
    for i, (b, c) in enumerate(zip(s.fluid.blocks, s.block_particle_counts())):
        lines.append(f"  fluid.blocks[{i}]: {_vec(b.min)} .. {_vec(b.max)}, {c[0]}x{c[1]}x{c[2]} particles")
    if s.fluid.particles:
        lines.append(f"  fluid.particles: {len(s.fluid.particles)} single particles")
    for s_ in s.solids:
        lines.append(f"  solid {s_.name!r}: {_describe_shape(s_)}{' (container)' if s_.container else ''}, "
                     f"{_describe_motion(s_.motion)}")
    b = s.boundary
    lines.append(f"  boundary: {b.method}, order {b.order}, curvature threshold {b.curvature_threshold:g}, "
                 f"sharp solids by {b.sharp_solids}")
    fields = ", ".join(s.output.fields) or "none"
    lines.append(f"  output: {s.output_directory} at {s.output.fps:g} fps, fields {fields}")
    return "\n".join(lines)
