"""Claim verdicts (mechatron.experiments.claims): confirmed only when the data carry it."""

import numpy as np
import pytest

from mechatron.experiments.claims import (CONFIRMED, INCONCLUSIVE, NOT_CONFIRMED, Verdict, all_of, compare,
                                          missing, ordered, verdict)


def test_verdict_from_bool_or_none():
    assert verdict(True).status == CONFIRMED and verdict(True).supported is True
    assert verdict(False).status == NOT_CONFIRMED and verdict(False).markdown() == "**not confirmed**"
    v = verdict(None, "empty fronts")
    assert v.status == INCONCLUSIVE and v.supported is None and v.markdown() == "*inconclusive* (empty fronts)"
    with pytest.raises(ValueError, match="needs a reason"):
        verdict(None)
    with pytest.raises(ValueError, match="status must be one of"):
        Verdict("maybe")


def test_missing_names_empty_and_non_finite_samples():
    assert missing(a=[1.0, 2.0], b=3) is None
    assert missing(a=[]) == "no data for a"
    assert missing(a=None) == "no data for a"
    assert missing(D=[0.3, np.nan]) == "D is not finite (nan)"
    assert "b is not finite (inf)" in missing(a=[1], b=[np.inf])


@pytest.mark.parametrize("a, b, relation, factor, status", [
    ([0.3, 0.31], [0.5, 0.52], "<", 1, CONFIRMED),
    ([0.5, 0.52], [0.3, 0.31], "<", 1, NOT_CONFIRMED),
    ([0.3, 0.6], [0.5, 0.52], "<", 1, INCONCLUSIVE),  # 0.45 vs 0.51: within the spread 0.21
    ([0.0], [0.0], ">=", 10, INCONCLUSIVE),  # 0 vs 0: a tie, not "at least 10x"
    ([0.2], [0.0], ">=", 1, CONFIRMED),
    ([0.0], [0.0], ">=", 1, INCONCLUSIVE),  # ties never pass a >=
    ([np.nan], [0.5], "<", 1, INCONCLUSIVE),
    ([], [0.5], "<", 1, INCONCLUSIVE),
    (500, 20, ">=", 10, CONFIRMED),
    (150, 20, ">=", 10, NOT_CONFIRMED),
])
def test_compare(a, b, relation, factor, status):
    assert compare(a, b, relation, factor=factor).status == status


def test_compare_says_why_inconclusive():
    assert "equal" in compare([0.0], [0.0], ">=", factor=10, names=("MOEED", "MODE")).reason
    assert "within the run-to-run spread" in compare([0.3, 0.6], [0.5, 0.52], "<").reason
    with pytest.raises(ValueError, match="relation must be one of"):
        compare(1, 2, "<>")


def test_ordered_and_all_of():
    assert ordered({"a": [1.0], "b": [2.0], "c": [3.0]}).status == CONFIRMED
    assert ordered({"a": [3.0], "b": [2.0], "c": [1.0]}, increasing=False).status == CONFIRMED
    # NaNs sort anywhere: never an order
    nan = ordered({"a": [np.nan], "b": [np.nan]})
    assert nan.status == INCONCLUSIVE and "not finite" in nan.reason
    ties = ordered({"a": [0.2], "b": [0.0], "c": [0.0], "d": [0.0]}, increasing=False)
    assert ties.status == INCONCLUSIVE and "b 0 and c 0 are equal" in ties.reason
    assert ordered({"a": [1.0], "b": [3.0], "c": [2.0]}).status == NOT_CONFIRMED
    assert all_of([verdict(True), verdict(None, "x"), verdict(False)]).status == NOT_CONFIRMED
    assert all_of([verdict(True), verdict(None, "x"), verdict(None, "x")]).reason == "x"
    assert all_of([verdict(True), verdict(True)]).status == CONFIRMED


def test_not_reproducible_from_the_printed_data():
    """Issue 21: a published number no reading of the printed data reaches is neither confirmed,
    nor refuted, nor waiting for more runs: its own verdict, with the evidence."""
    from mechatron.experiments.claims import NOT_REPRODUCIBLE, not_reproducible

    v = not_reproducible("the floor is 0.00098")
    assert v.status == NOT_REPRODUCIBLE == "not reproducible from the printed data" and v.supported is None
    assert v.markdown() == "**not reproducible from the printed data** (the floor is 0.00098)"
    with pytest.raises(ValueError, match="needs a reason"):
        not_reproducible("")
    assert all_of([verdict(True), v]).status == NOT_REPRODUCIBLE
    assert all_of([verdict(None, "one seed"), v]).status == NOT_REPRODUCIBLE
    assert all_of([verdict(False), v]).status == NOT_CONFIRMED


def test_compare_paired_decides_pair_by_pair():
    from mechatron.experiments.claims import compare_paired

    # the seed-to-seed spread (0.3) dwarfs the differences, yet every pair agrees
    hybrid, de = [-0.90, -0.60, -0.30], [-0.89, -0.59, -0.29]
    assert compare(hybrid, de, "<").status == "inconclusive"
    v = compare_paired(hybrid, de, "<", names=("hybrid", "DE"))
    assert v.status == "confirmed" and v.reason == "3 of 3 pairs decide"
    assert compare_paired(de, hybrid, "<").status == "not confirmed"
    # a tie (to the relative tie) neither holds nor fails; all ties: inconclusive
    v = compare_paired([-0.9, -0.5 + 1e-15], [-0.8, -0.5], "<")
    assert v.status == "confirmed" and "1 tie(s)" in v.reason
    assert compare_paired([1.0, 2.0], [1.0, 2.0], "<").reason == "a and b are equal in every pair"
    mixed = compare_paired([1.0, 3.0], [2.0, 2.0], "<", names=("x", "y"))
    assert mixed.status == "inconclusive" and "in 1 of 2 pairs" in mixed.reason
    assert compare_paired([1.0, float("nan")], [2.0, 2.0], "<").status == "inconclusive"
    with pytest.raises(ValueError, match="same length"):
        compare_paired([1.0, 2.0], [1.0], "<")
