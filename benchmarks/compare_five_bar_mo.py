"""The five-bar as a two-objective comparison (issue 19, point 4): tracking J1 + J2 against manipulability J3.

    nice python benchmarks/compare_five_bar_mo.py --out runs/five-bar-mo [--evaluations 10000] [--seeds 3]
    # then copy runs/five-bar-mo/compare.{md,csv,json}, fronts.png, hypervolume.png to docs/compare/five-bar/

``mechatron compare`` (:func:`mechatron.experiments.compare.compare`) on ``five-bar`` with
``form="multi-objective"`` (objectives ``[J1 + J2, J3]``, :mod:`mechatron.problems.five_bar`), the
same number of simulations for every algorithm: MOEED (the paper's preset and ``improved-2``), MODE,
and pymoo's NSGA-II and GDE3 (population 100). The ``mechatron compare`` command line has no
``--problem-options``, hence this script.
"""

from __future__ import annotations

import argparse

from mechatron.experiments.compare import compare, parse_algorithms

ALGORITHMS = "moeed,moeed:preset=improved-2,mode,nsga2,gde3"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", required=True)
    parser.add_argument("--evaluations", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--algorithms", default=ALGORITHMS)
    args = parser.parse_args()
    result = compare("five-bar", parse_algorithms(args.algorithms), args.seeds, args.evaluations, args.out,
                     problem_options={"form": "multi-objective"},
                     progress=lambda label, seed, summary: print(f"{label} seed {seed} done", flush=True))
    print(result.paths["markdown"].read_text())


if __name__ == "__main__":
    main()
