"""Fourier modes along x of 2D fields: the growth of a perturbation of a base state that
is uniform in x (periodic box of length L, uniform cells x_i = (i + 1/2) L / n_x).

NumPy only, for plots, tests and scripts alike.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: The modes drawn by default: k_x = 2 pi m / L for m = 1, 2, 3.
DEFAULT_MODES = (1, 2, 3)


def fourier_amplitudes(field, modes: Sequence[int] = DEFAULT_MODES) -> np.ndarray:
    """Amplitudes (nt, len(modes)) of the modes ``m`` along x of ``field`` (nt, ny, nx)
    minus its x-mean, as rms over y.

    At each time and height the amplitude of mode m is A_m(t, y) = 2 |c_m| with
    c_m = (1/n_x) sum_i f(x_i) exp(-2 pi i m x_i / L) (|c_m| alone at the Nyquist mode
    m = n_x / 2), so that f = a cos(2 pi m x / L + phase) has A_m = a, whatever the phase;
    the result is sqrt(mean over y of A_m^2) (the mean over cells, uniform in y).  Units:
    those of the field.  Modes must lie in 1..n_x // 2 (ValueError otherwise).
    """
    f = np.asarray(field, float)
    if f.ndim != 3:
        raise ValueError(f"expected a field of shape (nt, ny, nx), got {f.shape}")
    nx = f.shape[-1]
    modes = [int(m) for m in modes]
    bad = [m for m in modes if not 1 <= m <= nx // 2]
    if bad:
        raise ValueError(f"modes {bad} outside 1..{nx // 2} (n_x = {nx} cells)")
    coefficients = np.fft.rfft(f - f.mean(axis=-1, keepdims=True), axis=-1) / nx
    weight = np.array([1.0 if 2 * m == nx else 2.0 for m in modes])
    amplitude = weight * np.abs(coefficients[..., modes])  # (nt, ny, len(modes))
    return np.sqrt(np.mean(amplitude**2, axis=1))


def gradient_mode_amplitude(field, y, height: float, n: int = 1) -> np.ndarray:
    """Amplitude (nt,) of the x-uniform mode cos(n pi y / H) of ``field`` (nt, ny, nx) or
    (nt, ny): (2 / n_y) sum_j (<f>_x - mean) cos(n pi y_j / H) over the cell centres y_j
    (exact for f = a cos(n pi y / H) on uniform cells).  Units: those of the field."""
    f = np.asarray(field, float)
    profile = f.mean(axis=-1) if f.ndim == 3 else f
    profile = profile - profile.mean(axis=-1, keepdims=True)
    return 2.0 * np.mean(profile * np.cos(n * np.pi * np.asarray(y) / height), axis=-1)


def fit_growth(t, amplitude, start: float, end: float | None = None) -> float:
    """The growth rate [1/s] of |amplitude| over start <= t <= end: the least-squares slope
    of its logarithm (negative: decay)."""
    t, a = np.asarray(t, float), np.abs(np.asarray(amplitude, float))
    keep = (t >= start) & (t <= (t[-1] if end is None else end)) & (a > 0)
    if keep.sum() < 3:
        raise ValueError(f"fewer than three snapshots with t in [{start}, {end}]")
    return float(np.polyfit(t[keep], np.log(a[keep]), 1)[0])
