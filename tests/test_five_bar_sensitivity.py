"""Five-bar gradients by forward sensitivities (mechatron.plants.five_bar_sensitivity) against the
complex-step oracle: the published designs and random completed designs, both integrators, the
dead zone, failed designs, a finite-difference column, the option's validation and recording."""

import numpy as np
import pytest

from mechatron.problems import get_problem
from mechatron.problems.five_bar import GRADIENT_METHODS

pytestmark = pytest.mark.slow

RTOL = 1e-8


def _close(a, b, rtol=RTOL):
    """Per design and per output row: ``||a - b|| <= rtol ||b||`` (norm-relative: entries near 0
    compare against the row's scale); rows that are exactly 0 in the oracle must be 0."""
    a, b = np.asarray(a), np.asarray(b)
    assert a.shape == b.shape
    scale = np.linalg.norm(b, axis=-1)
    err = np.linalg.norm(a - b, axis=-1)
    assert np.all(err <= rtol * scale), f"worst relative error {np.max(err / np.where(scale > 0, scale, 1))}"


def _random_completed(problem, n, seed, spread=0.05):
    """``n`` designs near the published ones (every variable scaled by 1 +- spread, clipped to the
    box) that run to the end."""
    rng = np.random.default_rng(seed)
    base = np.stack(list(problem.reference_designs().values()))
    X = base[rng.integers(0, len(base), 4 * n)] * (1 + spread * rng.uniform(-1, 1, (4 * n, problem.n_var)))
    X = np.clip(X, problem.xl, problem.xu)
    done = problem.simulate(X).failure == ""
    assert done.sum() >= n
    return X[done][:n]


def _compare(problem, X):
    gs = problem.gradients(X, method="sensitivity")
    gc = problem.gradients(X, method="complex-step")
    _close(gs["dF"], gc["dF"])
    _close(gs["dG"], gc["dG"])
    np.testing.assert_array_equal(gs["F"], gc["F"])
    assert np.all(gs["simulations"][gs["result"].failure == ""] == 2)
    return gs, gc


@pytest.fixture(scope="module")
def problem():
    return get_problem("five-bar")


def test_published_and_random_designs_rk4(problem):
    designs = problem.reference_designs()
    X = np.concatenate([np.stack([designs["synergetic"], designs["sequential"]]), _random_completed(problem, 6, 1)])
    gs, gc = _compare(problem, X)
    assert problem.gradient == "sensitivity"
    g = problem.gradients(X[:2])  # the default is the sensitivity run
    np.testing.assert_array_equal(g["dF"], gs["dF"][:2])
    # every column of J moves: not a vacuous comparison
    assert np.all(np.abs(gs["dF"][:, 0, :5]) > 0) and np.all(np.abs(gs["dF"][:, 0, 45:]) > 0)


def test_euler_dead_zone_lemniscate_and_last_sample(problem):
    """Both integrators, both dead-zone modes (their slopes), another path and index sum."""
    for options in (dict(integrator="euler", dt=0.002), dict(dead_zone="compensated"),
                    dict(dead_zone="uncompensated", form="multi-objective", index_samples="n")):
        p = get_problem("five-bar", **options)
        designs = p.reference_designs()
        X = np.concatenate([designs["synergetic"][None], _random_completed(p, 2, 2)])
        _compare(p, X)


def test_failed_designs_keep_todays_gradients(problem):
    """Failed and non-physical designs: zero objective and torque derivatives, box and static ones kept,
    the same as the complex step's."""
    x = problem.reference_designs()["synergetic"]
    bad = np.stack([x] * 5)
    bad[0, 0] = np.nan
    bad[1, 2], bad[1, 3] = 0.2, 0.2  # the circle is out of reach
    bad[2, 5] = -1.0  # non-physical
    bad[3, 47] = 5.5  # kd1 = 5.5: diverges
    gs, gc = _compare(problem, bad)
    failed = gs["result"].failure != ""
    assert failed[:4].all() and not failed[4]
    assert np.all(gs["dF"][failed] == 0) and np.all(gs["dG"][failed, :2] == 0)
    assert gs["dG"][2, 2, 5] < 0  # the box derivative leads b1 back up
    assert np.all(gs["simulations"][failed] == 1)


def test_one_column_against_central_differences(problem):
    x = problem.reference_designs()["sequential"]
    g = problem.gradients(x[None])
    for v in (2, 46):  # a3 and ki1
        step = 1e-6 * abs(x[v])
        plus, minus = x.copy(), x.copy()
        plus[v] += step
        minus[v] -= step
        r = problem.simulate(np.stack([plus, minus]))
        fd = (r.objectives[0, 0] - r.objectives[1, 0]) / (2 * step)
        assert abs(g["dF"][0, 0, v] - fd) <= 1e-5 * abs(fd)


def test_option_is_validated_and_recorded():
    assert GRADIENT_METHODS == ("sensitivity", "complex-step")
    with pytest.raises(ValueError, match="gradient must be one of"):
        get_problem("five-bar", gradient="adjoint")
    p = get_problem("five-bar", gradient="complex-step")
    assert p.describe()["gradient"] == "complex-step"
    assert get_problem("five-bar").describe()["gradient"] == "sensitivity"
    x = p.reference_designs()["synergetic"][None]
    with pytest.raises(ValueError, match="gradient method must be one of"):
        p.gradients(x, method="finite-differences")
    assert p.gradients(x)["simulations"][0] > 2  # the complex step: one run per direction


def test_runs_recorded_before_the_option_can_keep_the_complex_step(monkeypatch):
    """The option is a problem option with its value in ``describe()`` (run.json's ``problem``): with
    the runner's RECORDED_BEFORE naming ``gradient: "complex-step"`` (the runner's side, its one
    entry), a run.json written before the option rebuilds its problem on the complex step, a run
    recorded with it on the recorded value."""
    from mechatron.experiments import runner

    monkeypatch.setitem(runner.RECORDED_BEFORE, "gradient", "complex-step")
    config = runner.RunConfig(problem="five-bar", algorithm="de", problem_options={"final_time": 0.1},
                              evaluations=100, seed=3)
    recorded = config.build_problem().describe()
    assert recorded["gradient"] == "sensitivity"
    before = {k: v for k, v in recorded.items() if k != "gradient"}
    assert runner.problem_as_recorded(config, {"problem": before}).gradient == "complex-step"
    assert runner.problem_as_recorded(config, {"problem": recorded}).gradient == "sensitivity"
