"""Co-design problems in the pymoo ``Problem`` convention, registered by name.

>>> from mechatron.problems import get_problem
>>> problem = get_problem("serial-parallel-3dof", variant="corrected")
"""

from __future__ import annotations

from typing import Callable

from mechatron.problems.base import CoDesignProblem, SimulationResult
from mechatron.simulation import ClosedLoop, name_closed_loop

_REGISTRY: dict[str, Callable[..., CoDesignProblem]] = {}


def register_problem(name: str, factory: Callable[..., CoDesignProblem]) -> None:
    """Register ``factory(**options)`` under ``name`` (a user's own study case, say)."""
    _REGISTRY[name] = factory


def problem_names() -> list[str]:
    """Names accepted by :func:`get_problem`."""
    return sorted(_REGISTRY)


def get_problem(name: str, **options) -> CoDesignProblem:
    """The problem registered as ``name``, built with ``options`` (e.g. ``variant``, ``executor``)."""
    if name not in _REGISTRY:
        raise ValueError(f"unknown problem {name!r}; valid names: {', '.join(problem_names())}")
    problem = _REGISTRY[name](**options)
    loop = getattr(problem, "closed_loop", None)
    if isinstance(loop, ClosedLoop):
        name_closed_loop(loop, name)  # its first compile is announced as "the <name> kernel"
    return problem


def _serial_parallel_3dof(**options):
    from mechatron.problems.serial_parallel_3dof import SerialParallel3DOF

    return SerialParallel3DOF(**options)


def _five_bar(**options):
    from mechatron.problems.five_bar import FiveBar

    return FiveBar(**options)


def _planar_rr(**options):
    from mechatron.problems.planar_rr import PlanarRR

    return PlanarRR(**options)


def _cart_pole(**options):
    from mechatron.problems.cart_pole import CartPole

    return CartPole(**options)


register_problem("serial-parallel-3dof", _serial_parallel_3dof)
register_problem("five-bar", _five_bar)
register_problem("planar-rr", _planar_rr)
register_problem("cart-pole", _cart_pole)

__all__ = ["CoDesignProblem", "SimulationResult", "get_problem", "problem_names", "register_problem"]
