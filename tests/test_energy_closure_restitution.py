"""The rotational-exchange term of the energy closure and its calibration across restitution.

F = 1 + c |r_g|^k (1 - b_S S)/(1 + b_G G) + c_R r_g^2 (1 + e)/(1 - e) (docs/physics.md
section 4): the exchange part of Gamma is c_R r_g^2 12 (1 + e)^2 nu G rho_p T^(3/2)/(sqrt(pi) d),
checked against that hand formula; spheres and c = c_R = 0 give the sphere closure itself;
the calibration on both shared restitutions in one command reports leave-one-restitution-out.
"""

import json

import numpy as np
import pandas as pd
import pytest
from helpers import CASES, ROOT, cli_inprocess

from granular_fv import load_case
from granular_fv.physics import closures
from granular_fv.physics.energy_closure import SPHERE, EnergyClosure
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    relaxation_parameter_fit,
    relaxation_parameter_form,
    relaxation_parameter_form_derivative,
)
from granular_fv.problems.homogeneous_shear import HomogeneousShearProblem
from granular_fv.workflows.fit import fit_measurements, read_measurements, read_tables

DATA = [ROOT / "tests" / "data" / "dem_rods_shear.csv",
        ROOT / "tests" / "data" / "dem_rods_shear_e06.csv"]
#: The calibration across restitution of docs/physics.md section 4 ("Across restitution"):
#: a1, a4 at the caption's values (two shapes fix two a's), the gradual density fading off
#: (the dense-limit switch b_C, freed, carries it), the exchange growing as |r_g|^4.
FIX = "a1_prolate=0.75,a4_prolate=0.05,b_G=0,k_R=4"


@pytest.mark.parametrize("e", [0.6, 0.95])
def test_exchange_dissipation_is_the_squared_impulse_law(e):
    nu, temp, r_g, c_r = np.array([0.3, 0.45]), 0.7, 0.5, 0.08
    m = Material(2500.0, 1e-3, e, r_g)
    coefficients = closures.kinetic_coefficients(nu, temp, m)
    closure = EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, c_r).for_restitution(e)
    a5 = np.tile([1 / 3, 1 / 3, 0.0, 0.0, 0.0], (2, 1)).T
    gamma = closure.dissipation(coefficients, nu, a5, r_g, m.nu_c)
    g = nu * closures.radial_distribution(nu, m.nu_c)
    exchange = c_r * r_g**2 * 12 * (1 + e) ** 2 * nu * g * m.density * temp**1.5 / (
        np.sqrt(np.pi) * m.diameter)
    assert gamma == pytest.approx(coefficients["dissipation"] + exchange, rel=1e-12)
    # with the (1 - e^2) excess too: the two parts add
    both = EnergyClosure("shape", 3.0, 1.5, 0.4, 0.0, c_r, restitution=e)
    shape_only = EnergyClosure("shape", 3.0, 1.5, 0.4)
    assert both.dissipation(coefficients, nu, a5, r_g, m.nu_c) == pytest.approx(
        shape_only.dissipation(coefficients, nu, a5, r_g, m.nu_c) + exchange, rel=1e-12)


def test_exchange_exponent_by_hand():
    """c_R |r_g|^k_R (1 + e)/(1 - e): k_R = 2 (the default) is the small-kappa law r_g^2;
    another k_R scales the two shapes' exchange by (r_1/r_2)^k_R."""
    e = 0.6
    default = EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, 0.3, restitution=e)
    steep = EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, 0.3, 0.0, 4.0, restitution=e)
    for r_g in (1 / 3, -0.5):
        assert default.factor(0.4, r_g) - 1 == pytest.approx(0.3 * r_g**2 * 4.0, rel=1e-14)
        assert steep.factor(0.4, r_g) - 1 == pytest.approx(0.3 * r_g**4 * 4.0, rel=1e-14)


def test_exchange_has_no_nu_or_alignment_slope_of_its_own():
    e, r_g = 0.7, 0.4
    with_exchange = EnergyClosure("shape", 3.0, 1.5, 0.4, 0.5, 0.1, restitution=e)
    without = EnergyClosure("shape", 3.0, 1.5, 0.4, 0.5)
    f1, dn1, ds1 = with_exchange.factor_slopes(0.4, r_g, 0.3)
    f0, dn0, ds0 = without.factor_slopes(0.4, r_g, 0.3)
    assert f1 - f0 == pytest.approx(0.1 * r_g**2 * (1 + e) / (1 - e), rel=1e-14)
    assert dn1 == dn0 and ds1 == ds0


def test_spheres_and_the_closure_off_are_the_sphere_closure():
    m = Material(2500.0, 1e-3, 0.6, 0.0)
    c = closures.kinetic_coefficients(np.array([0.4]), 0.5, m)
    a5 = np.array([[1 / 3], [1 / 3], [0.0], [0.0], [0.0]])
    for closure, r_g in ((EnergyClosure("shape", 3.0, 1.5, 0.4, 0.0, 0.1, restitution=0.6), 0.0),
                         (EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, 0.0), 0.5),
                         (SPHERE, 0.5)):
        assert closure.is_sphere(r_g)
        assert closure.dissipation(c, np.array([0.4]), a5, r_g,
                                   m.nu_c) is c["dissipation"]


def test_psi_form_restitution_factor_by_hand():
    """psi = b1 nu^b2 (1 - |r_g|)^b3 [1 + b4 (1 - e^2)]: by hand; b4 = 0 or three
    coefficients give the caption's form whatever e; b4 != 0 without e is refused."""
    b = (0.39, -3.3, 3.5, 2.0)
    nu, r_g = np.array([0.3, 0.5]), 0.5
    for e in (0.6, 0.95):
        by_hand = 0.39 * nu**-3.3 * 0.5**3.5 * (1 + 2.0 * (1 - e**2))
        assert relaxation_parameter_form(nu, r_g, b, e) == pytest.approx(by_hand, rel=1e-14)
        slope = relaxation_parameter_form_derivative(nu, r_g, b, e)
        assert slope == pytest.approx(-3.3 * by_hand / nu, rel=1e-13)
        params = OrientationParameters(psi_coefficients=b).for_restitution(e)
        assert params.relaxation(nu, r_g) == pytest.approx(by_hand, rel=1e-14)
        assert np.array_equal(relaxation_parameter_form(nu, r_g, b[:3] + (0.0,), e),
                              relaxation_parameter_form(nu, r_g, b[:3]))
    assert np.array_equal(OrientationParameters().relaxation(nu, r_g),
                          relaxation_parameter_fit(nu, r_g))
    with pytest.raises(ValueError, match="needs the grains' restitution"):
        OrientationParameters(psi_coefficients=b).relaxation(nu, r_g)


def test_letter_form_fits_b4_only_across_restitutions():
    """b4 is a parameter of the letter form on rows of two restitutions; on one it is not
    fitted, and holding it there (as the fits of leave-one-restitution-out do) is accepted."""
    one = read_measurements(DATA[0])
    fixed = {"a1_prolate": 0.75, "a4_prolate": 0.05}
    plain = fit_measurements(one, form="letter", fixed=fixed, quiet=True)
    held = fit_measurements(one, form="letter", fixed={**fixed, "b4": 0.0}, quiet=True)
    names = [e.name for e in plain.estimates]
    assert "b4" not in names and names == [e.name for e in held.estimates]
    assert len(held.orientation.psi_coefficients) == 3
    assert np.array_equal(plain.rows["psi"], held.rows["psi"])
    both = read_tables(DATA, 0.67)
    assert "b4" in [e.name for e in fit_measurements(both, form="letter", fixed=fixed,
                                                     quiet=True).estimates]


def test_b4_held_on_one_restitution_enters_psi():
    """On rows of one restitution a held b4 != 0 is not fitted but multiplies psi by
    1 + b4 (1 - e^2) (the factor the fits of leave-one-restitution-out then carry)."""
    one = read_measurements(DATA[0])
    fixed = {"a1_prolate": 0.75, "a4_prolate": 0.05, "b4": 2.0}
    held = fit_measurements(one, form="letter", fixed=fixed, quiet=True)
    b = held.orientation.psi_coefficients
    assert len(b) == 4 and b[3] == 2.0 and held["b4"].fixed
    e = one["e_n"].to_numpy()
    by_hand = b[0] * one["nu"] ** b[1] * (1 - np.abs(one["r_g"])) ** b[2] * (1 + 2.0 * (1 - e**2))
    assert np.allclose(held.rows["psi"], by_hand, rtol=1e-13, atol=0.0)
    at_06 = held.orientation.for_restitution(0.6).relaxation(0.4, 0.5)
    at_095 = held.orientation.for_restitution(0.95).relaxation(0.4, 0.5)
    assert at_06 / at_095 == pytest.approx((1 + 2.0 * 0.64) / (1 + 2.0 * (1 - 0.95**2)),
                                           rel=1e-13)


def test_exchange_needs_a_restitution_below_one():
    closure = EnergyClosure("shape", 1.0, 2.0, 0.0, 0.0, 0.1)
    for e in (None, 1.0):
        with pytest.raises(ValueError, match="needs the grains' restitution"):
            EnergyClosure(**{**closure.__dict__, "restitution": e}).factor(0.4, 0.5)


@pytest.fixture(scope="module")
def two_restitutions(tmp_path_factory):
    """One command on both shared data files: letter form, the closure, and
    leave-one-restitution-out (leave-one-out is its own, slower check)."""
    out = tmp_path_factory.mktemp("fit2e")
    proc = cli_inprocess("fit", *DATA, "--form", "letter", "--dissipation", "shape",
                         "--fix", FIX, "--free", "b_C", "--no-loo", "--no-plots", "-o", out)
    assert proc.returncode == 0, proc.stderr
    return out, proc.stdout


def test_calibration_on_both_restitutions_frees_the_exchange(two_restitutions):
    out, report = two_restitutions
    fitted = json.loads((out / "parameters.json").read_text())
    c_r = fitted["parameters"]["c_R"]
    assert not c_r["fixed"] and c_r["determined"] and c_r["value"] > 2 * c_r["std"]
    rows = pd.read_csv(out / "rows.csv")
    assert sorted(set(rows["e_n"])) == [0.6, 0.95] and len(rows) == 10
    loro = pd.read_csv(out / "leave_restitution_out.csv")
    assert sorted(loro["row"]) == list(range(1, 11))
    assert np.all(np.isfinite(loro["Tstar_balance_error"]))
    assert "leave-one-restitution-out" in report and "e_n = 0.6 predicted" in report


def test_calibration_across_restitution_meets_the_in_sample_targets(two_restitutions):
    """Calibrated on all ten rows, balance mode (no measured T) reproduces every row with T*
    within 10 % and S within 0.05; the restitution factor of psi is determined."""
    out, _ = two_restitutions
    rows = pd.read_csv(out / "rows.csv")
    assert np.max(np.abs(rows["Tstar_balance_residual"])) < 0.10
    assert np.max(np.abs(rows["S_balance_residual"])) < 0.05
    fitted = json.loads((out / "parameters.json").read_text())["parameters"]
    for name in ("b4", "b_C", "c_R"):
        assert fitted[name]["determined"] and fitted[name]["value"] > 2 * fitted[name]["std"]


@pytest.mark.slow
def test_exchange_reduces_the_misfit_across_restitution(two_restitutions, tmp_path):
    """The same fit with c_R held at 0 (the closure proportional to 1 - e^2) leaves a larger
    chi^2 of T* in balance mode: the exchange term carries part of the e-dependence."""
    out, _ = two_restitutions
    proc = cli_inprocess("fit", *DATA, "--form", "letter", "--dissipation", "shape",
                         "--fix", f"{FIX},c_R=0", "--free", "b_C", "--no-loo",
                         "--no-loro", "--no-plots", "-o", tmp_path / "held")
    assert proc.returncode == 0, proc.stderr
    held = json.loads((tmp_path / "held" / "parameters.json").read_text())
    free = json.loads((out / "parameters.json").read_text())
    assert free["stats"]["energy"]["chi2"] < 0.5 * held["stats"]["energy"]["chi2"]


def test_case_with_the_exchange_balances_production_and_dissipation():
    """A homogeneous case with temperature.dissipation = [c, k, b_G, b_S, c_R] at e = 0.6:
    steady balance mode, production = the closure's Gamma = Gamma_s F with F by hand."""
    e, r_g, nu = 0.6, 0.5, 0.4
    case = load_case(CASES / "homogeneous_shear.toml", {
        "temperature.dissipation": [2.0, 1.5, 0.3, 0.0, 0.1], "material.restitution": e,
        "material.aspect_ratio": r_g, "flow.nu": nu, "run.method": "steady"})
    solver = HomogeneousShearProblem(case).solver()
    temperature, a5 = solver.steady_state()
    out = {k: float(v) for k, v in solver.diagnostics(temperature, a5).items()}
    g = nu * closures.radial_distribution(nu, case.material.nu_c)
    f = 1 + 2.0 * r_g**1.5 / (1 + 0.3 * g) + 0.1 * r_g**2 * (1 + e) / (1 - e)
    m = case.material_model()
    sphere = closures.kinetic_coefficients(nu, temperature, m)["dissipation"]
    assert out["dissipation"] == pytest.approx(f * sphere, rel=1e-12)
    assert out["production"] == pytest.approx(out["dissipation"], rel=1e-9)
