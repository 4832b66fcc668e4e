"""Five-bar gradients: the full 51-column dF, dG of a batch against evaluating it (issue 20 point 2).

    python benchmarks/bench_five_bar_gradients.py [--designs 100] [--repeats 3] [--threads 2]

One process, the same batch (``--designs`` copies of the published synergetic design with gains
jittered by +-0.1%, ``mechatron.io.replicate_design``: every copy runs the full 5 s, RK4, 1000
steps): ``problem.simulate`` (an evaluation), ``problem.gradients(method="complex-step")`` (the
oracle: one complex run per kernel parameter) and ``problem.gradients(method="sensitivity")`` (one
real run with forward sensitivities; each repeat evaluates then differentiates, so each pair gives
a ratio). Prints best-of-``--repeats`` seconds, the ratios to the evaluation (and the paired ratios'
median and range), the largest norm-relative difference of the two gradients and the host's load.
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from mechatron.io import reference_design, replicate_design
from mechatron.problems import get_problem


def best_of(call, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        call()
        times.append(time.perf_counter() - start)
    return min(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--designs", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    numba.set_num_threads(min(args.threads, numba.config.NUMBA_NUM_THREADS))
    problem = get_problem("five-bar")
    X = replicate_design(reference_design(problem, "synergetic"), args.designs, gain_jitter=1e-3, seed=0,
                         problem=problem)["x"]
    start = time.perf_counter()
    problem.simulate(X[:2])
    for method in ("complex-step", "sensitivity"):
        problem.gradients(X[:2], method=method)
    print(f"compilation and warm-up: {time.perf_counter() - start:.1f} s; numba threads {numba.get_num_threads()}; "
          f"load before: {os.getloadavg()}")
    out = {}
    complex_step = best_of(lambda: out.update({"complex-step": problem.gradients(X, method="complex-step")}),
                           args.repeats)
    # the evaluation and the sensitivity gradient interleaved, repeat by repeat: a drift of the host's
    # speed moves both, and each pair gives a ratio
    pairs = []
    for _ in range(args.repeats):
        a = time.perf_counter()
        problem.simulate(X)
        b = time.perf_counter()
        out["sensitivity"] = problem.gradients(X, method="sensitivity")
        pairs.append((b - a, time.perf_counter() - b))
    evaluate, sensitivity = (min(p[k] for p in pairs) for k in (0, 1))
    ratios = [g / e for e, g in pairs]
    full = float(np.mean(out["sensitivity"]["result"].failure == ""))
    print(f"{len(X)} designs ({full:.0%} ran the full horizon), best of {args.repeats}:")
    print(f"  evaluate                 {evaluate:8.3f} s")
    print(f"  gradients complex-step   {complex_step:8.3f} s  = {complex_step / evaluate:6.1f} x evaluate")
    print(f"  gradients sensitivity    {sensitivity:8.3f} s  = {sensitivity / evaluate:6.1f} x evaluate "
          f"(paired, each repeat: median {np.median(ratios):.1f} x, range {min(ratios):.1f}-{max(ratios):.1f} x)")
    for key in ("dF", "dG"):
        a, b = out["sensitivity"][key], out["complex-step"][key]
        scale = np.linalg.norm(b, axis=-1)
        err = np.linalg.norm(a - b, axis=-1) / np.where(scale > 0, scale, 1.0)
        print(f"  {key}: largest norm-relative difference sensitivity vs complex step {err.max():.2e}")
    print(f"load after: {os.getloadavg()} (1, 5, 15 min) on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
