"""The finite-volume engine: the balance laws of SPEC section 3.1 as one FiPy system.

The nine unknowns ``nu, vx, vy, T, Axx, Ayy, Axy, Axz, Ayz`` and the auxiliary
G = dp/dy live in one vector ``CellVariable`` (one sparse LU solve per sweep
couples them all).  Each sweep linearises the discrete equations about the
latest iterate q0 and solves

    TransientTerm(m) + CoupledCentralConvectionTerm(c)
        == DiffusionTerm(K) + FullyImplicitSourceTerm(R) + s

with per-face (K, c) and per-cell (m, R, s) coefficient arrays refreshed in
place; by default the whole system is one
:class:`~granular_fv.numerics.fipy_terms.BlockFiniteVolumeTerm`, which assembles the
same matrix as those terms block by block.  Every linearisation is written as
``J (q - q0)`` plus the exact discrete operator at q0 (deferred correction), so
a converged sweep solves the nonlinear discrete equations exactly; the table
lists what sits in the matrix.

==============================  =========================================  =======================
continuous term                 FiPy term                                  implicit in
==============================  =========================================  =======================
d nu/dt + d(nu v_y)/dy          Transient + Convection (nu,nu) & (nu,vy)   nu, v_y (Newton)
pressure smoothing d F/dy       Diffusion (nu,nu), (nu,T) + Convection     nu, T, G
                                (nu,G); G = dp/dy is a tenth unknown
rho nu Dv/Dt                    Transient(rho nu) + Convection by mass     v (Picard in v_y),
                                flux with div-correction source            nu (Newton)
-d sigma_iy/dy, viscous part    Diffusion (vi,vk) with K_ik = -d sigma_iy  v_x, v_y
                                / d(dv_k/dy) from :func:`stress.stress`
same, through eta(nu, T), A     Convection (vi, nu/T/A) + wall-cell terms  nu, T, A (Newton)
-dp/dy                          Convection (vy,T), (vy,nu); walls: G       T, nu, G (Newton)
rho nu g                        ImplicitSource (vi,nu)                     nu
(3/2) rho nu DT/Dt              Transient + Convection as for v            T
div(kappa grad T)               Diffusion (T,T) + Convection (T, nu/T)     T, nu (Newton)
-sigma:D                        source + gradient couplings (T, v)         v, T, nu, A (Newton)
-Gamma ~ T^(3/2)                ImplicitSource (T,T) + source              T, nu (Newton)
Eq. 10 rate R(A, L, T, nu)      ImplicitSource 5x5 Jacobian + source,      A (exact: R is
                                gradient couplings (A, v), (A, T/nu)       quadratic), v, T, nu
Johnson-Jackson walls           wall-cell sources                          nu, v_x, T (Newton)
optional d(mu dnu/dy)/dy        Diffusion (T,nu) + Convection (T, nu/T)    nu, T (Newton)
optional d(D_A dA/dy)/dy        Diffusion (A_i,A_i)                        A
==============================  =========================================  =======================

The mesh is ``fipy.Grid1D`` whose coordinate is the physical y (the gradient
direction, SPEC section 2); walls are at y = 0 ("bottom") and y = H ("top").
Conventions: :mod:`granular_fv.physics.tensors`.  Boundary closures:
:mod:`granular_fv.model.boundaries`.  Details and verification: docs/numerics.md.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable
from dataclasses import dataclass

import fipy
import numpy as np

from granular_fv.model.boundaries import WallCondition, wall_closures
from granular_fv.numerics.fields import (
    A_ROWS,
    DPDY,
    NF,
    NU,
    TEMP,
    VELOCITY_AXIS,
    VELOCITY_ROWS,
    VX,
    VY,
)
from granular_fv.numerics.fipy_terms import (
    BlockFiniteVolumeTerm,
    CoupledCentralConvectionTerm,
    FullyImplicitSourceTerm,
    linear_solver,
)
from granular_fv.physics import closures
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    orientation_rate,
    orientation_rate_jacobian,
)
from granular_fv.physics.stress import stress, stress_working
from granular_fv.physics.tensors import ISOTROPIC, pack_orientation, unpack_orientation

log = logging.getLogger(__name__)

#: The mesh coordinate is the physical y.
GRADIENT_AXIS = 1
#: Sweeps also stop only once the update is below this fraction of the step's change ...
CHANGE_FRACTION = 1e-2
#: ... or below this absolute scaled update (round-off of the direct solve).
UPDATE_FLOOR = 1e-13
#: Step of the central differences in nu (closures are smooth away from nu = 0.4).
H_NU = 1e-7
#: Change of the full A (3x3) per unit change of each of its five stored components.
A_DIRECTIONS = unpack_orientation(np.eye(5)) - unpack_orientation(np.zeros(5))
#: Fields in which the wall closures are linearised (Newton) in the wall cells.
WALL_NEWTON_COLUMNS = (NU, VX, TEMP) + tuple(range(A_ROWS.start, A_ROWS.stop))

@dataclass(frozen=True)
class SweepSettings:
    """Nonlinear sweep control."""

    tolerance: float = 1e-6  # stop when the scaled update max|dq|/scale is below this
    max_sweeps: int = 12  # give up (the step is then cut) after this many sweeps
    smoothing: float = 0.5  # pressure-smoothing coefficient xi: D = xi dy / (rho_p c)
    assembly: str = "block"  # "block" (BlockFiniteVolumeTerm) or "terms" (FiPy's generic terms)


class Geometry1D:
    """Uniform 1D cell layout along y: face averages, gradients and divergences.

    Faces ``0..n`` (0 and n are the walls), cells ``0..n-1``.
    """

    def __init__(self, ny: int, height: float):
        self.n = ny
        self.height = height
        self.dy = height / ny
        self.y = (np.arange(ny) + 0.5) * self.dy

    def face_average(self, cell: np.ndarray, bottom=None, top=None) -> np.ndarray:
        """Face values (..., n+1): interior arithmetic means; walls: given or cell value."""
        face = np.empty(cell.shape[:-1] + (self.n + 1,))
        face[..., 1:-1] = 0.5 * (cell[..., 1:] + cell[..., :-1])
        face[..., 0] = cell[..., 0] if bottom is None else bottom
        face[..., -1] = cell[..., -1] if top is None else top
        return face

    def divergence(self, flux: np.ndarray) -> np.ndarray:
        """Cell divergence of face fluxes along +y (..., n+1) -> (..., n)."""
        return (flux[..., 1:] - flux[..., :-1]) / self.dy

    def cell_gradient(self, face_values: np.ndarray) -> np.ndarray:
        """Cell-centred d/dy from face values (Gauss)."""
        return self.divergence(face_values)

    def face_difference(self, cell: np.ndarray) -> np.ndarray:
        """Compact d/dy at faces (..., n+1); zero at the walls."""
        g = np.zeros(cell.shape[:-1] + (self.n + 1,))
        g[..., 1:-1] = (cell[..., 1:] - cell[..., :-1]) / self.dy
        return g


class Engine:
    """Coupled implicit finite-volume system for the nine fields on a 1D mesh."""

    def __init__(self, material: Material, orientation: OrientationParameters, ny: int,
                 height: float, walls: tuple[WallCondition, WallCondition],
                 gravity=(0.0, 0.0), sweep: SweepSettings = SweepSettings(),
                 source: Callable[[float, np.ndarray], np.ndarray] | None = None,
                 prescribed_temperature: float | None = None,
                 orientation_diffusivity: float = 0.0, density_gradient_flux: bool = False):
        if prescribed_temperature is not None:  # the wall energy conditions do not apply
            walls = tuple(dataclasses.replace(w, temperature="adiabatic") for w in walls)
        self.material = material
        self.orientation = orientation
        self.geometry = Geometry1D(ny, height)
        self.walls = walls
        self.gravity = np.asarray(gravity, dtype=float)
        self.sweep_settings = sweep
        self.source = source  # extra volumetric source (9, n) at time t, y (manufactured tests)
        # temperature.mode = "prescribed": T is held at this value [m^2/s^2] instead of
        # following the energy balance; wall energy conditions then do not apply
        self.prescribed_temperature = prescribed_temperature
        # optional extensions (SPEC 3.1, 3.3): D_A of Eq. 10, the -mu grad nu heat flux
        self.orientation_diffusivity = float(orientation_diffusivity)
        self.density_gradient_flux = bool(density_gradient_flux)
        self.phi = float(orientation.alignment(material.aspect_ratio))
        # magnitudes for finite-difference steps: nu, v, T
        self._scale_hint = np.ones(NF)
        self._scale_hint[[VX, VY]] = max(abs(w.wall_velocity) for w in walls) or 1.0
        self._basis = self._viscous_basis()
        self.max_mass_correction = 0.0  # largest relative shift of mean(nu) in a step
        # d v_w/d q_col (WALL_NEWTON_COLUMNS, 2) in the wall cells, refreshed by assemble()
        self._slip_slopes = np.zeros((len(WALL_NEWTON_COLUMNS), 2))
        self.mesh = fipy.Grid1D(nx=ny, dx=self.geometry.dy)
        self.q = fipy.CellVariable(mesh=self.mesh, elementshape=(NF,), value=0.0, hasOld=True)
        self.solver = linear_solver()
        mask, value = self._dirichlet_data(ny + 1)
        if sweep.assembly == "block":
            self.equation = BlockFiniteVolumeTerm(self.mesh, NF, mask, value)
        elif sweep.assembly == "terms":
            self.equation = self._generic_equation(mask, value)
        else:
            raise ValueError(f"assembly must be 'block' or 'terms', not {sweep.assembly!r}")

    # -- boundary constraints ----------------------------------------------

    def _dirichlet_data(self, nf: int):
        """Mask and values (NF, nf) of the Dirichlet data on the wall faces
        (:meth:`wall_value`: v_y = 0, v_x at no-slip walls, T at fixed-T walls, A at
        fixed-orientation walls with orientational diffusion)."""
        mask, value = np.zeros((NF, nf), bool), np.zeros((NF, nf))
        for side, face in ((0, 0), (1, nf - 1)):
            for row in range(NF):
                data = self.wall_value(row, side)
                if data is not None:
                    mask[row, face], value[row, face] = True, data
        return mask, value

    def _generic_equation(self, mask, value):
        """The same system from FiPy's generic terms (the reference for the block term)."""
        mesh = self.mesh
        self._m = fipy.CellVariable(mesh=mesh, elementshape=(NF,), value=1.0)
        self._k = fipy.FaceVariable(mesh=mesh, elementshape=(NF, NF), value=0.0)
        self._c = fipy.FaceVariable(mesh=mesh, elementshape=(1, NF, NF), value=0.0)
        self._r = fipy.CellVariable(mesh=mesh, elementshape=(NF, NF), value=0.0)
        self._s = fipy.CellVariable(mesh=mesh, elementshape=(NF,), value=0.0)
        for row, face in zip(*np.nonzero(mask), strict=True):
            where = np.zeros_like(mask)
            where[row, face] = True
            self.q.constrain(value[row, face], where=where)
        return (fipy.TransientTerm(coeff=self._m) + CoupledCentralConvectionTerm(coeff=self._c)
                == fipy.DiffusionTerm(coeff=self._k) + FullyImplicitSourceTerm(coeff=self._r)
                + self._s)

    def _set_coefficients(self, trans, diff, conv, src_m, src) -> None:
        if isinstance(self.equation, BlockFiniteVolumeTerm):
            self.equation.set_coefficients(trans, diff, conv[None], src_m, src)
        else:
            self._m.setValue(trans)
            self._k.setValue(diff)
            self._c.setValue(conv[None])
            self._r.setValue(src_m)
            self._s.setValue(src)

    def wall_value(self, row: int, side: int):
        """The Dirichlet value of a field at a wall (side 0 bottom, 1 top), or None."""
        wall = self.walls[side]
        if row == VY:
            return 0.0
        if row == VX and wall.velocity == "no_slip":
            return wall.wall_velocity
        if row == TEMP and wall.temperature == "fixed":
            return wall.wall_temperature
        if (A_ROWS.start <= row < A_ROWS.stop and self.orientation_diffusivity > 0.0
                and wall.orientation == "fixed"):
            return wall.wall_orientation[row - A_ROWS.start]
        return None

    # -- state ----------------------------------------------------------------

    @property
    def state(self) -> np.ndarray:
        """The current fields (9, n) as a copy."""
        return np.array(self.q.value, dtype=float)

    def set_state(self, q: np.ndarray) -> None:
        self.q.setValue(np.asarray(q, dtype=float))

    # -- the discrete operator ----------------------------------------------

    def face_state(self, q: np.ndarray, slip: np.ndarray | None = None) -> np.ndarray:
        """Face values of all fields (9, n+1): averages, Dirichlet data on walls."""
        g = self.geometry
        qf = np.empty((NF, g.n + 1))
        for row in range(NF):
            b, t = self.wall_value(row, 0), self.wall_value(row, 1)
            if row == VX and slip is not None:
                b = slip[0] if b is None else b
                t = slip[1] if t is None else t
            qf[row] = g.face_average(q[row], b, t)
        return qf

    def velocity_gradient(self, q: np.ndarray, qf: np.ndarray) -> np.ndarray:
        """L (n, 3, 3) at cells: only dv_x/dy and dv_y/dy.

        Gauss gradients from face values inside; in the wall cells the
        second-order one-sided ``(-4 v_w + 3 v_P + v_N)/(3 dy)`` through the
        wall value (``(v_N - v_P)/(2 dy)`` at a free-slip wall, zero gradient).
        """
        g = self.geometry
        grad = np.zeros((g.n, 3, 3))
        if g.n < 2:
            for row in VELOCITY_ROWS:
                grad[:, VELOCITY_AXIS[row], GRADIENT_AXIS] = g.cell_gradient(qf[row])
            return grad
        for row in VELOCITY_ROWS:
            d = g.cell_gradient(qf[row])
            for side, (cell, nb, face, sign) in enumerate(((0, 1, 0, 1.0), (-1, -2, -1, -1.0))):
                if row == VX and self.walls[side].velocity == "free_slip":
                    d[cell] = sign * (q[row, nb] - q[row, cell]) / (2.0 * g.dy)
                else:
                    d[cell] = sign * (-4.0 * qf[row, face] + 3.0 * q[row, cell]
                                      + q[row, nb]) / (3.0 * g.dy)
            grad[:, VELOCITY_AXIS[row], GRADIENT_AXIS] = d
        return grad

    def _viscous_basis(self):
        """Basis of K from Eq. 4: K = eta (B_0 + sum_j a_j B_j) + lambda B_lambda.

        sigma is linear in L, in (eta, lambda) and affine in the five A
        components, so evaluating :func:`stress.stress` at unit values once
        gives K exactly for any state.
        """
        alpha = self.material.alpha

        def k_of(a5, eta, lam):
            a = unpack_orientation(np.asarray(a5, float))
            k = np.empty((2, 2))
            for kcol, col in enumerate(VELOCITY_ROWS):
                unit = np.zeros((3, 3))
                unit[VELOCITY_AXIS[col], GRADIENT_AXIS] = 1.0
                d = 0.5 * (unit + unit.T)
                sig = stress(d, a, 0.0, eta, lam, alpha) - stress(0 * d, a, 0.0, eta, lam, alpha)
                for irow, row in enumerate(VELOCITY_ROWS):
                    k[irow, kcol] = -sig[VELOCITY_AXIS[row], GRADIENT_AXIS]
            return k

        zero = np.zeros(5)
        b0 = k_of(zero, 1.0, 0.0)
        bj = np.array([k_of(np.eye(5)[j], 1.0, 0.0) - b0 for j in range(5)])
        return b0, bj, k_of(zero, 0.0, 1.0)

    def viscous_coefficients(self, nu, temperature, a5) -> np.ndarray:
        """K[i, k] = -d sigma_iy / d(dv_k/dy) (2, 2, ...) from Eq. 4 (sigma is linear in L)."""
        m = self.material
        b0, bj, blam = self._basis
        eta = closures.shear_viscosity(nu, temperature, m)
        lam = closures.bulk_viscosity(nu, temperature, m)
        shape = np.einsum("jik,j...->ik...", bj, np.asarray(a5, float))
        shape += b0.reshape(b0.shape + (1,) * (shape.ndim - 2))
        return eta * shape + lam * np.multiply.outer(blam, np.ones(np.shape(nu)))

    def _viscous_derivatives(self, qf, k_face):
        """The columns (nu, T, the five A components) and dK/d q_col (cols, 2, 2, n+1) at
        the face states qf.

        Exact in A (K is affine in A) and T (K scales with T^(1/2)); a central
        difference in nu, both states evaluated as one batch.
        """
        nu, temp, a5 = qf[NU], qf[TEMP], qf[A_ROWS]
        eta = closures.shear_viscosity(nu, temp, self.material)
        _, bj, _ = self._basis
        pm = np.array([H_NU, -H_NU])[:, None]
        k_pm = self.viscous_coefficients(nu + pm, np.broadcast_to(temp, (2,) + temp.shape),
                                         np.broadcast_to(a5[:, None], (5, 2) + temp.shape))
        cols = [NU, TEMP] + list(range(A_ROWS.start, A_ROWS.stop))
        return cols, np.concatenate([[(k_pm[:, :, 0] - k_pm[:, :, 1]) / (2.0 * H_NU),
                                      k_face / (2.0 * temp)], eta * bj[..., None]])

    def _orientation_linearisation(self, a5, grad, temperature, psi):
        """Eq. 10 rate R (5, n), its Jacobian dR/da (5, 5, n) and dR/d(dv_k/dy) (2, 5, n).

        The Jacobian is exact (:func:`orientation_rate_jacobian`); R is linear
        in L, so dR/dL_k is the rate for a unit L_k without relaxation.
        """
        m = self.material
        a = unpack_orientation(a5.T)
        rate = orientation_rate(a, grad, temperature, m.diameter, self.phi, psi)
        jac = orientation_rate_jacobian(a, grad, temperature, m.diameter, self.phi, psi,
                                        A_DIRECTIONS)
        units = np.zeros((len(VELOCITY_ROWS), 1, 3, 3))
        for k, col in enumerate(VELOCITY_ROWS):
            units[k, 0, VELOCITY_AXIS[col], GRADIENT_AXIS] = 1.0
        slopes = orientation_rate(a, units, temperature, m.diameter, self.phi, 0.0)
        return (pack_orientation(rate).T, pack_orientation(jac).transpose(2, 1, 0),
                np.swapaxes(pack_orientation(slopes), -1, -2))

    def assemble(self, q0: np.ndarray, t_new: float, dt: float | None = None) -> dict:
        """Refresh every coefficient array from the iterate q0 (9, n).

        Returns the face and cell quantities of the exact discrete operator at
        q0 (used for diagnostics and the tests).
        """
        g, m = self.geometry, self.material
        n, nf = g.n, g.n + 1
        rho = m.density
        nu, temp = q0[NU], q0[TEMP]
        a5 = q0[A_ROWS]

        # wall closures need the wall-face slip velocity (Johnson-Jackson)
        batch, steps = self._wall_batch(q0)
        wall_batch = self._wall_closures(batch)
        wall = wall_batch.select(0)
        slip = wall_batch.slip_face_velocity  # d v_w / d q at Johnson-Jackson walls
        self._slip_slopes = np.nan_to_num((slip[:, 1:] - slip[:, :1]).T / steps)
        qf = self.face_state(q0, slip=wall.slip_face_velocity)
        nu_f, vy_f, temp_f = qf[NU], qf[VY], qf[TEMP]
        k_face = self.viscous_coefficients(nu_f, temp_f, qf[A_ROWS])
        grad = self.velocity_gradient(q0, qf)
        psi = self.orientation.relaxation(nu, m.aspect_ratio)

        trans = np.ones((NF, n))
        diff = np.zeros((NF, NF, nf))
        conv = np.zeros((NF, NF, nf))
        src_m = np.zeros((NF, NF, n))
        src = np.zeros((NF, n))
        interior = np.ones(nf)
        interior[[0, -1]] = 0.0

        # -- mass: d nu/dt + d(nu vy + F)/dy = 0 -----------------------------------
        conv[NU, NU] += vy_f * interior
        conv[NU, VY] += nu_f * interior
        src[NU] += g.divergence(nu_f * vy_f * interior)
        pf = closures.pressure_factor(nu, m.restitution, m.nu_c)
        p = rho * temp * pf
        dpf = _pressure_factor_derivative(nu, m)
        p_nu_f = g.face_average(rho * temp * dpf)
        c_temp_f = g.face_average(rho * pf)
        # pressure smoothing (Rhie & Chow 1983): F = -D [dp/dy|compact - mean of the
        # cell gradients G], with G an unknown of its own so that all of F is implicit
        sound_f = np.sqrt(g.face_average(temp * dpf))
        d_smooth = self.sweep_settings.smoothing * g.dy / (rho * sound_f) * interior
        smooth_flux = -d_smooth * (g.face_difference(p) - g.face_average(q0[DPDY]))
        diff[NU, NU] += d_smooth * p_nu_f
        diff[NU, TEMP] += d_smooth * c_temp_f
        conv[NU, DPDY] += d_smooth
        src[NU] += g.divergence(d_smooth * (g.face_difference(p) - p_nu_f * g.face_difference(nu)
                                            - c_temp_f * g.face_difference(temp)))

        # -- momentum ------------------------------------------------------------
        mass_flux_f = rho * (nu_f * vy_f * interior + smooth_flux)
        div_mass = g.divergence(mass_flux_f)
        for i, row in enumerate(VELOCITY_ROWS):
            trans[row] = rho * nu
            conv[row, row] += mass_flux_f
            src_m[row, row] += div_mass
            for k, col in enumerate(VELOCITY_ROWS):
                diff[row, col] += k_face[i, k]
            src_m[row, NU] += rho * self.gravity[VELOCITY_AXIS[row]]
        # Newton in nu, T and A of the viscous momentum flux sigma_iy, inside
        # and on the walls (where the face state is the wall cell's)
        dv_f = np.array([g.face_difference(q0[row]) for row in VELOCITY_ROWS])
        wall_dv = self._wall_gradients(q0, qf)
        cols, dk = self._viscous_derivatives(qf, k_face)  # dk (cols, 2, 2, n+1)
        dsigma = -np.einsum("cikf,kf->icf", dk, dv_f) * interior  # (2, cols, n+1)
        velocities = slice(VX, VY + 1)
        conv[velocities, cols] += dsigma
        src[velocities] += g.divergence(np.einsum("icf,cf->if", dsigma,
                                                  g.face_average(q0[cols])))
        for side, (face, cell) in enumerate(((0, 0), (nf - 1, n - 1))):
            free = [c for c in cols if self.wall_value(c, side) is None]  # K_wall uses data
            inflow = np.einsum("cik,k->ic", dk[[cols.index(c) for c in free], :, :, face],
                               wall_dv[side]) / g.dy
            self._local_couplings(src_m, src, velocities, free, inflow, q0, cell)
        # pressure: -dp/dy; the same discrete gradient defines the auxiliary row G
        for row in (VY, DPDY):
            self._pressure_gradient(conv, diff, src_m, src, row, q0, pf, dpf, interior)
        src_m[DPDY, DPDY] += 1.0
        trans[DPDY] = 0.0
        # free-slip / Johnson-Jackson walls: no viscous cross flux through the wall
        for face, w in ((0, self.walls[0]), (nf - 1, self.walls[1])):
            if w.velocity != "no_slip":
                diff[VX, VY, face] = 0.0

        # -- energy ----------------------------------------------------------------
        trans[TEMP] = 1.5 * rho * nu
        conv[TEMP, TEMP] += 1.5 * mass_flux_f
        src_m[TEMP, TEMP] += 1.5 * div_mass
        kappa_f = closures.conductivity(nu_f, temp_f, m)
        diff[TEMP, TEMP] += kappa_f
        # Newton in T and nu of the conductive flux -kappa dT/dy
        dtemp_f = g.face_difference(temp)
        kappa_pm = closures.conductivity(nu_f + np.array([H_NU, -H_NU])[:, None], temp_f, m)
        dkappa = {NU: (kappa_pm[0] - kappa_pm[1]) / (2.0 * H_NU),
                  TEMP: kappa_f / (2.0 * temp_f)}  # kappa scales with T^(1/2)
        for col in (NU, TEMP):
            self._flux_coupling(conv, src, TEMP, col, -dkappa[col] * dtemp_f, q0, interior)
        if self.density_gradient_flux:  # q_y = -kappa dT/dy - mu dnu/dy, mu = rho d f5 T^1.5
            mu_pm = closures.density_gradient_heat_coefficient(
                nu_f + np.array([0.0, H_NU, -H_NU])[:, None], temp_f, m)
            diff[TEMP, NU] += mu_pm[0]
            dnu_f = g.face_difference(nu)
            dmu = {NU: (mu_pm[1] - mu_pm[2]) / (2.0 * H_NU), TEMP: 1.5 * mu_pm[0] / temp_f}
            for col in (NU, TEMP):
                self._flux_coupling(conv, src, TEMP, col, -dmu[col] * dnu_f, q0, interior)
        a_cell = unpack_orientation(a5.T)
        d_cell = 0.5 * (grad + np.swapaxes(grad, -1, -2))
        # -sigma:D and its Newton slopes from one batch of eleven stress evaluations:
        # sigma is linear in (p, eta, lambda) and affine in D (sigma = p I + S(D)), so
        # -sigma:D = p w_p + eta w_eta + lambda w_lambda at any nu, and its derivative
        # along a unit velocity gradient L_k (D_k = sym L_k) is -sigma(D):D_k - S(D_k):D
        pm = np.array([0.0, H_NU, -H_NU])[:, None]
        p_pm = closures.pressure(nu + pm, temp, m)
        eta_pm = closures.shear_viscosity(nu + pm, temp, m)
        lam_pm = closures.bulk_viscosity(nu + pm, temp, m)
        d_units = np.zeros((len(VELOCITY_ROWS), 1, 3, 3))
        for k, row in enumerate(VELOCITY_ROWS):
            d_units[k, 0, VELOCITY_AXIS[row], GRADIENT_AXIS] += 0.5
            d_units[k, 0, GRADIENT_AXIS, VELOCITY_AXIS[row]] += 0.5
        zero, one = np.zeros_like(nu), np.ones_like(nu)
        # states: q0; unit p, eta, lambda (the basis of sigma at D); viscous parts at D_k;
        # the five A directions (sigma is affine in A)
        n_a = len(A_DIRECTIONS)
        sigma = stress(np.concatenate([np.repeat(d_cell[None], 4, axis=0),
                                       np.broadcast_to(d_units, (2,) + d_cell.shape),
                                       np.repeat(d_cell[None], n_a, axis=0)]),
                       np.concatenate([np.repeat(a_cell[None], 6, axis=0),
                                       a_cell + A_DIRECTIONS[:, None]]),
                       np.array([p_pm[0], one, zero, zero, zero, zero] + [p_pm[0]] * n_a),
                       np.array([eta_pm[0], zero, one, zero, eta_pm[0], eta_pm[0]]
                                + [eta_pm[0]] * n_a),
                       np.array([lam_pm[0], zero, zero, one, lam_pm[0], lam_pm[0]]
                                + [lam_pm[0]] * n_a), m.alpha)
        production = stress_working(sigma[0], d_cell)
        w_p, w_eta, w_lam = (stress_working(sigma[k], d_cell) for k in (1, 2, 3))
        working_pm = p_pm * w_p + eta_pm * w_eta + lam_pm * w_lam
        dissipation_pm = closures.collisional_dissipation(nu + pm, temp, m)
        dissipation = dissipation_pm[0]
        # Newton in T: the pressure working -p tr D is linear in T, the viscous
        # working scales with T^(1/2) and Gamma with T^(3/2)
        pressure_working = p * w_p
        viscous_working = production - pressure_working
        src[TEMP] += 0.5 * viscous_working + 0.5 * dissipation
        src_m[TEMP, TEMP] += (pressure_working + 0.5 * viscous_working
                              - 1.5 * dissipation) / temp
        # Newton in nu of the local energy sources (g0 is steep in dense flow)
        net = working_pm[1:3] - dissipation_pm[1:3]
        self._local_coupling(src_m, src, TEMP, NU, (net[0] - net[1]) / (2 * H_NU), q0)
        # Newton in A (exact: -sigma:D is affine in A)
        slope_a = stress_working(sigma[6:], d_cell) - production
        src_m[TEMP, A_ROWS] += slope_a
        src[TEMP] -= np.sum(slope_a * q0[A_ROWS], axis=0)
        # Newton in the velocity gradients (coupled below, with Eq. 10's)
        working_slopes = [stress_working(sigma[0], d_units[k])
                          + stress_working(sigma[4 + k], d_cell)
                          for k in range(len(VELOCITY_ROWS))]

        # -- orientation (Eq. 10) -----------------------------------------------------
        rate, jac, rate_slopes = self._orientation_linearisation(a5, grad, temp, psi)
        a_idx = np.arange(A_ROWS.start, A_ROWS.stop)
        diff[a_idx, a_idx] += self.orientation_diffusivity  # optional D_A (all faces)
        conv[a_idx, a_idx] += vy_f * interior
        src_m[a_idx, a_idx] += g.divergence(vy_f * interior)
        src_m[A_ROWS, A_ROWS] += jac
        src[A_ROWS] += rate - np.einsum("ijn,jn->in", jac, a5)
        # Newton in T (relaxation ~ T^(1/2)), nu (psi(nu)) and L (the rate is linear in L)
        d_rate_d_temp = -0.5 * psi * np.sqrt(temp) / m.diameter / temp * (
            a5 - ISOTROPIC[:, None])
        psi_pm = [self.orientation.relaxation(nu + sgn * H_NU, m.aspect_ratio)
                  for sgn in (1.0, -1.0)]
        d_rate_d_nu = -(psi_pm[0] - psi_pm[1]) / (2 * H_NU) * np.sqrt(temp) / m.diameter * (
            a5 - ISOTROPIC[:, None])
        self._local_coupling(src_m, src, A_ROWS, TEMP, d_rate_d_temp, q0)
        self._local_coupling(src_m, src, A_ROWS, NU, d_rate_d_nu, q0)
        # the velocity-gradient couplings of the production and Eq. 10 (rows T, A)
        for col, slope_t, d_rate in zip(VELOCITY_ROWS, working_slopes, rate_slopes,
                                        strict=True):
            self._gradient_coupling(conv, diff, src_m, src, slice(TEMP, A_ROWS.stop), col,
                                    np.concatenate([slope_t[None], d_rate]), q0, interior)

        # -- Newton of the convective derivatives in the transporting flux ---------------
        # momentum and energy are carried by the mass flux rho (nu v_y + F), A by v_y
        carried = slice(VX, TEMP + 1)  # v_x, v_y and T, with weights 1, 1 and 3/2
        weight = np.array([1.0, 1.0, 1.5])[:, None] * interior
        for col, slope_f in ((VY, rho * nu_f), (NU, rho * vy_f)):
            self._convective_coupling(conv, diff, src_m, src, carried, col, weight * slope_f, q0)
        self._convective_coupling(conv, diff, src_m, src, A_ROWS, VY, interior, q0)

        # -- Newton in nu of the inertia rho nu dq/dt -----------------------------------
        if dt is not None:
            for row in (VX, VY, TEMP):
                rate_old = (q0[row] - self.q.old.value[row]) / dt
                self._local_coupling(src_m, src, row, NU, -trans[row] / nu * rate_old, q0)

        # -- walls (Johnson-Jackson traction and energy flux, per unit volume) -------
        # Newton in the wall cell's nu, v_x, T and A: one-sided differences of the
        # closures, all perturbed states evaluated as one batch
        columns = list(WALL_NEWTON_COLUMNS)
        for row, total in ((VX, wall_batch.momentum(batch)), (TEMP, wall_batch.energy(batch))):
            for side, cell in ((0, 0), (1, n - 1)):
                src[row, cell] += total[side, 0]
                slopes = (total[side, 1:] - total[side, 0]) / steps[:, side]
                self._local_couplings(src_m, src, row, columns, slopes, q0, cell)

        if self.source is not None:
            src += self.source(t_new, g.y)
        if self.prescribed_temperature is not None:  # the energy row becomes T = T_p
            trans[TEMP] = 0.0
            diff[TEMP] = conv[TEMP] = src_m[TEMP] = 0.0
            src_m[TEMP, TEMP] = -1.0
            src[TEMP] = self.prescribed_temperature

        self._set_coefficients(trans, diff, conv, src_m, src)
        return {"face_state": qf, "viscous": k_face, "grad": grad,
                "production": production, "dissipation": dissipation, "wall": wall,
                "mass_flux": mass_flux_f / rho}

    def _pressure_gradient(self, conv, diff, src_m, src, row, q0, pf, dpf, interior):
        """Add +dp/dy (p = rho_p pf(nu) T) to the left-hand side of ``row``.

        Interior faces carry ``(rho pf)_f T_f``, the product of the face means,
        linear in T and linearised in the nu of its two cells (Newton, one
        weight per cell); wall faces carry the wall cell's pressure extrapolated
        with the unknown G = dp/dy, implicit in T, nu and G.  ``pf`` and ``dpf``
        are p/(rho_p T) and its nu-derivative at q0.
        """
        g, n = self.geometry, self.geometry.n
        rho, temp = self.material.density, q0[TEMP]
        conv[row, TEMP] += g.face_average(rho * pf) * interior
        temp_f = g.face_average(temp)
        weight = 0.5 * rho * dpf  # d(rho pf)_f / d nu of either cell
        self._pair_flux_coupling(conv, diff, src, row, NU, weight[:-1] * temp_f[1:-1],
                                 weight[1:] * temp_f[1:-1], q0)
        for cell, normal in ((0, -1.0), (n - 1, 1.0)):
            src_m[row, TEMP, cell] -= normal * rho * pf[cell] / g.dy
            self._local_coupling(src_m, src, row, NU,
                                 -normal * rho * temp[cell] * dpf[cell] / g.dy, q0, cell)
            # linear extrapolation p_w = p_P + n (dy/2) G_P: second order at the wall
            src_m[row, DPDY, cell] -= 0.5

    def _local_couplings(self, src_m, src, row, cols, slopes, q0, cell):
        """:meth:`_local_coupling` for several columns ``cols`` at one cell; ``slopes``
        (..., len(cols)), the leading axes those of ``row``."""
        src_m[row, cols, cell] += slopes
        src[row, cell] -= slopes @ q0[cols, cell]

    def _local_coupling(self, src_m, src, row, col, slope, q0, cell=slice(None)):
        """Make a cell source ``slope * q_col`` implicit (deferred correction)."""
        src_m[row, col, cell] += slope
        src[row, cell] -= slope * q0[col, cell]

    def _wall_gradients(self, q0, qf):
        """(v_w - v_P)/(dy/2) (inward, per velocity component) at the two walls.

        Zero for components without Dirichlet data there (FiPy adds no flux).
        """
        g = self.geometry
        out = np.zeros((2, len(VELOCITY_ROWS)))
        for side, cell in ((0, 0), (1, g.n - 1)):
            for k, row in enumerate(VELOCITY_ROWS):
                if self.wall_value(row, side) is not None:
                    out[side, k] = (qf[row, -side] - q0[row, cell]) / (0.5 * g.dy)
        return out

    def _pair_flux_coupling(self, conv, diff, src, row, col, lower, upper, q0):
        """Make the interior face flux ``lower_f q_L + upper_f q_R`` (left-hand side;
        lower, upper (n-1,) on the interior faces) implicit, keeping its value.

        Unequal weights are a central convection coefficient (lower + upper) and a
        diffusion coefficient dy (lower - upper)/2 on the same face; the same
        flux at q0 is the explicit source (deferred correction).
        """
        g = self.geometry
        conv[row, col, 1:-1] += lower + upper
        diff[row, col, 1:-1] += 0.5 * g.dy * (lower - upper)
        flux = np.zeros(g.n + 1)
        flux[1:-1] = lower * q0[col, :-1] + upper * q0[col, 1:]
        src[row] += g.divergence(flux)

    def _flux_coupling(self, conv, src, row, col, slope_f, q0, interior):
        """Make a face flux ``slope_f * q_col,f`` (left-hand side) implicit, keeping its value.

        A central convection term in (row, col) and, as explicit source, the
        same flux at q0 with the opposite sign (deferred correction).
        """
        g = self.geometry
        c = slope_f * interior
        conv[row, col] += c
        src[row] += g.divergence(c * g.face_average(q0[col]))

    def _gradient_coupling(self, conv, diff, src_m, src, row, col, slope, q0, interior):
        """Make ``slope * d q_col/dy`` in equation(s) ``row`` implicit, keeping its value.

        Written as ``d(slope q)/dy - q d slope/dy`` (a central convection term
        and a cell source, zero flux on the walls), minus the same operator at
        q0 as an explicit source: a converged sweep is unchanged, only the
        coupling is now in the matrix (deferred correction).  In the two wall
        cells that form differs from the derivative of the one-sided wall
        gradient (:meth:`velocity_gradient`); the difference is added there
        (in the wall cell and for its neighbour), so the Jacobian is exact.
        ``row`` is one row (slope (n,)) or a slice of rows (slope (rows, n)).
        """
        g, n = self.geometry, self.geometry.n
        slope_f = g.face_average(slope) * interior
        div_slope = g.divergence(slope_f)
        conv[row, col] -= slope_f
        src_m[row, col] -= div_slope
        src[row] -= g.divergence(slope_f * g.face_average(q0[col])) - q0[col] * div_slope
        if n < 3 or col not in VELOCITY_ROWS:
            return
        # one-sided couplings of the two wall cells to their neighbours (faces 1 and n-1)
        alpha = np.zeros(np.shape(slope_f))  # wall cell 0 <- cell 1
        beta = np.zeros(np.shape(slope_f))  # wall cell n-1 <- cell n-2
        walls = ((0, 1, 1.0, alpha), (n - 1, n - 1, -1.0, beta))  # cell, face, sign, target
        for side, (cell, face, sign, target) in enumerate(walls):
            d_own, d_nb = self._wall_gradient_weights(col, side)
            generic = sign * slope_f[..., face] / (2.0 * g.dy)  # of the form above: -/+ for P/N
            self._local_coupling(src_m, src, row, col, slope[..., cell] * d_own + generic, q0,
                                 cell)
            # the source is on the right-hand side: its coupling enters the left with a minus
            target[..., face] = -(slope[..., cell] * d_nb - generic)
            if col == VX and np.any(self._slip_slopes[:, side]):
                # v_w of a Johnson-Jackson wall moves with the wall cell's state
                others = [k for k, c in enumerate(WALL_NEWTON_COLUMNS) if c != VX]
                d_grad = sign * (-4.0 / (3.0 * g.dy)) * self._slip_slopes[others, side]
                self._local_couplings(src_m, src, row, [WALL_NEWTON_COLUMNS[k] for k in others],
                                      np.multiply.outer(slope[..., cell], d_grad), q0, cell)
        self._face_pair_coupling(conv, diff, src_m, src, row, col, alpha, beta, q0)

    def _wall_gradient_weights(self, row, side):
        """d(dv/dy at the wall cell)/d(v at the wall cell, v at its neighbour), per
        :meth:`velocity_gradient` (bottom side 0, top side 1)."""
        sign, dy = (1.0, -1.0)[side], self.geometry.dy
        if row == VX and self.walls[side].velocity == "free_slip":
            return -sign / (2.0 * dy), sign / (2.0 * dy)
        # (-4 v_w + 3 v_P + v_N)/(3 dy); at a Johnson-Jackson wall v_w follows v_P
        slip = self._slip_slopes[WALL_NEWTON_COLUMNS.index(VX), side] if row == VX else 0.0
        return sign * (3.0 - 4.0 * slip) / (3.0 * dy), sign / (3.0 * dy)

    def _convective_coupling(self, conv, diff, src_m, src, row, col, slope_f, q0):
        """Newton in q_col of the transporting flux m of a convective derivative.

        The engine writes m dq/dy as ``d(m q)/dy - q dm/dy`` (a central convection
        term and a cell source).  With ``dm_f = slope_f * dq_col,f`` (face means)
        its change in cell P is ``[dm_e (q_e - q_P) - dm_w (q_w - q_P)] / dy``: a
        cell term and a one-sided coupling to each neighbour.
        """
        g = self.geometry
        q = q0[row]
        q_f = g.face_average(q)
        lower = np.zeros(np.shape(q_f))  # the cell below each face, through that face
        upper = np.zeros(np.shape(q_f))  # the cell above it
        lower[..., 1:-1] = slope_f[..., 1:-1] * (q_f[..., 1:-1] - q[..., :-1]) / (2.0 * g.dy)
        upper[..., 1:-1] = -slope_f[..., 1:-1] * (q_f[..., 1:-1] - q[..., 1:]) / (2.0 * g.dy)
        own = lower[..., 1:] + upper[..., :-1]
        self._local_coupling(src_m, src, row, col, -own, q0)
        self._face_pair_coupling(conv, diff, src_m, src, row, col, lower, upper, q0)

    def _face_pair_coupling(self, conv, diff, src_m, src, row, col, alpha, beta, q0):
        """Add ``alpha_f (q_R - q0_R)`` to the left-hand side of ``row`` in the cell L below
        each interior face f, and ``beta_f (q_L - q0_L)`` in the cell R above it (per unit
        volume, col = the field q; alpha, beta (..., n+1), zero on the walls).

        Any two one-sided neighbour couplings of a face come from flux terms there: a
        central convection coefficient dy (alpha - beta) and a diffusion coefficient
        -dy^2 (alpha + beta)/2 give them, plus -beta in L's and -alpha in R's own
        coefficient, which cell sources cancel; the explicit part keeps the value at q0
        (deferred correction).
        """
        dy = self.geometry.dy
        conv[row, col] += dy * (alpha - beta)
        diff[row, col] -= 0.5 * dy * dy * (alpha + beta)
        src_m[row, col] -= beta[..., 1:] + alpha[..., :-1]
        explicit = np.zeros(np.shape(alpha)[:-1] + (self.geometry.n,))
        explicit[..., :-1] += alpha[..., 1:-1] * q0[col, 1:]
        explicit[..., 1:] += beta[..., 1:-1] * q0[col, :-1]
        src[row] += explicit

    def _admissible_iterate(self, q: np.ndarray) -> bool:
        """Finite, 0 < nu < nu_c and T > 0: the closures can be evaluated at q."""
        return bool(np.all(np.isfinite(q)) and np.all(q[TEMP] > 0.0) and np.all(q[NU] > 0.0)
                    and np.all(q[NU] < self.material.nu_c))

    def _restore_total_mass(self, q1: np.ndarray, dt: float, t_new: float) -> None:
        """Set the mean of nu from the exact conservation law (uniform cells).

        The fluxes telescope, so the mass changes only by the linear solver's
        round-off; but at large steps the uniform component of nu is fixed only by
        the small transient term V/dt, and its round-off accumulates (2.7e-12 over
        a 200-cell run with 100 s steps).  The mean is therefore set to
        ``mean(nu_old) + dt mean(source)``.  The relative shift applied is kept in
        ``max_mass_correction`` (tests assert it is round-off, < 1e-9).
        """
        g = self.geometry
        target = self.q.old.value[NU].sum()
        if self.source is not None:
            target += dt * self.source(t_new, g.y)[NU].sum()
        shift = (target - q1[NU].sum()) / g.n
        self.max_mass_correction = max(self.max_mass_correction,
                                       abs(shift) / max(abs(target) / g.n, 1e-300))
        q1[NU] += shift
        self.q.setValue(q1)

    def _wall_batch(self, q0):
        """Wall-cell states (NF, 2, 1 + k): q0, then q0 + h in each of the k
        WALL_NEWTON_COLUMNS (one-sided differences: the slopes only steer Newton).

        Returns the batch and the steps h (k, 2) per column and wall.
        """
        wall_q = q0[:, [0, -1]]
        batch = np.repeat(wall_q[:, :, None], 1 + len(WALL_NEWTON_COLUMNS), axis=2)
        steps = np.empty((len(WALL_NEWTON_COLUMNS), 2))
        for k, col in enumerate(WALL_NEWTON_COLUMNS):
            steps[k] = 1e-7 * np.maximum(np.abs(wall_q[col]), 1e-3 * self._scale_hint[col])
            batch[col, :, k + 1] += steps[k]
        return batch, steps

    def _wall_closures(self, wall_q):
        """Johnson-Jackson closures for the wall-cell states wall_q (NF, 2, ...)."""
        face_q = wall_q.copy()  # the wall faces carry the wall cells' state ...
        for side in (0, 1):  # ... except Dirichlet data (T, A)
            for row in (TEMP,) + tuple(range(A_ROWS.start, A_ROWS.stop)):
                if self.wall_value(row, side) is not None:
                    face_q[row, side] = self.wall_value(row, side)
        k_wall = self.viscous_coefficients(face_q[NU], face_q[TEMP], face_q[A_ROWS])
        return wall_closures(self.walls, wall_q, k_wall[0, 0], self.geometry.dy, self.material)

    def cell_pressure_gradient(self, q: np.ndarray) -> np.ndarray:
        """G = dp/dy at cells as the engine defines it (face means, wall cell values)."""
        g, m = self.geometry, self.material
        p = closures.pressure(q[NU], q[TEMP], m)
        grad = g.cell_gradient(g.face_average(p))
        if g.n > 1:  # wall cells: p_w extrapolated with G itself gives one-sided differences
            grad[0], grad[-1] = (p[1] - p[0]) / g.dy, (p[-1] - p[-2]) / g.dy
        return grad

    def face_shear_stress(self, q: np.ndarray, op: dict | None = None) -> np.ndarray:
        """tau = -sigma_xy at every face (n+1) as the discrete x-momentum flux.

        ``op`` is :meth:`assemble`'s result at q (computed when not given).
        """
        g = self.geometry
        op = self.assemble(q, 0.0) if op is None else op
        qf, k = op["face_state"], op["viscous"]
        dvx = np.empty(g.n + 1)
        dvy = np.empty(g.n + 1)
        for arr, row in ((dvx, VX), (dvy, VY)):
            arr[1:-1] = (q[row, 1:] - q[row, :-1]) / g.dy
            arr[0] = (q[row, 0] - qf[row, 0]) / (0.5 * g.dy)
            arr[-1] = (qf[row, -1] - q[row, -1]) / (0.5 * g.dy)
        tau = k[0, 0] * dvx + k[0, 1] * dvy
        # walls without no-slip: the traction is the Johnson-Jackson closure
        for side, face in ((0, 0), (1, -1)):
            if self.walls[side].velocity != "no_slip":
                tau[face] = op["wall"].traction[side]
        return tau

    def wall_diagnostics(self, q: np.ndarray, op: dict | None = None) -> dict[str, np.ndarray]:
        """What the walls see, each (2,) for (bottom, top).

        ``slip_velocity`` v_x - U_w on the wall face [m/s]; ``shear_stress``
        tau on the wall face, the discrete x-momentum flux [Pa];
        ``normal_stress`` sigma_yy on the wall face, the discrete y-momentum
        flux: the extrapolated wall pressure and the viscous part through the
        half cell [Pa]; ``temperature`` T on the wall face [m^2/s^2];
        ``energy_flux`` the flux of fluctuation energy from the wall into the
        flow [W/m^2] (0 at adiabatic walls, the Johnson-Jackson flux, or the
        conduction through the half cell at fixed-T walls).  ``op`` is
        :meth:`assemble`'s result at q (computed when not given).
        """
        g, m = self.geometry, self.material
        op = self.assemble(q, 0.0) if op is None else op
        qf, k = op["face_state"], op["viscous"]
        faces, cells = (0, g.n), (0, g.n - 1)
        pressure = closures.pressure(q[NU], q[TEMP], m)
        out = {"slip_velocity": np.array([qf[VX, f] - w.wall_velocity
                                          for f, w in zip(faces, self.walls, strict=True)]),
               "shear_stress": self.face_shear_stress(q, op)[list(faces)],
               "normal_stress": np.zeros(2),
               "temperature": qf[TEMP, list(faces)],
               "energy_flux": np.zeros(2)}
        for side, (face, cell) in enumerate(zip(faces, cells, strict=True)):
            normal = (-1.0, 1.0)[side]  # outward
            sigma = pressure[cell] + normal * 0.5 * g.dy * q[DPDY, cell]
            for kk, col in enumerate(VELOCITY_ROWS):  # components with wall data only
                if self.wall_value(col, side) is not None and k[1, kk, face] != 0.0:
                    gradient = normal * (qf[col, face] - q[col, cell]) / (0.5 * g.dy)
                    sigma -= k[1, kk, face] * gradient
            out["normal_stress"][side] = sigma
            wall = self.walls[side]
            if wall.temperature == "johnson_jackson":
                out["energy_flux"][side] = op["wall"].energy(q[:, [0, -1]])[side] * g.dy
            elif wall.temperature == "fixed":
                kappa = closures.conductivity(qf[NU, face], qf[TEMP, face], m)
                out["energy_flux"][side] = kappa * (qf[TEMP, face] - q[TEMP, cell]) / (0.5 * g.dy)
        return out

    # -- one implicit step --------------------------------------------------------

    def step(self, dt: float, t_new: float, scales: np.ndarray):
        """Backward-Euler step from the current (old) state to t_new = t + dt.

        Sweeps until the largest scaled update is below the tolerance, and
        below ``CHANGE_FRACTION`` of the step's own change (so that slow
        approaches to a steady state are resolved), but never below
        ``UPDATE_FLOOR`` (round-off).
        Returns (converged, sweeps, residual, update); an iterate outside
        0 < nu < nu_c, T > 0 ends the step unconverged (the caller cuts it).
        On return the variable holds the last iterate; the caller accepts or
        restores it.
        """
        self.q.updateOld()
        update = np.inf
        residual = np.nan
        for sweep in range(1, self.sweep_settings.max_sweeps + 1):
            q0 = self.state
            self.assemble(q0, t_new, dt)
            residual = float(self.equation.sweep(var=self.q, dt=dt, solver=self.solver))
            q1 = self.state
            if not self._admissible_iterate(q1):  # the step is too large: cut it
                return False, sweep, residual, np.inf
            update = float(np.max(np.abs(q1 - q0) / scales[:, None]))
            change = float(np.max(np.abs(q1 - self.q.old.value) / scales[:, None]))
            if update < max(UPDATE_FLOOR, min(self.sweep_settings.tolerance,
                                              CHANGE_FRACTION * change)):
                self._restore_total_mass(q1, dt, t_new)
                return True, sweep, residual, update
        return False, self.sweep_settings.max_sweeps, residual, update


def _pressure_factor_derivative(nu, m: Material):
    """d/d nu of closures.pressure_factor: 1 + 4(1+e) nu g0 + 2(1+e) nu^2 g0'."""
    e = m.restitution
    g0 = closures.radial_distribution(nu, m.nu_c)
    dg0 = closures.radial_distribution_derivative(nu, m.nu_c)
    return 1.0 + 2.0 * (1.0 + e) * (2.0 * nu * g0 + nu**2 * dg0)
