"""Where the manufactured solution's errors come from: their response to each part of the
truncation error (docs/two_dimensional.md, "Verification").

On the 1D manufactured problem (the columns of the 2D one), the truncation error tau of the
discrete steady operator at the exact state q* (its residual there) drives the error, and
to first order in the error e = -M^-1 tau, M the steady Newton matrix with one mass row
replaced by the fixed total of nu (the exact-mass step).  Splitting tau into parts (the
pressure smoothing's share, the wall cells, the cells beside them, the interior, and the
interior by rows) gives each part's response; the script prints, per field and part, the
response's L1 norm, its observed orders and its share of the total L1 error (its mean
along the sign of the total error).  Runs in about 20 s:

    python scripts/mms_error_sources.py [--second-mode 2] [--fields Axz] [--cells 32 64 128 256]
"""

from __future__ import annotations

import argparse
import dataclasses

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from granular_fv.numerics.fields import A_ROWS, DPDY, FIELDS, NF, NU, TEMP, VX, VY
from granular_fv.verification.manufactured import SCALES, ManufacturedState, verification_engine

#: Rows of the interior truncation error whose responses are printed apart.
ROW_GROUPS = {"mass": [NU], "v_x": [VX], "v_y": [VY], "T": [TEMP], "A": list(range(NF))[A_ROWS],
              "G": [DPDY]}


def residual(engine, q: np.ndarray, smoothing: float | None = None):
    """(M, r): the steady Newton matrix at q and the residual r (NF, n) of the steady
    discrete operator there, with the pressure-smoothing coefficient ``smoothing``."""
    if smoothing is not None:
        engine.sweep_settings = dataclasses.replace(engine.sweep_settings, smoothing=smoothing)
        engine.context = dataclasses.replace(engine.context,
                                             sweep_settings=engine.sweep_settings)
    matrix, rhs, _ = engine.steady_system(q, 0.0)
    return matrix, (matrix @ q.reshape(-1) - rhs).reshape(NF, -1)


def truncation_parts(n: int, state: ManufacturedState):
    """(M, {part: tau_part (NF, n)}) at q* on n cells; the parts but "total" add up to it."""
    engine = verification_engine(n, state)
    q = engine.state.copy()
    matrix, tau = residual(engine, q)
    smoothing = tau - residual(verification_engine(n, state), q, smoothing=0.0)[1]
    rest = tau - smoothing
    wall = np.zeros(n, bool)
    wall[[0, -1]] = True
    beside = np.zeros(n, bool)
    beside[[1, -2]] = True
    inner = ~(wall | beside)
    parts = {"total": tau, "pressure smoothing": smoothing,
             "wall cells": np.where(wall, rest, 0.0),
             "cells beside them": np.where(beside, rest, 0.0)}
    for name, rows in ROW_GROUPS.items():
        part = np.zeros_like(tau)
        part[rows] = np.where(inner, rest[rows], 0.0)
        parts[f"interior, {name} rows"] = part
    return matrix, parts


def responses(n: int, state: ManufacturedState) -> dict[str, np.ndarray]:
    """Scaled error responses (9, n) -M^-1 tau_part / scale of every part."""
    matrix, parts = truncation_parts(n, state)
    m = sp.lil_matrix(matrix)
    m[NU * n, :] = 0.0
    m[NU * n, NU * n:(NU + 1) * n] = 1.0  # the total of nu is fixed
    lu = spla.splu(sp.csc_matrix(m))
    out = {}
    for name, tau in parts.items():
        tau = tau.copy()
        tau[NU, 0] = 0.0
        out[name] = -lu.solve(tau.reshape(-1)).reshape(NF, n)[:DPDY] / SCALES[:DPDY, None]
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--second-mode", type=int, default=2)
    parser.add_argument("--fields", nargs="+", default=["Axz"], choices=FIELDS)
    parser.add_argument("--cells", type=int, nargs="+", default=[32, 64, 128, 256])
    args = parser.parse_args()
    state = ManufacturedState(second_mode=args.second_mode)
    results = [responses(n, state) for n in args.cells]
    for name in args.fields:
        f = FIELDS.index(name)
        print(f"{name} (second mode {args.second_mode}), cells {args.cells}")
        for part in results[0]:
            l1 = np.array([np.abs(r[part][f]).mean() for r in results])
            share = [np.mean(r[part][f] * np.sign(r["total"][f])) / np.abs(r["total"][f]).mean()
                     for r in results]
            print(f"  {part:24s} L1 " + " ".join(f"{v:.2e}" for v in l1)
                  + " | orders " + " ".join(f"{v:.2f}" for v in np.log2(l1[:-1] / l1[1:]))
                  + " | share " + " ".join(f"{v:+.2f}" for v in share))


if __name__ == "__main__":
    main()
