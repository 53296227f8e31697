"""The two-temperature form of the rotational exchange and its calibration.

F = 1 + c |r_g|^k (...) + c_R |r_g|^k_R (1 + e)^2 s^p_R / (1 - e^2 + a_R (1 + e)^2 s),
s = 1/(1 + (b_C |r_g| G)^4) (docs/physics.md section 4, "Two temperatures"): checked against
the steady two-temperature balance solved as a linear system, a hand value, the limits
a_R -> 0 (cold rotations) and e -> 1 (equipartition), Richardson differences of its slope in
nu, the share q_R lost by caged grains only (two populations of the same balance) with the
switch's group b_C |r_g|^m_C G, the sphere limit, the case keys, a steady homogeneous case,
and the calibration on the shared rows (in sample; leave-one-out is the slow check).
"""

import json

import numpy as np
import pandas as pd
import pytest
from helpers import CASES, ROOT, cli_inprocess
from scipy.optimize import brentq

from granular_fv import load_case
from granular_fv.io.case import CaseError
from granular_fv.physics import closures
from granular_fv.physics.energy_closure import CAGE_POWER, EnergyClosure
from granular_fv.physics.material import Material
from granular_fv.problems.homogeneous_shear import HomogeneousShearProblem

DATA = [ROOT / "tests" / "data" / "dem_rods_shear.csv",
        ROOT / "tests" / "data" / "dem_rods_shear_e06.csv"]
#: The calibration of docs/physics.md section 4 ("Two temperatures"): a1, a4 at the caption's
#: values, the gradual fading off, the exchange growing as |r_g|^4; b_C and a_R freed.
FIX = "a1_prolate=0.75,a4_prolate=0.05,b_G=0,k_R=4"
FREE = "b_C,a_R"


def exchange_only(c_r, k_r, b_c, a_r, p_r, e):
    return EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, c_r, b_c, k_r, a_r, p_r, restitution=e)


def two_temperature_excess(x0, f0, s, p, e):
    """F - 1 of the steady two-temperature balance, solved as a linear system.

    Per collision, in units of the spheres' translational loss (1 - e^2) T: the
    translation is fed by the shear (P), loses (1 - e^2) T and X (T - T_r) to the
    rotations, X = x0 (1 + e)^2 s^p; the rotations lose D_r T_r, D_r = (1 - e^2) f0 s^(p-1).
    F = (P - (1 - e^2) T)/((1 - e^2) T) + 1 at the steady (T, T_r)."""
    x = x0 * (1 + e) ** 2 * s**p
    d_r = (1 - e * e) * f0 * s ** (p - 1)
    loss = 1 - e * e
    production = 1.0
    matrix = np.array([[loss + x, -x], [-x, x + d_r]])
    temperature, _ = np.linalg.solve(matrix, [production, 0.0])
    return (production - loss * temperature) / (loss * temperature)


@pytest.mark.parametrize("p_r", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("e", [0.6, 0.95])
def test_exchange_is_the_steady_two_temperature_balance(e, p_r):
    """x0 = c_R |r_g|^k_R and f0 = x0/a_R: the closure's term is the translational excess
    of the steady balance of T and T_r, at a dilute and a dense point."""
    c_r, k_r, b_c, a_r, r_g = 0.3, 4.0, 0.7, 0.2, 0.5
    closure = exchange_only(c_r, k_r, b_c, a_r, p_r, e)
    x0 = c_r * r_g**k_r
    for nu in (0.3, 0.5):
        g = nu * closures.radial_distribution(nu)
        s = 1 / (1 + (b_c * r_g * g) ** CAGE_POWER)
        expected = two_temperature_excess(x0, x0 / a_r, s, p_r, e)
        assert closure.factor(nu, r_g) - 1 == pytest.approx(expected, rel=1e-12)


def test_exchange_by_hand():
    """b_C = 0 (s = 1): 0.3 * 0.5^2 * 1.6^2 / (1 - 0.36 + 0.5 * 1.6^2) = 0.1 exactly."""
    closure = exchange_only(0.3, 2.0, 0.0, 0.5, 1.0, 0.6)
    assert closure.factor(0.4, 0.5) - 1 == pytest.approx(0.1, rel=1e-14)
    assert closure.factor(0.4, -0.5) == closure.factor(0.4, 0.5)  # even in r_g


def test_exchange_limits():
    """a_R -> 0: the cold-rotation form c_R |r_g|^k_R (1 + e)/(1 - e), to O(a_R);
    e -> 1 with a_R > 0: c_R |r_g|^k_R s^(p_R - 1)/a_R (T_r -> T), to O(1 - e)."""
    nu, r_g, b_c, p_r = 0.45, 0.5, 0.7, 0.5
    g = nu * closures.radial_distribution(nu)
    s = 1 / (1 + (b_c * r_g * g) ** CAGE_POWER)
    cold = 0.3 * r_g**4 * 1.6 / 0.4 * s**p_r
    small = exchange_only(0.3, 4.0, b_c, 1e-9, p_r, 0.6).factor(nu, r_g) - 1
    assert small == pytest.approx(cold, rel=1e-8)
    near_one = exchange_only(0.3, 4.0, b_c, 0.2, p_r, 1 - 1e-9).factor(nu, r_g) - 1
    assert near_one == pytest.approx(0.3 * r_g**4 * s ** (p_r - 1) / 0.2, rel=1e-8)
    # a_R = p_R = 0 is the cold-rotation form itself, bit for bit
    plain = EnergyClosure("shape", 2.0, 1.5, 0.0, 0.0, 0.3, b_c, 4.0, restitution=0.6)
    zero = EnergyClosure("shape", 2.0, 1.5, 0.0, 0.0, 0.3, b_c, 4.0, 0.0, 0.0,
                         restitution=0.6)
    assert np.array_equal(plain.factor_slopes(np.array([0.3, 0.5]), r_g),
                          zero.factor_slopes(np.array([0.3, 0.5]), r_g))
    assert zero.factor(nu, r_g) - plain.factor(nu, r_g) == 0.0


def richardson(f, x, h):
    """Twice Richardson-extrapolated central difference of f at x."""
    d = [(f(x + t) - f(x - t)) / (2 * t) for t in (h, h / 2, h / 4)]
    d1 = [(4 * d[1] - d[0]) / 3, (4 * d[2] - d[1]) / 3]
    return (16 * d1[1] - d1[0]) / 15


@pytest.mark.parametrize("p_r", [0.0, 0.4, 1.0])
@pytest.mark.parametrize("nu", [0.3, 0.41, 0.55])
def test_exchange_slope_against_differences(nu, p_r):
    """dF/dnu with both excesses and the switch on the exchange, 1e-8 relative."""
    closure = EnergyClosure("shape", 1.1, 0.3, 0.0, 0.0, 0.4, 0.69, 4.0, 0.05, p_r,
                            restitution=0.95)
    _, slope, _ = closure.factor_slopes(nu, 0.5)
    h = 1e-3 * min(abs(nu - 0.4), 0.05)
    assert slope == pytest.approx(richardson(lambda x: closure.factor(x, 0.5), nu, h),
                                  rel=1e-8)


def caged(c_r, k_r, b_c, q_r, m_c, e, a_r=0.0, p_r=0.0):
    return EnergyClosure("shape", 0.0, 2.0, 0.0, 0.0, c_r, b_c, k_r, a_r, p_r, q_r, m_c,
                         restitution=e)


@pytest.mark.parametrize("e", [0.6, 0.95])
def test_caged_exchange_is_two_populations(e):
    """q_R = 1: a share s of the collisions between free grains, whose rotations lose nothing
    of their own and give the exchange back (D_r -> 0), a share 1 - s between caged grains,
    whose rotations lose all of it (D_r -> infinity): the steady two-temperature balance of
    each population, weighted by its share, is the closure's term (1e-7: the two limits are
    taken at D_r/X = 1e-9 and 1e9)."""
    c_r, k_r, b_c, r_g = 0.2, 3.0, 2.3, 0.5
    x0 = c_r * r_g**k_r
    for nu in (0.3, 0.45, 0.55):
        g = nu * closures.radial_distribution(nu)
        s = 1 / (1 + (b_c * r_g**2 * g) ** CAGE_POWER)
        free = two_temperature_excess(x0, 1e-9 * x0, 1.0, 0.0, e)
        locked = two_temperature_excess(x0, 1e9 * x0, 1.0, 0.0, e)
        expected = s * free + (1 - s) * locked
        assert caged(c_r, k_r, b_c, 1.0, 2.0, e).factor(nu, r_g) - 1 == pytest.approx(
            expected, rel=1e-7)


def test_caged_exchange_by_hand():
    """r_g = 0.5, b_C = 2, m_C = 2 at G = 2 (b_C |r_g|^2 G = 1, s = 1/2), e = 0.6:
    0.2 * 0.5^3 * 4 * (1 - 0.5 s) = 0.075 with q_R = 0.5; and with a_R = 0.25, p_R = 1:
    0.2 * 0.5^3 * 2.56 * 0.5 * 0.75 / (0.64 + 0.25 * 2.56 * 0.5) = 0.025."""
    nu = brentq(lambda x: x * closures.radial_distribution(x) - 2.0, 0.2, 0.6)
    assert caged(0.2, 3.0, 2.0, 0.5, 2.0, 0.6).factor(nu, 0.5) - 1 == pytest.approx(
        0.075, rel=1e-12)
    assert caged(0.2, 3.0, 2.0, 0.5, 2.0, 0.6, 0.25, 1.0).factor(nu, 0.5) - 1 == \
        pytest.approx(0.025, rel=1e-12)
    assert caged(0.2, 3.0, 2.0, 1.0, 2.0, 0.6).factor(1e-9, 0.5) - 1 < 1e-30  # dilute: none


def test_caged_exchange_defaults_are_the_closure_without_them():
    """q_R = 0 and m_C = 1, given or not, leave F and its slopes the same, bit for bit;
    spheres stay the sphere closure."""
    nu, r_g = np.array([0.3, 0.45, 0.55]), 0.5
    plain = EnergyClosure("shape", 2.0, 1.5, 0.1, 0.0, 0.3, 0.7, 4.0, 0.05, 0.5,
                          restitution=0.6)
    given = EnergyClosure("shape", 2.0, 1.5, 0.1, 0.0, 0.3, 0.7, 4.0, 0.05, 0.5, 0.0, 1.0,
                          restitution=0.6)
    assert np.array_equal(plain.factor_slopes(nu, r_g), given.factor_slopes(nu, r_g))
    assert caged(0.2, 3.0, 2.0, 1.0, 2.0, 0.6).is_sphere(0.0)


@pytest.mark.parametrize("q_r, a_r, p_r", [(1.0, 0.0, 0.0), (0.5, 0.05, 0.4)])
@pytest.mark.parametrize("nu", [0.3, 0.41, 0.55])
def test_caged_exchange_slope_against_differences(nu, q_r, a_r, p_r):
    """dF/dnu with both excesses, the caged share and m_C = 2, 1e-8 relative."""
    closure = EnergyClosure("shape", 3.9, 1.3, 0.0, 0.0, 0.2, 2.26, 3.0, a_r, p_r, q_r, 2.0,
                            restitution=0.6)
    _, slope, _ = closure.factor_slopes(nu, 0.5)
    h = 1e-3 * min(abs(nu - 0.4), 0.05)
    assert slope == pytest.approx(richardson(lambda x: closure.factor(x, 0.5), nu, h),
                                  rel=1e-8)


def test_spheres_are_the_sphere_closure():
    closure = EnergyClosure("shape", 1.0, 2.0, 0.0, 0.0, 0.3, 0.7, 4.0, 0.2, 1.0,
                            restitution=0.6)
    m = Material(2500.0, 1e-3, 0.6, 0.0)
    c = closures.kinetic_coefficients(np.array([0.4]), 0.5, m)
    a5 = np.array([[1 / 3], [1 / 3], [0.0], [0.0], [0.0]])
    assert closure.is_sphere(0.0)
    assert closure.dissipation(c, np.array([0.4]), a5, 0.0, m.nu_c) is c["dissipation"]


def test_case_keys_of_the_two_temperature_exchange():
    base = CASES / "homogeneous_shear.toml"
    values = [1.0, 0.3, 0.0, 0.0, 0.4, 0.69, 4.0, 0.05, 0.5]
    case = load_case(base, {"temperature.dissipation": values})
    assert case.energy_closure_model() == EnergyClosure(
        "shape", *values, restitution=case.material.restitution)
    caged_values = values[:7] + [0.0, 0.0, 1.0, 2.0]  # q_R = 1, m_C = 2
    case = load_case(base, {"temperature.dissipation": caged_values})
    assert case.energy_closure_model() == EnergyClosure(
        "shape", *caged_values, restitution=case.material.restitution)
    assert case.energy_closure_model().caged_exchange == 1.0
    assert case.energy_closure_model().cage_exponent == 2.0
    for bad, why in ((values[:7] + [-0.1], "a_R = -0.1 must be in [0, inf)"),
                     (values[:8] + [1.5], "p_R = 1.5 must be in [0, 1]"),
                     (values + [1.0, 1.0, 1.0], "1 to 11 numbers")):
        with pytest.raises(CaseError, match="temperature.dissipation") as err:
            load_case(base, {"temperature.dissipation": bad})
        assert why in str(err.value)


def test_case_with_the_two_temperature_exchange_balances():
    """Steady homogeneous balance mode at e = 0.6: production = Gamma_s F, F by hand."""
    e, r_g, nu = 0.6, 0.5, 0.45
    values = [1.0, 0.3, 0.0, 0.0, 0.4, 0.69, 4.0, 0.05, 0.5]
    case = load_case(CASES / "homogeneous_shear.toml", {
        "temperature.dissipation": values, "material.restitution": e,
        "material.aspect_ratio": r_g, "flow.nu": nu, "run.method": "steady"})
    solver = HomogeneousShearProblem(case).solver()
    temperature, a5 = solver.steady_state()
    out = {k: float(v) for k, v in solver.diagnostics(temperature, a5).items()}
    g = nu * closures.radial_distribution(nu, case.material.nu_c)
    s = 1 / (1 + (0.69 * r_g * g) ** 4)
    f = (1 + 1.0 * r_g**0.3 * s
         + 0.4 * r_g**4 * (1 + e) ** 2 * s**0.5 / (1 - e * e + 0.05 * (1 + e) ** 2 * s))
    sphere = closures.kinetic_coefficients(nu, temperature, case.material_model())
    assert out["dissipation"] == pytest.approx(f * sphere["dissipation"], rel=1e-12)
    assert out["production"] == pytest.approx(out["dissipation"], rel=1e-9)


def fit(out, *extra):
    proc = cli_inprocess("fit", *DATA, "--form", "letter", "--dissipation", "shape",
                         "--fix", FIX, "--free", FREE, "--no-plots", "-o", out, *extra)
    assert proc.returncode == 0, proc.stderr
    return out


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    return fit(tmp_path_factory.mktemp("fit2t"), "--no-loo", "--no-loro")


def test_two_temperature_calibration_meets_the_in_sample_targets(calibration):
    """Calibrated on all ten rows, balance mode reproduces every row with T* within 10 % and
    S within 0.05 (the issue's in-sample targets; theta is limited by phi, psi)."""
    rows = pd.read_csv(calibration / "rows.csv")
    assert len(rows) == 10
    assert np.max(np.abs(rows["Tstar_balance_residual"])) < 0.10
    assert np.max(np.abs(rows["S_balance_residual"])) < 0.05
    fitted = json.loads((calibration / "parameters.json").read_text())["parameters"]
    assert not fitted["a_R"]["fixed"] and fitted["p_R"]["fixed"]
    assert "a_R" in (calibration / "parameters.toml").read_text()


@pytest.mark.slow
def test_two_temperature_calibration_leave_one_out(tmp_path):
    """Each row predicted by the calibration on the other nine: T* within 15 % (the issue's
    leave-one-out target)."""
    out = fit(tmp_path / "loo", "--loo", "--no-loro")
    loo = pd.read_csv(out / "leave_one_out.csv")
    assert len(loo) == 10 and "failed" not in loo
    assert np.max(np.abs(loo["Tstar_balance_error"])) < 0.15
