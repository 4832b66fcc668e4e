"""Generate the paper-MOEED fixture (run on the code before a change to moeed.py).

Short seeded runs of ``MOEED()``/``MODE()`` as the paper has them, on unconstrained and
constrained pymoo problems; ``tests/test_algorithms.py`` checks the same runs stay bit-identical.
Usage: python tests/data/make_moeed_paper_fixture.py tests/data/moeed_paper_fixture.npz
"""
import sys

import numpy as np
from pymoo.optimize import minimize
from pymoo.problems import get_problem

from mechatron.algorithms import MODE, MOEED

CASES = {  # label: (problem, algorithm factory, minimize keywords)
    "zdt1": ("zdt1", lambda: MOEED(pop_size=20, second_pop_size=40, eef=0.5, max_generations=30), {"seed": 5}),
    "zdt2_mode": ("zdt2", lambda: MODE(pop_size=20, max_generations=30), {"seed": 6}),
    "bnh_budget": ("bnh", lambda: MOEED(), {"seed": 2, "termination": ("n_eval", 3000)}),
    "srn_options": ("srn", lambda: MOEED(pop_size=20, second_pop_size=40, eef=0.4, max_generations=30,
                                         bound_handling="midpoint", phase2_selection="dominates-base",
                                         CR=(0.8, 1.0)), {"seed": 3}),
}


def run(label):
    """(archive X, archive F, base population X, evaluations) of one case."""
    name, factory, keywords = CASES[label]
    res = minimize(get_problem(name), factory(), **keywords)
    state = res.algorithm.state
    return state.archive.X, state.archive.F, state.X, state.n_evaluations


if __name__ == "__main__":
    out = {}
    for label in CASES:
        AX, AF, BX, n = run(label)
        out.update({f"{label}_archive_X": AX, f"{label}_archive_F": AF, f"{label}_base_X": BX,
                    f"{label}_evaluations": np.asarray(n)})
        print(label, AF.shape, n)
    np.savez_compressed(sys.argv[1], **out)
