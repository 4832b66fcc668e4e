"""A user's own system as a new module: the one-link arm example (mechatron.examples.one_link_arm)."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest

from mechatron.geometry import ALUMINIUM_DENSITY
from mechatron.problems import get_problem, problem_names
from mechatron.simulation import simulate_batch, simulate_reference

ROOT = Path(__file__).resolve().parents[1]
MODULE = ROOT / "src" / "mechatron" / "examples" / "one_link_arm.py"
DOC = ROOT / "docs" / "extending.md"
GOOD = [0.3, 0.03, 80.0, 50.0, 0.8]  # L, w (m), kp, ki, kd


@pytest.fixture(scope="module")
def arm():
    import mechatron.examples.one_link_arm as arm

    return arm


def test_import_registers(arm):
    assert "one-link-arm" in problem_names()
    problem = get_problem("one-link-arm", dt=0.002)
    assert isinstance(problem, arm.OneLinkArm)
    assert (problem.n_var, problem.n_obj, problem.n_ieq_constr) == (5, 2, 4)
    assert problem.variable_names == ["L", "w", "kp1", "ki1", "kd1"]
    assert problem.settings.dt == 0.002
    assert problem.describe()["problem"] == "one-link-arm"


def test_reasonable_design_tracks(arm):
    problem = get_problem("one-link-arm")
    result = problem.simulate(GOOD, record=True)
    assert result.status[0] == "feasible", result.failure
    assert np.all(np.isfinite(result.objectives))
    ise, effort = result.objectives[0]
    assert 0 < ise < 1e-4  # rad^2 s over 5 s: RMS error below 5 mrad
    assert 0 < effort < 5.0
    error = result.reference[0, :, 0] - result.path[0, :, 0]
    assert np.max(np.abs(error[result.time > 0.5])) < 0.01  # rad
    assert result.max_abs_torque[0, 0] < arm.TORQUE_LIMIT
    # the static constraint w <= L/5 and a non-physical design
    bad = problem.simulate([[0.2, 0.05, 80.0, 50.0, 0.8], [-0.3, 0.03, 80.0, 50.0, 0.8]])
    assert list(bad.status) == ["infeasible", "failed"]
    assert bad.constraint_values[0, 2] == pytest.approx(0.05 - 0.2 / 5)
    assert 1 <= bad.G[0, 2] < 2 and bad.violation_count[0] == 1  # pymoo's G: the count (plus the distance share)
    assert bad.failure[1] == "dynamics-singular"


def test_dynamics_closed_form(arm):
    """Uniform bar pivoted at one end, q from the horizontal: ddq = (u - m g (L/2) cos q) / (m (L^2/3 + w^2/12))."""
    problem = get_problem("one-link-arm")
    rng = np.random.default_rng(0)
    X = rng.uniform(problem.xl, problem.xu, (8, 5))
    theta = problem.design_map(X)
    L, w = X[:, 0], X[:, 1]
    m = ALUMINIUM_DENSITY * arm.THICKNESS * L * w
    np.testing.assert_allclose(theta[:, 0], m, rtol=1e-12)
    np.testing.assert_allclose(theta[:, 1], L / 2, rtol=1e-12)
    np.testing.assert_allclose(theta[:, 2], m * (L**2 + w**2) / 12, rtol=1e-12)
    np.testing.assert_array_equal(theta[:, 3:], X[:, 2:])
    ddq = np.empty(1)
    for k in range(len(X)):
        q, dq, u = rng.uniform(-np.pi, np.pi), rng.uniform(-5, 5), rng.uniform(-5, 5)
        assert arm.dynamics(theta[k], np.array([q]), np.array([dq]), np.array([u]), ddq)
        expected = (u - m[k] * 9.81 * L[k] / 2 * np.cos(q)) / (m[k] * (L[k] ** 2 / 3 + w[k] ** 2 / 12))
        assert ddq[0] == pytest.approx(expected, rel=1e-12)
    assert not arm.dynamics(np.array([0.0, 0.0, 0.0, 1.0, 1.0, 1.0]), np.zeros(1), np.zeros(1), np.zeros(1), ddq)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kernel_matches_reference(arm, integrator):
    problem = arm.OneLinkArm(integrator=integrator, dt=0.002, final_time=1.0)
    X = np.array([GOOD, [0.6, 0.06, 100.0, 100.0, 1.0], [0.2, 0.01, 0.0, 0.0, 0.0], [0.45, 0.02, 20.0, 5.0, 0.1]])
    theta = problem.design_map(X)
    fast = simulate_batch(problem.closed_loop, theta, problem.settings, record=True)
    for k in range(len(X)):
        slow = simulate_reference(problem.closed_loop, theta[k], problem.settings)
        assert fast.status[k] == slow["status"] and fast.samples[k] == slow["samples"]
        np.testing.assert_allclose(fast.costs[k], slow["costs"], rtol=1e-9)
        np.testing.assert_allclose(fast.peak_input[k], slow["peak_input"], rtol=1e-9)
        np.testing.assert_allclose(fast.input_excess[k], slow["input_excess"], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(fast.state[k], slow["state"], rtol=1e-9, atol=1e-12)


def test_pymoo_nsga2_runs(arm):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    res = minimize(get_problem("one-link-arm"), NSGA2(pop_size=20), ("n_gen", 3), seed=1, verbose=False)
    assert res.F is not None and res.F.ndim == 2 and res.F.shape[1] == 2
    assert np.all(np.isfinite(res.F)) and np.all(res.F < 1e100)
    assert res.algorithm.evaluator.n_eval == 3 * 20  # 3 generations of 20


def test_doc_matches_module():
    doc, source = DOC.read_text(), MODULE.read_text()
    assert "src/mechatron/examples/one_link_arm.py" in doc and "mechatron.examples.one_link_arm" in doc
    excerpts = re.findall(r"<!-- excerpt: src/mechatron/examples/one_link_arm.py -->\n```python\n(.*?)```", doc, re.S)
    assert len(excerpts) >= 3
    for block in excerpts:
        assert block in source, f"doc excerpt is not verbatim in the module:\n{block}"
    # the part signatures the doc lists are the simulator's
    simulation = (ROOT / "src" / "mechatron" / "simulation" / "__init__.py").read_text()  # the parts' signatures
    for signature in ("(theta, t, r, dr) -> bool", "(theta, q, dq, y, dy, Jy) -> bool", "(theta, e, de, ie, Jy, u) -> None",
                      "(theta, q, dq, u, ddq) -> bool", "(theta, t, q, dq, e, u, cost) -> None"):
        assert f"`{signature}`" in doc and signature in simulation
