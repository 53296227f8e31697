"""Homogeneous simple shear ``v_x = shear_rate * y``: no space, T and A only.

The energy balance (SPEC section 3.1) without gradients,
``(3/2) rho_p nu dT/dt = -sigma:D - Gamma``, and Eq. 10 of the letter for A,
in the frame of :mod:`granular_fv.tensors`.  Two temperature modes:
``balance`` evolves T; ``prescribed`` holds T = T* (d gamma_dot)^2.

The state vector is scaled: ``x = [T/(d gamma_dot)^2, A_xx, A_yy, A_xy, A_xz,
A_yz]`` (or only the five A components in prescribed mode) and time is
measured in units of 1/gamma_dot, so all entries are O(1) and tolerances are
relative.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.integrate import solve_ivp
from scipy.optimize import root

from granular_fv import closures
from granular_fv.diagnostics import derived_fields
from granular_fv.material import Material
from granular_fv.orientation import OrientationParameters, check_orientation
from granular_fv.orientation import orientation_rate
from granular_fv.stress import stress, stress_working
from granular_fv.tensors import (
    kinematics,
    pack_orientation,
    simple_shear_gradient,
    unpack_orientation,
)

ISOTROPIC = np.array([1.0 / 3.0, 1.0 / 3.0, 0.0, 0.0, 0.0])


def homogeneous_rates(nu, temperature, a_components, velocity_gradient, material: Material,
                      phi: float, psi: float):
    """Rates of a spatially uniform state with a uniform velocity gradient L.

    ``dT/dt = (-sigma:D - Gamma) / ((3/2) rho_p nu)`` [m^2/s^3] (energy balance
    of SPEC section 3.1 without gradients) and ``dA5/dt`` from Eq. 10 [1/s].
    """
    m = material
    d, _ = kinematics(velocity_gradient)
    a = unpack_orientation(a_components)
    da = pack_orientation(orientation_rate(a, velocity_gradient, temperature, m.diameter,
                                           phi, psi))
    sigma = stress(d, a, closures.pressure(nu, temperature, m),
                   closures.shear_viscosity(nu, temperature, m),
                   closures.bulk_viscosity(nu, temperature, m), m.alpha)
    production = stress_working(sigma, d)
    dissipation = closures.collisional_dissipation(nu, temperature, m)
    return (production - dissipation) / (1.5 * m.density * nu), da


class SteadyStateError(RuntimeError):
    """The direct steady solve found no valid steady state."""


@dataclass(frozen=True)
class HomogeneousShear:
    """Homogeneous simple shear at fixed volume fraction and shear rate."""

    material: Material  # grain properties
    orientation: OrientationParameters  # phi, psi of Eq. 10
    nu: float  # solid volume fraction, dimensionless, (0, nu_c)
    shear_rate: float  # gamma_dot [1/s], > 0
    temperature_mode: str = "balance"  # "balance" or "prescribed"
    tstar: float | None = None  # T/(d gamma_dot)^2 in prescribed mode

    @property
    def temperature_scale(self) -> float:
        """(d gamma_dot)^2 [m^2/s^2]."""
        return (self.material.diameter * self.shear_rate) ** 2

    @property
    def phi(self) -> float:
        return float(self.orientation.alignment(self.material.aspect_ratio))

    @property
    def psi(self) -> float:
        return float(self.orientation.relaxation(self.nu, self.material.aspect_ratio))

    @property
    def evolves_temperature(self) -> bool:
        return self.temperature_mode == "balance"

    # -- state <-> physical -------------------------------------------------

    def state(self, temperature: float, a_components) -> np.ndarray:
        """Scaled state vector from T [m^2/s^2] and the five A components."""
        a5 = np.asarray(a_components, dtype=float)
        if self.evolves_temperature:
            return np.concatenate([[temperature / self.temperature_scale], a5])
        return a5.copy()

    def unpack(self, x) -> tuple[np.ndarray, np.ndarray]:
        """(T [m^2/s^2], A5) from scaled state(s) x (..., n)."""
        x = np.asarray(x, dtype=float)
        if self.evolves_temperature:
            return x[..., 0] * self.temperature_scale, x[..., 1:]
        return np.full(x.shape[:-1], self.tstar * self.temperature_scale), x

    # -- right-hand side ----------------------------------------------------

    def rates(self, temperature, a_components):
        """(dT/dt [m^2/s^3], dA5/dt [1/s]) for the homogeneous state."""
        dtemp, da = homogeneous_rates(self.nu, temperature, a_components,
                                      simple_shear_gradient(self.shear_rate), self.material,
                                      self.phi, self.psi)
        return (dtemp if self.evolves_temperature else 0.0 * dtemp), da

    def scaled_rhs(self, _s, x) -> np.ndarray:
        """dx/ds with s = gamma_dot t (the scaled system)."""
        temperature, a5 = self.unpack(x)
        dtemp, da = self.rates(temperature, a5)
        g = self.shear_rate
        if self.evolves_temperature:
            return np.concatenate([[dtemp / (self.temperature_scale * g)], da / g])
        return da / g

    # -- solvers ------------------------------------------------------------

    def integrate(self, temperature0, a0, times, rtol=1e-11, atol=1e-13):
        """Transient integration from (T0, A0) to the given output times [s].

        Returns (T[nt], A5[nt, 5]).  Implicit Radau (the T and A relaxation
        rates can differ by orders of magnitude).
        """
        times = np.asarray(times, dtype=float)
        x0 = self.state(temperature0, a0)
        s = times * self.shear_rate
        sol = solve_ivp(
            self.scaled_rhs, (s[0], s[-1]), x0, method="Radau", t_eval=s, rtol=rtol, atol=atol
        )
        if not sol.success:
            raise RuntimeError(f"homogeneous integration failed: {sol.message}")
        return self.unpack(sol.y.T)

    def steady_state(self, guess=None, tol: float = 1e-13):
        """Direct steady solve of dT/dt = 0, dA/dt = 0.  Returns (T, A5).

        Newton-type (MINPACK hybrd) on the scaled system from the isotropic
        state at the sphere temperature T* = 2J/(15(1-e^2)); if that does not
        give a valid A (PSD, tr A = 1) and T > 0, a short transient supplies a
        better start.
        """
        if guess is None:
            guess = self.state(self.sphere_tstar() * self.temperature_scale, ISOTROPIC)
        for attempt in range(2):
            sol = root(lambda x: self.scaled_rhs(0.0, x), guess, method="hybr", tol=tol)
            temperature, a5 = self.unpack(sol.x)
            ok = sol.success and temperature > 0 and check_orientation(
                unpack_orientation(a5), tol=1e-9
            ) is None
            if ok:
                return float(temperature), a5
            if attempt == 0:
                horizon = 200.0 / self.shear_rate
                t, a = self.integrate(self.unpack(guess)[0], self.unpack(guess)[1],
                                      [0.0, horizon], rtol=1e-6, atol=1e-9)
                guess = self.state(t[-1], a[-1])
        raise SteadyStateError(
            f"no steady homogeneous state found at nu={self.nu}, shear_rate={self.shear_rate}:"
            f" {sol.message}"
        )

    def sphere_tstar(self) -> float:
        """Steady T/(d gamma_dot)^2 of plain kinetic theory, 2J/(15(1-e^2)).

        Infinite for e = 1 (no dissipation); returns the prescribed T* in
        prescribed mode.
        """
        if not self.evolves_temperature:
            return float(self.tstar)
        e = self.material.restitution
        j = closures.viscosity_correction(self.nu, e, self.material.nu_c)
        return float(2.0 * j / (15.0 * (1.0 - e**2))) if e < 1 else 1.0

    # -- diagnostics ---------------------------------------------------------

    def diagnostics(self, temperature, a_components) -> dict[str, np.ndarray]:
        """Derived outputs (S, theta, p, tau, T*, scaled stresses) for state(s)."""
        temperature = np.asarray(temperature, dtype=float)
        return derived_fields(self.nu, temperature, a_components,
                              simple_shear_gradient(self.shear_rate), self.material,
                              self.shear_rate)
