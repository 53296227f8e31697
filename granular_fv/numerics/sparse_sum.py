"""The sum of sparse parts as one CSR matrix, on a layout worked out once.

A 2D sweep matrix is the sum of the block terms of two face sets and the tangential
stresses' operator (docs/numerics.md, "2D meshes"): millions of entries whose positions
stay the same from sweep to sweep while the set of non-zero blocks does.  :class:`SparseSum`
sorts them into compressed rows once, keeping for every entry its slot (duplicates share
one), and then adds each sweep's values into those slots with one ``numpy.bincount``.
"""

from __future__ import annotations

import itertools

import numpy as np
import scipy.sparse

#: Serial numbers that name the layouts of the parts (:func:`layout_name`).
_SERIALS = itertools.count()


def layout_name() -> int:
    """A name for a part's layout, never given twice in a process: a part whose rows and
    columns stay the same keeps its name (a key of :class:`SparseSum`)."""
    return next(_SERIALS)


class SparseSum:
    """The (size x size) CSR matrix of the sum of parts ``(key, rows, columns, values)``;
    the layout is kept while the parts' keys, in order, stay the same (a part's key must
    change whenever its rows or columns do).  ``values`` is a list of arrays whose
    concatenation holds the part's values in the order of its rows (all parts' are joined
    once here)."""

    def __init__(self, size: int):
        self.size = size
        self._key = None
        self._slot = self._indices = self._indptr = None

    def __call__(self, parts) -> scipy.sparse.csr_matrix:
        key = tuple(part[0] for part in parts)
        if key != self._key:
            self._layout(parts)
            self._key = key
        values = np.concatenate([piece for part in parts for piece in part[3]])
        data = np.bincount(self._slot, weights=values, minlength=len(self._indices))
        matrix = scipy.sparse.csr_matrix((data, self._indices, self._indptr),
                                         shape=(self.size, self.size))
        matrix.has_sorted_indices = True
        return matrix

    def _layout(self, parts) -> None:
        rows = np.concatenate([np.asarray(part[1], np.int64) for part in parts])
        cols = np.concatenate([np.asarray(part[2], np.int64) for part in parts])
        unique, self._slot = np.unique(rows * self.size + cols, return_inverse=True)
        unique_rows, columns = np.divmod(unique, self.size)
        self._indices = columns.astype(np.int32)
        counts = np.bincount(unique_rows, minlength=self.size)
        self._indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int32)
