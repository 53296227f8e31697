"""Wall conditions (SPEC section 3.5) as data, and their discrete closures.

A wall is one :class:`WallCondition`; the case file's ``[walls]`` section
gives the same condition at both walls of the shear cell, each with its own
wall velocity.  Dirichlet data (no-slip velocity, fixed temperature, v_y = 0)
become FiPy constraints in :class:`granular_fv.engine.Engine`; the flux
conditions (Johnson & Jackson 1987) become implicit and explicit sources in
the wall cells, computed here:

* traction on the flow  ``= (pi sqrt(3) phi_w / (6 nu_c)) rho_p nu g0 T^(1/2) (U_w - v_w)``
* energy flux into the flow
  ``= C |v_w - U_w|^2 - (sqrt(3) pi / (4 nu_c)) (1 - e_w^2) rho_p nu g0 T^(3/2)``

with the wall-face velocity v_w eliminated through the half-cell viscous
conductance K/(dy/2): ``C (v_w - U_w) = K (v_P - v_w)/(dy/2)``, so the traction
is ``C_eff (U_w - v_P)`` with ``1/C_eff = 1/C + (dy/2)/K`` (second-order at the
wall).  nu, g0 and T are taken in the wall cell.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_fv import closures
from granular_fv.fields import NU, TEMP, VX
from granular_fv.material import Material

SQRT3_PI = np.sqrt(3.0) * np.pi


@dataclass(frozen=True)
class WallCondition:
    """Conditions at one wall."""

    velocity: str = "no_slip"  # "no_slip", "free_slip" or "johnson_jackson"
    wall_velocity: float = 0.0  # U_w along x [m/s]
    specularity: float = 0.5  # Johnson-Jackson phi_w, [0, 1]
    temperature: str = "adiabatic"  # "adiabatic", "fixed" or "johnson_jackson"
    wall_temperature: float = 1e-4  # T at a fixed-T wall [m^2/s^2]
    wall_restitution: float = 0.9  # Johnson-Jackson e_w, [0, 1]


@dataclass
class WallClosures:
    """Wall-cell sources per unit volume and wall-face values, both walls."""

    slip_face_velocity: np.ndarray  # v_x on the wall faces (2,) [m/s] (nan where Dirichlet)
    traction: np.ndarray  # tau = -sigma_xy on the wall faces (2,) [Pa]
    momentum_implicit: np.ndarray  # coefficient of v_x (n,) [kg/(m^3 s)]
    momentum_explicit: np.ndarray  # (n,) [N/m^3]
    energy_implicit: np.ndarray  # coefficient of T (n,) [kg/(m^3 s)]
    energy_explicit: np.ndarray  # (n,) [W/m^3]


def wall_friction_coefficient(nu, temperature, wall: WallCondition, m: Material):
    """Johnson-Jackson C = pi sqrt(3) phi_w / (6 nu_c) rho_p nu g0 T^(1/2) [kg/(m^2 s)]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI * wall.specularity / (6.0 * m.nu_c) * m.density * nu * g0 * np.sqrt(
        temperature)


def wall_dissipation_coefficient(nu, wall: WallCondition, m: Material):
    """Johnson-Jackson D with wall dissipation D T^(3/2) [kg/m^3]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI / (4.0 * m.nu_c) * (1.0 - wall.wall_restitution**2) * m.density * nu * g0


def wall_closures(walls, q, k_wall, dy: float, m: Material) -> WallClosures:
    """Closures at both walls for the state q (9, n).

    ``k_wall`` (2,) is the viscous coefficient K_xx = -d sigma_xy/d(dv_x/dy)
    on the two wall faces.
    """
    n = q.shape[1]
    out = WallClosures(np.full(2, np.nan), np.zeros(2), np.zeros(n), np.zeros(n), np.zeros(n),
                       np.zeros(n))
    for side, (cell, normal) in enumerate(((0, -1.0), (n - 1, 1.0))):
        wall = walls[side]
        nu, temp, v = q[NU, cell], q[TEMP, cell], q[VX, cell]
        u_w = wall.wall_velocity
        if wall.velocity == "no_slip":
            c_eff, v_face = None, u_w
        else:
            c = (wall_friction_coefficient(nu, temp, wall, m)
                 if wall.velocity == "johnson_jackson" else 0.0)
            k = max(float(k_wall[side]), 1e-300)
            c_eff = c * k / (k + 0.5 * dy * c)
            v_face = v - c_eff * (v - u_w) * 0.5 * dy / k
            out.slip_face_velocity[side] = v_face
            out.traction[side] = normal * c_eff * (u_w - v)
            out.momentum_implicit[cell] -= c_eff / dy
            out.momentum_explicit[cell] += c_eff * u_w / dy
        if wall.temperature == "johnson_jackson":
            c = wall_friction_coefficient(nu, temp, wall, m)
            d = wall_dissipation_coefficient(nu, wall, m)
            slip = v_face - u_w
            out.energy_explicit[cell] += (c * slip**2 + 0.5 * d * temp**1.5) / dy
            out.energy_implicit[cell] -= 1.5 * d * np.sqrt(temp) / dy
    return out
