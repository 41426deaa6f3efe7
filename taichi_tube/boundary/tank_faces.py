"""How Tube Maps represents solids: *pieces*, each a smooth surface the closed form applies to.

Most solids are one piece, their own surface. A box *container* (the dam-break tank) is its six
faces as half-spaces (in the order -x, +x, -y, +y, -z, +z, in the box's body frame): each face
is exact, so near a concave edge both walls contribute, where the box SDF would only see the
nearest one (the closed form assumes a smooth surface, paper §6). The sum over-counts what lies
behind an edge; Tube Maps subtracts that per pair of faces meeting at an edge
(boundary/edge_correction.py). A box obstacle keeps its SDF; points whose closest point is on an
edge or corner are flagged sharp and use the planar order.
"""
from dataclasses import dataclass, field

import numpy as np

from taichi_tube.geometry import shapes

OWN_SURFACE = -2          # piece kind: query the solid's own surface (analytic or mesh)


@dataclass
class Pieces:
    """Per piece: solid index, kind (OWN_SURFACE or an analytic kind in the solid's body frame)
    and packed params; pairs of piece indices meeting at a concave edge."""
    solid: list = field(default_factory=list)
    kind: list = field(default_factory=list)
    params: list = field(default_factory=list)
    concave_edges: list = field(default_factory=list)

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


def pieces_of(solids) -> Pieces:
    """Tube Maps' pieces for a SolidSet (its analytic shapes are in :attr:`SolidSet.shapes`)."""
    out = Pieces()
    for o, shape in enumerate(solids.shapes):
        if isinstance(shape, shapes.Box) and shape.container:
            first = len(out)
            for face in box_tank_faces(shape):
                out.solid.append(o)
                out.kind.append(face.kind)
                out.params.append(face.pack())
            out.concave_edges += [(first + i, first + j) for i in range(6) for j in range(i + 1, 6)
                                  if i // 2 != j // 2]
        else:
            out.solid.append(o)
            out.kind.append(OWN_SURFACE)
            out.params.append(np.zeros(shapes.PARAM_SIZE))
    return out
