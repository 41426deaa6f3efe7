"""The ``dynamic:`` of a solid: it moves as a rigid body under gravity, the fluid's force and torque
and contacts (solids/rigid.py). Its mass comes from ``density`` or ``mass`` (exactly one), its
centre of mass and inertia tensor from the shape (solids/mass_properties.py).

Contact parameters belong to the body: ``restitution`` (0: no bounce, 1: elastic; applied to
approach speeds above a resting threshold) and Coulomb ``friction``. Two dynamic bodies in contact
use the smaller restitution and the geometric mean of their friction coefficients.
"""
from typing import Optional

from pydantic import Field, model_validator

from taichi_tube.config.base import ZERO3, ConfigModel, Vec3, cross_field_error


class DynamicConfig(ConfigModel):
    density: Optional[float] = Field(None, gt=0)        # kg/m^3
    mass: Optional[float] = Field(None, gt=0)           # kg
    velocity: Vec3 = ZERO3                              # initial velocity of the centre of mass [m/s]
    angular_velocity: Vec3 = ZERO3                      # initial angular velocity [rad/s], world frame
    restitution: float = Field(0.3, ge=0, le=1)
    friction: float = Field(0.4, ge=0)

    @model_validator(mode="after")
    def _one_mass(self):
        if (self.density is None) == (self.mass is None):
            raise cross_field_error(("density" if self.density is None else "mass",
                                     "give exactly one of density: [kg/m^3] and mass: [kg]"
                                     + (" (both are set)" if self.density is not None else "")))
        return self
