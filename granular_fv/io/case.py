"""Case files: TOML loaded and validated into a :class:`Case` (sections: io/schema.py).

One path serves the command line, the tests and the studies: :func:`load_case`
(file + ``--set`` overrides) -> validation -> :class:`Case`.  Keys are named
``section.key``, ``boundaries.SIDE.key`` (SIDE bottom or top) or ``walls.key``
(both walls).  Unknown sections or keys, wrong types, out-of-range values and
user-written keys that do not apply (to the case kind, or to a wall's conditions)
raise :class:`CaseError` naming the file, the key, the value and why.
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
from pathlib import Path
from typing import Any

from granular_fv.io import schema
from granular_fv.io.schema import BOUNDARY_SIDES, CASE_KINDS, LAYOUT, SECTIONS, Case
from granular_fv.physics.orientation import FIT_RANGE_ASPECT, FIT_RANGE_NU

log = logging.getLogger(__name__)


class CaseError(ValueError):
    """An invalid case: the message names file, key, value and allowed range."""


# --- values -----------------------------------------------------------------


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


# --- names ------------------------------------------------------------------


def _fields(cls) -> dict[str, dataclasses.Field]:
    return {f.name: f for f in dataclasses.fields(cls)}


def _check_name(src: str, what: str, kind: str, name: str, allowed, shown) -> None:
    """``name`` must be one of ``allowed`` (``shown(x)`` spells x in messages)."""
    if name not in allowed:
        close = difflib.get_close_matches(name, allowed, n=1)
        hint = f" (did you mean {shown(close[0])}?)" if close else ""
        raise CaseError(f"{src}: {what}unknown {kind} {shown(name)}{hint}; allowed: "
                        f"{', '.join(shown(a) for a in allowed)}")


def _check_section(src: str, what: str, section: str) -> None:
    _check_name(src, what, "section", section, [*SECTIONS, "boundaries"],
                lambda s: "[boundaries.bottom], [boundaries.top]" if s == "boundaries"
                else f"[{s}]")


def _table(src: str, name: str, value) -> dict:
    if isinstance(value, dict):
        return value
    raise CaseError(f"{src}: [{name}] must be a table, got {value!r}")


Key = tuple[str, ...]  # ("flow", "nu") or ("boundaries", "top", "type")


class _Input:
    """Unvalidated case data by key of the validated layout (``[walls]`` spread to both
    walls), with each key's name as the user gave it and whether the user wrote it."""

    def __init__(self, source: str):
        self.source = source
        self.values: dict[Key, Any] = {}
        self.names: dict[Key, str] = {}
        self.written: set[Key] = set()

    @classmethod
    def read(cls, raw, source: str, written: bool = True, overrides=None) -> _Input:
        """Raw data (a case file, or not ``written`` by the user: a stored case), then
        ``{name: value}`` overrides (written by the user)."""
        data = cls(source)
        if not isinstance(raw, dict):
            raise CaseError(f"{source}: a case must be a table of sections")
        if "walls" in raw and "boundaries" in raw:
            raise CaseError(f"{source}: both [walls] and [boundaries.*] are given; use one: "
                            f"[walls] sets the same conditions at both walls, "
                            f"[boundaries.bottom] and [boundaries.top] set each wall")
        for sname, table in raw.items():
            _check_section(source, "", sname)
            for k, v in _table(source, sname, table).items():
                if sname != "boundaries":
                    data.set(f"{sname}.{k}", v, written)
                    continue
                data.check_side(k, "")
                for bk, bv in _table(source, f"boundaries.{k}", v).items():
                    data.set(f"boundaries.{k}.{bk}", bv, written)
        for name, value in (overrides or {}).items():
            data.set(name, value, what=f"override {name!r}: ")
        return data

    def check_side(self, side: str, what: str) -> None:
        _check_name(self.source, what, "section", side, BOUNDARY_SIDES,
                    lambda s: f"[boundaries.{s}]")

    def set(self, name: str, value, written: bool = True, what: str = "") -> None:
        """Set ``section.key``, ``boundaries.SIDE.key`` or ``walls.key`` (both walls)."""
        src, parts = self.source, str(name).split(".")
        depth = 3 if parts[0] == "boundaries" else 2
        form = "boundaries.SIDE.key (SIDE bottom or top)" if depth == 3 else "section.key"
        if len(parts) < depth:
            raise CaseError(f"{src}: {what or repr(name) + ': '}expected {form}")
        _check_section(src, what, parts[0])
        if depth == 3:
            self.check_side(parts[1], what)
        if len(parts) > depth:
            raise CaseError(f"{src}: {what or repr(name) + ': '}{'.'.join(parts[:depth])} is "
                            f"a key, not a table; expected {form}")
        label, k = ".".join(parts[:-1]), parts[-1]
        cls = schema.BoundarySection if depth == 3 else SECTIONS[parts[0]]
        if k not in _fields(cls):
            close = difflib.get_close_matches(k, _fields(cls), n=1)
            hint = f" (did you mean {label}.{close[0]}?)" if close else ""
            raise CaseError(f"{src}: {what}unknown key {name}{hint}; allowed in [{label}]: "
                            f"{', '.join(_fields(cls))}")
        paths = ([("boundaries", side, schema.WALLS_ALIASES.get(k, k)) for side in BOUNDARY_SIDES]
                 if parts[0] == "walls" else [tuple(parts)])
        for path in paths:
            self.values[path], self.names[path] = value, name
            (self.written.add if written else self.written.discard)(path)

    def name(self, path: Key, like: str) -> str:
        """``path`` in a message: the user's name for it, or a name shaped like ``like``."""
        if path in self.names:
            return self.names[path]
        prefix, k = like.rsplit(".", 1)[0], path[-1]
        if prefix == "walls":
            k = next((w for w, b in schema.WALLS_ALIASES.items() if b == k), k)
        return f"{prefix}.{k}"


# --- validation -------------------------------------------------------------


def _build(data: _Input) -> Case:
    """Validate values, applicability (to the kind, to each wall's conditions: a key that
    does not apply is an error if the user wrote it, else dropped), then cross-checks."""
    src, kind_field = data.source, _fields(schema.CaseSection)["kind"]
    if ("case", "kind") not in data.values:
        raise CaseError(f"{src}: missing required key case.kind (which problem to solve, "
                        f"{_fmt_range(kind_field.metadata)})")
    kind = _check_value(src, data.names["case", "kind"], data.values["case", "kind"], kind_field)
    tables: dict[str, dict] = {s: {} for s in LAYOUT if s != "boundaries"}
    sides: dict[str, dict] = {side: {} for side in BOUNDARY_SIDES}
    for path, value in data.values.items():
        name, section, k = data.names[path], path[0], path[-1]
        if k not in schema.applicable_keys(kind, section):
            if path in data.written:
                kinds = ", ".join(repr(x) for x in schema.kinds_of(section, k))
                raise CaseError(f"{src}: key {name} does not apply to case kind {kind!r}; it "
                                f"applies to {kinds}")
            continue
        target = sides[path[1]] if section == "boundaries" else tables[section]
        target[k] = _check_value(src, name, value, _fields(LAYOUT[section])[k])
    for section, table in tables.items():
        for f in dataclasses.fields(LAYOUT[section]):
            if not (schema.default_of(f) is not schema.REQUIRED or f.name in table
                    or f.name not in schema.applicable_keys(kind, section)):
                raise CaseError(f"{src}: missing required key {section}.{f.name} "
                                f"({f.metadata['doc']}, {_fmt_range(f.metadata)})")
    walls = {side: _boundary(data, side, sides[side]) for side in BOUNDARY_SIDES}
    case = Case(**{s: LAYOUT[s](**table) for s, table in tables.items()},
                boundaries=schema.Boundaries(**walls), source=src)
    _cross_checks(case, data)
    return case


def _boundary(data: _Input, side: str, values: dict) -> schema.BoundarySection:
    """One wall, without the keys that do not apply with its conditions."""
    wall = schema.BoundarySection(**values)
    for k in [k for k in values if not wall.applies(k)]:
        path = ("boundaries", side, k)
        if path not in data.written:
            del values[k]
            continue
        name, cond = data.names[path], schema.BOUNDARY_FIELDS[k].metadata["only_with"]
        need = " or ".join(f"{data.name(('boundaries', side, c), name)} = {json.dumps(v)}"
                           for c, allowed in cond.items() for v in allowed)
        now = ", ".join(f"{data.name(('boundaries', side, c), name)} = "
                        f"{json.dumps(getattr(wall, c))}" for c in cond)
        raise CaseError(f"{data.source}: key {name} applies only with {need}; here {now}, so "
                        f"{name} = {values[k]!r} would have no effect")
    return schema.BoundarySection(**values)


def _check_orientation_key(src: str, name: str, value) -> None:
    why = schema.orientation_problem(value)
    if why:
        raise CaseError(f"{src}: key {name} = {value!r}: {why}")


def _cross_checks(c: Case, data: _Input) -> None:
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
    _check_orientation_key(src, "orientation.initial", c.orientation.initial)
    for side in BOUNDARY_SIDES:
        name = f"boundaries.{side}.wall_orientation"
        _check_orientation_key(src, data.name(("boundaries", side, "wall_orientation"), name),
                               c.boundary(side).wall_orientation)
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


def validate(raw: dict[str, Any], source: str = "<case>") -> Case:
    """Validate plain data (as read from TOML: every key written by the user) into a Case."""
    return _build(_Input.read(raw, source))


def replace_case(case: Case, overrides: dict[str, Any]) -> Case:
    """:meth:`Case.replace`: only the overrides count as written by the user."""
    return _build(_Input.read(case.to_dict(), case.source, False, overrides))


def parse_override(text: str) -> tuple[str, Any]:
    """``"section.key=value"`` (also ``boundaries.SIDE.key=value``) -> (name, value); the
    value is read as TOML, or taken as a string if it is not valid TOML."""
    if "=" not in text:
        raise CaseError(f"--set {text!r}: expected section.key=value")
    name, value = text.split("=", 1)
    try:
        parsed = tomllib.loads(f"v = {value.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        parsed = value.strip()
    return name.strip(), parsed


def apply_overrides(raw: dict, overrides: dict[str, Any], source: str) -> None:
    """Put ``{"section.key": value}`` overrides (also ``boundaries.SIDE.key``, and
    ``walls.key`` for both walls) into raw case data (validated afterwards)."""
    _Input.read(raw, source, overrides=overrides)  # the names and the tables on their paths
    for name, value in overrides.items():
        parts = name.split(".")
        if parts[0] == "boundaries" and "walls" in raw:  # the shorthand, spelled per side
            walls = raw.pop("walls")
            raw["boundaries"] = {side: {schema.WALLS_ALIASES.get(k, k): v
                                        for k, v in walls.items()} for side in BOUNDARY_SIDES}
        paths = ([["boundaries", side, schema.WALLS_ALIASES.get(parts[1], parts[1])]
                  for side in BOUNDARY_SIDES] if parts[0] == "walls" and "boundaries" in raw
                 else [parts])
        for path in paths:
            table = raw
            for part in path[:-1]:
                table = table.setdefault(part, {})
            table[path[-1]] = value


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
    if isinstance(overrides, list):
        overrides = dict(parse_override(o) for o in overrides)
    return _build(_Input.read(read_toml(Path(path)), str(path), overrides=overrides))


def case_from_json(text: str, source: str) -> Case:
    """The case stored in a snapshot file, also in the layout with one ``walls`` section of
    older files; stored keys that do not apply are dropped, not rejected."""
    try:
        raw = json.loads(text)
    except json.JSONDecodeError as err:
        raise CaseError(f"{source}: the stored case is not valid JSON: {err}") from None
    return _build(_Input.read(raw, source, written=False))


def describe_keys() -> str:
    """Every key with its default, range, case kinds and meaning (``granular-fv keys``)."""
    lines = [f"  {'key':22s} {'default':14s} {'case kinds':18s} {'allowed':24s} meaning   "
             f"(case kinds: all = {', '.join(CASE_KINDS)})"]
    for sname, cls in LAYOUT.items():
        lines.append("[boundaries.bottom] (y = 0) and [boundaries.top] (y = H); [walls]: both, "
                     "with velocity for type" if sname == "boundaries" else f"[{sname}]")
        for f in dataclasses.fields(cls):
            m = f.metadata
            default = schema.default_of(f)
            default = "required" if default is schema.REQUIRED else repr(default)
            unit = f" [{m['unit']}]" if m["unit"] else ""
            when = " or ".join(f"{c} = {json.dumps(v)}" for c, allowed in m["only_with"].items()
                               for v in allowed)
            kinds = schema.kinds_of(sname, f.name)
            kinds = "all" if kinds == CASE_KINDS else ", ".join(kinds)
            lines.append(f"  {f.name:22s} {default:14s} {kinds:18s} {_fmt_range(m):24s} "
                         f"{m['doc']}{unit}" + (f" (only with {when})" if when else ""))
    return "\n".join(lines)
