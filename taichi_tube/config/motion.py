"""The ``motion:`` of a solid, a union on ``type``: static, translate, rotate, keyframes.
solids/animated.py turns one into poses and velocities."""
from typing import Annotated, Literal, Union

from pydantic import Field, model_validator

from taichi_tube.config.base import ZERO3, ConfigModel, Direction, Vec3, cross_field_error


class StaticMotionConfig(ConfigModel):
    type: Literal["static"]


class TranslateMotionConfig(ConfigModel):
    type: Literal["translate"]
    velocity: Vec3


class RotateMotionConfig(ConfigModel):
    type: Literal["rotate"]
    axis: Direction
    angular_velocity: float                   # rad/s, right-handed about axis
    center: Vec3


class KeyframeConfig(ConfigModel):
    time: float = Field(ge=0)
    translation: Vec3 = ZERO3
    rotation_deg: Vec3 = ZERO3                # Euler xyz, see rotation_matrix_xyz_deg


class KeyframeMotionConfig(ConfigModel):
    """Pose at time t: x -> R(t) (x - center) + center + translation(t), for x on the solid as
    configured; R from the interpolated ``rotation_deg``.  Held at the first/last key outside."""
    type: Literal["keyframes"]
    keys: list[KeyframeConfig] = Field(min_length=1)
    interpolation: Literal["linear"] = "linear"
    center: Vec3 = ZERO3                      # pivot of the keyed rotations

    @model_validator(mode="after")
    def _increasing(self):
        for i in range(1, len(self.keys)):
            if self.keys[i].time <= self.keys[i - 1].time:
                raise cross_field_error((f"keys[{i}].time", f"key times must increase ({self.keys[i].time} <= "
                                                            f"{self.keys[i - 1].time} at keys[{i - 1}])"))
        return self


MotionConfig = Annotated[Union[StaticMotionConfig, TranslateMotionConfig, RotateMotionConfig, KeyframeMotionConfig],
                         Field(discriminator="type")]
