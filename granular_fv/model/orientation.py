"""Orientation kinetics, Eq. 10 of the letter: ``DA/Dt = R(A, L, T, nu)``.

==============================  =========================================  =======================
continuous term                 FiPy term                                  implicit in
==============================  =========================================  =======================
dA/dt                           TransientTerm (A_i, A_i)                   A
v_y dA/dy                       Convection (A_i, A_i) by v_y with its      A; v_y (Newton)
                                divergence as a cell source
R(A, L, T, nu) of Eq. 10        ImplicitSource 5x5 Jacobian + source,      A (exact: R is
                                gradient couplings (A, v), (A, T/nu)       quadratic), v, T, nu
optional d(D_A dA/dy)/dy        Diffusion (A_i, A_i)                       A
==============================  =========================================  =======================

The five stored components A_xx, A_yy, A_xy, A_xz, A_yz keep tr A = 1 by
construction (docs/physics.md section 1).
"""

from __future__ import annotations

import numpy as np

from granular_fv.model.energy import A_DIRECTIONS
from granular_fv.model.reconstruction import GRADIENT_AXIS
from granular_fv.numerics.fields import A_ROWS, NU, TEMP, VELOCITY_AXIS, VELOCITY_ROWS, VY
from granular_fv.physics.orientation import orientation_rate, orientation_rate_jacobian
from granular_fv.physics.tensors import ISOTROPIC, pack_orientation, unpack_orientation


def orientation_linearisation(engine, a5, grad, temperature, psi):
    """Eq. 10 rate R (5, n), its Jacobian dR/da (5, 5, n) and dR/d(dv_k/dy) (2, 5, n).

    The Jacobian is exact (:func:`orientation_rate_jacobian`); R is linear
    in L, so dR/dL_k is the rate for a unit L_k without relaxation.
    """
    d, phi = engine.material.diameter, engine.phi
    a = unpack_orientation(a5.T)
    rate = orientation_rate(a, grad, temperature, d, phi, psi)
    jac = orientation_rate_jacobian(a, grad, temperature, d, phi, psi, A_DIRECTIONS)
    units = np.zeros((len(VELOCITY_ROWS), 1, 3, 3))
    for k, col in enumerate(VELOCITY_ROWS):
        units[k, 0, VELOCITY_AXIS[col], GRADIENT_AXIS] = 1.0
    slopes = orientation_rate(a, units, temperature, d, phi, 0.0)
    return (pack_orientation(rate).T, pack_orientation(jac).transpose(2, 1, 0),
            np.swapaxes(pack_orientation(slopes), -1, -2))


def add_orientation(engine, system, it) -> None:
    """The five A rows."""
    g, m, q0 = engine.geometry, engine.material, it.q0
    nu, temp, a5 = q0[NU], q0[TEMP], q0[A_ROWS]
    psi = it.psi
    rate, jac, rate_slopes = orientation_linearisation(engine, a5, it.grad, temp, psi)
    a_idx = np.arange(A_ROWS.start, A_ROWS.stop)
    system.diffusion[a_idx, a_idx] += engine.orientation_diffusivity  # optional D_A
    vy_f = it.face[VY] * g.interior
    system.convection[a_idx, a_idx] += vy_f
    system.source_matrix[a_idx, a_idx] += g.divergence(vy_f)
    system.source_matrix[A_ROWS, A_ROWS] += jac
    system.source[A_ROWS] += rate - np.einsum("ijn,jn->in", jac, a5)
    # Newton in T (relaxation ~ T^(1/2)), nu (psi(nu)) and L (the rate is linear in L)
    d_rate_d_temp = -0.5 * psi * np.sqrt(temp) / m.diameter / temp * (
        a5 - ISOTROPIC[:, None])
    d_rate_d_nu = -engine.orientation.relaxation_derivative(nu, m.aspect_ratio) * np.sqrt(
        temp) / m.diameter * (a5 - ISOTROPIC[:, None])
    system.local_coupling(A_ROWS, TEMP, d_rate_d_temp, q0)
    system.local_coupling(A_ROWS, NU, d_rate_d_nu, q0)
    for col, d_rate in zip(VELOCITY_ROWS, rate_slopes, strict=True):
        engine.reconstruction.gradient_coupling(system, A_ROWS, col, d_rate, q0)
    # Newton of the convective derivative in the transporting velocity v_y
    system.convective_coupling(A_ROWS, VY, g.interior, q0)
