"""The ``deformation:`` of a mesh solid: its shape changes in its body frame (the rigid ``motion:``
composes on top). Either a list of procedural deformers, applied in order to the placed rest mesh,

    deformation:
      - {type: pulsate, amplitude: 0.2, law: {type: sine, frequency: 2}}
      - {type: bend, axis: [1, 0, 0], direction: [0, 1, 0], amplitude: 2.5, law: {type: constant}}

or a mesh sequence, ``deformation: {sequence: {files: frames/*.obj, fps: 30, loop: true}}`` (the
frames give the mesh: no ``file`` or ``procedural``). Each deformer scales its effect by a time law
f(t) (``law``): ``sine`` sin(2 pi frequency t + phase), ``constant`` 1, ``ramp`` from 0 to 1 over
``duration`` after ``start`` (quintic smoothstep, so velocity and acceleration start and end at 0).
A deformation whose deformers are all static (constant laws, waves that do not travel) is baked
into the mesh once at load: a procedurally bent blade is a rigid solid. solids/deformers.py holds
the maps, solids/deformation.py turns a config into vertices and velocities at time t.

``center`` (default: the centre of the placed rest mesh's bounding box), ``axis`` and ``direction``
are in the placed mesh's coordinates (the scene's coordinates before any motion). ``amplitude`` a:
pulsate and stretch, a fraction (scale 1 + a f); bend, a curvature [1/m]; twist, an angle per metre
[rad/m]; wave, a length [m].
"""
import math
from pathlib import Path
from typing import Annotated, Literal, Optional, Union

from pydantic import Discriminator, Field, Tag, ValidationInfo, field_validator, model_validator

from taichi_tube.config.base import ConfigModel, Direction, Vec3, cross_field_error


class SineLawConfig(ConfigModel):
    type: Literal["sine"]
    frequency: float = Field(gt=0)            # Hz
    phase: float = 0.0                        # rad

    def value_range(self):
        return -1.0, 1.0


class ConstantLawConfig(ConfigModel):
    type: Literal["constant"]

    def value_range(self):
        return 1.0, 1.0


class RampLawConfig(ConfigModel):
    type: Literal["ramp"]
    duration: float = Field(gt=0)             # s, from 0 to 1
    start: float = Field(0.0, ge=0)           # s, 0 before

    def value_range(self):
        return 0.0, 1.0


TimeLawConfig = Annotated[Union[SineLawConfig, ConstantLawConfig, RampLawConfig], Field(discriminator="type")]
CONSTANT = ConstantLawConfig(type="constant")


def law_time_scale(law) -> float:
    """The shortest time over which f changes appreciably (s; inf for a constant law)."""
    if law.type == "sine":
        return 1.0 / law.frequency
    if law.type == "ramp":
        return law.duration
    return math.inf


class _Deformer(ConfigModel):
    center: Optional[Vec3] = None             # None: the centre of the rest mesh's bounding box

    @property
    def static(self) -> bool:
        return self.law.type == "constant"

    def time_scale(self) -> float:
        return law_time_scale(self.law)


class _Scaling(_Deformer):
    """Deformers that scale by s = 1 + a f(t), which must stay > 0."""

    @model_validator(mode="after")
    def _positive_scale(self):
        lowest = min(1.0 + self.amplitude * f for f in self.law.value_range())
        if lowest <= 0.0:
            raise cross_field_error(("amplitude", f"the scale 1 + amplitude f(t) reaches {lowest:g} <= 0 under the "
                                                  f"{self.law.type} law (f in {list(self.law.value_range())}), "
                                                  f"which turns the mesh inside out; use |amplitude| < 1 for a "
                                                  f"sine law, amplitude > -1 otherwise"))
        return self


class PulsateConfig(_Scaling):
    """x = c + (1 + a f(t)) (x0 - c)."""
    type: Literal["pulsate"]
    amplitude: float
    law: TimeLawConfig


class StretchConfig(_Scaling):
    """Scale s = 1 + a f(t) along ``axis`` about the centre; ``preserve_volume``: 1/sqrt(s) across."""
    type: Literal["stretch"]
    axis: Direction
    amplitude: float
    preserve_volume: bool = False
    law: TimeLawConfig


class BendConfig(_Deformer):
    """An exact circular bend of curvature kappa = a f(t): the line through the centre along ``axis``
    becomes an arc bending toward ``direction`` (its part across ``axis``)."""
    type: Literal["bend"]
    axis: Direction                           # the length axis
    direction: Direction                      # the bend turns toward it
    amplitude: float                          # kappa [1/m] at f = 1
    law: TimeLawConfig

    @model_validator(mode="after")
    def _across(self):
        a, d = self.axis, self.direction
        dot = sum(p * q for p, q in zip(a, d))
        if abs(dot) >= (1.0 - 1e-9) * math.sqrt(sum(p * p for p in a) * sum(q * q for q in d)):
            raise cross_field_error(("direction", f"is parallel to axis {list(a)}; give the direction the blade "
                                                  f"bends toward, across its length axis"))
        return self


class TwistConfig(_Deformer):
    """Rotation about ``axis`` through the centre by a f(t) radians per metre along it."""
    type: Literal["twist"]
    axis: Direction
    amplitude: float                          # rad/m at f = 1
    law: TimeLawConfig


class WaveConfig(_Deformer):
    """x = x0 + a f(t) sin(k . (x0 - c) - omega t) n0 along the rest vertex normals n0, with
    k = 2 pi / wavelength along ``direction`` and omega = 2 pi frequency, or k speed."""
    type: Literal["wave"]
    amplitude: float                          # m
    wavelength: float = Field(gt=0)           # m
    direction: Direction                      # of travel
    speed: Optional[float] = None             # m/s along direction
    frequency: Optional[float] = None         # Hz
    law: TimeLawConfig = CONSTANT             # envelope of the amplitude

    @model_validator(mode="after")
    def _one_rate(self):
        if (self.speed is None) == (self.frequency is None):
            raise cross_field_error(("speed" if self.speed is None else "frequency",
                                     "give exactly one of speed: [m/s] and frequency: [Hz]"
                                     + (" (both are set)" if self.speed is not None else "")))
        return self

    @property
    def angular_frequency(self) -> float:
        f = self.frequency if self.frequency is not None else self.speed / self.wavelength
        return 2.0 * math.pi * f

    @property
    def static(self) -> bool:
        return self.law.type == "constant" and self.angular_frequency == 0.0

    def time_scale(self) -> float:
        omega = abs(self.angular_frequency)
        return min(law_time_scale(self.law), 2.0 * math.pi / omega if omega > 0 else math.inf)


DeformerConfig = Annotated[Union[PulsateConfig, StretchConfig, BendConfig, TwistConfig, WaveConfig],
                           Field(discriminator="type")]


class MeshSequenceConfig(ConfigModel):
    """Frames of one mesh (same vertices, in the same order, and faces), placed by the solid's
    scale / rotation_deg / translation and interpolated linearly in time."""
    files: str                                # a folder (its OBJ/PLY/STL files by name) or a glob
    fps: float = Field(gt=0)                  # frames per second
    loop: bool = False                        # true: the last frame runs back to the first; false: held

    @field_validator("files")
    @classmethod
    def _resolve(cls, v: str, info: ValidationInfo):
        """Relative to the scene file's folder (like a mesh solid's file)."""
        base = (info.context or {}).get("scene_dir")
        path = Path(v).expanduser()
        return str(path if path.is_absolute() or base is None else Path(base) / path)


class SequenceDeformationConfig(ConfigModel):
    sequence: MeshSequenceConfig


def _kind(value):
    if isinstance(value, (list, tuple)):
        return "deformers"
    if isinstance(value, dict) or isinstance(value, SequenceDeformationConfig):
        return "sequence"
    return None


DeformationConfig = Annotated[
    Union[Annotated[list[DeformerConfig], Field(min_length=1), Tag("deformers")],
          Annotated[SequenceDeformationConfig, Tag("sequence")]],
    Discriminator(_kind, custom_error_type="deformation",
                  custom_error_message="expected a list of deformers ([{type: pulsate, amplitude: 0.1, law: "
                                       "{type: sine, frequency: 1}}]) or {sequence: {files: frames/, fps: 25}}")]


def is_sequence(deformation) -> bool:
    return isinstance(deformation, SequenceDeformationConfig)


def is_static(deformation) -> bool:
    """A deformation that does not change in time (baked into the mesh at load)."""
    return not is_sequence(deformation) and all(d.static for d in deformation)
