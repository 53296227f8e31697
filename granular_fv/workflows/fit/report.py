"""Report of a calibration: the text summary, the TOML fragment for cases, and the residual
and parameter plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_fv.physics.energy_closure import PARAMETERS as ENERGY_NAMES
from granular_fv.physics.parameter_table import ParameterTable
from granular_fv.workflows.fit.estimation import FitResult
from granular_fv.workflows.fit.validation import summary


def _pyplot():
    """matplotlib.pyplot on the non-interactive Agg backend (imported when plotting)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(plt, fig, path) -> Path:
    """Write ``fig`` as PNG at 120 dpi and close it."""
    path = Path(path)
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def plot_residuals(result: FitResult, path) -> Path:
    """Residuals of S, theta (and stress) against nu, one colour per r_g (PNG)."""
    plt = _pyplot()
    rows = result.rows
    panels = [("S_residual", "S model - measured"),
              ("theta_residual", "theta model - measured [deg]")]
    if "stress_residual" in rows:
        panels.append(("stress_residual", "stress model / measured - 1"))
    if "Tstar_balance_residual" in rows:
        panels.append(("Tstar_balance_residual", "T* balance mode / measured - 1"))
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
    return _save(plt, fig, path)


def plot_parameters(result: FitResult, path) -> Path | None:
    """Fitted constant phi and psi per group with 1-sigma bars (PNG)."""
    plt = _pyplot()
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
    return _save(plt, fig, path)


def _number(v: float) -> str:
    """A TOML float that reads back to the same float."""
    return repr(float(v)) if np.isfinite(v) else ("nan" if np.isnan(v) else
                                                  ("inf" if v > 0 else "-inf"))


def _toml_value(value) -> str:
    if isinstance(value, ParameterTable):
        return "[" + ", ".join("[" + ", ".join(_number(v) for v in row) + "]"
                               for row in value.rows) + "]"
    return "[" + ", ".join(_number(v) for v in value) + "]"


def parameters_toml(result: FitResult, source: str = "") -> str:
    """The calibrated parameters as a TOML fragment a case can use directly:
    ``granular-fv run CASE.toml --set-file parameters.toml`` (docs/studies.md)."""
    lines = [f"# Calibrated by granular-fv fit{' of ' + source if source else ''} "
             f"({result.form} form); merge into a case with",
             "#   granular-fv run CASE.toml --set-file THIS_FILE",
             "# (keys set here replace the case's; --set on the command line comes last)."]
    unknown = [e.name for e in result.estimates if not e.determined
               and e.name not in ENERGY_NAMES]
    if unknown:
        lines.append(f"# The data do not determine {', '.join(unknown)} (see the report's "
                     f"warnings): their values below are not calibrated.")
    lines += ["", "[material]"]
    if result.alpha is not None:
        e = result["alpha"]
        note = "held" if e.fixed else f"+/- {e.std:.2g}, Eq. 11, alpha <= 1 (Eq. 7)"
        lines.append(f"alpha = {_number(e.value)}  # {note}")
    lines.append(f"nu_c = {_number(result.nu_c)}  # the critical volume fraction of the fit")
    if result.orientation is not None:
        o = result.orientation
        lines += ["", "[orientation]"]
        if o.phi is None:  # the Fig. 2 forms with fitted coefficients
            lines.append(f"phi = {_toml_value(o.phi_prolate + o.phi_oblate)}  "
                         f"# a1..a4 prolate, then oblate")
            names = "b1, b2, b3, b4" if len(o.psi_coefficients) > 3 else "b1, b2, b3"
            lines.append(f"psi = {_toml_value(o.psi_coefficients)}  # {names}")
            if o.shear_relaxation != 0.0:
                lines.append(f"shear_relaxation = {_number(o.shear_relaxation)}  # chi")
                lines.append(f'shear_relaxation_form = "{o.shear_relaxation_form}"')
            if o.caging != 0.0:
                lines.append(f"phi_caging = {_number(o.caging)}  # cage (homogeneous_shear "
                             f"only)")
        else:
            kind = "[nu, r_g, value]" if o.phi.per_nu else "[r_g, value]"
            lines.append(f"# tables, rows {kind}, interpolated (docs/physics.md section 5)")
            lines.append(f"phi = {_toml_value(o.phi)}")
            lines.append(f"psi = {_toml_value(o.psi)}")
    if result.closure is not None:
        values = [result[k].value for k in ENERGY_NAMES]
        unknown = [k for k in ENERGY_NAMES if not result[k].determined]
        lines += ["", "[temperature]", "# Gamma times F = 1 + c |r_g|^k (1 - b_S S)/(1 + b_G "
                  "G + (b_C |r_g|^m_C G)^4)",
                  "#   + c_R |r_g|^k_R (1 + e)^2 s^p_R (1 - q_R s)/(1 - e^2 + a_R (1 + e)^2 s), "
                  "s = 1/(1 + (b_C |r_g|^m_C G)^4), G = nu g0",
                  "# (docs/physics.md section 4)",
                  "# " + ", ".join(repr(result[k]) for k in ENERGY_NAMES)]
        line = f"dissipation = {_toml_value(values)}  # [{', '.join(ENERGY_NAMES)}]"
        if unknown:  # never written as calibrated
            lines += [f"# not calibrated: the data do not determine {', '.join(unknown)} "
                      f"(see the report's warnings); hold them with --fix and refit", "# " + line]
        else:
            lines.append(line)
    return "\n".join(lines) + "\n"


def _summary_lines(table, indent: str = "    ") -> list[str]:
    lines = []
    for column, v in summary(table).items():
        pct = "viscosity" in column or "Tstar" in column
        f = (lambda x: f"{100 * x:.1f} %") if pct else (lambda x: f"{x:.3g}")
        lines.append(f"{indent}{column}: {f(v['max_abs'])}, {f(v['rms'])}")
    return lines


def report_text(result: FitResult) -> str:
    lines = [f"fit of Eq. 10 ({result.form} form) with the measured T*; alpha from Eq. 11"
             + ("; energy closure from T* in balance mode" if result.closure else "")]
    lines += [f"  {e!r}" for e in result.estimates]
    for label, s in result.stats.items():
        reduced = s.get("reduced_chi2", float("nan"))
        lines.append(f"  [{label}] rows = {s['rows']}, chi2 = {s['chi2']:.4g}, "
                     f"dof = {s['dof']}, reduced chi2 = {reduced:.3g}")
    rows = result.rows
    if rows is not None and "Tstar_balance_residual" in rows:
        lines.append("  balance mode (no measured T), per row: nu, r_g, T* error, S error, "
                     "theta error [deg], viscosity error")
        for _, r in rows.iterrows():
            visc = 100 * r.get("viscosity_balance_residual", float("nan"))
            temp = 100 * r["Tstar_balance_residual"]
            lines.append(f"    {r['nu']:.3g}  {r['r_g']:.4g}  {temp:+.1f} %  "
                         f"{r['S_balance_residual']:+.3f}  "
                         f"{r['theta_balance_residual']:+.2f}  {visc:+.1f} %")
    if result.leave_one_out is not None:
        lines.append("  leave-one-out (each row predicted by a fit to the others): largest |error|"
                     ", rms")
        lines += _summary_lines(result.leave_one_out)
    if result.leave_restitution_out is not None:
        table = result.leave_restitution_out
        lines.append("  leave-one-restitution-out (the rows at each e_n predicted by a fit to the "
                     "other e_n): largest |error|, rms")
        for e, part in table.groupby("e_n"):
            lines.append(f"   e_n = {e:g} predicted:")
            if "failed" in part and part["failed"].notna().all():
                lines.append(f"      not predicted: the fit to the other rows failed: "
                             f"{part['failed'].iloc[0]}")
                continue
            lines += _summary_lines(part, "      ")
    if result.warnings:
        lines.append(f"  {len(result.warnings)} warning(s):")
        lines += [f"  WARNING {w}" for w in result.warnings]
    return "\n".join(lines)
