"""The compiled closed-loop kernels, in one process, on the same population.

    python benchmarks/bench_kernels.py [--population 1000] [--repeats 7] [--five-bar-population 200]
    (--population 0 skips the 3-DOF, --five-bar-population 0 the five-bar)

The host is shared and its speed drifts, so the variants run interleaved (A, B, A, B, ...)
and each is summarised by its best and median time; the ratio is old / new. The 3-DOF runs its
kernel (v3) without its lane kernel ("one-design", lanes=0) and with it ("v3": 16 designs at a time);
the five-bar its kernel (v2). (Kernels v1 and v2 of the 3-DOF and v1 of the five-bar were retired in
mechatron 0.2.0; ``mechatron==0.1.0``'s copy of this script compares them.)
3-DOF: seed 000's TM design with +-0.1% gain perturbations (every design runs the full
2000 steps), Euler and RK4. Five-bar: the Table 3 synergetic design with +-0.1% gain
perturbations (every design runs the full 1000 steps of 5 ms), Euler and RK4.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numba
import numpy as np

from mechatron.io import example_design_path, load_design, physical_arguments
from mechatron.plants import five_bar as plant_five_bar
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP, INITIAL_STATE, TORQUE_LIMIT
from mechatron.simulation import SimulationSettings, simulate_batch

ONE_DESIGN = dataclasses.replace(CLOSED_LOOP, lanes=0, lane_parts=None)  # v3 without its lane kernel


def interleaved(runs: dict, repeats: int) -> dict:
    """Times (s) of each ``runs[name]()`` over ``repeats`` interleaved rounds."""
    for run in runs.values():
        run()  # compile / warm up
    times = {name: [] for name in runs}
    for _ in range(repeats):
        for name, run in runs.items():
            start = time.perf_counter()
            run()
            times[name].append(time.perf_counter() - start)
    return times


def report(label: str, n: int, times: dict, old: str) -> None:
    for name, t in times.items():
        print(f"  {label} {name}: best {min(t):.3f} s  median {np.median(t):.3f} s  ->  "
              f"{n / min(t):,.0f} evaluations/s (best), {n / np.median(t):,.0f} (median)")
    for new in times:
        if new != old:
            pairs = [a / b for a, b in zip(times[old], times[new])]
            print(f"  {label} ratio {old}/{new}: best-to-best {min(times[old]) / min(times[new]):.2f}x, "
                  f"median of the paired rounds {np.median(pairs):.2f}x")


def three_dof(population: int, repeats: int) -> None:
    rng = np.random.default_rng(0)
    tm = physical_arguments(load_design(example_design_path("tm")))
    theta = np.repeat(plant.pack_theta(**tm), population, axis=0)
    theta[:, plant.GAINS] *= rng.uniform(0.999, 1.001, (population, 9))
    for integrator in ("euler", "rk4"):
        settings = SimulationSettings(initial_state=INITIAL_STATE, input_limit=(TORQUE_LIMIT,) * 3,
                                      integrator=integrator)
        out = {}
        runs = {name: (lambda loop=loop, name=name: out.__setitem__(name, simulate_batch(loop, theta, settings)))
                for name, loop in (("one-design", ONE_DESIGN), ("v3", CLOSED_LOOP))}
        times = interleaved(runs, repeats)
        full = np.mean(out["v3"].samples == settings.n_steps + 1)
        same = out["v3"].costs.tobytes() == out["one-design"].costs.tobytes()
        print(f"3-DOF {integrator}, {settings.n_steps} steps, {population} designs, {full:.0%} full length, "
              f"lane and one-design kernels {'bit for bit equal' if same else 'DIFFER'}")
        report(f"3-DOF {integrator}", population, times, old="one-design")


def five_bar(population: int, repeats: int) -> None:
    from mechatron.problems import five_bar as fb

    problem = fb.FiveBar()
    rng = np.random.default_rng(0)
    base = problem.reference_designs()["synergetic"]
    theta = np.repeat(problem.design_map(base[None]), population, axis=0)
    theta[:, plant_five_bar.GAINS] *= rng.uniform(0.999, 1.001, (population, 6))
    for integrator in ("euler", "rk4"):
        settings = dataclasses.replace(problem.settings, integrator=integrator)
        out = {}
        runs = {name: (lambda loop=loop, name=name: out.__setitem__(name, simulate_batch(loop, theta, settings)))
                for name, loop in (("v2", fb.CLOSED_LOOP),)}
        times = interleaved(runs, repeats)
        full = np.mean(out["v2"].samples == settings.n_steps + 1)
        print(f"five-bar {integrator}, {settings.n_steps} steps, {population} designs (synergetic, gains +-0.1%), "
              f"{full:.0%} full length")
        report(f"five-bar {integrator}", population, times, old="v2")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--five-bar-population", type=int, default=200, help="0: skip the five-bar")
    parser.add_argument("--threads", type=int, default=None, help="numba threads (default: all)")
    args = parser.parse_args()
    if args.threads:
        numba.set_num_threads(args.threads)
    print(f"numba threads: {numba.get_num_threads()}")
    if args.population > 0:
        three_dof(args.population, args.repeats)
    if args.five_bar_population > 0:
        five_bar(args.five_bar_population, args.repeats)


if __name__ == "__main__":
    main()
