"""Trace one MOEED run on the 3-DOF: SHADE's memory, the epsilon level, feasibility and the archive.

    python benchmarks/trace_moeed.py [--seed 1] [--evaluations 90000] [--every 100] [OPTION=VALUE ...]

e.g. ``constraint_handling=dominance`` or ``adaptation=none`` (values as Python literals; the
improved-2 preset otherwise). Prints a row every ``--every`` generations and the evaluations at
which the archive first holds a feasible design (compare's "first feasible").
"""

from __future__ import annotations

import argparse
import ast
import time

import numpy as np

from mechatron.algorithms.dominance import FEASIBLE, evaluate
from mechatron.algorithms.moeed import MOEEDEngine
from mechatron.algorithms.moeed_config import MOEEDConfig
from mechatron.problems import get_problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--evaluations", type=int, default=90_000)
    parser.add_argument("--every", type=int, default=100)
    parser.add_argument("options", nargs="*", help="MOEED options as NAME=VALUE (Python literals)")
    args = parser.parse_args()
    options = {"preset": "improved-2"}
    for item in args.options:
        name, _, value = item.partition("=")
        options[name] = ast.literal_eval(value)
    problem = get_problem("serial-parallel-3dof")
    engine = MOEEDEngine(MOEEDConfig.for_budget(args.evaluations, **options))
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(args.seed))
    start, first = time.perf_counter(), None
    print(f"options {options}, seed {args.seed}")
    print("generation | evaluations | feasible members | archive | epsilon | memory F | memory CR")
    while not engine.finished(state):
        X = engine.ask(state)
        engine.tell(state, X, evaluate(problem, X))
        if first is None and len(state.archive) > 0:
            first = state.n_evaluations
        if state.generation % args.every == 0:
            show = lambda m: "-" if m is None else " ".join(f"{v:.2f}" for v in m)
            eps = engine.epsilon(state)
            print(f"{state.generation} | {state.n_evaluations} | {int(np.sum(state.evaluation.tier == FEASIBLE))} | "
                  f"{len(state.archive)} | {'-' if eps is None else f'{eps:.3g}'} | {show(state.memory_F)} | "
                  f"{show(state.memory_CR)}")
    print(f"first feasible at {first} evaluations; archive {len(state.archive)}; {time.perf_counter() - start:.1f} s")


if __name__ == "__main__":
    main()
