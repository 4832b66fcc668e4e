"""Share of a MOEED run spent outside the evaluator (the algorithm's own bookkeeping).

    python benchmarks/bench_bookkeeping.py [--evaluations 100000] [--eef 0.4] [--second-pop-size 200]

Times ask/tell/history (bookkeeping) and the evaluations separately over a run on
serial-parallel-3dof, overall and for the phase-2 generations (BP2 trials each).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mechatron.algorithms import MOEEDConfig, MOEEDEngine, evaluate
from mechatron.problems import get_problem


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=100_000)
    parser.add_argument("--eef", type=float, default=0.4)
    parser.add_argument("--second-pop-size", type=int, default=200)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()

    problem = get_problem("serial-parallel-3dof")
    problem.simulate(np.tile((problem.xl + problem.xu) / 2, (4, 1)))  # compile
    config = MOEEDConfig.for_budget(args.evaluations, eef=args.eef, second_pop_size=args.second_pop_size)
    engine = MOEEDEngine(config)
    state = engine.start(problem.xl, problem.xu, np.random.default_rng(args.seed))
    spent = {1: [0.0, 0.0], 2: [0.0, 0.0], 0: [0.0, 0.0]}  # phase: [evaluation, bookkeeping]
    start = time.perf_counter()
    while not engine.finished(state):
        a = time.perf_counter()
        X = engine.ask(state)
        b = time.perf_counter()
        result = evaluate(problem, X)
        c = time.perf_counter()
        engine.tell(state, X, result)
        engine.history_row(state)
        d = time.perf_counter()
        phase = state.last["phase"]
        spent[phase][0] += c - b
        spent[phase][1] += (b - a) + (d - c)
    total = time.perf_counter() - start
    evaluation = sum(v[0] for v in spent.values())
    print(f"{state.n_evaluations:,} evaluations, {config.max_generations} generations, archive {len(state.archive)}")
    print(f"total {total:.1f} s, evaluation {evaluation:.1f} s, bookkeeping {total - evaluation:.2f} s "
          f"= {100 * (total - evaluation) / evaluation:.1f}% of the evaluation time")
    for phase in (1, 2):
        ev, book = spent[phase]
        if ev:
            print(f"phase {phase}: bookkeeping {100 * book / ev:.1f}% of its evaluation time ({ev:.1f} s)")


if __name__ == "__main__":
    main()
