"""The 5R v1 loop stays bit-identical to the code before the v2 kernel (paper 2's committed results).

``tests/data/five_bar_regression.npz`` was written by ``tests/data/make_five_bar_regression.py`` on
that code (random box designs, the Table 3 designs with jittered gains, a diverging one; Euler and
RK4); the script now runs ``kernel="v1"``. Every array must come out identical, bit for bit.

The script runs with an empty kernel cache (a fresh compile of the loop, as the fixture was
written): on main's code too, the v1 loop loaded from numba's disk cache differs from a fresh
compile in the last bits of a few designs (J2, peak torques), so the comparison pins the compile.
"""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


@pytest.mark.slow
def test_five_bar_v1_bit_identical(tmp_path):
    out = tmp_path / "now.npz"
    env = {**os.environ, "MECHATRON_CACHE_DIR": str(tmp_path / "kernel-cache")}  # a fresh compile
    subprocess.run([sys.executable, str(DATA / "make_five_bar_regression.py"), str(out)],
                   check=True, capture_output=True, env=env)
    old, new = np.load(DATA / "five_bar_regression.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    for key in old.files:
        assert old[key].tobytes() == new[key].tobytes(), key
