"""The letter's Fig. 2(c) and Fig. 3 as model curves, for docs/physics.md.

    python scripts/letter_figures.py [--points N]

Steady homogeneous simple shear from
:meth:`granular_fv.problems.homogeneous_shear.HomogeneousShear.steady_state` for frictionless
cylinders: e_n = 0.95, alpha = 1, nu_c = 0.67, phi and psi from the Fig. 2
fits, nu from 0.2 to 0.6.  Both temperature modes:

* ``balance`` (solid lines): T from the energy balance -sigma:D = Gamma with
  the orientation-dependent stress working (this product's closure);
* ``prescribed`` (dashed): T* = T/(d gamma_dot)^2 held at the sphere value
  2 J(nu)/(15 (1 - e^2)) of plain kinetic theory at the same nu (the letter
  used the T measured in the discrete simulations, which is not available
  here; the sphere value is the natural stand-in).

Writes (matplotlib Agg):

* docs/figures/letter_fig2c.png - alignment S and director angle theta [deg]
  against nu for prolate r_g = 0.2, 0.4, 0.6, 0.8 (letter Fig. 2(c) and inset);
* docs/figures/letter_fig3.png - dimensionless viscosity
  tau/(rho_p d T^(1/2) gamma_dot) against nu for (a) oblate r_g = -0.2 ... -0.8
  and (b) prolate r_g = 0.2 ... 0.8 (letter Fig. 3), with the sphere line
  (alpha = 0: 8 J nu G/(5 sqrt(pi)), Eq. 3) for reference.

No discrete-simulation symbols: the measured data of the letter's refs. [5, 6]
are not bundled.  Runs in about 1 s.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_fv.physics import closures  # noqa: E402
from granular_fv.physics.material import Material  # noqa: E402
from granular_fv.physics.orientation import OrientationParameters  # noqa: E402
from granular_fv.problems.homogeneous_shear import HomogeneousShear  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
RESTITUTION = 0.95
NU_C = 0.67
PROLATE = (0.2, 0.4, 0.6, 0.8)
OBLATE = (-0.2, -0.4, -0.6, -0.8)
MODES = {"balance": "-", "prescribed": "--"}
# Common reference scales; the dimensionless results do not depend on them.
DENSITY, DIAMETER, SHEAR_RATE = 2500.0, 1e-3, 100.0


def sphere_tstar(nu: float) -> float:
    """T* = 2 J/(15 (1 - e^2)), plain kinetic theory in homogeneous shear."""
    j = closures.viscosity_correction(nu, RESTITUTION, NU_C)
    return float(2.0 * j / (15.0 * (1.0 - RESTITUTION**2)))


def steady_curve(aspect_ratio: float, mode: str, nus: np.ndarray,
                 alpha: float = 1.0) -> dict[str, np.ndarray]:
    """Steady diagnostics (S, theta, T*, viscosity_star, ...) along nu."""
    mat = Material(DENSITY, DIAMETER, RESTITUTION, aspect_ratio, alpha=alpha, nu_c=NU_C)
    rows = []
    for nu in nus:
        prob = HomogeneousShear(mat, OrientationParameters(), float(nu), SHEAR_RATE, mode,
                                tstar=sphere_tstar(nu) if mode == "prescribed" else None)
        temp, a5 = prob.steady_state()
        rows.append({k: float(v) for k, v in prob.diagnostics(temp, a5).items()})
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


def colour(aspect_ratio: float):
    return plt.get_cmap("viridis")(0.15 + 0.8 * (abs(aspect_ratio) - 0.2) / 0.6)


def mode_legend(ax, loc: str = "lower right") -> None:
    handles = [plt.Line2D([], [], color="0.3", ls=ls) for ls in MODES.values()]
    labels = ["T from energy balance", "T* = sphere value 2J/(15(1-e²))"]
    ax.add_artist(ax.legend(handles, labels, fontsize=7, loc=loc))


def figure_2c(nus: np.ndarray, curves: dict, path: Path) -> Path:
    fig, (ax_s, ax_t) = plt.subplots(1, 2, figsize=(9, 3.8), constrained_layout=True)
    for r in PROLATE:
        for mode, ls in MODES.items():
            c = curves[r, mode]
            label = f"r_g = {r:g}" if mode == "balance" else None
            ax_s.plot(nus, c["S"], ls, color=colour(r), label=label)
            ax_t.plot(nus, c["theta"], ls, color=colour(r), label=label)
    ax_s.set(xlabel="ν", ylabel="alignment S", ylim=(0, 1), title="(c) alignment, prolate")
    ax_t.set(xlabel="ν", ylabel="θ [deg]", ylim=(0, None), title="director angle (inset of 2c)")
    ax_s.legend(fontsize=7, loc="upper left")
    mode_legend(ax_t, loc="upper right")
    fig.suptitle(f"Steady homogeneous shear, frictionless cylinders: e_n = {RESTITUTION}, "
                 "α = 1, φ and ψ from the Fig. 2 fits", fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def figure_3(nus: np.ndarray, curves: dict, sphere: dict, path: Path) -> Path:
    fig, axes = plt.subplots(1, 2, figsize=(9, 3.8), sharey=True, constrained_layout=True)
    for ax, shapes, title in ((axes[0], OBLATE, "(a) oblate"), (axes[1], PROLATE, "(b) prolate")):
        ax.plot(nus, sphere["viscosity_star"], color="k", lw=1.2,
                label="spheres (α = 0), Eq. 3")
        for r in shapes:
            for mode, ls in MODES.items():
                ax.plot(nus, curves[r, mode]["viscosity_star"], ls, color=colour(r),
                        label=f"r_g = {r:g}" if mode == "balance" else None)
        ax.set(xlabel="ν", yscale="log", title=title)
        ax.legend(fontsize=7, loc="upper left")
    mode_legend(axes[1])
    axes[0].set_ylabel(r"$\tau\,/\,(\rho_p\, d\, T^{1/2}\, \dot\gamma)$")
    fig.suptitle(f"Dimensionless viscosity, Eq. 11: e_n = {RESTITUTION}, α = 1, ν_c = {NU_C}",
                 fontsize=9)
    fig.savefig(path, dpi=130)
    plt.close(fig)
    return path


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--points", type=int, default=41, help="nu values in [0.2, 0.6]")
    args = parser.parse_args(argv)
    np.seterr(all="raise", under="ignore")
    nus = np.linspace(0.2, 0.6, args.points)
    curves = {(r, mode): steady_curve(r, mode, nus) for r in PROLATE + OBLATE for mode in MODES}
    sphere = steady_curve(0.0, "balance", nus, alpha=0.0)
    FIGURES.mkdir(parents=True, exist_ok=True)
    for path in (figure_2c(nus, curves, FIGURES / "letter_fig2c.png"),
                 figure_3(nus, curves, sphere, FIGURES / "letter_fig3.png")):
        print(f"wrote {path}")
    for r in PROLATE + OBLATE:
        b, p = curves[r, "balance"], curves[r, "prescribed"]
        print(f"r_g = {r:+.1f}: S(0.2..0.6) = {b['S'][0]:.3f}..{b['S'][-1]:.3f} (balance), "
              f"{p['S'][0]:.3f}..{p['S'][-1]:.3f} (prescribed); viscosity/sphere at nu = 0.6: "
              f"{b['viscosity_star'][-1] / sphere['viscosity_star'][-1]:.3f}, "
              f"{p['viscosity_star'][-1] / sphere['viscosity_star'][-1]:.3f}; "
              f"T*/sphere at 0.6: {b['Tstar'][-1] / sphere['Tstar'][-1]:.2f}")


if __name__ == "__main__":
    main()
