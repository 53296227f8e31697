"""Benchmarks of the finite-volume engine on the 1D shear cell.

1. Wall time from the initial state to steady state for ``cases/shear_cell.toml``
   (Johnson-Jackson walls) and ``cases/shear_cell_adiabatic.toml`` at 200 cells,
   without snapshot output.
2. Cost of one nonlinear sweep (coefficient evaluation in NumPy + matrix build
   + FiPy's LU solve with refinement) against one bare sparse LU solve (scipy
   ``splu``, default options) of the same assembled matrix, from 100 to 3200
   cells with the block assembly and at 200 cells with FiPy's generic terms.
3. Cost per sweep and per step from 100 to 3200 cells.

Run:  python bench/bench_shear_cell.py      (about 2 minutes on 2 cores)
Writes bench/results/shear_cell.json.
"""

from __future__ import annotations

import datetime
import time
from pathlib import Path

import numpy as np
from common import best_time, machine, timed_run, write_results
from scipy.sparse.linalg import splu

from granular_fv import load_case
from granular_fv.workflows.run import simulation_from_case

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "shear_cell.json"


def time_to_steady(case_name: str, ny: int = 200) -> dict:
    case = load_case(ROOT / "cases" / f"{case_name}.toml", {"grid.ny": ny})
    return {"case": case_name, "ny": ny, **timed_run(case)}


def sweep_costs(ny: int, assembly: str = "block") -> dict:
    """Assembly, matrix build, FiPy sweep and bare LU solve times for one sweep [ms]."""
    case = load_case(ROOT / "cases" / "shear_cell.toml",
                     {"grid.ny": ny, "solver.assembly": assembly})
    sim = simulation_from_case(case, quiet=True)
    e = sim.engine
    e.q.updateOld()
    q0, dt = e.state, 1e-3

    def assemble():
        e.assemble(q0, dt, dt)

    def build():
        e.equation._prepareLinearSystem(var=e.q, solver=e.solver, boundaryConditions=(), dt=dt)

    def sweep():
        e.assemble(q0, dt, dt)
        e.equation.sweep(var=e.q, dt=dt, solver=e.solver)
        e.set_state(q0)

    assemble()
    system = e.equation._prepareLinearSystem(var=e.q, solver=e.solver, boundaryConditions=(),
                                             dt=dt)
    matrix = system.matrix.matrix.tocsc()
    rhs = np.array(system.RHSvector)

    def bare_solve():
        splu(matrix).solve(rhs)

    repeats = 20 if ny <= 800 else 5
    t_assemble = best_time(assemble, repeats)
    t_build = best_time(build, repeats)
    t_sweep = best_time(sweep, repeats)
    t_solve = best_time(bare_solve, repeats)
    return {"ny": ny, "assembly": assembly, "unknowns": int(matrix.shape[0]),
            "nnz": int(matrix.nnz), "assemble_ms": 1e3 * t_assemble,
            "matrix_build_ms": 1e3 * t_build, "sweep_ms": 1e3 * t_sweep,
            "bare_splu_ms": 1e3 * t_solve, "sweep_over_solve": t_sweep / t_solve}


def step_cost(ny: int, steps: int = 5) -> dict:
    """Mean wall time per implicit step over the first ``steps`` steps [ms]."""
    case = load_case(ROOT / "cases" / "shear_cell.toml",
                     {"grid.ny": ny, "run.max_steps": steps, "run.steady_tol": 0.0})
    sim = simulation_from_case(case, quiet=True)
    t0 = time.perf_counter()
    sim.run(write_initial=False)
    wall = time.perf_counter() - t0
    sweeps = sum(h[2] for h in sim.history)
    return {"ny": ny, "ms_per_step": 1e3 * wall / sim.step, "sweeps_per_step": sweeps / sim.step}


def main() -> None:
    out = {"command": "python bench/bench_shear_cell.py",
           "date": datetime.date.today().isoformat(), "machine": machine()}
    out["time_to_steady"] = [time_to_steady(c) for c in ("shear_cell", "shear_cell_adiabatic")]
    for r in out["time_to_steady"]:
        print(f"{r['case']:22s} ny={r['ny']}: {r['status']} after {r['steps']} steps "
              f"({r['rejected']} rejected), {r['sweeps']} sweeps, {r['wall_s']:.2f} s wall, "
              f"{r['ms_per_sweep']:.1f} ms/sweep")
    out["sweep_costs"] = [sweep_costs(ny) for ny in (100, 200, 400, 800, 1600, 3200)]
    out["sweep_costs"].append(sweep_costs(200, "terms"))
    print(f"{'cells':>6s} {'assembly':>9s} {'unknowns':>9s} {'assemble':>9s} {'build':>9s} "
          f"{'sweep':>9s} {'bare LU':>9s} {'sweep/LU':>9s}   [ms]")
    for r in out["sweep_costs"]:
        print(f"{r['ny']:6d} {r['assembly']:>9s} {r['unknowns']:9d} {r['assemble_ms']:9.2f} "
              f"{r['matrix_build_ms']:9.2f} {r['sweep_ms']:9.2f} {r['bare_splu_ms']:9.2f} "
              f"{r['sweep_over_solve']:9.2f}")
    out["step_cost"] = [step_cost(ny) for ny in (100, 200, 400, 800, 1600, 3200)]
    for r in out["step_cost"]:
        print(f"ny={r['ny']:5d}: {r['ms_per_step']:8.1f} ms/step, "
              f"{r['sweeps_per_step']:.1f} sweeps/step")
    write_results(RESULTS, out)


if __name__ == "__main__":
    main()
