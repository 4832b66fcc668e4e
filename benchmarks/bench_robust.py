"""Cost of robust evaluation: designs per second at K = 1, 5, 10, 20 initial-state scenarios.

    python benchmarks/bench_robust.py [--population 200] [--repeats 3] [--scenarios 1,5,10,20]

Population: the moderate geometric design of the tests (it completes), its 64 variables
jittered by +-0.1 %; scenarios: ``Scenarios.initial_state(problem, K, 0.1, seed=1)``. For each
K it times ``robust(problem, S).simulate(X)`` (one kernel batch of N K rows; best of the
repeats) and prints designs/s, simulations/s, the cost per design relative to K = 1, that
cost divided by K (<= 1 about: the cost per design grows no faster than K), and the share of
(design, scenario) rows that ran the whole horizon (early failures make rows cheaper). The
nominal ``problem.simulate(X)`` is timed too, as the K = 0 baseline.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from mechatron.problems import get_problem
from mechatron.robust import Scenarios, robust


def moderate_designs(problem, n: int, rng) -> np.ndarray:
    """The tests' moderate design (64,), jittered, (n, 64)."""
    x = (problem.xl + problem.xu) / 2
    x[0:5], x[25:55] = [0.2, 0.2, 0.2, 0.246, 0.216], 0.0
    x[55:64] = [400, 50, 20, 400, 50, 20, 50, 5, 2]
    return np.repeat(x[None], n, axis=0) * rng.uniform(0.999, 1.001, (n, 64))


def best_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--scenarios", default="1,5,10,20")
    args = parser.parse_args()
    problem = get_problem("serial-parallel-3dof")
    X = moderate_designs(problem, args.population, np.random.default_rng(0))
    n_samples = problem.settings.n_steps + 1
    problem.simulate(X[:4])  # compile
    base = best_time(lambda: problem.simulate(X), args.repeats)
    print(f"threads: {numba.get_num_threads()}  designs: {args.population}  steps: {problem.settings.n_steps}  "
          f"best of {args.repeats}")
    print(f"nominal problem.simulate: {base:.3f} s -> {args.population / base:,.0f} designs/s")
    print("| K | s | designs/s | simulations/s | cost per design vs K=1 | that / K | rows run to the end |")
    print("|---|---|---|---|---|---|---|")
    first = None
    for K in (int(k) for k in args.scenarios.split(",")):
        rp = robust(problem, Scenarios.initial_state(problem, K, 0.1, seed=1))
        result = rp.simulate(X)
        seconds = best_time(lambda: rp.simulate(X), args.repeats)
        per_design = seconds / args.population
        first = per_design if first is None else first
        full = float(np.mean(result.per_scenario.samples == n_samples))
        print(f"| {K} | {seconds:.3f} | {args.population / seconds:,.0f} | {args.population * K / seconds:,.0f} | "
              f"{per_design / first:.2f} | {per_design / first / K:.2f} | {full:.1%} |")


if __name__ == "__main__":
    main()
