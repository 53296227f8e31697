"""Least-squares fits of phi, psi (Eq. 10) and alpha (Eq. 11) to measurements.

The procedure, the two forms of phi and psi ("constant", "letter") and the
uncertainties are described in :mod:`granular_fv.workflows.fit` and
docs/studies.md (Calibration).
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from granular_fv.errors import InputError
from granular_fv.physics.orientation import (
    PHI_FIT_OBLATE,
    PHI_FIT_PROLATE,
    PSI_FIT,
    alignment_parameter_form,
    relaxation_parameter_form,
)
from granular_fv.workflows.fit_data import STRESS_COLUMNS
from granular_fv.workflows.fit_model import (
    dimensionless_viscosity,
    predicted_alignment,
    wrap_degrees,
)

# Messages keep the name of the public module granular_fv.workflows.fit.
log = logging.getLogger("granular_fv.workflows.fit")

#: Default measurement scales (standard deviations) when the data give none.
DEFAULT_SIGMA = {"S": 0.01, "theta": 1.0, "stress": 0.02}  # S, theta [deg], relative stress
#: Starting values of the letter form: the Fig. 2 caption.
LETTER_START = {**{f"a{i}_prolate": v for i, v in enumerate(PHI_FIT_PROLATE, start=1)},
                **{f"a{i}_oblate": v for i, v in enumerate(PHI_FIT_OBLATE, start=1)},
                **{f"b{i}": v for i, v in enumerate(PSI_FIT, start=1)}}
LETTER_BOUNDS = {"a1": (0.0, 5.0), "a2": (-100.0, 100.0), "a3": (0.05, 10.0),
                 "a4": (-5.0, 5.0), "b1": (1e-8, 100.0), "b2": (-20.0, 20.0),
                 "b3": (0.0, 20.0)}


@dataclass
class Estimate:
    """A fitted parameter."""

    name: str  # e.g. "phi[r_g=0.4]", "b2", "alpha"
    value: float  # best fit
    std: float  # standard uncertainty (nan if no degrees of freedom)
    fixed: bool = False  # held at its value, not fitted

    def __repr__(self) -> str:
        if self.fixed:
            return f"{self.name} = {self.value:.6g} (fixed)"
        return f"{self.name} = {self.value:.6g} +/- {self.std:.2g}"


@dataclass
class FitResult:
    """Fitted parameters, per-row predictions and fit statistics."""

    form: str  # "constant" or "letter"
    estimates: list = field(default_factory=list)  # Estimate, in order
    rows: pd.DataFrame | None = None  # data with model values and residuals
    stats: dict = field(default_factory=dict)  # chi2, dof, ... per fit

    def __getitem__(self, name: str) -> Estimate:
        for e in self.estimates:
            if e.name == name:
                return e
        raise KeyError(name)

    def to_dict(self) -> dict:
        return {"form": self.form, "stats": self.stats,
                "parameters": {e.name: {"value": e.value, "std": e.std, "fixed": e.fixed}
                               for e in self.estimates}}


def _covariance_std(res, absolute_sigma: bool) -> tuple[np.ndarray, float, int]:
    """Standard uncertainties from the Jacobian at the optimum."""
    jac = np.atleast_2d(res.jac)
    m, n = jac.shape
    dof = m - n
    chi2 = float(np.sum(res.fun**2))
    _, s, vt = np.linalg.svd(jac, full_matrices=False)
    keep = s > s[0] * 1e-12 if s.size else s.astype(bool)
    cov = (vt[keep].T / s[keep] ** 2) @ vt[keep]
    if not absolute_sigma:
        cov = cov * (chi2 / dof if dof > 0 else math.nan)
    return np.sqrt(np.diag(cov)), chi2, dof


def _column_or(data: pd.DataFrame, column: str, default: float) -> np.ndarray:
    """The values of ``column``, or ``default`` on every row if the data have no such column."""
    return data[column].to_numpy() if column in data else np.full(len(data), default)


def _weights(data: pd.DataFrame, sigma: dict) -> tuple[np.ndarray, np.ndarray]:
    return _column_or(data, "S_err", sigma["S"]), _column_or(data, "theta_err", sigma["theta"])


def _alignment_residuals(data, phi, psi, s_err, t_err):
    s, theta, _ = predicted_alignment(phi, psi, data["Tstar"].to_numpy())
    return np.concatenate([(s - data["S"].to_numpy()) / s_err,
                           wrap_degrees(theta - data["theta"].to_numpy()) / t_err])


def _fit_constant(data, per, sigma, absolute_sigma):
    estimates, stats, phi_rows, psi_rows = [], {}, np.zeros(len(data)), np.zeros(len(data))
    s_err, t_err = _weights(data, sigma)
    for key, group in data.groupby(list(per), sort=True):
        key = key if isinstance(key, tuple) else (key,)
        label = ",".join(f"{c}={v:g}" for c, v in zip(per, key, strict=True))
        idx = group.index.to_numpy()
        sub = data.loc[idx]

        def residuals(p, sub=sub, idx=idx):
            return _alignment_residuals(sub, np.full(len(sub), p[0]), np.full(len(sub), p[1]),
                                        s_err[idx], t_err[idx])

        start = [0.3 if sub["r_g"].mean() >= 0 else -0.3, 0.5]
        res = least_squares(residuals, start, bounds=([-1.0, 0.0], [1.0, np.inf]),
                            x_scale="jac", diff_step=1e-6, xtol=1e-12, ftol=1e-12)
        std, chi2, dof = _covariance_std(res, absolute_sigma)
        estimates += [Estimate(f"phi[{label}]", float(res.x[0]), float(std[0])),
                      Estimate(f"psi[{label}]", float(res.x[1]), float(std[1]))]
        stats[label] = {"rows": int(len(sub)), "chi2": chi2, "dof": dof,
                        "success": bool(res.success)}
        phi_rows[idx], psi_rows[idx] = res.x[0], res.x[1]
        if dof <= 0:
            log.warning("group %s: %d rows for 2 parameters; no uncertainty", label, len(sub))
    return estimates, stats, phi_rows, psi_rows


def _letter_parameters(data) -> list[str]:
    names = []
    if np.any(data["r_g"] >= 0):
        names += [f"a{i}_prolate" for i in range(1, 5)]
    if np.any(data["r_g"] < 0):
        names += [f"a{i}_oblate" for i in range(1, 5)]
    return names + ["b1", "b2", "b3"]


def _letter_values(names, values):
    p = dict(zip(names, values, strict=True))
    pro = [p.get(f"a{i}_prolate", LETTER_START[f"a{i}_prolate"]) for i in range(1, 5)]
    obl = [p.get(f"a{i}_oblate", LETTER_START[f"a{i}_oblate"]) for i in range(1, 5)]
    if "a1_prolate" not in p:  # oblate grains only: r_g = 0 rows use the oblate set
        pro = obl
    return pro, obl, [p["b1"], p["b2"], p["b3"]]


def _fit_letter(data, fixed, sigma, absolute_sigma):
    names = _letter_parameters(data)
    unknown = [k for k in fixed if k not in names]
    if unknown:
        raise InputError(f"--fix {unknown[0]}: not a parameter of this fit; parameters: "
                         f"{', '.join(names)}")
    free = [k for k in names if k not in fixed]
    if not free:
        raise InputError("--fix holds every parameter; nothing to fit")
    s_err, t_err = _weights(data, sigma)
    nu, r_g = data["nu"].to_numpy(), data["r_g"].to_numpy()

    def full(p):
        values = dict(fixed)
        values.update(zip(free, p, strict=True))
        return [values[k] for k in names]

    def parameters(p):
        pro, obl, b = _letter_values(names, full(p))
        return alignment_parameter_form(r_g, pro, obl), relaxation_parameter_form(nu, r_g, b)

    def residuals(p):
        phi, psi = parameters(p)
        if np.any(np.abs(phi) >= 1.0) or not np.all(np.isfinite(psi)) or np.any(psi < 0):
            return np.full(2 * len(data), 1e6)
        return _alignment_residuals(data, phi, psi, s_err, t_err)

    lo = [LETTER_BOUNDS[k.split("_")[0]][0] for k in free]
    hi = [LETTER_BOUNDS[k.split("_")[0]][1] for k in free]
    start = np.clip([LETTER_START[k] for k in free], np.add(lo, 1e-9), np.subtract(hi, 1e-9))
    res = least_squares(residuals, start, bounds=(lo, hi), x_scale="jac", diff_step=1e-6,
                        xtol=1e-12, ftol=1e-12, max_nfev=2000)
    std, chi2, dof = _covariance_std(res, absolute_sigma)
    estimates = []
    fitted = dict(zip(free, zip(res.x, std, strict=True), strict=True))
    for k in names:
        if k in fitted:
            estimates.append(Estimate(k, float(fitted[k][0]), float(fitted[k][1])))
        else:
            estimates.append(Estimate(k, float(fixed[k]), 0.0, fixed=True))
    phi, psi = parameters(res.x)
    stats = {"all": {"rows": int(len(data)), "chi2": chi2, "dof": dof,
                     "success": bool(res.success), "message": res.message}}
    return estimates, stats, phi, psi


def _fit_alpha(data, a5, column, restitution, nu_c, sigma_rel, absolute_sigma):
    """alpha from measured stress by Eq. 11 (linear least squares in alpha)."""
    e = _column_or(data, "e_n", restitution)
    tstar = data["Tstar"].to_numpy()
    factor = np.sqrt(tstar) if column == "tau_star" else np.ones(len(data))
    measured = data[column].to_numpy()
    err = _column_or(data, "stress_err", sigma_rel)
    nu = data["nu"].to_numpy()

    def model(alpha):
        return dimensionless_viscosity(nu, e, nu_c, a5, alpha) * factor

    res = least_squares(lambda p: (model(p[0]) / measured - 1.0) / err, [1.0],
                        x_scale="jac", diff_step=1e-6, xtol=1e-14, ftol=1e-14)
    std, chi2, dof = _covariance_std(res, absolute_sigma)
    return Estimate("alpha", float(res.x[0]), float(std[0])), model(res.x[0]), \
        {"rows": int(len(data)), "chi2": chi2, "dof": dof, "column": column}


def fit_measurements(data: pd.DataFrame, form: str = "constant", per=("r_g",),
                     fixed: dict | None = None, restitution: float = 0.95,
                     nu_c: float = 0.67, sigma: dict | None = None,
                     absolute_sigma: bool = False, fit_alpha: bool = True) -> FitResult:
    """Fit phi, psi (and alpha if a stress column is present) to checked data.

    ``data``: a table as returned by :func:`read_measurements`.  ``form``:
    "constant" (one phi, psi per group of ``per`` columns) or "letter" (the
    Fig. 2 forms; ``fixed`` holds chosen parameters, e.g. {"a1_prolate": 0.75}).
    ``sigma``: measurement scales {"S", "theta" [deg], "stress" (relative)}
    where the data have no S_err / theta_err / stress_err columns.
    """
    sigma = {**DEFAULT_SIGMA, **(sigma or {})}
    data = data.reset_index(drop=True)
    if form == "constant":
        bad = [c for c in per if c not in data]
        if bad:
            raise InputError(f"--per {bad[0]}: no such column; columns: "
                             f"{', '.join(data.columns)}")
        estimates, stats, phi, psi = _fit_constant(data, tuple(per), sigma, absolute_sigma)
    elif form == "letter":
        estimates, stats, phi, psi = _fit_letter(data, dict(fixed or {}), sigma,
                                                 absolute_sigma)
    else:
        raise InputError(f"--form {form!r}: must be one of 'constant', 'letter'")
    s, theta, a5 = predicted_alignment(phi, psi, data["Tstar"].to_numpy())
    rows = data.copy()
    rows["phi"], rows["psi"] = phi, psi
    rows["S_model"], rows["theta_model"] = s, theta
    rows["S_residual"] = s - data["S"]
    rows["theta_residual"] = wrap_degrees(theta - data["theta"].to_numpy())
    column = next((c for c in STRESS_COLUMNS if c in data), None)
    if fit_alpha and column:
        alpha, stress_model, alpha_stats = _fit_alpha(data, a5, column, restitution, nu_c,
                                                      sigma["stress"], absolute_sigma)
        estimates.append(alpha)
        stats["alpha"] = alpha_stats
        rows[f"{column}_model"] = stress_model
        rows["stress_residual"] = stress_model / data[column] - 1.0
    return FitResult(form, estimates, rows, stats)
