"""Plane Couette cell (case kind ``shear_cell``): a closed gap between moving walls.

On a 1D mesh along y, or (grid.nx > 1) an x-periodic 2D mesh of such columns.

Walls at y = 0 ("bottom", moving at -U/2) and y = H ("top", +U/2), conditions
per side from ``[boundaries.bottom]`` / ``[boundaries.top]`` (docs/physics.md
section 7); the mean volume fraction is ``flow.nu``.  The nominal shear rate
U/H sets the dimensionless outputs and the time scale.  With adiabatic no-slip
walls the steady state is exactly the homogeneous one (tests/test_shear_cell.py).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from granular_fv.io.case import CaseError
from granular_fv.io.snapshot_fields import WALL_FIELDS, WALLS
from granular_fv.model.boundaries import WallCondition
from granular_fv.model.engine import Engine, SweepSettings
from granular_fv.numerics.fields import A_ROWS, DPDY, ENGINE_FIELDS, NU, TEMP, VX, VY
from granular_fv.physics.closures import pressure
from granular_fv.problems.base import EngineModel, Problem, field_means

if TYPE_CHECKING:
    from granular_fv.model.steady import SteadySettings, SteadySolution

# The 2D engine, the direct steady solve and the homogeneous reference are imported
# where a case uses them: a 1D transient run loads none of them.


def walls_from_case(case, speeds=None) -> tuple[WallCondition, WallCondition]:
    """The engine's walls: ``case.boundary("bottom")`` at y = 0 and ``case.boundary("top")``
    at y = H, moving at ``speeds`` [m/s] (default -U/2 and +U/2, U = flow.wall_speed)."""
    if speeds is None:
        speeds = (-0.5 * case.flow.wall_speed, 0.5 * case.flow.wall_speed)
    walls = []
    for side, speed in zip(("bottom", "top"), speeds, strict=True):
        b = case.boundary(side)
        a_wall = tuple(float(v) for v in case.boundary_orientation(side))
        walls.append(WallCondition(b.type, speed, b.specularity, b.temperature,
                                   b.wall_temperature, b.wall_restitution, b.orientation,
                                   a_wall))
    return tuple(walls)


def gravity_vector(case) -> tuple[float, float]:
    """g = |g| (sin beta, -cos beta) [m/s^2] (docs/physics.md section 1)."""
    g = case.gravity
    beta = np.radians(g.incline_deg)
    return (g.magnitude * np.sin(beta), -g.magnitude * np.cos(beta))


def prescribed_temperature(case) -> float | None:
    """T = T* (d gamma_dot)^2 at the nominal shear rate in prescribed mode, else None."""
    if case.temperature.mode != "prescribed":
        return None
    return case.temperature.tstar * (case.material.diameter * case.shear_rate()) ** 2


def wall_outputs(walls: dict) -> dict[str, float]:
    """Scalar outputs ``wall_<name>_<bottom|top>`` of the wall diagnostics."""
    return {f"wall_{name}_{side}": float(values[k])
            for name, values in walls.items() for k, side in enumerate(WALLS)}


class ShearCellProblem(Problem):
    """The 1D shear cell."""

    kind = "shear_cell"
    wall_fields = WALL_FIELDS

    #: Wall speeds (bottom, top) [m/s]; None: -U/2 and +U/2 (flow.wall_speed).
    wall_speeds: tuple[float, float] | None = None

    def sweep_settings(self) -> SweepSettings:
        """The nonlinear sweep control of the case's [solver]."""
        case = self.case
        return SweepSettings(case.solver.sweep_tol, case.solver.max_sweeps,
                             assembly=case.solver.assembly,
                             vacuum_fields=case.solver.vacuum_fields,
                             smoothing_upwind=case.solver.smoothing_upwind,
                             smoothing_slopes=case.solver.smoothing_slopes)

    def engine(self) -> Engine:
        case = self.case
        return Engine(case.material_model(), case.orientation_model(), case.grid.ny,
                      case.grid.height, walls_from_case(case, self.wall_speeds),
                      gravity_vector(case), self.sweep_settings(),
                      prescribed_temperature=prescribed_temperature(case),
                      orientation_diffusivity=case.orientation.diffusivity,
                      density_gradient_flux=case.temperature.density_gradient_flux,
                      energy_closure=case.energy_closure_model(),
                      correlation_length=case.temperature.correlation_length)

    @property
    def two_dimensional(self) -> bool:
        """grid.nx > 1: the x-periodic 2D mesh."""
        return self.case.grid.nx > 1

    def model(self) -> EngineModel:
        engine = self.engine()
        if self.two_dimensional:
            from granular_fv.model.engine2d import Engine2D
            from granular_fv.problems.model2d import EngineModel2D

            grid = self.case.grid
            return EngineModel2D(Engine2D(engine, grid.nx, grid.length),
                                 self.case.shear_rate())
        return EngineModel(engine, self.case.shear_rate())

    def initial_state(self, model) -> np.ndarray:
        """The start profile of the kind (:meth:`initial_profile`); on a 2D mesh, in every
        column with the seeded perturbation of nu (flow.seed_amplitude)."""
        if not self.two_dimensional:
            return self.initial_profile(model.engine)
        from granular_fv.problems.model2d import seeded_state

        flow = self.case.flow
        return seeded_state(model.engine, self.initial_profile(model.engine.column),
                            flow.seed_amplitude, flow.seed_modes, flow.seed, self.case.source)

    def initial_profile(self, engine) -> np.ndarray:
        """Cosine perturbation of nu and T, linear v_x, the given A, G from p."""
        case = self.case
        y, h = engine.geometry.y, case.grid.height
        eps = case.flow.initial_perturbation
        wave = np.cos(np.pi * y / h)
        q = np.zeros((len(ENGINE_FIELDS), len(y)))
        q[NU] = case.flow.nu * (1 + eps * wave)
        q[VX] = case.flow.wall_speed * (y / h - 0.5)
        q[VY] = 0.0
        t_scale = (case.material.diameter * case.shear_rate()) ** 2
        q[TEMP] = case.temperature.initial_tstar * t_scale * (1 - eps * wave)
        return self.complete_state(q, engine)

    def complete_state(self, q: np.ndarray, engine) -> np.ndarray:
        """An initial state's T in prescribed mode, its A (the case's) and G from p."""
        if self.case.temperature.mode == "prescribed":
            q[TEMP] = prescribed_temperature(self.case)
        q[A_ROWS] = self.case.initial_orientation()[:, None]
        q[DPDY] = engine.cell_pressure_gradient(q)
        return q

    def field_scales(self) -> np.ndarray:
        """Typical magnitudes for the sweep and steady tolerances."""
        case = self.case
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

    @property
    def grid(self) -> dict:
        grid = self.case.grid
        out = {"y": (np.arange(grid.ny) + 0.5) * (grid.height / grid.ny)}
        if self.two_dimensional:
            out["x"] = (np.arange(grid.nx) + 0.5) * (grid.length / grid.nx)
        return out

    @property
    def file_attrs(self) -> dict:
        """A 2D file's extent: length and height [m]."""
        grid = self.case.grid
        return {"length": grid.length, "height": grid.height} if self.two_dimensional else {}

    def state_from_snapshot(self, fields: dict) -> np.ndarray:
        q = np.array([fields[name] for name in ENGINE_FIELDS])
        return q.reshape(len(ENGINE_FIELDS), -1)  # 2D: (NF, ny, nx) -> flat cells

    def final_scalars(self, sim) -> dict:
        fields, walls = sim.snapshot()
        final = field_means(fields)
        final.update(wall_outputs(walls))
        final["rate"] = sim.rate
        final["max_mass_correction"] = sim.engine.max_mass_correction
        final.update(self.kind_scalars(sim, fields, walls))
        return final

    def kind_scalars(self, sim, fields: dict, walls: dict) -> dict:
        """Final scalars of a kind built on this one (none for the shear cell)."""
        return {}

    # -- the direct steady solve (run.method = "steady") ----------------------------

    def direct_solution(self, path):
        """None: the 1D kinds' steady solve runs on the engine (:meth:`steady_solution`);
        a CaseError for a 2D mesh, which has none."""
        if self.case.run.method == "steady" and self.two_dimensional:
            raise CaseError(f"{self.case.source}: key run.method = \"steady\": the direct "
                            f"steady solve needs a 1D grid, not grid.nx = {self.case.grid.nx}; "
                            f"run it with run.method = \"transient\"")
        return None

    def steady_start(self, engine) -> np.ndarray:
        """The steady solve's start: the homogeneous steady state of flow.nu at the nominal
        shear rate (linear v_x, uniform T and A), or the initial profile where there is
        none (e = 1)."""
        from granular_fv.problems.homogeneous_shear import HomogeneousShear, SteadyStateError

        q = self.initial_profile(engine)
        c = self.case
        homogeneous = HomogeneousShear(c.material_model(), c.orientation_model(), c.flow.nu,
                                       c.shear_rate(), c.temperature.mode, c.temperature.tstar,
                                       c.energy_closure_model())
        try:
            temperature, a5 = homogeneous.steady_state()
        except SteadyStateError:
            return q
        q[NU], q[TEMP], q[A_ROWS] = c.flow.nu, temperature, np.asarray(a5)[:, None]
        q[DPDY] = engine.cell_pressure_gradient(q)
        return q

    def steady_settings(self, scales: np.ndarray) -> SteadySettings:
        """The steady solve's tolerance and continuation limits from the case's [run]."""
        from granular_fv.model.steady import SteadySettings

        run = self.case.run
        return SteadySettings(run.steady_tol, scales, 1.0 / self.case.shear_rate(), run.dt,
                              run.dt_max, run.t_end, run.max_steps)

    def steady_solution(self, sim) -> SteadySolution | None:
        """The direct steady solve of the 1D engine of ``sim`` from :meth:`steady_start`
        (:func:`granular_fv.model.steady.solve`), its last iterate set as sim's state at the
        continuation time; None unless run.method = "steady".  A last iterate outside the
        invariants raises DivergenceError (:meth:`EngineModel.check`)."""
        if self.case.run.method != "steady":
            return None
        from granular_fv.model.steady import solve

        solution = solve(sim.engine, self.steady_start(sim.engine),
                         self.steady_settings(sim.scales))
        sim.time, sim.step = solution.time, solution.steps
        sim.model.check(solution.state, sim.time, sim.step)  # A PSD: else exit 3
        sim.model.set_state(solution.state)
        sim.rate = sim.steady_residual = solution.residual
        return solution
