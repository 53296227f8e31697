"""The case kinds: one module per kind, each a :class:`~granular_fv.problems.base.Problem`.

:data:`PROBLEMS` maps ``case.kind`` to its problem class; the runner
(:mod:`granular_fv.workflows.run`) and nothing else picks from it.  FiPy is
imported only when an engine problem is built.
"""

from __future__ import annotations

from granular_fv.io.case import Case
from granular_fv.problems.base import Problem

#: Problem classes by case kind, as "module:class" (imported on first use).
PROBLEMS: dict[str, str] = {
    "homogeneous_shear": "granular_fv.problems.homogeneous_shear:HomogeneousShearProblem",
    "shear_cell": "granular_fv.problems.shear_cell:ShearCellProblem",
    "chute": "granular_fv.problems.chute:ChuteProblem",
}


def problem_for(case: Case) -> Problem:
    """The problem of a validated case."""
    import importlib

    module, name = PROBLEMS[case.kind].split(":")
    return getattr(importlib.import_module(module), name)(case)
