"""Run a case to an HDF5 file: the one entry point for CLI, tests and studies."""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from granular_fv.errors import DivergenceError, InputError
from granular_fv.io.case import Case, CaseError, case_from_json
from granular_fv.io.progress import Progress
from granular_fv.io.snapshots import SnapshotWriter, read_last
from granular_fv.physics.tensors import unpack_orientation
from granular_fv.problems.homogeneous_shear import HomogeneousShear

log = logging.getLogger(__name__)

#: Sections that may differ between a run and its restart.
RESTART_FREE_SECTIONS = ("run", "output")


@dataclass
class RunResult:
    """What a finished run reports."""

    path: Path  # the snapshot file
    status: str  # "end_time", "steady", "wall_time", "max_steps", "steady_solve"
    time: float  # final simulated time [s]
    steps: int  # steps (snapshots for homogeneous transient runs)
    final: dict = field(default_factory=dict)  # scalar diagnostics of the final state
    sweeps: int = 0  # nonlinear sweeps of all steps, accepted and cut (engine cases)


def default_output(case: Case) -> Path:
    return Path(Path(case.source).stem + ".h5") if case.source != "<case>" else Path("out.h5")


def prepare_output(case: Case, output, overwrite: bool, restart: bool) -> Path:
    """Check the output path: never overwrite without asking."""
    path = Path(output) if output is not None else default_output(case)
    if restart:
        if not path.exists():
            raise InputError(f"{path}: --restart needs an existing snapshot file")
        stored = case_from_json(read_last(path)["case"], source=str(path)).to_dict()
        now = case.to_dict()
        for section in now:
            if section in RESTART_FREE_SECTIONS or stored[section] == now[section]:
                continue
            diff = [k for k in now[section] if now[section][k] != stored[section].get(k)]
            raise CaseError(f"{case.source}: key {section}.{diff[0]} = "
                            f"{now[section][diff[0]]!r} differs from "
                            f"{stored[section][diff[0]]!r} stored in {path}; a restart may "
                            f"change only {', '.join(RESTART_FREE_SECTIONS)}")
    elif path.exists() and not overwrite:
        raise InputError(f"{path}: output file exists; pass --overwrite to replace it or "
                         f"--restart to continue it")
    path.parent.mkdir(parents=True, exist_ok=True)
    return path


def homogeneous_problem(case: Case) -> HomogeneousShear:
    return HomogeneousShear(case.material_model(), case.orientation_model(), case.flow.nu,
                            case.flow.shear_rate, case.temperature.mode, case.temperature.tstar)


def check_state(time, step, nu, temperature, a5, nu_c, where=lambda i: f"cell {i}"):
    """Invariants: 0 < nu < nu_c, T > 0, tr A = 1, A >= 0; raise DivergenceError."""
    nu, temperature = np.atleast_1d(nu), np.atleast_1d(temperature)
    a5 = np.atleast_2d(a5)
    for name, bad in (("nu", ~((nu > 0) & (nu < nu_c))), ("T", ~(temperature > 0))):
        if np.any(bad):
            i = int(np.argmax(bad))
            raise DivergenceError(time, step, name, where(i),
                                  f"{name} = {[nu, temperature][name == 'T'][i]!r} is outside "
                                  f"{'(0, nu_c)' if name == 'nu' else '(0, inf)'}")
    a = unpack_orientation(a5)
    lam = np.linalg.eigvalsh(a)
    if not np.all(np.isfinite(lam)) or np.any(lam[..., 0] < -1e-9):
        i = int(np.argmin(np.nan_to_num(lam[..., 0], nan=-np.inf)))
        raise DivergenceError(time, step, "A", where(i),
                              f"A is not positive semi-definite (eigenvalue {lam[i, 0]:.3g})")


def _run_homogeneous(case: Case, path: Path, restart: bool, quiet: bool) -> RunResult:
    prob = homogeneous_problem(case)
    m = case.material_model()
    attrs = {"solution": case.run.method}
    fields_of = lambda t, a5: {  # noqa: E731
        "nu": np.full(np.shape(t), case.flow.nu), "vx": np.zeros(np.shape(t)),
        "vy": np.zeros(np.shape(t)), "T": t, "dpdy": np.zeros(np.shape(t)),
        **{name: a5[..., k] for k, name in enumerate(("Axx", "Ayy", "Axy", "Axz", "Ayz"))},
        **prob.diagnostics(t, a5),
    }
    if case.run.method == "steady":
        temperature, a5 = prob.steady_state()
        with SnapshotWriter(path, case.to_json(), {}, extra_attrs=attrs) as w:
            w.write(0.0, 0, 0.0, fields_of(np.float64(temperature), a5))
        return RunResult(path, "steady_solve", 0.0, 0, _scalars(fields_of(temperature, a5)))

    if restart:
        last = read_last(path)
        t0, step = last["time"], last["step"]
        temperature = float(last["fields"]["T"])
        a5 = np.array([last["fields"][n] for n in ("Axx", "Ayy", "Axy", "Axz", "Ayz")])
        writer = SnapshotWriter(path, None, {}, append=True)
    else:
        t0, step = 0.0, 0
        temperature = case.temperature.initial_tstar * prob.temperature_scale
        if case.temperature.mode == "prescribed":
            temperature = case.temperature.tstar * prob.temperature_scale
        a5 = case.initial_orientation()
        writer = SnapshotWriter(path, case.to_json(), {}, extra_attrs=attrs)
        writer.write(t0, step, case.output.every, fields_of(np.float64(temperature), a5))
    progress = Progress(t0, case.run.t_end, 0 if quiet else case.output.progress)
    status = "end_time"
    with writer:
        t = t0
        while t < case.run.t_end * (1 - 1e-12):
            t_prev, t_next = t, min(t + case.output.every, case.run.t_end)
            ts, as_ = prob.integrate(temperature, a5, [t, t_next])
            temperature, a5, t, step = float(ts[-1]), as_[-1], t_next, step + 1
            check_state(t, step, case.flow.nu, temperature, a5, m.nu_c,
                        where=lambda i: "the homogeneous state")
            writer.write(t, step, case.output.every, fields_of(np.float64(temperature), a5))
            rate = np.max(np.abs(prob.scaled_rhs(0.0, prob.state(temperature, a5))))
            progress.update(step, t, t - t_prev, rate)
            if case.run.steady_tol > 0 and rate < case.run.steady_tol:
                status = "steady"
                break
            if progress.wall > case.run.max_wall_time:
                status = "wall_time"
                break
        progress.update(step, t, case.output.every, rate if step else 0.0, force=not quiet,
                        note=status)
    return RunResult(path, status, t, step, _scalars(fields_of(np.float64(temperature), a5)))


def _scalars(fields: dict) -> dict:
    return {k: float(np.mean(v)) for k, v in fields.items()}


def run(case: Case, output=None, *, overwrite: bool = False, restart: bool = False,
        quiet: bool = False) -> RunResult:
    """Run ``case`` and write its snapshots; returns a :class:`RunResult`.

    Raises CaseError/InputError for bad input and DivergenceError when the
    solution diverges (the last good state is then already on disk).
    """
    path = prepare_output(case, output, overwrite, restart)
    if case.kind == "homogeneous_shear":
        return _run_homogeneous(case, path, restart, quiet)
    from granular_fv.workflows.simulation import run_engine_case

    return run_engine_case(case, path, restart=restart, quiet=quiet)

