"""Optimisation runs on disk: resumable, reproducible, checkpointed (see :mod:`mechatron.experiments.runner`).

>>> from mechatron.experiments import RunConfig, start_run, resume_run
>>> config = RunConfig(problem="pymoo:zdt1", evaluations=3000, seed=1,
...                    algorithm_options={"pop_size": 20, "second_pop_size": 40})
>>> summary = start_run(config, "runs/zdt1")          # doctest: +SKIP
>>> summary = resume_run("runs/zdt1")                 # doctest: +SKIP

This package imports neither the command line nor plotting.
"""

from mechatron.experiments.runner import (
    ALGORITHMS,
    CHECKPOINT_VERSION,
    CheckpointError,
    RunConfig,
    RunError,
    RunExistsError,
    RunInUseError,
    RunSummary,
    load_checkpoint,
    load_front,
    read_run_info,
    resume_run,
    start_run,
)

__all__ = [
    "ALGORITHMS",
    "CHECKPOINT_VERSION",
    "CheckpointError",
    "RunConfig",
    "RunError",
    "RunExistsError",
    "RunInUseError",
    "RunSummary",
    "load_checkpoint",
    "load_front",
    "read_run_info",
    "resume_run",
    "start_run",
]
