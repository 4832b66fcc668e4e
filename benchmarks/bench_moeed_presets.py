"""MOEED presets against NSGA-II: the table of docs/moeed-improved.md.

    python benchmarks/bench_moeed_presets.py [--evaluations 19000] [--seeds 1 2 3 4 5]
        [--problems zdt1 zdt2 zdt3 bnh srn] [--variants paper improved ...]
        [--codesign-evaluations 40000] [--codesign-seeds 1 2 3] [--out table.md] [--csv runs.csv]

Test problems (pymoo's, fronts computed locally): median IGD over the seeds of the final
front (MOEED: its archive; NSGA-II, population 100: its non-dominated population) against
``problem.pareto_front()``, at the same evaluation budget, and its ratio to NSGA-II's.
serial-parallel-3dof: hypervolume of each run's archive (MOEED variants only) for two
reference points, both stated in the output: "wide", 1.1 x the largest value of each
objective over the fronts of all runs in the table (every point of every run counts), and
"tight", 1.1 x the nadir of their non-dominated union (only points near the best-known front
count); a run without a feasible design has hypervolume 0. ``--codesign-evaluations 0`` skips it. Variants are MOEED option sets
(``VARIANTS``): the presets and the one-change ablations that chose the improved presets
(``--variants improved improved-2 "improved-2, no SHADE" ...`` for the improved-2 ablation of
docs/moeed-improved.md).
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
import warnings

import numpy as np

VARIANTS = {  # label: MOEED options
    "paper": {},
    "improved": {"preset": "improved"},
    "improved, paper selection": {"preset": "improved", "phase1_selection": "replace"},
    "improved, CR 0.85": {"preset": "improved", "CR": 0.85},
    "improved, eef 0.54": {"preset": "improved", "eef": 0.54},
    "improved, CR U[0.1, 0.9]": {"preset": "improved", "CR": (0.1, 0.9)},
    "improved, midpoint bounds": {"preset": "improved", "bound_handling": "midpoint"},
    "paper + crowding": {"phase1_selection": "crowding"},
    "paper + CR 0.3": {"CR": 0.3},
    "improved-2": {"preset": "improved-2"},  # issue 19: its ingredients undone one at a time
    "improved-2, no SHADE": {"preset": "improved-2", "adaptation": "none"},
    "improved-2, jDE": {"preset": "improved-2", "adaptation": "jde"},
    "improved-2, F U[0.3, 0.9]": {"preset": "improved-2", "F": (0.3, 0.9)},
    "improved-2, dominance": {"preset": "improved-2", "constraint_handling": "dominance"},
}


def run_one(problem, label: str, evaluations: int, seed: int, cache=None) -> tuple[np.ndarray | None, float]:
    """(final front (n, m) or None, wall seconds) of one seeded run of ``label`` (a VARIANTS key or nsga2).

    ``cache``: a folder where each run's front is kept (``.npz``) and read back instead of rerun.
    """
    import json
    from pathlib import Path

    from pymoo.algorithms.moo.nsga2 import NSGA2
    from pymoo.optimize import minimize

    from mechatron.algorithms import MOEED, EmptyArchiveWarning

    options = {"nsga2": {"pop_size": 100}}.get(label, VARIANTS.get(label))
    key = json.dumps([type(problem).__name__, label, options, evaluations, seed], sort_keys=True)
    path = None
    if cache is not None:
        path = Path(cache) / ("".join(c if c.isalnum() else "_" for c in key) + ".npz")
        if path.is_file():
            data = np.load(path)
            return (data["F"] if data["found"] else None), float(data["wall"])
    algorithm = NSGA2(pop_size=100) if label == "nsga2" else MOEED(**options)
    start = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", EmptyArchiveWarning)
        res = minimize(problem, algorithm, termination=("n_eval", evaluations), seed=seed)
    wall = time.perf_counter() - start
    print(f"  {label} seed {seed}: {0 if res.F is None else len(res.F)} points, {wall:.1f} s", file=sys.stderr,
          flush=True)
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez(path, F=np.empty((0, 0)) if res.F is None else res.F, found=res.F is not None, wall=wall)
    return res.F, wall


def main() -> None:
    from pymoo.problems import get_problem as pymoo_problem

    from mechatron.metrics import filtered_front, hypervolume, igd
    from mechatron.problems import get_problem

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=19_000)
    parser.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3, 4, 5])
    parser.add_argument("--problems", nargs="*", default=["zdt1", "zdt2", "zdt3", "bnh", "srn"])
    parser.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    parser.add_argument("--codesign-evaluations", type=int, default=40_000)
    parser.add_argument("--codesign-seeds", type=int, nargs="+", default=[1, 2, 3])
    parser.add_argument("--out", default=None, help="write the markdown table here too")
    parser.add_argument("--csv", default=None, help="write one row per run here")
    parser.add_argument("--cache", default=None, help="keep each run's front in this folder and reuse it")
    args = parser.parse_args()

    rows, lines = [], []
    say = lambda text="": (print(text, flush=True), lines.append(text))  # noqa: E731
    labels = ["nsga2", *args.variants]
    if args.problems:
        say(f"### IGD, {args.evaluations:,} evaluations, median over seeds {args.seeds} (ratio to NSGA-II)")
        say()
        say("| problem | " + " | ".join(labels) + " |")
        say("|---" * (len(labels) + 1) + "|")
        for name in args.problems:
            problem = pymoo_problem(name)
            R = problem.pareto_front()
            median = {}
            for label in labels:
                values = []
                for seed in args.seeds:
                    F, wall = run_one(problem, label, args.evaluations, seed, args.cache)
                    value = float(igd(F, R)) if F is not None and len(F) else float("inf")
                    values.append(value)
                    rows.append({"problem": name, "variant": label, "seed": seed, "evaluations": args.evaluations,
                                 "igd": value, "hypervolume": "", "hypervolume_tight": "", "front_size": 0 if F is None else len(F),
                                 "wall_s": round(wall, 2)})
                median[label] = float(np.median(values))
            cells = [f"{median['nsga2']:.4f}"] + [f"{median[k]:.4f} ({median[k] / median['nsga2']:.2f}x)"
                                                  for k in args.variants]
            say(f"| {name} | " + " | ".join(cells) + " |")
        say()
    if args.codesign_evaluations:
        problem = get_problem("serial-parallel-3dof")
        fronts = {}
        for label in args.variants:
            for seed in args.codesign_seeds:
                F, wall = run_one(problem, label, args.codesign_evaluations, seed, args.cache)
                fronts[label, seed] = (np.empty((0, problem.n_obj)) if F is None else F, wall)
        every = np.concatenate([F for F, _ in fronts.values()])
        union = filtered_front(*(F for F, _ in fronts.values()))
        wide = 1.1 * every.max(axis=0) if len(every) else np.ones(problem.n_obj)
        tight = 1.1 * union.max(axis=0) if len(union) else np.ones(problem.n_obj)
        show = lambda r: np.array2string(r, precision=4)  # noqa: E731
        say(f"### serial-parallel-3dof, {args.codesign_evaluations:,} evaluations, seeds {args.codesign_seeds}: "
            f"hypervolume")
        say()
        say(f"Reference points: wide {show(wide)} (1.1 x the largest value of each objective over all runs' "
            f"fronts: every point counts), tight {show(tight)} (1.1 x the nadir of the non-dominated union of all "
            f"runs: only points near the best-known front count).")
        say()
        say("| variant | median HV, wide | HV per seed, wide | median HV, tight | HV per seed, tight "
            "| front size per seed | wall s per seed |")
        say("|---|---|---|---|---|---|---|")
        for label in args.variants:
            hv = {name: [float(hypervolume(fronts[label, s][0], r)) if len(fronts[label, s][0]) else 0.0
                         for s in args.codesign_seeds] for name, r in (("wide", wide), ("tight", tight))}
            sizes = [len(fronts[label, s][0]) for s in args.codesign_seeds]
            walls = [round(fronts[label, s][1], 1) for s in args.codesign_seeds]
            for k, s in enumerate(args.codesign_seeds):
                rows.append({"problem": "serial-parallel-3dof", "variant": label, "seed": s,
                             "evaluations": args.codesign_evaluations, "igd": "", "hypervolume": hv["wide"][k],
                             "hypervolume_tight": hv["tight"][k], "front_size": sizes[k], "wall_s": walls[k]})
            cells = [f"{np.median(v):.5f} | {', '.join(f'{x:.5f}' for x in v)}" for v in hv.values()]
            say(f"| {label} | {' | '.join(cells)} | {', '.join(map(str, sizes))} | {', '.join(map(str, walls))} |")
        say()
    if args.out:
        with open(args.out, "w") as handle:
            handle.write("\n".join(lines) + "\n")
    if args.csv:
        with open(args.csv, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
