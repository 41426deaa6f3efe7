"""The one place that calls ``ti.init``: arch, precision, threads and the offline cache."""
from __future__ import annotations

import os

import taichi as ti

_ARCHS = {"cpu": ti.cpu, "cuda": ti.cuda}
_PRECISIONS = {"f32": ti.f32, "f64": ti.f64}
_state: dict = {}


def init(arch: str = "cpu", precision: str = "f32", cache_dir: str | None = None,
         offline_cache: bool = True, cpu_threads: int | None = None, debug: bool = False) -> None:
    """Initialise Taichi once for this process.

    Calling it again with the same settings does nothing; with different settings it
    re-initialises Taichi, which invalidates every field and compiled kernel made before
    (tools that time f32 after an f64 accuracy pass rely on this).
    """
    if arch not in _ARCHS:
        raise ValueError(f"arch: unknown value {arch!r}; use one of {sorted(_ARCHS)}")
    if precision not in _PRECISIONS:
        raise ValueError(f"precision: unknown value {precision!r}; use one of {sorted(_PRECISIONS)}")
    wanted = dict(arch=arch, precision=precision, cache_dir=cache_dir, offline_cache=offline_cache,
                  cpu_threads=cpu_threads, debug=debug)
    if _state == wanted:
        return
    kwargs = dict(arch=_ARCHS[arch], default_fp=_PRECISIONS[precision], offline_cache=offline_cache,
                  debug=debug, log_level=ti.WARN)
    if cache_dir is None:
        cache_dir = os.environ.get("TAICHI_TUBE_CACHE_DIR")
    if cache_dir:
        kwargs["offline_cache_file_path"] = cache_dir
    if cpu_threads:
        kwargs["cpu_max_num_threads"] = cpu_threads
    ti.init(**kwargs)
    _state.clear()
    _state.update(wanted)


def is_initialized() -> bool:
    return bool(_state)


def precision() -> str:
    """'f32' or 'f64', the default float type of the current Taichi session."""
    if not _state:
        raise RuntimeError("taichi_tube.runtime.init() has not been called")
    return _state["precision"]


def real():
    """The Taichi float type of the current session (ti.f32 or ti.f64)."""
    return _PRECISIONS[precision()]


def np_real():
    """The numpy float type matching :func:`real`."""
    import numpy as np
    return np.float32 if precision() == "f32" else np.float64
