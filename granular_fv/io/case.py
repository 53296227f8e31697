"""Case files: TOML loaded and validated into typed, frozen sections.

One path serves the command line, the tests and the parameter studies:
:func:`load_case` (file + ``--set`` overrides) -> :func:`validate` -> :class:`Case`.
Unknown sections or keys, wrong types and out-of-range values raise
:class:`CaseError` naming the file, the key, the value and the allowed range.

Sections, always in this order: case, material, orientation, temperature,
flow, grid, walls, gravity, run, output, solver.  docs/user_guide.md lists
every key; ``granular-fv keys`` prints them.
"""

from __future__ import annotations

import dataclasses
import difflib
import json
import logging
import math
import tomllib
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from granular_fv.physics.material import Material
from granular_fv.physics.orientation import (
    FIT_RANGE_ASPECT,
    FIT_RANGE_NU,
    OrientationParameters,
    check_orientation,
)
from granular_fv.physics.tensors import ISOTROPIC, pack_orientation, unpack_orientation

log = logging.getLogger(__name__)

_REQUIRED = dataclasses.MISSING
CASE_KINDS = ("homogeneous_shear", "shear_cell")


class CaseError(ValueError):
    """An invalid case: the message names file, key, value and allowed range."""


def key(default: Any = _REQUIRED, *, low=None, high=None, low_open=False, high_open=False,
        choices=None, unit="", doc=""):
    """A case key: a dataclass field with its allowed range and documentation."""
    meta = dict(low=low, high=high, low_open=low_open, high_open=high_open,
                choices=choices, unit=unit, doc=doc)
    if isinstance(default, list):
        return field(default_factory=lambda: list(default), metadata=meta)
    return field(default=default, metadata=meta)


@dataclass(frozen=True)
class CaseSection:
    """What the case is."""

    kind: str = key(choices=CASE_KINDS, doc="which problem to solve")
    title: str = key("", doc="free text")


@dataclass(frozen=True)
class MaterialSection:
    """Grain properties (granular_fv.physics.material.Material)."""

    density: float = key(low=0.0, low_open=True, unit="kg/m^3", doc="particle density rho_p")
    diameter: float = key(low=0.0, low_open=True, unit="m", doc="volume-equivalent diameter d_v")
    restitution: float = key(0.95, low=0.0, high=1.0, low_open=True,
                             doc="normal restitution e_n")
    aspect_ratio: float = key(0.0, low=-1.0, high=1.0, low_open=True, high_open=True,
                              doc="r_g = (l - d)/(l + d)")
    alpha: float = key(1.0, high=1.0, doc="stress-orientation parameter (Eq. 4, <= 1 by Eq. 7)")
    nu_c: float = key(0.67, low=0.4, high=1.0, low_open=True, high_open=True,
                      doc="critical volume fraction of g0")


@dataclass(frozen=True)
class OrientationSection:
    """Parameters and initial state of Eq. 10."""

    phi: float | str = key("fit", low=-1.0, high=1.0, doc='"fit" (Fig. 2) or a number')
    psi: float | str = key("fit", low=0.0, doc='"fit" (Fig. 2) or a number >= 0')
    initial: list | str = key("isotropic",
                              doc='"isotropic", [Axx, Ayy, Axy, Axz, Ayz] or a 3x3 table '
                                  '(tr A = 1, A >= 0)')
    diffusivity: float = key(0.0, low=0.0, unit="m^2/s",
                             doc="orientational diffusion D_A in Eq. 10 (optional extension; "
                                 "0: off)")


@dataclass(frozen=True)
class TemperatureSection:
    """Granular temperature: evolved by the energy balance or prescribed."""

    mode: str = key("balance", choices=("balance", "prescribed"), doc="energy balance or fixed")
    tstar: float | None = key(None, low=0.0, low_open=True,
                              doc="T/(d gamma_dot)^2 held in prescribed mode (shear cell: "
                                  "at the nominal U/H)")
    initial_tstar: float = key(1.0, low=0.0, low_open=True,
                               doc="initial T/(d gamma_dot)^2 (balance mode)")
    density_gradient_flux: bool = key(False, doc="add the heat flux -rho_p d f5 T^(3/2) grad nu "
                                                 "(Garzo-Dufty; optional, off by default)")


@dataclass(frozen=True)
class FlowSection:
    """Imposed flow."""

    shear_rate: float = key(100.0, low=0.0, low_open=True, unit="1/s",
                            doc="gamma_dot (homogeneous shear); shear cell: set from wall_speed")
    nu: float = key(0.5, low=0.0, low_open=True, doc="volume fraction (shear cell: the mean)")
    wall_speed: float = key(1.0, low=0.0, low_open=True, unit="m/s",
                            doc="shear cell: walls move at -U/2 (y = 0) and +U/2 (y = H)")
    initial_perturbation: float = key(0.0, low=0.0, high=0.5,
                                      doc="shear cell: relative amplitude of the initial "
                                          "cosine perturbation of nu and T")


@dataclass(frozen=True)
class GridSection:
    """Mesh."""

    ny: int = key(200, low=1, doc="cells across the gap (y)")
    nx: int = key(1, low=1, doc="cells along the flow (x), 1 for 1D")
    height: float = key(0.02, low=0.0, low_open=True, unit="m", doc="gap H")
    length: float = key(0.02, low=0.0, low_open=True, unit="m", doc="periodic length (2D)")


@dataclass(frozen=True)
class WallsSection:
    """Wall conditions (SPEC section 3.5), the same at both walls."""

    velocity: str = key("no_slip", choices=("no_slip", "free_slip", "johnson_jackson"),
                        doc="tangential velocity condition")
    specularity: float = key(0.5, low=0.0, high=1.0, doc="Johnson-Jackson phi_w")
    temperature: str = key("adiabatic", choices=("adiabatic", "fixed", "johnson_jackson"),
                           doc="energy condition")
    wall_temperature: float = key(1e-4, low=0.0, low_open=True, unit="m^2/s^2",
                                  doc="T at the wall when temperature = \"fixed\"")
    wall_restitution: float = key(0.9, low=0.0, high=1.0, doc="Johnson-Jackson e_w")
    orientation: str = key("zero_flux", choices=("zero_flux", "fixed"),
                           doc="A at the walls, with orientation.diffusivity > 0")
    wall_orientation: list | str = key("isotropic",
                                       doc='A at the walls when orientation = "fixed": '
                                           '"isotropic", 5 components or a 3x3 table')


@dataclass(frozen=True)
class GravitySection:
    """Body force."""

    magnitude: float = key(0.0, low=0.0, unit="m/s^2", doc="|g|")
    incline_deg: float = key(0.0, low=-90.0, high=90.0, unit="deg",
                             doc="angle of the base from horizontal")


@dataclass(frozen=True)
class RunSection:
    """Time integration and stop criteria."""

    method: str = key("transient", choices=("transient", "steady"),
                      doc="homogeneous shear: time integration or direct steady solve")
    t_end: float = key(1.0, low=0.0, low_open=True, unit="s", doc="end time")
    dt: float = key(1e-4, low=0.0, low_open=True, unit="s", doc="first time step")
    dt_max: float = key(1.0, low=0.0, low_open=True, unit="s", doc="largest time step")
    steady_tol: float = key(1e-9, low=0.0,
                            doc="stop when max |d field/dt| * t_scale / scale < this (0: never)")
    max_wall_time: float = key(3600.0, low=0.0, low_open=True, unit="s", doc="wall-time limit")
    max_steps: int = key(100000, low=1, doc="step limit")


@dataclass(frozen=True)
class OutputSection:
    """Snapshots."""

    every: float = key(0.01, low=0.0, low_open=True, unit="s",
                       doc="simulated time between snapshots")
    progress: float = key(2.0, low=0.0, unit="s", doc="wall time between progress lines (0: off)")
    exact_times: bool = key(False, doc="engine cases: shorten steps to land on output times")


@dataclass(frozen=True)
class SolverSection:
    """Nonlinear sweeps and the linear solver."""

    sweep_tol: float = key(1e-6, low=0.0, low_open=True,
                           doc="sweeps stop when the scaled update is below this and below "
                               "1% of the step's change")
    max_sweeps: int = key(12, low=1, doc="sweeps per step before the step is cut")
    assembly: str = key("block", choices=("block", "terms"),
                        doc="matrix assembly: one block-assembled FiPy term (fast) or FiPy's "
                            "generic terms (the reference; same matrix, slower)")


SECTIONS: dict[str, type] = {
    "case": CaseSection,
    "material": MaterialSection,
    "orientation": OrientationSection,
    "temperature": TemperatureSection,
    "flow": FlowSection,
    "grid": GridSection,
    "walls": WallsSection,
    "gravity": GravitySection,
    "run": RunSection,
    "output": OutputSection,
    "solver": SolverSection,
}


@dataclass(frozen=True)
class Case:
    """A validated case: one frozen section object per TOML section."""

    case: CaseSection
    material: MaterialSection
    orientation: OrientationSection
    temperature: TemperatureSection
    flow: FlowSection
    grid: GridSection
    walls: WallsSection
    gravity: GravitySection
    run: RunSection
    output: OutputSection
    solver: SolverSection
    source: str = "<case>"  # where the case came from, for messages

    @property
    def kind(self) -> str:
        return self.case.kind

    def to_dict(self) -> dict[str, dict[str, Any]]:
        """The full validated case (defaults filled in) as plain data."""
        return {name: dataclasses.asdict(getattr(self, name)) for name in SECTIONS}

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), indent=1, sort_keys=False)

    def replace(self, overrides: dict[str, Any]) -> Case:
        """A new validated case with ``{"section.key": value}`` overrides."""
        raw = self.to_dict()
        apply_overrides(raw, overrides, source=self.source)
        return validate(raw, source=self.source)

    def material_model(self) -> Material:
        m = self.material
        return Material(m.density, m.diameter, m.restitution, m.aspect_ratio, m.alpha, m.nu_c)

    def orientation_model(self) -> OrientationParameters:
        o = self.orientation
        return OrientationParameters(
            phi=None if o.phi == "fit" else float(o.phi),
            psi=None if o.psi == "fit" else float(o.psi),
        )

    def initial_orientation(self) -> np.ndarray:
        """Initial A as five components."""
        return _orientation_components(self.orientation.initial)

    def wall_orientation(self) -> np.ndarray:
        """A at fixed-orientation walls as five components."""
        return _orientation_components(self.walls.wall_orientation)

    def shear_rate(self) -> float:
        """The imposed (homogeneous) or nominal (U/H, shear cell) shear rate [1/s]."""
        if self.kind == "shear_cell":
            return self.flow.wall_speed / self.grid.height
        return self.flow.shear_rate

    def __repr__(self) -> str:
        return f"Case({self.kind!r} from {self.source})"


# --- validation -------------------------------------------------------------


def _fmt_range(meta) -> str:
    if meta["choices"]:
        return "one of " + ", ".join(repr(c) for c in meta["choices"])
    lo, hi = meta["low"], meta["high"]
    if lo is None and hi is None:
        return "any value"
    left = "-inf" if lo is None else f"{lo:g}"
    right = "inf" if hi is None else f"{hi:g}"
    lb = "(" if lo is None or meta["low_open"] else "["
    rb = ")" if hi is None or meta["high_open"] else "]"
    return f"in {lb}{left}, {right}{rb}"


def _allowed_types(annotation) -> tuple:
    if isinstance(annotation, str):
        annotation = eval(annotation, {"list": list, "float": float, "str": str, "int": int,
                                       "bool": bool, "None": None})
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        return tuple(type(None) if a is None else a for a in typing.get_args(annotation))
    return (annotation,)


def _check_value(where: str, name: str, value, f: dataclasses.Field):
    meta = f.metadata
    allowed = _allowed_types(f.type)
    what = f"{where}: key {name} = {value!r}"
    if isinstance(value, bool):
        if bool not in allowed:
            raise CaseError(f"{what}: expected a number or string, not a boolean")
        return value
    if bool in allowed and not isinstance(value, bool):
        raise CaseError(f"{what}: expected true or false")
    if isinstance(value, str):
        if str not in allowed:
            raise CaseError(f"{what}: expected a number {_fmt_range(meta)}, got a string")
        if meta["choices"] and value not in meta["choices"]:
            close = difflib.get_close_matches(value, meta["choices"], n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise CaseError(f"{what}: must be {_fmt_range(meta)}{hint}")
        if not meta["choices"] and float in allowed and value != "fit":
            raise CaseError(f"{what}: must be \"fit\" or a number {_fmt_range(meta)}")
        return value
    if isinstance(value, list):
        if list not in allowed:
            raise CaseError(f"{what}: expected a single value, got a list")
        return value
    if value is None:
        if type(None) not in allowed:
            raise CaseError(f"{what}: a value is required")
        return None
    if isinstance(value, int) and int in allowed:
        number = value
    elif isinstance(value, (int, float)) and float in allowed:
        number = float(value)
    elif isinstance(value, float) and int in allowed:
        raise CaseError(f"{what}: expected a whole number {_fmt_range(meta)}")
    else:
        raise CaseError(f"{what}: expected {' or '.join(t.__name__ for t in allowed)}")
    if isinstance(number, float) and not math.isfinite(number):
        raise CaseError(f"{what}: must be finite, {_fmt_range(meta)}")
    lo, hi = meta["low"], meta["high"]
    bad_lo = lo is not None and (number < lo or (meta["low_open"] and number == lo))
    bad_hi = hi is not None and (number > hi or (meta["high_open"] and number == hi))
    if bad_lo or bad_hi:
        raise CaseError(f"{what}: must be {_fmt_range(meta)}")
    return number


def validate(raw: dict[str, Any], source: str = "<case>") -> Case:
    """Validate plain data (as read from TOML) into a :class:`Case`."""
    if not isinstance(raw, dict):
        raise CaseError(f"{source}: a case must be a table of sections")
    unknown = [s for s in raw if s not in SECTIONS]
    if unknown:
        close = difflib.get_close_matches(unknown[0], SECTIONS, n=1)
        hint = f" (did you mean [{close[0]}]?)" if close else ""
        raise CaseError(f"{source}: unknown section [{unknown[0]}]{hint}; "
                        f"allowed: {', '.join(SECTIONS)}")
    sections = {}
    for sname, cls in SECTIONS.items():
        table = raw.get(sname, {})
        if not isinstance(table, dict):
            raise CaseError(f"{source}: [{sname}] must be a table, got {table!r}")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        for k in table:
            if k not in fields:
                close = difflib.get_close_matches(k, fields, n=1)
                hint = f" (did you mean {sname}.{close[0]}?)" if close else ""
                raise CaseError(f"{source}: unknown key {sname}.{k}{hint}; "
                                f"allowed in [{sname}]: {', '.join(fields)}")
        values = {}
        for name, f in fields.items():
            full = f"{sname}.{name}"
            if name in table:
                values[name] = _check_value(source, full, table[name], f)
            elif f.default is _REQUIRED and f.default_factory is _REQUIRED:
                raise CaseError(f"{source}: missing required key {full} "
                                f"({f.metadata['doc']}, {_fmt_range(f.metadata)})")
        sections[sname] = cls(**values)
    case = Case(**sections, source=source)
    _cross_checks(case)
    return case


def _orientation_problem(init: list) -> str | None:
    """Why a list is not a valid initial A (five components or 3x3), or None."""
    try:
        arr = np.array(init, dtype=float)
    except (TypeError, ValueError):
        return "not a list of numbers"
    if arr.shape == (5,):
        arr = unpack_orientation(arr)
    elif arr.shape != (3, 3):
        return f"has shape {arr.shape}, expected 5 components or 3x3"
    return check_orientation(arr, tol=1e-12)


def _orientation_components(value) -> np.ndarray:
    """Five components of an orientation key ("isotropic", 5 components or 3x3)."""
    if value == "isotropic":
        return ISOTROPIC.copy()
    arr = np.array(value, dtype=float)
    return pack_orientation(arr) if arr.shape == (3, 3) else arr


def _check_orientation_key(src: str, name: str, value) -> None:
    if isinstance(value, list):
        why = _orientation_problem(value)
        if why:
            raise CaseError(f"{src}: key {name} = {value!r}: {why}; must be "
                            f"\"isotropic\", [Axx, Ayy, Axy, Axz, Ayz] (A_zz = 1 - A_xx - A_yy) "
                            f"or a symmetric 3x3 table, with tr A = 1 and A positive "
                            f"semi-definite")
    elif value != "isotropic":
        raise CaseError(f"{src}: key {name} = {value!r}: must be \"isotropic\", "
                        f"[Axx, Ayy, Axy, Axz, Ayz] or a 3x3 table")


def _cross_checks(c: Case) -> None:
    src = c.source
    if c.flow.nu >= c.material.nu_c:
        raise CaseError(f"{src}: key flow.nu = {c.flow.nu!r}: must be in (0, material.nu_c = "
                        f"{c.material.nu_c:g})")
    if c.temperature.mode == "prescribed" and c.temperature.tstar is None:
        raise CaseError(f"{src}: key temperature.tstar is required when temperature.mode = "
                        f"\"prescribed\" (a number in (0, inf))")
    if c.material.restitution == 1.0 and c.temperature.mode == "balance" \
            and c.kind == "homogeneous_shear" and c.run.method == "steady":
        raise CaseError(f"{src}: key material.restitution = 1.0: a steady sheared state needs "
                        f"dissipation, must be in (0, 1) with run.method = \"steady\"")
    for name, value in (("orientation.initial", c.orientation.initial),
                        ("walls.wall_orientation", c.walls.wall_orientation)):
        _check_orientation_key(src, name, value)
    if c.kind == "shear_cell" and c.grid.ny < 2:
        raise CaseError(f"{src}: key grid.ny = {c.grid.ny}: a shear cell needs at least two "
                        f"cells between its walls, must be in [2, inf)")
    if c.grid.nx != 1:
        raise CaseError(f"{src}: key grid.nx = {c.grid.nx}: 2D cases are not available yet, "
                        f"must be 1")
    if c.output.every > c.run.t_end:
        log.info("output.every > run.t_end: only the first and last states are written")
    r, nu = c.material.aspect_ratio, c.flow.nu
    if "fit" in (c.orientation.phi, c.orientation.psi):
        if not FIT_RANGE_ASPECT[0] <= r <= FIT_RANGE_ASPECT[1]:
            log.warning("%s: material.aspect_ratio = %g is outside the range of the phi/psi fits "
                        "%s", src, r, FIT_RANGE_ASPECT)
        if not FIT_RANGE_NU[0] <= nu <= FIT_RANGE_NU[1]:
            log.warning("%s: flow.nu = %g is outside the range of the psi fit %s",
                        src, nu, FIT_RANGE_NU)


# --- loading ----------------------------------------------------------------


def parse_override(text: str) -> tuple[str, Any]:
    """``"section.key=value"`` -> (``"section.key"``, value); value read as TOML."""
    if "=" not in text:
        raise CaseError(f"--set {text!r}: expected section.key=value")
    name, value = text.split("=", 1)
    name = name.strip()
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return name, parsed


def apply_overrides(raw: dict, overrides: dict[str, Any], source: str) -> None:
    """Put ``{"section.key": value}`` into raw case data (validated afterwards)."""
    for name, value in overrides.items():
        if name.count(".") != 1:
            raise CaseError(f"{source}: override {name!r}: expected section.key")
        section, k = name.split(".")
        if section not in SECTIONS:
            raise CaseError(f"{source}: override {name!r}: unknown section [{section}]; "
                            f"allowed: {', '.join(SECTIONS)}")
        raw.setdefault(section, {})[k] = value


def read_toml(path: Path, what: str = "case") -> dict:
    """Parse a TOML file; a missing or malformed file is a CaseError naming it."""
    try:
        return tomllib.loads(Path(path).read_text())
    except FileNotFoundError:
        raise CaseError(f"{path}: no such {what} file") from None
    except tomllib.TOMLDecodeError as err:
        raise CaseError(f"{path}: not valid TOML: {err}") from None


def load_case(path: str | Path, overrides: dict[str, Any] | list[str] | None = None) -> Case:
    """Read, override and validate a TOML case file."""
    path = Path(path)
    raw = read_toml(path)
    if isinstance(overrides, list):
        overrides = dict(parse_override(o) for o in overrides)
    apply_overrides(raw, overrides or {}, source=str(path))
    return validate(raw, source=str(path))


def case_from_json(text: str, source: str) -> Case:
    """The case stored in a snapshot file."""
    return validate(json.loads(text), source=source)


def describe_keys() -> str:
    """Every key with its default, range and meaning (for docs and ``granular-fv keys``)."""
    lines = []
    for sname, cls in SECTIONS.items():
        lines.append(f"[{sname}]")
        for f in dataclasses.fields(cls):
            m = f.metadata
            default = "required" if f.default is _REQUIRED and f.default_factory is _REQUIRED \
                else repr(f.default if f.default is not _REQUIRED else f.default_factory())
            unit = f" [{m['unit']}]" if m["unit"] else ""
            lines.append(f"  {f.name:22s} {default:14s} {_fmt_range(m):24s} {m['doc']}{unit}")
    return "\n".join(lines)
