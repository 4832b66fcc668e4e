import pytest

from mechatron.io import example_design_path, load_design, physical_arguments
from mechatron.problems import get_problem


@pytest.fixture(scope="session")
def problem():
    return get_problem("serial-parallel-3dof")


@pytest.fixture(scope="session")
def tm_design():
    """Seed 000 Table 6, triangle marker, with the bundled lengths that start on the reference."""
    return physical_arguments(load_design(example_design_path("tm")))


@pytest.fixture(scope="session")
def moderate_design(problem):
    """A geometric design (64,) inside the corrected box with modest gains, that completes."""
    x = (problem.xl + problem.xu) / 2
    x[0:5] = [0.2, 0.2, 0.2, 0.246, 0.216]  # a: starts on the reference
    x[25:55] = 0.0  # f, g, h, i, j, k: plain bars
    x[55:64] = [400, 50, 20, 400, 50, 20, 50, 5, 2]
    return x
