"""Regenerate tests/data/reference_results.json: the bundled cases' final states.

The bundled cases' results are the product's memory.  This script runs every
bundled run case (``cases/*.toml`` except the study files) at its full size,
and the homogeneous case's direct steady solve,
in its own temporary directory, and stores for each

* the stop status, the number of steps and of nonlinear sweeps, and the final time;
* the final snapshot of every state field and of S, theta, p and tau.

``tests/test_reference_results.py`` reruns the cases and asserts the same
status, step and sweep counts, and final fields within 1e-10 relative.  Rerun
this script only when a change is meant to change the numbers, and say why in
the commit:

    python scripts/reference_results.py [--only NAME ...]

The 2D cases (``*_2d``) take minutes each; their checks are marked slow.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "data" / "reference_results.json"
#: Stored fields: the state and the derived quantities people plot.
STORED = ("nu", "vx", "vy", "T", "Axx", "Ayy", "Axy", "Axz", "Ayz", "dpdy", "S", "theta",
          "p", "tau")


#: Variants of a bundled case, by name: the case file and its overrides.
VARIANTS = {"homogeneous_shear_steady": ("homogeneous_shear", {"run.method": "steady"})}


def bundled_cases() -> dict[str, tuple[Path, dict]]:
    """Every bundled run case by name (no overrides), and the variants above."""
    cases = {p.stem: (p, {}) for p in sorted((ROOT / "cases").glob("*.toml"))
             if not p.stem.startswith("study_")}
    cases.update({name: (ROOT / "cases" / f"{stem}.toml", overrides)
                  for name, (stem, overrides) in VARIANTS.items()})
    return cases


def case_result(path: Path, overrides: dict) -> dict:
    """Run one bundled case (quietly) and return its record."""
    import granular_fv as gfv

    case = gfv.load_case(path, overrides)
    with tempfile.TemporaryDirectory() as tmp:
        result = gfv.run(case, Path(tmp) / "out.h5", quiet=True)
        ds = gfv.open_snapshots(result.path)
        last = ds.isel(time=-1)
        fields = {name: np.atleast_1d(last[name].values).tolist() for name in STORED}
        snapshots = int(ds.sizes["time"])
    return {"status": result.status, "steps": result.steps, "sweeps": result.sweeps,
            "time": result.time, "snapshots": snapshots, "fields": fields}


def main() -> int:
    """All bundled cases, or (``--only NAME ...``) those named, the others kept."""
    cases = bundled_cases()
    names = sys.argv[sys.argv.index("--only") + 1:] if "--only" in sys.argv else list(cases)
    unknown = sorted(set(names) - set(cases))
    if unknown:
        print(f"unknown cases {unknown}; bundled: {sorted(cases)}", file=sys.stderr)
        return 2
    records = json.loads(OUT.read_text())["cases"] if "--only" in sys.argv else {}
    records.update({name: case_result(*cases[name]) for name in names})
    records = {name: records[name] for name in cases if name in records}
    OUT.write_text(json.dumps({"generated_by": "scripts/reference_results.py",
                               "cases": records}, indent=1) + "\n")
    for name in names:
        r = records[name]
        print(f"{name}: {r['status']} at t = {r['time']:.6g} s, {r['steps']} steps, "
              f"{r['sweeps']} sweeps")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
