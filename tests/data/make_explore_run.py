"""Writes tests/data/explore_run: a real MOEED run on serial-parallel-3dof for the explorer's tests.

    PYTHONPATH=src python tests/data/make_explore_run.py

30,000 evaluations (eef 0.54, seed 1, checkpoints every 20 generations), about 20 s on 2 cores;
158 feasible non-dominated designs. Only run.json, history.csv and pareto.csv are kept (the
checkpoint is not needed to explore a completed run).
"""

import shutil
import tempfile
from pathlib import Path

from mechatron.experiments import RunConfig, start_run

OUT = Path(__file__).parent / "explore_run"

if __name__ == "__main__":
    config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", algorithm_options={"eef": 0.54},
                       evaluations=30000, seed=1, checkpoint_generations=20)
    with tempfile.TemporaryDirectory() as tmp:
        print(start_run(config, Path(tmp) / "run"))
        OUT.mkdir(exist_ok=True)
        for name in ("run.json", "history.csv", "pareto.csv"):
            shutil.copy(Path(tmp) / "run" / name, OUT / name)
