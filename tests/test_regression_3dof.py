"""The 3-DOF results stay bit-identical across changes to the shared base.

``tests/data/serial_parallel_3dof_regression.npz`` was written by
``tests/data/make_serial_parallel_3dof_regression.py`` on the code before the simulator
became generic in its scalar type (complex step, for the 5R robot's gradients): 32 random
designs and 16 jittered copies each of the bundled TM and SM designs, Euler and RK4. Every
array must come out identical, bit for bit.
"""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

DATA = Path(__file__).parent / "data"


@pytest.mark.slow
def test_serial_parallel_3dof_bit_identical(tmp_path):
    out = tmp_path / "now.npz"
    subprocess.run([sys.executable, str(DATA / "make_serial_parallel_3dof_regression.py"), str(out)],
                   check=True, capture_output=True)
    old, new = np.load(DATA / "serial_parallel_3dof_regression.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    for key in old.files:
        assert old[key].tobytes() == new[key].tobytes(), key
