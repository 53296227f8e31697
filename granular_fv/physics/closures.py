"""Closures of linear kinetic theory for inelastic spheres (docs/physics.md section 4).

Garzo & Dufty (1999) Navier-Stokes transport coefficients with c* = 0, in the
form of footnotes 1-2 of the letter.  Every transport coefficient factors into
a dimensional scale and a dimensionless function of the volume fraction:

=============================  ==========================  ==================
quantity                       scale                       factor
=============================  ==========================  ==================
pressure p                     rho_p T                     nu (1 + 2(1+e) G)
shear viscosity eta (Eq. 3)    rho_p d T^(1/2)             8 J nu G / (5 sqrt(pi))
bulk viscosity lambda          rho_p d T^(1/2)             4 (1+e) nu G / (3 sqrt(pi))
conductivity kappa             rho_p d T^(1/2)             4 M nu G / sqrt(pi)
collisional dissipation Gamma  rho_p T^(3/2) / d           12 (1-e^2) nu G / sqrt(pi)
=============================  ==========================  ==================

with G = nu g0.  T is the granular temperature [m^2/s^2], nu the solid volume
fraction, e the normal restitution.  The factor functions are what the
finite-volume engine uses (it linearises in T); the dimensional functions are
what users and tests call.  Every factor f has its analytic derivative
df/dnu (``..._derivative``), so that the engine linearises in nu without
differencing closures; g0' jumps at nu = 0.4 and so do all of them.
Conventions: see :mod:`granular_fv.physics.tensors`.
"""

from __future__ import annotations

import numpy as np

from granular_fv.physics.material import Material

SQRT_PI = np.sqrt(np.pi)
#: Volume fraction where the radial distribution switches to the dense form (fn. 1).
NU_SWITCH = 0.4


def _carnahan_starling(nu):
    return (2.0 - nu) / (2.0 * (1.0 - nu) ** 3)


def _carnahan_starling_derivative(nu):
    return (5.0 - 2.0 * nu) / (2.0 * (1.0 - nu) ** 4)


def _carnahan_starling_second_derivative(nu):
    return 3.0 * (3.0 - nu) / (1.0 - nu) ** 5


def radial_distribution(nu, nu_c: float = 0.67):
    """Radial distribution function at contact g0 (footnote 1 of the letter).

    Carnahan-Starling ``(2 - nu)/(2 (1 - nu)^3)`` for nu <= 0.4, blended for
    nu >= 0.4 into ``2/(nu_c - nu)``, which diverges at the critical volume
    fraction nu_c.  Dimensionless; valid for 0 <= nu < nu_c.
    """
    nu = np.asarray(nu, dtype=float)
    x = np.clip((nu - NU_SWITCH) / (nu_c - NU_SWITCH), 0.0, None)
    dense = (1.0 - x**2) * _carnahan_starling(nu) + x * 2.0 / np.where(nu < nu_c, nu_c - nu, np.nan)
    return np.where(nu <= NU_SWITCH, _carnahan_starling(nu), dense)


def radial_distribution_derivative(nu, nu_c: float = 0.67):
    """d g0 / d nu of :func:`radial_distribution` (jumps at nu = 0.4)."""
    nu = np.asarray(nu, dtype=float)
    w = nu_c - NU_SWITCH
    x = np.clip((nu - NU_SWITCH) / w, 0.0, None)
    gap = np.where(nu < nu_c, nu_c - nu, np.nan)
    dense = (
        -2.0 * x / w * _carnahan_starling(nu)
        + (1.0 - x**2) * _carnahan_starling_derivative(nu)
        + 2.0 / (w * gap)
        + x * 2.0 / gap**2
    )
    return np.where(nu <= NU_SWITCH, _carnahan_starling_derivative(nu), dense)


def radial_distribution_second_derivative(nu, nu_c: float = 0.67):
    """d^2 g0 / d nu^2 of :func:`radial_distribution`. Dimensionless.

    Carnahan-Starling ``3 (3 - nu)/(1 - nu)^5`` for nu <= 0.4; above, with
    ``x = (nu - 0.4)/w``, ``w = nu_c - 0.4`` and the gap ``nu_c - nu``:
    ``-2 g_CS/w^2 - 4 x g_CS'/w + (1 - x^2) g_CS'' + 4/(w gap^2) + 4 x/gap^3``.
    Needed for the derivative of f5, which contains g0'.
    """
    nu = np.asarray(nu, dtype=float)
    w = nu_c - NU_SWITCH
    x = np.clip((nu - NU_SWITCH) / w, 0.0, None)
    gap = np.where(nu < nu_c, nu_c - nu, np.nan)
    cs2 = _carnahan_starling_second_derivative(nu)
    dense = (
        -2.0 / w**2 * _carnahan_starling(nu)
        - 4.0 * x / w * _carnahan_starling_derivative(nu)
        + (1.0 - x**2) * cs2
        + 4.0 / (w * gap**2)
        + 4.0 * x / gap**3
    )
    return np.where(nu <= NU_SWITCH, cs2, dense)


def _contact_group(nu, nu_c):
    """G = nu g0 and dG/dnu = g0 + nu g0'."""
    nu = np.asarray(nu, dtype=float)
    g0 = radial_distribution(nu, nu_c)
    return nu * g0, g0 + nu * radial_distribution_derivative(nu, nu_c)


def _correction_derivative(nu, nu_c, prefactor, a, b, c, group=None):
    """d/dnu of ``prefactor (5 + a G)(5 + b G) / (c G^2)``.

    The quotient is ``(25/G^2 + 5 (a+b)/G + a b)/c``, so its G-derivative is
    ``-5 (10 + (a+b) G)/(c G^3)``; times dG/dnu.
    """
    g, dg = _contact_group(nu, nu_c) if group is None else group
    return prefactor * (-5.0 * (10.0 + (a + b) * g) / (c * g**3)) * dg


def viscosity_correction(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """J(e, nu) of the shear viscosity, footnote 2 of the letter. Dimensionless."""
    e = restitution
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    num = (5.0 + 2.0 * (1.0 + e) * (3.0 * e - 1.0) * g) * (5.0 + 4.0 * (1.0 + e) * g)
    den = (24.0 - 6.0 * (1.0 - e) ** 2 - 5.0 * (1.0 - e**2)) * g**2
    return (1.0 + e) / 2.0 + np.pi / 32.0 * num / den


def conductivity_correction(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """M(e, nu) of the conductivity (Garzo & Dufty 1999, c* = 0). Dimensionless."""
    e = restitution
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    num = (5.0 + 3.0 * (1.0 + e) ** 2 * (2.0 * e - 1.0) * g) * (5.0 + 6.0 * (1.0 + e) * g)
    den = (1.0 + e) * (9.0 + 7.0 * e) * g**2
    return (1.0 + e) / 2.0 + np.pi / 16.0 * num / den


def viscosity_correction_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """dJ/dnu of :func:`viscosity_correction`. Dimensionless.

    With a = 2(1+e)(3e-1), b = 4(1+e), c = 24 - 6(1-e)^2 - 5(1-e^2):
    ``dJ/dnu = -(pi/32) 5 (10 + (a+b) G) / (c G^3) dG/dnu``, dG/dnu = g0 + nu g0'.
    """
    e = restitution
    return _correction_derivative(nu, nu_c, np.pi / 32.0, 2.0 * (1.0 + e) * (3.0 * e - 1.0),
                                  4.0 * (1.0 + e),
                                  24.0 - 6.0 * (1.0 - e) ** 2 - 5.0 * (1.0 - e**2), group)


def conductivity_correction_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """dM/dnu of :func:`conductivity_correction`. Dimensionless.

    With a = 3(1+e)^2(2e-1), b = 6(1+e), c = (1+e)(9+7e):
    ``dM/dnu = -(pi/16) 5 (10 + (a+b) G) / (c G^3) dG/dnu``, dG/dnu = g0 + nu g0'.
    """
    e = restitution
    return _correction_derivative(nu, nu_c, np.pi / 16.0,
                                  3.0 * (1.0 + e) ** 2 * (2.0 * e - 1.0), 6.0 * (1.0 + e),
                                  (1.0 + e) * (9.0 + 7.0 * e), group)


# --- dimensionless factors ---------------------------------------------------


def pressure_factor(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """p / (rho_p T) = nu (1 + 2 (1+e) nu g0). Dimensionless."""
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    return nu * (1.0 + 2.0 * (1.0 + restitution) * g)


def shear_viscosity_factor(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """eta / (rho_p d T^(1/2)) = 8 J nu G / (5 sqrt(pi)), Eq. 3 of the letter."""
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    return 8.0 * viscosity_correction(nu, restitution, nu_c, g=g) * nu * g / (5.0 * SQRT_PI)


def bulk_viscosity_factor(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """lambda / (rho_p d T^(1/2)) = 4 (1+e) nu G / (3 sqrt(pi))."""
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    return 4.0 * (1.0 + restitution) * nu * g / (3.0 * SQRT_PI)


def conductivity_factor(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """kappa / (rho_p d T^(1/2)) = 4 M nu G / sqrt(pi)."""
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    return 4.0 * conductivity_correction(nu, restitution, nu_c, g=g) * nu * g / SQRT_PI


def dissipation_factor(nu, restitution: float, nu_c: float = 0.67, *, g=None):
    """Gamma d / (rho_p T^(3/2)) = 12 (1 - e^2) nu G / sqrt(pi)."""
    g = nu * radial_distribution(nu, nu_c) if g is None else g
    return 12.0 * (1.0 - restitution**2) * nu * g / SQRT_PI


def density_heat_flux_factor(nu, restitution: float, nu_c: float = 0.67):
    """f5 of the optional heat flux ``-rho_p d f5 T^(3/2) grad nu`` (Garzo & Dufty, c* = 0).

    ``f5 = 25 sqrt(pi) mu* / (128 nu)`` with the reduced coefficient of
    Garzo & Dufty (1999) at c* = 0 (docs/physics.md section 4), G = nu g0:

    ``mu* = 48 (1-e) (1 + 1.2 (1+e) G) / (g0 (1+e) (19-3e))
    * [(40/3) (1 + nu g0') (1 + 0.6 (1+e)^2 (2e-1) G) / (9+7e)
    - 0.8 e (1+e) G (1 + nu g0'/2)]``.

    Vanishes for e = 1.  Dimensionless.
    """
    e = restitution
    g0 = radial_distribution(nu, nu_c)
    dg0 = radial_distribution_derivative(nu, nu_c)
    g = nu * g0
    lead = (1.0 + 1.2 * (1.0 + e) * g) * 48.0 * (1.0 - e) / (g0 * (1.0 + e) * (19.0 - 3.0 * e))
    bracket = (40.0 / 3.0) * (1.0 + nu * dg0) * (
        1.0 + 0.6 * (1.0 + e) ** 2 * (2.0 * e - 1.0) * g
    ) / (9.0 + 7.0 * e) - 0.8 * e * (1.0 + e) * g * (1.0 + nu * dg0 / 2.0)
    return 25.0 * SQRT_PI / (128.0 * nu) * lead * bracket


# --- volume-fraction derivatives of the factors --------------------------------
# d/dnu of the factors above, analytic (G = nu g0, G' = dG/dnu = g0 + nu g0').


def pressure_factor_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """d/dnu of :func:`pressure_factor`: 1 + 4(1+e) nu g0 + 2(1+e) nu^2 g0'
    = 1 + 2(1+e) (G + nu G'). Dimensionless."""
    nu = np.asarray(nu, dtype=float)
    g, dg = _contact_group(nu, nu_c) if group is None else group
    return 1.0 + 2.0 * (1.0 + restitution) * (g + nu * dg)


def shear_viscosity_factor_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """d/dnu of :func:`shear_viscosity_factor`: 8 [J' nu G + J (G + nu G')] / (5 sqrt(pi)).

    Dimensionless (J' = :func:`viscosity_correction_derivative`).
    """
    nu = np.asarray(nu, dtype=float)
    g, dg = _contact_group(nu, nu_c) if group is None else group
    j = viscosity_correction(nu, restitution, nu_c, g=g)
    dj = viscosity_correction_derivative(nu, restitution, nu_c, group=(g, dg))
    return 8.0 * (dj * nu * g + j * (g + nu * dg)) / (5.0 * SQRT_PI)


def bulk_viscosity_factor_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """d/dnu of :func:`bulk_viscosity_factor`: 4 (1+e) (G + nu G') / (3 sqrt(pi)). Dimensionless."""
    nu = np.asarray(nu, dtype=float)
    g, dg = _contact_group(nu, nu_c) if group is None else group
    return 4.0 * (1.0 + restitution) * (g + nu * dg) / (3.0 * SQRT_PI)


def conductivity_factor_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """d/dnu of :func:`conductivity_factor`: 4 [M' nu G + M (G + nu G')] / sqrt(pi).

    Dimensionless (M' = :func:`conductivity_correction_derivative`).
    """
    nu = np.asarray(nu, dtype=float)
    g, dg = _contact_group(nu, nu_c) if group is None else group
    m = conductivity_correction(nu, restitution, nu_c, g=g)
    dm = conductivity_correction_derivative(nu, restitution, nu_c, group=(g, dg))
    return 4.0 * (dm * nu * g + m * (g + nu * dg)) / SQRT_PI


def dissipation_factor_derivative(nu, restitution: float, nu_c: float = 0.67, *, group=None):
    """d/dnu of :func:`dissipation_factor`: 12 (1 - e^2) (G + nu G') / sqrt(pi). Dimensionless."""
    nu = np.asarray(nu, dtype=float)
    g, dg = _contact_group(nu, nu_c) if group is None else group
    return 12.0 * (1.0 - restitution**2) * (g + nu * dg) / SQRT_PI


def density_heat_flux_factor_derivative(nu, restitution: float, nu_c: float = 0.67):
    """d/dnu of :func:`density_heat_flux_factor` f5. Dimensionless.

    f5 = 25 sqrt(pi) L B / (128 nu) with the two factors of mu*,
    ``L = C (1 + 1.2 (1+e) G)/g0``, C = 48 (1-e)/((1+e)(19-3e)), and the
    bracket ``B = (40/3)(1 + h)(1 + q G)/(9+7e) - 0.8 e (1+e) G (1 + h/2)``,
    h = nu g0', q = 0.6 (1+e)^2 (2e-1); so
    ``f5' = 25 sqrt(pi)/128 [(L' B + L B')/nu - L B/nu^2]`` with
    ``L' = C [1.2 (1+e) G' g0 - (1 + 1.2 (1+e) G) g0'] / g0^2``,
    ``B' = (40/3)[h' (1 + q G) + (1 + h) q G']/(9+7e)
    - 0.8 e (1+e) [G' (1 + h/2) + G h'/2]``, h' = g0' + nu g0''
    (needs :func:`radial_distribution_second_derivative`).  Zero for e = 1.
    """
    e = restitution
    nu = np.asarray(nu, dtype=float)
    g0 = radial_distribution(nu, nu_c)
    dg0 = radial_distribution_derivative(nu, nu_c)
    d2g0 = radial_distribution_second_derivative(nu, nu_c)
    g, dg = nu * g0, g0 + nu * dg0
    h, dh = nu * dg0, dg0 + nu * d2g0
    c_lead = 48.0 * (1.0 - e) / ((1.0 + e) * (19.0 - 3.0 * e))
    k = 1.2 * (1.0 + e)
    lead = c_lead * (1.0 + k * g) / g0
    dlead = c_lead * (k * dg * g0 - (1.0 + k * g) * dg0) / g0**2
    q = 0.6 * (1.0 + e) ** 2 * (2.0 * e - 1.0)
    r = 0.8 * e * (1.0 + e)
    bracket = (40.0 / 3.0) * (1.0 + h) * (1.0 + q * g) / (9.0 + 7.0 * e) \
        - r * g * (1.0 + h / 2.0)
    dbracket = (40.0 / 3.0) * (dh * (1.0 + q * g) + (1.0 + h) * q * dg) / (9.0 + 7.0 * e) \
        - r * (dg * (1.0 + h / 2.0) + g * dh / 2.0)
    return 25.0 * SQRT_PI / 128.0 * ((dlead * bracket + lead * dbracket) / nu
                                      - lead * bracket / nu**2)


# --- dimensional coefficients ------------------------------------------------


def pressure(nu, temperature, material: Material):
    """Particle pressure p = rho_p nu (1 + 2(1+e) G) T [Pa]."""
    return material.density * temperature * pressure_factor(
        nu, material.restitution, material.nu_c
    )


def _transport_scale(temperature, material: Material):
    """rho_p d T^(1/2), the scale of eta, lambda and kappa [kg/(m s)]."""
    return material.density * material.diameter * np.sqrt(temperature)


def shear_viscosity(nu, temperature, material: Material):
    """Shear viscosity eta, Eq. 3 of the letter [Pa s]."""
    m = material
    return _transport_scale(temperature, m) * shear_viscosity_factor(nu, m.restitution, m.nu_c)


def bulk_viscosity(nu, temperature, material: Material):
    """Bulk viscosity lambda [Pa s]."""
    m = material
    return _transport_scale(temperature, m) * bulk_viscosity_factor(nu, m.restitution, m.nu_c)


def conductivity(nu, temperature, material: Material):
    """Conductivity of granular temperature kappa [kg/(m s)]."""
    m = material
    return _transport_scale(temperature, m) * conductivity_factor(nu, m.restitution, m.nu_c)


def density_gradient_heat_coefficient(nu, temperature, material: Material):
    """mu = rho_p d f5 T^(3/2) of the optional heat flux ``-mu grad nu`` [kg m/s^3]."""
    m = material
    return (m.density * m.diameter * temperature**1.5
            * density_heat_flux_factor(nu, m.restitution, m.nu_c))


def collisional_dissipation(nu, temperature, material: Material):
    """Rate of collisional dissipation Gamma per unit volume [W/m^3]."""
    return (
        material.density
        * temperature**1.5
        / material.diameter
        * dissipation_factor(nu, material.restitution, material.nu_c)
    )


# --- volume-fraction derivatives of the dimensional coefficients ---------------


def density_gradient_heat_coefficient_slope(nu, temperature, material: Material):
    """d mu/d nu at fixed T of :func:`density_gradient_heat_coefficient` [kg m/s^3]."""
    m = material
    return (m.density * m.diameter * temperature**1.5
            * density_heat_flux_factor_derivative(nu, m.restitution, m.nu_c))


def kinetic_coefficients(nu, temperature, material: Material,
                         slopes: bool = False) -> dict[str, np.ndarray]:
    """p [Pa], eta, lambda [Pa s], kappa [kg/(m s)] and Gamma [W/m^3] at once (g0
    evaluated once; the same values as the functions above); with ``slopes`` also their
    d/dnu at fixed T as ``d_pressure``, ``d_shear_viscosity``, ... (g0' evaluated once)."""
    m = material
    e, nu_c = m.restitution, m.nu_c
    g0 = radial_distribution(nu, nu_c)
    g = nu * g0
    transport = _transport_scale(temperature, m)
    out = {
        "pressure": m.density * temperature * pressure_factor(nu, e, nu_c, g=g),
        "shear_viscosity": transport * shear_viscosity_factor(nu, e, nu_c, g=g),
        "bulk_viscosity": transport * bulk_viscosity_factor(nu, e, nu_c, g=g),
        "conductivity": transport * conductivity_factor(nu, e, nu_c, g=g),
        "dissipation": m.density * temperature**1.5 / m.diameter * dissipation_factor(
            nu, e, nu_c, g=g),
    }
    if slopes:
        group = (g, g0 + nu * radial_distribution_derivative(nu, nu_c))
        out.update({
            "d_pressure": m.density * temperature * pressure_factor_derivative(
                nu, e, nu_c, group=group),
            "d_shear_viscosity": transport * shear_viscosity_factor_derivative(
                nu, e, nu_c, group=group),
            "d_bulk_viscosity": transport * bulk_viscosity_factor_derivative(
                nu, e, nu_c, group=group),
            "d_conductivity": transport * conductivity_factor_derivative(
                nu, e, nu_c, group=group),
            "d_dissipation": m.density * temperature**1.5 / m.diameter
            * dissipation_factor_derivative(nu, e, nu_c, group=group),
        })
    return out
