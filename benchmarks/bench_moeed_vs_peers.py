"""MOEED(preset="improved-2") against pymoo's NSGA-II and GDE3: the table of docs/compare/peers-benchmark.md.

    nice python benchmarks/bench_moeed_vs_peers.py --out runs/peers \\
        [--evaluations 20000] [--seeds 3] [--problems zdt1 ... mw14] \\
        [--codesign-evaluations 90000] [--table docs/compare/peers-benchmark.md] [--csv ...csv] \\
        [--algorithms "moeed:preset=improved-2,nsga2,gde3"]

Every (problem, algorithm, seed) is a ``mechatron compare`` run (:func:`mechatron.experiments.compare.compare`,
run directories under ``--out``, a finished one reused), so the indicators are compare's: IGD in the
normalised objectives against pymoo's ``pareto_front()`` where pymoo computes it locally (ZDT, MW1-4,
6, 8, 12), else hypervolume on the common normalisation (the non-dominated union of every run's final
front; MW5, 7, 9, 10, 11, 13, 14, and the 3-DOF, whose front nobody knows). Nothing is downloaded
(:func:`mechatron.experiments.compare.reference_front`). Median over seeds ``1 .. --seeds``, the range in
brackets, the ratio to NSGA-II, and which algorithm is best. ``--codesign-evaluations 0`` skips the 3-DOF.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from mechatron.experiments.compare import compare, median_and_range, parse_algorithms

PROBLEMS = ["zdt1", "zdt2", "zdt3", "zdt4", "zdt6", *(f"mw{i}" for i in range(1, 15))]
ALGORITHMS = "moeed:preset=improved-2,nsga2,gde3"  # NSGA-II and GDE3: pymoo's, population 100


def verdict(ours: float, nsga2: float, lower_is_better: bool) -> str:
    """'ahead' / 'behind' / 'tie' of MOEED's median against NSGA-II's (tie: within 5 %)."""
    if max(abs(ours), abs(nsga2)) == 0 or abs(ours - nsga2) <= 0.05 * max(abs(ours), abs(nsga2)):
        return "tie"
    return "ahead" if (ours < nsga2) == lower_is_better else "behind"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True, help="folder for the run directories")
    parser.add_argument("--evaluations", type=int, default=20_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--problems", nargs="*", default=PROBLEMS)
    parser.add_argument("--codesign-evaluations", type=int, default=90_000)
    parser.add_argument("--table", default=None, help="write the markdown table here")
    parser.add_argument("--csv", default=None, help="write one row per problem and algorithm here")
    parser.add_argument("--algorithms", default=ALGORITHMS,
                        help="compare's algorithm list; the first is ours, and nsga2 must be in it")
    args = parser.parse_args()

    specs = parse_algorithms(args.algorithms)
    labels = [s.label for s in specs]
    jobs = [(f"pymoo:{p}", args.evaluations) for p in args.problems]
    if args.codesign_evaluations:
        jobs.append(("serial-parallel-3dof", args.codesign_evaluations))
    rows, lines = [], []
    for problem, evaluations in jobs:
        print(f"{problem}, {evaluations:,} evaluations x {args.seeds} seeds", file=sys.stderr, flush=True)
        result = compare(problem, specs, args.seeds, evaluations, Path(args.out) / problem.replace(":", "-"),
                         plots=problem == "serial-parallel-3dof")
        summary = {s["algorithm"]: s for s in result.summary}
        metric = "igd" if summary[labels[0]]["igd_median"] is not None else "hypervolume"
        lower = metric == "igd"
        base = summary["nsga2"][f"{metric}_median"]
        for label in labels:
            s = summary[label]
            rows.append({"problem": problem, "evaluations": evaluations, "algorithm": label, "indicator": metric,
                         "median": s[f"{metric}_median"], "min": s[f"{metric}_min"], "max": s[f"{metric}_max"],
                         "runs_with_feasible": s["runs_with_feasible"], "runs": s["runs"],
                         "first_feasible_median": s["first_feasible_evaluations_median"],
                         "front_size_median": s["front_size_median"], "wall_seconds_median": s["wall_seconds_median"]})
        ours = summary[labels[0]][f"{metric}_median"]
        best = (min if lower else max)(labels, key=lambda k: summary[k][f"{metric}_median"]
                                       if summary[k][f"{metric}_median"] is not None else (float("inf") if lower
                                                                                           else -float("inf")))
        ratio = "-" if not base else f"{ours / base:.2f}x"
        cells = [median_and_range(summary[k], metric, 3) for k in labels]
        first = [median_and_range(summary[k], "first_feasible_evaluations", 6) for k in labels]
        lines.append(f"| {problem.removeprefix('pymoo:')} | {metric} | " + " | ".join(cells) +
                     f" | {ratio} | {verdict(ours, base, lower) if base is not None else '-'} | {best} | "
                     + " / ".join(first) + " |")
        print(lines[-1], flush=True)
    header = ["| problem | indicator | " + " | ".join(labels) + " | MOEED / NSGA-II | MOEED vs NSGA-II | best "
              "| first feasible (evaluations, " + " / ".join(labels) + ") |",
              "|---" * (len(labels) + 6) + "|"]
    table = "\n".join(header + lines) + "\n"
    print(table)
    if args.table:
        Path(args.table).write_text(table)
    if args.csv:
        with open(args.csv, "w", newline="") as handle:
            writer = csv.DictWriter(handle, fieldnames=list(rows[0]), lineterminator="\n")
            writer.writeheader()
            writer.writerows(rows)


if __name__ == "__main__":
    main()
