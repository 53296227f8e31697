"""Stress tensor of the generalised kinetic theory, Eq. 4 of the letter.

Compressive stress is positive; tau = -sigma_xy.  Conventions: see
:mod:`granular_fv.physics.tensors`.
"""

from __future__ import annotations

import numpy as np

from granular_fv.physics.tensors import IDENTITY, deviator, double_dot


def stress(rate_of_deformation, a, pressure, shear_viscosity, bulk_viscosity, alpha):
    """Stress sigma [Pa], Eq. 4 of the letter.

    ``sigma = (p - lambda tr D) I - 2 eta [D' - 3 alpha (D'A' + A'D' - (2/3)(D':A') I)]``

    ``rate_of_deformation`` D [1/s] and ``a`` (A, dimensionless) are
    (..., 3, 3); p [Pa], eta and lambda [Pa s] broadcast over leading axes;
    alpha dimensionless (<= 1, Eq. 7).
    """
    d = np.asarray(rate_of_deformation, dtype=float)
    trd = np.trace(d, axis1=-2, axis2=-1)
    iso = (np.asarray(pressure) - np.asarray(bulk_viscosity) * trd)[..., None, None]
    eta = np.asarray(shear_viscosity)[..., None, None]
    return iso * IDENTITY - 2.0 * eta * viscous_bracket(deviator(d), deviator(a), alpha)


def viscous_bracket(d_dev, a_dev, alpha):
    """The bracket of Eq. 4, ``D' - 3 alpha (D'A' + A'D' - (2/3)(D':A') I)`` [1/s], of the
    deviators D' and A' (..., 3, 3): sigma = (p - lambda tr D) I - 2 eta (bracket)."""
    aniso = d_dev @ a_dev + a_dev @ d_dev - (2.0 / 3.0) * double_dot(d_dev, a_dev)[
        ..., None, None
    ] * IDENTITY
    return d_dev - 3.0 * alpha * aniso


def stress_working(sigma, rate_of_deformation):
    """Production of fluctuation energy by the stress, -sigma:D [W/m^3]."""
    return -double_dot(sigma, rate_of_deformation)


def simple_shear_stress(shear_viscosity, shear_rate, a, alpha):
    """tau = eta gamma_dot [1 - 3 alpha (A'_xx + A'_yy)], Eq. 11 of the letter [Pa]."""
    a = np.asarray(a, dtype=float)
    a_sum = a[..., 0, 0] + a[..., 1, 1] - 2.0 / 3.0
    return shear_viscosity * shear_rate * (1.0 - 3.0 * alpha * a_sum)
