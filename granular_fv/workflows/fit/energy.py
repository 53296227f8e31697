"""Calibration of the energy closure of non-spherical grains from the measured T*.

With phi, psi (fitted with the measured T*) and alpha (Eq. 11) held, the parameters
[c, k, b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C] of the dissipation factor (docs/physics.md
section 4, :mod:`granular_fv.physics.energy_closure`) are fitted so that the steady homogeneous
shear flow in *balance* mode (T* from the energy balance, no measured T) reproduces the
measured T*: least squares of ``ln(T*_model / T*) / sigma`` with sigma the relative
error of T* (``Tstar_err / Tstar``, or the default scale); each row's closure has that
row's e_n (the exchange term's e).  b_S (alignment damping), b_C (the dense-limit switch),
k_R (the exchange's growth with |r_g|), a_R (the rotations' heating by the exchange), p_R
(the share of the switch that hinders the exchange), q_R (the share of the exchange that
only caged grains lose) and m_C (the power of |r_g| in the switch's group) are held unless
freed (:data:`HELD_BY_DEFAULT`), and k, b_G, b_C, c_R when the rows cannot determine them
(:func:`automatically_held`); any parameter can be held with ``fixed``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from granular_fv.errors import InputError
from granular_fv.physics.energy_closure import PARAMETER_BOUNDS, PARAMETERS, EnergyClosure
from granular_fv.workflows.fit.diagnostics import (
    Estimate,
    covariance,
    goodness,
    is_determined,
    misfit_warning,
    parameter_warnings,
)
from granular_fv.workflows.fit.model import balance_predictions

#: Start values of the fit of [c, k, b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C] (bounds:
#: PARAMETER_BOUNDS).
ENERGY_START = {"c": 5.0, "k": 2.0, "b_G": 0.1, "b_S": 0.0, "c_R": 0.02, "b_C": 0.5,
                "k_R": 2.0, "a_R": 0.05, "p_R": 0.0, "q_R": 1.0, "m_C": 1.0}
#: Held unless freed (``free``): the data rarely separate alignment from density, the
#: dense-limit switch from the gradual fading, the exchange's growth with |r_g| from that
#: of the (1 - e^2) excess (k_R = 2, near spheres), and the rotations' share of the exchange
#: from its size (a_R = p_R = 0: cold rotations, the switch on the (1 - e^2) excess only),
#: the exchange of caged grains (q_R = 0) and the switch's group b_C |r_g| G (m_C = 1).
HELD_BY_DEFAULT = {"b_S": 0.0, "b_C": 0.0, "k_R": 2.0, "a_R": 0.0, "p_R": 0.0, "q_R": 0.0,
                   "m_C": 1.0}
#: The values the warnings suggest holding a parameter at (k = 2: the small-|r_g| law;
#: b_G = b_S = b_C = 0: no damping; c_R = 0: no rotational exchange; a_R = p_R = q_R = 0: cold
#: rotations; m_C = 1).
HOLD_AT = {"c": 5.0, "k": 2.0, "b_G": 0.0, "b_S": 0.0, "c_R": 0.0, "b_C": 0.0, "k_R": 2.0,
           "a_R": 0.0, "p_R": 0.0, "q_R": 0.0, "m_C": 1.0}


def _rows(mask) -> str:
    numbers = [str(i + 1) for i in np.flatnonzero(mask)]
    return ", ".join(numbers[:8]) + (", ..." if len(numbers) > 8 else "")


def check_calibration_rows(data, restitution) -> None:
    """InputError when the rows cannot calibrate the energy closure at all: every row a
    sphere (F = 1 for any parameters), or rows at e_n = 1 (the sphere dissipation that F
    multiplies is 0 and a sheared flow has no steady state in balance mode)."""
    r_g = data["r_g"].to_numpy()
    e = np.asarray(restitution, dtype=float)
    if np.all(r_g == 0.0):
        raise InputError("--dissipation shape: every row has r_g = 0 (spheres), where the "
                         "energy closure is F = 1 for any c, k, b_G, b_S, c_R: the data "
                         "cannot determine them; calibrate it on rows of non-spherical grains")
    if np.any(e >= 1.0):
        raise InputError(f"--dissipation shape: row(s) {_rows(e >= 1.0)} have e_n = 1: "
                         f"without inelastic dissipation a sheared flow has no steady state in "
                         f"balance mode and the closure's parameters are not determined; "
                         f"give rows with e_n < 1")


def automatically_held(data, restitution, fixed: dict, free=()) -> dict[str, tuple]:
    """{name: (value, why)}: the parameters these rows cannot determine, held at
    :data:`HOLD_AT` unless fixed or freed: k needs two shapes |r_g| > 0, b_G two volume
    fractions of non-spherical rows, b_C three, c_R and a_R two restitutions."""
    shaped = data["r_g"].to_numpy() != 0.0
    fractions = set(data["nu"].to_numpy()[shaped])
    counts = {"k": ("shapes |r_g|", set(np.abs(data["r_g"].to_numpy()[shaped])), 2),
              "b_G": ("volume fractions", fractions, 2),
              "c_R": ("restitutions e_n", set(np.asarray(restitution, float)[shaped]), 2),
              "a_R": ("restitutions e_n", set(np.asarray(restitution, float)[shaped]), 2),
              "b_C": ("volume fractions", fractions, 3)}
    out = {}
    for name, (what, values, needed) in counts.items():
        if name not in fixed and name not in free and len(values) < needed:
            shown = ", ".join(f"{v:g}" for v in sorted(values))
            out[name] = (HOLD_AT[name], f"{name} held at {HOLD_AT[name]:g}: the rows have "
                                        f"{len(values)} of the {what} ({shown}), it needs "
                                        f"{needed}")
    return out


def energy_parameters(fixed: dict, free=(), auto=None) -> tuple[list[str], dict]:
    """(the free parameters, the held ones with values) of the closure fit; ``auto``: the
    parameters held because the data cannot determine them (:func:`automatically_held`)."""
    unknown = [k for k in list(free) if k not in PARAMETERS]
    if unknown:
        raise InputError(f"--free {unknown[0]}: not a parameter of the energy closure; "
                         f"parameters: {', '.join(PARAMETERS)}")
    held = {k: v for k, v in HELD_BY_DEFAULT.items() if k not in free}
    held.update({k: v for k, (v, _) in (auto or {}).items()})
    held.update({k: v for k, v in fixed.items() if k in PARAMETERS})
    return [k for k in PARAMETERS if k not in held], held


def fit_energy_closure(data, phi, psi, alpha: float, restitution, nu_c: float,
                       fixed: dict, free=(), sigma_rel: float = 0.02,
                       absolute_sigma: bool = False, kicks=(0.0, "quadrature")):
    """Fit the closure to the measured T* in balance mode.

    ``phi``, ``psi`` (n,): the fitted values at the rows; ``restitution`` (n,); ``kicks``:
    (chi, form) of the relaxation of Eq. 10.
    Returns (estimates, stats, warnings, closure, predictions) with the predictions of
    :func:`~granular_fv.workflows.fit.model.balance_predictions` at the optimum.
    """
    check_calibration_rows(data, restitution)
    auto = automatically_held(data, restitution, fixed, free)
    names, held = energy_parameters(fixed, free, auto)
    for k, v in held.items():
        lo, hi = PARAMETER_BOUNDS[k]
        if not lo <= v <= hi:
            raise InputError(f"--fix {k}={v:g}: outside the energy closure's range {k} in "
                             f"[{lo:g}, {hi:g}]")
    nu, r_g = data["nu"].to_numpy(), data["r_g"].to_numpy()
    measured = data["Tstar"].to_numpy()
    err = (data["Tstar_err"].to_numpy() / measured if "Tstar_err" in data
           else np.full(len(data), sigma_rel))
    guesses = [None]

    def closure_of(p) -> EnergyClosure:
        values = {**held, **dict(zip(names, p, strict=True))}
        return EnergyClosure("shape", *(values[k] for k in PARAMETERS))

    def predict(p, keep=False):
        out = balance_predictions(nu, r_g, restitution, phi, psi, alpha, nu_c, closure_of(p),
                                  guesses[0], *kicks)
        if keep:
            guesses[0] = np.column_stack([out["Tstar"], out["A5"]])
        return out

    def residuals(p):
        t = predict(p)["Tstar"]
        return np.where(np.isfinite(t), np.log(np.where(t > 0, t, 1.0) / measured) / err, 1e6)

    lo = [PARAMETER_BOUNDS[k][0] for k in names]
    hi = [PARAMETER_BOUNDS[k][1] for k in names]
    if not names:
        raise InputError("--fix holds every parameter of the energy closure; nothing to fit")
    if len(data) <= len(names):
        raise InputError(f"--dissipation shape: {len(names)} free parameters of the energy "
                         f"closure ({', '.join(names)}) but {len(data)} row(s) of T*: no "
                         f"degrees of freedom to determine them; hold some (--fix "
                         f"{names[-1]}={HOLD_AT[names[-1]]:g}) or add rows")
    first = predict([ENERGY_START[k] for k in names], keep=True)  # warm starts for the search
    if not np.any(np.isfinite(first["Tstar"])):
        raise InputError("--dissipation shape: balance mode finds no steady state at any row "
                         "with the fitted phi, psi (see the warnings on them): the energy "
                         "closure cannot be calibrated from these rows")
    start = np.clip([ENERGY_START[k] for k in names], np.add(lo, 1e-9), np.subtract(hi, 1e-9))
    res = least_squares(residuals, start, bounds=(lo, hi), x_scale="jac", diff_step=1e-6,
                        xtol=1e-12, ftol=1e-12, max_nfev=400)
    cov, chi2, dof = covariance(res, absolute_sigma)
    std = np.sqrt(np.abs(np.diag(cov)))
    fitted = dict(zip(names, zip(res.x, std, strict=True), strict=True))
    best = predict(res.x)
    lost = ~np.isfinite(best["Tstar"])
    if np.any(lost):
        raise InputError(f"--dissipation shape: balance mode finds no steady state at row(s) "
                         f"{_rows(lost)} with the fitted phi, psi and closure: the energy "
                         f"closure cannot be calibrated from these rows")
    estimates = [Estimate(k, float(fitted[k][0]), float(fitted[k][1]),
                          determined=is_determined(*fitted[k], *PARAMETER_BOUNDS[k]))
                 if k in fitted else Estimate(k, float(held[k]), 0.0, fixed=True)
                 for k in PARAMETERS]
    stats = {"rows": int(len(data)), **goodness(chi2, dof), "success": bool(res.success)}
    label = "energy closure"
    warnings = [f"{label}: {why}" for _, why in auto.values()]
    warnings += parameter_warnings(label, names, res.x, cov, lo, hi,
                                  lambda k: f"--fix {k}={HOLD_AT[k]:g}", res.jac,
                                  ("k", "b_S", "b_G", "c"))
    errors = "the errors of T* (Tstar_err)" if "Tstar_err" in data else \
        f"the assumed relative errors of T* ({sigma_rel:g})"
    why = misfit_warning(label, "the measured T*", stats, errors)
    if why:
        warnings.append(why)
    closure = closure_of(res.x)
    return estimates, stats, warnings, closure, best
