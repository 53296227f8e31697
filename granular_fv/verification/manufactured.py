"""Manufactured solutions for verifying the finite-volume engine (1D, along y).

A manufactured state q*(y, t) is chosen (smooth, non-trivial in all nine
fields, admissible everywhere); the continuous balance laws
(:func:`granular_fv.physics.balance.rates`, the one pointwise statement of
them) are evaluated on it and the residual is fed to the engine as a
volumetric source.  The engine must then reproduce q* with
its order of accuracy.  Spatial derivatives of the fields are analytic;
derivatives of the fluxes (sigma_iy, kappa dT/dy) are taken by sixth-order
central differences of the analytic flux, whose error (~1e-13) is far below
the discretisation errors measured.  The mass source is the exact cell
average of d(nu v_y)/dy (uniform cells), so it adds no mass to the domain.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_fv.numerics.fields import A_ROWS, DPDY, NF, NU, TEMP, VX, VY
from granular_fv.physics import balance
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters

#: Sixth-order central difference weights for d/dy at offsets -3..3.
D6_WEIGHTS = np.array([-1.0, 9.0, -45.0, 0.0, 45.0, -9.0, 1.0]) / 60.0


@dataclass(frozen=True)
class ManufacturedState:
    """q*(y, t) on [0, H]: v_y vanishes on the walls, so no mass crosses them.

    Time enters through ``1 + amplitude sin(omega t)`` on the parts of the
    fields that vanish on the walls (wall data stay constant).
    """

    height: float = 0.02  # H [m]
    nu0: float = 0.45  # mean volume fraction
    wall_speed: float = 2.0  # U [m/s]
    temperature0: float = 0.01  # T scale [m^2/s^2]
    vy0: float = 0.02  # amplitude of v_y [m/s]
    amplitude: float = 0.0  # relative amplitude of the time modulation
    omega: float = 50.0  # [1/s]
    nu_wall_gradient: bool = True  # False: d nu/dy = 0 on the walls (for the -mu grad nu flux)
    #: wavenumber, in units of pi/H, of the parts written s2, c2 below; the time-modulated
    #: parts vanish on the walls for any mode but ν's with ``nu_wall_gradient=False``, which
    #: vanishes at the top wall for even modes only
    second_mode: int = 2

    def _modulation(self, t):
        return 1.0 + self.amplitude * np.sin(self.omega * t)

    def _modulation_rate(self, t):
        return self.amplitude * self.omega * np.cos(self.omega * t)

    def fields(self, y, t):
        """(q, dq/dy, dq/dt), each (9, len(y)), in the order of granular_fv.numerics.fields."""
        h, k = self.height, np.pi / self.height
        s, c = np.sin(k * y), np.cos(k * y)
        k2 = self.second_mode * k
        s2, c2 = np.sin(k2 * y), np.cos(k2 * y)
        mod, rate = self._modulation(t), self._modulation_rate(t)
        u, t0 = self.wall_speed, self.temperature0
        # (value, d/dy) of the constant part, and of the modulated part (vanishes on walls)
        nu_var = ((0.02 * self.nu0 * s2, 0.02 * self.nu0 * k2 * c2) if self.nu_wall_gradient
                  else (0.02 * self.nu0 * (1 - c2), 0.02 * self.nu0 * k2 * s2))
        parts = [
            ((self.nu0 * (1 + 0.06 * c), -self.nu0 * 0.06 * k * s), nu_var),
            ((u * (y / h - 0.5), u / h + 0 * y), (0.1 * u * s2, 0.1 * u * k2 * c2)),
            ((0 * y, 0 * y), (self.vy0 * s, self.vy0 * k * c)),
            ((t0 * (1 + 0.3 * c), -0.3 * t0 * k * s), (0.1 * t0 * s, 0.1 * t0 * k * c)),
            ((0.42 + 0.05 * c, -0.05 * k * s), (0.03 * s, 0.03 * k * c)),
            ((0.30 + 0.03 * c2, -0.03 * k2 * s2), (0.02 * s, 0.02 * k * c)),
            ((0.08 + 0.04 * c, -0.04 * k * s), (0.03 * s2, 0.03 * k2 * c2)),
            ((0.03 * c, -0.03 * k * s), (0.01 * s, 0.01 * k * c)),
            ((0.02 + 0.01 * c2, -0.01 * k2 * s2), (0.01 * s2, 0.01 * k2 * c2)),
        ]
        q = np.array([base[0] + mod * var[0] for base, var in parts])
        dq = np.array([base[1] + mod * var[1] for base, var in parts])
        dt = np.array([rate * var[0] for _base, var in parts])
        return q, dq, dt


class ManufacturedSource:
    """Volumetric source that makes q* an exact solution of the continuous equations:
    the engine's rows (:func:`~granular_fv.physics.balance.conserved_weights`) times
    ``dq*/dt - rates(q*)`` of :func:`granular_fv.physics.balance.rates`."""

    def __init__(self, state: ManufacturedState, material: Material,
                 orientation: OrientationParameters, gravity=(0.0, 0.0),
                 orientation_diffusivity: float = 0.0, density_gradient_flux: bool = False):
        self.state = state
        self.material = material
        self.orientation = orientation
        self.gravity = np.asarray(gravity, float)
        self.extensions = balance.Extensions(orientation_diffusivity, density_gradient_flux)

    def flux_divergence(self, y, t):
        """d/dy of :func:`~granular_fv.physics.balance.y_fluxes` of q* (sixth order)."""
        h = 1e-3 * self.state.height
        return sum(w * balance.y_fluxes(*self.state.fields(y + k * h, t)[:2], self.material,
                                        self.extensions)
                   for k, w in zip(range(-3, 4), D6_WEIGHTS, strict=True) if w != 0.0) / h

    def __call__(self, t, y):
        m = self.material
        q, dq, dqt = self.state.fields(y, t)
        rates = balance.rates(q, dq, self.flux_divergence(y, t), m, self.orientation,
                              self.gravity)
        s = np.zeros((NF, len(y)))
        s[:DPDY] = balance.conserved_weights(q, m) * (dqt - rates)
        # mass: the exact cell average of d(nu v_y)/dy, so that the source adds no
        # mass to the closed domain (the flux vanishes on the walls)
        half = 0.5 * (y[1] - y[0]) if len(y) > 1 else 0.5 * self.state.height
        flux = [self.state.fields(y + sgn * half, t)[0] for sgn in (1.0, -1.0)]
        s[NU] = dqt[NU] + (flux[0][NU] * flux[0][VY] - flux[1][NU] * flux[1][VY]) / (2 * half)
        return s


# --- drivers shared by the tests and scripts/convergence.py -----------------------

#: Material and orientation of the verification problem: all terms active
#: (alpha != 0, phi and psi from the fits, e < 1).
VERIFICATION_MATERIAL = Material(2500.0, 1e-3, 0.9, 0.5, 0.8, 0.67)
VERIFICATION_ORIENTATION = OrientationParameters()
#: Gravity of the verification problem [m/s^2] (|g| = 9.81, 30 degrees from the normal).
VERIFICATION_GRAVITY = (9.81 * np.sin(np.pi / 6), -9.81 * np.cos(np.pi / 6))
SCALES = np.array([0.45, 2.0, 2.0, 0.01, 1.0, 1.0, 1.0, 1.0, 1.0, 1e5])


def verification_engine(n: int, state: ManufacturedState, source_extensions=None,
                        **extensions):
    """Engine with no-slip, fixed-T walls carrying the manufactured wall data.

    ``extensions``: ``orientation_diffusivity`` (then A is fixed at the walls
    too) and ``density_gradient_flux``, passed to the engine and (unless
    ``source_extensions`` is given) to the source.
    """
    from granular_fv.model.boundaries import WallCondition
    from granular_fv.model.engine import Engine, SweepSettings

    q_wall = state.fields(np.array([0.0, state.height]), 0.0)[0]
    walls = tuple(WallCondition("no_slip", q_wall[VX, i], 0.5, "fixed", q_wall[TEMP, i], 0.9,
                                "fixed", tuple(q_wall[A_ROWS, i])) for i in (0, 1))
    source = ManufacturedSource(state, VERIFICATION_MATERIAL, VERIFICATION_ORIENTATION,
                                VERIFICATION_GRAVITY,
                                **(extensions if source_extensions is None
                                   else source_extensions))
    engine = Engine(VERIFICATION_MATERIAL, VERIFICATION_ORIENTATION, n, state.height, walls,
                    VERIFICATION_GRAVITY, source=source,
                    sweep=SweepSettings(tolerance=1e-11, max_sweeps=30), **extensions)
    q = np.zeros((NF, n))
    q[:DPDY] = state.fields(engine.geometry.y, 0.0)[0]
    q[DPDY] = engine.cell_pressure_gradient(q)
    engine.set_state(q)
    return engine


def steady_errors(n: int, state: ManufacturedState = ManufacturedState(),
                  source_extensions=None, **extensions):
    """Scaled errors |q - q*| / scale (9, n) of the steady manufactured problem."""
    from granular_fv.problems.base import EngineModel
    from granular_fv.workflows.simulation import Schedule, Simulation

    engine = verification_engine(n, state, source_extensions, **extensions)
    schedule = Schedule(t_end=1e4, dt=1e-3, dt_max=1e3, output_every=1e9, steady_tol=1e-13,
                        time_scale=0.01, max_wall_time=600.0, max_steps=5000,
                        progress_interval=0.0)
    status = Simulation(EngineModel(engine, 100.0), schedule, SCALES).run(write_initial=False)
    if status != "steady":
        raise RuntimeError(f"manufactured problem on {n} cells did not reach steady state")
    exact = state.fields(engine.geometry.y, 0.0)[0]
    return np.abs(engine.state[:DPDY] - exact) / SCALES[:DPDY, None]


def transient_state(n: int, dt: float, t_end: float, state: ManufacturedState):
    """Fields (9, n) at t_end from the exact start, fixed backward-Euler steps dt."""
    engine = verification_engine(n, state)
    steps = int(round(t_end / dt))
    for k in range(steps):
        ok, sweeps, _, _ = engine.step(dt, (k + 1) * dt, SCALES)
        if not ok:
            raise RuntimeError(f"sweeps did not converge at step {k + 1}, dt = {dt}")
    return engine.state[:DPDY]
