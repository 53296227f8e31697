"""Boundaries, one object per side: Dirichlet data, wall-cell sources, wall quantities.

A side's conditions are data, a :class:`WallCondition` (from the case file's
``[boundaries.bottom]`` / ``[boundaries.top]``); :func:`make_boundary` turns
it into the object of its type, which the engine loops over:

==================  =====================================  ============================
type                Dirichlet data on the wall face        wall-cell sources
==================  =====================================  ============================
:class:`NoSlipWall`  v_x = U_w, v_y = 0                    energy condition only
:class:`FreeSlipWall`  v_y = 0 (zero traction)             energy condition only
:class:`JohnsonJacksonWall`  v_y = 0                       traction C_eff (U_w - v_P)
==================  =====================================  ============================

Every wall also carries an energy condition (adiabatic; fixed T, a Dirichlet
datum; or the Johnson-Jackson flux, a wall-cell source) and, with orientational
diffusion, an orientation condition (zero flux, or a fixed A as Dirichlet data).

The Johnson & Jackson (1987) closures (:mod:`granular_fv.physics.walls`):

* traction on the flow  ``= C (U_w - v_w)``,
* energy flux into the flow ``= C |v_w - U_w|^2 - D T^(3/2)``,

with the wall-face velocity v_w eliminated through the half-cell viscous
conductance K/(dy/2): ``C (v_w - U_w) = K (v_P - v_w)/(dy/2)``, so the traction
is ``C_eff (U_w - v_P)`` with ``1/C_eff = 1/C + (dy/2)/K``.  nu, g0 and T are
taken in the wall cell.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from granular_fv.numerics.fields import A_ROWS, NU, TEMP, VX, VY
from granular_fv.physics.material import Material
from granular_fv.physics.tensors import ISOTROPIC
from granular_fv.physics.walls import wall_dissipation_coefficient, wall_friction_coefficient

#: Fields in which the wall closures are linearised (Newton) in the wall cells.
WALL_NEWTON_COLUMNS = (NU, VX, TEMP) + tuple(range(A_ROWS.start, A_ROWS.stop))


@dataclass(frozen=True)
class WallCondition:
    """Conditions at one wall (the case file's boundary table)."""

    velocity: str = "no_slip"  # "no_slip", "free_slip" or "johnson_jackson"
    wall_velocity: float = 0.0  # U_w along x [m/s]
    specularity: float = 0.5  # Johnson-Jackson phi_w, [0, 1]
    temperature: str = "adiabatic"  # "adiabatic", "fixed" or "johnson_jackson"
    wall_temperature: float = 1e-4  # T at a fixed-T wall [m^2/s^2]
    wall_restitution: float = 0.9  # Johnson-Jackson e_w, [0, 1]
    orientation: str = "zero_flux"  # A with orientational diffusion: "zero_flux" or "fixed"
    wall_orientation: tuple = tuple(ISOTROPIC)  # A at a "fixed" wall (5 components)


@dataclass
class WallClosures:
    """Wall-cell sources per unit volume and wall-face values of one side.

    Every array has the trailing shape of the wall-cell states they were
    computed for (a batch of perturbed states for the Newton slopes).
    """

    slip_face_velocity: np.ndarray  # v_x on the wall face [m/s] (nan where Dirichlet)
    traction: np.ndarray  # tau = -sigma_xy on the wall face [Pa]
    momentum_implicit: np.ndarray  # coefficient of v_x in the wall cell [kg/(m^3 s)]
    momentum_explicit: np.ndarray  # [N/m^3]
    energy_implicit: np.ndarray  # coefficient of T in the wall cell [kg/(m^3 s)]
    energy_explicit: np.ndarray  # [W/m^3]

    def momentum(self, wall_q):
        """Wall traction per unit volume for the wall-cell states (fields, ...)."""
        return self.momentum_implicit * wall_q[VX] + self.momentum_explicit

    def energy(self, wall_q):
        """Wall energy flux per unit volume for the wall-cell states (fields, ...)."""
        return self.energy_implicit * wall_q[TEMP] + self.energy_explicit

    def select(self, index) -> WallClosures:
        """The closures of one trailing index (e.g. one state of a batch)."""
        return WallClosures(*(getattr(self, f.name)[..., index] for f in fields(self)))


class Wall:
    """One side's wall: its Dirichlet data and its wall-cell closures.

    ``normal`` is the outward normal's sign along y (-1 at the bottom, +1 at
    the top); ``orientation_diffusion`` says whether A takes wall data.
    """

    velocity = "wall"
    #: the tangential velocity has zero gradient at the wall (one-sided gradients)
    zero_shear_gradient = False

    def __init__(self, condition: WallCondition, normal: float,
                 orientation_diffusion: bool = False):
        self.condition = condition
        self.normal = normal
        self.orientation_diffusion = orientation_diffusion

    @property
    def wall_velocity(self) -> float:
        return self.condition.wall_velocity

    @property
    def temperature(self) -> str:
        return self.condition.temperature

    def dirichlet(self, row: int):
        """The Dirichlet value of a field on the wall face, or None."""
        c = self.condition
        if row == VY:
            return 0.0
        if row == TEMP and c.temperature == "fixed":
            return c.wall_temperature
        if (A_ROWS.start <= row < A_ROWS.stop and self.orientation_diffusion
                and c.orientation == "fixed"):
            return c.wall_orientation[row - A_ROWS.start]
        return None

    def friction(self, nu, temperature, m: Material):
        """C of the traction C (U_w - v_w) [kg/(m^2 s)]; zero unless Johnson-Jackson."""
        return 0.0

    def closures(self, wall_q, k_wall, dy: float, m: Material) -> WallClosures:
        """Closures for the wall-cell states ``wall_q`` (fields, ...); ``k_wall`` the
        viscous coefficient K_xx = -d sigma_xy/d(dv_x/dy) on the wall face."""
        shape = wall_q.shape[1:]
        out = WallClosures(np.full(shape, np.nan), *(np.zeros(shape) for _ in range(5)))
        c = self.condition
        nu, temp, v = wall_q[NU], wall_q[TEMP], wall_q[VX]
        u_w = c.wall_velocity
        if self.dirichlet(VX) is not None:
            v_face = u_w
        else:
            friction = self.friction(nu, temp, m)
            k = np.maximum(k_wall, 1e-300)
            c_eff = friction * k / (k + 0.5 * dy * friction)
            v_face = v - c_eff * (v - u_w) * 0.5 * dy / k
            out.slip_face_velocity[...] = v_face
            out.traction[...] = self.normal * c_eff * (u_w - v)
            out.momentum_implicit[...] = -c_eff / dy
            out.momentum_explicit[...] = c_eff * u_w / dy
        if c.temperature == "johnson_jackson":
            friction = wall_friction_coefficient(nu, temp, c.specularity, m)
            d = wall_dissipation_coefficient(nu, c.wall_restitution, m)
            slip = v_face - u_w
            out.energy_explicit[...] = (friction * slip**2 + 0.5 * d * temp**1.5) / dy
            out.energy_implicit[...] = -1.5 * d * np.sqrt(temp) / dy
        return out


class NoSlipWall(Wall):
    """v_x = U_w on the wall face."""

    velocity = "no_slip"

    def dirichlet(self, row: int):
        if row == VX:
            return self.condition.wall_velocity
        return super().dirichlet(row)


class FreeSlipWall(Wall):
    """Zero traction: no viscous x-momentum flux through the wall."""

    velocity = "free_slip"
    zero_shear_gradient = True


class JohnsonJacksonWall(Wall):
    """Partial slip, traction C (U_w - v_w) (Johnson & Jackson 1987)."""

    velocity = "johnson_jackson"

    def friction(self, nu, temperature, m: Material):
        return wall_friction_coefficient(nu, temperature, self.condition.specularity, m)


#: Boundary classes by the case file's type name.
BOUNDARY_TYPES = {cls.velocity: cls for cls in (NoSlipWall, FreeSlipWall, JohnsonJacksonWall)}


def make_boundary(condition: WallCondition, normal: float,
                  orientation_diffusion: bool = False) -> Wall:
    """The boundary object of a side's conditions."""
    return BOUNDARY_TYPES[condition.velocity](condition, normal, orientation_diffusion)


def stack_closures(per_side: list[WallClosures]) -> WallClosures:
    """The closures of both sides as one object with a leading side axis (2, ...)."""
    return WallClosures(*(np.stack([getattr(w, f.name) for w in per_side])
                          for f in fields(WallClosures)))
