"""How Tube Maps represents solids: *pieces*, each a smooth surface the closed form applies to.

Most solids are one piece, their own surface. A box *container* (the dam-break tank) is its six
faces as half-spaces (in the order -x, +x, -y, +y, -z, +z, in the box's body frame): each face
is exact, so near a concave edge both walls contribute, where the box SDF would only see the
nearest one (the closed form assumes a smooth surface, paper §6). The sum over-counts what lies
behind an edge or a corner; Tube Maps subtracts that for every pair (and adds back for every
triple) of pieces a particle sees, whichever solids they belong to (boundary/junction_correction.py).
A box obstacle keeps its SDF; points whose closest point is on an edge or corner are flagged sharp
and use the planar order.

A *mesh* container that is a convex polyhedron whose patches meet at right angles (a box-mesh
tank: geometry/mesh_features.py finds its patches) is represented like the analytic box tank. The
corner term is tabulated for perpendicular faces only, so polyhedral tanks with other angles
(a hexagonal tank) keep their mesh SDF with the planar order at the sharp edges.
"""
from dataclasses import dataclass, field

import numpy as np

from taichi_tube.geometry import shapes
from taichi_tube.geometry.mesh_features import convex_polyhedron_planes

OWN_SURFACE = -2          # piece kind: query the solid's own surface (analytic or mesh)
RIGHT_ANGLE_TOL_DEG = 0.5  # a mesh tank's patches must meet at 90 degrees within this for the corner table


@dataclass
class Pieces:
    """Per piece: solid index, kind (OWN_SURFACE or an analytic kind in the solid's body frame)
    and packed params."""
    solid: list = field(default_factory=list)
    kind: list = field(default_factory=list)
    params: list = field(default_factory=list)

    def __len__(self):
        return len(self.solid)


def box_tank_faces(box: shapes.Box) -> list:
    """The six faces of a box container as planes with the fluid inside."""
    faces = []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            outward = sign * box.rotation[:, axis]
            point = box.center + box.half_extents[axis] * outward
            faces.append(shapes.Plane(point, -outward))
    return faces


def right_angled_tank_faces(vertices, faces):
    """The planes (fluid inside) of a mesh that is a convex polyhedron whose patches meet at right
    angles, else None."""
    polyhedron = convex_polyhedron_planes(vertices, faces)
    if polyhedron is None or np.any(np.abs(np.abs(polyhedron.pair_angle) - 90.0) > RIGHT_ANGLE_TOL_DEG):
        return None
    return [shapes.Plane(p, -n) for p, n in zip(polyhedron.points, polyhedron.normals)]


def _tank_of(config, shape):
    """The faces when Tube Maps represents this solid by its faces, else None."""
    if isinstance(shape, shapes.Box) and shape.container:
        return box_tank_faces(shape)
    if config.shape == "mesh" and config.container and not config.deforms:     # a deforming tank keeps its SDF
        return right_angled_tank_faces(*config.load())
    return None


def pieces_of(solids) -> Pieces:
    """Tube Maps' pieces for a SolidSet (its analytic shapes are in :attr:`SolidSet.shapes`)."""
    out = Pieces()
    for o, (config, shape) in enumerate(zip(solids.configs, solids.shapes)):
        faces = _tank_of(config, shape)
        if faces is not None:
            for face in faces:
                out.solid.append(o)
                out.kind.append(face.kind)
                out.params.append(face.pack())
        else:
            out.solid.append(o)
            out.kind.append(OWN_SURFACE)
            out.params.append(np.zeros(shapes.PARAM_SIZE))
    return out
