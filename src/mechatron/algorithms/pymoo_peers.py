"""pymoo's reference-direction algorithms (C-TAEA, NSGA-III, MOEA/D) as ``compare`` peers.

They need reference directions, which depend on the number of objectives ``m``; they are
chosen here from ``m`` and the run's ``pop_size`` (default 100): Das and Dennis's
simplex lattice with the most partitions ``p`` whose ``C(p + m - 1, m - 1)`` directions do
not exceed ``pop_size`` (2 objectives, 100: 100 directions; 3 objectives, 100: p = 12, 91
directions; 5 objectives, 100: p = 4, 70 directions), the rule of the NSGA-III paper
(Deb and Jain 2014) and pymoo's examples. C-TAEA's and MOEA/D's population is one member
per direction (pymoo's rule); NSGA-III keeps ``pop_size`` (at least the directions).

Where they apply: all three need ``m >= 2``; pymoo's MOEA/D handles no constraints (its
``_setup`` asserts so), so it is refused on a constrained problem (C-TAEA, made for
constrained problems, and NSGA-III rank by constraint violation). MOEA/D is pymoo's
``ParallelMOEAD``: the same neighbourhood mating and replacement with a generation of
``pop_size`` offspring evaluated together (pymoo's loop-wise ``MOEAD`` keeps a Python
generator, which cannot be checkpointed). C-TAEA's and NSGA-III's tournaments are pymoo's
own comparisons through the module-level :func:`ctaea_comparison` and
:func:`nsga3_comparison` (pymoo wraps its functions in a closure that cannot be pickled), so
a run checkpoints and resumes bit for bit.
"""

from __future__ import annotations

from math import comb

import numpy as np

PEERS = {
    "ctaea": ("pymoo.algorithms.moo.ctaea", "CTAEA"),
    "nsga3": ("pymoo.algorithms.moo.nsga3", "NSGA3"),
    "moead": ("pymoo.algorithms.moo.moead", "ParallelMOEAD"),
}
"""Name -> (module, class) in pymoo of the reference-direction algorithms."""

PEER_OPTIONS = {
    "ctaea": ("pop_size",),
    "nsga3": ("pop_size", "n_offsprings"),
    "moead": ("pop_size", "n_neighbors", "prob_neighbor_mating"),
}
"""The options a run may set; ``pop_size`` sets the number of reference directions (module docstring)."""

UNCONSTRAINED_ONLY = ("moead",)

PEER_PICKLE_GLOBALS = frozenset({
    "pymoo.algorithms.moo.ctaea.CTAEA", "pymoo.algorithms.moo.ctaea.CADASurvival",
    "pymoo.algorithms.moo.ctaea.RestrictedMating",
    "pymoo.algorithms.moo.nsga3.NSGA3", "pymoo.algorithms.moo.nsga3.ReferenceDirectionSurvival",
    "pymoo.algorithms.moo.nsga3.HyperplaneNormalization",
    "pymoo.algorithms.moo.moead.ParallelMOEAD", "pymoo.algorithms.moo.moead.NeighborhoodSelection",
    "pymoo.decomposition.tchebicheff.Tchebicheff", "pymoo.decomposition.pbi.PBI", "pymoo.decomposition.asf.ASF",
    "pymoo.core.duplicate.NoDuplicateElimination",
    "pymoo.functions.compiled.calc_perpendicular_distance.calc_perpendicular_distance",
    "pymoo.functions.standard.calc_perpendicular_distance.calc_perpendicular_distance",
    "mechatron.algorithms.pymoo_peers.ctaea_comparison", "mechatron.algorithms.pymoo_peers.nsga3_comparison",
})
"""The pymoo classes and functions a set-up peer refers to besides those NSGA-II needs (for an
allow-listing unpickler; ``tests/test_compare.py`` records them)."""


def reference_directions(n_obj: int, pop_size: int) -> np.ndarray:
    """Das-Dennis directions (n, n_obj), ``n <= pop_size`` the most a lattice gives (module docstring).

    ValueError for ``n_obj < 2`` or ``pop_size < n_obj`` (fewer directions than the corners)."""
    from pymoo.util.ref_dirs import get_reference_directions

    if isinstance(n_obj, bool) or not isinstance(n_obj, (int, np.integer)) or n_obj < 2:
        raise ValueError(f"reference directions need n_obj >= 2, got {n_obj!r}")
    if isinstance(pop_size, bool) or not isinstance(pop_size, (int, np.integer)) or pop_size < n_obj:
        raise ValueError(f"pop_size must be an integer >= n_obj = {n_obj} (one direction per objective at least), "
                         f"got {pop_size!r}")
    partitions = 1
    while comb(partitions + 1 + n_obj - 1, n_obj - 1) <= pop_size:
        partitions += 1
    return get_reference_directions("das-dennis", int(n_obj), n_partitions=partitions)


def check_applies(name: str, problem, options: dict | None = None) -> None:
    """ValueError (naming ``algorithm`` or ``pop_size``) if the peer ``name`` with ``options`` cannot run
    on ``problem``."""
    n_obj = int(problem.n_obj)
    if n_obj < 2:
        raise ValueError(f"algorithm: {name} needs two or more objectives (reference directions); the problem "
                         f"has {n_obj}")
    n_constr = int(getattr(problem, "n_ieq_constr", 0)) + int(getattr(problem, "n_eq_constr", 0))
    if name in UNCONSTRAINED_ONLY and n_constr:
        raise ValueError(f"algorithm: pymoo's {name} handles no constraints and the problem has {n_constr}; "
                         f"use ctaea or nsga3 (they rank by constraint violation)")
    reference_directions(n_obj, (options or {}).get("pop_size", 100))


def ctaea_comparison(pop, P, random_state=None, **kwargs):
    """pymoo's C-TAEA tournament (``comp_by_cv_dom_then_random``), picklable by reference."""
    from pymoo.algorithms.moo.ctaea import comp_by_cv_dom_then_random

    return comp_by_cv_dom_then_random(pop, P, random_state=random_state, **kwargs)


def nsga3_comparison(pop, P, random_state=None, **kwargs):
    """pymoo's NSGA-III tournament (``comp_by_cv_then_random``), picklable by reference."""
    from pymoo.algorithms.moo.nsga3 import comp_by_cv_then_random

    return comp_by_cv_then_random(pop, P, random_state=random_state, **kwargs)


def build_peer(cls, name: str, options: dict, n_obj: int):
    """A fresh (not set-up) ``cls`` for the peer ``name`` with its directions for ``n_obj`` objectives."""
    from pymoo.algorithms.moo.ctaea import RestrictedMating
    from pymoo.operators.selection.tournament import TournamentSelection

    options = dict(options)
    pop_size = options.pop("pop_size", 100)
    ref_dirs = reference_directions(n_obj, pop_size)
    if name == "nsga3":
        return cls(ref_dirs=ref_dirs, pop_size=pop_size, selection=TournamentSelection(func_comp=nsga3_comparison),
                   **options)
    if name == "ctaea":
        return cls(ref_dirs=ref_dirs, selection=RestrictedMating(func_comp=ctaea_comparison), **options)
    return cls(ref_dirs=ref_dirs, **options)
