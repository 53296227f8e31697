"""The fluctuation-energy closure of non-spherical grains and the phi/psi tables.

granular_fv.physics.energy_closure scales the sphere dissipation by
F = 1 + c |r_g|^k (1 - b_S S)/(1 + b_G nu g0) (docs/physics.md section 4).  Checked
here: the sphere limit (off, c = 0, r_g = 0) is exact, the analytic slopes, the engine's
energy row against the pointwise law and its Newton slopes, the shear cell against the
homogeneous solve, the case keys, and the tables of phi and psi (section 5).
"""

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from helpers import CASES, cli_inprocess

from granular_fv import load_case, run
from granular_fv.io.case import CaseError, overrides_from_file
from granular_fv.model.engine import Engine
from granular_fv.numerics.fields import A_ROWS, DPDY, ENGINE_FIELDS, NF, NU, TEMP
from granular_fv.physics import closures
from granular_fv.physics.energy_closure import (
    SPHERE,
    EnergyClosure,
    alignment_gradient,
    effective_restitution,
)
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    alignment,
    relaxation_parameter_fit,
)
from granular_fv.physics.parameter_table import ParameterTable
from granular_fv.physics.tensors import unpack_orientation
from granular_fv.problems.homogeneous_shear import HomogeneousShear, HomogeneousShearProblem
from granular_fv.verification.manufactured import (
    VERIFICATION_GRAVITY,
    VERIFICATION_MATERIAL,
    VERIFICATION_ORIENTATION,
    ManufacturedState,
    verification_engine,
)
from granular_fv.workflows.fit.data import read_measurements

#: Every dependence active: the shape excess, its density and alignment damping.
CLOSURE = EnergyClosure("shape", 5.0, 1.3, 0.25, 0.6)
STATE = ManufacturedState()


def richardson(f, x, h):
    """Twice Richardson-extrapolated central difference of f at x."""
    d = [(f(x + s) - f(x - s)) / (2 * s) for s in (h, h / 2, h / 4)]
    d1 = [(4 * d[1] - d[0]) / 3, (4 * d[2] - d[1]) / 3]
    return (16 * d1[1] - d1[0]) / 15


# --- the sphere limit ------------------------------------------------------------


def test_sphere_limit_is_exact():
    """Off (the default), c = 0 or r_g = 0: F = 1 and Gamma is the sphere closure's own
    array; the steady homogeneous state is the sphere one bit for bit."""
    assert SPHERE == EnergyClosure() and SPHERE.is_sphere(0.6)
    assert CLOSURE.is_sphere(0.0) and EnergyClosure("shape", 0.0).is_sphere(0.5)
    nu, temp = np.array([0.2, 0.45, 0.6]), np.array([1e-3, 2e-3, 5e-4])
    m = Material(2500.0, 1e-3, 0.9, 0.0)
    c = closures.kinetic_coefficients(nu, temp, m, slopes=True)
    a5 = np.tile([0.5, 0.3, 0.1, 0.0, 0.0], (3, 1)).T
    for closure in (SPHERE, CLOSURE):
        gamma, slope, a_slope = closure.dissipation(c, nu, a5, 0.0, slopes=True)
        assert gamma is c["dissipation"] and slope is c["d_dissipation"] and a_slope is None
    for r_g, closure in ((0.0, CLOSURE), (0.5, SPHERE), (0.5, EnergyClosure("shape", 0.0))):
        mat = Material(2500.0, 1e-3, 0.95, r_g)
        ref = HomogeneousShear(mat, OrientationParameters(), 0.45, 50.0).steady_state()
        got = HomogeneousShear(mat, OrientationParameters(), 0.45, 50.0,
                               energy_closure=closure).steady_state()
        assert got[0] == ref[0] and np.array_equal(got[1], ref[1])


def test_factor_and_effective_restitution():
    """F by hand, F >= 1 for every S in [0, 1], and 1 - e_eff^2 = F (1 - e^2)."""
    nu, r_g, s = 0.45, 0.5, 0.4
    g = nu * closures.radial_distribution(nu)
    by_hand = 1 + 5.0 * 0.5**1.3 * (1 - 0.6 * s) / (1 + 0.25 * g)
    assert CLOSURE.factor(nu, r_g, s) == pytest.approx(by_hand, rel=1e-14)
    assert CLOSURE.factor(nu, -r_g, s) == pytest.approx(by_hand, rel=1e-14)  # even in r_g
    assert np.all(CLOSURE.factor(np.linspace(0.05, 0.6, 12), 0.8, np.linspace(0, 1, 12)) >= 1)
    e = 0.95
    e_eff = effective_restitution(by_hand, e)
    assert 1 - e_eff**2 == pytest.approx(by_hand * (1 - e**2), rel=1e-12)


#: The closure with the dense-limit switch b_C as well.
CAGED = EnergyClosure("shape", 5.0, 1.3, 0.25, 0.6, 0.0, 0.7)


def test_dense_limit_switch_by_hand():
    """The switch (b_C |r_g| G)^4 in the denominator: F by hand; with b_C = 0 the closure
    without it; the excess falls from nearly all of it (G -> 0) to nearly none (dense)."""
    nu, r_g, s = 0.45, 0.5, 0.4
    g = nu * closures.radial_distribution(nu)
    by_hand = 1 + 5.0 * 0.5**1.3 * (1 - 0.6 * s) / (1 + 0.25 * g + (0.7 * 0.5 * g) ** 4)
    assert CAGED.factor(nu, r_g, s) == pytest.approx(by_hand, rel=1e-14)
    assert CAGED.factor(nu, -r_g, s) == pytest.approx(by_hand, rel=1e-14)
    assert EnergyClosure("shape", 5.0, 1.3, 0.25, 0.6, 0.0, 0.0) == CLOSURE
    excess = CAGED.factor(np.array([1e-6, 0.62]), r_g, 0.0) - 1
    assert excess[0] == pytest.approx(5.0 * 0.5**1.3, rel=1e-5)
    g_dense = 0.62 * closures.radial_distribution(0.62)
    assert excess[1] < 5.0 * 0.5**1.3 / (0.7 * 0.5 * g_dense) ** 4


@pytest.mark.parametrize("closure", [CLOSURE, CAGED], ids=["gradual", "switch"])
@pytest.mark.parametrize("nu", [0.3, 0.39, 0.41, 0.55])
def test_slopes_against_differences(nu, closure):
    """dF/dnu (both sides of the kink of g0 at 0.4) and dF/dS against Richardson
    differences, 1e-8 relative."""
    f, df_dnu, df_ds = closure.factor_slopes(nu, 0.5, 0.3)
    num = richardson(lambda x: closure.factor(x, 0.5, 0.3), nu, 1e-3 * min(abs(nu - 0.4), 0.05))
    assert df_dnu == pytest.approx(num, rel=1e-8)
    assert df_ds == pytest.approx(richardson(lambda s: closure.factor(nu, 0.5, s), 0.3, 1e-3),
                                  rel=1e-8)


def test_alignment_gradient_against_differences():
    rng = np.random.default_rng(3)
    for _ in range(5):
        axes = rng.normal(size=(40, 3)) * [2.0, 1.0, 0.5]
        axes /= np.linalg.norm(axes, axis=1)[:, None]
        a = np.einsum("ni,nj->ij", axes, axes) / len(axes)
        a5 = np.array([a[0, 0], a[1, 1], a[0, 1], a[0, 2], a[1, 2]])
        grad = alignment_gradient(a5)
        for k in range(5):
            e = np.eye(5)[k]
            num = richardson(lambda t, e=e: alignment(unpack_orientation(a5 + t * e))[0], 0.0,  # noqa: B023
                             1e-4)
            assert grad[k] == pytest.approx(num, rel=1e-7, abs=1e-10)


# --- the engine's energy row ---------------------------------------------------------


def engine_with_closure(n, closure=CLOSURE):
    reference = verification_engine(n, STATE)
    engine = Engine(VERIFICATION_MATERIAL, VERIFICATION_ORIENTATION, n, STATE.height,
                    tuple(b.condition for b in reference.boundaries), VERIFICATION_GRAVITY,
                    energy_closure=closure)
    return engine, reference.state


def energy_residual_error(n):
    """|discrete steady residual of the T row + (3/2) rho nu dT/dt| / scale inside."""
    from test_balance import residual_errors

    error, scale = residual_errors(n, CLOSURE)
    return np.max(error[TEMP][n // 10:-(n // 10)]) / scale[TEMP]


def test_energy_row_is_the_pointwise_law_with_the_closure():
    """The engine's T row with the closure against balance.rates with the closure: second
    order inside the domain (as tests/test_balance.py for the sphere closure)."""
    e80, e160 = energy_residual_error(80), energy_residual_error(160)
    assert np.log2(e80 / e160) > 1.9 and e160 < 1e-3, (e80, e160)


def test_energy_row_newton_slopes_with_the_closure():
    """The T row's couplings in nu, T and the five A components against central
    differences of the discrete residual (interior cells): the closure's nu- and A-slopes
    are in the matrix.  Without them the A couplings would be off by the share of dGamma/dA."""
    n = 16
    engine, q = engine_with_closure(n)
    q = q * (1 + 0.02 * np.sin(np.arange(n) / 3.0))[None, :]  # off the steady state
    q[DPDY] = engine.cell_pressure_gradient(q)
    engine.set_state(q)
    engine.q.updateOld()
    dt = 1e-3

    def residual_and_matrix(x):
        engine.assemble(x.reshape(NF, n), 1.0, dt)
        matrix, rhs = engine.equation.linear_system(engine.q.old.value, dt)
        return matrix @ x - rhs, matrix

    x0 = q.ravel()
    matrix = residual_and_matrix(x0)[1].toarray()
    rows = np.arange(TEMP * n + 2, (TEMP + 1) * n - 2)
    scale = np.abs(x0) + 1e-12
    for col in (NU, TEMP, *range(A_ROWS.start, A_ROWS.stop)):
        block, fd = [], []
        for j in range(n):
            k = col * n + j
            step = np.zeros_like(x0)
            step[k] = 1e-6 * max(scale[k], 1e-3 if col >= A_ROWS.start else scale[k])
            d = (residual_and_matrix(x0 + step)[0] - residual_and_matrix(x0 - step)[0]) / (
                2 * step[k])
            fd.append(d[rows])
            block.append(matrix[rows, k])
        fd, block = np.array(fd), np.array(block)
        err = np.max(np.abs(fd - block)) / max(np.max(np.abs(fd)), 1e-300)
        assert err < 0.01, (ENGINE_FIELDS[col], err)


def test_adiabatic_shear_cell_with_the_closure_is_homogeneous(tmp_path):
    """The adiabatic no-slip cell with the closure reaches the homogeneous steady state
    of the same closure (T*, S, theta, tau to 1e-6)."""
    case = load_case(CASES / "shear_cell_adiabatic.toml",
                     {"grid.ny": 30, "output.progress": 0.0, "material.aspect_ratio": 0.5,
                      "flow.nu": 0.45, "temperature.dissipation": [5.0, 1.3, 0.25, 0.6]})
    assert case.energy_closure_model() == CLOSURE
    result = run(case, tmp_path / "cell.h5")
    assert result.status == "steady"
    prob = HomogeneousShear(case.material_model(), case.orientation_model(), case.flow.nu,
                            case.shear_rate(), energy_closure=case.energy_closure_model())
    ref = prob.diagnostics(*prob.steady_state())
    sphere = HomogeneousShear(case.material_model(), case.orientation_model(), case.flow.nu,
                              case.shear_rate()).steady_state()
    assert ref["Tstar"] < 0.8 * sphere[0] / (case.material.diameter * case.shear_rate()) ** 2
    for name in ("Tstar", "S", "theta", "tau"):
        assert abs(result.final[name] / ref[name] - 1) < 1e-6, (name, result.final[name])
    assert float(ref["production"]) == pytest.approx(float(ref["dissipation"]), rel=1e-9)


# --- case keys ------------------------------------------------------------------------


def test_case_keys_of_the_closure():
    base = CASES / "homogeneous_shear.toml"
    assert load_case(base).energy_closure_model() == SPHERE
    case = load_case(base, {"temperature.dissipation": [9.0]})
    assert case.energy_closure_model() == EnergyClosure("shape", 9.0, 2.0, 0.0, 0.0)
    case = load_case(base, {"temperature.dissipation": [9.0, 2.0, 0.0, 0.0, 0.1]})
    e = case.material.restitution
    assert case.energy_closure_model() == EnergyClosure("shape", 9.0, 2.0, 0.0, 0.0, 0.1,
                                                        restitution=e)
    case = load_case(base, {"temperature.dissipation": [9.0, 2.0, 0.0, 0.0, 0.1, 0.7]})
    assert case.energy_closure_model() == EnergyClosure("shape", 9.0, 2.0, 0.0, 0.0, 0.1, 0.7,
                                                        restitution=e)
    for bad, why in (("shere", 'must be "sphere" or [c, k, b_G, b_S, c_R, b_C, k_R, a_R, '
                               'p_R, q_R, m_C]'),
                     ([1.0, 0.0], "k = 0.0 must be in"),
                     ([1.0, 2.0, 0.1, 1.5], "b_S = 1.5 must be in [0, 1]"),
                     ([1, 2, 3, 0, 0.1, 6, 7, 8, 0, 1, 1, 1], "1 to 11 numbers"),
                     ([1, 2, 0, 0, 0.1, 1, 2, 0, 0, 1.5], "q_R = 1.5 must be in [0, 1]"),
                     ([1, 2, 0, 0, 0.1, 1, 2, 0, 0, 1, 0], "m_C = 0 must be in (0, inf)"),
                     ([-1.0], "c = -1.0"),
                     ([1.0, 2.0, 0.0, 0.0, 0.1, 0.0, 0.0], "k_R = 0.0 must be in (0, inf)"),
                     ([1.0, 2.0, 0.0, 0.0, -0.1], "c_R = -0.1"),
                     ([1.0, 2.0, 0.0, 0.0, 0.0, -1.0], "b_C = -1.0")):
        with pytest.raises(CaseError, match="temperature.dissipation") as err:
            load_case(base, {"temperature.dissipation": bad})
        assert why in str(err.value)


# --- tables and coefficients of phi and psi ----------------------------------------------


def test_tables_interpolate_and_extrapolate():
    rows = [[0.3, 0.2, 2.0], [0.5, 0.2, 0.6], [0.3, 0.6, 1.0], [0.4, 0.6, 0.5], [0.5, 0.6, 0.3]]
    psi = ParameterTable(rows, logarithmic=True)
    for nu, r, v in rows:  # exact at the nodes
        assert psi(nu, r) == pytest.approx(v, rel=1e-14)
    b = np.log(0.6 / 2.0) / np.log(0.5 / 0.3)  # a power law between nodes, and past them
    for nu in (0.35, 0.45, 0.6):
        assert psi(nu, 0.2) == pytest.approx(2.0 * (nu / 0.3) ** b, rel=1e-12)
    # linear in r_g between the tabulated shapes (of ln psi), derivative in nu
    mid = np.exp(0.5 * (np.log(psi(0.45, 0.2)) + np.log(psi(0.45, 0.6))))
    assert psi(0.45, 0.4) == pytest.approx(mid, rel=1e-12)
    for nu in (0.33, 0.47):
        assert psi.evaluate(nu, 0.4)[1] == pytest.approx(
            richardson(lambda x: psi(x, 0.4), nu, 1e-3), rel=1e-8)
    phi = ParameterTable([[0.2, 0.3], [0.6, 0.7]])
    assert phi(0.1, 0.4) == pytest.approx(0.5) and phi(0.5, 0.8) == pytest.approx(0.9)
    assert phi.evaluate(np.array([0.3, 0.4]), 0.4)[1].tolist() == [0.0, 0.0]
    assert not phi.covers(0.4, 0.8) and phi.covers(0.4, 0.5)
    # the orientation parameters: tables, coefficients, the caption forms
    params = OrientationParameters(phi=phi, psi=psi)
    assert params.alignment(0.4) == pytest.approx(0.5) and params.alignment(0.95) == 1.0
    nu = np.array([0.3, 0.42, 0.5])
    assert np.allclose(params.relaxation(nu, 0.6), psi(nu, 0.6))
    caption = OrientationParameters()
    assert np.array_equal(caption.relaxation(nu, 0.4), relaxation_parameter_fit(nu, 0.4))
    own = OrientationParameters(psi_coefficients=(0.3, -2.0, 1.0))
    assert own.relaxation(0.5, 0.5) == pytest.approx(0.3 * 0.5**-2.0 * 0.5)


def test_case_tables_and_coefficients(tmp_path):
    base = CASES / "homogeneous_shear.toml"
    case = load_case(base, {"orientation.phi": [[0.3, 0.6, 0.7], [0.5, 0.6, 0.9]],
                            "orientation.psi": [0.3, -2.0, 1.0], "flow.nu": 0.4})
    model = case.orientation_model()
    assert model.alignment(0.6, 0.4) == pytest.approx(0.8)
    assert model.psi_coefficients == (0.3, -2.0, 1.0) and model.psi is None
    phi8 = load_case(base, {"orientation.phi": [0.7, 3, 1, 0, 0.7, -5, 2, 0]}).orientation_model()
    assert phi8.phi_prolate == (0.7, 3.0, 1.0, 0.0) and phi8.phi_oblate == (0.7, -5.0, 2.0, 0.0)
    for name, bad, why in (
            ("orientation.phi", [1, 2, 3], "4 or 8 numbers"),
            ("orientation.psi", [[0.3, 0.5, 0.0]], "values > 0"),
            ("orientation.phi", [[0.3, 0.5, 1.5]], "phi in [-1, 1]"),
            ("orientation.phi", [[0.3, 0.5], [0.3, 0.5, 1.0]], "all alike"),
            ("orientation.phi", [[0.3, 0.5], [0.3, 0.4]], "same point"),
            ("orientation.phi", [9, 3, 1, 0], "need |phi| <= 1")):
        with pytest.raises(CaseError, match=name.replace(".", r"\.")) as err:
            load_case(base, {name: bad})
        assert why in str(err.value), str(err.value)
    with pytest.raises(CaseError, match="'homogeneous_shear' only"):
        load_case(CASES / "shear_cell.toml", {"orientation.phi": [[0.3, 0.6, 0.7]]})
    cell = load_case(CASES / "shear_cell.toml", {"orientation.phi": [[0.6, 0.7]]})
    assert cell.orientation_model().alignment(0.6) == 0.7


# --- calibration on the measured rods (tests/data/dem_rods_shear.csv) ----------------------

DATA = Path(__file__).resolve().parent / "data" / "dem_rods_shear.csv"
#: The acceptance of the calibrated product in balance mode against the measured rows.
TOLERANCE = {"Tstar": 0.10, "S": 0.05, "theta": 3.0, "viscosity_star": 0.20}


@pytest.fixture(scope="module")
def calibration(tmp_path_factory):
    """``granular-fv fit`` of the measured rods: phi, psi per (r_g, nu), alpha, the closure,
    leave-one-out; returns the output directory."""
    out = tmp_path_factory.mktemp("fit")
    proc = cli_inprocess("fit", DATA, "--per", "r_g,nu", "--dissipation", "shape", "-o", out,
                         "--no-plots")
    assert proc.returncode == 0, proc.stderr
    return out


def balance_run(parameters, row, closure=True):
    """The steady homogeneous case in balance mode at a measured row's nu, r_g and e_n, with
    the calibrated parameters merged as granular-fv run --set-file does."""
    overrides = {**overrides_from_file(parameters), "material.aspect_ratio": row["r_g"],
                 "flow.nu": row["nu"], "material.restitution": row["e_n"],
                 "run.method": "steady"}
    if not closure:
        overrides["temperature.dissipation"] = "sphere"
    case = load_case(CASES / "homogeneous_shear.toml", overrides)
    solver = HomogeneousShearProblem(case).solver()
    return {k: float(v) for k, v in solver.diagnostics(*solver.steady_state()).items()}


def test_calibrated_balance_mode_reproduces_the_measured_rows(calibration):
    """After calibration, every measured row is reproduced with no measured T: T* within
    10 %, S within 0.05, theta within 3 degrees, the viscosity within 20 %; without the
    energy closure (same phi, psi, alpha) T* is 1.5-3 times too high."""
    rows = read_measurements(DATA)
    parameters = calibration / "parameters.toml"
    for _, row in rows.iterrows():
        got = balance_run(parameters, row)
        assert abs(got["Tstar"] / row["Tstar"] - 1) < TOLERANCE["Tstar"], (row, got)
        assert abs(got["S"] - row["S"]) < TOLERANCE["S"], (row, got)
        assert abs(got["theta"] - row["theta"]) < TOLERANCE["theta"], (row, got)
        assert abs(got["viscosity_star"] / row["viscosity_star"] - 1) \
            < TOLERANCE["viscosity_star"], (row, got)
        assert got["production"] == pytest.approx(got["dissipation"], rel=1e-9)
        sphere = balance_run(parameters, row, closure=False)
        assert 1.5 < sphere["Tstar"] / row["Tstar"] < 3.0


def test_calibration_outputs_and_leave_one_out(calibration):
    """The fragment sets alpha (<= 1), nu_c, the tables and the closure; the reported
    balance-mode residuals are those of the runs; leave-one-out is written for every row."""
    text = (calibration / "parameters.toml").read_text()
    fragment = overrides_from_file(calibration / "parameters.toml")
    assert set(fragment) == {"material.alpha", "material.nu_c", "orientation.phi",
                             "orientation.psi", "temperature.dissipation"}
    assert fragment["material.alpha"] <= 1.0 and len(fragment["orientation.psi"]) == 6
    c, k, b_g, b_s, c_r, b_c, k_r, a_r, p_r, q_r, m_c = fragment["temperature.dissipation"]
    assert c > 0 and k > 0 and b_g > 0 and b_s == 0.0
    assert b_c == 0.0 and k_r == 2.0  # held unless freed: the closure's defaults
    assert a_r == 0.0 and p_r == 0.0 and q_r == 0.0 and m_c == 1.0
    assert "--set-file" in text
    fitted = json.loads((calibration / "parameters.json").read_text())
    # one restitution: the rotational exchange cannot be told from the (1 - e^2) excess
    assert c_r == 0.0 and fitted["parameters"]["c_R"]["fixed"]
    assert any("c_R held at 0" in w for w in fitted["warnings"])
    energy = fitted["stats"]["energy"]
    assert energy["dof"] == 6 - 3  # six rows, three free parameters (c, k, b_G)
    assert energy["reduced_chi2"] == pytest.approx(energy["chi2"] / energy["dof"], rel=1e-12)
    loo = pd.read_csv(calibration / "leave_one_out.csv")
    assert len(loo) == 6 and not loo.filter(like="_error").isna().any().any()
    assert np.max(np.abs(loo["Tstar_balance_error"])) < 0.15
    rows = pd.read_csv(calibration / "rows.csv")
    assert np.max(np.abs(rows["Tstar_balance_residual"])) < 0.03


def test_set_file_merges_a_fragment(tmp_path, calibration):
    """--set-file applies the fragment's keys, --set comes last; a bad fragment names itself."""
    out = tmp_path / "run.h5"
    proc = cli_inprocess("run", CASES / "homogeneous_shear.toml", "--set-file",
                         calibration / "parameters.toml", "--set", "material.aspect_ratio=0.5",
                         "--set", "flow.nu=0.4", "--set", "run.method=\"steady\"", "-o", out)
    assert proc.returncode == 0, proc.stderr
    assert "Tstar = 0.61" in proc.stdout  # measured 0.6147
    bad = tmp_path / "bad.toml"
    bad.write_text("[temperature]\ndisipation = [1.0]\n")
    proc = cli_inprocess("run", CASES / "homogeneous_shear.toml", "--set-file", bad, "-o",
                         tmp_path / "x.h5")
    assert proc.returncode == 2 and "bad.toml" in proc.stderr and "dissipation" in proc.stderr
    with pytest.raises(CaseError, match="no such parameter file"):
        overrides_from_file(tmp_path / "missing.toml")
