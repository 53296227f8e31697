"""The finite-volume engine on x-periodic 2D meshes: 1D columns coupled by the x terms.

Each sweep linearises the discrete equations about the iterate q0 and solves
one sparse system for all nine fields and G in every cell
(docs/numerics.md, "2D meshes"):

* the y part, column by column, is exactly the 1D engine's
  (:class:`~granular_fv.model.engine.Engine`: its walls, its pressure
  smoothing and G, its Newton couplings); each column's coefficient arrays
  become one block of the matrix through FiPy's block term;
* the x part is the residual X of :mod:`~granular_fv.model.cross_terms` (x
  fluxes, x convection, the cross-derivative stresses and the full velocity
  gradient in the local terms) with its Jacobian from coloured differences.

The matrix is ``dx M + V J_X`` (M the columns' FiPy matrices, V = dx dy the cell
volume), the right-hand side keeps the residual at q0 exactly (deferred
correction), so a converged sweep solves the nonlinear 2D equations.  Mass is
restored from the exact conservation law over the whole periodic box.
A state uniform in x has X = 0 and gives the 1D engine's steps column by column.
"""

from __future__ import annotations

import logging
from collections.abc import Callable

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

from granular_fv.model import sweeps
from granular_fv.model.cross_terms import Base, CrossTerms
from granular_fv.model.engine import Engine
from granular_fv.numerics.fields import DPDY, NF, NU, TEMP
from granular_fv.numerics.geometry2d import Geometry2D, periodic_colouring
from granular_fv.numerics.sparse_solver import ReusedFactorisation

log = logging.getLogger(__name__)

#: Relative step of the coloured differences of X (times each field's scale).
DIFFERENCE_STEP = 1e-7
#: A step that needs more sweeps than this refreshes dX/dq for the next one.
JACOBIAN_SWEEPS = 4
#: Fields X depends on through the pressure (nu, T): their stencil reaches two cells in x.
WIDE_FIELDS = (NU, TEMP)


class Engine2D:
    """Coupled implicit system for the nine fields and G on an x-periodic 2D mesh.

    ``column`` is a 1D :class:`~granular_fv.model.engine.Engine` of ny cells (its
    walls, closures and settings are those of every column); ``source(t, x, y)``
    an extra volumetric source (NF, ny, nx) (manufactured solutions).
    """

    def __init__(self, column: Engine, nx: int, length: float,
                 source: Callable[[float, np.ndarray, np.ndarray], np.ndarray] | None = None):
        if column.source is not None:
            raise ValueError("give the 2D source to Engine2D, not to its column engine")
        self.column = column
        g1 = column.geometry
        self.geometry = g = Geometry2D(nx, g1.n, length, g1.height)
        self.material = column.material
        self.energy_closure = column.energy_closure
        self.sweep_settings = column.sweep_settings
        self.source = source
        self.cross = CrossTerms(g, column.material, column.phi, column.sweep_settings.smoothing,
                                column.sweep_settings.upwind_mass,
                                column.orientation_diffusivity, column.density_gradient_flux)
        wide = periodic_colouring(nx, g.ny, 2)
        narrow = periodic_colouring(nx, g.ny, 1)
        self.colourings = [None if f == DPDY else (wide if f in WIDE_FIELDS else narrow)
                           for f in range(NF)]
        # the y part of every column at once: the column's laws on the 2D mesh
        self.columns_engine = column.with_columns(nx, length)
        self.q = np.zeros((NF, g.n))
        self.old = self.q.copy()
        self.max_mass_correction = 0.0
        self.floor_mass = 0.0
        self.solver = ReusedFactorisation()
        self._jacobian = None  # dX/dq, kept while steps converge within JACOBIAN_SWEEPS
        self._last_step = None  # (start, end, dt) of the last converged step
        self._guess = None  # the start of the next linear solve, if not the iterate

    # -- state ---------------------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current fields (NF, n), flat cell index j nx + i, as a copy."""
        return self.q.copy()

    def set_state(self, q: np.ndarray) -> None:
        self.q = np.array(q, dtype=float).reshape(NF, self.geometry.n)

    # -- the discrete operator -----------------------------------------------------------

    def assemble(self, q0: np.ndarray, old: np.ndarray, t_new: float, dt: float | None):
        """The columns' matrix and right-hand side (FiPy's order and sign convention, on
        the 2D mesh), their iterate and the x terms' base at q0."""
        g, e = self.geometry, self.columns_engine
        e.set_state(old)
        e.q.updateOld()
        it = e.assemble(q0, t_new, dt)
        matrix, rhs = e.equation.linear_system(old, dt)
        base = Base(q0=g.grid(q0), grad_y=it.grad.reshape(g.ny, g.nx, 3, 3))
        self.transient = e.system.transient  # the transient coefficients m (NF, n)
        return matrix, rhs, base

    def cell_pressure_gradient(self, q: np.ndarray) -> np.ndarray:
        """G = dp/dy at the cells (ny, nx) of a state (NF, ny, nx), as the 1D engine
        defines it (:meth:`Engine.cell_pressure_gradient`) in every column."""
        g = self.geometry
        return g.grid(self.columns_engine.cell_pressure_gradient(g.flat(q)))

    def _source(self, t: float):
        if self.source is None:
            return None
        g = self.geometry
        return self.source(t, g.x, g.y)

    def residual(self, q: np.ndarray, old: np.ndarray, t_new: float, dt: float | None):
        """The 2D discrete residual (NF, n) per unit volume, left-hand side convention."""
        matrix, rhs, base = self.assemble(q, old, t_new, dt)
        g = self.geometry
        columns = (matrix @ np.ravel(q) - rhs).reshape(NF, g.n) / g.volume
        return columns + g.flat(self.cross.residual(g.grid(q), base, self._source(t_new)))

    def _jacobian_x(self, q0, base, x0, scales):
        g = self.geometry
        rows, cols, vals = self.cross.jacobian(g.grid(q0), base, x0, DIFFERENCE_STEP * scales,
                                               self.colourings)
        size = NF * g.n
        return scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(size, size))

    def steady_rate(self, q: np.ndarray, t: float, scales: np.ndarray,
                    time_scale: float) -> float:
        """max |r/m| time_scale / scale over the rows with a transient term (the 1D
        engine's measure, :func:`~granular_fv.model.sweeps.steady_rate`), r the 2D
        residual."""
        return sweeps.steady_rate(self.residual(q, q, t, None), self.transient, q,
                                  self.sweep_settings, scales, time_scale)

    # -- one implicit step -----------------------------------------------------------------

    def _solve(self, matrix, rhs, guess):
        return self.solver.solve(matrix, rhs, guess).reshape(NF, self.geometry.n)

    def begin_step(self, dt: float, t_new: float, scales: np.ndarray) -> None:
        self.old = self.q.copy()
        self._dt = dt
        last = self._last_step
        # the first sweep's linear solve starts from the last step's change, extrapolated
        self._guess = (self.old + (dt / last[2]) * (self.old - last[0])
                       if last is not None and np.array_equal(last[1], self.old) else None)
        self._scales = scales  # the difference steps of dX/dq
        self._step_source = self._source(t_new)  # the same at every sweep of the step

    def source_total(self, t_new: float) -> float:
        """The total over the box of the step's nu source (0 without a source)."""
        return 0.0 if self._step_source is None else self._step_source[NU].sum()

    def solve_sweep(self, q0: np.ndarray, t_new: float, dt: float):
        """One sweep: ``dx dy (M + J_X)`` (M the columns' FiPy matrix per unit volume, J_X
        the x terms' dX/dq, kept across sweeps and steps) with the residual at q0 kept
        exactly on the right-hand side; returns the new iterate and the linear residual
        at q0.  The linear solve starts from q0, at a step's first sweep from the last
        step's change extrapolated (its solution is the same; GMRES needs fewer iterations
        from a closer start)."""
        g = self.geometry
        matrix, rhs, base = self.assemble(q0, self.old, t_new, dt)
        x0 = self.cross.residual(g.grid(q0), base)
        if self._jacobian is None:
            self._jacobian = self._jacobian_x(q0, base, x0, self._scales)
        jac = self._jacobian
        if self._step_source is not None:
            x0 = x0 - self._step_source
        q0_flat, x0_flat = q0.ravel(), x0.ravel()
        system = (matrix + g.volume * jac).tocsr()  # CSR: the solver's products and PARDISO
        b = rhs - g.volume * (x0_flat - jac @ q0_flat)
        residual = float(np.max(np.abs(system @ q0_flat - b)))
        guess = q0_flat if self._guess is None else self._guess.ravel()
        self._guess = None
        return self._solve(system, b, guess), residual

    def end_step(self, converged: bool, sweeps: int, residual: float, update: float):
        """A step that needed more than ``JACOBIAN_SWEEPS`` sweeps refreshes dX/dq for the
        next; an unconverged step starts its next try with fresh dX/dq and factorisation."""
        self._last_step = (self.old, self.q.copy(), self._dt) if converged else None
        if not converged:
            self.solver.reset()
        if not converged or sweeps > JACOBIAN_SWEEPS:
            self._jacobian = None
        return converged, sweeps, residual, update

    def step(self, dt: float, t_new: float, scales: np.ndarray):
        """Backward-Euler step to t_new (:func:`granular_fv.model.sweeps.step`, as in 1D)."""
        return sweeps.step(self, dt, t_new, scales)
