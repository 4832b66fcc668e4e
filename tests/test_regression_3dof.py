"""The 3-DOF results stay the same across changes to the shared base.

``tests/data/serial_parallel_3dof_regression.npz`` was written by
``tests/data/make_serial_parallel_3dof_regression.py`` on the code before the simulator
became generic in its scalar type (complex step, for the 5R robot's gradients): 32 random
designs and 16 jittered copies each of the bundled TM and SM designs, Euler and RK4. Statuses,
sample counts and violation counts must come out identical; the float arrays equal to the
fixture's within the designs' own sensitivity to rounding (tests/rounding.py: the fixture was
written on another CPU, whose libm and compiled code may differ in the last bits). ``G`` is
compared with the fixture's smooth constraint values (what pymoo saw before issue 8) passed
through today's ranking code (:mod:`mechatron.problems.base`), which :func:`encode` restates,
within the same rounding allowance plus one quantum (2**-40) of the ranking code's distance share.
"""

import importlib.util
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rounding import assert_within_rounding, spread_of

from mechatron.problems.base import FAILED_CONSTRAINT

DATA = Path(__file__).parent / "data"
N_INPUTS = 3


def encode(values, count, distance, status):
    """pymoo's G from the pre-issue-8 values (N, 25): a violated column reads 1 (the box column:
    never violated here), a non-physical design is charged its 3 torque columns and the failure
    column, and the first violated column of an infeasible design carries the distance share."""
    assert np.all(values[:, N_INPUTS] == 0)  # every design of the fixture lies in the box
    G = values.copy()
    violated = values > 0
    violated[:, -1] = False
    failed = status == "failed"
    charged = ~failed & (count == violated.sum(axis=1) + N_INPUTS + 1)
    assert np.all(failed | charged | (count == violated.sum(axis=1)))
    violated[charged, :N_INPUTS] = True
    violated[charged, -1] = True
    G[violated] = 1.0
    for i in np.flatnonzero(violated.any(axis=1) & ~failed):
        share = np.floor((1.0 - 1.0 / (1.0 + np.log1p(distance[i]))) * 2.0 ** 40) * 2.0 ** -40
        G[i, np.argmax(violated[i])] += share
    G[failed, -1] = FAILED_CONSTRAINT
    return G


SHARE_QUANTUM = 2.0 ** -40  # the ranking code's distance share is floored to this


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
        if key.endswith("_G"):
            stem = key[:-2]
            expected = encode(old[key], old[f"{stem}_violation_count"], old[f"{stem}_constraint_distance"],
                              old[f"{stem}_status"])
            assert_within_rounding(new[key], expected, spread[key] + SHARE_QUANTUM / 16, name=key)
            assert not np.array_equal(old[key], new[key]) or not np.any(old[key] > 0), key
        elif np.issubdtype(old[key].dtype, np.floating):
            assert_within_rounding(new[key], old[key], spread[key], name=key)
        else:
            assert old[key].tobytes() == new[key].tobytes(), key
