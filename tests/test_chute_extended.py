"""The extended-kinetic-theory chute (cases/chute_extended.toml) reaches steady, fully
developed flow with a dense core at the local balance (docs/chute.md, "Extended kinetic
theory: a stable dense core").

On 100 cells (the bundled 200 take about twice as long): the run ends steady; the core's
mean nu is the local-balance root nu_core(beta, e) within 1 % (the contract's bound); the
lid carries at most 0.5 % of the weight; the hold-up is the start's to 1e-12 (round-off of
a sum of 100 cells over the run's steps, far below).
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import CASES

from granular_fv import load_case, open_snapshots, run

#: The contract's bounds: core nu against the root, the lid's share of the weight.
CORE_BOUND, LID_BOUND = 0.01, 0.005
#: Relative change of the hold-up allowed: round-off of the exact-mass step.
HOLDUP_ROUND_OFF = 1e-12


@pytest.mark.slow
def test_the_bundled_extended_chute_reaches_a_steady_core_at_the_local_balance(tmp_path):
    case = load_case(CASES / "chute_extended.toml", {"grid.ny": 100, "output.progress": 0.0})
    result = run(case, tmp_path / "c.h5", quiet=True)
    assert result.status == "steady", result.message
    final = result.final
    assert abs(final["core_nu"] / final["core_nu_reference"] - 1.0) < CORE_BOUND
    assert abs(final["lid_pressure_fraction"]) <= LID_BOUND
    ds = open_snapshots(tmp_path / "c.h5")
    mass = ds["nu"].sum("y").values
    assert np.max(np.abs(mass / mass[0] - 1.0)) < HOLDUP_ROUND_OFF
