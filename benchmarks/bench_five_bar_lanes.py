"""Five-bar lane kernel (the default loop, kernel v3) against its one-design kernel (lanes=0), in one process.

    python benchmarks/bench_five_bar_lanes.py [--population 2000] [--repeats 5] [--threads 2] [--lanes 16]

The same population for both: ``--population`` copies of the published synergetic design
(Table 3) with gains jittered by +-0.1% (every copy runs the full horizon), the default problem
(RK4, 1000 steps of 5 ms, the paper's n + 1 index samples). The two kernels run alternately,
``--repeats`` times each; the best and median times are printed with the host's load average
(the host may be shared), and the results are checked equal bit for bit.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numba
import numpy as np

from mechatron.io import reference_design, replicate_design
from mechatron.problems import get_problem
from mechatron.simulation import simulate_batch

FIELDS = ("status", "samples", "costs", "peak_input", "input_excess", "peak_value")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--lanes", type=int, default=None, help="lanes of the new kernel (default: the loop's)")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)

    problem = get_problem("five-bar")
    design = reference_design(problem, "synergetic")
    X = replicate_design(design, args.population, gain_jitter=1e-3, seed=0, problem=problem)["x"]
    thetas = problem.design_map(X)
    new = problem.closed_loop  # the default: the paper's index samples, LANES designs at a time
    old = dataclasses.replace(new, lanes=0)  # one design at a time (bit for bit the same results)
    if args.lanes is not None:
        new = dataclasses.replace(new, lanes=args.lanes)
    kernel = problem.describe()["kernel"]
    loops = {f"one-design ({kernel}, lanes=0)": old, f"lanes ({kernel}, {new.lanes} lanes)": new}
    start = time.perf_counter()
    for loop in loops.values():
        simulate_batch(loop, thetas[:40], problem.settings)
    print(f"compilation and warm-up: {time.perf_counter() - start:.1f} s")
    s = problem.settings
    print(f"numba threads: {numba.get_num_threads()}  integrator: {s.integrator}  steps: {s.n_steps}  "
          f"designs: {len(thetas)}  load average before: {os.getloadavg()}")

    times = {name: [] for name in loops}
    results = {}
    for _ in range(args.repeats):
        for name, loop in loops.items():
            t0 = time.perf_counter()
            results[name] = simulate_batch(loop, thetas, s)
            times[name].append(time.perf_counter() - t0)
    a, b = results.values()
    same = all(np.array_equal(getattr(a, f), getattr(b, f)) for f in FIELDS)
    full = float(np.mean(b.samples == s.n_steps + 1))
    print(f"full length: {full:.1%}; results equal bit for bit: {same}")
    for name, ts in times.items():
        print(f"  {name:28s} best {min(ts):.3f} s, median {np.median(ts):.3f} s -> "
              f"{len(thetas) / min(ts):,.0f} evaluations/s (best), {len(thetas) / np.median(ts):,.0f} (median)")
    (o, n) = (times[k] for k in loops)
    print(f"speed-up: {min(o) / min(n):.2f}x (best), {np.median(o) / np.median(n):.2f}x (median); "
          f"load average after: {os.getloadavg()}")
    if not same:
        rel = np.max(np.abs(a.costs - b.costs) / np.maximum(np.abs(b.costs), 1e-300))
        exact = [f for f in FIELDS if f != "costs" and np.array_equal(getattr(a, f), getattr(b, f))]
        print(f"not bit for bit: costs differ in {int(np.sum(np.any(a.costs != b.costs, axis=1)))} designs, "
              f"max relative {rel:.2e}; equal bit for bit: {', '.join(exact)}")


if __name__ == "__main__":
    main()
