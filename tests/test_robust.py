"""Robust co-design (issue 9): scenario sets, the robust problem, runs and the command line.

Short horizons (final_time 1 s) keep the 3-DOF simulations cheap; the kernel is the one the
other tests compile.
"""

import json
import math

import numpy as np
import pytest
from typer.testing import CliRunner

from mechatron.cli import app
from mechatron.experiments import RunConfig, load_checkpoint, read_run_info, resume_run, start_run
from mechatron.experiments import paper1
from mechatron.io import save_design
from mechatron.problems import CoDesignProblem, SimulationResult, get_problem
from mechatron.problems.base import FAILED_CONSTRAINT, FAILED_OBJECTIVE
from mechatron.robust import (RobustProblem, Scenarios, parse_scenarios, robust, scenario_statistic,
                              table5_offsets)

FIELDS = ("status", "failure", "objectives", "violation_count", "constraint_distance", "max_abs_torque", "G",
          "samples")


@pytest.fixture(scope="module")
def short():
    return get_problem("serial-parallel-3dof", final_time=1.0)


@pytest.fixture(scope="module")
def designs(short, moderate_design):
    """Random designs in the box (mostly non-physical or infeasible), the moderate design and two
    copies with higher and lower gains: every outcome tier."""
    rng = np.random.default_rng(7)
    X = short.xl + rng.random((5, short.n_var)) * (short.xu - short.xl)
    hot, cold = moderate_design.copy(), moderate_design.copy()
    hot[55:64] *= 40
    cold[55:64] *= 0.1
    return np.vstack([X, moderate_design, hot, cold])


# -- the nominal scenario changes nothing ---------------------------------------------------------
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_one_nominal_scenario_is_the_problem_bit_for_bit(integrator, designs):
    problem = get_problem("serial-parallel-3dof", final_time=1.0, integrator=integrator)
    for statistic in ("mean", "worst", ("cvar", 0.3)):
        rp = robust(problem, Scenarios.nominal(problem), statistic)
        a, b = problem.simulate(designs), rp.simulate(designs)
        assert len(set(a.status)) >= 2  # the designs reach more than one outcome tier
        for name in FIELDS:
            assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), (integrator, statistic, name)
        F, G = problem.evaluate(designs, return_values_of=["F", "G"])
        Fr, Gr = rp.evaluate(designs, return_values_of=["F", "G"])
        assert F.tobytes() == Fr.tobytes() and G.tobytes() == Gr.tobytes()


def test_nominal_scenario_of_physical_designs_is_bit_identical(short, tm_design):
    rp = robust(short, Scenarios.nominal(short))
    a, b = short.simulate_physical(**tm_design), rp.simulate_physical(**tm_design)
    for name in FIELDS:
        assert getattr(a, name).tobytes() == getattr(b, name).tobytes(), name


# -- each row of the batch is its own scenario ---------------------------------------------------
def test_initial_state_rows_match_a_problem_started_there(short, designs):
    S = Scenarios.initial_state(short, 3, 0.1, seed=5)
    result = robust(short, S).simulate(designs)
    assert result.per_scenario.objectives.shape == (len(designs), 3, 2)
    for k in range(3):
        alone = get_problem("serial-parallel-3dof", final_time=1.0, initial_state=tuple(S.states[k])).simulate(designs)
        for name in FIELDS:
            assert np.array_equal(getattr(result.per_scenario, name)[:, k], getattr(alone, name)), (k, name)


def test_parameter_rows_match_perturbed_theta(short, designs):
    S = Scenarios.parameters(short, 3, 0.2, seed=2, payload=0.3)
    result = robust(short, S).simulate(designs[5:])  # the physical designs
    theta = short.design_map(designs[5:])
    slices = short.physical_parameter_slices()
    for k in range(3):
        t = theta.copy()
        t[:, slices["mass"]] *= S.theta_scale[k, slices["mass"]]
        t[:, slices["inertia"]] *= S.theta_scale[k, slices["inertia"]]
        t[:, slices["payload"]] += S.theta_offset[k, slices["payload"]]
        alone = short.simulate_theta(t)
        np.testing.assert_array_equal(result.per_scenario.objectives[:, k], alone.objectives)
        np.testing.assert_array_equal(result.per_scenario.status[:, k], alone.status)
    untouched = np.ones(short.closed_loop.n_parameters, bool)
    untouched[slices["mass"]] = untouched[slices["inertia"]] = False
    assert np.all(S.theta_scale[:, untouched] == 1) and np.all(S.theta_offset[:, untouched][:, :] == 0)
    assert np.all(S.theta_offset[:, slices["payload"]] > 0) and np.all(S.theta_offset[:, slices["payload"]] <= 0.3)


# -- aggregation rules ---------------------------------------------------------------------------
def _per(status, objectives, G, count, distance):
    N, K = np.shape(status)
    return SimulationResult(status=np.array(status), failure=np.where(np.array(status) == "failed", "diverged", ""),
                            objectives=np.array(objectives, float), violation_count=np.array(count),
                            constraint_distance=np.array(distance, float),
                            max_abs_torque=np.ones((N, K, 3)), G=np.array(G, float),
                            samples=np.full((N, K), 201))


def test_aggregation_over_survivors_and_failure_share(short):
    S = Scenarios.initial_state(short, 4, 0.1, seed=1)
    status = [["feasible", "feasible", "infeasible", "feasible"],   # survives all
              ["feasible", "failed", "feasible", "feasible"],       # fails in 1 of 4
              ["failed"] * 4]                                        # fails in all
    J = np.array([[[1, 10], [2, 20], [3, 30], [6, 60]],
                  [[1, 10], [FAILED_OBJECTIVE] * 2, [3, 30], [5, 50]],
                  [[FAILED_OBJECTIVE] * 2] * 4])
    n_g = len(short.constraint_names)
    G = np.full((3, 4, n_g), -1.0)
    G[0, 2, 0] = 0.5  # an input limit broken in one scenario
    G[1, 1, -1] = G[2, :, -1] = FAILED_CONSTRAINT
    count = [[0, 0, 1, 0], [0, 0, 0, 0], [2, 2, 2, 2]]
    distance = [[0, 0, 0.7, 0], [0, 0, 0, 0], [3, 3, 3, 3]]
    for share, statistic in ((0.0, "mean"), (0.25, "worst"), (0.0, ("cvar", 0.5))):
        rp = robust(short, S, statistic, max_failure_share=share)
        out = rp._aggregate(_per(status, J, G, count, distance), 3, 4, False)
        survivors = [J[0], J[1][[0, 2, 3]]]
        for n, values in enumerate(survivors):
            if statistic == "mean":
                expected = values.mean(axis=0)
            elif statistic == "worst":
                expected = values.max(axis=0)
            else:
                top = -np.sort(-values, axis=0)[: math.ceil(0.5 * len(values))]
                expected = top.mean(axis=0)
            np.testing.assert_allclose(out.objectives[n], expected)
        assert np.all(out.objectives[2] == FAILED_OBJECTIVE)
        np.testing.assert_array_equal(out.failure_share, [0, 0.25, 1])
        assert out.G[0, 0] == 0.5  # the worst scenario's constraint value
        np.testing.assert_array_equal(out.G[:, -1], (np.array([0, 0.25, 1]) - share) * FAILED_CONSTRAINT)
        assert out.status[0] == "infeasible" and out.status[2] == "failed"
        if share == 0.0:  # one failed scenario beyond the allowance: one more violation, infeasible
            assert out.status[1] == "infeasible" and out.violation_count[1] == 1
            assert out.constraint_distance[1] == pytest.approx(0.25)
        else:  # within the allowance
            assert out.status[1] == "feasible" and out.violation_count[1] == 0 and out.G[1, -1] == 0
        assert out.failure[2] == "diverged" and out.failure[1] == ""
        # a design failing in fewer scenarios is ranked better by pymoo's summed violation
        cv = np.maximum(out.G, 0).sum(axis=1)
        assert cv[0] < cv[1] <= cv[2] or share > 0


def test_scenario_statistic_ignores_failed_entries():
    values = np.array([[[1.0], [5.0], [3.0], [FAILED_OBJECTIVE]]])
    keep = np.array([[True, True, True, False]])
    assert scenario_statistic(values, keep, "mean")[0, 0] == 3.0
    assert scenario_statistic(values, keep, "worst")[0, 0] == 5.0
    assert scenario_statistic(values, keep, ("cvar", 0.5))[0, 0] == 4.0  # mean of the 2 largest of 3
    assert scenario_statistic(values, keep, ("cvar", 1.0))[0, 0] == 3.0


# -- scenario sets ---------------------------------------------------------------------------------
def test_table5_is_paper1s_set(short):
    S = Scenarios.initial_state(short, 20, 0.1, scheme="table5")
    perturbed = paper1.initial_state_perturbations()
    assert [f for f, _ in perturbed] == table5_offsets(20, 0.1)
    x0 = np.asarray(paper1.INITIAL_STATE)
    np.testing.assert_array_equal(S.states, np.array([x0 * (1 + f) for f in table5_offsets(20, 0.1)]))
    np.testing.assert_array_equal(S.states, np.array([x for _, x in perturbed]))


def test_box_draws_are_seeded_and_in_the_box(short):
    a, b = Scenarios.initial_state(short, 50, 0.1, seed=3), Scenarios.initial_state(short, 50, 0.1, seed=3)
    c = Scenarios.initial_state(short, 50, 0.1, seed=4)
    assert a == b and a != c
    x0 = np.asarray(short.settings.initial_state)
    ratio = a.states[:, :3] / x0[:3]
    assert np.all(np.abs(ratio - 1) <= 0.1) and np.ptp(ratio) > 0.1  # spread out, inside the box
    assert np.all(a.states[:, 3:] == 0)  # zero entries (rates, integrals) stay zero
    assert a.recipe["seed"] == 3 and a.to_dict()["recipe"]["seed"] == 3


def test_product_union_and_round_trip(short):
    A = Scenarios.initial_state(short, 3, 0.1, seed=1)
    B = Scenarios.parameters(short, 2, 0.1, seed=2, payload=0.2)
    P, U = A * B, A + B
    assert len(P) == 6 and len(U) == 5
    np.testing.assert_array_equal(P.states[1], A.states[0])  # (A0, B1): A's state, B's plant
    np.testing.assert_array_equal(P.theta_scale[1], B.theta_scale[1])
    np.testing.assert_array_equal(U.states[:3], A.states)
    again = Scenarios.from_dict(json.loads(json.dumps(P.to_dict())))
    assert again == P
    assert again.states.tobytes() == P.states.tobytes() and again.theta_scale.tobytes() == P.theta_scale.tobytes()
    spec = parse_scenarios(short, "initial-state:3:0.1*parameters:2:0.1:0.2", seed=1)
    assert spec == P


# -- bad input --------------------------------------------------------------------------------------
def test_bad_input_names_the_valid_values(short):
    with pytest.raises(ValueError, match="n must be an integer >= 1"):
        Scenarios.initial_state(short, 0, 0.1)
    with pytest.raises(ValueError, match="at least one scenario"):
        Scenarios(short.describe()["problem"], 9, 44, (0.0,) * 9, np.zeros((0, 9)), np.zeros((0, 44)),
                  np.zeros((0, 44)), (), {})
    with pytest.raises(ValueError, match=r"spread must be a finite number >= 0"):
        Scenarios.initial_state(short, 3, -0.1)
    with pytest.raises(ValueError, match=r"spread must be a finite number in \[0, 1\)"):
        Scenarios.parameters(short, 3, 1.5)
    with pytest.raises(ValueError, match=r"scheme must be one of \('box', 'table5'\)"):
        Scenarios.initial_state(short, 4, 0.1, scheme="grid")
    with pytest.raises(ValueError, match="valid: 'mean', 'worst', \\('cvar', alpha\\)"):
        robust(short, Scenarios.nominal(short), "median")
    with pytest.raises(ValueError, match="0 < alpha <= 1"):
        robust(short, Scenarios.nominal(short), ("cvar", 0))
    with pytest.raises(ValueError, match="max_failure_share must be a number in"):
        robust(short, Scenarios.nominal(short), max_failure_share=1.0)
    five = get_problem("five-bar")
    with pytest.raises(ValueError, match="built for problem 'five-bar'.*not for 'serial-parallel-3dof'"):
        robust(short, Scenarios.initial_state(five, 2, 0.1))
    with pytest.raises(ValueError, match="cannot combine scenarios of 'serial-parallel-3dof'"):
        Scenarios.nominal(short) + Scenarios.nominal(five)
    with pytest.raises(ValueError, match="valid terms: nominal, initial-state"):
        parse_scenarios(short, "start:3:0.1")


def test_a_users_problem_runs_robust_with_our_algorithms_and_no_edit():
    from pymoo.optimize import minimize

    from mechatron.algorithms import get_algorithm
    from mechatron.examples.one_link_arm import OneLinkArm

    arm = OneLinkArm(final_time=1.0)
    with pytest.raises(ValueError, match="no physical_parameter_slices\\(\\) hook"):
        Scenarios.parameters(arm, 3, 0.1)
    S = Scenarios.initial_state(arm, 4, 0.2, seed=1, scale=(1.0, 1.0, 0.0))  # x0 = 0: absolute spread (rad, rad/s)
    assert np.all(S.states[:, 2] == 0) and np.all(np.abs(S.states[:, :2]) <= 0.2) and np.ptp(S.states) > 0
    rp = robust(arm, S, "worst")
    for name in ("moeed", "mode"):
        res = minimize(rp, get_algorithm(name, pop_size=8, second_pop_size=8), ("n_gen", 3), seed=1, verbose=False)
        assert res.algorithm.evaluator.n_eval > 0
    x = np.array([[0.3, 0.03, 60.0, 10.0, 0.5]])
    per = rp.simulate(x).per_scenario
    for k in range(4):
        alone = OneLinkArm(final_time=1.0)
        alone.settings = type(alone.settings)(**{**alone.settings.__dict__, "initial_state": tuple(S.states[k])})
        np.testing.assert_array_equal(per.objectives[0, k], alone.simulate(x).objectives[0])


def test_five_bar_hook_points_at_its_masses_and_inertias():
    from mechatron.plants import five_bar as plant

    five = get_problem("five-bar", form="multi-objective")
    S = Scenarios.parameters(five, 4, 0.1, seed=1, payload=0.1)
    changed = np.flatnonzero(np.any(S.theta_scale != 1, axis=0) | np.any(S.theta_offset != 0, axis=0))
    assert set(changed) == set(range(plant.MASS.start, plant.MASS.stop)) | set(range(plant.INERTIA.start,
                                                                                      plant.INERTIA.stop))
    rp = robust(five, S)
    assert isinstance(rp, CoDesignProblem) and rp.n_var == 51 and rp.n_obj == 2
    assert rp.reference_designs().keys() == five.reference_designs().keys()  # the nominal's attributes


# -- optimisers run it -----------------------------------------------------------------------------
def test_pymoo_nsga2_runs_a_robust_problem(short):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    rp = robust(short, Scenarios.initial_state(short, 3, 0.1, seed=1), "worst")
    res = minimize(rp, NSGA2(pop_size=8), ("n_gen", 2), seed=1, verbose=False)
    assert res.pop.get("F").shape == (8, 2) and np.all(np.isfinite(res.pop.get("G")))


ROBUST_RUN = dict(problem="serial-parallel-3dof", problem_options={"final_time": 1.0}, evaluations=300, seed=2,
                  algorithm_options={"pop_size": 10, "second_pop_size": 10}, checkpoint_seconds=None)


def test_robust_run_records_its_scenarios_and_resumes_identically(short, tmp_path):
    S = Scenarios.initial_state(short, 3, 0.1, seed=9)
    config = RunConfig(**ROBUST_RUN, robust={"scenarios": S.to_dict(), "statistic": ["cvar", 0.5]})
    full = start_run(config, tmp_path / "full")
    info = read_run_info(tmp_path / "full")
    assert info["simulations_per_evaluation"] == 3
    assert Scenarios.from_dict(info["config"]["robust"]["scenarios"]) == S
    assert info["problem"]["robust"]["statistic"] == ["cvar", 0.5]

    class Stop(KeyboardInterrupt):
        pass

    def stop(row):
        if row["generation"] >= 3:
            raise Stop

    with pytest.raises(Stop):
        start_run(config, tmp_path / "cut", progress=stop)
    assert load_checkpoint(tmp_path / "cut" / "checkpoint.npz")["config"]["robust"] == config.robust
    resume_run(tmp_path / "cut")
    assert (tmp_path / "cut" / "pareto.csv").read_bytes() == (tmp_path / "full" / "pareto.csv").read_bytes()
    assert full.evaluations >= 300
    nominal = RunConfig(**ROBUST_RUN)
    assert "robust" not in nominal.to_dict()  # nominal run files unchanged


def test_run_config_refuses_bad_robust_settings(short):
    S = Scenarios.nominal(short).to_dict()
    with pytest.raises(ValueError, match="robust: unknown key"):
        RunConfig(**ROBUST_RUN, robust={"scenarios": S, "stat": "mean"})
    with pytest.raises(ValueError, match="robust: unknown statistic"):
        RunConfig(**ROBUST_RUN, robust={"scenarios": S, "statistic": "best"})
    five = Scenarios.nominal(get_problem("five-bar")).to_dict()
    with pytest.raises(ValueError, match="robust: these scenarios were built for problem 'five-bar'"):
        RunConfig(**ROBUST_RUN, robust={"scenarios": five}).build_problem()


# -- command line -------------------------------------------------------------------------------------
def test_cli_optimize_and_evaluate_robust(tmp_path, moderate_design):
    runner = CliRunner()
    out = tmp_path / "run"
    result = runner.invoke(app, ["optimize", "--evaluations", "200", "--pop-size", "10", "--second-pop-size", "10",
                                 "--seed", "1", "--out", str(out), "--robust", "initial-state:2:0.1",
                                 "--robust-statistic", "worst"])
    assert result.exit_code == 0, result.output
    assert "x 2 scenarios" in result.output
    config = read_run_info(out)["config"]
    assert config["robust"]["statistic"] == "worst" and len(config["robust"]["scenarios"]["labels"]) == 2
    design = tmp_path / "d.json"
    save_design(design, x=moderate_design, problem="serial-parallel-3dof")
    plot, summary = tmp_path / "box.png", tmp_path / "s.json"
    result = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(design), "--robust",
                                 "initial-state:4:0.1:table5", "--plot", str(plot), "--json", str(summary)])
    assert result.exit_code == 0, result.output
    assert "x0 (1 - 0.2)" in result.output and plot.stat().st_size > 0
    data = json.loads(summary.read_text())
    assert len(data["scenarios"]) == 4 and 0 <= data["failure_share"] <= 1

    bad = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(design), "--robust",
                              "initial-state:4:0.1", "--statistic", "median"])
    assert bad.exit_code == 2 and "valid: mean, worst, cvar:ALPHA" in bad.output
    bad = runner.invoke(app, ["optimize", "--evaluations", "200", "--seed", "1", "--out", str(tmp_path / "x"),
                              "--robust-statistic", "worst"])
    assert bad.exit_code == 2 and "apply with --robust SPEC" in bad.output
    bad = runner.invoke(app, ["optimize", "--evaluations", "200", "--seed", "1", "--out", str(tmp_path / "y"),
                              "--robust", "initial-state:2:0.1", "--robust-sed", "3"])
    assert bad.exit_code == 2 and "--robust-seed" in bad.output


# -- the study ----------------------------------------------------------------------------------------
def test_study_pipeline_at_a_tiny_budget(tmp_path, moderate_design):
    from mechatron.experiments import robust_study

    configs = robust_study.study_configs(simulations=800, train=2)
    assert configs["robust"].evaluations * 2 == configs["nominal"].evaluations == 800
    with pytest.raises(ValueError, match="simulations must be at least 400"):
        robust_study.study_configs(simulations=300, train=2)
    results = robust_study.run_study(tmp_path, simulations=800, train=2, heldout=3)
    for name in ("nominal", "robust"):
        run = results["runs"][name]
        assert 800 <= run["simulations"] <= 800 + 2 * 200 * (2 if name == "robust" else 1)  # one generation more
        h = results["heldout"][name]
        assert h["pairs"] == 3 * h["designs"]
    # the held-out metrics on a known design: derived from direct simulations
    S = Scenarios.initial_state(get_problem("serial-parallel-3dof"), 3, 0.1, seed=11)
    m = robust_study.heldout_metrics(moderate_design[None], S)
    direct = [get_problem("serial-parallel-3dof", initial_state=tuple(x0)).simulate(moderate_design) for x0 in S.states]
    nominal = get_problem("serial-parallel-3dof").simulate(moderate_design)
    failed = [r.status[0] == "failed" for r in direct]
    assert m["failed_share"] == pytest.approx(np.mean(failed))
    ratios = [r.objectives[0, 0] / nominal.objectives[0, 0] for r, f in zip(direct, failed) if not f]
    assert m["median_J1_ratio"] == pytest.approx(np.median(ratios)) if ratios else m["median_J1_ratio"] is None
    path = robust_study.write_summary(results, tmp_path, "test", {})
    assert "held-out" in path.read_text()


def test_an_exported_robust_design_is_evaluated_over_its_scenarios(tmp_path, moderate_design):
    """A robust run's design file (export, the explorer) records the scenarios, and `evaluate
    --design` judges the design over them, saying so (issue 23)."""
    from mechatron.experiments.runner import run_design

    problem = get_problem("serial-parallel-3dof")
    S = Scenarios.initial_state(problem, 2, 0.1, seed=3)
    config = RunConfig(problem="serial-parallel-3dof", evaluations=300, seed=1,
                       robust={"scenarios": S.to_dict(), "statistic": "worst"})
    design = run_design({"config": config.to_dict()}, moderate_design, "row 0 of a robust run")
    assert design["robust"]["statistic"] == "worst" and Scenarios.from_dict(design["robust"]["scenarios"]) == S
    path, summary = tmp_path / "d.json", tmp_path / "s.json"
    save_design(path, **design)
    assert json.loads(path.read_text())["robust"] == design["robust"]
    runner = CliRunner()
    result = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(path), "--json", str(summary)])
    assert result.exit_code == 0, result.output
    assert "comes from a robust run: evaluated over its 2 scenarios" in " ".join(result.output.split())
    assert len(json.loads(summary.read_text())["scenarios"]) == 2
    nominal = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(path), "--robust", "nominal"])
    assert nominal.exit_code == 0 and "not the 2 scenarios of the robust run" in " ".join(nominal.output.split())
    path.write_text(json.dumps({**design, "robust": {"scenarios": {"format": "x"}}}))
    bad = runner.invoke(app, ["evaluate", "serial-parallel-3dof", "--design", str(path)])
    assert bad.exit_code == 2 and "'robust' robust: not a scenario set" in " ".join(bad.output.split()), bad.output
