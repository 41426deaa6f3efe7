"""The one place that calls ``ti.init``: arch, precision, threads and the offline cache.

What did not go as asked is kept for the run's log and manifest (:func:`notes`): an offline cache
folder that cannot be written (an unwritable HOME: Taichi would crash at exit) is replaced by a
temporary one, and :func:`arch` is the arch Taichi runs on (it falls back to the CPU without a GPU).
"""
from __future__ import annotations

import os
import tempfile
from pathlib import Path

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
    if {k: _state.get(k) for k in wanted} == wanted:
        return
    kwargs = dict(arch=_ARCHS[arch], default_fp=_PRECISIONS[precision], offline_cache=offline_cache,
                  debug=debug, log_level=ti.WARN)
    if cache_dir is None:
        cache_dir = os.environ.get("TAICHI_TUBE_CACHE_DIR")
    notes = []
    usable = _writable_folder(Path(cache_dir) if cache_dir else Path.home() / ".cache" / "taichi" / "ticache")
    if usable is None:
        fallback = (_writable_folder(Path(tempfile.gettempdir()) / f"taichi_tube_kernels_{os.getuid()}")
                    or tempfile.mkdtemp(prefix="taichi_tube_kernels_"))
        notes.append(f"the kernel cache folder {cache_dir or '~/.cache/taichi'} cannot be written (HOME="
                     f"{os.environ.get('HOME')}); kernels are cached in {fallback} instead (set "
                     f"TAICHI_TUBE_CACHE_DIR to a writable folder of your own)")
        cache_dir = fallback
    if cache_dir:
        kwargs["offline_cache_file_path"] = str(cache_dir)
    if cpu_threads:
        kwargs["cpu_max_num_threads"] = cpu_threads
    ti.init(**kwargs)
    used = next((name for name, a in _ARCHS.items() if a == ti.lang.impl.current_cfg().arch), str(
        ti.lang.impl.current_cfg().arch))
    if used != arch:
        notes.append(f"simulation.arch: {arch} is not available on this machine; Taichi runs on {used}")
    _state.clear()
    _state.update(wanted, arch_used=used, notes=notes)


def restart() -> None:
    """End this process's Taichi session (every field and kernel made in it is gone); the next :func:`init`
    starts a fresh one. A process that runs one scene after another (a sweep's worker) restarts between them:
    in a fresh session the same scene's fields get the same ids, so its kernels load from the offline cache,
    where a second scene in one session compiles them all again."""
    if _state:
        ti.reset()
        _state.clear()


def _writable_folder(path: Path):
    """``path`` once created and proven writable (a file made and removed in it), else None."""
    try:
        path.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError:
        return None
    return path


def arch() -> str:
    """The arch Taichi runs on ('cpu' where 'cuda' was asked for but no GPU is found)."""
    return _state["arch_used"]


def notes() -> list[str]:
    """What :func:`init` could not do as asked, one line each (for the run's log and manifest)."""
    return list(_state.get("notes", []))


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
