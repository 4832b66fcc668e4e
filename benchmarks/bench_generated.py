"""The 3-DOF arm's generated kernel (``kernel="generated"``, from its Lagrangian through
mechatron.modeling) against the hand-written default (v3), in one process, on the same population.

    python benchmarks/bench_generated.py [--population 1000] [--repeats 5] [--cache-dir DIR]

Both are lane kernels (16 designs at a time). The population is seed 000's TM design with
+-0.1% gain perturbations (every design runs the full 2000 steps), Euler and RK4, run
interleaved (A, B, A, B, ...) as in bench_kernels.py; the ratio is hand-written / generated time
(above 1: the generated kernel is faster). It also reports the model's derivation, the code
generation and the kernel's compilation, first (an empty cache directory: ``--cache-dir``, by
default a new temporary one) and cached (the same directory, in a second process).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time


def phases() -> dict:
    """Seconds to derive the model, generate (or load) its module and compile (or load) the kernel."""
    import numpy as np

    start = time.perf_counter()
    from mechatron.plants.serial_parallel_3dof_model import closed_loop, model

    m = model()
    derived = time.perf_counter()
    loop = closed_loop()
    generated = time.perf_counter()
    from mechatron.plants import serial_parallel_3dof as plant
    from mechatron.simulation import SimulationSettings, simulate_batch

    theta = plant.pack_theta(np.full(5, 0.5), np.full(5, 0.1), np.zeros(5), np.full(5, 0.01), np.full(5, 0.3),
                             np.full(9, 10.0))
    settings = SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0, 0, 0, 0, 0, 0), input_limit=(10.0,) * 3,
                                  dt=0.005, final_time=0.01)
    simulate_batch(loop, theta, settings)
    compiled = time.perf_counter()
    return {"derive_s": derived - start, "generate_s": generated - derived, "compile_s": compiled - generated,
            "model_key": m.generated(9).MODEL_KEY}


def speed(population: int, repeats: int) -> None:
    import numpy as np

    from mechatron.io import example_design_path, load_design, physical_arguments
    from mechatron.plants import serial_parallel_3dof as plant
    from mechatron.plants.serial_parallel_3dof_model import closed_loop
    from mechatron.problems.serial_parallel_3dof import CLOSED_LOOP, INITIAL_STATE, TORQUE_LIMIT
    from mechatron.simulation import SimulationSettings, simulate_batch

    sys.path.insert(0, os.path.dirname(__file__))
    from bench_kernels import interleaved, report

    rng = np.random.default_rng(0)
    theta = np.repeat(plant.pack_theta(**physical_arguments(load_design(example_design_path("tm")))), population,
                      axis=0)
    theta[:, plant.GAINS] *= rng.uniform(0.999, 1.001, (population, 9))
    for integrator in ("euler", "rk4"):
        settings = SimulationSettings(initial_state=INITIAL_STATE, input_limit=(TORQUE_LIMIT,) * 3, dt=0.005,
                                      final_time=10.0, integrator=integrator)
        loops = {"v3": CLOSED_LOOP, "generated": closed_loop()}
        a, b = (simulate_batch(loop, theta, settings) for loop in loops.values())
        rel = np.abs(a.costs - b.costs).max() / np.abs(b.costs).max()
        print(f"3-DOF {integrator}: statuses equal {bool((a.status == b.status).all())}, "
              f"largest cost difference {rel:.2e} relative")
        times = interleaved({name: (lambda loop=loop: simulate_batch(loop, theta, settings))
                             for name, loop in loops.items()}, repeats)
        report(f"3-DOF {integrator}", population, times, old="v3")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--population", type=int, default=1000)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--cache-dir", default=None)
    parser.add_argument("--phases-only", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.phases_only:
        print(json.dumps(phases()))
        return
    directory = args.cache_dir or tempfile.mkdtemp(prefix="mechatron-bench-")
    env = dict(os.environ, MECHATRON_CACHE_DIR=directory)
    for label in ("first", "cached"):
        out = subprocess.run([sys.executable, __file__, "--phases-only"], env=env, check=True, capture_output=True,
                             text=True).stdout.strip().splitlines()[-1]
        p = json.loads(out)
        print(f"{label} ({directory}): derive {p['derive_s']:.1f} s, generate {p['generate_s']:.1f} s, "
              f"compile {p['compile_s']:.1f} s (model {p['model_key']})")
    if args.population:
        speed(args.population, args.repeats)


if __name__ == "__main__":
    main()
