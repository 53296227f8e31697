"""What a problem (one case kind) provides, and the engine as a time-loop model.

A problem turns a validated case into everything a run needs: the model that
:class:`~granular_fv.workflows.simulation.Simulation` drives, its initial
state, the field scales of the sweep and steady tolerances, the time scale, the
grid and wall datasets of its snapshot file, and the scalars a run reports.
The runner (:mod:`granular_fv.workflows.run`) picks the problem class by
``case.kind`` from :data:`granular_fv.problems.PROBLEMS`; docs/architecture.md
has the recipe for adding one.
"""

from __future__ import annotations

import logging

import numpy as np

from granular_fv.io.case import Case
from granular_fv.numerics.fields import A_ROWS, ENGINE_FIELDS, NU, TEMP
from granular_fv.physics.derived import derived_fields
from granular_fv.physics.invariants import check_state

log = logging.getLogger(__name__)


def field_means(fields: dict) -> dict[str, float]:
    """The mean of every field over the cells (the final scalars of 1D runs); theta is the
    mean over the cells where it is defined (NaN only where A is isotropic everywhere)."""
    out = {}
    for name, values in fields.items():
        v = np.asarray(values, dtype=float)
        finite = np.isfinite(v)
        out[name] = float(np.mean(v[finite]) if name == "theta" and finite.any()
                          else np.mean(v))
    return out


class Problem:
    """Base of the problems: the case and the pieces every kind defines."""

    kind = ""
    #: dataset specs of the per-wall quantities of the snapshot file (none without walls)
    wall_fields: tuple = ()

    def __init__(self, case: Case):
        self.case = case

    # every kind defines these
    def model(self):  # the object the Simulation drives (built once per run)
        raise NotImplementedError

    def initial_state(self, model) -> np.ndarray:
        raise NotImplementedError

    def field_scales(self) -> np.ndarray:
        raise NotImplementedError

    @property
    def grid(self) -> dict:
        """Cell-centre coordinates by axis name, for the snapshot file."""
        return {}

    @property
    def file_attrs(self) -> dict:
        """Extra root attributes of the snapshot file."""
        return {}

    def state_from_snapshot(self, fields: dict) -> np.ndarray:
        """The model state stored in a snapshot's fields (for restarts)."""
        raise NotImplementedError

    def final_scalars(self, sim) -> dict:
        """Scalar diagnostics of the final state (the study table's columns)."""
        fields, _ = sim.snapshot()
        return field_means(fields)

    def callbacks(self) -> list:
        """Stop criteria of the kind, run after every accepted step (callables
        ``f(sim) -> status | None``; a ``message`` attribute, when set, explains the stop)."""
        return []

    def direct_solution(self, path):
        """A run that is not a time loop (a direct steady solve), or None."""
        return None

    def steady_solution(self, sim):
        """The direct steady solve of an engine model, its state left in ``sim``
        (a :class:`~granular_fv.model.steady.SteadySolution`), or None."""
        return None


class EngineModel:
    """A finite-volume :class:`~granular_fv.model.engine.Engine` as a time-loop model.

    ``shear_rate`` [1/s] scales the dimensionless outputs (T*, p*, tau*).
    """

    fixed_steps = False
    field_names = ENGINE_FIELDS

    def __init__(self, engine, shear_rate: float):
        self.engine = engine
        self.shear_rate = shear_rate

    @property
    def state(self) -> np.ndarray:
        return self.engine.state

    def set_state(self, q) -> None:
        self.engine.set_state(q)

    def step(self, dt, t_new, scales):
        return self.engine.step(dt, t_new, scales)

    def steady_rate(self, q, t, scales, time_scale) -> float:
        return self.engine.steady_rate(q, t, scales, time_scale)

    def location(self, cell) -> str:
        return f"cell {cell} (y = {self.engine.geometry.y[cell]:.6g} m)"

    def check(self, q, t, step) -> None:
        check_state(t, step, q[NU], q[TEMP], q[A_ROWS].T, self.engine.material.nu_c,
                    where=self.location)

    def wall_normal_stress(self, q) -> np.ndarray:
        """sigma_yy on the two walls (2,) [Pa], (bottom, top), the means over the mesh's
        columns (model/diagnostics.py)."""
        return np.mean(self.engine.wall_diagnostics(q)["normal_stress"], axis=1)

    def snapshot(self, q, t):
        """State and derived fields (each (n,)) and wall quantities (each (2,), the means
        over the mesh's columns), from one evaluation of the discrete operator."""
        e = self.engine
        it = e.iterate(q, t)
        out = {name: q[k] for k, name in enumerate(ENGINE_FIELDS)}
        # tau and sigma_yy: the means of the discrete momentum fluxes on the cell's faces
        g = e.geometry
        tau_f, sigma_f = e.face_shear_stress(q, it), e.face_normal_stress(q, it)
        def cell_mean(face):
            return 0.5 * (g.on_face_below(face) + g.on_face_above(face))

        out.update(derived_fields(q[NU], q[TEMP], q[A_ROWS].T, it.grad, e.material,
                                  self.shear_rate, cell_mean(tau_f), cell_mean(sigma_f)))
        out["dissipation"] = e.energy_closure.dissipation(  # the engine's Gamma
            it.cell_closures, q[NU], q[A_ROWS], e.material.aspect_ratio, e.material.nu_c)
        # the viscous part of -sigma:D, without the work -p tr D of a dilating or compacting
        # layer (a chute's start-up): negative only for alpha > 1/2 in extension-dominated flow
        viscous = out["production"] + out["p"] * np.trace(it.grad, axis1=-2, axis2=-1)
        negative = viscous < -1e-9 * np.max(np.abs(out["production"]))
        if np.any(negative):
            y = e.geometry.y[negative]
            log.warning("t = %.6g s: viscous stress working < 0 in %d cells (y = %.4g .. "
                        "%.4g m), min %.3g W/m^3", t, int(negative.sum()), y.min(), y.max(),
                        float(viscous.min()))
        walls = e.wall_diagnostics(q, it)  # (2, columns): their means along x
        return out, {name: np.mean(value, axis=1) for name, value in walls.items()}
