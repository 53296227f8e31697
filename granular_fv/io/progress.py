"""Progress lines for long runs: step, time, dt, residual, wall time, ETA."""

from __future__ import annotations

import sys
import time as _time


class Progress:
    """Print a progress line at most every ``interval`` seconds of wall time."""

    def __init__(self, t_start: float, t_end: float, interval: float = 2.0, stream=None):
        self.t_start, self.t_end, self.interval = t_start, t_end, interval
        self.stream = sys.stderr if stream is None else stream
        self.wall0 = _time.perf_counter()
        self.last = -float("inf")

    @property
    def wall(self) -> float:
        return _time.perf_counter() - self.wall0

    def update(self, step: int, t: float, dt: float, residual: float = float("nan"),
               force: bool = False, note: str = "") -> None:
        if self.interval <= 0 and not force:
            return
        wall = self.wall
        if not force and wall - self.last < self.interval:
            return
        self.last = wall
        done = (t - self.t_start) / max(self.t_end - self.t_start, 1e-300)
        eta = wall * (1 - done) / done if done > 0 else float("inf")
        print(f"step {step:6d}  t = {t:.6e} s  dt = {dt:.3e} s  residual = "
              f"{residual:.2e}  wall = {wall:7.2f} s  ETA = {eta:7.1f} s {note}",
              file=self.stream, flush=True)


def note(text: str, stream=None) -> None:
    """One line for the user on stderr (what a run did instead of running)."""
    print(text, file=sys.stderr if stream is None else stream, flush=True)
