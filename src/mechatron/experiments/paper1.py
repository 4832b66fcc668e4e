"""Reproduction of seed 000 section 4: five experiments, Tables 2-6, Fig. 3 data.

Experiments (paper): MOEED with EEF 0.4, 0.54, 0.73, 0.9 and ``G_max = 6000``, and MODE
with 9600 generations (the evaluations of experiment 1); ``scale`` multiplies the
generation counts (``scale = 1``: the paper's budgets, 960,000 evaluations for
experiments 1 and 5). Each run is an ordinary resumable run directory
``OUT/exp{k}/run{r}`` (seed ``r``), so an interrupted reproduction resumes where it stopped.

Choices where the paper is silent (also written into the summary):

- D (eq. 24) normalises each objective by its largest value over the final fronts of
  all runs of all five experiments (Tables 2-3) or over the five filtered fronts (Table 4);
- S is Schott's spacing on raw objectives;
- the two marked designs are the points of experiment 2's filtered front nearest, in
  log10 objective space, to the paper's markers TM = (5.22e-8, 0.231) and
  SM = (9.9e-6, 0.211);
- Table 5 perturbs the initial state ``x(0)`` by the factors ``1 +- 0.1 k``, k = 1..10.
"""

from __future__ import annotations

import csv
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from mechatron import metrics
from mechatron.algorithms import MOEEDConfig
from mechatron.experiments.claims import Verdict, all_of, compare, missing, ordered, verdict
from mechatron.experiments.host import host_info, host_line
from mechatron.experiments.runner import (RunConfig, RunFileError, read_history, read_pareto, read_run_info,
                                         resume_run, start_run)
from mechatron.io import example_design_path, load_design, physical_arguments, write_bytes_atomic, write_json_atomic
from mechatron.problems import get_problem
from mechatron.problems.serial_parallel_3dof import INITIAL_STATE, VARIABLE_NAMES
from mechatron.robust import table5_offsets

EXPERIMENTS = [  # (name, algorithm, eef, paper generations)
    ("exp1", "moeed", 0.40, 6000),
    ("exp2", "moeed", 0.54, 6000),
    ("exp3", "moeed", 0.73, 6000),
    ("exp4", "moeed", 0.90, 6000),
    ("exp5", "mode", 1.0, 9600),
]
MOEED_CHECKPOINTS = (3000, 4000, 5000, 6000)  # Table 2 columns
MODE_CHECKPOINTS = (3000, 4000, 5000, 6000, 7000, 8000, 9000, 9600)  # Table 3 columns
MARKERS = {"TM": (5.22e-8, 0.231), "SM": (9.9e-6, 0.211)}
MARKER_SHAPES = {"TM": "^", "SM": "s"}  # the paper's triangle (TM) and square (SM) markers

# The paper's figures, for the side-by-side tables.
PAPER_TABLE2_AVERAGE = {
    "exp1": dict(sizes=(316, 471, 428, 420), D=0.3970, S=0.0030, hours=36.19),
    "exp2": dict(sizes=(13, 353, 432, 515), D=0.4612, S=0.0012, hours=31.78),
    "exp3": dict(sizes=(10, 15, 339, 432), D=0.5472, S=0.0036, hours=26.71),
    "exp4": dict(sizes=(9, 16, 17, 331), D=0.7477, S=0.0020, hours=21.71),
}
PAPER_TABLE3_AVERAGE = dict(sizes=(11, 13, 15, 12, 16, 19, 17, 18), D=1.1665, S=0.0952, hours=29.65)
PAPER_TABLE4 = {"exp1": (358, 0.4525, 0.0027), "exp2": (542, 0.2996, 0.0026), "exp3": (434, 0.4849, 0.0010),
                "exp4": (327, 0.5343, 0.0016), "exp5": (16, 0.7258, 0.1096)}
PAPER_TABLE5 = {"TM": dict(mean=(5.99e-8, 0.268), median=(4.59e-8, 0.216), std=(2.9e-8, 0.109)),
                "SM": dict(mean=(4.58e-6, 0.323), median=(3.19e-6, 0.209), std=(1.53e-6, 0.125))}
# Table 6 as printed: the bundled example designs (their lengths are ours, Table 6 has none).
PAPER_TABLE6 = {label: {k: v.tolist() for k, v in physical_arguments(load_design(example_design_path(label.lower())))
                        .items()} for label in MARKERS}


def generations(paper_generations: int, scale: float) -> int:
    return max(2, int(round(paper_generations * scale)))


def run_configs(scale: float = 1.0, runs: int = 5, problem_options: dict | None = None) -> dict[str, list[RunConfig]]:
    """The run configurations of the five experiments, ``runs`` seeds each (seeds 1..runs)."""
    if not (scale > 0):
        raise ValueError(f"scale must be > 0 (1 = the paper's budgets), got {scale!r}")
    if not (isinstance(runs, int) and runs >= 1):
        raise ValueError(f"runs must be an integer >= 1, got {runs!r}")
    out = {}
    for name, algorithm, eef, paper_g in EXPERIMENTS:
        options = {} if algorithm == "mode" else {"eef": eef}
        evaluations = MOEEDConfig(eef=eef, max_generations=generations(paper_g, scale)).evaluations()
        out[name] = [RunConfig(problem="serial-parallel-3dof", problem_options=dict(problem_options or {}),
                               algorithm=algorithm, algorithm_options=options, evaluations=evaluations, seed=seed)
                     for seed in range(1, runs + 1)]
    return out


def planned_runs(out: Path, scale: float = 1.0, runs: int = 5, problem_options=None):
    """``(experiment, RunConfig, run directory)`` for every run, seed by seed (every experiment's
    run 1 first, so a reproduction cut short still has whole seeds to analyse)."""
    plan = run_configs(scale, runs, problem_options)
    for k in range(runs):
        for name, configs in plan.items():
            yield name, configs[k], Path(out) / name / f"run{configs[k].seed}"


def run_one(config: RunConfig, run_dir: Path, progress=None, keep_checkpoints_at=(), fork=None):
    """Start the run, or resume it (a finished run is left as it is).

    A directory holding a run of another configuration (say, another ``--scale``) is an
    error naming both, so two budgets never mix in one table. ``keep_checkpoints_at``: as for
    :func:`~mechatron.experiments.runner.start_run`; ``fork=(source, G)``: a new run starts from
    ``source``'s kept checkpoint at generation ``G`` (:func:`~mechatron.experiments.fork.fork_run`).
    """
    if (run_dir / "run.json").exists():
        stored = RunConfig.from_dict(read_run_info(run_dir)["config"])
        if stored != config:
            raise ValueError(f"{run_dir} holds a run of another configuration ({stored.evaluations:,} evaluations, "
                             f"{stored.algorithm_options}) than planned ({config.evaluations:,}, "
                             f"{config.algorithm_options}); use another --out")
    if any((run_dir / name).exists() for name in ("run.json", "checkpoint.npz", "checkpoint.pkl")):
        return resume_run(run_dir, progress=progress, keep_checkpoints_at=keep_checkpoints_at)
    if fork is not None:
        from mechatron.experiments.fork import fork_run

        return fork_run(*fork, config, run_dir, progress=progress)
    return start_run(config, run_dir, progress=progress, keep_checkpoints_at=keep_checkpoints_at)


def run_experiments(out: Path, scale: float = 1.0, runs: int = 5, progress=None, problem_options=None) -> None:
    """Run (or resume, or skip when complete) every run of the five experiments under ``out``."""
    for _, config, run_dir in planned_runs(out, scale, runs, problem_options):
        run_one(config, run_dir, progress=progress)


# -- reading run directories -----------------------------------------------------------------


@dataclass
class RunData:
    """What the analysis needs of one run directory."""

    X: np.ndarray  # (n, 64) archive design vectors
    F: np.ndarray  # (n, 2) archive objectives
    archive_sizes: dict  # generation -> archive size
    seconds: float
    evaluations: int


def load_run(run_dir: Path) -> RunData:
    """A complete run's archive, archive sizes and times, from its checked files (RunError for an
    unfinished run, RunFileError naming a damaged file: :func:`~mechatron.experiments.read_pareto`)."""
    info = read_run_info(run_dir)
    header, values = read_pareto(run_dir, info)
    missing = [n for n in (*VARIABLE_NAMES, "J1", "J2") if n not in header]
    if missing:
        raise RunFileError(f"{Path(run_dir) / 'pareto.csv'} lacks the column(s) {', '.join(missing[:5])} of a "
                           f"serial-parallel-3dof run; it was left untouched")
    X = values[:, [header.index(name) for name in VARIABLE_NAMES]].reshape(-1, 64)
    F = values[:, [header.index("J1"), header.index("J2")]].reshape(-1, 2)
    history = read_history(run_dir)
    sizes = {}
    for line, h in enumerate(history, start=2):
        if not (isinstance(h.get("archive_size"), int) and not isinstance(h["archive_size"], bool)):
            raise RunFileError(f"{Path(run_dir) / 'history.csv'}: line {line}, column 'archive_size' must be an "
                               f"integer; it was left untouched")
        sizes[h["generation"]] = h["archive_size"]
    seconds = float((info.get("timings") or {}).get("elapsed_seconds", np.nan))
    return RunData(X, F, sizes, seconds, int(history[-1]["evaluations"]) if history else 0)


# -- analysis ------------------------------------------------------------------------------------


def nearest_marked(F: np.ndarray, target) -> int:
    """Index of the point of ``F`` nearest to ``target`` in log10 objective space."""
    with np.errstate(divide="ignore"):
        logs = np.log10(np.maximum(F, 1e-300))
    return int(np.argmin(np.linalg.norm(logs - np.log10(target), axis=1)))


def initial_state_perturbations(initial_state=INITIAL_STATE) -> list[tuple[float, tuple]]:
    """The 20 perturbed initial states of Table 5: ``x(0) * (1 +- 0.1 k)``, k = 1..10, as
    ``(relative change, state)``; ``initial_state`` defaults to the 3-DOF's (any problem's works)."""
    return [(f, tuple(np.asarray(initial_state, dtype=float) * (1 + f))) for f in table5_offsets(20, 0.1)]


def _scale(fronts) -> np.ndarray:
    """D's normaliser: the largest value of each objective over the fronts (ones if all are empty)."""
    return metrics.common_scale(*fronts) if any(len(f) for f in fronts) else np.ones(2)


def analyse(out: Path, scale: float = 1.0, runs: int = 5, problem_options=None) -> dict:
    """Tables 2-6 and the data of Figs. 3-7 from the run directories under ``out``."""
    out = Path(out)
    data = {name: [load_run(out / name / f"run{seed}") for seed in range(1, runs + 1)]
            for name, *_ in EXPERIMENTS}
    all_final = [r.F for runs_ in data.values() for r in runs_]
    scale_runs = _scale(all_final)
    filtered = {name: metrics.filtered_front(*[r.F for r in runs_], return_index=True) for name, runs_ in data.items()}
    scale_filtered = _scale([f for f, _ in filtered.values()])

    eef_of = {name: eef for name, _, eef, _ in EXPERIMENTS}

    def run_rows(name, checkpoints, paper_g):
        rows = []
        for seed, r in enumerate(data[name], start=1):
            sizes = [r.archive_sizes.get(int(round(g * scale)), np.nan) for g in checkpoints]
            switch = int(round(eef_of[name] * generations(paper_g, scale)))
            before = r.archive_sizes.get(switch, np.nan)
            rows.append(dict(experiment=name, run=seed, sizes=sizes, n=len(r.F),
                             D=metrics.distance_to_origin(r.F, scale_runs), S=metrics.spacing(r.F),
                             minutes=r.seconds / 60, evaluations=r.evaluations, size_at_switch=before))
        return rows

    table2 = {name: run_rows(name, MOEED_CHECKPOINTS, 6000) for name, *_ in EXPERIMENTS[:4]}
    table3 = run_rows("exp5", MODE_CHECKPOINTS, 9600)
    table4 = {name: dict(n=len(front), D=metrics.distance_to_origin(front, scale_filtered),
                         S=metrics.spacing(front)) for name, (front, _) in filtered.items()}
    mode_front = filtered["exp5"][0]
    dominance = {name: dict(mode_points=len(mode_front),
                            dominated_by_moeed=metrics.dominated_count(filtered[name][0], mode_front),
                            moeed_points_dominated_by_mode=metrics.dominated_count(mode_front, filtered[name][0]))
                 for name, *_ in EXPERIMENTS[:4]}

    # marked designs from experiment 2's filtered front
    problem = get_problem("serial-parallel-3dof", **(problem_options or {}))
    front2, index2 = filtered["exp2"]
    marked = {}
    for label, target in MARKERS.items():
        if len(front2) == 0:
            break
        k = nearest_marked(front2, target)
        run, row = index2[k]
        x = data["exp2"][run].X[row]
        physical = {key: v[0].tolist() for key, v in problem.physical_parameters(x).items()}
        nominal = problem.simulate(x)
        perturbed = []
        for factor, x0 in initial_state_perturbations():
            p = get_problem("serial-parallel-3dof", **{**(problem_options or {}), "initial_state": x0})
            r = p.simulate(x)
            perturbed.append(dict(factor=factor, status=str(r.status[0]), J1=float(r.objectives[0, 0]),
                                  J2=float(r.objectives[0, 1])))
        done = np.array([[p["J1"], p["J2"]] for p in perturbed if p["status"] != "failed"]).reshape(-1, 2)
        marked[label] = dict(target=target, x=x.tolist(), F=front2[k].tolist(), run=int(run) + 1,
                             status=str(nominal.status[0]), physical=physical, perturbed=perturbed,
                             table5=dict(mean=done.mean(axis=0).tolist() if len(done) else None,
                                         median=np.median(done, axis=0).tolist() if len(done) else None,
                                         std=done.std(axis=0, ddof=1).tolist() if len(done) > 1 else None,
                                         completed=len(done)))
    return dict(host=host_info(), scale=scale, runs=runs, table2=table2, table3=table3, table4=table4, dominance=dominance,
                filtered={name: f.tolist() for name, (f, _) in filtered.items()}, marked=marked,
                normalisers=dict(runs=scale_runs.tolist(), filtered=scale_filtered.tolist()))


def same_marked_point(results: dict) -> bool:
    """Whether both marked designs are the same point of experiment 2's filtered front."""
    m = results["marked"]
    return "TM" in m and "SM" in m and m["TM"]["F"] == m["SM"]["F"]


def fig4_marks(results: dict) -> dict:
    """Fig. 4's marks for :func:`mechatron.plotting.plot_fronts`: the paper's TM (triangle) and
    SM (square) filled, ours open with the same shapes; one mark, so labelled, when both of ours
    are the same front point."""
    marks = {f"paper {label}": dict(point=target, marker=MARKER_SHAPES[label])
             for label, target in MARKERS.items()}
    if same_marked_point(results):
        marks["ours TM = ours SM (the same front point)"] = dict(point=results["marked"]["TM"]["F"], marker="D",
                                                                filled=False)
        return marks
    for label, m in results["marked"].items():
        marks[f"ours {label}"] = dict(point=m["F"], marker=MARKER_SHAPES[label], filled=False)
    return marks


# -- report ---------------------------------------------------------------------------------------


def _mean(values):
    values = np.asarray(values, dtype=float)
    return float(np.nanmean(values)) if np.any(np.isfinite(values)) else float("nan")


def _fmt(value, digits=4):
    if value is None or (isinstance(value, float) and not np.isfinite(value)):
        return "–"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    return f"{value:.{digits}g}"


def claims(results: dict) -> list[tuple[str, Verdict, str]]:
    """Section 4's findings: ``(claim, verdict, numbers)`` each (:mod:`mechatron.experiments.claims`).

    A claim is inconclusive, saying why, on empty fronts, NaN values or differences within
    the run-to-run spread (ties, with one run per experiment).
    """
    t2, t3, t4, dom = results["table2"], results["table3"], results["table4"], results["dominance"]
    rows = {**t2, "exp5": t3}

    def per_run(key):
        return {name: np.array([np.nan if r[key] is None else r[key] for r in runs_], dtype=float)
                for name, runs_ in rows.items()}

    final, D, S, minutes = per_run("n"), per_run("D"), per_run("S"), per_run("minutes")
    growth = {name: np.array([r["n"] / max(r["size_at_switch"], 1) if r["n"] else np.nan for r in runs_], dtype=float)
              for name, runs_ in t2.items()}
    mean = {key: {n: _mean(v) for n, v in values.items()} for key, values in
            (("final", final), ("D", D), ("S", S), ("minutes", minutes), ("growth", growth))}
    moeed = ["exp1", "exp2", "exp3", "exp4"]
    out = []
    out.append(("The archive grows at least 18x once exhaustive exploitation starts (Table 2)",
                all_of(compare(growth[n], 18, ">=", names=(f"{n} growth", "the threshold")) if final[n].any()
                       else verdict(None, f"{n}: empty archives") for n in moeed),
                ", ".join(f"{n}: x{_fmt(mean['growth'][n], 3)}" for n in moeed) + " (final size / size at the switch)"))
    out.append(("More exploitation generations give better trade-offs: D rises from EEF 0.4 to 0.9 (Table 2)",
                ordered({f"{n} D": D[n] for n in moeed}, increasing=True),
                "mean D: " + ", ".join(f"{n} {_fmt(mean['D'][n])}" for n in moeed)))
    idle = [n for n in moeed if not final[n].all()]  # an empty archive: phase 2 bred nothing from it
    no_exploitation = verdict(None, f"empty archives in {', '.join(idle)}: no exhaustive exploitation ran") \
        if idle else None
    out.append(("Run time grows with the share of exploitation generations (Table 2)",
                no_exploitation or ordered({f"{n} minutes": minutes[n] for n in moeed}, increasing=False),
                "mean minutes: " + ", ".join(f"{n} {_fmt(mean['minutes'][n], 3)}" for n in moeed)))
    smallest = min(moeed, key=lambda n: mean["final"][n])
    empty = [n for n in moeed + ["exp5"] if not final[n].any()]
    out.append(("MOEED finds at least 18x more non-dominated solutions than MODE (Tables 2-3)",
                verdict(None, f"empty archives: {', '.join(empty)}") if empty else
                compare(final[smallest], final["exp5"], ">=", factor=18, names=(f"{smallest} size", "MODE size")),
                f"smallest MOEED mean {_fmt(mean['final'][smallest], 4)} vs MODE {_fmt(mean['final']['exp5'], 4)}"))
    out.append(("MOEED's fronts are closer to the origin than MODE's (lower D, Tables 2-3)",
                all_of(compare(D[n], D["exp5"], "<", names=(f"{n} D", "MODE D")) for n in moeed),
                f"MODE D {_fmt(mean['D']['exp5'])}; MOEED " + ", ".join(f"{n} {_fmt(mean['D'][n])}" for n in moeed)))
    out.append(("MOEED's fronts are more evenly spaced than MODE's (lower S, Tables 2-3)",
                all_of(compare(S[n], S["exp5"], "<", names=(f"{n} S", "MODE S")) for n in moeed),
                f"MODE S {_fmt(mean['S']['exp5'], 3)}; MOEED " + ", ".join(f"{n} {_fmt(mean['S'][n], 3)}" for n in moeed)))
    out.append(("At equal evaluations, exploitation costs time: experiment 1 slower than MODE (paper +18%)",
                no_exploitation if "exp1" in idle else
                compare(minutes["exp1"], minutes["exp5"], ">", names=("exp1 minutes", "MODE minutes")),
                f"exp1 {_fmt(mean['minutes']['exp1'], 3)} min vs MODE {_fmt(mean['minutes']['exp5'], 3)} min"
                + (f" ({100 * (mean['minutes']['exp1'] / mean['minutes']['exp5'] - 1):+.0f}%)"
                   if mean["minutes"]["exp5"] > 0 else "")))
    n4 = {n: t4[n]["n"] for n in t4}
    empty4 = [n for n in t4 if n4[n] == 0]
    out.append(("Filtered fronts: MOEED holds at least 10x MODE's non-dominated solutions (Table 4)",
                verdict(None, f"empty filtered fronts: {', '.join(empty4)}") if empty4 else
                all_of(compare(n4[n], n4["exp5"], ">=", factor=10, names=(f"{n} points", "MODE points"))
                       for n in moeed),
                ", ".join(f"{n} {n4[n]}" for n in moeed) + f" vs MODE {n4['exp5']}"))
    out.append(("Filtered fronts: MOEED's spacing S is lower than MODE's (Table 4)",
                all_of(compare(t4[n]["S"], t4["exp5"]["S"], "<", names=(f"{n} S", "MODE S")) for n in moeed),
                ", ".join(f"{n} {_fmt(t4[n]['S'], 3)}" for n in moeed) + f" vs MODE {_fmt(t4['exp5']['S'], 3)}"))
    out.append(("Every MODE solution is dominated by each MOEED experiment's filtered front (Table 4)",
                verdict(None, f"empty filtered fronts: {', '.join(empty4)}") if empty4 else
                verdict(all(d["dominated_by_moeed"] == d["mode_points"] for d in dom.values())),
                ", ".join(f"{n}: {d['dominated_by_moeed']}/{d['mode_points']}" for n, d in dom.items())))
    D4 = {n: t4[n]["D"] for n in t4}
    reason = missing(**{f"{n} D": D4[n] for n in D4})
    if reason is None:
        best, worst = min(D4, key=D4.get), max(D4, key=D4.get)
        ties = [n for n in D4 if n not in (best, worst) and D4[n] in (D4[best], D4[worst])]
        best_worst = verdict(None, f"D ties: {', '.join([best, worst] + ties)}") if ties else \
            verdict(best == "exp2" and worst == "exp5")
        numbers = f"best {best}, worst {worst}"
    else:
        best_worst, numbers = verdict(None, reason), "–"
    out.append(("Best filtered front (lowest D) is experiment 2, worst is experiment 5 (Table 4)", best_worst, numbers))
    m = results["marked"]
    text5 = "Table 5: the triangle marker's J1 is less affected by the initial state than the square's"
    if "TM" in m and "SM" in m:
        done = {k: m[k]["table5"]["completed"] for k in ("TM", "SM")}
        rel = {k: m[k]["table5"]["std"][0] / m[k]["table5"]["mean"][0]
               if m[k]["table5"]["std"] and m[k]["table5"]["mean"][0] else np.nan for k in ("TM", "SM")}
        if done["TM"] < 20 or done["SM"] < 20:
            table5 = verdict(False)
        else:
            table5 = compare(rel["TM"], rel["SM"], "<", names=("TM std/mean", "SM std/mean"))
        out.append((text5, table5, f"perturbed starts completed: TM {done['TM']}/20, SM {done['SM']}/20; "
                                   f"std/mean of J1: TM {_fmt(rel['TM'], 2)}, SM {_fmt(rel['SM'], 2)}"))
    else:
        out.append((text5, verdict(None, "no marked designs: experiment 2's filtered front is empty"), "–"))
    return out


def write_report(results: dict, out: Path, command: str, figures: dict[str, str],
                 missing_figures: dict[str, str] | None = None) -> Path:
    """Markdown summary + CSV tables under ``out``; returns the summary path.

    ``figures`` ``{caption: file}`` are linked; ``missing_figures`` ``{figure: why}`` are the
    figures not drawn, said so under "Figures".
    """
    out = Path(out)
    scale = results["scale"]
    lines = [f"# Reproduction of seed 000 (Villarreal-Cervantes 2017), section 4", "",
             f"Command: `{command}`", "", host_line(results.get("host")), "",
             f"Budget: scale {scale} of the paper's generation counts (MOEED G_max = "
             f"{generations(6000, scale)}, MODE {generations(9600, scale)} generations), "
             f"{results['runs']} run(s) per experiment, seeds 1..{results['runs']}.", "",
             "Choices: D normalises each objective by its largest value over the compared fronts "
             f"(runs: {results['normalisers']['runs']}, filtered fronts: {results['normalisers']['filtered']}); "
             "S is Schott's spacing on raw objectives; the marked designs are the points of experiment 2's "
             "filtered front nearest in log10 objective space to the paper's markers.", "",
             "## Claims of section 4", "", "| claim | ours | numbers |", "|---|---|---|"]
    for text, result, numbers in claims(results):
        lines.append(f"| {text} | {result.markdown()} | {numbers} |")
    lines += ["", "## Table 2 (MOEED), mean over runs; paper's average in brackets", "",
              "| experiment | " + " | ".join(f"size @ {int(round(g * scale))}" for g in MOEED_CHECKPOINTS)
              + " | D | S | minutes (paper hours) |", "|---" * 8 + "|"]
    table_rows = []
    for name, rows in results["table2"].items():
        paper = PAPER_TABLE2_AVERAGE[name]
        sizes = [_mean([r["sizes"][k] for r in rows]) for k in range(len(MOEED_CHECKPOINTS))]
        lines.append(f"| {name} | " + " | ".join(f"{_fmt(s, 3)} ({p})" for s, p in zip(sizes, paper["sizes"]))
                     + f" | {_fmt(_mean([r['D'] for r in rows]))} ({paper['D']}) | "
                     f"{_fmt(_mean([r['S'] for r in rows]))} ({paper['S']}) | "
                     f"{_fmt(_mean([r['minutes'] for r in rows]), 3)} ({paper['hours']} h) |")
        table_rows += rows
    rows = results["table3"]
    lines += ["", "## Table 3 (MODE), mean over runs; paper's average in brackets", "",
              "| " + " | ".join(f"size @ {int(round(g * scale))}" for g in MODE_CHECKPOINTS)
              + " | D | S | minutes (paper hours) |", "|---" * 11 + "|",
              "| " + " | ".join(f"{_fmt(_mean([r['sizes'][k] for r in rows]), 3)} ({p})"
                                for k, p in enumerate(PAPER_TABLE3_AVERAGE["sizes"]))
              + f" | {_fmt(_mean([r['D'] for r in rows]))} ({PAPER_TABLE3_AVERAGE['D']}) | "
              f"{_fmt(_mean([r['S'] for r in rows]))} ({PAPER_TABLE3_AVERAGE['S']}) | "
              f"{_fmt(_mean([r['minutes'] for r in rows]), 3)} ({PAPER_TABLE3_AVERAGE['hours']} h) |"]
    lines += ["", "## Table 4 (filtered fronts); paper in brackets", "", "| experiment | points | D | S |",
              "|---|---|---|---|"]
    for name, row in results["table4"].items():
        p = PAPER_TABLE4[name]
        lines.append(f"| {name} | {row['n']} ({p[0]}) | {_fmt(row['D'])} ({p[1]}) | {_fmt(row['S'])} ({p[2]}) |")
    lines += ["", "MODE's filtered-front points dominated by each MOEED filtered front: "
              + ", ".join(f"{n} {d['dominated_by_moeed']}/{d['mode_points']}" for n, d in results["dominance"].items())]
    if same_marked_point(results):
        lines += ["", "Both marked designs are the same point of experiment 2's filtered front (the one nearest "
                      "to both of the paper's markers), so the two sections below describe one design."]
    for label, m in results["marked"].items():
        p6 = PAPER_TABLE6[label]
        shape = {"^": "triangle", "s": "square"}[MARKER_SHAPES[label]]
        lines += ["", f"## Marked design {label}, the paper's {shape} (paper J = {m['target']}; ours J1 = {m['F'][0]:.3g}, "
                      f"J2 = {m['F'][1]:.3g}, run {m['run']})", "",
                  "| link | m (kg) | l_c (m) | gamma (rad) | I (kg m^2) | length a (m) |", "|---|---|---|---|---|---|"]
        ph = m["physical"]
        for i in range(5):
            lines.append(f"| {i + 1} | {ph['mass'][i]:.4f} ({p6['mass'][i]}) | {ph['com_distance'][i]:.4f} "
                         f"({p6['com_distance'][i]}) | {ph['com_angle'][i]:.4f} ({p6['com_angle'][i]}) | "
                         f"{ph['inertia'][i]:.4f} ({p6['inertia'][i]}) | {ph['length'][i]:.4f} |")
        lines += ["", "gains kp, ki, kd per axis: " + ", ".join(f"{g:.2f}" for g in ph["gains"])
                  + " (paper: " + ", ".join(str(g) for g in p6["gains"]) + ")"]
        t5, p5 = m["table5"], PAPER_TABLE5[label]
        if not t5["mean"]:
            lines += ["", f"Table 5: none of the 20 perturbed initial states completed (every one failed); "
                      f"paper: mean J1 {p5['mean'][0]}, J2 {p5['mean'][1]}"]
        else:
            lines += ["", f"Table 5 ({t5['completed']}/20 perturbed initial states completed): "
                      f"mean J1 {t5['mean'][0]:.3g} ({p5['mean'][0]}), J2 {t5['mean'][1]:.3g} ({p5['mean'][1]}); "
                      f"median J1 {t5['median'][0]:.3g} ({p5['median'][0]}), J2 {t5['median'][1]:.3g} "
                      f"({p5['median'][1]})" + (f"; std J1 {t5['std'][0]:.3g} ({p5['std'][0]}), J2 "
                                                 f"{t5['std'][1]:.3g} ({p5['std'][1]})" if t5["std"] else "")]
    if figures or missing_figures:
        lines += ["", "## Figures", ""] + [f"- {text}: ![{text}]({path})" for text, path in figures.items()]
        lines += [f"- {text} not drawn: {why}" for text, why in (missing_figures or {}).items()]
    summary = out / "summary.md"
    write_bytes_atomic(summary, ("\n".join(lines) + "\n").encode())
    runs_table = [["experiment", "run", "archive_sizes_at_checkpoints", "final_size", "D", "S", "minutes",
                   "evaluations"]] + [[r["experiment"], r["run"], " ".join(str(s) for s in r["sizes"]), r["n"], r["D"],
                                       r["S"], r["minutes"], r["evaluations"]] for r in table_rows + results["table3"]]
    write_bytes_atomic(out / "table2_3_runs.csv", _csv(runs_table))
    write_bytes_atomic(out / "table4_filtered.csv", _csv([["experiment", "points", "D", "S"]] + [
        [name, row["n"], row["D"], row["S"]] for name, row in results["table4"].items()]))
    for name, front in results["filtered"].items():
        write_bytes_atomic(out / f"filtered_front_{name}.csv", _csv([["J1", "J2"]] + [list(f) for f in front]))
    write_json_atomic(out / "results.json", _jsonable(results))
    return summary


def _csv(rows) -> bytes:
    buffer = io.StringIO()
    csv.writer(buffer, lineterminator="\n").writerows(rows)
    return buffer.getvalue().encode()


def _jsonable(value):
    """``value`` with numpy scalars as Python numbers and NaN/inf as None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, (np.integer, int)) and not isinstance(value, bool):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if np.isfinite(value) else None
    return value
