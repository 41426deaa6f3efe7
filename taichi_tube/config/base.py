"""What every scene model shares: the frozen, strict model base, the error for checks that span
fields, and the value types of the YAML (3-vectors, directions, extents, names, mesh scale and
segment counts), each rejecting bad input with a message that says what to write instead."""
import re
import reprlib
import types
import typing
from typing import Annotated, Literal, Union

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field, model_validator
from pydantic_core import PydanticCustomError

NAME_MAX_LENGTH = 100      # names become file names: '.solid_<name>_00000.vtu.<random>.tmp' stays far below 255


_REPR = reprlib.Repr()
_REPR.maxlevel, _REPR.maxlist, _REPR.maxtuple, _REPR.maxdict, _REPR.maxstring, _REPR.maxother = 3, 6, 6, 4, 50, 50


def short_repr(value, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters; bounded work on any value (a YAML alias bomb is a
    few nodes referenced billions of times: a full repr never ends)."""
    text = _REPR.repr(value)
    return text if len(text) <= limit else text[:limit - 3] + "..."


def cross_field_error(*items: tuple[str, str]) -> PydanticCustomError:
    """Error for checks that span fields: ``items`` are (path relative to the model, message)."""
    summary = "; ".join(f"{p}: {m}" if p else m for p, m in items)
    return PydanticCustomError("config", "{summary}", {"summary": summary, "problems": list(items)})


def _three_numbers(value):
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return value
    raise PydanticCustomError("vec3", "expected a list of 3 numbers [x, y, z]")


def _nonzero(v):
    if not any(v):
        raise PydanticCustomError("zero_vector", "must not be the zero vector; give a direction such as [0, 1, 0]")
    return v


def _positive_components(v):
    if min(v) <= 0.0:
        raise PydanticCustomError("positive_vec3", "all three components must be > 0")
    return v


def _safe_name(v: str) -> str:
    # names become file names (outputs/<scene>/, <solid>_00000.vtu)
    if not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9_.-]*", v):
        raise PydanticCustomError("safe_name", "use only letters, digits, '_', '-' and '.', starting with a "
                                  "letter or digit, since it names output files")
    if len(v) > NAME_MAX_LENGTH:
        raise PydanticCustomError("long_name", "is {n} characters long; use at most {limit}, since it names "
                                  "output files", {"n": len(v), "limit": NAME_MAX_LENGTH})
    return v


Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_three_numbers)]
Direction = Annotated[Vec3, AfterValidator(_nonzero)]
Extents = Annotated[Vec3, AfterValidator(_positive_components)]
Name = Annotated[str, AfterValidator(_safe_name)]
ZERO3 = (0.0, 0.0, 0.0)


def _takes_number_not_bool(tp) -> bool:
    """Whether a field of type hint ``tp`` takes numbers but no booleans (pydantic's lax mode
    reads true as 1: YAML's true/yes/on would pass as numbers)."""
    origin = typing.get_origin(tp)
    if origin is Annotated:
        return _takes_number_not_bool(typing.get_args(tp)[0])
    if origin in (Union, types.UnionType):
        args = typing.get_args(tp)
        return bool not in args and any(_takes_number_not_bool(a) for a in args)
    if origin is Literal:
        values = typing.get_args(tp)
        return any(type(v) in (int, float) for v in values) and not any(isinstance(v, bool) for v in values)
    return tp in (int, float)


def _holds_bool(tp, value) -> bool:
    """A boolean where ``tp`` wants a number: the value itself, or an entry of a number tuple or list."""
    if isinstance(value, bool):
        return _takes_number_not_bool(tp)
    while typing.get_origin(tp) in (Annotated, Union, types.UnionType):   # Annotated, Optional: the inner type
        args = [a for a in typing.get_args(tp) if a is not type(None)]
        if typing.get_origin(tp) is not Annotated and len(args) != 1:
            return False
        tp = args[0]
    if typing.get_origin(tp) in (tuple, list) and isinstance(value, (list, tuple)):
        args = [a for a in typing.get_args(tp) if a is not Ellipsis]
        return bool(args) and any(_holds_bool(args[min(i, len(args) - 1)], v) for i, v in enumerate(value))
    return False


class ConfigModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)

    @model_validator(mode="before")
    @classmethod
    def _no_bool_for_numbers(cls, data):
        fields = cls.model_fields
        bad = [k for k, v in data.items() if k in fields and _holds_bool(fields[k].annotation, v)] \
            if isinstance(data, dict) else []
        if bad:
            raise cross_field_error(*[(k, f"expected a number, not a yes/no value (got {short_repr(data[k])}: YAML "
                                          f"reads true, false, yes, no, on and off as booleans); write the number")
                                      for k in bad])
        return data


def _scale3(value):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (value, value, value)
    if isinstance(value, (list, tuple)) and len(value) == 3:
        return value
    raise PydanticCustomError("scale", "expected a number or a list of 3 numbers [sx, sy, sz]")


def _count_pair(value):
    if isinstance(value, int) and not isinstance(value, bool):
        return (value, value)
    if isinstance(value, (list, tuple)) and len(value) == 2:
        return value
    raise PydanticCustomError("count_pair", "expected a whole number or a list of 2 whole numbers")


Scale = Annotated[Vec3, BeforeValidator(_scale3), AfterValidator(_positive_components)]
Segments = Annotated[int, Field(ge=3)]
SegmentPair = Annotated[tuple[Segments, Segments], BeforeValidator(_count_pair)]
