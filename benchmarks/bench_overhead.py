"""The evaluator's share of a demo-configured run's wall time, from run.json's timings.

    python benchmarks/bench_overhead.py [--evaluations 960000] [--profile] [--out DIR]

MOEED on serial-parallel-3dof with the demo's settings (eef 0.54, seed 1), through the runner
(checkpoints, history, fronts: everything `mechatron demo` writes), after a 2,000-evaluation run
that loads or compiles the kernels. Prints the wall time, ``timings.evaluation_seconds`` and their
ratio with the host's load; ``--profile`` adds cProfile's most expensive functions outside the
evaluator (ask, tell, history rows, checkpoints). Figures: docs/benchmarks/overhead.md.
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import tempfile
import time
from pathlib import Path

from mechatron.experiments import RunConfig, start_run


def _config(evaluations: int) -> RunConfig:
    return RunConfig(problem="serial-parallel-3dof", algorithm="moeed", algorithm_options={"eef": 0.54},
                     evaluations=evaluations, seed=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--evaluations", type=int, default=960_000, help="the demo's budget by default")
    parser.add_argument("--profile", action="store_true", help="run under cProfile (slower)")
    parser.add_argument("--out", type=Path, default=None, help="run directory (default: a new temporary one)")
    args = parser.parse_args()
    scratch = Path(tempfile.mkdtemp(prefix="bench_overhead_"))
    start_run(_config(2000), scratch / "warm")  # the kernels, loaded or compiled, outside the figure
    out = args.out or scratch / "run"
    load = os.getloadavg()
    profile = cProfile.Profile() if args.profile else None
    start = time.perf_counter()
    if profile:
        profile.enable()
    start_run(_config(args.evaluations), out)
    if profile:
        profile.disable()
    wall = time.perf_counter() - start
    timings = json.loads((out / "run.json").read_text())["timings"]
    share = timings["evaluation_seconds"] / timings["elapsed_seconds"]
    print(f"{args.evaluations:,} evaluations: wall {wall:.1f} s, run.json elapsed {timings['elapsed_seconds']:.1f} s, "
          f"evaluation {timings['evaluation_seconds']:.1f} s, evaluator share {share:.1%}; "
          f"load before {load[0]:.2f}, after {os.getloadavg()[0]:.2f} ({os.cpu_count()} CPUs){' (profiled)' * bool(profile)}")
    if profile:
        stats = pstats.Stats(profile)
        stats.sort_stats("cumulative").print_stats(r"algorithms|experiments|statedata|metrics|atomic", 25)


if __name__ == "__main__":
    main()
