"""A preconditioner for x-periodic 2D systems: the matrix averaged along x, inverted by FFT.

On an x-periodic mesh (``fipy.PeriodicGrid2DLeftRight``, flat cell index j nx + i) a sweep
matrix whose coefficients do not depend on x is block circulant along x: the coupling of
cell (j, i) to cell (j', i + delta) is the same block for every column i.  A real FFT along
x then splits the system into nx/2 + 1 independent column systems, one per wavenumber k,
each block tridiagonal along y; their block LU factorisations cost O(nx ny), and so do
their solves.

For a matrix that does depend on x, the block circulant matrix nearest to it in the
Frobenius norm has, on every wrapped diagonal delta, the mean of the matrix's blocks along
that diagonal (T. Chan 1988, "An optimal circulant preconditioner for Toeplitz systems",
SIAM J. Sci. Stat. Comput. 9, 766, there for scalar entries; block by block it is the same
least-squares problem).  That matrix C, the sweep matrix averaged along x, is what this
module factorises.  Where the state is uniform in x (the base flow of a shear cell, the
x-uniform chute), C is the matrix itself and preconditioned GMRES converges in one
iteration; where it varies by a relative amount epsilon, each iteration reduces the
residual by about epsilon (docs/numerics.md, "2D meshes").

Unknowns are in FiPy's order, field f then cell: unknown f (nx ny) + j nx + i.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse


class XCirculant:
    """Factorisations of the x-average of matrices with ``n_fields`` unknowns per cell on an
    x-periodic mesh of ``nx`` x ``ny`` cells (:meth:`factorise` returns the solve)."""

    def __init__(self, n_fields: int, ny: int, nx: int):
        self.n_fields, self.ny, self.nx = n_fields, ny, nx
        self.wavenumbers = nx // 2 + 1  # those of a real FFT along x

    def diagonal_means(self, matrix) -> tuple[np.ndarray, int, int]:
        """The blocks of ``matrix`` averaged along each wrapped x-diagonal, B[j, a, d, f, g]
        (ny, 2 wy + 1, 2 wx + 1, nf, nf): the mean over i of the coupling of unknown f of
        cell (j, i) to unknown g of cell (j + a - wy, i + d - wx), with the reaches wy, wx
        of the matrix along y and x."""
        nf, ny, nx = self.n_fields, self.ny, self.nx
        entries = scipy.sparse.coo_matrix(matrix)
        cells = nx * ny
        field_row, cell_row = np.divmod(entries.row, cells)
        field_col, cell_col = np.divmod(entries.col, cells)
        j_row, i_row = np.divmod(cell_row, nx)
        j_col, i_col = np.divmod(cell_col, nx)
        dj = j_col - j_row
        di = (i_col - i_row) % nx
        di = np.where(di > nx // 2, di - nx, di)  # the nearest image along the period
        wy = int(np.max(np.abs(dj), initial=0))
        wx = int(np.max(np.abs(di), initial=0))
        na, nd = 2 * wy + 1, 2 * wx + 1
        key = (((j_row * na + dj + wy) * nd + di + wx) * nf + field_row) * nf + field_col
        means = np.bincount(key, weights=entries.data, minlength=ny * na * nd * nf * nf)
        return means.reshape(ny, na, nd, nf, nf) / nx, wy, wx

    def factorise(self, matrix):
        """The solve x = C^-1 b of the x-average C of ``matrix``; RuntimeError where C is
        singular, or where the matrix reaches further than one cell along y.

        Each wavenumber's column system is block tridiagonal along y (blocks of nf x nf:
        cell j's coupling to j - 1, j, j + 1); all of them are factorised at once by block
        elimination along y (the block Thomas algorithm: D'_0 = D_0,
        D'_j = D_j - L_j D'_{j-1}^-1 U_{j-1}, each D'_j inverted with partial pivoting).
        The elimination does not pivot between blocks; a block it cannot invert makes C
        singular here, and an inaccurate one only slows the GMRES it preconditions."""
        means, wy, wx = self.diagonal_means(matrix)
        if wy > 1:
            raise RuntimeError(f"the matrix reaches {wy} cells along y; the x-average is "
                               "factorised for neighbours along y only")
        if wy == 0:  # no coupling along y: the blocks of every cell alone
            means = np.concatenate([np.zeros_like(means), means, np.zeros_like(means)], axis=1)
        offsets = np.arange(-wx, wx + 1)
        phase = np.exp(2j * np.pi * np.outer(np.arange(self.wavenumbers), offsets) / self.nx)
        # the symbol sum_d B_d e^{2 pi i k d / nx} of each block: (ny, 3, nk, nf, nf)
        symbol = np.einsum("kd,jadfg->jakfg", phase, means)
        lower, diagonal, upper = symbol[:, 0], symbol[:, 1], symbol[:, 2]
        inverse = np.empty_like(diagonal)  # (D'_j)^-1
        ahead = np.empty_like(diagonal)  # (D'_j)^-1 U_j
        try:
            for j in range(self.ny):
                pivot = diagonal[j] - lower[j] @ ahead[j - 1] if j else diagonal[0]
                inverse[j] = np.linalg.inv(pivot)
                ahead[j] = inverse[j] @ upper[j]
        except np.linalg.LinAlgError as err:
            raise RuntimeError(f"the x-averaged system is singular ({err})") from err
        if not np.all(np.isfinite(inverse)):
            raise RuntimeError("the x-averaged system is singular (non-finite inverse)")
        nf, ny, nx = self.n_fields, self.ny, self.nx

        def solve(b):
            rows = np.fft.rfft(np.reshape(b, (nf, ny, nx)), axis=2).transpose(1, 2, 0)[..., None]
            x = np.empty_like(rows)  # (ny, nk, nf, 1)
            x[0] = inverse[0] @ rows[0]
            for j in range(1, ny):
                x[j] = inverse[j] @ (rows[j] - lower[j] @ x[j - 1])
            for j in range(ny - 2, -1, -1):
                x[j] -= ahead[j] @ x[j + 1]
            return np.fft.irfft(x[..., 0].transpose(2, 0, 1), n=nx, axis=2).ravel()

        return solve
