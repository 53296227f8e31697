"""The fields of a snapshot file: names, units and descriptions (docs/user_guide.md,
"Output files")."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class FieldSpec:
    """Name, units and description of a stored field."""

    name: str
    units: str
    long_name: str


#: Fields every run writes, with units.
STATE_FIELDS = (
    FieldSpec("nu", "1", "solid volume fraction"),
    FieldSpec("vx", "m/s", "velocity along x (flow)"),
    FieldSpec("vy", "m/s", "velocity along y (gradient)"),
    FieldSpec("T", "m^2/s^2", "granular temperature"),
    FieldSpec("Axx", "1", "orientation tensor A_xx"),
    FieldSpec("Ayy", "1", "orientation tensor A_yy"),
    FieldSpec("Axy", "1", "orientation tensor A_xy"),
    FieldSpec("Axz", "1", "orientation tensor A_xz"),
    FieldSpec("Ayz", "1", "orientation tensor A_yz"),
)
DERIVED_FIELDS = (
    FieldSpec("S", "1", "alignment: largest eigenvalue of (3/2) A'"),
    FieldSpec("theta", "degree", "angle of the director from x in the x-y plane (NaN where "
              "A is isotropic, S < 1e-10: the director is undefined)"),
    FieldSpec("p", "Pa", "particle pressure"),
    FieldSpec("tau", "Pa", "shear stress -sigma_xy"),
    FieldSpec("sigma_yy", "Pa", "normal stress sigma_yy (compressive positive)"),
    FieldSpec("dpdy", "Pa/m", "pressure gradient dp/dy at cells (engine unknown G)"),
    FieldSpec("production", "W/m^3", "stress working -sigma:D"),
    FieldSpec("dissipation", "W/m^3", "collisional dissipation Gamma"),
    FieldSpec("Tstar", "1", "T/(d gamma_dot)^2 with the imposed or nominal shear rate"),
    FieldSpec("p_star", "1", "p/(rho_p d^2 gamma_dot^2)"),
    FieldSpec("tau_star", "1", "tau/(rho_p d^2 gamma_dot^2)"),
    FieldSpec("tau_over_p", "1", "stress ratio tau/p"),
    FieldSpec("viscosity_star", "1", "tau/(rho_p d T^(1/2) gamma_dot)"),
)


#: Quantities at the two walls (bottom y = 0, top y = H), written by cases with walls.
WALL_FIELDS = (
    FieldSpec("slip_velocity", "m/s", "v_x - U_w on the wall face"),
    FieldSpec("shear_stress", "Pa", "tau = -sigma_xy on the wall face (x-momentum flux)"),
    FieldSpec("normal_stress", "Pa", "sigma_yy on the wall face (y-momentum flux)"),
    FieldSpec("temperature", "m^2/s^2", "granular temperature on the wall face"),
    FieldSpec("energy_flux", "W/m^2", "flux of fluctuation energy from the wall into the flow"),
)
#: The walls, in storage order.
WALLS = ("bottom", "top")
