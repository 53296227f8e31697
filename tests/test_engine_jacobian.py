"""The sweep matrix against the finite-difference Jacobian of the discrete residual.

With deferred correction a converged sweep solves the nonlinear discrete
equations whatever the matrix; the matrix only sets how fast sweeps converge.
Newton couplings must therefore be close to the true Jacobian: here every
(row field, column field) block agrees with central differences of the
residual to 3 % of the largest entry of its row field (what remains
approximate: the flux form of the velocity-gradient couplings away from the
walls, O(dy slope'/slope), and the smoothing coefficient's dependence on nu and
T), and the exact couplings to round-off.
"""

import numpy as np
import pytest
from helpers import CASES

from granular_fv import load_case
from granular_fv.numerics.fields import ENGINE_FIELDS, NF
from granular_fv.workflows.run import simulation_from_case


def residual_and_matrix(engine, x, dt):
    n = engine.geometry.n
    engine.assemble(x.reshape(NF, n), 1.0, dt)
    matrix, rhs = engine.equation.linear_system(engine.q.old.value, dt)
    return matrix @ x - rhs, matrix


@pytest.mark.parametrize("kicks", [0.0, 0.5], ids=["letter", "shear_kicks"])
def test_matrix_is_the_jacobian_up_to_lagged_couplings(kicks):
    """``kicks``: chi of the relaxation of Eq. 10 (0: the letter's; 0.5: the mean shear's
    kicks, whose L-, T- and nu-slopes the A rows then carry)."""
    n = 24
    case = load_case(CASES / "shear_cell.toml", {"grid.ny": n, "run.max_steps": 8,
                                                 "output.progress": 0.0,
                                                 "orientation.shear_relaxation": kicks})
    sim = simulation_from_case(case, quiet=True)
    sim.run(write_initial=False)  # a state inside the transient: every coupling active
    engine, dt = sim.engine, sim.dt
    engine.q.updateOld()
    x0 = engine.state.ravel()
    _, matrix = residual_and_matrix(engine, x0, dt)
    matrix = matrix.toarray()
    scale = np.repeat(sim.scales, n)
    jac = np.zeros_like(matrix)
    for k in range(NF * n):
        step = np.zeros_like(x0)
        step[k] = 1e-6 * scale[k]
        jac[:, k] = (residual_and_matrix(engine, x0 + step, dt)[0]
                     - residual_and_matrix(engine, x0 - step, dt)[0]) / (2 * step[k])
    error = np.abs(jac - matrix) * scale
    size = np.abs(jac) * scale
    worst = {}
    for i, row in enumerate(ENGINE_FIELDS):
        rows = slice(i * n, (i + 1) * n)
        for j, col in enumerate(ENGINE_FIELDS):
            worst[row, col] = error[rows, j * n:(j + 1) * n].max() / size[rows].max()
    assert max(worst.values()) < 0.03, sorted(worst.items(), key=lambda kv: -kv[1])[:5]
    # exact couplings: the viscous momentum flux in v_x, the mass flux in v_y
    for pair in (("vx", "vx"), ("vy", "vx"), ("nu", "vy")):
        assert worst[pair] < 1e-6, (pair, worst[pair])
    # the stress working in A is exact in the cell; at Johnson-Jackson walls A also moves
    # the slip velocity (through the wall viscosity), which stays lagged
    for col in ("Axx", "Ayy", "Axy"):
        assert worst["T", col] < 0.01, (col, worst["T", col])
    # the production and Eq. 10 in dv_x/dy, the wall cells' one-sided gradient included
    # (interior cells carry an O(dy slope'/slope) error of the flux form)
    for row in ("T", "Axx", "Ayy", "Axy"):
        assert worst[row, "vx"] < 0.03, (row, worst[row, "vx"])
