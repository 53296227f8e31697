"""Whole-process time of ``granular-fv run cases/homogeneous_shear.toml`` (the first command
of README) and of its direct steady solve (``--set run.method=steady``).

Each command runs as a fresh interpreter (imports, case loading, the run, the snapshot
file), ``REPEAT`` times after one warm-up run, alternating run by run with a baseline
worktree (``--baseline DIR``, default /tmp/base20, e.g. ``git worktree add /tmp/base20
1588ceb``) so that both see the same load.  Reports the median and minimum wall time and CPU
time (user + system); the machine is shared, so the CPU time is the steadier figure.
Target: a median of at most 0.5 s.  Writes bench/results/homogeneous_cli.json.

Both trees' packages are first compiled to bytecode, as README's installation does
(``python -m compileall -q granular_fv``); ``--source-only`` leaves them as source, so
that with PYTHONDONTWRITEBYTECODE set (as on this machine) every process compiles them.

    python bench/bench_homogeneous_cli.py [--baseline DIR] [--repeat N] [--source-only]
"""

from __future__ import annotations

import sys
from pathlib import Path

from common import process_benchmark

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "homogeneous_cli.json"
REPEAT = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 7
CASE = "{tree}/cases/homogeneous_shear.toml"
COMMANDS = {
    "run homogeneous_shear": ["-m", "granular_fv", "run", CASE, "-o", "out.h5", "--overwrite",
                              "-q"],
    "run homogeneous_shear steady": ["-m", "granular_fv", "run", CASE, "-o", "steady.h5",
                                     "--overwrite", "-q", "--set", "run.method=steady"],
}


def main() -> None:
    process_benchmark("bench_homogeneous_cli.py", COMMANDS, OUT, REPEAT, target_s=0.5)


if __name__ == "__main__":
    main()
