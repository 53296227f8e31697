"""Closures against hand values (spot values of docs/physics.md section 4), analytic
limits, and their analytic volume-fraction derivatives."""

import numpy as np
import pytest

from granular_fv.physics import closures as c
from granular_fv.physics.material import Material

E = 0.95


@pytest.mark.parametrize("nu, g0, j, m", [(0.3, 2.478, 1.8210, 2.9894),
                                          (0.5, 9.534, 1.2805, 1.9032)])
def test_spot_values(nu, g0, j, m):
    assert c.radial_distribution(nu, 0.67) == pytest.approx(g0, abs=5e-4)
    assert c.viscosity_correction(nu, E, 0.67) == pytest.approx(j, abs=5e-5)
    assert c.conductivity_correction(nu, E, 0.67) == pytest.approx(m, abs=5e-5)


def test_radial_distribution_hand_values():
    # nu <= 0.4: Carnahan-Starling, by hand at nu = 0.2: 1.8 / (2 * 0.512)
    assert c.radial_distribution(0.2) == pytest.approx(1.8 / 1.024, rel=1e-14)
    # continuous at 0.4, diverges like 2/(nu_c - nu) at nu_c
    below, above = c.radial_distribution(0.4 - 1e-12), c.radial_distribution(0.4 + 1e-12)
    assert above == pytest.approx(below, rel=1e-9)
    gap = 1e-7
    assert c.radial_distribution(0.67 - gap) * gap == pytest.approx(2.0, rel=1e-5)
    assert np.isnan(c.radial_distribution(0.67))


def test_radial_distribution_derivative_matches_finite_difference():
    for nu in (0.1, 0.3, 0.45, 0.55, 0.65):
        h = 1e-6
        fd = (c.radial_distribution(nu + h) - c.radial_distribution(nu - h)) / (2 * h)
        assert c.radial_distribution_derivative(nu) == pytest.approx(fd, rel=1e-7)
    # the derivative jumps at 0.4 by 2/(nu_c - 0.4)^2 from the x * 2/(nu_c - nu) term
    jump = c.radial_distribution_derivative(0.4 + 1e-12) - c.radial_distribution_derivative(0.4)
    assert jump == pytest.approx(2 / (0.27 * 0.27), rel=1e-6)


def test_dilute_elastic_limits():
    """e = 1, nu -> 0: Chapman-Enskog eta = 5 sqrt(pi)/96 rho d T^1/2, kappa = 25 sqrt(pi)/128."""
    mat = Material(density=2.0, diameter=0.3, restitution=1.0)
    nu, temp = 1e-7, 4.0
    scale = mat.density * mat.diameter * np.sqrt(temp)
    assert c.shear_viscosity(nu, temp, mat) / scale == pytest.approx(5 * np.sqrt(np.pi) / 96,
                                                                      rel=1e-5)
    assert c.conductivity(nu, temp, mat) / scale == pytest.approx(25 * np.sqrt(np.pi) / 128,
                                                                   rel=1e-5)
    assert c.collisional_dissipation(0.3, temp, mat) == 0.0
    assert c.density_heat_flux_factor(0.3, 1.0) == 0.0
    # ideal gas pressure in the dilute limit
    assert c.pressure(nu, temp, mat) == pytest.approx(mat.density * nu * temp, rel=1e-5)


def test_dimensional_coefficients_by_hand():
    mat = Material(density=2500.0, diameter=1e-3, restitution=E)
    nu, temp = 0.3, 0.01
    g = nu * 2.478134110787172
    rho_d_sqrt_t = 2500.0 * 1e-3 * 0.1
    sp = np.sqrt(np.pi)
    assert c.pressure(nu, temp, mat) == pytest.approx(2500 * nu * (1 + 2 * 1.95 * g) * temp,
                                                      rel=1e-12)
    assert c.shear_viscosity(nu, temp, mat) == pytest.approx(
        8 * 1.8210325631 * nu * g / (5 * sp) * rho_d_sqrt_t, rel=1e-9)
    assert c.bulk_viscosity(nu, temp, mat) == pytest.approx(
        4 * 1.95 * nu * g / (3 * sp) * rho_d_sqrt_t, rel=1e-12)
    assert c.conductivity(nu, temp, mat) == pytest.approx(
        4 * 2.9894227894 * nu * g / sp * rho_d_sqrt_t, rel=1e-9)
    assert c.collisional_dissipation(nu, temp, mat) == pytest.approx(
        12 * (1 - E**2) * nu * g / sp * 2500 * temp**1.5 / 1e-3, rel=1e-12)


def test_density_heat_flux_factor_by_hand():
    """f5 at nu = 0.3 (Carnahan-Starling branch), e = 0.95, evaluated step by step."""
    nu, e = 0.3, 0.95
    g0 = 1.7 / (2 * 0.7**3)
    dg0 = (5 - 0.6) / (2 * 0.7**4)
    g = nu * g0
    mu = (1 + 1.2 * 1.95 * g) * 48 * 0.05 / (g0 * 1.95 * (19 - 2.85)) * (
        40 / 3 * (1 + nu * dg0) * (1 + 0.6 * 1.95**2 * 0.9 * g) / (9 + 6.65)
        - 0.8 * e * 1.95 * g * (1 + nu * dg0 / 2))
    assert c.density_heat_flux_factor(nu, e) == pytest.approx(25 * np.sqrt(np.pi) / 38.4 * mu,
                                                              rel=1e-12)


# --- analytic d/dnu against Richardson-extrapolated central differences ---------

NU_C = 0.67
# both sides of the switch at nu = 0.4 (g0' jumps there) and up to 0.6; the
# stencils (x +- 1e-3) stay on one side
NU_POINTS = np.array([0.05, 0.15, 0.3, 0.38, 0.42, 0.5, 0.55, 0.6])
FACTORS = ["viscosity_correction", "conductivity_correction", "pressure_factor",
           "shear_viscosity_factor", "bulk_viscosity_factor", "conductivity_factor",
           "dissipation_factor", "density_heat_flux_factor"]


def richardson_derivative(f, x, h):
    """Central differences of f, twice Richardson-extrapolated (error O(h^6))."""
    d1 = lambda h: (f(x + h) - f(x - h)) / (2 * h)  # noqa: E731
    d2 = lambda h: (4 * d1(h / 2) - d1(h)) / 3  # noqa: E731
    return (16 * d2(h / 2) - d2(h)) / 15


@pytest.mark.parametrize("h", [1e-3, 3e-4])
def test_radial_distribution_second_derivative(h):
    fd = richardson_derivative(lambda n: c.radial_distribution_derivative(n, NU_C), NU_POINTS, h)
    np.testing.assert_allclose(c.radial_distribution_second_derivative(NU_POINTS, NU_C), fd,
                               rtol=1e-8)
    # Carnahan-Starling by hand at nu = 0.2: 3 (3 - 0.2)/0.8^5
    assert c.radial_distribution_second_derivative(0.2) == pytest.approx(8.4 / 0.8**5,
                                                                         rel=1e-14)


@pytest.mark.parametrize("name", FACTORS)
@pytest.mark.parametrize("e", [0.8, 0.95])
@pytest.mark.parametrize("h", [1e-3, 3e-4])
def test_factor_derivatives(name, e, h):
    f, df = getattr(c, name), getattr(c, name + "_derivative")
    fd = richardson_derivative(lambda n: f(n, e, NU_C), NU_POINTS, h)
    np.testing.assert_allclose(df(NU_POINTS, e, NU_C), fd, rtol=1e-8)
    # scalars in, scalars out, with the same value as in an array
    assert np.shape(df(0.3, e, NU_C)) == ()
    assert df(0.3, e, NU_C) == pytest.approx(df(NU_POINTS, e, NU_C)[2], rel=1e-14)


def test_factor_derivatives_accept_restitution_arrays():
    e = np.array([0.8, 0.95, 1.0])
    nu = np.array([0.3, 0.45, 0.5])
    for name in FACTORS:
        df = getattr(c, name + "_derivative")
        np.testing.assert_allclose(df(nu, e, NU_C),
                                   [df(n, float(r), NU_C) for n, r in zip(nu, e, strict=True)],
                                   rtol=1e-14)
    assert c.density_heat_flux_factor_derivative(0.3, 1.0) == 0.0
    assert c.dissipation_factor_derivative(0.3, 1.0) == 0.0


def test_pressure_factor_derivative_by_hand():
    """nu = 0.3, e = 0.95 (Carnahan-Starling): 1 + 4(1+e) nu g0 + 2(1+e) nu^2 g0'."""
    g0 = 1.7 / (2 * 0.7**3)
    dg0 = 4.4 / (2 * 0.7**4)
    expected = 1 + 4 * 1.95 * 0.3 * g0 + 2 * 1.95 * 0.09 * dg0
    assert c.pressure_factor_derivative(0.3, 0.95) == pytest.approx(expected, rel=1e-14)
    # and d(bulk)/dnu = 4 (1+e)/(3 sqrt(pi)) (2 nu g0 + nu^2 g0')
    assert c.bulk_viscosity_factor_derivative(0.3, 0.95) == pytest.approx(
        4 * 1.95 / (3 * np.sqrt(np.pi)) * (0.6 * g0 + 0.09 * dg0), rel=1e-14)
