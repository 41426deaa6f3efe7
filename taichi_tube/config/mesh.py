"""The ``shape: mesh`` solid: a mesh file or a procedural shape, placed, loaded and checked when
the scene validates (taichi_tube.io.meshes does the reading and checking)."""
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

import numpy as np
from pydantic import Field, PrivateAttr, ValidationInfo, field_validator, model_validator

from taichi_tube.config.base import (ZERO3, ConfigModel, Extents, Scale, SegmentPair, Segments, Vec3,
                                     cross_field_error)
from taichi_tube.config.deformation import is_sequence
from taichi_tube.config.solids import SolidConfigBase, TorusRadiiConfig
from taichi_tube.geometry.transforms import transform_vertices


class _ProceduralBase(ConfigModel):
    """A ``taichi_tube.io.meshes.procedural_mesh`` shape, centred at the origin, axis along z;
    the mesh solid's scale / rotation_deg / translation place it."""

    def build(self):
        from taichi_tube.io.meshes import procedural_mesh
        return procedural_mesh(self.kind, **self.model_dump(exclude={"kind"}))


class IcosphereMeshConfig(_ProceduralBase):
    kind: Literal["icosphere"]
    radius: float = Field(gt=0)
    subdivisions: int = Field(3, ge=0, le=7)          # 20 * 4^s faces


class UVSphereMeshConfig(_ProceduralBase):
    kind: Literal["uv_sphere"]
    radius: float = Field(gt=0)
    count: SegmentPair = (32, 32)                     # latitude, longitude segments


class CapsuleMeshConfig(_ProceduralBase):
    kind: Literal["capsule"]
    radius: float = Field(gt=0)
    height: float = Field(gt=0)                       # between the hemisphere centres
    count: SegmentPair = (32, 32)


class CylinderMeshConfig(_ProceduralBase):
    kind: Literal["cylinder"]
    radius: float = Field(gt=0)
    height: float = Field(gt=0)
    sections: Segments = 32


class TorusMeshConfig(_ProceduralBase, TorusRadiiConfig):
    kind: Literal["torus"]
    sections: SegmentPair = (32, 32)                  # around the axis, around the tube


class BoxMeshConfig(_ProceduralBase):
    kind: Literal["box"]
    extents: Extents                                  # full side lengths
    subdivisions: int = Field(0, ge=0, le=6)          # 12 * 4^s faces (to deform it)


ProceduralMeshConfig = Annotated[Union[IcosphereMeshConfig, UVSphereMeshConfig, CapsuleMeshConfig, CylinderMeshConfig,
                                       TorusMeshConfig, BoxMeshConfig], Field(discriminator="kind")]


class MeshGridConfig(ConfigModel):
    """The narrow-band grid a mesh's distance / curvature (and, for boundary_values: grid, the
    Tube Map values) are sampled on; it covers |Phi| < h (1 + 1/factor) + margin.  None: the defaults of
    solids/mesh_set.py (spacing 0.5 h; margin one spacing for boundary_values: grid, else 0), which owns them."""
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


class MeshSolidConfig(SolidConfigBase):
    """A triangle mesh: ``file`` (OBJ/STL/PLY; relative to the scene file's folder),
    ``procedural``, or the frames of ``deformation: {sequence: ...}``, placed by
    x -> R(rotation_deg) (scale * x) + translation.  It must be closed, manifold and outward-wound
    (``repair: true`` lets taichi_tube.io.meshes fix what it can); it is loaded and checked when the
    scene validates.  No analytic shape: use :meth:`load` for (vertices, faces).  A ``deformation``
    (config/deformation.py) that is static is baked into that mesh; one that changes in time
    (:attr:`deforms`) gives vertices and velocities at time t through :meth:`deformation_model`."""
    shape: Literal["mesh"]
    file: Optional[Path] = None
    procedural: Optional[ProceduralMeshConfig] = None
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
    _deformation: _Loaded = PrivateAttr(default_factory=_Loaded)

    @field_validator("file")
    @classmethod
    def _resolve_file(cls, v: Optional[Path], info: ValidationInfo):
        """Relative to the scene file's folder (load_scene passes it as context['scene_dir'];
        without it, to the working directory)."""
        if v is None:
            return v
        base = (info.context or {}).get("scene_dir")
        path = (Path(base) / v.expanduser() if base is not None else v.expanduser()).resolve()
        if path.is_dir():
            raise cross_field_error(("", f"{path} is a folder, not a mesh file; give the path of the mesh file itself"))
        if not path.is_file():
            raise cross_field_error(("", f"mesh file not found: {path} (relative paths are resolved against the "
                                         f"scene file's folder); check the path"))
        return path

    @model_validator(mode="after")
    def _load_mesh(self):
        from taichi_tube.io.meshes import MeshError
        from taichi_tube.solids.deformation import DeformationError
        sources = [k for k in ("file", "procedural") if getattr(self, k) is not None]
        sources += ["deformation.sequence"] if is_sequence(self.deformation) else []
        if len(sources) != 1:
            raise cross_field_error((sources[-1] if sources else "file",
                                     "give exactly one of file: path/to/mesh.obj, procedural: {kind: icosphere, "
                                     "radius: 0.5} and deformation: {sequence: {files: ..., fps: ...}}"
                                     + (f" ({' and '.join(sources)} are set)" if sources else "")))
        try:
            self.load()
        except MeshError as e:
            raise cross_field_error(("deformation.sequence.files" if sources[0] == "deformation.sequence"
                                     else sources[0], str(e)))
        except DeformationError as e:
            raise cross_field_error(*e.problems)
        return self

    def load(self) -> tuple[np.ndarray, np.ndarray]:
        """The placed mesh: (vertices float64 (V, 3), faces int32 (F, 3)), read-only arrays,
        loaded once per validated config (a model_copy(update=...) keeps it: validate anew).  A static
        deformation is baked in; a deforming mesh gives its rest shape (a sequence: its first frame)."""
        if self._mesh.value is None:
            from taichi_tube.io import meshes
            from taichi_tube.solids import mesh_sequence
            from taichi_tube.solids.deformation import ProceduralDeformation
            model = None
            if self.file is not None:
                vertices, faces = meshes.load_mesh(self.file, self.scale, self.rotation_deg, self.translation,
                                                   repair=self.repair)
            elif self.procedural is not None:
                local, faces = self.procedural.build()
                vertices = transform_vertices(local, self.scale, self.rotation_deg, self.translation)
            else:
                sequence = self.deformation.sequence
                frames, faces = mesh_sequence.load_frames(mesh_sequence.frame_files(sequence.files), self.scale,
                                                          self.rotation_deg, self.translation, repair=self.repair)
                model = mesh_sequence.MeshSequence(frames, sequence.fps, sequence.loop)
                vertices = frames[0].copy()
            if self.deformation is not None and model is None:
                model = ProceduralDeformation(self.deformation, vertices, faces)
                if model.static:
                    vertices = model.at(0.0)[0]
                    meshes.check_mesh(vertices, faces, source="the statically deformed mesh")
                    model = None
            vertices.setflags(write=False)
            faces.setflags(write=False)
            self._mesh.value = (vertices, faces)
            self._deformation.value = model
        return self._mesh.value

    def deformation_model(self):
        """What gives the deforming mesh's body-frame (vertices, velocities) at time t (``at(t)``) and the
        box it occupies over a run (``box(end_time)``): solids/deformation.py ProceduralDeformation or
        solids/mesh_sequence.py MeshSequence; None unless :attr:`deforms`."""
        self.load()
        return self._deformation.value

    def deformation_box(self, end_time: float) -> tuple[np.ndarray, np.ndarray]:
        """The body-frame box a deforming mesh occupies over [0, end_time]."""
        return self.deformation_model().box(end_time)

    def build_shape(self, support_radius: float | None = None):
        raise TypeError(f"solid {self.name!r} is a mesh and has no analytic shape; use its load() for "
                        f"(vertices, faces)")

    def bounds(self, near_lo, near_hi):
        vertices, _ = self.load()
        return vertices.min(axis=0), vertices.max(axis=0)

    def in_solid(self, points):
        """In the mesh as it stands at t = 0."""
        from taichi_tube.io.meshes import contains
        vertices, faces = self.load()
        if self.deforms:
            vertices = self.deformation_model().at(0.0)[0]
        return contains(vertices, faces, points) != self.container
