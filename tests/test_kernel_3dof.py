"""The 3-DOF kernel (v3, the one compiled loop) against the clear reference.

v3 tabulates the time-only reference per batch, computes the per-design constants once
(``prepare``), takes the sines and cosines of q1..q3 once per state (:func:`plant.sincos`) and
steps 16 designs at a time (``tests/test_kernel_lanes.py``) under strict IEEE flags. It must agree
with the clear numpy reference within 1e-10 relative and catch every failure at the same sample.
(Kernels v1 and v2 were retired in mechatron 0.2.0.)
"""

import dataclasses

import numba
import numpy as np
import pytest
from pymoo.optimize import minimize

from mechatron.algorithms import MOEED
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems import get_problem
from mechatron.problems.serial_parallel_3dof import CLEAR_LOOP, CLOSED_LOOP
from mechatron.simulation import COMPLETED, DIVERGED, DYNAMICS_FAILED, ClosedLoop, simulate_batch, simulate_reference

RTOL = 1e-10


def _tm(tm_design):
    return plant.pack_theta(tm_design["mass"], tm_design["com_distance"], tm_design["com_angle"],
                            tm_design["inertia"], tm_design["length"], tm_design["gains"])


def _designs(problem, tm_design):
    """Rows 0-5: TM with +-1% gains (complete); 6-9: random designs of the box; 10-13: TM with gains x5..x30 (diverge)."""
    rng = np.random.default_rng(12)
    tm = np.repeat(_tm(tm_design), 6, axis=0)
    tm[:, plant.GAINS] *= rng.uniform(0.99, 1.01, (6, 9))
    box = problem.design_map(rng.uniform(problem.xl, problem.xu, (4, problem.n_var)))
    wild = np.repeat(_tm(tm_design), 4, axis=0)
    wild[:, plant.GAINS] *= rng.uniform(5.0, 30.0, (4, 9))
    return np.concatenate([tm, box, wild])


def _close(a, b):
    return np.all(np.abs(a - b) <= RTOL * np.abs(b))


ONE_DESIGN = dataclasses.replace(CLOSED_LOOP, lanes=0, lane_parts=None)  # the one-design kernel alone


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kernel_equals_clear_reference(problem, tm_design, integrator):
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=0.5)
    thetas = _designs(problem, tm_design)
    new = simulate_batch(CLOSED_LOOP, thetas, settings)  # the lane kernel (no record)
    recorded = simulate_batch(CLOSED_LOOP, thetas, settings, record=True)  # the one-design kernel
    for name in ("status", "samples", "costs", "peak_input"):
        np.testing.assert_array_equal(getattr(new, name), getattr(recorded, name))
    new.input, new.state = recorded.input, recorded.state
    assert np.sum(new.status == COMPLETED) >= 6 and np.sum(new.status == DIVERGED) >= 4
    for n, theta in enumerate(thetas):
        slow = simulate_reference(CLEAR_LOOP, theta, settings)
        assert new.status[n] == slow["status"] or new.status[n] == DIVERGED, n
        assert new.samples[n] == slow["samples"], n
        if new.status[n] == COMPLETED:
            assert _close(new.costs[n], slow["costs"]), (n, new.costs[n], slow["costs"])  # J1, J2
            assert _close(new.peak_input[n], slow["peak_input"]), n  # peak torques
        elif slow["samples"] > 0:
            # a diverging run amplifies rounding without bound near its end: compare the torques,
            # the states and the peak torque where the clear run's state is still below 10 (rad, rad/s)
            calm = np.max(np.abs(slow["state"]), axis=1) < 10.0
            assert calm[0], n
            k = np.nonzero(calm)[0]
            assert _close(new.input[n, k], slow["input"][k]), n
            assert _close(new.state[n, k], slow["state"][k]), n
            assert _close(np.max(np.abs(new.input[n, k]), axis=0), np.max(np.abs(slow["input"][k]), axis=0)), n


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_overflow_nan_and_divergence_are_caught(problem, tm_design, integrator):
    """Gains that overflow the torque to inf, make it NaN (inf - inf), or blow the state up:
    all failures (diverged; with RK4 a stage state of inf can also make the mass matrix NaN,
    dynamics-singular), at the first samples, in the lane and the one-design kernel alike."""
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=0.5)
    thetas = np.repeat(_tm(tm_design), 4, axis=0)
    g = plant.GAINS.start
    thetas[0, g] = 1e308  # kp1 e1 overflows: u = inf
    thetas[1, g], thetas[1, g + 2] = 1e308, -1e308  # kp1 e1 + kd1 de1 = inf - inf: NaN
    thetas[2, plant.GAINS] *= 40.0  # the state grows past 1e100 (or to inf / NaN)
    new, old = simulate_batch(CLOSED_LOOP, thetas, settings), simulate_batch(ONE_DESIGN, thetas, settings)
    assert new.status[3] == COMPLETED and new.status[2] == DIVERGED
    assert set(new.status[:2]) <= ({DIVERGED} if integrator == "euler" else {DIVERGED, DYNAMICS_FAILED})
    np.testing.assert_array_equal(new.status[2:] if integrator == "rk4" else new.status,
                                  old.status[2:] if integrator == "rk4" else old.status)
    assert np.all(old.status[:2] != COMPLETED)  # (RK4's overflow path may name the failure differently)
    np.testing.assert_array_equal(new.samples, old.samples)
    assert max(new.samples[0], new.samples[1]) <= 2 and 0 < new.samples[2] < settings.n_steps + 1
    assert np.all(np.isfinite(new.costs[3]))


def test_time_only_table_equals_per_design_reference(problem, tm_design):
    """The tabulated reference gives the evaluated one's results: bit for bit with Euler (same
    sample times), within 1e-12 with RK4 (the last stage at t_(i+1) rather than t_i + dt)."""
    thetas = _designs(problem, tm_design)[:8]
    evaluated = dataclasses.replace(ONE_DESIGN, reference_is_time_only=False)
    for integrator, rtol in (("euler", 0.0), ("rk4", 1e-12)):
        settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=0.5)
        a, b = simulate_batch(ONE_DESIGN, thetas, settings), simulate_batch(evaluated, thetas, settings)
        np.testing.assert_array_equal(a.status, b.status)
        np.testing.assert_allclose(a.costs, b.costs, rtol=rtol, atol=0)


def test_sincos_within_an_ulp_of_numpy():
    x = np.concatenate([np.linspace(-50.0, 50.0, 100_001), [0.0, -0.0, np.pi / 4, 3 * np.pi / 4, 99_999.0, 2e5]])
    s, c = np.array([plant.sincos(v) for v in x]).T
    np.testing.assert_array_less(np.abs(s - np.sin(x)), 1.01 * np.spacing(np.abs(np.sin(x))) + 1e-300)
    np.testing.assert_array_less(np.abs(c - np.cos(x)), 1.01 * np.spacing(np.abs(np.cos(x))) + 1e-300)
    for bad in (np.nan, np.inf, -np.inf):
        assert np.all(np.isnan(plant.sincos(bad)))


def test_closed_loop_refuses_flags_that_hide_failures():
    for flag in ("nnan", "ninf", "reassoc", "fast"):
        with pytest.raises(ValueError, match="fastmath flags must be among"):
            dataclasses.replace(CLOSED_LOOP, fastmath={"contract", flag})
    with pytest.raises(ValueError, match="n_work"):
        dataclasses.replace(CLOSED_LOOP, n_work=0)
    with pytest.raises(ValueError, match="kernel must be one of"):
        get_problem("serial-parallel-3dof", kernel="v4")
    for retired in ("v1", "v2"):  # retired in 0.2.0: the error names the valid ones and the release that had it
        with pytest.raises(ValueError, match=rf"one of \('v3', 'generated'\), got '{retired}': kernel {retired} of "
                                             r"serial-parallel-3dof, retired in mechatron 0\.2\.0 \(`pip install "
                                             r"mechatron==0\.1\.0` has it\)"):
            get_problem("serial-parallel-3dof", kernel=retired)
    assert isinstance(CLOSED_LOOP, ClosedLoop) and get_problem("serial-parallel-3dof").describe()["kernel"] == "v3"


def test_same_seed_same_front_with_one_and_two_threads():
    """A short MOEED run: the same final population, objectives, ranking keys and archive
    (its front) with 1 and 2 numba threads (each design's simulation is independent of the
    chunking; the random box is mostly statically infeasible, so the population carries the test)."""
    problem = get_problem("serial-parallel-3dof", final_time=0.25)
    states = []
    before = numba.get_num_threads()
    try:
        for threads in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(threads)
            result = minimize(problem, MOEED(pop_size=16, second_pop_size=24, max_generations=4), seed=5)
            states.append(result.algorithm.state)
    finally:
        numba.set_num_threads(before)
    a, b = states
    assert a.n_evaluations == b.n_evaluations > 16 and a.n_failed == b.n_failed
    np.testing.assert_array_equal(a.X, b.X)
    for key in ("F", "violation_count", "constraint_distance", "tier"):
        np.testing.assert_array_equal(getattr(a.evaluation, key), getattr(b.evaluation, key))
    assert np.isfinite(a.evaluation.F).any()  # simulated designs among them
