"""The finite-volume engine on x-periodic 2D meshes: the 1D laws on both face sets.

Each sweep linearises the discrete equations about the iterate q0 and solves one sparse
system for all nine fields and the two pressure gradients in every cell
(docs/numerics.md, "2D meshes").  The balance laws are the 1D engine's
(:mod:`~granular_fv.model.laws`), assembled at once on one
``fipy.PeriodicGrid2DLeftRight``:

* through the y-faces, with the walls, exactly as in 1D (the column engine's
  :class:`~granular_fv.model.engine.Engine` on the 2D mesh: its boundaries, its
  reconstruction and G = dp/dy);
* through the x-faces, the same flux code on the mirror image x <-> y of the state
  (:func:`~granular_fv.model.context.reflection`): the laws are isotropic, so the
  x-fluxes of a state are the y-fluxes of its mirror image; the x pressure smoothing
  carries its own unknown G_x = dp/dx;
* the local terms once, with the full velocity gradient, their Newton slopes in the
  gradient along each axis through that axis's faces;
* the tangential-derivative part of the viscous fluxes (:mod:`~.cross_stress`).

Each face set's coefficient arrays become one FiPy
:class:`~granular_fv.numerics.fipy_terms.BlockFiniteVolumeTerm`, placed among the eleven
unknowns per cell, and the sum is the sweep matrix: analytic Newton slopes throughout.
G_x is algebraic and enters the mass flux linearly, so each sweep starts it from its
defining relation at q0, and the state keeps the nine fields and G.  Mass is restored from
the exact conservation law over the whole periodic box.  A state uniform in x has no x
fluxes and gives the 1D engine's steps column by column.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable

import numpy as np

from granular_fv.model import sweeps
from granular_fv.model.context import GradientCoupling, reflect_gradient, reflection
from granular_fv.model.cross_stress import CellGradient, CrossStress, sparse_parts
from granular_fv.model.energy import prescribe_temperature
from granular_fv.model.engine import Engine
from granular_fv.model.iterate import Iterate
from granular_fv.model.laws import assemble_laws
from granular_fv.model.reconstruction import Reconstruction
from granular_fv.numerics.circulant import XCirculant
from granular_fv.numerics.fields import A_ROWS, DPDY, NF, NU, TEMP, VELOCITY_ROWS
from granular_fv.numerics.fipy_terms import BlockFiniteVolumeTerm
from granular_fv.numerics.geometry import ColumnGeometry
from granular_fv.numerics.geometry2d import Geometry2D
from granular_fv.numerics.linear_system import LinearSystem, convection_vector
from granular_fv.numerics.sparse_solver import ReusedFactorisation, factorisation_cost
from granular_fv.numerics.sparse_sum import SparseSum
from granular_fv.physics import closures

log = logging.getLogger(__name__)

#: The unknowns per cell of the 2D system: the nine fields, G = dp/dy and G_x = dp/dx.
DPDX = NF
N_UNKNOWNS = NF + 1
#: Physical axes of the two face sets' gradients.
X_AXIS, Y_AXIS = 0, 1


class Engine2D:
    """Coupled implicit system for the nine fields, G and G_x on an x-periodic 2D mesh.

    ``column`` is a 1D :class:`~granular_fv.model.engine.Engine` of ny cells (its walls,
    closures and settings are those of every column); ``source(t, x, y)`` an extra
    volumetric source (NF, ny, nx) (manufactured solutions).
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
        self.prescribed_temperature = column.prescribed_temperature
        self.source = source
        # the y-faces: the column's laws, walls and reconstruction on the 2D mesh
        self.columns_engine = e = column.with_columns(nx, length)
        mesh = e.mesh
        # the x-faces: the same laws on the mirror image, without walls
        gx = ColumnGeometry(mesh, axis=X_AXIS, periodic=True)
        self.x_context = dataclasses.replace(e.context, geometry=gx,
                                             reconstruction=Reconstruction(gx, ()),
                                             boundaries=())
        self.mirror = reflection(NF)  # the x pass's field k is physical field mirror[k]
        self.x_fields = self.mirror.copy()  # ... and unknown x_fields[k] of the system
        self.x_fields[DPDY] = DPDX
        gy = e.geometry
        mask, value = e.dirichlet_data()
        self.terms = (BlockFiniteVolumeTerm(mesh, NF, mask[:, gy.mesh_faces],
                                            value[:, gy.mesh_faces], faces=gy.mesh_faces,
                                            n_total=N_UNKNOWNS),
                      BlockFiniteVolumeTerm(mesh, NF, faces=gx.mesh_faces, fields=self.x_fields,
                                            n_total=N_UNKNOWNS))
        self.cross = (CrossStress(self.material, gy), CrossStress(self.material, gx))
        self._sum = SparseSum(N_UNKNOWNS * g.n)  # the sweep matrix from its parts
        self._grad_x = CellGradient(gx).matrix(self.x_context.reconstruction, VELOCITY_ROWS[0])
        self._grad_y = CellGradient(gy)  # d/dy at the cells, the walls' one-sided rows
        self.q = np.zeros((NF, g.n))
        self.old = self.q.copy()
        self.max_mass_correction = 0.0
        self.floor_mass = 0.0
        # GMRES preconditioned by the sweep matrix averaged along x, or a factorisation
        self.solver = ReusedFactorisation(cost=factorisation_cost(g.n),
                                          approximation=XCirculant(N_UNKNOWNS, g.ny, g.nx))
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

    def x_pressure_gradient(self, q: np.ndarray) -> np.ndarray:
        """G_x = dp/dx at the cells (n,): the discrete gradient of the x pressure flux,
        (rho pf)_f T_f on the x-faces (:func:`~granular_fv.model.pressure.
        add_pressure_gradient`), the value that solves G_x's row at q."""
        gx, m = self.x_context.geometry, self.material
        rho_pf = closures.pressure(q[NU], q[TEMP], m) / q[TEMP]
        return gx.divergence(gx.face_average(rho_pf) * gx.face_average(q[TEMP]))

    def iterates(self, q0: np.ndarray, old: np.ndarray, t_new: float, dt: float | None):
        """The y-faces' and the x-faces' iterates at q0 (the second in the mirror frame,
        its G the G_x of q0), and the x-derivatives L_x of the velocity at the cells
        (n, 3, 3), physical frame (the full gradient is the y iterate's L_y plus L_x)."""
        e = self.columns_engine
        it_y = e.iterate(q0, t_new, dt, old=old)
        ctx = self.x_context
        qx = q0[self.mirror]
        qx[DPDY] = self.x_pressure_gradient(q0)
        qf = ctx.reconstruction.face_state(qx)
        fc = closures.kinetic_coefficients(qf[NU], qf[TEMP], self.material, slopes=True)
        it_x = Iterate(q0=qx, old=old[self.mirror], dt=dt, t_new=t_new, face=qf,
                       viscous=ctx.viscous.combine(fc["shear_viscosity"],
                                                   fc["bulk_viscosity"], qf[A_ROWS]),
                       grad=ctx.reconstruction.velocity_gradient(qx, qf), psi=it_y.psi,
                       cell_closures=it_y.cell_closures, face_closures=fc, wall=None,
                       wall_batch=None, wall_states=None, wall_steps=None,
                       pressure_factor=it_y.pressure_factor,
                       pressure_factor_slope=it_y.pressure_factor_slope)
        return it_y, it_x, reflect_gradient(it_x.grad)

    def assemble(self, q0: np.ndarray, old: np.ndarray, t_new: float, dt: float | None):
        """The sweep matrix and right-hand side at q0 (FiPy's order and sign convention,
        N_UNKNOWNS per cell: the fields, G and G_x), the unknowns at q0 (G_x from its
        defining relation) and the transient coefficients m (NF, n)."""
        e, g = self.columns_engine, self.geometry
        it_y, it_x, grad_x = self.iterates(q0, old, t_new, dt)
        grad_y = it_y.grad
        ctx_y, ctx_x = e.context, self.x_context
        sys_y, sys_x = LinearSystem(ctx_y.geometry, NF), LinearSystem(ctx_x.geometry, NF)
        cells = dataclasses.replace(it_y, grad=grad_y + grad_x)
        assemble_laws([(ctx_y, sys_y, it_y), (ctx_x, sys_x, it_x)], (ctx_y, sys_y, cells),
                      [GradientCoupling(Y_AXIS, ctx_y, sys_y, q0, np.arange(NF),
                                        it_y.slip_slopes),
                       GradientCoupling(X_AXIS, ctx_x, sys_x, it_x.q0, self.mirror)])
        # the tangential derivatives: dv/dx at the y-faces, dv/dy at the x-faces
        cross = self.cross[0].add(sys_y, it_y, [grad_x[:, k, X_AXIS] for k in range(2)],
                                  [self._grad_x, self._grad_x], np.arange(NF))
        mirrored = [self.mirror[c] for c in VELOCITY_ROWS]  # the x frame's v_x, v_y
        cross += self.cross[1].add(
            sys_x, it_x, [grad_y[:, VELOCITY_ROWS.index(c), Y_AXIS] for c in mirrored],
            [self._grad_y.matrix(ctx_y.reconstruction, c, it_y.slip_slopes) for c in mirrored],
            self.x_fields)
        if self.source is not None:
            sys_y.source += g.flat(self.source(t_new, g.x, g.y))
        if self.prescribed_temperature is not None:  # the energy row becomes T = T_p
            prescribe_temperature(sys_y, self.prescribed_temperature)
            sys_x.diffusion[TEMP] = sys_x.convection[TEMP] = 0.0
            sys_x.source_matrix[TEMP] = sys_x.source[TEMP] = 0.0
        sys_x.transient[:] = 0.0  # the transient terms are the cells', in the y system
        parts, rhs = sparse_parts(cross, g.n, g.volume), 0.0
        for term, system, start in zip(self.terms, (sys_y, sys_x), (old, old[self.mirror]),
                                       strict=True):
            term.set_coefficients(system.transient, system.diffusion,
                                  convection_vector(system.convection,
                                                    system.geometry.axis, 2),
                                  system.source_matrix, system.source)
            *part, b = term.entries(start, dt)
            parts.append(part)
            rhs = rhs + b
        matrix = self._sum(parts)
        unknowns = np.concatenate([q0, it_x.q0[DPDY][None]])
        return matrix, rhs, unknowns, sys_y.transient

    def residual(self, q: np.ndarray, old: np.ndarray, t_new: float, dt: float | None):
        """The 2D discrete residual (NF, n) per unit volume, left-hand side convention."""
        return self._residual_and_transient(q, old, t_new, dt)[0]

    def _residual_and_transient(self, q, old, t_new, dt):
        matrix, rhs, unknowns, transient = self.assemble(q, old, t_new, dt)
        g = self.geometry
        residual = (matrix @ unknowns.ravel() - rhs).reshape(N_UNKNOWNS, g.n)[:NF] / g.volume
        return residual, transient

    def cell_pressure_gradient(self, q: np.ndarray) -> np.ndarray:
        """G = dp/dy at the cells (ny, nx) of a state (NF, ny, nx), as the 1D engine
        defines it (:meth:`Engine.cell_pressure_gradient`) in every column."""
        g = self.geometry
        return g.grid(self.columns_engine.cell_pressure_gradient(g.flat(q)))

    def gradient_and_cross_stress(self, q: np.ndarray, t: float = 0.0):
        """The full velocity gradient L at the cells (n, 3, 3) of a state (NF, n), and
        Delta sigma_xy, Delta sigma_yy (2, ny + 1, nx): the tangential-derivative part of
        the y-momentum fluxes on the y-faces (zero on the walls)."""
        g = self.geometry
        it_y, it_x, grad_x = self.iterates(q, q, t, None)
        flux = self.cross[0].flux(it_y, [grad_x[:, k, X_AXIS] for k in range(2)])[2]
        return it_y.grad + grad_x, flux.reshape(2, g.ny + 1, g.nx)

    def steady_rate(self, q: np.ndarray, t: float, scales: np.ndarray,
                    time_scale: float) -> float:
        """max |r/m| time_scale / scale over the rows with a transient term (the 1D
        engine's measure, :func:`~granular_fv.model.sweeps.steady_rate`), r the 2D
        residual."""
        residual, transient = self._residual_and_transient(q, q, t, None)
        return sweeps.steady_rate(residual, transient, q, self.sweep_settings, scales,
                                  time_scale)

    def source_total(self, t_new: float) -> float:
        """The total over the box of the step's nu source (0 without a source)."""
        if self.source is None:
            return 0.0
        g = self.geometry
        return self.source(t_new, g.x, g.y)[NU].sum()

    # -- one implicit step -----------------------------------------------------------------

    def _solve(self, matrix, rhs, guess):
        return self.solver.solve(matrix, rhs, guess).reshape(N_UNKNOWNS, self.geometry.n)

    def begin_step(self, dt: float, t_new: float, scales: np.ndarray) -> None:
        self.old = self.q.copy()
        self._dt = dt
        last = self._last_step
        # the first sweep's linear solve starts from the last step's change, extrapolated
        self._guess = (self.old + (dt / last[2]) * (self.old - last[0])
                       if last is not None and np.array_equal(last[1], self.old) else None)

    def solve_sweep(self, q0: np.ndarray, t_new: float, dt: float):
        """One sweep: the matrix with the residual at q0 kept exactly on the right-hand
        side; returns the new iterate and the linear residual at q0.  The linear solve
        starts from q0, at a step's first sweep from the last step's change extrapolated
        (its solution is the same; GMRES needs fewer iterations from a closer start)."""
        matrix, rhs, unknowns, _ = self.assemble(q0, self.old, t_new, dt)
        flat = unknowns.ravel()
        residual = float(np.max(np.abs(matrix @ flat - rhs)))
        guess = flat
        if self._guess is not None:
            guess = np.concatenate([self._guess, unknowns[NF:]]).ravel()
        self._guess = None
        return self._solve(matrix, rhs, guess)[:NF], residual

    def end_step(self, converged: bool, sweeps: int, residual: float, update: float):
        """An unconverged step starts its next try with a fresh factorisation."""
        self._last_step = (self.old, self.q.copy(), self._dt) if converged else None
        if not converged:
            self.solver.reset()
        return converged, sweeps, residual, update

    def step(self, dt: float, t_new: float, scales: np.ndarray):
        """Backward-Euler step to t_new (:func:`granular_fv.model.sweeps.step`, as in 1D)."""
        return sweeps.step(self, dt, t_new, scales)
