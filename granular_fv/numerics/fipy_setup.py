"""FiPy, imported once, with the engine's solver suite.

Every module of the package takes FiPy from here (``from granular_fv.numerics.fipy_setup
import fipy``), so that the suite is chosen before FiPy's first import: FiPy reads
``FIPY_SOLVERS`` then, and the engine's terms build SciPy matrices (``scipy``, the
default set here; another suite is an error in
:class:`~granular_fv.numerics.fipy_terms.BlockFiniteVolumeTerm`).

FiPy's import collects the versions of the packages around it for a debug-level log
message, and imports matplotlib to read its version: a tenth of a second, about a
tenth of a 1D run's whole process (docs/performance.md).  Nothing of FiPy that the
package uses needs matplotlib, so it is kept out of that import when nothing has
imported it yet (FiPy's log then reports it as not installed); it stays importable
afterwards for the package's own figures.
"""

from __future__ import annotations

import os
import sys


def _import_fipy():
    os.environ.setdefault("FIPY_SOLVERS", "scipy")
    absent = "matplotlib" not in sys.modules
    if absent:
        sys.modules["matplotlib"] = None  # `import matplotlib` raises ImportError
    try:
        import fipy
    finally:
        if absent:
            del sys.modules["matplotlib"]
    return fipy


fipy = _import_fipy()
