"""The tangential-derivative part of the viscous flux through the faces of a 2D mesh.

Through a face normal to y the stress of Eq. 4 depends on the whole velocity gradient at
the face: the compact difference across it (the momentum law,
:mod:`~granular_fv.model.momentum`) and the derivatives along the face, dv_k/dx.  Eq. 4
is linear in D, so the second part is a flux of its own,

    Delta sigma_iy = -K^t_ik (dv_k/dx)_f,   K^t_ik = -d sigma_iy / d(dv_k/dx)

(:class:`~granular_fv.model.viscous.ViscousFlux` with the gradient along x), with
(dv_k/dx)_f the mean of the two cells' central gradients.  On a wall face it is zero: the
wall's condition sets the traction there.  Written in a face set's own frame (its normal
is y, the tangent x), it serves the y-faces and, through the reflection x <-> y
(:mod:`~granular_fv.model.context`), the x-faces, whose tangential derivative is the cells'
dv/dy of the y reconstruction (walls' one-sided gradients included).

Newton: in nu, T and A through K^t at the face state (face means: central convection
terms of the face set), and in v through the tangential derivative, which reaches the
cells beside the face's two cells: a sparse operator of its own (:meth:`CrossStress.add`
returns it), added to the sweep matrix.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from granular_fv.model.viscous import ViscousFlux
from granular_fv.numerics.fields import A_ROWS, VELOCITY_ROWS, VX, VY
from granular_fv.numerics.sparse_sum import layout_name

#: The two momentum rows as one slice.
VELOCITIES = slice(VX, VY + 1)
#: The tangent of a face set in its own frame (its normal is y).
TANGENT_AXIS = 0


def averaging_matrix(geometry) -> scipy.sparse.csr_matrix:
    """Face means (faces x cells) on the interior faces, zero rows on the walls."""
    g = geometry
    faces = g.interior_faces
    return scipy.sparse.csr_matrix(
        (np.full(2 * len(faces), 0.5), (np.concatenate([faces, faces]),
                                        np.concatenate([g.lower[faces], g.upper[faces]]))),
        shape=(g.n_faces, g.n))


def divergence_matrix(geometry) -> scipy.sparse.csr_matrix:
    """The cell divergence (cells x faces) of face fluxes along the face set's axis."""
    g = geometry
    cells = np.arange(g.n)
    return scipy.sparse.csr_matrix(
        (np.concatenate([1.0 / g.width, -1.0 / g.width]),
         (np.concatenate([cells, cells]), np.concatenate([g.above, g.below]))),
        shape=(g.n, g.n_faces))


class CellGradient:
    """d(dq_row/dx_axis at the cells)/d(q_row at the cells) of a face set (cells x cells):
    Gauss gradients of face means, and on the walls the one-sided gradients of
    :meth:`~granular_fv.model.reconstruction.Reconstruction.velocity_gradient` (their wall
    values' own dependence on the state is not in it).  The interior part is built once;
    the matrix is kept while the walls' weights stay the same."""

    def __init__(self, geometry):
        g = self.geometry = geometry
        inner = (divergence_matrix(g) @ averaging_matrix(g)).tocoo()
        walls = np.concatenate(g.wall_cells) if g.columns else np.zeros(0, int)
        keep = ~np.isin(inner.row, walls)
        self._inner = (inner.row[keep], inner.col[keep], inner.data[keep])
        self._matrices = {}

    def matrix(self, reconstruction, row, slip=None) -> scipy.sparse.csr_matrix:
        """The operator for field ``row`` (``slip``: the iterate's wall-slip slopes)."""
        g = self.geometry
        rows, cols, vals = ([part] for part in self._inner)
        if reconstruction.boundaries and g.n > g.columns:
            for side, (cell, neighbour) in enumerate(zip(g.wall_cells, g.wall_neighbours,
                                                         strict=True)):
                own, other = reconstruction.wall_gradient_weights(row, side, slip)
                rows += [cell, cell]
                cols += [cell, neighbour]
                vals += [np.broadcast_to(own, cell.shape), np.broadcast_to(other, cell.shape)]
        walls = np.concatenate(vals[1:]) if len(vals) > 1 else np.zeros(0)
        key = (row, walls.tobytes())
        if key not in self._matrices:
            if len(self._matrices) > 8:
                self._matrices.clear()
            self._matrices[key] = scipy.sparse.csr_matrix(
                (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                shape=(g.n, g.n))
        return self._matrices[key]


class Product:
    """The sparse product ``divergence . diag(c) . B`` (cells x cells) for face weights c
    that change every sweep, with its pattern worked out once: each entry of the product is a
    sum over faces f of divergence[r, f] B[f, c] c_f."""

    def __init__(self, divergence, b):
        d, b = divergence.tocoo(), scipy.sparse.csr_matrix(b)
        counts = np.diff(b.indptr)[d.col]  # the entries of B's row f for each (r, f) of d
        first = np.repeat(b.indptr[d.col], counts)
        offset = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
        at = first + offset
        self.faces = np.repeat(d.col, counts)
        self.weights = np.repeat(d.data, counts) * b.data[at]
        keys = np.repeat(d.row, counts).astype(np.int64) * b.shape[1] + b.indices[at]
        unique, self.slot = np.unique(keys, return_inverse=True)
        self.rows, self.cols = np.divmod(unique, b.shape[1])
        self.b = b
        self.name = layout_name()  # the layout of its entries, for SparseSum

    def values(self, c):
        """The product's entries (at ``rows``, ``cols``) for face weights c."""
        return np.bincount(self.slot, weights=self.weights * c[self.faces],
                           minlength=len(self.rows))


class CrossStress:
    """Delta sigma through the faces of one face set, in its frame (module docstring)."""

    def __init__(self, material, geometry):
        self.viscous = ViscousFlux(material, gradient_axis=TANGENT_AXIS)
        self.geometry = geometry
        self.average = averaging_matrix(geometry)
        self.divergence = divergence_matrix(geometry)
        self._products = {}  # Product per tangential operator, by its entries

    def _product(self, operator) -> Product:
        """The Product of this face set for the cells' tangential operator (cached: an
        operator changes only where a wall's slip follows the state)."""
        operator = scipy.sparse.csr_matrix(operator)
        key = (operator.indices.tobytes(), operator.data.tobytes())
        if key not in self._products:
            if len(self._products) > 8:
                self._products.clear()
            self._products[key] = Product(self.divergence, self.average @ operator)
        return self._products[key]

    def flux(self, it, tangential):
        """K^t (2, 2, faces), the tangential derivatives at the faces (2, faces) and
        Delta sigma_iy (2, faces; zero on the walls) at the iterate ``it``, from the
        cells' d v_k/dx_t ``tangential`` (2, cells)."""
        fc = it.face_closures
        k_t = self.viscous.combine(fc["shear_viscosity"], fc["bulk_viscosity"],
                                   it.face[A_ROWS])
        t_f = np.array([self.average @ t for t in tangential])  # walls: 0
        return k_t, t_f, -np.einsum("ikf,kf->if", k_t, t_f) * self.geometry.interior

    def add(self, system, it, tangential, tangential_operators, fields):
        """Add Delta sigma to the momentum rows of ``system`` (the face set's, iterate
        ``it``); returns the Newton operator in v per unit volume as blocks (row unknown,
        column unknown, rows, columns, values) of cells, with the deferred correction on
        the right-hand side.

        ``tangential`` (2, cells): the cells' d v_k/dx_t (k the frame's v_x, v_y);
        ``tangential_operators``: for each k, its derivative in v_k at the cells
        (cells x cells); ``fields[k]`` the unknown of the frame's field k.
        """
        g, q0 = self.geometry, it.q0
        inner, fc = g.interior, it.face_closures
        k_t, t_f, flux = self.flux(it, tangential)
        # Newton in nu, T and A through K^t (face means), value kept
        cols, dk = self.viscous.derivatives(it.face, k_t, fc)
        dflux = -np.einsum("cikf,kf->icf", dk, t_f) * inner
        for j, col in enumerate(cols):
            system.flux_coupling(VELOCITIES, col, dflux[:, j], q0)
        # Newton in v: the operator; its value at q0 stays that of the flux
        blocks, applied = [], np.zeros((2, g.n))
        products = [self._product(op) for op in tangential_operators]
        for i in range(2):
            for k, col in enumerate(VELOCITY_ROWS):
                product = products[k]
                values = product.values(-k_t[i, k] * inner)
                applied[i] += np.bincount(product.rows, weights=values * q0[col][product.cols],
                                          minlength=g.n)
                blocks.append((fields[VELOCITY_ROWS[i]], fields[col], product, values))
        system.source[VELOCITIES] += applied - g.divergence(flux)
        return blocks


def sparse_parts(blocks, n: int, scale: float) -> list:
    """The blocks of :meth:`CrossStress.add` (of n cells each), times ``scale``, as parts
    (key, rows, columns, values) of a :class:`~granular_fv.numerics.sparse_sum.SparseSum`
    over the unknowns (unknown u, cell P: row u n + P)."""
    return [((row, col, product.name), row * n + product.rows, col * n + product.cols,
             [values * scale]) for row, col, product, values in blocks]
