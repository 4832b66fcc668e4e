"""Forks: a run that continues another run's kept checkpoint under another budget or engine.

A run started with ``keep_checkpoints_at=(G, ...)`` (:func:`~mechatron.experiments.runner.start_run`)
keeps a copy of its checkpoint at each of those generations, ``kept/checkpoint_G.npz``.
:func:`fork_run` starts a new run directory from one of them: the engine state (with its random
generator), the history up to ``G`` and the wall time spent until then carry over, so the fork
is the run its configuration would have been from the start, bit for bit, whenever the source's
first ``G`` generations do not depend on its budget (DE alone and the hybrid's DE phase: seed
001's Table 2 runs the hybrid at many ``G_max`` on one DE trajectory per seed).

The fork's ``run.json`` says so in ``forked_from`` (source directory, generation, the source's
configuration); its ``timings`` include the source's time up to ``G``. A fork is resumed like
any run (:func:`~mechatron.experiments.runner.resume_run`).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any, Callable

from mechatron.algorithms.engine import engine_spec
from mechatron.experiments.config import CheckpointError, RunConfig, RunError, RunSummary, kept_checkpoint_name
from mechatron.experiments.lock import _RunLock
from mechatron.experiments.recorded import problem_as_recorded
from mechatron.experiments.runner import (_Driver, _initial_info, _refuse_existing, check_new_run_dir, load_checkpoint,
                                          read_run_info)

SHARED_FIELDS = ("problem", "problem_options", "seed", "robust")
"""What a fork keeps of its source's configuration (the algorithm, its options and the budget may change)."""


def kept_checkpoint(run_dir: str | os.PathLike, generation: int) -> Path:
    """The path of ``run_dir``'s kept checkpoint at ``generation`` (it may not exist)."""
    return Path(run_dir) / kept_checkpoint_name(generation)


def fork_run(source: str | os.PathLike, generation: int, config: RunConfig, out_dir: str | os.PathLike,
             progress: Callable[[dict], Any] | None = None) -> RunSummary:
    """Run ``config`` to completion in the new ``out_dir``, starting from ``source``'s kept checkpoint
    at ``generation`` (see the module docstring).

    Refused, with nothing written: a missing kept checkpoint (:class:`RunError`), a damaged one or one
    whose state is not at ``generation`` (:class:`CheckpointError`), a ``config`` whose problem, its
    options, seed or robust setting differ from the source's, or whose engine keeps another kind of
    state (ValueError naming the fields), an ``out_dir`` that holds a run (:class:`RunExistsError`).
    """
    if not isinstance(config, RunConfig):
        raise TypeError(f"config must be a RunConfig, got {type(config).__name__}")
    source, out = Path(source), Path(out_dir)
    path = kept_checkpoint(source, generation)
    if not path.is_file():
        raise RunError(f"{source} kept no checkpoint at generation {generation} ({path} is missing); start it "
                       f"with keep_checkpoints_at including {generation}")
    check_new_run_dir(out)
    data = load_checkpoint(path)
    try:
        parent = RunConfig.from_dict(data["config"])
    except ValueError as error:
        raise CheckpointError(f"the kept checkpoint {path} holds an invalid configuration: {error}") from None
    differ = [name for name in SHARED_FIELDS if getattr(parent, name) != getattr(config, name)]
    if differ:
        raise ValueError(f"a fork keeps its source's {', '.join(SHARED_FIELDS)}; {', '.join(differ)} differ "
                         f"from {source}'s")
    kind = engine_spec(config.algorithm).state_kind
    if data["engine"] != kind:
        raise ValueError(f"algorithm: {config.algorithm!r} keeps a {kind!r} state, but {path} holds a "
                         f"{data['engine']!r} state")
    state = data["state"]
    if int(state.generation) != int(generation):
        raise CheckpointError(f"the kept checkpoint {path} holds generation {state.generation}, not {generation}; "
                              f"it was left untouched")
    problem = problem_as_recorded(config, read_run_info(source), source)
    engine_cfg = config.engine_config()
    out.mkdir(parents=True, exist_ok=True)
    with _RunLock(out):
        _refuse_existing(out)
        info = _initial_info(config, engine_cfg, problem)
        info["forked_from"] = {"run": str(source), "generation": int(generation), "config": parent.to_dict()}
        elapsed, evaluating = float(data["elapsed_seconds"]), float(data["evaluation_seconds"])
        info["timings"].update(elapsed_seconds=elapsed, evaluation_seconds=evaluating)
        driver = _Driver(out, config, problem, engine_cfg, info, state, list(data["history"]), elapsed, progress,
                         data.get("fronts", []), evaluating)
        driver.write_info()
        driver.checkpoint()  # resumable from here on
        return driver.run()
