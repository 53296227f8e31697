"""Shared test helpers."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CASES = ROOT / "cases"


def cli(*args, cwd=None, timeout=600):
    """Run ``granular-fv ARGS`` in a subprocess; returns CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "granular_fv", *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)
