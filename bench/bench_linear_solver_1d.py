"""The linear solver of the 1D sweeps: banded LU of the cell-major matrix against SuperLU.

1. Every sweep matrix of a run of ``cases/shear_cell.toml`` (200 cells, 2000 unknowns;
   ``--cells N`` for another size) is captured with its right-hand side and start, then
   solved as the sweep solves it, by FiPy's ``LinearLUSolver`` (SuperLU, COLAMD, with
   iterative refinement) and by :class:`~granular_fv.numerics.banded_solver.BandedLUSolver`
   (LAPACK ``dgbtrf``/``dgbtrs`` on the cell-major band, the same refinement), alternately,
   ``--repeat`` times; the median over repeats of the total over the run's sweeps, the
   band (kl, ku) and the largest difference of the two solutions relative to the
   solution's scale.
2. The whole run in this process (assembly, solve, snapshots) with each solver,
   alternately, ``--repeat`` times: median and minimum of the process CPU time.

Run:  python bench/bench_linear_solver_1d.py [--repeat 5] [--cells 200]   (about 30 s)
Writes bench/results/linear_solver_1d.json.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

import fipy
import numpy as np
from common import results_header, write_results

from granular_fv import load_case
from granular_fv.model import engine as engine_module
from granular_fv.numerics.banded_solver import BandedLU, BandedLUSolver, cell_major_order
from granular_fv.workflows.run import run

ROOT = Path(__file__).resolve().parents[1]
CASE = ROOT / "cases" / "shear_cell.toml"
RESULTS = ROOT / "bench" / "results" / "linear_solver_1d.json"
SETTINGS = dict(tolerance=1e-12, criterion="RHS", iterations=3)  # the engine's


class Recording(BandedLUSolver):
    """The engine's solver, keeping a copy of every system it is given."""

    systems: list = []

    def _solve_(self, L, x, b):
        self.systems.append((L.copy(), np.array(x), np.array(b), self.var))
        return super()._solve_(L, x, b)


def solve_all(solver_class, systems) -> tuple[float, list]:
    """CPU seconds to solve every system with one ``solver_class`` (as the engine holds
    one), and the solutions."""
    out, total = [], 0.0
    solver = solver_class(**SETTINGS)
    for matrix, x, b, var in systems:
        solver.var = var
        start = time.process_time()
        out.append(solver._solve_(matrix, np.array(x), b))
        total += time.process_time() - start
    return total, out


def run_with(solver_class, case, path: Path) -> None:
    """The case's run with every engine's sweeps solved by ``solver_class``."""
    factory = engine_module.linear_solver
    engine_module.linear_solver = lambda: solver_class(**SETTINGS)
    try:
        run(case, path, overwrite=True, quiet=True)
    finally:
        engine_module.linear_solver = factory


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--cells", type=int, default=200)
    args = parser.parse_args()
    case = load_case(CASE, [f"grid.ny={args.cells}"])
    with tempfile.TemporaryDirectory() as tmp:
        run_with(Recording, case, Path(tmp) / "capture.h5")  # also the first-use costs
    systems = Recording.systems
    out = results_header("bench_linear_solver_1d.py")
    solvers = {"superlu": fipy.LinearLUSolver, "banded": BandedLUSolver}
    times = {name: [] for name in solvers}
    solutions = {}
    for _ in range(args.repeat):
        for name, cls in solvers.items():
            seconds, solutions[name] = solve_all(cls, systems)
            times[name].append(seconds)
    matrix, _, _, var = systems[-1]
    band = BandedLU.of(matrix, cell_major_order(var.shape[0], var.shape[1]))
    diff = max(float(np.max(np.abs(a - b)) / np.max(np.abs(b)))
               for a, b in zip(solutions["banded"], solutions["superlu"], strict=True))
    out["solves"] = {"cells": args.cells, "unknowns": int(matrix.shape[0]),
                     "sweeps": len(systems), "kl": band.kl, "ku": band.ku,
                     "max_relative_difference": diff,
                     **{f"{name}_total_cpu_s": statistics.median(t) for name, t in times.items()},
                     **{f"{name}_per_sweep_ms": 1e3 * statistics.median(t) / len(systems)
                        for name, t in times.items()}}
    print(out["solves"])
    runs = {name: [] for name in solvers}
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(args.repeat):
            for name, cls in solvers.items():
                start = time.process_time()
                run_with(cls, case, Path(tmp) / f"{name}.h5")
                runs[name].append(time.process_time() - start)
    out["runs"] = {name: {"cpu_median_s": statistics.median(r), "cpu_min_s": min(r)}
                   for name, r in runs.items()}
    print(out["runs"])
    write_results(RESULTS, out)


if __name__ == "__main__":
    main()
