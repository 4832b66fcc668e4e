"""What "equal" means for a float that went through compiled code on another CPU.

On one machine and build, every result of ours is reproducible bit for bit (a run and its resume,
the lane kernel and the one-design kernel, v1 and its cached copy): those tests compare bytes.
A fixture written on another CPU is another matter. Its last bits come from that CPU's libm
(glibc and numpy pick their ``sin``/``cos``/``exp`` code by instruction set: FMA, AVX2, AVX-512),
from numba's code generation for that CPU, and from how numpy's reductions are vectorised there;
a closed-loop simulation then carries a last-bit difference through thousands of steps and
amplifies it by its own sensitivity to rounding.

That sensitivity is measured here, not guessed: :func:`rounding_spread` runs the same computation
on inputs moved by about one unit in the last place (random signs, a few draws) and takes the
largest change of each output element. Two correct implementations whose arithmetic differs only
in rounding (another CPU, the numpy reference against the compiled kernel) differ by about that
spread: an error made once, at rounding level, grows along the trajectory as an input perturbation
of the same size does. :func:`assert_within_rounding` accepts ``FACTOR`` times the spread (the
spread is the largest of a few draws, an estimate of a distribution's width, not its bound) plus
``ULPS`` units of relative rounding for outputs the perturbation happens not to move.

Discrete outcomes (statuses, sample counts, violation counts, and the designs an optimiser chose)
are compared exactly: a rounding difference that flips one of them would be a real finding.
"""

from __future__ import annotations

import numpy as np

EPS = float(np.finfo(float).eps)
FACTOR = 16.0
ULPS = 16.0
DRAWS = 3


def perturb(x, rng: np.random.Generator) -> np.ndarray:
    """``x`` with each element moved by one relative rounding unit (``x * (1 +- eps)``), signs at random."""
    x = np.asarray(x, dtype=float)
    return x * (1.0 + rng.choice([-1.0, 1.0], size=x.shape) * EPS)


def spread_of(compute_moved, draws: int = DRAWS, seed: int = 0) -> dict:
    """Largest change of each float output when the inputs are moved by a rounding unit.

    ``compute_moved(rng)`` returns a dict of arrays computed on inputs moved with
    :func:`perturb` and ``rng``, or on the inputs as they are for ``rng=None``. Returns
    ``{name: spread}`` for the floating outputs, same shapes (``inf`` where an output is not
    finite in some draw but is in the nominal one).
    """
    rng = np.random.default_rng(seed)
    nominal = compute_moved(None)
    spread = {k: np.zeros(np.shape(v)) for k, v in nominal.items() if np.issubdtype(np.asarray(v).dtype, np.floating)}
    for _ in range(draws):
        moved = compute_moved(rng)
        for k in spread:
            a, b = np.asarray(nominal[k], dtype=float), np.asarray(moved[k], dtype=float)
            with np.errstate(invalid="ignore"):
                d = np.where(a == b, 0.0, np.abs(a - b))
            spread[k] = np.maximum(spread[k], np.nan_to_num(d, nan=np.inf))
    return spread


def rounding_spread(compute, inputs, draws: int = DRAWS, seed: int = 0) -> dict:
    """:func:`spread_of` for ``compute(*inputs)`` (a dict of arrays), every element of every input
    (a tuple of float arrays) moved by a rounding unit."""
    return spread_of(lambda rng: compute(*(x if rng is None else perturb(x, rng) for x in inputs)), draws, seed)


def assert_within_rounding(actual, expected, spread, name: str = "") -> None:
    """``|actual - expected| <= FACTOR * spread + ULPS * eps * |expected|`` element by element
    (equal non-finite values pass: a failed design's sentinel)."""
    actual, expected = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert actual.shape == expected.shape, f"{name}: shape {actual.shape} != {expected.shape}"
    same = (actual == expected) | (np.isnan(actual) & np.isnan(expected))
    with np.errstate(invalid="ignore"):
        allowed = FACTOR * np.asarray(spread, dtype=float) + ULPS * EPS * np.abs(expected)
        bad = ~same & ~(np.abs(actual - expected) <= allowed)
    if np.any(bad):
        k = np.flatnonzero(bad.ravel())[0]
        raise AssertionError(
            f"{name}: {int(bad.sum())} of {bad.size} elements differ by more than rounding allows; first at "
            f"flat index {k}: {actual.ravel()[k]!r} against {expected.ravel()[k]!r} (allowed "
            f"{allowed.ravel()[k]:.3g}, spread {np.asarray(spread, dtype=float).ravel()[k]:.3g})")
