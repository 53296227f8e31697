"""Manufactured solution of the full coupled 2D system: observed orders of accuracy.

Every field of the state varies along x and y (verification/manufactured2d.py) and every term
is active: x and y convection, the full viscous stress of Eq. 4 with its cross-derivative
terms, conduction, the working with the full L, Eq. 10 with the full L, pressure smoothing
along both directions, gravity with both components.

What the assertions follow from (granular_fv/verification/orders.py, docs/numerics.md,
"Verification"): the scheme is second order (central fluxes, Gauss gradients, the walls'
second-order one-sided gradients), so its error has the expansion
e(h) = C h^2 (1 + D h + E h^2 + ...) and the observed order between h and h/2 is
p(h) = 2 + a h + b h^2 + O(h^3), a = D/(2 ln 2), b = (3E/4 - 3D^2/8)/ln 2.  The deviation
p - 2 halves with each refinement up to the next term, and the Richardson-extrapolated order
of three grids, p_ex = 2 p(h/2) - p(h), is 2 - b h^2/2 + O(h^3).  On a coarsest grid that
resolves the expansion (its terms fall at least by half, |D| h <= 1/2, |E| h^2 <= 1/4),
|p_ex - 2| <= 9/(64 ln 2) = 0.203, equivalently the second deviation is half the first
within 0.10.  Asserted for the L1 norm of all nine fields and the max norm of v and T (the
max-norm errors of nu and A sit in wall cells, where the 1D columns' one-sided gradients make
them first order, as in 1D: docs/numerics.md); a scheme of first order, or one whose order
stalls more than 0.203 below 2, fails it.

The one observed order from 64^2 to 128^2 (slow test): on a grid whose expansion's terms
fall by rho = 1/10 (|D| h <= 1/10, |E| h^2 <= 1/100), p(h) = 2 + log2((1 + D h + E h^2) /
(1 + D h/2 + E h^2/4)) is within 0.090 of 2 (the worst corner D h = -1/10, E h^2 = -1/100),
so every L1 order is at least 1.910.  The manufactured solution is made for that: its
columns' second mode is sin(3 pi y / H) (verification/manufactured2d.py, COLUMN), which
keeps the wall cells' share of the errors, whose O(h) correction makes the O(h^3) term,
small on 64^2; with sin(2 pi y / H) A_xz's order from 64^2 to 128^2 is 1.89
(docs/two_dimensional.md, "Verification").  Measured: see docs/two_dimensional.md.
"""

import numpy as np
import pytest

from granular_fv.numerics.fields import FIELDS, TEMP, VX, VY
from granular_fv.verification.manufactured2d import steady_errors_2d
from granular_fv.verification.orders import (
    extrapolated_orders,
    next_term_bound,
    observed_orders,
    order_deviation_bound,
)

#: |p_ex - 2| on three grids whose coarsest resolves the error expansion.
BOUND = next_term_bound()
#: The ratio by which the error expansion's terms fall on 64^2 (the manufactured solution's
#: design), and the lowest observed order from 64^2 to 128^2 that it allows.
RESOLVED_ON_64 = 0.1
LOWEST_ORDER_FROM_64 = 2.0 - order_deviation_bound(RESOLVED_ON_64)


def assert_converging_to_second_order(errors, rows=slice(None)):
    """The extrapolated order of the three grids' errors (3, 9) is 2 within BOUND."""
    orders = observed_orders(errors)[:, rows]
    extrapolated = extrapolated_orders(orders)[0]
    names = np.asarray(FIELDS)[rows]
    assert np.all(np.abs(extrapolated - 2.0) <= BOUND), {
        "orders": dict(zip(names, orders.T.round(3).tolist(), strict=True)),
        "extrapolated": dict(zip(names, extrapolated.round(3), strict=True))}


@pytest.fixture(scope="module")
def errors():
    return [steady_errors_2d(n) for n in (16, 32, 64)]


def test_all_nine_fields_converge_at_second_order(errors):
    assert_converging_to_second_order([e.mean(axis=(1, 2)) for e in errors])


def test_velocity_and_temperature_converge_at_second_order_in_the_max_norm(errors):
    assert_converging_to_second_order([e.max(axis=(1, 2)) for e in errors], [VX, VY, TEMP])


@pytest.fixture(scope="module")
def fine_errors():
    """L1 errors (3, 9) on 32^2, 64^2 and 128^2 (128^2 takes 30-45 s)."""
    return [steady_errors_2d(n).mean(axis=(1, 2)) for n in (32, 64, 128)]


@pytest.mark.slow
def test_all_nine_fields_converge_at_second_order_from_32_to_128(fine_errors):
    assert_converging_to_second_order(fine_errors)


@pytest.mark.slow
def test_every_order_from_64_to_128_is_second_order_within_the_resolved_bound(fine_errors):
    """p(64^2 -> 128^2) >= 2 - 0.090 = 1.910 for the L1 norm of all nine fields."""
    orders = observed_orders(fine_errors[1:])[0]
    assert np.all(orders >= LOWEST_ORDER_FROM_64), (
        LOWEST_ORDER_FROM_64, dict(zip(FIELDS, orders.round(3), strict=True)))


def test_the_order_bound_is_the_largest_deviation_over_the_resolved_expansion():
    """Errors C h^2 (1 + D h + E h^2) with |D| h <= 1/10, |E| h^2 <= 1/100 on the coarse grid:
    every observed order is within the bound of 2, and the worst corner reaches it."""
    d, e = np.meshgrid(np.linspace(-1.0, 1.0, 41) * RESOLVED_ON_64,
                       np.linspace(-1.0, 1.0, 41) * RESOLVED_ON_64**2)
    h = np.array([1.0, 0.5])[:, None, None]
    errors = h**2 * (1.0 + d * h + e * h**2)
    deviation = np.abs(observed_orders(errors)[0] - 2.0)
    assert deviation.max() <= 2.0 - LOWEST_ORDER_FROM_64 + 1e-12
    assert deviation.max() >= 2.0 - LOWEST_ORDER_FROM_64 - 1e-12
