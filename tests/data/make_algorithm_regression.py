"""Generate the MOEED/MODE run fixture (written on the code before the pymoo-facing G changed).

Short MOEED and MODE runs on the 3-DOF (final_time 1 s, 640 evaluations each, seed 7; every design is still
infeasible or non-physical at that budget, the tiers where G changed) through
the run machinery; their archives (X, F) and per-generation history are saved. Our algorithms
rank on tier, violation count and constraint distance, never on G, so a change to G must leave
every array bit-identical. Usage: python make_algorithm_regression.py OUT.npz
"""
import sys
import tempfile

import numpy as np

from mechatron.experiments.runner import RunConfig, load_checkpoint, start_run

out = {}
with tempfile.TemporaryDirectory() as tmp:
    for algorithm, options in (("moeed", {"pop_size": 20, "second_pop_size": 40, "eef": 0.5}),
                               ("mode", {"pop_size": 20})):
        # the current kernel (v3; recorded again when kernels v1 and v2 were retired in 0.2.0)
        config = RunConfig(problem="serial-parallel-3dof", problem_options={"final_time": 1.0},
                           algorithm=algorithm, algorithm_options=options, evaluations=640, seed=7,
                           checkpoint_seconds=None)
        start_run(config, f"{tmp}/{algorithm}")
        state = load_checkpoint(f"{tmp}/{algorithm}/checkpoint.npz")["state"]
        out[f"{algorithm}_archive_X"] = state.archive.X
        out[f"{algorithm}_archive_F"] = state.archive.F
        out[f"{algorithm}_population_X"] = state.X
        out[f"{algorithm}_population_F"] = state.evaluation.F
        out[f"{algorithm}_population_violation_count"] = state.evaluation.violation_count
        out[f"{algorithm}_population_constraint_distance"] = state.evaluation.constraint_distance
        out[f"{algorithm}_evaluations"] = np.array(state.n_evaluations)
np.savez_compressed(sys.argv[1], **out)
print({k: np.shape(v) for k, v in out.items()})
