"""FiPy building blocks for one coupled system of N fields in a vector CellVariable.

:class:`BlockFiniteVolumeTerm` is the whole system as one term, assembled block
by block (the engine's default).  The other terms express the same system with
FiPy's generic terms, the reference it is tested against; two FiPy 4.0.3
behaviours are corrected in them (see docs/numerics.md):

* ``ImplicitSourceTerm`` with an (N, N) coefficient puts into the matrix only
  the entries whose sign strengthens the diagonal and lags the others.  The
  engine needs every entry implicit (Newton linearisation of Eq. 10, wall
  closures), so :class:`FullyImplicitSourceTerm` always assembles all of them.
* For a vector variable the right-hand-side part of value constraints in
  convection terms is summed over the equation index instead of the variable
  index.  The engine never relies on it (convection coefficients vanish on
  exterior faces), and :class:`CoupledCentralConvectionTerm` corrects it so a
  future use cannot go wrong silently.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse

from granular_fv.numerics.fipy_setup import fipy  # before FiPy's own modules

# isort: split
from fipy.matrices.scipyMatrix import _ScipyMeshMatrix
from fipy.terms.nonDiffusionTerm import _NonDiffusionTerm

from granular_fv.numerics.banded_solver import BandedLUSolver
from granular_fv.numerics.sparse_sum import layout_name


class FullyImplicitSourceTerm(fipy.ImplicitSourceTerm):
    """``+coeff . var`` on the right-hand side with every (i, j) entry implicit."""

    def _getWeight(self, var, transientGeomCoeff=None, diffusionGeomCoeff=None):
        zero = np.zeros(var.shape, "d")
        return {"diagonal": 1.0, "old value": zero, "b vector": zero, "new value": zero}


class CoupledCentralConvectionTerm(fipy.CentralDifferenceConvectionTerm):
    """Central convection ``div(c_ij var_j)`` with the constraint RHS summed over j.

    FiPy 4.0.3 supports a coupled (vector-variable) convection coefficient in
    1D only: for dim > 1 it broadcasts the face projections against the wrong
    axes.  :class:`BlockFiniteVolumeTerm` has no such limit.
    """

    def _buildMatrix(self, var, SparseMatrix, boundaryConditions=(), dt=None,
                     transientGeomCoeff=None, diffusionGeomCoeff=None):
        var, matrix, b = super()._buildMatrix(
            var, SparseMatrix, boundaryConditions=boundaryConditions, dt=dt,
            transientGeomCoeff=transientGeomCoeff, diffusionGeomCoeff=diffusionGeomCoeff)
        if var.rank == 1:
            n = var.shape[0]
            cb = np.reshape(self.constraintB.value, (n, n, var.mesh.numberOfCells))
            b += (cb.sum(1) - cb.sum(0)).ravel()
        return var, matrix, b


def linear_solver(tolerance: float = 1e-12, iterations: int = 3):
    """The linear solver of every sweep: FiPy's LU solver with iterative refinement, on
    the banded LU of the cell-major matrix (:class:`~granular_fv.numerics.banded_solver.
    BandedLUSolver`; SuperLU where the band is wide).

    FiPy 4 changed defaults (tolerance 1e-5 on the RHS criterion, which can
    skip the solve when the initial guess is good), so tolerance, criterion
    and iterations are set explicitly.
    """
    return BandedLUSolver(tolerance=tolerance, criterion="RHS", iterations=iterations)


class BlockFiniteVolumeTerm(_NonDiffusionTerm):
    """The whole coupled system as one FiPy term, assembled block by block.

    For a vector ``CellVariable`` q of ``n_fields`` components it builds the
    same linear system as

        TransientTerm(m) + CoupledCentralConvectionTerm(c)
            == DiffusionTerm(K) + FullyImplicitSourceTerm(R) + s

    (one (N, N) block per cell and per interior face) directly from the
    coefficient arrays, in vectorised NumPy, instead of term by term through
    FiPy's generic operator variables.  It works on any orthogonal FiPy mesh:
    the geometry comes from the mesh's face-cell connectivity, face areas,
    normals and cell distances; x-periodic meshes (``PeriodicGrid2DLeftRight``)
    work as they are.  Value constraints (Dirichlet data) are given once, as a
    mask and values on the wall faces, and enter the diffusion part as FiPy's
    constraints do (on a periodic mesh the boundary faces across the periodic
    direction stay flagged exterior in FiPy but take no data); convection
    coefficients must vanish on exterior faces (no advective flux through a wall).  ``faces``
    restricts the term to the faces that carry coefficients (the others carry none).
    ``fields`` places the term's fields among the ``n_total`` fields of a larger system
    (field k is unknown ``fields[k]``; default: the term's own, in order), so that terms
    on different face sets add into one matrix.

    The matrix equals FiPy's own build to round-off
    (``tests/test_block_term.py``).
    """

    def __init__(self, mesh, n_fields: int, dirichlet_mask=None, dirichlet_value=None,
                 faces=None, fields=None, n_total: int | None = None):
        if fipy.solvers.solver_suite != "scipy":
            raise RuntimeError("BlockFiniteVolumeTerm builds SciPy matrices: set "
                               f"FIPY_SOLVERS=scipy (now {fipy.solvers.solver_suite!r})")
        super().__init__(coeff=1.0)
        self.mesh = mesh
        self.n_fields = nfld = n_fields
        cells = mesh.numberOfCells
        # the faces that carry coefficients (all, or a subset such as a 2D mesh's y-faces)
        self.faces = (np.arange(len(np.asarray(mesh.interiorFaces))) if faces is None
                      else np.asarray(faces))
        ids = np.ma.getdata(mesh.faceCellIDs)[:, self.faces]
        interior = np.asarray(mesh.interiorFaces, bool)[self.faces]
        self._interior = interior
        self._exterior_cells = ids[0, ~interior]
        self._area = np.asarray(mesh._faceAreas, float)[self.faces]
        self._normals = np.asarray(mesh.faceNormals, float)[:, self.faces]
        self._distance = np.asarray(mesh._cellDistances, float)[self.faces]
        self._volume = np.asarray(mesh.cellVolumes, float)
        p, q = ids[0, interior], ids[1, interior]
        nf = int(interior.sum())
        # incidence of the interior faces on their two cells, plain and signed by the
        # face normal (out of the first cell), for the diagonal blocks
        rows = np.concatenate([p, q])
        cols = np.concatenate([np.arange(nf), np.arange(nf)])
        self._incidence = scipy.sparse.csr_matrix((np.ones(2 * nf), (rows, cols)),
                                                  shape=(cells, nf))
        self._signed_incidence = scipy.sparse.csr_matrix(
            (np.concatenate([np.ones(nf), -np.ones(nf)]), (rows, cols)), shape=(cells, nf))
        # COO pattern of every block, by group (cell blocks, then the (P, Q) and (Q, P)
        # blocks of the interior faces): rows i*cells + P, columns j*cells + Q
        self.fields = np.arange(nfld) if fields is None else np.asarray(fields)
        self.n_total = nfld if n_total is None else int(n_total)
        i_idx, j_idx = np.meshgrid(self.fields, self.fields, indexing="ij")
        i_idx, j_idx = i_idx.reshape(-1, 1), j_idx.reshape(-1, 1)
        self._group_rows = (i_idx * cells + np.arange(cells), i_idx * cells + p,
                            i_idx * cells + q)
        self._group_cols = (j_idx * cells + np.arange(cells), j_idx * cells + q,
                            j_idx * cells + p)
        self._size = self.n_total * cells
        self._patterns = {}  # compressed-column layouts, by the set of non-zero blocks
        self._layouts = {}  # COO layouts (name, rows, columns), by the same
        faces = len(self._area)
        self._dirichlet_mask = (np.zeros((nfld, faces), bool) if dirichlet_mask is None
                                else np.asarray(dirichlet_mask, bool))
        self._dirichlet_value = (np.zeros((nfld, faces)) if dirichlet_value is None
                                 else np.asarray(dirichlet_value, float))
        if np.any(self._dirichlet_mask[:, interior]):
            raise ValueError("value constraints are allowed on exterior faces only")
        self.set_coefficients(np.ones((nfld, cells)), np.zeros((nfld, nfld, faces)),
                              np.zeros((self._normals.shape[0], nfld, nfld, faces)),
                              np.zeros((nfld, nfld, cells)), np.zeros((nfld, cells)))

    def set_coefficients(self, transient, diffusion, convection, source_matrix, source):
        """Coefficient arrays: m (N, cells), K (N, N, faces), c (dim, N, N, faces),
        R (N, N, cells) and s (N, cells); the faces are the term's (``faces``: all the
        mesh's by default), as are those of the Dirichlet mask and values."""
        self.transient = transient
        self.diffusion = diffusion
        self.convection = convection
        self.source_matrix = source_matrix
        self.source = source

    def linear_system(self, old, dt):
        """(matrix, rhs) for the old values (N, cells), in FiPy's sign convention.

        The matrix is compressed-column (what SuperLU factorises) without
        stored zeros; unknown k*cells + P is field k in cell P, as in FiPy.
        ``dt = None`` drops the transient term (a steady sweep).
        """
        values, active, rhs = self._blocks(old, dt)
        order, rows, bounds = self._pattern(active)
        data = np.concatenate(values)[order]
        kept = np.flatnonzero(data)  # zeros are not stored, as in FiPy's own build
        matrix = scipy.sparse.csc_matrix((data[kept], rows[kept], np.searchsorted(kept, bounds)),
                                         shape=(self._size, self._size))
        return matrix, rhs

    def entries(self, old, dt):
        """The system of :meth:`linear_system` as (key, rows, columns, values, rhs): the
        matrix's entries in COO form, zeros included, in a layout that depends only on the
        set of non-zero blocks (``values`` a list of arrays, one per group, to be joined
        in order); ``key`` names that layout
        (:class:`~granular_fv.numerics.sparse_sum.SparseSum`)."""
        values, active, rhs = self._blocks(old, dt)
        _, (name, rows, cols) = self._coo(active)
        return name, rows, cols, values, rhs

    def _blocks(self, old, dt):
        """The non-zero blocks of the system: (their values by group, which of the N N
        blocks of each group they are, rhs).  The groups are the cell blocks (N N, cells)
        and the faces' (P, Q) and (Q, P) blocks (N N, interior faces); only the blocks of
        field pairs that carry a face coefficient are worked out on the faces."""
        nfld, interior = self.n_fields, self._interior
        nn, vol = nfld * nfld, self._volume
        convection = self.convection.reshape(len(self._normals), nn, -1)
        diffusion = self.diffusion.reshape(nn, -1)
        pairs = np.flatnonzero(np.any(convection, axis=(0, 2)) | np.any(diffusion, axis=1))
        # face flux coefficients: convection (central weights 1/2) and diffusion
        conv = np.einsum("dkf,df->kf", convection[:, pairs], self._normals) * self._area
        if np.any(conv[:, ~interior]):
            raise ValueError("convection coefficients must vanish on exterior faces")
        diff = diffusion[pairs] * (self._area / self._distance)
        ci, di = 0.5 * conv[:, interior], diff[:, interior]
        # cell blocks: m V/dt - V R, plus each face's share for its two cells
        inertia = self.transient * (vol * (0.0 if dt is None else 1.0 / dt))
        diag = (-self.source_matrix * vol).reshape(nn, -1)
        diag[np.arange(nfld) * (nfld + 1)] += inertia
        diag[pairs] += self._face_to_cells(ci, di)
        rhs = inertia * old + self.source * vol
        # value constraints: flux K (q_b - q_P) / d through the exterior faces
        ext = ~interior
        column = pairs % nfld  # the pair (i, j) is block i nfld + j
        dext = diff[:, ext] * self._dirichlet_mask[column][:, ext]
        cells = self._exterior_cells
        np.add.at(diag, (pairs[:, None], cells[None, :]), dext)
        inflow = np.zeros((nfld, len(cells)))
        np.add.at(inflow, pairs // nfld, dext * self._dirichlet_value[column][:, ext])
        np.add.at(rhs, (slice(None), cells), inflow)
        values, active = [], []
        for group, rows in ((diag, np.arange(nn)), (ci - di, pairs), (-ci - di, pairs)):
            nonzero = np.any(group, axis=1)
            mask = np.zeros(nn, bool)
            mask[rows[nonzero]] = True
            values.append(group[nonzero].ravel())
            active.append(mask)
        if self.n_total != nfld or np.any(self.fields != np.arange(nfld)):
            placed = np.zeros((self.n_total, rhs.shape[1]))
            placed[self.fields] = rhs
            rhs = placed
        return values, tuple(active), rhs.ravel()

    def _coo(self, active):
        """The COO layout of the blocks flagged in ``active`` (one mask per group): (the
        key of that set, (its name, the rows and the columns of its entries in group
        order)), cached: the set of coupled field pairs rarely changes between sweeps."""
        key = b"".join(a.tobytes() for a in active)
        if key not in self._layouts:
            groups = list(zip(self._group_rows, self._group_cols, active, strict=True))
            self._layouts[key] = (layout_name(),
                                  np.concatenate([r[a].ravel() for r, _, a in groups]),
                                  np.concatenate([c[a].ravel() for _, c, a in groups]))
        return key, self._layouts[key]

    def _pattern(self, active):
        """Compressed-column layout of the blocks flagged in ``active`` (:meth:`_coo`).

        Returns the permutation of their entries into column order, the row index
        of each and the bounds of each column (cached with the COO layout).
        """
        key, (_, row, col) = self._coo(active)
        if key not in self._patterns:
            order = np.lexsort((row, col))
            self._patterns[key] = (order, row[order],
                                   np.searchsorted(col[order], np.arange(self._size + 1)))
        return self._patterns[key]

    def _face_to_cells(self, ci, di):
        """Diagonal-block shares (blocks, cells) of the interior faces' blocks (blocks,
        faces): +c/2 + D for the owner, -c/2 + D for the neighbour."""
        share = self._signed_incidence @ ci.T + self._incidence @ di.T
        return share.T

    def _buildMatrix(self, var, SparseMatrix, boundaryConditions=(), dt=None,
                     transientGeomCoeff=None, diffusionGeomCoeff=None):
        """FiPy's hook: the system for ``var`` (FiPy's matrix class is not needed)."""
        matrix, rhs = self.linear_system(np.asarray(var.old.value), dt)
        return var, _ScipyMeshMatrix(mesh=self.mesh, numberOfVariables=self.n_fields,
                                     numberOfEquations=self.n_fields, matrix=matrix), rhs

    def _checkCoeff(self, var):
        pass

    def __repr__(self):
        return f"BlockFiniteVolumeTerm(n_fields={self.n_fields})"
