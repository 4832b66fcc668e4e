"""Optimisers that run on any pymoo problem: MOEED and its MODE baseline (seed 000), the hybrid
DE + SQP and DE alone (seed 001)."""

from mechatron.algorithms.dominance import Evaluation, best_index, constrained_dominates, evaluate
from mechatron.algorithms.hybrid import DE, HybridConfig, HybridDESQP, HybridEngine, HybridState
from mechatron.algorithms.moeed import MODE, MOEED, EmptyArchiveWarning, EngineState, MOEEDConfig, MOEEDEngine

from mechatron.algorithms.engine import ENGINES

ALGORITHMS = {name: spec.adapter for name, spec in ENGINES.items() if spec.adapter is not None}
"""Our algorithms as pymoo ``Algorithm`` classes by name (moeed, mode, de, hybrid), from the engines' table."""
SINGLE_OBJECTIVE = tuple(name for name, spec in ENGINES.items() if spec.single_objective)


def get_algorithm(name: str, **options):
    """An algorithm by name (case-insensitive: moeed, mode, de, hybrid), built with ``options``."""
    key = name.lower()
    if key not in ALGORITHMS:
        listed = sorted(ALGORITHMS, key=lambda k: (k in SINGLE_OBJECTIVE, k))  # seed 000's, then seed 001's
        raise ValueError(f"unknown algorithm {name!r}; valid names: {', '.join(listed)}")
    return ALGORITHMS[key](**options)


__all__ = ["DE", "MODE", "MOEED", "EmptyArchiveWarning", "EngineState", "Evaluation", "HybridConfig", "HybridDESQP", "HybridEngine",
           "HybridState", "MOEEDConfig", "MOEEDEngine", "SINGLE_OBJECTIVE", "best_index", "constrained_dominates",
           "evaluate", "get_algorithm"]
