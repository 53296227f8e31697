"""Wall conditions (SPEC section 3.5) as data, and their discrete closures.

A wall is one :class:`WallCondition`; the case file's ``[walls]`` section
gives the same condition at both walls of the shear cell, each with its own
wall velocity.  Dirichlet data (no-slip velocity, fixed temperature, fixed A,
v_y = 0) become the wall-face values of :class:`granular_fv.model.engine.Engine`'s
system (FiPy constraints in its generic assembly); the flux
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

from dataclasses import dataclass, fields

import numpy as np

from granular_fv.numerics.fields import NU, TEMP, VX
from granular_fv.physics import closures
from granular_fv.physics.material import Material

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
    orientation: str = "zero_flux"  # A with orientational diffusion: "zero_flux" or "fixed"
    wall_orientation: tuple = (1 / 3, 1 / 3, 0.0, 0.0, 0.0)  # A at a "fixed" wall (5 comps)


@dataclass
class WallClosures:
    """Wall-cell sources per unit volume and wall-face values at the two walls.

    Every array has shape (2, ...): the wall (0 bottom, 1 top), then the
    trailing shape of the wall-cell states they were computed for.
    """

    slip_face_velocity: np.ndarray  # v_x on the wall faces [m/s] (nan where Dirichlet)
    traction: np.ndarray  # tau = -sigma_xy on the wall faces [Pa]
    momentum_implicit: np.ndarray  # coefficient of v_x in the wall cell [kg/(m^3 s)]
    momentum_explicit: np.ndarray  # [N/m^3]
    energy_implicit: np.ndarray  # coefficient of T in the wall cell [kg/(m^3 s)]
    energy_explicit: np.ndarray  # [W/m^3]

    def momentum(self, wall_q):
        """Wall traction per unit volume for the wall-cell states (fields, 2, ...)."""
        return self.momentum_implicit * wall_q[VX] + self.momentum_explicit

    def energy(self, wall_q):
        """Wall energy flux per unit volume for the wall-cell states (fields, 2, ...)."""
        return self.energy_implicit * wall_q[TEMP] + self.energy_explicit

    def select(self, index) -> WallClosures:
        """The closures of one trailing index (e.g. one state of a batch)."""
        return WallClosures(*(getattr(self, f.name)[:, index] for f in fields(self)))


def wall_friction_coefficient(nu, temperature, wall: WallCondition, m: Material):
    """Johnson-Jackson C = pi sqrt(3) phi_w / (6 nu_c) rho_p nu g0 T^(1/2) [kg/(m^2 s)]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI * wall.specularity / (6.0 * m.nu_c) * m.density * nu * g0 * np.sqrt(
        temperature)


def wall_dissipation_coefficient(nu, wall: WallCondition, m: Material):
    """Johnson-Jackson D with wall dissipation D T^(3/2) [kg/m^3]."""
    g0 = closures.radial_distribution(nu, m.nu_c)
    return SQRT3_PI / (4.0 * m.nu_c) * (1.0 - wall.wall_restitution**2) * m.density * nu * g0


def wall_closures(walls, wall_q, k_wall, dy: float, m: Material) -> WallClosures:
    """Closures at both walls for the wall-cell states ``wall_q`` (fields, 2, ...).

    ``wall_q[:, 0]`` is the state of the bottom wall's cell and ``wall_q[:, 1]``
    the top one's; any trailing axes are a batch (the engine evaluates
    perturbed states at once for its Newton slopes).  ``k_wall`` (2, ...) is
    the viscous coefficient K_xx = -d sigma_xy/d(dv_x/dy) on the two wall faces.
    """
    shape = wall_q.shape[1:]
    out = WallClosures(np.full(shape, np.nan), *(np.zeros(shape) for _ in range(5)))
    for side, normal in enumerate((-1.0, 1.0)):
        wall = walls[side]
        nu, temp, v = wall_q[NU, side], wall_q[TEMP, side], wall_q[VX, side]
        u_w = wall.wall_velocity
        if wall.velocity == "no_slip":
            v_face = u_w
        else:
            c = (wall_friction_coefficient(nu, temp, wall, m)
                 if wall.velocity == "johnson_jackson" else 0.0)
            k = np.maximum(k_wall[side], 1e-300)
            c_eff = c * k / (k + 0.5 * dy * c)
            v_face = v - c_eff * (v - u_w) * 0.5 * dy / k
            out.slip_face_velocity[side] = v_face
            out.traction[side] = normal * c_eff * (u_w - v)
            out.momentum_implicit[side] = -c_eff / dy
            out.momentum_explicit[side] = c_eff * u_w / dy
        if wall.temperature == "johnson_jackson":
            c = wall_friction_coefficient(nu, temp, wall, m)
            d = wall_dissipation_coefficient(nu, wall, m)
            slip = v_face - u_w
            out.energy_explicit[side] = (c * slip**2 + 0.5 * d * temp**1.5) / dy
            out.energy_implicit[side] = -1.5 * d * np.sqrt(temp) / dy
    return out
