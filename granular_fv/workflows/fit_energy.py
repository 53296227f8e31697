"""Calibration of the energy closure of non-spherical grains from the measured T*.

With phi, psi (fitted with the measured T*) and alpha (Eq. 11) held, the parameters
[c, k, b_G, b_S] of the dissipation factor (docs/physics.md section 4,
:mod:`granular_fv.physics.energy_closure`) are fitted so that the steady homogeneous
shear flow in *balance* mode (T* from the energy balance, no measured T) reproduces the
measured T*: least squares of ``ln(T*_model / T*) / sigma`` with sigma the relative
error of T* (``Tstar_err / Tstar``, or the default scale).  b_S (alignment damping) is
held at 0 unless freed; any parameter can be held with ``fixed``.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares

from granular_fv.errors import InputError
from granular_fv.physics.energy_closure import PARAMETERS, EnergyClosure
from granular_fv.workflows.fit_diagnostics import (
    Estimate,
    covariance,
    goodness,
    misfit_warning,
    parameter_warnings,
)
from granular_fv.workflows.fit_model import balance_predictions

#: Start values and bounds of the fit of [c, k, b_G, b_S].
ENERGY_START = {"c": 5.0, "k": 2.0, "b_G": 0.1, "b_S": 0.0}
ENERGY_BOUNDS = {"c": (0.0, 200.0), "k": (0.2, 8.0), "b_G": (0.0, 20.0), "b_S": (0.0, 1.0)}
#: Held unless freed (``free``): the data rarely separate alignment from density.
HELD_BY_DEFAULT = {"b_S": 0.0}
#: The values the warnings suggest holding a parameter at (k = 2: the small-|r_g| law;
#: b_G = b_S = 0: no damping).
HOLD_AT = {"c": 5.0, "k": 2.0, "b_G": 0.0, "b_S": 0.0}


def energy_parameters(fixed: dict, free=()) -> tuple[list[str], dict]:
    """(the free parameters, the held ones with values) of the closure fit."""
    unknown = [k for k in list(free) if k not in PARAMETERS]
    if unknown:
        raise InputError(f"--free {unknown[0]}: not a parameter of the energy closure; "
                         f"parameters: {', '.join(PARAMETERS)}")
    held = {k: v for k, v in HELD_BY_DEFAULT.items() if k not in free}
    held.update({k: v for k, v in fixed.items() if k in PARAMETERS})
    return [k for k in PARAMETERS if k not in held], held


def fit_energy_closure(data, phi, psi, alpha: float, restitution, nu_c: float,
                       fixed: dict, free=(), sigma_rel: float = 0.02,
                       absolute_sigma: bool = False):
    """Fit the closure to the measured T* in balance mode.

    ``phi``, ``psi`` (n,): the fitted values at the rows; ``restitution`` (n,).
    Returns (estimates, stats, warnings, closure, predictions) with the predictions of
    :func:`~granular_fv.workflows.fit_model.balance_predictions` at the optimum.
    """
    names, held = energy_parameters(fixed, free)
    if any(v < ENERGY_BOUNDS[k][0] or v > ENERGY_BOUNDS[k][1] for k, v in held.items()):
        raise InputError("--fix: energy-closure values must lie in " + ", ".join(
            f"{k} in [{lo:g}, {hi:g}]" for k, (lo, hi) in ENERGY_BOUNDS.items()))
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
                                  guesses[0])
        if keep:
            guesses[0] = np.column_stack([out["Tstar"], out["A5"]])
        return out

    def residuals(p):
        t = predict(p)["Tstar"]
        return np.where(np.isfinite(t), np.log(np.where(t > 0, t, 1.0) / measured) / err, 1e6)

    lo = [ENERGY_BOUNDS[k][0] for k in names]
    hi = [ENERGY_BOUNDS[k][1] for k in names]
    if not names:
        raise InputError("--fix holds every parameter of the energy closure; nothing to fit")
    predict([ENERGY_START[k] for k in names], keep=True)  # warm starts for the search
    start = np.clip([ENERGY_START[k] for k in names], np.add(lo, 1e-9), np.subtract(hi, 1e-9))
    res = least_squares(residuals, start, bounds=(lo, hi), x_scale="jac", diff_step=1e-6,
                        xtol=1e-12, ftol=1e-12, max_nfev=400)
    cov, chi2, dof = covariance(res, absolute_sigma)
    std = np.sqrt(np.abs(np.diag(cov)))
    fitted = dict(zip(names, zip(res.x, std, strict=True), strict=True))
    estimates = [Estimate(k, float(fitted[k][0]), float(fitted[k][1])) if k in fitted
                 else Estimate(k, float(held[k]), 0.0, fixed=True) for k in PARAMETERS]
    stats = {"rows": int(len(data)), **goodness(chi2, dof), "success": bool(res.success)}
    label = "energy closure"
    warnings = parameter_warnings(label, names, res.x, cov, lo, hi,
                                  lambda k: f"--fix {k}={HOLD_AT[k]:g}", res.jac,
                                  ("k", "b_S", "b_G", "c"))
    errors = "the errors of T* (Tstar_err)" if "Tstar_err" in data else \
        f"the assumed relative errors of T* ({sigma_rel:g})"
    why = misfit_warning(label, "the measured T*", stats, errors)
    if why:
        warnings.append(why)
    closure = closure_of(res.x)
    return estimates, stats, warnings, closure, predict(res.x)
