"""Johnson & Jackson (1987) wall closures: friction and wall dissipation coefficients.

At a wall of specularity phi_w and wall restitution e_w (docs/physics.md section 7):

* traction on the flow ``= C (U_w - v_w)`` with
  ``C = (pi sqrt(3) phi_w / (6 nu_c)) rho_p nu g0 T^(1/2)`` [kg/(m^2 s)];
* energy flux into the flow ``= C |v_w - U_w|^2 - D T^(3/2)`` with
  ``D = (sqrt(3) pi / (4 nu_c)) (1 - e_w^2) rho_p nu g0`` [kg/m^3].

nu, g0 and T are taken at the wall.  Plain NumPy; the discrete wall conditions
built on these are in :mod:`granular_fv.model.boundaries`.
"""

from __future__ import annotations

import numpy as np

from granular_fv.physics import closures
from granular_fv.physics.material import Material

SQRT3_PI = np.sqrt(3.0) * np.pi


def wall_friction_coefficient(nu, temperature, specularity: float, m: Material):
    """Johnson-Jackson C = pi sqrt(3) phi_w / (6 nu_c) rho_p nu g0 T^(1/2) [kg/(m^2 s)]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI * specularity / (6.0 * m.nu_c) * m.density * nu * g0 * np.sqrt(
        temperature)


def wall_dissipation_coefficient(nu, wall_restitution: float, m: Material):
    """Johnson-Jackson D of the wall dissipation D T^(3/2) [kg/m^3]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI / (4.0 * m.nu_c) * (1.0 - wall_restitution**2) * m.density * nu * g0
