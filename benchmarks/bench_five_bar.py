"""Five-bar (seed 001) throughput: full-length evaluations, exact gradients, and the DE phase.

    python benchmarks/bench_five_bar.py [--population 2000] [--repeats 3] [--gradient-batch 100]
                                        [--run-de]

1. Evaluations per second: ``--population`` copies of the published synergetic design
   (Table 3) with gains jittered by +-0.1% (``mechatron.io.replicate_design``), RK4, 1000
   steps of 5 ms; every copy runs the full horizon.
2. One full gradient (``problem.gradients``: forward sensitivities by default, all 51 columns of J and of every
   constraint) against one evaluation, both batched over ``--gradient-batch`` designs.
3. The ``G_max = 1600`` DE phase of seed 001 Table 2 (NP = 100: 160,100 evaluations, 14.5 h
   in the paper): with ``--run-de`` and ``mechatron.algorithms.HybridDESQP`` available, DE
   alone (``sqp_max_iter=0``) is run to that many evaluations; otherwise it is extrapolated
   from the rate of step 1 (a random population fails early more often, so that is an upper
   bound on the simulation time, not counting the algorithm's bookkeeping).
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from mechatron.io import reference_design, replicate_design
from mechatron.problems import get_problem

DE_EVALUATIONS = 160_100  # NP 100 x 1600 generations + the initial population
PAPER_DE_HOURS = 14.5372  # seed 001 Table 2, G_max = 1600


def timed(call, repeats: int) -> list[float]:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return times


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--gradient-batch", type=int, default=100)
    parser.add_argument("--run-de", action="store_true", help="run the G_max = 1600 DE phase if the hybrid exists")
    args = parser.parse_args()

    problem = get_problem("five-bar")
    design = reference_design(problem, "synergetic")
    X = replicate_design(design, args.population, gain_jitter=1e-3, seed=0, problem=problem)["x"]
    n_samples = problem.settings.n_steps + 1

    start = time.perf_counter()
    problem.simulate(X[:2])
    problem.gradients(X[:1])
    print(f"compilation and warm-up: {time.perf_counter() - start:.1f} s")
    print(f"numba threads: {numba.get_num_threads()}  integrator: {problem.settings.integrator}  "
          f"steps: {problem.settings.n_steps}  (the machine may be shared: figures are indicative)")

    result = problem.simulate(X)
    times = timed(lambda: problem.simulate(X), args.repeats)
    best, median = min(times), float(np.median(times))
    full = float(np.mean(result.samples == n_samples))
    rate = args.population / best
    print(f"1. evaluations: {args.population} designs near the synergetic optimum, {full:.1%} ran all "
          f"{n_samples} samples, statuses {dict((str(k), int(v)) for k, v in zip(*np.unique(result.status, return_counts=True)))}")
    print(f"   best {best:.3f} s, median {median:.3f} s -> {rate:,.0f} evaluations/s (best), "
          f"{args.population / median:,.0f} (median)")

    B = X[: args.gradient_batch]
    eval_times = timed(lambda: problem.simulate(B), args.repeats)
    grad_out = {}
    grad_times = timed(lambda: grad_out.update(problem.gradients(B)), args.repeats)
    sims = float(np.mean(grad_out["simulations"]))
    ratio = min(grad_times) / min(eval_times)
    print(f"2. gradients of {len(B)} designs: one evaluation {min(eval_times):.3f} s, one full gradient "
          f"(dF {grad_out['dF'].shape}, dG {grad_out['dG'].shape}) {min(grad_times):.3f} s "
          f"-> {ratio:.1f} x an evaluation; {sims:.0f} closed-loop runs per design "
          f"(gradient={problem.gradient!r}: 2 for sensitivities; 1 + complex directions for the complex step; "
          f"benchmarks/bench_five_bar_gradients.py compares the two)")

    algorithm = None
    if args.run_de:
        try:
            from mechatron.algorithms import HybridDESQP as algorithm  # lands with issue 6 point 3
        except ImportError:
            print("3. HybridDESQP is not available on this branch: extrapolating instead")
    if algorithm is not None:
        from pymoo.optimize import minimize

        start = time.perf_counter()
        res = minimize(problem, algorithm(pop_size=100, switch_generation=1600, sqp_max_iter=0),
                       ("n_eval", DE_EVALUATIONS), seed=1, verbose=False)
        seconds = time.perf_counter() - start
        print(f"3. DE phase: {res.algorithm.evaluator.n_eval:,} evaluations in {seconds:.1f} s "
              f"(paper: {PAPER_DE_HOURS} h); best J {float(res.F[0]):.6f}")
    else:
        seconds = DE_EVALUATIONS / rate
        print(f"3. DE phase (extrapolated): {DE_EVALUATIONS:,} full-length evaluations at {rate:,.0f}/s "
              f"-> {seconds:.0f} s = {seconds / 60:.1f} min (paper: {PAPER_DE_HOURS} h, "
              f"{PAPER_DE_HOURS * 3600 / seconds:,.0f} x slower)")


if __name__ == "__main__":
    main()
