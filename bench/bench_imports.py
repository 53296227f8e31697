"""Whole-process time of ``python -c "import granular_fv"`` and of ``granular-fv keys``.

A fresh interpreter per run, ``REPEAT`` times after one warm-up run, alternating run by
run with a baseline worktree (``--baseline DIR``, default /tmp/base20), and the bare
interpreter (``python -c pass``) for scale.  Reports the median and minimum wall and CPU
(user + system) times.  Targets: medians of at most 0.3 s and 0.5 s.  Writes
bench/results/imports.json.

Both trees' packages are first compiled to bytecode, as README's installation does
(``python -m compileall -q granular_fv``); ``--source-only`` leaves them as source, so
that with PYTHONDONTWRITEBYTECODE set (as on this machine) every process compiles them.

    python bench/bench_imports.py [--baseline DIR] [--repeat N] [--source-only]
"""

from __future__ import annotations

import sys
from pathlib import Path

from common import process_benchmark

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "imports.json"
REPEAT = int(sys.argv[sys.argv.index("--repeat") + 1]) if "--repeat" in sys.argv else 9
COMMANDS = {"python -c pass": ["-c", "pass"],
            "import granular_fv": ["-c", "import granular_fv"],
            "granular-fv keys": ["-m", "granular_fv", "keys"]}


def main() -> None:
    process_benchmark("bench_imports.py", COMMANDS, OUT, REPEAT,
                      targets_s={"import granular_fv": 0.3, "granular-fv keys": 0.5})


if __name__ == "__main__":
    main()
