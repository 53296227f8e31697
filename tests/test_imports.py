"""Each command imports only what it needs, checked in a fresh interpreter.

FiPy (with SciPy, which it imports) is for finite-volume runs only; h5py for
commands that read or write snapshot files; xarray for those that load them; matplotlib for
plots; none imports the verification package.  The list of modules is what the interpreter
holds after the command (a module imported at any depth counts).
"""

import json
import subprocess
import sys

import pytest
from helpers import HOMOGENEOUS, ROOT

#: Top-level packages no command below may import, by command.
HEAVY = {"fipy", "scipy", "h5py", "xarray", "matplotlib"}
PROGRAM = ("import json, sys\n"
           "from granular_fv.workflows.cli import main\n"
           "code = main(sys.argv[1:])\n"
           "sys.stdout.flush()\n"
           "mods = {m.split('.')[0] for m in sys.modules}\n"
           "mods |= {m for m in sys.modules if m.startswith('granular_fv.verification')}\n"
           "print('MODULES ' + json.dumps(sorted(mods)))\n"
           "sys.exit(code)\n")


def imported(*args, cwd) -> set[str]:
    """The top-level packages imported by ``granular-fv ARGS`` in a fresh interpreter, and
    any module of granular_fv.verification (which no command needs)."""
    proc = subprocess.run([sys.executable, "-c", PROGRAM, *map(str, args)], cwd=cwd,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    line = next(x for x in proc.stdout.splitlines() if x.startswith("MODULES "))
    return set(json.loads(line.removeprefix("MODULES ")))


def test_import_of_the_package_imports_no_numerics():
    proc = subprocess.run([sys.executable, "-c", "import sys, granular_fv; print(' '.join("
                           "sorted({m.split('.')[0] for m in sys.modules})))"],
                          capture_output=True, text=True, timeout=120, check=True)
    assert not (HEAVY | {"numpy"}) & set(proc.stdout.split())


def test_keys_imports_no_numerics_and_no_file_format():
    assert not HEAVY & imported("keys", cwd=ROOT)


@pytest.mark.parametrize("method", ["transient", "steady"])
def test_zero_d_run_imports_neither_fipy_nor_scipy(tmp_path, method):
    got = imported("run", HOMOGENEOUS, "-o", tmp_path / "out.h5", "-q", "--set",
                   f"run.method={method}", cwd=tmp_path)
    assert "h5py" in got  # it writes its snapshot file
    assert not (HEAVY - {"h5py"}) & got
    assert "granular_fv" in got and not {m for m in got if m.startswith("granular_fv.")}


def test_info_imports_no_fipy_and_no_matplotlib(tmp_path):
    imported("run", HOMOGENEOUS, "-o", tmp_path / "out.h5", "-q", cwd=tmp_path)
    got = imported("info", tmp_path / "out.h5", cwd=tmp_path)
    assert not {"fipy", "matplotlib"} & got


def test_fit_imports_no_fipy(tmp_path):
    data = ROOT / "tests" / "data" / "dem_rods_shear.csv"
    got = imported("fit", data, "-o", tmp_path / "fit", "--no-plots", "--no-loo", cwd=tmp_path)
    assert not {"fipy", "h5py", "xarray", "matplotlib"} & got


def test_engine_run_imports_fipy_with_the_scipy_suite_and_no_matplotlib(tmp_path):
    """A 1D run imports FiPy (with the SciPy solvers the engine's terms need) but neither
    matplotlib, which FiPy's import would load only to log its version, nor the 2D
    engine or the direct steady solve."""
    program = ("import sys\n"
               "from granular_fv.workflows.cli import main\n"
               f"code = main(['run', {str(ROOT / 'cases' / 'shear_cell.toml')!r}, '-o', "
               f"{str(tmp_path / 'out.h5')!r}, '-q', '--set', 'grid.ny=20', '--set', "
               "'run.max_steps=2'])\n"
               "import fipy\n"
               "assert fipy.solvers.solver_suite == 'scipy', fipy.solvers.solver_suite\n"
               "assert 'matplotlib' not in sys.modules\n"
               "for name in ('granular_fv.model.engine2d', 'granular_fv.model.steady'):\n"
               "    assert name not in sys.modules, name\n"
               "import matplotlib\n"
               "print('MATPLOTLIB', matplotlib.__version__)\n"
               "sys.exit(code)\n")
    proc = subprocess.run([sys.executable, "-c", program], cwd=tmp_path, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr
    assert "MATPLOTLIB " in proc.stdout  # still importable after FiPy's import
