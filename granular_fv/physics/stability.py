"""Linear stability of homogeneous simple shear to gradient-direction modes (docs/stability.md).

The base state is the homogeneous steady state of simple shear, uniform nu, T and A
with v_x = gamma_dot y, v_y = 0 (docs/physics.md section 6).  A perturbation that
depends on y only, delta q = q-hat e^{i k y}, obeys the balance laws of
:func:`granular_fv.physics.balance.rates` linearised about it:

    d(delta q)/dt = M(k) delta q,
    M(k) = R_q + i k R_dq + R_D (i k F_q - k^2 F_dq),

where R = rates(q, dq, D) with the flux divergence D = dF/dy of F = y_fluxes(q, dq),
and the subscripts are derivatives at the base state (q0, dq0 = gamma_dot e_vx, D0 = 0).
The divergence of the perturbed flux is F_q dq' + F_dq dq'' (F does not depend on
the value of v_x, Galilean invariance, and the base dq0 is uniform), with dq' = i k
delta q and dq'' = -k^2 delta q.  The derivatives are those of the project's own
pointwise functions (the same closures as the engine), by fourth-order central
differences; M is complex with units 1/s, in the field order of
:mod:`granular_fv.physics.fields`.

Structure (docs/stability.md): the entries of M that couple the velocities to the
scalars (nu, T, A) are imaginary and all others real, so diag(1, i, i, 1, ...)
turns M into a real matrix (:func:`real_form`): the eigenvalues are real or
complex pairs, and a real eigenvector is a cos(k y) profile of nu, T, A with a
sin(k y) profile of v_x, v_y -- an exact normal mode of the adiabatic no-slip
Couette cell for k = n pi / H.  The z-reflection decouples (A_xz, A_yz).  tr A = 1
is built into the five stored components, so no eigenvalue belongs to the trace.
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from granular_fv.physics import balance, closures
from granular_fv.physics.energy_closure import SPHERE, EnergyClosure
from granular_fv.physics.fields import A_ROWS, FIELDS, NU, TEMP, VX, VY
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters, check_orientation
from granular_fv.physics.tensors import ISOTROPIC, unpack_orientation

N_FIELDS = len(FIELDS)
#: Rows of the flux vector of :func:`granular_fv.physics.balance.y_fluxes`.
N_FLUXES = 8
#: Relative step of the central differences (fourth order: truncation ~ h^4, round-off
#: ~ 1e-16/h, both far below 1e-9 relative at h = 1e-4).
RELATIVE_STEP = 1e-4
#: Fields that, with the base velocities, couple through odd powers of k (sin profiles).
VELOCITY_FIELDS = (VX, VY)
#: The letter's equations: no orientational diffusion, no density-gradient heat flux.
NO_EXTENSIONS = balance.Extensions()


def base_state(nu: float, temperature: float, a_components) -> np.ndarray:
    """The homogeneous state (9,) at y where v_x = 0 (the rates do not depend on v_x)."""
    q = np.zeros(N_FIELDS)
    q[NU], q[TEMP], q[A_ROWS] = nu, temperature, np.asarray(a_components, dtype=float)
    return q


def base_gradient(shear_rate: float) -> np.ndarray:
    """dq/dy (9,) of homogeneous simple shear: dv_x/dy = gamma_dot [1/s], all else 0."""
    dq = np.zeros(N_FIELDS)
    dq[VX] = shear_rate
    return dq


def homogeneous_state(material: Material, orientation: OrientationParameters, nu: float,
                      shear_rate: float, energy_closure: EnergyClosure = SPHERE):
    """Steady (T [m^2/s^2], A5) of homogeneous shear: dT/dt = dA/dt = 0 of
    :func:`~granular_fv.physics.balance.rates` with uniform fields.

    The solve of the 0-D problem (docs/physics.md section 6): MINPACK hybrd in
    [ln T*, A5], T* = T/(d gamma_dot)^2, from isotropic A at the sphere T* =
    2J/(15(1-e^2)) (divided by the energy closure's F at S = 0); when that root is not
    a valid state, 200 strain units of transient give a better start.
    """
    m, g = material, shear_rate
    scale = (m.diameter * g) ** 2
    dq = base_gradient(g)

    def rhs(y):
        temp = np.exp(np.clip(y[0], -100.0, 100.0)) * scale
        r = balance.rates(base_state(nu, temp, y[1:]), dq, 0.0, m, orientation,
                          energy_closure=energy_closure)
        return np.concatenate([[r[TEMP] / (temp * g)], r[A_ROWS] / g])

    e = m.restitution
    tstar = 2.0 * closures.viscosity_correction(nu, e, m.nu_c) / (15.0 * (1.0 - e**2))
    if not energy_closure.is_sphere(m.aspect_ratio):
        tstar /= float(energy_closure.factor(nu, m.aspect_ratio, 0.0, m.nu_c))
    y = np.concatenate([[np.log(tstar)], ISOTROPIC])
    for attempt in range(2):
        sol = root(rhs, y, method="hybr", tol=1e-13)
        if (np.max(np.abs(sol.fun)) < 1e-12
                and check_orientation(unpack_orientation(sol.x[1:]), tol=1e-9) is None):
            return float(np.exp(sol.x[0]) * scale), sol.x[1:]
        if attempt == 0:
            y = solve_ivp(lambda _s, v: rhs(v), (0.0, 200.0), y, method="Radau",
                          rtol=1e-6, atol=1e-9).y[:, -1]
    raise RuntimeError(f"no steady homogeneous state at nu = {nu}: {sol.message}")


def _jacobian(function, x0, steps) -> np.ndarray:
    """d function / dx (m, n) at x0 (n,) by fourth-order central differences with the
    given steps; ``function`` maps a batch (n, p) of points to (m, p)."""
    n = len(x0)
    offsets = np.array([-2.0, -1.0, 1.0, 2.0])
    batch = np.repeat(np.asarray(x0, dtype=float)[:, None], 4 * n, axis=1)
    for j in range(n):
        batch[j, 4 * j:4 * j + 4] += offsets * steps[j]
    f = np.asarray(function(batch)).reshape(-1, n, 4)
    weights = np.array([1.0, -8.0, 8.0, -1.0]) / 12.0
    return (f @ weights) / np.asarray(steps)[None, :]


def field_scales(q0: np.ndarray, material: Material, shear_rate: float) -> np.ndarray:
    """Magnitudes (9,) of the fields for the difference steps: nu, d gamma_dot, T, 1."""
    s = np.ones(N_FIELDS)
    s[NU], s[TEMP] = q0[NU], q0[TEMP]
    s[VX] = s[VY] = material.diameter * shear_rate
    return s


def linear_operator_parts(material: Material, orientation: OrientationParameters, nu: float,
                          shear_rate: float, temperature: float, a_components,
                          energy_closure: EnergyClosure = SPHERE,
                          extensions: balance.Extensions = NO_EXTENSIONS) -> dict:
    """The derivatives of M(k) at the base state (dict of arrays):

    ``rates_q`` (9, 9) = R_q [1/s per unit of each field], ``rates_dq`` (9, 9) = R_dq,
    ``rates_flux`` (9, 8) = R_D, ``flux_q`` (8, 9) = F_q, ``flux_dq`` (8, 9) = F_dq.
    """
    m = material
    q0, dq0 = base_state(nu, temperature, a_components), base_gradient(shear_rate)
    scale = field_scales(q0, m, shear_rate)
    # D enters the rates linearly: any step of the rates' own magnitude will do
    weights = balance.conserved_weights(q0, m)
    flux_scale = shear_rate * np.concatenate([weights[[VX, VY, TEMP]] * scale[[VX, VY, TEMP]],
                                              np.ones(5)])
    n = N_FIELDS

    def rates(x):
        return balance.rates(x[:n], x[n:2 * n], x[2 * n:], m, orientation,
                             energy_closure=energy_closure)

    def fluxes(x):
        return balance.y_fluxes(x[:n], x[n:], m, extensions)

    x_rates = np.concatenate([q0, dq0, np.zeros(N_FLUXES)])
    steps = RELATIVE_STEP * np.concatenate([scale, scale / m.diameter, flux_scale])
    jr = _jacobian(rates, x_rates, steps)
    jf = _jacobian(fluxes, x_rates[:2 * n], steps[:2 * n])
    return {"rates_q": jr[:, :n], "rates_dq": jr[:, n:2 * n], "rates_flux": jr[:, 2 * n:],
            "flux_q": jf[:, :n], "flux_dq": jf[:, n:]}


def linear_operator(parts: dict, k: float) -> np.ndarray:
    """M(k) (9, 9) complex [1/s] for the wavenumber k [1/m] from
    :func:`linear_operator_parts`."""
    ik = 1j * k
    divergence = ik * parts["flux_q"] - k**2 * parts["flux_dq"]
    return parts["rates_q"] + ik * parts["rates_dq"] + parts["rates_flux"] @ divergence


def mode_phases() -> np.ndarray:
    """diag of S with S^-1 M S real: 1 for nu, T, A (cos profiles), i for v_x, v_y (sin)."""
    s = np.ones(N_FIELDS, dtype=complex)
    s[list(VELOCITY_FIELDS)] = 1j
    return s


def real_form(matrix: np.ndarray) -> np.ndarray:
    """S^-1 M S (complex; its imaginary part is round-off, docs/stability.md)."""
    s = mode_phases()
    return matrix * s[None, :] / s[:, None]


def sorted_eigen(matrix: np.ndarray):
    """Eigenvalues sorted by real part, largest first (ties: by imaginary part), and the
    eigenvectors as columns in the same order."""
    values, vectors = np.linalg.eig(matrix)
    order = np.lexsort((-values.imag, -values.real))
    return values[order], vectors[:, order]


def _operator_parts(material, orientation, nu, shear_rate, energy_closure, base, extensions):
    temperature, a5 = (homogeneous_state(material, orientation, nu, shear_rate, energy_closure)
                       if base is None else base)
    return linear_operator_parts(material, orientation, nu, shear_rate, temperature, a5,
                                 energy_closure, extensions)


def growth_rates(material: Material, orientation: OrientationParameters, nu: float,
                 shear_rate: float, k: float, energy_closure: EnergyClosure = SPHERE,
                 base=None, extensions: balance.Extensions = NO_EXTENSIONS):
    """Eigenvalues sigma [1/s] of M(k) (9,), sorted by real part, largest first, and their
    eigenvectors (9, 9, columns) in the e^{i k y} amplitudes of the fields.

    ``base`` = (T, A5) of the homogeneous state (default: :func:`homogeneous_state`).
    A perturbation delta q(y, t) = Re[v e^{i k y + sigma t}] grows for Re sigma > 0.
    """
    parts = _operator_parts(material, orientation, nu, shear_rate, energy_closure, base,
                            extensions)
    return sorted_eigen(linear_operator(parts, k))


def dispersion_relation(material: Material, orientation: OrientationParameters, nu: float,
                        shear_rate: float, wavenumbers, energy_closure: EnergyClosure = SPHERE,
                        base=None, extensions: balance.Extensions = NO_EXTENSIONS):
    """sigma(k) (nk, 9) [1/s] over the wavenumbers [1/m], each row sorted as in
    :func:`growth_rates`; the derivatives are taken once."""
    parts = _operator_parts(material, orientation, nu, shear_rate, energy_closure, base,
                            extensions)
    return np.array([sorted_eigen(linear_operator(parts, k))[0]
                     for k in np.atleast_1d(wavenumbers)])


def cell_mode(vector: np.ndarray) -> np.ndarray:
    """Amplitudes (9,) of a mode of the bounded cell from an eigenvector of M(k): the
    coefficients of cos(k y) for nu, T, A and of sin(k y) for v_x, v_y, so that
    delta q(y) = amp * cos(k y) (scalars) and amp * sin(k y) (velocities); scaled to a
    unit nu amplitude when nu takes part (else to a unit largest entry)."""
    real = vector / mode_phases()  # the eigenvector of the real form
    real = real / real[np.argmax(np.abs(real))]
    amp = np.real(real)
    amp[list(VELOCITY_FIELDS)] *= -1.0  # Re[i c e^{iky}] = -c sin(ky)
    return amp / amp[NU] if abs(amp[NU]) > 1e-8 * np.max(np.abs(amp)) else amp
