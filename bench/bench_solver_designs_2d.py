"""Designs of the 2D sweeps' linear solver, replayed on the engine's own sweep systems.

For each n of ``--cells``: the bundled 2D shear cell (``cases/shear_cell_2d.toml``) on n x n
square cells (H = L = 0.02 m) from its seeded start takes ``--steps`` steps at each dt of
``--dt``; every sweep's system (matrix, right-hand side, the engine's guess) is recorded as
the engine solves it.  Then, on that same sequence of systems, each in a fresh solver:

* ``engine``: this checkout's ``ReusedFactorisation`` (the engine's solver);
* ``baseline`` (with ``--baseline CHECKOUT``): the ``ReusedFactorisation`` of another
  checkout's ``numerics/sparse_solver.py``, with its own factorisation policy (a new
  factorisation at every change of dt, which the recording passes on as ``reset``);
* ``column_lu``: GMRES (right-preconditioned, to the engine's tolerance, at most
  ``--column-iterations``) preconditioned by the SuperLU factorisation of each matrix's
  column-diagonal part (the y couplings of every column; the x couplings dropped), on the
  first system of every dt.

And on the first system of the last dt, one factorisation each: PARDISO with the engine's
parameters (ordering and factorisation, phase 12; factorisation on a known ordering, phase
22; a solve, phase 33; the same with PARDISO's default iterative refinement, iparm[7] = 2;
in single precision, iparm[27] = 1, with its solve's relative residual) and MUMPS
(python-mumps, where installed) with the orderings of ``--orderings``.

Times are wall seconds (best of ``--repeat`` for the single factorisations) with the CPU
time and the load average beside them.

Run:  python bench/bench_solver_designs_2d.py --cells 64 --baseline /tmp/base
Writes bench/results/solver_designs_2d.json.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse
import scipy.sparse.linalg
from common import best_of, run_over_sizes, square_cell_model

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "solver_designs_2d.json"


def record_systems(n: int, dts: list[float], steps: int):
    """The sweep systems of the engine's steps: [(dt, matrix, rhs, guess)]."""
    _, model, scales = square_cell_model(n)
    solver = model.engine.solver
    systems, current = [], [None]
    engine_solve = solver.solve

    def recording(matrix, rhs, guess=None):
        systems.append((current[0], matrix.copy(), np.array(rhs), np.array(guess)))
        return engine_solve(matrix, rhs, guess)

    solver.solve = recording
    t = 0.0
    for dt in dts:
        for _ in range(steps):
            current[0] = dt
            converged, *_ = model.step(dt, t + dt, scales)
            if not converged:
                raise RuntimeError(f"the step at dt = {dt:g} did not converge")
            t += dt
    return systems


def load_solver_module(checkout: Path):
    path = checkout / "granular_fv" / "numerics" / "sparse_solver.py"
    spec = importlib.util.spec_from_file_location("baseline_sparse_solver", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def relative_residual(a, x, b) -> float:
    return float(np.linalg.norm(a @ x - b) / np.linalg.norm(b))


def replay(solver, systems, reset_on_new_dt: bool, takes_guess: bool) -> dict:
    """The sequence solved by one solver: times, counts and the worst residual."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    worst, last_dt = 0.0, None
    for dt, a, b, guess in systems:
        if reset_on_new_dt and dt != last_dt:
            solver.reset()
        last_dt = dt
        x = solver.solve(a, b, guess) if takes_guess else solver.solve(a, b)
        worst = max(worst, relative_residual(a, x, b))
    return {"wall_s": time.perf_counter() - wall0, "cpu_s": time.process_time() - cpu0,
            "systems": len(systems), "factorisations": solver.factorisations,
            "gmres_iterations": solver.krylov_iterations,
            "preconditioner_solves": getattr(solver, "preconditioner_solves", None),
            "worst_relative_residual": worst, "load_average": os.getloadavg()[0]}


def column_lu(systems, n: int, iterations: int) -> dict:
    """GMRES with the LU of the column-diagonal part, on the first system of every dt."""
    from granular_fv.numerics.fields import NF
    from granular_fv.numerics.sparse_solver import KRYLOV_TOLERANCE, right_preconditioned_gmres

    out, seen = {}, set()
    cells = n * n
    index = np.arange(NF * cells)
    field, cell = np.divmod(index, cells)
    row, column = np.divmod(cell, n)
    order = (column * n + row) * NF + field  # column by column, the fields of a cell together
    for dt, a, b, guess in systems:
        if dt in seen:
            continue
        seen.add(dt)
        wall0 = time.perf_counter()
        coo = a.tocoo()
        keep = column[coo.row] == column[coo.col]
        part = scipy.sparse.csc_matrix((coo.data[keep], (order[coo.row[keep]],
                                                         order[coo.col[keep]])), shape=a.shape)
        lu = scipy.sparse.linalg.splu(part, permc_spec="COLAMD")
        setup = time.perf_counter() - wall0
        inverse = np.argsort(order)

        def precondition(v, lu=lu, inverse=inverse):
            return lu.solve(v[inverse])[order]

        r = b - a @ guess
        target = KRYLOV_TOLERANCE * float(np.linalg.norm(b))
        d, norm, used = right_preconditioned_gmres(a, r, precondition, target, iterations)
        out[f"dt={dt:g}"] = {"setup_s": setup, "wall_s": time.perf_counter() - wall0,
                             "iterations": used, "converged": bool(norm <= target),
                             "relative_residual": relative_residual(a, guess + d, b)}
        print(f"  column LU dt {dt:g}: {out[f'dt={dt:g}']}", file=sys.stderr, flush=True)
    return out



def factorisations(a, b, args) -> dict:
    """One matrix factorised by PARDISO (phases, refinement, precision) and MUMPS."""
    from granular_fv.numerics import sparse_solver as ss

    a = scipy.sparse.csr_matrix(a)
    a.sort_indices()
    ia, ja = a.indptr.astype(np.int32) + 1, a.indices.astype(np.int32) + 1
    out = {}
    variants = (("pardiso", {}, np.float64), ("pardiso_refinement_2", {7: 2}, np.float64),
                ("pardiso_single", {27: 1}, np.float32))
    for name, extra, dtype in variants:
        solver = ss._pardiso().PyPardisoSolver()
        for index, value in {**ss.PARDISO_PARAMETERS, **extra}.items():
            solver.iparm[index] = value
        values, rhs = a.data.astype(dtype), b.astype(dtype)
        zero = np.zeros(a.shape[0], dtype)

        def phase(number, vector, solver=solver, values=values):
            return ss._call_pardiso(solver, number, values, ia, ja, vector)

        phase12, _ = best_of(lambda: phase(12, zero), args.repeat)  # noqa: B023
        phase22, _ = best_of(lambda: phase(22, zero), args.repeat)  # noqa: B023
        phase33, x = best_of(lambda: phase(33, rhs), args.repeat + 2)  # noqa: B023
        out[name] = {"phase12_s": phase12, "phase22_s": phase22, "phase33_s": phase33,
                     "factor_nonzeros": int(solver.iparm[17]),
                     "perturbed_pivots": int(solver.iparm[13]),
                     "refinement_steps": int(solver.iparm[6]),
                     "relative_residual": relative_residual(a, x.astype(float), b)}
        print(f"  {name}: {out[name]}", file=sys.stderr, flush=True)
    try:
        import mumps
    except ImportError as err:
        out["mumps"] = {"error": str(err)}
        return out
    coo = a.tocoo()
    for ordering in args.orderings:
        def run(ordering=ordering):
            ctx = mumps.Context()
            ctx.factor(coo, ordering=ordering)
            return ctx
        seconds, ctx = best_of(run, args.repeat)
        solve, x = best_of(lambda ctx=ctx: ctx.solve(b), args.repeat + 2)
        out[f"mumps_{ordering}"] = {"factor_s": seconds, "solve_s": solve,
                                    "relative_residual": relative_residual(a, x, b)}
        print(f"  mumps {ordering}: {out[f'mumps_{ordering}']}", file=sys.stderr, flush=True)
    return out


def measure(n: int, args) -> dict:
    from granular_fv.numerics.sparse_solver import ReusedFactorisation

    start = time.perf_counter()
    systems = record_systems(n, args.dt, args.steps)
    out = {"cells": n, "unknowns": int(systems[0][1].shape[0]), "sweeps": len(systems),
           "recording_s": time.perf_counter() - start, "designs": {}}
    print(f"{n}x{n}: {len(systems)} sweep systems", file=sys.stderr, flush=True)
    designs = out["designs"]
    designs["engine"] = replay(ReusedFactorisation(), systems, False, True)
    print(f"  engine: {designs['engine']}", file=sys.stderr, flush=True)
    if args.baseline is not None:
        module = load_solver_module(args.baseline)
        designs["baseline"] = replay(module.ReusedFactorisation(), systems, True, False)
        print(f"  baseline: {designs['baseline']}", file=sys.stderr, flush=True)
    designs["column_lu"] = column_lu(systems, n, args.column_iterations)
    last_dt = systems[-1][0]
    first = next(s for s in systems if s[0] == last_dt)
    out["factorisations"] = factorisations(first[1], first[2], args)
    out["factorised_dt"] = last_dt
    out["load_average_at_end"] = list(os.getloadavg())
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cells", type=int, nargs="+", default=[64])
    parser.add_argument("--dt", type=float, nargs="+", default=[1e-4, 1e-3, 0.02])
    parser.add_argument("--steps", type=int, default=3, help="steps at each dt")
    parser.add_argument("--repeat", type=int, default=2)
    parser.add_argument("--orderings", nargs="+", default=["metis", "amd"])
    parser.add_argument("--column-iterations", type=int, default=150)
    parser.add_argument("--baseline", type=Path, metavar="CHECKOUT",
                        help="also replay the sequence with this checkout's solver")
    run_over_sizes(parser, "bench_solver_designs_2d.py", RESULTS, measure)


if __name__ == "__main__":
    main()
