"""Shared test helpers."""

import contextlib
import io
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def cli(*args, cwd=None, timeout=600):
    """Run ``granular-fv ARGS`` in a subprocess; returns CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "granular_fv", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def cli_inprocess(*args):
    """Run ``granular-fv ARGS`` in this process (``granular_fv.workflows.cli.main``) with
    stdout and stderr captured; returns a CompletedProcess (returncode, stdout, stderr)."""
    from granular_fv.workflows.cli import main

    argv = [str(a) for a in args]
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(argv)
        except SystemExit as stop:  # argparse: usage errors and --help
            code = stop.code if isinstance(stop.code, int) else (0 if stop.code is None else 1)
    return subprocess.CompletedProcess(["granular-fv", *argv], code, out.getvalue(),
                                       err.getvalue())
