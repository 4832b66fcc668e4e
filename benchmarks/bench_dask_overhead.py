"""Dask scheduling overhead per generation of a 3-DOF run (issue 8).

    python benchmarks/bench_dask_overhead.py [--workers 2] [--population 100] [--repeats 20]

On a LocalCluster of ``--workers`` worker processes (one thread each) it times, per
generation-sized batch of ``--population`` designs:

- ``empty``: designs the kernel skips at once (NaN parameters): the time of
  :func:`mechatron.executors.simulate_distributed` is then scheduling, pickling and
  gathering alone, the overhead a generation pays;
- ``realistic``: jittered copies of the bundled TM design (each simulated to the end), on the
  cluster and in-process, to set the overhead against the work;
- ``task``: the round trip of one trivial task (what a whole run sent as a task pays once).

Medians over ``--repeats``. The machine may be shared: compare the numbers with care.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from mechatron.executors import dask_client, simulate_distributed
from mechatron.io import example_design_path, load_design, physical_arguments, replicate_design
from mechatron.plants.serial_parallel_3dof import pack_theta
from mechatron.problems import get_problem
from mechatron.simulation import simulate_batch


def median_time(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--population", type=int, default=100)
    parser.add_argument("--repeats", type=int, default=20)
    args = parser.parse_args()
    problem = get_problem("serial-parallel-3dof")
    batch = replicate_design(load_design(example_design_path("tm")), args.population, gain_jitter=0.01, seed=1)
    theta = pack_theta(**physical_arguments(batch))
    empty = np.full_like(theta, np.nan)
    loop, settings = problem.closed_loop, problem.settings
    simulate_batch(loop, theta[:2], settings)  # compile here
    with dask_client(local_cluster=args.workers) as client:
        simulate_distributed(client, loop, theta, settings)  # warm the workers
        t_empty = median_time(lambda: simulate_distributed(client, loop, empty, settings), args.repeats)
        t_cluster = median_time(lambda: simulate_distributed(client, loop, theta, settings), max(3, args.repeats // 4))
        t_task = median_time(lambda: client.submit(int, 1, pure=False).result(), args.repeats)
    t_local = median_time(lambda: simulate_batch(loop, theta, settings), max(3, args.repeats // 4))
    print(f"workers {args.workers}, population {args.population}, medians of {args.repeats} (machine may be shared)")
    print(f"  empty generation on the cluster (overhead alone): {t_empty * 1e3:.1f} ms")
    print(f"  realistic generation on the cluster: {t_cluster * 1e3:.1f} ms; in-process: {t_local * 1e3:.1f} ms")
    print(f"  one trivial task round trip (a whole run as a task): {t_task * 1e3:.1f} ms")


if __name__ == "__main__":
    main()
