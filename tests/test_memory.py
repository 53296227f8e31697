"""The allocator's settings of the command line's process (numerics/memory.py)."""

import subprocess
import sys

import pytest

PROBE = """
import sys
import numpy as np
from granular_fv.numerics.memory import keep_freed_memory
def mappings():
    with open("/proc/self/maps") as f:
        return sum(1 for _ in f)
if sys.argv[1] == "keep":
    assert keep_freed_memory()
before = mappings()
arrays = [np.ones(8_000_000) for _ in range(3)]  # 3 x 64 MB, above glibc's mmap threshold
print(mappings() - before)
"""


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's allocator")
def test_large_arrays_come_from_the_heap_once_freed_memory_is_kept():
    """Without the settings glibc maps each 64 MB array as a region of its own; with them
    the heap grows instead, and no region is added per array."""
    def added(mode):
        out = subprocess.run([sys.executable, "-c", PROBE, mode], capture_output=True,
                             text=True, check=True)
        return int(out.stdout)

    assert added("default") >= 3
    assert added("keep") < 3
