"""The case schema: the sections of a case as frozen dataclasses, and :class:`Case`.

Every key is a field made by :func:`key` (default, range, unit, meaning), validated
by :mod:`granular_fv.io.case`.  :data:`LAYOUT`: the sections of a validated case;
:data:`SECTIONS`: those named ``section.key`` ([walls] for both walls);
:data:`KIND_KEYS`: which sections and keys apply to each case kind.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from granular_fv.physics.orientation import check_orientation
from granular_fv.physics.tensors import ISOTROPIC, pack_orientation, unpack_orientation

REQUIRED = dataclasses.MISSING
#: The smallest normal restitution e_n of a case (and of granular-fv fit): the closures are
#: Garzo-Dufty kinetic theory in the first Sonine approximation with c* = 0, made for
#: moderately inelastic grains (near-Maxwellian velocities); below e_n = 1/2 a term of their
#: conductivity factor M turns negative in dense flows (its factor 5 + 3(1+e)^2(2e-1) nu g0),
#: and runs only grow stiff (e_n = 5e-324 took minutes at dt ~ 5e-3 s).  The bundled cases,
#: the tests and the measured data use e_n = 0.95, the fits of phi and psi e_n = 0.7 and 0.95.
MIN_RESTITUTION = 0.5


def key(default: Any = REQUIRED, *, low=None, high=None, low_open=False, high_open=False,
        choices=None, unit="", doc="", only_with=None):
    """A case key: a dataclass field with its allowed range and documentation.  ``only_with
    = {other_key: values}``: the key applies only if another key of its table has one."""
    meta = dict(low=low, high=high, low_open=low_open, high_open=high_open,
                choices=choices, unit=unit, doc=doc, only_with=only_with or {})
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


def default_of(f: dataclasses.Field):
    """The default of a key, or REQUIRED."""
    return f.default_factory() if f.default_factory is not REQUIRED else f.default


# --- which keys apply to which case kind ----------------------------------------


def only(*names: str):  # the keys of a section that apply to a kind: these
    return lambda cls: tuple(f.name for f in dataclasses.fields(cls) if f.name in names)


def all_but(*names: str):  # all keys but these
    return lambda cls: tuple(f.name for f in dataclasses.fields(cls) if f.name not in names)


ALL = all_but()


#: Per case kind, the sections that apply to it and which of their keys; a section
#: that is not listed does not apply.  A new kind is one more entry.
KIND_KEYS: dict[str, dict] = {
    "homogeneous_shear": {
        "case": ALL, "material": ALL,
        "orientation": all_but("diffusivity"),
        "temperature": all_but("density_gradient_flux"),
        "flow": only("shear_rate", "nu"),
        "run": only("method", "t_end", "steady_tol", "max_wall_time", "max_steps"),
        "output": only("every", "progress", "flush_interval"),
    },
    "shear_cell": {
        "case": ALL, "material": ALL, "orientation": ALL, "temperature": ALL,
        "flow": all_but("shear_rate", "layer_depth", "start"), "grid": ALL, "boundaries": ALL,
        "gravity": ALL, "run": ALL, "output": ALL,
        "solver": all_but("vacuum_fields", "smoothing_upwind"),
    },
    "chute": {
        "case": ALL, "material": ALL, "orientation": ALL,
        "temperature": all_but("initial_tstar"),
        "flow": only("nu", "layer_depth", "start", "seed_amplitude", "seed_modes", "seed"),
        "grid": ALL, "boundaries": ALL, "gravity": ALL,
        "run": ALL, "output": ALL, "solver": ALL,
    },
}
CASE_KINDS = tuple(KIND_KEYS)


def applicable_keys(kind: str, section: str) -> tuple[str, ...]:
    """Names of the keys of ``section`` (a :data:`LAYOUT` name) that apply to ``kind``."""
    keys = KIND_KEYS[kind].get(section)
    return () if keys is None else keys(LAYOUT[section])


def kinds_of(section: str, name: str) -> tuple[str, ...]:
    """The case kinds a key applies to."""
    return tuple(k for k in CASE_KINDS if name in applicable_keys(k, section))


# --- sections ---------------------------------------------------------------------


@dataclass(frozen=True)
class CaseSection:
    """What the case is."""

    kind: str = key(choices=CASE_KINDS, doc="which problem to solve")
    title: str = key("", doc="free text")


@dataclass(frozen=True)
class MaterialSection:
    """Grain properties (granular_fv.physics.material.Material)."""

    density: float = key(low=1e-3, high=1e5, unit="kg/m^3",
                         doc="particle density rho_p (foams to beyond tungsten; 1 for "
                             "nondimensional runs)")
    diameter: float = key(low=1e-7, high=1.0, unit="m",
                          doc="volume-equivalent diameter d_v (0.1 um to 1 m)")
    restitution: float = key(0.95, low=MIN_RESTITUTION, high=1.0,
                             doc="normal restitution e_n (>= 0.5: the Garzo-Dufty closures are "
                                 "for moderately inelastic grains)")
    aspect_ratio: float = key(0.0, low=-0.99, high=0.99,
                              doc="r_g = (l - d)/(l + d) (|r_g| <= 0.99: l/d or d/l up to "
                                  "199)")
    alpha: float = key(1.0, low=-10.0, high=1.0,
                       doc="stress-orientation parameter (Eq. 4, <= 1 by Eq. 7)")
    nu_c: float = key(0.67, low=0.4, high=1.0, low_open=True, high_open=True,
                      doc="critical volume fraction of g0")


@dataclass(frozen=True)
class OrientationSection:
    """Parameters and initial state of Eq. 10."""

    phi: float | str | list = key("fit", low=-1.0, high=1.0,
                                  doc='"fit" (the Fig. 2 form), a number, the form\'s '
                                      '[a1, a2, a3, a4] (8 numbers: prolate, then oblate), or a '
                                      'table: rows [r_g, phi] or [nu, r_g, phi] (homogeneous_shear '
                                      'only)')
    psi: float | str | list = key("fit", low=0.0, high=1e10,
                                  doc='"fit" (the Fig. 2 form), a number >= 0, the form\'s '
                                      '[b1, b2, b3] or [b1, b2, b3, b4] (b4: the factor 1 + b4 '
                                      '(1 - e^2)), or a table: rows [r_g, psi] or '
                                      '[nu, r_g, psi] (psi > 0); at most 1e10 at the case\'s '
                                      'nu and r_g')
    initial: list | str = key("isotropic",
                              doc='"isotropic", [Axx, Ayy, Axy, Axz, Ayz] or a 3x3 table '
                                  '(tr A = 1, A >= 0)')
    diffusivity: float = key(0.0, low=0.0, unit="m^2/s",
                             doc="orientational diffusion D_A in Eq. 10 (optional extension; "
                                 "0: off; at most 1 m^2/s)")
    shear_relaxation: float = key(0.0, low=0.0, high=100.0,
                                  doc="chi: the mean shear's kicks in the relaxation of Eq. 10, "
                                      "psi (T + chi d^2 gamma_dot^2)^(1/2)/d (0: off, the "
                                      "letter's psi T^(1/2)/d)")
    shear_relaxation_form: str = key("quadrature", choices=("quadrature", "additive"),
                                     doc='how the kicks add: "quadrature" or "additive", psi '
                                         '(T^(1/2) + chi d gamma_dot)/d')
    phi_caging: float = key(0.0, low=0.0, high=100.0,
                            doc="cage: the phi form's caging factor x^2/(x^2 + cage^2), x = "
                                "|r_g| nu g0 (0: off, the letter's phi(r_g); homogeneous_shear "
                                "only)")


@dataclass(frozen=True)
class TemperatureSection:
    """Granular temperature: evolved by the energy balance or prescribed."""

    mode: str = key("balance", choices=("balance", "prescribed"), doc="energy balance or fixed")
    tstar: float | None = key(None, low=1e-6, high=1e8,
                              doc="T/(d gamma_dot)^2 held in prescribed mode (shear cell: "
                                  "at the nominal U/H)")
    initial_tstar: float = key(1.0, low=1e-6, high=1e8,
                               doc="initial T/(d gamma_dot)^2 (balance mode)")
    density_gradient_flux: bool = key(False, doc="add the heat flux -rho_p d f5 T^(3/2) grad nu "
                                                 "(Garzo-Dufty; optional, off by default)")
    dissipation: str | list = key("sphere",
                                  doc='energy closure: "sphere" (Gamma of spheres), or [c, k, '
                                      'b_G, b_S, c_R, b_C, k_R, a_R, p_R, q_R, m_C]: Gamma times '
                                      'F = 1 + c |r_g|^k (1 - b_S S)/(1 + b_G G + s_G^4) + c_R '
                                      '|r_g|^k_R (1 + e)^2 s^p_R (1 - q_R s)/(1 - e^2 + a_R '
                                      '(1 + e)^2 s), s_G = b_C |r_g|^m_C G, s = 1/(1 + s_G^4), '
                                      'G = nu g0 (trailing ones default to k = 2, b_G = b_S = '
                                      'c_R = b_C = 0, k_R = 2, a_R = p_R = q_R = 0, m_C = 1)')
    correlation_length: str = key("none", choices=("none", "extended"),
                                  doc='"none" (standard kinetic theory) or "extended": Gamma '
                                      'divided by the correlation length L/d of extended kinetic '
                                      'theory (Berzi & Vescovi 2015)')


@dataclass(frozen=True)
class FlowSection:
    """Imposed flow."""

    shear_rate: float = key(100.0, low=1e-6, high=1e6, unit="1/s",
                            doc="imposed shear rate gamma_dot")
    nu: float = key(0.5, low=1e-3, high=1.0, high_open=True,
                    doc="volume fraction (shear cell: the mean), below material.nu_c")
    wall_speed: float = key(1.0, low=0.0, low_open=True, high=1e3, unit="m/s",
                            doc="U: the walls move at -U/2 (y = 0) and +U/2 (y = H); U/H in "
                                "[1e-6, 1e6] 1/s")
    initial_perturbation: float = key(0.0, low=0.0, high=0.5,
                                      doc="relative amplitude of the initial cosine "
                                          "perturbation of nu and T")
    seed_amplitude: float = key(0.0, low=0.0, high=0.2,
                                doc="2D: relative amplitude of the seeded perturbation of nu "
                                    "(random Fourier modes along x and y)")
    seed_modes: int = key(4, low=1, high=64, doc="2D: highest mode number of the seeded "
                                                 "perturbation, along x and along y")
    seed: int = key(1, low=0, high=2**31 - 1, doc="2D: seed of the perturbation's random "
                                                  "amplitudes and phases")
    start: str = key("bagnold", choices=("bagnold", "sliding", "rest"),
                     doc="chute: start from the local-balance (Bagnold) profile at the core "
                         "volume fraction of the slope, the same sliding on a "
                         "Johnson-Jackson base with the slip whose traction carries the "
                         "weight along the slope, or from rest")
    layer_depth: float = key(30.0, low=0.0, low_open=True, high=1e9, unit="d",
                             doc="chute: depth of the layer at rest, in particle diameters; "
                                 "its hold-up is rho_p nu layer_depth d (at most 1e9 d: "
                                 "grid.height <= 100 m over d >= 0.1 um)")


@dataclass(frozen=True)
class GridSection:
    """Mesh."""

    ny: int = key(200, low=1, high=100_000, doc="cells across the gap (y), at least 2")
    nx: int = key(1, low=1, high=4096, doc="cells along the flow (x): 1 for 1D, at least 4 "
                                           "for an x-periodic 2D mesh")
    length: float | None = key(None, low=0.0, low_open=True, high=100.0, unit="m",
                               doc="length L of the periodic box along x (2D: required)")
    height: float = key(0.02, low=0.0, low_open=True, high=100.0, unit="m",
                        doc="gap H, at least 2 particle diameters")


@dataclass(frozen=True)
class BoundarySection:
    """Conditions at one wall: ``[boundaries.bottom]`` (y = 0) or ``[boundaries.top]`` (y = H).

    The wall velocity is not a key: it is -U/2 at the bottom and +U/2 at the
    top, U = flow.wall_speed.  Physics of the conditions: docs/physics.md.
    """

    type: str = key("no_slip", choices=("no_slip", "free_slip", "johnson_jackson",
                                        "free_surface"),
                    doc="tangential velocity condition; free_surface: the top of a chute")
    specularity: float = key(0.5, low=0.0, high=1.0, doc="Johnson-Jackson phi_w",
                             only_with={"type": ("johnson_jackson",),
                                        "temperature": ("johnson_jackson",)})
    temperature: str = key("adiabatic", choices=("adiabatic", "fixed", "johnson_jackson"),
                           doc="energy condition")
    wall_temperature: float = key(1e-4, low=0.0, low_open=True, high=1e4, unit="m^2/s^2",
                                  doc="T at the wall", only_with={"temperature": ("fixed",)})
    wall_restitution: float = key(0.9, low=0.0, high=1.0, doc="Johnson-Jackson e_w",
                                  only_with={"temperature": ("johnson_jackson",)})
    orientation: str = key("zero_flux", choices=("zero_flux", "fixed"),
                           doc="A at the wall, with orientation.diffusivity > 0")
    wall_orientation: list | str = key("isotropic",
                                       doc='A at the wall: "isotropic", 5 components or a '
                                           '3x3 table', only_with={"orientation": ("fixed",)})

    def applies(self, name: str) -> bool:
        """Whether key ``name`` applies with this table's type, temperature and orientation."""
        cond = BOUNDARY_FIELDS[name].metadata["only_with"]
        return not cond or any(getattr(self, k) in values for k, values in cond.items())

    def orientation_components(self) -> np.ndarray:
        """A at a fixed-orientation wall as five components (Axx, Ayy, Axy, Axz, Ayz)."""
        return orientation_components(self.wall_orientation)


BOUNDARY_FIELDS = {f.name: f for f in dataclasses.fields(BoundarySection)}
BOUNDARY_SIDES = ("bottom", "top")
#: ``[walls]`` spells ``type`` as ``velocity``.
WALLS_ALIASES = {"velocity": "type"}

#: ``[walls]``: the shorthand for the same :class:`BoundarySection` at both sides.
WallsSection = dataclasses.make_dataclass(
    "WallsSection",
    [(next((w for w, b in WALLS_ALIASES.items() if b == f.name), f.name), f.type,
      field(default=f.default, metadata=f.metadata)) for f in dataclasses.fields(BoundarySection)],
    frozen=True)
WallsSection.__module__ = __name__
WallsSection.__doc__ = "The same wall conditions at both walls (velocity: the boundaries' type)."


@dataclass(frozen=True)
class Boundaries:
    """The conditions at the two walls."""

    bottom: BoundarySection = field(default_factory=BoundarySection)
    top: BoundarySection = field(default_factory=BoundarySection)


@dataclass(frozen=True)
class GravitySection:
    """Body force."""

    magnitude: float = key(0.0, low=0.0, high=1e4, unit="m/s^2", doc="|g| (up to about 1000 g)")
    incline_deg: float = key(0.0, low=-90.0, high=90.0, unit="deg",
                             doc="angle of the base from horizontal")


@dataclass(frozen=True)
class RunSection:
    """Time integration and stop criteria."""

    method: str = key("transient", choices=("transient", "steady"),
                      doc="time integration or direct steady solve")
    t_end: float = key(1.0, low=1e-9, high=1e12, unit="s", doc="end time")
    dt: float = key(1e-4, low=1e-12, unit="s", doc="first time step, at most run.t_end")
    dt_max: float = key(1.0, low=1e-12, unit="s", doc="largest time step")
    steady_tol: float = key(1e-9, low=0.0,
                            doc="stop when max |d field/dt| * t_scale / scale < this (0: never)")
    max_wall_time: float = key(3600.0, low=0.0, low_open=True, unit="s", doc="wall-time limit")
    max_steps: int = key(100000, low=1, high=10**9, doc="step limit")


@dataclass(frozen=True)
class OutputSection:
    """Snapshots."""

    every: float = key(0.01, low=0.0, low_open=True, unit="s",
                       doc="simulated time between snapshots (run.t_end / every <= 1e6 "
                           "snapshots)")
    progress: float = key(2.0, low=0.0, unit="s", doc="wall time between progress lines (0: off)")
    exact_times: bool = key(False, doc="shorten steps to land on output times")
    flush_interval: float = key(1.0, low=0.0, high=3600.0, unit="s",
                                doc="wall time a written snapshot may wait before it is "
                                    "flushed to disk with the next (0: each at once); a "
                                    "killed run loses at most this and one step")


@dataclass(frozen=True)
class SolverSection:
    """Nonlinear sweeps and the linear solver."""

    sweep_tol: float = key(1e-6, low=0.0, low_open=True,
                           doc="sweeps stop when the scaled update is below this and below "
                               "1% of the step's change")
    max_sweeps: int = key(12, low=1, high=1000, doc="sweeps per step before the step is cut")
    assembly: str = key("block", choices=("block", "terms"),
                        doc="matrix assembly: one block-assembled FiPy term (fast) or FiPy's "
                            "generic terms (the reference; same matrix, slower)")
    vacuum_fields: str = key("nu", choices=("nu", "all"),
                             doc="chute: what the sweep test leaves out in near-vacuum cells "
                                 "(nu <= 1e-4): their nu, or every field of them (then the "
                                 "steady test leaves them out too)")
    smoothing_upwind: str = key("velocity", choices=("velocity", "flux"),
                                doc="chute: the upwind nu that carries the pressure "
                                    "smoothing: from the cell v_y comes from, or from the "
                                    "cell the smoothing flux comes from (continuous where "
                                    "it changes sign)")
    smoothing_slopes: str = key("face_mean", choices=("face_mean", "cells"),
                                doc="the sweep matrix's slopes of the pressure smoothing's "
                                    "compact difference of p in nu and T: their face means, "
                                    "or each cell's own (Newton)")


#: The sections of a validated case, in order; "boundaries" holds one
#: :class:`BoundarySection` per side.
LAYOUT: dict[str, type] = dict(
    case=CaseSection, material=MaterialSection, orientation=OrientationSection,
    temperature=TemperatureSection, flow=FlowSection, grid=GridSection,
    boundaries=BoundarySection, gravity=GravitySection, run=RunSection, output=OutputSection,
    solver=SolverSection)

#: The sections whose keys are named ``section.key`` (in case files, ``--set`` and
#: studies): the layout with the ``[walls]`` shorthand in place of the per-side
#: ``[boundaries.bottom]`` / ``[boundaries.top]`` (named ``boundaries.SIDE.key``).
SECTIONS: dict[str, type] = {("walls" if s == "boundaries" else s):
                             (WallsSection if s == "boundaries" else c)
                             for s, c in LAYOUT.items()}


def orientation_problem(value) -> str | None:
    """Why an orientation key is not "isotropic", [Axx, Ayy, Axy, Axz, Ayz] or a 3x3 A (tr A
    = 1, positive semi-definite), or None."""
    if not isinstance(value, list):
        return None if value == "isotropic" else ('must be "isotropic", [Axx, Ayy, Axy, Axz, '
                                                  'Ayz] or a 3x3 table')
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        why = "not a list of numbers"
    else:
        why = (check_orientation(unpack_orientation(arr) if arr.shape == (5,) else arr,
                                 tol=1e-12) if arr.shape in ((5,), (3, 3)) else
               f"has shape {arr.shape}, expected 5 components or 3x3")
    return why and (f'{why}; must be "isotropic", [Axx, Ayy, Axy, Axz, Ayz] (A_zz = 1 - A_xx '
                    f'- A_yy) or a symmetric 3x3 table, with tr A = 1 and A positive '
                    f'semi-definite')


def orientation_components(value) -> np.ndarray:
    """Five components of an orientation key ("isotropic", 5 components or 3x3)."""
    if value == "isotropic":
        return ISOTROPIC.copy()
    arr = np.array(value, dtype=float)
    return pack_orientation(arr) if arr.shape == (3, 3) else arr
