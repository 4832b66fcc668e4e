"""3-DOF lane kernel against the same loop with ``lanes=0``, on this host's instruction set.

    python benchmarks/bench_lanes_isa.py [--population 400] [--repeats 5] [--threads 2]
        [--lanes 16] [--integrator euler]     (--lanes 8 16 32: several lane counts)

Prints the instruction set numba compiles for (``mechatron.lane_width.lane_choice``: CPU name, the
vector features enabled, doubles per register, the lane count the default loop takes), the load
average, then evaluations/s of each lane count and of ``lanes=0`` and the ratio lanes=0 / lanes.
Population: seed 000's TM design with +-0.1% gain perturbations, every design running the full
2000 Euler steps (checked), the same rows for every variant; the variants run interleaved (A, B,
A, B, ...) in one process, as the host is shared. Every lane count's results are checked equal to
``lanes=0``'s bit for bit. Figures of this host: docs/benchmarks/lanes-avx2.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

import numba
import numpy as np

from mechatron.io import example_design_path, load_design, physical_arguments
from mechatron.lane_width import lane_choice, target_features
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP, INITIAL_STATE, TORQUE_LIMIT
from mechatron.simulation import SimulationSettings, simulate_batch

FIELDS = ("status", "samples", "costs", "peak_input", "input_excess", "peak_value")


def population(n: int, seed: int = 0) -> np.ndarray:
    """TM with +-0.1% gains, (n, 44): designs that run the full horizon."""
    rng = np.random.default_rng(seed)
    theta = np.repeat(plant.pack_theta(**physical_arguments(load_design(example_design_path("tm")))), n, axis=0)
    theta[:, plant.GAINS] *= rng.uniform(0.999, 1.001, (n, 9))
    return theta


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=400)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--lanes", type=int, nargs="+", default=[CLOSED_LOOP.lanes])
    parser.add_argument("--integrator", choices=("euler", "rk4"), default="euler")
    args = parser.parse_args()
    numba.set_num_threads(args.threads)
    choice = lane_choice()
    cpu, features = target_features()
    vector = sorted(f[1:] for f in features.split(",") if f.startswith("+") and f[1:4] in ("avx", "fma", "sse"))
    print(f"target: {cpu}, {choice.isa} ({choice.doubles_per_vector} doubles per vector register), "
          f"default lanes {choice.lanes}; enabled: {' '.join(vector)}")
    print(f"numba {numba.__version__}, threads {numba.get_num_threads()}, load average before "
          f"{' '.join(f'{v:.2f}' for v in os.getloadavg())}")
    settings = SimulationSettings(initial_state=INITIAL_STATE, input_limit=(TORQUE_LIMIT,) * 3,
                                  integrator=args.integrator)
    thetas = population(args.population)
    loops = {"lanes=0": dataclasses.replace(CLOSED_LOOP, lanes=0, lane_parts=None)}
    loops.update({f"lanes={n}": dataclasses.replace(CLOSED_LOOP, lanes=n) for n in args.lanes})
    out = {}
    for name, loop in loops.items():  # compile / warm up, and check
        start = time.perf_counter()
        out[name] = simulate_batch(loop, thetas, settings)
        print(f"  {name}: first call {time.perf_counter() - start:.1f} s")
    assert np.all(out["lanes=0"].samples == settings.n_steps + 1), "not every design ran the full horizon"
    for name in out:
        for field in FIELDS:
            assert np.array_equal(getattr(out[name], field), getattr(out["lanes=0"], field)), (name, field)
    times = {name: [] for name in loops}
    for _ in range(args.repeats):
        for name, loop in loops.items():
            start = time.perf_counter()
            simulate_batch(loop, thetas, settings)
            times[name].append(time.perf_counter() - start)
    print(f"3-DOF {args.integrator}, {settings.n_steps} steps, {args.population} designs, all full length, "
          f"every lane count equal to lanes=0 bit for bit")
    base = np.array(times["lanes=0"])
    for name, t in times.items():
        t = np.array(t)
        line = (f"  {name}: best {t.min():.3f} s, median {np.median(t):.3f} s -> {args.population / t.min():,.0f} "
                f"evaluations/s (best), {args.population / np.median(t):,.0f} (median)")
        if name != "lanes=0":
            line += (f"; lanes=0 / {name}: best-to-best {base.min() / t.min():.2f}x, "
                     f"median of the paired rounds {np.median(base / t):.2f}x")
        print(line)
    print(f"load average after {' '.join(f'{v:.2f}' for v in os.getloadavg())}")


if __name__ == "__main__":
    main()
