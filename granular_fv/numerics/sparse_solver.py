"""The linear solver of the 2D sweeps: GMRES with a preconditioner reused across sweeps and steps.

Measured in docs/numerics.md ("Linear solvers for 2D", "2D meshes"): near steady state no
incomplete factorisation or multigrid preconditioner solves the 2D sweep systems, and a direct
factorisation (MKL PARDISO, ``pypardiso``, METIS ordering) costs O(N^1.5): 10 s at 128^2.
On an x-periodic mesh the sweep matrix averaged along x (:mod:`~.circulant`) is factorised
in O(N) by an FFT along x and a block elimination along y per wavenumber, and where the state varies
little along x it preconditions GMRES nearly exactly.  So a solver may hold an
*approximation* (that x-average), tried first whenever a preconditioner is built, and falls
back on the direct factorisation (PARDISO; SuperLU where pypardiso is not installed) when
GMRES with a fresh approximation would not converge.  The preconditioner is kept across
sweeps and steps, whatever their dt, until GMRES does not reach the tolerance within
``KRYLOV_ITERATIONS``, or the iterations spent beyond its own since it was built (one per
solve for a factorisation; the mean of its first ``FRESH_SOLVES`` for an approximation)
exceed its cost in solves (``factorisation_cost``, ``APPROXIMATION_COST``); then it is built
afresh, PARDISO reusing its ordering when the pattern is one it has ordered.

Every solve is of the correction d = x - x0 from the caller's guess x0 (the
sweep's iterate), and stops on the true residual: ||b - A x||_2 <=
``KRYLOV_TOLERANCE`` ||b||_2.  Late sweeps of a step change the iterate little, so
their correction needs few or no GMRES iterations; right preconditioning makes the
GMRES residual the true one, so no extra triangular solve is spent on the test.
"""

from __future__ import annotations

import logging
import os

import numpy as np
import scipy.linalg
import scipy.sparse
import scipy.sparse.linalg

log = logging.getLogger(__name__)

#: Relative residual ||b - A x||_2 / ||b||_2 of every solve (the 2D chute's 5 s of flow
#: amplify round-off: at 1e-12 its final nu moves by 4e-10 of nu's scale from its reference
#: record, at 1e-13 its T by 1.8e-10 of T's scale, at 1e-14 by less than 1e-10).
KRYLOV_TOLERANCE = 1e-14
#: GMRES iterations (without restart) before a fresh factorisation.
KRYLOV_ITERATIONS = 30
#: Iterations after which GMRES with a held preconditioner gives up when its mean reduction
#: per iteration would not reach the tolerance within ``KRYLOV_ITERATIONS``.
TREND_ITERATIONS = 4
#: A factorisation's cost in preconditioner solves up to ``COST_CELLS`` cells (PARDISO's CPU
#: time: 20-27 at 32 x 20 and 64^2 cells, about 50 at 128^2; docs/numerics.md).  Once the
#: GMRES iterations beyond the first of every solve since the last factorisation exceed the
#: cost (:func:`factorisation_cost`), the next solve factorises afresh.  A function of the
#: mesh, not the time measured in the run: the sequence of factorisations, and with it the
#: round-off of every step, is then the same in every run.
FACTORISATION_COST = 25
#: The mesh size from which the cost grows: nested dissection on a 2D grid of N cells
#: factorises in O(N^1.5) and solves in O(N log N), a ratio growing about as N^(1/2).
COST_CELLS = 64 * 64
#: The x-averaged approximation's cost in its own solves: building it and one solve both
#: grow as the cells (one block LU per wavenumber; CPU time 16 solves at 64^2 and 128^2,
#: 25 at 256^2: docs/numerics.md, "2D meshes").
APPROXIMATION_COST = 15
#: The solves whose mean iterations are a fresh approximation's own: a held one counts only
#: the iterations beyond that mean (an approximation's iterations reflect how far the matrix
#: is from it, which a rebuild on the same kind of state does not change; a factorisation's
#: own is one).
FRESH_SOLVES = 3


def factorisation_cost(cells: int) -> float:
    """A factorisation's cost in solves on a 2D mesh of ``cells`` cells:
    FACTORISATION_COST up to COST_CELLS, then growing as (cells / COST_CELLS)^(1/2)."""
    return FACTORISATION_COST * max(1.0, (cells / COST_CELLS) ** 0.5)


def _pardiso():
    if "PYPARDISO_MKL_RT" not in os.environ:
        # pypardiso would search sys.prefix for libmkl_rt (seconds), at import and per solver
        path = _mkl_runtime()
        if path:
            os.environ["PYPARDISO_MKL_RT"] = path
    try:
        import pypardiso
    except ImportError:  # pragma: no cover - pypardiso is a dependency where MKL exists
        return None
    return pypardiso


def _mkl_runtime() -> str:
    """The path of MKL's runtime library from the mkl distribution's file list ('' if there
    is none: pypardiso then searches itself)."""
    from importlib import metadata

    try:
        files = metadata.files("mkl") or []
    except metadata.PackageNotFoundError:
        return ""
    paths = sorted((str(f.locate()) for f in files if f.name.startswith("libmkl_rt")
                    and os.path.exists(f.locate())), key=len)
    return paths[0] if paths else ""


def right_preconditioned_gmres(matrix, residual, precondition, target: float,
                               iterations: int, give_up: bool = False, workspace=None):
    """GMRES without restart on A d = r from d = 0 with A M^-1 (M^-1 = ``precondition``):
    (d, ||r - A d||_2, iterations used), stopping once the residual is below ``target``.
    The basis is orthogonalised by classical Gram-Schmidt applied twice (as stable as
    the modified process, in two matrix-vector products with the basis: Giraud, Langou
    and Rozloznik 2005, Comput. Math. Appl. 50, 1069).  The preconditioned directions are
    kept, so that d costs no further solve; Givens rotations give the residual of every
    iteration.  With ``give_up``, it also stops once the mean reduction per iteration so
    far (after ``TREND_ITERATIONS``) would need more than ``iterations`` to reach the
    target.  ``workspace``: arrays (iterations + 1, n) and (iterations, n) to hold the
    basis and the directions (allocated here if None; a caller that solves repeatedly
    keeps them, so that their memory is not mapped afresh at every solve)."""
    beta = float(np.linalg.norm(residual))
    if workspace is None:
        workspace = (np.empty((iterations + 1, residual.size)),
                     np.empty((iterations, residual.size)))
    basis, directions = workspace
    basis[0] = residual / beta
    upper = np.zeros((iterations + 1, iterations))  # the rotated Hessenberg matrix
    cosines, sines = np.zeros(iterations), np.zeros(iterations)
    rotated = np.zeros(iterations + 1)  # beta e_1, rotated
    rotated[0] = beta
    norm, used = beta, 0
    for k in range(iterations):
        z = precondition(basis[k])
        w = matrix @ z
        column = np.zeros(k + 2)
        for _ in range(2):  # classical Gram-Schmidt, twice
            projection = basis[:k + 1] @ w
            w -= projection @ basis[:k + 1]
            column[:k + 1] += projection
        column[k + 1] = h_next = float(np.linalg.norm(w))
        if not np.all(np.isfinite(column)):
            break
        for i in range(k):  # the earlier rotations
            column[i], column[i + 1] = (cosines[i] * column[i] + sines[i] * column[i + 1],
                                        -sines[i] * column[i] + cosines[i] * column[i + 1])
        radius = float(np.hypot(column[k], column[k + 1]))
        if radius == 0.0:
            break
        cosines[k], sines[k] = column[k] / radius, column[k + 1] / radius
        column[k], column[k + 1] = radius, 0.0
        rotated[k + 1] = -sines[k] * rotated[k]
        rotated[k] = cosines[k] * rotated[k]
        upper[:k + 2, k] = column
        directions[k] = z
        used = k + 1
        norm = abs(float(rotated[k + 1]))
        if norm <= target:
            break
        if give_up and used >= TREND_ITERATIONS and (
                norm >= beta or np.log(target / beta) / np.log(norm / beta) * used > iterations):
            break
        if h_next == 0.0 or k + 1 == iterations:  # invariant Krylov space, or the last
            break
        basis[k + 1] = w / h_next
    if not used:
        return np.zeros_like(residual), norm, used
    y = scipy.linalg.solve_triangular(upper[:used, :used], rotated[:used])
    return y @ directions[:used], norm, used


#: MKL PARDISO's parameters (iparm, 0-based) for a non-symmetric matrix: its defaults
#: (METIS ordering, pivot perturbation 1e-13, scaling and weighted matching) but no
#: iterative refinement inside its solves (iparm[7] = 0; its default, two steps when a
#: pivot was perturbed, triples the cost of a solve: GMRES refines here), and the
#: factors' size reported (iparm[17]).
PARDISO_PARAMETERS = {0: 1, 1: 2, 7: 0, 9: 13, 10: 1, 12: 1, 17: -1}


class Pattern:
    """The union of the sparsity patterns of the matrices factorised so far, which PARDISO
    orders once: a matrix whose entries lie in it is factorised on it (its other entries
    zero) without a new ordering.  The patterns of the sweep matrices differ where a
    coefficient vanishes (the start from rest, a refreshed J_X), and their union settles."""

    def __init__(self):
        self.keys = None  # row * n + column of every entry, ascending
        self.ia = self.ja = None  # 1-based CSR indices, int32

    def values(self, matrix):
        """The values of a sorted CSR matrix on the pattern (grown to hold them) and
        whether the pattern grew."""
        n = matrix.shape[0]
        rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(matrix.indptr))
        keys = rows * n + matrix.indices
        inside = None if self.keys is None else _members(self.keys, keys)
        grew = inside is None or not inside.all()
        if grew:
            if self.keys is None:
                self.keys = keys
            else:  # two ascending runs: a stable sort merges them in linear time
                self.keys = np.concatenate([self.keys, keys[~inside]])
                self.keys.sort(kind="stable")
            counts = np.bincount(self.keys // n, minlength=n)
            self.ia = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32) + 1
            self.ja = (self.keys % n).astype(np.int32) + 1
        values = np.zeros(len(self.keys))
        values[np.searchsorted(self.keys, keys)] = matrix.data
        return values, grew


def _members(sorted_keys, keys) -> np.ndarray:
    """Which of ``keys`` are in ``sorted_keys`` (ascending, unique)."""
    position = np.minimum(np.searchsorted(sorted_keys, keys), len(sorted_keys) - 1)
    return sorted_keys[position] == keys


class ReusedFactorisation:
    """Solve A x = b for a sequence of nearby matrices A (one per sweep)."""

    def __init__(self, backend: str = "auto", cost: float = FACTORISATION_COST,
                 approximation=None):
        """``approximation``: an object whose ``factorise(matrix)`` returns the solve of an
        approximation of the matrix (RuntimeError if it is singular), tried before the
        direct factorisation (:class:`~.circulant.XCirculant`), or None."""
        if backend not in ("auto", "pardiso", "superlu"):
            raise ValueError(f"backend must be auto, pardiso or superlu, not {backend!r}")
        self.backend = ("pardiso" if _pardiso() is not None else "superlu") \
            if backend == "auto" else backend
        self.matrix = None
        self._pardiso = None
        self._pattern = Pattern()  # the entries PARDISO has ordered
        self.approximation = approximation
        self.factorisations = 0  # direct factorisations
        self.approximations = 0  # approximations built
        self.analyses = 0
        self.krylov_iterations = 0
        self.preconditioner_solves = 0
        self._excess = 0  # GMRES iterations beyond the held preconditioner's own since built
        self._fresh = None  # the iterations of a fresh approximation's first solves
        self.cost = cost  # a factorisation's cost in solves
        self._held_cost = cost  # that of the preconditioner held
        self._workspace = None  # GMRES's basis and directions, kept across solves

    def reset(self) -> None:
        """Forget the preconditioner (the next solve builds one for its matrix)."""
        self.matrix = None

    def _approximate(self, matrix) -> bool:
        """Hold the approximation of ``matrix``; False if it is singular."""
        self.matrix = None
        try:
            self._lu = self.approximation.factorise(matrix)
        except RuntimeError as err:
            log.debug("no approximation: %s", err)
            return False
        self.approximations += 1
        self._excess = 0
        self._fresh = []
        self._held_cost = APPROXIMATION_COST
        self.matrix = matrix
        return True

    def _factorise(self, matrix) -> None:
        self.factorisations += 1
        self._excess = 0
        self._fresh = None
        self._held_cost = self.cost
        self.matrix = None
        if self.backend == "pardiso":
            self._lu = self._pardiso_factorisation(matrix)
        else:
            lu = scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(matrix), permc_spec="COLAMD")
            self._lu = lu.solve
        self.matrix = matrix

    def _pardiso_factorisation(self, matrix):
        if self._pardiso is None:
            self._pardiso = solver = _pardiso().PyPardisoSolver()
            for index, value in PARDISO_PARAMETERS.items():
                solver.iparm[index] = value
        solver = self._pardiso
        matrix = scipy.sparse.csr_matrix(matrix)
        matrix.sort_indices()
        if matrix.shape[0] != matrix.shape[1] or not np.diff(matrix.indptr).all():
            raise RuntimeError("PARDISO: the matrix is singular (an empty row)")
        values, reordered = self._pattern.values(matrix)
        ia, ja = self._pattern.ia, self._pattern.ja
        try:  # ordering and numerical factorisation, or the latter alone
            _call_pardiso(solver, 12 if reordered else 22, values, ia, ja, np.zeros(len(ia) - 1))
        except RuntimeError:
            self._pattern = Pattern()
            raise
        self.analyses += reordered

        def lu(b):
            return _call_pardiso(solver, 33, values, ia, ja, np.asarray(b, dtype=np.float64))

        return lu

    def _precondition(self, b):
        self.preconditioner_solves += 1
        return self._lu(b)

    def _correct(self, matrix, rhs, x, r, target, give_up=False):
        """x corrected by GMRES preconditioned with the held preconditioner (r = b - A x, its
        residual); (x, converged)."""
        if self._workspace is None or self._workspace[1].shape[1] != r.size:
            self._workspace = (np.empty((KRYLOV_ITERATIONS + 1, r.size)),
                               np.empty((KRYLOV_ITERATIONS, r.size)))
        d, _, used = right_preconditioned_gmres(matrix, r, self._precondition, target,
                                                KRYLOV_ITERATIONS, give_up, self._workspace)
        self.krylov_iterations += used
        if self._fresh is None:  # a factorisation solves in one iteration
            self._excess += max(used - 1, 0)
        elif len(self._fresh) < FRESH_SOLVES:
            self._fresh.append(used)
        else:
            self._excess += max(used - float(np.mean(self._fresh)), 0.0)
        x = x + d
        if not np.all(np.isfinite(x)):
            return x, False
        return x, float(np.linalg.norm(rhs - matrix @ x)) <= target

    def solve(self, matrix, rhs, guess=None) -> np.ndarray:
        """x with ||A x - b||_2 <= KRYLOV_TOLERANCE ||b||_2, the correction from ``guess``
        (zero if None); raises RuntimeError when A is singular."""
        rhs = np.asarray(rhs, dtype=float)
        x = np.zeros_like(rhs) if guess is None else np.array(guess, dtype=float)
        target = KRYLOV_TOLERANCE * float(np.linalg.norm(rhs))
        residual = rhs - matrix @ x
        if float(np.linalg.norm(residual)) <= target:
            return x
        if self._excess > self._held_cost:
            self.matrix = None
        if self.matrix is not None:
            corrected, converged = self._correct(matrix, rhs, x, residual, target,
                                                 give_up=True)
            if converged:
                return corrected
            log.debug("GMRES with the held preconditioner did not converge; building afresh")
        if self.approximation is not None and self._approximate(matrix):
            corrected, converged = self._correct(matrix, rhs, x, residual, target,
                                                 give_up=True)
            if converged:
                return corrected
            log.debug("GMRES with a fresh approximation did not converge; factorising")
        self._factorise(matrix)
        corrected, converged = self._correct(matrix, rhs, x, residual, target)
        if not np.all(np.isfinite(corrected)):
            raise RuntimeError("the linear solve gave a non-finite solution")
        if not converged:  # the direct solve's own accuracy (an ill-conditioned matrix)
            log.debug("the fresh factorisation reaches a residual above the tolerance")
        return corrected


def _call_pardiso(solver, phase: int, values, ia, ja, b):
    """One PARDISO phase (12 ordering and factorisation, 22 factorisation, 33 solve) on the
    CSR arrays (1-based int32 ia, ja) of a real non-symmetric matrix; the solution."""
    import ctypes

    b = np.ascontiguousarray(b)
    x = np.zeros_like(b)
    error = ctypes.c_int32(0)
    int_p, void_p = ctypes.POINTER(ctypes.c_int32), ctypes.c_void_p
    solver._mkl_pardiso(solver.pt.ctypes.data_as(ctypes.POINTER(solver._pt_type[0])),
                        ctypes.byref(ctypes.c_int32(1)), ctypes.byref(ctypes.c_int32(1)),
                        ctypes.byref(ctypes.c_int32(solver.mtype)),
                        ctypes.byref(ctypes.c_int32(phase)),
                        ctypes.byref(ctypes.c_int32(len(ia) - 1)),
                        values.ctypes.data_as(void_p), ia.ctypes.data_as(int_p),
                        ja.ctypes.data_as(int_p), solver.perm.ctypes.data_as(int_p),
                        ctypes.byref(ctypes.c_int32(1)), solver.iparm.ctypes.data_as(int_p),
                        ctypes.byref(ctypes.c_int32(0)), b.ctypes.data_as(void_p),
                        x.ctypes.data_as(void_p), ctypes.byref(error))
    if error.value != 0:
        raise RuntimeError(f"PARDISO: error {error.value} in phase {phase}")
    return x
