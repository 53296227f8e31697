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


@pytest.mark.parametrize("slopes", ["cells", "face_mean"])
def test_smoothing_cell_slopes_are_the_jacobian_of_the_compact_pressure_difference(slopes):
    """The extended chute's start (200 cells): nu falls from 0.62 to 1e-4 over about ten
    cells at its surface, so p = rho_p T f1(nu) changes within a cell there.  With G set so
    that the smoothing's drive dp/dy|compact - mean G vanishes on every face, the lagged
    slopes of the smoothing coefficient (c, the upwind ratio) multiply zero, and the mass
    rows' nu and T columns are the Jacobian of the compact difference of p and of the
    advective flux: with ``solver.smoothing_slopes = "cells"`` they match central
    differences to their error (a step of 1e-6 of the cell's own value: O(1e-12)
    truncation, eps/1e-6 = 2e-10 round-off times the ratio of the fluxes to their slopes,
    below 1e3), with the face means of the slopes they miss them by O(1) at the surface."""
    from granular_fv.numerics.fields import DPDY, NU, TEMP

    case = load_case(CASES / "chute_extended.toml", {"solver.smoothing_slopes": slopes,
                                                     "solver.smoothing_upwind": "velocity",
                                                     "output.progress": 0.0})
    sim = simulation_from_case(case, quiet=True)
    engine, n = sim.engine, case.grid.ny
    q = np.array(engine.state)
    g = engine.geometry
    p = engine.iterate(q, 0.0).cell_closures["pressure"]
    compact = np.diff(p) / np.diff(g.y)  # dp/dy on the interior faces
    q[DPDY, 0] = compact[0]
    for i, slope in enumerate(compact):  # the face means of G equal the compact dp/dy
        q[DPDY, i + 1] = 2.0 * slope - q[DPDY, i]
    engine.set_state(q)
    engine.q.updateOld()
    dt, x0 = 0.01, q.ravel()
    surface = np.flatnonzero((q[NU] < 0.5) & (q[NU] > 1e-4))
    assert len(surface) >= 5
    _, matrix = residual_and_matrix(engine, x0, dt)
    matrix = matrix.toarray()
    rows = NU * n + np.arange(n)
    worst = 0.0
    for col in (NU, TEMP):
        for k in col * n + surface:
            step = np.zeros_like(x0)
            step[k] = 1e-6 * x0[k]  # relative to the cell's own nu or T (nu ~ 1e-4 here)
            jac = (residual_and_matrix(engine, x0 + step, dt)[0][rows]
                   - residual_and_matrix(engine, x0 - step, dt)[0][rows]) / (2 * step[k])
            size = np.max(np.abs(jac))
            worst = max(worst, np.max(np.abs(jac - matrix[rows, k])) / size)
    if slopes == "cells":
        assert worst < 1e-6, worst
    else:
        assert worst > 0.1, worst
