"""The time loop: adaptive implicit steps, stop criteria, snapshots, restarts.

:class:`Simulation` owns the loop for every engine case (cases never write
loops).  Each step is backward Euler with nonlinear sweeps
(:meth:`granular_fv.model.engine.Engine.step`).  A step is accepted when the sweeps
converge and the new state is admissible (0 < nu < nu_c, T > 0, A positive
semi-definite; tr A = 1 holds by construction); otherwise it is retried with
half the step.  Easy steps (few sweeps) let the step grow (``GROWTH``) up to
``dt_max``.  The run stops at ``t_end``, at steady state (every field's
scaled rate of change below ``steady_tol`` per unit 1/shear-rate), at the
wall-time limit or the step limit.

Snapshots are written after the first step that reaches each multiple of
``output.every`` (with ``output.exact_times`` the step is shortened to land on
it), at the start and at the end.  Each snapshot stores the step
size the run would take next, so a restart from the file continues exactly as
the uninterrupted run.
"""

from __future__ import annotations

import logging
import math
import time as _time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from granular_fv.errors import DivergenceError
from granular_fv.io.case import Case
from granular_fv.io.progress import Progress
from granular_fv.io.snapshots import WALL_FIELDS, WALLS, SnapshotWriter, read_last
from granular_fv.model.boundaries import WallCondition
from granular_fv.model.engine import Engine, SweepSettings
from granular_fv.numerics.fields import A_ROWS, DPDY, ENGINE_FIELDS, NU, TEMP, VX, VY
from granular_fv.physics.closures import pressure
from granular_fv.physics.derived import derived_fields
from granular_fv.workflows.run import RunResult, check_state

log = logging.getLogger(__name__)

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
    """Run an :class:`Engine` from a state to a stop criterion, writing snapshots."""

    def __init__(self, engine: Engine, schedule: Schedule, scales: np.ndarray,
                 shear_rate: float, writer: SnapshotWriter | None = None):
        self.engine = engine
        self.schedule = schedule
        self.scales = np.asarray(scales, dtype=float)
        self.shear_rate = shear_rate
        self.writer = writer
        self.time = 0.0
        self.step = 0
        self.dt = schedule.dt
        self.rate = np.inf  # last scaled rate of change
        self.history: list[tuple[float, int, int, float]] = []  # (t, dt, sweeps, residual)
        self.rejected = 0  # steps retried with a smaller dt
        self.sweeps = 0  # sweeps of every step tried

    # -- output ------------------------------------------------------------

    def snapshot(self, q: np.ndarray | None = None):
        """State and derived fields (each (n,)) and wall quantities (each (2,)) for
        snapshots, from one evaluation of the discrete operator."""
        e = self.engine
        q = e.state if q is None else q
        it = e.assemble(q, self.time)
        out = {name: q[k] for k, name in enumerate(ENGINE_FIELDS)}
        out.update(derived_fields(q[NU], q[TEMP], q[A_ROWS].T, it.grad, e.material,
                                  self.shear_rate))
        return out, e.wall_diagnostics(q, it)

    def write(self) -> None:
        if self.writer is None:
            return
        fields, walls = self.snapshot()
        negative = fields["production"] < 0
        if np.any(negative):  # possible for alpha > 1/2 in extension-dominated flow
            y = self.engine.geometry.y[negative]
            log.warning("t = %.6g s: stress working -sigma:D < 0 in %d cells (y = %.4g .. "
                        "%.4g m), min %.3g W/m^3", self.time, int(negative.sum()), y.min(),
                        y.max(), float(fields["production"].min()))
        self.writer.write(self.time, self.step, self.dt, fields, walls)

    # -- loop ----------------------------------------------------------------

    def check(self, q: np.ndarray, t: float, step: int) -> None:
        y = self.engine.geometry.y
        check_state(t, step, q[NU], q[TEMP], q[A_ROWS].T, self.engine.material.nu_c,
                    where=lambda i: f"cell {i} (y = {y[i]:.6g} m)")

    def _next_output(self) -> float:
        every = self.schedule.output_every
        k = math.floor(self.time / every * (1 + 1e-12) + 1e-9) + 1
        return min(k * every, self.schedule.t_end)

    def run(self, write_initial: bool = True) -> str:
        """Advance to a stop criterion; returns why it stopped."""
        s, e = self.schedule, self.engine
        if write_initial:
            self.check(e.state, self.time, self.step)
            self.write()
        progress = Progress(self.time, s.t_end, s.progress_interval)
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
            old = e.state
            converged, sweeps, residual, _ = e.step(dt_try, self.time + dt_try, self.scales)
            new = e.state
            self.sweeps += sweeps
            if converged:
                try:
                    self.check(new, self.time + dt_try, self.step + 1)
                except DivergenceError as err:
                    converged, last_error = False, err
            if not converged:
                e.set_state(old)
                self.rejected += 1
                self.dt = dt_try * 0.5
                log.debug("step %d cut to dt = %.3g (sweeps %d)", self.step + 1, self.dt, sweeps)
                if self.dt < dt_min:
                    self._diverged(last_error, new, dt_try)
                continue
            last_error = None
            self.rate = float(np.max(np.abs(new - old) / (dt_try * self.scales[:, None]))
                              * s.time_scale)
            self.time += dt_try
            self.step += 1
            self.history.append((self.time, dt_try, sweeps, residual))
            if dt_try == self.dt:
                factor = next((f for limit, f in GROWTH if sweeps <= limit), 1.0)
                self.dt = min(self.dt * factor, s.dt_max)
            steady = s.steady_tol > 0 and self.rate < s.steady_tol
            if steady or self.time >= t_out * (1 - 1e-12):
                self.write()
            progress.update(self.step, self.time, dt_try, residual,
                            note=f"sweeps {sweeps} rate {self.rate:.2e}")
            if steady:
                status = "steady"
                break
        if self.writer is not None and self.writer.count and status != "steady" and \
                self._last_written_time() != self.time:
            self.write()
        progress.update(self.step, self.time, self.dt, float("nan"), force=s.progress_interval > 0,
                        note=status)
        return status

    def _last_written_time(self) -> float:
        f = self.writer.file
        return float(f["time"][self.writer.count - 1])

    def _diverged(self, err: DivergenceError | None, bad: np.ndarray, dt: float):
        """Stop: the last good state is already on disk; say where it went wrong."""
        if self.writer is not None and self._last_written_time() != self.time:
            self.write()
        if err is None:
            finite = np.isfinite(bad)
            row, cell = (np.argwhere(~finite)[0] if not finite.all() else
                         np.unravel_index(np.argmax(np.abs(bad - self.engine.state)
                                                    / self.scales[:, None]), bad.shape))
            y = self.engine.geometry.y[cell]
            err = DivergenceError(self.time + dt, self.step + 1, ENGINE_FIELDS[row],
                                  f"cell {cell} (y = {y:.6g} m)",
                                  "the nonlinear sweeps did not converge even with dt = "
                                  f"{dt:.3g} s")
        raise err


# --- cases -> engine ------------------------------------------------------------


def walls_from_case(case: Case) -> tuple[WallCondition, WallCondition]:
    """The engine's walls: ``case.boundary("bottom")`` at y = 0 moving at -U/2 and
    ``case.boundary("top")`` at y = H moving at +U/2 (U = flow.wall_speed)."""
    u = case.flow.wall_speed
    walls = []
    for side, sign in (("bottom", -1.0), ("top", 1.0)):
        b = case.boundary(side)
        a_wall = tuple(float(v) for v in case.boundary_orientation(side))
        walls.append(WallCondition(b.type, sign * 0.5 * u, b.specularity, b.temperature,
                                   b.wall_temperature, b.wall_restitution, b.orientation,
                                   a_wall))
    return tuple(walls)


def engine_from_case(case: Case) -> Engine:
    g = case.gravity
    beta = np.radians(g.incline_deg)
    gravity = (g.magnitude * np.sin(beta), -g.magnitude * np.cos(beta))
    return Engine(case.material_model(), case.orientation_model(), case.grid.ny,
                  case.grid.height, walls_from_case(case), gravity,
                  SweepSettings(case.solver.sweep_tol, case.solver.max_sweeps,
                                assembly=case.solver.assembly),
                  prescribed_temperature=prescribed_temperature(case),
                  orientation_diffusivity=case.orientation.diffusivity,
                  density_gradient_flux=case.temperature.density_gradient_flux)


def prescribed_temperature(case: Case) -> float | None:
    """T = T* (d gamma_dot)^2 at the nominal shear rate in prescribed mode, else None."""
    if case.temperature.mode != "prescribed":
        return None
    return case.temperature.tstar * (case.material.diameter * case.shear_rate()) ** 2


def initial_state(case: Case, engine: Engine) -> np.ndarray:
    """Shear cell start: cosine perturbation of nu and T, linear v_x, given A."""
    y, h = engine.geometry.y, case.grid.height
    eps = case.flow.initial_perturbation
    wave = np.cos(np.pi * y / h)
    q = np.zeros((len(ENGINE_FIELDS), len(y)))
    q[NU] = case.flow.nu * (1 + eps * wave)
    q[VX] = case.flow.wall_speed * (y / h - 0.5)
    q[VY] = 0.0
    t_scale = (case.material.diameter * case.shear_rate()) ** 2
    q[TEMP] = case.temperature.initial_tstar * t_scale * (1 - eps * wave)
    if case.temperature.mode == "prescribed":
        q[TEMP] = prescribed_temperature(case)
    q[A_ROWS] = case.initial_orientation()[:, None]
    q[DPDY] = engine.cell_pressure_gradient(q)
    return q


def field_scales(case: Case) -> np.ndarray:
    """Typical magnitudes for the sweep and steady tolerances."""
    s = np.ones(len(ENGINE_FIELDS))
    s[NU] = case.flow.nu
    s[VX] = s[VY] = case.flow.wall_speed
    tstar = (case.temperature.tstar if case.temperature.mode == "prescribed"
             else case.temperature.initial_tstar)
    s[TEMP] = tstar * (case.material.diameter * case.shear_rate()) ** 2
    # G enters the equations only times dy (pressure smoothing, wall extrapolation)
    dy = case.grid.height / case.grid.ny
    s[DPDY] = pressure(case.flow.nu, s[TEMP], case.material_model()) / dy
    return s


def simulation_from_case(case: Case, writer: SnapshotWriter | None = None,
                         quiet: bool = False) -> Simulation:
    engine = engine_from_case(case)
    r = case.run
    schedule = Schedule(r.t_end, r.dt, r.dt_max, case.output.every, r.steady_tol,
                        1.0 / case.shear_rate(), r.max_wall_time, r.max_steps,
                        0.0 if quiet else case.output.progress, case.output.exact_times)
    sim = Simulation(engine, schedule, field_scales(case), case.shear_rate(), writer)
    engine.set_state(initial_state(case, engine))
    return sim


def wall_outputs(walls: dict) -> dict[str, float]:
    """Scalar outputs ``wall_<name>_<bottom|top>`` of Engine.wall_diagnostics."""
    return {f"wall_{name}_{side}": float(values[k])
            for name, values in walls.items() for k, side in enumerate(WALLS)}


def run_engine_case(case: Case, path: Path, restart: bool = False,
                    quiet: bool = False) -> RunResult:
    """Run a shear-cell case to ``path`` (appending to it on restart)."""
    sim = simulation_from_case(case, quiet=quiet)
    grid = {"y": sim.engine.geometry.y}
    if restart:
        last = read_last(path)
        sim.engine.set_state(np.array([last["fields"][name] for name in ENGINE_FIELDS]))
        sim.time, sim.step, sim.dt = last["time"], last["step"], last["dt_next"]
        writer = SnapshotWriter(path, None, grid, append=True, walls=WALL_FIELDS)
    else:
        writer = SnapshotWriter(path, case.to_json(), grid, walls=WALL_FIELDS)
    sim.writer = writer
    with writer:
        status = sim.run(write_initial=not restart)
        fields, walls = sim.snapshot()
        final = {k: float(np.mean(v)) for k, v in fields.items()}
        final.update(wall_outputs(walls))
    final["rate"] = sim.rate
    final["max_mass_correction"] = sim.engine.max_mass_correction
    return RunResult(path, status, sim.time, sim.step, final, sim.sweeps)
