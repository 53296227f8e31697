"""The bundled cases still give their recorded results.

The reference numbers were written by ``scripts/reference_results.py`` (see its
docstring: it is rerun only for a change meant to change them).  Each bundled
case is run at full size: same status, steps and sweeps, and final fields within
1e-10 relative (to the field's largest magnitude, so that components that are
zero up to round-off, such as A_xz, do not count as relative noise).
"""

import json
import sys

import numpy as np
import pytest
from helpers import ROOT

sys.path.insert(0, str(ROOT / "scripts"))
from reference_results import OUT, bundled_cases, case_result  # noqa: E402

REFERENCE = json.loads(OUT.read_text())["cases"]
CASES = bundled_cases()


def test_every_bundled_case_has_a_reference():
    assert set(REFERENCE) == set(CASES)


@pytest.mark.parametrize("name", sorted(CASES))
def test_bundled_case_reproduces_its_reference(name):
    ref, now = REFERENCE[name], case_result(*CASES[name])
    assert (now["status"], now["steps"], now["sweeps"], now["snapshots"]) == (
        ref["status"], ref["steps"], ref["sweeps"], ref["snapshots"])
    assert now["time"] == pytest.approx(ref["time"], rel=1e-12)
    for field, expected in ref["fields"].items():
        expected, got = np.asarray(expected), np.asarray(now["fields"][field])
        scale = max(np.max(np.abs(expected)), 1e-300)
        if field == "theta" and ref["fields"]["S"][0] < 1e-8:
            continue  # undefined for an isotropic A
        assert np.max(np.abs(got - expected)) <= 1e-10 * scale, field
