"""The coefficient arrays of one linearised sweep and the ways terms enter them.

Every sweep solves (docs/numerics.md, "One sweep")

    TransientTerm(m) + CoupledCentralConvectionTerm(c)
        == DiffusionTerm(K) + FullyImplicitSourceTerm(R) + s

for all fields at once.  :class:`LinearSystem` holds m (fields, cells),
K and c (fields, fields, faces), R (fields, fields, cells) and s (fields,
cells) and the coupling helpers with which the balance laws put their Newton
linearisations into them.  Each helper keeps the value of the discrete operator
at the iterate q0 exactly (deferred correction: the explicit part is the same
term at q0 with the opposite sign), so a converged sweep solves the nonlinear
discrete equations; only the matrix changes.

Row and column arguments are field indices (:mod:`granular_fv.numerics.fields`);
``row`` may also be a slice of rows, the slopes then carrying the rows' axis
first.  The helpers are written with the geometry protocol of
:mod:`granular_fv.numerics.geometry`.
"""

from __future__ import annotations

import numpy as np


class LinearSystem:
    """Coefficient arrays of one sweep on a geometry, for ``n_fields`` fields."""

    def __init__(self, geometry, n_fields: int):
        self.geometry = g = geometry
        n, nf = g.n, g.n_faces
        self.transient = np.ones((n_fields, n))  # m
        self.diffusion = np.zeros((n_fields, n_fields, nf))  # K
        self.convection = np.zeros((n_fields, n_fields, nf))  # c (one direction in 1D)
        self.source_matrix = np.zeros((n_fields, n_fields, n))  # R
        self.source = np.zeros((n_fields, n))  # s

    # -- cell sources ----------------------------------------------------------

    def local_coupling(self, row, col, slope, q0, cell=slice(None)) -> None:
        """Make a cell source ``slope * q_col`` implicit (deferred correction)."""
        self.source_matrix[row, col, cell] += slope
        self.source[row, cell] -= slope * q0[col, cell]

    def local_couplings(self, row, cols, slopes, q0, cell) -> None:
        """:meth:`local_coupling` for several columns ``cols`` at one cell; ``slopes``
        (..., len(cols)), the leading axes those of ``row``."""
        self.source_matrix[row, cols, cell] += slopes
        self.source[row, cell] -= slopes @ q0[cols, cell]

    # -- face fluxes --------------------------------------------------------------

    def flux_coupling(self, row, col, slope_f, q0) -> None:
        """Make an interior face flux ``slope_f * q_col,f`` (left-hand side) implicit,
        keeping its value: a central convection term in (row, col) and, as explicit
        source, the same flux at q0 with the opposite sign."""
        g = self.geometry
        c = slope_f * g.interior
        self.convection[row, col] += c
        self.source[row] += g.divergence(c * g.face_average(q0[col]))

    def pair_flux_coupling(self, row, col, lower, upper, q0) -> None:
        """Make the interior face flux ``lower_f q_L + upper_f q_R`` (left-hand side;
        lower, upper (n-1,) on the interior faces) implicit, keeping its value.

        Unequal weights are a central convection coefficient (lower + upper) and a
        diffusion coefficient dy (lower - upper)/2 on the same face.
        """
        g = self.geometry
        self.convection[row, col, 1:-1] += lower + upper
        self.diffusion[row, col, 1:-1] += 0.5 * g.dy * (lower - upper)
        flux = np.zeros(g.n + 1)
        flux[1:-1] = lower * q0[col, :-1] + upper * q0[col, 1:]
        self.source[row] += g.divergence(flux)

    def face_pair_coupling(self, row, col, alpha, beta, q0) -> None:
        """Add ``alpha_f (q_R - q0_R)`` to the left-hand side of ``row`` in the cell L below
        each interior face f, and ``beta_f (q_L - q0_L)`` in the cell R above it (per unit
        volume, col = the field q; alpha, beta (..., n+1), zero on the walls).

        Any two one-sided neighbour couplings of a face come from flux terms there: a
        central convection coefficient dy (alpha - beta) and a diffusion coefficient
        -dy^2 (alpha + beta)/2 give them, plus -beta in L's and -alpha in R's own
        coefficient, which cell sources cancel.
        """
        g = self.geometry
        dy = g.dy
        self.convection[row, col] += dy * (alpha - beta)
        self.diffusion[row, col] -= 0.5 * dy * dy * (alpha + beta)
        self.source_matrix[row, col] -= beta[..., 1:] + alpha[..., :-1]
        explicit = np.zeros(np.shape(alpha)[:-1] + (g.n,))
        explicit[..., :-1] += alpha[..., 1:-1] * q0[col, 1:]
        explicit[..., 1:] += beta[..., 1:-1] * q0[col, :-1]
        self.source[row] += explicit

    def convective_coupling(self, row, col, slope_f, q0) -> None:
        """Newton in q_col of the transporting flux m of a convective derivative.

        The laws write m dq/dy as ``d(m q)/dy - q dm/dy`` (a central convection
        term and a cell source).  With ``dm_f = slope_f * dq_col,f`` (face means)
        its change in cell P is ``[dm_e (q_e - q_P) - dm_w (q_w - q_P)] / dy``: a
        cell term and a one-sided coupling to each neighbour.
        """
        g = self.geometry
        q = q0[row]
        q_f = g.face_average(q)
        lower = np.zeros(np.shape(q_f))  # the cell below each face, through that face
        upper = np.zeros(np.shape(q_f))  # the cell above it
        lower[..., 1:-1] = slope_f[..., 1:-1] * (q_f[..., 1:-1] - q[..., :-1]) / (2.0 * g.dy)
        upper[..., 1:-1] = -slope_f[..., 1:-1] * (q_f[..., 1:-1] - q[..., 1:]) / (2.0 * g.dy)
        own = lower[..., 1:] + upper[..., :-1]
        self.local_coupling(row, col, -own, q0)
        self.face_pair_coupling(row, col, lower, upper, q0)

    def transported(self, row, flux_f, div_flux) -> None:
        """``d(flux_f q_row)/dy - q_row d flux_f/dy`` = ``flux_f dq_row/dy``: the advective
        part of a material derivative carried by the face flux ``flux_f`` (zero on walls)
        with cell divergence ``div_flux``."""
        self.convection[row, row] += flux_f
        self.source_matrix[row, row] += div_flux
