"""MOEED / MODE: operators, constrained dominance, archive, engine bookkeeping, pymoo runs."""

from dataclasses import replace

import numpy as np
import pytest
from pymoo.core.problem import Problem
from pymoo.optimize import minimize
from pymoo.problems import get_problem as pymoo_problem
from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

from mechatron.algorithms import MODE, MOEED, Evaluation, MOEEDConfig, MOEEDEngine, evaluate, get_algorithm
from mechatron.algorithms.archive import Archive, accept, crowding_distance, grid_cells
from mechatron.algorithms.de import binomial_crossover, distinct_indices, handle_bounds
from mechatron.algorithms.dominance import FAILED, FEASIBLE, INFEASIBLE, constrained_dominates
from mechatron.metrics import igd, non_dominated


# -- DE operators ----------------------------------------------------------------------

def test_distinct_indices_exclude_the_target():
    rng = np.random.default_rng(0)
    r = distinct_indices(rng, 5, 3, exclude=np.arange(5).repeat(200))
    target = np.arange(5).repeat(200)
    assert np.all(r != target[:, None])
    assert np.all((r[:, 0] != r[:, 1]) & (r[:, 0] != r[:, 2]) & (r[:, 1] != r[:, 2]))
    assert set(np.unique(r)) == set(range(5))
    with pytest.raises(ValueError, match="at least"):
        distinct_indices(rng, 3, 3, exclude=np.arange(3))


def test_binomial_crossover_arithmetic():
    rng = np.random.default_rng(1)
    target, mutant = np.zeros((50, 8)), np.ones((50, 8))
    assert np.all(binomial_crossover(target, mutant, 0.0, rng).sum(axis=1) == 1)  # only j_rand
    assert np.all(binomial_crossover(target, mutant, 1.0, rng) == 1)
    share = binomial_crossover(np.zeros((4000, 10)), np.ones((4000, 10)), 0.85, rng).mean()
    assert 0.85 < share < 0.88  # CR plus the forced j_rand component: 0.85 + 0.15 / 10


def test_rand1_mutation_on_a_hand_made_population():
    """Phase 1 of MODE: trial = x_r1 + F (x_r2 - x_r3) where crossed, target elsewhere."""
    config = MOEEDConfig(pop_size=4, eef=1.0, max_generations=1, F=0.5, CR=1.0)
    engine = MOEEDEngine(config)
    xl, xu = np.full(2, -100.0), np.full(2, 100.0)
    state = engine.start(xl, xu, np.random.default_rng(0))
    state.X = np.array([[0.0, 0.0], [1.0, 2.0], [3.0, 5.0], [10.0, 20.0]])
    state.evaluation = Evaluation(np.zeros((4, 2)), np.zeros(4, int), np.zeros(4), np.zeros(4, int))
    probe = np.random.default_rng(0)
    probe.uniform(0.5, 0.5), probe.uniform(1.0, 1.0)
    r = distinct_indices(probe, 4, 3, exclude=np.arange(4))
    trial = engine.ask(state)
    P = state.X
    np.testing.assert_allclose(trial, P[r[:, 0]] + 0.5 * (P[r[:, 1]] - P[r[:, 2]]))


@pytest.mark.parametrize("method", ["midpoint", "reinitialize", "reflect", "clip"])
def test_bound_handling_stays_in_the_box(method):
    rng = np.random.default_rng(2)
    xl, xu = np.zeros(6), np.ones(6)
    trial = rng.normal(0.5, 2.0, (500, 6))
    parent = rng.random((500, 6))
    out = handle_bounds(trial, xl, xu, method, rng, parent=parent)
    assert np.all((out >= xl) & (out <= xu))
    inside = (trial >= xl) & (trial <= xu)
    np.testing.assert_array_equal(out[inside], trial[inside])
    if method == "midpoint":
        low = trial < 0
        np.testing.assert_allclose(out[low], parent[low] / 2)


# -- constrained dominance ----------------------------------------------------------------

def _ev(F, count, distance, tier):
    return Evaluation(np.atleast_2d(np.asarray(F, float)), np.asarray(count), np.asarray(distance, float),
                      np.asarray(tier))


def test_constrained_dominance_truth_table():
    rng = np.random.default_rng(0)
    a = _ev([[1, 1], [5, 5], [9, 9], [9, 9], [9, 9], [1, 1], [1, 2]],
            [0, 0, 1, 2, 2, 1, 0], [0, 0, 5.0, 0.1, 0.2, 1, 0],
            [FEASIBLE, FEASIBLE, INFEASIBLE, INFEASIBLE, INFEASIBLE, INFEASIBLE, FEASIBLE])
    b = _ev([[2, 2], [1, 9], [0, 0], [0, 0], [0, 0], [0, 0], [2, 1]],
            [0, 0, 2, 2, 2, 0, 0], [0, 0, 0.1, 0.2, 0.1, 0, 0],
            [FEASIBLE, INFEASIBLE, INFEASIBLE, INFEASIBLE, INFEASIBLE, FAILED, FEASIBLE])
    expected = [True,   # both feasible, Pareto-dominates
                True,   # feasible beats infeasible whatever the objectives
                True,   # fewer violated constraints
                True,   # same count, smaller distance
                False,  # same count, larger distance
                True,   # infeasible beats failed
                False]  # mutually non-dominated
    np.testing.assert_array_equal(constrained_dominates(a, b, rng), expected)
    np.testing.assert_array_equal(constrained_dominates(b, a, rng)[[0, 1, 5]], [False, False, False])


def test_failed_pairs_are_a_fair_coin():
    rng = np.random.default_rng(3)
    n = 4000
    a = _ev(np.zeros((n, 2)), np.zeros(n, int), np.zeros(n), np.full(n, FAILED))
    share = constrained_dominates(a, a, rng).mean()
    assert 0.47 < share < 0.53


def test_evaluation_from_pymoo_constraints():
    F = np.array([[1.0, 2.0], [1.0, 2.0], [np.nan, 1.0]])
    G = np.array([[-1.0, 0.0], [0.5, 2.0], [0.0, 0.0]])
    ev = Evaluation.from_constraints(F, G)
    np.testing.assert_array_equal(ev.tier, [FEASIBLE, INFEASIBLE, FAILED])
    np.testing.assert_array_equal(ev.violation_count[:2], [0, 2])
    assert ev.constraint_distance[1] == pytest.approx(2.5)


# -- archive -------------------------------------------------------------------------------

def test_archive_accepts_only_non_dominated_and_respects_capacities():
    rng = np.random.default_rng(4)
    archive = Archive.empty(3, 2)
    for _ in range(20):
        t = rng.random(300)
        F = np.stack([t, 1 - t], axis=1) + rng.random((300, 1)) * 0.05  # a noisy linear front
        archive = accept(archive, rng.random((300, 3)), F, archive_size=150, divisions=10, cell_capacity=12)
        assert len(archive) <= 150
        assert np.all(non_dominated(archive.F))
        assert np.bincount(grid_cells(archive.F, 10)).max() <= 12
    # an empty archive takes a first feasible point; a dominated candidate is refused
    one = accept(Archive.empty(1, 2), [[0.0]], [[1.0, 1.0]], 10, 10, 5)
    assert len(one) == 1 and len(accept(one, [[1.0]], [[2.0, 2.0]], 10, 10, 5)) == 1
    # a dominating candidate removes the member it dominates
    better = accept(one, [[2.0]], [[0.5, 0.5]], 10, 10, 5)
    np.testing.assert_array_equal(better.F, [[0.5, 0.5]])


def test_pruning_keeps_the_ends_of_a_cell():
    F = np.stack([np.linspace(0, 0.05, 30), np.linspace(0.05, 0, 30)], axis=1)
    F = np.vstack([F, [[1.0, -1.0]], [[-1.0, 1.0]]])  # stretch the grid: the 30 share one cell
    archive = accept(Archive.empty(1, 2), np.zeros((32, 1)), F, archive_size=100, divisions=10, cell_capacity=5)
    assert len(archive) == 2 + 5
    kept = {tuple(f) for f in archive.F}
    assert tuple(F[0]) in kept and tuple(F[29]) in kept
    assert np.isinf(crowding_distance(F[:30])[[0, 29]]).all()


# -- engine bookkeeping ----------------------------------------------------------------------

def _run_engine(problem, config, seed):
    engine = MOEEDEngine(config)
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(seed))
    phases = []
    while not engine.finished(state):
        X = engine.ask(state)
        engine.tell(state, X, evaluate(problem, X))
        phases.append(state.last["phase"])
    return state, phases


def test_evaluation_counts_and_phase_switch():
    problem = pymoo_problem("zdt1")
    config = MOEEDConfig(pop_size=20, second_pop_size=30, eef=0.4, max_generations=25)
    state, phases = _run_engine(problem, config, 1)
    assert config.phase1_generations == 10
    assert phases == [0] + [1] * 10 + [2] * 15
    assert state.n_evaluations == config.evaluations() == 20 * 11 + 30 * 15
    budget = MOEEDConfig.for_budget(960_000, eef=0.4)
    assert budget.max_generations == 6000 and budget.evaluations() >= 960_000
    smaller = MOEEDConfig(eef=0.4, max_generations=budget.max_generations - 1)
    assert smaller.evaluations() < 960_000
    # MODE, experiment 5: the initial population counts, so 9599 generations make 960,000 evaluations
    assert MOEEDConfig.for_budget(960_000, eef=1.0).max_generations == 9599


def test_minimize_equals_hand_run_loop():
    """pymoo's minimize and our own ask/tell loop give the same archive (pymoo test_min_equals_loop)."""
    problem = pymoo_problem("zdt3")
    options = dict(pop_size=20, second_pop_size=40, eef=0.5, max_generations=30)
    res = minimize(problem, MOEED(**options), seed=7)
    state, _ = _run_engine(problem, MOEEDConfig(**options), 7)
    np.testing.assert_array_equal(res.F, state.archive.F)
    np.testing.assert_array_equal(res.X, state.archive.X)
    assert res.algorithm.state.n_evaluations == MOEEDConfig(**options).evaluations()


def test_same_seed_same_front_other_seed_other_front():
    problem = pymoo_problem("zdt1")
    a = minimize(problem, MOEED(pop_size=20, second_pop_size=40, max_generations=20), seed=3)
    b = minimize(problem, MOEED(pop_size=20, second_pop_size=40, max_generations=20), seed=3)
    c = minimize(problem, MOEED(pop_size=20, second_pop_size=40, max_generations=20), seed=4)
    np.testing.assert_array_equal(a.F, b.F)
    assert a.F.shape != c.F.shape or not np.array_equal(a.F, c.F)


# 30,100 evaluations, seed 1. Three checks per case, each against the problem's true front R
# (pymoo's pareto_front()), so none is met by a collapsed archive:
# - convergence: GD = mean distance of the archive's points to R (igd(R, F)) below gd;
# - spread: the archive spans at least `extent` of R's range in every objective;
# - IGD below igd, and every igd bound is at most 0.4 x the IGD of R's two end points alone
#   (a two-point "front" at the true extremes), so the bound is tied to the front, not to our output.
# Measured (this branch, seed 1): GD / extent / IGD
#   zdt1 moeed 0.034 / 1.00 / 0.031   mode 0.066 / 0.89 / 0.099
#   zdt3 moeed 0.014 / 0.99 / 0.021   mode 0.044 / 0.93 / 0.096
#   bnh  moeed 0.38  / 1.00 / 0.067   mode 0.46  / 0.74 / 4.2
#   srn  moeed 1.8   / 1.11 / 0.110   mode 1.6   / 1.10 / 1.5  (pymoo's SRN front is a sample: GD ~ 1.7)
#   zdt2 moeed 0.026 / 0.00 / 0.62    mode 0.001 / 0.00 / 0.61  (one point)
# ZDT2 is a known failure of both: without diversity preservation in the DE selection the base
# population collapses to the x1 = 0 end of the concave front; the archive is the single point
# near (0, 1), whose IGD (0.61) is that end point's alone. Its convergence is asserted; its spread
# is a strict xfail, which turns red the day the collapse is fixed. (The paper's algorithm keeps it;
# MOEED(preset="improved") does not collapse: test_zdt2_no_longer_collapses_under_the_improved_preset.)
IGD_CASES = [  # name, algorithm, gd, extent, igd
    ("zdt1", "moeed", 0.07, 0.95, 0.06), ("zdt1", "mode", 0.13, 0.7, 0.15),
    ("zdt3", "moeed", 0.03, 0.95, 0.05), ("zdt3", "mode", 0.09, 0.7, 0.15),
    ("bnh", "moeed", 0.8, 0.95, 0.15), ("bnh", "mode", 0.9, 0.6, 6.0),
    ("srn", "moeed", 2.5, 0.95, 0.25), ("srn", "mode", 2.5, 0.9, 3.0),
    *[pytest.param("zdt2", a, gd, 0.5, 0.12, marks=pytest.mark.xfail(
        strict=True, raises=AssertionError, reason="known collapse onto the x1 = 0 end of ZDT2 (see above)"))
      for a, gd in (("moeed", 0.05), ("mode", 0.05))],
]


def _igd_run(name, algorithm):
    problem = pymoo_problem(name)
    alg = MOEED(eef=0.5, max_generations=200) if algorithm == "moeed" else MODE(max_generations=300)
    res = minimize(problem, alg, seed=1)
    assert res.algorithm.state.n_evaluations == 30_100
    return problem, res


@pytest.mark.parametrize("name, algorithm, gd, extent, bound", IGD_CASES)
def test_igd_on_pymoo_problems(name, algorithm, gd, extent, bound):
    """30,100 evaluations: MOEED eef 0.5, 200 generations (BP 100, BP2 200); MODE 300 x 100."""
    problem, res = _igd_run(name, algorithm)
    R = problem.pareto_front()
    ends = R[[np.argmin(R[:, 0]), np.argmax(R[:, 0])]]
    assert bound <= 0.4 * igd(ends, R)  # the bound is far below what the extremes alone reach
    assert igd(R, res.F) < gd  # convergence: the archive lies on the true front
    span = (res.F.max(axis=0) - res.F.min(axis=0)) / (R.max(axis=0) - R.min(axis=0))
    assert np.all(span >= extent), span  # spread: it covers the front's range
    assert igd(res.F, R) < bound
    if name in ("bnh", "srn"):  # constrained: the archive holds only feasible designs
        G = problem.evaluate(res.X, return_values_of=["G"])
        assert np.all(G <= 0)


@pytest.mark.parametrize("algorithm", ["moeed", "mode"])
def test_zdt2_converges(algorithm):
    """ZDT2's archive (the collapse above) still lies on the true front: GD < 0.05."""
    problem, res = _igd_run("zdt2", algorithm)
    assert igd(problem.pareto_front(), res.F) < 0.05


def test_moeed_on_the_co_design_problem(problem):
    # random designs mostly violate the dependent bounds; ~100 generations find the first feasible ones
    # on some seeds (v2 kernel, 130 generations: seeds 1 and 4 do, 2, 3 and 5 not yet; v1: 1, 2, 5)
    res = minimize(problem, MOEED(pop_size=40, second_pop_size=80, eef=0.8, max_generations=130), seed=1)
    assert len(res.F) >= 5
    assert res.F is not None and np.all(np.isfinite(res.F))
    again = problem.simulate(res.X)
    assert np.all(again.status == "feasible")
    np.testing.assert_array_equal(again.objectives, res.F)


@pytest.mark.parametrize("options, match", [
    (dict(eef=1.5), "eef must be in"), (dict(eef=0.0), "eef must be in"), (dict(eef=1.0), "use MODE"),
    (dict(pop_size=3), "pop_size must be an integer >= 4"), (dict(max_generations=-5), "max_generations"),
    (dict(bound_handling="wrap"), "bound_handling must be one of"), (dict(CR=1.5), "CR must be"),
    (dict(F=(0.9, 0.3)), "F must be"), (dict(phase2_selection="x"), "phase2_selection must be one of"),
])
def test_bad_options(options, match):
    with pytest.raises(ValueError, match=match):
        MOEED(**options)


def test_algorithm_registry():
    assert isinstance(get_algorithm("MOEED", eef=0.4), MOEED)
    assert isinstance(get_algorithm("mode"), MODE)
    with pytest.raises(ValueError, match="valid names: mode, moeed"):
        get_algorithm("nsga2")
    with pytest.raises(TypeError, match="no eef"):
        MODE(eef=0.5)
    with pytest.raises(ValueError, match="evaluations must be a positive integer"):
        MOEEDConfig.for_budget(-1)


def test_phase2_parents_follow_the_grid():
    """n_iog = BP2 // n_oe per occupied cell (remainder one each to distinct cells); parents from
    the base's cell when it holds 3 or more, else r2, r3 from the whole archive."""
    config = MOEEDConfig(pop_size=10, second_pop_size=50, eef=0.5, max_generations=10, grid_divisions=10)
    engine = MOEEDEngine(config)
    state = engine.start(np.zeros(1), np.full(1, 1e6), np.random.default_rng(5))
    t = np.concatenate([np.linspace(0.0, 0.05, 6), [0.5], np.linspace(0.95, 1.0, 4)])  # cells of 6, 1, 4 members
    F = np.stack([t, 1 - t], axis=1)
    state.archive = Archive(np.arange(len(t), dtype=float)[:, None], F)  # X row i holds i
    state.X = np.full((10, 1), -1.0)
    state.generation = 5  # the next generation is a phase-2 one
    cells = grid_cells(F, 10)
    base, r2, r3 = engine._phase2_parents(state)
    idx = base[:, 0].astype(int)
    assert len(idx) == 50
    per_cell = np.array([np.sum(cells[idx] == c) for c in np.unique(cells)])
    assert sorted(per_cell) == [16, 17, 17]  # 50 // 3 = 16 each, 2 left over to two distinct cells
    for b, a, c in zip(idx, r2[:, 0].astype(int), r3[:, 0].astype(int)):
        assert len({b, a, c}) == 3
        if np.sum(cells == cells[b]) >= 3:
            assert cells[a] == cells[b] == cells[c]


def test_termination_given_to_minimize_sets_the_horizon():
    problem = pymoo_problem("zdt1")
    res = minimize(problem, MOEED(pop_size=20, second_pop_size=40, eef=0.5), ("n_gen", 21), seed=1)
    assert res.algorithm.config.max_generations == 20 and res.algorithm.state.last["phase"] == 2
    res = minimize(problem, MOEED(pop_size=20, second_pop_size=40, eef=0.5), ("n_evals", 1000), seed=1)
    assert res.algorithm.state.n_evaluations >= 1000 and res.algorithm.state.last["phase"] == 2


class _Infeasible(Problem):
    """Two objectives, one constraint violated everywhere: the archive stays empty."""

    def __init__(self):
        super().__init__(n_var=2, n_obj=2, n_ieq_constr=1, xl=0.0, xu=1.0)

    def _evaluate(self, X, out, *args, **kwargs):
        out["F"] = X.copy()
        out["G"] = np.ones((len(X), 1))


def test_a_run_without_a_feasible_design_says_so():
    from mechatron.algorithms import EmptyArchiveWarning

    with pytest.warns(EmptyArchiveWarning, match="no feasible design was found in 120 evaluations"):
        res = minimize(_Infeasible(), MOEED(pop_size=20, second_pop_size=40, max_generations=5), seed=1)
    assert res.X is None


def test_budget_is_spent_as_asked_when_the_archive_stays_empty():
    """Phase-2 generations with an empty archive breed BP trials, not BP2: the run goes on to its budget."""
    problem = _Infeasible()
    config = MOEEDConfig.for_budget(2000, pop_size=20, second_pop_size=40, eef=0.5)
    assert config.max_evaluations == 2000 and config.evaluations() >= 2000
    engine = MOEEDEngine(config)
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(3))
    while not engine.finished(state):
        X = engine.ask(state)
        engine.tell(state, X, evaluate(problem, X))
    assert 2000 <= state.n_evaluations < 2000 + 40
    assert state.generation > config.max_generations  # more, smaller generations than planned
    # a budget below the initial population and one generation is refused, naming the minimum
    with pytest.raises(ValueError, match=r"evaluations must be >= 200 \(the initial population of pop_size 100"):
        MOEEDConfig.for_budget(50)


# -- selection rules on hand-built populations (issue 11, point 4) ----------------------------

def test_rand1_binomial_crossover_takes_the_target_where_not_crossed():
    """CR = 0.5: trial_ij = x_r1 + F (x_r2 - x_r3) where rand_ij < CR or j = j_rand, else the
    target's own x_ij; the draws come from the state's generator in the order F, CR, r, rand, j_rand."""
    config = MOEEDConfig(pop_size=5, eef=1.0, max_generations=1, F=0.5, CR=0.5)
    engine = MOEEDEngine(config)
    d = 8
    state = engine.start(np.full(d, -1e3), np.full(d, 1e3), np.random.default_rng(0))
    state.X = np.arange(5 * d, dtype=float).reshape(5, d) ** 1.5  # distinct rows
    state.evaluation = Evaluation(np.zeros((5, 2)), np.zeros(5, int), np.zeros(5), np.zeros(5, int))
    probe = np.random.default_rng(0)
    F, CR = probe.uniform(0.5, 0.5), probe.uniform(0.5, 0.5)
    r = distinct_indices(probe, 5, 3, exclude=np.arange(5))
    take = probe.random((5, d)) < CR
    take[np.arange(5), probe.integers(0, d, 5)] = True
    P = state.X
    trial = engine.ask(state)
    mutant = P[r[:, 0]] + F * (P[r[:, 1]] - P[r[:, 2]])
    assert take.any() and not take.all()
    np.testing.assert_array_equal(trial[take], mutant[take])
    np.testing.assert_array_equal(trial[~take], P[~take])
    assert np.all(take.sum(axis=1) >= 1)


def test_bound_handling_exact_values():
    """Box [0, 1]: hand-worked results of each method for components below, above and far outside."""
    xl, xu = np.zeros(4), np.ones(4)
    trial = np.array([[-0.2, 1.3, 0.4, 2.5], [1.0, 0.0, -0.7, 1.05]])
    parent = np.array([[0.6, 0.2, 0.9, 0.4], [0.5, 0.5, 0.5, 0.8]])
    rng = np.random.default_rng(0)
    np.testing.assert_allclose(handle_bounds(trial, xl, xu, "reflect", rng),
                               [[0.2, 0.7, 0.4, 0.0], [1.0, 0.0, 0.7, 0.95]], atol=1e-15)  # 2.5 -> -0.5 -> 0
    np.testing.assert_array_equal(handle_bounds(trial, xl, xu, "clip", rng),
                                  [[0.0, 1.0, 0.4, 1.0], [1.0, 0.0, 0.0, 1.0]])
    np.testing.assert_allclose(handle_bounds(trial, xl, xu, "midpoint", rng, parent=parent),
                               [[0.3, 0.6, 0.4, 0.7], [1.0, 0.0, 0.25, 0.9]], atol=1e-15)
    probe = np.random.default_rng(7)
    redraw = probe.random(trial.shape)
    out = handle_bounds(trial, xl, xu, "reinitialize", np.random.default_rng(7))
    bad = (trial < 0) | (trial > 1)
    np.testing.assert_array_equal(out[bad], redraw[bad])
    np.testing.assert_array_equal(out[~bad], trial[~bad])


def _phase1_state(archive_initial=True):
    """A 7-member base population of known ranks: members 0-2 and 6 feasible, 3-4 infeasible, 5 failed."""
    config = MOEEDConfig(pop_size=7, second_pop_size=7, eef=0.5, max_generations=4, archive_initial=archive_initial)
    engine = MOEEDEngine(config)
    state = engine.start(np.zeros(1), np.full(1, 100.0), np.random.default_rng(0))
    X = np.arange(7, dtype=float)[:, None]
    ev = _ev([[1, 5], [3, 3], [5, 1], [0, 0], [0, 0], [0, 0], [4, 4]], [0, 0, 0, 2, 1, 0, 0],
             [0, 0, 0, 0.5, 0.3, 0, 0], [FEASIBLE] * 3 + [INFEASIBLE] * 2 + [FAILED, FEASIBLE])
    engine.ask(state)  # the initial population's ask sets what tell expects
    engine.tell(state, X, ev)
    return engine, state


def test_archive_initial_offers_the_feasible_initial_members():
    _, on = _phase1_state(archive_initial=True)
    np.testing.assert_array_equal(on.archive.X[:, 0], [0, 1, 2])
    _, off = _phase1_state(archive_initial=False)
    assert len(off.archive) == 0 and len(off.X) == 7  # Algorithm 1: the archive starts empty


def test_phase1_replacement_rule():
    """A trial replaces its target exactly when it constrained-dominates it; only replacing
    feasible trials are offered to the archive."""
    engine, state = _phase1_state(archive_initial=False)
    trials = 10.0 + np.arange(7, dtype=float)[:, None]
    ev = _ev([[0.5, 4], [3, 4], [9, 9], [6, 0.5], [0, 0], [0, 0], [3.5, 5]], [0, 0, 1, 0, 2, 5, 0],
             [0, 0, 0.1, 0, 0.1, 9, 0], [FEASIBLE, FEASIBLE, INFEASIBLE, FEASIBLE, INFEASIBLE, INFEASIBLE, FEASIBLE])
    # 0: dominates (1, 5) -> replaces; 1: (3, 4) dominated by (3, 3) -> stays; 2: infeasible vs
    # feasible -> stays; 3: feasible vs infeasible -> replaces; 4: 2 violations vs 1 -> stays;
    # 5: infeasible vs failed -> replaces; 6: (3.5, 5) and (4, 4) mutually non-dominated -> stays
    state.pending = {"kind": "phase1"}
    engine.tell(state, trials, ev)
    np.testing.assert_array_equal(state.X[:, 0], [10, 1, 2, 13, 4, 15, 6])
    np.testing.assert_array_equal(state.evaluation.tier, [FEASIBLE, FEASIBLE, FEASIBLE, FEASIBLE, INFEASIBLE,
                                                          INFEASIBLE, FEASIBLE])
    np.testing.assert_array_equal(state.evaluation.F[[0, 3, 5]], [[0.5, 4], [6, 0.5], [0, 0]])
    np.testing.assert_array_equal(state.evaluation.violation_count, [0, 0, 0, 0, 1, 5, 0])
    assert state.last["offered"] == 2  # trials 0 and 3 (trial 5 replaced but is infeasible)
    np.testing.assert_array_equal(np.sort(state.archive.X[:, 0]), [10, 13])


@pytest.mark.parametrize("rule, offered, archived", [
    ("non-dominated", [True, True, False, True, False], [20, 21]),  # the archive then drops 23
    ("dominates-base", [True, False, False, False, False], [20]),
])
def test_phase2_offer_rule(rule, offered, archived):
    """Trials against their base z^r1 (objectives (2, 2)): 0 dominates it, 1 is mutually
    non-dominated, 2 is dominated, 3 equals it (not dominated by it), 4 dominates it but is infeasible."""
    config = MOEEDConfig(pop_size=4, second_pop_size=5, eef=0.5, max_generations=4, phase2_selection=rule)
    engine = MOEEDEngine(config)
    state = engine.start(np.zeros(1), np.full(1, 100.0), np.random.default_rng(0))
    state.X, state.generation = np.zeros((4, 1)), 3
    state.archive = Archive(np.array([[0.0], [1.0]]), np.array([[2.0, 2.0], [10.0, 0.0]]))
    state.pending = {"kind": "phase2", "base": np.zeros(5, int), "base_F": np.tile([2.0, 2.0], (5, 1))}
    trials = 20.0 + np.arange(5, dtype=float)[:, None]
    ev = _ev([[1, 1], [0.5, 3], [3, 3], [2, 2], [0, 0]], [0, 0, 0, 0, 1], [0, 0, 0, 0, 0.5],
             [FEASIBLE] * 4 + [INFEASIBLE])
    engine.tell(state, trials, ev)
    assert state.last["offered"] == sum(offered)
    # the archive keeps (10, 0) and what was offered and not dominated; (2, 2) falls to (1, 1)
    np.testing.assert_array_equal(np.sort(state.archive.X[:, 0]), np.sort([1.0] + archived))
    assert state.generation == 4


def test_paper_preset_is_bit_identical_to_the_fixture():
    """``MOEED()``/``MODE()`` (the paper's algorithm) reproduce runs recorded before the improved preset existed
    (tests/data/make_moeed_paper_fixture.py)."""
    import importlib.util
    from pathlib import Path

    data = Path(__file__).parent / "data"
    spec = importlib.util.spec_from_file_location("make_moeed_paper_fixture", data / "make_moeed_paper_fixture.py")
    maker = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(maker)
    stored = np.load(data / "moeed_paper_fixture.npz")
    for label in maker.CASES:
        AX, AF, BX, n = maker.run(label)
        np.testing.assert_array_equal(AX, stored[f"{label}_archive_X"], err_msg=label)
        np.testing.assert_array_equal(AF, stored[f"{label}_archive_F"], err_msg=label)
        np.testing.assert_array_equal(BX, stored[f"{label}_base_X"], err_msg=label)
        assert n == int(stored[f"{label}_evaluations"]), label


# -- the improved preset --------------------------------------------------------------------------
def test_presets_fill_the_options_not_given_and_refuse_unknown_names():
    paper, improved = MOEED().config, MOEED(preset="improved").config
    assert (paper.preset, paper.eef, paper.CR, paper.phase1_selection) == ("paper", 0.54, (0.85, 0.85), "replace")
    assert (improved.eef, improved.CR, improved.phase1_selection) == (0.9, (0.3, 0.3), "crowding")
    assert MOEED(preset="improved", CR=0.85, eef=0.5).config.CR == (0.85, 0.85)  # explicit values win
    assert MOEED(preset="improved", eef=0.5).config.eef == 0.5
    assert get_algorithm("moeed", preset="improved").config == improved
    assert get_algorithm("mode", preset="improved").config.phase1_selection == "crowding"
    assert MOEEDConfig.for_budget(19_000, preset="improved").phase1_selection == "crowding"
    with pytest.raises(ValueError, match="preset must be one of 'paper', 'improved', 'improved-2', got 'best'"):
        MOEED(preset="best")
    with pytest.raises(ValueError, match="phase1_selection must be one of"):
        MOEED(phase1_selection="tournament")


def test_crowded_survivors_order_tiers_fronts_and_crowding():
    from mechatron.algorithms.dominance import crowded_survivors

    F = np.array([[0.0, 1.0], [0.5, 0.5], [0.45, 0.55], [1.0, 0.0],  # front 1 (0..3)
                  [1.0, 1.0],  # front 2 (4)
                  [np.inf, np.inf], [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]])  # failed, infeasible x3
    tier = np.array([FEASIBLE] * 5 + [FAILED] + [INFEASIBLE] * 3)
    ev = Evaluation(F, np.array([0, 0, 0, 0, 0, 0, 2, 1, 1]), np.array([0, 0, 0, 0, 0, np.inf, 0.1, 5.0, 3.0]),
                    tier)
    rng = np.random.default_rng(0)
    # the first front does not fit whole: the crowded member of the pair (0.5, 0.5), (0.45, 0.55) leaves
    assert set(crowded_survivors(ev, 3, rng)) in ({0, 2, 3}, {0, 1, 3})
    assert set(crowded_survivors(ev, 4, rng)) == {0, 1, 2, 3}
    order = crowded_survivors(ev, 9, rng)
    assert list(order[4:]) == [4, 8, 7, 6, 5]  # front 2, then fewer violations / smaller distance, failed last
    with pytest.raises(ValueError, match="k must be in"):
        crowded_survivors(ev, 10, rng)


def test_crowding_selection_keeps_both_of_a_non_dominated_pair():
    """Phase 1 under the improved preset: the base population takes trials that do not dominate their
    target as well as those that do, cut back to pop_size by fronts and crowding (GDE3)."""
    problem = pymoo_problem("zdt1")
    config = MOEEDConfig(pop_size=10, second_pop_size=20, max_generations=5, preset="improved")
    engine = MOEEDEngine(config)
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(4))
    X = engine.ask(state)
    engine.tell(state, X, evaluate(problem, X))
    before = state.evaluation.F.copy()
    trial = engine.ask(state)
    ev = evaluate(problem, trial)
    engine.tell(state, trial, ev)
    assert state.X.shape == (10, problem.n_var)
    # GDE3's pool by hand (ZDT1 is unconstrained): a target its trial dominates leaves, a trial its target
    # dominates is dropped, a mutually non-dominated pair both stay
    old = before
    wins = np.all(ev.F <= old, axis=1) & np.any(ev.F < old, axis=1)
    loses = np.all(old <= ev.F, axis=1) & np.any(old < ev.F, axis=1)
    pool = np.concatenate([old[~wins], ev.F[~loses]])
    assert len(pool) > 10  # some pair stayed together, so the cut was needed
    front_of = np.empty(len(pool), dtype=int)
    for k, front in enumerate(NonDominatedSorting().do(pool)):
        front_of[front] = k
    kept = np.array([np.flatnonzero(np.all(pool == f, axis=1))[0] for f in state.evaluation.F])
    dropped = np.setdiff1d(np.arange(len(pool)), kept)
    assert front_of[kept].max() <= front_of[dropped].min()  # whole fronts first
    assert any(any(np.array_equal(f, g) for g in ev.F[~wins & ~loses]) for f in state.evaluation.F)


# Measured at 5,000 evaluations on ZDT1, seeds 1..10 (this branch): IGD ratio improved / NSGA-II
# (pop 100) 0.42 .. 0.96 (seed 1: 0.96, the worst: the 2x bound leaves a factor 2 of room); NSGA-II
# 0.085 .. 0.19; the paper preset's IGD 0.29 .. 0.63 (seeds 1..5), over 2x NSGA-II's at every seed.
def test_improved_preset_within_twice_nsga2_on_zdt1_at_a_reduced_budget():
    from pymoo.algorithms.moo.nsga2 import NSGA2

    problem = pymoo_problem("zdt1")
    R = problem.pareto_front()
    run = lambda algorithm: minimize(problem, algorithm, termination=("n_eval", 5000), seed=1).F  # noqa: E731
    nsga2 = igd(run(NSGA2(pop_size=100)), R)
    improved = igd(run(MOEED(preset="improved")), R)
    paper = igd(run(MOEED()), R)
    assert improved <= 2 * nsga2, (improved, nsga2)
    assert paper > 2 * nsga2, (paper, nsga2)  # the bound is one the paper's algorithm does not meet


def test_zdt2_no_longer_collapses_under_the_improved_preset():
    """19,000 evaluations: the archive spans ZDT2's whole front (the paper's collapses to one point) and lies
    on it; the IGD bound is 0.05 x that of the front's two end points alone."""
    problem = pymoo_problem("zdt2")
    R = problem.pareto_front()
    F = minimize(problem, MOEED(preset="improved"), termination=("n_eval", 19_000), seed=1).F
    ends = R[[np.argmin(R[:, 0]), np.argmax(R[:, 0])]]
    span = (F.max(axis=0) - F.min(axis=0)) / (R.max(axis=0) - R.min(axis=0))
    assert np.all(span >= 0.95), span
    assert igd(R, F) < 0.01  # convergence (GD)
    assert igd(F, R) < 0.05 * igd(ends, R)


# -- budgets as pymoo users set them (issue 19, point 1) ---------------------------------------
NON_DEFAULT = {"pop_size": 37, "second_pop_size": 51, "archive_size": 333, "grid_divisions": 7, "cell_capacity": 9,
               "eef": 0.3, "max_generations": 77, "F": (0.4, 0.8), "CR": (0.5, 0.6), "bound_handling": "reflect",
               "phase2_selection": "dominates-base", "archive_initial": False, "phase1_selection": "crowding",
               "preset": "improved", "max_evaluations": 5000, "adaptation": "jde",
               "constraint_handling": "epsilon"}
"""A valid value other than the default for every :class:`MOEEDConfig` field."""


@pytest.mark.parametrize("cls", [MOEED, MODE])
def test_every_config_field_given_to_the_constructor_reaches_the_config(cls):
    from dataclasses import fields

    assert set(NON_DEFAULT) == {f.name for f in fields(MOEEDConfig)}, "a new field needs a value here"
    default = cls().config
    for name, value in NON_DEFAULT.items():
        if cls is MODE and name == "eef":
            with pytest.raises(TypeError, match="MODE has no eef option"):
                cls(eef=value)
            continue
        assert getattr(default, name) != value, name
        config = cls(**{name: value}).config
        assert getattr(config, name) == value, name
        if name == "max_evaluations":  # the budget plans the horizon, as for_budget does
            planned = MOEEDConfig.for_budget(value, eef=default.eef)
            assert config.max_generations == planned.max_generations and config.evaluations() >= value
            assert replace(config, max_generations=config.max_generations - 1).evaluations() < value


def test_max_evaluations_and_the_n_eval_termination_spend_the_budget_and_reach_phase_2():
    problem = pymoo_problem("zdt1")
    for algorithm, termination in ((MOEED(max_evaluations=3000), None), (MOEED(), ("n_eval", 3000))):
        res = minimize(problem, algorithm, termination, seed=1)
        state, config = res.algorithm.state, res.algorithm.config
        assert config.max_evaluations == 3000 and config.max_generations == MOEEDConfig.for_budget(3000).max_generations
        assert 3000 <= state.n_evaluations < 3000 + config.second_pop_size  # less than one generation more
        assert res.algorithm.evaluator.n_eval == state.n_evaluations
        assert state.last["phase"] == 2 and config.phase1_generations < state.generation
    mode = minimize(problem, MODE(pop_size=20, max_evaluations=1000), seed=1).algorithm
    assert 1000 <= mode.state.n_evaluations < 1020 and mode.config.eef == 1.0
    # a termination given to minimize wins over the constructor's budget (pymoo's rule) and sets the horizon
    res = minimize(problem, MOEED(pop_size=20, second_pop_size=20, max_evaluations=3000), ("n_gen", 11), seed=1)
    assert res.algorithm.config.max_generations == 10 and res.algorithm.config.max_evaluations is None
    assert res.algorithm.state.n_evaluations == 20 * 11


@pytest.mark.parametrize("options, match", [
    (dict(max_evaluations=150), r"max_evaluations=150 cannot be planned: evaluations must be >= 300 \(the initial "
                                r"population of pop_size 100 and one generation\)"),
    (dict(max_evaluations=2.5), "max_evaluations=2.5 cannot be planned: evaluations must be a positive integer"),
    (dict(max_evaluations=0), "max_evaluations=0 cannot be planned"),
    (dict(max_evaluations=3000, max_generations=20), "max_generations and max_evaluations: give one, not both"),
    (dict(max_evaluations=3000, termination=("n_gen", 5)), "max_evaluations and termination: give one"),
])
def test_budgets_that_cannot_be_planned_are_refused(options, match):
    with pytest.raises(ValueError, match=match):
        MOEED(eef=0.001, **options)  # eef 0.001: the one planned generation is a phase-2 one of 200 trials
    with pytest.raises(TypeError, match=r"MOEED: unknown option\(s\) 'max_evaluation'; valid options: pop_size"):
        MOEED(max_evaluation=3000)
    with pytest.raises(ValueError, match=r"termination \('n_eval', 150\) cannot be planned: evaluations must be >= 300"):
        minimize(pymoo_problem("zdt1"), MOEED(eef=0.001), ("n_eval", 150), seed=1)



# -- a first self-adaptive variant: jDE in phase 1 (issue 19, point 2) -----------------------------
@pytest.mark.parametrize("selection", ["replace", "crowding"])
def test_jde_parameters_are_redrawn_at_rate_tau_and_travel_with_surviving_trials(selection):
    from mechatron.algorithms.moeed import JDE_TAU

    problem = pymoo_problem("zdt1")
    config = MOEEDConfig(pop_size=200, second_pop_size=20, eef=0.9, max_generations=20, adaptation="jde",
                         phase1_selection=selection, F=(0.3, 0.9), CR=(0.2, 0.4))
    engine = MOEEDEngine(config)
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(2))
    X = engine.ask(state)
    engine.tell(state, X, evaluate(problem, X))
    redrawn = []
    for _ in range(5):
        before_X = state.X.copy()
        before_F = np.full(200, 0.6) if state.member_F is None else state.member_F.copy()
        X = engine.ask(state)
        F, CR = state.pending["F"], state.pending["CR"]
        assert np.all((0.3 <= F) & (F <= 0.9)) and np.all((0 <= CR) & (CR <= 1))
        redrawn.append(np.mean(F != before_F))
        engine.tell(state, X, evaluate(problem, X))
        assert state.member_F.shape == state.member_CR.shape == (200,)
        for row, x in enumerate(state.X):  # each member's F and CR are those of the trial or target it is
            trial = np.flatnonzero(np.all(X == x, axis=1))
            if len(trial):
                assert (state.member_F[row], state.member_CR[row]) == (F[trial[0]], CR[trial[0]])
            else:
                target = np.flatnonzero(np.all(before_X == x, axis=1))[0]
                assert state.member_F[row] == before_F[target]
    assert abs(np.mean(redrawn) - JDE_TAU) < 0.04


def test_jde_crosses_zdt4s_local_fronts_where_fixed_parameters_stall():
    """ZDT4, 19,000 evaluations (the issue's budget), seed 1: the improved preset with jDE against without (IGD, true front)."""
    problem = pymoo_problem("zdt4")
    result = {a: minimize(problem, MOEED(preset="improved", adaptation=a, max_evaluations=19_000), seed=1)
              for a in ("none", "jde")}
    scores = {a: igd(r.F, problem.pareto_front()) for a, r in result.items()}
    assert scores["jde"] < scores["none"] / 3, scores
    assert result["none"].algorithm.state.member_F is None  # the default draws F and CR per generation
