"""Observed orders of accuracy, and what a scheme's error expansion predicts for them.

A scheme of order ``n`` has, on a grid of spacing h, the error expansion
``e(h) = C h^n (1 + D h + E h^2 + ...)``.  The observed order between h and h/2 is

    p(h) = log2(e(h) / e(h/2)) = n + log2((1 + D h + E h^2) / (1 + D h/2 + E h^2/4))
         = n + a h + b h^2 + O(h^3),   a = D / (2 ln 2),   b = (3E/4 - 3D^2/8) / ln 2,

so the deviation delta(h) = p(h) - n is O(h) and halves with each refinement up to the
next term, ``delta(h/2) = delta(h)/2 - b h^2/4``, and the Richardson-extrapolated order
from two successive orders (the halving applied once more) is

    p_ex = 2 p(h/2) - p(h) = n - b h^2 / 2 + O(h^3).

The neglected term is bounded once the coarsest grid h resolves the expansion, that is
when its terms fall at least by a ratio rho: |D| h <= rho and |E| h^2 <= rho^2 give
|b| h^2 <= (3/4 + 3/8) rho^2 / ln 2 and

    |p_ex - n| <= 9 rho^2 / (16 ln 2)        (0.203 for rho = 1/2),

equivalently ``|delta(h/2) - delta(h)/2| <= 9 rho^2 / (32 ln 2)``: the deviation halves to
within half that bound.  On a grid h whose expansion falls by rho, the one observed order
p(h) itself is within

    max over the signs of |log2((1 +- rho +- rho^2) / (1 +- rho/2 +- rho^2/4))|

of n (0.090 for rho = 1/10, whose worst case is D h = -rho, E h^2 = -rho^2), with the
terms beyond E h^2 at most rho^3 and neglected.

A scheme of a lower order m < n, or whose order stalls at n - s with s above the bound,
fails it: its p_ex tends to m, or to n - s.
"""

from __future__ import annotations

import numpy as np

#: The ratio by which the terms of the error expansion fall on the coarsest grid of a
#: triple h, h/2, h/4 that resolves it.
RESOLVED = 0.5


def observed_orders(errors) -> np.ndarray:
    """log2(e(h) / e(h/2)) of errors on grids halved one after another (axis 0)."""
    e = np.asarray(errors, float)
    return np.log2(e[:-1] / e[1:])


def extrapolated_orders(orders) -> np.ndarray:
    """2 p(h/2) - p(h) of successive observed orders (axis 0): the Richardson-extrapolated
    order of every triple of grids, n + O(h^2)."""
    p = np.asarray(orders, float)
    return 2.0 * p[1:] - p[:-1]


def next_term_bound(rho: float = RESOLVED) -> float:
    """The bound 9 rho^2 / (16 ln 2) on |p_ex - n| from the neglected b h^2 / 2, on a
    coarsest grid where the expansion's terms fall by ``rho``."""
    return 9.0 * rho**2 / (16.0 * np.log(2.0))


def order_deviation_bound(rho: float) -> float:
    """The largest |p(h) - n| of one observed order on a grid h where the error expansion's
    terms fall by ``rho`` (|D| h <= rho, |E| h^2 <= rho^2), from the exact
    p(h) - n = log2((1 + D h + E h^2) / (1 + D h/2 + E h^2/4)), whose extremes lie at the
    corners of that box."""
    def order_deviation(d, e):
        return abs(np.log2((1.0 + d + e) / (1.0 + d / 2.0 + e / 4.0)))

    return float(max(order_deviation(d * rho, e * rho**2) for d in (-1.0, 1.0)
                     for e in (-1.0, 1.0)))


def two_term_fit(h, errors, powers) -> tuple[float, float]:
    """(a, b) of ``e = a h^m + b h^k`` (``powers`` = (m, k)) through two grids' errors."""
    (m, k), h = powers, np.asarray(h, float)
    return tuple(np.linalg.solve(np.array([h**m, h**k]).T, np.asarray(errors, float)))


def two_term_prediction_bound(h1: float, b: float, powers, next_power: float,
                              rho: float = RESOLVED) -> float:
    """Bound on the error with which the fit of :func:`two_term_fit` on h1 and h1/2
    predicts the error at h1/4, from the neglected next term ``c h^next_power``.

    The fit reproduces ``c h^next_power`` on the two grids with some ``a' h^m + b' h^k``
    and misses it at h1/4 by ``F |c| h1^next_power`` (F from the three grids alone); on a
    grid h1 that resolves the expansion the next term is at most ``rho`` times the one
    before it, ``|c| h1^next_power <= rho |b| h1^k``, so the miss is at most
    ``F rho |b| h1^k``.
    """
    m, k = powers
    s = np.array([1.0, 0.5, 0.25])
    a_c, b_c = two_term_fit(s[:2], s[:2] ** next_power, powers)
    miss = abs(s[2] ** next_power - (a_c * s[2] ** m + b_c * s[2] ** k))
    return float(miss * rho * abs(b) * h1**k)
