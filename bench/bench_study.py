"""Throughput of the homogeneous study (points per second) with 1 and 2 workers.

Two workloads, both from cases/study_homogeneous.toml:

- ``transient``: a 4 x 4 x 2 subset (nu x r_g x temperature mode) as transient
  runs to t = 0.2 s (20 strain units, 20 snapshots each, about 0.4-0.8 s per
  point), where the work per point dominates;
- ``steady``: all 162 points as direct steady solves (~10 ms per point,
  mostly HDF5 file handling), where pool start-up and per-point overhead show.

One worker runs the points in this process; two workers use a process pool.
Every run starts in a fresh directory.  Writes bench/results/study.json.

    python bench/bench_study.py
"""

from __future__ import annotations

import datetime
import tempfile
import time
import tomllib
from pathlib import Path

import pandas as pd
from common import machine, write_results

from granular_fv.workflows.study import execute

ROOT = Path(__file__).resolve().parents[1]
STUDY = ROOT / "cases" / "study_homogeneous.toml"


def workload(name: str) -> dict:
    raw = tomllib.loads(STUDY.read_text())
    raw["study"]["base"] = str(ROOT / "cases" / raw["study"]["base"])
    raw["study"]["progress"] = 0
    if name == "transient":
        raw["set"].update({"run.method": "transient", "run.t_end": 0.2,
                           "output.every": 0.01, "run.steady_tol": 0.0})
        raw["vary"]["material.aspect_ratio"] = [-0.6, -0.2, 0.2, 0.6]
        raw["vary"]["flow.nu"] = [0.3, 0.4, 0.5, 0.6]
    return raw


def measure(raw: dict, workers: int, repeat: int) -> dict:
    best, table = None, None
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            result = execute(raw, tmp, workers=workers)
            wall = time.perf_counter() - start
        assert (result.table["status"] != "failed").all()
        best = wall if best is None else min(best, wall)
        table = result.table
    n = len(table)
    return {"workers": workers, "points": n, "wall_s": best, "points_per_s": n / best,
            "table": table}


def _burn(n: int) -> int:
    s = 0
    for i in range(n):
        s += i * i
    return s


def parallel_capacity(n: int = 10_000_000) -> float:
    """Speed-up of two pure-Python CPU loops on a 2-process pool over running them in
    turn: about 2 on an idle 2-core machine, about 1 when another job holds a core."""
    import concurrent.futures as cf

    start = time.perf_counter()
    _burn(n), _burn(n)
    serial = time.perf_counter() - start
    with cf.ProcessPoolExecutor(2) as pool:
        list(pool.map(_burn, [1000, 1000]))
        start = time.perf_counter()
        list(pool.map(_burn, [n, n]))
        parallel = time.perf_counter() - start
    return serial / parallel


def main() -> None:
    results = {"command": "python bench/bench_study.py",
               "date": datetime.date.today().isoformat(),
               "machine": machine(),
               "parallel_capacity_2_processes": parallel_capacity(),
               "workloads": {}}
    print(f"load average {results['machine']['load_average']}, parallel capacity of 2 "
          f"processes = {results['parallel_capacity_2_processes']:.2f}")
    for name, repeat in (("transient", 1), ("steady", 3)):
        raw = workload(name)
        runs = [measure(raw, w, repeat) for w in (1, 2)]
        pd.testing.assert_frame_equal(runs[0].pop("table"), runs[1].pop("table"))
        speedup = runs[1]["points_per_s"] / runs[0]["points_per_s"]
        results["workloads"][name] = {"runs": runs, "speedup_2_over_1": speedup}
        for r in runs:
            print(f"{name:9s} workers = {r['workers']}: {r['points']} points in "
                  f"{r['wall_s']:.2f} s = {r['points_per_s']:.2f} points/s")
        print(f"{name:9s} speed-up 2 workers / 1 worker = {speedup:.2f}")
    out = ROOT / "bench" / "results" / "study.json"
    write_results(out, results)


if __name__ == "__main__":
    main()
