"""One backward-Euler step as nonlinear sweeps: the loop, its test and the exact mass.

Both engines (:class:`~granular_fv.model.engine.Engine` on a 1D mesh and
:class:`~granular_fv.model.engine2d.Engine2D` on an x-periodic 2D mesh) take their
steps through :func:`step`: each sweep linearises about the latest iterate and solves
one linear system (the engine's ``solve_sweep``); the sweeps stop once the largest
scaled update is below the tolerance and below ``CHANGE_FRACTION`` of the step's own
change (so that slow approaches to a steady state are resolved), but never below
``UPDATE_FLOOR`` (round-off).  Iterates are held above ``nu_floor`` (:func:`apply_floor`)
and must be admissible (finite, 0 < nu < nu_c, T > 0); on convergence the total of nu
is set from the exact conservation law (:func:`restore_total`).
"""

from __future__ import annotations

import logging

import numpy as np

from granular_fv.model.mass import apply_floor, restore_total
from granular_fv.numerics.fields import NU, TEMP

log = logging.getLogger(__name__)

#: Sweeps also stop only once the update is below this fraction of the step's change ...
CHANGE_FRACTION = 1e-2
#: ... or below this absolute scaled update (round-off of the direct solve).
UPDATE_FLOOR = 1e-13


def admissible(q: np.ndarray, nu_c: float) -> bool:
    """Finite, 0 < nu < nu_c and T > 0: the closures can be evaluated at q."""
    return bool(np.all(np.isfinite(q)) and np.all(q[TEMP] > 0.0) and np.all(q[NU] > 0.0)
                and np.all(q[NU] < nu_c))


def near_vacuum(nu: np.ndarray, settings) -> np.ndarray:
    """The cells whose nu is at most ``nu_vacuum`` (or the floor): a near vacuum, whose
    mass, and with it momentum, energy and orientation, is negligible (none without
    a ``nu_vacuum``)."""
    vacuum = max(settings.nu_floor, settings.nu_vacuum)
    return nu <= vacuum if vacuum > 0.0 else np.zeros(np.shape(nu), bool)


def vacuum_out_of_tests(nu: np.ndarray, settings) -> np.ndarray:
    """The near-vacuum cells the steady test leaves out: all of them with
    ``vacuum_fields = "all"``, none with "nu" (whose sweep test leaves out only their nu)."""
    if settings.vacuum_fields == "all":
        return near_vacuum(nu, settings)
    return np.zeros(np.shape(nu), bool)


def steady_rate(residual: np.ndarray, inertia: np.ndarray, q: np.ndarray, settings,
                scales: np.ndarray, time_scale: float) -> float:
    """``max |r/m| time_scale / scale`` of a residual r (NF, n) and its transient
    coefficients m (NF, n) at the state q: over the rows with a transient term (not G, nor
    T in prescribed mode) and the cells that :func:`vacuum_out_of_tests` keeps; the
    measure of both engines' steady test."""
    rows = np.all(inertia > 0.0, axis=1)
    cells = ~vacuum_out_of_tests(np.asarray(q)[NU], settings)
    rate = np.abs(residual[rows][:, cells] / inertia[rows][:, cells]) * time_scale
    return float(np.max(rate / scales[rows, None], initial=0.0))


def sweep_change(q0: np.ndarray, q1: np.ndarray, settings) -> np.ndarray:
    """|q1 - q0| of a sweep, without the near-vacuum cells (:func:`near_vacuum` in either
    iterate): their nu (``vacuum_fields = "nu"``) or every field of them ("all").  Next to
    the floor the linear solve and the floor take turns, and the sweeps would never
    settle; such cells carry no appreciable mass, momentum, energy or orientation
    (docs/numerics.md, "Time stepping"), and the exact-mass step keeps the hold-up."""
    change = np.abs(q1 - q0)
    vacuum = near_vacuum(q0[NU], settings) | near_vacuum(q1[NU], settings)
    if settings.vacuum_fields == "all":
        change[:, vacuum] = 0.0
    else:
        change[NU, vacuum] = 0.0
    return change


def step(engine, dt: float, t_new: float, scales: np.ndarray):
    """Sweeps of one backward-Euler step of ``engine`` from its state (the old one) to
    ``t_new``.

    The engine gives ``state``, ``set_state``, ``old`` (the step's start, set by
    ``begin_step(dt, t_new, scales)``), ``solve_sweep(q0, t_new, dt)`` (the next iterate and the
    linear residual at q0; RuntimeError when singular), ``sweep_settings``,
    ``material``, ``source_total(t_new)`` (the box total of the nu source, or 0),
    ``floor_mass``, ``max_mass_correction`` and ``end_step(converged, sweeps)``.
    Returns (converged, sweeps, residual, update); an iterate outside 0 < nu < nu_c,
    T > 0, or a singular linear system, ends the step unconverged (the caller cuts it).
    On return the engine holds the last iterate; the caller accepts or restores it.
    """
    settings = engine.sweep_settings
    engine.begin_step(dt, t_new, scales)
    old = engine.old
    update, residual = np.inf, np.nan
    for sweep in range(1, settings.max_sweeps + 1):
        q0 = engine.state
        try:
            q1, residual = engine.solve_sweep(q0, t_new, dt)
        except RuntimeError as err:  # a singular linear system
            log.debug("sweep %d: the linear solve failed (%s)", sweep, err)
            return engine.end_step(False, sweep, residual, np.inf)
        engine.floor_mass += apply_floor(q1[NU], settings.nu_floor)
        engine.set_state(q1)
        if not admissible(q1, engine.material.nu_c):  # the step is too large: cut it
            return engine.end_step(False, sweep, residual, np.inf)
        update = float(np.max(sweep_change(q0, q1, settings) / scales[:, None]))
        change = float(np.max(np.abs(q1 - old) / scales[:, None]))
        if update < max(UPDATE_FLOOR, min(settings.tolerance, CHANGE_FRACTION * change)):
            _restore_total_mass(engine, q1, old, dt * engine.source_total(t_new))
            return engine.end_step(True, sweep, residual, update)
    return engine.end_step(False, settings.max_sweeps, residual, update)


def _restore_total_mass(engine, q1, old, source_total) -> None:
    """Set the total of nu from the exact conservation law (uniform cells).

    The fluxes telescope, so the mass changes only by the linear solver's round-off;
    but at large steps the uniform component of nu is fixed only by the small transient
    term V/dt, and its round-off accumulates (2.7e-12 over a 200-cell run with 100 s
    steps).  The total is therefore set to ``sum(nu_old) + dt sum(source)``.  The
    relative shift applied is kept in ``max_mass_correction`` (tests assert it is
    round-off, < 1e-9).
    """
    target = old[NU].sum() + source_total
    correction = restore_total(q1[NU], target, engine.sweep_settings.nu_floor > 0.0)
    engine.max_mass_correction = max(engine.max_mass_correction, correction)
    engine.set_state(q1)
