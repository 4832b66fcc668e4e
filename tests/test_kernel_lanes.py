"""The lane kernel (the default v3 3-DOF loop: 16 designs stepped together per thread, structure
of arrays) against the one-design kernel on the same parts.

Under strict IEEE arithmetic the lane parts and their one-design twins do the same operations in
the same order, so every design's result must be equal bit for bit: whatever its neighbours in
the batch, its lane, the thread count, and whether it was handed off to the one-design kernel
(a state leaving ``lane_limit``) part way.
"""

import dataclasses

import numba
import numpy as np
import pytest

from mechatron.lane_width import lanes_for, vector_isa
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP, LANE_CHOICE, LANES
from mechatron.simulation import (_HANDED_OFF, COMPLETED, DIVERGED, INVALID_DESIGN, MAX_LANES, ClosedLoop,
                                  _compiled_kernels, lane_layout, simulate_batch)

ONE_DESIGN = dataclasses.replace(CLOSED_LOOP, lanes=0, lane_parts=None)
FIELDS = ("status", "samples", "costs", "peak_input", "input_excess", "peak_value")


def _tm(tm_design):
    return plant.pack_theta(tm_design["mass"], tm_design["com_distance"], tm_design["com_angle"],
                            tm_design["inertia"], tm_design["length"], tm_design["gains"])


def _mixed(problem, tm_design, n=45, seed=3):
    """TM with +-1% gains (complete), random designs of the box, TM with gains x2..x30 (many diverge,
    some first pass |x| = 1e5) and a non-finite row; n is not a multiple of the lane count."""
    rng = np.random.default_rng(seed)
    k = n // 3
    tm = np.repeat(_tm(tm_design), k, axis=0)
    tm[:, plant.GAINS] *= rng.uniform(0.99, 1.01, (k, 9))
    box = problem.design_map(rng.uniform(problem.xl, problem.xu, (k, problem.n_var)))
    wild = np.repeat(_tm(tm_design), n - 2 * k, axis=0)
    wild[:, plant.GAINS] *= rng.uniform(2.0, 30.0, (n - 2 * k, 9))
    thetas = np.concatenate([tm, box, wild])[rng.permutation(n)]
    thetas[7, 3] = np.nan
    return thetas


def _assert_same(a, b):
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _lane_statuses(loop, thetas, settings):
    """Statuses straight from the lane kernel (a handed-off row reads _HANDED_OFF)."""
    _, lane_kernel = _compiled_kernels(loop, settings.integrator == "rk4")
    n = len(thetas)
    out = [np.empty((n, loop.n_costs)), np.empty(n, np.int64), np.empty((n, 3)), np.empty((n, 3)),
           np.empty(n, np.int64), np.empty((n, 3))]
    x0 = np.repeat(np.asarray(settings.initial_state)[None], n, axis=0)
    lane_kernel(np.ascontiguousarray(thetas), x0, settings.dt, settings.n_steps, settings.integrator == "rk4",
                np.asarray(settings.input_limit, float), settings.divergence_limit, float(loop.lane_limit), *out,
                numba.get_num_threads())
    return out[1]


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_lanes_equal_the_one_design_kernel_bit_for_bit(problem, tm_design, integrator):
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=2.0)
    thetas = _mixed(problem, tm_design)
    lanes, one = simulate_batch(CLOSED_LOOP, thetas, settings), simulate_batch(ONE_DESIGN, thetas, settings)
    _assert_same(lanes, one)
    statuses = set(lanes.status.tolist())
    assert {COMPLETED, DIVERGED, INVALID_DESIGN} <= statuses and _HANDED_OFF not in statuses
    handed = _lane_statuses(CLOSED_LOOP, thetas, settings) == _HANDED_OFF
    assert handed.any()  # some rows went on in the one-design kernel, and still agree


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_rows_handed_off_early_agree_too(problem, tm_design, integrator):
    """lane_limit 3 (rad, rad/s): most rows leave it within the first samples, at a stage or a
    sample, and finish in the one-design kernel; the results do not change."""
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=1.0)
    thetas = _mixed(problem, tm_design, n=33, seed=4)
    tight = dataclasses.replace(CLOSED_LOOP, lane_limit=3.0)
    handed = _lane_statuses(tight, thetas, settings) == _HANDED_OFF
    assert 0.3 * len(thetas) < handed.sum() < len(thetas)
    _assert_same(simulate_batch(tight, thetas, settings), simulate_batch(ONE_DESIGN, thetas, settings))


def test_a_design_does_not_depend_on_its_batch_lane_or_thread_count(problem, tm_design):
    settings = dataclasses.replace(problem.settings, final_time=1.0)
    thetas = _mixed(problem, tm_design, n=40, seed=5)
    whole = simulate_batch(CLOSED_LOOP, thetas, settings)
    order = np.random.default_rng(0).permutation(len(thetas))
    shuffled = simulate_batch(CLOSED_LOOP, thetas[order], settings)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(shuffled, name), getattr(whole, name)[order], err_msg=name)
    for n in (1, LANES - 1, LANES + 1):  # fewer rows than lanes, and a chunk with one row over
        _assert_same(simulate_batch(CLOSED_LOOP, thetas[:n], settings),
                     simulate_batch(ONE_DESIGN, thetas[:n], settings))
    before = numba.get_num_threads()
    try:
        numba.set_num_threads(1)
        single = simulate_batch(CLOSED_LOOP, thetas, settings)
    finally:
        numba.set_num_threads(before)
    _assert_same(single, whole)


def test_records_take_the_one_design_kernel(problem, tm_design):
    settings = dataclasses.replace(problem.settings, final_time=0.2)
    theta = _tm(tm_design)
    recorded = simulate_batch(CLOSED_LOOP, theta, settings, record=True)
    _assert_same(recorded, simulate_batch(CLOSED_LOOP, theta, settings))
    assert recorded.state.shape == (1, settings.n_steps + 1, 9) and np.isfinite(recorded.state).all()


def test_lane_layout_and_options():
    at, own = lane_layout(CLOSED_LOOP)
    assert at.lanes == LANES and at.n_parameters == plant.N_THETA and (at.n_joints, at.n_outputs) == (3, 3)
    starts = [v for v in at[:16]] + list(own[:-1])
    assert starts == sorted(starts) and len(set(starts)) == len(starts) and own[-1] > starts[-1]
    assert at.work - at.theta == plant.N_THETA and at.x - at.work == plant.N_WORK
    with pytest.raises(ValueError, match=r"lanes must be an integer in \[0, 64\]"):
        dataclasses.replace(CLOSED_LOOP, lanes=MAX_LANES + 1)
    with pytest.raises(ValueError, match="lanes > 0 needs lane_parts"):
        dataclasses.replace(CLOSED_LOOP, lanes=8, lane_parts=None)
    with pytest.raises(ValueError, match="lane_limit must be > 0"):
        dataclasses.replace(CLOSED_LOOP, lane_limit=0.0)
    assert isinstance(ONE_DESIGN, ClosedLoop) and ONE_DESIGN.lanes == 0


def test_sincos_lane_equals_sincos():
    x = np.concatenate([np.linspace(-9.9e4, 9.9e4, 200_001), [0.0, -0.0, np.pi / 4, -3 * np.pi / 4]])
    a = np.array([plant.sincos(v) for v in x])
    b = np.array([plant.sincos_lane(v) for v in x])
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("features", ["+sse2,-avx,-avx2", "+avx,+avx2,+fma,-avx512f", "+avx2,+fma,+avx512f"])
def test_the_lane_count_of_each_instruction_set_gives_the_one_design_results(problem, tm_design, features):
    """The lane count chosen for an SSE2 (8), AVX2 (16) and AVX-512 (32) target: a valid loop whose
    every design equals the one-design kernel's bit for bit (Euler and RK4, handed-off rows included),
    so a run resumes the same on any host."""
    lanes = lanes_for(features)
    assert lanes in (8, 16, 32) and lanes % vector_isa(features)[1] == 0
    loop = dataclasses.replace(CLOSED_LOOP, lanes=lanes)
    thetas = _mixed(problem, tm_design, n=max(45, 2 * lanes + 13))
    for integrator in ("euler", "rk4"):
        settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=2.0)
        _assert_same(simulate_batch(loop, thetas, settings), simulate_batch(ONE_DESIGN, thetas, settings))
    assert (_lane_statuses(loop, thetas, settings) == _HANDED_OFF).any()


def test_the_lane_loops_store_without_masks():
    """The loops over the lanes (each stage's, with the integrator and the stage as constants, and the
    commit's, through scratch rows) store with plain vector moves: a per-lane test of the stage, or a
    value kept in place, was vectorised into masked stores (``vmaskmovpd`` to memory, microcoded and
    slow on AVX2 hosts; the stage loop had 118 masked moves, the commit 29)."""
    import re
    import sys
    import types

    from mechatron.simulation import _kernel_module_source

    counts = {}
    for rk4 in (False, True):  # one rendered module per integrator
        source = _kernel_module_source(CLOSED_LOOP, rk4)[1]
        assert source.count("\ncache = True\n") == 1 and f"\nlane_rk4 = {rk4}\n" in source
        source = source.replace("\ncache = True\n", "\ncache = False\n")  # compiled here, inspectable
        module = types.ModuleType("mechatron_kernel_asm_probe")
        sys.modules[module.__name__] = module
        try:
            exec(compile(source, module.__name__, "exec"), module.__dict__)
            S = np.zeros(lane_layout(CLOSED_LOOP)[1][-1] * CLOSED_LOOP.lanes)
            module.lane_stages(S, 0, 0.005, 1e5)
            module.lane_commit(S, 0.005, 400, np.ones(3), 1e100)
            asm = {name: getattr(module, name).inspect_asm(getattr(module, name).signatures[0])
                   for name in ("lane_stages", "lane_commit")}
        finally:
            del sys.modules[module.__name__]
        counts[rk4] = len(re.findall(r"\bv(?:mul|add|sub)pd\s+%[yz]mm", asm["lane_stages"]))
        for name, text in asm.items():
            assert re.findall(r"\bvmaskmovp[sd]\s+%[xyz]mm\d+, %[xyz]mm\d+, [^%\s]", text) == [], (rk4, name)
    print(counts)
    # vectorised over the lanes; Euler's module holds one copy of the stage loop, RK4's four
    assert (counts[False] > 250 and counts[True] > 3 * counts[False]) or LANE_CHOICE.isa == "sse2"
