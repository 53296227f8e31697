"""Benchmark of the x-periodic 2D engine (``Engine2D``) on n x n square cells.

The bundled ``cases/shear_cell_2d.toml`` (no-slip adiabatic walls, prolate cylinders,
mean nu = 0.5, seeded perturbation of nu) on a square box H = L = 0.02 m, n x n cells
(``grid.ny = grid.nx = n``), all nine fields and G.  For each n:

1. the transient from the seeded start: ``--steps`` backward-Euler steps at each time
   step of ``--dt`` (by default 1e-4 s, the case's first step, then 1e-3 s), each step
   driven through the public API (``problem.model().step``) as the time loop does;
2. per step: wall and CPU time (and the load average), sweeps, PARDISO factorisations,
   GMRES iterations and preconditioner solves (``ReusedFactorisation.factorisations``,
   ``.krylov_iterations`` and, where it exists, ``.preconditioner_solves``), and the split of
   the time into the assembly of the sweep system (``Engine2D.assemble``), the linear
   solves (``Engine2D._solve``; of which the factorisations,
   ``ReusedFactorisation._factorise``) and, for a baseline checkout whose engine has them,
   the coloured-difference Jacobian of its x terms (``Engine2D._jacobian_x``) and their
   residual at each sweep's iterate (``CrossTerms.residual`` outside the Jacobian).  The
   methods are wrapped by timers here; the package is not changed;
3. the peak resident memory (``ru_maxrss``) of the process: every n runs in a
   subprocess of its own, so the peaks are separate, with the C allocator's settings of the
   command line (``granular_fv.numerics.memory.keep_freed_memory``, where the checkout has
   it);
4. the growth of the cost with the number of cells: the exponent of a least-squares fit
   of log(time per step) against log(cells), for each dt.

A size stops taking further steps at a dt once its measured steps there exceed
``--budget`` seconds (at least one step per dt is always measured); the JSON file keeps
how many were measured.

With ``--baseline CHECKOUT`` every size is measured a second time with the engine of another
checkout (``git worktree add /tmp/base17 1588ceb``), in the same run, and the ratio of the
times per step is printed and written (``speed_up``).

Run:  python bench/bench_2d.py                      (about 15 minutes on 2 cores)
      python bench/bench_2d.py --baseline /tmp/base17
      python bench/bench_2d.py --cells 64 --steps 2  (a quick check)
      MKL_NUM_THREADS=2 python bench/bench_2d.py --cells 128 --results /tmp/mkl2.json
Writes bench/results/bench_2d.json (or ``--results``).
"""

from __future__ import annotations

import argparse
import datetime
import functools
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from common import machine, write_results

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "bench" / "results" / "bench_2d.json"
CASE = ROOT / "cases" / "shear_cell_2d.toml"
SIDE = 0.02  # m: H = L, so the cells are square
#: The timed parts of a step: (name, class path, method); a checkout whose engine lacks one
#: (the coloured-difference Jacobian of the x terms exists only in older engines) reports 0.
PARTS = (("assemble", "granular_fv.model.engine2d.Engine2D", "assemble"),
         ("jacobian_x", "granular_fv.model.engine2d.Engine2D", "_jacobian_x"),
         ("residual_x", "granular_fv.model.cross_terms.CrossTerms", "residual"),
         ("solve", "granular_fv.model.engine2d.Engine2D", "_solve"),
         ("factorise", "granular_fv.numerics.sparse_solver.ReusedFactorisation",
          "_factorise"))


class PartTimers:
    """Wall time spent in each wrapped method, outside calls already being timed by the
    same timer (so the x residuals the Jacobian evaluates count as Jacobian)."""

    def __init__(self):
        self.seconds = {name: 0.0 for name, _, _ in PARTS}
        self._inside_jacobian = False

    def install(self) -> None:
        import importlib

        for name, path, method in PARTS:  # the parts this checkout's engine has
            module, _, cls_name = path.rpartition(".")
            try:
                cls = getattr(importlib.import_module(module), cls_name)
            except ImportError:
                continue
            if hasattr(cls, method):
                setattr(cls, method, self._wrap(name, getattr(cls, method)))

    def _wrap(self, name, func):
        @functools.wraps(func)
        def timed(*args, **kwargs):
            if name == "residual_x" and self._inside_jacobian:
                return func(*args, **kwargs)
            if name == "jacobian_x":
                self._inside_jacobian = True
            start = time.perf_counter()
            try:
                return func(*args, **kwargs)
            finally:
                self.seconds[name] += time.perf_counter() - start
                if name == "jacobian_x":
                    self._inside_jacobian = False
        return timed

    def snapshot(self) -> dict:
        return dict(self.seconds)


def peak_memory_mib() -> float:
    """Peak resident memory of this process [MiB] (Linux reports ru_maxrss in KiB)."""
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def advance(model, scales, t: float, dt: float, until: float, dt_max: float) -> float:
    """Untimed steps from t to ``until``, the step doubling after steps of at most three
    sweeps up to ``dt_max`` (as the time loop grows it); the time reached."""
    while t < until:
        converged, sweeps, *_ = model.step(dt, t + dt, scales)
        if not converged:
            model.set_state(model.engine.old)
            dt /= 2
            continue
        t += dt
        dt = min(2 * dt, dt_max) if sweeps <= 3 else dt
    return t


def measure_size(n: int, dts: list[float], steps: int, budget: float,
                 near_steady: float = 0.0) -> dict:
    """The transient of the n x n case: every step's time, sweeps, solver work and split;
    with ``near_steady`` > 0, also steps at the last dt after the run has reached that
    time on its own steps (untimed), near its steady state."""
    timers = PartTimers()
    timers.install()
    from granular_fv import load_case
    from granular_fv.problems import problem_for
    try:  # the allocator's settings of the command line's process, where the tree has them
        from granular_fv.numerics.memory import keep_freed_memory
    except ImportError:
        keep_freed_memory = None
    if keep_freed_memory is not None:
        keep_freed_memory()

    start = time.perf_counter()
    case = load_case(os.environ.get("GRANULAR_FV_BENCH_CASE", CASE),
                     overrides=[f"grid.ny={n}", f"grid.nx={n}", f"grid.length={SIDE}",
                                f"grid.height={SIDE}"])
    problem = problem_for(case)
    model = problem.model()
    model.set_state(problem.initial_state(model))
    scales = problem.field_scales()
    setup = time.perf_counter() - start
    solver = model.engine.solver
    out = {"cells": n, "nx": n, "ny": n, "unknowns": 10 * n * n, "setup_s": setup,
           "memory_after_setup_mib": peak_memory_mib(), "phases": []}
    print(f"{n}x{n}: setup {setup:.2f} s, {peak_memory_mib():.0f} MiB", file=sys.stderr,
          flush=True)
    t = 0.0
    plan = [(dt, False) for dt in dts] + ([(dts[-1], True)] if near_steady > 0 else [])
    for dt, late in plan:
        phase = {"dt_s": dt, "steps": []}
        if late:
            t = advance(model, scales, t, dts[-1], near_steady, case.run.dt_max)
            phase.update(near_steady=True, start_s=t,
                         steady_rate=model.steady_rate(model.state, t, scales, 1.0))
            print(f"{n}x{n}: near steady at t = {t:.4g} s (rate {phase['steady_rate']:.2e})",
                  file=sys.stderr, flush=True)
        spent = 0.0
        for k in range(steps):
            if k > 0 and spent > budget:
                phase["stopped_by_budget"] = True
                break
            parts0, fact0, kry0 = timers.snapshot(), solver.factorisations, \
                solver.krylov_iterations
            approx0 = getattr(solver, "approximations", 0)
            solves0 = getattr(solver, "preconditioner_solves", 0)
            t0, cpu0 = time.perf_counter(), time.process_time()
            converged, sweeps, residual, update = model.step(dt, t + dt, scales)
            wall, cpu = time.perf_counter() - t0, time.process_time() - cpu0
            spent += wall
            if converged:
                t += dt
            else:  # the time loop would cut the step; keep the last good state
                model.set_state(model.engine.old)
            parts = {name: timers.seconds[name] - parts0[name] for name in parts0}
            record = {"t_s": t, "converged": bool(converged), "sweeps": int(sweeps),
                      "wall_s": wall, "cpu_s": cpu, "load_average": os.getloadavg()[0],
                      "factorisations": solver.factorisations - fact0,
                      "approximations": getattr(solver, "approximations", 0) - approx0,
                      "preconditioner_solves": getattr(solver, "preconditioner_solves", 0)
                      - solves0,
                      "gmres_iterations": solver.krylov_iterations - kry0,
                      "parts_s": parts, "other_s": wall - sum(parts[p] for p in
                                                             ("assemble", "jacobian_x",
                                                              "residual_x", "solve")),
                      "peak_memory_mib": peak_memory_mib()}
            phase["steps"].append(record)
            print(f"{n}x{n} dt {dt:g}: step {k + 1} {'ok' if converged else 'FAILED'} "
                  f"{wall:8.2f} s (CPU {cpu:.2f} s, load {record['load_average']:.1f})  "
                  f"sweeps {sweeps}  factorisations {record['factorisations']}"
                  f"  x-averages {record['approximations']}"
                  f"  GMRES {record['gmres_iterations']}  "
                  + "  ".join(f"{p} {v:.2f}" for p, v in parts.items())
                  + f"  {peak_memory_mib():.0f} MiB", file=sys.stderr, flush=True)
        out["phases"].append(phase)
    out["peak_memory_mib"] = peak_memory_mib()
    out["load_average_at_end"] = list(os.getloadavg())
    return out


def summarise(steps: list[dict]) -> dict:
    """Means over a phase's accepted steps (the split as seconds per step and as fractions
    of the wall time); a failed step (the time loop would cut it; here it is taken again
    from the same state at the same dt) is counted apart, with its wall time."""
    ok = [s for s in steps if s["converged"]] or steps
    wall = sum(s["wall_s"] for s in ok)
    parts = {p: sum(s["parts_s"][p] for s in ok) for p in ok[0]["parts_s"]}
    parts["other"] = sum(s["other_s"] for s in ok)
    cpu = [s.get("cpu_s") for s in ok]
    return {"measured_steps": len(steps), "accepted_steps": len(ok),
            "s_per_step": wall / len(ok), "s_per_step_first": ok[0]["wall_s"],
            "cpu_s_per_step": sum(cpu) / len(ok) if None not in cpu else None,
            "cpu_s_per_step_later": (float(np.mean(cpu[1:])) if len(ok) > 1
                                     and None not in cpu else None),
            "s_per_step_later": (float(np.mean([s["wall_s"] for s in ok[1:]]))
                                 if len(ok) > 1 else None),
            "sweeps_per_step": float(np.mean([s["sweeps"] for s in ok])),
            "factorisations_per_step": float(np.mean([s["factorisations"] for s in ok])),
            "approximations_per_step": float(np.mean([s.get("approximations", 0) for s in ok])),
            "median_s": float(np.median([s["wall_s"] for s in ok])),
            "median_cpu_s": (float(np.median(cpu)) if None not in cpu else None),
            "gmres_iterations_per_step": float(np.mean([s["gmres_iterations"] for s in ok])),
            "failed_steps": sum(not s["converged"] for s in steps),
            "failed_s": sum(s["wall_s"] for s in steps if not s["converged"]),
            "split_s_per_step": {p: v / len(ok) for p, v in parts.items()},
            "split_fraction": {p: v / wall for p, v in parts.items()}}


def run_in_subprocess(n: int, args, package_root: Path | None = None) -> dict:
    """``measure_size`` in a fresh Python, so that its ru_maxrss is the peak of that size;
    ``package_root`` a checkout of granular_fv to import instead of this one (its case file
    and engine; the timers wrap the methods of the same names)."""
    env = dict(os.environ)
    if package_root is not None:
        env["PYTHONPATH"] = str(package_root)
        env["GRANULAR_FV_BENCH_CASE"] = str(package_root / "cases" / CASE.name)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "size.json"
        cmd = [sys.executable, __file__, "--one", str(n), "--out", str(path),
               "--steps", str(args.steps), "--budget", str(args.budget),
               "--dt", *map(str, args.dt), "--near-steady", str(args.near_steady)]
        proc = subprocess.run(cmd, cwd=ROOT / "bench", env=env)
        if proc.returncode != 0:
            return {"cells": n, "error": f"exit status {proc.returncode}"}
        return json.loads(path.read_text())


def growth(sizes: list[dict], dt_index: int, key: str = "s_per_step") -> float | None:
    """Exponent b of time per step ~ cells^b (least squares in log-log)."""
    pts = [(s["cells"] ** 2, s["phases"][dt_index][key]) for s in sizes
           if "phases" in s and s["phases"][dt_index][key]]
    if len(pts) < 2:
        return None
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return float(np.polyfit(x, y, 1)[0])


def phase_label(phase: dict) -> str:
    """``dt=...``, with ``near steady`` for the steps after the untimed advance."""
    return f"dt={phase['dt_s']:g}" + (" near steady" if phase.get("near_steady") else "")


def _number(value) -> float:
    return float("nan") if value is None else value


def report(out: dict) -> None:
    """Summaries of every phase, the growth exponents and the table, into ``out``."""
    for size in out["sizes"]:
        for k, phase in enumerate(size.get("phases", [])):
            raw = {key: phase[key] for key in ("dt_s", "stopped_by_budget", "near_steady",
                                               "start_s", "steady_rate") if key in phase}
            size["phases"][k] = {**raw, **summarise(phase["steps"]), "steps": phase["steps"]}
    dts = [phase_label(ph)
           for ph in next(s for s in out["sizes"] if "phases" in s)["phases"]]
    out["growth_exponent"] = {label: growth(out["sizes"], k) for k, label in enumerate(dts)}
    out["growth_exponent_later_steps"] = {
        label: growth(out["sizes"], k, "s_per_step_later") for k, label in enumerate(dts)}
    out["growth_exponent_cpu"] = {label: growth(out["sizes"], k, "cpu_s_per_step")
                                  for k, label in enumerate(dts)}
    for size in out["sizes"]:  # the median step over every dt, as the target counts it
        steps = [st for ph in size.get("phases", []) for st in ph["steps"] if st["converged"]]
        if steps:
            size["median_step_s"] = float(np.median([st["wall_s"] for st in steps]))
            size["median_step_cpu_s"] = float(np.median([st["cpu_s"] for st in steps]))

    print("\nper accepted step (steps: accepted/measured; a failed step's time is apart)")
    print(f"{'cells':>9s} {'dt':>7s} {'steps':>5s} {'s/step':>8s} {'first':>8s} "
          f"{'later':>8s} {'CPU':>6s} {'CPU>1':>6s} {'sweeps':>6s} {'fact':>4s} {'GMRES':>5s} "
          f"{'assemble':>8s} "
          f"{'jac_x':>7s} {'res_x':>7s} {'solve':>7s} {'(fact)':>7s} {'other':>7s} "
          f"{'peak MiB':>8s}")
    for s in out["sizes"]:
        if "phases" not in s:
            print(f"{s['cells']:>4d}²: {s['error']}")
            continue
        for ph in s["phases"]:
            sp = ph["split_s_per_step"]
            later = ph["s_per_step_later"]
            print(f"{s['cells']:>4d}x{s['cells']:<4d} {ph['dt_s']:7.0e} "
                  f"{ph['accepted_steps']:>2d}/{ph['measured_steps']:<2d} {ph['s_per_step']:8.2f} "
                  f"{ph['s_per_step_first']:8.2f} "
                  f"{later if later is not None else float('nan'):8.2f} "
                  f"{_number(ph.get('cpu_s_per_step')):6.2f} "
                  f"{_number(ph.get('cpu_s_per_step_later')):6.2f} "
                  f"{ph['sweeps_per_step']:6.2f} {ph['factorisations_per_step']:4.2f} "
                  f"{ph['gmres_iterations_per_step']:5.1f} {sp['assemble']:8.2f} "
                  f"{sp['jacobian_x']:7.2f} "
                  f"{sp['residual_x']:7.2f} {sp['solve']:7.2f} {sp['factorise']:7.2f} "
                  f"{sp['other']:7.2f} {s['peak_memory_mib']:8.0f}")
            if ph["failed_steps"]:
                print(f"{'':9s} {'':7s} failed steps: {ph['failed_steps']}, "
                      f"{ph['failed_s']:.2f} s")
    for s in out["sizes"]:
        if "median_step_s" in s:
            print(f"{s['cells']:>4d}x{s['cells']:<4d} median step over every dt: "
                  f"{s['median_step_s']:.2f} s (CPU {s['median_step_cpu_s']:.2f} s)")
    for label, exps in (("all steps", out["growth_exponent"]),
                        ("steps after the first", out["growth_exponent_later_steps"]),
                        ("CPU, all steps", out["growth_exponent_cpu"])):
        print(f"growth exponent (time per step ~ cells^b), {label}: "
              + ", ".join(f"{k}: {v:.2f}" if v is not None else f"{k}: -"
                          for k, v in exps.items()))
    print(f"load average at start {out['machine']['load_average']}, "
          f"at end {out['machine_at_end']['load_average']}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cells", type=int, nargs="+", default=[64, 128, 256],
                        help="n of the n x n meshes")
    parser.add_argument("--steps", type=int, default=3, help="steps at each dt")
    parser.add_argument("--dt", type=float, nargs="+", default=[1e-4, 1e-3],
                        help="the time steps, in order [s]")
    parser.add_argument("--near-steady", type=float, default=0.0, metavar="T",
                        help="also time steps at the last dt after advancing the run to "
                             "t = T s on its own steps (near its steady state; 0: no)")
    parser.add_argument("--budget", type=float, default=600.0,
                        help="seconds of steps per dt and size after which no further step "
                             "is started")
    parser.add_argument("--summarise", type=Path, metavar="JSON",
                        help="only summarise the steps recorded in this results file again "
                             "and rewrite it")
    parser.add_argument("--results", type=Path, default=RESULTS,
                        help="the results file (default bench/results/bench_2d.json)")
    parser.add_argument("--baseline", type=Path, metavar="CHECKOUT",
                        help="also measure the engine of this checkout of granular_fv (for "
                             "example a git worktree of an earlier commit), size by size in "
                             "the same run; its figures go under 'baseline'")
    parser.add_argument("--one", type=int, help=argparse.SUPPRESS)
    parser.add_argument("--out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.one is not None:
        args.out.write_text(json.dumps(measure_size(args.one, args.dt, args.steps,
                                                    args.budget, args.near_steady)))
        return
    if args.summarise is not None:
        out = json.loads(args.summarise.read_text())
        report(out)
        write_results(args.summarise, out)
        return

    command = " ".join(["python bench/bench_2d.py", *sys.argv[1:]])
    out = {"command": command, "date": datetime.date.today().isoformat(),
           "started": datetime.datetime.now().isoformat(timespec="seconds"),
           "case": "cases/shear_cell_2d.toml, H = L = 0.02 m, n x n square cells",
           "machine": machine(),
           # PARDISO's threads: granular_fv sets MKL_NUM_THREADS=1 unless it is set already
           "mkl_num_threads": os.environ.get("MKL_NUM_THREADS"), "sizes": []}
    if args.baseline is not None:
        commit = subprocess.run(["git", "-C", str(args.baseline), "rev-parse", "--short", "HEAD"],
                                capture_output=True, text=True).stdout.strip()
        out["baseline"] = {"checkout": str(args.baseline), "commit": commit, "sizes": []}
    for n in args.cells:
        out["sizes"].append(run_in_subprocess(n, args))
        if args.baseline is not None:
            out["baseline"]["sizes"].append(run_in_subprocess(n, args, args.baseline))
    out["machine_at_end"] = {"load_average": machine()["load_average"]}
    report(out)
    if args.baseline is not None:
        print(f"\nbaseline: {args.baseline} (commit {out['baseline']['commit']})")
        out["baseline"]["machine"] = out["machine"]
        out["baseline"]["machine_at_end"] = out["machine_at_end"]
        report(out["baseline"])
        out["speed_up"] = {
            f"{s['cells']}, {phase_label(ph)}": b_ph["s_per_step"] / ph["s_per_step"]
            for s, b in zip(out["sizes"], out["baseline"]["sizes"], strict=True)
            if "phases" in s and "phases" in b
            for ph, b_ph in zip(s["phases"], b["phases"], strict=True)}
        print("speed-up (baseline s per step / s per step): "
              + ", ".join(f"{k}: {v:.2f}" for k, v in out["speed_up"].items()))
    write_results(args.results, out)


if __name__ == "__main__":
    main()
