"""Eq. 4 of the letter: limits, Eq. 8, Eq. 11, Eq. 7."""

import numpy as np
import pytest

from granular_fv.physics.stress import simple_shear_stress, stress, stress_working
from granular_fv.physics.tensors import kinematics, simple_shear_gradient, unpack_orientation

ETA, LAM, P, G = 0.7, 0.3, 5.0, 2.0


def shear_d():
    return kinematics(simple_shear_gradient(G))[0]


def test_isotropic_orientation_gives_sphere_stress():
    d = kinematics(np.arange(9.0).reshape(3, 3) / 7)[0]
    sigma = stress(d, np.eye(3) / 3, P, ETA, LAM, 1.0)
    dev = d - np.trace(d) / 3 * np.eye(3)
    assert np.allclose(sigma, (P - LAM * np.trace(d)) * np.eye(3) - 2 * ETA * dev, atol=1e-14)


def test_alpha_zero_blind_to_orientation():
    d = shear_d()
    a = unpack_orientation(np.array([0.8, 0.1, 0.2, 0.05, 0.0]))
    iso = np.eye(3) / 3
    assert np.array_equal(stress(d, a, P, ETA, LAM, 0.0), stress(d, iso, P, ETA, LAM, 0.0))


def test_eq11_matches_eq4_in_simple_shear():
    a = unpack_orientation(np.array([0.55, 0.2, 0.15, 0.02, -0.03]))
    tau = -stress(shear_d(), a, P, ETA, LAM, 0.8)[0, 1]
    assert tau == pytest.approx(simple_shear_stress(ETA, G, a, 0.8), rel=1e-14)


def test_fully_aligned_gives_eq8():
    """Grains along the streamlines (A = e_x e_x): tau = eta gamma_dot (1 - alpha)."""
    a = np.diag([1.0, 0.0, 0.0])
    for alpha in (0.0, 0.4, 1.0):
        tau = -stress(shear_d(), a, P, ETA, LAM, alpha)[0, 1]
        assert tau == pytest.approx(ETA * G * (1 - alpha), abs=1e-14)


def test_stress_trace_is_pressure_and_working_nonnegative_in_shear():
    rng = np.random.default_rng(4)
    for _ in range(20):
        k = rng.normal(size=(30, 3))
        k /= np.linalg.norm(k, axis=1)[:, None]
        a = k.T @ k / 30
        sigma = stress(shear_d(), a, P, ETA, LAM, 1.0)
        assert np.trace(sigma) / 3 == pytest.approx(P, rel=1e-13)  # tr D = 0
        assert stress_working(sigma, shear_d()) >= 0.0  # Eq. 7 for alpha <= 1 in shear
