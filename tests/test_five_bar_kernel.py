"""The 5R loop (kernel v3, the one compiled loop) against a clear reduced-model loop.

v3 (``problems.five_bar.CLOSED_LOOP``) computes the per-design constants once (``prepare``), one
sincos per actuated angle per state, shares the pose between the dynamics and the cost and inlines
every part, under IEEE float flags, with a branch-free atan2 (so that its lane kernel agrees bit for
bit: ``tests/test_five_bar_lanes.py``). It must agree with the clear loop (the C library's atan2
and acos) within 1e-10 relative and fail where it fails, at the same sample. The complex-step
gradients run through it in ``tests/test_five_bar_problem.py``. (Kernel v1 was retired in 0.2.0,
v2 in 0.3.0.)
"""

import dataclasses

import numpy as np
import pytest

from mechatron.controllers import joint_pid_dead_zone
from mechatron.plants import five_bar as plant
from mechatron.problems import get_problem
from mechatron.problems.five_bar import CLOSED_LOOP
from mechatron.simulation import (COMPLETED, DIVERGED, DYNAMICS_FAILED, REFERENCE_FAILED, simulate_batch,
                                  simulate_reference)

pytestmark = pytest.mark.slow
RTOL = 1e-10


def _params(theta):
    angle = np.arctan2(theta[plant.SIN_COM_ANGLE], theta[plant.COS_COM_ANGLE])
    return plant.Parameters(theta[plant.LENGTH], theta[plant.MASS], theta[plant.COM_DISTANCE], angle,
                            theta[plant.INERTIA])


def _clear_dynamics(theta, q, dq, u, ddq):
    """``D ddq = u - C dq - g`` from the plant's numpy matrices (rho-projected free model)."""
    params, assembly = _params(theta), int(theta[plant.ASSEMBLY_INDEX])
    if plant.is_singular(params, q, assembly, tolerance=theta[plant.TOL_INDEX]):
        return False
    D = plant.mass_matrix(params, q, assembly)
    C = plant.coriolis_matrix(params, q, dq, assembly)
    with np.errstate(all="ignore"):  # a diverging run overflows: the simulator reports it
        ddq[:] = np.linalg.solve(D, u - C @ dq - plant.gravity_vector(params, q, assembly))
    return True


def _clear_output(theta, q, dq, y, dy, Jy):
    y[:], dy[:], Jy[:] = q, dq, np.eye(2)
    return True


def _clear_cost(theta, t, q, dq, e, u, cost):
    J = plant.jacobian(_params(theta), q, int(theta[plant.ASSEMBLY_INDEX]))
    cost[:] = e[0] ** 2, e[1] ** 2, abs(np.linalg.det(J)) / np.sum(J * J)


CLEAR_LOOP = dataclasses.replace(CLOSED_LOOP, output=_clear_output, dynamics=_clear_dynamics,
                                 running_cost=_clear_cost, control=joint_pid_dead_zone.py_func,
                                 reference=plant.reference_kernel, prepare=None, n_work=0, fastmath=frozenset(),
                                 lanes=0, lane_parts=None)


@pytest.fixture(scope="module")
def problem():
    return get_problem("five-bar", final_time=0.5)


@pytest.fixture(scope="module")
def thetas(problem):
    """Rows 0-5: the synergetic design, gains +-5% (complete); 6-9: random physical designs of
    the box; then failing ones: kd1 = 5.5 (diverges), short distal links (reference out of
    reach), singularity tolerance 0.999 (singular), kp1 = 1e308 (torque inf), kp1 - kd1 = inf - inf (NaN)."""
    rng = np.random.default_rng(7)
    syn = problem.reference_designs()["synergetic"]
    X = np.repeat(syn[None], 6, axis=0)
    X[:, 45:51] *= rng.uniform(0.95, 1.05, (6, 6))
    box = rng.uniform(problem.xl, problem.xu, (400, problem.n_var))
    theta_box = problem.design_map(box)
    physical = theta_box[problem.physically_valid(theta_box)]
    bad = np.repeat(syn[None], 2, axis=0)
    bad[0, 47] = 5.5
    bad[1, 2], bad[1, 3] = 0.2, 0.2
    theta = np.concatenate([problem.design_map(X), physical[:4], problem.design_map(bad),
                            np.repeat(problem.design_map(syn[None]), 3, axis=0)])
    g = plant.GAINS.start
    theta[-3, plant.TOL_INDEX] = 0.999
    theta[-2, g] = 1e308
    theta[-1, g], theta[-1, g + 2] = 1e308, -1e308
    assert len(physical) >= 4
    return theta


def _close(a, b):
    return np.all(np.abs(a - b) <= RTOL * np.abs(b))


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_loop_equals_the_clear_loop(problem, thetas, integrator):
    settings = dataclasses.replace(problem.settings, integrator=integrator)
    new = simulate_batch(CLOSED_LOOP, thetas, settings, record=True)
    assert np.all(new.status[:6] == COMPLETED)
    assert new.status[10] == DIVERGED and new.status[11] == REFERENCE_FAILED and new.status[12] == DYNAMICS_FAILED
    assert new.status[13] != COMPLETED and new.status[14] != COMPLETED and max(new.samples[13:]) <= 2
    for n in (0, 1, 6, 10, 11, 12):  # the clear loop: plain Python, numpy matrices
        slow = simulate_reference(CLEAR_LOOP, thetas[n], settings)
        assert slow["status"] == new.status[n] and slow["samples"] == new.samples[n], n
        if slow["status"] == COMPLETED:
            assert _close(new.costs[n], slow["costs"]), (n, new.costs[n], slow["costs"])
            assert _close(new.peak_input[n], slow["peak_input"]), n
        elif slow["status"] == DIVERGED:  # before the blow-up
            calm = np.max(np.abs(slow["state"]), axis=1) < 10.0
            k = np.flatnonzero(calm)
            assert calm[:5].all() and _close(new.input[n, k], slow["input"][k]), n


def test_kernel_option():
    assert get_problem("five-bar").describe()["kernel"] == "v3"
    assert get_problem("five-bar", index_samples="n").closed_loop is CLOSED_LOOP
    # the default sums Fig. 4's n + 1 samples: the same loop with the last sample's cost added
    paper = get_problem("five-bar").closed_loop
    assert paper.final_sample_cost and paper == dataclasses.replace(CLOSED_LOOP, final_sample_cost=True)
    with pytest.raises(ValueError, match="kernel must be one of"):
        get_problem("five-bar", kernel="v4")
    with pytest.raises(ValueError, match=r"one of \('v3',\), got 'v1': kernel v1 of five-bar, retired in mechatron "
                                         r"0\.2\.0 \(`pip install mechatron==0\.1\.0` has it\)"):
        get_problem("five-bar", kernel="v1")
    with pytest.raises(ValueError, match=r"one of \('v3',\), got 'v2': kernel v2 of five-bar, retired in mechatron "
                                         r"0\.3\.0 \(`pip install mechatron==0\.2\.0` has it\)"):
        get_problem("five-bar", kernel="v2")
    assert not {"nnan", "ninf", "reassoc"} & CLOSED_LOOP.fastmath
