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

Modules: ``base`` (model base, value types), ``motion``, ``deformation`` (a mesh solid's deformers
or mesh sequence), ``solids`` (analytic solids), ``mesh`` (the mesh solid), ``schema``
(:class:`Scene`, its sections and derived values), ``loading`` (YAML and overrides), ``key_paths``,
``errors`` (messages), ``summary`` (:func:`validate`).
"""
from taichi_tube.config.errors import ConfigError
from taichi_tube.config.loading import load_scene
from taichi_tube.config.schema import PARTICLE_VOLUME_FACTOR, Scene
from taichi_tube.config.summary import validate

__all__ = ["ConfigError", "PARTICLE_VOLUME_FACTOR", "Scene", "load_scene", "validate"]
