"""A FiPy linear solver for the coupled 1D system: banded LU of the cell-major matrix.

FiPy orders the unknowns of a vector ``CellVariable`` of N fields on n cells field by
field (index f n + c).  In that order the coupled matrix of a 1D mesh has its blocks
n apart, and a general sparse LU (SuperLU, ``fipy.LinearLUSolver``) must find an
ordering for it at every sweep.  Taken cell by cell (index c N + f) the same matrix is
a band: every coupling joins a cell to itself or to a near neighbour, so it lies within
kl rows below and ku above the diagonal, with kl, ku of a few N.  LAPACK's banded LU
with partial pivoting (``dgbtrf``/``dgbtrs``) then costs O(n N (kl + ku)) with no
ordering step (docs/numerics.md, "Linear solver").

:class:`BandedLUSolver` is ``fipy.LinearLUSolver`` with that factorisation: the same
scaling by the largest diagonal entry, the same iterative refinement of the solution
from the variable's value (x <- x - LU^-1 (L x - b) until ||L x - b||_2 <= tolerance
times the criterion's scale, at most ``iterations`` passes), the same convergence
report.  Matrices whose band is not narrow against their size (periodic meshes, 2D)
go to SuperLU unchanged.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import lapack

from granular_fv.numerics.fipy_setup import fipy

#: Largest (kl + ku) / size for which the banded factorisation is used: beyond it the
#: band holds most of the matrix (a periodic coupling joins the first and last cells)
#: and a general sparse LU is cheaper.
BAND_FRACTION = 0.25


class BandedLU:
    """LAPACK banded LU (partial pivoting) of a sparse matrix taken in the order
    ``order`` (``order[k]`` is the row and column of the original matrix at position k),
    or None from :meth:`of` when its band is wider than ``BAND_FRACTION`` of its size."""

    def __init__(self, factors, pivots, kl: int, ku: int, order: np.ndarray,
                 position: np.ndarray):
        self.factors, self.pivots, self.kl, self.ku = factors, pivots, kl, ku
        self.order = order  # order[k]: the unknown at band position k
        self.position = position  # position[i]: the band position of unknown i

    @classmethod
    def of(cls, matrix, order: np.ndarray, workspace: np.ndarray | None = None
           ) -> BandedLU | None:
        """The factorisation; ``workspace``, a float array of at least the band's size,
        receives the factors (a held buffer spares a fresh allocation per sweep)."""
        coo = matrix.tocoo()  # FiPy's CSR/CSC matrices are canonical: no repeated entries
        if not matrix.has_canonical_format:
            coo.sum_duplicates()
        size = matrix.shape[0]
        position = np.empty(size, dtype=np.intp)
        position[order] = np.arange(size)
        rows, cols = position[coo.row], position[coo.col]
        offset = rows - cols
        kl, ku = int(max(offset.max(), 0)), int(max(-offset.min(), 0))
        if kl + ku > BAND_FRACTION * size:
            return None
        shape = (2 * kl + ku + 1, size)  # kl extra rows for the pivoting's fill
        if workspace is None or workspace.size < shape[0] * size:
            band = np.zeros(shape, order="F")
        else:
            band = workspace[:shape[0] * size].reshape(shape, order="F")
            band.fill(0.0)
        band[kl + ku + offset, cols] = coo.data
        factors, pivots, info = lapack.dgbtrf(band, kl, ku, overwrite_ab=True)
        if info != 0:  # an exactly zero pivot; SuperLU's error for it, which the sweeps catch
            raise RuntimeError(f"Factor is exactly singular (banded LU: zero pivot at band "
                               f"position {info - 1})")
        return cls(factors, pivots, kl, ku, order, position)

    def solve(self, rhs: np.ndarray) -> np.ndarray:
        x, info = lapack.dgbtrs(self.factors, self.kl, self.ku, rhs[self.order], self.pivots)
        if info != 0:
            raise ValueError(f"dgbtrs: argument {-info} is illegal")
        return x[self.position]


def cell_major_order(n_fields: int, n_cells: int) -> np.ndarray:
    """``order[c N + f] = f n + c``: FiPy's field-major index of field f in cell c."""
    return np.arange(n_fields * n_cells).reshape(n_fields, n_cells).T.ravel()


class BandedLUSolver(fipy.LinearLUSolver):
    """``fipy.LinearLUSolver`` with the banded LU of the cell-major matrix (module
    docstring); ``tolerance``, ``criterion`` and ``iterations`` as FiPy's."""

    _workspace = np.empty(0)  # the band's buffer, held from one solve to the next

    def _solve_(self, L, x, b):
        var = self.var
        n_fields = var.shape[0] if var.rank == 1 else 1
        order = cell_major_order(n_fields, L.shape[0] // n_fields)
        scale = 1.0 / np.max(np.abs(L.diagonal()))
        L, b = L * scale, b * scale
        factor = BandedLU.of(L, order, self._workspace)
        if factor is None:
            return super()._solve_(L, x, b)
        self._workspace = factor.factors.ravel(order="K")
        tolerance_scale, _ = self._adaptTolerance(L, x, b)
        passes = 0
        while True:
            passes += 1
            residual_vector, residual = self._residualVectorAndNorm(L, x, b)
            if residual <= self.tolerance * tolerance_scale or passes > min(self.iterations,
                                                                            10):
                break
            x[:] = x - factor.solve(residual_vector)
        self._setConvergence(suite="scipy", code=0, iterations=passes, residual=residual)
        self.convergence.warn()
        return x
