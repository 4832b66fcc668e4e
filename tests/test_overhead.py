"""The run machinery's fast paths (issue 20 point 3) against their clear references, bit for bit:
phase 2's parents (one pass over the archive, one gather), distinct_indices without exclusions,
the shoelace moments without np.roll, the checkpoint's flat records and the CSV cells."""

import math

import numpy as np
import pytest

from mechatron.algorithms.archive import Archive, grid_cells
from mechatron.algorithms.de import distinct_indices
from mechatron.algorithms.moeed import EngineState, MOEEDConfig, MOEEDEngine
from mechatron.experiments.runfiles import _cell
from mechatron.geometry import _polygon_moments
from mechatron.statedata import encode


def _reference_parents(engine, state):
    """Phase 2's parents as first written: a pass over the archive per cell, a gather per cell."""
    c, rng, A = engine.config, state.rng, state.archive
    cells = grid_cells(A.F, c.grid_divisions)
    occupied, counts = np.unique(cells, return_counts=True)
    per_cell = np.full(len(occupied), c.second_pop_size // len(occupied))
    per_cell[rng.choice(len(occupied), size=c.second_pop_size - per_cell.sum(), replace=False)] += 1
    base, r2, r3 = [], [], []
    pool = A.X if len(A) >= 3 else state.X
    for cell, count, k in zip(occupied, counts, per_cell):
        if k == 0:
            continue
        members = np.flatnonzero(cells == cell)
        if count >= 3:
            pick = members[distinct_indices(rng, count, 3, exclude=np.full(k, -1))]
            base.append(pick[:, 0])
            r2.append(A.X[pick[:, 1]])
            r3.append(A.X[pick[:, 2]])
        else:
            b = members[rng.integers(0, count, k)]
            others = distinct_indices(rng, len(pool), 2, exclude=b if pool is A.X else np.full(k, -1))
            base.append(b)
            r2.append(pool[others[:, 0]])
            r3.append(pool[others[:, 1]])
    base = np.concatenate(base)
    return A.X[base], np.concatenate(r2), np.concatenate(r3), base


@pytest.mark.parametrize("n_archive", [1, 2, 3, 7, 60, 200])
def test_phase2_parents_equal_the_reference_bit_for_bit(n_archive):
    engine = MOEEDEngine(MOEEDConfig(max_generations=10))
    data = np.random.default_rng(n_archive)
    for seed in range(5):
        F = data.random((n_archive, 2)) ** 3  # crowded towards a corner: full and sparse cells
        box = dict(xl=np.zeros(6), xu=np.ones(6))
        state = EngineState(X=data.random((100, 6)), archive=Archive(data.random((n_archive, 6)), F),
                            rng=np.random.default_rng(seed), **box)
        ref_state = EngineState(X=state.X, archive=state.archive, rng=np.random.default_rng(seed), **box)
        got = engine._phase2_parents(state)
        want = _reference_parents(engine, ref_state)
        for a, b in zip(got, want[:3]):
            assert a.dtype == b.dtype and a.shape == b.shape and np.array_equal(a, b)
        pending = state.pending  # a dict, or a typed record
        assert np.array_equal(pending["base"] if isinstance(pending, dict) else pending.base, want[3])
        assert state.rng.bit_generator.state == ref_state.rng.bit_generator.state  # the same draws


def test_distinct_indices_rows_draw_as_an_exclusion_of_nothing():
    a, b = np.random.default_rng(5), np.random.default_rng(5)
    assert np.array_equal(distinct_indices(a, 9, 3, rows=4), distinct_indices(b, 9, 3, exclude=np.full(4, -1)))
    assert a.bit_generator.state == b.bit_generator.state
    with pytest.raises(ValueError, match="at least 4 members"):
        distinct_indices(a, 2, 3, rows=4)


def test_polygon_moments_equal_the_np_roll_formula_bit_for_bit():
    rng = np.random.default_rng(0)
    for pts in (rng.normal(size=(50, 4, 2)), rng.normal(size=(3, 5, 8, 2)),
                rng.normal(size=(20, 4, 2)) + 1e-20j * rng.normal(size=(20, 4, 2))):
        x0, y0 = pts[..., 0], pts[..., 1]
        x1, y1 = np.roll(x0, -1, axis=-1), np.roll(y0, -1, axis=-1)
        cross = x0 * y1 - x1 * y0
        want = (0.5 * cross.sum(axis=-1), ((x0 + x1) * cross).sum(axis=-1) / 6.0,
                ((y0 + y1) * cross).sum(axis=-1) / 6.0,
                ((x0 * x0 + x0 * x1 + x1 * x1 + y0 * y0 + y0 * y1 + y1 * y1) * cross).sum(axis=-1) / 12.0)
        for got, ref in zip(_polygon_moments(pts), want):
            assert got.dtype == ref.dtype and np.array_equal(got, ref)


def _encode_each(value, arrays):
    """The per-value encoding of a flat string-keyed dict (the reference for the fast path)."""
    return {k: encode(v, arrays, f"state.{k}") for k, v in value.items()}


@pytest.mark.parametrize("row", [
    {"generation": 3, "feasible_fraction": 0.25, "phase": None, "ok": True, "name": "x"},
    {"min_f1": np.float64(0.5), "n": 2},  # a numpy scalar: into the arrays, as before
    {"min_f1": math.inf, "n": np.int64(2)},  # a non-finite float: tagged
    {"nested": {"a": 1.0}, "list": [1, 2.5]},
])
def test_flat_records_encode_as_before(row):
    fast, slow = {}, {}
    assert encode(row, fast) == _encode_each(row, slow)
    assert fast.keys() == slow.keys() and all(np.array_equal(fast[k], slow[k]) for k in fast)


@pytest.mark.parametrize("value", [0.1, -0.0, 1e300, 7, -3, True, False, None, "s", np.float64(0.1), np.int64(7),
                                   np.bool_(True), np.float32(0.5)])
def test_csv_cells_as_before(value):
    if value is None:
        want = ""
    elif isinstance(value, (bool, np.bool_)):
        want = str(bool(value))
    elif isinstance(value, (int, np.integer)):
        want = str(int(value))
    elif isinstance(value, (float, np.floating)):
        want = repr(float(value))
    else:
        want = str(value)
    assert _cell(value) == want
