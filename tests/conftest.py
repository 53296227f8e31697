import os

for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")  # as granular_fv does; set before NumPy is imported

import numpy as np  # noqa: E402
import pytest  # noqa: E402


@pytest.fixture(autouse=True)
def strict_numpy():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)
