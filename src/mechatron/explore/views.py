"""The design cards' views: plain data (lists and arrays), drawn by :mod:`mechatron.explore.figures`.

A view is ``{"kind": "lines", "title", "xlabel", "ylabel", "equal" (bool: same scale on both
axes), "series": [{"name", "x", "y", "dash", "fill", "points" (bools: dashed, filled outline,
markers only)}], "hlines": [{"y", "name"}]}`` (:func:`lines_view`) or ``{"kind": "table", "title",
"columns", "rows"}``.

:func:`card_views` gives a design's views: the problem's own ``card_views(x, result, i)`` method
where it has one (the hook for a user's problem), else the function registered for its class
(:data:`CARD_VIEWS`, :func:`register_card_views`: the five-bar's and the cart-pole's below), else
:func:`default_views`. The problems themselves hold no view code (issue 22: explorer concerns
live in the explorer's room).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mechatron.problems.base import CoDesignProblem, SimulationResult
from mechatron.problems.cart_pole import CartPole
from mechatron.problems.five_bar import FiveBar

def _label(labels, k: int) -> str:
    if labels is not None and k < len(labels):
        name, unit = labels[k]
        return f"{name} ({unit})" if unit else str(name)
    return f"y{k + 1}"


def lines_view(title: str, xlabel: str, ylabel: str, series: list, *, equal: bool = False,
               hlines: list | None = None) -> dict:
    """A ``"lines"`` card view (see :func:`card_views`); ``series`` items are
    ``(name, x, y)`` or ``(name, x, y, {"dash": True, "fill": True, "points": True})``."""
    out = []
    for item in series:
        name, xs, ys, style = (*item, {})[:4]
        out.append({"name": str(name), "x": np.asarray(xs, dtype=float), "y": np.asarray(ys, dtype=float),
                    "dash": bool(style.get("dash", False)), "fill": bool(style.get("fill", False)),
                    "points": bool(style.get("points", False))})
    return {"kind": "lines", "title": title, "xlabel": xlabel, "ylabel": ylabel, "equal": bool(equal),
            "series": out, "hlines": list(hlines or [])}


def card_path_views(problem: CoDesignProblem, result: SimulationResult, i: int = 0) -> list[dict]:
    """The controlled outputs against the reference: the plane of outputs 1-2 (one output: over
    time), then each further output over time."""
    t = np.asarray(result.time, dtype=float)
    y, r = np.asarray(result.path[i], dtype=float), np.asarray(result.reference[i], dtype=float)
    labels = problem.output_labels
    views = []
    if y.shape[1] >= 2:
        views.append(lines_view("path against the reference", _label(labels, 0), _label(labels, 1),
                                [("reference", r[:, 0], r[:, 1], {"dash": True}), ("path", y[:, 0], y[:, 1])],
                                equal=True))
        rest = range(2, y.shape[1])
    else:
        rest = range(y.shape[1])
    for k in rest:
        views.append(lines_view(f"{_label(labels, k)} over time", "time (s)", _label(labels, k),
                                [("reference", t, r[:, k], {"dash": True}), ("output", t, y[:, k])]))
    return views


def card_input_view(problem: CoDesignProblem, result: SimulationResult, i: int = 0) -> dict:
    """The inputs u_j(t) against their limits +-u_max (dashed lines)."""
    t = np.asarray(result.time, dtype=float)
    u = np.asarray(result.torque[i], dtype=float)
    limits = np.broadcast_to(np.asarray(problem.settings.input_limit, dtype=float), (u.shape[1],))
    hlines = []
    for value in sorted(set(float(v) for v in limits)):
        hlines += [{"y": value, "name": f"+{value:g} limit"}, {"y": -value, "name": f"-{value:g} limit"}]
    return lines_view("inputs against their limits", "time (s)", "input (N m)",
                      [(f"u{j + 1}", t, u[:, j]) for j in range(u.shape[1])], hlines=hlines)


def card_link_views(problem: CoDesignProblem, x) -> list[dict]:
    """The link outlines of ``problem.link_shapes`` (none if the problem has no such method),
    stacked top to bottom as in :func:`mechatron.geometry.stacked_outlines`."""
    shapes = getattr(problem, "link_shapes", None)
    if not callable(shapes):
        return []
    from mechatron.geometry import stacked_outlines

    series = []
    for k, (polygon, holes) in enumerate(stacked_outlines(shapes(np.atleast_2d(x)))):
        series.append((f"link {k + 1}", polygon[:, 0], polygon[:, 1], {"fill": True}))
        series.append((f"holes {k + 1}", holes[:, 0], holes[:, 1], {"points": True}))
    return [lines_view("link outlines (holes C at x = 0, B at x = a)", "x in the link frame (m)", "links (m)",
                       series, equal=True)]


def card_parameter_view(problem: CoDesignProblem, x) -> dict:
    """The physical parameters and gains (``problem.physical_parameters``), else the variables."""
    x = np.asarray(x, dtype=float).reshape(-1)
    physical = getattr(problem, "physical_parameters", None)
    if callable(physical):
        values = physical(x[None])
        rows = [[name, ", ".join(f"{v:.6g}" for v in np.asarray(value, dtype=float).reshape(-1))]
                for name, value in values.items()]
        return {"kind": "table", "title": "physical parameters (SI) and gains", "columns": ["quantity", "values"],
                "rows": rows}
    return {"kind": "table", "title": "design variables", "columns": ["variable", "value"],
            "rows": [[str(n), f"{v:.6g}"] for n, v in zip(problem.variable_names, x)]}


def default_views(problem: CoDesignProblem, x, result: SimulationResult, i: int = 0) -> list[dict]:
    """Views of design ``x`` (n_var,) from design ``i`` of ``result`` (simulated with
    ``record=True``): the path against the reference (the plane of the first two outputs, and the
    other outputs over time), the inputs against their limits, the link outlines where the problem
    has ``link_shapes(X)``, and the physical parameters where it has ``physical_parameters(X)``
    (else the design variables)."""
    return [*card_path_views(problem, result, i), card_input_view(problem, result, i),
            *card_link_views(problem, x), card_parameter_view(problem, x)]


CARD_VIEWS: dict[type, Callable] = {}
"""Problem class -> ``views(problem, x, result, i)``; a subclass inherits its base's entry."""


def register_card_views(cls: type, views: Callable) -> None:
    """Use ``views(problem, x, result, i) -> list of views`` for the cards of ``cls`` (and subclasses)."""
    CARD_VIEWS[cls] = views


def card_views(problem: CoDesignProblem, x, result: SimulationResult, i: int = 0) -> list[dict]:
    """The card views of design ``x`` (n_var,) from design ``i`` of a ``record=True`` ``result``: the
    problem's ``card_views`` method if it has one, else :data:`CARD_VIEWS`' entry for the nearest
    class in its MRO, else :func:`default_views`."""
    hook = getattr(problem, "card_views", None)
    if callable(hook):
        return hook(x, result, i)
    for cls in type(problem).__mro__:
        if cls in CARD_VIEWS:
            return CARD_VIEWS[cls](problem, x, result, i)
    return default_views(problem, x, result, i)


def five_bar_views(problem, x, result, i: int = 0) -> list[dict]:
    """The card views of a :class:`~mechatron.problems.five_bar.FiveBar` design: the end-effector
    path (forward kinematics) against the desired circle, the torques against their limits, the
    manipulability along the task, the link outlines and the physical parameters."""
    t = np.asarray(result.time, dtype=float)
    kin = problem.task_kinematics(x, result.path[i])
    desired, p = problem.task_points(t), kin["end_effector"]
    return [lines_view("end-effector path against the desired path", "x (m)", "y (m)",
                       [("desired path", desired[:, 0], desired[:, 1], {"dash": True}),
                        ("end effector", p[:, 0], p[:, 1])], equal=True),
            card_input_view(problem, result, i),
            lines_view("manipulability along the task", "time (s)", "sqrt(det A) / tr A",
                       [("manipulability", t, kin["manipulability"])],
                       hlines=[{"y": 0.5, "name": "isotropic (1/2)"}]),
            *card_link_views(problem, x), card_parameter_view(problem, x)]


def cart_pole_views(problem, x, result, i: int = 0) -> list[dict]:
    """The card views of a :class:`~mechatron.problems.cart_pole.CartPole` design: the cart's position and the pole's angle over time against the set point (not one against
    the other), then the default force, pole outline and parameter views."""
    t = np.asarray(result.time, dtype=float)
    views = [lines_view(f"{name} over time", "time (s)", f"{name} ({unit})",
                        [("set point", t, result.reference[i][:, k], {"dash": True}), (name, t, result.path[i][:, k])])
             for k, (name, unit) in enumerate(problem.output_labels)]
    return [*views, card_input_view(problem, result, i), *card_link_views(problem, x), card_parameter_view(problem, x)]


register_card_views(FiveBar, five_bar_views)
register_card_views(CartPole, cart_pole_views)
