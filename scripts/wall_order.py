"""Observed order of the engine's Johnson-Jackson wall closures in the shear cell.

Runs the finite-volume engine on plane Couette flow of spheres between
Johnson-Jackson walls (cases/shear_cell.toml with alpha = 0, r_g = 0,
e = 0.95, nu_c = 0.63, mean nu = 0.5, H = 0.05 m, U = 2.5 m/s, phi_w = 0.5,
e_w = 0.9) at 100, 200, 400 and 800 cells to its steady state, and compares
the wall shear stress, the wall slip v_w - U_w and the wall temperature that
the engine writes (``wall_shear_stress``, ``wall_slip_velocity``,
``wall_temperature`` at the last time) with the independent boundary-value
solution of tests/steady_reference.py (:func:`couette_reference`, solve_bvp
to 1e-10, which uses no part of the engine).  Prints the relative errors and
the observed orders log2(e_N / e_2N) and writes them as JSON:

    python scripts/wall_order.py [-o bench/results/wall_order.json] [--cells 100 200 400 800]

About 10 s on one core.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from steady_reference import couette_reference  # noqa: E402

import granular_fv  # noqa: E402
from granular_fv.physics.material import Material  # noqa: E402

CELLS = (100, 200, 400, 800)
MATERIAL = Material(density=2500.0, diameter=1e-3, restitution=0.95, aspect_ratio=0.0,
                    alpha=0.0, nu_c=0.63)
NU_MEAN, HEIGHT, WALL_SPEED, SPECULARITY, WALL_RESTITUTION = 0.5, 0.05, 2.5, 0.5, 0.9
#: engine wall variable -> reference key
QUANTITIES = {"wall_shear_stress": "tau", "wall_slip_velocity": "wall_slip",
              "wall_temperature": "wall_temperature"}


def overrides(cells: int, steady_tol: float | None) -> dict:
    """The check case as overrides of cases/shear_cell.toml."""
    m = MATERIAL
    out = {"material.density": m.density, "material.diameter": m.diameter,
           "material.aspect_ratio": m.aspect_ratio, "material.alpha": m.alpha,
           "material.restitution": m.restitution, "material.nu_c": m.nu_c,
           "flow.nu": NU_MEAN, "grid.height": HEIGHT, "flow.wall_speed": WALL_SPEED,
           "walls.velocity": "johnson_jackson", "walls.temperature": "johnson_jackson",
           "walls.specularity": SPECULARITY, "walls.wall_restitution": WALL_RESTITUTION,
           "grid.ny": cells}
    if steady_tol is not None:
        out["run.steady_tol"] = steady_tol
    return out


def engine_walls(cells: int, workdir: Path, steady_tol: float | None) -> dict:
    """The engine's steady wall quantities (bottom, top) at ``cells`` cells."""
    case = granular_fv.load_case(ROOT / "cases" / "shear_cell.toml", overrides(cells, steady_tol))
    path = workdir / f"wall_order_{cells}.h5"
    start = time.perf_counter()
    result = granular_fv.run(case, path, overwrite=True, quiet=True)
    wall_s = time.perf_counter() - start
    ds = granular_fv.open_snapshots(path)
    out = {name: ds[name].isel(time=-1).values.astype(float) for name in QUANTITIES}
    out["run"] = {"status": result.status, "time": result.time, "steps": result.steps,
                  "sweeps": result.sweeps, "wall_s": wall_s}
    ds.close()
    return out


def orders(errors) -> list[float]:
    e = np.asarray(errors, float)
    return np.log2(e[:-1] / e[1:]).tolist()


def main(argv=None) -> dict:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("-o", "--output", type=Path,
                        default=ROOT / "bench" / "results" / "wall_order.json")
    parser.add_argument("--cells", type=int, nargs="+", default=list(CELLS))
    parser.add_argument("--steady-tol", type=float, default=None,
                        help="run.steady_tol of the engine runs (default: the case file's)")
    args = parser.parse_args(argv)

    start = time.perf_counter()
    ref = couette_reference(MATERIAL, NU_MEAN, HEIGHT, WALL_SPEED, SPECULARITY,
                            WALL_RESTITUTION)
    ref_s = time.perf_counter() - start
    reference = {"tau": [ref["tau"]] * 2, "wall_slip": ref["wall_slip"].tolist(),
                 "wall_temperature": ref["wall_temperature"].tolist()}
    print(f"reference (solve_bvp, {ref['nodes']} nodes, {ref_s:.1f} s): tau = {ref['tau']:.12g} Pa,"
          f" slip = {ref['wall_slip'][0]:.12g} m/s, T_w = {ref['wall_temperature'][0]:.12g} "
          f"m^2/s^2, nu_w = {ref['wall_nu'][0]:.12g}, p = {ref['p']:.12g} Pa")

    runs, engine = [], {name: [] for name in QUANTITIES}
    errors = {name: [] for name in QUANTITIES}  # signed relative errors (bottom, top)
    with tempfile.TemporaryDirectory() as tmp:
        for n in args.cells:
            walls = engine_walls(n, Path(tmp), args.steady_tol)
            runs.append({"cells": n, **walls["run"]})
            for name, key in QUANTITIES.items():
                value = walls[name]
                engine[name].append(value.tolist())
                errors[name].append((value / np.asarray(reference[key]) - 1.0).tolist())
    worst = {name: np.max(np.abs(errors[name]), axis=1).tolist() for name in QUANTITIES}

    print(f"{'cells':>6} " + " ".join(f"{name:>20}" for name in QUANTITIES)
          + "   (max relative error over the two walls)")
    for k, n in enumerate(args.cells):
        print(f"{n:6d} " + " ".join(f"{worst[name][k]:20.3e}" for name in QUANTITIES))
    print("orders " + " ".join(
        f"{' '.join(f'{o:.2f}' for o in orders(worst[name])):>20}" for name in QUANTITIES))
    signs = {name: [int(np.sign(e[0])) for e in errors[name]] for name in QUANTITIES}
    print("sign of the bottom-wall error (engine - reference):", signs)

    result = {
        "description": "relative errors of the engine's steady wall quantities against the "
                       "solve_bvp reference (tests/steady_reference.py::couette_reference) in "
                       "the Johnson-Jackson Couette check case; orders = log2(e_N / e_2N)",
        "case": {"material": {"density": MATERIAL.density, "diameter": MATERIAL.diameter,
                              "restitution": MATERIAL.restitution,
                              "aspect_ratio": MATERIAL.aspect_ratio, "alpha": MATERIAL.alpha,
                              "nu_c": MATERIAL.nu_c},
                 "nu_mean": NU_MEAN, "height": HEIGHT, "wall_speed": WALL_SPEED,
                 "specularity": SPECULARITY, "wall_restitution": WALL_RESTITUTION,
                 "steady_tol": args.steady_tol},
        "reference": {**reference, "wall_nu": ref["wall_nu"].tolist(), "p": ref["p"],
                      "nodes": ref["nodes"], "max_residual": ref["max_residual"]},
        "cells": list(args.cells),
        "engine": engine,
        "relative_error": errors,
        "max_relative_error": worst,
        "order": {name: orders(worst[name]) for name in QUANTITIES},
        "runs": runs,
        "date": time.strftime("%Y-%m-%d"),
    }
    args.output.parent.mkdir(parents=True, exist_ok=True)
    args.output.write_text(json.dumps(result, indent=1) + "\n")
    print(f"wrote {args.output}")
    return result


if __name__ == "__main__":
    main()
