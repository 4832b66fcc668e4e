"""Differential-evolution operators: rand/1 mutation, binomial crossover, bound handling."""

from __future__ import annotations

import numpy as np

BOUND_HANDLING = ("midpoint", "reinitialize", "reflect", "clip")


def distinct_indices(rng: np.random.Generator, n: int, k: int, exclude=None, rows: int | None = None) -> np.ndarray:
    """``k`` distinct indices in ``range(n)`` for each row of ``exclude`` (rows, never drawn; a
    negative entry excludes nothing), or for each of ``rows`` rows that exclude nothing (the same
    draws as ``exclude=np.full(rows, -1)``, without looking at them).

    Returns (len(exclude), k) ints (``rows`` rows; (1, k) when both are None).
    """
    if rows is not None:
        some, exclude = False, None
    else:
        exclude = np.full(1, -1) if exclude is None else np.asarray(exclude)
        excluded = exclude >= 0
        some, rows = bool(excluded.any()), len(exclude)
    if n - some < k:
        raise ValueError(f"need at least {k + 1} members to draw {k} distinct partners, got {n}")
    keys = rng.random((rows, n))
    if some:  # (skipped when no row excludes one: the fancy assignment costs more than the draw)
        which = np.flatnonzero(excluded)
        keys[which, exclude[which]] = np.inf  # never drawn
    return np.argsort(keys, axis=1)[:, :k]


def binomial_crossover(target, mutant, crossover_rate: float, rng: np.random.Generator) -> np.ndarray:
    """Take ``mutant[i, j]`` where ``rand < CR`` or ``j == j_rand``, else ``target[i, j]``; (N, D)."""
    n, d = target.shape
    take = rng.random((n, d)) < crossover_rate
    take[np.arange(n), rng.integers(0, d, n)] = True
    return np.where(take, mutant, target)


def rand1_bin(P, F: float, CR: float, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """DE/rand/1/bin on a population ``P`` (N, D): one trial per target, before bound handling.

    ``r1, r2, r3`` are distinct and distinct from the target; trial = ``x_r1 + F (x_r2 - x_r3)``
    where crossed (:func:`binomial_crossover`), the target elsewhere. Returns (trials (N, D),
    base vectors ``x_r1`` (N, D), the parents for ``handle_bounds``).
    """
    n = len(P)
    r = distinct_indices(rng, n, 3, exclude=np.arange(n))
    mutant = P[r[:, 0]] + F * (P[r[:, 1]] - P[r[:, 2]])
    return binomial_crossover(P, mutant, CR, rng), P[r[:, 0]]


def handle_bounds(trial, xl, xu, method: str, rng: np.random.Generator, parent=None) -> np.ndarray:
    """Bring trial vectors (N, D) back into ``[xl, xu]``.

    ``"midpoint"``: a component outside the box goes half-way between the parent's
    value (``parent`` (N, D), the base vector) and the violated bound, so optima on a
    bound stay reachable; ``"reinitialize"``: a component outside the box is redrawn uniformly inside it;
    ``"reflect"``: mirrored at the violated bound (then clipped); ``"clip"``: projected.
    """
    out = trial.copy()
    low, high = out < xl, out > xu
    bad = low | high
    if method == "midpoint":
        if parent is None:
            raise ValueError("bound_handling 'midpoint' needs the parent vectors")
        out = np.where(low, (parent + xl) / 2, out)
        out = np.where(high, (parent + xu) / 2, out)
    elif method == "reinitialize":
        redraw = xl + rng.random(out.shape) * (xu - xl)
        out[bad] = redraw[bad]
    elif method == "reflect":
        out = np.where(low, 2 * xl - out, out)
        out = np.where(high, 2 * xu - out, out)
        out = np.clip(out, xl, xu)
    elif method == "clip":
        out = np.clip(out, xl, xu)
    else:
        raise ValueError(f"bound_handling must be one of {BOUND_HANDLING}, got {method!r}")
    return out
