"""The under-actuated "cart-pole" study case: one input through mechatron.modeling's input_matrix."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from mechatron.experiments import RunConfig, start_run
from mechatron.explore.views import card_views
from mechatron.problems import get_problem, problem_names
from mechatron.simulation import simulate_batch

# an LQR of the nominal pole (Q = diag(10, 10, 1, 1), R = 0.1): u = 10 x + 44.6 th + 9.2 dx + 8.2 dth
BALANCING = [0.5, 0.02, 0.0, -10.0, 0.0, -9.24, -44.56, 0.0, -8.25]


@pytest.fixture(scope="module")
def problem():
    return get_problem("cart-pole")


def closed_form_ddq(theta, q, dq, force):
    """(M + m) ddx + m lc cos th ddth - m lc sin th dth^2 = F;  m lc cos th ddx + (I + m lc^2) ddth
    - m g lc sin th = 0 (th from the upright, leaning toward +x)."""
    M, m, lc, inertia = theta[:4]
    c, s = np.cos(q[1]), np.sin(q[1])
    A = np.array([[M + m, m * lc * c], [m * lc * c, inertia + m * lc * lc]])
    b = np.array([force + m * lc * s * dq[1] ** 2, m * 9.81 * lc * s])
    return np.linalg.solve(A, b)


def test_dynamics_equal_the_closed_form(problem):
    from mechatron.problems.cart_pole import model

    m = model()
    assert (m.n_coordinates, m.n_inputs, problem.closed_loop.n_inputs) == (2, 1, 1)
    np.testing.assert_array_equal(m.input_matrix([1.0, 1.0, 1.0, 1.0], [0.3, 0.2]), [[1.0], [0.0]])
    rng = np.random.default_rng(0)
    X = problem.xl + rng.random((200, problem.n_var)) * (problem.xu - problem.xl)
    parts = m.generated(6)
    for theta in problem.design_map(X):
        q, dq, u = rng.uniform(-2, 2, 2), rng.uniform(-3, 3, 2), rng.uniform(-20, 20, 1)
        expected = closed_form_ddq(theta, q, dq, u[0])
        scale = max(1.0, np.abs(expected).max())
        assert np.abs(m.forward_dynamics(theta, q, dq, u) - expected).max() < 1e-12 * scale
        work, ddq = np.zeros(parts.N_WORK), np.zeros(2)
        parts.prepare(theta, work)
        assert parts.output(work, q, dq, np.zeros(2), np.zeros(2), np.zeros((2, 2)))
        assert parts.dynamics(work, q, dq, u, ddq)
        assert np.abs(ddq - expected).max() < 1e-12 * scale


def test_an_lqr_design_balances_the_pole_and_lanes_agree(problem):
    assert "cart-pole" in problem_names() and problem.describe()["problem"] == "cart-pole"
    result = problem.simulate(np.array([BALANCING]), record=True)
    assert result.status[0] == "feasible", result.failure
    x, th = result.state[0, -1, 0], result.state[0, -1, 1]
    assert abs(th) < 1e-3 and abs(x) < 1e-2
    assert result.max_abs_torque[0, 0] < problem.settings.input_limit[0]
    titles = [v["title"] for v in card_views(problem, np.array(BALANCING), result)]
    assert titles == ["x over time", "th over time", "inputs against their limits",
                      "link outlines (holes C at x = 0, B at x = a)", "physical parameters (SI) and gains"]
    # without feedback the pole falls: a large deviation, and no failure
    fall = problem.simulate(np.array([[0.5, 0.02, 0.0, *[0.0] * 6]]))
    assert fall.status[0] == "feasible" and fall.objectives[0, 0] > 100 * result.objectives[0, 0]
    rng = np.random.default_rng(1)
    X = problem.xl + rng.random((40, problem.n_var)) * (problem.xu - problem.xl)
    theta = problem.design_map(X)
    loop = problem.closed_loop
    assert loop.lanes == 16
    a = simulate_batch(loop, theta, problem.settings)
    b = simulate_batch(dataclasses.replace(loop, lanes=0, lane_parts=None), theta, problem.settings)
    for name in ("status", "costs", "peak_input", "input_excess", "samples"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def test_a_small_run_has_a_front(tmp_path):
    config = RunConfig(problem="cart-pole", algorithm="moeed", evaluations=1000, seed=1, checkpoint_seconds=None,
                       algorithm_options={"pop_size": 50, "second_pop_size": 50})
    start_run(config, tmp_path / "cp")
    front = np.genfromtxt(tmp_path / "cp" / "pareto.csv", delimiter=",", names=True)
    assert front.size > 0 and np.all(np.isfinite(front["J1"]))
