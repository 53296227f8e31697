"""The 0-D kernel of homogeneous shear (problems/shear_kernel.py) against the reference laws.

The kernel's rates are checked against the general balance laws
(:func:`granular_fv.physics.balance.rates`, uniform fields), its Jacobian against
central differences and against :func:`orientation_rate_jacobian`, its integrator
against SciPy's Radau on the balance laws, and its batched steady solve against the
one-point solve and against the vanishing of the balance laws' rates.
"""

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from granular_fv.physics import balance
from granular_fv.physics.energy_closure import SPHERE, EnergyClosure
from granular_fv.physics.fields import A_ROWS, FIELDS, NU, TEMP, VX
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import OrientationParameters, orientation_rate_jacobian
from granular_fv.physics.tensors import ISOTROPIC, simple_shear_gradient, unpack_orientation
from granular_fv.problems import shear_kernel as kernel
from granular_fv.problems import shear_solve
from granular_fv.problems.homogeneous_shear import HomogeneousShear, steady_shear_states

SHEAR_RATE, DIAMETER = 80.0, 2e-3
SHAPE = EnergyClosure("shape", 0.8, 2.0, 0.3, 0.5)  # F depends on nu and on S
POINTS = [  # (r_g, nu, e, alpha, closure, orientation)
    (0.6, 0.5, 0.95, 1.0, SPHERE, OrientationParameters()),
    (-0.5, 0.3, 0.8, 0.5, SHAPE, OrientationParameters()),
    (0.3, 0.58, 0.9, 0.0, SHAPE, OrientationParameters(phi=0.4, psi=0.2)),
    # the mean shear's kicks in the relaxation of Eq. 10, in both forms
    (0.5, 0.4, 0.6, 1.0, SHAPE, OrientationParameters(shear_relaxation=0.7)),
    (0.5, 0.45, 0.7, 0.8, SPHERE, OrientationParameters(shear_relaxation=0.4,
                                                        shear_relaxation_form="additive")),
]
STATES = [np.array([0.45, 0.25, 0.12, 0.05, -0.03]), np.array([0.7, 0.12, 0.1, 0.0, 0.0])]
#: Points with the correlation length of extended kinetic theory: at T* = 0.6 its ratio x
#: is 1.50 at the first (L* = x, T-dependent), 1.004 at the second (on the rounded kink) and
#: 0.93 at the third (L* = 1).
EXTENDED = [(0.0, 0.58, 0.9, 0.0, SPHERE, OrientationParameters(), "extended"),
            (0.6, 0.3, 0.8, 1.0, SHAPE, OrientationParameters(), "extended"),
            (0.6, 0.55, 0.7, 1.0, SHAPE, OrientationParameters(), "extended")]


def solver(r_g, nu, e, alpha, closure, orientation, correlation_length="none",
           mode="balance"):
    return HomogeneousShear(Material(2500.0, DIAMETER, e, r_g, alpha), orientation, nu,
                            SHEAR_RATE, mode, 0.7 if mode == "prescribed" else None, closure,
                            correlation_length)


def reference_rates(s: HomogeneousShear, temperature, a5):
    """(dT/dt, dA5/dt) of balance.rates for the uniform state."""
    q = np.zeros(len(FIELDS))
    q[NU], q[TEMP], q[A_ROWS] = s.nu, temperature, a5
    dq = np.zeros(len(FIELDS))
    dq[VX] = s.shear_rate
    out = balance.rates(q, dq, 0.0, s.material, s.orientation, energy_closure=s.energy_closure,
                        correlation_length=s.correlation_length)
    return out[TEMP], out[A_ROWS]


@pytest.mark.parametrize("point", POINTS + EXTENDED)
@pytest.mark.parametrize("a5", STATES)
def test_rates_are_those_of_the_balance_laws(point, a5):
    s = solver(*point)
    temperature = 0.6 * s.temperature_scale
    dtemp, da = s.rates(temperature, a5)
    ref_t, ref_a = reference_rates(s, temperature, a5)
    assert dtemp == pytest.approx(ref_t, rel=1e-12, abs=1e-14 * abs(ref_t))
    np.testing.assert_allclose(da, ref_a, rtol=1e-12, atol=1e-13 * SHEAR_RATE)


def test_prescribed_mode_holds_the_temperature():
    s = solver(*POINTS[0], mode="prescribed")
    dtemp, da = s.rates(0.7 * s.temperature_scale, STATES[0])
    assert dtemp == 0.0
    np.testing.assert_allclose(da, reference_rates(s, 0.7 * s.temperature_scale, STATES[0])[1],
                               rtol=1e-12, atol=1e-13 * SHEAR_RATE)


@pytest.mark.parametrize("point", POINTS + EXTENDED)
def test_jacobian_is_the_derivative_of_the_rates(point):
    """Central differences with step 1e-6 of O(1) unknowns: truncation ~1e-12, round-off
    ~1e-16/1e-6 = 1e-10, against entries of O(1)."""
    k = solver(*point).constants
    u = np.concatenate([[np.log(0.6)], STATES[0]])[None]
    _, jac = kernel.rates(k, u, jacobian=True)
    step = 1e-6
    for j in range(6):
        du = np.zeros_like(u)
        du[0, j] = step
        column = (kernel.rates(k, u + du) - kernel.rates(k, u - du))[0] / (2 * step)
        np.testing.assert_allclose(jac[0, :, j], column, atol=1e-8, err_msg=f"column {j}")


@pytest.mark.parametrize("point", POINTS + EXTENDED)
def test_one_point_is_the_batched_kernel(point):
    """The constants, rates and Jacobian of one point (floats) against those of the same
    point among N (arrays): the same arithmetic, so they agree to round-off (the C
    library's and NumPy's exp and sqrt may differ in the last bit: 1e-14 against O(1)
    entries)."""
    s = solver(*point)
    one = s.constants
    assert one.single
    m = s.material
    many = kernel.shear_constants(np.full(3, s.nu), Material(m.density, m.diameter,
                                                             m.restitution,
                                                             np.full(3, m.aspect_ratio),
                                                             m.alpha, m.nu_c),
                                  s.orientation, s.energy_closure, np.nan,
                                  s.correlation_length)
    assert not many.single
    for name in ("nu", "viscosity", "sphere_dissipation", "psi", "phi", "length_ratio"):
        np.testing.assert_allclose(getattr(many, name), getattr(one, name), rtol=1e-15,
                                   err_msg=name)
    states = np.array([np.concatenate([[np.log(t)], a]) for t, a in
                       [(0.6, STATES[0]), (1.7, STATES[1]), (0.2, ISOTROPIC)]])
    f_many, jac_many = kernel.rates(many, states, jacobian=True)
    for i, u in enumerate(states):
        f_one, jac_one = kernel.point_rates(one, u, jacobian=True)
        np.testing.assert_allclose(f_one, f_many[i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(jac_one, jac_many[i], rtol=0, atol=1e-14)
        np.testing.assert_allclose(kernel.rates(one, u[None])[0], f_one, rtol=0, atol=1e-14)


def test_positive_definite_is_a_sufficient_test_of_validity():
    """An A the pivot test accepts is valid by the eigenvalue check; it accepts A with
    every eigenvalue well above the tolerance and refuses A with a negative eigenvalue."""
    rng = np.random.default_rng(5)
    for _ in range(300):
        q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        smallest = rng.choice([-1e-3, -1e-10, 1e-12, 1e-6, 0.05])
        eigenvalues = np.array([smallest, 0.0, 0.0])
        eigenvalues[1] = rng.uniform(max(smallest, 0.0), 1.0 - smallest)
        eigenvalues[2] = 1.0 - eigenvalues[0] - eigenvalues[1]
        a = q @ np.diag(eigenvalues) @ q.T
        a5 = [a[0, 0], a[1, 1], a[0, 1], a[0, 2], a[1, 2]]
        accepted = shear_solve.positive_definite(a5)
        if accepted:
            assert shear_solve.valid_orientation(np.array([a5]))[0]
        if smallest < 0.0:
            assert not accepted
        if smallest == 0.05 and min(eigenvalues) > 1e-6:
            assert accepted


def test_orientation_rows_are_orientation_rate_jacobian():
    s = solver(*POINTS[1])
    k, tstar, a5 = s.constants, 0.6, STATES[0]
    _, jac = kernel.rates(k, np.concatenate([[np.log(tstar)], a5])[None], jacobian=True)
    ref = orientation_rate_jacobian(unpack_orientation(a5), simple_shear_gradient(1.0), tstar,
                                    1.0, k.phi, k.psi, kernel.A_DIRECTIONS)
    packed = np.stack([ref[:, 0, 0], ref[:, 1, 1], ref[:, 0, 1], ref[:, 0, 2], ref[:, 1, 2]])
    np.testing.assert_allclose(jac[0, 1:, 1:], packed, atol=1e-14)


def test_integration_follows_radau_on_the_balance_laws():
    """The kernel at local error 1e-11 against SciPy's Radau at 1e-12 on balance.rates,
    over the fast part of the transient from a hot, tilted start (8 strain units): both
    errors are far below 1e-8.  (The rates of every closure are checked above; the
    integrator is the same for all.)"""
    s = solver(*POINTS[0])
    times = np.linspace(0.0, 0.1, 5)
    t0, a0 = 2.0 * s.temperature_scale, STATES[0]
    temps, a5s = s.integrate(t0, a0, times)

    def rhs(_t, x):
        dtemp, da = reference_rates(s, x[0] * s.temperature_scale, x[1:])
        return np.concatenate([[dtemp / s.temperature_scale], da])

    ref = solve_ivp(rhs, (0, times[-1]), np.concatenate([[2.0], a0]), method="Radau",
                    t_eval=times, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(temps / s.temperature_scale, ref.y[0], rtol=1e-8)
    np.testing.assert_allclose(a5s, ref.y[1:].T, atol=1e-8)


def test_integration_stops_at_the_first_steady_output():
    s = solver(*POINTS[0])
    times = np.linspace(0.0, 2.0, 201)
    tol = 1e-8
    temps, a5s = s.integrate(2.0 * s.temperature_scale, ISOTROPIC, times, steady_tol=tol)
    rates = [np.max(np.abs(s.scaled_rhs(0, s.state(t, a)))) for t, a in zip(temps, a5s,
                                                                              strict=True)]
    assert 2 < len(temps) < len(times)
    assert rates[-1] < tol <= min(rates[:-1])


def test_batch_steady_solve_is_the_one_point_solve():
    nu = np.array([0.25, 0.4, 0.5, 0.6, 0.45, 0.35])
    r_g = np.array([0.8, -0.8, 0.6, 0.2, -0.3, 0.0])
    e = np.array([0.95, 0.9, 0.95, 0.7, 0.99, 0.8])
    material = Material(2500.0, DIAMETER, e, r_g, 1.0)
    for closure in (SPHERE, SHAPE):
        tstar, a5, ok = steady_shear_states(nu, material, OrientationParameters(), closure)
        assert ok.all()
        for i in range(len(nu)):
            one = HomogeneousShear(Material(2500.0, DIAMETER, e[i], r_g[i], 1.0),
                                   OrientationParameters(), nu[i], SHEAR_RATE,
                                   energy_closure=closure)
            temperature, ref = one.steady_state()
            assert tstar[i] == pytest.approx(temperature / one.temperature_scale, rel=1e-12)
            np.testing.assert_allclose(a5[i], ref, atol=1e-13)
            dtemp, da = reference_rates(one, temperature, a5[i])
            assert abs(dtemp) < 1e-11 * temperature * SHEAR_RATE
            assert np.max(np.abs(da)) < 1e-11 * SHEAR_RATE


def test_ten_thousand_points_in_one_call():
    rng = np.random.default_rng(3)
    n = 10_000
    nu, r_g = rng.uniform(0.2, 0.6, n), rng.uniform(-0.8, 0.8, n)
    e = rng.uniform(0.7, 0.99, n)
    tstar, a5, ok = steady_shear_states(nu, Material(1.0, 1.0, e, r_g), OrientationParameters())
    assert ok.all()
    k = kernel.shear_constants(nu, Material(1.0, 1.0, e, r_g), OrientationParameters(), SPHERE)
    residual = kernel.rates(k, np.column_stack([np.log(tstar), a5]))
    assert np.max(np.abs(residual)) < 1e-13


def test_run_reports_the_polished_steady_state(tmp_path):
    """A transient run that stops at steady state writes its integrated states and reports
    the direct steady solve from the last one as its final scalars."""
    from helpers import HOMOGENEOUS

    from granular_fv import load_case, open_snapshots, run

    transient = run(load_case(HOMOGENEOUS), tmp_path / "t.h5")
    steady = run(load_case(HOMOGENEOUS, {"run.method": "steady"}), tmp_path / "s.h5")
    assert transient.status == "steady"
    for name in ("T", "Axx", "Axy", "S", "tau"):
        assert transient.final[name] == pytest.approx(steady.final[name], rel=1e-12), name
    last = open_snapshots(transient.path).isel(time=-1)
    assert float(last["T"]) == pytest.approx(steady.final["T"], rel=1e-8)


def test_restart_continues_the_integration(tmp_path):
    """A run stopped after 20 snapshots and restarted integrates again from the stored state:
    the same snapshot times and stop, the states within the integration's local error bound
    (1e-9 relative, kept by the decaying transient)."""
    from helpers import HOMOGENEOUS

    from granular_fv import load_case, open_snapshots, run

    whole = run(load_case(HOMOGENEOUS), tmp_path / "whole.h5")
    run(load_case(HOMOGENEOUS, {"run.max_steps": 20}), tmp_path / "part.h5")
    part = run(load_case(HOMOGENEOUS), tmp_path / "part.h5", restart=True)
    assert (part.status, part.steps) == (whole.status, whole.steps)
    a, b = open_snapshots(whole.path), open_snapshots(part.path)
    np.testing.assert_allclose(b["time"], a["time"], rtol=1e-12)
    for name in ("T", "Axx", "Ayy", "Axy"):
        np.testing.assert_allclose(b[name], a[name], rtol=1e-8, atol=1e-10, err_msg=name)


def test_the_transient_restart_is_bounded_in_steps():
    """A transient that cannot reach its strain within ``max_steps`` raises, so that every
    steady solve (Newton, then at most TRANSIENT_STEPS of transient) has a bounded cost."""
    k = solver(*POINTS[1]).constants
    u0 = shear_solve.sphere_guess(k)
    with pytest.raises(shear_solve.IntegrationError, match="within 10 steps"):
        shear_solve.integrate(k, u0, [0.0, 200.0], rtol=1e-6, atol=1e-9, max_steps=10)
    reached = shear_solve.integrate(k, u0, [0.0, 200.0], rtol=1e-6, atol=1e-9,
                                    max_steps=shear_solve.TRANSIENT_STEPS)
    assert reached.shape == (2, 6)
