"""The finite-volume engine: the balance laws as one implicit FiPy system.

The nine unknowns ``nu, vx, vy, T, Axx, Ayy, Axy, Axz, Ayz`` and the auxiliary
G = dp/dy live in one vector ``CellVariable`` (one sparse LU solve per sweep
couples them all).  Each sweep linearises the discrete equations about the
latest iterate q0 and solves

    TransientTerm(m) + CoupledCentralConvectionTerm(c)
        == DiffusionTerm(K) + FullyImplicitSourceTerm(R) + s

with per-face (K, c) and per-cell (m, R, s) coefficient arrays
(:class:`~granular_fv.numerics.linear_system.LinearSystem`) refreshed every
sweep; by default the whole system is one
:class:`~granular_fv.numerics.fipy_terms.BlockFiniteVolumeTerm`, which
assembles the same matrix as those terms block by block.  Every linearisation
is written as ``J (q - q0)`` plus the exact discrete operator at q0 (deferred
correction), so a converged sweep solves the nonlinear discrete equations
exactly.

The engine assembles the balance laws (:mod:`~granular_fv.model.laws`), each a module
with its table of FiPy term against continuous term, in this order:
:mod:`~granular_fv.model.mass` (it provides the mass flux the others transport with), the
pressure-gradient unknown (:mod:`~granular_fv.model.pressure`),
:mod:`~granular_fv.model.momentum`, :mod:`~granular_fv.model.gravity`,
:mod:`~granular_fv.model.energy` and :mod:`~granular_fv.model.orientation`; each receives
the engine's :class:`~granular_fv.model.context.LawContext`, never the engine.  The
boundaries, one object per side (:mod:`~granular_fv.model.boundaries`), give Dirichlet
data and wall-cell closures.  Conventions: :mod:`granular_fv.physics.tensors`.  Details and
verification: docs/numerics.md.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from granular_fv.model import diagnostics, energy, sweeps, wall_cells
from granular_fv.model.boundaries import (
    WALL_NEWTON_COLUMNS,
    WallCondition,
    make_boundary,
)
from granular_fv.model.context import GradientCoupling, LawContext
from granular_fv.model.iterate import Iterate
from granular_fv.model.laws import assemble_laws
from granular_fv.model.reconstruction import GRADIENT_AXIS, Reconstruction
from granular_fv.model.viscous import ViscousFlux
from granular_fv.numerics.fields import A_ROWS, NF, NU, TEMP, VX, VY
from granular_fv.numerics.fipy_setup import fipy
from granular_fv.numerics.fipy_terms import (
    BlockFiniteVolumeTerm,
    CoupledCentralConvectionTerm,
    FullyImplicitSourceTerm,
    linear_solver,
)
from granular_fv.numerics.geometry import ColumnGeometry
from granular_fv.numerics.linear_system import LinearSystem, convection_vector
from granular_fv.physics import closures
from granular_fv.physics.energy_closure import SPHERE, EnergyClosure
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters

log = logging.getLogger(__name__)

@dataclass(frozen=True)
class SweepSettings:
    """Nonlinear sweep control."""

    tolerance: float = 1e-6  # stop when the scaled update max|dq|/scale is below this
    max_sweeps: int = 12  # give up (the step is then cut) after this many sweeps
    smoothing: float = 0.5  # pressure-smoothing coefficient xi: D = xi dy / (rho_p c)
    assembly: str = "block"  # "block" (BlockFiniteVolumeTerm) or "terms" (FiPy's generic terms)
    upwind_mass: bool = False  # upwind nu in the advective mass flux (dilute regions)
    nu_floor: float = 0.0  # iterates' nu is held >= this (0: off; the vacuum of a chute)
    nu_vacuum: float = 0.0  # the sweep test ignores nu in cells below this (near-vacuum)
    vacuum_fields: str = "nu"  # "nu": only their nu; "all": every field, and the steady test
    smoothing_upwind: str = "velocity"  # upwind nu of the smoothing: by v_y, or by its "flux"
    smoothing_slopes: str = "face_mean"  # dp/dnu, dp/dT of its compact dp: face means, "cells"


class Engine:
    """Coupled implicit finite-volume system for the nine fields on a 1D mesh (or, built
    with ``columns`` and ``length``, the y-faces of an x-periodic 2D mesh, the part of
    :class:`~granular_fv.model.engine2d.Engine2D` with the walls)."""

    def __init__(self, material: Material, orientation: OrientationParameters, ny: int,
                 height: float, walls: tuple[WallCondition, WallCondition],
                 gravity=(0.0, 0.0), sweep: SweepSettings = SweepSettings(),
                 source: Callable[[float, np.ndarray], np.ndarray] | None = None,
                 prescribed_temperature: float | None = None,
                 orientation_diffusivity: float = 0.0, density_gradient_flux: bool = False,
                 energy_closure: EnergyClosure = SPHERE, correlation_length: str = "none",
                 columns: int = 1, length: float | None = None):
        if prescribed_temperature is not None:  # the wall energy conditions do not apply
            walls = tuple(dataclasses.replace(w, temperature="adiabatic") for w in walls)
        self.material = material
        self.orientation = orientation
        # one column (fipy.Grid1D) or ``columns`` side by side over an x-periodic length
        if length is None:
            self.mesh = fipy.Grid1D(nx=ny, dx=height / ny)
        else:
            self.mesh = fipy.PeriodicGrid2DLeftRight(nx=columns, ny=ny, dx=length / columns,
                                                     dy=height / ny)
        self.geometry = ColumnGeometry(self.mesh)
        self.gravity = np.asarray(gravity, dtype=float)
        self.sweep_settings = sweep
        self.source = source  # extra volumetric source (NF, n) at time t, y (manufactured tests)
        # temperature.mode = "prescribed": T is held at this value [m^2/s^2] instead of
        # following the energy balance; wall energy conditions then do not apply
        self.prescribed_temperature = prescribed_temperature
        # optional extensions (docs/physics.md section 2): D_A of Eq. 10, the -mu grad nu
        # heat flux
        self.orientation_diffusivity = float(orientation_diffusivity)
        self.density_gradient_flux = bool(density_gradient_flux)
        self.energy_closure = energy_closure  # Gamma of the energy row (sphere by default)
        # "extended": Gamma divided by the correlation length L/d (model/energy.py)
        self.correlation_length = correlation_length
        self._settings = dict(material=material, orientation=orientation, ny=ny, height=height,
                              walls=walls, gravity=gravity, sweep=sweep,
                              prescribed_temperature=prescribed_temperature,
                              orientation_diffusivity=orientation_diffusivity,
                              density_gradient_flux=density_gradient_flux,
                              energy_closure=energy_closure,
                              correlation_length=correlation_length)
        self.boundaries = tuple(make_boundary(w, normal, self.orientation_diffusivity > 0.0)
                                for w, normal in zip(walls, self.geometry.normals, strict=True))
        self.reconstruction = Reconstruction(self.geometry, self.boundaries)
        self.viscous = ViscousFlux(material)
        self.phi = float(orientation.alignment(material.aspect_ratio))
        #: what the laws receive for the y-faces (:mod:`~granular_fv.model.context`)
        self.context = LawContext(
            geometry=self.geometry, reconstruction=self.reconstruction,
            boundaries=self.boundaries, material=material, sweep_settings=sweep,
            viscous=self.viscous, orientation=orientation, phi=self.phi,
            energy_closure=energy_closure, correlation_length=correlation_length,
            orientation_diffusivity=self.orientation_diffusivity,
            density_gradient_flux=self.density_gradient_flux, gravity=self.gravity)
        # magnitudes for the wall closures' one-sided difference steps: nu, v, T
        self._scale_hint = np.ones(NF)
        self._scale_hint[[VX, VY]] = max(abs(b.wall_velocity) for b in self.boundaries) or 1.0
        self.max_mass_correction = 0.0  # largest relative shift of mean(nu) in a step
        self.floor_mass = 0.0  # volume fraction added by nu_floor, summed over cells and sweeps
        self.q = fipy.CellVariable(mesh=self.mesh, elementshape=(NF,), value=0.0, hasOld=True)
        self.solver = linear_solver()
        mask, value = self.dirichlet_data()
        if sweep.assembly == "block":  # on the y-faces, the only ones with coefficients
            g = self.geometry
            self.equation = BlockFiniteVolumeTerm(self.mesh, NF, mask[:, g.mesh_faces],
                                                  value[:, g.mesh_faces], faces=g.mesh_faces)
        elif sweep.assembly == "terms":
            self.equation = self._generic_equation(mask, value)
        else:
            raise ValueError(f"assembly must be 'block' or 'terms', not {sweep.assembly!r}")

    def with_columns(self, columns: int, length: float) -> Engine:
        """The same engine's laws on ``columns`` columns side by side over an x-periodic
        ``length`` [m] (one ``fipy.PeriodicGrid2DLeftRight``, assembled at once)."""
        return Engine(**self._settings, source=None, columns=columns, length=length)

    # -- boundary constraints ----------------------------------------------

    def dirichlet_data(self):
        """Mask and values (NF, faces) of every boundary's Dirichlet data on its face."""
        g = self.geometry
        mask, value = np.zeros((NF, g.n_mesh_faces), bool), np.zeros((NF, g.n_mesh_faces))
        for boundary, face in zip(self.boundaries, g.wall_faces, strict=True):
            for row in range(NF):
                data = boundary.dirichlet(row)
                if data is not None:
                    mask[row, g.mesh_faces[face]], value[row, g.mesh_faces[face]] = True, data
        return mask, value

    def _generic_equation(self, mask, value):
        """The same system from FiPy's generic terms (the reference for the block term)."""
        mesh = self.mesh
        self._m = fipy.CellVariable(mesh=mesh, elementshape=(NF,), value=1.0)
        self._k = fipy.FaceVariable(mesh=mesh, elementshape=(NF, NF), value=0.0)
        self._c = fipy.FaceVariable(mesh=mesh, elementshape=(mesh.dim, NF, NF), value=0.0)
        self._r = fipy.CellVariable(mesh=mesh, elementshape=(NF, NF), value=0.0)
        self._s = fipy.CellVariable(mesh=mesh, elementshape=(NF,), value=0.0)
        for row, face in zip(*np.nonzero(mask), strict=True):
            where = np.zeros_like(mask)
            where[row, face] = True
            self.q.constrain(value[row, face], where=where)
        return (fipy.TransientTerm(coeff=self._m) + CoupledCentralConvectionTerm(coeff=self._c)
                == fipy.DiffusionTerm(coeff=self._k) + FullyImplicitSourceTerm(coeff=self._r)
                + self._s)

    def _convection_vector(self, convection):
        """c as a vector (dim, ...) along the mesh's axes: along y only."""
        return convection_vector(convection, self.geometry.axis, self.mesh.dim)

    def _set_coefficients(self, s: LinearSystem) -> None:
        if isinstance(self.equation, BlockFiniteVolumeTerm):  # the y-faces only
            self.equation.set_coefficients(s.transient, s.diffusion,
                                           self._convection_vector(s.convection),
                                           s.source_matrix, s.source)
        else:  # FiPy's variables live on all the mesh's faces
            g = self.geometry
            diffusion = g.scatter(s.diffusion)
            convection = self._convection_vector(g.scatter(s.convection))
            self._m.setValue(s.transient)
            self._k.setValue(diffusion)
            self._c.setValue(convection)
            self._r.setValue(s.source_matrix)
            self._s.setValue(s.source)

    # -- state ----------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current fields (NF, n) as a copy."""
        return np.array(self.q.value, dtype=float)

    def set_state(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float)
        # FiPy's setValue maps the values through the mesh's global cell ids (a third of
        # a millisecond); a sweep sets back the state its linear solve has just written
        if not np.array_equal(q, self.q.value):
            self.q.setValue(q)

    # -- the discrete operator ----------------------------------------------

    def iterate(self, q0: np.ndarray, t_new: float, dt: float | None = None,
                old: np.ndarray | None = None) -> Iterate:
        """The :class:`~granular_fv.model.iterate.Iterate` at q0 (NF, n): the face and cell
        quantities of the discrete operator there, from which the laws assemble and the
        diagnostics evaluate it (``old``: the step's start, by default the engine's)."""
        m = self.material
        batch, neighbours, steps = wall_cells.perturbed_states(self.geometry, q0,
                                                               self._scale_hint)
        wall_batch = wall_cells.closures(self.geometry, self.boundaries, self.viscous, m,
                                         batch, neighbours)
        wall = wall_batch.select(0)
        slip = wall_batch.slip_face_velocity  # d v_w / d q at Johnson-Jackson walls
        slopes = np.nan_to_num(np.moveaxis(slip[..., 1:] - slip[..., :1], -1, 0) / steps)
        k = len(WALL_NEWTON_COLUMNS)
        qf = self.reconstruction.face_state(q0, slip=wall.slip_face_velocity)
        face_closures = closures.kinetic_coefficients(qf[NU], qf[TEMP], m, slopes=True)
        cell_closures = closures.kinetic_coefficients(q0[NU], q0[TEMP], m, slopes=True)
        rho_temp = m.density * q0[TEMP]
        old = self.q.old.value if old is None else old
        it = Iterate(q0=q0, old=old, dt=dt, t_new=t_new, face=qf,
                     viscous=self.viscous.combine(face_closures["shear_viscosity"],
                                                  face_closures["bulk_viscosity"], qf[A_ROWS]),
                     grad=self.reconstruction.velocity_gradient(q0, qf),
                     psi=self.orientation.relaxation(q0[NU], m.aspect_ratio),
                     cell_closures=cell_closures, face_closures=face_closures, wall=wall,
                     wall_batch=wall_batch, wall_states=batch, wall_steps=steps,
                     pressure_factor=cell_closures["pressure"] / rho_temp,
                     pressure_factor_slope=cell_closures["d_pressure"] / rho_temp,
                     slip_slopes=(slopes[:k], slopes[k:]))
        return it

    def assemble(self, q0: np.ndarray, t_new: float, dt: float | None = None) -> Iterate:
        """Refresh every coefficient array from the iterate q0 (NF, n); returns its
        :meth:`iterate`."""
        it = self.iterate(q0, t_new, dt)
        system = LinearSystem(self.geometry, NF)
        ctx = self.context
        assemble_laws([(ctx, system, it)], (ctx, system, it),
                      [GradientCoupling(GRADIENT_AXIS, ctx, system, it.q0, np.arange(NF),
                                        it.slip_slopes)])
        if self.source is not None:
            system.source += self.source(t_new, self.geometry.y)
        if self.prescribed_temperature is not None:  # the energy row becomes T = T_p
            energy.prescribe_temperature(system, self.prescribed_temperature)
        self._set_coefficients(system)
        self.system = system  # the last assembled coefficient arrays
        return it

    def steady_system(self, q: np.ndarray, t: float):
        """The steady discrete equations linearised about q: (matrix, rhs, inertia).

        The sweep system with dt = None (no transient term): ``matrix @ q - rhs`` is each
        cell's residual r of the discrete operator at q, and the matrix its Newton matrix;
        ``inertia`` (NF, n) is the transient coefficient times the cell volume, m V.
        """
        self.assemble(q, t, None)
        term = self.equation
        if not isinstance(term, BlockFiniteVolumeTerm):  # the generic terms: the same matrix
            mask, value = self.dirichlet_data()
            faces = self.geometry.mesh_faces
            term = BlockFiniteVolumeTerm(self.mesh, NF, mask[:, faces], value[:, faces],
                                         faces=faces)
            s = self.system
            term.set_coefficients(s.transient, s.diffusion, self._convection_vector(s.convection),
                                  s.source_matrix, s.source)
        matrix, rhs = term.linear_system(np.asarray(q, float), None)
        return matrix, rhs, term.transient * np.asarray(self.mesh.cellVolumes)

    def steady_rate(self, q: np.ndarray, t: float, scales: np.ndarray,
                    time_scale: float, system=None) -> float:
        """The residual of the steady discrete equations at q as a rate of change.

        The assembled system without its transient term, applied to q, gives each
        cell's residual r (the discrete operator at q); ``-r/(m V)`` is the rate of
        change it would drive (m the transient coefficient, V the cell volume).  Returned
        is its largest scaled value, ``max |r/(m V)| time_scale / scale``, over the rows
        with a transient term (not G, nor T in prescribed mode), without near-vacuum cells
        when ``solver.vacuum_fields = "all"`` (:func:`~granular_fv.model.sweeps.steady_rate`):
        zero exactly when q solves the steady equations, whatever the step that led to it.
        ``system``: the :meth:`steady_system` at q, when already assembled.
        """
        matrix, rhs, inertia = self.steady_system(q, t) if system is None else system
        residual = (matrix @ np.ravel(q) - rhs).reshape(NF, self.geometry.n)
        return sweeps.steady_rate(residual, inertia, q, self.sweep_settings, scales,
                                  time_scale)

    def cell_pressure_gradient(self, q: np.ndarray) -> np.ndarray:
        """G = dp/dy at cells as the engine defines it (face means, wall cell values)."""
        g, m = self.geometry, self.material
        p = closures.pressure(q[NU], q[TEMP], m)
        grad = g.cell_gradient(g.face_average(p))
        if g.n > g.columns:  # wall cells: p_w extrapolated with G gives one-sided differences
            for cell, nb, sign in zip(g.wall_cells, g.wall_neighbours, (1.0, -1.0),
                                      strict=True):
                grad[cell] = sign * (p[nb] - p[cell]) / g.width[cell]
        return grad

    # -- one implicit step --------------------------------------------------------

    @property
    def old(self) -> np.ndarray:
        """The state at the start of the step."""
        return np.asarray(self.q.old.value, dtype=float)

    def begin_step(self, dt: float, t_new: float, scales: np.ndarray) -> None:
        self.q.updateOld()

    def source_total(self, t_new: float) -> float:
        """The total over the cells of the nu source at t_new (0 without a source)."""
        return 0.0 if self.source is None else self.source(t_new, self.geometry.y)[NU].sum()

    def solve_sweep(self, q0: np.ndarray, t_new: float, dt: float):
        """One sweep: the system linearised about q0, solved by FiPy (SuperLU); returns
        the new iterate and the linear residual at q0."""
        self.assemble(q0, t_new, dt)
        residual = float(self.equation.sweep(var=self.q, dt=dt, solver=self.solver))
        return self.state, residual

    def end_step(self, converged: bool, sweeps: int, residual: float, update: float):
        return converged, sweeps, residual, update

    def step(self, dt: float, t_new: float, scales: np.ndarray):
        """Backward-Euler step from the current (old) state to t_new = t + dt
        (:func:`granular_fv.model.sweeps.step`)."""
        return sweeps.step(self, dt, t_new, scales)

    # -- diagnostics ------------------------------------------------------------------

    def face_shear_stress(self, q: np.ndarray, it: Iterate | None = None) -> np.ndarray:
        """tau at every face, the discrete x-momentum flux (:mod:`~.diagnostics`)."""
        return diagnostics.face_shear_stress(self, q, self.iterate(q, 0.0) if it is None else it)

    def face_normal_stress(self, q: np.ndarray, it: Iterate | None = None) -> np.ndarray:
        """sigma_yy at every face, the discrete y-momentum flux (:mod:`~.diagnostics`)."""
        return diagnostics.face_normal_stress(self, q, self.iterate(q, 0.0) if it is None
                                              else it)

    def wall_diagnostics(self, q: np.ndarray, it: Iterate | None = None) -> dict:
        """Wall quantities (:func:`~granular_fv.model.diagnostics.wall_diagnostics`)."""
        return diagnostics.wall_diagnostics(self, q, self.iterate(q, 0.0) if it is None else it)
