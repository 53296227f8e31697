"""Waves on the 2D chute: the Fourier modes along x of the hold-up of cases/chute_2d.toml.

Runs the case (or reads its file), computes the hold-up per unit length
rho_p int nu dy at each x and the amplitudes of its modes m = 1, 2, 3 relative to the mean,
fits their growth rates from 0.3 s until they reach round-off, and draws
docs/figures/chute_2d_waves.png (and .json).  About 6 minutes at the case's size:

    python scripts/chute_waves_2d.py [--file run.h5] [--set run.t_end=2 ...]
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
from granular_fv.io.modes import fit_growth, fourier_amplitudes  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
FIGURES = ROOT / "docs" / "figures"
#: The fits start here [s] (after the start-up) and end where a mode reaches round-off.
WINDOW_START = 0.3
ROUND_OFF = 1e-13


def measure(path: Path) -> dict:
    ds = open_snapshots(path)
    t = ds.time.values
    dy = float(ds.y.values[1] - ds.y.values[0])
    holdup = ds["nu"].values.sum(axis=1) * dy  # (nt, nx): int nu dy [m]
    relative = fourier_amplitudes(holdup[:, None, :], (1, 2, 3)) / holdup.mean(axis=1)[:, None]
    u = (ds["nu"].values * ds["vx"].values).sum(axis=(1, 2)) / ds["nu"].values.sum(axis=(1, 2))
    rates, windows = [], []
    for k in range(3):  # from 0.3 s to the last snapshot above round-off (1e-13)
        above = np.flatnonzero(relative[:, k] > ROUND_OFF)
        end = float(t[above[-1]]) if above.size else float(t[-1])
        windows.append((WINDOW_START, end))
        rates.append(fit_growth(t, relative[:, k], WINDOW_START, end))
    return {"time": t.tolist(), "relative_amplitudes": relative.tolist(),
            "depth_averaged_velocity": u.tolist(), "rates": rates, "windows": windows,
            "status": ds.attrs.get("status", "")}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", type=Path)
    parser.add_argument("--set", action="append", default=[])
    parser.add_argument("--output", type=Path, default=Path("chute_2d.h5"))
    args = parser.parse_args()
    path = args.file
    if path is None:
        run(load_case(ROOT / "cases" / "chute_2d.toml", overrides=args.set), args.output,
            overwrite=True, quiet=True)
        path = args.output
    result = measure(path)
    print("hold-up modes m = 1, 2, 3: relative amplitude at the end "
          + ", ".join(f"{a:.3g}" for a in result["relative_amplitudes"][-1])
          + "; growth rates " + ", ".join(f"{r:.4g}" for r in result["rates"])
          + " 1/s")
    (FIGURES / "chute_2d_waves.json").write_text(json.dumps(result, indent=1))
    t = np.array(result["time"])
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(10, 4))
    for k, amplitude in enumerate(np.array(result["relative_amplitudes"]).T):
        ax.semilogy(t, amplitude, label=f"m = {k + 1}: {result['rates'][k]:.3g} 1/s")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("hold-up mode / mean hold-up")
    ax.set_title("2D chute: modes of the hold-up along x", fontsize=9)
    ax.legend(fontsize=8)
    bx.plot(t, result["depth_averaged_velocity"])
    bx.set_xlabel("t [s]")
    bx.set_ylabel("depth-averaged velocity U [m/s]")
    fig.tight_layout()
    fig.savefig(FIGURES / "chute_2d_waves.png", dpi=120)
    print(f"wrote {FIGURES / 'chute_2d_waves.png'}")


if __name__ == "__main__":
    main()
