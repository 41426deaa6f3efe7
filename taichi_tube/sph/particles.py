"""Fluid particle state: one Taichi field per quantity (SoA), a capacity and an active count.

(A vector field keeps the 3 components of one particle side by side.)

Only the first ``n[None]`` entries of every per-particle field are meaningful; kernels loop
``for i in range(particles.n[None])``. ``n`` is a 0-d ``ti.i32`` field rather than a Python
int so that kernels read the current count at run time (emitters can grow it without a
recompile, and a Python attribute read inside a kernel would be frozen at compile time);
:attr:`FluidParticles.num_active` reads it on the host.

Mass is one number for all particles: m = rho0 * V with V = volume_factor * (2 r)^3. The
default 1.0 is SPlisHSPlasH 2.19's choice (older versions used 0.8); on the initial lattice it puts
the fluid at rest density (see config.PARTICLE_VOLUME_FACTOR, the scenes' single source).
"""
import numpy as np
import taichi as ti

from taichi_tube import runtime

#: Per-particle fields every FluidParticles owns, in export order.
CORE_FIELDS = ("x", "v", "rho", "pressure", "rho_b", "grad_rho_b")


@ti.data_oriented
class FluidParticles:
    """SoA particle storage of capacity ``n_max``.

    Fields (each of shape ``(n_max,)``, float type of the Taichi session):
      x, v        positions [m] and velocities [m/s] (3-vectors)
      rho         density [kg/m^3]
      pressure    pressure [Pa]
      rho_b       boundary density, dimensionless (multiplied by rho0 where it enters rho)
      grad_rho_b  gradient of rho_b [1/m] (3-vector)
    Scalars (Python floats, compile-time constants in kernels):
      particle_radius r, rho0, volume = volume_factor * (2 r)^3, mass = rho0 * volume.

    Solvers keep extra per-particle fields (e.g. DFSPH warm-start values) in fields of
    their own and :meth:`register` them, so :meth:`reorder` permutes them too.
    """

    def __init__(self, n_max: int, particle_radius: float, rho0: float = 1000.0,
                 volume_factor: float = 1.0):
        if int(n_max) != n_max or n_max < 1:
            raise ValueError(f"n_max: must be a positive integer, got {n_max!r}")
        if not particle_radius > 0.0:
            raise ValueError(f"particle_radius: must be > 0, got {particle_radius!r}")
        if not rho0 > 0.0:
            raise ValueError(f"rho0: must be > 0, got {rho0!r}")
        if not volume_factor > 0.0:
            raise ValueError(f"volume_factor: must be > 0 (SPlisHSPlasH 2.19 uses 1.0), got {volume_factor!r}")
        self.n_max = int(n_max)
        self.particle_radius = float(particle_radius)
        self.rho0 = float(rho0)
        self.volume = float(volume_factor) * (2.0 * self.particle_radius) ** 3
        self.mass = self.rho0 * self.volume

        real = runtime.real()
        self.n = ti.field(ti.i32, shape=())
        self.x = ti.Vector.field(3, real, shape=self.n_max)
        self.v = ti.Vector.field(3, real, shape=self.n_max)
        self.rho = ti.field(real, shape=self.n_max)
        self.pressure = ti.field(real, shape=self.n_max)
        self.rho_b = ti.field(real, shape=self.n_max)
        self.grad_rho_b = ti.Vector.field(3, real, shape=self.n_max)

        self._fields: dict[str, object] = {}   # every per-particle field, by name
        self._scratch: dict[tuple, object] = {}  # one reorder buffer per field signature
        self._permuted: list[tuple] = []         # (field, its reorder buffer) in registration order
        for name in CORE_FIELDS:
            self.register(getattr(self, name), name)

    # ------------------------------------------------------------------ fields
    def register(self, field, name: str | None = None) -> None:
        """Add a per-particle field so :meth:`reorder` permutes it and :meth:`from_numpy`
        zeroes it; with ``name`` it can also be exported by :meth:`to_numpy`.

        ``field`` must be a scalar, vector or matrix field of shape ``(n_max,)``.
        """
        if not isinstance(field, ti.Field) or tuple(field.shape) != (self.n_max,):
            shape = getattr(field, "shape", None)
            raise ValueError(f"register: field must be a Taichi field of shape ({self.n_max},) "
                             f"(n_max); got {type(field).__name__} with shape {shape}")
        if name is None:
            name = f"_field{len(self._fields)}"
        elif name in self._fields:
            raise ValueError(f"register: name {name!r} is already registered; pick another name")
        if any(f is field for f in self._fields.values()):
            raise ValueError(f"register: this field is already registered (as {name!r} or another name)")
        self._fields[name] = field
        key = self._signature(field)
        if key not in self._scratch:
            self._scratch[key] = self._like(field)
        self._permuted.append((field, self._scratch[key]))

    @staticmethod
    def _signature(field) -> tuple:
        if isinstance(field, ti.MatrixField):
            return (field.dtype, field.n, field.m, field.ndim)
        return (field.dtype,)

    def _like(self, field):
        """A new field with the same element type as ``field`` and shape (n_max,)."""
        if isinstance(field, ti.MatrixField):
            if field.ndim == 1:
                return ti.Vector.field(field.n, field.dtype, shape=self.n_max)
            return ti.Matrix.field(field.n, field.m, field.dtype, shape=self.n_max)
        return ti.field(field.dtype, shape=self.n_max)

    def registered(self) -> dict:
        """Every registered per-particle field by name (unnamed ones as ``_field<k>``): the particles'
        whole state between steps (a checkpoint saves them all, taichi_tube/checkpoint.py)."""
        return dict(self._fields)

    @property
    def num_active(self) -> int:
        """The active particle count ``n[None]`` (a host read: not for per-step use on GPU)."""
        return int(self.n[None])

    # ------------------------------------------------------------------ host I/O
    def from_numpy(self, x, v=None) -> None:
        """Load a fresh state: positions ``x`` (N, 3), velocities ``v`` (N, 3) or zero.

        Sets ``n = N`` and zeroes every other registered per-particle field.
        """
        x = np.asarray(x, dtype=np.float64)
        if x.ndim != 2 or x.shape[1] != 3:
            raise ValueError(f"from_numpy: x must have shape (N, 3), got {x.shape}")
        count = x.shape[0]
        if count > self.n_max:
            raise ValueError(f"from_numpy: {count} particles exceed n_max={self.n_max}; "
                             f"construct FluidParticles with n_max >= {count}")
        v = np.zeros_like(x) if v is None else np.asarray(v, dtype=np.float64)
        if v.shape != x.shape:
            raise ValueError(f"from_numpy: v must have the shape of x {x.shape}, got {v.shape}")
        if not (np.isfinite(x).all() and np.isfinite(v).all()):
            raise ValueError("from_numpy: x and v must be finite (found NaN or inf)")
        for field in self._fields.values():
            field.fill(0)
        dtype = runtime.np_real()
        for field, data in ((self.x, x), (self.v, v)):
            padded = np.zeros((self.n_max, 3), dtype=dtype)
            padded[:count] = data
            field.from_numpy(padded)
        self.n[None] = count

    def to_numpy(self, names=CORE_FIELDS) -> dict[str, np.ndarray]:
        """Copy the active part of the named fields to the host (export only, not per step)."""
        if isinstance(names, str):
            names = (names,)
        unknown = [name for name in names if name not in self._fields]
        if unknown:
            known = [name for name in self._fields if not name.startswith("_")]
            raise ValueError(f"to_numpy: unknown field name(s) {unknown}; known: {known}")
        count = self.num_active
        return {name: self._fields[name].to_numpy()[:count] for name in names}

    # ------------------------------------------------------------------ reordering
    def reorder(self, perm) -> None:
        """Permute every registered per-particle field: new[k] = old[perm[k]] for k < n.

        ``perm`` is an integer field holding a permutation of 0..n-1 in its first n
        entries, e.g. :meth:`NeighborGrid.sort_order` after a build on the current
        positions. Neighbour lists refer to the old indices: rebuild them afterwards.
        """
        self._permute(perm, len(self._fields))

    @ti.kernel
    def _permute(self, perm: ti.template(), count: ti.template()):
        """Every registered field in one kernel (one compile, not one per field; ``count``, the number
        registered, makes a later registration compile a new instance). Each field goes through its
        signature's scratch buffer: the kernel's loops run one after another, so fields can share it."""
        for field, scratch in ti.static(self._permuted[:count]):
            for k in range(self.n[None]):
                scratch[k] = field[perm[k]]
            for k in range(self.n[None]):
                field[k] = scratch[k]
