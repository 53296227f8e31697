"""What the calibrated energy closure buys: rods in steady homogeneous shear, for docs/physics.md.

    python scripts/energy_closure_figure.py

T*, S, theta and the dimensionless viscosity tau/(rho_p d T^(1/2) gamma_dot) against nu
for the measured rods of tests/data/dem_rods_shear.csv (l/d = 2 and 3, r_g = 1/3 and
1/2, e_n = 0.95):

* symbols: the measurements (error bars: their standard errors);
* open symbols, dashed: the letter's procedure, the Fig. 2 caption fits of phi, psi and
  alpha = 1 with the *measured* T (T* panel: the measured T itself);
* dotted: the product before calibration, in balance mode (caption phi, psi, alpha = 1,
  the sphere energy closure): no measured T;
* dash-dotted: calibrated phi, psi (tables per (nu, r_g)) and alpha, but the sphere
  energy closure, in balance mode;
* solid: the calibrated product in balance mode (the same, with the calibrated energy
  closure), the run a user makes with ``--set-file parameters.toml``.

The calibration is ``granular-fv fit tests/data/dem_rods_shear.csv --per r_g,nu
--dissipation shape`` (:func:`granular_fv.workflows.fit.fit_measurements`).  Between and
past the measured nu the calibrated curves use the tables' interpolation (phi linear, ln psi
linear in ln nu).  Writes docs/figures/energy_closure.png and prints the per-row residuals.

Across restitution (docs/figures/energy_closure_restitution.png): T*, S and theta against nu
for the rods of both shared data files (e_n = 0.95 and 0.6), the measurements, the product
calibrated on all ten rows in one command (``granular-fv fit tests/data/dem_rods_shear.csv
tests/data/dem_rods_shear_e06.csv --form letter --dissipation shape --shear-relaxation
additive --fix a1_prolate=0.75,a4_prolate=0.05,b_G=0,k_R=3,q_R=1,m_C=2,chi=0.188063 --free
b_C,c_R,cage``: the exchange lost by caged rods only, the Smoluchowski kicks and psi's
restitution factor, and phi's caging) in balance mode (solid), the same phi, psi, alpha with
the sphere closure in balance mode (dotted), and at e_n = 0.6 the prediction of the same
calibration made on the e_n = 0.95 rows alone (dashed: its leave-one-restitution-out fit).
Runs in about 30 s.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_fv.physics.energy_closure import SPHERE  # noqa: E402
from granular_fv.physics.material import Material  # noqa: E402
from granular_fv.physics.orientation import OrientationParameters  # noqa: E402
from granular_fv.physics.shear_relaxation import SMOLUCHOWSKI_CHI  # noqa: E402
from granular_fv.problems.homogeneous_shear import HomogeneousShear  # noqa: E402
from granular_fv.workflows.fit import (  # noqa: E402
    fit_measurements,
    read_measurements,
    read_tables,
)

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data" / "dem_rods_shear.csv"
DATA_E06 = ROOT / "tests" / "data" / "dem_rods_shear_e06.csv"
OUT = ROOT / "docs" / "figures" / "energy_closure.png"
OUT_RESTITUTION = ROOT / "docs" / "figures" / "energy_closure_restitution.png"
#: The calibration across restitution (docs/physics.md section 4): the letter form's a1, a4
#: held at the caption's values (two shapes fix two a's), the gradual density fading of the
#: closure off (b_G = 0: the dense switch carries it), the exchange lost by caged rods only
#: (q_R = 1) with the switch's group b_C |r_g|^2 G (m_C = 2), the exchange as |r_g|^3, and the
#: additive kicks at the Smoluchowski chi of the collision frequency.
LETTER_FIXED = {"a1_prolate": 0.75, "a4_prolate": 0.05, "b_G": 0.0, "k_R": 3.0, "q_R": 1.0,
                "m_C": 2.0, "chi": float(SMOLUCHOWSKI_CHI)}
LETTER_OPTIONS = dict(form="letter", fixed=LETTER_FIXED, dissipation="shape",
                      free=("b_C", "c_R", "cage"), shear_relaxation="additive", quiet=True)
NU_C = 0.67
COLOURS = {1 / 3: "tab:blue", 0.5: "tab:red"}
PANELS = (("Tstar", "T* = T/(d gamma_dot)^2"), ("S", "S"), ("theta", "theta [deg]"),
          ("viscosity_star", "tau/(rho_p d T^(1/2) gamma_dot)"))


def homogeneous(nu, r_g, e, alpha, orientation, closure, mode="balance", tstar=None):
    """Diagnostics of the steady homogeneous state (d = gamma_dot = 1)."""
    problem = HomogeneousShear(Material(1.0, 1.0, e, r_g, alpha, NU_C), orientation, nu, 1.0,
                               mode, tstar, energy_closure=closure)
    return {k: float(v) for k, v in problem.diagnostics(*problem.steady_state()).items()}


def main() -> None:
    data = read_measurements(DATA)
    result = fit_measurements(data, per=("r_g", "nu"), dissipation="shape", quiet=True)
    alpha, calibrated, closure = result.alpha, result.orientation, result.closure
    caption = OrientationParameters()
    nus = np.linspace(0.28, 0.52, 25)
    fig, axes = plt.subplots(2, 2, figsize=(9.6, 7.4), constrained_layout=True)
    axes = axes.ravel()
    for r_g, colour in COLOURS.items():
        rows = data[np.isclose(data["r_g"], r_g, atol=1e-5)]
        r, e = float(rows["r_g"].iloc[0]), float(rows["e_n"].iloc[0])
        curves = {
            ":": [homogeneous(nu, r, e, 1.0, caption, SPHERE) for nu in nus],
            "-.": [homogeneous(nu, r, e, alpha, calibrated, SPHERE) for nu in nus],
            "-": [homogeneous(nu, r, e, alpha, calibrated, closure) for nu in nus],
        }
        letter = [homogeneous(nu, r, e, 1.0, caption, SPHERE, "prescribed", t)
                  for nu, t in zip(rows["nu"], rows["Tstar"], strict=True)]
        for ax, (name, label) in zip(axes, PANELS, strict=True):
            for style, values in curves.items():
                ax.plot(nus, [v[name] for v in values], style, color=colour, lw=1.4)
            if name != "Tstar":
                ax.plot(rows["nu"], [v[name] for v in letter], "--o", color=colour, mfc="white",
                        ms=5, lw=0.9)
            err = {"Tstar": "Tstar_err", "S": "S_err", "theta": "theta_err",
                   "viscosity_star": "viscosity_star_err"}[name]
            ax.errorbar(rows["nu"], rows[name], yerr=rows[err], fmt="s", color=colour, ms=6,
                        capsize=3, label=f"measured, r_g = {r_g:.3g} (l/d = "
                                         f"{(1 + r_g) / (1 - r_g):.0f})")
            ax.set_xlabel("nu")
            ax.set_ylabel(label)
    handles = [plt.Line2D([], [], ls=s, color="k", marker=m, mfc=f)
               for s, m, f in (("", "s", "k"), ("--", "o", "white"), (":", "", "k"),
                               ("-.", "", "k"), ("-", "", "k"))]
    labels = ["measured (discrete simulations)", "letter: Fig. 2 fits, measured T, alpha = 1",
              "product before calibration (balance mode)",
              "calibrated phi, psi, alpha; sphere energy closure (balance)",
              "calibrated product with the energy closure (balance)"]
    axes[0].legend(handles, labels, fontsize=7, loc="upper right")
    axes[1].legend(fontsize=7, loc="upper left")
    axes[0].set_ylim(0.0, 3.2)
    fig.suptitle("Rods in homogeneous shear (e_n = 0.95): what the calibrated energy "
                 "closure buys")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(OUT, dpi=120)
    plt.close(fig)
    print(f"alpha = {alpha:.4g}; closure {closure!r}")
    print("row  nu    r_g     T* err   S err   theta err  viscosity err (calibrated, balance)")
    for i, row in data.iterrows():
        got = homogeneous(row["nu"], row["r_g"], row["e_n"], alpha, calibrated, closure)
        print(f"{i + 1:3d}  {row['nu']:.2f}  {row['r_g']:.4f}  "
              f"{100 * (got['Tstar'] / row['Tstar'] - 1):+6.1f} %  "
              f"{got['S'] - row['S']:+.3f}  {got['theta'] - row['theta']:+6.2f}     "
              f"{100 * (got['viscosity_star'] / row['viscosity_star'] - 1):+6.1f} %")
    print(OUT)


def restitution_figure() -> None:
    """T*, S, theta against nu at both restitutions: data, calibrated product, sphere."""
    data = read_tables([DATA, DATA_E06], NU_C)
    result = fit_measurements(data, **LETTER_OPTIONS)
    alpha, orientation, closure = result.alpha, result.orientation, result.closure
    transfer = fit_measurements(data[data["e_n"] == 0.95], **LETTER_OPTIONS)
    nus = np.linspace(0.28, 0.52, 13)
    fig, axes = plt.subplots(1, 3, figsize=(13.0, 4.2), constrained_layout=True)
    markers = {0.95: "s", 0.6: "^"}
    for (r_g, e), rows in data.groupby([data["r_g"].round(4), "e_n"]):
        colour = COLOURS[min(COLOURS, key=lambda r: abs(r - r_g))]
        r = float(rows["r_g"].iloc[0])
        psi_e = orientation.for_restitution(e)  # the psi form's e
        fitted = [homogeneous(nu, r, e, alpha, psi_e, closure.for_restitution(e))
                  for nu in nus]
        sphere = [homogeneous(nu, r, e, alpha, psi_e, SPHERE) for nu in nus]
        predicted = [homogeneous(nu, r, e, transfer.alpha,
                                 transfer.orientation.for_restitution(e),
                                 transfer.closure.for_restitution(e))
                     for nu in nus] if e < 0.9 else []
        for ax, (name, label) in zip(axes, PANELS[:3], strict=True):
            if predicted:
                ax.plot(nus, [v[name] for v in predicted], "--", color=colour, lw=1.2)
            ax.plot(nus, [v[name] for v in fitted], "-", color=colour, lw=1.4,
                    alpha=1.0 if e > 0.9 else 0.6)
            ax.plot(nus, [v[name] for v in sphere], ":", color=colour, lw=1.2,
                    alpha=1.0 if e > 0.9 else 0.6)
            err = {"Tstar": "Tstar_err", "S": "S_err", "theta": "theta_err"}[name]
            ax.errorbar(rows["nu"], rows[name], yerr=rows[err], fmt=markers[e], color=colour,
                        ms=6, capsize=3, label=f"measured, r_g = {r:.3g}, e_n = {e:g}")
            ax.set_xlabel("nu")
            ax.set_ylabel(label)
    axes[0].set_yscale("log")
    handles = [plt.Line2D([], [], ls=s, color="k") for s in ("-", ":", "--")]
    axes[0].legend(handles, ["calibrated product (balance mode)",
                             "calibrated phi, psi, alpha; sphere closure (balance)",
                             "e_n = 0.6 predicted by the same calibration on the "
                             "e_n = 0.95 rows alone"],
                   fontsize=7, loc="lower left")
    axes[1].legend(fontsize=7, loc="upper left")
    fig.suptitle("Rods in homogeneous shear at e_n = 0.95 and 0.6: one calibration on all "
                 "ten rows (letter form)")
    fig.savefig(OUT_RESTITUTION, dpi=120)
    plt.close(fig)
    print(f"alpha = {alpha:.4g}; closure {closure!r}")
    print("row  nu    r_g     e_n   T* err   S err   theta err (calibrated, balance)")
    for i, row in data.iterrows():
        got = homogeneous(row["nu"], row["r_g"], row["e_n"], alpha,
                          orientation.for_restitution(row["e_n"]),
                          closure.for_restitution(row["e_n"]))
        print(f"{i + 1:3d}  {row['nu']:.2f}  {row['r_g']:.4f}  {row['e_n']:.2f}  "
              f"{100 * (got['Tstar'] / row['Tstar'] - 1):+6.1f} %  "
              f"{got['S'] - row['S']:+.3f}  {got['theta'] - row['theta']:+6.2f}")
    print(OUT_RESTITUTION)


if __name__ == "__main__":
    main()
    restitution_figure()
