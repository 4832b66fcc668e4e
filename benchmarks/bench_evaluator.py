"""Throughput of the batched evaluator against the slow reference implementation.

    python benchmarks/bench_evaluator.py [--population 2000] [--repeats 5] [--integrator euler]

The problem's default kernel (v3; ``--kernel generated`` for the plant generated from its
Lagrangian; ``bench_kernels.py`` compares v3's lane and one-design kernels in one process). Population: seed 000's Table 6 triangle-marker design (lengths of our choice) with
+-0.1% perturbations of its gains, so every design runs the full 2000 Euler steps.
Also times the geometric path (``problem.simulate`` on 64-variable vectors) and the
slow plain-Python reference simulator on a few designs, and prints the ratio.
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from mechatron.io import example_design_path, load_design, physical_arguments
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems import get_problem
from mechatron.problems.serial_parallel_3dof import CLEAR_LOOP
from mechatron.simulation import simulate_reference

def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--integrator", choices=["euler", "rk4"], default="euler")
    parser.add_argument("--reference-designs", type=int, default=3)
    parser.add_argument("--kernel", choices=["v3", "generated"], default="v3")
    args = parser.parse_args()

    problem = get_problem("serial-parallel-3dof", integrator=args.integrator, kernel=args.kernel)
    rng = np.random.default_rng(0)
    tm = physical_arguments(load_design(example_design_path("tm")))
    theta = np.repeat(plant.pack_theta(**tm), args.population, axis=0)
    theta[:, plant.GAINS] *= rng.uniform(0.999, 1.001, (args.population, 9))
    n_samples = problem.settings.n_steps + 1

    problem.simulate_theta(theta[:10])  # compile
    times = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        result = problem.simulate_theta(theta)
        times.append(time.perf_counter() - start)
    full = np.mean(result.samples == n_samples)
    best, median = min(times), float(np.median(times))
    print(f"threads: {numba.get_num_threads()}  integrator: {args.integrator}  steps: {problem.settings.n_steps}  "
          f"kernel: {args.kernel}")
    print(f"physical path: {args.population} designs, {full:.1%} ran all {n_samples} samples")
    print(f"  best {best:.3f} s  median {median:.3f} s  ->  {args.population / best:,.0f} evaluations/s (best), "
          f"{args.population / median:,.0f} (median)")

    # geometric path: 64-variable vectors through the link geometry
    x = (problem.xl + problem.xu) / 2
    x[0:5], x[25:55] = [0.2, 0.2, 0.2, 0.246, 0.216], 0.0
    x[55:64] = [400, 50, 20, 400, 50, 20, 50, 5, 2]
    X = np.repeat(x[None], args.population, axis=0) * rng.uniform(0.999, 1.001, (args.population, 64))
    start = time.perf_counter()
    geo = problem.simulate(X)
    t_geo = time.perf_counter() - start
    print(f"geometric path: {np.mean(geo.samples == n_samples):.1%} full length, {t_geo:.3f} s "
          f"-> {args.population / t_geo:,.0f} evaluations/s")

    # the slow reference: plain Python with the clear numpy dynamics
    clear = CLEAR_LOOP
    start = time.perf_counter()
    for n in range(args.reference_designs):
        simulate_reference(clear, theta[n], problem.settings)
    t_ref = (time.perf_counter() - start) / args.reference_designs
    print(f"slow reference: {t_ref:.3f} s per evaluation -> {1 / t_ref:,.2f} evaluations/s; "
          f"speed-up of the kernel: {t_ref * args.population / best:,.0f}x")
    print(f"paper's 960,000 evaluations: {960_000 / (args.population / best) / 60:.1f} min "
          f"(MATLAB: 36.19 h)")


if __name__ == "__main__":
    main()
