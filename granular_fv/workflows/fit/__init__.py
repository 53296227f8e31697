"""Calibration of phi, psi (Eq. 10) and alpha (Eq. 11) against measurements.

The letter's procedure: for measured steady homogeneous shear flows (from
discrete simulations) with volume fraction nu, aspect ratio r_g and measured
temperature T* = T/(d gamma_dot)^2, phi and psi are chosen by least squares so
that the steady solution of Eq. 10 *with the measured T** reproduces the
measured alignment S and director angle theta.  Then alpha follows from the
measured shear stress by Eq. 11, ``tau = eta gamma_dot [1 - 3 alpha (A'_xx +
A'_yy)]``, with the A of the fitted Eq. 10 and eta of Eq. 3 (closures).

With ``--dissipation shape`` the energy closure of non-spherical grains
(docs/physics.md section 4) is calibrated too: with phi, psi and alpha held, its
parameters [c, k, b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C] are fitted so that the steady
homogeneous flow in *balance* mode (T* from the energy balance) reproduces the measured T*
(:mod:`~granular_fv.workflows.fit.energy`).

Two forms of phi and psi:

- ``constant``: one phi and one psi per group of rows (default: per r_g; the
  letter fitted every (r_g, nu, e_n) separately: ``per = ("r_g", "nu", "e_n")``);
- ``letter``: the Fig. 2 caption forms fitted across all rows,
  ``phi(r_g) = a1 atan(a2 |r_g|^a3 + a4)`` (separate a's for prolate r_g >= 0
  and oblate r_g < 0 grains) and ``psi(nu, r_g) = b1 nu^b2 (1 - |r_g|)^b3``, times
  ``1 + b4 (1 - e_n^2)`` when the rows have two or more restitutions.

In homogeneous simple shear the steady A of Eq. 10 depends on phi and on
``psi T*^(1/2)`` only, so units drop out: the solve uses d = 1, gamma_dot = 1,
T = T*.  Standard uncertainties come from the Jacobian at the optimum,
``cov = s^2 (J^T J)^-1`` with the residual variance ``s^2 = |r|^2/(m - n)``
(residuals are weighted by the given or default measurement scales; only their
ratio matters unless ``absolute_sigma``).  alpha's uncertainty is conditional
on the fitted phi and psi, the closure's on both.  alpha <= 1 (Eq. 7) is a bound of
the fit.  Every fit reports its reduced chi^2 and warns, naming the parameters, at
bounds, uncertainties larger than values, almost perfect correlations and forms that
cannot reproduce the data within their errors
(:mod:`~granular_fv.workflows.fit.diagnostics`); leave-one-out cross-validation
(:mod:`~granular_fv.workflows.fit.validation`) predicts each row from a fit to the
others.  The calibrated parameters are written as a TOML fragment for cases
(``parameters.toml``; ``granular-fv run CASE.toml --set-file parameters.toml``).

The pieces, each importing only those before it:

- :mod:`~granular_fv.workflows.fit.data`: reading and checking the measurement
  CSV (:func:`read_measurements`);
- :mod:`~granular_fv.workflows.fit.model`: the steady Eq. 10 with prescribed T*
  (:func:`steady_orientation`) and the viscosity of Eq. 11;
- :mod:`~granular_fv.workflows.fit.diagnostics`: uncertainties, reduced chi^2 and the
  warnings (:class:`Estimate`);
- :mod:`~granular_fv.workflows.fit.energy`: the energy closure from T*;
- :mod:`~granular_fv.workflows.fit.estimation`: the fits
  (:func:`fit_measurements`, :class:`FitResult`);
- :mod:`~granular_fv.workflows.fit.validation`: leave-one-out
  (:func:`leave_one_out`);
- :mod:`~granular_fv.workflows.fit.report`: the text report, the TOML fragment
  (:func:`parameters_toml`) and the plots;
- :mod:`~granular_fv.workflows.fit.command`: the command line :func:`main`;
- this package: every public name above.
"""

from granular_fv.physics.orientation import alignment_parameter_form, relaxation_parameter_form
from granular_fv.workflows.fit.command import LOO_AUTO_ROWS, main, read_tables
from granular_fv.workflows.fit.data import (
    OPTIONAL_COLUMNS,
    REQUIRED_COLUMNS,
    STRESS_COLUMNS,
    check_distinct_rows,
    read_measurements,
)
from granular_fv.workflows.fit.diagnostics import Estimate
from granular_fv.workflows.fit.estimation import (
    DEFAULT_SIGMA,
    LETTER_BOUNDS,
    LETTER_START,
    FitResult,
    fit_measurements,
)
from granular_fv.workflows.fit.model import (
    dimensionless_viscosity,
    predicted_alignment,
    steady_orientation,
)
from granular_fv.workflows.fit.report import (
    parameters_toml,
    plot_parameters,
    plot_residuals,
    report_text,
)
from granular_fv.workflows.fit.validation import leave_one_out, leave_restitution_out

__all__ = [
    "DEFAULT_SIGMA", "LETTER_BOUNDS", "LETTER_START", "LOO_AUTO_ROWS", "OPTIONAL_COLUMNS",
    "REQUIRED_COLUMNS", "STRESS_COLUMNS", "Estimate", "FitResult", "alignment_parameter_form",
    "check_distinct_rows", "dimensionless_viscosity", "fit_measurements", "leave_one_out",
    "leave_restitution_out", "main", "parameters_toml", "plot_parameters", "plot_residuals",
    "predicted_alignment", "read_measurements", "read_tables", "relaxation_parameter_form",
    "report_text", "steady_orientation",
]
