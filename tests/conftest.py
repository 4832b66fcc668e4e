import numpy as np
import pytest

from mechatron.problems import get_problem

# Seed 000 Table 6, triangle marker, with lengths of our choice that start on the reference.
TM = dict(
    mass=[4.3842, 0.9204, 0.3225, 0.9623, 0.4141],
    com_distance=[0.0826, 0.0421, 0.1079, 0.0123, 0.0077],
    com_angle=[3.0655, 0.6387, 0.0001, 0.0001, 3.1406],
    inertia=[0.0868, 0.0112, 0.0027, 0.0779, 0.0086],
    length=[0.21, 0.25, 0.21, 0.259, 0.204],
    gains=[12589.11, 54987.95, 165.46, 14996.48, 1002.54, 108.39, 649.91, 125.73, 1.41],
)


@pytest.fixture(scope="session")
def problem():
    return get_problem("serial-parallel-3dof")


@pytest.fixture(scope="session")
def tm_design():
    return {k: np.asarray(v, dtype=float) for k, v in TM.items()}


@pytest.fixture(scope="session")
def moderate_design(problem):
    """A geometric design (64,) inside the corrected box with modest gains, that completes."""
    x = (problem.xl + problem.xu) / 2
    x[0:5] = [0.2, 0.2, 0.2, 0.246, 0.216]  # a: starts on the reference
    x[25:55] = 0.0  # f, g, h, i, j, k: plain bars
    x[55:64] = [400, 50, 20, 400, 50, 20, 50, 5, 2]
    return x
