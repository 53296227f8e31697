"""phi, psi against the Fig. 2 caption; Eq. 10 invariants; S, director, theta."""

import numpy as np
import pytest

from granular_fv.physics.orientation import (
    PHI_FIT_OBLATE,
    PHI_FIT_PROLATE,
    PSI_FIT,
    OrientationParameters,
    alignment,
    alignment_parameter_fit,
    alignment_parameter_form,
    check_orientation,
    orientation_rate,
    orientation_rate_jacobian,
    relaxation_parameter_fit,
    relaxation_parameter_fit_derivative,
    relaxation_parameter_form,
)
from granular_fv.physics.tensors import pack_orientation, simple_shear_gradient, unpack_orientation


def test_phi_caption_values():
    assert alignment_parameter_fit(0.0) == pytest.approx(0.75 * np.arctan(0.05), rel=1e-15)
    assert alignment_parameter_fit(0.0) == pytest.approx(0.0375, abs=5e-5)
    assert alignment_parameter_fit(0.5) == pytest.approx(
        0.75 * np.arctan(4.0 * 0.5**1.4 + 0.05), rel=1e-15)
    assert alignment_parameter_fit(-0.5) == pytest.approx(
        0.75 * np.arctan(-6.8 * 0.5**2.5 + 0.05), rel=1e-15)
    r = np.linspace(-0.8, 0.8, 33)
    phi = alignment_parameter_fit(r)
    assert np.all(np.diff(phi) > 0)  # monotonic
    assert np.all(np.abs(phi) < 0.75 * np.pi / 2)  # bounded by a1 pi/2


def test_psi_caption_values():
    assert relaxation_parameter_fit(0.5, 0.6) == pytest.approx(
        0.2 * 0.5**-3.5 * 0.4**2.55, rel=1e-15)
    assert relaxation_parameter_fit(0.3, -0.6) == relaxation_parameter_fit(0.3, 0.6)  # even
    assert relaxation_parameter_fit(0.4, 0.0) > relaxation_parameter_fit(0.5, 0.0)  # falls in nu


def random_orientation(rng, n=8):
    """Orientation tensors of random rod ensembles: PSD with unit trace."""
    out = []
    for _ in range(n):
        k = rng.normal(size=(50, 3)) * rng.uniform(0.1, 2.0, size=3)
        k /= np.linalg.norm(k, axis=1)[:, None]
        out.append(np.einsum("ni,nj->ij", k, k) / len(k))
    return np.array(out)


def test_pack_unpack_round_trip_and_trace():
    rng = np.random.default_rng(1)
    a = random_orientation(rng)
    assert np.allclose(unpack_orientation(pack_orientation(a)), a, atol=1e-15)
    assert np.allclose(np.trace(unpack_orientation(pack_orientation(a)), axis1=1, axis2=2),
                       1.0, atol=1e-15)


def test_rate_is_traceless_and_symmetric():
    rng = np.random.default_rng(2)
    a = random_orientation(rng)
    l = rng.normal(size=(len(a), 3, 3))
    rate = orientation_rate(a, l, 0.3, 1e-3, 0.6, 0.2)
    assert np.allclose(np.trace(rate, axis1=1, axis2=2), 0.0, atol=1e-12)
    assert np.allclose(rate, np.swapaxes(rate, 1, 2), atol=1e-12)


def test_jacobian_is_exact_derivative():
    """J(E) against central differences of Eq. 10 (exact: the rate is quadratic in A)
    and the quadratic remainder R(A + E) - R(A) - J(E) = -2 phi (E:D) E."""
    rng = np.random.default_rng(5)
    a = random_orientation(rng)
    l = rng.normal(size=(len(a), 3, 3))
    temp = rng.uniform(0.1, 1.0, len(a))
    e = rng.normal(size=(4, 3, 3))
    e = e + np.swapaxes(e, 1, 2)
    phi, psi, d = 0.6, 0.3, 1e-2
    jac = orientation_rate_jacobian(a, l, temp, d, phi, psi, e)
    assert jac.shape == (len(a), 4, 3, 3)
    rate = lambda x: orientation_rate(x, l[:, None], temp[:, None], d, phi, psi)  # noqa: E731
    central = 0.5 * (rate(a[:, None] + e) - rate(a[:, None] - e))
    assert np.max(np.abs(jac - central)) < 1e-11 * np.max(np.abs(central))
    dd = 0.5 * (l + np.swapaxes(l, 1, 2))
    quad = -2 * phi * np.einsum("cij,nij->nc", e, dd)[..., None, None] * e
    remainder = rate(a[:, None] + e) - rate(a[:, None]) - jac
    assert np.max(np.abs(remainder - quad)) < 1e-11 * np.max(np.abs(quad))


def test_affine_rod_limit():
    """phi = 1, psi = 0: a single rod k convected by L obeys dk/dt = L k - (k.L k) k.

    Then A = k k has dA/dt = W A - A W + A D + D A - 2 (A:D) A exactly (Jeffery, r -> inf).
    """
    rng = np.random.default_rng(3)
    k = rng.normal(size=3)
    k /= np.linalg.norm(k)
    l = rng.normal(size=(3, 3))
    dk = l @ k - (k @ l @ k) * k
    expected = np.outer(dk, k) + np.outer(k, dk)
    got = orientation_rate(np.outer(k, k), l, 1.0, 1.0, 1.0, 0.0)
    assert np.allclose(got, expected, atol=1e-13)


def test_rotation_only_rotates():
    """Pure rotation (phi = psi = 0) keeps the eigenvalues of A."""
    a = unpack_orientation(np.array([0.6, 0.3, 0.1, 0.0, 0.0]))
    l = simple_shear_gradient(1.0) - simple_shear_gradient(1.0).T  # rigid rotation
    rate = orientation_rate(a, l, 1.0, 1.0, 0.0, 0.0)
    lam, vec = np.linalg.eigh(a)
    # d lambda_i / dt = v_i . rate . v_i = 0
    assert np.allclose(np.einsum("ji,jk,ki->i", vec, rate, vec), 0.0, atol=1e-14)


def test_alignment_measure_director_angle():
    iso = np.eye(3) / 3
    s, _, _ = alignment(iso)
    assert s == pytest.approx(0.0, abs=1e-15)
    ang = np.radians(30.0)
    u = np.array([np.cos(ang), np.sin(ang), 0.0])
    s, d, theta = alignment(np.outer(u, u))
    assert s == pytest.approx(1.0, abs=1e-14)
    assert theta == pytest.approx(30.0, abs=1e-12)
    assert abs(d @ u) == pytest.approx(1.0, abs=1e-14)
    # theta in (-90, 90]: a director along y reads 90, along -30 deg reads -30
    assert alignment(np.diag([0.0, 1.0, 0.0]))[2] == pytest.approx(90.0)
    v = np.array([np.cos(-ang), np.sin(-ang), 0.0])
    assert alignment(np.outer(v, v))[2] == pytest.approx(-30.0, abs=1e-12)


def test_check_orientation():
    assert check_orientation(np.eye(3) / 3) is None
    assert "tr A" in check_orientation(np.eye(3) / 2)
    assert check_orientation(unpack_orientation(np.array([0.5, 0.5, 0.6, 0.0, 0.0]))) == \
        "A is not positive semi-definite (eigenvalue -0.1)"
    assert check_orientation(np.full((3, 3), np.nan)) == "A is not finite"
    skew = np.eye(3) / 3
    skew[0, 1] = 1e-6
    assert "not symmetric" in check_orientation(skew)
    # the default tolerance is the shared one; callers may pass a stricter one
    nearly = np.diag([0.5, 0.5 + 1e-10, -1e-10])
    assert check_orientation(nearly) is None
    assert "positive semi-definite" in check_orientation(nearly, tol=1e-12)


def richardson_derivative(f, x, h=1e-3):
    """Central differences of f, twice Richardson-extrapolated (error O(h^6))."""
    d1 = lambda h: (f(x + h) - f(x - h)) / (2 * h)  # noqa: E731
    d2 = lambda h: (4 * d1(h / 2) - d1(h)) / 3  # noqa: E731
    return (16 * d2(h / 2) - d2(h)) / 15


@pytest.mark.parametrize("r_g", [-0.6, 0.0, 0.3, 0.8])
def test_relaxation_fit_derivative(r_g):
    nu = np.array([0.2, 0.3, 0.45, 0.6])
    for h in (1e-3, 3e-4):
        fd = richardson_derivative(lambda n: relaxation_parameter_fit(n, r_g), nu, h)
        np.testing.assert_allclose(relaxation_parameter_fit_derivative(nu, r_g), fd, rtol=1e-8)
    # by hand: d/dnu of b1 nu^b2 (1 - |r|)^b3 = b2 psi / nu
    assert relaxation_parameter_fit_derivative(0.3, r_g) == pytest.approx(
        -3.5 * relaxation_parameter_fit(0.3, r_g) / 0.3, rel=1e-14)


def test_orientation_parameters_relaxation_derivative():
    nu = np.array([0.25, 0.5])
    fitted = OrientationParameters()
    np.testing.assert_array_equal(fitted.relaxation_derivative(nu, 0.4),
                                  relaxation_parameter_fit_derivative(nu, 0.4))
    constant = OrientationParameters(phi=0.3, psi=0.7).relaxation_derivative(nu, 0.4)
    assert constant.shape == nu.shape and np.all(constant == 0.0)
    assert np.shape(OrientationParameters(psi=0.7).relaxation_derivative(0.3, 0.0)) == ()


def test_parametrised_forms_hold_the_fits():
    r = np.linspace(-0.8, 0.8, 17)
    nu = np.linspace(0.2, 0.6, 17)
    np.testing.assert_array_equal(
        alignment_parameter_form(r, PHI_FIT_PROLATE, PHI_FIT_OBLATE), alignment_parameter_fit(r))
    np.testing.assert_array_equal(relaxation_parameter_form(nu, r, PSI_FIT),
                                  relaxation_parameter_fit(nu, r))
    # r_g = 0 counts as prolate
    assert alignment_parameter_form(0.0, (1.0, 1.0, 1.0, 0.5), (2.0, 1.0, 1.0, 0.5)) == \
        pytest.approx(np.arctan(0.5), rel=1e-15)


def test_jacobian_with_one_phi_per_point():
    rng = np.random.default_rng(7)
    a = random_orientation(rng, 5)
    l = rng.normal(size=(5, 3, 3))
    phi, psi = rng.uniform(-0.8, 0.8, 5), rng.uniform(0.1, 1.0, 5)
    e = rng.normal(size=(3, 3, 3))
    batch = orientation_rate_jacobian(a, l, 0.5, 1e-2, phi, psi, e)
    for i in range(5):
        one = orientation_rate_jacobian(a[i], l[i], 0.5, 1e-2, phi[i], psi[i], e)
        np.testing.assert_allclose(batch[i], one, rtol=0, atol=1e-12 * np.max(np.abs(one)))
