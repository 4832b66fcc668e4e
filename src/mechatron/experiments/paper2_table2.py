"""Paper 2 (seed 001), Table 2 and Fig. 6: the hybrid's G_max sweep against DE alone (planning the
runs, reading them back, the claims and the table); :mod:`mechatron.experiments.paper2` re-exports it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from mechatron.experiments.claims import Verdict, compare, compare_paired, within_tie
from mechatron.experiments.claims import verdict as claim_verdict
from mechatron.experiments.paper1 import run_one
from mechatron.experiments.runner import RunConfig, RunFileError, read_best, read_history, read_run_info
from mechatron.io import short_repr


def _fmt(v, digits=6):
    return "—" if v is None else f"{v:.{digits}g}"


def _check(scale: float, runs: int) -> None:
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise ValueError(f"scale must be a number > 0 (1 = our full budget), got {scale!r}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")


def generations(full: int, scale: float) -> int:
    return max(2, int(round(full * scale)))


# -- Table 2 and Fig. 6: the hybrid's G_max sweep, and DE alone ---------------------------------
TABLE2_GMAX = (100, 200, 300, 400, 500, 600, 700, 800, 900, 1000, 1500, 1600, 1800, 3000, 7200)
TABLE2_POP_SIZE = 100  # NP of section 3.3
TABLE2_SQP = {"sqp_max_iter": 50, "sqp_tol": 1e-10}  # IterMax, TolFun of section 3.3
# G_max: DE hours, FE, FNE, J at G_max, feasible; SQP hours, iterations, J*, FE, FNE (None: "Div.")
PAPER_TABLE2 = {
    100: (0.4694, 3240, 6860, -0.4876, False, None), 200: (1.1028, 8199, 11901, -0.4715, False, None),
    300: (1.8460, 14090, 16010, -0.8711, False, None), 400: (2.6175, 2050, 19600, -0.7778, False, None),
    500: (3.4058, 26934, 23166, -0.8665, True, (0.3690, 43, -0.9000, 2670, 2)),
    600: (4.3645, 35834, 24266, -0.8897, True, (0.4973, 49, -0.9129, 2678, 3)),
    700: (5.3792, 45745, 24355, -0.8995, True, (0.1017, 12, -0.9146, 2657, 1)),
    800: (6.3991, 55668, 24432, -0.9072, True, (0.3073, 44, -0.9177, 2662, 0)),
    900: (7.4160, 65620, 24480, -0.9100, True, (0.2489, 50, -0.9179, 2675, 0)),
    1000: (8.4314, 75560, 24540, -0.9121, True, (0.2532, 50, -0.9178, 2684, 0)),
    1500: (13.5192, 125498, 24602, -0.9169, True, (0.2616, 50, -0.9179, 2703, 4)),
    1600: (14.5372, 135494, 24606, -0.9172, True, (0.2517, 50, -0.9281, 2684, 0)),  # FNE printed "2,4606"
    1800: (16.5728, 155487, 24621, -0.9176, True, (0.2503, 50, -0.9281, 2663, 0)),  # FNE printed "2,4621"
    3000: (28.7524, 275431, 24669, -0.9181, True, (0.2614, 50, -0.9281, 2670, 0)),
    7200: (71.2626, 695280, 24820, -0.9181, True, (0.3199, 50, -0.9281, 3037, 25)),
}
PAPER_ALL_FEASIBLE_GENERATION = 479  # Fig. 6's dashed line


def parse_gmax(text: str) -> tuple[int, ...]:
    """``"100,500,1600"`` -> (100, 500, 1600); ``"all"``: the paper's list; ``"none"``: ()."""
    text = str(text).strip().lower()
    if text == "all":
        return TABLE2_GMAX
    if text in ("none", ""):
        return ()
    try:
        values = tuple(int(v) for v in text.split(","))
    except ValueError:
        raise ValueError(f"table2 G_max list must be comma-separated integers >= 1, 'all' or 'none', got {text!r}") \
            from None
    if any(v < 1 for v in values):
        raise ValueError(f"table2 G_max values must be integers >= 1, got {text!r}")
    return tuple(sorted(set(values)))


def hybrid_run_config(generations_: int, seed: int, pop_size: int = TABLE2_POP_SIZE) -> RunConfig:
    """The hybrid with ``G_max = generations_`` (budget ``NP (G + 1)``: the DE phase) and section 3.3's SQP."""
    return RunConfig(problem="five-bar", algorithm="hybrid", algorithm_options={"pop_size": pop_size, **TABLE2_SQP},
                     evaluations=pop_size * (generations_ + 1), seed=seed)


def de_run_config(evaluations: int, seed: int, pop_size: int = TABLE2_POP_SIZE) -> RunConfig:
    """DE alone (same NP, F, CR, selection) for ``evaluations`` (rounded up to whole generations)."""
    return RunConfig(problem="five-bar", algorithm="de", algorithm_options={"pop_size": pop_size},
                     evaluations=max(int(evaluations), 2 * pop_size), seed=seed)


def _check_table2(scale: float, runs: int, gmax, pop_size: int) -> tuple[int, ...]:
    _check(scale, runs)
    if not (isinstance(pop_size, int) and pop_size >= 4):
        raise ValueError(f"table2 pop_size must be an integer >= 4 (rand/1 needs 4 members), got {pop_size!r}")
    gmax = tuple(gmax)
    if any(not isinstance(g, int) or g < 1 for g in gmax):
        raise ValueError(f"table2 G_max values must be integers >= 1, got {gmax!r}")
    return tuple(sorted(set(gmax)))


def table2_sweep(scale: float, gmax=TABLE2_GMAX) -> dict[int, list[int]]:
    """Our generations -> the paper's G_max values mapped to them (``generations(G, scale)``; ties merge)."""
    sweep: dict[int, list[int]] = {}
    for g in sorted(set(gmax)):
        sweep.setdefault(generations(g, scale), []).append(g)
    return dict(sorted(sweep.items()))


def _run_dir(out: Path, name: str) -> Path:
    return Path(out) / "table2" / name


def trunk_run_config(generations_: int, seed: int, pop_size: int = TABLE2_POP_SIZE) -> RunConfig:
    """DE alone for ``generations_`` generations: the trajectory every run of one seed forks from."""
    return de_run_config(pop_size * (generations_ + 1), seed, pop_size)


def planned_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE):
    """``(label, RunConfig, run directory, run_one options)`` for every run, seed by seed.

    First DE alone to the largest ``G`` (``table2/de_trunk_seedR``), keeping its checkpoint at every
    ``G`` of the sweep. Then, for each ``G``, forks of it (:func:`mechatron.experiments.fork.fork_run`)
    at generation ``G``: the hybrid (``gmax_G_seedR``: the SQP from that population), DE alone with
    the simulations that hybrid spent (``de_evals_G_seedR``) and DE alone for that hybrid's wall time
    (``de_time_G_seedR``). The DE phase does not depend on ``G_max``, so each fork is bit for bit the
    run its configuration gives from the start (a test says so), and its wall time includes the
    trunk's up to ``G``; one DE trajectory per seed instead of one per run.

    A generator: the DE budgets are read from the finished runs before them, so run each item
    (``mechatron.experiments.paper1.run_one(config, run_dir, **options)``) before asking for the
    next. A DE run already on disk keeps its stored budget (the wall-time budget is a measurement).
    """
    gmax = _check_table2(scale, runs, gmax, pop_size)
    sweep = table2_sweep(scale, gmax)
    if not sweep:
        return
    for seed in range(1, runs + 1):
        trunk = _run_dir(out, f"de_trunk_seed{seed}")
        yield f"de_trunk_seed{seed}", trunk_run_config(max(sweep), seed, pop_size), trunk, \
            {"keep_checkpoints_at": tuple(sweep)}
        for G in sweep:
            name, fork = f"{G}_seed{seed}", {"fork": (trunk, G)}
            yield f"gmax_{name}", hybrid_run_config(G, seed, pop_size), _run_dir(out, f"gmax_{name}"), fork
            hybrid = read_run_info(_run_dir(out, f"gmax_{name}"))
            spent = int(hybrid["summary"]["evaluations"])
            evals_dir = _run_dir(out, f"de_evals_{name}")
            yield f"de_evals_{name}", _stored_or(evals_dir, de_run_config(spent, seed, pop_size)), evals_dir, fork
            de = read_run_info(evals_dir)
            rate = float(de["summary"]["evaluations"]) / max(float(de["summary"]["elapsed_seconds"]), 1e-9)
            time_dir = _run_dir(out, f"de_time_{name}")
            budget = max(int(round(rate * float(hybrid["summary"]["elapsed_seconds"]))), pop_size * (G + 1))
            yield f"de_time_{name}", _stored_or(time_dir, de_run_config(budget, seed, pop_size)), time_dir, fork


def _stored_or(run_dir: Path, config: RunConfig) -> RunConfig:
    if (run_dir / "run.json").exists():
        return RunConfig.from_dict(read_run_info(run_dir)["config"])
    return config


def run_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE,
               progress=None) -> None:
    """Run (or resume, or skip when complete) every run of :func:`planned_table2`."""
    for _, config, run_dir, options in planned_table2(out, scale, runs, gmax, pop_size):
        run_one(config, run_dir, progress=progress, **options)


def _number(value):
    if value in (None, ""):
        return None
    value = float(value)
    return value if np.isfinite(value) else None


def _simulated_J(value):
    """J of a simulated design, None for an unsimulated one (``FAILED_OBJECTIVE``, beyond ``CLIP``)."""
    from mechatron.problems.base import CLIP

    value = _number(value)
    return value if value is not None and abs(value) <= CLIP else None


_HYBRID_INTS = ("generation", "FE", "FNE", "unsimulated", "FE_generation", "FNE_generation", "unsimulated_generation")
_HYBRID_NUMBERS = ("elapsed_seconds", "mean_violations", "feasible_fraction", "best_J")


def _hybrid_history(run_dir: Path) -> list[dict]:
    """``history.csv`` of a hybrid or DE run (:func:`read_history`), the columns read here checked by type."""
    rows = read_history(run_dir)
    for line, row in enumerate(rows, start=2):
        checks = [(k, _is_count(row.get(k)), "an integer >= 0") for k in _HYBRID_INTS]
        checks += [(k, _is_real(row.get(k)), "a number") for k in _HYBRID_NUMBERS]
        checks += [("mean_J", row.get("mean_J") is None or _is_real(row["mean_J"]), "a number or empty"),
                   ("best_feasible", isinstance(row.get("best_feasible"), bool), "True or False"),
                   ("phase", row.get("phase") in ("de", "sqp"), "de or sqp")]
        if row.get("phase") == "sqp":
            checks += [("sqp_iterations", _is_count(row.get("sqp_iterations")), "an integer >= 0")]
        for key, ok, want in checks:
            if not ok:
                raise RunFileError(f"{run_dir / 'history.csv'}: line {line}, column {key!r} must be {want}, got "
                                   f"{short_repr(row.get(key))}; it was left untouched")
    return rows


def _is_count(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_real(value) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def read_hybrid_run(run_dir: Path) -> dict:
    """One finished hybrid or DE run: the DE phase's counts and times, its best at ``G_max``, the
    SQP's outcome (hybrid) and the final best; ``history`` holds the per-generation rows."""
    run_dir = Path(run_dir)
    info = read_run_info(run_dir)
    if info.get("status") != "complete":
        raise ValueError(f"{run_dir} is not complete (status {info.get('status')!r}); rerun the command to finish it")
    best = read_best(run_dir)
    history = _hybrid_history(run_dir)
    de_rows = [r for r in history if r["phase"] == "de"]
    sqp_rows = [r for r in history if r["phase"] == "sqp"]
    summary = info.get("summary") or {}
    damage = ("history.csv has no DE rows" if not de_rows else "best.json has an empty F" if not best["F"]
              else None if {"evaluations", "elapsed_seconds"} <= set(summary)
              else "run.json lacks summary.evaluations or summary.elapsed_seconds")
    if damage is not None:
        raise RunFileError(f"{run_dir} is damaged: {damage}; it was left untouched")
    config = RunConfig.from_dict(info["config"])
    last = de_rows[-1]
    feasible_from = next((r["generation"] for r in de_rows if r["feasible_fraction"] == 1.0), None)
    record = dict(
        dir=run_dir.name, seed=config.seed, algorithm=config.algorithm,
        budget=config.evaluations, generations=last["generation"],
        pop_size=int(config.engine_config().pop_size),
        de_seconds=float(last["elapsed_seconds"]), FE=last["FE"] - last["unsimulated"],
        FNE=last["FNE"], NS=last["unsimulated"],
        J_gmax=_simulated_J(last["best_J"]), feasible_gmax=last["best_feasible"] is True,
        all_feasible_generation=feasible_from,
        evaluations=int(summary["evaluations"]), seconds=float(summary["elapsed_seconds"]),
        J=_simulated_J(best["F"][0]), status=best["status"], found_by=best["found_by"], sqp=None,
        own_evaluations=int(summary["evaluations"]), own_seconds=float(summary["elapsed_seconds"]),
        history=dict(generation=[int(r["generation"]) for r in de_rows],
                     mean_J=[_number(r["mean_J"]) for r in de_rows],
                     best_J=[_simulated_J(r["best_J"]) for r in de_rows],
                     mean_violations=[float(r["mean_violations"]) for r in de_rows],
                     FE_generation=[r["FE_generation"] - r["unsimulated_generation"] for r in de_rows],
                     NS_generation=[r["unsimulated_generation"] for r in de_rows],
                     FNE_generation=[r["FNE_generation"] for r in de_rows]))
    forked = (info.get("forked_from") or {}).get("generation")
    at_fork = next((r for r in de_rows if r["generation"] == forked), None) if _is_count(forked) else None
    if at_fork is not None:  # what the fork computed itself; its totals include its trunk's up to the fork
        record["own_evaluations"] -= int(at_fork["evaluations"])
        record["own_seconds"] -= float(at_fork["elapsed_seconds"])
    if sqp_rows:
        s = sqp_rows[-1]
        record["sqp"] = dict(seconds=float(s["elapsed_seconds"]) - record["de_seconds"],
                             iterations=s["sqp_iterations"],
                             FE=s["FE_generation"] - s["unsimulated_generation"],
                             FNE=s["FNE_generation"], NS=s["unsimulated_generation"], message=s.get("sqp_message") or "",
                             start_feasible=record["feasible_gmax"], diverged=best["status"] != "feasible")
    return record


def analyse_table2(out: Path, scale: float, runs: int, gmax=TABLE2_GMAX, pop_size: int = TABLE2_POP_SIZE) -> dict:
    """Every finished run of :func:`planned_table2` under ``out`` (missing ones are skipped and named)."""
    gmax = _check_table2(scale, runs, gmax, pop_size)
    sweep = table2_sweep(scale, gmax)
    result = {"scale": scale, "runs": runs, "pop_size": pop_size, "sweep": {str(G): p for G, p in sweep.items()},
              "hybrid": {}, "de_evals": {}, "de_time": {}, "trunks": {}, "missing": []}
    for seed in range(1, runs + 1):
        trunk = _run_dir(out, f"de_trunk_seed{seed}")
        info = read_run_info(trunk) if (trunk / "run.json").exists() else {}
        if info.get("status") == "complete":
            summary = info.get("summary") or {}
            result["trunks"][str(seed)] = {"evaluations": int(summary.get("evaluations", 0)),
                                           "seconds": float(summary.get("elapsed_seconds", 0.0))}
        for G in sweep:
            for kind, name in (("hybrid", "gmax"), ("de_evals", "de_evals"), ("de_time", "de_time")):
                run_dir = _run_dir(out, f"{name}_{G}_seed{seed}")
                if not (run_dir / "best.json").exists():
                    result["missing"].append(run_dir.name)
                    continue
                result[kind].setdefault(str(G), {})[str(seed)] = read_hybrid_run(run_dir)
    result["largest"] = str(max(sweep)) if sweep else None
    return result


def fig6_series(table2: dict) -> dict | None:
    """Fig. 6 for the largest ``G_max``, seed 1: generation, mean J of the simulated members, the
    best member's J (NaN while it is not simulated), mean violated constraints, and the first
    all-feasible generation (None if never)."""
    runs = table2["hybrid"].get(table2["largest"] or "", {})
    if not runs:
        return None
    record = runs[min(runs, key=int)]
    h = record["history"]
    return dict(seed=record["seed"], G=int(table2["largest"]), generation=np.asarray(h["generation"]),
                mean_J=np.asarray([np.nan if v is None else v for v in h["mean_J"]]),
                best_J=np.asarray([np.nan if v is None else v for v in h["best_J"]]),
                mean_violations=np.asarray(h["mean_violations"]), all_feasible=record["all_feasible_generation"])


def _per_seed(records: dict, key: str) -> list:
    return [records[s][key] for s in sorted(records, key=int)]


def _neither_feasible(hybrid: dict, de: dict) -> list[str]:
    """The seeds with both runs where neither found a feasible design: they cannot say which is better
    (both runs of a seed fork one DE trajectory, so a trajectory trapped outside the feasible region
    traps both)."""
    return [s for s in sorted(set(hybrid) & set(de), key=int)
            if hybrid[s]["status"] != "feasible" and de[s]["status"] != "feasible"]


def _better(hybrid: dict, de: dict, what: str) -> Verdict:
    """Hybrid's final best against DE's over the same seeds (feasible beats infeasible, then J),
    leaving out the seeds where neither run found a feasible design (:func:`_neither_feasible`).
    Both runs of a seed fork one DE trajectory, so their J are paired (:func:`compare_paired`)."""
    seeds = sorted(set(hybrid) & set(de), key=int)
    if len(seeds) < 2:
        return claim_verdict(None, f"{len(seeds)} seed(s) with both runs; the rule needs at least 2")
    if any(hybrid[s]["status"] == "feasible" or de[s]["status"] == "feasible" for s in seeds):
        left_out = set(_neither_feasible(hybrid, de))
        seeds = [s for s in seeds if s not in left_out]
        if len(seeds) < 2:
            return claim_verdict(None, f"{len(seeds)} seed(s) where either run found a feasible design; "
                                       "the rule needs at least 2")
    h_ok = [hybrid[s]["status"] == "feasible" for s in seeds]
    d_ok = [de[s]["status"] == "feasible" for s in seeds]
    if not any(h_ok) and not any(d_ok):
        return claim_verdict(None, "no run found a feasible design")
    if all(h_ok) and all(d_ok):
        return compare_paired([hybrid[s]["J"] for s in seeds], [de[s]["J"] for s in seeds], "<",
                              names=("hybrid J*", f"DE J ({what})"))
    if all(h_ok) and not any(d_ok):
        return claim_verdict(True)  # feasible beats infeasible in every seed
    if all(d_ok) and not any(h_ok):
        return claim_verdict(False)
    return claim_verdict(None, "feasibility differs from seed to seed")


def table2_claims(t: dict) -> list[tuple[str, Verdict, str]]:
    """``(claim, Verdict, our numbers)`` for Table 2 / Fig. 6 and the hybrid against DE alone."""
    rows = []
    fmt = lambda records: ", ".join(f"seed {r['seed']}: {_fmt(r['J'])} ({r['status']}, {r['evaluations']:,} "
                                    f"sim., {r['seconds']:.0f} s)" for r in (records[s] for s in sorted(records, key=int)))
    # one row per G at which the hybrid or this DE found a feasible design
    for kind, what in (("de_evals", "equal simulations"), ("de_time", "equal wall time")):
        decidable = [G for G in sorted(t["hybrid"], key=int)
                     if any(r["status"] == "feasible" for k in ("hybrid", kind) for r in t[k].get(G, {}).values())]
        for G in decidable:
            hybrid = t["hybrid"][G]
            neither = _neither_feasible(hybrid, t[kind].get(G, {}))
            rows.append((f"Table 2 / issue 6: the hybrid ends better than DE alone at {what} "
                         f"(G_max {'/'.join(map(str, t['sweep'][G]))}, ours {G})",
                         _better(hybrid, t[kind].get(G, {}), what),
                         f"hybrid {fmt(hybrid)}; DE {fmt(t[kind].get(G, {}))}" +
                         (f"; left out: seed {', '.join(neither)} (neither run feasible)" if neither else "")))
        if not decidable:
            rows.append((f"Table 2 / issue 6: the hybrid ends better than DE alone at {what}",
                         claim_verdict(None, "no run found a feasible design" if t["hybrid"] else "no hybrid run"),
                         f"G = {', '.join(sorted(t['hybrid'], key=int))}"))
    # FE > FNE once the whole population is feasible
    after = {}
    for G, records in t["hybrid"].items():
        for s, r in records.items():
            k = r["all_feasible_generation"]
            if k is not None and k < r["generations"]:
                fe, fne, ns = (np.asarray(r["history"][c])[np.asarray(r["history"]["generation"]) > k]
                               for c in ("FE_generation", "FNE_generation", "NS_generation"))
                if s not in after or int(G) > after[s][0]:
                    after[s] = (int(G), fe.mean(), fne.mean(), k, ns.mean())
    if len(after) >= 2:
        v = compare([a[1] for a in after.values()], [a[2] for a in after.values()], ">",
                    names=("FE per generation", "FNE per generation"))
    else:
        v = claim_verdict(None, f"{len(after)} seed(s) reach an all-feasible population before G_max; the rule needs 2")
    rows.append(("Section 3.3: FE > FNE once all members are feasible", v,
                 "; ".join(f"seed {s} (G_max {a[0]}, all feasible from generation {a[3]}): {a[1]:.1f} FE vs "
                           f"{a[2]:.1f} FNE ({a[4]:.1f} NS) per generation after it"
                           for s, a in sorted(after.items())) or "never"))
    # a larger G_max does not always give a better J*, over the seeds feasible at some G_max (a seed
    # whose trajectory never reaches the feasible region has no J* to compare)
    seeds = {s for records in t["hybrid"].values() for s in records}
    never = sorted((s for s in seeds if not any(records.get(s, {}).get("status") == "feasible"
                                                for records in t["hybrid"].values())), key=int)
    hybrid = {G: {s: r for s, r in records.items() if s not in never} for G, records in t["hybrid"].items()}
    feasible = [G for G in sorted(hybrid, key=int)
                if len(hybrid[G]) >= 2 and all(r["status"] == "feasible" for r in hybrid[G].values())]
    if len(feasible) >= 2:  # seed by seed (each seed's runs fork one trajectory): any J* worse at a larger G
        worse = [(a, b, s) for a, b in zip(feasible, feasible[1:]) for s in sorted(hybrid[b], key=int)
                 if s in hybrid[a] and hybrid[b][s]["J"] > hybrid[a][s]["J"]
                 and not within_tie(hybrid[b][s]["J"], hybrid[a][s]["J"])]
        v = claim_verdict(bool(worse))
    else:
        v = claim_verdict(None, f"{len(feasible)} G_max value(s) with a feasible J* in every seed (>= 2 seeds); need 2")
        worse = []
    means = ", ".join(f"G {G}: {np.mean(_per_seed(hybrid[G], 'J')):.5f}" for G in feasible)
    shown = "; ".join(f"seed {s}: G {a} -> {b}, {hybrid[a][s]['J']:.6f} -> {hybrid[b][s]['J']:.6f}"
                      for a, b, s in worse[:6]) + (f" (+{len(worse) - 6} more)" if len(worse) > 6 else "")
    rows.append(("Section 3.3: a larger G_max does not always give a better J*", v,
                 (f"worse at a larger G_max: {shown}; " if worse else "") + f"mean J* {means or 'none'}" +
                 (f"; left out: seed {', '.join(never)} (no feasible J* at any G_max)" if never else "")))
    # SQP from an infeasible start diverges
    starts = [r for records in t["hybrid"].values() for r in records.values()
              if r["sqp"] is not None and not r["sqp"]["start_feasible"]]
    seeds = {r["seed"] for r in starts}
    if not starts:
        v = claim_verdict(None, "every SQP started from a feasible design")
    elif len(seeds) < 2:
        v = claim_verdict(None, f"infeasible SQP starts in {len(seeds)} seed; the rule needs 2")
    else:
        v = claim_verdict(all(r["sqp"]["diverged"] for r in starts))
    rows.append(("Table 2: the SQP from an infeasible start diverges (small G_max)", v,
                 f"{sum(r['sqp']['diverged'] for r in starts)} of {len(starts)} infeasible starts end infeasible "
                 f"(G = {', '.join(sorted({str(r['generations']) for r in starts}, key=int)) or '-'})"))
    return rows


def table2_rows(t: dict) -> list[dict]:
    """One row per (G, seed) of the sweep with the paper's row for its first G_max."""
    rows = []
    for G in sorted(t["hybrid"], key=int):
        for s in sorted(t["hybrid"][G], key=int):
            r = t["hybrid"][G][s]
            q = r["sqp"] or {}
            div = bool(q) and q["diverged"] and not q["start_feasible"]
            rows.append(dict(G_paper="/".join(map(str, t["sweep"][G])), G=int(G), seed=int(s), pop_size=r["pop_size"],
                             de_seconds=r["de_seconds"], FE=r["FE"], FNE=r["FNE"], NS=r["NS"], J_gmax=r["J_gmax"],
                             feasibility="F" if r["feasible_gmax"] else "U", sqp_seconds=q.get("seconds"),
                             sqp_iterations=q.get("iterations"), J_star="Div." if div else r["J"],
                             final_status=r["status"], sqp_FE=q.get("FE"), sqp_FNE=q.get("FNE"), sqp_NS=q.get("NS"),
                             sqp_message=q.get("message")))
    return rows


_LETTER = {"feasible": "F", "infeasible": "U", "failed": "failed"}


def table2_markdown(t: dict) -> tuple[list[str], str]:
    """The markdown of Table 2 (ours beside the paper's) and ``table2.csv``."""
    rows = table2_rows(t)
    columns = list(rows[0]) if rows else ["G_paper"]
    csv_text = "\n".join([",".join(columns)] + [",".join("" if row[c] is None else str(row[c]) for c in columns)
                                                 for row in rows]) + "\n"
    lines = ["| G_max paper (ours) | seed | DE s | FE | FNE | NS | J at G_max | SQP s | iter. | J* | SQP FE | SQP FNE "
             "| SQP NS | paper: DE h, FE, FNE, J | paper: SQP h, iter., J*, FE, FNE |", "|" + "---|" * 15]
    for row in rows:
        p = PAPER_TABLE2.get(int(row["G_paper"].split("/")[0]))
        paper_de = f"{p[0]}, {p[1]:,}, {p[2]:,}, {p[3]} ({'F' if p[4] else 'U'})" if p else "—"
        paper_sqp = ("Div." if p[5] is None else ", ".join(f"{v:,}" if isinstance(v, int) else str(v) for v in p[5])) \
            if p else "—"
        star = "Div." if row["J_star"] == "Div." else f"{_fmt(row['J_star'], 5)} ({_LETTER[row['final_status']]})"
        lines.append(f"| {row['G_paper']} ({row['G']}) | {row['seed']} | {row['de_seconds']:.1f} | {row['FE']:,} | "
                     f"{row['FNE']:,} | {row['NS']:,} | {_fmt(row['J_gmax'], 5)} ({row['feasibility']}) | "
                     f"{_fmt(row['sqp_seconds'], 3)} | {row['sqp_iterations']} | "
                     f"{star} | {_fmt(row['sqp_FE'])} | {_fmt(row['sqp_FNE'])} | {_fmt(row['sqp_NS'])} | {paper_de} | "
                     f"{paper_sqp} |")
    return lines, csv_text
