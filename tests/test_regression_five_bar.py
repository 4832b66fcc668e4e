"""The 5R loop (kernel v2) stays identical to its recorded results.

``tests/data/five_bar_regression.npz`` was written by ``tests/data/make_five_bar_regression.py``
(random box designs, the Table 3 designs with jittered gains, a diverging one; Euler and RK4); it
was recorded again on kernel v2 when v1 was retired (mechatron 0.2.0).

Statuses, failures, sample counts and violation counts must come out identical; the float arrays
equal on the designs that did not fail within their own sensitivity to rounding (tests/rounding.py;
a diverging design's accumulated torque excess grows without bound until the divergence is caught,
so its last bits are amplified without bound). Not bit for bit: under its relaxed float flags the
loop's last bits can depend on how numba compiled it (in 0.1.0 the v1 loop loaded from numba's disk
caches differed from a fresh compile in the last bits of a few designs' J2, peak torques and
constraint distance), so a bitwise check would test the compile path, not the code.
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
def test_five_bar_loop_unchanged(tmp_path):
    out = tmp_path / "now.npz"
    env = {**os.environ, "MECHATRON_CACHE_DIR": str(tmp_path / "kernel-cache")}  # a fresh compile
    subprocess.run([sys.executable, str(DATA / "make_five_bar_regression.py"), str(out)],
                   check=True, capture_output=True, env=env)
    old, new = np.load(DATA / "five_bar_regression.npz"), np.load(out)
    assert sorted(old.files) == sorted(new.files)
    spread = spread_of(_maker().compute)  # the designs moved by one rounding unit
    for key in old.files:
        if np.issubdtype(old[key].dtype, np.floating):  # on the designs that did not fail
            finished = old[key.split("_")[0] + "_failure"] == ""
            assert 0 < finished.sum() < len(finished)
            assert_within_rounding(new[key][finished], old[key][finished], spread[key][finished], name=key)
        else:
            assert old[key].tobytes() == new[key].tobytes(), key


def _maker():
    spec = importlib.util.spec_from_file_location("make_five_bar_regression", DATA / "make_five_bar_regression.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    return maker


@pytest.mark.slow
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_five_bar_paper_samples_against_the_fixture(integrator):
    """``index_samples="paper"`` (Fig. 4's n + 1 samples) on the fixture's designs: the same motion,
    statuses, peaks and violations as the fixture (the left sum); each index larger by exactly
    its integrand at the last sample t_n times dt."""
    from mechatron.problems import get_problem

    old = np.load(DATA / "five_bar_regression.npz")
    p = get_problem("five-bar", integrator=integrator, final_time=0.5, index_samples="paper")
    X = _maker().fixture_designs(p)
    r = p.simulate(X, record=True)
    assert list(r.status) == list(old[f"{integrator}_status"]) and list(r.failure) == list(old[f"{integrator}_failure"])
    np.testing.assert_array_equal(r.samples, old[f"{integrator}_samples"])
    np.testing.assert_array_equal(r.violation_count, old[f"{integrator}_violation_count"])
    finished = old[f"{integrator}_failure"] == ""
    np.testing.assert_allclose(r.max_abs_torque[finished], old[f"{integrator}_max_abs_torque"][finished], rtol=1e-12)
    dt, tf = p.settings.dt, p.settings.final_time
    for n in np.flatnonzero(finished):
        e = r.reference[n, -1] - r.path[n, -1]
        m = p.task_kinematics(X[n], r.path[n, -1:])["manipulability"][0]
        last = {"J1": e[0] ** 2 * dt, "J2": e[1] ** 2 * dt, "J3": -2 / tf * m * dt}
        for key, term in last.items():
            gap = r.indices[key][n] - old[f"{integrator}_{key}"][n]
            assert gap == pytest.approx(term, rel=1e-6, abs=1e-12 * abs(old[f"{integrator}_{key}"][n])), (n, key)
