"""The linear solver of the 2D sweeps: a direct factorisation, reused across sweeps.

Measured in docs/numerics.md ("Linear solvers for 2D"): SuperLU's fill grows
10-20x per doubling of the mesh (2.6 s per factorisation at 32^2 with ten
unknowns per cell), MKL PARDISO (``pypardiso``, METIS ordering) is 5x faster
at 32^2 and 12-20x at 128^2, and near steady state only direct factorisations
solve the system at all.  So each step factorises its first sweep's matrix
(PARDISO; SuperLU where pypardiso is not installed) and later sweeps solve
their own matrix by GMRES preconditioned with that factorisation (a few
triangular solves each); when GMRES does not reach the tolerance within
``KRYLOV_ITERATIONS`` the matrix is factorised afresh.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.sparse
import scipy.sparse.linalg

log = logging.getLogger(__name__)

#: Relative residual of the preconditioned GMRES solves.
KRYLOV_TOLERANCE = 1e-12
#: GMRES iterations before a fresh factorisation.
KRYLOV_ITERATIONS = 30
#: Iterative refinements after a direct solve.
REFINEMENTS = 2


def _pardiso():
    try:
        import pypardiso
    except ImportError:  # pragma: no cover - pypardiso is a dependency where MKL exists
        return None
    return pypardiso


class ReusedFactorisation:
    """Solve A x = b for a sequence of nearby matrices A (one per sweep)."""

    def __init__(self, backend: str = "auto"):
        if backend not in ("auto", "pardiso", "superlu"):
            raise ValueError(f"backend must be auto, pardiso or superlu, not {backend!r}")
        self.backend = ("pardiso" if _pardiso() is not None else "superlu") \
            if backend == "auto" else backend
        self.matrix = None
        self._pardiso = None
        self.factorisations = 0
        self.krylov_iterations = 0

    def reset(self) -> None:
        """Forget the factorisation (a new step)."""
        self.matrix = None

    def _factorise(self, matrix) -> None:
        self.factorisations += 1
        if self.backend == "pardiso":
            pypardiso = _pardiso()
            if self._pardiso is None:  # one solver object: finding MKL takes 0.3 s
                self._pardiso = pypardiso.PyPardisoSolver()
            solver = self._pardiso
            matrix = scipy.sparse.csr_matrix(matrix)
            matrix.sort_indices()
            try:
                solver.factorize(matrix)
            except (pypardiso.pardiso_wrapper.PyPardisoError, ValueError) as err:  # singular
                raise RuntimeError(f"PARDISO: {err}") from None

            def lu(b, matrix=matrix):
                # the factorised matrix's solve phase alone (pypardiso's solve() would first
                # compare the matrix with the factorised one, element by element)
                solver.set_phase(33)
                return solver._call_pardiso(matrix, np.asarray(b, dtype=float))

            self._lu = lu
        else:
            lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(matrix), permc_spec="COLAMD")
            self._lu = lu.solve
        self.matrix = matrix

    def _direct(self, matrix, rhs):
        x = self._lu(rhs)
        for _ in range(REFINEMENTS):
            x = x + self._lu(rhs - matrix @ x)
        return x

    def solve(self, matrix, rhs) -> np.ndarray:
        """x with A x = b; raises RuntimeError when A is singular."""
        if self.matrix is None:
            self._factorise(matrix)
            return self._direct(matrix, rhs)
        count = [0]

        def counted(_):
            count[0] += 1

        preconditioner = scipy.sparse.linalg.LinearOperator(matrix.shape, self._lu, dtype=float)
        x0 = self._lu(rhs)
        x, info = scipy.sparse.linalg.gmres(matrix, rhs, x0=x0, M=preconditioner,
                                            rtol=KRYLOV_TOLERANCE, atol=0.0,
                                            restart=KRYLOV_ITERATIONS,
                                            maxiter=1, callback=counted,
                                            callback_type="pr_norm")
        self.krylov_iterations += count[0]
        if info != 0 or not np.all(np.isfinite(x)):
            log.debug("GMRES with the step's factorisation: info %d; factorising afresh", info)
            self._factorise(matrix)
            return self._direct(matrix, rhs)
        return x
