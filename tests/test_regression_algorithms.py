"""MOEED and MODE runs stay bit-identical across changes to the G that pymoo sees.

``tests/data/algorithm_regression_3dof.npz`` was written by
``tests/data/make_algorithm_regression.py`` on the code before G was re-encoded (issue 8):
our algorithms rank on tier, violation count and constraint distance, so their runs must
not move by a bit.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


@pytest.mark.slow
def test_moeed_and_mode_runs_bit_identical(tmp_path):
    out = tmp_path / "now.npz"
    subprocess.run([sys.executable, str(DATA / "make_algorithm_regression.py"), str(out)],
                   check=True, capture_output=True)
    old, new = np.load(DATA / "algorithm_regression_3dof.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    for key in old.files:
        assert old[key].dtype == new[key].dtype and old[key].shape == new[key].shape, key
        assert old[key].tobytes() == new[key].tobytes(), key
