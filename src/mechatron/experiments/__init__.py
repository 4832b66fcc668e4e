"""Optimisation runs on disk: resumable, reproducible, checkpointed (see :mod:`mechatron.experiments.runner`).

>>> from mechatron.experiments import RunConfig, start_run, resume_run
>>> config = RunConfig(problem="pymoo:zdt1", evaluations=3000, seed=1,
...                    algorithm_options={"pop_size": 20, "second_pop_size": 40})
>>> summary = start_run(config, "runs/zdt1")          # doctest: +SKIP
>>> summary = resume_run("runs/zdt1")                 # doctest: +SKIP

This package imports neither the command line nor plotting.
"""

from mechatron.experiments import runner
from mechatron.experiments.runner import *  # noqa: F401,F403 (the names in runner.__all__)

__all__ = list(runner.__all__)
