"""Fluctuation energy ``(3/2) rho_p nu DT/Dt = -dq_y/dy - sigma:D - Gamma``.

==============================  =========================================  =======================
continuous term                 FiPy term                                  implicit in
==============================  =========================================  =======================
(3/2) rho nu DT/Dt              Transient + Convection by the mass flux    T; nu, v_y (Newton)
d(kappa dT/dy)/dy               Diffusion (T, T) + Convection (T, nu/T)    T, nu (Newton)
-sigma:D                        source + gradient couplings (T, v)         v, T, nu, A (Newton)
-Gamma ~ T^(3/2)                ImplicitSource (T, T) + source             T, nu, A (Newton)
Johnson-Jackson wall flux       wall-cell source                           nu, v_x, T, A (Newton)
optional d(mu dnu/dy)/dy        Diffusion (T, nu) + Convection (T, nu/T)   nu, T (Newton)
==============================  =========================================  =======================

The working -sigma:D is the full, orientation-dependent stress working of
Eq. 4 (docs/physics.md section 2); Gamma is that of the engine's energy closure
(:mod:`granular_fv.physics.energy_closure`; the sphere closure by default), whose
factor depends on nu and, with alignment damping, on A (both slopes enter Newton).
With temperature.correlation_length = "extended", Gamma is divided by the correlation
length L/d (:mod:`granular_fv.physics.correlation_length`), with its slopes in T, nu
and the velocity gradients.
In prescribed-temperature mode the row becomes T = T_p (:func:`prescribe_temperature`).
"""

from __future__ import annotations

import numpy as np

from granular_fv.model.momentum import add_wall_sources
from granular_fv.numerics.fields import A_ROWS, NU, TEMP, VELOCITY_AXIS, VELOCITY_ROWS, VY
from granular_fv.physics import closures
from granular_fv.physics.correlation_length import reduced_dissipation
from granular_fv.physics.stress import viscous_bracket
from granular_fv.physics.tensors import deviator, double_dot, unpack_orientation

#: Change of the full A (3x3) per unit change of each of its five stored components.
A_DIRECTIONS = unpack_orientation(np.eye(5)) - unpack_orientation(np.zeros(5))


def unit_gradients(axes) -> np.ndarray:
    """L_k = e_i (x) e_a, a unit gradient of each velocity component i along each mesh
    axis a of ``axes`` (a-major): (len(axes) * components, 3, 3)."""
    units = np.zeros((len(axes) * len(VELOCITY_ROWS), 3, 3))
    for j, axis in enumerate(axes):
        for k, row in enumerate(VELOCITY_ROWS):
            units[j * len(VELOCITY_ROWS) + k, VELOCITY_AXIS[row], axis] = 1.0
    return units


def add_energy_cells(ctx, system, it, gradients) -> None:
    """Energy row at the cells: inertia, the working and the dissipation."""
    rho, q0 = ctx.material.density, it.q0
    system.transient[TEMP] = 1.5 * rho * q0[NU]
    working_slopes = _add_working_and_dissipation(ctx, system, it, gradients)
    for k, coupling in enumerate(gradients):
        for j, col in enumerate(VELOCITY_ROWS):
            coupling.couple(TEMP, col, working_slopes[k * len(VELOCITY_ROWS) + j])
    if it.dt is not None:  # Newton in nu of the inertia (3/2) rho nu dT/dt
        rate_old = (q0[TEMP] - it.old[TEMP]) / it.dt
        system.local_coupling(TEMP, NU, -system.transient[TEMP] / q0[NU] * rate_old, q0)


def add_energy_fluxes(ctx, system, it) -> None:
    """Energy fluxes through one face set: transport, conduction, the wall flux."""
    g, m = ctx.geometry, ctx.material
    rho, q0 = m.density, it.q0
    nu, temp = q0[NU], q0[TEMP]
    nu_f, temp_f = it.face[NU], it.face[TEMP]
    system.transported(TEMP, 1.5 * it.mass_flux, 1.5 * it.mass_flux_divergence)
    fc = it.face_closures
    kappa_f = fc["conductivity"]
    system.diffusion[TEMP, TEMP] += kappa_f
    # Newton in T and nu of the conductive flux -kappa dT/dy
    dtemp_f = g.face_difference(temp)
    dkappa = {NU: fc["d_conductivity"],
              TEMP: kappa_f / (2.0 * temp_f)}  # kappa scales with T^(1/2)
    for col in (NU, TEMP):
        system.flux_coupling(TEMP, col, -dkappa[col] * dtemp_f, q0)
    if ctx.density_gradient_flux:  # q_y = -kappa dT/dy - mu dnu/dy, mu = rho d f5 T^1.5
        mu = closures.density_gradient_heat_coefficient(nu_f, temp_f, m)
        system.diffusion[TEMP, NU] += mu
        dnu_f = g.face_difference(nu)
        dmu = {NU: closures.density_gradient_heat_coefficient_slope(nu_f, temp_f, m),
               TEMP: 1.5 * mu / temp_f}
        for col in (NU, TEMP):
            system.flux_coupling(TEMP, col, -dmu[col] * dnu_f, q0)
    # Newton of the convective derivative in the transporting mass flux rho (nu v_y + F)
    for col, slope_f in ((VY, rho * nu_f), (NU, rho * it.face[VY])):
        system.convective_coupling(TEMP, col, 1.5 * slope_f * g.interior, q0)
    if ctx.boundaries:
        add_wall_sources(ctx, system, it, TEMP, it.wall_batch.energy(it.wall_states))


def _add_working_and_dissipation(ctx, system, it, gradients):
    """-sigma:D - Gamma in the T row, Newton in T, nu and A; returns the slopes of the
    working in each velocity gradient along the axes of ``gradients`` (axis-major,
    coupled by the caller).

    Eq. 4 is sigma = (p - lambda tr D) I - 2 eta B(D, A'), the bracket B linear in D and
    affine in A' (:func:`~granular_fv.physics.stress.viscous_bracket`), so the working
    and its slopes are closed forms: -sigma:D = p w_p + eta w_eta + lambda w_lambda with
    w_p = -tr D, w_eta = 2 B:D, w_lambda = (tr D)^2 at any nu; along a change E of A
    (traceless), -6 alpha eta [2 E:(D'D) - (2/3)(D':E) tr D]; along a unit velocity
    gradient L_k (D_k = sym L_k), -sigma(D):D_k - S(D_k):D with S the viscous part.
    """
    m, q0 = ctx.material, it.q0
    nu, temp = q0[NU], q0[TEMP]
    a_cell = unpack_orientation(q0[A_ROWS].T)
    d_cell = 0.5 * (it.grad + np.swapaxes(it.grad, -1, -2))
    cc = it.cell_closures
    p, eta, lam = cc["pressure"], cc["shear_viscosity"], cc["bulk_viscosity"]
    units = unit_gradients([c.axis for c in gradients])
    d_units = (0.5 * (units + np.swapaxes(units, -1, -2)))[:, None]
    n_units = len(units)
    trace = np.trace(d_cell, axis1=-2, axis2=-1)
    d_dev, a_dev = deviator(d_cell), deviator(a_cell)
    bracket = viscous_bracket(d_dev, a_dev, m.alpha)
    w_p, w_lam, w_eta = -trace, trace * trace, 2.0 * double_dot(bracket, d_cell)
    production = p * w_p + eta * w_eta + lam * w_lam
    dissipation, d_dissipation, a_dissipation = ctx.energy_closure.dissipation(
        cc, nu, q0[A_ROWS], m.aspect_ratio, m.nu_c, slopes=True)
    exponent, velocity_slopes = 1.5, np.zeros(n_units)  # Gamma ~ T^(3/2)
    # --- extended kinetic theory: Gamma / L*, L* = L/d (temperature.correlation_length) ---
    if ctx.correlation_length == "extended":
        ext = reduced_dissipation(dissipation, d_dissipation, a_dissipation, nu, temp, d_cell,
                                  d_units, m)
        dissipation, d_dissipation, a_dissipation = (ext["dissipation"], ext["d_nu"],
                                                     ext["d_orientation"])
        exponent, velocity_slopes = ext["temperature_exponent"], ext["d_velocity_gradient"]
    # --- end of the correlation-length block ---
    # Newton in T: the pressure working -p tr D is linear in T, the viscous
    # working scales with T^(1/2) and Gamma with T^exponent (3/2 without L*)
    pressure_working = p * w_p
    viscous_working = production - pressure_working
    system.source[TEMP] += 0.5 * viscous_working + (exponent - 1.0) * dissipation
    system.source_matrix[TEMP, TEMP] += (pressure_working + 0.5 * viscous_working
                                         - exponent * dissipation) / temp
    # Newton in nu of the local energy sources (g0 is steep in dense flow)
    net_slope = (cc["d_pressure"] * w_p + cc["d_shear_viscosity"] * w_eta
                 + cc["d_bulk_viscosity"] * w_lam - d_dissipation)
    system.local_coupling(TEMP, NU, net_slope, q0)
    # Newton in A (exact: -sigma:D is affine in A)
    slope_a = -6.0 * m.alpha * eta * (
        2.0 * np.einsum("mij,nij->mn", A_DIRECTIONS, d_dev @ d_cell)
        - (2.0 / 3.0) * np.einsum("mij,nij->mn", A_DIRECTIONS, d_dev) * trace)
    system.source_matrix[TEMP, A_ROWS] += slope_a
    system.source[TEMP] -= np.sum(slope_a * q0[A_ROWS], axis=0)
    if a_dissipation is not None:  # Newton in A of Gamma (a factor of the alignment S)
        system.source_matrix[TEMP, A_ROWS] -= a_dissipation
        system.source[TEMP] += np.sum(a_dissipation * q0[A_ROWS], axis=0)
    slopes = []
    for k in range(n_units):  # -sigma(D):D_k - S(D_k):D
        d_k = d_units[k, 0]
        trace_k = np.trace(d_k)
        bracket_k = viscous_bracket(deviator(d_k), a_dev, m.alpha)
        slopes.append(-(p - 2.0 * lam * trace) * trace_k
                      + 2.0 * eta * (double_dot(bracket, d_k) + double_dot(bracket_k, d_cell))
                      - velocity_slopes[k])
    return slopes


def prescribe_temperature(system, value: float) -> None:
    """Replace the energy row by T = value (temperature.mode = "prescribed")."""
    system.transient[TEMP] = 0.0
    system.diffusion[TEMP] = system.convection[TEMP] = system.source_matrix[TEMP] = 0.0
    system.source_matrix[TEMP, TEMP] = -1.0
    system.source[TEMP] = value
