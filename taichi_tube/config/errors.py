""":class:`ConfigError` and the translation of YAML and pydantic errors into one line per
problem: the key path as the user writes it, what is wrong, and the fix (with a did-you-mean
for misspelt keys and choices)."""
import difflib
import re
import types
import typing
from typing import Annotated, Literal, Union

import yaml
from pydantic import BaseModel, Tag, ValidationError

from taichi_tube.config.base import short_repr
from taichi_tube.config.key_paths import format_key_path
from taichi_tube.config.schema import Scene


class ConfigError(Exception):
    """Bad scene input.  ``problems`` is a list of ``(where, what)``: ``where`` is a key path
    (``solids[1].radius``), a YAML position (``line 3``) or '' for the whole file."""

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = str(source)
        self.problems = list(problems)
        lines = [f"{w}: {m}" if w else m for w, m in self.problems]
        if len(lines) == 1:
            text = f"{self.source}: {lines[0]}"
        else:
            text = f"{self.source}: {len(lines)} problems:\n" + "\n".join("  " + s for s in lines)
        super().__init__(text)


def yaml_problem(err: yaml.YAMLError, what: str) -> tuple[str, str]:
    mark = getattr(err, "problem_mark", None)
    problem = getattr(err, "problem", None) or str(err)
    context = getattr(err, "context", None)
    text = f"{what}: {problem}" + (f" ({context})" if context else "")
    return (f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "", text)


def _unwrap(tp):
    """Strip Annotated / Optional wrappers from a type hint."""
    while True:
        origin = typing.get_origin(tp)
        if origin is Annotated:
            tp = typing.get_args(tp)[0]
        elif origin in (Union, types.UnionType):
            args = [a for a in typing.get_args(tp) if a is not type(None)]
            if len(args) != 1:
                return tp
            tp = args[0]
        else:
            return tp


def _union_tags(tp) -> dict:
    """Tag -> member of a discriminated union type: its models by their Literal key, or the members
    tagged with pydantic's Tag (a callable discriminator); {} for any other type."""
    tagged = {meta.tag: arg for arg in typing.get_args(tp) if typing.get_origin(arg) is Annotated
              for meta in arg.__metadata__ if isinstance(meta, Tag)}
    if tagged:
        return tagged
    members = [m for m in typing.get_args(tp) if isinstance(m, type) and issubclass(m, BaseModel)]
    if typing.get_origin(tp) not in (Union, types.UnionType) or not members:
        return {}
    literal = [{k for k, f in m.model_fields.items() if typing.get_origin(f.annotation) is Literal} for m in members]
    key = next(iter(set.intersection(*literal)), None)     # the discriminator: a Literal in every member
    return {tag: m for m in members if key for tag in typing.get_args(m.model_fields[key].annotation)}


def _walk(loc, root=Scene) -> tuple[str, object]:
    """A pydantic error location in a ``root`` model -> (key path as a user writes it, type found there).  Union
    tags in the location ('solids', 1, 'sphere', 'radius') are not keys and are dropped."""
    tp, parts = root, []
    for elem in loc:
        tp = _unwrap(tp)
        if isinstance(elem, int):
            parts.append(elem)
            args = typing.get_args(tp)
            tp = args[0] if typing.get_origin(tp) in (list, tuple) and args else None
            continue
        member = _union_tags(tp).get(elem)
        if member is not None:
            tp = member
            continue
        parts.append(elem)
        fields = tp.model_fields if isinstance(tp, type) and issubclass(tp, BaseModel) else {}
        tp = fields[elem].annotation if elem in fields else None
    return format_key_path(parts), _unwrap(tp)


def _choices(expected: str) -> list[str]:
    quoted = re.findall(r"'([^']*)'", expected)
    return quoted or [c.strip() for c in re.split(r",| or ", expected) if c.strip()]


# words users write for a choice that spells differently (difflib would offer 'cpu' for 'gpu')
_SYNONYMS = {"gpu": "cuda", "nvidia": "cuda", "cuda:0": "cuda", "cpu:0": "cpu", "double": "f64", "float64": "f64",
             "float": "f32", "float32": "f32", "single": "f32"}


def _did_you_mean(word, options) -> str:
    synonym = _SYNONYMS.get(word.lower()) if isinstance(word, str) else None
    if synonym in [str(o) for o in options]:
        return f"did you mean {synonym!r}? "
    text = word if isinstance(word, str) else short_repr(word)
    close = difflib.get_close_matches(text, [str(o) for o in options], n=1, cutoff=0.6)
    return f"did you mean {close[0]!r}? " if close else ""


_BOUNDS = {"greater_than": (">", "gt"), "greater_than_equal": (">=", "ge"),
           "less_than": ("<", "lt"), "less_than_equal": ("<=", "le")}
_EXPECTED = {"float_parsing": "a number", "float_type": "a number", "int_parsing": "a whole number",
             "int_type": "a whole number", "int_from_float": "a whole number", "bool_parsing": "true or false",
             "bool_type": "true or false", "string_type": "a string", "list_type": "a list",
             "tuple_type": "a list", "model_type": "a mapping of keys", "dict_type": "a mapping of keys",
             "model_attributes_type": "a mapping of keys", "finite_number": "a finite number"}


def _describe(err: dict, valid_keys, tags) -> str:
    kind, ctx, got = err["type"], err.get("ctx") or {}, short_repr(err.get("input"))
    if kind == "missing":
        return "required key is missing; add it"
    if kind == "extra_forbidden":
        key = err["loc"][-1]
        return (f"unknown key; {_did_you_mean(key, valid_keys)}valid keys here: {', '.join(valid_keys)}"
                if valid_keys else "unknown key; remove it")
    if kind in _BOUNDS:
        op, name = _BOUNDS[kind]
        return f"must be {op} {ctx[name]} (got {got})"
    if kind in _EXPECTED:
        return f"expected {_EXPECTED[kind]} (got {got})"
    if kind == "literal_error":
        options = _choices(ctx.get("expected", ""))
        return f"{_did_you_mean(err.get('input'), options)}use one of {', '.join(options)} (got {got})"
    if kind == "union_tag_not_found":
        return f"missing; choose one of {', '.join(tags)}"
    if kind == "union_tag_invalid":
        return f"unknown value {ctx['tag']!r}; {_did_you_mean(ctx['tag'], tags)}use one of {', '.join(tags)}"
    if kind == "too_short":
        return f"needs at least {ctx.get('min_length')} entries (got {got})"
    return f"{err['msg']} (got {got})"


def validation_problems(exc: ValidationError, overridden: dict[str, str] | None = None,
                        root=Scene) -> list[tuple[str, str]]:
    """One (key path, message) per problem of a ``root`` model's validation (the scene's, or a sweep file's)."""
    problems = []
    for err in exc.errors():
        loc = err["loc"]
        if err["type"] == "config":
            base, _ = _walk(loc, root)
            for rel, msg in err["ctx"]["problems"]:
                problems.append(((f"{base}.{rel}" if base and rel else base or rel), msg))
            continue
        tags = []
        if err["type"] in ("union_tag_invalid", "union_tag_not_found"):
            tags = list(_union_tags(_walk(loc, root)[1]))
            loc = loc + (err["ctx"]["discriminator"].strip("'"),)
        _, parent_tp = _walk(loc[:-1], root)
        valid = list(parent_tp.model_fields) if isinstance(parent_tp, type) and issubclass(parent_tp, BaseModel) else []
        problems.append((_walk(loc, root)[0], _describe(err, valid, tags)))
    def related(path, key):
        return path == key or path.startswith((key + ".", key + "[")) or key.startswith((path + ".", path + "["))

    out = []
    for path, msg in problems:
        items = [short_repr(item, 80) for key, item in (overridden or {}).items() if related(path, key)]
        out.append((path, f"{msg} (set by override {', '.join(items)})" if items else msg))
    return out
