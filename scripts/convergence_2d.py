"""Observed orders of accuracy of the 2D engine on the 2D manufactured solution.

Draws docs/figures/convergence_2d.png and writes docs/figures/convergence_2d.json
(L1, rms and max errors of the nine fields and their orders, and the part of the L1 error
in the two rows of wall cells) on n x n cells.
Runs in about 20 s with the default 16 32 64:

    python scripts/convergence_2d.py [--cells 16 32 64 128]
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_fv.numerics.fields import FIELDS  # noqa: E402
from granular_fv.verification.manufactured2d import steady_errors_2d  # noqa: E402
from granular_fv.verification.orders import extrapolated_orders  # noqa: E402

FIGURES = Path(__file__).resolve().parents[1] / "docs" / "figures"
NORMS = {"L1": lambda e: e.mean(axis=(1, 2)), "rms": lambda e: np.sqrt((e**2).mean(axis=(1, 2))),
         "max": lambda e: e.max(axis=(1, 2)),
         "L1_wall_rows": lambda e: (e[:, 0] + e[:, -1]).sum(axis=1) / e[0].size}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cells", type=int, nargs="+", default=[16, 32, 64])
    args = parser.parse_args()
    errors = {norm: [] for norm in NORMS}
    for n in args.cells:
        e = steady_errors_2d(n)
        for norm, f in NORMS.items():
            errors[norm].append(f(e))
        print(f"{n}^2: L1 " + " ".join(f"{v:.2e}" for v in errors["L1"][-1]), flush=True)
    out = {"cells": args.cells, "fields": list(FIELDS)}
    for norm, values in errors.items():
        values = np.array(values)
        out[norm] = values.tolist()
        out[f"order_{norm}"] = np.log2(values[:-1] / values[1:]).tolist()
        print(f"orders ({norm}):")
        pairs = zip(args.cells[:-1], args.cells[1:], strict=True)
        for row, (a, b) in zip(out[f"order_{norm}"], pairs, strict=True):
            print(f"  {a}->{b}: " + " ".join(f"{name} {o:.2f}"
                                            for name, o in zip(FIELDS, row, strict=True)))
    out["extrapolated_order_L1"] = extrapolated_orders(out["order_L1"]).tolist()
    for row, n in zip(out["extrapolated_order_L1"], args.cells, strict=False):
        print(f"  p_ex (L1) from {n}^2: " + " ".join(f"{name} {o:.3f}"
                                                   for name, o in zip(FIELDS, row, strict=True)))
    (FIGURES / "convergence_2d.json").write_text(json.dumps(out, indent=1))
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    h = 1.0 / np.array(args.cells)
    for ax, norm in zip(axes, ("L1", "max"), strict=False):
        values = np.array(errors[norm])
        for k, name in enumerate(FIELDS):
            ax.loglog(h, values[:, k], "o-", label=name)
        ax.loglog(h, values[0].max() * (h / h[0]) ** 2, "k--", label="slope 2")
        ax.set_xlabel("dx / L = dy / H")
        ax.set_ylabel(f"{norm} error / field scale")
        ax.set_title(f"2D manufactured solution, {norm} norm")
    axes[0].legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(FIGURES / "convergence_2d.png", dpi=120)
    print(f"wrote {FIGURES / 'convergence_2d.png'}")


if __name__ == "__main__":
    main()
