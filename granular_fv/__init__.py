"""granular_fv: kinetic theory of granular flows of non-spherical, oriented grains.

Inelastic-sphere kinetic theory plus an orientation tensor A that aligns under
shear and is randomised by collisions (the letter "A simple generalization of
kinetic theory for granular flows of non-spherical, oriented particles"),
solved as transient finite-volume PDEs with FiPy.

Public API: :func:`load_case`, :func:`run`, :func:`open_snapshots`,
:class:`Simulation` and the physics modules :mod:`granular_fv.physics.closures`,
:mod:`granular_fv.physics.orientation`, :mod:`granular_fv.physics.stress`.
Conventions: :mod:`granular_fv.physics.tensors`.
"""

import os as _os

# The engine works on many small (10, 10) blocks; threaded BLAS only contends for
# cores there (measured in bench/bench_coupling.py).  Users may override.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    _os.environ.setdefault(_var, "1")

# FiPy is imported only when a finite-volume problem is built.
from granular_fv.io.case import Case, CaseError, load_case  # noqa: E402
from granular_fv.io.snapshots import open_snapshots  # noqa: E402
from granular_fv.version import __version__  # noqa: E402
from granular_fv.workflows.run import run  # noqa: E402
from granular_fv.workflows.simulation import Simulation  # noqa: E402

__all__ = ["Case", "CaseError", "Simulation", "__version__", "load_case", "open_snapshots", "run"]
