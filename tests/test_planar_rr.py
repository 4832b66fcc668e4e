"""The "planar-rr" study case: a two-link arm built only through mechatron.modeling."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from mechatron.experiments import RunConfig, start_run
from mechatron.geometry import ALUMINIUM_DENSITY
from mechatron.problems import get_problem, problem_names
from mechatron.simulation import simulate_batch, simulate_reference

GOOD = [0.3, 0.03, 0.3, 0.03, 2000.0, 2000.0, 30.0, 2000.0, 2000.0, 20.0]


@pytest.fixture(scope="module")
def problem():
    return get_problem("planar-rr")


def test_registered_and_built_through_the_layer(problem):
    from mechatron.problems import planar_rr

    assert "planar-rr" in problem_names()
    assert (problem.n_var, problem.n_obj, problem.n_ieq_constr) == (10, 2, 2 + 1 + 4 + 1)
    loop = problem.closed_loop
    assert loop.output.py_func.__module__.startswith("mechatron_model_")  # the generated parts
    assert loop.dynamics.py_func.__module__ == loop.output.py_func.__module__
    assert loop.lanes == 16 and loop.lane_parts.output.py_func.__name__ == "output_lanes"
    assert problem.describe()["problem"] == "planar-rr"
    assert problem.describe()["model_key"] == planar_rr.model().generated(6).MODEL_KEY
    # the initial joint angles put the nominal arm's end effector on the path's start
    q = np.array(problem.settings.initial_state[:2])
    theta = problem.design_map(np.array([GOOD]))[0]
    cx, cy, radius, _ = planar_rr.TASK
    np.testing.assert_allclose(planar_rr.model().output(theta, q), [cx + radius, cy], atol=1e-12)


def test_design_map_is_the_links_geometry(problem):
    """Plate (L + 2 overhang) x w x thickness of aluminium plus the point mass at hole B."""
    from mechatron.problems.planar_rr import MOTOR_MASS, OVERHANG, PAYLOAD_MASS, THICKNESS

    theta = problem.design_map(np.array([GOOD]))[0]
    for k, lump in ((0, MOTOR_MASS), (1, PAYLOAD_MASS)):
        L, w = GOOD[2 * k], GOOD[2 * k + 1]
        plate = ALUMINIUM_DENSITY * THICKNESS * (L + 2 * OVERHANG) * w
        mass = plate + lump
        lc = (plate * L / 2 + lump * L) / mass  # the plate's centroid is midway between the holes
        inertia_pivot = plate * ((L + 2 * OVERHANG) ** 2 + w ** 2) / 12 + plate * (L / 2) ** 2 + lump * L ** 2
        m, c, gamma, inertia, length = theta[5 * k: 5 * k + 5]
        assert m == pytest.approx(mass, rel=1e-12) and c == pytest.approx(lc, rel=1e-12)
        assert gamma == 0.0 and length == L
        assert inertia + m * c ** 2 == pytest.approx(inertia_pivot, rel=1e-12)
    np.testing.assert_array_equal(theta[10:], GOOD[4:])


def test_a_good_design_tracks_the_circle(problem):
    result = problem.simulate(np.array([GOOD]), record=True)
    assert result.status[0] == "feasible", result.failure
    error = np.linalg.norm(result.reference[0] - result.path[0], axis=1)
    assert np.max(error[result.time > 2.0]) < 0.002  # m, after the start transient
    assert np.all(result.max_abs_torque[0] < problem.settings.input_limit)
    # out of reach: infeasible through the static constraint
    short = problem.simulate(np.array([[0.2, 0.03, 0.2, 0.03, *GOOD[4:]]]))
    assert short.status[0] == "infeasible" and short.constraint_values[0, 3] > 0


def test_lane_kernel_matches_the_one_design_kernel_and_the_python_twin(problem):
    rng = np.random.default_rng(7)
    X = problem.xl + rng.random((40, problem.n_var)) * (problem.xu - problem.xl)
    theta = problem.design_map(X)
    loop = problem.closed_loop
    a = simulate_batch(loop, theta, problem.settings)
    b = simulate_batch(dataclasses.replace(loop, lanes=0, lane_parts=None), theta, problem.settings)
    for name in ("status", "costs", "peak_input", "input_excess", "samples"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    slow = simulate_reference(loop, theta[0], problem.settings)
    np.testing.assert_allclose(a.costs[0], slow["costs"], rtol=1e-11)


def test_a_small_run_has_a_front_and_cards(tmp_path):
    """A short MOEED run ends with a non-empty feasible front; its explorer card has the path, the
    torques, the link outlines and the physical parameters (the problem's view hooks)."""
    from mechatron.explore.app import create_app

    config = RunConfig(problem="planar-rr", algorithm="moeed", evaluations=1000, seed=1, checkpoint_seconds=None,
                       algorithm_options={"pop_size": 50, "second_pop_size": 50})
    summary = start_run(config, tmp_path / "rr")
    app = create_app([tmp_path / "rr"], warm=False)
    run = app.explorer.runs[0]
    assert len(run.F) > 0, (run.message, summary)
    card = app.explorer.cards[app.explorer.open_card(0, 0)]
    assert card["error"] == "" and card["summary"]["status"] == "feasible"
    assert [sim for *_, sim in card["objectives"]] == pytest.approx(run.F[0].tolist(), rel=1e-12)
    titles = [v["title"] for v in card["views"]]
    assert titles == ["path against the reference", "inputs against their limits",
                      "link outlines (holes C at x = 0, B at x = a)", "physical parameters (SI) and gains"]
    name, text = app.explorer.design_file(app.explorer.open_card(0, 0))
    assert json.loads(text)["problem"] == "planar-rr"
