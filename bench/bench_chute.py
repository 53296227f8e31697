"""Benchmark of the 1D chute (``cases/chute.toml``: spheres, 12 degrees, 30 d deep).

1. Wall time from the start to the end of the run at 200 cells, without snapshot output,
   from the local-balance (Bagnold) start (``flow.start = "bagnold"``, the bundled case) and
   from rest (``flow.start = "rest"``), with the status each run ends in.
2. The growth of the cost with the number of cells: the Bagnold start at 100, 200 and 400
   cells (wall time, steps, sweeps, ms per sweep).

Run:  python bench/bench_chute.py      (a few minutes on 2 cores)
Writes bench/results/chute.json.
"""

from __future__ import annotations

import datetime
from pathlib import Path

from common import machine, timed_run, write_results

from granular_fv import load_case

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "chute.json"


def time_run(ny: int, start: str) -> dict:
    """One run of the bundled chute at ny cells from the given start."""
    case = load_case(ROOT / "cases" / "chute.toml", {"grid.ny": ny, "flow.start": start})
    return {"ny": ny, "start": start, **timed_run(case)}


def main() -> None:
    out = {"command": "python bench/bench_chute.py", "date": datetime.date.today().isoformat(),
           "machine": machine(), "runs": []}
    for ny, start in ((200, "bagnold"), (200, "rest"), (100, "bagnold"), (400, "bagnold")):
        r = time_run(ny, start)
        out["runs"].append(r)
        print(f"{ny:4d} cells, start {start:8s}: {r['status']:12s} at t = {r['t_final_s']:9.4g} s"
              f"  wall {r['wall_s']:7.2f} s  steps {r['steps']:5d}  cut {r['rejected']:5d}  "
              f"sweeps {r['sweeps']:6d}  {r['ms_per_sweep']:.2f} ms/sweep", flush=True)
    write_results(RESULTS, out)


if __name__ == "__main__":
    main()
