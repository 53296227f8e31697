"""The model the calibration fits: steady Eq. 10 with prescribed T*, and Eq. 11.

In homogeneous simple shear the steady A of Eq. 10 depends on phi and on
``psi T*^(1/2)`` only, so units drop out: the solve uses d = 1, gamma_dot = 1,
T = T* (docs/physics.md, sections 3 and 6).
"""

from __future__ import annotations

import numpy as np

from granular_fv.physics import closures
from granular_fv.physics.invariants import orientation_admissible
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    alignment,
    orientation_rate,
    orientation_rate_jacobian,
)
from granular_fv.physics.stress import simple_shear_stress
from granular_fv.physics.tensors import simple_shear_gradient, unpack_orientation
from granular_fv.problems.homogeneous_shear import HomogeneousShear, SteadyStateError


def steady_orientation(phi, psi, tstar, tol: float = 1e-13, max_iter: int = 50,
                       chi: float = 0.0, form: str = "quadrature") -> np.ndarray:
    """Steady A of Eq. 10 in homogeneous simple shear with prescribed T*, row by row.

    ``phi``, ``psi`` (dimensionless) and ``tstar`` = T/(d gamma_dot)^2 are
    arrays (n,); ``chi``, ``form``: the mean shear's kicks in the relaxation
    (:mod:`~granular_fv.physics.shear_relaxation`); returns A as five components
    (n, 5).  Batched Newton on
    (A_xx, A_yy, A_xy) (A_xz = A_yz = 0 in simple shear) from the isotropic
    state, with the exact Jacobian of Eq. 10
    (:func:`granular_fv.physics.orientation.orientation_rate_jacobian`); rows
    that do not converge to an admissible A
    (:func:`granular_fv.physics.invariants.orientation_admissible`) are solved by
    :meth:`granular_fv.problems.homogeneous_shear.HomogeneousShear.steady_state`.
    """
    phi, psi, tstar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                            (phi, psi, tstar)))
    phi, psi, tstar = phi.ravel(), psi.ravel(), tstar.ravel()
    n = phi.size
    l = simple_shear_gradient(1.0)
    # A is affine in the unknowns x: A(x) = A(0) + sum_k x_k E_k
    directions = unpack_orientation(np.eye(5)[:3]) - unpack_orientation(np.zeros(5))
    rows, cols = (0, 1, 0), (0, 1, 1)  # the equations: (A_xx, A_yy, A_xy) of DA/Dt

    def orientation_of(x):
        a5 = np.zeros((n, 5))
        a5[:, :3] = x
        return unpack_orientation(a5)

    def rate(x):
        da = orientation_rate(orientation_of(x), l, tstar, 1.0, phi[:, None, None], psi, chi,
                              form)
        return da[:, rows, cols]

    x = np.tile([1 / 3, 1 / 3, 0.0], (n, 1))
    converged = np.zeros(n, bool)
    for _ in range(max_iter):
        f = rate(x)
        jac = orientation_rate_jacobian(orientation_of(x), l, tstar, 1.0, phi, psi,
                                        directions, chi, form)[:, :, rows, cols].swapaxes(1, 2)
        try:
            step = np.linalg.solve(jac, -f[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        x = x + step
        converged = np.max(np.abs(step), axis=1) < tol * 10 + 1e-15
        if np.all(np.max(np.abs(rate(x)), axis=1) < tol) or np.all(converged):
            break
    a5 = np.zeros((n, 5))
    a5[:, :3] = x
    resid = np.max(np.abs(rate(x)), axis=1)
    bad = ~((resid < 1e-10) & orientation_admissible(unpack_orientation(a5)))
    for i in np.flatnonzero(bad):
        problem = HomogeneousShear(Material(1.0, 1.0), OrientationParameters(
            phi[i], psi[i], shear_relaxation=chi, shear_relaxation_form=form), 0.5, 1.0,
            "prescribed", float(tstar[i]))
        try:
            a5[i] = problem.steady_state()[1]
        except SteadyStateError:
            a5[i] = np.nan
    return a5


def predicted_alignment(phi, psi, tstar, chi: float = 0.0, form: str = "quadrature"
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S, theta [deg], A5) of the steady Eq. 10 for each row."""
    a5 = steady_orientation(phi, psi, tstar, chi=chi, form=form)
    s, _, theta = alignment(unpack_orientation(a5))
    return s, theta, a5


def dimensionless_viscosity(nu, restitution, nu_c, a5, alpha) -> np.ndarray:
    """tau/(rho_p d T^(1/2) gamma_dot) of Eq. 11 with eta of Eq. 3 (closures).

    eta/(rho_p d T^(1/2)) is :func:`granular_fv.physics.closures.shear_viscosity_factor`
    and tau of Eq. 11 :func:`granular_fv.physics.stress.simple_shear_stress`.
    """
    eta = closures.shear_viscosity_factor(np.asarray(nu, dtype=float),
                                          np.asarray(restitution, dtype=float), nu_c)
    return simple_shear_stress(eta, 1.0, unpack_orientation(a5), alpha)


def wrap_degrees(d):
    """Angle difference in (-90, 90] degrees (a director has no sign)."""
    return (np.asarray(d) + 90.0) % 180.0 - 90.0



def balance_predictions(nu, r_g, restitution, phi, psi, alpha, nu_c, closure,
                        guesses=None, chi: float = 0.0, form: str = "quadrature"
                        ) -> dict[str, np.ndarray]:
    """Steady homogeneous shear in balance mode, row by row: T* from the energy balance
    with ``closure`` (:class:`~granular_fv.physics.energy_closure.EnergyClosure`), A from
    Eq. 10 with that T*; the product's prediction without a measured T.

    ``nu``, ``r_g``, ``restitution``, ``phi``, ``psi`` are arrays (n,) (phi, psi at
    each row's nu and r_g); ``guesses`` optional scaled start states (n, 6); ``chi``,
    ``form`` the mean shear's kicks in the relaxation of Eq. 10.  Returns
    ``Tstar``, ``S``, ``theta`` [deg], ``viscosity_star`` (Eq. 11) and ``A5`` (n, 5); a
    row without a steady state gets nan.
    """
    n = len(nu)
    out = {"Tstar": np.full(n, np.nan), "A5": np.full((n, 5), np.nan)}
    for i in range(n):
        problem = HomogeneousShear(
            Material(1.0, 1.0, float(restitution[i]), float(r_g[i]), float(alpha), nu_c),
            OrientationParameters(float(phi[i]), float(psi[i]), shear_relaxation=chi,
                                  shear_relaxation_form=form), float(nu[i]), 1.0,
            energy_closure=closure.for_restitution(float(restitution[i])))
        guess = None if guesses is None or not np.all(np.isfinite(guesses[i])) else guesses[i]
        try:
            out["Tstar"][i], out["A5"][i] = problem.steady_state(guess)
        except (SteadyStateError, FloatingPointError, ValueError):
            continue
    good = np.all(np.isfinite(out["A5"]), axis=1)
    a5 = np.where(good[:, None], out["A5"], np.tile([1 / 3, 1 / 3, 0, 0, 0], (n, 1)))
    s, _, theta = alignment(unpack_orientation(a5))
    out["S"], out["theta"] = np.where(good, s, np.nan), np.where(good, theta, np.nan)
    out["viscosity_star"] = np.where(
        good, dimensionless_viscosity(nu, restitution, nu_c, a5, alpha), np.nan)
    return out
