"""Optimisers that run on any pymoo problem: MOEED and its MODE baseline (seed 000)."""

from mechatron.algorithms.dominance import Evaluation, constrained_dominates, evaluate
from mechatron.algorithms.moeed import MODE, MOEED, EmptyArchiveWarning, EngineState, MOEEDConfig, MOEEDEngine

ALGORITHMS = {"moeed": MOEED, "mode": MODE}


def get_algorithm(name: str, **options):
    """``MOEED`` or ``MODE`` by name (case-insensitive), built with ``options``."""
    key = name.lower()
    if key not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {name!r}; valid names: {', '.join(sorted(ALGORITHMS))}")
    return ALGORITHMS[key](**options)


__all__ = ["MODE", "MOEED", "EmptyArchiveWarning", "EngineState", "Evaluation", "MOEEDConfig", "MOEEDEngine", "constrained_dominates",
           "evaluate", "get_algorithm"]
