"""The banded LU solver of the 1D sweeps against SuperLU and FiPy's LU solver.

Independent values: a dense LU solve (numpy) of the same system, and FiPy's own
``LinearLUSolver`` (SuperLU) on the same FiPy term.  Two solves of one system agree to
the round-off bound of a backward-stable LU, ~ n kappa eps |x| (kappa the condition
number).
"""

import fipy
import numpy as np
import pytest
import scipy.sparse
import scipy.sparse.linalg

from granular_fv import load_case
from granular_fv.numerics.banded_solver import BandedLU, BandedLUSolver, cell_major_order
from granular_fv.workflows.run import simulation_from_case
from tests.test_block_term import fipy_system, generic_equation, random_system
from tests.test_shear_cell import CASES, SMALL

EPS = np.finfo(float).eps


def block_tridiagonal(n_fields, n_cells, rng, diagonal=0.1):
    """A random field-major matrix coupling each cell to itself and its two neighbours
    (every entry of those blocks), with a weak diagonal so that LU must pivot."""
    size = n_fields * n_cells
    dense = np.zeros((size, size))
    for c in range(n_cells):
        for nb in (c - 1, c, c + 1):
            if 0 <= nb < n_cells:
                block = rng.normal(size=(n_fields, n_fields))
                dense[np.ix_(np.arange(n_fields) * n_cells + c,
                             np.arange(n_fields) * n_cells + nb)] = block
    dense[np.diag_indices(size)] *= diagonal
    return dense


def round_off_bound(dense, x):
    return dense.shape[0] * np.linalg.cond(dense) * EPS * np.max(np.abs(x))


@pytest.mark.parametrize("n_fields,n_cells", [(1, 40), (4, 40), (10, 80)])
def test_banded_lu_solves_like_dense_lu(n_fields, n_cells):
    rng = np.random.default_rng(n_fields * 100 + n_cells)
    dense = block_tridiagonal(n_fields, n_cells, rng)
    rhs = rng.normal(size=dense.shape[0])
    factor = BandedLU.of(scipy.sparse.csr_matrix(dense), cell_major_order(n_fields, n_cells))
    assert factor is not None
    # cell-major, every coupling is within one cell's block of the diagonal
    assert factor.kl == factor.ku == 2 * n_fields - 1
    x, reference = factor.solve(rhs), np.linalg.solve(dense, rhs)
    assert np.max(np.abs(x - reference)) < round_off_bound(dense, reference)


def test_cell_major_order_takes_each_cell_in_turn():
    order = cell_major_order(3, 4)  # field-major index f * 4 + c at position c * 3 + f
    assert list(order[:6]) == [0, 4, 8, 1, 5, 9]
    assert sorted(order) == list(range(12))


def test_a_wide_band_is_left_to_superlu():
    """A periodic coupling (first and last cell) makes the band as wide as the matrix."""
    rng = np.random.default_rng(3)
    dense = block_tridiagonal(2, 30, rng, diagonal=1.0)
    dense[0, -1] = dense[-1, 0] = 1.0
    assert BandedLU.of(scipy.sparse.csr_matrix(dense), cell_major_order(2, 30)) is None


def test_singular_matrix_is_the_error_superlu_raises():
    """A RuntimeError, as SuperLU's: the sweeps then cut the step (model/sweeps.py)."""
    dense = block_tridiagonal(2, 40, np.random.default_rng(4))
    dense[:, 5] = 0.0
    with pytest.raises(RuntimeError, match="exactly singular"):
        scipy.sparse.linalg.splu(scipy.sparse.csc_matrix(dense))
    with pytest.raises(RuntimeError, match="exactly singular"):
        BandedLU.of(scipy.sparse.csr_matrix(dense), cell_major_order(2, 40))


def fipy_solutions(term, var, dt, solvers):
    """The solution of one sweep of ``term`` from var's value, for each solver."""
    start = np.array(var.value)
    out = []
    for solver in solvers:
        var.setValue(start)
        term.sweep(var=var, dt=dt, solver=solver)
        out.append(np.array(var.value))
    var.setValue(start)
    return out


@pytest.mark.parametrize("mesh", [fipy.Grid1D(nx=60, dx=0.02),
                                  fipy.PeriodicGrid2DLeftRight(nx=6, ny=5, dx=0.5, dy=0.2)],
                         ids=["grid1d", "grid2d_periodic_x"])
def test_coupled_fipy_equation_as_fipy_lu(mesh):
    """A coupled four-field FiPy equation of generic terms (random coefficients, Dirichlet
    data): the same solution as FiPy's LinearLUSolver, to the round-off of the refined
    correction.  On the periodic 2D mesh the band is wide and SuperLU solves it."""
    rng = np.random.default_rng(11)
    coeffs, mask, value = random_system(mesh, 4, rng)
    var = fipy.CellVariable(mesh=mesh, elementshape=(4,), hasOld=True,
                            value=rng.normal(size=(4, mesh.numberOfCells)))
    eq = generic_equation(mesh, var, coeffs, mask, value)
    solvers = [BandedLUSolver(tolerance=1e-12, criterion="RHS", iterations=3),
               fipy.LinearLUSolver(tolerance=1e-12, criterion="RHS", iterations=3)]
    banded, superlu = fipy_solutions(eq, var, 0.01, solvers)
    matrix = fipy_system(eq, var, 0.01)[0].toarray()
    assert np.max(np.abs(banded - var.value)) > 1e-3  # a solve took place
    assert np.max(np.abs(banded - superlu)) < round_off_bound(matrix, superlu)


def test_engine_sweep_as_fipy_lu():
    """One sweep of the Johnson-Jackson cell's coupled system (every coupling active):
    the banded solver and FiPy's LinearLUSolver give the same iterate."""
    sim = simulation_from_case(load_case(CASES / "shear_cell.toml", SMALL), quiet=True)
    engine = sim.engine
    engine.q.updateOld()
    engine.assemble(engine.state, 1e-3, 1e-3)
    solvers = [engine.solver, fipy.LinearLUSolver(tolerance=1e-12, criterion="RHS",
                                                  iterations=3)]
    assert isinstance(solvers[0], BandedLUSolver)
    banded, superlu = fipy_solutions(engine.equation, engine.q, 1e-3, solvers)
    scale = np.max(np.abs(superlu), axis=1, keepdims=True) + 1e-300
    change = np.max(np.abs(superlu - engine.state) / scale)
    assert change > 1e-8  # the sweep moved the state
    # the two solves of the correction agree to its round-off, far below its size
    assert np.max(np.abs(banded - superlu) / scale) < 1e-9 * change
