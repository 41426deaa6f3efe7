"""The scene: its sections (simulation, fluid, solids, boundary, output), the derived values a
run needs (support radius, particle mass, domain, particle counts, a first time step) and the
checks that need several sections or the solids' geometry."""
import math
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

import numpy as np
from pydantic import Field, PrivateAttr, model_validator

from taichi_tube.config.base import ZERO3, ConfigModel, Name, Vec3, cross_field_error
from taichi_tube.config.mesh import MeshSolidConfig
from taichi_tube.config.soft import SoftSolidConfig
from taichi_tube.config.surface import SurfaceConfig
from taichi_tube.config.solids import (BoxSolidConfig, CapsuleSolidConfig, CylinderSolidConfig, PlaneSolidConfig,
                                       SphereSolidConfig, TorusSolidConfig)

# Particle volume V = factor (2r)^3, m = rho0 V. 1.0 as in SPlisHSPlasH 2.19 (2.16 used 0.8, "to
# prevent pressure at the beginning"): on the initial lattice (spacing 2r, h = 4r) the cubic-spline
# sum is sum_j (2r)^3 W_ij = 0.9997, so the fluid starts at rest density, consistent with the
# implicit boundary, whose rho_B counts the solid as fluid at rho0. With 0.8 the interior starts at
# 0.8 rho0 while particles at a wall see the full wall contribution (1.12 rho0 at a face, 1.8 rho0
# in a corner, measured) and a column at rest does not stay at rest.
PARTICLE_VOLUME_FACTOR = 1.0
SUPPORT_RADIUS_FACTOR = 4.0              # docs/conventions.md: h = 4 r (cubic spline support radius)
INSIDE_CHECK_SAMPLES = 5                 # lattice points per axis tested against a solid's SDF


def _vec(v) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in v) + "]"


class TimeStepConfig(ConfigModel):
    initial: float = Field(1e-3, gt=0)
    min: float = Field(1e-5, gt=0)
    max: float = Field(5e-3, gt=0)
    cfl: float = Field(0.4, gt=0, le=1)        # dt <= cfl * particle_diameter / max speed
    # dt <= cfl_wall * particle_diameter / the fastest motion along a wall's normal, relative to it (a particle within
    # reach of it, either way): the pressure solve predicts rho_B linearly (sph/dfsph.py), and the wall's density ramp
    # is curved: a particle moving s along its normal ends up 0.2 (s / r)^2 more compressed than predicted
    # (Tube Maps, wall_offset 0.8). 0.12 keeps the stress scenes' impacts <= 5 % (docs/conventions.md)
    cfl_wall: float = Field(0.12, gt=0, le=1)
    adaptive: bool = True

    @model_validator(mode="after")
    def _ordered(self):
        if not self.min <= self.initial <= self.max:
            raise cross_field_error(("initial", f"need min <= initial <= max (got {self.min} <= {self.initial} "
                                                f"<= {self.max}); change one of the three"))
        return self


class SolverConfig(ConfigModel):
    method: Literal["dfsph"] = "dfsph"
    max_iterations: int = Field(100, ge=1)     # density (constant-density) solver
    max_error: float = Field(0.05, gt=0)       # percent of rho0, average density error
    max_iterations_v: int = Field(100, ge=1)   # divergence solver
    max_error_v: float = Field(0.1, gt=0)      # percent of rho0 per second, divergence error
    divergence_solver: bool = True
    warm_start: bool = True


class ViscosityConfig(ConfigModel):
    method: Literal["xsph", "none"] = "xsph"
    # v_i += c sum_j V_j (v_j - v_i) W_ij with sum_j V_j W_ij ~ 1: c = 1 sets v_i to its neighbours' mean,
    # c > 1 overshoots it (the velocity differences grow each step)
    coefficient: float = Field(0.01, ge=0, le=1)


class _Corners(ConfigModel):
    """An axis-aligned box given by its min and max corners."""
    min: Vec3
    max: Vec3

    @model_validator(mode="after")
    def _ordered(self):
        bad = [f"{'xyz'[i]}: {lo} >= {hi}" for i, (lo, hi) in enumerate(zip(self.min, self.max)) if lo >= hi]
        if bad:
            raise cross_field_error(("max", f"must be > min in every axis ({', '.join(bad)}); fix the corners"))
        return self


class DomainConfig(_Corners):
    pass


class SimulationConfig(ConfigModel):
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
    # With relax_steps 0, a fluid that starts compressed settles before t = 0 (Simulation._settle_if_compressed);
    # False: never, the fluid starts as sampled (SPlisHSPlasH's way; `taichi-tube import` writes it).
    auto_settle: bool = True


class FluidBlockConfig(_Corners):
    velocity: Vec3 = ZERO3


class FluidParticleConfig(ConfigModel):
    position: Vec3
    velocity: Vec3 = ZERO3


class FluidConfig(ConfigModel):
    # kg/m^3 (air 1.2, water 1000, osmium 22590): outside the range the f32 sums m W and the pressure
    # solve's squares under- or overflow
    density0: float = Field(1000.0, ge=0.01, le=1e5)
    blocks: list[FluidBlockConfig] = []
    particles: list[FluidParticleConfig] = []   # single particles (e.g. the rolling-particle scene)

    @model_validator(mode="after")
    def _some_fluid(self):
        if not self.blocks and not self.particles:
            raise cross_field_error(("blocks", "no fluid: add at least one block {min: [x, y, z], max: [x, y, z]} "
                                               "(or single particles)"))
        return self


SolidConfig = Annotated[Union[PlaneSolidConfig, SphereSolidConfig, CylinderSolidConfig, TorusSolidConfig,
                              CapsuleSolidConfig, BoxSolidConfig, MeshSolidConfig, SoftSolidConfig],
                        Field(discriminator="shape")]


class BoundaryConfig(ConfigModel):
    method: Literal["tube_maps", "planar", "density_maps", "volume_maps", "akinci"] = "tube_maps"   # boundary/factory.py METHODS (a test checks)
    order: Literal[0, 1, 2] = 2                       # tube_maps only (planar is order 0)
    # density_maps and volume_maps (boundary/density_maps.py, volume_maps.py): Gauss-Legendre nodes per axis of
    # the n^3 quadrature at each map node (None: 50 for density maps, the paper's 50^3, where SPlisHSPlasH's order-50
    # rule has 26; 16 for volume maps, SPlisHSPlasH's order-30 rule), and the map's node spacing [m] (None: 0.5 h)
    quadrature_nodes: Optional[int] = Field(None, ge=1)
    map_spacing: Optional[float] = Field(None, gt=0)
    # density_maps only: its interpolation, cubic Hermite from node values + gradients, or SPlisHSPlasH's
    # 32-node cubic element from values alone (geometry/cubic_lagrange.py)
    map_interpolation: Literal["hermite", "cubic_lagrange"] = "hermite"
    volume_scale: float = Field(1.0, gt=0)            # volume_maps only: V_B = scale * integral (SPlisHSPlasH 2.19: 1)
    # akinci only (boundary/akinci.py): the boundary particles' minimum distance [x particle radius] (SPlisHSPlasH's
    # Poisson-disk sampling: 1), and the area ratio of a deforming mesh's triangle since sampling that re-samples it
    sample_spacing: float = Field(1.0, gt=0)
    stretch_ratio: float = Field(2.0, gt=1)
    curvature_threshold: float = Field(1.0, gt=0)     # drop orders > 0 where |kappa|_max h exceeds it
    factor: float = Field(5.0, gt=0)                  # gamma(s) = 1 - factor s / h (docs/conventions.md)
    # Where gamma's ramp (width h/factor) sits, shifted into the solid by wall_offset * h/factor
    # (boundary/tube.py: shrunk_surface): 0 all in the fluid beyond the surface (SPlisHSPlasH 2.19: the solid
    # acts about 0.8 r larger, buoyancy +13 % at r = 7.5 mm, +44 % at R = 5 r); 0.8: buoyancy within 2 % at
    # R = 13 r and 1 % at R = 5 r, first layer about 0.7 r from a wall (tools/buoyancy.py,
    # tests/test_boundary_physics.py); 1: all inside the solid, too soft a wall (particles pushed out).
    wall_offset: float = Field(0.8, ge=0, le=2)

    @model_validator(mode="after")
    def _keys_of_method(self):
        # a default value passes (a resolved config lists every key: it must load back)
        wrong = [(key, methods) for key, methods in METHOD_KEYS.items()
                 if self.method not in methods and getattr(self, key) != type(self).model_fields[key].default]
        if wrong:
            raise cross_field_error(*[(key, f"is {' and '.join(f'a {m} setting' for m in methods)}; method "
                                            f"{self.method!r} has none"
                                            f"{' (planar is Tube Maps at order 0)' if key == 'order' else ''}: "
                                            f"remove boundary.{key} or set boundary.method: {' or '.join(methods)}")
                                      for key, methods in wrong])
        return self


METHOD_KEYS = {"order": ("tube_maps",), "quadrature_nodes": ("density_maps", "volume_maps"),
                "map_spacing": ("density_maps", "volume_maps"), "volume_scale": ("volume_maps",),
                "sample_spacing": ("akinci",), "stretch_ratio": ("akinci",),
                "map_interpolation": ("density_maps",)}


# pressure: wall-corrected (sph/wall_pressure.py), solver_pressure: the solver's own (runner.py EXPORT_NAMES)
OutputField = Literal["velocity", "density", "pressure", "solver_pressure", "rho_b", "grad_rho_b"]


class OutputConfig(ConfigModel):
    directory: Optional[str] = None           # None: outputs/<name>; relative paths are from the cwd
    fps: float = Field(25.0, gt=0)
    fields: list[OutputField] = ["velocity", "density", "pressure", "rho_b"]
    write_solids: bool = True
    tets: bool = False                        # soft solids' tet meshes too (series tets_<name>, displacement, velocity)
    # frames between checkpoints (checkpoint_NNNNN.npz after frame NNNNN, taichi_tube/checkpoint.py: the whole
    # state, for `taichi-tube resume`); None: none. The newest checkpoint_keep are kept.
    checkpoint_every: Optional[int] = Field(None, ge=1)
    checkpoint_keep: int = Field(1, ge=1)
    surface: Optional[SurfaceConfig] = None   # fluid surface meshes (config/surface.py); None: none
    report: bool = True                       # report.png beside the manifest (post/report.py)

    @model_validator(mode="after")
    def _unique(self):
        dup = sorted({f for f in self.fields if self.fields.count(f) > 1})
        if dup:
            raise cross_field_error(("fields", f"lists {', '.join(dup)} more than once; keep one of each"))
        return self


class Scene(ConfigModel):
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
        solids: their surface part nearest the fluid; deforming meshes: the box they occupy until
        end_time), padded by max(2 h, 10% of its largest extent).  Set simulation.domain when the fluid
        will travel farther than that."""
        d = self.simulation.domain
        if d is not None:
            return d.min, d.max
        flo, fhi = self._fluid_box()
        boxes = [(flo, fhi)] + [s.bounds(flo, fhi) for s in self.solids]
        boxes += [s.deformation_box(self.simulation.end_time) for s in self.solids if s.deforms]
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

    def warnings(self) -> list[str]:
        """What is valid but outside the measured range: dynamic bodies whose density ratio to the
        fluid the coupling is not known to be stable at (config/dynamic.py)."""
        from taichi_tube.config.dynamic import coupling_warning
        found = [coupling_warning(s.name, s.body_density() / self.fluid.density0, s.dynamic.added_mass_coefficient)
                 for s in self.solids if s.dynamic is not None]
        return [w for w in found if w is not None]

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
        problems = self._empty_blocks() + self._coinciding_fluid() + self._duplicate_names() + self._outside_domain()
        if not problems:
            problems = self._fluid_inside_solids()
        if problems:
            raise cross_field_error(*problems)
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

    def _coinciding_fluid(self) -> list[tuple[str, str]]:
        """Blocks whose boxes share volume: each fills the shared part with its own lattice, so the
        fluid starts there at up to twice its rest density (blocks that touch at a face are fine); single
        particles at one position."""
        out = []
        blocks = self.fluid.blocks
        for i, b in enumerate(blocks):
            for j in range(i):
                a = blocks[j]
                depth = np.minimum(b.max, a.max) - np.maximum(b.min, a.min)
                if np.all(depth > 0):
                    out.append((f"fluid.blocks[{i}]", f"overlaps fluid.blocks[{j}] (by {_vec(depth)} m): both fill the "
                                                      f"shared part, doubling the particles there; make the blocks "
                                                      f"touch (one's max at the other's min) instead of overlap"))
        positions = np.array([p.position for p in self.fluid.particles]).reshape(-1, 3)
        _, first, counts = np.unique(positions, axis=0, return_index=True, return_counts=True)
        for i in sorted(first[counts > 1]):
            twins = np.flatnonzero(np.all(positions == positions[i], axis=1))[1:]
            out.append((f"fluid.particles[{twins[0]}]", f"lies at the same position as fluid.particles[{i}] "
                                                        f"{_vec(positions[i])}; remove one of them"))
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
