"""Derived output fields (S, theta, p, tau, ...) from the state, any mesh."""

from __future__ import annotations

import numpy as np

from granular_fv.physics import closures
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import alignment
from granular_fv.physics.stress import stress, stress_working
from granular_fv.physics.tensors import kinematics, unpack_orientation

#: Below this S the orientation is isotropic and theta is undefined (written as NaN).
ISOTROPIC_ALIGNMENT = 1e-10


def derived_fields(nu, temperature, a_components, velocity_gradient, material: Material,
                   shear_rate: float, shear_stress=None,
                   normal_stress=None) -> dict[str, np.ndarray]:
    """Derived quantities at every point.

    ``nu`` and ``temperature`` [m^2/s^2] have shape (...); ``a_components``
    (..., 5); ``velocity_gradient`` L (..., 3, 3) [1/s]; ``shear_rate`` is the
    imposed or nominal gamma_dot [1/s] used for the dimensionless outputs;
    ``shear_stress``, when given, is the tau [Pa] to report (a finite-volume
    solution's, from its discrete momentum fluxes) instead of -sigma_xy of L;
    ``normal_stress`` likewise the sigma_yy [Pa] to report.
    """
    m = material
    nu = np.asarray(nu, dtype=float)
    temperature = np.asarray(temperature, dtype=float)
    a = unpack_orientation(a_components)
    d, _ = kinematics(velocity_gradient)
    p = closures.pressure(nu, temperature, m)
    sigma = stress(d, a, p, closures.shear_viscosity(nu, temperature, m),
                   closures.bulk_viscosity(nu, temperature, m), m.alpha)
    tau = -sigma[..., 0, 1] if shear_stress is None else np.asarray(shear_stress, dtype=float)
    s, _, theta = alignment(a)
    # the director of an isotropic A is undefined: theta is NaN there (S = 0 to round-off)
    theta = np.where(s > ISOTROPIC_ALIGNMENT, theta, np.nan)
    stress_scale = m.density * (m.diameter * shear_rate) ** 2
    return {
        "S": s,
        "theta": theta,
        "p": p,
        "tau": tau,
        "sigma_yy": sigma[..., 1, 1] if normal_stress is None else np.asarray(normal_stress,
                                                                             dtype=float),
        "production": stress_working(sigma, d),
        "dissipation": closures.collisional_dissipation(nu, temperature, m),
        "Tstar": temperature / (m.diameter * shear_rate) ** 2,
        "p_star": p / stress_scale,
        "tau_star": tau / stress_scale,
        "tau_over_p": tau / p,
        "viscosity_star": tau / (m.density * m.diameter * np.sqrt(temperature) * shear_rate),
    }
