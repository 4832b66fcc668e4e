"""The five-bar's lane kernel (``problems.five_bar.CLOSED_LOOP``, the problem's default since kernel v3:
LANES designs stepped together per thread, :mod:`mechatron.plants.five_bar_lanes`) against its
one-design kernel (the same loop with ``lanes=0``, which complex-step runs and handed-off rows use).

Every design's result must be equal bit for bit (runs resume the same whichever kernel ran a
batch): full-length, diverging, singular, unreachable and invalid designs, whatever its neighbours
in the batch, and whether it was handed off to the one-design kernel part way (a state leaving
``lane_limit``). Full-length designs also agree with the clear reduced model (plain Python, numpy
matrices, the C library's atan2 and acos) within 1e-10 relative.
"""

import dataclasses

import numba
import numpy as np
import pytest
from test_five_bar_kernel import CLEAR_LOOP

from mechatron.plants import five_bar as plant
from mechatron.plants import five_bar_lanes
from mechatron.problems import get_problem
from mechatron.problems.five_bar import CLOSED_LOOP, LANES
from mechatron.simulation import (_HANDED_OFF, COMPLETED, DIVERGED, DYNAMICS_FAILED, INVALID_DESIGN,
                                  REFERENCE_FAILED, ClosedLoop, LaneParts, _compiled_kernels, simulate_batch,
                                  simulate_reference)

pytestmark = pytest.mark.slow
FIELDS = ("status", "samples", "costs", "peak_input", "input_excess", "peak_value")
ONE_DESIGN = dataclasses.replace(CLOSED_LOOP, lanes=0)


@pytest.fixture(scope="module")
def problem():
    return get_problem("five-bar", final_time=0.5)


@pytest.fixture(scope="module")
def thetas(problem):
    """52 rows (not a multiple of the lane count), shuffled: the paper's two designs; the synergetic
    one with gains +-5% (full length); random designs of the box (most violate a constraint; many fail:
    out of reach, singular); kd1 = 5.5 and gains x3 (diverge, passing |x| = 1e5 first); short
    distal links (reference out of reach); singularity tolerance 0.999 (singular at once); the
    dead zone and its compensation; a NaN row."""
    rng = np.random.default_rng(11)
    ref = problem.reference_designs()
    syn, seq = ref["synergetic"], ref["sequential"]
    jitter = np.repeat(syn[None], 12, axis=0)
    jitter[:, 45:51] *= rng.uniform(0.95, 1.05, (12, 6))
    box = rng.uniform(problem.xl, problem.xu, (24, problem.n_var))
    wild = np.repeat(syn[None], 6, axis=0)
    wild[:3, 47] = 5.5
    wild[3:, 45:51] *= 3.0
    short = syn.copy()
    short[2], short[3] = 0.2, 0.2
    X = np.concatenate([syn[None], seq[None], jitter, box, wild, short[None], np.repeat(syn[None], 7, axis=0)])
    theta = problem.design_map(X)
    theta[-7, plant.TOL_INDEX] = 0.999
    theta[-6:-3, plant.ACTUATOR.start] = 1.0  # the dead zone alone
    theta[-3:-1, plant.ACTUATOR.start] = 2.0  # driven through its inverse
    theta[-1, 3] = np.nan
    assert len(theta) == 52
    return np.ascontiguousarray(theta[rng.permutation(len(theta))])


def _assert_same(a, b):
    """Every field bit for bit."""
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


def _lane_statuses(loop, thetas, settings):
    """Statuses straight from the lane kernel (a handed-off row reads _HANDED_OFF)."""
    _, lane_kernel = _compiled_kernels(loop, settings.integrator == "rk4")
    n = len(thetas)
    out = [np.empty((n, loop.n_costs)), np.empty(n, np.int64), np.empty((n, 2)), np.empty((n, 2)),
           np.empty(n, np.int64), np.empty((n, 2))]
    x0 = np.repeat(np.asarray(settings.initial_state)[None], n, axis=0)
    lane_kernel(thetas, x0, settings.dt, settings.n_steps, settings.integrator == "rk4",
                np.asarray(settings.input_limit, float), settings.divergence_limit, float(loop.lane_limit), *out,
                numba.get_num_threads())
    return out[1]


@pytest.mark.parametrize("index_samples", ["paper", "n"])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_lanes_equal_the_one_design_kernel(problem, thetas, integrator, index_samples):
    settings = dataclasses.replace(problem.settings, integrator=integrator)
    final = index_samples == "paper"
    lanes = dataclasses.replace(CLOSED_LOOP, final_sample_cost=final)
    one = dataclasses.replace(ONE_DESIGN, final_sample_cost=final)
    a, b = simulate_batch(lanes, thetas, settings), simulate_batch(one, thetas, settings)
    _assert_same(a, b)
    statuses = set(a.status.tolist())
    assert {COMPLETED, DIVERGED, DYNAMICS_FAILED, REFERENCE_FAILED, INVALID_DESIGN} <= statuses
    assert np.sum(a.samples == settings.n_steps + 1) >= 15  # full length: the paper's, the jittered ones
    handed = _lane_statuses(lanes, thetas, settings) == _HANDED_OFF
    assert handed.any() and not np.isin(a.status[handed], [_HANDED_OFF]).any()
    # a design's result does not depend on its neighbours: alone, or the batch reversed
    _assert_same(simulate_batch(lanes, thetas[::-1], settings), simulate_batch(one, thetas[::-1], settings))
    alone = simulate_batch(lanes, thetas[5:6], settings)
    for name in FIELDS:
        np.testing.assert_array_equal(getattr(alone, name)[0], getattr(a, name)[5], err_msg=name)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_rows_handed_off_early_agree_too(problem, thetas, integrator):
    """lane_limit 2 (rad, rad/s): the rows leave it at some sample or stage (q1(0) = 1.7453) and
    finish in the one-design kernel; the results do not change."""
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=0.25)
    early = dataclasses.replace(CLOSED_LOOP, lane_limit=2.0)
    handed = _lane_statuses(early, thetas, settings) == _HANDED_OFF
    assert handed.sum() >= len(thetas) // 2
    _assert_same(simulate_batch(early, thetas, settings), simulate_batch(ONE_DESIGN, thetas, settings))


def test_the_problem_runs_the_lanes(problem):
    """Kernel v3: the problem's loop is the lane kernel's (the lanes agree with its one-design kernel)."""
    loop = problem.closed_loop
    assert loop == dataclasses.replace(CLOSED_LOOP, final_sample_cost=loop.final_sample_cost)
    assert problem.describe()["kernel"] == "v3" and loop.lanes == LANES > 0 and loop.lane_parts is not None


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_lanes_equal_the_clear_loop(problem, thetas, integrator):
    """Full-length designs: costs (J1, J2, J3 integrals) and peak torques within 1e-10 relative of the
    clear reduced model (plain Python); failing designs fail there at the same sample."""
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=0.25)
    lanes = simulate_batch(CLOSED_LOOP, thetas, settings)
    full = np.flatnonzero(lanes.samples == settings.n_steps + 1)
    failed = np.flatnonzero((lanes.status != COMPLETED) & (lanes.status != INVALID_DESIGN))
    assert len(full) >= 10 and len(failed) >= 3
    for n in list(full[:4]) + list(failed[:3]):
        slow = simulate_reference(CLEAR_LOOP, thetas[n], settings)
        assert (slow["status"], slow["samples"]) == (lanes.status[n], lanes.samples[n]), n
        if slow["status"] == COMPLETED:
            for name in ("costs", "peak_input"):
                np.testing.assert_allclose(getattr(lanes, name)[n], slow[name], rtol=1e-10, atol=0, err_msg=name)


def test_lane_loop_options():
    lanes = CLOSED_LOOP
    assert lanes.lanes == LANES and lanes.n_work == plant.N_WORK
    assert lanes.lane_limit == five_bar_lanes.LANE_LIMIT
    assert not lanes.fastmath and not lanes.reference_is_time_only  # IEEE flags: bit for bit by construction
    parts = lanes.lane_parts
    without_reference = LaneParts(parts.output, parts.control, parts.dynamics, parts.running_cost)
    with pytest.raises(ValueError, match="or a lane reference"):
        dataclasses.replace(lanes, lane_parts=without_reference)
    assert isinstance(dataclasses.replace(lanes, lanes=0), ClosedLoop)


def test_atan2_lane_within_two_ulp_of_the_c_library():
    """The v3 loop's branch-free atan2 on every octant, the axes, zero and tiny and huge ratios."""
    rng = np.random.default_rng(5)
    angle = rng.uniform(-np.pi, np.pi, 200_000)
    radius = 10.0 ** rng.uniform(-6, 3, angle.size)
    y, x = radius * np.sin(angle), radius * np.cos(angle)
    y = np.concatenate([y, [0.0, 0.0, 1.0, -1.0, 0.0, 1e-300, 1.0, 3.0, -3.0, 1e-20]])
    x = np.concatenate([x, [1.0, -1.0, 0.0, 0.0, 0.0, 1.0, 1e-300, 3.0, -3.0, -1.0]])
    ours = np.array([plant.atan2_lane(a, b) for a, b in zip(y[-10:], x[-10:])])
    np.testing.assert_array_equal(ours[:5], [0.0, np.pi, np.pi / 2, -np.pi / 2, 0.0])
    vector = _atan2_all(y, x)
    np.testing.assert_array_equal(vector[-10:], ours)  # vectorised as scalar, bit for bit
    exact = np.arctan2(y, x)
    ulps = np.abs(vector - exact) / np.spacing(np.maximum(np.abs(exact), 1e-300))
    assert ulps.max() <= 2.0 and np.mean(vector == exact) > 0.6


@numba.njit(error_model="numpy")
def _atan2_all(y, x):
    out = np.empty(y.size)
    for i in range(y.size):
        out[i] = plant.atan2_lane(y[i], x[i])
    return out


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_ik_chain_is_atan2_plus_acos(sign):
    """One angle for ``atan2(dy, dx) + sign acos(c)`` (unwrapped onto its side of atan2(dy, dx)) and the
    rate, against the formulas with the C library's atan2 and acos, points all around the motor."""
    rng = np.random.default_rng(int(sign > 0))
    angle = rng.uniform(-np.pi, np.pi, 4000)
    rho = rng.uniform(0.01, 0.8, angle.size)  # reachable for 0.05 < rho < 0.65
    dx, dy = rho * np.cos(angle), rho * np.sin(angle)
    a, b = 0.3, 0.35
    vx, vy = rng.normal(size=(2, angle.size))
    c = (rho ** 2 + a * a - b * b) / (2 * a * rho)
    reach = np.abs(c) < 1
    got = np.array([plant.ik_chain_v3(*v, a, b, sign, *w) for v, w in zip(zip(dx, dy), zip(vx, vy))])
    assert np.array_equal(got[:, 0].astype(bool), reach) and 0.2 < reach.mean() < 0.95
    want = np.arctan2(dy, dx) + sign * np.arccos(np.clip(c, -1, 1))
    np.testing.assert_allclose(got[reach, 1], want[reach], rtol=0, atol=1e-13)
    root = np.sqrt(1 - c[reach] ** 2)
    drr = (dx * vx + dy * vy)[reach] / rho[reach]
    dc = (rho[reach] ** 2 - a * a + b * b) / (2 * a * rho[reach] ** 2) * drr
    rate = (dx * vy - dy * vx)[reach] / rho[reach] ** 2 - sign * dc / root
    np.testing.assert_allclose(got[reach, 2], rate, rtol=1e-9, atol=1e-12)
