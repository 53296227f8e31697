"""The command line of the calibration, ``granular-fv fit DATA.csv [DATA2.csv ...]``: the
options checked, the rows read, the fits and cross-validations run, the report and the files
written (the procedure: :mod:`granular_fv.workflows.fit`)."""

from __future__ import annotations

import json
from pathlib import Path

from granular_fv.errors import InputError
from granular_fv.io.case import show
from granular_fv.io.outputs import output_directory
from granular_fv.io.schema import MIN_RESTITUTION
from granular_fv.workflows.fit.data import check_distinct_rows, read_measurements
from granular_fv.workflows.fit.estimation import DEFAULT_SIGMA, fit_measurements
from granular_fv.workflows.fit.report import (
    parameters_toml,
    plot_parameters,
    plot_residuals,
    report_text,
)
from granular_fv.workflows.fit.validation import leave_one_out, leave_restitution_out

#: Leave-one-out refits the whole calibration once per row: by default only up to this
#: many rows (``--loo`` / ``--no-loo`` force it either way).
LOO_AUTO_ROWS = 20



def _parse_fixed(items) -> dict:
    fixed = {}
    for item in items or []:
        for part in item.split(","):
            if "=" not in part:
                raise InputError(f"--fix {show(part)}: expected NAME=VALUE")
            k, v = (t.strip() for t in part.split("=", 1))
            try:
                value = float(v)
            except ValueError:
                raise InputError(f"--fix {show(part)}: {show(v)} is not a number") from None
            if not abs(value) <= 1e6:
                raise InputError(f"--fix {show(part)}: must be a finite number in [-1e6, 1e6], "
                                 f"not {show(v)}")
            if k in fixed:
                raise InputError(f"--fix {k} is given twice ({k}={fixed[k]:g} and "
                                 f"{k}={value:g}); give each parameter once")
            fixed[k] = value
    return fixed


def _parse_free(items, fixed: dict) -> tuple:
    free = []
    for name in (n.strip() for item in items or [] for n in item.split(",")):
        if name in free:
            raise InputError(f"--free {name} is given twice; give each parameter once")
        if name in fixed:
            raise InputError(f"--free {name} contradicts --fix {name}={fixed[name]:g}: a "
                             f"parameter is either held or fitted")
        free.append(name)
    return tuple(free)


#: The options' ranges (low, high, bracket, bracket): e_n and nu_c as the case keys
#: material.restitution and material.nu_c, error scales as the data's error columns.
OPTION_RANGES = {"restitution": (MIN_RESTITUTION, 1.0, "[", "]"), "nu_c": (0.4, 1.0, "(", ")"),
                 "sigma_s": (1e-9, 1.0, "[", "]"), "sigma_theta": (1e-9, 90.0, "[", "]"),
                 "sigma_stress": (1e-9, 10.0, "[", "]"), "sigma_tstar": (1e-9, 10.0, "[", "]")}


def _check_options(args) -> None:
    """The numbers of the options in their ranges, --per, and an -o that is new, empty or an
    earlier fit's directory; InputError otherwise, before anything is fitted."""
    for name, (low, high, left, right) in OPTION_RANGES.items():
        value = getattr(args, name, None)
        if value is None:
            continue
        above = low < value if left == "(" else low <= value  # False for NaN
        below = value < high if right == ")" else value <= high
        if not (above and below):
            raise InputError(f"--{name.replace('_', '-')} {show(value)}: must be in "
                             f"{left}{low:g}, {high:g}{right}")
    per = getattr(args, "per", "r_g")
    if not [c for c in per.split(",") if c.strip()]:
        raise InputError(f"--per {show(per)}: expected column names, comma separated (e.g. "
                         f"r_g or r_g,nu)")
    out = output_directory(_output(args), create=False)
    if out.is_dir() and any(out.iterdir()) and not _is_fit_output(out):
        raise InputError(f"-o {out}: an existing directory that is not the output of "
                         f"granular-fv fit (no parameters.json of a fit); give a new or empty "
                         f"directory")


def _output(args) -> Path:
    return Path(args.output) if getattr(args, "output", None) else \
        Path(Path(_paths(args)[0]).stem + "_fit")


def _paths(args) -> list:
    """The data files of ``args.data`` (one path or several)."""
    return [args.data] if isinstance(args.data, (str, Path)) else list(args.data)


def read_tables(paths, nu_c: float):
    """The rows of every file, in order, each file checked (:func:`read_measurements`,
    :func:`check_distinct_rows`); files must have the same columns."""
    import pandas as pd

    tables = []
    for path in paths:
        table = read_measurements(path, nu_c=nu_c)
        check_distinct_rows(table, str(path))
        if tables and set(table.columns) != set(tables[0].columns):
            raise InputError(f"{path}: columns {', '.join(table.columns)} differ from those of "
                             f"{paths[0]} ({', '.join(tables[0].columns)}); give the files the "
                             f"same columns")
        tables.append(table)
    data = pd.concat(tables, ignore_index=True)
    check_distinct_rows(data, " + ".join(str(p) for p in paths))
    return data


def _is_fit_output(directory: Path) -> bool:
    """Whether ``directory`` holds the parameters.json written by an earlier fit."""
    try:
        written = json.loads((directory / "parameters.json").read_text())
    except (OSError, ValueError):
        return False
    return isinstance(written, dict) and {"form", "parameters"} <= set(written)


def main(args) -> int:
    """``granular-fv fit DATA.csv [--form constant|letter] [--per COLS] [--fix K=V]
    [--dissipation shape] ...``."""
    _check_options(args)
    nu_c = getattr(args, "nu_c", 0.67)
    data = read_tables(_paths(args), nu_c)
    per = tuple(c.strip() for c in getattr(args, "per", "r_g").split(",") if c.strip())
    sigma = {"S": getattr(args, "sigma_s", DEFAULT_SIGMA["S"]),
             "theta": getattr(args, "sigma_theta", DEFAULT_SIGMA["theta"]),
             "stress": getattr(args, "sigma_stress", DEFAULT_SIGMA["stress"]),
             "Tstar": getattr(args, "sigma_tstar", DEFAULT_SIGMA["Tstar"])}
    fixed = _parse_fixed(getattr(args, "fix", []))
    options = dict(form=getattr(args, "form", "constant"), per=per, fixed=fixed,
                   restitution=getattr(args, "restitution", 0.95), nu_c=nu_c, sigma=sigma,
                   absolute_sigma=getattr(args, "absolute_sigma", False),
                   dissipation=getattr(args, "dissipation", "none"),
                   free=_parse_free(getattr(args, "free", None), fixed),
                   shear_relaxation=getattr(args, "shear_relaxation", "quadrature"))
    loo, loro = getattr(args, "loo", None), getattr(args, "loro", None)
    if loo and len(data) < 2:
        raise InputError(f"--loo needs at least 2 rows (each is predicted by a fit to the "
                         f"others); {', '.join(map(str, _paths(args)))}: {len(data)} row")
    restitutions = set(data["e_n"]) if "e_n" in data else set()
    if loro and len(restitutions) < 2:
        raise InputError(f"--loro needs rows at two or more restitutions (column e_n); the "
                         f"data have {len(restitutions) or 'no'} "
                         + ("e_n column" if not restitutions else
                            f"restitution e_n = {min(restitutions):g}"))
    result = fit_measurements(data, **options)
    if loo or (loo is None and 2 <= len(data) <= LOO_AUTO_ROWS):
        result.leave_one_out = leave_one_out(data, **options)
    if loro or (loro is None and len(restitutions) >= 2):
        result.leave_restitution_out = leave_restitution_out(data, **options)
    out = output_directory(_output(args))
    (out / "parameters.json").write_text(json.dumps(result.to_dict(), indent=1))
    (out / "parameters.toml").write_text(parameters_toml(
        result, " + ".join(str(p) for p in _paths(args))))
    result.rows.to_csv(out / "rows.csv", index=False)
    written = [out / "parameters.json", out / "parameters.toml", out / "rows.csv"]
    for name, table in (("leave_one_out", result.leave_one_out),
                        ("leave_restitution_out", result.leave_restitution_out)):
        if table is not None:
            table.to_csv(out / f"{name}.csv", index=False)
            written.append(out / f"{name}.csv")
        else:  # no stale cross-validation of an earlier fit next to this one
            (out / f"{name}.csv").unlink(missing_ok=True)
    if not getattr(args, "no_plots", False):
        written.append(plot_residuals(result, out / "residuals.png"))
        p = plot_parameters(result, out / "parameters.png")
        if p:
            written.append(p)
    print(report_text(result))
    print("wrote " + ", ".join(str(p) for p in written))
    return 0
