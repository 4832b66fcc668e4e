"""Performance metrics for minimisation Pareto fronts.

All functions take objective arrays ``F`` of shape ``(n, m)`` (``n`` points,
``m`` objectives, every objective minimised).  A 1-D array of shape ``(m,)``
is accepted as a single point wherever a front is expected.  The core is
numpy only; hypervolume and non-dominance use ``moocore`` (with pymoo /
numpy fallbacks) and the IGD family uses pymoo's indicators.

Conventions for degenerate input (documented per function):

* empty fronts (``n == 0``) never raise: counts are ``0``, hypervolume is
  ``0.0``, spacing and distance-to-origin are ``nan``, IGD / IGD+ are
  ``inf``;
* rows containing NaN (e.g. failed evaluations) are never non-dominated and
  never dominate anything; ``inf`` is an ordinary (worst) value.

Metrics from the paper
----------------------
* :func:`filtered_front` -- "the five fronts given in each run per experiment
  are filtered into a single front" (Table 4 / Fig. 3).
* :func:`spacing` -- Schott's spacing with L1 nearest-neighbour distances.
* :func:`distance_to_origin` -- eq. (24), on objectives normalised by
  :func:`common_scale`.
* :func:`dominated_count` -- "all MODE solutions are dominated by MOEED's"
  is ``dominated_count(moeed, mode) == len(mode)``.
"""

from __future__ import annotations

import numpy as np

try:  # maintained C implementation of non-dominance and hypervolume
    import moocore as _moocore
except ImportError:  # pragma: no cover - exercised only without moocore
    _moocore = None

__all__ = [
    "non_dominated",
    "filtered_front",
    "spacing",
    "common_scale",
    "distance_to_origin",
    "hypervolume",
    "igd",
    "igd_plus",
    "dominated_count",
]

# Upper bound on the number of float elements of one pairwise-comparison block.
_BLOCK_ELEMENTS = 2**22


def _as_front(F, m: int | None = None, name: str = "F") -> np.ndarray:
    """Return ``F`` as a float array of shape ``(n, m)``.

    A 1-D array of shape ``(m,)`` is one point; an empty input (``[]``,
    shape ``(0,)``) becomes shape ``(0, m)`` (``(0, 0)`` if ``m`` unknown).
    """
    A = np.asarray(F, dtype=float)
    if A.ndim == 1:
        A = A.reshape(0, m or 0) if A.size == 0 else A[None, :]
    if A.ndim != 2:
        raise ValueError(f"{name} must have shape (n, m), got {A.shape}")
    if A.shape[0] == 0 and m:
        A = np.empty((0, m))
    if m is not None and A.shape[1] != m and A.shape[0] > 0:
        raise ValueError(f"{name} has {A.shape[1]} objectives, expected {m}")
    return A


def _block_size(n_other: int, m: int) -> int:
    return max(1, _BLOCK_ELEMENTS // max(1, n_other * max(m, 1)))


def _pairwise_le_lt(A: np.ndarray, B: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For ``A`` (n_a, m) and ``B`` (b, m) return bool arrays (b, n_a).

    ``le[i, j] = all(A[j] <= B[i])`` and ``lt[i, j] = any(A[j] < B[i])``, so
    ``le & lt`` means ``A[j]`` Pareto-dominates ``B[i]``.
    """
    le = np.ones((B.shape[0], A.shape[0]), dtype=bool)
    lt = np.zeros((B.shape[0], A.shape[0]), dtype=bool)
    for k in range(A.shape[1]):
        a = A[None, :, k]
        b = B[:, k, None]
        le &= a <= b
        lt |= a < b
    return le, lt


def _non_dominated_numpy(F: np.ndarray) -> np.ndarray:
    """Blocked O(n^2 m) reference implementation of :func:`non_dominated`.

    ``F`` must be NaN-free, shape ``(n, m)``.  Returns a bool mask ``(n,)``.
    """
    n, m = F.shape
    mask = np.ones(n, dtype=bool)
    bs = _block_size(n, m)
    idx = np.arange(n)
    for s in range(0, n, bs):
        le, lt = _pairwise_le_lt(F, F[s : s + bs])  # (b, n): F_j <= / < B_i
        dominated = (le & lt).any(axis=1)
        # duplicates: an equal row with a smaller index removes this one
        eq = le & ~lt
        earlier = idx[None, :] < idx[s : s + bs, None]
        duplicate = (eq & earlier).any(axis=1)
        mask[s : s + bs] = ~(dominated | duplicate)
    return mask


def non_dominated(F) -> np.ndarray:
    """Mask of the Pareto non-dominated points of a minimisation front.

    A point is kept when no other point weakly Pareto-dominates it (``<=`` in
    every objective and ``<`` in at least one).  Of several identical
    non-dominated points only the first occurrence (lowest row index) is kept.
    Rows containing NaN are never kept and do not dominate other rows.

    Uses ``moocore.is_nondominated(F, keep_weakly=False)`` (O(n log n) for
    m <= 3) when available, a blocked vectorised numpy comparison otherwise.

    Parameters
    ----------
    F : array_like, shape (n, m)
        Objective values (minimised).  A shape ``(m,)`` array is one point.

    Returns
    -------
    mask : ndarray of bool, shape (n,)
        ``True`` for the kept non-dominated points.  Empty input gives an
        empty mask.
    """
    F = _as_front(F)
    n = F.shape[0]
    mask = np.zeros(n, dtype=bool)
    if n == 0:
        return mask
    valid = ~np.isnan(F).any(axis=1)
    G = F[valid]
    if G.shape[0] == 0:
        return mask
    if _moocore is not None:
        sub = np.asarray(_moocore.is_nondominated(G, keep_weakly=False), dtype=bool)
    else:  # pragma: no cover
        sub = _non_dominated_numpy(G)
    mask[valid] = sub
    return mask


def filtered_front(*fronts, return_index: bool = False):
    """Non-dominated union of several fronts ("filtered into a single front").

    The fronts are stacked in the given order and :func:`non_dominated` is
    applied to the union, so a point present in several fronts is kept once,
    from the first front (and row) that contains it.

    Parameters
    ----------
    *fronts : array_like, each shape (n_k, m)
        Fronts to merge, e.g. the five fronts of the runs of one experiment.
        Empty fronts are allowed.
    return_index : bool, default False
        Also return where each kept point came from.

    Returns
    -------
    front : ndarray, shape (k, m)
        The filtered front, rows in stacking order (front 0 first).  Shape
        ``(0, m)`` if every front is empty (``(0, 0)`` if ``m`` is unknown).
    index : ndarray of int, shape (k, 2)
        Only with ``return_index=True``: ``index[i] = (run, row)`` such that
        ``front[i] == fronts[run][row]``.
    """
    if not fronts:
        raise ValueError("filtered_front needs at least one front")
    arrays = [_as_front(f, name=f"fronts[{k}]") for k, f in enumerate(fronts)]
    widths = {a.shape[1] for a in arrays if a.shape[0] > 0}
    if len(widths) > 1:
        raise ValueError(f"fronts have different numbers of objectives: {sorted(widths)}")
    m = widths.pop() if widths else max(a.shape[1] for a in arrays)
    arrays = [a.reshape(0, m) if a.shape[0] == 0 else a for a in arrays]
    U = np.concatenate(arrays, axis=0)
    run = np.concatenate([np.full(a.shape[0], k, dtype=int) for k, a in enumerate(arrays)])
    row = np.concatenate([np.arange(a.shape[0], dtype=int) for a in arrays])
    mask = non_dominated(U)
    front = U[mask]
    if return_index:
        return front, np.stack([run[mask], row[mask]], axis=1).reshape(-1, 2)
    return front


def spacing(F) -> float:
    """Schott's spacing metric with L1 nearest-neighbour distances.

    .. math::

        d_i = \\min_{j \\ne i} \\sum_{k=1}^{m} |f_k^i - f_k^j|, \\qquad
        S = \\sqrt{\\frac{1}{n-1} \\sum_{i=1}^{n} (\\bar d - d_i)^2}

    computed on the raw (unnormalised) objectives.  Note that ``d_i`` is the
    plain L1 distance; no square root is taken of it (some libraries do).
    ``S == 0`` for evenly spaced points.

    Parameters
    ----------
    F : array_like, shape (n, m)
        Objective values.

    Returns
    -------
    S : float
        The spacing; ``nan`` when ``n < 2`` (nearest neighbour undefined).
    """
    F = _as_front(F)
    n, m = F.shape
    if n < 2:
        return float("nan")
    d = np.empty(n)
    bs = _block_size(n, m)
    for s in range(0, n, bs):
        B = F[s : s + bs]
        D = np.abs(B[:, 0, None] - F[None, :, 0])  # (b, n) L1 distances
        for k in range(1, m):
            D += np.abs(B[:, k, None] - F[None, :, k])
        D[np.arange(D.shape[0]), np.arange(s, s + D.shape[0])] = np.inf
        d[s : s + bs] = D.min(axis=1)
    return float(np.sqrt(np.sum((d.mean() - d) ** 2) / (n - 1)))


def common_scale(*fronts) -> np.ndarray:
    """Column-wise maximum of the union of fronts: the eq. (24) normaliser.

    "Each objective is divided by the largest value of that objective over
    all fronts being compared."

    Parameters
    ----------
    *fronts : array_like, each shape (n_k, m)
        The fronts being compared (empty fronts are ignored).

    Returns
    -------
    scale : ndarray, shape (m,)
        ``max`` over all rows of all fronts, per objective (NaN ignored).

    Raises
    ------
    ValueError
        If no front has any point.
    """
    arrays = [_as_front(f) for f in fronts]
    arrays = [a for a in arrays if a.shape[0] > 0]
    if not arrays:
        raise ValueError("common_scale needs at least one non-empty front")
    return np.nanmax(np.concatenate(arrays, axis=0), axis=0)


def distance_to_origin(F, scale) -> float:
    """Mean distance of the normalised front to the origin, paper eq. (24).

    .. math::

        D = \\frac{1}{n} \\sum_{i=1}^{n}
            \\sqrt{\\Big(\\frac{J_1^i}{s_1}\\Big)^2 + \\Big(\\frac{J_2^i}{s_2}\\Big)^2}

    i.e. the mean Euclidean norm of the scaled points (generalised to ``m``
    objectives).  The paper prints eq. (24) as
    :math:`\\sum_i \\sqrt{(dJ_1^2 + dJ_2^2)/n^2}`, which is the same quantity
    because :math:`\\sqrt{x/n^2} = \\sqrt{x}/n`.  Smaller is better.

    Parameters
    ----------
    F : array_like, shape (n, m)
        Objective values.
    scale : array_like, shape (m,)
        Positive per-objective normaliser, normally
        ``common_scale(*all_fronts_compared)``.

    Returns
    -------
    D : float
        ``nan`` for an empty front.
    """
    scale = np.asarray(scale, dtype=float).reshape(-1)
    F = _as_front(F, m=scale.size)
    if F.shape[1] != scale.size:
        raise ValueError(f"scale has shape {scale.shape}, expected ({F.shape[1]},)")
    if np.any(~(scale > 0)):
        raise ValueError("scale must be strictly positive in every objective")
    if F.shape[0] == 0:
        return float("nan")
    return float(np.mean(np.linalg.norm(F / scale, axis=1)))


def hypervolume(F, reference_point) -> float:
    """Hypervolume dominated by a front and bounded by a reference point.

    Points that do not strictly dominate the reference point (``F_i < r`` in
    every objective) bound no volume and are removed before the computation,
    as are NaN rows.  Uses ``moocore.hypervolume`` (pymoo's ``HV`` if moocore
    is missing).

    Parameters
    ----------
    F : array_like, shape (n, m)
        Objective values (minimised).
    reference_point : array_like, shape (m,)
        Reference (anti-ideal) point.

    Returns
    -------
    hv : float
        ``0.0`` for an empty front or when no point dominates the reference.
    """
    r = np.asarray(reference_point, dtype=float).reshape(-1)
    F = _as_front(F, m=r.size)
    if F.shape[1] != r.size:
        raise ValueError(f"reference_point has shape {r.shape}, expected ({F.shape[1]},)")
    F = F[(F < r).all(axis=1)]  # also drops NaN rows
    if F.shape[0] == 0:
        return 0.0
    if _moocore is not None:
        return float(_moocore.hypervolume(F, ref=r))
    from pymoo.indicators.hv import HV  # pragma: no cover

    return float(HV(ref_point=r)(F))  # pragma: no cover


def _reference(reference_front) -> np.ndarray:
    R = _as_front(reference_front, name="reference_front")
    if R.shape[0] == 0:
        raise ValueError("reference_front must contain at least one point")
    return R


def igd(F, reference_front, **kwargs) -> float:
    """Inverted generational distance (pymoo ``IGD``).

    Mean, over the reference points, of the Euclidean distance to the
    nearest point of ``F``.

    Parameters
    ----------
    F : array_like, shape (n, m)
        Approximation front.
    reference_front : array_like, shape (r, m)
        Reference (true or best-known) front; must be non-empty.
    **kwargs
        Passed to ``pymoo.indicators.igd.IGD`` (e.g. ``zero_to_one=True``).

    Returns
    -------
    value : float
        ``inf`` for an empty ``F`` (the nearest point is infinitely far).
    """
    from pymoo.indicators.igd import IGD

    R = _reference(reference_front)
    F = _as_front(F, m=R.shape[1])
    if F.shape[0] == 0:
        return float("inf")
    return float(IGD(R, **kwargs)(F))


def igd_plus(F, reference_front, **kwargs) -> float:
    """Inverted generational distance plus (pymoo ``IGDPlus``).

    Like :func:`igd` with the dominance-compliant distance
    ``sqrt(sum_k max(f_k - z_k, 0)^2)`` from reference point ``z``.

    Parameters
    ----------
    F : array_like, shape (n, m)
        Approximation front.
    reference_front : array_like, shape (r, m)
        Reference front; must be non-empty.
    **kwargs
        Passed to ``pymoo.indicators.igd_plus.IGDPlus``.

    Returns
    -------
    value : float
        ``inf`` for an empty ``F``.
    """
    from pymoo.indicators.igd_plus import IGDPlus

    R = _reference(reference_front)
    F = _as_front(F, m=R.shape[1])
    if F.shape[0] == 0:
        return float("inf")
    return float(IGDPlus(R, **kwargs)(F))


def dominated_count(A, B) -> int:
    """Number of points of ``B`` dominated by at least one point of ``A``.

    Dominance is weak Pareto dominance for minimisation: ``a`` dominates
    ``b`` when ``a <= b`` in every objective and ``a < b`` in at least one.
    Equal points do not dominate each other.  NaN rows dominate nothing and
    are never dominated.  "All MODE solutions are dominated by MOEED's" is
    ``dominated_count(moeed, mode) == len(mode)``.

    Parameters
    ----------
    A : array_like, shape (n_a, m)
        Dominating candidate set.
    B : array_like, shape (n_b, m)
        Set whose dominated points are counted (duplicates counted each).

    Returns
    -------
    count : int
        In ``[0, n_b]``; ``0`` if either set is empty.
    """
    A = _as_front(A, name="A")
    B = _as_front(B, name="B")
    if A.shape[0] == 0 or B.shape[0] == 0:
        return 0
    if A.shape[1] != B.shape[1]:
        raise ValueError(f"A has {A.shape[1]} objectives, B has {B.shape[1]}")
    A = A[~np.isnan(A).any(axis=1)]
    if A.shape[0] == 0:
        return 0
    m = A.shape[1]
    count = 0
    bs = _block_size(A.shape[0], m)
    for s in range(0, B.shape[0], bs):
        le, lt = _pairwise_le_lt(A, B[s : s + bs])  # (b, n_a)
        count += int((le & lt).any(axis=1).sum())
    return count
