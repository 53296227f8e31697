"""The local balance of a chute's core for grains whose stress or dissipation is not the
spheres' (oriented grains, alpha != 0, or an energy closure of non-spherical grains;
docs/chute.md, "Oriented grains with extended").

Away from the base and the surface the steady, fully developed layer is in local
balance: production equals dissipation, as in steady homogeneous shear.  For spheres that
gives tan(beta) = (f2 f3)^(1/2)/(f1 L*^(1/2)) in closed form (physics/chute.py).  For
oriented grains the alpha term of Eq. 4 changes the shear stress and the normal stress at
a given shear rate (in simple shear, Eq. 11), and A itself is set by Eq. 10, so the core's
friction is that of the 0-D steady state (problems/homogeneous_shear.py) at the core's nu:

    tan(beta) = tau/sigma_yy  at the steady homogeneous shear state of nu,

T* = T/(d gamma_dot)^2 and A of that state, and sigma_yy = rho_p g cos(beta) int_y^h nu dy'
(the weight above).  In the layer, T = g cos(beta) nu (h - y)/(f1 r) with r = sigma_yy/p of
the state, and gamma_dot = (T/T*)^(1/2)/d, so
v(y) - v(0) = (2/3) C [h^(3/2) - (h - y)^(3/2)],  C = (g cos(beta) nu/(f1 r T*))^(1/2)/d,
which for spheres is the Bagnold profile of physics/chute.py.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from granular_fv.io.case import Case
from granular_fv.physics.closures import pressure_factor
from granular_fv.problems.homogeneous_shear import HomogeneousShear

#: Volume fractions scanned for the core's root: from a moderately dense layer to just below
#: nu_c (the scan's last point is NU_C_GAP below nu_c, where g0 is still finite).
SCAN_LOW, SCAN_POINTS, NU_C_GAP = 0.3, 60, 0.005
#: Relative balance of a root: brentq's xtol of 1e-12 in nu moves tau/sigma_yy by far less.
ROOT_TOLERANCE = 1e-9


@dataclass(frozen=True)
class CoreState:
    """The steady homogeneous shear state at a core volume fraction."""

    nu: float  # volume fraction of the core
    friction: float  # tau/sigma_yy of the state (dimensionless)
    tstar: float  # T/(d gamma_dot)^2 (dimensionless)
    normal_stress_ratio: float  # sigma_yy/p (dimensionless; 1 for spheres)
    orientation: np.ndarray  # A as five components (Axx, Ayy, Axy, Axz, Ayz)


def needs_homogeneous_balance(case: Case) -> bool:
    """Whether the core's balance is not the spheres' closed form: alpha != 0 (the stress of
    Eq. 4 depends on A) or an energy closure of non-spherical grains."""
    return case.material.alpha != 0.0 or case.temperature.dissipation != "sphere"


def homogeneous_state(nu: float, case: Case) -> CoreState:
    """The steady homogeneous shear state of the case's grains at nu (balance mode, the
    case's correlation length and energy closure)."""
    shear = HomogeneousShear(case.material_model(), case.orientation_model(), float(nu), 1.0,
                             "balance", np.nan, case.energy_closure_model(),
                             case.temperature.correlation_length)
    temperature, a5 = shear.steady_state()
    out = {k: float(np.asarray(v)) for k, v in
           shear.diagnostics(np.array(temperature), np.array(a5)).items()}
    return CoreState(float(nu), out["tau"] / out["sigma_yy"],
                     temperature / shear.temperature_scale, out["sigma_yy"] / out["p"],
                     np.array(a5, dtype=float))


def friction_scan(case: Case) -> tuple[np.ndarray, np.ndarray]:
    """(nu, tau/sigma_yy): the friction of the steady homogeneous shear state at the scanned
    volume fractions, SCAN_POINTS from SCAN_LOW to NU_C_GAP below nu_c."""
    nus = np.linspace(SCAN_LOW, case.material.nu_c - NU_C_GAP, SCAN_POINTS)
    return nus, np.array([homogeneous_state(nu, case).friction for nu in nus])


def dense_band_top(case: Case, scan=None) -> float:
    """The upper angle of the dense band [deg]: the largest friction angle of the scanned
    states, above which no nu >= SCAN_LOW balances.  For the oriented grains of
    docs/chute.md the friction falls with nu over the whole scan, and this is the friction
    at SCAN_LOW (10.2 and 11.1 degrees for prolate and oblate grains with "extended").
    ``scan``: the case's :func:`friction_scan`, if the caller holds it."""
    friction = (friction_scan(case) if scan is None else scan)[1]
    return float(np.degrees(np.arctan(np.max(friction))))


def core_state(beta_deg: float, case: Case, scan=None) -> CoreState:
    """The core of the local balance at |beta|: the densest root of tau/sigma_yy = tan(beta)
    where the friction falls with nu (the stable root, docs/chute.md); where no scanned
    volume fraction balances, the scanned state whose friction is nearest tan(beta).
    ``scan``: the case's :func:`friction_scan`, if the caller holds it."""
    target = np.tan(np.radians(abs(beta_deg)))
    nus, friction = friction_scan(case) if scan is None else scan
    excess = friction - target
    falling = np.flatnonzero((excess[:-1] > 0.0) & (excess[1:] <= 0.0))
    if falling.size == 0:
        return homogeneous_state(nus[int(np.argmin(np.abs(excess)))], case)
    i = falling[-1]
    nu = brentq(lambda n: homogeneous_state(n, case).friction - target, nus[i], nus[i + 1],
                xtol=1e-12)
    return homogeneous_state(nu, case)


def balanced_volume_fraction(state: CoreState, beta_deg: float) -> float:
    """The state's nu where it balances, tau/sigma_yy = tan|beta| to ROOT_TOLERANCE relative
    (a root of :func:`core_state`), NaN where it does not (the scan's nearest state)."""
    target = np.tan(np.radians(abs(beta_deg)))
    return state.nu if abs(state.friction - target) <= ROOT_TOLERANCE * target else float("nan")


def core_temperature(overburden, nu, state: CoreState, case: Case):
    """T [m^2/s^2] whose sigma_yy = rho_p T f1(nu) r carries the weight: ``overburden`` is
    g cos(beta) int_y^H nu dy' [m^2/s^2], r the state's sigma_yy/p."""
    m = case.material
    return overburden / (pressure_factor(nu, m.restitution, m.nu_c) * state.normal_stress_ratio)


def core_velocity(y, depth: float, state: CoreState, gravity_normal: float, case: Case):
    """v(y) - v(0) [m/s] of the core's local balance over a layer of depth h (module
    docstring): zero slope at the surface; ``gravity_normal`` is g cos(beta) [m/s^2]."""
    m = case.material
    f1 = pressure_factor(state.nu, m.restitution, m.nu_c)
    c = np.sqrt(gravity_normal * state.nu / (f1 * state.normal_stress_ratio * state.tstar))
    below = np.clip(depth - np.asarray(y, dtype=float), 0.0, None)
    return 2.0 / 3.0 * c / m.diameter * (depth**1.5 - below**1.5)
