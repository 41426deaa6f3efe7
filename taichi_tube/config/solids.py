"""The analytic solids of ``solids:`` (a union on ``shape``), their shared base and their bounds.
Each builds its ``taichi_tube.geometry.shapes`` shape in the configured pose; the mesh solid,
which shares the base, is in mesh.py."""
from typing import ClassVar, Literal, Optional

import numpy as np
from pydantic import Field, model_validator

from taichi_tube.config.base import ConfigModel, Direction, Extents, Name, Vec3, cross_field_error
from taichi_tube.config.deformation import DeformationConfig, is_static
from taichi_tube.config.dynamic import DynamicConfig
from taichi_tube.config.motion import MotionConfig
from taichi_tube.geometry.transforms import rotation_matrix_xyz_deg


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v)


class SolidConfigBase(ConfigModel):
    name: Name
    container: bool = False                   # True: the fluid is inside the shape
    motion: Optional[MotionConfig] = None     # None: static
    dynamic: Optional[DynamicConfig] = None   # a rigid body moved by gravity, the fluid and contacts
    deformation: Optional[DeformationConfig] = None   # mesh solids: shape change in the body frame
    bounded: ClassVar[bool] = True            # False for half-spaces and infinite cylinders

    @model_validator(mode="after")
    def _dynamic_needs_a_body(self):
        if self.dynamic is None:
            return self
        if not self.bounded:
            raise cross_field_error(("dynamic", f"a {self.shape} is unbounded and has no finite mass; only bounded "
                                                f"solids (sphere, box, capsule, torus, mesh) can be dynamic"))
        if self.container:
            raise cross_field_error(("dynamic", "a container (the fluid inside it) cannot be a dynamic body; "
                                                "remove dynamic or set container: false"))
        if self.motion is not None and self.motion.type != "static":
            raise cross_field_error(("dynamic", f"the solid also has a prescribed motion ({self.motion.type}); "
                                                f"give one of motion and dynamic"))
        return self

    @model_validator(mode="after")
    def _deformation_needs_a_mesh(self):
        if self.deformation is None:
            return self
        if self.shape != "mesh":
            raise cross_field_error(("deformation", f"only mesh solids deform; make the {self.shape} a procedural "
                                                    f"mesh (shape: mesh, procedural: {{kind: ...}}) to deform it"))
        if self.dynamic is not None:
            raise cross_field_error(("deformation", "a dynamic body is rigid (its mass properties are those of its "
                                                    "mesh); give one of deformation and dynamic"))
        return self

    @property
    def deforms(self) -> bool:
        """The shape changes in time (a mesh with a deformation that is not static)."""
        return self.deformation is not None and not is_static(self.deformation)

    def mass_properties(self):
        """Volume, centre of mass and inertia per unit density in the configured pose
        (solids/mass_properties.py)."""
        from taichi_tube.solids import mass_properties
        return mass_properties.of_config(self)

    def body_density(self) -> float:
        """The dynamic body's density [kg/m^3] (given, or its mass over its volume)."""
        d = self.dynamic
        return d.density if d.density is not None else d.mass / self.mass_properties().volume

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


class PlaneSolidConfig(SolidConfigBase):
    shape: Literal["plane"]
    bounded: ClassVar[bool] = False
    point: Vec3
    normal: Direction                         # points from the solid into the fluid

    def _make(self, shapes, support_radius):
        return shapes.Plane(point=self.point, normal=self.normal, container=self.container)

    def bounds(self, near_lo, near_hi):
        n, c = _unit(self.normal), _corners(near_lo, near_hi)
        proj = c - ((c - np.asarray(self.point)) @ n)[:, None] * n   # corners projected onto the plane
        return proj.min(axis=0), proj.max(axis=0)


class SphereSolidConfig(SolidConfigBase):
    shape: Literal["sphere"]
    center: Vec3
    radius: float = Field(gt=0)

    def _make(self, shapes, support_radius):
        return shapes.Sphere(center=self.center, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        c = np.asarray(self.center)
        return c - self.radius, c + self.radius


class CylinderSolidConfig(SolidConfigBase):
    """Infinite cylinder about the line through ``center`` along ``axis``."""
    shape: Literal["cylinder"]
    bounded: ClassVar[bool] = False
    center: Vec3
    axis: Direction
    radius: float = Field(gt=0)

    def _make(self, shapes, support_radius):
        return shapes.Cylinder(center=self.center, axis=self.axis, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        a, p, c = _unit(self.axis), np.asarray(self.center), _corners(near_lo, near_hi)
        on_axis = p + ((c - p) @ a)[:, None] * a
        return on_axis.min(axis=0) - self.radius, on_axis.max(axis=0) + self.radius


class TorusRadiiConfig(ConfigModel):
    major_radius: float = Field(gt=0)
    minor_radius: float = Field(gt=0)

    @model_validator(mode="after")
    def _not_self_intersecting(self):
        if self.minor_radius >= self.major_radius:
            raise cross_field_error(("minor_radius", f"must be < major_radius ({self.minor_radius} >= "
                                                     f"{self.major_radius}); a torus cannot self-intersect"))
        return self


class TorusSolidConfig(SolidConfigBase, TorusRadiiConfig):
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


class CapsuleSolidConfig(SolidConfigBase):
    shape: Literal["capsule"]
    a: Vec3
    b: Vec3
    radius: float = Field(gt=0)

    @model_validator(mode="after")
    def _has_axis(self):
        if self.a == self.b:
            raise cross_field_error(("b", "must differ from a (zero-length capsule); use shape: sphere instead"))
        return self

    def _make(self, shapes, support_radius):
        return shapes.Capsule(a=self.a, b=self.b, radius=self.radius, container=self.container)

    def bounds(self, near_lo, near_hi):
        ends = np.array([self.a, self.b])
        return ends.min(axis=0) - self.radius, ends.max(axis=0) + self.radius


class BoxSolidConfig(SolidConfigBase):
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
