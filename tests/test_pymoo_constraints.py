"""pymoo's constraint violation never contradicts our constrained dominance (issue 8, part 1).

Our ranking: tier (feasible < infeasible < failed), then fewer violated constraints, then a
smaller constraint distance; two failed designs are unordered. pymoo ranks by
``CV = sum max(0, G)`` (its own ``calc_cv``). For every pair that we order strictly, pymoo's
CV must not order it the other way.
"""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymoo.core.individual import calc_cv

from mechatron.io import physical_arguments, replicate_design, example_design_path, load_design
from mechatron.problems import get_problem
from mechatron.problems.base import CLIP, FAILED_CONSTRAINT, CoDesignProblem


def pymoo_cv(G):
    return np.array([calc_cv(g) for g in G], dtype=float)


def contradictions(tier, count, distance, cv):
    """Pairs (i, j) that we rank i strictly before j while pymoo's CV ranks j strictly before i."""
    tier, count, distance = (np.asarray(v) for v in (tier, count, distance))
    ti, tj = tier[:, None], tier[None, :]
    ours = (ti < tj) | ((ti == tj) & (ti == 1) & ((count[:, None] < count[None, :]) | (
        (count[:, None] == count[None, :]) & (distance[:, None] < distance[None, :]))))
    return np.argwhere(ours & (cv[:, None] > cv[None, :]))


def check(results):
    tier = np.concatenate([r.tier for r in results])
    count = np.concatenate([r.violation_count for r in results])
    distance = np.concatenate([r.constraint_distance for r in results])
    G = np.concatenate([r.G for r in results])
    cv = pymoo_cv(G)
    bad = contradictions(tier, count, distance, cv)
    assert len(bad) == 0, [(tier[i], count[i], distance[i], cv[i], tier[j], count[j], distance[j], cv[j])
                           for i, j in bad[:5]]
    # the documented values: 0 feasible; count + share in [0, 1) infeasible; failed above all
    assert np.all(cv[tier == 0] == 0)
    inf = tier == 1
    assert np.all(cv[inf] >= count[inf]) and np.all(cv[inf] < count[inf] + 1)
    assert np.all(cv[tier == 2] >= FAILED_CONSTRAINT)
    return tier


@pytest.mark.slow
def test_serial_parallel_3dof_every_tier():
    problem = get_problem("serial-parallel-3dof", final_time=2.0)
    rng = np.random.default_rng(8)
    span = problem.xu - problem.xl
    inside = rng.uniform(problem.xl, problem.xu, (60, problem.n_var))
    outside = rng.uniform(problem.xl - 0.5 * span, problem.xu + 0.5 * span, (60, problem.n_var))
    results = [problem.simulate(inside), problem.simulate(outside)]
    for name in ("tm", "sm"):
        batch = replicate_design(load_design(example_design_path(name)), 12, gain_jitter=0.3, seed=4)
        results.append(problem.simulate_physical(**physical_arguments(batch)))
    tier = check(results)
    assert set(tier) == {0, 1, 2}
    failures = set(np.concatenate([r.failure for r in results]))
    assert "non-physical" in " ".join(failures) or any("physical" in f for f in failures), failures
    # the smooth values behind G are still there
    r = results[0]
    np.testing.assert_array_equal(r.constraint_values[:, :3], np.clip(r.max_abs_torque / 10.0 - 1.0, -CLIP, CLIP))


@pytest.mark.slow
def test_five_bar_every_tier_with_non_physical_designs():
    problem = get_problem("five-bar", form="multi-objective", final_time=1.0)
    rng = np.random.default_rng(9)
    span = problem.xu - problem.xl
    X = np.vstack([rng.uniform(problem.xl, problem.xu, (40, problem.n_var)),
                   rng.uniform(problem.xl - 0.3 * span, problem.xu + 0.3 * span, (40, problem.n_var))])
    r = problem.simulate(X)
    assert (r.failure == "non-physical-geometry").sum() >= 10
    check([r])
    # a non-physical design reads 1 in every input-limit column and in the failure column
    nonphysical = (r.failure == "non-physical-geometry") & (r.status == "infeasible")
    assert np.all(np.floor(r.G[nonphysical][:, :2]) >= 1) and np.all(np.floor(r.G[nonphysical][:, -1]) >= 1)


counts = st.integers(0, 3)


@settings(max_examples=300, deadline=None)
@given(st.lists(st.tuples(st.lists(st.booleans(), min_size=3, max_size=3), st.integers(0, 64),
                          st.lists(st.booleans(), min_size=2, max_size=2), st.booleans(), st.booleans(),
                          st.one_of(st.floats(0, 1e-10), st.floats(0, 10), st.floats(0, 1e6),
                                    st.sampled_from([0.0, 5e-324, 1.0, 1e15, 1e200, CLIP]))),
                min_size=2, max_size=12))
def test_encoding_is_lexicographic(rows):
    """The encoding alone (no simulation): random violated sets and distances, near ties and
    extremes included; CV = count + share exactly and no pair is contradicted."""
    inputs = np.array([r[0] for r in rows])
    box = np.array([r[1] for r in rows])
    static = np.array([r[2] for r in rows])
    charged = np.array([r[3] for r in rows]) & ~inputs.any(axis=1)  # not simulated: no torque violation
    failed = np.array([r[4] for r in rows]) & ~charged
    distance = np.array([r[5] for r in rows])
    n = len(rows)
    values = np.concatenate([np.where(inputs, 0.5, -0.5), np.where(box > 0, 0.1 * box, 0.0)[:, None],
                             np.where(static, 0.2, -0.2), np.where(failed, FAILED_CONSTRAINT, 0.0)[:, None]], axis=1)
    G = CoDesignProblem._pymoo_constraints(values, inputs, box, static, charged, failed, distance)
    count = inputs.sum(1) + (box) + static.sum(1) + charged * 4
    violated = count > 0
    distance = np.where(violated, distance, 0.0)
    tier = np.where(failed, 2, np.where(violated, 1, 0))
    cv = pymoo_cv(G)
    assert len(contradictions(tier, count, distance, cv)) == 0
    ok = tier < 2
    assert np.all(np.floor(cv[ok]) == count[ok])
    assert np.all(G[~violated & ~failed] <= 0)
    assert n == len(G)
