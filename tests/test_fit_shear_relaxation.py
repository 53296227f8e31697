"""chi, the mean shear's kicks in the relaxation of Eq. 10, as a parameter of the letter form
of ``granular-fv fit`` (docs/physics.md section 5)."""

import numpy as np
import pandas as pd
import pytest

from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    OrientationParameters,
    alignment_parameter_form,
    relaxation_parameter_form,
)
from granular_fv.problems.homogeneous_shear import HomogeneousShear
from granular_fv.workflows.fit import fit_measurements

PROLATE, B = (0.75, 4.0, 1.4, 0.05), (0.2, -3.5, 2.55)


def kicked_rows(chi: float, form: str) -> pd.DataFrame:
    """Noise-free S, theta of the 0-D problem at prescribed T* spanning 0.08-1.2 (the range
    of the measured rows at e = 0.6 and 0.95), solved by the kernel, not by the fit's
    steady Eq. 10."""
    rows = []
    for r_g in (0.3, 0.5):
        for nu in (0.3, 0.4, 0.5):
            for tstar in (0.08, 0.3, 1.2):
                phi = alignment_parameter_form(np.array([r_g]), PROLATE, PROLATE)[0]
                psi = relaxation_parameter_form(nu, r_g, B)
                o = OrientationParameters(float(phi), float(psi), shear_relaxation=chi,
                                          shear_relaxation_form=form)
                s = HomogeneousShear(Material(2500.0, 1e-3, 0.9, r_g), o, nu, 100.0,
                                     "prescribed", tstar)
                temperature, a5 = s.steady_state()
                d = s.diagnostics(temperature, a5)
                rows.append({"nu": nu, "r_g": r_g, "Tstar": tstar, "S": float(d["S"]),
                             "theta": float(d["theta"])})
    return pd.DataFrame(rows)


@pytest.mark.parametrize("form, chi", [("quadrature", 0.4), ("additive", 0.3)])
def test_chi_is_recovered_from_noise_free_rows(form, chi):
    """Exact data: the least squares (xtol 1e-12) recover chi and the b's to the
    precision of the steady solves (1e-10), here asserted at 1e-6."""
    data = kicked_rows(chi, form)
    result = fit_measurements(data, form="letter", fixed={"a1_prolate": 0.75,
                                                          "a4_prolate": 0.05},
                              free=("chi",), fit_alpha=False, quiet=True,
                              shear_relaxation=form)
    assert result["chi"].value == pytest.approx(chi, rel=1e-6)
    for name, true in zip(("b1", "b2", "b3"), B, strict=True):
        assert result[name].value == pytest.approx(true, rel=1e-6)
    assert result.orientation.shear_relaxation == result["chi"].value
    assert result.orientation.shear_relaxation_form == form


def test_chi_is_held_at_zero_unless_freed():
    data = kicked_rows(0.4, "quadrature")
    result = fit_measurements(data, form="letter", fixed={"a1_prolate": 0.75,
                                                          "a4_prolate": 0.05},
                              fit_alpha=False, quiet=True)
    assert "chi" not in [e.name for e in result.estimates]
    assert result.orientation.shear_relaxation == 0.0
    assert result.stats["all"]["chi2"] > 1.0  # the letter's rate cannot follow the kicks
