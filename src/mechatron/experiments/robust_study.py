"""Robust versus nominal co-design of the 3-DOF arm on held-out initial states (issue 9).

Two MOEED runs (eef 0.54, the same seed) at the same number of closed-loop simulations:

- ``nominal``: the problem as seed 000 states it (one start x(0)), ``simulations`` evaluations;
- ``robust``: :func:`mechatron.robust.robust` over ``train`` initial states drawn in the box
  ``x0 (1 +- spread)`` with seed ``train_seed``, statistic ``statistic``, no failure allowed;
  ``simulations // train`` evaluations (each costs ``train`` simulations).

Both final archives are then simulated from ``heldout`` initial states drawn in the same box
with another seed (``heldout_seed``); per front: the share of (design, scenario) pairs that
diverge (and that fail for any reason), the share of designs that survive every held-out
start, and the median over completed pairs of perturbed J1 / the design's nominal J1.

Each run is an ordinary resumable run directory ``OUT/nominal``, ``OUT/robust``
(:func:`mechatron.experiments.paper1.run_one`), so an interrupted study resumes.
This module imports neither the command line nor plotting.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from mechatron.experiments.host import host_info, host_line
from mechatron.experiments.paper1 import load_run, run_one
from mechatron.experiments.runner import RunConfig
from mechatron.io import write_bytes_atomic, write_json_atomic
from mechatron.problems import get_problem
from mechatron.robust import Scenarios, check_statistic, robust

PROBLEM = "serial-parallel-3dof"
DEFAULTS = dict(simulations=200_000, train=10, spread=0.1, heldout=20, train_seed=1, heldout_seed=1000, seed=1,
                statistic="mean")
TARGET_DIVERGENCE = 0.01  # the issue's target share of diverging held-out pairs for the robust front


def study_configs(simulations: int = DEFAULTS["simulations"], train: int = DEFAULTS["train"],
                  spread: float = DEFAULTS["spread"], train_seed: int = DEFAULTS["train_seed"],
                  seed: int = DEFAULTS["seed"], statistic=DEFAULTS["statistic"]) -> dict[str, RunConfig]:
    """``{"nominal": RunConfig, "robust": RunConfig}`` at ``simulations`` closed-loop simulations each."""
    if isinstance(simulations, bool) or not isinstance(simulations, int) or simulations < 1:
        raise ValueError(f"simulations must be a positive integer, got {simulations!r}")
    problem = get_problem(PROBLEM)
    scenarios = Scenarios.initial_state(problem, train, spread, seed=train_seed)
    kind, alpha = check_statistic(statistic)
    common = dict(problem=PROBLEM, algorithm="moeed", algorithm_options={"eef": 0.54}, seed=seed)
    if simulations // train < 200:
        raise ValueError(f"simulations must be at least {200 * train} for {train} training scenarios "
                         f"(the robust run needs 200 evaluations), got {simulations}")
    return {"nominal": RunConfig(evaluations=simulations, **common),
            "robust": RunConfig(evaluations=simulations // train,
                                robust={"scenarios": scenarios.to_dict(), "max_failure_share": 0.0,
                                        "statistic": [kind, alpha] if kind == "cvar" else kind}, **common)}


def heldout_metrics(X: np.ndarray, scenarios: Scenarios) -> dict:
    """Designs ``X`` (n, 64) from the held-out ``scenarios``: shares, ratios and per-pair arrays."""
    problem = get_problem(PROBLEM)
    nominal = problem.simulate(X) if len(X) else None
    if nominal is None:
        return dict(designs=0, pairs=0, diverged_share=None, failed_share=None, surviving_designs_share=None,
                    median_J1_ratio=None, J1=[], J1_ratio=[], nominal_F=[], nominal_feasible=0)
    per = robust(problem, scenarios).simulate(X).per_scenario
    diverged = per.failure == "diverged"
    failed = per.status == "failed"
    done = ~failed & (nominal.status != "failed")[:, None]
    J1 = per.objectives[:, :, 0]
    ratio = (J1 / nominal.objectives[:, :1])[done]
    return dict(designs=int(len(X)), pairs=int(failed.size), diverged_share=float(diverged.mean()),
                failed_share=float(failed.mean()), surviving_designs_share=float((~failed.any(axis=1)).mean()),
                median_J1_ratio=float(np.median(ratio)) if ratio.size else None,
                J1=J1[~failed].tolist(), J1_ratio=ratio.tolist(),
                nominal_F=nominal.objectives.tolist(), nominal_feasible=int((nominal.status == "feasible").sum()),
                heldout_infeasible_share=float((per.status == "infeasible").mean()))


def run_study(out: Path, progress=None, **options) -> dict:
    """Run (or resume) both runs under ``out`` and evaluate their fronts on the held-out starts;
    writes ``out/results.json`` and returns the results."""
    opts = {**DEFAULTS, **options}
    unknown = [k for k in opts if k not in DEFAULTS]
    if unknown:
        raise ValueError(f"unknown study option(s) {', '.join(unknown)}; valid: {', '.join(DEFAULTS)}")
    configs = study_configs(opts["simulations"], opts["train"], opts["spread"], opts["train_seed"], opts["seed"],
                            opts["statistic"])
    out = Path(out)
    runs = {}
    for name, config in configs.items():
        summary = run_one(config, out / name, progress=(lambda row, n=name: progress(n, row)) if progress else None)
        runs[name] = dict(evaluations=int(summary.evaluations), generations=int(summary.generations),
                          elapsed_seconds=float(summary.elapsed_seconds), archive_size=int(summary.archive_size))
    problem = get_problem(PROBLEM)
    heldout = Scenarios.initial_state(problem, opts["heldout"], opts["spread"], seed=opts["heldout_seed"])
    results = {"host": host_info(), "options": opts, "runs": runs, "fronts": {}, "heldout": {}}
    for name in configs:
        data = load_run(out / name)
        k = opts["train"] if name == "robust" else 1
        runs[name]["simulations"] = runs[name]["evaluations"] * k
        results["fronts"][name] = data.F.tolist()  # the run's own objectives (robust: the statistic)
        results["heldout"][name] = heldout_metrics(data.X, heldout)
    write_json_atomic(out / "results.json", results)
    return results


def _fmt(share, digits: int = 3) -> str:
    """A share in [0, 1] as a percentage ("—" for None)."""
    return "—" if share is None else f"{100 * share:.{digits}g} %"


def _num(value, digits: int = 3) -> str:
    return "—" if value is None else f"{value:.{digits}g}"


def write_summary(results: dict, out: Path, command: str, figures: dict[str, str], note: str = "") -> Path:
    """``out/summary.md`` from ``results`` (:func:`run_study`); ``figures`` ``{caption: file}``;
    ``note``: a paragraph after the command (e.g. where the run directories are)."""
    o, runs, held = results["options"], results["runs"], results["heldout"]
    rob, nom = held["robust"], held["nominal"]
    met = rob["diverged_share"] is not None and rob["diverged_share"] <= TARGET_DIVERGENCE
    lines = ["# Robust co-design of the 3-DOF arm: held-out initial states", "",
             f"Command: `{command}`", "", host_line(results.get("host")), "", *([note, ""] if note else []),
             f"Budget: {o['simulations']:,} closed-loop simulations per run (10 s, Euler, dt 5 ms). The nominal MOEED "
             f"run (eef 0.54, seed {o['seed']}) spent {runs['nominal']['simulations']:,}; the robust one "
             f"{runs['robust']['evaluations']:,} evaluations x {o['train']} training starts = "
             f"{runs['robust']['simulations']:,} simulations. Wall time {runs['nominal']['elapsed_seconds']:.0f} s "
             f"and {runs['robust']['elapsed_seconds']:.0f} s on a 2-core machine shared with other jobs.", "",
             f"Training starts: {o['train']} draws of x0 (1 + d), d uniform in [-{o['spread']}, {o['spread']}] per "
             f"entry (seed {o['train_seed']}); objectives the {o['statistic']} over them; every constraint in every "
             f"start; no failure allowed (failure share a constraint). Held-out: {o['heldout']} draws from the same "
             f"box with seed {o['heldout_seed']}, never seen by either run.", "",
             "| front | designs | nominally feasible | (design, start) pairs | diverged | failed (any) | designs "
             "surviving every start | median perturbed / nominal J1 | held-out infeasible |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name in ("nominal", "robust"):
        h = held[name]
        lines.append(f"| {name} | {h['designs']} | {h['nominal_feasible']} | {h['pairs']} | "
                     f"{_fmt(h['diverged_share'])} | {_fmt(h['failed_share'])} | {_fmt(h['surviving_designs_share'])} | "
                     f"{_num(h['median_J1_ratio'])} | {_fmt(h.get('heldout_infeasible_share'))} |")
    lines += ["", "From the nominal start (the price of robustness):", ""]
    for name in ("nominal", "robust"):
        F = np.asarray(held[name]["nominal_F"], dtype=float).reshape(-1, 2)
        if len(F):
            lines.append(f"- {name} front: J1 from {F[:, 0].min():.3g} (median {np.median(F[:, 0]):.3g}), J2 from "
                         f"{F[:, 1].min():.3g} (median {np.median(F[:, 1]):.3g})")
    lines += ["", "## Verdict", ""]
    if not rob["designs"]:
        lines.append("Inconclusive: the robust run's archive is empty at this budget (no design found), so there is "
                     "no robust front to evaluate; a larger --simulations is needed.")
    elif met:
        lines.append(f"The robust front's designs diverge in {_fmt(rob['diverged_share'])} of the held-out pairs "
                     f"(target <= {100 * TARGET_DIVERGENCE:g} %), against {_fmt(nom['diverged_share'])} for the "
                     f"nominal front: target met at this budget.")
    else:
        lines.append(f"Gap: the robust front's designs diverge in {_fmt(rob['diverged_share'])} of the held-out "
                     f"pairs, above the {100 * TARGET_DIVERGENCE:g} % target (nominal front: "
                     f"{_fmt(nom['diverged_share'])}). Target not met at this budget.")
    if rob["designs"] and nom["designs"]:
        lines.append("")
        lines.append("What robustness costs: from the nominal start the robust front's best J1 is "
                     f"{min(f[0] for f in rob['nominal_F']):.3g} against {min(f[0] for f in nom['nominal_F']):.3g} "
                     "for the nominal front (a design tuned to start on the reference has almost no transient; one "
                     "judged over perturbed starts pays for the transient of each).")
    lines += ["", "J1 ratios are taken over the pairs that completed (failed pairs have no J1); the robust front's "
              "own objectives are means over the training starts, so its front figure also shows both fronts "
              "simulated from the nominal start.", "", "## Figures", ""]
    for caption, name in figures.items():
        lines.append(f"- {caption}: [{name}]({name})")
    path = Path(out) / "summary.md"
    write_bytes_atomic(path, ("\n".join(lines) + "\n").encode())
    return path


def load_results(out: Path) -> dict:
    return json.loads((Path(out) / "results.json").read_text())
