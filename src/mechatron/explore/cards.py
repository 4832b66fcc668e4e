"""Design cards: a front member simulated again (``record=True``), its views and a robustness check.

The views come from :func:`mechatron.explore.views.card_views` (plain data); :mod:`mechatron.explore.figures` draws them. Simulations run one at a
time (``SIMULATION_LOCK``): the numba kernels run in parallel on their own.
"""

from __future__ import annotations

import threading

import numpy as np

from mechatron.explore.views import card_views
from mechatron.io import result_summary
from mechatron.robust import RobustProblem, Scenarios, robust, table5_offsets

SIMULATION_LOCK = threading.Lock()


def _simulates(problem) -> bool:
    return callable(getattr(problem, "simulate", None)) and hasattr(problem, "settings")


def design_card(problem, x, F) -> dict:
    """Card data of design ``x`` (n_var,) recorded with objectives ``F`` (n_obj,).

    Returns ``{"objectives": [(name, recorded, simulated)], "summary": result_summary or None,
    "views": [view dicts], "note": str}``; a problem without a closed loop (a pymoo test
    problem) gets its variables only. A robust problem (:class:`~mechatron.robust.RobustProblem`)
    gets its robust objectives (the statistic over its K scenarios) simulated again, a table of
    each scenario (as ``mechatron evaluate --robust`` prints it) and the views of the nominal
    problem's simulation.
    """
    x = np.asarray(x, dtype=float).reshape(-1)
    names = [str(n) for n in getattr(problem, "objective_names", [f"f{k + 1}" for k in range(len(F))])]
    if not _simulates(problem):
        rows = [[f"x{k + 1}", f"{v:.6g}"] for k, v in enumerate(x)]
        return {"objectives": [(n, float(f), None) for n, f in zip(names, F)], "summary": None, "note":
                "a test problem without a closed loop: nothing to simulate",
                "views": [{"kind": "table", "title": "design variables", "columns": ["variable", "value"],
                           "rows": rows}]}
    if isinstance(problem, RobustProblem):
        return _robust_card(problem, x, F, names)
    with SIMULATION_LOCK:
        result = problem.simulate(x[None], record=True)
    summary = result_summary(problem, result, 0)
    views = card_views(problem, x, result, 0)
    objectives = [(n, float(f), summary.get(n)) for n, f in zip(names, F)]
    return {"objectives": objectives, "summary": summary, "views": views, "note": ""}


def _robust_card(problem: RobustProblem, x, F, names) -> dict:
    """:func:`design_card` of a robust problem: the aggregate over the scenarios, each scenario, the nominal views."""
    nominal = problem.nominal
    with SIMULATION_LOCK:
        result = problem.simulate(x[None])
        recorded = nominal.simulate(x[None], record=True)
    summary = result_summary(problem, result, 0)
    summary["failure_share"] = float(result.failure_share[0])
    rows = [[row["label"], *row["objectives"], row["status"], row["failure"] or "-"]
            for row in problem.scenario_rows(result, 0)]
    statistic = problem.statistic if isinstance(problem.statistic, str) else f"cvar {problem.statistic[1]:g}"
    per_scenario = {"kind": "table", "title": f"each of the {problem.n_scenarios} scenarios (the objectives are "
                    f"their {statistic}; failed in {100 * summary['failure_share']:.3g} %)",
                    "columns": ["scenario", *names, "status", "failure"], "rows": rows}
    views = card_views(nominal, x, recorded, 0)
    for view in views:
        view["title"] = f"{view['title']} (nominal)"
    objectives = [(n, float(f), summary.get(n)) for n, f in zip(names, F)]
    note = (f"a robust run: the objectives are the {statistic} over {problem.n_scenarios} scenarios; the plots "
            f"show the nominal problem's simulation of this design")
    return {"objectives": objectives, "summary": summary, "views": [per_scenario, *views], "note": note}


def robustness(problem, x) -> dict:
    """Seed 000 Table 5's check of design ``x`` (n_var,): the 20 initial states
    ``x(0) (1 +- 0.1 k)``, k = 1..10, of the problem's own ``x(0)``, simulated again (of the
    nominal problem, for a robust one).

    Returns ``{"objective_names", "cases": [{"factor", "status", "objectives"}], "completed",
    "statuses": {status: count}, "mean", "median", "std" (over the completed cases; None if none)}``.
    """
    if not _simulates(problem):
        raise ValueError("this problem has no closed loop to perturb")
    problem = getattr(problem, "nominal", problem) if isinstance(problem, RobustProblem) else problem
    x = np.asarray(x, dtype=float).reshape(1, -1)
    names = [str(n) for n in problem.objective_names]
    scenarios = Scenarios.initial_state(problem, 20, 0.1, scheme="table5")  # one batch of 20 rows
    with SIMULATION_LOCK:
        per = robust(problem, scenarios).simulate(x).per_scenario
    cases = [{"factor": float(factor), "status": str(per.status[0, k]),
              "objectives": [float(v) for v in per.objectives[0, k]]}
             for k, factor in enumerate(table5_offsets(20, 0.1))]
    done = np.array([c["objectives"] for c in cases if c["status"] != "failed"], dtype=float).reshape(-1, len(names))
    statuses: dict[str, int] = {}
    for c in cases:
        statuses[c["status"]] = statuses.get(c["status"], 0) + 1
    return {"objective_names": names, "cases": cases, "completed": int(len(done)), "statuses": statuses,
            "mean": done.mean(axis=0).tolist() if len(done) else None,
            "median": np.median(done, axis=0).tolist() if len(done) else None,
            "std": done.std(axis=0, ddof=1).tolist() if len(done) > 1 else None}


def warm_up(problem, x) -> None:
    """Compile the problem's recording kernel on one design (so a first click is fast)."""
    problem = problem.nominal if isinstance(problem, RobustProblem) else problem  # a card records the nominal
    if _simulates(problem):
        with SIMULATION_LOCK:
            problem.simulate(np.asarray(x, dtype=float).reshape(1, -1), record=True)
