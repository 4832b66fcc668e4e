"""MOEED and MODE runs stay the same across changes to the G that pymoo sees.

``tests/data/algorithm_regression_3dof.npz`` was written by
``tests/data/make_algorithm_regression.py`` (on the code before G was re-encoded, issue 8; recorded
again on kernel v3 when kernels v1 and v2 were retired in mechatron 0.2.0):
our algorithms rank on tier, violation count and constraint distance, so their runs must
not move. What "not move" means across CPUs (tests/rounding.py): every decision the runs
made (the designs in the population and archive, their violation counts, the evaluations
spent) is equal bit for bit; the objectives and constraint distances, simulated on this
CPU, agree with the fixture's within the designs' own sensitivity to rounding.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rounding import assert_within_rounding, rounding_spread

from mechatron.algorithms.dominance import evaluate
from mechatron.problems import get_problem

DATA = Path(__file__).parent / "data"
SIMULATED = ("population_F", "population_constraint_distance", "archive_F")  # floats out of the kernel


@pytest.mark.slow
def test_moeed_and_mode_runs_unchanged(tmp_path):
    out = tmp_path / "now.npz"
    subprocess.run([sys.executable, str(DATA / "make_algorithm_regression.py"), str(out)],
                   check=True, capture_output=True)
    old, new = np.load(DATA / "algorithm_regression_3dof.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    problem = get_problem("serial-parallel-3dof", final_time=1.0)  # the fixture's problem

    def simulated(X):
        e = evaluate(problem, X)
        return {"F": e.F, "constraint_distance": e.constraint_distance}

    for key in old.files:
        assert old[key].dtype == new[key].dtype and old[key].shape == new[key].shape, key
        algorithm, name = key.split("_", 1)
        if name not in SIMULATED:
            assert old[key].tobytes() == new[key].tobytes(), key  # a decision: exact
            continue
        X = new[f"{algorithm}_{name.split('_')[0]}_X"]
        if len(X) == 0:
            continue
        spread = rounding_spread(simulated, (X,))["F" if name.endswith("F") else "constraint_distance"]
        assert_within_rounding(new[key], old[key], spread, name=key)
