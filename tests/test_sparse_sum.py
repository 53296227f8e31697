"""SparseSum (numerics/sparse_sum.py): the sum of COO parts on a cached layout, and the
block term's entries (numerics/fipy_terms.py) that feed it."""

import numpy as np
import scipy.sparse

from granular_fv.numerics.fipy_setup import fipy
from granular_fv.numerics.fipy_terms import BlockFiniteVolumeTerm
from granular_fv.numerics.sparse_sum import SparseSum, layout_name

EPS = np.finfo(float).eps


def _part(rng, n, count, name):
    return (name, rng.integers(0, n, count), rng.integers(0, n, count), [rng.normal(size=count)])


def _reference(parts, n):
    return sum(scipy.sparse.coo_matrix((np.concatenate(v), (r, c)), shape=(n, n))
               for _, r, c, v in parts)


def test_the_sum_of_parts_with_duplicates_is_scipys_sum():
    rng, n = np.random.default_rng(1), 40
    parts = [_part(rng, n, 300, layout_name()), _part(rng, n, 200, layout_name())]
    total = SparseSum(n)
    matrix = total(parts)
    reference = _reference(parts, n).toarray()
    # each entry a sum of at most a few hundred terms: round-off of that order
    assert np.abs(matrix.toarray() - reference).max() <= 500 * EPS * np.abs(reference).max()
    # new values on the same layouts, then a part with a new layout
    again = [(name, r, c, [rng.normal(size=len(r))]) for name, r, c, _ in parts]
    assert np.allclose(total(again).toarray(), _reference(again, n).toarray(), rtol=0,
                       atol=500 * EPS * 10)
    moved = [again[0], _part(rng, n, 250, layout_name())]
    assert np.allclose(total(moved).toarray(), _reference(moved, n).toarray(), rtol=0,
                       atol=500 * EPS * 10)


def test_the_block_terms_entries_are_its_matrix():
    mesh = fipy.PeriodicGrid2DLeftRight(nx=4, ny=3, dx=0.5, dy=0.25)
    rng, nfld = np.random.default_rng(2), 3
    term = BlockFiniteVolumeTerm(mesh, nfld)
    cells, faces = mesh.numberOfCells, mesh.numberOfFaces
    convection = rng.normal(size=(2, nfld, nfld, faces)) * np.asarray(mesh.interiorFaces)
    term.set_coefficients(rng.uniform(1, 2, (nfld, cells)), rng.normal(size=(nfld, nfld, faces)),
                          convection, rng.normal(size=(nfld, nfld, cells)),
                          rng.normal(size=(nfld, cells)))
    old = rng.normal(size=(nfld, cells))
    matrix, rhs = term.linear_system(old, 0.1)
    name, rows, cols, values, rhs_entries = term.entries(old, 0.1)
    summed = SparseSum(nfld * cells)([(name, rows, cols, values)])
    scale = np.abs(matrix.toarray()).max()
    assert np.abs(summed.toarray() - matrix.toarray()).max() <= 10 * EPS * scale
    assert np.array_equal(rhs, rhs_entries)
