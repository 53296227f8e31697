"""Steady means steady, and a stalled run stops.

The steady test of a step (its scaled rate of change below run.steady_tol) is
confirmed with the residual of the steady discrete equations
(Engine.steady_rate): a step that merely changed nothing is not a steady state.
A run whose step size collapses stops with exit 3 and the last state on disk.
Reproducers of runs that used to be reported steady with their initial state.
"""

import h5py
from helpers import CASES, cli_inprocess

from granular_fv import load_case, open_snapshots, run


def test_stalled_sweeps_stop_with_exit_3(tmp_path):
    """solver.max_sweeps = 1: each step changes almost nothing; it used to print "steady at
    t = 1.16e-14 s after 1 steps" and write the initial state as the result."""
    out = tmp_path / "stalled.h5"
    res = cli_inprocess("run", CASES / "shear_cell.toml", "-o", out, "--set", "grid.ny=50",
                        "--set", "solver.max_sweeps=1", "--set", "output.progress=0")
    assert res.returncode == 3, res.stderr
    assert "step size collapsed" in res.stderr and "solver.max_sweeps" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1
    assert open_snapshots(out).sizes["time"] >= 1  # the last good state is on disk


def test_steady_runs_record_their_steady_residual(tmp_path):
    case = load_case(CASES / "shear_cell.toml", {"grid.ny": 50, "output.progress": 0.0})
    result = run(case, tmp_path / "cell.h5")
    assert result.status == "steady"
    assert 0.0 <= result.final["steady_residual"] < 100 * case.run.steady_tol  # 1e-10 here
    with h5py.File(tmp_path / "cell.h5", "r") as f:
        assert f.attrs["steady_residual"] == result.final["steady_residual"]
