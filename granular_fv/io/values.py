"""Checks of single case values and names: types, ranges, choices, spelling.

Every message names the file, the key, the value and what is allowed
(docs/user_guide.md, "Case keys").
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import types
import typing

from granular_fv.io.schema import SECTIONS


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


