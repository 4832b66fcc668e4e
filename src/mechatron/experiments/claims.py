"""Verdicts for claim tables: confirmed, not confirmed, inconclusive (and why), or not
reproducible from the printed data (and why).

A claim is *confirmed* or *not confirmed* only when the data can carry it. It is
*inconclusive*, with the reason, when a value is missing or not finite (an empty front
has no D, no spacing), when a count compared is zero on both sides, or when a
difference is within the run-to-run spread (an exact tie with a single run). A published
number that no reading of the paper's printed data can reach is *not reproducible from the
printed data*, with the evidence as the reason (:func:`not_reproducible`)::

    >>> from mechatron.experiments.claims import compare, ordered, verdict
    >>> compare([0.30, 0.31], [0.50, 0.52], "<", names=("MOEED D", "MODE D")).status
    'confirmed'
    >>> compare([0.0], [0.0], ">=", factor=10, names=("MOEED", "MODE")).status
    'inconclusive'
    >>> ordered({"exp1": [float("nan")], "exp2": [0.4]}).reason
    'exp1 is not finite (nan)'
    >>> verdict(None, "no marked design").markdown()
    '*inconclusive* (no marked design)'
    >>> not_reproducible("below the floor").markdown()
    '**not reproducible from the printed data** (below the floor)'

``a`` and ``b`` are per-run samples (1-D, one value per run) or single numbers. The
spread of a comparison is the larger of the two samples' standard deviations over runs
(``ddof = 1``; zero for one run), so with one run only exact ties are inconclusive.

This module is numpy only (no plotting, no command line); every claim table we write
(paper 1's, paper 2's) decides its verdicts here.
"""

from __future__ import annotations

import operator
from dataclasses import dataclass
from typing import Iterable, Mapping

import numpy as np

__all__ = ["CONFIRMED", "NOT_CONFIRMED", "INCONCLUSIVE", "NOT_REPRODUCIBLE", "Verdict", "verdict",
           "not_reproducible", "missing", "compare", "compare_paired", "within_tie", "ordered", "all_of"]

CONFIRMED, NOT_CONFIRMED, INCONCLUSIVE = "confirmed", "not confirmed", "inconclusive"
NOT_REPRODUCIBLE = "not reproducible from the printed data"
STATUSES = (CONFIRMED, NOT_CONFIRMED, INCONCLUSIVE, NOT_REPRODUCIBLE)
_RELATIONS = {"<": operator.lt, "<=": operator.le, ">": operator.gt, ">=": operator.ge}
_RELATIVE_TIE = 1e-12  # differences this small relative to the values compared are ties


@dataclass(frozen=True)
class Verdict:
    """``status`` (:data:`CONFIRMED`, :data:`NOT_CONFIRMED`, :data:`INCONCLUSIVE` or
    :data:`NOT_REPRODUCIBLE`) and ``reason`` (why inconclusive or not reproducible; may be empty
    otherwise)."""

    status: str
    reason: str = ""

    def __post_init__(self) -> None:
        if self.status not in STATUSES:
            raise ValueError(f"status must be one of {', '.join(map(repr, STATUSES))}, got {self.status!r}")
        if self.status in (INCONCLUSIVE, NOT_REPRODUCIBLE) and not self.reason:
            raise ValueError("an inconclusive verdict needs a reason" if self.status == INCONCLUSIVE
                             else f"a {NOT_REPRODUCIBLE!r} verdict needs a reason (the evidence)")

    @property
    def supported(self) -> bool | None:
        """True (confirmed), False (not confirmed) or None (inconclusive, not reproducible)."""
        return None if self.status in (INCONCLUSIVE, NOT_REPRODUCIBLE) else self.status == CONFIRMED

    def markdown(self) -> str:
        """The table cell: ``confirmed``, ``**not confirmed**``, ``*inconclusive* (reason)`` or
        ``**not reproducible from the printed data** (reason)``."""
        if self.status == CONFIRMED:
            return CONFIRMED
        if self.status == NOT_CONFIRMED:
            return f"**{NOT_CONFIRMED}**"
        if self.status == NOT_REPRODUCIBLE:
            return f"**{NOT_REPRODUCIBLE}** ({self.reason})"
        return f"*{INCONCLUSIVE}* ({self.reason})"


def verdict(supported: bool | None, reason: str = "") -> Verdict:
    """True -> confirmed, False -> not confirmed, None -> inconclusive (``reason`` required)."""
    if supported is None:
        return Verdict(INCONCLUSIVE, reason)
    return Verdict(CONFIRMED if supported else NOT_CONFIRMED, reason)


def not_reproducible(reason: str) -> Verdict:
    """A published number no reading of the printed data reaches; ``reason``: the evidence."""
    return Verdict(NOT_REPRODUCIBLE, reason)


def _samples(value) -> np.ndarray:
    if value is None:
        return np.empty(0)
    return np.asarray(value, dtype=float).reshape(-1)


def missing(**named) -> str | None:
    """Why the named samples cannot carry a claim (``"D of exp1 is not finite (nan)"``), or None.

    A value is missing when it is None, empty, or holds a NaN or an infinity.
    """
    reasons = []
    for name, value in named.items():
        values = _samples(value)
        if values.size == 0:
            reasons.append(f"no data for {name}")
        elif not np.all(np.isfinite(values)):
            bad = values[~np.isfinite(values)]
            reasons.append(f"{name} is not finite ({', '.join(str(v) for v in np.unique(bad))})")
    return "; ".join(reasons) or None


def _spread(values: np.ndarray) -> float:
    return float(np.std(values, ddof=1)) if values.size > 1 else 0.0


def compare(a, b, relation: str, factor: float = 1.0, names: tuple[str, str] = ("a", "b")) -> Verdict:
    """Whether ``mean(a) relation factor * mean(b)`` holds, e.g. ``compare(D_moeed, D_mode, "<")``.

    Inconclusive when a sample is empty or not finite, or when ``|mean(a) - factor mean(b)|``
    is within the run-to-run spread (``max(std(a), factor std(b))``; ties with one run).
    """
    if relation not in _RELATIONS:
        raise ValueError(f"relation must be one of {', '.join(_RELATIONS)}, got {relation!r}")
    sa, sb = _samples(a), _samples(b) * factor
    reason = missing(**{names[0]: sa, names[1]: sb})
    if reason:
        return verdict(None, reason)
    ma, mb = float(sa.mean()), float(sb.mean())
    spread = max(_spread(sa), _spread(sb))
    tie = _RELATIVE_TIE * max(abs(ma), abs(mb))
    if abs(ma - mb) <= max(spread, tie):
        within = "equal" if spread <= tie else f"within the run-to-run spread {spread:.3g}"
        scaled = f"{factor:g} x {names[1]}" if factor != 1 else names[1]
        return verdict(None, f"{names[0]} {ma:.4g} and {scaled} {mb:.4g} are {within}")
    return verdict(bool(_RELATIONS[relation](ma, mb)))


def within_tie(a, b) -> np.ndarray:
    """Where ``a`` and ``b`` (arrays or numbers) are equal to within the relative tie of this module."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return np.abs(a - b) <= _RELATIVE_TIE * np.maximum(np.abs(a), np.abs(b))


def compare_paired(a, b, relation: str, names: tuple[str, str] = ("a", "b")) -> Verdict:
    """Whether ``a[k] relation b[k]`` holds pair by pair, for paired samples (``a[k]`` and ``b[k]``
    from one seed and a shared start, say two forks of one run), where the seed-to-seed spread that
    :func:`compare` weighs is not the yardstick. Pairs equal to within the relative tie are ties:
    confirmed when every other pair holds, not confirmed when none does, inconclusive when they
    disagree, when every pair is a tie, or when a value is missing."""
    if relation not in _RELATIONS:
        raise ValueError(f"relation must be one of {', '.join(_RELATIONS)}, got {relation!r}")
    sa, sb = _samples(a), _samples(b)
    reason = missing(**{names[0]: sa, names[1]: sb})
    if reason:
        return verdict(None, reason)
    if sa.size != sb.size:
        raise ValueError(f"paired samples need the same length, got {sa.size} and {sb.size}")
    tie = within_tie(sa, sb)
    holds = np.array([bool(_RELATIONS[relation](x, y)) for x, y in zip(sa, sb)])[~tie]
    if holds.size == 0:
        return verdict(None, f"{names[0]} and {names[1]} are equal in every pair")
    if holds.all() or not holds.any():
        ties = f" ({int(tie.sum())} tie(s))" if tie.any() else ""
        return verdict(bool(holds.all()), f"{holds.size} of {sa.size} pairs decide{ties}")
    return verdict(None, f"{names[0]} {relation} {names[1]} in {int(holds.sum())} of {holds.size} pairs, "
                         f"not in the others")


def all_of(verdicts: Iterable[Verdict]) -> Verdict:
    """Every part holds: not confirmed if one part is not, else not reproducible if one part is,
    else inconclusive if one part is (reasons joined), else confirmed."""
    verdicts = list(verdicts)
    if any(v.status == NOT_CONFIRMED for v in verdicts):
        return verdict(False)
    for status in (NOT_REPRODUCIBLE, INCONCLUSIVE):
        reasons = [v.reason for v in verdicts if v.status == status]
        if reasons:
            return Verdict(status, "; ".join(dict.fromkeys(reasons)))
    return verdict(True)


def ordered(samples: Mapping[str, object], increasing: bool = True) -> Verdict:
    """Whether the means of ``samples`` (name -> per-run values, in the claimed order) rise
    (``increasing``) or fall strictly from each name to the next (:func:`compare` per pair)."""
    names = list(samples)
    reason = missing(**{n: samples[n] for n in names})
    if reason:
        return verdict(None, reason)
    relation = "<" if increasing else ">"
    return all_of(compare(samples[a], samples[b], relation, names=(a, b)) for a, b in zip(names, names[1:]))
