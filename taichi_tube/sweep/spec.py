"""A sweep file (YAML) -> validated :class:`SweepConfig` -> the list of its runs (:class:`RunSpec`).

    name: methods                       # default: the file's stem
    scenes: [../configs/dam_break.yaml] # relative to the sweep file
    set: [simulation.end_time=0.2]      # overrides for every run (strings as --set, or a mapping)
    grid:                               # every combination of these values (a Cartesian product)
      boundary.method: [tube_maps, planar]
      simulation.particle_radius: [0.03, 0.02]
    runs:                               # runs given one by one, each a mapping of overrides; each is
      - {}                              # combined with every point of the grid (default: one empty run)
    steps: 20                           # or end_time: 0.5; default: each scene's own end time
    error: {metric: density_error}      # or {summary: <manifest summary key>} or {function: "module:name"}
    directory: outputs/sweeps/methods   # default outputs/sweeps/<name>, relative to the working directory

The runs are scenes x runs x grid points, in that order. A run is named by its scene, its overrides and a
hash of everything that decides its result (the scene file's text, the overrides, the stop), so an
unchanged run keeps its folder from one sweep to the next: that is what resuming relies on (sweep/engine.py).
"""
import hashlib
import itertools
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Union

import yaml
from pydantic import Field, ValidationError, field_validator, model_validator

from taichi_tube.api import override_strings
from taichi_tube.config.base import ConfigModel, Name, cross_field_error
from taichi_tube.config.errors import ConfigError, validation_problems, yaml_problem
from taichi_tube.config.loading import _UniqueKeyLoader, name_from_stem

RUN_NAME_MAX = 90            # characters of a run folder's readable part (the hash follows)


class ErrorConfig(ConfigModel):
    """How a run's error is measured (the summary plot's y axis): exactly one of ``metric`` (a built-in,
    sweep/metrics.py), ``summary`` (a numeric key of the run's manifest summary, e.g. pushed_out_particles_fraction)
    and ``function`` ("module:name", importable on the workers, called with the run's RunResult, returns a float)."""
    metric: Optional[str] = None
    summary: Optional[str] = None
    function: Optional[str] = Field(None, pattern=r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")
    label: Optional[str] = None               # the axis label (default: the metric, key or function name)

    @model_validator(mode="after")
    def _one_source(self):
        given = [k for k in ("metric", "summary", "function") if getattr(self, k) is not None]
        if len(given) != 1:
            raise cross_field_error(("", f"give exactly one of metric, summary and function (got "
                                         f"{', '.join(given) or 'none'})"))
        if self.metric is not None:
            from taichi_tube.sweep.metrics import METRICS
            if self.metric not in METRICS:
                raise cross_field_error(("metric", f"unknown metric {self.metric!r}; use one of {', '.join(METRICS)}"))
        return self

    @property
    def name(self) -> str:
        return self.label or self.metric or self.summary or self.function


class SweepConfig(ConfigModel):
    name: Name
    scenes: list[Path] = Field(min_length=1)
    set: Union[list[str], dict[str, Any]] = []
    grid: dict[str, list[Any]] = {}
    runs: list[dict[str, Any]] = Field([{}], min_length=1)
    steps: Optional[int] = Field(None, ge=1)
    end_time: Optional[float] = Field(None, gt=0)
    error: Optional[ErrorConfig] = None
    directory: Optional[Path] = None

    @field_validator("grid")
    @classmethod
    def _values(cls, grid):
        empty = [key for key, values in grid.items() if not values]
        if empty:
            raise cross_field_error(*[(key, "has no values; give at least one, or remove the key") for key in empty])
        return grid

    @model_validator(mode="after")
    def _one_stop(self):
        if self.steps is not None and self.end_time is not None:
            raise cross_field_error(("steps", "give steps or end_time, not both"))
        return self

    @property
    def output_directory(self) -> Path:
        return self.directory or Path("outputs") / "sweeps" / self.name

    def run_specs(self, extra_overrides=()) -> list["RunSpec"]:
        """Every run: scenes x runs x grid points; ``extra_overrides`` (the CLI's --set) go to each."""
        common = override_strings(self.set) + list(extra_overrides)
        keys = list(self.grid)
        points = [dict(zip(keys, values)) for values in itertools.product(*self.grid.values())]
        stop = {"steps": self.steps} if self.steps is not None else {"end_time": self.end_time}
        specs = [RunSpec.of(scene, common, {**run, **point}, stop)
                 for scene in self.scenes for run in self.runs for point in points]
        first: dict[str, int] = {}
        for i, spec in enumerate(specs):
            if spec.key in first:
                raise ValueError(f"run {i + 1} ({spec.name}) is run {first[spec.key] + 1} again (the same scene, "
                                 f"overrides and stop); remove one of them from runs or grid")
            first[spec.key] = i
        return specs


@dataclass(frozen=True)
class RunSpec:
    """One run of a sweep: a scene file, its overrides (the sweep's common ones and the run's own,
    ``varied``, which become the summary's parameter columns) and where it stops (steps or end_time, or
    the scene's end time when both are None). ``key`` hashes all of it with the scene file's text."""
    scene: str
    overrides: tuple[str, ...]
    varied: tuple[tuple[str, Any], ...]
    stop: tuple[tuple[str, Any], ...]
    key: str

    @classmethod
    def of(cls, scene: Path, common: list[str], varied: dict, stop: dict) -> "RunSpec":
        overrides = tuple(common + override_strings(varied))
        stop = tuple((k, v) for k, v in stop.items() if v is not None)
        digest = hashlib.sha256(json.dumps([str(scene), overrides, stop]).encode() + scene.read_bytes()).hexdigest()[:10]
        return cls(str(scene), overrides, tuple(varied.items()), stop, digest)

    @property
    def name(self) -> str:
        """The run's folder: scene stem, varied overrides, hash (only file-name-safe characters)."""
        words = [Path(self.scene).stem] + [f"{key}={json.dumps(value)}" for key, value in self.varied]
        readable = re.sub(r"[^A-Za-z0-9_.=-]+", "_", "__".join(words)).strip("_")[:RUN_NAME_MAX]
        return f"{readable}-{self.key}"

    def as_dict(self) -> dict:
        return {"name": self.name, "scene": self.scene, "overrides": list(self.overrides),
                "varied": dict(self.varied), "stop": dict(self.stop), "key": self.key}


def load_sweep(path) -> SweepConfig:
    """Read and validate a sweep file; scene paths are made absolute from its folder. A ConfigError names
    the key and the fix."""
    path = Path(path)
    src = str(path)
    try:
        data = yaml.load(path.read_text(encoding="utf-8"), Loader=_UniqueKeyLoader)
    except OSError as e:
        raise ConfigError(src, [("", f"cannot read the sweep file ({e}); check the path")]) from None
    except yaml.YAMLError as e:
        raise ConfigError(src, [yaml_problem(e, "YAML error")]) from None
    if not isinstance(data, dict):
        raise ConfigError(src, [("", "expected a mapping with keys scenes, grid, runs, ... (see taichi_tube/sweep/"
                                     "spec.py)")])
    data.setdefault("name", name_from_stem(path.stem))
    try:
        sweep = SweepConfig.model_validate(data)
    except ValidationError as e:
        raise ConfigError(src, validation_problems(e, root=SweepConfig)) from None
    scenes = [(path.absolute().parent / s).resolve() for s in sweep.scenes]
    missing = [(f"scenes[{i}]", f"file not found: {s}; paths are relative to the sweep file's folder")
               for i, s in enumerate(scenes) if not s.is_file()]
    if missing:
        raise ConfigError(src, missing)
    return sweep.model_copy(update={"scenes": scenes})
