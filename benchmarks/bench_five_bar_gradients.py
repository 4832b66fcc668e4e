"""Five-bar gradients: the full 51-column dF, dG of a batch against evaluating it (issue 20 point 2).

    python benchmarks/bench_five_bar_gradients.py [--designs 100] [--repeats 3] [--threads 2]

One process, the same batch (``--designs`` copies of the published synergetic design with gains
jittered by +-0.1%, ``mechatron.io.replicate_design``: every copy runs the full 5 s, RK4, 1000
steps): ``problem.simulate`` (an evaluation), ``problem.gradients(method="complex-step")`` (the
oracle: one complex run per kernel parameter) and ``problem.gradients(method="sensitivity")`` (one
real run with forward sensitivities). Prints best-of-``--repeats`` seconds, the ratios to the
evaluation, the largest norm-relative difference of the two gradients and the host's load.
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
    evaluate = best_of(lambda: problem.simulate(X), args.repeats)
    out = {}
    seconds = {m: best_of(lambda: out.update({m: problem.gradients(X, method=m)}), args.repeats)
               for m in ("complex-step", "sensitivity")}
    full = float(np.mean(out["sensitivity"]["result"].failure == ""))
    print(f"{len(X)} designs ({full:.0%} ran the full horizon), best of {args.repeats}:")
    print(f"  evaluate                 {evaluate:8.3f} s")
    for m, s in seconds.items():
        print(f"  gradients {m:<14} {s:8.3f} s  = {s / evaluate:6.1f} x evaluate")
    for key in ("dF", "dG"):
        a, b = out["sensitivity"][key], out["complex-step"][key]
        scale = np.linalg.norm(b, axis=-1)
        err = np.linalg.norm(a - b, axis=-1) / np.where(scale > 0, scale, 1.0)
        print(f"  {key}: largest norm-relative difference sensitivity vs complex step {err.max():.2e}")
    print(f"load after: {os.getloadavg()} (1, 5, 15 min) on {os.cpu_count()} CPUs")


if __name__ == "__main__":
    main()
