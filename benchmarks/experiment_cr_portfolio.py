"""Experiment (issue 19), not a preset: improved-2 with a CR portfolio, through bench_moeed_vs_peers.

    python benchmarks/experiment_cr_portfolio.py [--share 0.5] [--protect-memory] BENCH_ARGS ...

A share of each generation's trials (drawn per trial) takes ``CR = 0.5`` and ``F ~ U[F]`` instead of
SHADE's draw; ``--protect-memory`` leaves those trials out of SHADE's memory update. The patch is
applied in this process to ``MOEEDEngine`` (its SHADE draw and update), so every
``moeed:preset=improved-2`` run of the benchmark is the variant; use a fresh ``--out``. The rest of
the arguments go to ``benchmarks/bench_moeed_vs_peers.py``, e.g. ``--out runs/portfolio --problems zdt4
mw2 mw3 --codesign-evaluations 90000 --algorithms "moeed:preset=improved-2,nsga2,gde3"``.
Results: docs/moeed-improved.md.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from mechatron.algorithms import moeed


def patch(share: float, protect_memory: bool) -> None:
    draw, update = moeed.MOEEDEngine._shade_parameters, moeed.MOEEDEngine._update_memory
    fixed_of = {}

    def portfolio(self, state):
        F, CR = draw(self, state)
        c, rng = self.config, state.rng
        fixed = rng.random(len(F)) < share
        fixed_of[id(state)] = fixed
        return np.where(fixed, rng.uniform(c.F[0], c.F[1], len(F)), F), np.where(fixed, 0.5, CR)

    def memory(self, state, survived):
        fixed = fixed_of.get(id(state))
        if protect_memory and fixed is not None and len(fixed) == len(survived):
            survived = survived & ~fixed
        return update(self, state, survived)

    moeed.MOEEDEngine._shade_parameters = portfolio
    moeed.MOEEDEngine._update_memory = memory


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--share", type=float, default=0.5)
    parser.add_argument("--protect-memory", action="store_true")
    args, rest = parser.parse_known_args()
    patch(args.share, args.protect_memory)
    sys.path.insert(0, str(Path(__file__).parent))
    import bench_moeed_vs_peers

    sys.argv = [sys.argv[0], *rest]
    bench_moeed_vs_peers.main()


if __name__ == "__main__":
    main()
