"""Benchmarks of the finite-volume engine on the 1D shear cell.

1. Wall time from the initial state to steady state for ``cases/shear_cell.toml``
   (Johnson-Jackson walls) and ``cases/shear_cell_adiabatic.toml`` at 200 cells,
   without snapshot output.
2. Cost of one nonlinear sweep (coefficient assembly in NumPy + FiPy matrix
   build + solve) against one bare sparse LU solve (scipy ``splu``) of the same
   assembled matrix, at 200 cells.
3. Cost per sweep and per step from 100 to 3200 cells.

Run:  python bench/bench_shear_cell.py      (about 3 minutes on 2 cores)
Writes bench/results/shear_cell.json.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import time
from pathlib import Path

import fipy
import numpy as np
import scipy
from scipy.sparse.linalg import splu

from granular_fv import load_case
from granular_fv.simulation import simulation_from_case

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "shear_cell.json"


def best_of(fn, repeats: int = 5) -> float:
    """Smallest wall time of ``repeats`` calls [s]."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def time_to_steady(case_name: str, ny: int = 200) -> dict:
    case = load_case(ROOT / "cases" / f"{case_name}.toml", {"grid.ny": ny})
    sim = simulation_from_case(case, quiet=True)
    t0 = time.perf_counter()
    status = sim.run(write_initial=False)
    wall = time.perf_counter() - t0
    sweeps = sum(h[2] for h in sim.history)
    return {"case": case_name, "ny": ny, "status": status, "wall_s": wall, "steps": sim.step,
            "rejected": sim.rejected, "sweeps": sweeps, "t_final_s": sim.time,
            "ms_per_sweep": 1e3 * wall / max(sweeps, 1)}


def sweep_costs(ny: int) -> dict:
    """Assembly, FiPy sweep and bare LU solve times for one sweep at ny cells [ms]."""
    case = load_case(ROOT / "cases" / "shear_cell.toml", {"grid.ny": ny})
    sim = simulation_from_case(case, quiet=True)
    e = sim.engine
    e.q.updateOld()
    q0, dt = e.state, 1e-3

    def assemble():
        e.assemble(q0, dt, dt)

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

    repeats = 5 if ny <= 800 else 2
    t_assemble = best_of(assemble, repeats)
    t_sweep = best_of(sweep, repeats)
    t_solve = best_of(bare_solve, repeats)
    return {"ny": ny, "unknowns": int(matrix.shape[0]), "nnz": int(matrix.nnz),
            "assemble_ms": 1e3 * t_assemble, "sweep_ms": 1e3 * t_sweep,
            "fipy_build_and_solve_ms": 1e3 * (t_sweep - t_assemble),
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
    out = {"date": datetime.date.today().isoformat(), "platform": platform.platform(),
           "cpu_count": os.cpu_count(), "python": platform.python_version(),
           "fipy": fipy.__version__, "numpy": np.__version__, "scipy": scipy.__version__}
    out["time_to_steady"] = [time_to_steady(c) for c in ("shear_cell", "shear_cell_adiabatic")]
    for r in out["time_to_steady"]:
        print(f"{r['case']:22s} ny={r['ny']}: {r['status']} after {r['steps']} steps "
              f"({r['rejected']} rejected), {r['sweeps']} sweeps, {r['wall_s']:.2f} s wall, "
              f"{r['ms_per_sweep']:.1f} ms/sweep")
    out["sweep_costs"] = [sweep_costs(ny) for ny in (100, 200, 400, 800, 1600, 3200)]
    print(f"{'cells':>6s} {'unknowns':>9s} {'assemble':>9s} {'sweep':>9s} {'bare LU':>9s} "
          f"{'sweep/LU':>9s}   [ms]")
    for r in out["sweep_costs"]:
        print(f"{r['ny']:6d} {r['unknowns']:9d} {r['assemble_ms']:9.2f} {r['sweep_ms']:9.2f} "
              f"{r['bare_splu_ms']:9.2f} {r['sweep_over_solve']:9.1f}")
    out["step_cost"] = [step_cost(ny) for ny in (100, 200, 400, 800, 1600, 3200)]
    for r in out["step_cost"]:
        print(f"ny={r['ny']:5d}: {r['ms_per_step']:8.1f} ms/step, "
              f"{r['sweeps_per_step']:.1f} sweeps/step")
    RESULTS.parent.mkdir(parents=True, exist_ok=True)
    RESULTS.write_text(json.dumps(out, indent=1))
    print(f"wrote {RESULTS}")


if __name__ == "__main__":
    main()
