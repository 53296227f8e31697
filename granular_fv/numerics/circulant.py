"""A preconditioner for x-periodic 2D systems: the matrix averaged along x, inverted by FFT.

On an x-periodic mesh (``fipy.PeriodicGrid2DLeftRight``, flat cell index j nx + i) a sweep
matrix whose coefficients do not depend on x is block circulant along x: the coupling of
cell (j, i) to cell (j', i + delta) is the same block for every column i.  A real FFT along
x then splits the system into nx/2 + 1 independent column systems, one per wavenumber k,
each banded along y; their LU factorisations cost O(nx ny) and so do their solves.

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
import scipy.linalg.lapack as lapack
import scipy.sparse


class XCirculant:
    """Factorisations of the x-average of matrices with ``n_fields`` unknowns per cell on an
    x-periodic mesh of ``nx`` x ``ny`` cells (:meth:`factorise` returns the solve)."""

    def __init__(self, n_fields: int, ny: int, nx: int):
        self.n_fields, self.ny, self.nx = n_fields, ny, nx
        self.wavenumbers = nx // 2 + 1  # those of a real FFT along x
        self._bands = {}  # the band layout for each reach along y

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

    def _band(self, wy: int):
        """(kl, where the blocks' entries go in LAPACK's band storage, which blocks exist)
        for the column systems, unknowns ordered cell-major along y: j nf + f."""
        if wy not in self._bands:
            nf, ny = self.n_fields, self.ny
            kl = wy * nf + nf - 1
            j, a, f, g = np.meshgrid(np.arange(ny), np.arange(2 * wy + 1), np.arange(nf),
                                     np.arange(nf), indexing="ij")
            neighbour = j + a - wy
            inside = ((neighbour >= 0) & (neighbour < ny)).ravel()
            row, col = (j * nf + f).ravel()[inside], (neighbour * nf + g).ravel()[inside]
            self._bands[wy] = (kl, (2 * kl + row - col) * (ny * nf) + col, inside)
        return self._bands[wy]

    def factorise(self, matrix):
        """The solve x = C^-1 b of the x-average C of ``matrix``; RuntimeError where one of
        its column systems is singular."""
        means, wy, wx = self.diagonal_means(matrix)
        kl, position, inside = self._band(wy)
        n = self.ny * self.n_fields
        offsets = np.arange(-wx, wx + 1)
        factors = []
        for k in range(self.wavenumbers):
            phase = np.exp(2j * np.pi * k * offsets / self.nx)
            symbol = np.einsum("d,jadfg->jafg", phase, means)  # sum_d B_d e^{2 pi i k d/nx}
            band = np.zeros((3 * kl + 1, n), complex)  # kl rows above for LAPACK's fill-in
            band.ravel()[position] = symbol.ravel()[inside]
            lu, pivots, info = lapack.zgbtrf(band, kl, kl, overwrite_ab=True)
            if info != 0:
                raise RuntimeError(f"the x-averaged system is singular at wavenumber {k}")
            factors.append((lu, pivots))
        nf, ny, nx, nk = self.n_fields, self.ny, self.nx, self.wavenumbers

        def solve(b):
            transformed = np.fft.rfft(np.reshape(b, (nf, ny, nx)), axis=2)
            columns = np.ascontiguousarray(transformed.transpose(2, 1, 0)).reshape(nk, n)
            for k, (lu, pivots) in enumerate(factors):
                columns[k], _ = lapack.zgbtrs(lu, kl, kl, columns[k], pivots, overwrite_b=True)
            transformed = columns.reshape(nk, ny, nf).transpose(2, 1, 0)
            return np.fft.irfft(transformed, n=nx, axis=2).ravel()

        return solve
