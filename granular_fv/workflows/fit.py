"""Calibration of phi, psi (Eq. 10) and alpha (Eq. 11) against measurements.

The letter's procedure: for measured steady homogeneous shear flows (from
discrete simulations) with volume fraction nu, aspect ratio r_g and measured
temperature T* = T/(d gamma_dot)^2, phi and psi are chosen by least squares so
that the steady solution of Eq. 10 *with the measured T** reproduces the
measured alignment S and director angle theta.  Then alpha follows from the
measured shear stress by Eq. 11, ``tau = eta gamma_dot [1 - 3 alpha (A'_xx +
A'_yy)]``, with the A of the fitted Eq. 10 and eta of Eq. 3 (closures).

Two forms of phi and psi:

- ``constant``: one phi and one psi per group of rows (default: per r_g; the
  letter fitted every (r_g, nu, e_n) separately: ``per = ("r_g", "nu", "e_n")``);
- ``letter``: the Fig. 2 caption forms fitted across all rows,
  ``phi(r_g) = a1 atan(a2 |r_g|^a3 + a4)`` (separate a's for prolate r_g >= 0
  and oblate r_g < 0 grains) and ``psi(nu, r_g) = b1 nu^b2 (1 - |r_g|)^b3``.

In homogeneous simple shear the steady A of Eq. 10 depends on phi and on
``psi T*^(1/2)`` only, so units drop out: the solve uses d = 1, gamma_dot = 1,
T = T*.  Standard uncertainties come from the Jacobian at the optimum,
``cov = s^2 (J^T J)^-1`` with the residual variance ``s^2 = |r|^2/(m - n)``
(residuals are weighted by the given or default measurement scales; only their
ratio matters unless ``absolute_sigma``).  alpha's uncertainty is conditional
on the fitted phi and psi.
"""

from __future__ import annotations

import csv
import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd
from scipy.optimize import least_squares

from granular_fv.errors import InputError
from granular_fv.physics import closures
from granular_fv.physics.invariants import orientation_admissible
from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    PHI_FIT_OBLATE,
    PHI_FIT_PROLATE,
    PSI_FIT,
    OrientationParameters,
    alignment,
    alignment_parameter_form,
    orientation_rate,
    orientation_rate_jacobian,
    relaxation_parameter_form,
)
from granular_fv.physics.stress import simple_shear_stress
from granular_fv.physics.tensors import simple_shear_gradient, unpack_orientation
from granular_fv.problems.homogeneous_shear import HomogeneousShear

log = logging.getLogger(__name__)

REQUIRED_COLUMNS = ("nu", "r_g", "Tstar", "S", "theta")
STRESS_COLUMNS = ("viscosity_star", "tau_star")
OPTIONAL_COLUMNS = ("e_n", "S_err", "theta_err", *STRESS_COLUMNS, "stress_err")
#: Default measurement scales (standard deviations) when the data give none.
DEFAULT_SIGMA = {"S": 0.01, "theta": 1.0, "stress": 0.02}  # S, theta [deg], relative stress
#: Starting values of the letter form: the Fig. 2 caption.
LETTER_START = {**{f"a{i}_prolate": v for i, v in enumerate(PHI_FIT_PROLATE, start=1)},
                **{f"a{i}_oblate": v for i, v in enumerate(PHI_FIT_OBLATE, start=1)},
                **{f"b{i}": v for i, v in enumerate(PSI_FIT, start=1)}}
LETTER_BOUNDS = {"a1": (0.0, 5.0), "a2": (-100.0, 100.0), "a3": (0.05, 10.0),
                 "a4": (-5.0, 5.0), "b1": (1e-8, 100.0), "b2": (-20.0, 20.0),
                 "b3": (0.0, 20.0)}


# --- reading and checking measurements ---------------------------------------


def _check_row(name: str, value: float, nu_c: float) -> str | None:
    """Why a value is invalid for column ``name``, or None."""
    if not math.isfinite(value):
        return "must be a finite number"
    checks = {
        "nu": (0.0 < value < nu_c, f"must be in (0, nu_c = {nu_c:g})"),
        "r_g": (abs(value) < 1.0, "must be in (-1, 1)"),
        "Tstar": (value > 0.0, "must be in (0, inf)"),
        "S": (0.0 <= value <= 1.0, "must be in [0, 1]"),
        "theta": (-90.0 < value <= 90.0, "must be in (-90, 90] degrees"),
        "e_n": (0.0 < value <= 1.0, "must be in (0, 1]"),
    }
    ok, why = checks.get(name, (value > 0.0, "must be in (0, inf)"))
    return None if ok else why


def read_measurements(path, nu_c: float = 0.67) -> pd.DataFrame:
    """Read and check a measurement CSV; InputError names each bad row and column.

    Required columns: nu, r_g, Tstar, S, theta [deg]; optional e_n,
    viscosity_star (tau/(rho_p d T^(1/2) gamma_dot)) or tau_star
    (tau/(rho_p d^2 gamma_dot^2)), and standard deviations S_err, theta_err
    [deg], stress_err (relative).  Other columns are kept and ignored.
    Rows are numbered from 1 (the first data row, line 2 of the file).
    """
    path = Path(path)
    try:
        with path.open(newline="") as f:
            reader = csv.DictReader(f)
            header = [h.strip() for h in (reader.fieldnames or [])]
            rows = [{(k or "").strip(): v for k, v in r.items()} for r in reader]
    except FileNotFoundError:
        raise InputError(f"{path}: no such data file") from None
    missing = [c for c in REQUIRED_COLUMNS if c not in header]
    if missing:
        raise InputError(f"{path}: missing column {missing[0]!r} (required: "
                         f"{', '.join(REQUIRED_COLUMNS)}; found: {', '.join(header) or 'none'})")
    if not rows:
        raise InputError(f"{path}: no data rows")
    checked = [c for c in (*REQUIRED_COLUMNS, *OPTIONAL_COLUMNS) if c in header]
    problems, data = [], {c: [] for c in checked}
    for number, row in enumerate(rows, start=1):
        for column in checked:
            text = row.get(column)
            text = "" if text is None else text.strip()
            where = f"{path}: row {number} (line {number + 1}), column {column}"
            if text == "":
                problems.append(f"{where}: missing value")
                data[column].append(math.nan)
                continue
            try:
                value = float(text)
            except ValueError:
                problems.append(f"{where} = {text!r}: not a number")
                data[column].append(math.nan)
                continue
            why = _check_row(column, value, nu_c)
            if why:
                problems.append(f"{where} = {text}: {why}")
            data[column].append(value)
    if problems:
        more = f"\n  ... and {len(problems) - 20} more" if len(problems) > 20 else ""
        raise InputError(f"{len(problems)} invalid value(s) in {path}:\n  "
                         + "\n  ".join(problems[:20]) + more)
    return pd.DataFrame(data)


# --- the model ---------------------------------------------------------------


def steady_orientation(phi, psi, tstar, tol: float = 1e-13, max_iter: int = 50) -> np.ndarray:
    """Steady A of Eq. 10 in homogeneous simple shear with prescribed T*, row by row.

    ``phi``, ``psi`` (dimensionless) and ``tstar`` = T/(d gamma_dot)^2 are
    arrays (n,); returns A as five components (n, 5).  Batched Newton on
    (A_xx, A_yy, A_xy) (A_xz = A_yz = 0 in simple shear) from the isotropic
    state, with the exact Jacobian of Eq. 10
    (:func:`granular_fv.physics.orientation.orientation_rate_jacobian`); rows
    that do not converge to an admissible A
    (:func:`granular_fv.physics.invariants.orientation_admissible`) are solved by
    :meth:`granular_fv.problems.homogeneous_shear.HomogeneousShear.steady_state`.
    """
    phi, psi, tstar = np.broadcast_arrays(*(np.asarray(v, dtype=float) for v in
                                            (phi, psi, tstar)))
    phi, psi, tstar = phi.ravel(), psi.ravel(), tstar.ravel()
    n = phi.size
    l = simple_shear_gradient(1.0)
    # A is affine in the unknowns x: A(x) = A(0) + sum_k x_k E_k
    directions = unpack_orientation(np.eye(5)[:3]) - unpack_orientation(np.zeros(5))
    rows, cols = (0, 1, 0), (0, 1, 1)  # the equations: (A_xx, A_yy, A_xy) of DA/Dt

    def orientation_of(x):
        a5 = np.zeros((n, 5))
        a5[:, :3] = x
        return unpack_orientation(a5)

    def rate(x):
        da = orientation_rate(orientation_of(x), l, tstar, 1.0, phi[:, None, None], psi)
        return da[:, rows, cols]

    x = np.tile([1 / 3, 1 / 3, 0.0], (n, 1))
    converged = np.zeros(n, bool)
    for _ in range(max_iter):
        f = rate(x)
        jac = orientation_rate_jacobian(orientation_of(x), l, tstar, 1.0, phi, psi,
                                        directions)[:, :, rows, cols].swapaxes(1, 2)
        try:
            step = np.linalg.solve(jac, -f[..., None])[..., 0]
        except np.linalg.LinAlgError:
            break
        x = x + step
        converged = np.max(np.abs(step), axis=1) < tol * 10 + 1e-15
        if np.all(np.max(np.abs(rate(x)), axis=1) < tol) or np.all(converged):
            break
    a5 = np.zeros((n, 5))
    a5[:, :3] = x
    resid = np.max(np.abs(rate(x)), axis=1)
    bad = ~((resid < 1e-10) & orientation_admissible(unpack_orientation(a5)))
    for i in np.flatnonzero(bad):
        problem = HomogeneousShear(Material(1.0, 1.0), OrientationParameters(phi[i], psi[i]),
                                   0.5, 1.0, "prescribed", float(tstar[i]))
        a5[i] = problem.steady_state()[1]
    return a5


def predicted_alignment(phi, psi, tstar) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(S, theta [deg], A5) of the steady Eq. 10 for each row."""
    a5 = steady_orientation(phi, psi, tstar)
    s, _, theta = alignment(unpack_orientation(a5))
    return s, theta, a5


def dimensionless_viscosity(nu, restitution, nu_c, a5, alpha) -> np.ndarray:
    """tau/(rho_p d T^(1/2) gamma_dot) of Eq. 11 with eta of Eq. 3 (closures).

    eta/(rho_p d T^(1/2)) is :func:`granular_fv.physics.closures.shear_viscosity_factor`
    and tau of Eq. 11 :func:`granular_fv.physics.stress.simple_shear_stress`.
    """
    eta = closures.shear_viscosity_factor(np.asarray(nu, dtype=float),
                                          np.asarray(restitution, dtype=float), nu_c)
    return simple_shear_stress(eta, 1.0, unpack_orientation(a5), alpha)


def _wrap_degrees(d):
    """Angle difference in (-90, 90] degrees (a director has no sign)."""
    return (np.asarray(d) + 90.0) % 180.0 - 90.0


# --- fitting -------------------------------------------------------------------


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


def _weights(data: pd.DataFrame, sigma: dict) -> tuple[np.ndarray, np.ndarray]:
    s_err = data["S_err"].to_numpy() if "S_err" in data else np.full(len(data), sigma["S"])
    t_err = data["theta_err"].to_numpy() if "theta_err" in data \
        else np.full(len(data), sigma["theta"])
    return s_err, t_err


def _alignment_residuals(data, phi, psi, s_err, t_err):
    s, theta, _ = predicted_alignment(phi, psi, data["Tstar"].to_numpy())
    return np.concatenate([(s - data["S"].to_numpy()) / s_err,
                           _wrap_degrees(theta - data["theta"].to_numpy()) / t_err])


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
    e = data["e_n"].to_numpy() if "e_n" in data else np.full(len(data), restitution)
    tstar = data["Tstar"].to_numpy()
    factor = np.sqrt(tstar) if column == "tau_star" else np.ones(len(data))
    measured = data[column].to_numpy()
    err = data["stress_err"].to_numpy() if "stress_err" in data \
        else np.full(len(data), sigma_rel)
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
    rows["theta_residual"] = _wrap_degrees(theta - data["theta"].to_numpy())
    column = next((c for c in STRESS_COLUMNS if c in data), None)
    if fit_alpha and column:
        alpha, stress_model, alpha_stats = _fit_alpha(data, a5, column, restitution, nu_c,
                                                      sigma["stress"], absolute_sigma)
        estimates.append(alpha)
        stats["alpha"] = alpha_stats
        rows[f"{column}_model"] = stress_model
        rows["stress_residual"] = stress_model / data[column] - 1.0
    return FitResult(form, estimates, rows, stats)


# --- report and plots ------------------------------------------------------------


def plot_residuals(result: FitResult, path) -> Path:
    """Residuals of S, theta (and stress) against nu, one colour per r_g (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result.rows
    panels = [("S_residual", "S model - measured"),
              ("theta_residual", "theta model - measured [deg]")]
    if "stress_residual" in rows:
        panels.append(("stress_residual", "stress model / measured - 1"))
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.6),
                             constrained_layout=True)
    cmap = plt.get_cmap("coolwarm")
    for ax, (column, label) in zip(np.atleast_1d(axes), panels, strict=True):
        for r, group in rows.groupby("r_g"):
            ax.plot(group["nu"], group[column], "o", color=cmap((r + 1) / 2), ms=4,
                    label=f"r_g = {r:g}")
        ax.axhline(0.0, color="k", lw=0.8)
        ax.set_xlabel("nu")
        ax.set_ylabel(label)
    np.atleast_1d(axes)[0].legend(fontsize=6, ncol=2)
    fig.suptitle(f"granular-fv fit ({result.form} form): residuals")
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_parameters(result: FitResult, path) -> Path | None:
    """Fitted constant phi and psi per group with 1-sigma bars (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups = [e for e in result.estimates if e.name.startswith("phi[")]
    if result.form != "constant" or not groups:
        return None
    fig, axes = plt.subplots(1, 2, figsize=(8.4, 3.6), constrained_layout=True)
    for ax, symbol in zip(axes, ("phi", "psi"), strict=True):
        est = [e for e in result.estimates if e.name.startswith(symbol + "[")]
        ax.errorbar(range(len(est)), [e.value for e in est], yerr=[e.std for e in est],
                    fmt="o", capsize=3)
        ax.set_xticks(range(len(est)), [e.name[len(symbol) + 1:-1] for e in est],
                      rotation=45, fontsize=7)
        ax.set_ylabel(symbol)
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def report_text(result: FitResult) -> str:
    lines = [f"fit of Eq. 10 ({result.form} form) with the measured T*; alpha from Eq. 11"]
    lines += [f"  {e!r}" for e in result.estimates]
    for label, s in result.stats.items():
        lines.append(f"  [{label}] rows = {s['rows']}, chi2 = {s['chi2']:.4g}, "
                     f"dof = {s['dof']}")
    return "\n".join(lines)


def _parse_fixed(items) -> dict:
    fixed = {}
    for item in items or []:
        for part in item.split(","):
            if "=" not in part:
                raise InputError(f"--fix {part!r}: expected NAME=VALUE")
            k, v = part.split("=", 1)
            try:
                fixed[k.strip()] = float(v)
            except ValueError:
                raise InputError(f"--fix {part!r}: {v!r} is not a number") from None
    return fixed


def main(args) -> int:
    """``granular-fv fit DATA.csv [--form constant|letter] [--per COLS] [--fix K=V] ...``."""
    nu_c = getattr(args, "nu_c", 0.67)
    data = read_measurements(args.data, nu_c=nu_c)
    per = tuple(c.strip() for c in getattr(args, "per", "r_g").split(",") if c.strip())
    sigma = {"S": getattr(args, "sigma_s", DEFAULT_SIGMA["S"]),
             "theta": getattr(args, "sigma_theta", DEFAULT_SIGMA["theta"]),
             "stress": getattr(args, "sigma_stress", DEFAULT_SIGMA["stress"])}
    result = fit_measurements(data, form=getattr(args, "form", "constant"), per=per,
                              fixed=_parse_fixed(getattr(args, "fix", [])),
                              restitution=getattr(args, "restitution", 0.95), nu_c=nu_c,
                              sigma=sigma, absolute_sigma=getattr(args, "absolute_sigma",
                                                                  False))
    out = Path(args.output) if getattr(args, "output", None) else \
        Path(Path(args.data).stem + "_fit")
    out.mkdir(parents=True, exist_ok=True)
    (out / "parameters.json").write_text(json.dumps(result.to_dict(), indent=1))
    result.rows.to_csv(out / "rows.csv", index=False)
    written = [out / "parameters.json", out / "rows.csv"]
    if not getattr(args, "no_plots", False):
        written.append(plot_residuals(result, out / "residuals.png"))
        p = plot_parameters(result, out / "parameters.png")
        if p:
            written.append(p)
    print(report_text(result))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
