"""The figure of a 2D snapshot file (x periodic along the flow, walls at y = 0 and y = H):
maps of nu, T and S at a few times with the velocity perturbation as arrows, and the growth
history of the lowest Fourier modes of nu along x (:func:`granular_fv.io.modes`).

The arrows are v minus its x-mean at each height, (v_x - <v_x>_x, v_y - <v_y>_x): the base
shear <v_x>_x(y) would hide a small perturbation, so it is taken out (the figure says so).
"""

from __future__ import annotations

from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from granular_fv.io.modes import DEFAULT_MODES, fourier_amplitudes  # noqa: E402

#: The mapped fields, one column each: (name, label).
MAPS_2D = (("nu", "ν"), ("T", "T [m²/s²]"), ("S", "S"))
#: The most times a figure maps (one row each).
MAX_TIMES = 6
#: Arrows along each axis at most (the cells are subsampled beyond).
MAX_ARROWS = 16
#: The growth history's axis ends this far below the largest amplitude (round-off below).
ROUND_OFF = 1e-10
ARROWS_NOTE = "arrows: v − ⟨v⟩ₓ, the velocity minus its x-mean at each y (the base shear removed)"


def snapshot_indices(times: np.ndarray, wanted: Sequence[float] | None = None) -> list[int]:
    """The snapshots nearest to the ``wanted`` times [s] (default: the first, middle and
    last), each once, in time order."""
    nt = len(times)
    if wanted is None:
        return sorted({0, (nt - 1) // 2, nt - 1})
    return sorted({int(np.argmin(np.abs(times - t))) for t in wanted})


def _edges(centres: np.ndarray, extent: float | None) -> np.ndarray:
    """Cell faces of uniform cells around ``centres``: 0, h, 2h, ..., n h."""
    n = len(centres)
    h = extent / n if extent is not None else (2 * centres[0] if n == 1 else
                                               centres[1] - centres[0])
    return np.arange(n + 1) * h


def figure_2d(ds, times: Sequence[float] | None = None, title: str = ""):
    """The 2D figure of a loaded snapshot file (``open_snapshots``): one row of maps per
    chosen time (:func:`snapshot_indices`), one colour bar per field (shared by the rows),
    and the growth history below; returns the matplotlib Figure."""
    picks = snapshot_indices(ds.time.values, times)
    x, y = ds.x.values, ds.y.values
    length = float(ds.attrs["length"]) if "length" in ds.attrs else None
    height = float(ds.attrs["height"]) if "height" in ds.attrs else None
    xe, ye = _edges(x, length), _edges(y, height)
    aspect = (ye[-1] - ye[0]) / (xe[-1] - xe[0])
    rows = len(picks)
    fig = plt.figure(figsize=(13, 3.2 * rows * max(0.35, min(1.0, aspect * 1.6)) + 3.6),
                     layout="constrained")
    grid = fig.add_gridspec(rows + 1, len(MAPS_2D),
                            height_ratios=[1] * rows + [max(1.0, 0.8 * rows)])
    maps = np.array([[fig.add_subplot(grid[r, c]) for c in range(len(MAPS_2D))]
                     for r in range(rows)])
    for c, (name, label) in enumerate(MAPS_2D):
        if name not in ds:
            for ax in maps[:, c]:
                ax.text(0.5, 0.5, f"{name}: not in this file", ha="center", va="center",
                        transform=ax.transAxes)
            continue
        values = ds[name].values[picks]
        finite = values[np.isfinite(values)]
        lo, hi = (finite.min(), finite.max()) if finite.size else (0.0, 1.0)
        mesh = None
        for r, k in enumerate(picks):
            ax = maps[r, c]
            mesh = ax.pcolormesh(xe, ye, values[r], vmin=lo, vmax=hi, shading="flat",
                                 cmap="viridis")
            _arrows(ax, ds, k, x, y)
            ax.set_aspect("equal")
            ax.set_title(f"{label}, t = {float(ds.time[k]):.4g} s", fontsize=9)
            ax.set_xlabel("x [m]")
            ax.set_ylabel("y [m]")
        fig.colorbar(mesh, ax=list(maps[:, c]), label=label, shrink=0.9)
    _growth(fig.add_subplot(grid[rows, :]), ds, xe[-1] - xe[0])
    fig.suptitle(f"{title}\n{ARROWS_NOTE}" if title else ARROWS_NOTE, fontsize=10)
    return fig


def _arrows(ax, ds, k: int, x: np.ndarray, y: np.ndarray) -> None:
    """The velocity perturbation of snapshot k as arrows on ``ax``: the largest as long as
    the spacing of the arrows, with a key giving its speed."""
    if "vx" not in ds or "vy" not in ds:
        return
    u = ds["vx"].values[k]
    v = ds["vy"].values[k]
    u = u - u.mean(axis=1, keepdims=True)
    v = v - v.mean(axis=1, keepdims=True)
    sy, sx = (max(1, -(-n // MAX_ARROWS)) for n in u.shape)  # ceil(n / MAX_ARROWS)
    u, v = u[::sy, ::sx], v[::sy, ::sx]
    speed = np.hypot(u, v)
    top = float(np.nanmax(speed)) if np.isfinite(speed).any() else 0.0
    if not top > 0:
        ax.text(0.02, 0.95, "v − ⟨v⟩ₓ = 0", transform=ax.transAxes, fontsize=7, va="top",
                color="w")
        return
    step = min((x[1] - x[0]) * sx if len(x) > 1 else np.inf,
               (y[1] - y[0]) * sy if len(y) > 1 else np.inf)
    step = step if np.isfinite(step) else 1.0
    q = ax.quiver(x[::sx], y[::sy], u, v, color="w", angles="xy", scale_units="xy",
                  scale=top / step, width=0.004)
    ax.quiverkey(q, 0.98, 1.02, top, f"{top:.2g} m/s", labelpos="W", coordinates="axes",
                 fontproperties={"size": 7})


def _growth(ax, ds, length: float) -> None:
    """Amplitudes of the modes m = 1..3 of nu along x (rms over y) against time, on a
    logarithmic axis."""
    if "nu" not in ds:
        ax.text(0.5, 0.5, "nu: not in this file", ha="center", va="center",
                transform=ax.transAxes)
        return
    nx = ds.sizes["x"]
    modes = [m for m in DEFAULT_MODES if m <= nx // 2]
    t = ds.time.values
    if not modes:
        ax.text(0.5, 0.5, f"no Fourier mode on {nx} cell(s) along x", ha="center",
                va="center", transform=ax.transAxes)
        return
    amplitude = fourier_amplitudes(ds["nu"].values, modes)
    for j, m in enumerate(modes):
        ax.plot(t, np.where(amplitude[:, j] > 0, amplitude[:, j], np.nan),
                marker="." if len(t) < 50 else None,
                label=f"m = {m}: k_x = 2π·{m}/L = {2 * np.pi * m / length:.4g} 1/m")
    positive = amplitude[amplitude > 0]
    if positive.size:
        ax.set_yscale("log")
        # modes at round-off level would take most decades of the axis
        ax.set_ylim(bottom=max(positive.min(), ROUND_OFF * positive.max()) / 2)
        ax.legend(fontsize=8)
    else:
        ax.text(0.5, 0.5, "ν is uniform in x: no perturbation", ha="center", va="center",
                transform=ax.transAxes)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("amplitude of ν − ⟨ν⟩ₓ")
    ax.set_title("perturbation growth: amplitude of mode m of ν − ⟨ν⟩ₓ along x, rms over y",
                 fontsize=9)
    ax.grid(alpha=0.3, which="both")
