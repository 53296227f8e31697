"""Parameter studies: a base case, keys to vary, one results table.

A study file (TOML, format in docs/studies.md) names a base case and the case
keys to vary.  Every point is the base case with ``{"section.key": value}``
overrides applied through :meth:`granular_fv.io.case.Case.replace`, so a point is
validated exactly like a case file with ``--set``.  The runner knows nothing
about case kinds: it hands each point to :func:`granular_fv.workflows.run.run` and
collects the scalars of :attr:`granular_fv.workflows.run.RunResult.final`.

Study directory layout::

    DIR/points/NNNNN_<key>=<value>_....h5    one snapshot file per point
    DIR/points/NNNNN_<key>=<value>_....json  the point's record, written last
    DIR/results.csv, DIR/results.h5          the table (one row per point)

A point is done when its record exists, the record's case fingerprint matches
the point's validated case and (for a successful point) its snapshot file is
present.  A re-run runs only the points that are not done, so a study killed at
any moment (even by SIGKILL) completes the missing points and gives the same
table.  Failed points are recorded with their status and error message and are
not retried unless asked (``retry_failed``).
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
import difflib
import hashlib
import itertools
import json
import logging
import math
import os
import re
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import h5py
import numpy as np
import pandas as pd

from granular_fv.errors import DivergenceError, InputError
from granular_fv.io.case import SECTIONS, Case, CaseError, case_from_json, load_case, read_toml

log = logging.getLogger(__name__)

TABLE_FORMAT = "granular_fv.study_table"
TABLE_FORMAT_VERSION = 1
#: Outputs that come from the run itself rather than from RunResult.final.
RUN_OUTPUTS = ("status", "steady", "time", "steps")
#: Statuses of a run that reached a steady state.
STEADY_STATUSES = ("steady", "steady_solve")
#: Statuses of a point that did not produce a result.
FAILED_STATUSES = ("invalid", "diverged", "failed")
DEFAULT_OUTPUTS = ("status", "steady", "Tstar", "S", "theta", "tau_over_p", "viscosity_star")
_STUDY_KEYS = ("base", "title", "outputs", "zip", "workers", "invalid", "progress",
               "retry_failed")


# --- the study file ---------------------------------------------------------


@dataclass(frozen=True)
class Point:
    """One point of a study: its index, the varied values and its validated case."""

    index: int  # position in the study, 0-based
    values: dict  # {"section.key": value} of the varied keys
    case: Case | None  # validated case, None when invalid
    error: str = ""  # validation message when the case is invalid

    @property
    def name(self) -> str:
        """Deterministic file stem: index and values."""
        parts = [f"{k.split('.')[-1]}={_format_value(v)}" for k, v in self.values.items()]
        stem = f"{self.index:05d}_" + "_".join(parts)
        stem = re.sub(r"[^A-Za-z0-9_.=+-]", "-", stem)
        if len(stem) > 120:
            digest = hashlib.sha1(stem.encode()).hexdigest()[:10]
            stem = stem[:100] + "_" + digest
        return stem

    @property
    def fingerprint(self) -> str:
        """Hash of the full validated case (what the point computes)."""
        text = self.case.to_json() if self.case is not None else self.error
        return hashlib.sha256(text.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class Study:
    """A validated study: base case, axes and options."""

    source: str  # the study file (for messages)
    base: Case  # the base case with the [set] overrides applied
    axes: tuple  # ((key, values), ...) in file order
    zip_groups: tuple  # (("key", "key"), ...) keys that advance together
    outputs: tuple  # table columns taken from each run
    points: tuple = field(repr=False)  # every Point, in order
    title: str = ""  # free text
    workers: int | None = None  # default local processes
    invalid: str = "error"  # "error": refuse the study; "record": record invalid points
    progress: float = 2.0  # wall seconds between progress lines (0: off)
    retry_failed: bool = False  # re-run failed points on a re-run

    @property
    def varied(self) -> list[str]:
        return [k for k, _ in self.axes]

    def __repr__(self) -> str:
        return f"Study({self.source}: {len(self.points)} points over {', '.join(self.varied)})"


def _format_value(v) -> str:
    if isinstance(v, float):
        return f"{v:.6g}"
    return str(v)


def _clean_number(v):
    """Round generated floats to 12 significant digits (0.30000000000000004 -> 0.3)."""
    if isinstance(v, (float, np.floating)):
        return float(f"{float(v):.12g}")
    if isinstance(v, np.integer):
        return int(v)
    return v


def _check_key_name(source: str, name: str, where: str) -> None:
    """``section.key`` must name a case key (any case kind)."""
    if not isinstance(name, str) or name.count(".") != 1:
        raise CaseError(f"{source}: {where}{name!r}: expected a case key section.key")
    section, k = name.split(".")
    if section not in SECTIONS:
        close = difflib.get_close_matches(section, SECTIONS, n=1)
        hint = f" (did you mean [{close[0]}]?)" if close else ""
        raise CaseError(f"{source}: {where}{name}: unknown section [{section}]{hint}; "
                        f"allowed: {', '.join(SECTIONS)}")
    fields = [f.name for f in dataclasses.fields(SECTIONS[section])]
    if k not in fields:
        close = difflib.get_close_matches(k, fields, n=1)
        hint = f" (did you mean {section}.{close[0]}?)" if close else ""
        raise CaseError(f"{source}: {where}{name}: unknown key{hint}; allowed in "
                        f"[{section}]: {', '.join(fields)}")


def axis_values(source: str, name: str, spec) -> list:
    """Values of one varied key: a list, or a range table {start, stop, num, spacing}.

    Ranges include both ends; ``spacing`` is "linear" (default) or "log".
    Integer ends with integral values give integers (e.g. grid.ny).
    """
    where = f"{source}: vary.{name}"
    if isinstance(spec, list):
        if not spec:
            raise CaseError(f"{where} = []: needs at least one value")
        return [_clean_number(v) for v in spec]
    if not isinstance(spec, dict):
        return [_clean_number(spec)]
    unknown = set(spec) - {"start", "stop", "num", "spacing"}
    if unknown:
        raise CaseError(f"{where}: unknown range key {sorted(unknown)[0]!r}; a range has "
                        f"start, stop, num and spacing (\"linear\" or \"log\")")
    missing = [k for k in ("start", "stop", "num") if k not in spec]
    if missing:
        raise CaseError(f"{where}: range needs {missing[0]} (start, stop, num)")
    start, stop, num = spec["start"], spec["stop"], spec["num"]
    spacing = spec.get("spacing", "linear")
    for k, v in (("start", start), ("stop", stop)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise CaseError(f"{where}.{k} = {v!r}: must be a finite number")
    if isinstance(num, bool) or not isinstance(num, int) or num < 1:
        raise CaseError(f"{where}.num = {num!r}: must be a whole number in [1, inf)")
    if spacing == "linear":
        values = np.linspace(start, stop, num)
    elif spacing == "log":
        if start <= 0 or stop <= 0:
            raise CaseError(f"{where}: spacing = \"log\" needs start and stop in (0, inf), "
                            f"got {start!r}, {stop!r}")
        values = np.geomspace(start, stop, num)
    else:
        raise CaseError(f"{where}.spacing = {spacing!r}: must be one of 'linear', 'log'")
    if isinstance(start, int) and isinstance(stop, int) and np.allclose(values,
                                                                        np.round(values)):
        return [int(round(v)) for v in values]
    return [_clean_number(v) for v in values]


def expand_points(source: str, axes, zip_groups) -> list[dict]:
    """All points: product over axes, except zipped keys which advance together.

    A zip group takes the place of its first key in the product order.
    """
    names = [k for k, _ in axes]
    values = dict(axes)
    grouped = {}
    for group in zip_groups:
        lengths = {k: len(values[k]) for k in group}
        if len(set(lengths.values())) != 1:
            detail = ", ".join(f"{k} has {n}" for k, n in lengths.items())
            raise CaseError(f"{source}: study.zip {list(group)}: zipped keys need the same "
                            f"number of values ({detail})")
        for k in group:
            grouped[k] = group
    factors, seen = [], set()
    for k in names:
        group = grouped.get(k, (k,))
        if group in seen:
            continue
        seen.add(group)
        combos = zip(*(values[g] for g in group), strict=True)
        factors.append([dict(zip(group, combo, strict=True)) for combo in combos])
    points = []
    for combo in itertools.product(*factors):
        merged = {}
        for part in combo:
            merged.update(part)
        points.append({k: merged[k] for k in names})
    return points


def parse_study(raw: dict, source: str) -> dict:
    """Check the structure of study data (no case loaded): axes, zips, options."""
    if not isinstance(raw, dict):
        raise CaseError(f"{source}: a study must be a table")
    unknown = set(raw) - {"study", "set", "vary"}
    if unknown:
        raise CaseError(f"{source}: unknown section [{sorted(unknown)[0]}]; a study has "
                        f"[study], [set] and [vary]")
    head = raw.get("study", {})
    bad = set(head) - set(_STUDY_KEYS)
    if bad:
        name = sorted(bad)[0]
        close = difflib.get_close_matches(name, _STUDY_KEYS, n=1)
        hint = f" (did you mean study.{close[0]}?)" if close else ""
        raise CaseError(f"{source}: unknown key study.{name}{hint}; allowed in [study]: "
                        f"{', '.join(_STUDY_KEYS)}")
    if "base" not in head or not isinstance(head["base"], str):
        raise CaseError(f"{source}: key study.base is required: the base case file, relative "
                        f"to the study file")
    overrides = raw.get("set", {})
    for name in overrides:
        _check_key_name(source, name, "key set.")
    vary = raw.get("vary", {})
    if not vary:
        raise CaseError(f"{source}: [vary] is empty; name at least one case key to vary")
    axes = []
    for name, spec in vary.items():
        _check_key_name(source, name, "key vary.")
        if name in overrides:
            raise CaseError(f"{source}: key {name} is both in [set] and in [vary]")
        axes.append((name, axis_values(source, name, spec)))
    zip_groups = head.get("zip", [])
    if zip_groups and isinstance(zip_groups[0], str):
        zip_groups = [zip_groups]
    groups, used = [], set()
    for group in zip_groups:
        if not isinstance(group, list) or len(group) < 2:
            raise CaseError(f"{source}: study.zip = {zip_groups!r}: expected lists of two or "
                            f"more varied keys")
        for k in group:
            if k not in vary:
                raise CaseError(f"{source}: study.zip names {k!r}, which is not in [vary]")
            if k in used:
                raise CaseError(f"{source}: study.zip names {k!r} twice")
            used.add(k)
        groups.append(tuple(group))
    outputs = head.get("outputs", list(DEFAULT_OUTPUTS))
    if not isinstance(outputs, list) or not all(isinstance(o, str) for o in outputs):
        raise CaseError(f"{source}: key study.outputs = {outputs!r}: expected a list of names")
    invalid = head.get("invalid", "error")
    if invalid not in ("error", "record"):
        raise CaseError(f"{source}: key study.invalid = {invalid!r}: must be one of 'error', "
                        f"'record'")
    workers = head.get("workers")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int)
                                or workers < 1):
        raise CaseError(f"{source}: key study.workers = {workers!r}: must be a whole number "
                        f"in [1, inf)")
    progress = head.get("progress", 2.0)
    if isinstance(progress, bool) or not isinstance(progress, (int, float)) or progress < 0:
        raise CaseError(f"{source}: key study.progress = {progress!r}: must be in [0, inf)")
    return dict(base=head["base"], title=str(head.get("title", "")), overrides=overrides,
                axes=tuple(axes), zip_groups=tuple(groups), outputs=tuple(outputs),
                invalid=invalid, workers=workers, progress=float(progress),
                retry_failed=bool(head.get("retry_failed", False)),
                points=expand_points(source, axes, groups))


def load_study(study, base_dir=None) -> Study:
    """A validated :class:`Study` from a file path, raw TOML data or a Study.

    Every point's case is built with ``Case.replace`` and validated here,
    before anything runs.  An invalid point raises :class:`CaseError` naming
    the study file, the point, the key, its value and the allowed range,
    unless the study says ``invalid = "record"``.
    """
    if isinstance(study, Study):
        return study
    if isinstance(study, dict):
        raw, source = study, "<study>"
        base_dir = Path(base_dir) if base_dir is not None else Path.cwd()
    else:
        path = Path(study)
        raw = read_toml(path, "study")
        source = str(path)
        base_dir = Path(base_dir) if base_dir is not None else path.parent
    spec = parse_study(raw, source)
    base_path = base_dir / spec["base"]
    try:
        base = load_case(base_path, spec["overrides"])
    except CaseError as err:
        raise CaseError(f"{source}: base case {spec['base']} with [set]: {err}") from None
    points = []
    for index, values in enumerate(spec["points"]):
        try:
            case = base.replace(values)
        except CaseError as err:
            shown = ", ".join(f"{k} = {v!r}" for k, v in values.items())
            message = f"{source}: point {index} ({shown}): {err}"
            if spec["invalid"] == "error":
                raise CaseError(message) from None
            points.append(Point(index, values, None, message))
            continue
        case = dataclasses.replace(case, source=f"{source} point {index}")
        points.append(Point(index, values, case))
    known = _known_outputs()
    for name in spec["outputs"]:
        if name not in known:
            close = difflib.get_close_matches(name, known, n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            log.warning("%s: output %r is not a standard output%s; it is NaN where a run "
                        "does not report it", source, name, hint)
    return Study(source=source, base=base, axes=spec["axes"], zip_groups=spec["zip_groups"],
                 outputs=spec["outputs"], points=tuple(points), title=spec["title"],
                 workers=spec["workers"], invalid=spec["invalid"], progress=spec["progress"],
                 retry_failed=spec["retry_failed"])


def _known_outputs() -> list[str]:
    from granular_fv.io.snapshots import DERIVED_FIELDS, STATE_FIELDS, WALL_FIELDS, WALLS

    return (list(RUN_OUTPUTS) + [f.name for f in STATE_FIELDS + DERIVED_FIELDS]
            + [f"wall_{f.name}_{side}" for f in WALL_FIELDS for side in WALLS])


# --- one point --------------------------------------------------------------


def run_point(task: dict) -> dict:
    """Run one point (in a worker process); never raises, returns its record.

    ``task`` holds plain data only (index, values, case JSON, file path), so
    it travels to process-pool and Dask workers alike.
    """
    from granular_fv.workflows.run import run

    record = dict(point=task["index"], values=task["values"], fingerprint=task["fingerprint"],
                  file=task["file"], status="", error="", time=math.nan, steps=-1, final={})
    start = time.perf_counter()
    try:
        case = case_from_json(task["case"], source=task["source"])
        result = run(case, task["path"], overwrite=True, quiet=True)
        record.update(status=result.status, time=float(result.time), steps=int(result.steps),
                      final={k: float(v) for k, v in result.final.items()})
    except (CaseError, InputError) as err:
        record.update(status="invalid", error=str(err))
    except DivergenceError as err:
        record.update(status="diverged", error=str(err))
    except Exception as err:  # noqa: BLE001 - a failed point must not stop the study
        record.update(status="failed", error=f"{type(err).__name__}: {err}")
        log.debug("point %s failed:\n%s", task["index"], traceback.format_exc())
    record["wall_time"] = time.perf_counter() - start
    record["host"] = os.uname().nodename
    return record


def _record_path(directory: Path, point: Point) -> Path:
    return directory / "points" / f"{point.name}.json"


def _write_record(path: Path, record: dict) -> None:
    """Write atomically: a record is either complete or absent."""
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(record, indent=1, default=_json_default))
    os.replace(tmp, path)


def _json_default(v):
    if isinstance(v, (np.floating, np.integer)):
        return v.item()
    raise TypeError(f"not JSON serialisable: {v!r}")


def _done_record(directory: Path, point: Point, retry_failed: bool) -> dict | None:
    """The point's record if the point is done, else None."""
    path = _record_path(directory, point)
    try:
        record = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError):
        return None
    if record.get("fingerprint") != point.fingerprint:
        return None
    if record.get("status") in FAILED_STATUSES:
        return None if retry_failed else record
    if not (directory / "points" / record.get("file", "")).is_file():
        return None
    return record


# --- progress ---------------------------------------------------------------


class StudyProgress:
    """Progress line: points done/total, failures, skipped, rate, ETA."""

    def __init__(self, total: int, skipped: int, interval: float, stream=None):
        self.total, self.skipped, self.interval = total, skipped, interval
        self.stream = sys.stderr if stream is None else stream
        self.done = self.failed = 0
        self.start = time.perf_counter()
        self.last = -math.inf

    def update(self, record: dict | None = None, force: bool = False) -> None:
        if record is not None:
            self.done += 1
            self.failed += record["status"] in FAILED_STATUSES
        if self.interval <= 0 and not force:
            return
        now = time.perf_counter()
        if not force and now - self.last < self.interval:
            return
        self.last = now
        wall = now - self.start
        todo = self.total - self.skipped
        eta = wall / self.done * (todo - self.done) if self.done else math.inf
        print(f"study: {self.skipped + self.done}/{self.total} points done "
              f"({self.skipped} from before), {self.failed} failed, wall = {wall:7.2f} s, "
              f"ETA = {eta:7.1f} s", file=self.stream, flush=True)


# --- execution --------------------------------------------------------------


@dataclass
class StudyRun:
    """What :func:`execute` did."""

    table: pd.DataFrame  # one row per point
    ran: list = field(default_factory=list)  # indices run now
    skipped: list = field(default_factory=list)  # indices done before
    lost: list = field(default_factory=list)  # indices whose worker was lost (not recorded)
    wall_time: float = 0.0  # seconds


def _tasks(study: Study, directory: Path, todo: list[Point]) -> list[dict]:
    return [dict(index=p.index, values=p.values, fingerprint=p.fingerprint,
                 case=p.case.to_json(), source=p.case.source, file=f"{p.name}.h5",
                 path=str((directory / "points" / f"{p.name}.h5").resolve())) for p in todo]


def _invalid_record(point: Point) -> dict:
    return dict(point=point.index, values=point.values, fingerprint=point.fingerprint,
                file="", status="invalid", error=point.error, time=math.nan, steps=-1,
                final={}, wall_time=0.0, host="")


def _run_local(tasks, workers: int, on_done) -> list[int]:
    """Run tasks on a local process pool (in this process for one worker)."""
    if workers == 1:
        for task in tasks:
            on_done(run_point(task))
        return []
    lost = []
    with cf.ProcessPoolExecutor(max_workers=workers) as pool:
        futures = {pool.submit(run_point, task): task["index"] for task in tasks}
        for future in cf.as_completed(futures):
            try:
                on_done(future.result())
            except cf.process.BrokenProcessPool as err:
                log.error("point %d: worker process lost (%s); not recorded, a re-run "
                          "retries it", futures[future], err)
                lost.append(futures[future])
    return lost


def _run_dask(tasks, address: str, on_done) -> list[int]:
    """Run tasks on the dask.distributed cluster at ``address``."""
    from distributed import Client, as_completed

    lost = []
    with Client(address, set_as_default=False) as client:
        futures = client.map(run_point, tasks, pure=False,
                             key=[f"granular_fv-point-{t['index']}-{t['fingerprint']}-"
                                  f"{os.getpid()}-{time.time_ns()}" for t in tasks])
        index = {f.key: t["index"] for f, t in zip(futures, tasks, strict=True)}
        for future in as_completed(futures, loop=client.loop):
            try:
                on_done(future.result())
            except Exception as err:  # noqa: BLE001 - worker death, cancelled, ...
                log.error("point %d: lost on the cluster (%s); not recorded, a re-run "
                          "retries it", index[future.key], err)
                lost.append(index[future.key])
            future.release()
    return lost


def execute(study, output_dir, workers: int | None = None, scheduler: str | None = None,
            progress: float | None = None, retry_failed: bool | None = None) -> StudyRun:
    """Run the points of ``study`` that are not done and write the table.

    ``workers``: local processes (default: the study's ``workers``, else the
    number of cores; 1 runs in this process).  ``scheduler``: a Dask
    scheduler address; the points then run on that cluster, whose workers
    must see ``output_dir`` at the same path.
    """
    study = load_study(study)
    directory = Path(output_dir)
    (directory / "points").mkdir(parents=True, exist_ok=True)
    retry = study.retry_failed if retry_failed is None else retry_failed
    records, todo = {}, []
    for point in study.points:
        if point.case is None:
            records[point.index] = _invalid_record(point)
            _write_record(_record_path(directory, point), records[point.index])
            continue
        record = _done_record(directory, point, retry)
        if record is None:
            todo.append(point)
        else:
            records[point.index] = record
    skipped = sorted(records)
    bar = StudyProgress(len(study.points), len(skipped),
                        study.progress if progress is None else progress)
    bar.update(force=bar.interval > 0)
    by_index = {p.index: p for p in study.points}

    def on_done(record: dict) -> None:
        records[record["point"]] = record
        _write_record(_record_path(directory, by_index[record["point"]]), record)
        if record["status"] in FAILED_STATUSES:
            log.warning("point %d failed (%s): %s", record["point"], record["status"],
                        record["error"])
        bar.update(record)

    start = time.perf_counter()
    tasks = _tasks(study, directory, todo)
    if not tasks:
        lost = []
    elif scheduler:
        lost = _run_dask(tasks, scheduler, on_done)
    else:
        n = workers or study.workers or os.cpu_count() or 1
        lost = _run_local(tasks, max(1, min(n, len(tasks))), on_done)
    bar.update(force=bar.interval > 0)
    table = build_table(study, records)
    write_table(table, directory, study)
    return StudyRun(table, ran=sorted(p.index for p in todo if p.index not in lost),
                    skipped=skipped, lost=sorted(lost), wall_time=time.perf_counter() - start)


def run_study(study, output_dir, workers: int | None = None,
              scheduler: str | None = None, **options) -> pd.DataFrame:
    """Run a study (path, raw data or :class:`Study`) and return its table.

    The table has one row per point: ``point``, the varied keys (columns
    named ``section.key``), the chosen outputs, ``status``, ``error`` and
    ``file`` (the point's snapshot file in ``output_dir/points``).  It is
    also written to ``output_dir/results.csv`` and ``results.h5``.
    """
    return execute(study, output_dir, workers=workers, scheduler=scheduler, **options).table


# --- the table --------------------------------------------------------------


def build_table(study: Study, records: dict) -> pd.DataFrame:
    """One row per point, in point order; points without a record are "not_run"."""
    rows = []
    for point in study.points:
        record = records.get(point.index)
        row = {"point": point.index, **point.values}
        status = record["status"] if record else "not_run"
        final = record["final"] if record else {}
        for name in study.outputs:
            if name == "status":
                row[name] = status
            elif name == "steady":
                row[name] = status in STEADY_STATUSES
            elif name in ("time", "steps") and record:
                row[name] = record[name]
            else:
                row[name] = final.get(name, math.nan)
        row["status"] = status
        row["error"] = record["error"] if record else ""
        row["file"] = record["file"] if record and status not in FAILED_STATUSES else ""
        rows.append(row)
    table = pd.DataFrame(rows)
    if "steady" in table:
        table["steady"] = table["steady"].astype(bool)
    return table


def write_table(table: pd.DataFrame, directory: Path, study: Study) -> None:
    """results.csv and results.h5 (one dataset per column, h5py)."""
    directory = Path(directory)
    tmp = directory / "results.csv.tmp"
    table.to_csv(tmp, index=False)
    os.replace(tmp, directory / "results.csv")
    tmp = directory / "results.h5.tmp"
    with h5py.File(tmp, "w") as f:
        f.attrs["format"] = TABLE_FORMAT
        f.attrs["format_version"] = TABLE_FORMAT_VERSION
        f.attrs["study"] = study.source
        f.attrs["title"] = study.title
        f.attrs["columns"] = json.dumps(list(table.columns))
        f.attrs["varied"] = json.dumps(study.varied)
        f.attrs["base_case"] = study.base.to_json()
        group = f.create_group("table")
        for name in table.columns:
            column = table[name]
            if column.dtype == object:
                data = np.array([str(v) for v in column], dtype=h5py.string_dtype())
            else:
                data = column.to_numpy()
            group.create_dataset(name, data=data)
    os.replace(tmp, directory / "results.h5")


def read_table(path) -> pd.DataFrame:
    """The table from a study's results.h5 (same columns and order as results.csv)."""
    with h5py.File(path, "r") as f:
        if f.attrs.get("format") != TABLE_FORMAT:
            raise InputError(f"{path}: not a granular_fv study table")
        columns = json.loads(f.attrs["columns"])
        data = {}
        for name in columns:
            values = f["table"][name][()]
            if values.dtype.kind in "OS":
                values = [v.decode() if isinstance(v, bytes) else v for v in values]
            data[name] = values
    return pd.DataFrame(data, columns=columns)


# --- command line -----------------------------------------------------------


def main(args) -> int:
    """``granular-fv study STUDY.toml [-o DIR] [--workers N] [--scheduler ADDR]``.

    Exit codes: 0 every point recorded (failed points are in the table), 1 some
    points were lost by their worker (re-run to complete), 2 invalid study.
    """
    path = Path(args.study)
    study = load_study(path)
    if getattr(args, "workers", None) is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be a whole number in [1, inf)")
    output = Path(args.output) if args.output else Path(path.stem)
    result = execute(study, output, workers=args.workers, scheduler=args.scheduler,
                     retry_failed=True if getattr(args, "retry_failed", False) else None,
                     progress=0.0 if getattr(args, "quiet", False) else None)
    table = result.table
    failed = table[table["status"].isin(FAILED_STATUSES)]
    print(f"{output}: {len(table)} points ({len(result.ran)} run now, {len(result.skipped)} "
          f"done before, {len(failed)} failed, {len(result.lost)} lost) in "
          f"{result.wall_time:.2f} s; table {output / 'results.csv'} and "
          f"{output / 'results.h5'}")
    for _, row in failed.head(10).iterrows():
        print(f"  point {row['point']} {row['status']}: {row['error']}")
    if len(failed) > 10:
        print(f"  ... {len(failed) - 10} more failed points in the table")
    return 1 if result.lost else 0
