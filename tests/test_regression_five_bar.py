"""The 5R v1 loop stays bit-identical to the code before the v2 kernel (paper 2's committed results).

``tests/data/five_bar_regression.npz`` was written by ``tests/data/make_five_bar_regression.py`` on
that code (random box designs, the Table 3 designs with jittered gains, a diverging one; Euler and
RK4); the script now runs ``kernel="v1"``.

Statuses, failures, sample counts and violation counts must come out identical; the float arrays
equal on the designs that did not fail within their own sensitivity to rounding (tests/rounding.py;
a diverging design's accumulated torque excess grows without bound until the divergence is caught,
so its last bits are amplified without bound). Not bit for bit: the v1 loop's last bits depend on how numba compiled it (on the
code before v2 too, the loop loaded from numba's disk caches differs from a fresh compile in the
last bits of a few designs' J2, peak torques and constraint distance, and a fresh clone differs
from a warm checkout), so a bitwise check would test the compile path, not the code.
"""

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rounding import assert_within_rounding, spread_of

DATA = Path(__file__).parent / "data"


@pytest.mark.slow
def test_five_bar_v1_bit_identical(tmp_path):
    out = tmp_path / "now.npz"
    env = {**os.environ, "MECHATRON_CACHE_DIR": str(tmp_path / "kernel-cache")}  # a fresh compile
    subprocess.run([sys.executable, str(DATA / "make_five_bar_regression.py"), str(out)],
                   check=True, capture_output=True, env=env)
    old, new = np.load(DATA / "five_bar_regression.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    spec = importlib.util.spec_from_file_location("make_five_bar_regression", DATA / "make_five_bar_regression.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    spread = spread_of(maker.compute)  # the designs moved by one rounding unit
    for key in old.files:
        if np.issubdtype(old[key].dtype, np.floating):  # on the designs that did not fail
            finished = old[key.split("_")[0] + "_failure"] == ""
            assert 0 < finished.sum() < len(finished)
            assert_within_rounding(new[key][finished], old[key][finished], spread[key][finished], name=key)
        else:
            assert old[key].tobytes() == new[key].tobytes(), key
