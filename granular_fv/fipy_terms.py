"""FiPy building blocks for one coupled system of N fields in a vector CellVariable.

Two FiPy 4.0.3 behaviours are corrected here (see docs/numerics.md):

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

import os

os.environ.setdefault("FIPY_SOLVERS", "scipy")

import fipy  # noqa: E402
import numpy as np  # noqa: E402


class FullyImplicitSourceTerm(fipy.ImplicitSourceTerm):
    """``+coeff . var`` on the right-hand side with every (i, j) entry implicit."""

    def _getWeight(self, var, transientGeomCoeff=None, diffusionGeomCoeff=None):
        zero = np.zeros(var.shape, "d")
        return {"diagonal": 1.0, "old value": zero, "b vector": zero, "new value": zero}


class CoupledCentralConvectionTerm(fipy.CentralDifferenceConvectionTerm):
    """Central convection ``div(c_ij var_j)`` with the constraint RHS summed over j."""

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
    """The linear solver of every sweep: SuperLU (scipy) with iterative refinement.

    FiPy 4 changed defaults (tolerance 1e-5 on the RHS criterion, which can
    skip the solve when the initial guess is good), so tolerance, criterion
    and iterations are set explicitly.
    """
    return fipy.LinearLUSolver(tolerance=tolerance, criterion="RHS", iterations=iterations)
