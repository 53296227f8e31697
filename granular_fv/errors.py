"""Errors that the command line maps to exit codes (2: input, 3: divergence)."""

from __future__ import annotations


class InputError(ValueError):
    """Invalid input other than a case key (files, options). Exit code 2."""


class DivergenceError(RuntimeError):
    """The solution left the admissible set. Exit code 3.

    Carries the simulated time, the step, the field and where it failed.
    """

    def __init__(self, time: float, step: int, field: str, location: str, detail: str):
        self.time, self.step, self.field, self.location = time, step, field, location
        self.detail = detail
        super().__init__(f"diverged at t = {time:.6g} s, step {step}: field {field} at "
                         f"{location}: {detail}")
