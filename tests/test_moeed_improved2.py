"""MOEED(preset="improved-2") (issue 19, point 2): SHADE's success-history F and CR, the epsilon-level
constraint handling, their validation, seeding and state; the earlier presets unchanged."""

from __future__ import annotations

import urllib.request

import numpy as np
import pytest
from pymoo.optimize import minimize
from pymoo.problems import get_problem as pymoo_problem

from mechatron.algorithms import MOEED, MODE, EngineState, MOEEDConfig, MOEEDEngine
from mechatron.algorithms.dominance import FAILED, FEASIBLE, INFEASIBLE, Evaluation, epsilon_relaxed, initial_epsilon
from mechatron.algorithms.moeed import EPSILON_CP, PRESETS, SHADE_MEMORY
from mechatron.algorithms.pending import Pending
from mechatron.statedata import DataError


def test_improved_2_fills_its_values_and_the_earlier_presets_keep_theirs():
    new = MOEED(preset="improved-2").config
    assert (new.eef, new.F, new.CR, new.phase1_selection, new.adaptation, new.constraint_handling) == \
        (0.9, (0.1, 1.0), (0.3, 0.3), "crowding", "shade", "epsilon")
    old = MOEED(preset="improved").config  # runs recorded with "improved" resume on these values
    assert (old.eef, old.F, old.CR, old.phase1_selection, old.adaptation, old.constraint_handling) == \
        (0.9, (0.3, 0.9), (0.3, 0.3), "crowding", "none", "dominance")
    paper = MOEED().config
    assert (paper.F, paper.adaptation, paper.constraint_handling) == ((0.3, 0.9), "none", "dominance")
    assert MOEED(preset="improved-2", adaptation="jde", constraint_handling="dominance", F=0.5).config.F == (0.5, 0.5)
    assert MODE(preset="improved-2").config.constraint_handling == "epsilon"
    assert set(PRESETS["improved-2"]) == set(PRESETS["paper"]) == set(PRESETS["improved"])


@pytest.mark.parametrize("option, value, valid", [
    ("adaptation", "SHADE", "('none', 'jde', 'shade')"),
    ("constraint_handling", "eps", "('dominance', 'epsilon')"),
    ("preset", "improved2", "'paper', 'improved', 'improved-2'"),
])
def test_new_options_are_refused_naming_the_valid_values(option, value, valid):
    with pytest.raises(ValueError, match=f"{option} must be one of {valid}, got '{value}'".replace("(", r"\(")
                       .replace(")", r"\)")):
        MOEED(**{option: value})
    with pytest.raises(ValueError, match=option):
        MOEEDConfig(**{option: value})
    with pytest.raises(TypeError, match="unknown option.*'epsilon'"):
        MOEED(epsilon=0.1)


def test_improved_2_reproduces_with_a_seed():
    problem = pymoo_problem("mw3")

    def run(seed):
        return minimize(problem, MOEED(preset="improved-2", pop_size=20, second_pop_size=40, max_evaluations=2000),
                        seed=seed).F

    a, b, c = run(4), run(4), run(5)
    assert a.tobytes() == b.tobytes()
    assert a.shape != c.shape or a.tobytes() != c.tobytes()


def test_epsilon_relaxed_ranks_nearly_feasible_designs_as_feasible():
    ev = Evaluation(np.array([[1.0, 2.0], [0.5, 0.5], [0.2, 0.1], [np.inf, np.inf], [np.inf, 0.0]]),
                    np.array([0, 1, 2, 0, 1]), np.array([0.0, 0.05, 0.5, np.inf, 0.01]),
                    np.array([FEASIBLE, INFEASIBLE, INFEASIBLE, FAILED, INFEASIBLE]))
    relaxed = epsilon_relaxed(ev, 0.1)
    assert relaxed.tier.tolist() == [FEASIBLE, FEASIBLE, INFEASIBLE, FAILED, INFEASIBLE]  # non-finite F stays
    assert relaxed.violation_count.tolist() == [0, 0, 2, 0, 1]
    assert relaxed.constraint_distance[1] == 0.0 and relaxed.F is ev.F
    assert ev.tier[1] == INFEASIBLE  # the input is left as it was
    assert epsilon_relaxed(ev, None) is ev
    assert epsilon_relaxed(ev, 0.0).tier.tolist() == ev.tier.tolist()
    # epsilon(0): the distance at the 0.2 quantile of the designs that did not fail (feasible ones count 0)
    assert initial_epsilon(ev, 0.2) == 0.0
    assert initial_epsilon(ev, 0.5) == 0.05 and initial_epsilon(ev, 0.99) == 0.5


def test_epsilon_level_falls_to_zero_over_its_share_of_phase_1():
    config = MOEEDConfig(preset="improved-2", max_generations=100)
    engine, T = MOEEDEngine(config), config.epsilon_generations
    assert T == round(0.8 * config.phase1_generations)
    state = EngineState(rng=np.random.default_rng(0), xl=np.zeros(2), xu=np.ones(2), epsilon_start=2.0)
    levels = []
    for t in range(T + 3):
        state.generation = t
        levels.append(engine.epsilon(state))
    assert levels[0] == 2.0 and levels[T // 2] == pytest.approx(2.0 * 0.5 ** EPSILON_CP)
    assert all(a > b for a, b in zip(levels[:T], levels[1:T + 1])) and levels[T:] == [0.0] * 3
    assert MOEEDEngine(MOEEDConfig(preset="improved")).epsilon(state) is None


def test_the_archive_stays_feasible_under_the_epsilon_level():
    """Infeasible designs may win the base population's selection, never the archive."""
    problem = pymoo_problem("mw2")
    algorithm = MOEED(preset="improved-2", pop_size=20, second_pop_size=40, max_evaluations=3000)
    res = minimize(problem, algorithm, seed=2)
    G = problem.evaluate(res.X, return_values_of=["G"])
    assert len(res.X) > 0 and np.all(G <= 0)
    assert res.algorithm.state.epsilon_start > 0  # MW2's initial population is mostly infeasible


def test_shade_memory_takes_the_lehmer_mean_of_the_survivors():
    config = MOEEDConfig(preset="improved-2", pop_size=4, max_generations=10)
    engine = MOEEDEngine(config)
    state = EngineState(rng=np.random.default_rng(0), xl=np.zeros(2), xu=np.ones(2), X=np.zeros((4, 2)))
    F, CR = engine._shade_parameters(state)
    assert state.memory_F.tolist() == [0.55] * SHADE_MEMORY and state.memory_CR.tolist() == [0.3] * SHADE_MEMORY
    assert np.all((F >= 0.1) & (F <= 1.0)) and np.all((CR >= 0) & (CR <= 1))
    state.pending = Pending("phase1", shade_F=np.array([0.2, 0.4, 0.9, 0.6]),
                            shade_CR=np.array([0.1, 0.3, 0.9, 0.5]))
    engine._update_memory(state, np.array([True, True, False, False]))
    assert state.memory_F[0] == pytest.approx((0.04 + 0.16) / 0.6) and state.memory_CR[0] == pytest.approx(0.2)
    assert state.memory_index == 1 and state.memory_F[1] == 0.55
    engine._update_memory(state, np.zeros(4, dtype=bool))  # no survivor: the memory stays
    assert state.memory_index == 1


def test_state_data_round_trip_and_old_checkpoints_without_the_new_fields():
    problem = pymoo_problem("mw3")
    algorithm = MOEED(preset="improved-2", pop_size=20, second_pop_size=40, max_evaluations=1000)
    state = minimize(problem, algorithm, seed=1).algorithm.state
    data = state.to_data()
    back = EngineState.from_data(data)
    assert back.memory_F.tolist() == state.memory_F.tolist() and back.memory_CR.tolist() == state.memory_CR.tolist()
    assert (back.memory_index, back.epsilon_start) == (state.memory_index, state.epsilon_start)
    old = {k: v for k, v in data.items() if k not in ("memory_F", "memory_CR", "memory_index", "epsilon_start")}
    before = EngineState.from_data(old)  # a checkpoint written before improved-2 existed
    assert (before.memory_F, before.memory_index, before.epsilon_start) == (None, 0, None)
    with pytest.raises(DataError, match="memory_index"):
        EngineState.from_data({**data, "memory_index": -1})
    with pytest.raises(DataError, match="epsilon_start"):
        EngineState.from_data({**data, "epsilon_start": "0.1"})


def test_compare_takes_only_fronts_pymoo_computes_locally(monkeypatch):
    """MW5's front is a download in pymoo: compare's reference front is None (hypervolume on the union's
    normalisation), and nothing is fetched; MW3's is computed."""
    from mechatron.experiments.compare import reference_front
    from mechatron.experiments.runner import RunConfig

    def fetch(*args, **kwargs):
        raise AssertionError(f"a download was attempted: {args}")

    monkeypatch.setattr(urllib.request, "urlretrieve", fetch)
    config = RunConfig(problem="pymoo:mw5", algorithm="nsga2", evaluations=1000, seed=1)
    assert reference_front(config) is None
    assert reference_front(RunConfig(problem="pymoo:mw3", algorithm="nsga2", evaluations=1000, seed=1)).shape == \
        (100, 2)
    from pymoo.util.remote import Remote

    assert "load" not in vars(Remote.get_instance())  # the instance's own load is back


def test_compare_gives_no_igd_for_a_run_without_a_feasible_design():
    """A run with an empty front on a problem with a known front (MW1 at 20,000 evaluations, GDE3) has no
    IGD (None, not inf: compare.json is strict JSON, and inf stopped the table being written)."""
    from mechatron.experiments.compare import indicators

    reference = np.array([[0.0, 1.0], [1.0, 0.0]])
    ind = indicators({"a": np.array([[0.5, 0.5]]), "b": np.empty((0, 2))}, reference)
    assert ind["igd"](np.empty((0, 2))) is None and ind["hv"](np.empty((0, 2))) == 0.0
    assert ind["igd"](np.array([[0.0, 1.0], [1.0, 0.0]])) == 0.0
