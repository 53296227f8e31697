"""Run a case to an HDF5 file: the one entry point for CLI, tests and studies."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granular_fv.errors import DivergenceError, InputError
from granular_fv.io.case import Case, CaseError, case_from_json
from granular_fv.io.locks import FileLock, lock_path
from granular_fv.io.outputs import flag, output_file
from granular_fv.io.progress import note
from granular_fv.io.snapshot_reader import SnapshotFileError, read_last
from granular_fv.io.snapshots import SnapshotWriter
from granular_fv.io.xdmf import check_companion
from granular_fv.problems import problem_for
from granular_fv.problems.base import field_means
from granular_fv.workflows.simulation import Schedule, Simulation

log = logging.getLogger(__name__)

#: Sections that may differ between a run and its restart.
RESTART_FREE_SECTIONS = ("run", "output")
#: Keys of other sections that may differ too: free text, which changes no result.
RESTART_FREE_KEYS = (("case", "title"),)
#: Grids from this many cells on are announced before they are built (setting up 10^5 cells
#: takes about 20 s, with nothing else to show).
ANNOUNCED_CELLS = 5000


@dataclass
class RunResult:
    """What a finished run reports."""

    path: Path  # the snapshot file
    status: str  # "end_time", "steady", "wall_time", "max_steps", "steady_solve",
    # "no_steady_state" (a 1D steady solve that found none), or a problem's own
    # ("accelerating", "decelerating", "stopping" for a chute)
    time: float  # final simulated time [s]
    steps: int  # steps (snapshots for homogeneous transient runs)
    final: dict = field(default_factory=dict)  # scalar diagnostics of the final state
    sweeps: int = 0  # nonlinear sweeps of all steps, accepted and cut (engine cases)
    rejected: int = 0  # steps cut (retried with half the step)
    message: str = ""  # why a problem's own stop criterion stopped the run


def default_output(case: Case) -> Path:
    return Path(Path(case.source).stem + ".h5") if case.source != "<case>" else Path("out.h5")


def output_path(case: Case, output) -> Path:
    """The snapshot file of a run, its directory created; InputError when it cannot be
    written there (:func:`granular_fv.io.outputs.output_file`)."""
    return output_file(Path(output) if output is not None else default_output(case))


def prepare_output(case: Case, output, overwrite: bool, restart: bool) -> Path:
    """Check the output path: never overwrite without asking; a restart's file must be a
    sound snapshot file of the same case.  The caller holds the file's lock."""
    path = output_path(case, output)
    if restart:
        if not path.exists():
            raise InputError(f"{path}: --restart needs an existing snapshot file")
        stored = case_from_json(read_last(path)["case"], source=str(path)).to_dict()
        now = case.to_dict()
        for section in now:
            if section in RESTART_FREE_SECTIONS or stored[section] == now[section]:
                continue
            diff = [k for k in now[section] if now[section][k] != stored[section].get(k)
                    and (section, k) not in RESTART_FREE_KEYS]
            if not diff:
                continue
            raise CaseError(f"{case.source}: key {section}.{diff[0]} = "
                            f"{now[section][diff[0]]!r} differs from "
                            f"{stored[section][diff[0]]!r} stored in {path}; a restart may "
                            f"change only {', '.join(RESTART_FREE_SECTIONS)}")
    elif path.exists() and not overwrite:
        raise InputError(f"{path}: output file exists; pass --overwrite to replace it or "
                         f"--restart to continue it")
    return path


def schedule_of(case: Case, model, quiet: bool = False) -> Schedule:
    """Stop criteria and output times from the case's [run] and [output]; a model with
    fixed steps steps once per output interval."""
    r, o = case.run, case.output
    dt = o.every if model.fixed_steps else r.dt
    dt_max = o.every if model.fixed_steps else r.dt_max
    return Schedule(r.t_end, dt, dt_max, o.every, r.steady_tol, 1.0 / case.shear_rate(),
                    r.max_wall_time, r.max_steps, 0.0 if quiet else o.progress,
                    o.exact_times)


def simulation_from_case(case: Case, writer: SnapshotWriter | None = None,
                         quiet: bool = False, problem=None) -> Simulation:
    """The Simulation of a case, at its initial state (``problem``: the case's problem,
    by default built from the registry)."""
    problem = problem_for(case) if problem is None else problem
    model = problem.model()
    sim = Simulation(model, schedule_of(case, model, quiet), problem.field_scales(), writer,
                     callbacks=problem.callbacks())
    model.set_state(problem.initial_state(model))
    return sim


def run(case: Case, output=None, *, overwrite: bool = False, restart: bool = False,
        quiet: bool = False) -> RunResult:
    """Run ``case`` and write its snapshots; returns a :class:`RunResult`.

    The run holds the lock file ``OUT.h5.lock`` while it checks and writes its
    file, so a second run on the same file is refused (InputError).  Raises
    CaseError/InputError for bad input (a damaged restart file too) and
    DivergenceError when the solution diverges (the last good state is then
    already on disk).
    """
    if not isinstance(case, Case):
        raise InputError(f"run: case = {case!r} is not a Case; read a case file with "
                         f"granular_fv.load_case(path) and pass its result")
    overwrite, restart, quiet = (flag(n, v) for n, v in (("overwrite", overwrite),
                                                        ("restart", restart), ("quiet", quiet)))
    path = output_path(case, output)
    with FileLock(lock_path(path), path) as lock:
        prepare_output(case, path, overwrite, restart)
        return _run_locked(case, path, lock, restart, quiet)


def _run_locked(case: Case, path: Path, lock: FileLock, restart: bool, quiet: bool):
    problem = problem_for(case)
    if {"x", "y"} <= set(problem.grid or {}):  # a user's .xmf in the way, before the set-up
        check_companion(path)
    direct = problem.direct_solution(path)
    if restart and (case.run.method == "steady" or read_last(path)["dt_next"] <= 0):
        raise InputError(f"{path}: a direct steady solve (run.method = \"steady\") is not a "
                         f"time loop to continue; pass --overwrite instead of --restart")
    if direct is not None:
        with SnapshotWriter(path, case.to_json(), problem.grid, walls=problem.wall_fields,
                            extra_attrs=problem.file_attrs, lock=lock,
                            flush_interval=case.output.flush_interval) as w:
            final = field_means(direct)
            w.write(0.0, 0, 0.0, direct)
            w.finish("steady_solve", "", final)
        return RunResult(path, "steady_solve", 0.0, 0, final)
    grid = problem.grid
    cells = int(np.prod([len(v) for v in grid.values()])) if grid else 0
    if not quiet and case.output.progress > 0 and cells >= ANNOUNCED_CELLS:
        note(f"{path}: setting up {case.kind} on {cells} cells")  # seconds before step 1
    sim = simulation_from_case(case, quiet=quiet, problem=problem)
    if restart:
        last = read_last(path)
        try:
            state = problem.state_from_snapshot(last["fields"])
            sim.model.check(state, last["time"], last["step"])
        except (DivergenceError, KeyError, ValueError) as err:
            raise SnapshotFileError(f"{path}: damaged snapshot file: its last state cannot be "
                                    f"restarted from ({err})") from None
        sim.model.set_state(state)
        sim.time, sim.step, sim.dt = last["time"], last["step"], last["dt_next"]
        if sim.time >= case.run.t_end * (1 - 1e-12):
            if not quiet:
                note(f"{path}: nothing to do: already at t_end = {case.run.t_end:.6g} s "
                     f"(the last snapshot is at t = {sim.time:.6g} s)")
            return RunResult(path, "end_time", sim.time, sim.step, problem.final_scalars(sim))
        writer = SnapshotWriter(path, None, problem.grid, append=True,
                                walls=problem.wall_fields, lock=lock,
                                flush_interval=case.output.flush_interval)
    else:
        writer = SnapshotWriter(path, case.to_json(), problem.grid, walls=problem.wall_fields,
                                extra_attrs=problem.file_attrs, lock=lock,
                                flush_interval=case.output.flush_interval)
    sim.writer = writer
    steady = problem.steady_solution(sim)  # None for a time loop (restarts are loops)
    if steady is not None:  # the 1D engine's direct steady solve: one snapshot
        return _steady_result(problem, sim, steady, path)
    with writer:
        status = sim.run(write_initial=not restart)
        final = problem.final_scalars(sim)
        if status == "steady" and np.isfinite(sim.steady_residual):
            final["steady_residual"] = sim.steady_residual
            writer.file.attrs["steady_residual"] = sim.steady_residual
        message = next((m for m in (getattr(f, "message", "") for f in sim.callbacks) if m),
                       "")
        for f in sim.callbacks:
            final.update(getattr(f, "scalars", {}))
        writer.finish(status, message, final)
    return RunResult(path, status, sim.time, sim.step, final, sim.sweeps, sim.rejected,
                     message)


def _steady_result(problem, sim, steady, path: Path) -> RunResult:
    """Write the steady solve's last iterate as the file's one snapshot (at the
    continuation time, 0 for Newton alone); status "steady_solve", or "no_steady_state"
    with the message of what was tried (exit code 0, as a chute's "accelerating")."""
    status = "steady_solve" if steady.converged else "no_steady_state"
    with sim.writer as writer:
        sim.write()
        final = problem.final_scalars(sim)
        final.update(steady_residual=steady.residual, newton_iterations=steady.newton_iterations,
                     continuation_steps=steady.steps)
        writer.file.attrs["steady_residual"] = steady.residual
        writer.finish(status, steady.message, final)
    return RunResult(path, status, sim.time, sim.step, final, message=steady.message)
