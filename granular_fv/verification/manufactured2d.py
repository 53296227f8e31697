"""Manufactured solutions on x-periodic 2D meshes (docs/numerics.md, "2D meshes").

The state is the 1D manufactured state of :mod:`~granular_fv.verification.manufactured`,
with its second mode at 3 pi / H (``COLUMN``), plus, in every field, a part that varies
along x, ``a_f w_f(y) cos(k x + phase_f)`` with k = 2 pi / L and w_f = sin(pi y / H) for
the fields with wall data (v_x, v_y, T, A: the walls keep the columns' data) and
w = 1 + cos(pi y / H)/2 for nu.  The
continuous 2D balance laws (:func:`granular_fv.physics.balance.rates_2d`) on it
give the source; flux divergences are sixth-order central differences of the
analytic fluxes (:func:`~granular_fv.physics.balance.fluxes_2d`) along x and y,
and the mass source is the exact face-difference of nu v over each cell's
faces, so that it adds no mass to the periodic box.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from granular_fv.numerics.fields import DPDY, NF, NU, VX, VY
from granular_fv.physics import balance
from granular_fv.verification.manufactured import (
    D6_WEIGHTS,
    SCALES,
    VERIFICATION_GRAVITY,
    VERIFICATION_MATERIAL,
    VERIFICATION_ORIENTATION,
    ManufacturedState,
    verification_engine,
)

#: The columns' state: the 1D state with its second mode sin(3 pi y / H) instead of
#: sin(2 pi y / H).  With the mode 2 the L1 errors on 64^2 carry an O(h^3) part of 11-19 %
#: of their O(h^2) part for nu, T and A (orders 1.89-1.93 from 64^2 to 128^2, deviations
#: halving with each refinement), chiefly the responses to the wall cells' first-order
#: truncation errors (9-27 % of the A errors on 64 cells) and to the interior truncation of
#: the A and T rows; with the mode 3 the interior error is larger and the wall cells'
#: responses smaller (at most 8 % of any field's error on 64 cells), and 64^2 resolves the
#: error expansion to about 1/10 per term (docs/two_dimensional.md, "Verification";
#: scripts/mms_error_sources.py).
COLUMN = ManufacturedState(second_mode=3)
#: Amplitudes of the x-dependent parts (nu, v_x, v_y, T, five A components), in the
#: fields' units, and their phases.
X_AMPLITUDES = (0.02 * 0.45, 0.1 * 2.0, 0.02, 0.1 * 0.01, 0.02, 0.015, 0.02, 0.01, 0.01)
X_PHASES = (0.0, 0.7, 1.9, 2.6, 0.4, 1.3, 3.0, 4.1, 5.2)


@dataclass(frozen=True)
class ManufacturedState2D:
    """q*(x, y) on [0, L) x [0, H], periodic in x (steady)."""

    column: ManufacturedState = COLUMN
    length: float = 0.02  # L [m]

    def fields(self, x, y):
        """(q, dq/dx, dq/dy), each (9, ny, nx), at points x (nx,) and y (ny,)."""
        x, y = np.asarray(x, float), np.asarray(y, float)
        q1, dq1, _ = self.column.fields(y, 0.0)
        k, ky = 2.0 * np.pi / self.length, np.pi / self.column.height
        ny, nx = len(y), len(x)
        q = np.repeat(q1[:, :, None], nx, axis=2)
        dqy = np.repeat(dq1[:, :, None], nx, axis=2)
        dqx = np.zeros_like(q)
        for f in range(len(X_AMPLITUDES)):
            if f == NU:
                w, dw = 1.0 + 0.5 * np.cos(ky * y), -0.5 * ky * np.sin(ky * y)
            else:
                w, dw = np.sin(ky * y), ky * np.cos(ky * y)
            arg = k * x + X_PHASES[f]
            a = X_AMPLITUDES[f]
            q[f] += a * np.outer(w, np.cos(arg))
            dqx[f] += -a * k * np.outer(w, np.sin(arg))
            dqy[f] += a * np.outer(dw, np.cos(arg))
        return q.reshape(9, ny, nx), dqx, dqy


class ManufacturedSource2D:
    """``source(t, x, y)`` (NF, ny, nx): the engine's rows times ``-rates_2d(q*)``."""

    def __init__(self, state: ManufacturedState2D):
        self.state = state
        self.material = VERIFICATION_MATERIAL

    def flux_divergence(self, x, y):
        """d/dx_j of :func:`~granular_fv.physics.balance.fluxes_2d` at q* (sixth order)."""
        hx, hy = 1e-3 * self.state.length, 1e-3 * self.state.column.height
        total = 0.0
        for k, w in zip(range(-3, 4), D6_WEIGHTS, strict=True):
            if w == 0.0:
                continue
            fx = balance.fluxes_2d(*self.state.fields(x + k * hx, y), self.material)[0]
            fy = balance.fluxes_2d(*self.state.fields(x, y + k * hy), self.material)[1]
            total = total + w * (fx / hx + fy / hy)
        return total

    def __call__(self, t, x, y):
        m = self.material
        q, dqx, dqy = self.state.fields(x, y)
        rates = balance.rates_2d(q, dqx, dqy, self.flux_divergence(x, y), m,
                                 VERIFICATION_ORIENTATION, VERIFICATION_GRAVITY)
        s = np.zeros((NF,) + q.shape[1:])
        s[:DPDY] = -balance.conserved_weights(q, m) * rates
        hx, hy = 0.5 * (x[1] - x[0]), 0.5 * (y[1] - y[0])
        flux = [self.state.fields(x + sgn * hx, y)[0] for sgn in (1.0, -1.0)]
        s[NU] = (flux[0][NU] * flux[0][VX] - flux[1][NU] * flux[1][VX]) / (2 * hx)
        flux = [self.state.fields(x, y + sgn * hy)[0] for sgn in (1.0, -1.0)]
        s[NU] += (flux[0][NU] * flux[0][VY] - flux[1][NU] * flux[1][VY]) / (2 * hy)
        return s


def verification_engine_2d(n: int, state: ManufacturedState2D = ManufacturedState2D()):
    """Engine2D on n x n cells with the 1D verification walls and the 2D source,
    started from q*."""
    from granular_fv.model.engine2d import Engine2D

    column = verification_engine(n, state.column)
    column.source = None  # the 2D source replaces the columns' own
    engine = Engine2D(column, n, state.length, source=ManufacturedSource2D(state))
    g = engine.geometry
    q = np.zeros((NF, g.ny, g.nx))
    q[:DPDY] = state.fields(g.x, g.y)[0]
    q[DPDY] = engine.cell_pressure_gradient(q)
    engine.set_state(g.flat(q))
    return engine


def steady_errors_2d(n: int, state: ManufacturedState2D = ManufacturedState2D(),
                     dt: float = 1e4, steps: int = 1, tolerance: float = 1e-8):
    """Scaled errors |q - q*| / scale (9, ny, nx) of the steady 2D problem: large
    backward-Euler steps from q* (the transient term is then negligible), sweeps to
    ``tolerance`` (far below the errors measured, above the round-off of the solves)."""
    engine = verification_engine_2d(n, state)
    engine.sweep_settings = dataclasses.replace(engine.sweep_settings, tolerance=tolerance)
    for k in range(steps):
        ok, _, _, _ = engine.step(dt, (k + 1) * dt, SCALES)
        if not ok:
            raise RuntimeError(f"the 2D manufactured problem on {n}^2 cells did not converge")
    g = engine.geometry
    exact = state.fields(g.x, g.y)[0]
    return np.abs(g.grid(engine.state)[:DPDY] - exact) / SCALES[:DPDY, None, None]
