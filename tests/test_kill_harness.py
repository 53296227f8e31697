"""SIGKILL at random moments: killed runs restart to the uninterrupted run, killed studies
resume without losing a point.

Runs.  A small shear cell (CELL_SET: 10 cells, a snapshot and a progress line after every
step) runs as a `granular-fv run` process and is killed by SIGKILL at a seeded random moment
of its wall time; half of the time its `--restart` is killed too.  After every kill the file
must pass `granular-fv info` and the loader and hold at least every snapshot its progress
lines say were completed (and those it held before), each equal to the uninterrupted run's
snapshot at the same time.  A kill before the first snapshot must be answered with exit
code 2 (no file, or a damaged one), and a fresh run then starts over.  The last process runs
uninterrupted: its file must hold the uninterrupted run's time axis and every snapshot within
TOLERANCE of each field's scale.

Studies.  A study of short shear cells on two workers is killed at a seeded random moment:
the study's own process, its whole process group, or one worker.  No worker may be left
running, the records written before the kill must stay as they are, and a rerun must run
only the missing points and give the uninterrupted study's table, byte for byte.

Where each kill landed is counted (:func:`run_kind`) and the counts are written to
COUNTS_NAME in pytest's temporary directory (for docs/user_guide.md).  `KILL_SEED=N` draws
other moments.
"""

from __future__ import annotations

import functools
import json
import os
import re
import signal
import subprocess
import sys
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import xarray as xr
from helpers import CASES, children, cli, cli_inprocess, still_running, write_study

from granular_fv.io.hdf5 import open_hdf5
from granular_fv.io.locks import lock_path
from granular_fv.io.snapshot_reader import open_snapshots
from granular_fv.workflows.study import read_table

CELL = CASES / "shear_cell.toml"
#: The killed runs: 10 cells to t = 0.2 s, 43 steps, a snapshot and a progress line after
#: every step (about 1.5 s of wall time, half of it starting Python and FiPy).
CELL_SET = {"grid.ny": 10, "run.steady_tol": 0, "run.t_end": 0.2, "run.dt_max": 0.005,
            "output.every": 1e-4, "output.progress": 1e-6,
            "output.flush_interval": 0.0}  # each snapshot on disk before its progress line
#: The killed studies: 8 short shear cells (about 0.3 s each) on 2 workers.
STUDY_SET = ('"grid.ny" = 10\n"run.t_end" = 0.02\n"run.dt_max" = 0.005\n'
             '"output.every" = 0.01\n"run.steady_tol" = 0.0\n')
STUDY_VARY = '"flow.nu" = { start = 0.3, stop = 0.5, num = 8 }\n'
STUDY_WORKERS = 2
#: Who is killed in a study, in turn.
STUDY_TARGETS = ("study", "worker", "group")
TOLERANCE = 1e-10  # relative to the field's scale (its largest |value| in the whole run)
BOUND = 120  # [s] no process of these tests may take longer
SEED = int(os.environ.get("KILL_SEED", 0))
COUNTS_NAME = "granular_fv_kill_counts.json"
#: A progress line and its time.  The time is printed with 7 digits, so the snapshots up to
#: it are those up to it plus PRINTED_TIME (relative): steps are at least 1e-4 s apart.
PROGRESS = re.compile(r"^step +\d+ +t = (\S+) s", re.MULTILINE)
PRINTED_TIME = 1e-6
NO_SNAPSHOT = "before the first snapshot"
#: What `info` and `--restart` may say of a file killed before its first snapshot.
NOT_STARTED = re.compile(r"no such file|needs an existing snapshot file|damaged")


@dataclass
class RunReference:
    """The uninterrupted run and its wall time (the kill moments are drawn within it)."""

    ds: xr.Dataset
    wall: float  # [s]


@dataclass
class StudyReference:
    """The uninterrupted study: its file, table and wall time."""

    study: Path  # the study file, of the killed studies too
    csv: bytes  # results.csv
    table: pd.DataFrame  # results.h5
    wall: float  # [s]


def write_counts(tmp_path_factory, key: str, record: dict) -> Path:
    """Add ``record`` under ``key`` to the counts file in pytest's temporary directory."""
    path = tmp_path_factory.getbasetemp() / COUNTS_NAME
    data = json.loads(path.read_text()) if path.exists() else {}
    data[key] = record
    path.write_text(json.dumps(data, indent=1) + "\n")
    print(f"kill counts ({path}): {key}: {record}")
    return path


def ends_within(proc: subprocess.Popen, moment: float) -> bool:
    """Wait ``moment`` seconds for ``proc``; True when it ended by then."""
    try:
        proc.wait(timeout=moment)
    except subprocess.TimeoutExpired:
        return False
    return True


def start(args, log: Path, **popen) -> subprocess.Popen:
    """``granular-fv ARGS`` as a process, stdout and stderr to ``log``."""
    argv = [sys.executable, "-m", "granular_fv", *map(str, args)]
    with log.open("w") as out:
        return subprocess.Popen(argv, stdout=out, stderr=subprocess.STDOUT, **popen)


def counted(trial, kills: int, offset: int, tmp_path_factory, name: str) -> dict:
    """Run ``trial(rng, counts, directory)`` until ``kills`` kills landed; the counts."""
    rng = np.random.default_rng([SEED, offset])
    counts: Counter = Counter()
    begin = time.perf_counter()
    while counts["kills"] < kills:
        counts["trials"] += 1
        assert counts["trials"] <= 3 * kills, f"too few kills landed: {counts}"
        trial(rng, counts, tmp_path_factory.mktemp(name))
    return {"seed": SEED, **dict(sorted(counts.items())),
            "wall time [s]": round(time.perf_counter() - begin, 1)}


# --- runs ---------------------------------------------------------------------------------


def cell_args(path: Path, restart: bool) -> list:
    """`run` arguments of the killed cell: a fresh run (replacing a file without snapshots)
    or a restart of ``path``."""
    sets = [a for k, v in CELL_SET.items() for a in ("--set", f"{k}={v}")]
    begin = ["--restart", path] if restart else ["-o", path, "--overwrite"]
    return ["run", CELL, *begin, *sets]


@pytest.fixture(scope="module")
def reference_run(tmp_path_factory) -> RunReference:
    """The uninterrupted cell, run as the killed ones are."""
    path = tmp_path_factory.mktemp("reference") / "cell.h5"
    begin = time.perf_counter()
    res = cli(*cell_args(path, restart=False), timeout=BOUND)
    assert res.returncode == 0, res.stderr
    return RunReference(open_snapshots(path).load(), time.perf_counter() - begin)


def completed(progress: str, ref: xr.Dataset) -> int:
    """Snapshots completed by a process whose output is ``progress``: every snapshot up to
    the time of its last progress line (a step's snapshot is written before its line)."""
    times = [float(t) for t in PROGRESS.findall(progress)]
    if not times:
        return 0
    return int(np.sum(ref.time.values <= max(times) * (1 + PRINTED_TIME)))


def assert_same_snapshots(ds: xr.Dataset, ref: xr.Dataset) -> None:
    """Every snapshot of ``ds`` is the uninterrupted run's at the same position: the same
    time and step exactly, every field and wall quantity within TOLERANCE of its scale."""
    n = ds.sizes["time"]
    assert n <= ref.sizes["time"]
    np.testing.assert_array_equal(ds.time.values, ref.time.values[:n])
    np.testing.assert_array_equal(ds.step.values, ref.step.values[:n])
    for name, var in ref.data_vars.items():
        scale = float(np.nanmax(np.abs(var.values))) or 1.0
        np.testing.assert_allclose(ds[name].values, var.values[:n], rtol=0,
                                   atol=TOLERANCE * scale, err_msg=name)


def partly_written(path: Path) -> bool:
    """The file holds a snapshot that was being written: some array is longer than the time
    axis (which is extended last)."""
    f, view = open_hdf5(path, live=False)
    try:
        n = f["time"].shape[0]
        arrays = [f["step"], f["dt_next"], *f["fields"].values(), *f.get("walls", {}).values()]
        return any(ds.shape[0] > n for ds in arrays)
    finally:
        f.close()
        if view is not None:
            view.close()


def assert_no_snapshot_answer(path: Path) -> None:
    """A file killed before its first snapshot: `info` and `--restart` answer exit code 2
    with one line naming the file (missing, or damaged)."""
    for args in (("info", path), cell_args(path, restart=True)):
        res = cli_inprocess(*args)
        lines = res.stderr.splitlines()
        assert res.returncode == 2 and len(lines) == 1, (args, res.stderr)
        assert str(path) in lines[0] and NOT_STARTED.search(lines[0]), lines[0]


def run_kind(path: Path, inode: int | None) -> str:
    """Where the kill of a run landed, from its file: a restart killed before it replaced the
    file (the ``inode`` of the file it started from unchanged), in the middle of a snapshot,
    or between two."""
    if inode is not None and path.stat().st_ino == inode:
        return "restart, before it replaced the file"
    return "mid-write" if partly_written(path) else "between snapshots"


def check_killed_run(path: Path, progress: str, held: int, inode: int | None,
                     ref: xr.Dataset) -> str:
    """The file of a killed run opens (`info` exit 0, the loader), holds at least the
    snapshots completed before the kill (``held`` before the process started, and those its
    progress lines name), each equal to the uninterrupted run's; returns where the kill
    landed."""
    res = cli_inprocess("info", path)
    if res.returncode != 0 and held == 0 and completed(progress, ref) == 0:
        assert_no_snapshot_answer(path)
        return NO_SNAPSHOT
    assert res.returncode == 0, res.stderr
    ds = open_snapshots(path)
    n = ds.sizes["time"]
    assert f"snapshots: {n}," in res.stdout
    assert n >= max(held, completed(progress, ref)), (n, held, progress[-500:])
    assert_same_snapshots(ds, ref)
    return run_kind(path, inode)


def run_trial(ref: RunReference, rng: np.random.Generator, counts: Counter,
              directory: Path) -> None:
    """A run killed at a random moment, then (half of the time) its restart too, then run to
    the end by a restart (a fresh run when no snapshot was completed): the final file is the
    uninterrupted run's, and no lock file is left."""
    moments = rng.uniform(0.0, ref.wall, 2)
    kills = (True, rng.random() < 0.5, False)
    path, restart, killed = directory / "cell.h5", False, 0
    for process, kill in enumerate(kills):
        log = directory / f"output-{process}.txt"
        held, inode = 0, None
        if restart:
            held, inode = open_snapshots(path).sizes["time"], path.stat().st_ino
        proc = start(cell_args(path, restart), log)
        if kill and not ends_within(proc, moments[process]):
            proc.send_signal(signal.SIGKILL)
        if proc.wait(timeout=BOUND) == -signal.SIGKILL:
            kind = check_killed_run(path, log.read_text(), held, inode, ref.ds)
            counts["kills"] += 1
            counts[kind] += 1
            killed += 1
            restart = kind != NO_SNAPSHOT
            continue
        assert proc.returncode == 0, log.read_text()
        counts["ended before the kill"] += kill
        break
    final = open_snapshots(path)
    assert final.sizes["time"] == ref.ds.sizes["time"]
    assert_same_snapshots(final, ref.ds)
    assert not lock_path(path).exists()
    if killed:
        counts[f"finished by {'--restart' if restart else 'a fresh run'}, as uninterrupted"] += 1


def kill_runs(kills: int, offset: int, ref: RunReference, tmp_path_factory) -> dict:
    """Run trials until ``kills`` kills landed; their counts."""
    return counted(functools.partial(run_trial, ref), kills, offset, tmp_path_factory, "killed-run")


@pytest.mark.slow  # a killed run's restart: tests/test_shear_cell.py in the default suite
def test_killed_runs_restart_to_the_uninterrupted_run(reference_run, tmp_path_factory):
    write_counts(tmp_path_factory, "runs", kill_runs(6, 0, reference_run, tmp_path_factory))


@pytest.mark.slow
def test_killed_runs_restart_to_the_uninterrupted_run_long(reference_run, tmp_path_factory):
    write_counts(tmp_path_factory, "runs (slow)",
                 kill_runs(20, 1, reference_run, tmp_path_factory))


# --- studies ------------------------------------------------------------------------------


def study_args(study: Path, out: Path) -> list:
    return ["study", study, "-o", out, "--workers", STUDY_WORKERS, "-q"]


@pytest.fixture(scope="module")
def reference_study(tmp_path_factory) -> StudyReference:
    """The uninterrupted study (its file serves the killed ones too)."""
    directory = tmp_path_factory.mktemp("study")
    study = write_study(directory / "s.toml", STUDY_VARY, set_=STUDY_SET, base=CELL)
    out = directory / "out"
    begin = time.perf_counter()
    res = cli(*study_args(study, out), timeout=BOUND)
    assert res.returncode == 0, res.stderr
    return StudyReference(study, (out / "results.csv").read_bytes(),
                          read_table(out / "results.h5"), time.perf_counter() - begin)


def pool_workers(proc: subprocess.Popen) -> list[int]:
    """The workers of the study ``proc``, once its pool runs; [] when the study ends first."""
    deadline = time.monotonic() + BOUND
    while proc.poll() is None and time.monotonic() < deadline:
        if workers := children(proc.pid):
            return workers
        time.sleep(0.01)
    return []


def kill_study(proc: subprocess.Popen, target: str) -> list[int]:
    """SIGKILL the study's process (``target`` "study"), its process group ("group") or one
    of its workers ("worker"); returns the workers it had then."""
    if target == "worker":
        workers = pool_workers(proc)
        if workers:
            os.kill(workers[0], signal.SIGKILL)
        return workers
    workers = children(proc.pid)
    if target == "group":
        os.killpg(proc.pid, signal.SIGKILL)
    else:
        proc.send_signal(signal.SIGKILL)
    return workers


def records(out: Path) -> dict[str, str]:
    """The point records of a study directory, by file name."""
    return {p.name: p.read_text() for p in (out / "points").glob("*.json")}


def assert_resumed(ref: StudyReference, out: Path, before: dict) -> None:
    """A rerun of a killed study runs only the points without a record and leaves the
    records as they were; its table is the uninterrupted study's (results.csv byte for
    byte), every point's file opens and no lock file is left."""
    res = cli(*study_args(ref.study, out), timeout=BOUND)
    assert res.returncode == 0, res.stdout + res.stderr
    ran = len(ref.table) - len(before)
    assert f"({ran} run now, {len(before)} done before, 0 failed, 0 lost)" in res.stdout, \
        res.stdout
    now = records(out)
    assert all(now[name] == text for name, text in before.items())
    assert (out / "results.csv").read_bytes() == ref.csv
    pd.testing.assert_frame_equal(read_table(out / "results.h5"), ref.table)
    for point in (out / "points").glob("*.h5"):
        assert open_snapshots(point).sizes["time"] >= 1, point
    assert not list(out.rglob("*.lock"))


def study_trial(ref: StudyReference, target: str, moment: float, counts: Counter,
                directory: Path) -> None:
    """A study killed ``moment`` seconds after its start (``target``: see
    :func:`kill_study`; a worker once the pool runs): no worker is left running, the file
    of every recorded point opens, and a rerun completes the study
    (:func:`assert_resumed`).  A study that lost a worker ends by itself, with exit code 1
    when it lost points."""
    out, log = directory / "out", directory / "output.txt"
    proc = start(study_args(ref.study, out), log, start_new_session=True)
    workers = [] if ends_within(proc, moment) else kill_study(proc, target)
    code = proc.wait(timeout=BOUND)
    assert not still_running(workers), f"workers left running after killing the {target}"
    landed = code == -signal.SIGKILL or (target == "worker" and bool(workers))
    if not landed:
        assert code == 0, log.read_text()
        counts["ended before the kill"] += 1
        return
    if target == "worker":
        assert code in (0, 1), log.read_text()
        counts["lost points (exit 1)"] += code == 1
    before = records(out) if (out / "points").is_dir() else {}
    for text in before.values():  # the file of a recorded point opens right after the kill
        if (file := json.loads(text)["file"]):
            assert open_snapshots(out / "points" / file).sizes["time"] >= 1, file
    counts["kills"] += 1
    counts[f"killed: {target}"] += 1
    counts["points recorded before the rerun"] += len(before)
    assert_resumed(ref, out, before)
    counts["resumed to the uninterrupted table"] += 1


def kill_studies(kills: int, offset: int, ref: StudyReference, tmp_path_factory) -> dict:
    """Study trials until ``kills`` kills landed, the targets in turn (the next one once a
    kill landed); their counts."""
    def trial(rng, counts, directory):
        target = STUDY_TARGETS[counts["kills"] % len(STUDY_TARGETS)]
        study_trial(ref, target, rng.uniform(0.0, ref.wall), counts, directory)

    return counted(trial, kills, offset, tmp_path_factory, "killed-study")


@pytest.mark.slow  # a killed study's rerun: tests/test_study.py in the default suite
def test_killed_studies_resume_without_losing_points(reference_study, tmp_path_factory):
    write_counts(tmp_path_factory, "studies",
                 kill_studies(2, 0, reference_study, tmp_path_factory))


@pytest.mark.slow
def test_killed_studies_resume_without_losing_points_long(reference_study, tmp_path_factory):
    write_counts(tmp_path_factory, "studies (slow)",
                 kill_studies(6, 1, reference_study, tmp_path_factory))
