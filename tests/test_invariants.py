"""The shared admissibility checks: closure domain, orientation tensor, whole state."""

import numpy as np
import pytest

from granular_fv.errors import DivergenceError
from granular_fv.physics.invariants import (
    INVARIANT_TOLERANCE,
    check_state,
    closure_domain_problem,
    orientation_admissible,
    orientation_problem,
    state_problem,
)
from granular_fv.physics.orientation import check_orientation
from granular_fv.physics.tensors import ISOTROPIC, unpack_orientation

NU_C = 0.67


def good_state(n=6):
    return np.linspace(0.2, 0.6, n), np.linspace(1.0, 2.0, n), np.tile(ISOTROPIC, (n, 1))


def test_tolerance_is_documented_value():
    assert INVARIANT_TOLERANCE == 1e-9


def test_admissible_state_passes():
    nu, temp, a5 = good_state()
    assert closure_domain_problem(nu, temp, NU_C) is None
    assert orientation_problem(unpack_orientation(a5)) is None
    assert state_problem(nu, temp, a5, NU_C) is None
    check_state(1.0, 3, nu, temp, a5, NU_C)
    # scalars (the homogeneous state) work too
    assert state_problem(0.4, 1.0, ISOTROPIC, NU_C) is None


@pytest.mark.parametrize("field, index, value, text", [
    ("nu", 2, 0.0, "nu = 0.0 is outside (0, nu_c)"),
    ("nu", 4, NU_C, "nu = 0.67 is outside (0, nu_c)"),
    ("nu", 1, -0.1, "nu = -0.1 is outside (0, nu_c)"),
    ("nu", 3, np.nan, "nu = nan is outside (0, nu_c)"),
    ("nu", 0, np.inf, "nu = inf is outside (0, nu_c)"),
    ("T", 5, 0.0, "T = 0.0 is outside (0, inf)"),
    ("T", 2, -1.0, "T = -1.0 is outside (0, inf)"),
    ("T", 1, np.nan, "T = nan is outside (0, inf)"),
    ("T", 4, np.inf, "T = inf is outside (0, inf)"),
])
def test_closure_domain_violations(field, index, value, text):
    nu, temp, a5 = good_state()
    (nu if field == "nu" else temp)[index] = value
    assert closure_domain_problem(nu, temp, NU_C) == (field, index, text)
    assert state_problem(nu, temp, a5, NU_C) == (field, index, text)


def test_first_bad_point_and_nu_before_temperature():
    nu, temp, _ = good_state()
    nu[[3, 5]] = 0.9
    temp[1] = -1.0
    assert closure_domain_problem(nu, temp, NU_C)[:2] == ("nu", 3)
    # flat index into a 2D batch
    nu2 = np.full((3, 4), 0.3)
    nu2[1, 2] = 0.8
    assert closure_domain_problem(nu2, np.ones((3, 4)), NU_C)[:2] == ("nu", 6)


def test_orientation_violations_with_index():
    a = np.tile(np.eye(3) / 3, (5, 1, 1))
    bad = a.copy()
    bad[3, 0, 0] += 0.1  # tr A = 1.1
    assert orientation_problem(bad) == (3, "tr A = 1.1 != 1")
    bad = a.copy()
    bad[2, 0, 1] += 1e-6  # not symmetric
    i, why = orientation_problem(bad)
    assert i == 2 and why.startswith("A is not symmetric")
    bad = a.copy()
    bad[4] = unpack_orientation(np.array([0.5, 0.5, 0.6, 0.0, 0.0]))  # eigenvalue -0.1
    assert orientation_problem(bad) == (4, "A is not positive semi-definite (eigenvalue -0.1)")
    bad = a.copy()
    bad[1, 2, 2] = np.nan
    assert orientation_problem(bad) == (1, "A is not finite")
    # the first bad point, whatever its violation
    bad[3, 0, 0] += 0.1
    assert orientation_problem(bad)[0] == 1
    np.testing.assert_array_equal(orientation_admissible(bad), [True, False, True, False, True])


def test_eigenvalue_tolerance():
    """A PSD-to-round-off A: eigenvalue -1e-10 accepted, -1e-8 rejected (tr A = 1)."""
    rng = np.random.default_rng(3)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    for smallest, ok in ((-1e-10, True), (-1e-8, False)):
        a = q @ np.diag([0.7 - smallest, 0.3, smallest]) @ q.T
        a = 0.5 * (a + a.T)
        problem = orientation_problem(a)
        if ok:
            assert problem is None
            assert check_orientation(a) is None
        else:
            assert problem[0] == 0 and "positive semi-definite" in problem[1]
            assert check_orientation(a) == problem[1]
    # trace within the tolerance passes, beyond it fails
    assert orientation_problem(np.diag([0.5, 0.5 + 1e-10, 0.0])) is None
    assert "tr A" in orientation_problem(np.diag([0.5, 0.5 + 1e-8, 0.0]))[1]


def test_state_problem_reports_orientation():
    nu, temp, a5 = good_state()
    a5[2] = [0.5, 0.5, 0.6, 0.0, 0.0]
    assert state_problem(nu, temp, a5, NU_C) == (
        "A", 2, "A is not positive semi-definite (eigenvalue -0.1)")
    a5[1, 4] = np.nan
    assert state_problem(nu, temp, a5, NU_C) == ("A", 1, "A is not finite")


def test_check_state_raises_divergence_error():
    nu, temp, a5 = good_state()
    temp[4] = -2.0
    with pytest.raises(DivergenceError) as err:
        check_state(0.5, 7, nu, temp, a5, NU_C)
    e = err.value
    assert (e.time, e.step, e.field, e.location) == (0.5, 7, "T", "cell 4")
    assert str(e) == ("diverged at t = 0.5 s, step 7: field T at cell 4: "
                      "T = -2.0 is outside (0, inf)")
    a5 = ISOTROPIC.copy()
    a5[2] = 0.5
    with pytest.raises(DivergenceError) as err:
        check_state(2.0, 1, 0.4, 1.0, a5, NU_C, where=lambda i: "the homogeneous state")
    assert err.value.field == "A" and err.value.location == "the homogeneous state"
    assert "positive semi-definite" in str(err.value)
