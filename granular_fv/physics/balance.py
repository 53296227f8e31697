"""Pointwise right-hand sides of the balance laws (docs/physics.md section 2), written once.

For states that depend on y only (1D meshes along the gradient direction; the
0-D homogeneous shear is the case of uniform fields with a uniform dv_x/dy):

    d nu/dt  = -d(nu v_y)/dy
    d v_i/dt = -v_y dv_i/dy + (-d sigma_iy/dy) / (rho_p nu) + g_i
    d T/dt   = -v_y dT/dy + [-d q_y/dy - sigma:D - Gamma] / ((3/2) rho_p nu)
    d A/dt   = -v_y dA/dy + R(A, L, T, nu) [+ d(D_A dA/dy)/dy]             (Eq. 10)

with sigma from Eq. 4 of the letter, q_y = -kappa dT/dy [- mu dnu/dy] and the
closures of :mod:`granular_fv.physics.closures`; Gamma is that of the energy
closure (:mod:`granular_fv.physics.energy_closure`: the sphere closure unless one
is given).  The fluxes are separated out (:func:`y_fluxes`), so that a caller
supplies their divergence: the 0-D problem has none, the manufactured solution
differentiates the analytic flux, and the engine's discrete operator is checked
against :func:`rates` point by point (tests/test_balance.py).

States are arrays ``q`` with the nine fields of :mod:`granular_fv.physics.fields`
on the first axis and any trailing point axes; ``dq`` holds their y-derivatives.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_fv.physics import closures
from granular_fv.physics.correlation_length import correlation_length as length_over_diameter
from granular_fv.physics.correlation_length import shear_rate_invariant
from granular_fv.physics.energy_closure import SPHERE, EnergyClosure
from granular_fv.physics.fields import A_ROWS, NU, TEMP, VX, VY
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters, orientation_rate
from granular_fv.physics.stress import stress, stress_working
from granular_fv.physics.tensors import kinematics, pack_orientation, unpack_orientation

#: Rows of :func:`y_fluxes`: sigma_xy, sigma_yy, -q_y (the conductive flux kappa dT/dy
#: [+ mu dnu/dy]) and D_A dA/dy for the five A components.
FLUX_SIGMA_XY, FLUX_SIGMA_YY, FLUX_HEAT = 0, 1, 2
FLUX_ORIENTATION = slice(3, 8)


@dataclass(frozen=True)
class Extensions:
    """Optional terms beyond the letter (docs/physics.md section 2), off by default."""

    orientation_diffusivity: float = 0.0  # D_A of Eq. 10 [m^2/s]
    density_gradient_flux: bool = False  # the heat flux -mu grad nu (Garzo & Dufty 1999)


def velocity_gradient(dq) -> np.ndarray:
    """L (..., 3, 3) of a state depending on y only: L_xy = dv_x/dy, L_yy = dv_y/dy."""
    dq = np.asarray(dq, dtype=float)
    grad = np.zeros(dq.shape[1:] + (3, 3))
    grad[..., 0, 1], grad[..., 1, 1] = dq[VX], dq[VY]
    return grad


def state_stress(q, grad, m: Material, coefficients=None) -> np.ndarray:
    """sigma (..., 3, 3) of Eq. 4 at states q with velocity gradients L [Pa]
    (``coefficients``: :func:`~granular_fv.physics.closures.kinetic_coefficients` at q)."""
    d, _ = kinematics(grad)
    a = unpack_orientation(np.moveaxis(np.asarray(q, float)[A_ROWS], 0, -1))
    c = closures.kinetic_coefficients(q[NU], q[TEMP], m) if coefficients is None else coefficients
    return stress(d, a, c["pressure"], c["shear_viscosity"], c["bulk_viscosity"], m.alpha)


def y_fluxes(q, dq, m: Material, extensions: Extensions = Extensions()) -> np.ndarray:
    """The fluxes along y whose divergence enters :func:`rates` (8, ...): see FLUX_*."""
    sigma = state_stress(q, velocity_gradient(dq), m)
    heat = closures.conductivity(q[NU], q[TEMP], m) * dq[TEMP]
    if extensions.density_gradient_flux:
        heat = heat + closures.density_gradient_heat_coefficient(q[NU], q[TEMP], m) * dq[NU]
    return np.concatenate([[sigma[..., 0, 1], sigma[..., 1, 1], heat],
                           extensions.orientation_diffusivity * np.asarray(dq)[A_ROWS]])


def fluctuation_energy_source(q, grad, m: Material, energy_closure: EnergyClosure = SPHERE,
                              correlation_length: str = "none") -> np.ndarray:
    """-sigma:D - Gamma [W/m^3]: the local part of the energy balance (Gamma of
    ``energy_closure``, divided by L/d of extended kinetic theory when
    ``correlation_length = "extended"``)."""
    d, _ = kinematics(grad)
    c = closures.kinetic_coefficients(q[NU], q[TEMP], m)
    gamma = energy_closure.dissipation(c, q[NU], q[A_ROWS], m.aspect_ratio, m.nu_c)
    if correlation_length == "extended":
        gamma = gamma / length_over_diameter(q[NU], q[TEMP], shear_rate_invariant(d), m)
    return stress_working(state_stress(q, grad, m, c), d) - gamma


def rates(q, dq, flux_divergence, m: Material, orientation: OrientationParameters,
          gravity=(0.0, 0.0), energy_closure: EnergyClosure = SPHERE,
          correlation_length: str = "none") -> np.ndarray:
    """d q/dt (9, ...) of the balance laws at states q with y-derivatives dq.

    ``flux_divergence`` is d/dy of :func:`y_fluxes` (8, ...), or 0 for
    uniform fluxes; ``energy_closure`` gives Gamma, ``correlation_length``
    ("none" or "extended") whether it is divided by L/d.  Units: those of each
    field per second.
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    dflux = np.broadcast_to(np.asarray(flux_divergence, dtype=float), (8,) + q.shape[1:])
    nu, vy, temp, rho = q[NU], q[VY], q[TEMP], m.density
    grad = velocity_gradient(dq)
    a = unpack_orientation(np.moveaxis(q[A_ROWS], 0, -1))
    phi = orientation.alignment(m.aspect_ratio, nu)
    if np.ndim(phi):  # tabulated per (nu, r_g): one value per point
        phi = np.asarray(phi)[..., None, None]
    psi = orientation.relaxation(nu, m.aspect_ratio)
    out = np.empty(q.shape)
    out[NU] = -(dq[NU] * vy + nu * dq[VY])
    out[VX] = -vy * dq[VX] - dflux[FLUX_SIGMA_XY] / (rho * nu) + gravity[0]
    out[VY] = -vy * dq[VY] - dflux[FLUX_SIGMA_YY] / (rho * nu) + gravity[1]
    out[TEMP] = -vy * dq[TEMP] + (dflux[FLUX_HEAT]
                                  + fluctuation_energy_source(q, grad, m, energy_closure,
                                                              correlation_length)) / (
        1.5 * rho * nu)
    rate = orientation_rate(a, grad, temp, m.diameter, phi, psi, orientation.shear_relaxation,
                            orientation.shear_relaxation_form)
    out[A_ROWS] = (-vy * dq[A_ROWS] + np.moveaxis(pack_orientation(rate), -1, 0)
                   + dflux[FLUX_ORIENTATION])
    return out


def conserved_weights(q, m: Material) -> np.ndarray:
    """Factors (9, ...) that turn :func:`rates` into the engine's rows: 1 for nu and A,
    rho_p nu for the momentum rows, (3/2) rho_p nu for the energy row."""
    w = np.ones(np.shape(q))
    w[VX] = w[VY] = m.density * q[NU]
    w[TEMP] = 1.5 * m.density * q[NU]
    return w


# --- states that depend on x and y (x-periodic 2D meshes) ---------------------------

def velocity_gradient_2d(dqx, dqy) -> np.ndarray:
    """L (..., 3, 3) of a state depending on x and y: L_ij = dv_i/dx_j."""
    dqx, dqy = np.asarray(dqx, dtype=float), np.asarray(dqy, dtype=float)
    grad = np.zeros(dqx.shape[1:] + (3, 3))
    grad[..., 0, 0], grad[..., 0, 1] = dqx[VX], dqy[VX]
    grad[..., 1, 0], grad[..., 1, 1] = dqx[VY], dqy[VY]
    return grad


def fluxes_2d(q, dqx, dqy, m: Material, extensions: Extensions = Extensions()) -> np.ndarray:
    """The fluxes along x and along y (2, 8, ...), rows as in :func:`y_fluxes`:
    sigma_xj, sigma_yj, kappa dT/dx_j [+ mu dnu/dx_j], D_A dA/dx_j for j = x, y."""
    sigma = state_stress(q, velocity_gradient_2d(dqx, dqy), m)
    kappa = closures.conductivity(q[NU], q[TEMP], m)
    out = []
    for axis, dq in enumerate((np.asarray(dqx, float), np.asarray(dqy, float))):
        heat = kappa * dq[TEMP]
        if extensions.density_gradient_flux:
            heat = heat + closures.density_gradient_heat_coefficient(q[NU], q[TEMP], m) * dq[NU]
        out.append(np.concatenate([[sigma[..., 0, axis], sigma[..., 1, axis], heat],
                                   extensions.orientation_diffusivity * dq[A_ROWS]]))
    return np.array(out)


def rates_2d(q, dqx, dqy, flux_divergence, m: Material, orientation: OrientationParameters,
             gravity=(0.0, 0.0), energy_closure: EnergyClosure = SPHERE,
             correlation_length: str = "none") -> np.ndarray:
    """d q/dt (9, ...) of the balance laws at states depending on x and y, as
    :func:`rates` with the convective derivative v . grad, the full L, and
    ``flux_divergence`` the divergence d/dx_j of :func:`fluxes_2d` (8, ...)."""
    q = np.asarray(q, dtype=float)
    dqx, dqy = np.asarray(dqx, dtype=float), np.asarray(dqy, dtype=float)
    dflux = np.broadcast_to(np.asarray(flux_divergence, dtype=float), (8,) + q.shape[1:])
    nu, vx, vy, temp, rho = q[NU], q[VX], q[VY], q[TEMP], m.density
    grad = velocity_gradient_2d(dqx, dqy)
    advection = vx * dqx + vy * dqy  # v . grad of every field
    a = unpack_orientation(np.moveaxis(q[A_ROWS], 0, -1))
    phi = orientation.alignment(m.aspect_ratio, nu)
    if np.ndim(phi):
        phi = np.asarray(phi)[..., None, None]
    psi = orientation.relaxation(nu, m.aspect_ratio)
    out = np.empty(q.shape)
    out[NU] = -(advection[NU] + nu * (dqx[VX] + dqy[VY]))
    out[VX] = -advection[VX] - dflux[FLUX_SIGMA_XY] / (rho * nu) + gravity[0]
    out[VY] = -advection[VY] - dflux[FLUX_SIGMA_YY] / (rho * nu) + gravity[1]
    out[TEMP] = -advection[TEMP] + (dflux[FLUX_HEAT]
                                    + fluctuation_energy_source(q, grad, m, energy_closure,
                                                                correlation_length)) / (
        1.5 * rho * nu)
    rate = orientation_rate(a, grad, temp, m.diameter, phi, psi, orientation.shear_relaxation,
                            orientation.shear_relaxation_form)
    out[A_ROWS] = (-advection[A_ROWS] + np.moveaxis(pack_orientation(rate), -1, 0)
                   + dflux[FLUX_ORIENTATION])
    return out
