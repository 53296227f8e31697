"""Cost of one coupled sweep: one vector CellVariable versus nine scalars coupled with ``&``.

The engine solves its nine fields as one FiPy ``CellVariable`` with
``elementshape=(9,)``.  The alternative FiPy offers is nine scalar
CellVariables whose equations are coupled with ``&``.  Both give the same
matrix (field-major unknowns, ``row = field * cells + cell``) and the same
solution; this benchmark measures what each costs per sweep in FiPy 4.0.3 with
the scipy ``LinearLUSolver`` (``granular_fv.numerics.fipy_terms.linear_solver()``).

Representative system, on ``Grid1D`` with 100, 200, 800 and 3200 cells, dt = 1e-3:

* diagonal ``TransientTerm`` (coefficient ``(9,)`` per cell);
* dense 9 x 9 implicit source, ``FullyImplicitSourceTerm`` (``(9, 9)`` per cell);
* diffusion: nine diagonal entries and four cross couplings (FaceVariable ``(9, 9)``);
* central convection, ``CoupledCentralConvectionTerm`` (FaceVariable ``(1, 9, 9)``):
  one velocity term in equation 0 and one coupling ``d/dx(c u_2)`` in equation 1;
* explicit source (``(9,)`` per cell);
* one value constraint (field 1, left face), as the engine constrains wall values.

In the ``&`` form each non-zero (i, j) block is its own term with a scalar
coefficient: 81 source terms, 13 diffusion terms, 2 convection terms, 9
transient terms and 9 explicit sources.

Timed per sweep, best of several repeats (the machine is shared; the minimum
is the least noisy estimate), after a warm-up sweep that builds FiPy's lazy
variable graph:

* ``vector sweep``: ``setValue`` on every coefficient variable, then ``eq.sweep``;
* ``& sweep``: the same for the ``&``-coupled equation (so ``setValue`` on
  every scalar coefficient variable);
* ``assembly``: ``setValue`` and ``eq._prepareLinearSystem`` of the vector form
  (building the matrix and RHS without solving);
* ``splu``: bare ``scipy.sparse.linalg.splu(A).solve(b)`` of the matrix the
  vector form assembles (no scaling, no refinement) -- the floor of any sweep.

The coefficients alternate between two random sets from sweep to sweep, so
every sweep assembles and solves a new system.  The ``&`` variant at the
largest mesh is skipped when its cost, extrapolated linearly in the number of
cells from the previous mesh, exceeds ``AMPERSAND_BUDGET_S``.

Before timing, both forms start from the same state with the same
coefficients and do one sweep; the maximum absolute differences of their
matrices, right-hand sides and solutions are printed and stored.

BLAS runs single-threaded unless ``OPENBLAS_NUM_THREADS`` / ``OMP_NUM_THREADS``
are set: the vector form's (9, 9) coefficient products go through
``numpy.tensordot``, and two BLAS threads on a shared two-core machine made
the vector sweep two to three times slower and very noisy.  The setting used
is stored with the results.

Writes bench/results/coupling.json.  Takes under a minute on two cores.

    python bench/bench_coupling.py
"""

from __future__ import annotations

import datetime
import os
import time
from pathlib import Path

os.environ.setdefault("FIPY_SOLVERS", "scipy")
for _threads in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_threads, "1")  # before numpy is imported; see the docstring

import fipy  # noqa: E402
import numpy as np  # noqa: E402
import scipy.sparse.linalg as spla  # noqa: E402
from common import best_time, machine, write_results  # noqa: E402

from granular_fv.numerics.fipy_terms import (  # noqa: E402
    CoupledCentralConvectionTerm,
    FullyImplicitSourceTerm,
    linear_solver,
)

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "coupling.json"
NF = 9
CELLS = (100, 200, 800, 3200)
DT = 1e-3
REPEAT_VECTOR = 7
REPEAT_AMPERSAND = 4
AMPERSAND_BUDGET_S = 60.0
CROSS_DIFFUSION = ((0, 1), (1, 0), (2, 3), (4, 5))
CONSTRAINED_FIELD = 1
SEED = 2024


# -- coefficients ---------------------------------------------------------------

def coefficient_set(cells: int, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Random coefficients of the representative system.

    Index order: equation i, field j, then cell or face.
    """
    faces = cells + 1
    diffusion = np.zeros((NF, NF, faces))
    for i in range(NF):
        diffusion[i, i] = 1e-2 * (1.0 + rng.uniform(size=faces))
    for i, j in CROSS_DIFFUSION:
        diffusion[i, j] = 1e-3 * rng.uniform(size=faces)
    convection = np.zeros((NF, NF, faces))
    convection[0, 0] = 0.5 * (1.0 + 0.1 * rng.uniform(size=faces))  # velocity
    convection[1, 2] = 0.2 * rng.uniform(size=faces)                # d/dx(c u_2) in equation 1
    return {
        "transient": 1.0 + rng.uniform(size=(NF, cells)),
        "source": rng.uniform(-1.0, 1.0, (NF, NF, cells)) - 5.0 * np.eye(NF)[..., None],
        "diffusion": diffusion,
        "convection": convection,
        "explicit": rng.uniform(size=(NF, cells)),
    }


def coefficient_sets(cells: int) -> tuple[list[dict[str, np.ndarray]], np.ndarray]:
    """Two coefficient sets (alternated sweep by sweep) and an initial state (NF, cells)."""
    rng = np.random.default_rng(SEED)
    sets = [coefficient_set(cells, rng), coefficient_set(cells, rng)]
    return sets, rng.uniform(size=(NF, cells))


# -- the two formulations ---------------------------------------------------------

class VectorSystem:
    """One CellVariable with elementshape (9,) and one equation with (9, 9) coefficients."""

    def __init__(self, cells: int, initial: np.ndarray):
        self.mesh = fipy.Grid1D(nx=cells, Lx=1.0)
        self.var = fipy.CellVariable(mesh=self.mesh, elementshape=(NF,), value=initial,
                                     hasOld=True)
        mask = np.zeros((NF, self.mesh.numberOfFaces), bool)
        mask[CONSTRAINED_FIELD] = self.mesh.facesLeft.value
        self.var.constrain(1.0, where=mask)
        self.transient = fipy.CellVariable(mesh=self.mesh, elementshape=(NF,), value=1.0)
        self.source = fipy.CellVariable(mesh=self.mesh, elementshape=(NF, NF), value=0.0)
        self.diffusion = fipy.FaceVariable(mesh=self.mesh, elementshape=(NF, NF), value=0.0)
        self.convection = fipy.FaceVariable(mesh=self.mesh, elementshape=(1, NF, NF), value=0.0)
        self.explicit = fipy.CellVariable(mesh=self.mesh, elementshape=(NF,), value=0.0)
        self.equation = (fipy.TransientTerm(coeff=self.transient)
                         + CoupledCentralConvectionTerm(coeff=self.convection)
                         == fipy.DiffusionTerm(coeff=self.diffusion)
                         + FullyImplicitSourceTerm(coeff=self.source) + self.explicit)
        self.solver = linear_solver()

    def set_coefficients(self, coeff: dict[str, np.ndarray]) -> None:
        self.transient.setValue(coeff["transient"])
        self.source.setValue(coeff["source"])
        self.diffusion.setValue(coeff["diffusion"])
        self.convection.setValue(coeff["convection"][None])
        self.explicit.setValue(coeff["explicit"])

    def update_old(self) -> None:
        self.var.updateOld()

    def sweep(self) -> float:
        return float(self.equation.sweep(var=self.var, dt=DT, solver=self.solver))

    def linear_system(self):
        """The assembled (CSR matrix, RHS) of the current state, without solving."""
        solver = self.equation._prepareLinearSystem(var=self.var, solver=linear_solver(),
                                                    boundaryConditions=(), dt=DT)
        return solver.matrix.matrix, np.asarray(solver.RHSvector)

    def state(self) -> np.ndarray:
        return np.array(self.var.value)


class AmpersandSystem:
    """Nine scalar CellVariables; one equation per field, coupled with ``&``."""

    def __init__(self, cells: int, initial: np.ndarray, template: dict[str, np.ndarray]):
        self.mesh = fipy.Grid1D(nx=cells, Lx=1.0)
        mesh = self.mesh
        self.vars = [fipy.CellVariable(mesh=mesh, value=initial[i], hasOld=True)
                     for i in range(NF)]
        self.vars[CONSTRAINED_FIELD].constrain(1.0, where=mesh.facesLeft)
        # one scalar coefficient variable per non-zero (i, j) block of the template
        self.transient = [fipy.CellVariable(mesh=mesh, value=1.0) for _ in range(NF)]
        self.source = {(i, j): fipy.CellVariable(mesh=mesh, value=0.0)
                       for i in range(NF) for j in range(NF)}
        self.diffusion = {(i, j): fipy.FaceVariable(mesh=mesh, value=0.0)
                          for i in range(NF) for j in range(NF)
                          if np.any(template["diffusion"][i, j])}
        self.convection = {(i, j): fipy.FaceVariable(mesh=mesh, rank=1, value=0.0)
                           for i in range(NF) for j in range(NF)
                           if np.any(template["convection"][i, j])}
        self.explicit = [fipy.CellVariable(mesh=mesh, value=0.0) for _ in range(NF)]
        equations = [self._field_equation(i) for i in range(NF)]
        self.equation = equations[0]
        for eq in equations[1:]:
            self.equation = self.equation & eq
        self.solver = linear_solver()

    def _field_equation(self, i: int):
        v = self.vars
        lhs = fipy.TransientTerm(coeff=self.transient[i], var=v[i])
        for (row, j), c in self.convection.items():
            if row == i:
                lhs = lhs + CoupledCentralConvectionTerm(coeff=c, var=v[j])
        rhs = self.explicit[i]
        for (row, j), d in self.diffusion.items():
            if row == i:
                rhs = rhs + fipy.DiffusionTerm(coeff=d, var=v[j])
        for j in range(NF):
            rhs = rhs + FullyImplicitSourceTerm(coeff=self.source[i, j], var=v[j])
        return lhs == rhs

    def set_coefficients(self, coeff: dict[str, np.ndarray]) -> None:
        for i in range(NF):
            self.transient[i].setValue(coeff["transient"][i])
            self.explicit[i].setValue(coeff["explicit"][i])
        for (i, j), r in self.source.items():
            r.setValue(coeff["source"][i, j])
        for (i, j), d in self.diffusion.items():
            d.setValue(coeff["diffusion"][i, j])
        for (i, j), c in self.convection.items():
            c.setValue(coeff["convection"][i, j][None])

    def update_old(self) -> None:
        for v in self.vars:
            v.updateOld()

    def sweep(self) -> float:
        return float(self.equation.sweep(dt=DT, solver=self.solver))

    def linear_system(self):
        solver = self.equation._prepareLinearSystem(var=None, solver=linear_solver(),
                                                    boundaryConditions=(), dt=DT)
        return solver.matrix.matrix, np.asarray(solver.RHSvector)

    def state(self) -> np.ndarray:
        return np.array([v.value for v in self.vars])


# -- measurements -----------------------------------------------------------------

def timed_sweeps(system, sets: list[dict[str, np.ndarray]], repeat: int) -> float:
    """Best wall time [s] of setValue on all coefficients + one sweep; the sets alternate."""
    counter = iter(range(1, 10**9))

    def one_sweep():
        system.set_coefficients(sets[next(counter) % 2])
        system.sweep()

    return best_time(one_sweep, repeat)


def compare_forms(vector: VectorSystem, ampersand: AmpersandSystem,
                  coeff: dict[str, np.ndarray]) -> dict:
    """Max abs differences of matrix, RHS and solution after one sweep from the same state."""
    for system in (vector, ampersand):
        system.set_coefficients(coeff)
        system.update_old()
    a_vec, b_vec = vector.linear_system()
    a_amp, b_amp = ampersand.linear_system()
    vector.sweep()
    ampersand.sweep()
    x_vec, x_amp = vector.state(), ampersand.state()
    return {"matrix": float(abs(a_vec - a_amp).max()),
            "rhs": float(np.max(np.abs(b_vec - b_amp))),
            "solution": float(np.max(np.abs(x_vec - x_amp))),
            "solution_max_abs": float(np.max(np.abs(x_vec)))}


def fipy_solution(vector: VectorSystem) -> np.ndarray:
    """FiPy's solution of the system currently assembled (one sweep from the same state)."""
    saved = vector.state()
    vector.sweep()
    x = vector.state().ravel()
    vector.var.setValue(saved)
    return x


def measure_mesh(cells: int, run_ampersand: bool) -> dict:
    sets, initial = coefficient_sets(cells)
    vector = VectorSystem(cells, initial)
    row = {"cells": cells, "unknowns": NF * cells}
    ampersand = None
    if run_ampersand:
        start = time.perf_counter()
        ampersand = AmpersandSystem(cells, initial, sets[0])
        row["ampersand_terms"] = (2 * NF + len(ampersand.source) + len(ampersand.diffusion)
                                  + len(ampersand.convection))
        row["max_abs_difference"] = compare_forms(vector, ampersand, sets[0])  # also the warm-up
        row["ampersand_build_and_first_sweep_s"] = time.perf_counter() - start
    else:
        vector.set_coefficients(sets[0])
        vector.update_old()
        vector.sweep()  # warm-up

    # vector form: sweep, assembly only, bare splu of the same matrix
    row["vector_sweep_ms"] = 1e3 * timed_sweeps(vector, sets, REPEAT_VECTOR)
    row["lu_refinement_iterations"] = int(vector.solver.convergence.iterations)
    row["vector_assembly_ms"] = 1e3 * best_time(
        lambda: (vector.set_coefficients(sets[0]), vector.linear_system()), REPEAT_VECTOR)
    matrix, rhs = vector.linear_system()
    row["nnz"] = int(matrix.nnz)
    csc = matrix.tocsc()
    row["splu_ms"] = 1e3 * best_time(lambda: spla.splu(csc).solve(rhs), REPEAT_VECTOR)
    row["splu_matches_fipy"] = bool(np.allclose(
        spla.splu(csc).solve(rhs), fipy_solution(vector), rtol=1e-9, atol=1e-12))

    if ampersand is not None:
        start = time.perf_counter()
        row["ampersand_sweep_ms"] = 1e3 * timed_sweeps(ampersand, sets, REPEAT_AMPERSAND)
        row["ampersand_timing_s"] = time.perf_counter() - start
        row["ampersand_over_vector"] = row["ampersand_sweep_ms"] / row["vector_sweep_ms"]
    row["vector_over_splu"] = row["vector_sweep_ms"] / row["splu_ms"]
    return row


def print_table(rows: list[dict]) -> None:
    head = (f"{'cells':>6} {'unknowns':>8} {'nnz':>8} {'vector sweep':>13} {'& sweep':>10} "
            f"{'&/vector':>8} {'assembly':>9} {'splu':>8} {'vector/splu':>11} "
            f"{'max|x_vec - x_&|':>17}")
    print(head)
    print("-" * len(head))
    for r in rows:
        timed = "ampersand_sweep_ms" in r
        amp = f"{r['ampersand_sweep_ms']:8.1f}ms" if timed else f"{'skipped':>10}"
        ratio = f"{r['ampersand_over_vector']:8.1f}" if timed else f"{'-':>8}"
        diff = f"{r['max_abs_difference']['solution']:17.1e}" if timed else f"{'-':>17}"
        print(f"{r['cells']:6d} {r['unknowns']:8d} {r['nnz']:8d} {r['vector_sweep_ms']:11.1f}ms "
              f"{amp} {ratio} {r['vector_assembly_ms']:7.1f}ms {r['splu_ms']:6.2f}ms "
              f"{r['vector_over_splu']:11.1f} {diff}")


def main() -> None:
    machine_at_start = machine()
    wall_start = time.perf_counter()
    rows, skipped = [], []
    projected = 0.0
    for cells in CELLS:
        run_ampersand = projected <= AMPERSAND_BUDGET_S
        if not run_ampersand:
            skipped.append({"cells": cells, "projected_s": projected,
                            "reason": f"& variant projected to take {projected:.0f} s "
                                      f"> {AMPERSAND_BUDGET_S:.0f} s"})
            print(f"cells={cells}: {skipped[-1]['reason']}, skipped")
        row = measure_mesh(cells, run_ampersand)
        rows.append(row)
        if run_ampersand:  # extrapolate build + warm-up + timing linearly to the next mesh
            spent = row["ampersand_build_and_first_sweep_s"] + row["ampersand_timing_s"]
            following = CELLS[CELLS.index(cells) + 1] if cells != CELLS[-1] else cells
            projected = spent * following / cells
        msg = f"cells={cells}: vector {row['vector_sweep_ms']:.1f} ms, splu {row['splu_ms']:.2f} ms"
        if run_ampersand:
            d = row["max_abs_difference"]
            msg += (f", & {row['ampersand_sweep_ms']:.1f} ms; max|vector - &|: matrix "
                    f"{d['matrix']:.1e}, rhs {d['rhs']:.1e}, solution {d['solution']:.1e}")
        print(msg, flush=True)
    total = time.perf_counter() - wall_start
    print()
    print_table(rows)
    print(f"\ntimes are per sweep, best of {REPEAT_VECTOR} (vector, assembly, splu) or "
          f"{REPEAT_AMPERSAND} (&); total run {total:.0f} s")

    result = {
        "command": "python bench/bench_coupling.py",
        "what": "wall time per coupled sweep: one vector CellVariable (elementshape=(9,)) vs "
                "nine scalar CellVariables coupled with &, and bare splu of the same matrix",
        "date": datetime.datetime.now().astimezone().isoformat(timespec="seconds"),
        "machine": machine_at_start,
        "system": {"fields": NF, "dt": DT, "mesh": "Grid1D, Lx = 1",
                   "terms": ["TransientTerm, diagonal (9,) per cell",
                             "FullyImplicitSourceTerm, dense (9, 9) per cell",
                             f"DiffusionTerm, FaceVariable (9, 9): diagonal + cross "
                             f"{[list(p) for p in CROSS_DIFFUSION]}",
                             "CoupledCentralConvectionTerm, FaceVariable (1, 9, 9): "
                             "entries (0, 0) and (1, 2)",
                             "explicit source, (9,) per cell"],
                   "constraint": f"value 1 on field {CONSTRAINED_FIELD} at the left face",
                   "solver": "granular_fv.numerics.fipy_terms.linear_solver(): LinearLUSolver, "
                             "tolerance 1e-12, criterion RHS, iterations 3",
                   "coefficients": f"two random sets (seed {SEED}), alternated sweep by "
                                   "sweep with setValue"},
        "timing": {"statistic": "minimum over repeats", "repeat_vector": REPEAT_VECTOR,
                   "repeat_ampersand": REPEAT_AMPERSAND,
                   "ampersand_budget_s": AMPERSAND_BUDGET_S,
                   "vector_sweep_ms": "setValue on all coefficient variables + eq.sweep",
                   "ampersand_sweep_ms": "the same for the &-coupled equation",
                   "vector_assembly_ms": "setValue + eq._prepareLinearSystem (no solve)",
                   "splu_ms": "scipy.sparse.linalg.splu(A.tocsc()).solve(b) of the vector "
                              "form's assembled matrix"},
        "ampersand_skipped": skipped,
        "total_run_s": total,
        "rows": rows,
    }
    write_results(OUT, result)


if __name__ == "__main__":
    main()
