"""chi, the mean shear's kicks in the relaxation of Eq. 10, as a parameter of the letter form
of ``granular-fv fit`` (docs/physics.md section 5), and the calibrations on the shared rows that
use it (section 4)."""

import json
import tomllib

import numpy as np
import pandas as pd
import pytest
from helpers import ROOT, cli_inprocess

from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    alignment_parameter_form,
    relaxation_parameter_form,
)
from granular_fv.physics.shear_relaxation import SMOLUCHOWSKI_CHI
from granular_fv.problems.homogeneous_shear import HomogeneousShear
from granular_fv.workflows.fit import fit_measurements

PROLATE, B = (0.75, 4.0, 1.4, 0.05), (0.2, -3.5, 2.55)


def kicked_rows(chi: float, form: str) -> pd.DataFrame:
    """Noise-free S, theta of the 0-D problem at prescribed T* spanning 0.08-1.2 (the range
    of the measured rows at e = 0.6 and 0.95), solved by the kernel, not by the fit's
    steady Eq. 10."""
    rows = []
    for r_g in (0.3, 0.5):
        for nu in (0.3, 0.4, 0.5):
            for tstar in (0.08, 0.3, 1.2):
                phi = alignment_parameter_form(np.array([r_g]), PROLATE, PROLATE)[0]
                psi = relaxation_parameter_form(nu, r_g, B)
                o = OrientationParameters(float(phi), float(psi), shear_relaxation=chi,
                                          shear_relaxation_form=form)
                s = HomogeneousShear(Material(2500.0, 1e-3, 0.9, r_g), o, nu, 100.0,
                                     "prescribed", tstar)
                temperature, a5 = s.steady_state()
                d = s.diagnostics(temperature, a5)
                rows.append({"nu": nu, "r_g": r_g, "Tstar": tstar, "S": float(d["S"]),
                             "theta": float(d["theta"])})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("form, chi", [("quadrature", 0.4), ("additive", 0.3)])
def test_chi_is_recovered_from_noise_free_rows(form, chi):
    """Exact data: the least squares (xtol 1e-12) recover chi and the b's to the
    precision of the steady solves (1e-10), here asserted at 1e-6."""
    data = kicked_rows(chi, form)
    result = fit_measurements(data, form="letter", fixed={"a1_prolate": 0.75,
                                                          "a4_prolate": 0.05},
                              free=("chi",), fit_alpha=False, quiet=True,
                              shear_relaxation=form)
    assert result["chi"].value == pytest.approx(chi, rel=1e-6)
    for name, true in zip(("b1", "b2", "b3"), B, strict=True):
        assert result[name].value == pytest.approx(true, rel=1e-6)
    assert result.orientation.shear_relaxation == result["chi"].value
    assert result.orientation.shear_relaxation_form == form


def test_chi_is_held_at_zero_unless_freed():
    data = kicked_rows(0.4, "quadrature")
    result = fit_measurements(data, form="letter", fixed={"a1_prolate": 0.75,
                                                          "a4_prolate": 0.05},
                              fit_alpha=False, quiet=True)
    assert "chi" not in [e.name for e in result.estimates]
    assert result.orientation.shear_relaxation == 0.0
    assert result.stats["all"]["chi2"] > 1.0  # the letter's rate cannot follow the kicks


DATA = [ROOT / "tests" / "data" / "dem_rods_shear.csv",
        ROOT / "tests" / "data" / "dem_rods_shear_e06.csv"]
#: The calibration of docs/physics.md section 4 with chi in place of psi's restitution
#: factor b4: a1, a4 at the caption's values, the damped-rotation exchange, chi and phi's
#: caging freed.
FIX = "a1_prolate=0.75,a4_prolate=0.05,b_G=0,k_R=4,b4=0"
FREE = "b_C,a_R,chi,cage"


def calibrate(out, *extra, fix=FIX, free=FREE):
    proc = cli_inprocess("fit", *DATA, "--form", "letter", "--dissipation", "shape",
                         "--fix", fix, "--free", free, "--no-plots", "-o", out, *extra)
    assert proc.returncode == 0, proc.stderr
    return out


def assert_in_sample_targets(out):
    """The issue's in-sample lines on the ten rows, balance mode: T* within 10 %, S within
    0.05, theta within 3 deg."""
    rows = pd.read_csv(out / "rows.csv")
    assert len(rows) == 10
    assert np.max(np.abs(rows["Tstar_balance_residual"])) < 0.10
    assert np.max(np.abs(rows["S_balance_residual"])) < 0.05
    assert np.max(np.abs(rows["theta_balance_residual"])) < 3.0


def test_calibration_with_chi_meets_the_in_sample_targets(tmp_path):
    """On all ten rows, balance mode: T* within 10 %, S within 0.05 and theta within 3 deg
    (the issue's in-sample targets); the parameters file carries chi and the caging into
    a case."""
    out = calibrate(tmp_path / "fit", "--no-loo", "--no-loro")
    assert_in_sample_targets(out)
    fitted = json.loads((out / "parameters.json").read_text())["parameters"]
    assert fitted["chi"]["value"] > 0.0 and not fitted["chi"]["fixed"]
    case = tomllib.loads((out / "parameters.toml").read_text())["orientation"]
    assert case["shear_relaxation"] == fitted["chi"]["value"]
    assert case["phi_caging"] == fitted["cage"]["value"] > 0.0


def test_hindered_exchange_with_smoluchowski_kicks_predicts_across_restitution(tmp_path):
    """The candidate of docs/physics.md section 4 whose e-dependence is all theory: the
    hindered exchange (a_R = 1, p_R = 1) and the additive kicks with chi = 1/(3 pi^(1/2)),
    fitted on the e = 0.95 rows alone (leave-one-restitution-out), predicts T* at every
    e = 0.6 row within 25 % (the issue's transfer target); the e = 0.6 rows are never in
    the fit that predicts them."""
    out = calibrate(tmp_path / "loro", "--no-loo", "--loro", "--shear-relaxation", "additive",
                    fix="a1_prolate=0.75,a4_prolate=0.05,b_G=0,b4=0,c=0,k=2,p_R=1,a_R=1,"
                        f"chi={float(SMOLUCHOWSKI_CHI)!r}", free="b_C,c_R,k_R,cage")
    loro = pd.read_csv(out / "leave_restitution_out.csv")
    predicted = loro[loro["e_n"] == 0.6]
    assert len(predicted) == 4 and predicted["Tstar_balance_error"].notna().all()
    assert np.max(np.abs(predicted["Tstar_balance_error"])) < 0.25


@pytest.mark.slow
def test_calibration_with_chi_leave_one_out(tmp_path):
    """Each row predicted by the calibration on the other nine (the row is never in the fit
    that predicts it): T* within 15 % and S within 0.06 (the issue's leave-one-out
    targets)."""
    out = calibrate(tmp_path / "loo", "--loo", "--no-loro")
    loo = pd.read_csv(out / "leave_one_out.csv")
    assert len(loo) == 10 and "failed" not in loo
    assert np.max(np.abs(loo["Tstar_balance_error"])) < 0.15
    assert np.max(np.abs(loo["S_balance_error"])) < 0.06


#: The calibration of docs/physics.md section 4 that meets the three lines: the exchange
#: lost by caged grains only (q_R = 1) with the switch's group b_C |r_g|^2 G (m_C = 2), the
#: exchange growing as |r_g|^3, the additive kicks at the Smoluchowski chi and psi's factor
#: b4 (1 - e^2) (fitted on two restitutions, held at 0 on one); c_R, b_C and the caging freed.
CAGED = dict(fix="a1_prolate=0.75,a4_prolate=0.05,b_G=0,k_R=3,q_R=1,m_C=2,"
                 f"chi={float(SMOLUCHOWSKI_CHI)!r}", free="b_C,c_R,cage")


def calibrate_caged(out, *extra):
    return calibrate(out, "--shear-relaxation", "additive", *extra, **CAGED)


def test_caged_exchange_calibration_meets_the_in_sample_targets(tmp_path):
    """On all ten rows, balance mode: T* within 10 %, S within 0.05, theta within 3 deg."""
    out = calibrate_caged(tmp_path / "fit", "--no-loo", "--no-loro")
    assert_in_sample_targets(out)
    case = tomllib.loads((out / "parameters.toml").read_text())["temperature"]
    assert case["dissipation"][9:] == [1.0, 2.0]  # q_R, m_C into a case


def test_caged_exchange_predicts_across_restitution(tmp_path):
    """The same command fitted on the e = 0.95 rows alone (leave-one-restitution-out: b4 is
    held at 0 there, c_R, b_C, c, k are fitted) predicts T* at every e = 0.6 row within 25 %;
    the e = 0.6 rows are never in the fit that predicts them."""
    out = calibrate_caged(tmp_path / "loro", "--no-loo", "--loro")
    loro = pd.read_csv(out / "leave_restitution_out.csv")
    predicted = loro[loro["e_n"] == 0.6]
    assert len(predicted) == 4 and predicted["Tstar_balance_error"].notna().all()
    assert np.max(np.abs(predicted["Tstar_balance_error"])) < 0.25


def test_caged_exchange_leave_one_out(tmp_path):
    """Each row predicted by the calibration on the other nine: T* within 15 %, S within
    0.06 (ten refits, about 7 s: the one check of this line for this calibration)."""
    out = calibrate_caged(tmp_path / "loo", "--loo", "--no-loro")
    loo = pd.read_csv(out / "leave_one_out.csv")
    assert len(loo) == 10 and "failed" not in loo
    assert np.max(np.abs(loo["Tstar_balance_error"])) < 0.15
    assert np.max(np.abs(loo["S_balance_error"])) < 0.06
