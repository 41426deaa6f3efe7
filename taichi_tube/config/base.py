"""What every scene model shares: the frozen, strict model base, the error for checks that span
fields, and the value types of the YAML (3-vectors, directions, extents, names, mesh scale and
segment counts), each rejecting bad input with a message that says what to write instead."""
import re
from typing import Annotated

from pydantic import AfterValidator, BaseModel, BeforeValidator, ConfigDict, Field
from pydantic_core import PydanticCustomError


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
    return v


Vec3 = Annotated[tuple[float, float, float], BeforeValidator(_three_numbers)]
Direction = Annotated[Vec3, AfterValidator(_nonzero)]
Extents = Annotated[Vec3, AfterValidator(_positive_components)]
Name = Annotated[str, AfterValidator(_safe_name)]
ZERO3 = (0.0, 0.0, 0.0)


class ConfigModel(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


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
