"""Command line: ``granular-fv run | info | plot | study | fit | keys``.

Exit codes: 0 success, 2 invalid input, 3 the solution diverged.
"""

from __future__ import annotations

import argparse
import logging
import sys

from granular_fv.case import CaseError, describe_keys, load_case, parse_override
from granular_fv.errors import DivergenceError, InputError

EXIT_INPUT, EXIT_DIVERGED = 2, 3


def _cmd_run(args) -> int:
    from granular_fv.run import run

    case = load_case(args.case, dict(parse_override(s) for s in args.set))
    output = args.restart if args.restart else args.output
    if args.restart and args.output and args.output != args.restart:
        raise InputError("-o and --restart name different files; a restart appends to its file")
    result = run(case, output, overwrite=args.overwrite, restart=bool(args.restart))
    print(f"{result.path}: {result.status} at t = {result.time:.6g} s after {result.steps} "
          f"steps")
    keys = ("Tstar", "S", "theta", "tau_over_p", "viscosity_star")
    print("  " + "  ".join(f"{k} = {result.final[k]:.6g}" for k in keys if k in result.final))
    return 0


def _cmd_info(args) -> int:
    from granular_fv.report import info_text

    print(info_text(args.file))
    return 0


def _cmd_plot(args) -> int:
    from granular_fv.plotting import plot_file

    out = plot_file(args.file, args.output)
    print(out)
    return 0


def _cmd_keys(_args) -> int:
    print(describe_keys())
    return 0


def _cmd_study(args) -> int:
    from granular_fv.study import main as study_main

    return study_main(args)


def _cmd_fit(args) -> int:
    from granular_fv.fit import main as fit_main

    return fit_main(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="granular-fv", description=__doc__.splitlines()[0])
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run a case to an HDF5 snapshot file")
    r.add_argument("case", help="case file (TOML)")
    r.add_argument("-o", "--output", help="snapshot file (default: CASE stem + .h5)")
    r.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override a case key (repeatable)")
    r.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    r.add_argument("--restart", metavar="OUT.h5", help="continue the run stored in OUT.h5")
    r.set_defaults(func=_cmd_run)

    i = sub.add_parser("info", help="case, grid, times and final diagnostics of a file")
    i.add_argument("file")
    i.set_defaults(func=_cmd_info)

    pl = sub.add_parser("plot", help="plot a snapshot file to PNG")
    pl.add_argument("file")
    pl.add_argument("-o", "--output", help="figure file (default: FILE stem + .png)")
    pl.set_defaults(func=_cmd_plot)

    k = sub.add_parser("keys", help="list every case key with default and range")
    k.set_defaults(func=_cmd_keys)

    s = sub.add_parser("study", help="run a parameter study")
    s.add_argument("study", help="study file (TOML)")
    s.add_argument("-o", "--output", help="study directory (default: STUDY stem)")
    s.add_argument("--workers", type=int, default=None, help="local processes (default: cores)")
    s.add_argument("--scheduler", help="Dask scheduler address tcp://HOST:PORT")
    s.set_defaults(func=_cmd_study)

    f = sub.add_parser("fit", help="calibrate phi, psi (and alpha) from measurements")
    f.add_argument("data", help="CSV of measurements")
    f.set_defaults(func=_cmd_fit)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.WARNING,
                        format="%(levelname)s %(name)s: %(message)s")
    try:
        return args.func(args)
    except (CaseError, InputError) as err:
        print(f"granular-fv: error: {err}", file=sys.stderr)
        return EXIT_INPUT
    except DivergenceError as err:
        print(f"granular-fv: {err}", file=sys.stderr)
        return EXIT_DIVERGED


if __name__ == "__main__":
    sys.exit(main())
