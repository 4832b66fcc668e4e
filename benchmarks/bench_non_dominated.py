"""Time of the non-dominated filter on a large noisy two-objective front.

    python benchmarks/bench_non_dominated.py [--points 5000] [--objectives 2] [--repeats 5]

Moved out of the test suite (a wall-clock bound is a benchmark, not a test): the tests
keep the correctness check on the same input (tests/test_metrics.py). The reference figure
was "under 2 s for 5000 points" on a shared 2-core machine.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from mechatron.metrics import dominated_count, non_dominated


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--points", type=int, default=5000)
    parser.add_argument("--objectives", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    rng = np.random.default_rng(1)
    t = rng.random((args.points, args.objectives - 1))
    F = np.column_stack([t, 1 - t.sum(axis=1)]) + 0.05 * rng.random((args.points, args.objectives))
    times = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        mask = non_dominated(F)
        times.append(time.perf_counter() - t0)
    assert dominated_count(F[mask], F[mask]) == 0
    print(f"non_dominated: {args.points} points, {args.objectives} objectives, {mask.sum()} non-dominated; "
          f"best {min(times):.4f} s, median {np.median(times):.4f} s over {args.repeats} repeats")


if __name__ == "__main__":
    main()
