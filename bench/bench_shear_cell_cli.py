"""Whole-process time of ``granular-fv run cases/shear_cell.toml``.

A fresh interpreter per run (imports, FiPy's among them, the set-up, the time loop to
steady state, the snapshot file), ``REPEAT`` times after one warm-up run, alternating run
by run with a baseline worktree (``--baseline DIR``, default /tmp/base20).  Reports the
median and minimum wall and CPU (user + system) times.  Target: a median of at most 1.0 s.
Writes bench/results/shear_cell_cli.json.

Both trees' packages are first compiled to bytecode, as README's installation does
(``python -m compileall -q granular_fv``); ``--source-only`` leaves them as source, so
that with PYTHONDONTWRITEBYTECODE set (as on this machine) every process compiles them.

    python bench/bench_shear_cell_cli.py [--baseline DIR] [--repeat N] [--source-only]
"""

from __future__ import annotations

import sys
from pathlib import Path

from common import process_benchmark

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "shear_cell_cli.json"
REPEAT = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 5
COMMANDS = {"run shear_cell": ["-m", "granular_fv", "run", "{tree}/cases/shear_cell.toml", "-o",
                               "out.h5", "--overwrite", "-q"]}


def main() -> None:
    process_benchmark("bench_shear_cell_cli.py", COMMANDS, OUT, REPEAT, target_s=1.0)


if __name__ == "__main__":
    main()
