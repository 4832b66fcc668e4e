"""The serial-parallel-3dof problem as a pymoo Problem: conformance, tiers, bad input."""

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mechatron.problems import get_problem, problem_names
from mechatron.problems.base import FAILED_CONSTRAINT, STATUSES
from mechatron.problems.serial_parallel_3dof import CORRECTIONS, N_VAR, VARIABLE_NAMES, bounds


def test_registry_and_shape(problem):
    assert "serial-parallel-3dof" in problem_names()
    assert (problem.n_var, problem.n_obj) == (64, 2)
    assert len(VARIABLE_NAMES) == N_VAR == 64
    assert VARIABLE_NAMES[:6] == ["a1", "a2", "a3", "a4", "a5", "b1"] and VARIABLE_NAMES[55:58] == ["kp1", "ki1", "kd1"]
    assert problem.n_ieq_constr == len(problem.constraint_names) == 3 + 1 + 20 + 1


def test_variants_differ_by_the_listed_corrections():
    printed, corrected = bounds("as-printed"), bounds("corrected")
    changed = {VARIABLE_NAMES[i] for side in (0, 1) for i in np.flatnonzero(printed[side] != corrected[side])}
    assert changed == {w.split()[0] for w, *_ in CORRECTIONS}
    assert np.all(printed[0][:5] == 0.35) and np.all(corrected[0][:5] == 0.035)
    # the corrected box contains Table 6's gains, the printed one does not
    tm_gains = np.array([12589.11, 54987.95, 165.46, 14996.48, 1002.54, 108.39, 649.91, 125.73, 1.41])
    assert np.all(tm_gains <= corrected[1][55:]) and not np.all(tm_gains <= printed[1][55:])


def test_as_printed_cannot_start_on_the_reference():
    """SPEC 4 (i): with every a >= 0.35 the start pose is far from the reference start."""
    p = get_problem("serial-parallel-3dof", variant="as-printed")
    rng = np.random.default_rng(0)
    X = rng.uniform(p.xl, p.xu, (200, 64))
    l1, l4, l5 = X[:, 0], X[:, 3], X[:, 4]
    x0 = l1 * np.cos(1.6) - l4 * np.cos(2.76) - l5 * np.cos(3.58)
    assert np.all(x0 >= 0.63) and 0.32 + 0.0801 + 0.0178 < 0.42


def test_pymoo_evaluate_and_minimize(problem):
    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    rng = np.random.default_rng(1)
    X = rng.uniform(problem.xl, problem.xu, (30, 64))
    F, G = problem.evaluate(X, return_values_of=["F", "G"])
    assert F.shape == (30, 2) and G.shape == (30, problem.n_ieq_constr)
    assert np.all(np.isfinite(F)) and np.all(np.isfinite(G))
    res = minimize(problem, NSGA2(pop_size=20), ("n_gen", 3), seed=1)
    assert np.all(np.isfinite(res.pop.get("F")))


def test_result_fields_and_tiers(problem, moderate_design):
    rng = np.random.default_rng(2)
    X = np.vstack([moderate_design, rng.uniform(problem.xl, problem.xu, (40, 64))])
    r = problem.simulate(X)
    assert set(r.status) <= set(STATUSES) and r.status[0] != "failed"
    assert r.objectives.shape == (41, 2) and r.max_abs_torque.shape == (41, 3)
    feasible = r.status == "feasible"
    assert np.all(r.violation_count[feasible] == 0) and np.all(r.constraint_distance[feasible] == 0)
    infeasible = r.status == "infeasible"
    assert np.all(r.violation_count[infeasible] > 0)
    assert np.all(r.max_abs_torque[feasible] <= 10.0)
    # the torque constraint distance counts per-sample excess over the limit
    over = r.max_abs_torque[0] > 10
    assert over.any() == (r.constraint_distance[0] > 0)
    cv = np.maximum(0, r.G).sum(axis=1)
    failed = r.status == "failed"
    assert failed.any() and infeasible.any()  # random designs of this seed give both tiers
    assert cv[failed].min() > cv[infeasible].max()


def test_record(problem, moderate_design):
    r = problem.simulate(moderate_design, record=True)
    assert r.time.shape == (2001,) and r.time[-1] == pytest.approx(10.0)
    assert r.path.shape == (1, 2001, 3) and r.reference.shape == (1, 2001, 3) and r.torque.shape == (1, 2001, 3)
    assert r.reference[0, 0] == pytest.approx([0.4179, 0.2, 0.4363], abs=1e-9)
    np.testing.assert_allclose(np.abs(r.torque[0]).max(axis=0), r.max_abs_torque[0])
    # J1 is the time average of the squared error: recompute it from the record (left Riemann sum)
    err = ((r.reference[0] - r.path[0])[:-1] ** 2).sum(axis=1)
    assert r.objectives[0, 0] == pytest.approx(err.sum() * 0.005 / 10.0, rel=1e-12)


def test_constraint_distance_exact_values(moderate_design):
    """zeta and the violation count for designs with known box, static and torque violations
    (SPEC 2): box excess / range, static excess / its normaliser (h, i rows: 1.1 m), and the
    torque excess summed over the recorded samples, relative to the 10 N m limit."""
    p = get_problem("serial-parallel-3dof", final_time=1.0)
    x = moderate_design
    span = p.xu - p.xl
    box = x.copy()
    box[55:64] = 0.0  # no gains: u = 0 exactly, no torque violation
    box[20] = p.xu[20] + 0.1 * span[20]  # e1 (a thickness) 10 % of its range above the box
    box[30] = p.xl[30] - 0.25 * span[30]  # g1 a quarter of its range below the box
    static = x.copy()
    static[35] = x[0] + x[5] + x[15] + 0.05  # h1 = a1 + b1 + d1 + 0.05; then i1 = 0 > a1 + b1 + d1 - h1 too
    torque = x.copy()
    torque[55:64] *= 1.3  # |u_1| peaks near 11.9 N m
    all_three = torque.copy()
    all_three[[20, 35]] = box[20], static[35]
    r = p.simulate(np.stack([x, box, static, torque, all_three]), record=True)
    np.testing.assert_array_equal(r.status, ["feasible"] + ["infeasible"] * 4)
    excess = np.sum(np.maximum(0.0, np.abs(r.torque) - 10.0) / 10.0, axis=(1, 2))  # from the record
    assert excess[0] == excess[1] == excess[2] == 0 and excess[3] > 1.0
    expected = np.array([0.0, 0.1 + 0.25, 2 * 0.05 / 1.1, excess[3], 0.1 + 2 * 0.05 / 1.1 + excess[4]])
    np.testing.assert_allclose(r.constraint_distance, expected, rtol=1e-12, atol=1e-14)
    over_limit = (r.max_abs_torque > 10.0).sum(axis=1)
    np.testing.assert_array_equal(over_limit, [0, 0, 0, 1, 1])
    np.testing.assert_array_equal(r.violation_count, [0, 2, 2, 1, 1 + 1 + 2])
    # the smooth values: relative peak torque - 1, summed box violation, raw static values, no failure
    v = r.constraint_values
    np.testing.assert_allclose(v[:, :3], r.max_abs_torque / 10.0 - 1.0, rtol=1e-15)
    np.testing.assert_allclose(v[:, 3], [0.0, 0.35, 0.0, 0.0, 0.1], rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(v[2, 4:24][[0, 5]], [0.05, 0.05], rtol=1e-12)  # h1 and i1 rows
    assert np.all(v[:, -1] == 0.0)
    # pymoo's G: a satisfied column keeps its value; a violated one reads its count, the first
    # violated one plus the share s(zeta) = 1 - 1 / (1 + log1p(zeta)) on a 2**-40 grid
    share = np.floor((1 - 1 / (1 + np.log1p(r.constraint_distance))) * 2.0 ** 40) / 2.0 ** 40
    assert np.all(r.G[0] == v[0])
    np.testing.assert_array_equal(r.G[1, 3], 2 + share[1])  # two variables outside the box
    np.testing.assert_array_equal(r.G[2, 4:24][[0, 5]], [1 + share[2], 1])
    torque = np.argmax(r.max_abs_torque[3] > 10.0)
    np.testing.assert_array_equal(r.G[3, torque], 1 + share[3])
    np.testing.assert_array_equal(np.maximum(r.G, 0).sum(axis=1), r.violation_count + share)


# Regression pins for seed 000 Table 6's designs (physical form, bundled lengths, 10 s, 5 ms),
# measured with today's code (branch issue11 off main 96b9a42, src unchanged) by
#   python -c "from mechatron.io import *; from mechatron.problems import get_problem;
#     r = get_problem('serial-parallel-3dof', integrator=I).simulate_physical(
#         **physical_arguments(load_design(example_design_path(L)))); print(r.objectives, r.max_abs_torque)"
# and listed in docs/serial-parallel-3dof.md. The paper reports J1 = 5.22e-8, J2 = 0.231 (TM) and
# 9.9e-6, 0.211 (SM); SPEC 4 explains the gap. These runs are well conditioned (a 1e-12 relative
# change of the gains moves J1, J2 by < 1e-10), so rtol 1e-9 leaves room for rounding only.
TABLE6_PINS = {
    ("tm", "euler"): ([4.2322278315462024e-07, 0.31168112211761911], [2.8147688852632755, 4.4011110809251415,
                                                                     1.9655466091242717]),
    ("tm", "rk4"): ([3.520911013900004e-07, 0.2218018647868613], [2.7704840956658545, 1.8608649651419356,
                                                                 0.3858544089086444]),
    ("sm", "rk4"): ([4.748462861153486e-06, 0.22050515474900428], [0.7374093091690243, 0.8849157354197109,
                                                                  0.793279839994474]),
}


@pytest.mark.parametrize("label, integrator", list(TABLE6_PINS))
def test_physical_design_table6(label, integrator):
    from mechatron.io import example_design_path, load_design, physical_arguments

    p = get_problem("serial-parallel-3dof", integrator=integrator)
    r = p.simulate_physical(**physical_arguments(load_design(example_design_path(label))))
    objectives, peaks = TABLE6_PINS[label, integrator]
    assert r.status[0] == "feasible"
    np.testing.assert_allclose(r.objectives[0], objectives, rtol=1e-9)
    np.testing.assert_allclose(r.max_abs_torque[0], peaks, rtol=1e-9)


def test_table6_sm_diverges_with_euler():
    """The SM design with the paper's Euler step diverges (docs/serial-parallel-3dof.md) at sample 41."""
    from mechatron.io import example_design_path, load_design, physical_arguments

    p = get_problem("serial-parallel-3dof")
    r = p.simulate_physical(**physical_arguments(load_design(example_design_path("sm"))))
    assert (r.status[0], r.failure[0], r.samples[0]) == ("failed", "diverged", 41)


def test_physical_design_matches_geometric_path(problem, moderate_design):
    """A geometric design and its physical parameters give the same result."""
    p = problem.physical_parameters(moderate_design)
    a = problem.simulate(moderate_design)
    b = problem.simulate_physical(**{k: v[0] for k, v in p.items()})
    np.testing.assert_array_equal(a.objectives, b.objectives)


def test_clear_errors(problem):
    with pytest.raises(ValueError, match=r"\(N, 64\)"):
        problem.simulate(np.zeros((2, 63)))
    with pytest.raises(ValueError, match="variant must be one of"):
        get_problem("serial-parallel-3dof", variant="printed")
    with pytest.raises(ValueError, match="valid names: .*serial-parallel-3dof"):
        get_problem("serial-parallel-5dof")
    with pytest.raises(TypeError, match="integrater"):
        get_problem("serial-parallel-3dof", integrater="rk4")
    with pytest.raises(ValueError, match="integrator must be one of"):
        get_problem("serial-parallel-3dof", integrator="rk45")
    with pytest.raises(ValueError, match="gains must have last dimension 9"):
        problem.simulate_physical(**{"mass": np.ones(5), "com_distance": np.ones(5), "com_angle": np.ones(5),
                                     "inertia": np.ones(5), "length": np.ones(5), "gains": np.ones(8)})


special = st.sampled_from([np.nan, np.inf, -np.inf, 1e308, -1e308, 1e30, -5.0, 0.0])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_bad_values_give_a_status_and_finite_keys(problem, data):
    n = data.draw(st.integers(1, 4))
    base = data.draw(arrays(np.float64, (n, 64), elements=st.floats(0, 1)))
    X = problem.xl + base * (problem.xu - problem.xl)
    k = data.draw(st.integers(0, 6))
    for _ in range(k):
        i, j = data.draw(st.integers(0, n - 1)), data.draw(st.integers(0, 63))
        X[i, j] = data.draw(special | st.floats(-1e6, 1e6, allow_nan=False))
    r = problem.simulate(X)
    assert set(r.status) <= set(STATUSES)
    for key in (r.objectives, r.G, r.constraint_distance, r.violation_count):
        assert np.all(np.isfinite(key))
    bad = ~np.all(np.isfinite(X), axis=1)
    assert np.all(r.status[bad] == "failed")
    outside = np.any((X < problem.xl) | (X > problem.xu), axis=1)
    assert not np.any(r.status[outside] == "feasible")
    assert np.all(r.G[r.status == "failed", -1] == FAILED_CONSTRAINT)


def test_same_input_same_result_whatever_the_thread_count(problem, moderate_design):
    import numba

    rng = np.random.default_rng(5)
    X = np.vstack([rng.uniform(problem.xl, problem.xu, (63, 64)), moderate_design])
    threads = numba.get_num_threads()
    a = problem.simulate(X)
    numba.set_num_threads(1)
    try:
        b = problem.simulate(X)
    finally:
        numba.set_num_threads(threads)
    np.testing.assert_array_equal(a.objectives, b.objectives)
    np.testing.assert_array_equal(a.constraint_distance, b.constraint_distance)


@pytest.fixture(scope="module")
def dask_client():
    import distributed

    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster, distributed.Client(cluster) as client:
        yield client


@pytest.mark.slow
def test_dask_executor_matches_in_process(problem, moderate_design, dask_client):
    rng = np.random.default_rng(7)
    X = np.vstack([moderate_design, rng.uniform(problem.xl, problem.xu, (19, 64))])
    expected = problem.simulate(X, record=True)
    remote = get_problem("serial-parallel-3dof", executor=dask_client)
    got = remote.simulate(X, record=True)
    F = remote.evaluate(X, return_values_of=["F"])
    np.testing.assert_array_equal(got.objectives, expected.objectives)
    np.testing.assert_array_equal(got.G, expected.G)
    np.testing.assert_array_equal(got.status, expected.status)
    np.testing.assert_array_equal(got.path, expected.path)
    np.testing.assert_array_equal(F, expected.objectives)


@pytest.mark.slow
@pytest.mark.parametrize("n, chunks", [(0, None), (0, 5), (3, 10), (5, 2)])
def test_dask_batch_empty_or_with_more_chunks_than_designs(problem, moderate_design, dask_client, n, chunks):
    """Empty batches and batches split into more chunks than designs give the in-process result."""
    from dataclasses import fields

    from mechatron.executors import simulate_distributed
    from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP
    from mechatron.simulation import simulate_batch

    rng = np.random.default_rng(8)
    X = np.vstack([moderate_design, rng.uniform(problem.xl, problem.xu, (4, 64))])[:n]
    theta = problem.design_map(X) if n else np.empty((0, CLOSED_LOOP.n_parameters))
    expected = simulate_batch(CLOSED_LOOP, theta, problem.settings, record=True)
    got = simulate_distributed(dask_client, CLOSED_LOOP, theta, problem.settings, record=True, chunks=chunks)
    for field in fields(expected):
        a, b = getattr(expected, field.name), getattr(got, field.name)
        assert a.shape == b.shape and a.shape[0] == n, field.name
        np.testing.assert_array_equal(a, b, err_msg=field.name)
    if n == 0:
        remote = get_problem("serial-parallel-3dof", executor=dask_client).simulate(np.empty((0, 64)))
        assert remote.objectives.shape == (0, 2) and remote.status.shape == (0,)
