"""How the C allocator treats the large temporaries of a run.

NumPy takes the memory of every array from the C library's ``malloc``.  glibc serves a
request above its mmap threshold (at most 32 MiB, adapted upwards to the largest block
freed) by mapping fresh pages, which the kernel zeroes and faults in on first touch, and
unmaps them again at ``free``.  The 2D sweeps' temporaries (1e4 to 1e6 cells times 9 to 121
components) are that large, so every assembly maps and faults them in afresh: at 128^2
cells about a quarter of an assembly, and more at 256^2 (docs/performance.md, "2D
engine").  :func:`keep_freed_memory` has ``malloc`` serve every request from its heap and
keep freed memory there for the next request (``mallopt``: ``M_MMAP_MAX`` = 0 and a
trim threshold of 2 GiB), so that a process keeps its peak memory until it exits.  The
command line sets it for its own process; a script may call it, or set the environment
variables ``MALLOC_MMAP_MAX_=0 MALLOC_TRIM_THRESHOLD_=2147483647`` for the same effect.
"""

from __future__ import annotations

import ctypes
import sys

#: glibc's ``mallopt`` parameters (malloc.h).
M_TRIM_THRESHOLD, M_MMAP_MAX = -1, -4
#: Free memory at the top of the heap kept for reuse before it is returned to the system.
TRIM_THRESHOLD = 2**31 - 1


def keep_freed_memory() -> bool:
    """Serve large requests from the heap and keep freed memory for reuse (glibc only);
    whether the allocator took the settings."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        mallopt = ctypes.CDLL("libc.so.6").mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    return mallopt(M_MMAP_MAX, 0) == 1 and mallopt(M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1
