"""Hybrid DE + SQP and DE alone (seed 001 section 3): selection, counts, SQP, fallbacks, runs, CLI.

The problems are small analytic ones written here: J = (x1 - 1)^2 + (x2 - 2)^2 subject to
x1 + x2 <= 2 (optimum (0.5, 1.5), J* = 0.5), with exact gradients on request, and a
"failed region" (x1 < -1.5: the objective is NaN, so the design is tier 2).
"""

import csv
import inspect
import json
from dataclasses import replace

import numpy as np
import pytest
from pymoo.core.problem import Problem
from pymoo.optimize import minimize
from typer.testing import CliRunner

from mechatron.algorithms import DE, HybridConfig, HybridDESQP, HybridEngine, get_algorithm
from mechatron.algorithms.dominance import FAILED, FEASIBLE, INFEASIBLE, Evaluation, best_index
from mechatron.algorithms.hybrid import FAILURE_VALUE, evaluate_with_gradients
from mechatron.cli import app
from mechatron.experiments import RunConfig, load_checkpoint, read_run_info, resume_run, start_run

runner = CliRunner()


class Toy(Problem):
    """The module's analytic problem; ``tally`` counts rows and simulations as the problem sees them.

    ``gradients``: give dF/dG (and ``simulations = 1 + n_var`` per row, like complex step);
    ``failed_above``: designs with x1 above it fail too (a failure band an SQP runs into).
    """

    def __init__(self, gradients=True, failed_above=None, report_simulations=True):
        super().__init__(n_var=2, n_obj=1, n_ieq_constr=1, xl=-3.0, xu=3.0)
        self.gradients, self.failed_above, self.report = gradients, failed_above, report_simulations
        self.tally = {"rows": 0, "simulations": 0, "failed": 0}

    def _evaluate(self, X, out, *args, **kwargs):
        J = (X[:, 0] - 1) ** 2 + (X[:, 1] - 2) ** 2
        failed = X[:, 0] < -1.5
        if self.failed_above is not None:
            failed |= X[:, 0] > self.failed_above
        out["F"] = np.where(failed, np.nan, J)[:, None]
        out["G"] = (X[:, 0] + X[:, 1] - 2)[:, None]
        spent = np.ones(len(X), dtype=int)
        if self.gradients and "dF" in out:
            out["dF"] = np.stack([2 * (X[:, 0] - 1), 2 * (X[:, 1] - 2)], axis=1)[:, None, :]
            out["dG"] = np.ones((len(X), 1, 2))
            if self.report:
                spent = np.full(len(X), 1 + self.n_var)
                out["simulations"] = spent
        self.tally["rows"] += len(X)
        self.tally["simulations"] += int(spent.sum())
        self.tally["failed"] += int(spent[failed].sum())


class TwoObjectives(Problem):
    def __init__(self):
        super().__init__(n_var=2, n_obj=2, xl=0.0, xu=1.0)

    def _evaluate(self, X, out, *args, **kwargs):
        out["F"] = X


def _ev(F, count, distance, tier):
    return Evaluation(np.asarray(F, float).reshape(-1, 1), np.asarray(count), np.asarray(distance, float),
                      np.asarray(tier))


# -- selection (section 3.1) and the Mezura-Coello best ----------------------------------------
def test_de_selection_rules_on_hand_built_pairs():
    engine = HybridEngine(HybridConfig(pop_size=4, switch_generation=5))
    state = engine.start(np.zeros(1), np.ones(1), np.random.default_rng(0))
    # targets: feasible J=1, feasible J=1, infeasible (2 violations, 0.5), infeasible (1, 0.9)
    engine.ask(state)
    engine.tell(state, np.array([[0.1], [0.2], [0.3], [0.4]]),
                _ev([1.0, 1.0, 5.0, 5.0], [0, 0, 2, 1], [0, 0, 0.5, 0.9], [FEASIBLE, FEASIBLE, INFEASIBLE, INFEASIBLE]))
    engine.ask(state)
    # trials: feasible better J (wins), feasible worse J (loses), infeasible fewer violations (wins),
    # infeasible same count larger distance (loses)
    engine.tell(state, np.array([[0.5], [0.6], [0.7], [0.8]]),
                _ev([0.5, 2.0, 9.0, 0.0], [0, 0, 1, 1], [0, 0, 3.0, 1.0], [FEASIBLE, FEASIBLE, INFEASIBLE, INFEASIBLE]))
    np.testing.assert_array_equal(state.X[:, 0], [0.5, 0.2, 0.7, 0.4])
    assert state.last["replaced"] == 2 and state.generation == 1

    # feasible over infeasible over failed, whatever J says
    engine.ask(state)
    engine.tell(state, np.array([[0.9], [0.91], [0.92], [0.93]]),
                _ev([9.0, 0.0, np.inf, np.inf], [1, 1, 0, 0], [0.1, 0.1, np.inf, np.inf],
                    [INFEASIBLE, INFEASIBLE, FAILED, FAILED]))
    np.testing.assert_array_equal(state.X[:, 0], [0.5, 0.2, 0.7, 0.4])
    engine.ask(state)
    engine.tell(state, np.array([[0.95], [0.96], [0.97], [0.98]]),  # feasible trials beat infeasible targets
                _ev([100.0, 100.0, 100.0, 100.0], [0] * 4, [0] * 4, [FEASIBLE] * 4))
    np.testing.assert_array_equal(state.X[:, 0], [0.5, 0.2, 0.97, 0.98])


def test_two_failed_designs_are_decided_by_a_fair_coin():
    engine = HybridEngine(HybridConfig(pop_size=4000, switch_generation=5))
    state = engine.start(np.zeros(1), np.ones(1), np.random.default_rng(1))
    failed = _ev(np.full(4000, np.inf), np.zeros(4000, int), np.full(4000, np.inf), np.full(4000, FAILED))
    engine.ask(state)
    engine.tell(state, np.zeros((4000, 1)), failed)
    engine.ask(state)
    engine.tell(state, np.ones((4000, 1)), failed)
    assert 0.47 < state.X.mean() < 0.53


def test_mezura_coello_best():
    ev = _ev([3.0, 2.0, -9.0, -9.0, 1.0], [0, 0, 1, 2, 0], [0, 0, 0.1, 0.01, 0], [FEASIBLE, FEASIBLE, INFEASIBLE,
                                                                                  INFEASIBLE, FAILED])
    assert best_index(ev) == 1  # the feasible of least J
    assert best_index(ev.take([2, 3, 4])) == 0  # fewest violations
    assert best_index(ev.take([3, 4])) == 0  # infeasible before failed
    assert best_index(_ev([1.0, 1.0], [2, 2], [0.5, 0.2], [INFEASIBLE, INFEASIBLE])) == 1  # then distance
    assert best_index(ev.take([4, 4])) == 0  # ties: the first
    with pytest.raises(ValueError, match="empty"):
        best_index(ev.take([]))


# -- counts, determinism, DE alone -----------------------------------------------------------------
def test_de_phase_counts_and_the_sqp_counts_every_simulation():
    problem = Toy()
    res = minimize(problem, HybridDESQP(pop_size=10, switch_generation=5, sqp_max_iter=30), seed=4)
    state, history = res.algorithm.state, res.algorithm.history_rows
    assert [row["phase"] for row in history] == ["de"] * 6 + ["sqp"]
    assert [row["evaluations"] for row in history[:6]] == [10 * (g + 1) for g in range(6)]
    sqp = history[-1]
    # every evaluation of the SQP asked for gradients: 1 + n_var = 3 simulations per design
    assert sqp["evaluated"] == sqp["sqp_evaluations"] == 3 * (problem.tally["rows"] - 60) > 0
    assert res.algorithm.evaluator.n_eval == problem.tally["simulations"] == state.n_evaluations == sqp["evaluations"]
    assert sqp["FE"] + sqp["FNE"] == sqp["evaluations"]
    assert sum(row["FE_generation"] + row["FNE_generation"] for row in history) == sqp["evaluations"]
    assert sqp["FNE"] == problem.tally["failed"]
    assert sqp["sqp_iterations"] == state.sqp["iterations"] > 0 and state.sqp["gradients"] == "problem"
    assert sqp["generation"] == 6 and state.sqp["fd_evaluations"] == 0


def test_fnes_are_counted_per_generation():
    problem = Toy()
    res = minimize(problem, DE(pop_size=20, max_generations=4), seed=0)
    history = res.algorithm.history_rows
    assert history[0]["FNE_generation"] > 0  # U[-3, 3]: a quarter of the initial population fails
    assert all(row["FE_generation"] + row["FNE_generation"] == 20 for row in history)
    assert history[-1]["FNE"] == sum(row["FNE_generation"] for row in history) == problem.tally["failed"]
    assert history[-1]["FE"] == 100 - problem.tally["failed"]


def test_same_seed_same_run_other_seed_other_run():
    runs = [minimize(Toy(), HybridDESQP(pop_size=10, switch_generation=8, sqp_max_iter=10), seed=s)
            for s in (3, 3, 5)]
    np.testing.assert_array_equal(runs[0].X, runs[1].X)
    assert runs[0].algorithm.history_rows == runs[1].algorithm.history_rows
    np.testing.assert_array_equal(runs[0].algorithm.state.X, runs[1].algorithm.state.X)
    assert not np.array_equal(runs[0].algorithm.state.X, runs[2].algorithm.state.X)


def test_sqp_max_iter_zero_is_de_alone():
    hybrid = minimize(Toy(), HybridDESQP(pop_size=10, switch_generation=7, sqp_max_iter=0), seed=2)
    de = minimize(Toy(), DE(pop_size=10, max_generations=7), seed=2)
    named = minimize(Toy(), get_algorithm("de", pop_size=10, max_generations=7), seed=2)
    for other in (de, named):
        np.testing.assert_array_equal(hybrid.algorithm.state.X, other.algorithm.state.X)
        np.testing.assert_array_equal(hybrid.X, other.X)
    assert hybrid.algorithm.evaluator.n_eval == 80 and not hybrid.algorithm.state.sqp_done
    assert {row["phase"] for row in hybrid.algorithm.history_rows} == {"de"}
    # the hybrid's DE phase is DE alone: same population at the switch
    full = minimize(Toy(), HybridDESQP(pop_size=10, switch_generation=7, sqp_max_iter=5), seed=2)
    np.testing.assert_array_equal(full.algorithm.state.X, de.algorithm.state.X)

    # DE alone under a termination runs past switch_generation, up to the budget
    capped = minimize(Toy(), DE(pop_size=10, max_generations=7), termination=("n_eval", 500), seed=2)
    assert capped.algorithm.evaluator.n_eval == 500 and capped.algorithm.state.generation == 49
    np.testing.assert_array_equal(capped.algorithm.history_rows[7]["best_J"], de.algorithm.history_rows[7]["best_J"])


def test_sqp_improves_the_de_start_to_the_constrained_optimum():
    res = minimize(Toy(), HybridDESQP(pop_size=10, switch_generation=5, sqp_max_iter=50), seed=4)
    sqp = res.algorithm.state.sqp
    assert res.F[0] < sqp["start_J"] - 0.1
    np.testing.assert_allclose(res.X, [0.5, 1.5], atol=1e-7)
    np.testing.assert_allclose(res.F, [0.5], atol=1e-9)
    assert res.algorithm.history_rows[-1]["best_feasible"] and res.algorithm.history_rows[-1]["best_J"] == res.F[0]


def test_trust_constr_reaches_the_optimum_too():
    res = minimize(Toy(), HybridDESQP(pop_size=10, switch_generation=5, sqp_max_iter=200, sqp_method="trust-constr"),
                   seed=4)
    np.testing.assert_allclose(res.X, [0.5, 1.5], atol=1e-4)
    assert res.algorithm.state.sqp["iterations"] > 0


def test_finite_differences_without_gradients_are_counted():
    problem = Toy(gradients=False)
    res = minimize(problem, HybridDESQP(pop_size=10, switch_generation=5, sqp_max_iter=50), seed=4)
    sqp = res.algorithm.state.sqp
    assert sqp["gradients"] == "finite differences" and sqp["fd_evaluations"] > 0
    assert sqp["fd_evaluations"] % 2 == 0  # one batch of n_var = 2 per gradient
    assert res.algorithm.evaluator.n_eval == problem.tally["rows"] == problem.tally["simulations"]
    np.testing.assert_allclose(res.X, [0.5, 1.5], atol=1e-5)
    np.testing.assert_allclose(res.F, [0.5], atol=1e-5)


def test_gradients_without_a_simulation_count_cost_one_each():
    problem = Toy(report_simulations=False)
    d = evaluate_with_gradients(problem, np.array([[0.0, 0.0], [-2.0, 0.0]]))
    np.testing.assert_array_equal(d.simulations, [1, 1])
    assert d.provided and d.evaluation.tier.tolist() == [FEASIBLE, FAILED]
    np.testing.assert_allclose(d.dF[0, 0], [-2.0, -4.0])
    assert evaluate_with_gradients(Toy(gradients=False), np.zeros((1, 2))).provided is False
    assert evaluate_with_gradients(Toy(), np.full((1, 2), -2.0)).provided is None  # every row failed: undecided


def test_failures_inside_the_sqp_do_not_crash_and_never_worsen_the_start():
    """The unconstrained optimum direction crosses a failure band (x1 > 0.2 fails)."""
    for gradients in (True, False):
        problem = Toy(gradients=gradients, failed_above=0.2)
        res = minimize(problem, HybridDESQP(pop_size=12, switch_generation=3, sqp_max_iter=50), seed=7)
        state = res.algorithm.state
        assert state.sqp_done and np.isfinite(res.F[0])
        assert res.F[0] <= state.sqp["start_J"]
        assert res.X[0] <= 0.2 and res.X[0] + res.X[1] <= 2 + 1e-12
        assert res.algorithm.evaluator.n_eval == problem.tally["simulations"]


def test_an_all_failed_population_ends_without_error():
    problem = Toy(failed_above=-10.0)  # everything fails
    res = minimize(problem, HybridDESQP(pop_size=6, switch_generation=2, sqp_max_iter=10), seed=0)
    assert res.algorithm.state.sqp_done and res.algorithm.history_rows[-1]["best_tier"] == FAILED
    assert res.algorithm.history_rows[-1]["mean_J"] is None and res.CV[0] == np.inf


def test_failed_values_handed_to_the_sqp_are_finite():
    from mechatron.algorithms.hybrid import _FineSearch

    problem = Toy(failed_above=0.2)
    config = HybridConfig(pop_size=4)
    start = evaluate_with_gradients(problem, np.zeros((1, 2))).evaluation
    search = _FineSearch(problem, config, np.zeros(2), start, count=lambda d: None)
    record = search.point(np.array([1.0, 1.0]), need_gradient=True)
    assert record["failed"] and record["f"] == FAILURE_VALUE and np.all(record["G"] == FAILURE_VALUE)
    assert np.all(record["grad"]["f"] == 0)
    again = search.evaluations
    search.point(np.array([1.0, 1.0]), need_gradient=True)  # cached: no new evaluation
    assert search.evaluations == again == 3
    np.testing.assert_array_equal(search.best_x, np.zeros(2))  # a failed point never replaces the start


# -- options -------------------------------------------------------------------------------------
def test_unknown_and_bad_options_are_refused():
    with pytest.raises(TypeError, match=r"HybridDESQP: unknown option\(s\) 'popsize'; valid options: pop_size, "
                                        r"switch_generation"):
        HybridDESQP(popsize=30)
    with pytest.raises(TypeError, match="'sqp_max_iter'"):
        DE(sqp_max_iter=3)
    with pytest.raises(TypeError, match="'eef'"):
        get_algorithm("hybrid", eef=0.5)
    with pytest.raises(TypeError, match=r"MOEED: unknown option\(s\) 'popsize'; valid options: pop_size"):
        get_algorithm("moeed", popsize=30)
    saved = minimize(Toy(), HybridDESQP(pop_size=4, switch_generation=2, sqp_max_iter=3, save_history=True), seed=1)
    assert len(saved.history) == len(saved.algorithm.history_rows) == 4  # pymoo's copies and our rows apart
    for options, message in (({"pop_size": 3}, "pop_size must be an integer >= 4"),
                             ({"switch_generation": -1}, "switch_generation must be an integer >= 0"),
                             ({"sqp_max_iter": 1.5}, "sqp_max_iter must be an integer >= 0"),
                             ({"sqp_tol": 0.0}, r"sqp_tol must be a number in \(0, 1\)"),
                             ({"CR": (0.8, 1.2)}, r"CR must be .* within \[0.0, 1.0\]"),
                             ({"bound_handling": "bounce"}, "bound_handling must be one of"),
                             ({"sqp_method": "BFGS"}, "sqp_method must be one of")):
        with pytest.raises(ValueError, match=message):
            HybridDESQP(**options)
    with pytest.raises(ValueError, match=r"single-objective \(n_obj == 1\).*n_obj = 2"):
        minimize(TwoObjectives(), HybridDESQP(pop_size=4, switch_generation=1), seed=1)
    with pytest.raises(ValueError, match="unknown algorithm 'x'; valid names: mode, moeed, de, hybrid"):
        get_algorithm("x")


def test_for_budget():
    assert HybridConfig.for_budget(1000, pop_size=100).switch_generation == 9
    assert HybridConfig.for_budget(1001, pop_size=100).switch_generation == 10
    assert HybridConfig.for_budget(50, pop_size=100).switch_generation == 0
    with pytest.raises(ValueError, match="evaluations must be a positive integer"):
        HybridConfig.for_budget(0)



# -- budgets and options as pymoo users set them (issue 19, point 1) ----------------------------
HYBRID_NON_DEFAULT = {"pop_size": 37, "switch_generation": 12, "sqp_max_iter": 7, "sqp_tol": 1e-6, "F": (0.4, 0.8),
                      "CR": (0.5, 0.6), "bound_handling": "clip", "sqp_method": "trust-constr", "fd_step": 1e-5,
                      "sqp_margin": 1e-7, "sqp_scaling": "none"}
"""A valid value other than the default for every :class:`HybridConfig` field."""
DE_OPTIONS = {"pop_size": "pop_size", "switch_generation": "max_generations", "F": "F", "CR": "CR",
              "bound_handling": "bound_handling"}  # HybridConfig field -> DE's option


def test_every_hybrid_config_field_given_to_the_constructors_reaches_the_config():
    from dataclasses import fields

    assert set(HYBRID_NON_DEFAULT) == {f.name for f in fields(HybridConfig)}, "a new field needs a value here"
    for cls, own in ((HybridDESQP, HYBRID_NON_DEFAULT), (DE, DE_OPTIONS.values())):  # every option is walked
        accepted = set(inspect.signature(cls.__init__).parameters) - {"self", "termination", "kwargs"}
        assert accepted == {*own, "max_evaluations"}, cls
    for cls in (HybridDESQP, DE):
        assert cls(max_evaluations=500).config == HybridConfig.for_budget(
            500, sqp_max_iter=0 if cls is DE else 50), cls
    for name, value in HYBRID_NON_DEFAULT.items():
        assert getattr(HybridDESQP().config, name) != value, name
        assert getattr(HybridDESQP(**{name: value}).config, name) == value, name
        if name in DE_OPTIONS:
            assert getattr(DE(**{DE_OPTIONS[name]: value}).config, name) == value, name
        else:
            with pytest.raises(TypeError, match=f"DE: unknown option.*'{name}'.*valid options: pop_size"):
                DE(**{name: value})
    assert DE().config.sqp_max_iter == 0 and DE().config.switch_generation == 1600


def test_max_evaluations_plans_the_de_phase_and_unplannable_budgets_are_refused():
    for algorithm in (HybridDESQP(pop_size=10, max_evaluations=101, sqp_max_iter=3, sqp_tol=1e-6),
                      DE(pop_size=10, max_evaluations=101)):
        assert algorithm.config.switch_generation == HybridConfig.for_budget(101, pop_size=10).switch_generation == 10
        res = minimize(Toy(), algorithm, seed=2)
        rows = res.algorithm.history_rows
        de_evaluations = [r["evaluations"] for r in rows if r["phase"] == "de"][-1]
        assert 101 <= de_evaluations < 101 + 10  # the budget and less than one generation more
        assert res.algorithm.state.sqp_done == (algorithm.config.sqp_max_iter > 0)
    for cls, generations in ((HybridDESQP, "switch_generation"), (DE, "max_generations")):
        with pytest.raises(ValueError, match=f"{generations} and max_evaluations: give one, not both"):
            cls(**{generations: 5, "max_evaluations": 500})
        with pytest.raises(ValueError, match=r"max_evaluations=50 cannot be planned: it must be >= pop_size 100"):
            cls(max_evaluations=50)
        with pytest.raises(ValueError, match="max_evaluations=-3 cannot be planned: evaluations must be a positive"):
            cls(max_evaluations=-3)
        with pytest.raises(ValueError, match="max_evaluations and termination: give one"):
            cls(max_evaluations=500, termination=("n_gen", 3))
        with pytest.raises(TypeError, match=r"unknown option\(s\) 'max_evals'; valid options: pop_size"):
            cls(max_evals=500)

# -- runs and the command line ---------------------------------------------------------------------
G1 = RunConfig(problem="pymoo:g1", algorithm="hybrid", evaluations=400, seed=1,
               algorithm_options={"pop_size": 20, "sqp_max_iter": 20})


def _rows(path):
    with open(path, newline="") as handle:
        return list(csv.DictReader(handle))


def _history(path):
    return [{k: v for k, v in row.items() if k != "elapsed_seconds"} for row in _rows(path)]


class _Stop(KeyboardInterrupt):
    pass


@pytest.fixture(scope="module")
def g1_reference(tmp_path_factory):
    out = tmp_path_factory.mktemp("g1") / "run"
    return out, start_run(G1, out)


def test_hybrid_run_files(g1_reference):
    out, summary = g1_reference
    assert summary.status == "complete" and summary.generations == 19  # 20 x (1 + 19) = 400 in the DE phase
    best = json.loads((out / "best.json").read_text())
    assert best["status"] == "feasible" and best["found_by"] == "sqp" and len(best["x"]) == 13
    assert best["sqp"]["gradients"] == "finite differences" and best["sqp"]["iterations"] > 0
    assert best["F"][0] < best["sqp"]["start_J"]
    assert summary.best["F"] == best["F"] and summary.paths["best"] == out / "best.json"
    pareto = _rows(out / "pareto.csv")
    assert len(pareto) == 1 and float(pareto[0]["f1"]) == best["F"][0]
    assert [float(pareto[0][f"x{k + 1}"]) for k in range(13)] == best["x"]
    history = _rows(out / "history.csv")
    assert [r["phase"] for r in history] == ["de"] * 20 + ["sqp"]
    assert int(history[-1]["evaluations"]) == summary.evaluations == 400 + best["sqp"]["evaluations"]
    info = read_run_info(out)
    assert info["engine_config"]["switch_generation"] == 19 and info["engine_config"]["de_evaluations"] == 400
    assert info["summary"]["best"]["status"] == "feasible"


def test_hybrid_resume_is_identical(g1_reference, tmp_path):
    out, _ = g1_reference
    for stop_at in (7, 19, 20):  # inside the DE phase, right before the SQP, after it
        run = tmp_path / f"stop{stop_at}"

        def progress(row, stop_at=stop_at):
            if row["generation"] >= stop_at:
                raise _Stop

        with pytest.raises(_Stop):
            start_run(G1, run, progress=progress)
        assert load_checkpoint(run / "checkpoint.npz")["state"].generation == min(stop_at, 19)
        resume_run(run)
        for name in ("pareto.csv", "best.json"):
            assert (run / name).read_bytes() == (out / name).read_bytes(), (stop_at, name)
        assert _history(run / "history.csv") == _history(out / "history.csv")


def test_de_run_and_single_objective_checks(tmp_path):
    config = RunConfig(problem="pymoo:g1", algorithm="de", evaluations=200, seed=2, algorithm_options={"pop_size": 20})
    summary = start_run(config, tmp_path / "de")
    assert summary.evaluations == 200 and summary.best["found_by"] == "de"
    assert {r["phase"] for r in _rows(tmp_path / "de" / "history.csv")} == {"de"}
    for changes, message in (({"algorithm": "de", "algorithm_options": {"sqp_max_iter": 5}},
                              r"unknown option\(s\) 'sqp_max_iter'; valid options: pop_size, F, CR"),
                             ({"algorithm_options": {"switch_generation": 5}}, "switch_generation is derived"),
                             ({"algorithm_options": {"sqp_max_iter": -1}}, "sqp_max_iter must be an integer >= 0"),
                             ({"algorithm_options": {"eef": 0.5}}, r"unknown option\(s\) 'eef'")):
        with pytest.raises(ValueError, match=message):
            replace(G1, **changes)
    with pytest.raises(ValueError, match="algorithm: hybrid is single-objective"):
        start_run(replace(G1, problem="pymoo:zdt1"), tmp_path / "never")
    assert not (tmp_path / "never").exists()


def test_cli_optimize_hybrid(tmp_path):
    out = tmp_path / "cli"
    args = ["optimize", "--problem", "pymoo:g1", "--algorithm", "hybrid", "--switch-generation", "19",
            "--population", "20", "--sqp-max-iter", "20", "--seed", "1", "--out", str(out)]
    result = runner.invoke(app, args)
    assert result.exit_code == 0, result.output
    assert "best J" in result.output and "SQP iterations" in result.output
    assert read_run_info(out)["config"]["evaluations"] == 400  # 20 x (19 + 1)
    for name in ("pareto.csv", "best.json"):
        assert (out / name).is_file()
    resumed = runner.invoke(app, ["resume", str(out)])
    assert resumed.exit_code == 0 and "already complete" in resumed.output
    for extra, message in ((["--evaluations", "400"], "not both"),
                           (["--sqp-max-iter", "-1"], "sqp_max_iter must be an integer >= 0"),
                           (["--eef", "0.5"], "unknown option(s) 'eef'")):
        bad = runner.invoke(app, args[:-1] + [str(tmp_path / "bad")] + extra)
        assert bad.exit_code == 2 and message in bad.output, bad.output
    for extra, message in ((["--algorithm", "de", "--switch-generation", "5"], "applies to --algorithm hybrid"),
                           (["--algorithm", "hybrid", "--switch-generation", "-2"], "must be an integer >= 1"),
                           (["--algorithm", "hybrid", "--switch-generation", "0"], "must be an integer >= 1"),
                           (["--algorithm", "de"], "--evaluations is required")):
        bad = runner.invoke(app, ["optimize", "--problem", "pymoo:g1", "--seed", "1", "--out", str(tmp_path / "bad"),
                                  *extra])
        assert bad.exit_code == 2 and message in bad.output, bad.output
    assert not (tmp_path / "bad").exists()


def test_hybrid_on_a_single_objective_codesign_problem():
    """The ranking keys of a CoDesignProblem (its tiers, counts, distances) drive both phases."""
    from mechatron.examples.one_link_arm import OneLinkArm

    class WeightedArm(OneLinkArm):
        def __init__(self, **options):
            super().__init__(**options)
            self.objective_names, self.n_obj = ["ISE + effort"], 1

        def objectives_from_costs(self, costs):
            return costs.sum(axis=1, keepdims=True)

    problem = WeightedArm(dt=0.01, final_time=1.0)
    res = minimize(problem, HybridDESQP(pop_size=8, switch_generation=3, sqp_max_iter=5), seed=1)
    state = res.algorithm.state
    assert res.algorithm._ranked and state.sqp["gradients"] == "finite differences"
    assert res.F[0] <= state.sqp["start_J"]
    check = problem.simulate(res.X[None])
    assert check.objectives[0, 0] == res.F[0] and check.tier[0] == res.algorithm.history_rows[-1]["best_tier"]
    assert res.algorithm.evaluator.n_eval == state.n_evaluations == 32 + state.sqp["evaluations"]


def test_designs_ranked_without_a_simulation_are_counted():
    """Seed 001's FE are simulated designs; ours also count non-physical ones ranked unsimulated."""
    from mechatron.algorithms.dominance import evaluate
    from mechatron.problems import get_problem

    problem = get_problem("five-bar")
    engine = HybridEngine(HybridConfig(pop_size=30, switch_generation=2, sqp_max_iter=0))
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(3))
    total = 0
    for _ in range(3):
        X = engine.ask(state)
        engine.tell(state, X, evaluate(problem, X))
        result = problem.simulate(X)  # independently: not failed, yet not simulated to the end
        unsimulated = int(np.sum((result.status != "failed") & (result.failure != "")))
        row = engine.history_row(state)
        assert row["unsimulated_generation"] == unsimulated
        total += unsimulated
        assert row["unsimulated"] == total <= row["FE"]
    assert total > 0  # random designs in the box often break the dependent h..k bounds
