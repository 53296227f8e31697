"""Admissibility of a state: the one place that says what a valid state is.

A state is admissible when the closures can be evaluated and A is an
orientation tensor (Eq. 1 of the letter; docs/physics.md section 1):

* ``0 < nu < nu_c`` and ``T > 0``, both finite (g0 diverges at nu_c,
  the transport coefficients scale with powers of T);
* A finite, symmetric, ``tr A = 1`` and positive semi-definite.

The tensor conditions hold to :data:`INVARIANT_TOLERANCE`, an absolute
tolerance on O(1) quantities (the components of A are in [-1, 1] and sum to 1
on the diagonal).  1e-9 is what the implicit solve leaves as round-off and
unconverged residue on those components (Newton sweeps and the linear solver
stop near 1e-10 to 1e-12), and is far below any eigenvalue that matters
physically: the relaxation term of Eq. 10 pulls A towards I/3, so the
eigenvalues of a physical A stay orders of magnitude above 1e-9, and a step
that really leaves the admissible set overshoots by far more.

Functions return the first violation as plain data (``..._problem``, None when
admissible); :func:`check_state` raises :class:`granular_fv.errors.DivergenceError`
for the time loops.  Indices are flat indices into the points (the leading
axes, C order).
"""

from __future__ import annotations

import numpy as np

from granular_fv.errors import DivergenceError
from granular_fv.physics.tensors import unpack_orientation

#: Absolute tolerance of tr A = 1, of the symmetry of A and of A >= 0
#: (eigenvalues >= -INVARIANT_TOLERANCE).  See the module docstring.
INVARIANT_TOLERANCE = 1e-9


def _first(bad: np.ndarray) -> int | None:
    """Flat index of the first True of ``bad``, or None."""
    flat = np.ravel(bad)
    return int(np.argmax(flat)) if flat.any() else None


def closure_domain_problem(nu, temperature, nu_c: float) -> tuple[str, int, str] | None:
    """The first point where the closures cannot be evaluated, or None.

    Requires finite ``0 < nu < nu_c`` (dimensionless) and finite ``T > 0``
    [m^2/s^2] at every point; ``nu`` and ``temperature`` are scalars or
    arrays.  Returns ``(field, index, message)`` with field ``"nu"`` or
    ``"T"`` (nu is checked first, at every point) and the flat index of the
    first bad point.
    """
    nu = np.atleast_1d(np.asarray(nu, dtype=float))
    temperature = np.atleast_1d(np.asarray(temperature, dtype=float))
    checks = (("nu", nu, np.isfinite(nu) & (nu > 0.0) & (nu < nu_c), "(0, nu_c)"),
              ("T", temperature, np.isfinite(temperature) & (temperature > 0.0), "(0, inf)"))
    for name, value, ok, interval in checks:
        i = _first(~ok)
        if i is not None:
            return name, i, f"{name} = {float(np.ravel(value)[i])!r} is outside {interval}"
    return None


def orientation_admissible(a, tol: float = INVARIANT_TOLERANCE) -> np.ndarray:
    """Per point of A (..., 3, 3): finite, symmetric, tr A = 1 and A >= 0 to ``tol``.

    Returns a boolean array of the leading shape (``...``).
    """
    return _orientation_masks(a, tol)[1]


def _orientation_masks(a, tol):
    """(checks, admissible, bad) of A (..., 3, 3).

    ``checks``: (mask over the n flat points, message of point i) per
    condition, in order; ``admissible`` of the leading shape; ``bad`` flat (n,).
    Non-finite points are replaced by I/3 for the other conditions.
    """
    a = np.asarray(a, dtype=float)
    if a.shape[-2:] != (3, 3):
        raise ValueError(f"expected A with trailing shape (3, 3), got {a.shape}")
    lead = a.shape[:-2]
    flat = a.reshape((-1, 3, 3))
    finite = np.all(np.isfinite(flat), axis=(1, 2))
    safe = np.where(finite[:, None, None], flat, np.eye(3) / 3.0)
    asym = np.max(np.abs(safe - np.swapaxes(safe, 1, 2)), axis=(1, 2))
    tr = np.trace(safe, axis1=1, axis2=2)
    lam = np.linalg.eigvalsh(safe)[:, 0]
    checks = (
        (~finite, lambda i: "A is not finite"),
        (asym > tol, lambda i: f"A is not symmetric (max |A - A^T| = {asym[i]:.3g})"),
        (np.abs(tr - 1.0) > tol, lambda i: f"tr A = {tr[i]:.12g} != 1"),
        (lam < -tol, lambda i: f"A is not positive semi-definite (eigenvalue {lam[i]:.3g})"),
    )
    bad = np.zeros(flat.shape[0], bool)
    for mask, _ in checks:
        bad |= mask
    return checks, (~bad).reshape(lead), bad


def orientation_problem(a, tol: float = INVARIANT_TOLERANCE) -> tuple[int, str] | None:
    """The first point where A (..., 3, 3) is not an orientation tensor, or None.

    Valid: finite, symmetric, ``|tr A - 1| <= tol`` and eigenvalues >= -tol.
    Returns ``(index, message)``: the flat index of the first bad point and
    the first condition it violates (in the order above).
    """
    checks, _, bad = _orientation_masks(a, tol)
    i = _first(bad)
    if i is None:
        return None
    why = next(message for mask, message in checks if mask[i])
    return i, why(i)


def state_problem(nu, temperature, a5, nu_c: float) -> tuple[str, int, str] | None:
    """The first violation of the state invariants, or None.

    :func:`closure_domain_problem` of (nu, T), then :func:`orientation_problem`
    of A from its five components ``a5`` (..., 5) (field ``"A"``).  Returns
    ``(field, index, message)``.
    """
    problem = closure_domain_problem(nu, temperature, nu_c)
    if problem is not None:
        return problem
    found = orientation_problem(unpack_orientation(np.atleast_2d(a5)))
    if found is not None:
        return ("A", *found)
    return None


def check_state(time, step, nu, temperature, a5, nu_c, where=lambda i: f"cell {i}"):
    """Invariants: 0 < nu < nu_c, T > 0, tr A = 1, A >= 0; raise DivergenceError.

    ``time`` [s] and ``step`` go into the error; ``where(i)`` names the point
    of flat index i in it.  See :func:`state_problem`.
    """
    problem = state_problem(nu, temperature, a5, nu_c)
    if problem is not None:
        name, i, message = problem
        raise DivergenceError(time, step, name, where(i), message)
