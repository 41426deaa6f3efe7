"""The ``dynamic:`` of a solid: it moves as a rigid body under gravity, the fluid's force and torque
and contacts (solids/rigid.py). Its mass comes from ``density`` or ``mass`` (exactly one), its
centre of mass and inertia tensor from the shape (solids/mass_properties.py).

Contact parameters belong to the body: ``restitution`` (0: no bounce, 1: elastic; applied to
approach speeds above a resting threshold) and Coulomb ``friction``. Two dynamic bodies in contact
use the smaller restitution and the geometric mean of their friction coefficients.

``added_mass_coefficient`` C stabilises the explicit (weak) fluid coupling of light bodies: the
body is integrated as if C times the fluid mass it displaces heavier, with that mass times its last
acceleration added back (solids/rigid.py), which leaves equilibria and steady accelerations
unchanged. 0 is the plain weak coupling of SPlisHSPlasH, unstable for a submerged body lighter
than about its added mass.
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
    added_mass_coefficient: float = Field(0.5, ge=0)    # C, of the fluid displaced (a sphere's added mass: 0.5)

    @model_validator(mode="after")
    def _one_mass(self):
        if (self.density is None) == (self.mass is None):
            raise cross_field_error(("density" if self.density is None else "mass",
                                     "give exactly one of density: [kg/m^3] and mass: [kg]"
                                     + (" (both are set)" if self.density is not None else "")))
        return self


# The lowest density ratios rho_s / rho0 at which the coupling was measured well-behaved
# (tools/rigid_stability.py, r = 10 mm: a floating box and a submerged sphere released to rise).
# Plain weak coupling (C = 0): the sphere at 0.5 rises as potential flow says (x 1.12, the
# boundary's buoyancy excess), at 0.1 it leaves the water at 15 m/s; the floating box is stable down
# to 0.005. With C = 0.5 the sphere at 0.02 rises at 0.93 of potential flow.
WEAK_COUPLING_MIN_RATIO = 0.5
STABILISED_MIN_RATIO = 0.02
STABILISING_COEFFICIENT = 0.5


def coupling_warning(name: str, ratio: float, coefficient: float) -> str | None:
    """A warning for a dynamic body whose density ratio lies outside what was measured stable."""
    if coefficient >= STABILISING_COEFFICIENT and ratio < STABILISED_MIN_RATIO:
        return (f"solid {name!r}: density ratio {ratio:.3g} to the fluid is below {STABILISED_MIN_RATIO}, the lowest "
                f"measured stable with added_mass_coefficient >= {STABILISING_COEFFICIENT}; raise the body's density "
                f"or its dynamic.added_mass_coefficient, and check the run")
    if coefficient < STABILISING_COEFFICIENT and ratio < WEAK_COUPLING_MIN_RATIO:
        return (f"solid {name!r}: density ratio {ratio:.3g} to the fluid with dynamic.added_mass_coefficient "
                f"{coefficient:g}: the weak coupling is unstable for submerged bodies below about "
                f"{WEAK_COUPLING_MIN_RATIO} (a sphere at 0.1 shoots out of the water); use added_mass_coefficient "
                f">= {STABILISING_COEFFICIENT}")
    return None
