"""The time loop of every case kind: steps, stop criteria, snapshots, restarts.

:class:`Simulation` owns the loop (cases never write loops).  It drives a
*model*, the object a problem (:mod:`granular_fv.problems`) builds, with

* ``state`` / ``set_state(q)``: the state (fields first);
* ``step(dt, t_new, scales) -> (converged, sweeps, residual, update)``: advance
  from the current state to ``t_new`` (the finite-volume engine: backward Euler
  with nonlinear sweeps; the 0-D problem: an implicit ODE integration);
* ``check(q, t, step)``: raise :class:`~granular_fv.errors.DivergenceError`
  when q is not admissible (:mod:`granular_fv.physics.invariants`);
* ``snapshot(q, t) -> (fields, walls)``: what a snapshot stores;
* ``location(point)`` and ``field_names``: where and what, for messages;
* ``fixed_steps``: True when steps are the output interval (no adaptivity);
* optionally ``rate(new, old, dt)``: the scaled rate of change for the steady
  test (default: the difference quotient of the step).

Callbacks (``callbacks``: callables ``f(sim) -> str | None``) run after every
accepted step; one that returns a status string stops the run with that status
(a problem's own stop criteria, e.g. a monitor of the flow's evolution).

A step is accepted when it converges and the new state is admissible;
otherwise it is retried with half the step.  Easy steps (few sweeps) let the
step grow (``GROWTH``) up to ``dt_max``.  The run stops at ``t_end``, at
steady state (every field's scaled rate of change below ``steady_tol`` per
unit of the time scale), at the wall-time limit or the step limit.

Snapshots are written after the first step that reaches each multiple of
``output.every`` (with ``output.exact_times`` the step is shortened to land on
it), at the start and at the end.  Each snapshot stores the step size the run
would take next, so a restart from the file continues exactly as the
uninterrupted run.
"""

from __future__ import annotations

import collections
import logging
import math
import time as _time
from dataclasses import dataclass

import numpy as np

from granular_fv.errors import DivergenceError
from granular_fv.io.progress import Progress, note
from granular_fv.io.snapshots import SnapshotWriter

log = logging.getLogger(__name__)

#: A step below steady_tol is steady only if the residual of the steady equations, as a
#: rate (the model's ``steady_rate``), is below max(STEADY_RESIDUAL_FACTOR steady_tol,
#: STEADY_RESIDUAL_FLOOR).  The converged sweeps leave an update of ~sweep_tol, which the
#: stiff rows (conduction, the pressure gradient) amplify in the residual: ~2x steady_tol at
#: the bundled cells' steady states, ~7e-10 for the manufactured problem at steady_tol =
#: 1e-13; a step that merely changed nothing (too small, or a stalled sweep) leaves O(1).
STEADY_RESIDUAL_FACTOR = 100.0
STEADY_RESIDUAL_FLOOR = 1e-6
#: Watchdog: a run whose last COLLAPSE_STEPS accepted steps have a median below
#: COLLAPSE_FRACTION of the largest step its schedule allows (the time scale 1/gamma_dot, or
#: run.dt_max, run.t_end or, with output.exact_times, output.every where smaller) has
#: stalled: at that pace one time scale takes 1e4 steps, and a steady state (1e3 to 1e4 time
#: scales) 1e7 or more (the bundled cells reach it in 11 and 13 steps).
COLLAPSE_FRACTION = 1e-4
COLLAPSE_STEPS = 100
#: Step growth after a step that converged within the given number of sweeps.
GROWTH = ((5, 4.0), (8, 2.5), (10, 1.5))
MIN_DT_FRACTION = 1e-10  # give up when dt falls below this fraction of the first step


@dataclass(frozen=True)
class Schedule:
    """Stop criteria and output times of a run."""

    t_end: float  # [s]
    dt: float  # first step [s]
    dt_max: float  # [s]
    output_every: float  # [s]
    steady_tol: float  # dimensionless rate, per unit of time_scale (0: never)
    time_scale: float  # 1/gamma_dot [s]
    max_wall_time: float  # [s]
    max_steps: int
    progress_interval: float  # [s] of wall time; 0 for quiet runs
    exact_times: bool = False  # shorten steps to land on output times


class Simulation:
    """Run a model from its state to a stop criterion, writing snapshots."""

    def __init__(self, model, schedule: Schedule, scales: np.ndarray,
                 writer: SnapshotWriter | None = None, callbacks=()):
        self.model = model
        self.callbacks = list(callbacks)
        self.schedule = schedule
        self.scales = np.asarray(scales, dtype=float)
        self.writer = writer
        self.time = 0.0
        self.step = 0
        self.dt = schedule.dt
        self.rate = np.inf  # last scaled rate of change
        self.steady_residual = float("nan")  # the steady residual as a rate, when checked
        self._recent = collections.deque(maxlen=COLLAPSE_STEPS)  # the last accepted steps
        self._last_cut: DivergenceError | None = None  # why the last step was cut (None: sweeps)
        self.history: list[tuple[float, float, int, float]] = []  # (t, dt, sweeps, residual)
        self.rejected = 0  # steps retried with a smaller dt
        self.sweeps = 0  # sweeps of every step tried
        self._skipped_noted = False  # a step passed output times without their snapshots

    @property
    def engine(self):
        """The finite-volume engine of an engine model (the model itself otherwise)."""
        return getattr(self.model, "engine", self.model)

    # -- output ------------------------------------------------------------

    def snapshot(self, q: np.ndarray | None = None):
        """(fields, walls) of the state q (default: the current one) for snapshots."""
        return self.model.snapshot(self.model.state if q is None else q, self.time)

    def write(self) -> None:
        if self.writer is None:
            return
        fields, walls = self.snapshot()
        self.writer.write(self.time, self.step, self.dt, fields, walls)

    def _note_skipped_outputs(self, t_out: float, dt: float) -> None:
        """Say, once per run (a progress note, unless quiet), when a step passes output
        times after the one it writes: their snapshots are not written (output.exact_times
        lands on each)."""
        every = self.schedule.output_every
        passed = math.floor((self.time - t_out) / every * (1 + 1e-12) + 1e-9)
        if passed > 0 and not self._skipped_noted:
            self._skipped_noted = True
            text = (f"t = {self.time:.6g} s: a step of {dt:.3g} s passed {passed} output "
                    f"times after t = {t_out:.6g} s (output.every = {every:g} s); no snapshot "
                    f"is written at those (output.exact_times = true writes one at each)")
            log.info(text)
            if self.schedule.progress_interval > 0:
                note(text)

    # -- loop ----------------------------------------------------------------

    def _next_output(self) -> float:
        every = self.schedule.output_every
        k = math.floor(self.time / every * (1 + 1e-12) + 1e-9) + 1
        return min(k * every, self.schedule.t_end)

    def _largest_step(self) -> float:
        """The largest step the schedule allows: the time scale, run.dt_max, run.t_end and,
        with exact output times, output.every [s]."""
        s = self.schedule
        return min(s.time_scale, s.dt_max, s.t_end, s.output_every if s.exact_times else np.inf)

    def _watch_step_size(self, dt: float) -> None:
        """Stop a run whose step size has collapsed (exit 3), the last state on disk, naming
        why its steps were cut: the state leaving the admissible set, or the sweeps."""
        self._recent.append(dt)
        if len(self._recent) < COLLAPSE_STEPS:
            return
        largest = self._largest_step()
        pace = float(np.median(self._recent)) / largest  # a few large steps do not count
        if pace >= COLLAPSE_FRACTION:
            return
        if self.writer is not None and self.writer.last_time != self.time:
            self.write()
        cut = self._last_cut
        why = (f"steps are cut where the state leaves the admissible set ({cut.detail}): the "
               f"solution runs into its edge" if cut else "the sweeps cannot advance the "
               "solution (see solver.max_sweeps and solver.sweep_tol)")
        raise DivergenceError(self.time + dt, self.step + 1, cut.field if cut else "dt",
                              cut.location if cut else "every cell",
                              f"the step size collapsed: the median of the last "
                              f"{COLLAPSE_STEPS} steps is {pace:.2g} of the largest step "
                              f"allowed ({largest:.3g} s), below {COLLAPSE_FRACTION:g} (dt = "
                              f"{dt:.3g} s); {why}")

    def _steady_confirmed(self) -> bool:
        """The steady equations' residual is small too (models with ``steady_rate``)."""
        if not hasattr(self.model, "steady_rate"):
            return True
        self.steady_residual = self.model.steady_rate(self.model.state, self.time,
                                                      self.scales, self.schedule.time_scale)
        bound = max(STEADY_RESIDUAL_FACTOR * self.schedule.steady_tol, STEADY_RESIDUAL_FLOOR)
        confirmed = self.steady_residual < bound
        if not confirmed:
            log.info("t = %.6g s: rate %.3g below steady_tol but steady residual %.3g: "
                     "not steady", self.time, self.rate, self.steady_residual)
        return confirmed

    def _rate(self, new, old, dt) -> float:
        if hasattr(self.model, "rate"):
            return self.model.rate(new, old, dt)
        return float(np.max(np.abs(new - old) / (dt * self.scales[:, None]))
                     * self.schedule.time_scale)

    def run(self, write_initial: bool = True) -> str:
        """Advance to a stop criterion; returns why it stopped."""
        s, model = self.schedule, self.model
        if not write_initial and self.time >= s.t_end * (1 - 1e-12):
            return "end_time"  # a restart of a run that reached t_end: nothing to do
        if write_initial:
            model.check(model.state, self.time, self.step)
            self.write()
        progress = Progress(self.time, s.t_end, s.progress_interval, steady_tol=s.steady_tol)
        wall0 = _time.perf_counter()
        dt_min = s.dt * MIN_DT_FRACTION
        status = "end_time"
        last_error: DivergenceError | None = None
        while self.time < s.t_end * (1 - 1e-12):
            if self.step >= s.max_steps:
                status = "max_steps"
                break
            if _time.perf_counter() - wall0 > s.max_wall_time:
                status = "wall_time"
                break
            t_out = self._next_output()
            dt_try = min(self.dt, (t_out if s.exact_times else s.t_end) - self.time)
            old = model.state
            converged, sweeps, residual, _ = model.step(dt_try, self.time + dt_try, self.scales)
            new = model.state
            self.sweeps += sweeps
            inadmissible = None
            if converged:
                try:
                    model.check(new, self.time + dt_try, self.step + 1)
                except DivergenceError as err:
                    converged, last_error, inadmissible = False, err, err
            if not converged:
                self._last_cut = inadmissible
                model.set_state(old)
                self.rejected += 1
                self.dt = dt_try * 0.5
                log.debug("step %d cut to dt = %.3g (sweeps %d)", self.step + 1, self.dt, sweeps)
                if self.dt < dt_min:
                    self._diverged(last_error, new, dt_try)
                continue
            last_error = None
            self._watch_step_size(dt_try)
            self.rate = self._rate(new, old, dt_try)
            self.time += dt_try
            self.step += 1
            self.history.append((self.time, dt_try, sweeps, residual))
            if dt_try == self.dt and not model.fixed_steps:
                factor = next((f for limit, f in GROWTH if sweeps <= limit), 1.0)
                self.dt = min(self.dt * factor, s.dt_max)
            steady = s.steady_tol > 0 and self.rate < s.steady_tol and self._steady_confirmed()
            stop = "steady" if steady else next(
                (r for r in (f(self) for f in self.callbacks) if r), None)
            if stop or self.time >= t_out * (1 - 1e-12):
                self._note_skipped_outputs(t_out, dt_try)
                self.write()
            progress.update(self.step, self.time, dt_try, residual,
                            note=f"sweeps {sweeps} rate {self.rate:.2e}", rate=self.rate)
            if self.writer is not None:  # no snapshot waits for the next beyond the interval
                self.writer.flush_due()
            if stop:
                status = stop
                break
        if self.writer is not None and self.writer.count and \
                self.writer.last_time != self.time:
            self.write()
        progress.update(self.step, self.time, self.dt, float("nan"), force=s.progress_interval > 0,
                        note=status)
        return status

    def _diverged(self, err: DivergenceError | None, bad: np.ndarray, dt: float):
        """Stop: the last good state is already on disk; say where it went wrong."""
        if self.writer is not None and self.writer.last_time != self.time:
            self.write()
        if err is None:
            state = np.reshape(self.model.state, (len(self.scales), -1))
            bad = np.reshape(bad, state.shape)
            finite = np.isfinite(bad)
            row, cell = (np.argwhere(~finite)[0] if not finite.all() else
                         np.unravel_index(np.argmax(np.abs(bad - state)
                                                    / self.scales[:, None]), bad.shape))
            err = DivergenceError(self.time + dt, self.step + 1, self.model.field_names[row],
                                  self.model.location(cell),
                                  "the nonlinear sweeps did not converge even with dt = "
                                  f"{dt:.3g} s")
        raise err
