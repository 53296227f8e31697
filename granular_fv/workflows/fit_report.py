"""Report of a calibration: the text summary and the residual and parameter plots."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from granular_fv.workflows.fit_estimation import FitResult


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


def report_text(result: FitResult) -> str:
    lines = [f"fit of Eq. 10 ({result.form} form) with the measured T*; alpha from Eq. 11"]
    lines += [f"  {e!r}" for e in result.estimates]
    for label, s in result.stats.items():
        lines.append(f"  [{label}] rows = {s['rows']}, chi2 = {s['chi2']:.4g}, "
                     f"dof = {s['dof']}")
    return "\n".join(lines)
