"""Command line: ``granular-fv run | info | plot | study | fit | keys``.

Exit codes: 0 success, 1 a study lost points (a worker died before recording them; rerun
the study to complete them), 2 invalid input, 3 the solution diverged.
"""

from __future__ import annotations

import argparse
import logging
import math
import os
import re
import sys

from granular_fv.errors import DivergenceError, InputError
from granular_fv.io.case import (
    CaseError,
    describe_keys,
    fragment_error,
    load_case_with,
    overrides_from_file,
    parse_override,
    show,
)
from granular_fv.io.outputs import not_an_input
from granular_fv.numerics.memory import keep_freed_memory

EXIT_INPUT, EXIT_DIVERGED = 2, 3


def _overrides(args) -> dict:
    """The case keys of --set-file (in order) and --set (last)."""
    overrides = {}
    for path in args.set_file:
        overrides.update(overrides_from_file(path))
    overrides.update(dict(parse_override(s) for s in args.set))
    return overrides


def _cmd_run(args) -> int:
    from granular_fv.io.report import scalar_text
    from granular_fv.workflows.run import default_output, run

    case = load_case_with(args.case, args.set_file, dict(parse_override(s) for s in args.set))
    output = args.restart if args.restart else args.output
    if args.restart and args.output and args.output != args.restart:
        raise InputError("-o and --restart name different files; a restart appends to its file")
    not_an_input(default_output(case) if output is None else output,
                 [args.case, *args.set_file], "--restart" if args.restart else "-o")
    if args.restart and args.overwrite:
        raise InputError(f"--restart {args.restart} and --overwrite: a restart continues its "
                         f"file, --overwrite replaces it; give one of them")
    try:
        result = run(case, output, overwrite=args.overwrite, restart=bool(args.restart),
                     quiet=args.quiet)
    except CaseError as err:  # a restart's frozen key: name the fragment that set it
        raise fragment_error(err, args.case, args.set_file) from None
    cut = f" ({result.rejected} cut and retried)" if result.rejected else ""
    print(f"{result.path}: {result.status} at t = {result.time:.6g} s after {result.steps} "
          f"steps{cut}" + (f": {result.message}" if result.message else ""))
    keys = ("Tstar", "S", "theta", "tau_over_p", "viscosity_star")
    print("  " + "  ".join(f"{k} = {scalar_text(k, result.final[k])}" for k in keys
                           if k in result.final))
    return 0


def _cmd_info(args) -> int:
    from granular_fv.io.report import info_text

    print(info_text(args.file))
    return 0


#: A time of ``--times``: a decimal number (no digit separators, no hexadecimal, no words).
_TIME = re.compile(r"\s*[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?\s*")


def parse_times(text: str) -> tuple[float, ...]:
    """The times of ``--times T1,T2,...`` [s]: finite, non-negative decimal numbers;
    InputError otherwise."""
    times = []
    for item in text.split(","):
        t = float(item) if _TIME.fullmatch(item) else float("nan")
        if not (math.isfinite(t) and t >= 0):
            raise InputError(f"--times {show(text)}: {show(item.strip())} is not a time; give "
                             f"comma-separated times in s (finite, >= 0), e.g. 0,0.5,1")
        times.append(t)
    return tuple(times)


def _cmd_plot(args) -> int:
    from granular_fv.io.plotting import plot_file

    times = None if args.times is None else parse_times(args.times)
    out = plot_file(args.file, args.output, times, overwrite=args.overwrite)
    print(out)
    return 0


def _cmd_keys(_args) -> int:
    print(describe_keys())
    return 0


_SCHEDULER = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(?:\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+)"
                        r":(\d{1,5})|inproc://\S+")


def check_scheduler_address(address: str) -> None:
    """A Dask scheduler address PROTOCOL://HOST:PORT (or HOST:PORT), checked before any
    connection is tried; InputError otherwise."""
    match = _SCHEDULER.fullmatch(address)
    if not match or (match.group(1) is not None and not 0 < int(match.group(1)) < 65536):
        raise InputError(f"--scheduler {show(address)}: expected a Dask scheduler address "
                         f"PROTOCOL://HOST:PORT (protocol tcp, tls, ucx, ws or wss; port 1 to "
                         f"65535), e.g. tcp://10.0.0.5:8786")



def _cmd_study(args) -> int:
    from granular_fv.workflows.study import command_line
    from granular_fv.workflows.study import main as study_main

    if args.scheduler is not None:
        check_scheduler_address(args.scheduler)
    if args.workers is not None and args.workers < 1:
        raise InputError(f"--workers {args.workers}: must be a whole number in [1, inf)")
    if args.max_points is not None and args.max_points < 1:
        raise InputError(f"--max-points {args.max_points}: must be a whole number in [1, inf)")
    with command_line(_overrides(args), args.max_points, args.set_file):
        return study_main(args)


def _cmd_fit(args) -> int:
    from granular_fv.workflows.fit import main as fit_main

    return fit_main(args)


class _Parser(argparse.ArgumentParser):
    """Usage errors in one line (exit code 2), like every other input error."""

    def error(self, message):
        self.exit(EXIT_INPUT, f"{self.prog}: error: {_one_line(message)} (see {self.prog} "
                              f"--help)\n")


def _case_options(parser, which: str) -> None:
    """--set and --set-file: case keys over those of ``which``."""
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                        help=f"override a key of {which} (repeatable; applied after "
                             f"--set-file)")
    parser.add_argument("--set-file", action="append", default=[], metavar="FILE.toml",
                        help=f"override keys of {which} with those of a TOML fragment, e.g. "
                             f"the parameters.toml of granular-fv fit (repeatable, in order)")


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="granular-fv", description=__doc__.splitlines()[0])
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a case to an HDF5 snapshot file")
    r.add_argument("case", help="case file (TOML)")
    r.add_argument("-o", "--output", help="snapshot file (default: CASE stem + .h5)")
    _case_options(r, "the case")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.add_argument("--restart", metavar="OUT.h5", help="continue the run stored in OUT.h5")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    r.set_defaults(func=_cmd_run)

    i = sub.add_parser("info", help="case, grid, times and final diagnostics of a file")
    i.add_argument("file")
    i.set_defaults(func=_cmd_info)

    pl = sub.add_parser("plot", help="plot a snapshot file to PNG")
    pl.add_argument("file")
    pl.add_argument("-o", "--output", help="figure file (default: FILE stem + .png)")
    pl.add_argument("--times", metavar="T1,T2,...",
                    help="2D files: draw the maps at the snapshots nearest to these times "
                         "[s] (default: the first, middle and last)")
    pl.add_argument("--overwrite", action="store_true", help="replace an existing figure file")
    pl.set_defaults(func=_cmd_plot)

    k = sub.add_parser("keys", help="list every case key with default and range")
    k.set_defaults(func=_cmd_keys)

    s = sub.add_parser("study", help="run a parameter study")
    s.add_argument("study", help="study file (TOML)")
    s.add_argument("-o", "--output", help="study directory (default: STUDY stem)")
    s.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    s.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    s.add_argument("--retry-failed", action="store_true",
                   help="re-run points recorded as failed (default: keep their record)")
    s.add_argument("-q", "--quiet", action="store_true", help="no progress lines")
    _case_options(s, "the base case (after the study's [set])")
    s.add_argument("--max-points", type=int, metavar="N",
                   help="allow a study of up to N points (default: study.max_points, else "
                        "100000)")
    s.set_defaults(func=_cmd_study)

    f = sub.add_parser("fit", help="calibrate phi, psi, alpha (and the energy closure) from "
                                   "measurements")
    f.add_argument("data", nargs="+",
                   help="CSV file(s) of measurements, fitted together (columns nu, r_g, Tstar, "
                        "S, theta; optional e_n, viscosity_star or tau_star, S_err, theta_err, "
                        "Tstar_err, ...)")
    f.add_argument("-o", "--output", help="report directory (default: DATA stem + _fit)")
    f.add_argument("--form", choices=("constant", "letter"), default="constant",
                   help="constant phi, psi per group, or the Fig. 2 forms across all rows")
    f.add_argument("--per", default="r_g", metavar="COLS",
                   help="constant form: group columns, comma separated (default r_g)")
    f.add_argument("--fix", action="append", default=[], metavar="NAME=VALUE",
                   help="hold a parameter (letter form: a1_prolate, ..., b3; alpha; energy "
                        "closure: c, k, b_G, b_S, c_R); repeatable")
    f.add_argument("--dissipation", choices=("none", "shape"), default="none",
                   help="shape: also calibrate the energy closure of non-spherical grains "
                        "from T* in balance mode (default none)")
    f.add_argument("--free", action="append", default=[], metavar="NAME",
                   help="fit an energy-closure parameter held by default (b_S) or held "
                        "because the rows cannot determine it (k, b_G, c_R); letter form: chi, "
                        "the mean shear's kicks in the relaxation of Eq. 10, and cage, the "
                        "caging factor of phi (both held at 0)")
    f.add_argument("--shear-relaxation", choices=("quadrature", "additive"),
                   default="quadrature",
                   help="how chi's kicks add to T^(1/2): psi (T + chi (d gamma_dot)^2)^(1/2)/d "
                        "or psi (T^(1/2) + chi d gamma_dot)/d (default quadrature)")
    f.add_argument("--sigma-tstar", type=float, default=0.02,
                   help="relative scale of T* errors (without a Tstar_err column)")
    f.add_argument("--loo", action=argparse.BooleanOptionalAction, default=None,
                   help="leave-one-out cross-validation (default: for 2 to 20 rows)")
    f.add_argument("--loro", action=argparse.BooleanOptionalAction, default=None,
                   help="leave-one-restitution-out: fit at the other e_n, predict each e_n "
                        "(default: when the rows have two or more e_n)")
    f.add_argument("--restitution", type=float, default=0.95,
                   help="e_n where the data have no e_n column (default 0.95)")
    f.add_argument("--nu-c", type=float, default=0.67, help="critical volume fraction")
    f.add_argument("--sigma-s", type=float, default=0.01, help="scale of S errors")
    f.add_argument("--sigma-theta", type=float, default=1.0, help="scale of theta errors [deg]")
    f.add_argument("--sigma-stress", type=float, default=0.02,
                   help="relative scale of stress errors")
    f.add_argument("--absolute-sigma", action="store_true",
                   help="take the error scales as true standard deviations")
    f.add_argument("--no-plots", action="store_true", help="skip the residual plots")
    f.set_defaults(func=_cmd_fit)
    return p


def _one_line(message) -> str:
    return " ".join(line.strip() for line in str(message).splitlines() if line.strip())


def _os_error(err: OSError) -> str:
    """An OSError in one line, naming its files: ``PATH: Is a directory``."""
    names = " -> ".join(str(n) for n in (err.filename, err.filename2) if n is not None)
    return f"{names}: {err.strerror or err}" if names else _one_line(err)


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    keep_freed_memory()  # the runs' large temporaries reuse the heap (numerics/memory.py)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        code = args.func(args)
        sys.stdout.flush()  # a reader that left is noticed here, not at exit
        return code
    except (CaseError, InputError) as err:
        print(f"granular-fv: error: {_one_line(err)}", file=sys.stderr)
        return EXIT_INPUT
    except DivergenceError as err:
        print(f"granular-fv: {_one_line(err)}", file=sys.stderr)
        return EXIT_DIVERGED
    except BrokenPipeError:  # granular-fv keys | head -1: the rest is not wanted
        try:  # nothing more to write at exit either
            os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        except (OSError, ValueError):  # stdout is no file (captured)
            pass
        return 0
    except OSError as err:  # a file that cannot be read or written: input, not a crash
        print(f"granular-fv: error: {_os_error(err)}", file=sys.stderr)
        return EXIT_INPUT


if __name__ == "__main__":
    sys.exit(main())
