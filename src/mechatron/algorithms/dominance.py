"""One constraint convention and one constrained-dominance rule for every algorithm.

An :class:`Evaluation` holds, per design, the objectives and the three ranking keys of
seed 000 Def. 2.7 extended with the failed tier (SPEC section 2):

1. both feasible: Pareto dominance of the objectives;
2. feasible beats infeasible and failed; infeasible beats failed;
3. both infeasible: fewer violated constraints wins; equal counts: smaller constraint
   distance ``zeta`` wins;
4. both failed: a fair coin (seed 001 section 3.1), drawn from the caller's generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mechatron.statedata import array_field

FEASIBLE, INFEASIBLE, FAILED = 0, 1, 2


@dataclass
class Evaluation:
    """Objectives and ranking keys of N designs (batch axis first).

    F (N, n_obj) finite where not failed; violation_count (N,) int; constraint_distance
    (N,) float; tier (N,) int: 0 feasible, 1 infeasible, 2 failed.
    """

    F: np.ndarray
    violation_count: np.ndarray
    constraint_distance: np.ndarray
    tier: np.ndarray

    def __len__(self) -> int:
        return len(self.tier)

    def to_data(self) -> dict:
        """The four arrays, for :mod:`mechatron.statedata` (the inverse of :meth:`from_data`)."""
        return {"F": self.F, "violation_count": self.violation_count,
                "constraint_distance": self.constraint_distance, "tier": self.tier}

    @classmethod
    def from_data(cls, data: dict, where: str = "evaluation") -> "Evaluation":
        """An Evaluation from :meth:`to_data`'s dict, its shapes checked (``DataError`` naming ``where``)."""
        F = array_field(data, "F", where, 2)
        n = (len(F),)
        return cls(F, array_field(data, "violation_count", where, 1, "i", n),
                   array_field(data, "constraint_distance", where, 1, "f", n), array_field(data, "tier", where, 1, "i", n))

    def take(self, index) -> "Evaluation":
        return Evaluation(self.F[index], self.violation_count[index], self.constraint_distance[index],
                          self.tier[index])

    def where(self, mask, other: "Evaluation") -> "Evaluation":
        """Rows of ``self`` where ``mask`` (N,) bool, else of ``other`` (the same length)."""
        return Evaluation(*(np.where(mask[:, None] if v.ndim == 2 else mask, v, w) for v, w in
                            ((self.F, other.F), (self.violation_count, other.violation_count),
                             (self.constraint_distance, other.constraint_distance), (self.tier, other.tier))))

    @staticmethod
    def concatenate(parts: list["Evaluation"]) -> "Evaluation":
        return Evaluation(*(np.concatenate([getattr(p, k) for p in parts]) for k in
                            ("F", "violation_count", "constraint_distance", "tier")))

    @classmethod
    def from_constraints(cls, F, G=None, H=None, equality_tolerance: float = 1e-4) -> "Evaluation":
        """From pymoo's ``F``, ``G`` (<= 0 feasible) and ``H`` (== 0): counts and summed violations.

        Rows with a non-finite objective or constraint are *failed*.
        """
        F = np.asarray(F, dtype=float)
        n = len(F)
        parts = []
        if G is not None and np.size(G):
            parts.append(np.maximum(0.0, np.asarray(G, dtype=float).reshape(n, -1)))
        if H is not None and np.size(H):
            h = np.abs(np.asarray(H, dtype=float).reshape(n, -1))
            parts.append(np.where(h > equality_tolerance, h, 0.0))
        violation = np.concatenate(parts, axis=1) if parts else np.zeros((n, 0))
        with np.errstate(invalid="ignore"):
            failed = ~np.all(np.isfinite(F), axis=1) | ~np.all(np.isfinite(violation), axis=1)
            count = (violation > 0).sum(axis=1)
            distance = np.where(failed, np.inf, np.nan_to_num(violation, posinf=0.0).sum(axis=1))
        tier = np.where(failed, FAILED, np.where(count > 0, INFEASIBLE, FEASIBLE))
        return cls(np.where(failed[:, None], np.inf, F), count, distance, tier)


def evaluate(problem, X) -> Evaluation:
    """Evaluate designs ``X`` (N, n_var) on any pymoo problem.

    A :class:`mechatron.problems.CoDesignProblem` supplies its own violation counts,
    constraint distances and failed tier; any other problem is ranked from its ``G``/``H``.
    """
    from mechatron.problems.base import CoDesignProblem

    if isinstance(problem, CoDesignProblem):
        r = problem.simulate(X)
        return Evaluation(r.objectives, r.violation_count, r.constraint_distance, r.tier)
    out = problem.evaluate(np.asarray(X, dtype=float), return_values_of=["F", "G", "H"], return_as_dictionary=True)
    return Evaluation.from_constraints(out["F"], out.get("G"), out.get("H"))


def pareto_dominates(A, B) -> np.ndarray:
    """Row-wise Pareto dominance of ``A`` (N, m) over ``B`` (N, m) for minimisation: (N,) bool."""
    return np.all(A <= B, axis=1) & np.any(A < B, axis=1)


def constrained_dominates(a: Evaluation, b: Evaluation, rng: np.random.Generator) -> np.ndarray:
    """Row-wise constrained dominance ``a[i] [<=] b[i]`` (module docstring): (N,) bool.

    ``rng`` draws the coin for pairs where both designs failed.
    """
    both_feasible = (a.tier == FEASIBLE) & (b.tier == FEASIBLE)
    both_infeasible = (a.tier == INFEASIBLE) & (b.tier == INFEASIBLE)
    both_failed = (a.tier == FAILED) & (b.tier == FAILED)
    fewer = a.violation_count < b.violation_count
    closer = (a.violation_count == b.violation_count) & (a.constraint_distance < b.constraint_distance)
    coin = rng.random(len(a)) < 0.5
    return (
        (both_feasible & pareto_dominates(a.F, b.F))
        | (a.tier < b.tier)
        | (both_infeasible & (fewer | closer))
        | (both_failed & coin)
    )


def epsilon_relaxed(evaluation: Evaluation, epsilon: float | None) -> Evaluation:
    """``evaluation`` as the epsilon-level comparison sees it (Takahama and Sakai): an infeasible design
    with finite objectives and constraint distance at most ``epsilon`` ranks as feasible (tier 0,
    no violations); the others unchanged. ``epsilon`` None or no such design: ``evaluation`` itself."""
    if epsilon is None:
        return evaluation
    relax = ((evaluation.tier == INFEASIBLE) & (evaluation.constraint_distance <= epsilon)
             & np.all(np.isfinite(evaluation.F), axis=1))
    if not relax.any():
        return evaluation
    return Evaluation(evaluation.F, np.where(relax, 0, evaluation.violation_count),
                      np.where(relax, 0.0, evaluation.constraint_distance), np.where(relax, FEASIBLE, evaluation.tier))


def initial_epsilon(evaluation: Evaluation, theta: float = 0.2) -> float:
    """epsilon(0) of the level schedule: the constraint distance at the ``theta`` quantile (the
    ``floor(theta n)``-th smallest, 0-based) of the designs that did not fail; 0 if all failed."""
    distance = np.sort(np.where(evaluation.tier == FEASIBLE, 0.0, evaluation.constraint_distance)
                       [evaluation.tier != FAILED])
    return float(distance[int(theta * len(distance))]) if len(distance) else 0.0


def best_index(evaluation: Evaluation) -> int:
    """Index of the best design of a single-objective batch (Mezura-Montes and Coello Coello 2005).

    The feasible design of least ``F[:, 0]`` if any; else the infeasible one with the fewest
    violated constraints, then the smallest constraint distance; failed designs last. Ties
    go to the lowest index. ValueError for an empty batch.
    """
    if len(evaluation) == 0:
        raise ValueError("best_index of an empty batch")
    tier = evaluation.tier
    infeasible = tier == INFEASIBLE
    J = np.where(tier == FEASIBLE, evaluation.F[:, 0], 0.0)
    count = np.where(infeasible, evaluation.violation_count, 0)
    distance = np.where(infeasible, evaluation.constraint_distance, 0.0)
    return int(np.lexsort((np.arange(len(tier)), J, distance, count, tier))[0])


def population_evaluation(pop, ranked: bool) -> Evaluation:
    """The :class:`Evaluation` of a pymoo population: from its ranking keys (``ranked``, a
    :class:`mechatron.problems.CoDesignProblem` evaluated them) or from its ``F``/``G``/``H``."""
    if ranked:
        return Evaluation(pop.get("F"), pop.get("violation_count").astype(int), pop.get("constraint_distance"),
                          pop.get("tier").astype(int))
    return Evaluation.from_constraints(pop.get("F"), pop.get("G"), pop.get("H"))


def crowded_survivors(evaluation: Evaluation, k: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (k,) of the ``k`` best of a pool under constrained dominance with crowding (GDE3's survival).

    Feasible designs first, by non-dominated front; the front that does not fit whole loses,
    one at a time, its member of least crowding distance (recomputed after each removal; a
    front's end points stay). Then infeasible designs by fewer violated constraints, then
    smaller constraint distance; failed designs last, in an order drawn from ``rng``.
    ValueError if the pool has fewer than ``k`` designs.
    """
    from pymoo.util.nds.non_dominated_sorting import NonDominatedSorting

    from mechatron.algorithms.archive import crowding_distance

    if not 0 <= k <= len(evaluation):
        raise ValueError(f"k must be in [0, {len(evaluation)}] (the pool size), got {k}")
    tier = evaluation.tier
    chosen: list[np.ndarray] = []
    feasible = np.flatnonzero(tier == FEASIBLE)
    room = k
    if len(feasible) and room:
        for front in NonDominatedSorting().do(evaluation.F[feasible]):
            members = feasible[front]
            if len(members) > room:
                members = members.copy()
                while len(members) > room:
                    members = np.delete(members, int(np.argmin(crowding_distance(evaluation.F[members]))))
            chosen.append(members)
            room -= len(members)
            if room == 0:
                break
    if room:
        rest = np.flatnonzero(tier != FEASIBLE)
        order = np.lexsort((rng.random(len(rest)), evaluation.constraint_distance[rest],
                            evaluation.violation_count[rest], tier[rest]))
        chosen.append(rest[order[:room]])
    return np.concatenate(chosen) if chosen else np.empty(0, dtype=np.int64)
