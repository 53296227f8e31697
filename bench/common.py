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
