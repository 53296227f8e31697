"""The seeded perturbation of the 2D shear cell against the linear stability of
homogeneous shear (docs/two_dimensional.md).

Runs cases/shear_cell_2d.toml (or reads its file), measures the decay or growth of the
x-uniform mode cos(pi y / H) of nu and the amplitudes of the x-modes m = 1..3, and
compares the first with the leading eigenvalue of M(k = pi/H)
(granular_fv/physics/stability.py) at the same material, volume fraction and shear rate;
backward Euler at the run's step dt decays a mode of rate sigma at -ln(1 - sigma dt)/dt per
unit time, which is quoted too.  Draws docs/figures/shear_cell_2d_growth.png and writes
docs/figures/shear_cell_2d_growth.json.  About 2.5 minutes at the case's size:

    python scripts/growth_2d.py [--file run.h5] [--set grid.ny=10 ...] [--start 1.0]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_fv import load_case, open_snapshots, run  # noqa: E402
from granular_fv.io.case import case_from_json  # noqa: E402
from granular_fv.io.modes import fit_growth, fourier_amplitudes, gradient_mode_amplitude  # noqa: E402
from granular_fv.physics.stability import growth_rates  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"


def measure(path: Path, start: float) -> dict:
    """Rates of the x-uniform n = 1 mode (measured and predicted) and the x-mode histories."""
    ds = open_snapshots(path)
    case = load_case_from(ds)
    t, y = ds.time.values, ds.y.values
    h = case.grid.height
    nu = ds["nu"].values
    a1 = gradient_mode_amplitude(nu, y, h, 1)
    measured = fit_growth(t, a1, start)
    material, orientation = case.material_model(), case.orientation_model()
    sigma = growth_rates(material, orientation, case.flow.nu, case.shear_rate(), np.pi / h,
                         case.energy_closure_model())[0][0]
    dt = float(np.median(np.diff(ds.time.values[t >= start])))  # snapshot interval
    steps = np.diff(ds.step.values[t >= start])
    step_dt = dt / float(np.median(steps))  # the step size in the window
    backward_euler = -np.log(1.0 - sigma.real * step_dt) / step_dt
    modes = fourier_amplitudes(nu, (1, 2, 3))
    return {"time": t.tolist(), "mode_n1": a1.tolist(), "x_modes": modes.tolist(),
            "measured_rate": measured, "predicted_rate": float(sigma.real),
            "predicted_rate_backward_euler": float(backward_euler), "step": step_dt,
            "window_start": start, "shear_rate": case.shear_rate(),
            "x_mode_rates": [fit_growth(t, modes[:, k], start) for k in range(3)],
            "cells": [int(case.grid.ny), int(case.grid.nx)]}


def load_case_from(ds):
    """The case stored in a snapshot file."""
    return case_from_json(ds.attrs["case"], "snapshot file")


def figure(result: dict, out: Path) -> None:
    t = np.array(result["time"])
    fig, ax = plt.subplots(figsize=(6.5, 4.2))
    a1 = np.abs(result["mode_n1"])
    ax.semilogy(t, a1, "k-", label="x-uniform mode cos(pi y/H) of nu")
    start = result["window_start"]
    k = np.searchsorted(t, start)
    ax.semilogy(t[k:], a1[k] * np.exp(result["predicted_rate"] * (t[k:] - t[k])), "r--",
                label=f"linear stability: {result['predicted_rate']:.4g} 1/s")
    modes = np.array(result["x_modes"])
    for m in range(modes.shape[1]):
        ax.semilogy(t, modes[:, m], label=f"x-mode m = {m + 1} (rms over y)")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("amplitude of nu")
    ax.set_title(f"2D shear cell {result['cells'][0]} x {result['cells'][1]} cells: measured "
                 f"{result['measured_rate']:.4g} 1/s", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path, help="read this 2D shear-cell file (no run)")
    parser.add_argument("--set", action="append", default=[], help="case override")
    parser.add_argument("--start", type=float, default=1.0, help="fit window start [s]")
    parser.add_argument("--output", type=Path, default=Path("shear_cell_2d.h5"))
    args = parser.parse_args()
    path = args.file
    if path is None:
        case = load_case(ROOT / "cases" / "shear_cell_2d.toml", overrides=args.set)
        run(case, args.output, overwrite=True, quiet=True)
        path = args.output
    result = measure(path, args.start)
    print(f"x-uniform n = 1 mode: measured {result['measured_rate']:.6g} 1/s, linear "
          f"stability {result['predicted_rate']:.6g} 1/s (backward Euler at dt = "
          f"{result['step']:.3g} s: {result['predicted_rate_backward_euler']:.6g} 1/s)")
    print("x-modes m = 1, 2, 3: rates " + ", ".join(f"{r:.4g}" for r in result["x_mode_rates"])
          + " 1/s")
    if path == args.output or args.file is None:
        (FIGURES / "shear_cell_2d_growth.json").write_text(json.dumps(result, indent=1))
        figure(result, FIGURES / "shear_cell_2d_growth.png")
        print(f"wrote {FIGURES / 'shear_cell_2d_growth.png'}")


if __name__ == "__main__":
    main()
