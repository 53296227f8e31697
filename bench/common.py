"""What every benchmark script shares: the timer, the machine record, the results file."""

from __future__ import annotations

import json
import os
import platform
import time
from pathlib import Path

import fipy
import numpy as np
import scipy

import granular_fv


def best_time(func, repeat: int) -> float:
    """Smallest wall time of ``repeat`` calls of ``func`` [s]."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return min(times)


def timed_run(case) -> dict:
    """Run a case from its initial state without snapshot output: its status, wall time,
    steps (and steps cut), sweeps of the accepted steps and the time per sweep."""
    from granular_fv.workflows.run import simulation_from_case

    sim = simulation_from_case(case, quiet=True)
    start = time.perf_counter()
    status = sim.run(write_initial=False)
    wall = time.perf_counter() - start
    sweeps = sum(h[2] for h in sim.history)
    return {"status": status, "wall_s": wall, "steps": sim.step, "rejected": sim.rejected,
            "sweeps": sweeps, "t_final_s": sim.time, "ms_per_sweep": 1e3 * wall / max(sweeps, 1)}


def machine() -> dict:
    """The machine, the versions and the load a measurement was made with."""
    return {"platform": platform.platform(),
            "processor": platform.processor() or platform.machine(),
            "cpu_count": os.cpu_count(), "python": platform.python_version(),
            "numpy": np.__version__, "scipy": scipy.__version__, "fipy": fipy.__version__,
            "fipy_solver_suite": fipy.solvers.solver_suite,
            "granular_fv": granular_fv.__version__,
            "openblas_num_threads": os.environ.get("OPENBLAS_NUM_THREADS"),
            "omp_num_threads": os.environ.get("OMP_NUM_THREADS"),
            "load_average": list(os.getloadavg())}


def write_results(path: Path, result: dict) -> None:
    """Write a benchmark's results as JSON (creating bench/results/) and say where."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {path}")
