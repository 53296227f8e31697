"""The engine's discrete operator against the pointwise balance laws.

:func:`granular_fv.physics.balance.rates` is the one pointwise statement of the
balance laws (the 0-D problem and the manufactured source use it too).  Here
the engine's steady residual (its assembled matrix without the transient term,
applied to a smooth state) is compared, cell by cell, with
``-conserved_weights * rates`` of the same state: the two must agree to the
truncation error of the discretisation, second order inside the domain (the
consistency check of py-pde's ``check_rhs_consistency``).  Every term is
active: the manufactured state is non-trivial in all nine fields, alpha != 0,
the fits for phi and psi, gravity, e < 1.
"""

from dataclasses import replace

import numpy as np
import pytest

from granular_fv.model.engine import Engine
from granular_fv.numerics.fields import A_ROWS, DPDY, NF
from granular_fv.physics import balance
from granular_fv.physics.energy_closure import SPHERE
from granular_fv.verification.manufactured import (
    VERIFICATION_GRAVITY,
    VERIFICATION_MATERIAL,
    VERIFICATION_ORIENTATION,
    ManufacturedSource,
    ManufacturedState,
    verification_engine,
)

STATE = ManufacturedState()


def residual_errors(n: int, energy_closure=SPHERE,
                    orientation=VERIFICATION_ORIENTATION) -> tuple[np.ndarray, np.ndarray]:
    """|discrete steady residual + W rates| (9, n) per unit volume, and each row's scale,
    for the engine and the pointwise law with the same energy closure."""
    reference = verification_engine(n, STATE)  # walls carrying the exact wall data
    engine = Engine(VERIFICATION_MATERIAL, orientation, n, STATE.height,
                    tuple(b.condition for b in reference.boundaries), VERIFICATION_GRAVITY,
                    energy_closure=energy_closure)
    q = reference.state
    engine.set_state(q)
    engine.q.updateOld()
    engine.assemble(q, 0.0, None)
    matrix, rhs = engine.equation.linear_system(engine.q.old.value, None)
    residual = (matrix @ q.ravel() - rhs).reshape(NF, n) / engine.geometry.dy
    y = engine.geometry.y
    exact_q, exact_dq, _ = STATE.fields(y, 0.0)
    source = ManufacturedSource(STATE, VERIFICATION_MATERIAL, VERIFICATION_ORIENTATION,
                                VERIFICATION_GRAVITY)
    rates = balance.rates(exact_q, exact_dq, source.flux_divergence(y, 0.0),
                          VERIFICATION_MATERIAL, orientation,
                          VERIFICATION_GRAVITY, energy_closure=energy_closure)
    expected = -balance.conserved_weights(exact_q, VERIFICATION_MATERIAL) * rates
    error = np.abs(residual[:DPDY] - expected)
    return error, np.max(np.abs(expected), axis=1)


@pytest.fixture(scope="module")
def errors():
    return {n: residual_errors(n) for n in (40, 80, 160)}


def test_residual_is_the_pointwise_balance_to_second_order_inside(errors):
    """Away from the walls (a tenth of the gap at each side) every row's residual
    error falls as dy^2 (measured orders 1.97-2.10 from 80 to 160 cells)."""
    inner = {n: np.max(e[:, n // 10:-(n // 10)], axis=1) / s for n, (e, s) in errors.items()}
    order = np.log2(inner[80] / inner[160])
    assert np.all(order > 1.9), order
    assert np.all(inner[160] < 1e-3), inner[160]


def test_wall_cells_are_consistent(errors):
    """In the wall cells the residual times dy, the error of the wall-face flux, falls at
    least as dy (the half-cell wall gradients are first order; the solutions stay second
    order, tests/test_engine_mms.py).  Measured orders 80 -> 160: 0.87 (T at a fixed-T
    wall) to 3.0."""
    flux = {n: np.max(e[:, [0, -1]], axis=1) / (s * n) for n, (e, s) in errors.items()}
    order = np.log2(flux[80] / flux[160])
    assert np.all(order > 0.8), order


def test_shear_kicks_in_the_residual_to_second_order_inside():
    """With the mean shear's kicks in Eq. 10 (chi > 0, physics/shear_relaxation.py) the
    A rows still follow the pointwise law to second order inside the domain."""
    kicked = replace(VERIFICATION_ORIENTATION, shear_relaxation=0.5)
    inner = {}
    for n in (80, 160):
        e, s = residual_errors(n, orientation=kicked)
        inner[n] = np.max(e[A_ROWS, n // 10:-(n // 10)], axis=1) / s[A_ROWS]
    order = np.log2(inner[80] / inner[160])
    assert np.all(order > 1.9), order
