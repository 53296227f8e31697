"""Linear solvers for the engine's coupled system on 2D x-periodic meshes.

The engine solves, per nonlinear sweep, one sparse system of 10 unknowns per
cell (nu, vx, vy, T, the five A components, G = dp/dy), assembled by
:class:`granular_fv.numerics.fipy_terms.BlockFiniteVolumeTerm`.  This script
builds representative systems with that term on ``fipy.PeriodicGrid2DLeftRight``
meshes (n x n square cells on H x H, H = 0.02 m, walls at y = 0 and H) and
times the alternatives to the engine's SuperLU:

* SciPy ``splu`` with the COLAMD (default) and MMD_AT_PLUS_A orderings;
* MKL PARDISO through pypardiso (1 and 2 threads; analysis + factorisation,
  numeric refactorisation and solve timed apart);
* GMRES preconditioned by the LU of the previous sweep's matrix (every
  coefficient changed by 2 %), with PARDISO and with SuperLU;
* SciPy GMRES and BiCGSTAB preconditioned with ``spilu`` (drop tolerance, fill
  factor and pivot threshold varied), also on the matrix left-scaled by the
  inverse of its 10x10 cell blocks (block-Jacobi scaling);
* pyamg (smoothed aggregation on the 10x10-block BSR matrix, and AIR) as a
  preconditioner for pyamg's GMRES;
* FiPy's scipy-suite solvers (LinearLUSolver as the engine calls it, GMRES,
  BiCGSTAB and CGS with FiPy's ILU preconditioner, PCG) on the same term;
* PETSc through petsc4py: LU (PETSc's own and MUMPS) and GMRES with ILU(0),
  ILU(1), point-block ILU(0) (BAIJ, 10x10 blocks), ASM, GAMG and hypre
  BoomerAMG, in 1 process and, under ``mpiexec``, in 2.  petsc4py is looked for
  in this Python and else in Debian's ``/usr/bin/python3``
  (``apt-get install python3-petsc4py python3-mpi4py``); the matrix then goes to
  a worker process under that Python (``--petsc-worker``: NumPy + petsc4py only).

Coefficients mimic the engine's (magnitudes from the 1D Johnson-Jackson cell
of ``cases/shear_cell.toml``, SI units; see ``coefficients``): the transient
m V/dt (rho_p nu for v, 1.5 rho_p nu for T, 1 for nu and A, 0 for G), dense
10x10 source blocks R (dissipation, relaxation of A, momentum couplings, with
a dense random fill), diffusion K with a symmetric positive part in v, T and
nu (the pressure smoothing) and non-symmetric couplings, central convection by
a shear flow vx = U (y/H - 1/2) with the pressure, stress and work couplings,
and the G row G - dp/dy = 0 (no transient).  Regimes: ``small``, dt = 1e-4 s
(the first step, diagonally dominant) and ``large``, dt = 100 s (the engine's
dt_max, near steady); ``large_upwind`` is ``large`` with first-order upwind
convection of A (a diagnostic: what makes the near-steady system hard).
The right-hand side is A x_ref for a random x_ref with the fields' magnitudes
(fixed seed), so the error against x_ref is reported too.

Every (size, regime, method) runs in a subprocess of its own (timeout per
case, peak memory from the kernel's high-water mark reset before the solve);
setup (factorisation / preconditioner) and solve are timed separately, best of
``--repeat`` (3 up to 64^2 cells, 1 above).  Iterative methods stop at a
relative residual 1e-10 of the system they solve (the scaled one where
scaled; at most 500 iterations, GMRES restarted every 50); the residual of the
original system is reported as well.  A method that fails or does not converge
is not run on the larger meshes, nor one predicted (cubic growth) to take more
than twice the case timeout.  Results are written after every case.

The measurements in docs/performance.md were made in parts, each under 10 minutes:

    python bench/bench_linear_solvers_2d.py --sizes 32 64 --repeat 2 \
        --skip MMD_AT_PLUS_A pyamg --timeout 120
    python bench/bench_linear_solvers_2d.py --sizes 128 --merge --methods splu reuse \
        --skip MMD_AT_PLUS_A "LU (pardiso)" --timeout 200
    python bench/bench_linear_solvers_2d.py --sizes 128 --merge \
        --methods pardiso reuse ilu petsc --skip "LU (splu)" --timeout 150
    python bench/bench_linear_solvers_2d.py --sizes 256 --merge --methods pardiso petsc \
        --only "MUMPS (np=1)" "GMRES + ILU(0) (np=1)" bjacobi "PARDISO (2" --timeout 200
    python bench/bench_linear_solvers_2d.py --sizes 32 --merge --methods splu amg \
        --only MMD_AT_PLUS_A pyamg --timeout 150
    python bench/bench_linear_solvers_2d.py --sizes 32 --merge --methods splu \
        --only MMD_AT_PLUS_A --repeat 1 --timeout 250
    python bench/bench_linear_solvers_2d.py --sizes 32 64 128 --regimes large_upwind \
        --merge --methods petsc --only "GMRES + ILU(0) (np=1)" "hypre BoomerAMG (np=1)" \
        "MUMPS (np=1)" "block ILU(0) (BAIJ 10) (np=1)" --timeout 150
    python bench/bench_linear_solvers_2d.py --sizes 128 --merge --methods fipy \
        --only LinearLUSolver --timeout 280

Writes bench/results/linear_solvers_2d.json (``--merge`` adds to it, replacing
rows of the same size, regime and method).
"""

from __future__ import annotations

import argparse
import datetime
import gc
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")
os.environ.setdefault("MKL_NUM_THREADS", "1")
os.environ.setdefault("FIPY_SOLVERS", "scipy")

import numpy as np  # noqa: E402

RTOL = 1e-10
MAXIT = 500
RESTART = 50


def petsc_worker(path: str, params_json: str) -> None:
    """PETSc KSP on the matrix saved in ``path`` (run by ``run_petsc``, under ``mpiexec``
    for more than one process).  Needs only NumPy, petsc4py and mpi4py, so that it can run
    under another Python than the project's (Debian's python3-petsc4py)."""
    import petsc4py

    petsc4py.init([])
    from petsc4py import PETSc

    params = json.loads(params_json)
    data = np.load(path)
    indptr, indices, values, b = data["indptr"], data["indices"], data["data"], data["b"]
    nf, repeat = int(data["nf"]), int(data["repeat"])
    comm = PETSc.COMM_WORLD
    size, n_cells = len(indptr) - 1, (len(indptr) - 1) // nf
    mine = np.array_split(np.arange(n_cells), comm.size)[comm.rank]
    r0, r1 = int(mine[0]) * nf, (int(mine[-1]) + 1) * nf  # contiguous strips of cells
    ip = indptr[r0:r1 + 1] - indptr[r0]
    M = PETSc.Mat().create(comm=comm)
    M.setSizes(((r1 - r0, size), (r1 - r0, size)), bsize=nf)
    M.setType("aij")
    M.setPreallocationCSR((ip.astype(PETSc.IntType),
                           indices[indptr[r0]:indptr[r1]].astype(PETSc.IntType),
                           values[indptr[r0]:indptr[r1]]))
    M.assemble()
    if params.get("mat", "aij") != "aij":  # e.g. BAIJ: 10x10 blocks, point-block ILU
        M = M.convert(params["mat"])
    bvec = M.createVecLeft()
    bvec.setArray(b[r0:r1])
    xvec = M.createVecRight()
    opts = PETSc.Options()
    for key, value in params.get("options", {}).items():
        opts[key] = value

    def rss(key):
        for line in open("/proc/self/status"):
            if line.startswith(key + ":"):
                return int(line.split()[1]) / 1024.0
        return float("nan")

    def best(func):  # as bench/common.py's best_time (which needs FiPy)
        times = []
        for _ in range(repeat):
            comm.tompi4py().Barrier()
            t0 = time.perf_counter()
            func()
            comm.tompi4py().Barrier()
            times.append(time.perf_counter() - t0)
        return min(times)

    rss0 = rss("VmRSS")
    try:
        open("/proc/self/clear_refs", "w").write("5")
    except OSError:
        pass
    box = {}

    def setup():
        ksp = PETSc.KSP().create(comm=comm)
        ksp.setOperators(M)
        ksp.setType(params["ksp"])
        if params["ksp"] == "gmres":
            ksp.setGMRESRestart(RESTART)
            ksp.setPCSide(PETSc.PC.Side.RIGHT)  # the true residual is what is monitored
        ksp.setTolerances(rtol=RTOL, atol=0.0, max_it=MAXIT)
        ksp.getPC().setType(params["pc"])
        if params.get("factor_solver"):
            ksp.getPC().setFactorSolverType(params["factor_solver"])
        ksp.setFromOptions()
        ksp.setUp()
        box["ksp"] = ksp

    t_setup = best(setup)
    ksp = box["ksp"]

    def solve():
        xvec.set(0.0)
        ksp.solve(bvec, xvec)

    t_solve = best(solve)
    mpicomm = comm.tompi4py()
    extra = mpicomm.allreduce(rss("VmHWM") - rss0)
    parts = mpicomm.gather(xvec.getArray().copy(), root=0)
    if comm.rank == 0:
        np.save(path + ".x.npy", np.concatenate(parts))
        print("PETSC " + json.dumps({
            "setup_s": t_setup, "solve_s": t_solve, "iterations": ksp.getIterationNumber(),
            "petsc_reason": int(ksp.getConvergedReason()), "processes": comm.size,
            "peak_extra_mb": extra, "petsc_version": ".".join(map(str, PETSc.Sys.getVersion())),
            "ksp": ksp.getType(), "pc": ksp.getPC().getType()}), flush=True)


if __name__ == "__main__" and "--petsc-worker" in sys.argv:
    i = sys.argv.index("--petsc-worker")
    petsc_worker(sys.argv[i + 1], sys.argv[i + 2])
    sys.exit(0)

import scipy.sparse  # noqa: E402
import scipy.sparse.linalg as sla  # noqa: E402
from common import best_time, machine, write_results  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "bench" / "results" / "linear_solvers_2d.json"

SEED = 20261215
H = 0.02  # m: gap (and period in x)
U = 2.0  # m/s: wall speed difference
RHO_NU = 2500.0 * 0.5  # rho_p nu [kg/m^3]
FIELDS = ("nu", "vx", "vy", "T", "Axx", "Ayy", "Axy", "Axz", "Ayz", "G")
NF = len(FIELDS)
NU, VX, VY, TEMP, G = 0, 1, 2, 3, 9
AROWS = slice(4, 9)
#: field magnitudes (nu, v, T [m^2/s^2], A, G [Pa/m]) for x_ref and the dense fill
SCALE = np.array([0.5, 1.0, 1e-3, 1e-2, 0.4, 0.3, 0.1, 0.05, 0.05, 2.4e4])
DT = {"small": 1e-4, "large": 100.0, "large_upwind": 100.0}
PERTURB = 0.02  # relative change of every coefficient between two sweeps (LU reuse)


# -- the representative systems ---------------------------------------------------------

def coefficients(mesh, rng):
    """Engine-like coefficient arrays m, K, c, R (SI) and the Dirichlet mask.

    Magnitudes from the interior of the 1D Johnson-Jackson cell at 200 cells
    (dy = 1e-4 m): K_vv ~ 0.3 (shear) and 2.0 (normal), K_TT ~ 2.2, pressure
    smoothing D_f = 2.1e-4 dy with K_nunu = D_f p_nu, K_nuT = D_f p_T
    (p_nu ~ 2.3e3 Pa, p_T ~ 2.3e4 kg/m^3), R_TT ~ -3.3e5, R_AA ~ -40 1/s.
    """
    cells, faces = mesh.numberOfCells, mesh.numberOfFaces
    h = float(np.sqrt(np.asarray(mesh.cellVolumes)[0]))
    normals = np.asarray(mesh.faceNormals, float)
    exterior = np.asarray(mesh.exteriorFaces, bool)
    xface = np.abs(normals[0]) > 0.5  # faces normal to x (the periodic direction)
    yf = np.asarray(mesh.faceCenters[1], float)
    yc = np.asarray(mesh.cellCenters[1], float)

    def f(shape, spread=0.3):
        return rng.uniform(1.0 - spread, 1.0 + spread, shape)

    def pm(shape):
        return rng.choice((-1.0, 1.0), shape) * f(shape)

    # transient
    m = np.zeros((NF, cells))
    m[NU] = 1.0
    m[[VX, VY]] = RHO_NU * f((2, cells), 0.1)
    m[TEMP] = 1.5 * RHO_NU * f(cells, 0.1)
    m[AROWS] = 1.0

    # diffusion (per face): symmetric positive parts in v (2x2), T and nu
    K = np.zeros((NF, NF, faces))
    d_f = 2.1e-4 * h * f(faces)  # Rhie-Chow D_f = xi dy / (rho_p c)
    p_nu, p_T = 2.3e3 * f(faces), 2.3e4 * f(faces)
    K[NU, NU] = d_f * p_nu
    K[NU, TEMP] = d_f * p_T
    shear, normal = 0.3 * f(faces), 2.0 * f(faces)
    K[VX, VX] = np.where(xface, normal, shear)
    K[VY, VY] = np.where(xface, shear, normal)
    K[VX, VY] = K[VY, VX] = -0.14 * f(faces)  # anisotropic (oriented grains) viscosity
    K[TEMP, TEMP] = 2.2 * f(faces)
    K[TEMP, NU] = 2e-3 * pm(faces)  # -mu grad nu heat flux
    K[VX, TEMP] = 1e-2 * pm(faces)  # Newton couplings of the flux form
    K[VY, TEMP] = 1e-2 * pm(faces)

    # central convection (normal component per face; zero on exterior faces)
    vx = U * (yf / H - 0.5) + 0.02 * rng.normal(size=faces)
    vy = 1e-3 * rng.normal(size=faces)
    vn = np.where(xface, vx, vy)
    cn = np.zeros((NF, NF, faces))
    normal_row = np.where(xface, VX, VY)  # momentum row along the face normal
    tangent_row = np.where(xface, VY, VX)
    allf = np.arange(faces)
    cn[NU, NU] = vn
    cn[NU, normal_row, allf] = 0.5 * f(faces)  # nu v_n
    cn[NU, G] = np.where(xface, 0.0, d_f)  # smoothing: + D_f (G_P + G_N)/2 on y faces
    for row in (VX, VY):
        cn[row, row] = RHO_NU * vn * f(faces, 0.05)
        cn[row, NU] = 2e2 * pm(faces)
        cn[row, TEMP] = 1e3 * pm(faces)
    cn[normal_row, NU, allf] += p_nu  # pressure
    cn[normal_row, TEMP, allf] += p_T
    for k in range(4, 7):  # stress in A
        cn[tangent_row, k, allf] = 1.7e2 * pm(faces)
        cn[normal_row, k, allf] = 1.2e2 * pm(faces)
    cn[TEMP, TEMP] = 1.5 * RHO_NU * vn * f(faces, 0.05)
    cn[TEMP, VX] = 60.0 * pm(faces)  # working (flux form)
    cn[TEMP, VY] = 2.2e2 * pm(faces)
    for k in range(4, 9):
        cn[k, k] = vn
        cn[k, VX] = 0.1 * pm(faces)
        cn[k, VY] = 0.1 * pm(faces)
    cn[G, NU] = np.where(xface, 0.0, p_nu)  # G - dp/dy = 0
    cn[G, TEMP] = np.where(xface, 0.0, p_T)
    cn[..., exterior] = 0.0
    c = np.zeros((2, NF, NF, faces))
    c[0] = cn * xface
    c[1] = cn * ~xface

    # implicit source (per cell): the engine's physical couplings, then a dense fill
    R = np.zeros((NF, NF, cells))
    R[VX, VX] = -1e3 * f(cells)
    R[VX, VY] = -1.2e5 * pm(cells)
    R[VX, TEMP] = 3e3 * pm(cells)
    R[VY, VY] = 5e-3 * f(cells)  # slightly destabilising, as in the engine
    R[VY, TEMP] = 1e3 * pm(cells)
    R[TEMP, NU] = 28.0 * pm(cells)
    R[TEMP, TEMP] = -3.3e5 * f(cells)  # dissipation slope
    R[TEMP, 4] = R[TEMP, 5] = -1.7e4 * f(cells)
    R[TEMP, 6] = 1e3 * pm(cells)
    R[AROWS, AROWS] = -40.0 * (np.eye(5)[..., None] * f((5, 5, cells))
                               + 0.3 * rng.normal(size=(5, 5, cells)))  # Eq. 10 relaxation
    R[AROWS, NU] = 50.0 * pm((5, cells))
    R[AROWS, TEMP] = 3e2 * pm((5, cells))
    R[AROWS, VX] = 1.0 * pm((5, cells))
    R[G, G] = 1.0
    # dense fill of the 8 rows with sources (mass has none; the G row is G - dp/dy):
    # each entry a percent of the row's largest physical rate, in the fields' magnitudes
    for row in range(1, 9):
        rate = np.max(np.abs(np.median(R[row], axis=1)) * SCALE) / SCALE[row]
        fill = 1e-2 * rate * SCALE[row] / SCALE * rng.normal(size=(cells, NF))
        empty = R[row] == 0.0
        R[row][empty] = fill.T[empty]

    # value constraints on the walls: no-slip v and fixed T (zero data)
    walls = np.asarray(mesh.facesTop | mesh.facesBottom, bool)
    mask = np.zeros((NF, faces), bool)
    mask[[VX, VY, TEMP]] = walls
    return dict(m=m, K=K, c=c, R=R, mask=mask, yc=yc)


def build_system(n: int, regime: str, seed: int = SEED, perturb: float = 0.0):
    """(term, mesh, A (CSC), b, x_ref) for an n x n x-periodic mesh; the same coefficients
    for both regimes (only dt differs).  ``perturb`` > 0 multiplies every coefficient by
    1 + perturb N(0, 1) (the next sweep's matrix, for the LU-reuse measurement)."""
    import fipy

    from granular_fv.numerics.fipy_terms import BlockFiniteVolumeTerm

    rng = np.random.default_rng([seed, n])
    mesh = fipy.PeriodicGrid2DLeftRight(nx=n, ny=n, dx=H / n, dy=H / n)
    co = coefficients(mesh, rng)
    if regime.endswith("_upwind"):  # first-order upwind convection of A: |c_n| h / 2 added
        h = float(np.sqrt(np.asarray(mesh.cellVolumes)[0]))
        for k in range(4, 9):
            co["K"][k, k] += 0.5 * h * np.abs(co["c"][0][k, k] + co["c"][1][k, k])
    cells = mesh.numberOfCells
    x_ref = SCALE[:, None] * rng.normal(size=(NF, cells))
    if perturb:
        jitter = np.random.default_rng([seed, n, 1])
        for key in ("m", "K", "c", "R"):
            co[key] = co[key] * (1.0 + perturb * jitter.normal(size=co[key].shape))
    term = BlockFiniteVolumeTerm(mesh, NF, co["mask"], np.zeros(co["mask"].shape))
    zero_source = np.zeros((NF, cells))
    term.set_coefficients(co["m"], co["K"], co["c"], co["R"], zero_source)
    old = np.zeros((NF, cells))
    A, _ = term.linear_system(old, DT[regime])
    vol = np.asarray(mesh.cellVolumes)
    # the source that makes the term's own right-hand side A x_ref (FiPy's solvers use it)
    term.source = (A @ x_ref.ravel()).reshape(NF, cells) / vol
    _, b = term.linear_system(old, DT[regime])
    return term, mesh, A.tocsc(), b, x_ref.ravel()


def cell_major(n_cells: int) -> np.ndarray:
    """Permutation from FiPy's field-major unknowns (k*cells + P) to cell-major (P*NF + k)."""
    return (np.arange(NF)[None, :] * n_cells + np.arange(n_cells)[:, None]).ravel()


def scaled_system(A, b, params, n_cells: int):
    """(A, b) as the solver sees them: block-Jacobi scaled when params["scaling"] is
    "block", else as they are."""
    if params["scaling"] == "block":
        As, Dinv = block_jacobi_scaling(A, n_cells)
        return As, Dinv @ b
    return A, b


def block_jacobi_scaling(A, n_cells: int):
    """Left scaling by the inverse of the 10x10 cell blocks: (D^-1 A, D^-1 as a sparse
    operator).  Every cell block of the scaled matrix is the identity."""
    perm = cell_major(n_cells)
    Ac = A.tocsr()[perm][:, perm]
    diag = np.zeros((n_cells, NF, NF))
    coo = Ac.tocoo()
    same = (coo.row // NF) == (coo.col // NF)
    diag[coo.row[same] // NF, coo.row[same] % NF, coo.col[same] % NF] = coo.data[same]
    inv = np.linalg.inv(diag)
    Dinv_c = scipy.sparse.bsr_matrix((inv, np.arange(n_cells), np.arange(n_cells + 1)),
                                     shape=Ac.shape).tocsr()
    inv_perm = np.argsort(perm)
    Dinv = Dinv_c[inv_perm][:, inv_perm]  # back in FiPy's field-major order
    return (Dinv @ A.tocsr()).tocsr(), Dinv


# -- measurements -----------------------------------------------------------------------

def reset_peak_rss() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def rss_mb(key: str) -> float:
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def errors(A, b, x, x_ref) -> dict:
    """Relative residual of the original system and the largest relative field error."""
    r = np.linalg.norm(b - A @ x) / np.linalg.norm(b)
    dx = np.abs(x - x_ref).reshape(NF, -1).max(axis=1)
    ref = np.abs(x_ref).reshape(NF, -1).max(axis=1)
    per_field = dx / ref
    return {"rel_residual": float(r), "field_error": float(per_field.max()),
            "field_error_worst": FIELDS[int(np.argmax(per_field))]}


class Counter:
    def __init__(self):
        self.n = 0

    def __call__(self, *_):
        self.n += 1


def run_splu(A, b, x_ref, params, repeat):
    opts = dict(permc_spec=params["permc_spec"])
    if "diag_pivot_thresh" in params:
        opts["diag_pivot_thresh"] = params["diag_pivot_thresh"]
    if params.get("symmetric_mode"):
        opts["options"] = {"SymmetricMode": True}
    box = {}
    setup = best_time(lambda: box.update(lu=sla.splu(A, **opts)), repeat)
    lu = box["lu"]
    solve = best_time(lambda: box.update(x=lu.solve(b)), repeat)
    out = {"setup_s": setup, "solve_s": solve, "iterations": None, "converged": True,
           "factor_nnz": int(lu.L.nnz + lu.U.nnz), "fill_ratio": (lu.L.nnz + lu.U.nnz) / A.nnz}
    out.update(errors(A, b, box["x"], x_ref))
    return [out]


def run_ilu(A, b, x_ref, params, repeat, n_cells):
    box = {}

    def setup():
        As, bs = scaled_system(A, b, params, n_cells)
        box.update(As=As.tocsc(), bs=bs,
                   ilu=sla.spilu(As.tocsc(), drop_tol=params["drop_tol"],
                                 fill_factor=params["fill_factor"],
                                 **({"diag_pivot_thresh": params["diag_pivot_thresh"]}
                                    if "diag_pivot_thresh" in params else {})))

    t_setup = best_time(setup, repeat)
    As, bs, ilu = box["As"], box["bs"], box["ilu"]
    M = sla.LinearOperator(As.shape, ilu.solve)
    Acsr = As.tocsr()
    rows = []
    for krylov in params["krylov"]:
        def solve(krylov=krylov):
            cnt = Counter()
            if krylov == "gmres":
                x, info = sla.gmres(Acsr, bs, rtol=RTOL, atol=0.0, restart=RESTART,
                                    maxiter=MAXIT // RESTART, M=M, callback=cnt,
                                    callback_type="pr_norm")
            else:
                x, info = sla.bicgstab(Acsr, bs, rtol=RTOL, atol=0.0, maxiter=MAXIT, M=M,
                                       callback=cnt)
            box.update(x=x, info=info, it=cnt.n)

        t_solve = best_time(solve, repeat)
        x = box["x"]
        out = {"krylov": krylov, "setup_s": t_setup, "solve_s": t_solve,
               "iterations": box["it"], "converged": box["info"] == 0,
               "solved_residual": float(np.linalg.norm(bs - Acsr @ x) / np.linalg.norm(bs)),
               "factor_nnz": int(ilu.L.nnz + ilu.U.nnz),
               "fill_ratio": (ilu.L.nnz + ilu.U.nnz) / A.nnz}
        out.update(errors(A, b, x, x_ref))
        rows.append(out)
    return rows


def _tuples(obj):
    """JSON lists back to the tuples pyamg's options are given as."""
    if isinstance(obj, dict):
        return {k: _tuples(v) for k, v in obj.items()}
    if isinstance(obj, list):
        return tuple(_tuples(v) for v in obj)
    return obj


def run_amg(A, b, x_ref, params, repeat, n_cells):
    import pyamg

    perm = cell_major(n_cells)
    inv_perm = np.argsort(perm)
    box = {}

    def setup():
        As, bs = scaled_system(A, b, params, n_cells)
        As = As.tocsr()
        Ac = As[perm][:, perm].tocsr()
        options = _tuples(params.get("options", {}))
        if params["kind"] == "sa":
            ml = pyamg.smoothed_aggregation_solver(
                Ac.tobsr(blocksize=(NF, NF)), symmetry="nonsymmetric", **options)
        else:
            ml = pyamg.air_solver(Ac, **options)
        box.update(ml=ml, Ac=Ac, bc=bs[perm], As=As, bs=bs)

    t_setup = best_time(setup, repeat)
    ml, bc = box["ml"], box["bc"]

    def solve():
        res = []
        xc = ml.solve(bc, tol=RTOL, accel="gmres", maxiter=MAXIT, residuals=res)
        box.update(x=xc[inv_perm], res=res)

    t_solve = best_time(solve, repeat)
    x = box["x"]
    sres = float(np.linalg.norm(box["bs"] - box["As"] @ x) / np.linalg.norm(box["bs"]))
    out = {"setup_s": t_setup, "solve_s": t_solve, "iterations": len(box["res"]) - 1,
           "converged": sres <= 1.01 * RTOL, "solved_residual": sres,
           "levels": len(ml.levels), "operator_complexity": float(ml.operator_complexity())}
    out.update(errors(A, b, x, x_ref))
    return [out]


def run_fipy(term, mesh, A, b, x_ref, params, repeat, regime):
    import fipy
    from fipy.solvers.scipy.preconditioners import ILUPreconditioner

    from granular_fv.numerics.fipy_terms import linear_solver

    dt = DT[regime]
    kind = params["solver"]

    def make_solver():
        if kind == "LinearLUSolver":
            return linear_solver()  # the engine's: SuperLU, tolerance 1e-12, 3 refinements
        cls = getattr(fipy, kind)
        precon = ILUPreconditioner() if params.get("precon") == "ilu" else None
        return cls(tolerance=RTOL, criterion="initial", iterations=params["iterations"],
                   precon=precon)

    var = fipy.CellVariable(mesh=mesh, elementshape=(NF,), value=0.0, hasOld=True)
    box = {}

    def build():
        var.value = 0.0
        solver = make_solver()
        term._prepareLinearSystem(var=var, solver=solver, boundaryConditions=(), dt=dt)
        box["solver"] = solver

    def solve():
        var.value = 0.0
        solver = box["solver"]
        solver._solve()
        box["conv"] = solver.convergence

    t_build = best_time(build, repeat)
    t_solve = best_time(lambda: (build(), solve()), repeat) - t_build
    x = np.asarray(var.value).ravel()
    conv = box["conv"]
    out = {"setup_s": t_build, "solve_s": max(t_solve, 0.0),
           "iterations": getattr(conv, "iterations", None),
           "converged": bool(getattr(conv, "status_code", 0) >= 0),
           "fipy_status": getattr(conv, "status_name", str(conv))}
    out.update(errors(A, b, x, x_ref))
    out["converged"] = out["converged"] and (kind == "LinearLUSolver"
                                             or out["rel_residual"] <= 1.01 * RTOL)
    return [out]


def run_pardiso(A, b, x_ref, params, repeat):
    """MKL PARDISO through pypardiso (METIS ordering, supernodal BLAS-3 LU, two steps of
    iterative refinement by default); threads from MKL_NUM_THREADS (set by the parent)."""
    import pypardiso

    Acsr = A.tocsr()
    Acsr.sort_indices()
    box = {}

    def setup():
        ps = pypardiso.PyPardisoSolver()
        ps.factorize(Acsr)  # phase 12: analysis (ordering, symbolic) + numeric factorisation
        box["ps"] = ps

    t_setup = best_time(setup, repeat)
    ps = box["ps"]

    def refactor():  # phase 22: numeric factorisation only (the pattern of every sweep)
        ps.set_phase(22)
        ps._call_pardiso(Acsr, np.zeros(A.shape[0]))

    t_refactor = best_time(refactor, repeat)

    def solve():
        ps.set_phase(33)
        box["x"] = ps._call_pardiso(Acsr, b)

    t_solve = best_time(solve, repeat)
    out = {"setup_s": t_setup, "refactor_s": t_refactor, "solve_s": t_solve,
           "iterations": int(ps.iparm[6]), "converged": True, "factor_nnz": int(ps.iparm[17]),
           "fill_ratio": int(ps.iparm[17]) / A.nnz, "perturbed_pivots": int(ps.iparm[13]),
           "mkl_threads": int(os.environ.get("MKL_NUM_THREADS", "0"))}
    out.update(errors(A, b, box["x"], x_ref))
    ps.free_memory(everything=True)
    return [out]


def run_reuse(n, regime, A, b, x_ref, params, repeat):
    """One sweep's LU as the preconditioner of GMRES on the next sweep's matrix (every
    coefficient changed by PERTURB): setup = the factorisation, solve = GMRES."""
    _, _, A2, b2, x2 = build_system(n, regime, perturb=PERTURB)
    box = {}
    if params["lu"] == "pardiso":
        import pypardiso

        Acsr = A.tocsr()
        Acsr.sort_indices()

        def setup():
            ps = pypardiso.PyPardisoSolver()
            ps.factorize(Acsr)
            ps.set_phase(33)
            box["apply"] = lambda r: ps._call_pardiso(Acsr, np.asarray(r, float).ravel())
            box["ps"] = ps
    else:
        def setup():
            lu = sla.splu(A)
            box["apply"] = lu.solve

    t_setup = best_time(setup, repeat)
    M = sla.LinearOperator(A.shape, box["apply"])
    A2csr = A2.tocsr()

    def solve():
        cnt = Counter()
        x, info = sla.gmres(A2csr, b2, rtol=RTOL, atol=0.0, restart=RESTART,
                            maxiter=MAXIT // RESTART, M=M, callback=cnt, callback_type="pr_norm")
        box.update(x=x, info=info, it=cnt.n)

    t_solve = best_time(solve, repeat)
    out = {"setup_s": t_setup, "solve_s": t_solve, "iterations": box["it"],
           "converged": box["info"] == 0, "perturbation": PERTURB}
    out.update(errors(A2, b2, box["x"], x2))
    if "ps" in box:
        box["ps"].free_memory(everything=True)
    return [out]


def petsc_python() -> tuple[str | None, dict, str]:
    """A Python with petsc4py (this one, else Debian's python3-petsc4py), its environment
    and the MPI library its mpi4py uses."""
    probe = ("import petsc4py; petsc4py.init([]); from petsc4py import PETSc; "
             "from mpi4py import MPI; print(MPI.Get_library_version().splitlines()[0])")
    candidates = [(sys.executable, {})]
    debian = Path("/usr/lib/petscdir")
    if Path("/usr/bin/python3").exists() and debian.is_dir():
        for d in sorted(debian.glob("petsc*/x86_64-linux-gnu-real")):
            candidates.append(("/usr/bin/python3", {"PETSC_DIR": str(d)}))
    for exe, env in candidates:
        try:
            out = subprocess.run([exe, "-c", probe], capture_output=True, text=True,
                                 timeout=60, env=dict(os.environ, **env))
        except (OSError, subprocess.TimeoutExpired):
            continue
        if out.returncode == 0:
            return exe, env, out.stdout.strip().strip("\x00")
    return None, {}, ""


def mpiexec_for(mpi_library: str) -> list[str]:
    if "Open MPI" in mpi_library:
        cmd = [shutil.which("mpiexec.openmpi") or "mpiexec"]
        if os.geteuid() == 0:
            cmd.append("--allow-run-as-root")
        return cmd + ["--bind-to", "none"]
    return [shutil.which("mpiexec.mpich") or shutil.which("mpiexec") or "mpiexec"]


def run_petsc(A, b, x_ref, params, repeat, n_cells):
    """PETSc KSP through petsc4py, in a worker process (``mpiexec -n np`` for np > 1) on the
    cell-major CSR matrix (block size 10, rows split into contiguous strips of cells)."""
    import tempfile

    exe, env, mpi_library = petsc_python()
    if exe is None:
        raise RuntimeError("no Python with petsc4py")
    perm = cell_major(n_cells)
    Ac = A.tocsr()[perm][:, perm].tocsr()
    Ac.sort_indices()
    with tempfile.TemporaryDirectory() as tmp:
        path = str(Path(tmp) / "system.npz")
        np.savez(path, indptr=Ac.indptr, indices=Ac.indices, data=Ac.data, b=b[perm], nf=NF,
                 repeat=repeat)
        cmd = [exe, str(Path(__file__).resolve()), "--petsc-worker", path, json.dumps(params)]
        np_ = params.get("np", 1)
        if np_ > 1:
            cmd = mpiexec_for(mpi_library) + ["-n", str(np_)] + cmd
        proc = subprocess.run(cmd, capture_output=True, text=True,
                              env=dict(os.environ, **env, OPENBLAS_NUM_THREADS="1",
                                       OMP_NUM_THREADS="1"))
        lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("PETSC ")]
        if proc.returncode != 0 or not lines:
            tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
            raise RuntimeError("PETSc worker failed: " + " | ".join(tail))
        out = json.loads(lines[-1][6:])
        xc = np.load(path + ".x.npy")
    x = np.empty_like(xc)
    x[perm] = xc
    out["converged"] = out["petsc_reason"] > 0
    out["python"] = exe
    out["mpi"] = mpi_library
    out.update(errors(A, b, x, x_ref))
    return [out]


def run_case(case: dict) -> list[dict]:
    """Build the system and run one method on it (in this process)."""
    n, regime, method, params = case["n"], case["regime"], case["method"], case["params"]
    repeat = case["repeat"]
    t0 = time.perf_counter()
    term, mesh, A, b, x_ref = build_system(n, regime)
    t_build = time.perf_counter() - t0
    gc.collect()
    rss0 = rss_mb("VmRSS")
    peak_ok = reset_peak_rss()
    if method == "splu":
        rows = run_splu(A, b, x_ref, params, repeat)
    elif method == "ilu":
        rows = run_ilu(A, b, x_ref, params, repeat, mesh.numberOfCells)
    elif method == "amg":
        rows = run_amg(A, b, x_ref, params, repeat, mesh.numberOfCells)
    elif method == "fipy":
        rows = run_fipy(term, mesh, A, b, x_ref, params, repeat, regime)
    elif method == "pardiso":
        rows = run_pardiso(A, b, x_ref, params, repeat)
    elif method == "reuse":
        rows = run_reuse(n, regime, A, b, x_ref, params, repeat)
    elif method == "petsc":
        rows = run_petsc(A, b, x_ref, params, repeat, mesh.numberOfCells)
    else:
        raise ValueError(method)
    peak = rss_mb("VmHWM") if peak_ok else float("nan")
    for row in rows:
        row.setdefault("peak_extra_mb", peak - rss0)
        row.update({"n": n, "cells": n * n, "unknowns": A.shape[0], "nnz": int(A.nnz),
                    "regime": regime, "dt_s": DT[regime], "method": method,
                    "params": params, "system_build_s": t_build,
                    "status": "ok" if row["converged"]
                    else "not converged"})
    return rows


# -- the plan and the parent process --------------------------------------------------------

def label(method: str, params: dict, krylov: str | None = None) -> str:
    p = params
    if method == "splu":
        return f"splu {p['permc_spec']}"
    if method == "pardiso":
        return f"MKL PARDISO ({p['threads']} thread{'s' if p['threads'] > 1 else ''})"
    if method == "reuse":
        return f"gmres + previous sweep's LU ({p['lu']})"
    if method == "ilu":
        thresh = f", pivot {p['diag_pivot_thresh']:g}" if "diag_pivot_thresh" in p else ""
        return (f"{krylov} + spilu({p['drop_tol']:g}, {p['fill_factor']}{thresh})"
                f"{', block-scaled' if p['scaling'] == 'block' else ''}")
    if method == "amg":
        return f"pyamg {p['name']} + gmres{', block-scaled' if p['scaling'] == 'block' else ''}"
    if method == "fipy":
        return f"fipy {p['solver']}{' + ILU' if p.get('precon') == 'ilu' else ''}"
    if method == "petsc":
        return f"petsc {p['name']} (np={p.get('np', 1)})"
    return method


def plan(methods: set[str], petsc_np: list[int]) -> list[tuple[str, dict]]:
    cases = []
    if "splu" in methods:
        cases += [("splu", {"permc_spec": "COLAMD"}), ("splu", {"permc_spec": "MMD_AT_PLUS_A"})]
    if "pardiso" in methods:
        cases += [("pardiso", {"threads": 1}), ("pardiso", {"threads": 2})]
    if "reuse" in methods:
        cases += [("reuse", {"lu": "pardiso"}), ("reuse", {"lu": "splu"})]
    if "ilu" in methods:
        for drop, fill, thresh in ((1e-4, 10, None), (1e-4, 10, 0.0), (1e-5, 20, None)):
            p = {"drop_tol": drop, "fill_factor": fill, "scaling": "none",
                 "krylov": ["gmres", "bicgstab"]}
            if thresh is not None:
                p["diag_pivot_thresh"] = thresh
            cases.append(("ilu", p))
        cases.append(("ilu", {"drop_tol": 1e-5, "fill_factor": 20, "scaling": "block",
                              "krylov": ["gmres", "bicgstab"]}))
    if "amg" in methods:
        cases += [("amg", {"kind": "sa", "name": "SA (BSR 10x10)", "scaling": "block"}),
                  ("amg", {"kind": "sa", "name": "SA (BSR 10x10)", "scaling": "none"}),
                  ("amg", {"kind": "sa", "name": "SA energy-min, GS-NR smoother",
                           "scaling": "block",
                           "options": {"smooth": ("energy", {"krylov": "gmres"}),
                                       "presmoother": ("gauss_seidel_nr",
                                                       {"sweep": "symmetric"}),
                                       "postsmoother": ("gauss_seidel_nr",
                                                        {"sweep": "symmetric"})}}),
                  ("amg", {"kind": "air", "name": "AIR", "scaling": "block"})]
    if "fipy" in methods:
        cases += [("fipy", {"solver": "LinearLUSolver"}),
                  ("fipy", {"solver": "LinearGMRESSolver", "precon": "ilu",
                            "iterations": MAXIT // 20}),  # FiPy: restarts of 20
                  ("fipy", {"solver": "LinearBicgstabSolver", "precon": "ilu",
                            "iterations": MAXIT}),
                  ("fipy", {"solver": "LinearCGSSolver", "precon": "ilu", "iterations": MAXIT}),
                  ("fipy", {"solver": "LinearPCGSolver", "iterations": MAXIT})]
    if "petsc" in methods:
        for np_ in petsc_np:
            direct = [("LU, MUMPS", {"ksp": "preonly", "pc": "lu", "factor_solver": "mumps"})]
            if np_ == 1:
                direct.insert(0, ("LU, PETSc native (ND ordering)", {
                    "ksp": "preonly", "pc": "lu",
                    "options": {"pc_factor_mat_ordering_type": "nd"}}))
                ilus = [("GMRES + ILU(0)", {"ksp": "gmres", "pc": "ilu"}),
                        ("GMRES + ILU(1)", {"ksp": "gmres", "pc": "ilu",
                                            "options": {"pc_factor_levels": 1}}),
                        ("GMRES + block ILU(0) (BAIJ 10)",
                         {"ksp": "gmres", "pc": "ilu", "mat": "baij"})]
            else:
                ilus = [("GMRES + bjacobi/block ILU(0) (BAIJ 10)",
                         {"ksp": "gmres", "pc": "bjacobi", "mat": "baij"})]
            others = [("GMRES + ASM(1)/block ILU(0) (BAIJ 10)",
                       {"ksp": "gmres", "pc": "asm", "mat": "baij",
                        "options": {"pc_asm_overlap": 1}}),
                      ("GMRES + GAMG", {"ksp": "gmres", "pc": "gamg"}),
                      ("GMRES + hypre BoomerAMG", {"ksp": "gmres", "pc": "hypre"})]
            for name, p in direct + ilus + others:
                cases.append(("petsc", dict(p, name=name, np=np_)))
    return cases


def packages() -> dict:
    info = {}
    for mod in ("pyamg", "pypardiso", "petsc4py", "mpi4py"):
        try:
            module = __import__(mod)
            info[mod] = getattr(module, "__version__", "installed")
        except (ImportError, OSError) as exc:
            info[mod] = f"not installed in this Python ({exc})"
    exe, env, mpi = petsc_python()
    info["petsc_python"] = exe
    info["petsc_env"] = env
    info["petsc_mpi"] = mpi
    return info


def run_child(case: dict, timeout: float) -> list[dict]:
    start = time.perf_counter()
    cmd = [sys.executable, str(Path(__file__).resolve()), "--case", json.dumps(case)]
    env = dict(os.environ)
    if case["method"] == "pardiso":
        env["MKL_NUM_THREADS"] = str(case["params"]["threads"])
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                              env=env)
    except subprocess.TimeoutExpired:
        return [{"status": f"timeout after {timeout:.0f} s", "wall_s": timeout}]
    wall = time.perf_counter() - start
    for line in proc.stdout.splitlines():
        if line.startswith("RESULT "):
            rows = json.loads(line[7:])
            for r in rows:
                r["wall_s"] = wall
            return rows
    tail = (proc.stderr or proc.stdout).strip().splitlines()[-3:]
    return [{"status": "failed: " + " | ".join(tail)[-400:], "wall_s": wall}]


def fmt(x, digits=3):
    if x is None:
        return "-"
    if isinstance(x, float):
        if x != x:
            return "nan"
        return f"{x:.{digits}g}"
    return str(x)


def print_table(rows: list[dict], header: bool = True) -> None:
    head = (f"{'n':>4} {'regime':6} {'method':52} {'setup s':>8} {'solve s':>8} {'its':>5} "
            f"{'residual':>9} {'field err':>9} {'MB':>7}  status")
    if header:
        print(head)
        print("-" * len(head))
    for r in rows:
        print(f"{r['n']:>4} {r['regime']:6} {r['label'][:52]:52} {fmt(r.get('setup_s')):>8} "
              f"{fmt(r.get('solve_s')):>8} {fmt(r.get('iterations')):>5} "
              f"{fmt(r.get('rel_residual'), 2):>9} {fmt(r.get('field_error'), 2):>9} "
              f"{fmt(r.get('peak_extra_mb'), 4):>7}  {r['status']}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--case", help=argparse.SUPPRESS)
    ap.add_argument("--sizes", type=int, nargs="+", default=[32, 64, 128])
    ap.add_argument("--regimes", nargs="+", default=["small", "large"], choices=list(DT))
    all_methods = ["splu", "pardiso", "reuse", "ilu", "amg", "fipy", "petsc"]
    ap.add_argument("--methods", nargs="+", default=all_methods, choices=all_methods)
    ap.add_argument("--petsc-np", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=None,
                    help="best of N (default 3 up to 64^2 cells, 1 above)")
    ap.add_argument("--timeout", type=float, default=120.0, help="per case [s]")
    ap.add_argument("--only", nargs="+", default=None,
                    help="run only cases whose label contains one of these strings")
    ap.add_argument("--skip", nargs="+", default=None,
                    help="leave out cases whose label contains one of these strings")
    ap.add_argument("--merge", action="store_true",
                    help="add to (replace matching rows of) the existing results file")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args()

    if args.case:  # child: one case, result on stdout
        case = json.loads(args.case)
        rows = run_case(case)
        if rows:
            print("RESULT " + json.dumps(rows), flush=True)
        return

    started = datetime.datetime.now().isoformat(timespec="seconds")
    machine_at_start = machine()
    avail = packages()
    print("packages:", avail)
    methods = set(args.methods)
    if "petsc" in methods and avail["petsc_python"] is None:
        print("no Python with petsc4py and mpi4py: PETSc cases skipped")
        methods.discard("petsc")
    cases = plan(methods, args.petsc_np)
    base_file = (json.loads(args.out.read_text()) if args.merge and args.out.exists()
                 else None)
    head = {"benchmark": "linear solvers for the coupled 2D system (BlockFiniteVolumeTerm "
                         "on PeriodicGrid2DLeftRight)",
            "command": " ".join([Path(sys.executable).name] + sys.argv),
            "date": started, "machine_at_start": machine_at_start, "packages": avail,
            "seed": SEED,
            "settings": {"rtol": RTOL, "maxit": MAXIT, "gmres_restart": RESTART, "dt_s": DT,
                         "H_m": H, "case_timeout_s": args.timeout,
                         "reuse_perturbation": PERTURB}}
    print_table([])
    rows = []
    slow = {}  # (method label, regime) -> (n, wall) of the last run, to skip hopeless sizes
    if base_file is not None:  # go on from the sizes already in the file
        for r in sorted(base_file.get("rows", []), key=lambda r: r["n"]):
            if r["n"] < min(args.sizes) and not r["status"].startswith("skipped"):
                slow[(r["label"], r["regime"])] = (
                    r["n"], r.get("wall_s") if r["status"] == "ok" else None)
    for n in sorted(args.sizes):
        for regime in args.regimes:
            for method, params in cases:
                krylovs = params.get("krylov", [None])
                names = [label(method, params, k) for k in krylovs]
                if args.only and not any(s in nm for s in args.only for nm in names):
                    continue
                if args.skip and any(s in nm for s in args.skip for nm in names):
                    continue
                repeat = args.repeat or (3 if n <= 64 else 1)
                key = (names[0], regime)
                prev = slow.get(key)
                base = {"n": n, "cells": n * n, "regime": regime, "dt_s": DT[regime],
                        "method": method, "params": params}
                if prev and prev[1] is None:
                    rows += [dict(base, label=nm, status=(
                        f"skipped (failed or did not converge at n={prev[0]})"))
                             for nm in names]
                    print_table(rows[-len(names):], header=False)
                    continue
                if prev and prev[1] * (n / prev[0]) ** 3 > 2 * args.timeout:
                    rows += [dict(base, label=nm, status=(
                        f"skipped (predicted > {2 * args.timeout:.0f} s from "
                        f"{prev[1]:.0f} s at n={prev[0]})")) for nm in names]
                    print_table(rows[-len(names):], header=False)
                    continue
                case = {"n": n, "regime": regime, "method": method, "params": params,
                        "repeat": repeat}
                out = run_child(case, args.timeout)
                for r, nm in zip(out if len(out) == len(names) else out * len(names), names,
                                 strict=False):
                    full = dict(base, label=nm, repeat=repeat)
                    full.update(r)
                    rows.append(full)
                ok = [r for r in out if r.get("status") == "ok"]
                slow[key] = (n, max(r["wall_s"] for r in ok) if ok else None)
                print_table(rows[-len(names):], header=False)
                save(args, head, rows, base_file, final=False)
    save(args, head, rows, base_file, final=True)
    print()
    print_table(rows)


def save(args, head: dict, rows: list[dict], base_file: dict | None, final: bool) -> None:
    """Write the results so far (after every case, so that a stopped run keeps them):
    this run's rows over those of ``base_file`` (``--merge``) with the same key."""
    head = dict(head, machine_at_end=machine() if final else None, finished=final)
    if base_file is not None:
        new = {(x["n"], x["regime"], x["label"]) for x in rows}
        keep = [r for r in base_file.get("rows", [])
                if (r["n"], r["regime"], r["label"]) not in new]
        result = dict(base_file, runs=base_file.get("runs", []) + [head], rows=keep + rows)
    else:
        result = dict(head, runs=[head], rows=rows)
    if final:
        write_results(args.out, result)
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")


if __name__ == "__main__":
    main()
