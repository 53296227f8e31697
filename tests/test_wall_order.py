"""Johnson-Jackson walls against an independent steady solution (tests/steady_reference.py).

The sphere Couette cell of scripts/wall_order.py (alpha = 0, r_g = 0, nu = 0.5,
e_n = 0.95, nu_c = 0.63, H = 0.05 m, U = 2.5 m/s, phi_w = 0.5, e_w = 0.9) at 100, 200
and 400 cells.  The wall closures are evaluated with wall-face values
(model/boundaries.py), so the wall shear stress converges at second order (measured
1.99, 2.03); the wall slip (1.80, 1.72) and the wall temperature (1.90, 1.84) converge
at slightly less than second order (1.62 and 1.72 from 800 to 1600 cells: a
sub-second-order part of the interior solution, docs/numerics.md "Walls").  Before, all
three converged at first order (0.8-1.3).
"""

import sys

import numpy as np
import pytest
from helpers import ROOT

sys.path.insert(0, str(ROOT / "scripts"))
from steady_reference import couette_reference  # noqa: E402
from wall_order import (  # noqa: E402
    HEIGHT,
    MATERIAL,
    NU_MEAN,
    QUANTITIES,
    SPECULARITY,
    WALL_RESTITUTION,
    WALL_SPEED,
    engine_walls,
)


@pytest.fixture(scope="module")
def errors(tmp_path_factory):
    ref = couette_reference(MATERIAL, NU_MEAN, HEIGHT, WALL_SPEED, SPECULARITY,
                            WALL_RESTITUTION)
    work = tmp_path_factory.mktemp("walls")
    out = {}
    for cells in (100, 200, 400):
        walls = engine_walls(cells, work, None)
        out[cells] = {name: float(np.max(np.abs(np.abs(walls[name]) / np.abs(ref[key]) - 1)))
                      for name, key in QUANTITIES.items()}
    return out


def orders(errors, name):
    e = [errors[n][name] for n in (100, 200, 400)]
    return np.log2(np.array(e[:-1]) / np.array(e[1:]))


def test_wall_shear_stress_is_second_order(errors):
    assert np.all(orders(errors, "wall_shear_stress") > 1.9)
    assert errors[200]["wall_shear_stress"] < 5e-5


def test_wall_slip_and_temperature_converge_near_second_order(errors):
    assert np.all(orders(errors, "wall_slip_velocity") > 1.65)
    assert np.all(orders(errors, "wall_temperature") > 1.8)
    assert errors[200]["wall_slip_velocity"] < 1e-3
    assert errors[200]["wall_temperature"] < 2e-3
