"""YAML file + ``key.path=value`` overrides -> validated :class:`Scene`, or a :class:`ConfigError`."""
import re
import typing
import unicodedata
from pathlib import Path

import yaml
from pydantic import ValidationError

from taichi_tube.config.base import NAME_MAX_LENGTH
from taichi_tube.config.errors import ConfigError, validation_problems, yaml_problem
from taichi_tube.config.key_paths import format_key_path, parse_key_path
from taichi_tube.config.resources import resource_problems
from taichi_tube.config.schema import Scene


class _UniqueKeyLoader(yaml.SafeLoader):
    """SafeLoader that rejects a key given twice in one mapping (PyYAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen: dict = {}
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if isinstance(key, typing.Hashable):
                if key in seen:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r} (first given on line {seen[key] + 1}); keep one",
                        key_node.start_mark)
                seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def _apply_override(data: dict, override: str) -> str:
    """Set one ``key.path=value`` (value parsed as YAML) in ``data``; returns the key path."""
    key, sep, raw = override.partition("=")
    if not sep or not key.strip():
        raise ValueError("expected key.path=value, e.g. simulation.end_time=0.5")
    parts = parse_key_path(key.strip())
    try:
        value = yaml.load(raw, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as e:
        raise ValueError(f"value {raw!r} is not valid YAML: {getattr(e, 'problem', e)}") from None
    node = data
    for depth, part in enumerate(parts):
        here = format_key_path(parts[:depth]) or "the scene"
        last = depth == len(parts) - 1
        if isinstance(part, int):
            if not isinstance(node, list):
                raise ValueError(f"{here} is not a list, so [{part}] cannot index it")
            if part >= len(node):
                raise ValueError(f"{here} has {len(node)} entries, so index {part} is out of range")
        elif not isinstance(node, dict):
            raise ValueError(f"{here} is not a mapping, so it has no key {part!r}")
        elif not last and part not in node:
            node[part] = {}
        if last:
            node[part] = value
        else:
            node = node[part]
    return format_key_path(parts)


def name_from_stem(stem: str) -> str:
    """A scene name usable in file names from a file's stem: accents dropped ('scène' -> 'scene'), any
    other character outside letters, digits, '_', '-', '.' replaced by '_' ('my scene' -> 'my_scene')."""
    ascii_ = unicodedata.normalize("NFKD", stem).encode("ascii", "ignore").decode()
    name = re.sub(r"[^A-Za-z0-9_.-]+", "_", ascii_).strip("_.-")
    return name[:NAME_MAX_LENGTH] or "scene"


def load_scene(path, overrides: list[str] | None = None) -> Scene:
    """Read, override and validate a YAML scene; raise :class:`ConfigError` on any problem.

    ``overrides``: ``key.path=value`` strings applied to the parsed YAML before validation,
    values parsed as YAML (``simulation.end_time=0.5``, ``boundary.order=1``,
    ``solids[0].radius=0.2``, ``simulation.gravity=[0,0,-9.81]``).  Missing mappings on the
    way are created.  ``name`` defaults to the file's stem made safe (:func:`name_from_stem`).
    """
    path = Path(path)
    src = str(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise ConfigError(src, [("", f"file not found (cwd: {Path.cwd()}); check the path")]) from None
    except (OSError, UnicodeDecodeError) as e:
        raise ConfigError(src, [("", f"cannot read the file ({e}); check the path and that it is UTF-8 text")]) \
            from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as e:
        what = "YAML error" if isinstance(e, yaml.constructor.ConstructorError) else "YAML syntax error"
        raise ConfigError(src, [yaml_problem(e, what)]) from None
    if not isinstance(data, dict):
        got = "an empty file" if data is None else f"a {type(data).__name__}"
        raise ConfigError(src, [("", f"expected a mapping with sections simulation, fluid, solids, ... (got {got})")])
    overridden: dict[str, str] = {}
    for item in overrides or []:
        try:
            overridden[_apply_override(data, item)] = item
        except ValueError as e:
            raise ConfigError(src, [(f"override {item!r}", str(e))]) from None
    data.setdefault("name", name_from_stem(path.stem))
    try:
        # mesh files are relative to the scene's folder (MeshSolidConfig._resolve_file)
        scene = Scene.model_validate(data, context={"scene_dir": path.absolute().parent})
    except ValidationError as e:
        raise ConfigError(src, validation_problems(e, overridden)) from None
    scene._source = src
    problems = resource_problems(scene)       # before anything is allocated (config/resources.py)
    if problems:
        raise ConfigError(src, problems)
    return scene
