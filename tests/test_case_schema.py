"""The case schema: per-side boundaries and the [walls] shorthand, keys per case kind,
nested --set names, and stored cases written before per-side boundaries."""

import dataclasses
import json

import pytest
from helpers import CASES, cli_inprocess

from granular_fv.io import schema
from granular_fv.io.case import (
    CaseError,
    apply_overrides,
    case_from_json,
    describe_keys,
    load_case,
    parse_override,
    read_toml,
    validate,
)
from granular_fv.workflows.study import load_study

SHEAR_CELL = CASES / "shear_cell.toml"
ADIABATIC = CASES / "shear_cell_adiabatic.toml"
HOMOGENEOUS = CASES / "homogeneous_shear.toml"
CHUTE = CASES / "chute.toml"

#: Which keys apply to each case kind (docs/user_guide.md), written out independently of
#: the table in granular_fv.io.schema.
EXPECTED_KEYS = {
    "homogeneous_shear": {
        "case": {"kind", "title"},
        "material": {"density", "diameter", "restitution", "aspect_ratio", "alpha", "nu_c"},
        "orientation": {"phi", "psi", "initial", "shear_relaxation", "shear_relaxation_form",
                        "phi_caging"},
        "temperature": {"mode", "tstar", "initial_tstar", "dissipation", "correlation_length"},
        "flow": {"shear_rate", "nu"},
        "run": {"method", "t_end", "steady_tol", "max_wall_time", "max_steps"},
        "output": {"every", "progress", "flush_interval"},
    },
    "shear_cell": {
        "case": {"kind", "title"},
        "material": {"density", "diameter", "restitution", "aspect_ratio", "alpha", "nu_c"},
        "orientation": {"phi", "psi", "initial", "diffusivity", "shear_relaxation",
                        "shear_relaxation_form", "phi_caging"},
        "temperature": {"mode", "tstar", "initial_tstar", "density_gradient_flux",
                        "dissipation", "correlation_length"},
        "flow": {"nu", "wall_speed", "initial_perturbation", "seed_amplitude", "seed_modes",
                 "seed"},
        "grid": {"ny", "nx", "length", "height"},
        "boundaries": {"type", "specularity", "temperature", "wall_temperature",
                       "wall_restitution", "orientation", "wall_orientation"},
        "gravity": {"magnitude", "incline_deg"},
        "run": {"method", "t_end", "dt", "dt_max", "steady_tol", "max_wall_time", "max_steps"},
        "output": {"every", "progress", "exact_times", "flush_interval"},
        "solver": {"sweep_tol", "max_sweeps", "assembly", "smoothing_slopes"},
    },
    "chute": {
        "case": {"kind", "title"},
        "material": {"density", "diameter", "restitution", "aspect_ratio", "alpha", "nu_c"},
        "orientation": {"phi", "psi", "initial", "diffusivity", "shear_relaxation",
                        "shear_relaxation_form", "phi_caging"},
        "temperature": {"mode", "tstar", "density_gradient_flux", "dissipation",
                        "correlation_length"},
        "flow": {"nu", "layer_depth", "start", "seed_amplitude", "seed_modes", "seed"},
        "grid": {"ny", "nx", "length", "height"},
        "boundaries": {"type", "specularity", "temperature", "wall_temperature",
                       "wall_restitution", "orientation", "wall_orientation"},
        "gravity": {"magnitude", "incline_deg"},
        "run": {"method", "t_end", "dt", "dt_max", "steady_tol", "max_wall_time", "max_steps"},
        "output": {"every", "progress", "exact_times", "flush_interval"},
        "solver": {"sweep_tol", "max_sweeps", "assembly", "vacuum_fields", "smoothing_upwind",
                   "smoothing_slopes"},
    },
}
BASE = {"homogeneous_shear": HOMOGENEOUS, "shear_cell": SHEAR_CELL, "chute": CHUTE}


def same(a, b):
    """Two cases equal up to where they came from."""
    return dataclasses.replace(a, source="") == dataclasses.replace(b, source="")


def key_names(section, key):
    """The names a user can give one key of the layout."""
    if section != "boundaries":
        return [f"{section}.{key}"]
    alias = {v: k for k, v in schema.WALLS_ALIASES.items()}.get(key, key)
    return [f"boundaries.bottom.{key}", f"boundaries.top.{key}", f"walls.{alias}"]


def all_keys():
    return [(s, f.name, schema.default_of(f)) for s, cls in schema.LAYOUT.items()
            for f in dataclasses.fields(cls)]


# --- per-side boundaries and the [walls] shorthand -------------------------------


def walls_file(tmp_path, walls_table, path=SHEAR_CELL):
    """``path`` with its [boundaries.*] tables replaced by one [walls] table."""
    text = path.read_text()
    start, end = text.index("[boundaries.bottom]"), text.index("[run]")
    out = tmp_path / f"walls_{path.name}"
    out.write_text(text[:start] + walls_table + "\n" + text[end:])
    return out


@pytest.mark.parametrize("path, table", [
    (SHEAR_CELL, '[walls]\nvelocity = "johnson_jackson"\nspecularity = 0.5\n'
                 'temperature = "johnson_jackson"\nwall_restitution = 0.9\n'),
    (ADIABATIC, '[walls]\nvelocity = "no_slip"\ntemperature = "adiabatic"\n'),
])
def test_per_side_boundaries_equal_the_walls_shorthand(tmp_path, path, table):
    per_side = load_case(path)
    shorthand = load_case(walls_file(tmp_path, table, path))
    assert "[walls]" not in path.read_text()
    assert same(per_side, shorthand)
    assert per_side.to_dict() == shorthand.to_dict()
    assert "walls" not in per_side.to_dict() and set(per_side.to_dict()["boundaries"]) == {
        "bottom", "top"}


def test_bundled_boundaries():
    jj = load_case(SHEAR_CELL)
    for side in ("bottom", "top"):
        b = jj.boundary(side)
        assert (b.type, b.specularity, b.temperature, b.wall_restitution) == (
            "johnson_jackson", 0.5, "johnson_jackson", 0.9)
        assert list(jj.boundary_orientation(side)) == pytest.approx([1 / 3, 1 / 3, 0, 0, 0])
    b = load_case(ADIABATIC).boundary("top")
    assert (b.type, b.temperature, b.orientation) == ("no_slip", "adiabatic", "zero_flux")
    with pytest.raises(ValueError, match="bottom, top"):
        jj.boundary("left")


def test_sides_differ_and_reach_the_engine(tmp_path):
    from granular_fv.problems.shear_cell import walls_from_case

    case = load_case(ADIABATIC, ['boundaries.top.type = "free_slip"',
                                  'boundaries.top.temperature = "fixed"',
                                  "boundaries.top.wall_temperature = 2e-3",
                                  'boundaries.bottom.orientation = "fixed"',
                                  "boundaries.bottom.wall_orientation = "
                                  "[[0.5, 0.1, 0], [0.1, 0.3, 0], [0, 0, 0.2]]"])
    top, bottom = case.boundary("top"), case.boundary("bottom")
    assert (top.type, top.temperature, top.wall_temperature) == ("free_slip", "fixed", 2e-3)
    assert (bottom.type, bottom.temperature) == ("no_slip", "adiabatic")
    assert list(case.boundary_orientation("bottom")) == pytest.approx([0.5, 0.3, 0.1, 0, 0])
    assert case.to_dict()["boundaries"]["top"] == {
        "type": "free_slip", "temperature": "fixed", "wall_temperature": 2e-3,
        "orientation": "zero_flux"}
    wb, wt = walls_from_case(case)
    assert (wb.velocity, wb.wall_velocity, wb.temperature) == ("no_slip", -1.0, "adiabatic")
    assert wb.orientation == "fixed" and wt.orientation == "zero_flux"
    assert wb.wall_orientation == pytest.approx((0.5, 0.3, 0.1, 0, 0))
    assert (wt.velocity, wt.wall_velocity, wt.temperature, wt.wall_temperature) == (
        "free_slip", 1.0, "fixed", 2e-3)
    assert same(case_from_json(case.to_json(), "stored"), case)


def test_walls_override_sets_both_sides():
    for case in (load_case(SHEAR_CELL, ["walls.specularity=0.1"]),
                 load_case(SHEAR_CELL).replace({"walls.specularity": 0.1})):
        assert case.boundary("bottom").specularity == case.boundary("top").specularity == 0.1
    case = load_case(ADIABATIC, {"walls.velocity": "free_slip"})
    assert case.boundary("bottom").type == case.boundary("top").type == "free_slip"


def test_study_varying_walls_keys_sets_both_sides():
    study = load_study(CASES / "study_shear_cell.toml")
    assert len(study.points) == 30
    for point in study.points:
        phi = point.values["walls.specularity"]
        for side in ("bottom", "top"):
            b = point.case.boundary(side)
            assert (b.type, b.temperature, b.specularity) == (
                "johnson_jackson", "johnson_jackson", phi)


def test_walls_and_boundaries_together_rejected(tmp_path):
    text = SHEAR_CELL.read_text().replace("[run]", '[walls]\nvelocity = "no_slip"\n\n[run]')
    both = tmp_path / "both.toml"
    both.write_text(text)
    with pytest.raises(CaseError, match=r"both\.toml: both \[walls\] and \[boundaries.*use one"):
        load_case(both)
    res = cli_inprocess("run", both, "-o", tmp_path / "x.h5")
    assert res.returncode == 2 and "use one" in res.stderr
    assert not (tmp_path / "x.h5").exists()


def test_per_side_override_of_a_walls_file(tmp_path):
    path = walls_file(tmp_path, '[walls]\nvelocity = "johnson_jackson"\n'
                                'temperature = "johnson_jackson"\n')
    case = load_case(path, ["boundaries.top.type=no_slip"])
    assert case.boundary("top").type == "no_slip"
    assert case.boundary("bottom").type == "johnson_jackson"


# --- keys that do not apply ---------------------------------------------------


def test_kind_table_is_the_documented_one():
    for kind, sections in EXPECTED_KEYS.items():
        got = {s: set(schema.applicable_keys(kind, s)) for s in schema.LAYOUT}
        assert {s: k for s, k in got.items() if k} == sections


INAPPLICABLE = [(kind, name, default) for kind in schema.CASE_KINDS
                for section, key, default in all_keys()
                if key not in EXPECTED_KEYS[kind].get(section, ())
                for name in key_names(section, key)]


@pytest.mark.parametrize("kind, name, value", INAPPLICABLE,
                         ids=[f"{k}-{n}" for k, n, _ in INAPPLICABLE])
def test_key_of_another_kind_rejected(kind, name, value):
    """Even at its default value, a key the user writes is rejected if it does not apply."""
    path = BASE[kind]
    with pytest.raises(CaseError) as err:
        load_case(path, {name: value})
    assert str(err.value).startswith(f"{path}: key {name} does not apply to case kind "
                                     f"{kind!r}")
    toml = read_toml(path)
    apply_overrides(toml, {name: value}, str(path))  # as if written in the file
    assert name.split(".")[0] in toml
    with pytest.raises(CaseError, match=f"key {name} does not apply to case kind {kind!r}"):
        validate(toml, str(path))


APPLICABLE = [(kind, section, key, default) for kind in schema.CASE_KINDS
              for section, key, default in all_keys()
              if key in EXPECTED_KEYS[kind].get(section, ()) and default is not schema.REQUIRED
              and (section, key) != ("temperature", "tstar")
              # a chute's walls are the shear cell's (tested there); it needs gravity and
              # room above the layer (tests/test_chute.py), which the defaults do not give
              and not (kind == "chute" and (section == "boundaries" or (section, key) in (
                  ("grid", "height"), ("gravity", "magnitude"))))]


@pytest.mark.parametrize("kind, section, key, value", APPLICABLE,
                         ids=[f"{k}-{s}.{n}" for k, s, n, _ in APPLICABLE])
def test_key_of_its_kind_accepted(kind, section, key, value):
    overrides, path = {}, BASE[kind]
    if section == "boundaries":  # at a no-slip adiabatic wall, with the condition it needs
        path = ADIABATIC
        for cond, allowed in schema.BOUNDARY_FIELDS[key].metadata["only_with"].items():
            overrides[f"boundaries.top.{cond}"] = allowed[0]
            break
    overrides[f"boundaries.top.{key}" if section == "boundaries" else f"{section}.{key}"] = value
    case = load_case(path, overrides)
    assert case.kind == kind
    got = case.boundary("top") if section == "boundaries" else getattr(case, section)
    assert getattr(got, key) == value


@pytest.mark.parametrize("path, overrides, message", [
    (ADIABATIC, {"boundaries.top.wall_restitution": 0.8},
     'key boundaries.top.wall_restitution applies only with boundaries.top.temperature = '
     '"johnson_jackson"; here boundaries.top.temperature = "adiabatic"'),
    (ADIABATIC, {"boundaries.bottom.specularity": 0.2},
     'key boundaries.bottom.specularity applies only with boundaries.bottom.type = '
     '"johnson_jackson" or boundaries.bottom.temperature = "johnson_jackson"'),
    (ADIABATIC, {"walls.specularity": 0.2}, "key walls.specularity applies only with"),
    (SHEAR_CELL, {"boundaries.top.wall_temperature": 1e-3},
     'key boundaries.top.wall_temperature applies only with boundaries.top.temperature = '
     '"fixed"; here boundaries.top.temperature = "johnson_jackson"'),
    (SHEAR_CELL, {"walls.wall_orientation": "isotropic"},
     'key walls.wall_orientation applies only with walls.orientation = "fixed"'),
    (SHEAR_CELL, {"walls.temperature": "adiabatic", "walls.velocity": "no_slip"},
     'key boundaries.bottom.specularity applies only with walls.velocity = "johnson_jackson"'),
])
def test_key_not_applying_to_the_wall_conditions_rejected(path, overrides, message):
    with pytest.raises(CaseError) as err:
        load_case(path, overrides)
    assert str(err.value).startswith(f"{path}: ") and message in str(err.value)


def test_wall_keys_accepted_with_their_conditions():
    case = load_case(ADIABATIC, {"boundaries.top.type": "johnson_jackson",
                                 "boundaries.top.specularity": 0.2})
    assert case.boundary("top").specularity == 0.2 and case.boundary("bottom").specularity == 0.5
    case = load_case(ADIABATIC, {"walls.temperature": "johnson_jackson",
                                 "walls.specularity": 0.3, "walls.wall_restitution": 0.7})
    assert (case.boundary("bottom").specularity, case.boundary("top").wall_restitution) == (
        0.3, 0.7)
    # stored keys that no longer apply are dropped, not rejected
    case = load_case(SHEAR_CELL).replace({"walls.temperature": "fixed",
                                          "walls.wall_temperature": 1e-3})
    assert "wall_restitution" not in case.to_dict()["boundaries"]["top"]
    assert case.boundary("top").wall_temperature == 1e-3


def test_replace_to_another_kind_drops_stored_keys():
    cell = load_case(SHEAR_CELL)
    hom = cell.replace({"case.kind": "homogeneous_shear", "flow.shear_rate": cell.shear_rate()})
    assert hom.kind == "homogeneous_shear" and hom.flow.shear_rate == 100.0
    assert set(hom.to_dict()) == set(EXPECTED_KEYS["homogeneous_shear"])
    assert set(hom.to_dict()["flow"]) == {"shear_rate", "nu"}


# --- nested --set names -------------------------------------------------------


def test_nested_override_through_parse_and_apply():
    name, value = parse_override(" boundaries.top.type = free_slip")
    assert (name, value) == ("boundaries.top.type", "free_slip")
    raw = read_toml(SHEAR_CELL)
    apply_overrides(raw, {name: value, "walls.wall_restitution": 0.8}, str(SHEAR_CELL))
    assert raw["boundaries"]["top"]["type"] == "free_slip"
    assert raw["boundaries"]["bottom"]["wall_restitution"] == 0.8
    case = validate(raw, str(SHEAR_CELL))
    assert case.boundary("top").type == "free_slip"
    assert case.boundary("bottom").type == "johnson_jackson"
    assert case.boundary("top").wall_restitution == 0.8
    res = cli_inprocess("run", SHEAR_CELL, "-o", "unused.h5", "--set", "boundaries.top.type=x")
    assert res.returncode == 2 and "boundaries.top.type = 'x'" in res.stderr


@pytest.mark.parametrize("name, message", [
    ("grid.ny.x", "grid.ny is a key, not a table"),
    ("walls.specularity.x", "walls.specularity is a key, not a table"),
    ("boundaries.top.type.x", "boundaries.top.type is a key, not a table"),
    ("boundaries.top", "expected boundaries.SIDE.key"),
    ("boundaries.middle.type", r"unknown section \[boundaries.middle\]"),
    ("grid", "expected section.key"),
    ("gird.ny", r"did you mean \[grid\]"),
    ("boundaries.top.typ", "did you mean boundaries.top.type"),
])
def test_bad_override_names_are_case_errors(name, message):
    with pytest.raises(CaseError, match=message):
        load_case(SHEAR_CELL, {name: 1})
    raw = read_toml(SHEAR_CELL)
    with pytest.raises(CaseError, match=message):
        apply_overrides(raw, {name: 1}, "s.toml")


def test_override_through_a_value_in_the_raw_data():
    raw = {"case": {"kind": "shear_cell"}, "material": {"density": 1.0, "diameter": 1e-3},
           "boundaries": {"top": "no_slip"}}
    with pytest.raises(CaseError, match=r"\[boundaries.top\] must be a table"):
        apply_overrides(raw, {"boundaries.top.type": "free_slip"}, "r")


# --- stored cases -------------------------------------------------------------


#: ``Case.to_dict()`` of cases/shear_cell.toml as written before per-side boundaries:
#: every key of every section, the walls in one "walls" section.
OLD_SHEAR_CELL = {
    "case": {"kind": "shear_cell",
             "title": "shear cell, Johnson-Jackson walls, prolate cylinders"},
    "material": {"density": 2500.0, "diameter": 0.001, "restitution": 0.95,
                 "aspect_ratio": 0.6, "alpha": 1.0, "nu_c": 0.67},
    "orientation": {"phi": "fit", "psi": "fit", "initial": "isotropic", "diffusivity": 0.0},
    "temperature": {"mode": "balance", "tstar": None, "initial_tstar": 1.5,
                    "density_gradient_flux": False},
    "flow": {"shear_rate": 100.0, "nu": 0.5, "wall_speed": 2.0, "initial_perturbation": 0.0},
    "grid": {"ny": 200, "nx": 1, "height": 0.02, "length": 0.02},
    "walls": {"velocity": "johnson_jackson", "specularity": 0.5,
              "temperature": "johnson_jackson", "wall_temperature": 0.0001,
              "wall_restitution": 0.9, "orientation": "zero_flux",
              "wall_orientation": "isotropic"},
    "gravity": {"magnitude": 0.0, "incline_deg": 0.0},
    "run": {"method": "transient", "t_end": 1000.0, "dt": 0.0001, "dt_max": 100.0,
            "steady_tol": 1e-10, "max_wall_time": 3600.0, "max_steps": 100000},
    "output": {"every": 0.5, "progress": 2.0, "exact_times": False, "flush_interval": 1.0},
    "solver": {"sweep_tol": 1e-06, "max_sweeps": 12, "assembly": "block"},
}


def test_old_layout_json_loads():
    old = case_from_json(json.dumps(OLD_SHEAR_CELL), "old.h5")
    now = load_case(SHEAR_CELL)
    assert same(old, now) and old.to_dict() == now.to_dict()  # what a restart compares
    assert old.source == "old.h5"
    # a homogeneous case stored with every key of every section (all at defaults)
    stored = json.loads(json.dumps(OLD_SHEAR_CELL))
    stored["case"] = {"kind": "homogeneous_shear", "title": ""}
    stored["walls"] = {"velocity": "no_slip", "specularity": 0.5, "temperature": "adiabatic",
                       "wall_temperature": 0.0001, "wall_restitution": 0.9,
                       "orientation": "zero_flux", "wall_orientation": "isotropic"}
    hom = case_from_json(json.dumps(stored), "old_hom.h5")
    assert hom.kind == "homogeneous_shear" and hom.flow.shear_rate == 100.0
    assert set(hom.to_dict()) == set(EXPECTED_KEYS["homogeneous_shear"])
    with pytest.raises(CaseError, match="old.h5: the stored case is not valid JSON"):
        case_from_json("{", "old.h5")


@pytest.mark.parametrize("path", [SHEAR_CELL, ADIABATIC, HOMOGENEOUS])
def test_to_dict_round_trip_and_applicable_keys_only(path):
    case = load_case(path)
    data = case.to_dict()
    kind = case.kind
    assert {s: set(t) for s, t in data.items() if s != "boundaries"} == {
        s: k for s, k in EXPECTED_KEYS[kind].items() if s != "boundaries"}
    assert ("boundaries" in data) == (kind == "shear_cell")
    assert same(case_from_json(case.to_json(), "stored"), case)
    assert same(validate(data, "again"), case)


# --- the key listing ----------------------------------------------------------


def test_keys_lists_boundaries_and_kinds():
    text = describe_keys()
    assert "[boundaries.bottom]" in text and "[boundaries.top]" in text and "[walls]" in text
    lines = {line.split()[0]: line for line in text.splitlines() if line.startswith("  ")}
    assert "homogeneous_shear" in lines["shear_rate"] and "shear_cell" not in lines["shear_rate"]
    assert "shear_cell" in lines["ny"] and "homogeneous_shear" not in lines["ny"]
    assert " all " in lines["density"]
    assert 'only with temperature = "johnson_jackson"' in lines["wall_restitution"]
    res = cli_inprocess("keys")
    assert res.returncode == 0 and res.stdout == text + "\n"
