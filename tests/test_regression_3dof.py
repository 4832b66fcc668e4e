"""The 3-DOF results stay the same across changes to the shared base.

``tests/data/serial_parallel_3dof_regression.npz`` was written by
``tests/data/make_serial_parallel_3dof_regression.py`` (recorded again on kernel v3 when kernels v1
and v2 were retired in mechatron 0.2.0): 32 random designs and 16 jittered copies each of the
bundled TM and SM designs, Euler and RK4. Statuses, sample counts and violation counts must come
out identical; the float arrays (``G`` included: pymoo's ranking code of :mod:`mechatron.problems.base`,
as recorded) equal to the fixture's within the designs' own sensitivity to rounding
(tests/rounding.py: a fixture written on another CPU, whose libm and compiled code may differ in the
last bits, still passes).
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rounding import assert_within_rounding, spread_of

DATA = Path(__file__).parent / "data"


def _maker():
    spec = importlib.util.spec_from_file_location("make_3dof_regression", DATA / "make_serial_parallel_3dof_regression.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    return maker


@pytest.mark.slow
def test_serial_parallel_3dof_unchanged(tmp_path):
    out = tmp_path / "now.npz"
    subprocess.run([sys.executable, str(DATA / "make_serial_parallel_3dof_regression.py"), str(out)],
                   check=True, capture_output=True)
    old, new = np.load(DATA / "serial_parallel_3dof_regression.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    spread = spread_of(_maker().compute)  # the designs moved by one rounding unit (tests/rounding.py)
    for key in old.files:
        if np.issubdtype(old[key].dtype, np.floating):
            assert_within_rounding(new[key], old[key], spread[key], name=key)
        else:
            assert old[key].tobytes() == new[key].tobytes(), key
