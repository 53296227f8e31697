"""The x-averaged preconditioner of x-periodic 2D systems (numerics/circulant.py) and its
use in the 2D sweeps' solver (numerics/sparse_solver.py)."""

import numpy as np
import pytest
import scipy.sparse
from helpers import CASES

from granular_fv import load_case
from granular_fv.model.engine2d import N_UNKNOWNS
from granular_fv.numerics.circulant import XCirculant
from granular_fv.numerics.sparse_solver import KRYLOV_TOLERANCE, ReusedFactorisation
from granular_fv.problems import problem_for

NF, NY, NX = 3, 4, 6
EPS = np.finfo(float).eps


def _index(f, j, i):
    return f * NX * NY + j * NX + (i % NX)


def _periodic_matrix(seed: int, x_varying: float) -> scipy.sparse.csr_matrix:
    """A random matrix with the reach of a sweep matrix (neighbours along y, and along x
    across the period), diagonally dominant, its blocks varying along x by a relative
    ``x_varying``."""
    rng = np.random.default_rng(seed)
    base = rng.normal(size=(NY, 3, 3, NF, NF))  # (j, dj, di, f, g)
    base[:, 1, 1] += 8.0 * np.eye(NF)
    rows, cols, vals = [], [], []
    for j in range(NY):
        for a in range(3):
            if not 0 <= j + a - 1 < NY:
                continue
            for d in range(3):
                for i in range(NX):
                    block = base[j, a, d] * (1.0 + x_varying * rng.normal(size=(NF, NF)))
                    for f in range(NF):
                        for g in range(NF):
                            rows.append(_index(f, j, i))
                            cols.append(_index(g, j + a - 1, i + d - 1))
                            vals.append(block[f, g])
    n = NF * NY * NX
    return scipy.sparse.csr_matrix((vals, (rows, cols)), shape=(n, n))


def _dense_x_average(matrix) -> np.ndarray:
    """The matrix averaged along its wrapped x-diagonals, entry by entry."""
    a = matrix.toarray()
    c = np.zeros_like(a)
    for f in range(NF):
        for g in range(NF):
            for j in range(NY):
                for jj in range(NY):
                    for shift in range(NX):
                        mean = np.mean([a[_index(f, j, i), _index(g, jj, i + shift)]
                                        for i in range(NX)])
                        for i in range(NX):
                            c[_index(f, j, i), _index(g, jj, i + shift)] = mean
    return c


def test_the_solve_inverts_the_x_average_of_the_matrix():
    matrix = _periodic_matrix(1, x_varying=0.3)
    c = _dense_x_average(matrix)
    b = np.random.default_rng(2).normal(size=matrix.shape[0])
    x = XCirculant(NF, NY, NX).factorise(matrix)(b)
    # a backward-stable banded LU per wavenumber and two FFTs: round-off of order n eps
    bound = 10 * matrix.shape[0] * EPS * np.linalg.norm(c, 2) * np.linalg.norm(x)
    assert np.linalg.norm(c @ x - b) <= bound


def test_the_x_average_is_the_nearest_block_circulant_matrix():
    """A - C is orthogonal (Frobenius) to every block-circulant matrix: its entries sum to
    zero along every wrapped x-diagonal of every block (T. Chan's optimality)."""
    matrix = _periodic_matrix(3, x_varying=0.5)
    difference = matrix.toarray() - _dense_x_average(matrix)
    scale = np.abs(matrix.toarray()).max()
    for f, g, j, jj, shift in np.ndindex(NF, NF, NY, NY, NX):
        total = sum(difference[_index(f, j, i), _index(g, jj, i + shift)] for i in range(NX))
        assert abs(total) <= 10 * NX * EPS * scale


def test_on_an_x_uniform_matrix_the_solve_is_exact():
    matrix = _periodic_matrix(4, x_varying=0.0)
    b = np.random.default_rng(5).normal(size=matrix.shape[0])
    x = XCirculant(NF, NY, NX).factorise(matrix)(b)
    bound = 10 * matrix.shape[0] * EPS * scipy.sparse.linalg.norm(matrix) * np.linalg.norm(x)
    assert np.linalg.norm(matrix @ x - b) <= bound


def test_the_solver_uses_the_approximation_while_it_converges_and_factorises_otherwise():
    b = np.random.default_rng(6).normal(size=NF * NY * NX)
    near = _periodic_matrix(7, x_varying=0.02)
    solver = ReusedFactorisation(approximation=XCirculant(NF, NY, NX))
    x = solver.solve(near, b)
    assert solver.approximations == 1 and solver.factorisations == 0
    assert np.linalg.norm(near @ x - b) <= KRYLOV_TOLERANCE * np.linalg.norm(b)
    far = _periodic_matrix(8, x_varying=3.0)  # blocks far from their mean along x
    solver.reset()
    x = solver.solve(far, b)
    assert solver.approximations == 2 and solver.factorisations == 1
    assert np.linalg.norm(far @ x - b) <= KRYLOV_TOLERANCE * np.linalg.norm(b)


def test_a_singular_x_average_falls_back_on_the_factorisation():
    """Blocks of alternating sign along x average to zero: the x-average is singular, the
    matrix is not."""
    n = NF * NY * NX
    signs = np.where((np.arange(n) % NX) % 2 == 0, 1.0, -1.0)
    column = np.arange(n) // NX  # (field, row of cells): the same along x
    matrix = scipy.sparse.diags(signs * (2.0 + column / n)).tocsr()
    b = np.ones(n)
    solver = ReusedFactorisation(approximation=XCirculant(NF, NY, NX))
    x = solver.solve(matrix, b)
    assert solver.approximations == 0 and solver.factorisations == 1
    assert np.linalg.norm(matrix @ x - b) <= KRYLOV_TOLERANCE * np.linalg.norm(b)


def _engine(n: int):
    case = load_case(CASES / "shear_cell_2d.toml",
                     overrides=[f"grid.nx={n}", f"grid.ny={n}", "grid.length=0.02",
                                "grid.height=0.02"])
    problem = problem_for(case)
    model = problem.model()
    model.set_state(problem.initial_state(model))
    return problem, model


def test_on_an_x_uniform_state_the_sweep_matrix_is_solved_in_one_iteration():
    problem, model = _engine(8)
    e = model.engine
    q = e.state.reshape(-1, e.geometry.ny, e.geometry.nx)
    uniform = np.repeat(q.mean(axis=2, keepdims=True), e.geometry.nx, axis=2)
    matrix, rhs, unknowns, _ = e.assemble(uniform.reshape(q.shape[0], -1),
                                          uniform.reshape(q.shape[0], -1), 1e-3, 1e-3)
    solver = ReusedFactorisation(approximation=XCirculant(N_UNKNOWNS, e.geometry.ny,
                                                          e.geometry.nx))
    x = solver.solve(matrix, rhs, unknowns.ravel())
    assert solver.factorisations == 0 and solver.krylov_iterations == 1
    assert np.linalg.norm(matrix @ x - rhs) <= KRYLOV_TOLERANCE * np.linalg.norm(rhs)


@pytest.mark.parametrize("approximation", [True, False])
def test_steps_agree_with_the_factorisation_within_the_sweep_tolerance(approximation):
    """Both solvers reach the same discrete step: each converged iterate lies within the
    sweeps' tolerance of it (Newton's last update bounds the error)."""
    results = []
    for use in (approximation, False):
        problem, model = _engine(12)
        if not use:
            model.engine.solver.approximation = None
        scales = problem.field_scales()
        t = 0.0
        for dt in (1e-4, 1e-3):
            converged, *_ = model.step(dt, t + dt, scales)
            assert converged
            t += dt
        results.append((model.engine.state, model.engine.solver))
    (a, solver_a), (b, _) = results
    if approximation:
        assert solver_a.factorisations == 0 and solver_a.approximations >= 1
    tolerance = problem.case.solver.sweep_tol
    assert np.max(np.abs(a - b) / scales[:, None]) <= 2 * tolerance


def test_a_matrix_reaching_two_cells_along_y_is_factorised_directly():
    n = NF * NY * NX
    far = scipy.sparse.diags([np.full(n, 4.0), np.full(n - 2 * NX, 1.0)], [0, 2 * NX]).tocsr()
    with pytest.raises(RuntimeError, match="along y"):
        XCirculant(NF, NY, NX).factorise(far)
    b = np.ones(n)
    solver = ReusedFactorisation(approximation=XCirculant(NF, NY, NX))
    x = solver.solve(far, b)
    assert solver.approximations == 0 and solver.factorisations == 1
    assert np.linalg.norm(far @ x - b) <= KRYLOV_TOLERANCE * np.linalg.norm(b)
