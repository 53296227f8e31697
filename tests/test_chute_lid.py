"""The chute's lid rule on real runs (problems/chute.py, problems/chute_monitor.py).

Above the dense band a layer that expands onto the lid has no steady free-surface flow to
reach: the extended chute at 19 degrees (e = 0.95, the bundled 200 cells, a few seconds)
stops accelerating as the lid's share of the weight passes LID_CONTACT, before the
monitor's window could read a trend.  Inside the band the lid is not read; the band's
upper angle is the local balance's (spheres) or the largest friction of the homogeneous
states (oriented grains), and the lid reading of a 2D mesh is that of its columns.
"""

import h5py
import numpy as np
import pytest
from helpers import CASES, cli

from granular_fv import load_case
from granular_fv.physics.chute import extended_dense_branch, steady_band
from granular_fv.problems import problem_for
from granular_fv.problems.chute_balance import (
    SCAN_LOW,
    balanced_volume_fraction,
    core_state,
    dense_band_top,
    homogeneous_state,
)
from granular_fv.problems.chute_monitor import LID_CONTACT, WINDOW

PROLATE = ["material.aspect_ratio=0.6", "material.alpha=1.0"]


def test_the_extended_chute_that_reaches_the_lid_above_the_band_accelerates(tmp_path):
    """19 degrees, above the peak 11.97 degrees: exit 0, status accelerating, a message that
    the layer reached the lid with the share the file's final lid_pressure_fraction holds,
    and the stop within the first window (the lid rule, not the trend over a window)."""
    path = tmp_path / "c.h5"
    res = cli("run", CASES / "chute_extended.toml", "-o", path, "--set",
              "gravity.incline_deg=19", "--set", "output.progress=0")
    assert res.returncode == 0, res.stderr
    case = load_case(CASES / "chute_extended.toml", ["gravity.incline_deg=19"])
    assert extended_dense_branch(case.material.restitution, case.material.nu_c)[0] < 19.0
    with h5py.File(path, "r") as f:
        status, message = f.attrs["status"], f.attrs["status_message"]
        lid, time = f["final"].attrs["lid_pressure_fraction"], f["time"][-1]
    assert status == "accelerating" and "reached the lid" in message
    assert lid > LID_CONTACT
    assert f"{100 * lid:.3g} % of its weight" in message
    depth = case.flow.layer_depth * case.material.diameter
    assert time < WINDOW * np.sqrt(depth / case.gravity.magnitude)


@pytest.mark.parametrize("path, beta, read", [
    ("chute.toml", 12.0, False), ("chute.toml", 12.5, True),
    ("chute_extended.toml", 11.0, False), ("chute_extended.toml", 12.5, True),
    ("chute_extended.toml", -12.5, True)])
def test_the_lid_is_read_above_the_dense_band_only(path, beta, read):
    """The band's top: 12.28 degrees for spheres at e = 0.95, 11.97 with the correlation
    length; the monitor gets the lid reading above it (at either sign of beta) and not
    inside it, where the bundled chutes end steady."""
    case = load_case(CASES / path, [f"gravity.incline_deg={beta}"])
    problem, m = problem_for(case), case.material
    top = (extended_dense_branch(m.restitution, m.nu_c)[0]
           if case.temperature.correlation_length == "extended"
           else steady_band(m.restitution, m.nu_c)[1])
    assert problem.dense_band_top == top
    (monitor,) = problem.callbacks()
    assert (monitor.lid_fraction is not None) == read


def test_the_dense_band_of_oriented_grains_ends_at_the_scan_of_their_friction():
    """Prolate grains with "extended": the friction falls with nu over the scan, so the
    band's top is the friction angle at SCAN_LOW; just below it a core balances, just above
    it none does."""
    case = load_case(CASES / "chute_extended.toml", PROLATE)
    top = dense_band_top(case)
    assert top == pytest.approx(np.degrees(np.arctan(homogeneous_state(SCAN_LOW, case)
                                                     .friction)), rel=1e-12)
    assert np.isfinite(balanced_volume_fraction(core_state(top - 0.05, case), top - 0.05))
    assert np.isnan(balanced_volume_fraction(core_state(top + 0.05, case), top + 0.05))
    assert problem_for(case).dense_band_top == top


def test_the_lid_reading_of_a_2d_mesh_is_that_of_its_columns():
    """An x-uniform 2D chute (no seed) at its start: sigma_yy on the walls is the 1D
    chute's, to round-off."""
    two = load_case(CASES / "chute_2d.toml", ["grid.nx=4", "grid.length=0.08",
                                              "flow.seed_amplitude=0"])
    one = load_case(CASES / "chute.toml")
    sigma = []
    for case in (two, one):
        problem = problem_for(case)
        model = problem.model()
        sigma.append(model.wall_normal_stress(problem.initial_state(model)))
    assert sigma[0] == pytest.approx(sigma[1], rel=1e-12, abs=1e-12 * sigma[1][0])
