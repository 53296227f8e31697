"""The 2D engine as a time-loop model, and the seeded perturbation of 2D starts.

:class:`EngineModel2D` is :class:`~granular_fv.problems.base.EngineModel` for an
:class:`~granular_fv.model.engine2d.Engine2D`: the same state layout (NF, n)
with the flat cell index j nx + i, snapshots of (ny, nx) fields and the walls'
quantities as their means along x.  :func:`seeded_state` adds the seeded
perturbation of a 2D start (docs/user_guide.md, "2D runs").
"""

from __future__ import annotations

import numpy as np

from granular_fv.io.case import CaseError
from granular_fv.numerics.fields import A_ROWS, DPDY, ENGINE_FIELDS, NU, TEMP
from granular_fv.physics.derived import derived_fields
from granular_fv.problems.base import EngineModel


def seeded_perturbation(x, y, length: float, height: float, modes: int, seed: int):
    """xi(x, y) = sum of r_mn cos(2 pi m x / L + phase_mn) cos(n pi y / H) over
    m, n = 0..modes, (m, n) != (0, 0), with r uniform in [-1, 1] and phases uniform
    from the seed; scaled to max |xi| = 1.  Shape (ny, nx)."""
    rng = np.random.default_rng(seed)
    xi = np.zeros((len(y), len(x)))
    for m in range(modes + 1):
        for n in range(modes + 1):
            if m == n == 0:
                continue
            r, phase = rng.uniform(-1.0, 1.0), rng.uniform(0.0, 2.0 * np.pi)
            xi += r * np.outer(np.cos(n * np.pi * y / height),
                               np.cos(2.0 * np.pi * m * x / length + phase))
    return xi / np.max(np.abs(xi))


def largest_seed_amplitude(nu, xi, nu_c: float) -> float:
    """The amplitude a at which the seeded nu = nu0 (1 + a xi) S0 / (S0 + a S1) first
    reaches nu_c in some cell (S0 = sum nu0, S1 = sum nu0 xi: the rescaling to the same
    mass); inf when it never does.  Solved cell by cell from nu_k(a) = nu_c:
    a = (nu_c - nu0_k) S0 / (nu0_k xi_k S0 - nu_c S1), where the denominator is positive."""
    s0, s1 = float(np.sum(nu)), float(np.sum(nu * xi))
    denominator = nu * xi * s0 - nu_c * s1
    rising = denominator > 0.0
    if not np.any(rising):
        return float("inf")
    return float(np.min((nu_c - nu[rising]) * s0 / denominator[rising]))


def seeded_state(engine, profile: np.ndarray, amplitude: float, modes: int,
                 seed: int, source: str = "<case>") -> np.ndarray:
    """The 1D start ``profile`` (NF, ny) in every column, nu times (1 + amplitude xi)
    rescaled to the profile's mass, and G from p column by column: (NF, n).  A CaseError
    naming ``source`` and the largest amplitude allowed when the seeded nu reaches nu_c."""
    g = engine.geometry
    q = np.repeat(profile[:, :, None], g.nx, axis=2)
    if amplitude > 0.0:
        xi = seeded_perturbation(g.x, g.y, g.length, g.height, modes, seed)
        nu_c = engine.material.nu_c
        limit = largest_seed_amplitude(q[NU], xi, nu_c)
        if amplitude >= limit:
            raise CaseError(f"{source}: key flow.seed_amplitude = {amplitude:g}: the seeded "
                            f"volume fraction reaches material.nu_c = {nu_c:g} from a start at "
                            f"nu up to {np.max(q[NU]):.4g} (flow.nu); with flow.seed_modes = "
                            f"{modes} and flow.seed = {seed}, flow.seed_amplitude must be in "
                            f"[0, {limit:.4g}), or flow.nu lower")
        nu = q[NU] * (1.0 + amplitude * xi)
        q[NU] = nu * (q[NU].sum() / nu.sum())
    q[DPDY] = engine.cell_pressure_gradient(q)
    return g.flat(q)


class EngineModel2D(EngineModel):
    """An :class:`~granular_fv.model.engine2d.Engine2D` as a time-loop model."""

    def location(self, cell) -> str:
        return self.engine.geometry.location(cell)

    def wall_normal_stress(self, q) -> np.ndarray:
        """sigma_yy on the two walls (2,) [Pa], the means over the columns."""
        walls = self.engine.columns_engine.wall_diagnostics(np.asarray(q, float))
        return np.mean(walls["normal_stress"], axis=1)

    def snapshot(self, q, t):
        """Fields (ny, nx) and the walls' quantities (2,) averaged along x.

        tau and sigma_yy are the means of the discrete y-momentum fluxes on each cell's
        two y-faces, the columns' fluxes plus the cross-derivative part; the derived
        fields use the full velocity gradient."""
        e = self.engine
        g, columns = e.geometry, e.columns_engine
        q = np.asarray(q, float)
        qg = g.grid(q)
        m = e.material
        it = columns.iterate(q, t)
        face_tau = columns.face_shear_stress(q, it).reshape(g.ny + 1, g.nx)
        face_sigma = columns.face_normal_stress(q, it).reshape(g.ny + 1, g.nx)
        dissipation = e.energy_closure.dissipation(it.cell_closures, q[NU], q[A_ROWS],
                                                   m.aspect_ratio, m.nu_c).reshape(g.ny, g.nx)
        walls = columns.wall_diagnostics(q, it)
        grad, cross = e.gradient_and_cross_stress(q, t)
        face_tau -= cross[0]  # tau = -sigma_xy
        face_sigma += cross[1]
        grad = grad.reshape(g.ny, g.nx, 3, 3)
        derived = derived_fields(qg[NU].ravel(), qg[TEMP].ravel(),
                                 np.moveaxis(qg[A_ROWS], 0, -1).reshape(-1, 5),
                                 grad.reshape(-1, 3, 3), m, self.shear_rate,
                                 (0.5 * (face_tau[:-1] + face_tau[1:])).ravel(),
                                 (0.5 * (face_sigma[:-1] + face_sigma[1:])).ravel())
        out = {name: qg[k] for k, name in enumerate(ENGINE_FIELDS)}
        out.update({name: np.reshape(v, (g.ny, g.nx)) for name, v in derived.items()})
        out["dissipation"] = dissipation
        wall_means = {name: np.mean(value, axis=1) for name, value in walls.items()}
        return out, wall_means
