"""Case files: TOML loaded and validated into a :class:`Case` (sections: io/schema.py).

One path serves the command line, the tests and the studies: :func:`load_case`
(file + ``--set`` overrides) -> validation (:mod:`~.validation`) ->
:class:`Case`.  Keys are named ``section.key``, ``boundaries.SIDE.key`` (SIDE
bottom or top) or ``walls.key`` (both walls).  Unknown sections or keys, wrong
types, out-of-range values and user-written keys that do not apply (to the case
kind, or to a wall's conditions) raise :class:`CaseError` naming the file, the
key, the value and why.
"""

from __future__ import annotations

import dataclasses
import json
import tomllib
from pathlib import Path
from typing import Any

from granular_fv.io import schema
from granular_fv.io.schema import BOUNDARY_SIDES, CASE_KINDS, LAYOUT, SECTIONS  # noqa: F401
from granular_fv.io.validation import Case, _build, _Input, replace_case, validate  # noqa: F401
from granular_fv.io.values import CaseError, _fmt_range  # noqa: F401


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


def overrides_from_file(path: str | Path) -> dict[str, Any]:
    """The keys of a TOML fragment (sections and keys as in a case file, e.g. the
    parameters.toml written by ``granular-fv fit``) as ``{"section.key": value}``
    overrides, in the file's order (``granular-fv run CASE --set-file FILE``).  Unknown
    sections or keys are a CaseError naming the file."""
    raw = read_toml(Path(path), "parameter")
    _Input.read(raw, str(path))  # sections and key names checked, messages name the file
    out = {}
    for section, table in raw.items():
        for k, v in table.items():
            if section == "boundaries":
                out.update({f"boundaries.{k}.{bk}": bv for bk, bv in v.items()})
            else:
                out[f"{section}.{k}"] = v
    return out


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
    if isinstance(raw, dict) and isinstance(raw.get("grid"), dict):
        raw["grid"].pop("length", None)  # stored by older files, never used by a 1D case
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
