"""The terms of the balance laws that a 2D mesh adds to the 1D columns.

On an x-periodic 2D mesh (:mod:`granular_fv.numerics.geometry2d`) every column
is the 1D discretisation along y (:class:`~granular_fv.model.engine.Engine`:
y-fluxes with the y-derivatives, walls, the pressure smoothing with its unknown
G = dp/dy, the local terms with the y part L_y of the velocity gradient).  What
x adds is this residual X (per unit volume, in the rows' units, on the
left-hand side; docs/numerics.md, "2D meshes"):

==============  ====================================================================
row             X
==============  ====================================================================
nu              d(nu v_x + F_x)/dx, F_x the pressure smoothing along x
v_i             m_x dv_i/dx + d sigma_ix/dx + d(Delta sigma_iy)/dy
T               (3/2) m_x dT/dx - d(kappa dT/dx [+ mu dnu/dx])/dx - (W(L) - W(L_y))
A               v_x dA/dx - R_L(A, L_x) [- D_A d2A/dx2]
==============  ====================================================================

with m_x = rho_p (nu v_x + F_x) the mass flux along x, L = L_y + L_x the full
velocity gradient (L_x holds dv_x/dx and dv_y/dx), sigma the stress of Eq. 4
on the x-faces with the full L there, Delta sigma_iy = sigma_iy(L_x) - its
pressure-free part at zero L (the cross-derivative part of the y-flux, Eq. 4 is
linear in D) on the interior y-faces, W = -sigma:D the working, and R_L the
velocity-gradient part of Eq. 10 (linear in L).  On the walls Delta sigma is zero:
their conditions set the traction there.  Every x operator is the compact
one of the 1D layout with periodic neighbours; the pressure smoothing along x is
F_x = -D_x [dp/dx|compact - mean of the central cell gradients], the Rhie & Chow
form of the 1D columns with the cell gradient computed from p.

For states uniform in x, X is zero exactly, so a 2D run of such a state is the
1D run column by column.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from granular_fv.numerics.fields import A_ROWS, NF, NU, TEMP, VX, VY
from granular_fv.numerics.geometry2d import Geometry2D
from granular_fv.physics import closures
from granular_fv.physics.orientation import orientation_rate
from granular_fv.physics.stress import stress, stress_working
from granular_fv.physics.tensors import pack_orientation, unpack_orientation


@dataclass
class Base:
    """What the x terms take from the 1D columns at the iterate q0."""

    q0: np.ndarray  # (NF, ny, nx)
    grad_y: np.ndarray  # L_y at the cells (ny, nx, 3, 3), the columns' reconstruction


def _deformation(grad):
    return 0.5 * (grad + np.swapaxes(grad, -1, -2))


def _a_tensor(q):
    return unpack_orientation(np.moveaxis(q[A_ROWS], 0, -1))


class CrossTerms:
    """The residual X of the x terms and its Jacobian, for one engine's settings."""

    def __init__(self, geometry: Geometry2D, material, phi: float, smoothing: float,
                 upwind_mass: bool, orientation_diffusivity: float = 0.0,
                 density_gradient_flux: bool = False):
        self.geometry = geometry
        self.material = material
        self.phi = phi
        self.smoothing = smoothing
        self.upwind_mass = upwind_mass
        self.orientation_diffusivity = orientation_diffusivity
        self.density_gradient_flux = density_gradient_flux

    # -- the gradients -----------------------------------------------------------------

    def grad_y(self, q, base: Base):
        """L_y at q: the columns' L_y at q0 plus central differences of the change inside
        (the wall cells' one-sided gradients are held: they steer Newton only)."""
        grad = base.grad_y.copy()
        dy = self.geometry.dy
        for row, k in ((VX, 0), (VY, 1)):
            change = q[row] - base.q0[row]
            grad[1:-1, :, k, 1] += (change[2:] - change[:-2]) / (2.0 * dy)
        return grad

    def grad_x(self, q):
        """L_x at the cells: dv_x/dx and dv_y/dx (central)."""
        g = self.geometry
        grad = np.zeros(q.shape[1:] + (3, 3))
        grad[..., 0, 0] = g.x_cell_gradient(q[VX])
        grad[..., 1, 0] = g.x_cell_gradient(q[VY])
        return grad

    # -- the residual ------------------------------------------------------------------

    def mass_flux(self, q):
        """nu v_x + F_x on the x-faces (volume flux [m/s]) and the face nu used."""
        g, m = self.geometry, self.material
        nu, vx, temp = q[NU], q[VX], q[TEMP]
        c = closures.kinetic_coefficients(nu, temp, m, slopes=True)
        p = c["pressure"]
        nu_f, vx_f = g.x_face_average(nu), g.x_face_average(vx)
        sound_f = np.sqrt(np.maximum(g.x_face_average(c["d_pressure"] / m.density), 0.0))
        d_smooth = self.smoothing * g.dx / (m.density * np.maximum(sound_f, 1e-300))
        if self.upwind_mass:
            nu_up = np.where(vx_f > 0.0, nu, np.roll(nu, -1, axis=-1))
            d_smooth = d_smooth * nu_up / nu_f
            nu_f = nu_up
        smooth = -d_smooth * (g.x_face_difference(p)
                              - g.x_face_average(g.x_cell_gradient(p)))
        return nu_f * vx_f + smooth, c

    def residual(self, q, base: Base, source=None) -> np.ndarray:
        """X (NF, ny, nx) at the state q (NF, ny, nx); ``source`` (NF, ny, nx), an
        extra volumetric source, is subtracted (manufactured solutions)."""
        g, m = self.geometry, self.material
        rho = m.density
        out = np.zeros(q.shape)
        flux, cc = self.mass_flux(q)
        out[NU] = g.x_divergence(flux)
        mass_x = rho * flux
        div_mass = g.x_divergence(mass_x)
        for row in (VX, VY):
            out[row] = g.x_divergence(mass_x * g.x_face_average(q[row])) - q[row] * div_mass
        out[TEMP] = 1.5 * (g.x_divergence(mass_x * g.x_face_average(q[TEMP]))
                           - q[TEMP] * div_mass)
        vx_f = g.x_face_average(q[VX])
        for row in range(A_ROWS.start, A_ROWS.stop):
            out[row] = (g.x_divergence(vx_f * g.x_face_average(q[row]))
                        - q[row] * g.x_divergence(vx_f))
            if self.orientation_diffusivity > 0.0:
                out[row] -= self.orientation_diffusivity * g.x_divergence(
                    g.x_face_difference(q[row]))
        grad_y, grad_x = self.grad_y(q, base), self.grad_x(q)
        self._x_face_fluxes(q, grad_y, cc["pressure"], out)
        self._y_face_cross_fluxes(q, out)
        # local terms with the full L: the working's change and Eq. 10's L_x part
        a = _a_tensor(q)
        full, along_y = grad_y + grad_x, grad_y
        p, eta, lam = cc["pressure"], cc["shear_viscosity"], cc["bulk_viscosity"]
        working = [stress_working(stress(_deformation(L), a, p, eta, lam, m.alpha),
                                  _deformation(L)) for L in (full, along_y)]
        out[TEMP] -= working[0] - working[1]
        rate = orientation_rate(a, grad_x, q[TEMP], m.diameter, self.phi, 0.0)
        out[A_ROWS] -= np.moveaxis(pack_orientation(rate), -1, 0)
        if source is not None:
            out -= source
        return out

    def _x_face_fluxes(self, q, grad_y, pressure, out) -> None:
        """The stress and heat fluxes through the x-faces, full L there (``pressure`` p at
        the cells)."""
        g, m = self.geometry, self.material
        state_f = g.x_face_average(q)
        c = closures.kinetic_coefficients(state_f[NU], state_f[TEMP], m)
        p_over_t = pressure / q[TEMP]
        p_f = g.x_face_average(p_over_t) * state_f[TEMP]  # (rho pf)_f T_f, as along y
        grad = np.zeros(state_f.shape[1:] + (3, 3))
        grad[..., 0, 0] = g.x_face_difference(q[VX])
        grad[..., 1, 0] = g.x_face_difference(q[VY])
        grad[..., 0, 1] = g.x_face_average(grad_y[..., 0, 1])
        grad[..., 1, 1] = g.x_face_average(grad_y[..., 1, 1])
        sigma = stress(_deformation(grad), _a_tensor(state_f), p_f, c["shear_viscosity"],
                       c["bulk_viscosity"], m.alpha)
        out[VX] += g.x_divergence(sigma[..., 0, 0])
        out[VY] += g.x_divergence(sigma[..., 1, 0])
        heat = c["conductivity"] * g.x_face_difference(q[TEMP])
        if self.density_gradient_flux:
            heat = heat + closures.density_gradient_heat_coefficient(
                state_f[NU], state_f[TEMP], m) * g.x_face_difference(q[NU])
        out[TEMP] -= g.x_divergence(heat)

    def y_face_cross_stress(self, q) -> np.ndarray:
        """Delta sigma_xy and Delta sigma_yy (2, ny + 1, nx): the dv/dx part of the
        y-flux on the y-faces (zero on the walls)."""
        g, m = self.geometry, self.material
        state_f = 0.5 * (q[:, 1:] + q[:, :-1])  # interior y-faces (NF, ny - 1, nx)
        c = closures.kinetic_coefficients(state_f[NU], state_f[TEMP], m)
        grad = np.zeros(state_f.shape[1:] + (3, 3))
        grad[..., 0, 0] = g.x_cell_gradient(state_f[VX])
        grad[..., 1, 0] = g.x_cell_gradient(state_f[VY])
        sigma = stress(_deformation(grad), _a_tensor(state_f), 0.0, c["shear_viscosity"],
                       c["bulk_viscosity"], m.alpha)
        flux = np.zeros((2, g.ny + 1, g.nx))
        flux[0, 1:-1], flux[1, 1:-1] = sigma[..., 0, 1], sigma[..., 1, 1]
        return flux

    def _y_face_cross_fluxes(self, q, out) -> None:
        flux = self.y_face_cross_stress(q)
        out[VX] += self.geometry.y_divergence(flux[0])
        out[VY] += self.geometry.y_divergence(flux[1])

    # -- the Jacobian --------------------------------------------------------------------

    def jacobian(self, q0, base: Base, x0, steps, colourings):
        """dX/dq by coloured one-sided differences: (rows, cols, values) of the entries,
        rows and columns as (field, flat cell) pairs packed as field * n + cell.

        ``steps`` (NF,) the difference step per field; ``colourings`` per field the
        colour groups of :func:`~granular_fv.numerics.geometry2d.periodic_colouring`
        (None: X does not depend on that field).
        """
        n = self.geometry.n
        rows, cols, vals = [], [], []
        cells = np.arange(n)
        for col, groups in enumerate(colourings):
            if groups is None:
                continue
            for mask, owner in groups:
                q = q0.copy()
                q[col][mask] += steps[col]
                dx = ((self.residual(q, base) - x0) / steps[col]).reshape(NF, n)
                owner = owner.ravel()
                hit = owner >= 0
                for row in range(NF):
                    v = dx[row, hit]
                    keep = v != 0.0
                    rows.append(row * n + cells[hit][keep])
                    cols.append(col * n + owner[hit][keep])
                    vals.append(v[keep])
        return np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
