import math

import numpy as np
import pytest

from mechatron import metrics
from mechatron.metrics import (
    common_scale,
    distance_to_origin,
    dominated_count,
    filtered_front,
    hypervolume,
    igd,
    igd_plus,
    non_dominated,
    spacing,
)


def _spacing_slow(F):
    F = np.asarray(F, dtype=float)
    n = len(F)
    d = []
    for i in range(n):
        best = math.inf
        for j in range(n):
            if j != i:
                best = min(best, sum(abs(F[i, k] - F[j, k]) for k in range(F.shape[1])))
        d.append(best)
    mean = sum(d) / n
    return math.sqrt(sum((mean - di) ** 2 for di in d) / (n - 1))


# ---------------------------------------------------------------- spacing


def test_spacing_three_points_by_hand():
    # L1 distances: |(0,4)-(1,2)| = 1+2 = 3, |(0,4)-(4,0)| = 8, |(1,2)-(4,0)| = 3+2 = 5
    # d = [3, 3, 5], mean 11/3, sum of squared deviations = 2*(2/3)^2 + (4/3)^2 = 24/9
    # S = sqrt((24/9) / 2) = sqrt(4/3)
    F = [[0, 4], [1, 2], [4, 0]]
    assert spacing(F) == pytest.approx(math.sqrt(4 / 3), rel=1e-12)
    # the "sqrt of the L1 sum" variant would give d = [sqrt3, sqrt3, sqrt5]: must differ
    d = np.sqrt([3, 3, 5])
    wrong = np.sqrt(np.sum((d.mean() - d) ** 2) / 2)
    assert abs(spacing(F) - wrong) > 0.1


def test_spacing_four_points_by_hand():
    # d12 = 1+2 = 3, d23 = 2+3 = 5, d34 = 3+1 = 4, d13 = 8, d14 = 12, d24 = 9
    # d = [3, 3, 4, 4], mean 3.5, squared deviations 4 * 0.25 = 1, S = sqrt(1/3)
    F = [[0, 6], [1, 4], [3, 1], [6, 0]]
    assert spacing(F) == pytest.approx(math.sqrt(1 / 3), rel=1e-12)


def test_spacing_even_linear_front_is_zero():
    t = np.linspace(0.0, 1.0, 51)
    F = np.column_stack([t, 2.0 * (1.0 - t)])
    assert spacing(F) == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("m", [2, 3])
def test_spacing_matches_double_loop(m):
    rng = np.random.default_rng(m)
    F = rng.random((60, m)) * [1.0, 10.0, 100.0][:m]
    assert spacing(F) == pytest.approx(_spacing_slow(F), rel=1e-12)


def test_spacing_blocked_matches_unblocked(monkeypatch):
    rng = np.random.default_rng(7)
    F = rng.random((300, 2))
    ref = spacing(F)
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 1000)  # many small blocks
    assert spacing(F) == pytest.approx(ref, rel=1e-14)


def test_spacing_degenerate():
    assert math.isnan(spacing(np.empty((0, 2))))
    assert math.isnan(spacing([[1.0, 2.0]]))
    assert spacing([[0, 1], [1, 0]]) == 0.0  # both d_i = 2


# ---------------------------------------------------- distance to origin


def test_distance_to_origin_by_hand():
    A = np.array([[3.0, 0.0], [0.0, 4.0]])
    B = np.array([[6.0, 8.0]])
    scale = common_scale(A, B)
    np.testing.assert_array_equal(scale, [6.0, 8.0])
    # A / scale = [[0.5, 0], [0, 0.5]] -> norms 0.5, 0.5 -> D = 0.5
    assert distance_to_origin(A, scale) == pytest.approx(0.5)
    # B / scale = [[1, 1]] -> D = sqrt(2)
    assert distance_to_origin(B, scale) == pytest.approx(math.sqrt(2))


def test_distance_to_origin_equals_printed_eq24():
    rng = np.random.default_rng(0)
    F = rng.random((17, 2)) * [3.0, 50.0]
    s = common_scale(F)
    n = len(F)
    dJ = F / s
    printed = np.sum(np.sqrt((dJ[:, 0] ** 2 + dJ[:, 1] ** 2) / n**2))
    assert distance_to_origin(F, s) == pytest.approx(printed, rel=1e-12)


def test_distance_to_origin_degenerate():
    assert math.isnan(distance_to_origin(np.empty((0, 2)), [1.0, 1.0]))
    assert math.isnan(distance_to_origin([], [1.0, 1.0]))
    with pytest.raises(ValueError):
        distance_to_origin([[1, 1]], [1.0, 0.0])
    with pytest.raises(ValueError):
        common_scale(np.empty((0, 2)))
    np.testing.assert_array_equal(common_scale([[1, 5]], np.empty((0, 2)), [[2, 3]]), [2, 5])


# ------------------------------------------------------- dominated count


def test_dominated_count_by_hand():
    A = [[1, 1], [0, 3]]
    B = [
        [1, 1],  # equal to A[0]: not dominated
        [2, 2],  # dominated by [1, 1]
        [1, 2],  # dominated by [1, 1] (equal in f1, better in f2)
        [0, 4],  # dominated by [0, 3]
        [0.5, 0.5],  # not dominated
    ]
    assert dominated_count(A, B) == 3
    assert dominated_count(B, A) == 1  # [0.5, 0.5] dominates [1, 1]; nothing dominates [0, 3]


def test_dominated_count_all_and_empty():
    moeed = np.array([[0.0, 1.0], [1.0, 0.0]])
    mode = moeed + 0.1
    assert dominated_count(moeed, mode) == len(mode)
    assert dominated_count(mode, moeed) == 0
    assert dominated_count(np.empty((0, 2)), mode) == 0
    assert dominated_count(moeed, np.empty((0, 2))) == 0
    assert dominated_count([[np.nan, 0.0]], [[1.0, 1.0]]) == 0


def test_dominated_count_matches_loop(monkeypatch):
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 500)
    rng = np.random.default_rng(3)
    A = rng.integers(0, 5, (40, 3)).astype(float)
    B = rng.integers(0, 5, (70, 3)).astype(float)
    slow = sum(any(np.all(a <= b) and np.any(a < b) for a in A) for b in B)
    assert dominated_count(A, B) == slow


# --------------------------------------------------------- non-dominated


def test_non_dominated_duplicates_keep_first():
    F = [[1, 2], [2, 1], [1, 2], [3, 3], [2, 1], [0, 5], [3, 3]]
    expected = [True, True, False, False, False, True, False]
    np.testing.assert_array_equal(non_dominated(F), expected)
    np.testing.assert_array_equal(metrics._non_dominated_numpy(np.asarray(F, float)), expected)


def test_non_dominated_weak_dominance_and_special_values():
    # [1, 2] is dominated by [1, 1] (equal in f1): removed
    np.testing.assert_array_equal(non_dominated([[1, 2], [1, 1]]), [False, True])
    # NaN rows are neither kept nor allowed to dominate; inf is an ordinary value
    F = [[np.inf, 1.0], [1.0, np.inf], [1.0, 1.0], [np.nan, 0.0], [0.0, np.inf]]
    np.testing.assert_array_equal(non_dominated(F), [False, False, True, False, True])
    assert non_dominated(np.empty((0, 3))).shape == (0,)
    np.testing.assert_array_equal(non_dominated([2.0, 3.0]), [True])


@pytest.mark.parametrize("m", [2, 3, 4])
def test_non_dominated_moocore_matches_numpy(m, monkeypatch):
    rng = np.random.default_rng(10 + m)
    F = rng.integers(0, 6, (400, m)).astype(float)  # many ties and duplicates
    fast = non_dominated(F)
    monkeypatch.setattr(metrics, "_BLOCK_ELEMENTS", 4000)
    np.testing.assert_array_equal(fast, metrics._non_dominated_numpy(F))


def test_non_dominated_large_front():
    """5000 noisy points (the timing lives in benchmarks/bench_non_dominated.py): the mask is the
    exact non-dominated set, checked against the plain numpy filter."""
    rng = np.random.default_rng(1)
    t = rng.random(5000)
    F = np.column_stack([t, 1 - t]) + 0.05 * rng.random((5000, 2))
    mask = non_dominated(F)
    assert mask.any() and not mask.all()
    assert dominated_count(F[mask], F[mask]) == 0
    assert dominated_count(F[mask], F[~mask]) == np.sum(~mask)  # every dropped point is dominated by a kept one


# -------------------------------------------------------- filtered front


def test_filtered_front_two_fronts_by_hand():
    f1 = [[1, 4], [2, 3], [4, 1]]
    f2 = [[2, 3], [1.5, 2], [5, 0], [4, 1]]
    # [2, 3] (both copies) is dominated by [1.5, 2]; [4, 1] of f2 duplicates f1's
    front, index = filtered_front(f1, f2, return_index=True)
    np.testing.assert_array_equal(front, [[1, 4], [4, 1], [1.5, 2], [5, 0]])
    np.testing.assert_array_equal(index, [[0, 0], [0, 2], [1, 1], [1, 2]])
    fronts = [np.asarray(f1, float), np.asarray(f2, float)]
    for p, (run, row) in zip(front, index):
        np.testing.assert_array_equal(p, fronts[run][row])
    np.testing.assert_array_equal(filtered_front(f1, f2), front)


def test_filtered_front_empty():
    front, index = filtered_front(np.empty((0, 2)), [[1, 1]], [], return_index=True)
    np.testing.assert_array_equal(front, [[1, 1]])
    np.testing.assert_array_equal(index, [[1, 0]])
    front, index = filtered_front(np.empty((0, 2)), np.empty((0, 2)), return_index=True)
    assert front.shape == (0, 2) and index.shape == (0, 2)
    with pytest.raises(ValueError):
        filtered_front([[1, 2]], [[1, 2, 3]])


# ----------------------------------------------------------- hypervolume


def test_hypervolume_staircase_by_hand():
    # ref (4, 4); slabs x in [1,2]: 4-3 = 1, [2,3]: 4-2 = 2, [3,4]: 4-1 = 3 -> area 6
    F = [[1, 3], [2, 2], [3, 1]]
    assert hypervolume(F, [4, 4]) == pytest.approx(6.0)
    # a dominated point, a point beyond the reference and one on its boundary add nothing
    G = F + [[3, 3], [0, 5], [4, 0], [5, 5]]
    assert hypervolume(G, [4, 4]) == pytest.approx(6.0)
    assert hypervolume([[0, 0, 0]], [1, 2, 3]) == pytest.approx(6.0)


def test_hypervolume_degenerate():
    assert hypervolume(np.empty((0, 2)), [1, 1]) == 0.0
    assert hypervolume([[2, 2]], [1, 1]) == 0.0
    assert hypervolume([[np.nan, 0]], [1, 1]) == 0.0


# ------------------------------------------------------------ IGD family


def test_igd_self_and_shift():
    R = np.array([[0.0, 10.0], [5.0, 5.0], [10.0, 0.0]])
    assert igd(R, R) == pytest.approx(0.0, abs=1e-15)
    assert igd_plus(R, R) == pytest.approx(0.0, abs=1e-15)
    shift = np.array([0.3, 0.4])  # norm 0.5
    assert igd(R + shift, R) == pytest.approx(0.5)
    assert igd_plus(R + shift, R) == pytest.approx(0.5)
    # IGD+ ignores improvements: a front dominating the reference scores 0
    assert igd(R - shift, R) == pytest.approx(0.5)
    assert igd_plus(R - shift, R) == pytest.approx(0.0, abs=1e-15)


def test_igd_degenerate():
    R = [[0.0, 1.0], [1.0, 0.0]]
    assert igd(np.empty((0, 2)), R) == math.inf
    assert igd_plus([], R) == math.inf
    with pytest.raises(ValueError):
        igd([[0.0, 1.0]], np.empty((0, 2)))
