"""Houdini's classic binary geometry (``.bgeo``, optionally gzipped) as Partio writes it for SPlisHSPlasH's particle
files: points (x, y, z, w) and per-point float / int / vector attributes, big-endian. Only points are read (the
one particle-system primitive after them is not needed).

Layout (version 5): b"BgeoV", int32 version, int32 counts: points, primitives, point groups, primitive groups,
point attributes, vertex attributes, primitive attributes, detail attributes; then per point attribute:
uint16 name length, name, uint16 components, int32 type (0 float, 1 int, 5 vector), defaults (4 bytes each); then
per point: 4 float32 (x, y, z, w) and its attributes' components.
"""
import gzip
from pathlib import Path

import numpy as np

_TYPES = {0: ">f4", 1: ">i4", 5: ">f4"}           # float, int, vector (of floats)
_NAMES = {2: "string", 4: "index"}


class BgeoError(ValueError):
    """A file that is not a point-attribute .bgeo this reader handles."""


def read_bgeo(path) -> dict[str, np.ndarray]:
    """``{"position": (N, 3) float64, <attribute>: (N, components) ...}`` from a .bgeo file."""
    path = Path(path)
    data = path.read_bytes()
    if data[:2] == b"\x1f\x8b":
        data = gzip.decompress(data)
    if data[:5] != b"BgeoV":
        raise BgeoError(f"{path}: not a classic binary .bgeo (starts with {data[:5]!r}, expected b'BgeoV')")
    version, n_points, _, n_point_groups, n_prim_groups, n_attributes = np.frombuffer(data, ">i4", 6, 5)
    if version != 5 or n_point_groups or n_prim_groups:
        raise BgeoError(f"{path}: version {version} with {n_point_groups + n_prim_groups} groups; this reader "
                        f"reads version 5 without groups (Partio's)")
    at = 5 + 4 * 9                                  # after the version and the 8 counts
    columns = [("position", ">f4", 4)]
    for _ in range(n_attributes):
        length = int(np.frombuffer(data, ">u2", 1, at)[0])
        name = data[at + 2:at + 2 + length].decode()
        at += 2 + length
        size, kind = int(np.frombuffer(data, ">u2", 1, at)[0]), int(np.frombuffer(data, ">i4", 1, at + 2)[0])
        if kind not in _TYPES:
            raise BgeoError(f"{path}: point attribute {name!r} is of type {_NAMES.get(kind, kind)}; this reader "
                            f"reads float, int and vector attributes")
        columns.append((name, _TYPES[kind], size))
        at += 6 + 4 * size                          # its default values
    record = np.dtype([(name, kind, (size,)) for name, kind, size in columns])
    if len(data) < at + record.itemsize * n_points:
        raise BgeoError(f"{path}: holds {n_points} points in its header but ends before their data")
    points = np.frombuffer(data, record, n_points, at)
    out = {name: points[name].astype(np.float64 if kind == ">f4" else np.int64) for name, kind, _ in columns}
    out["position"] = out["position"][:, :3]        # w (homogeneous) dropped
    return out
