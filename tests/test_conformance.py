"""The same checks over every registered problem (as dm_control's suite test does): finite
objectives and constraints on random designs inside the bounds, the same seed reproduces, two
instances share no state, and a tiny MOEED run resumed from a checkpoint equals the run left alone."""

import numpy as np
import pytest

from mechatron.experiments.runner import RunConfig, read_history, resume_run, start_run
from mechatron.problems import get_problem, problem_names
from test_checkpoint_data import _Stop, _stop_after  # an interruption after a generation

SHORT = {"final_time": 0.2}  # a short horizon: every problem takes it, and it keeps the file fast


def _designs(problem, seed: int, n: int = 4) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return problem.xl + rng.random((n, problem.n_var)) * (problem.xu - problem.xl)


def _evaluate(problem, X) -> tuple[np.ndarray, np.ndarray]:
    out = problem.evaluate(X, return_values_of=["F", "G"])
    return np.asarray(out[0]), np.asarray(out[1])


@pytest.mark.parametrize("name", problem_names())
def test_random_designs_inside_the_bounds_give_finite_outputs_and_the_seed_reproduces(name):
    problem = get_problem(name, **SHORT)
    X = _designs(problem, seed=7)
    F, G = _evaluate(problem, X)
    assert F.shape == (len(X), problem.n_obj) and G.shape == (len(X), problem.n_ieq_constr)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(G)), name
    F2, G2 = _evaluate(problem, _designs(problem, seed=7))
    assert np.array_equal(F, F2) and np.array_equal(G, G2)  # the same designs, bit for bit


@pytest.mark.parametrize("name", problem_names())
def test_two_instances_share_no_state(name):
    a, b = get_problem(name, **SHORT), get_problem(name, **SHORT)
    X, Y = _designs(a, seed=1), _designs(a, seed=2)
    before = _evaluate(b, Y)
    _evaluate(a, X)
    a.xl[0] = a.xl[0] - 1.0  # changing one instance's bounds ...
    after = _evaluate(b, Y)
    assert b.xl[0] != a.xl[0]  # ... leaves the other's alone
    assert all(np.array_equal(u, v) for u, v in zip(before, after))


@pytest.mark.parametrize("name", problem_names())
def test_a_tiny_moeed_run_resumed_from_its_checkpoint_equals_the_run_left_alone(name, tmp_path):
    config = RunConfig(problem=name, problem_options=dict(SHORT), evaluations=64, seed=3,
                       checkpoint_seconds=None, checkpoint_generations=1,
                       algorithm_options={"pop_size": 8, "second_pop_size": 8})
    start_run(config, tmp_path / "whole")
    with pytest.raises(_Stop):
        start_run(config, tmp_path / "cut", progress=_stop_after(2))
    assert not (tmp_path / "cut" / "pareto.csv").exists()  # it did stop before the end
    resume_run(tmp_path / "cut")
    assert len(read_history(tmp_path / "cut")) == len(read_history(tmp_path / "whole")) >= 3  # generations ran
    # the front (empty where no tiny-run design is feasible, as on the five-bar) is the same, bit for bit
    assert (tmp_path / "cut" / "pareto.csv").read_bytes() == (tmp_path / "whole" / "pareto.csv").read_bytes()
