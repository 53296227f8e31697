import numpy as np
import pytest


@pytest.fixture(autouse=True)
def strict_numpy():
    old = np.seterr(all="raise", under="ignore")
    yield
    np.seterr(**old)
