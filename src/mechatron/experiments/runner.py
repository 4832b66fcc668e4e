"""Resumable, reproducible optimisation runs on disk.

A run is a :class:`RunConfig` (problem, algorithm, budget, seed) driven through the
ask/tell :class:`~mechatron.algorithms.MOEEDEngine` (``moeed``, ``mode``) or
:class:`~mechatron.algorithms.HybridEngine` (``hybrid``, ``de``: single-objective) or
:class:`~mechatron.algorithms.pymoo_engine.PymooEngine` (pymoo's ``nsga2``, ``gde3``, ``spea2``,
``smsemoa``, ``agemoea``; their front is the feasible non-dominated part of pymoo's ``opt``) in a run
directory::

    from mechatron.experiments import RunConfig, start_run, resume_run

    config = RunConfig(problem="serial-parallel-3dof", algorithm="moeed", evaluations=960_000, seed=1,
                       algorithm_options={"eef": 0.54})
    summary = start_run(config, "runs/moeed-s1")      # ... killed? then:
    summary = resume_run("runs/moeed-s1")

Files in the run directory:

- ``run.json``: the full configuration, the resolved :class:`MOEEDConfig`, the seed,
  versions (mechatron, numpy, numba, pymoo, python; ``host``: the CPU, its instruction sets and
  numba's target, :func:`~mechatron.experiments.host.host_info`), ``problem.describe()`` (variant,
  corrections, ``kernel``), ``kernel_changes`` (resumes that moved a run off a retired kernel:
  :mod:`~mechatron.experiments.recorded`), the status (``"running"``, ``"interrupted"``,
  ``"failed"`` with ``"error"``, ``"complete"``) and ``timings``: ``created``, ``last_started``,
  ``finished`` (UTC times), ``sessions``, ``elapsed_seconds`` (the run's wall time) and
  ``evaluation_seconds`` (the wall time inside the problem's evaluations, :class:`EvaluationClock`),
  both summed over the sessions of a resumed run: their ratio is the evaluator's share, the rest is
  the run's overhead.
  Written at the start (and at each resume) and last of all at the end: ``"complete"`` in
  ``run.json`` means every other file is final.
- ``checkpoint.npz``: configuration, engine state (with its random generator) and the
  history so far, written atomically (temporary file, fsync, ``os.replace``, directory
  fsync) every ``checkpoint_seconds`` and/or every ``checkpoint_generations`` generations,
  and at the end. It is data (:mod:`mechatron.statedata`): a JSON tree and numpy arrays in
  an uncompressed ``.npz``, read with ``allow_pickle=False``, each state from its engine's
  ``to_data``/``from_data`` (a generator as its ``bit_generator.state``), checked against a
  sha256 of the tree and the arrays, so a truncated or damaged file is reported, never
  half-read. The digest sits in the same file: it detects damage, not tampering. Safe to open
  from anywhere: a crafted file can at worst be refused. One exception is data only in part:
  a pymoo engine's ``Algorithm`` object is stored as its pickle (a uint8 array), read by an
  unpickler that resolves only the classes and functions named in
  :data:`~mechatron.algorithms.pymoo_engine.PYMOO_PICKLE_GLOBALS` (pymoo's operators, numpy's
  array constructors), never ``os``, ``subprocess``, ``builtins.eval`` or the like.
  Load one with :func:`load_checkpoint`. Earlier runs wrote ``checkpoint.pkl``
  (format version 1, a pickle): :func:`resume_run` still reads it, with the same kind of
  unpickler restricted to our state classes, numpy and that pymoo list, and replaces it by
  ``checkpoint.npz`` at its first checkpoint.
- ``front_live.npz`` (at each checkpoint): the front of the moment, data only, for the
  explorer: ``X`` (n, n_var), ``F`` (n, n_obj), ``generation``, ``n_evaluations`` and
  ``archive`` (False for hybrid and de, which keep none; X and F are then empty). Read it with
  :func:`load_live_front`.
- ``history.csv``: one row per generation (:meth:`MOEEDEngine.history_row` plus
  ``elapsed_seconds``), rewritten atomically right after each checkpoint (and at each
  resume, from the checkpoint), so it matches the checkpoint.
- ``pareto.csv`` (at completion): one row per archive member, in archive order: the design
  vector (columns ``problem.variable_names``, else ``x1..xn``), the objectives
  (``problem.objective_names``, else ``f1..fm``) and, for problems with
  ``physical_parameters``, ``mass_1..5, com_distance_1..5, com_angle_1..5, inertia_1..5,
  length_1..5, gains_1..9``. Floats are written with ``repr`` (exact round trip); a row
  becomes a design file with ``mechatron export RUN --row K --out design.json``
  (:func:`design_from_pareto`).
  ``pareto.parquet`` holds the same table when ``pyarrow`` is importable. For ``hybrid``
  and ``de`` it has one row: the best design (Mezura-Coello: best feasible J, else least
  violation).
- ``fronts.npz`` (at completion, multi-objective engines): ``evaluations`` (K,) and ``F_0 .. F_{K-1}``,
  the front's objectives each time another ``1 / FRONT_SNAPSHOTS`` of the budget was spent
  (and at the end), for indicator-against-evaluations plots; checkpointed with the history.
- ``best.json`` (at completion, ``hybrid`` and ``de``): the best design ``x``, its
  objective ``F``, ``status`` (feasible, infeasible, failed), violation count and constraint
  distance, the phase that found it, the fine search's outcome (``sqp``) and, for problems
  with ``physical_parameters``, those.
- ``.lock``: ``fcntl.flock``-ed while a process runs in the directory (it holds that process's
  id). It stays in a finished run, unlocked and harmless: only a held lock means "in use".

Reading a run directory: its files are untrusted input (a run travels). :func:`read_run_info`,
:func:`read_pareto` (and :func:`load_front`, :func:`design_from_pareto`), :func:`read_history`,
:func:`read_best` and :func:`read_fronts` check sizes, encodings, nesting, types and ranges, and
that the files agree with ``run.json`` (e.g. ``pareto.csv`` has ``summary.archive_size`` rows);
a failure is a :class:`RunFileError` naming the file and the field or line, and nothing is
changed. :func:`check_output_file` says whether a command may write a user-named file (never a
run's own file; an existing one only when forced).

Determinism: every random draw comes from the generator in the engine state, seeded by
``seed``; checkpoints are taken only between generations and change nothing, so timing
never affects results. A run killed at any moment (SIGKILL included) and resumed ends
with the same ``pareto.csv``, byte for byte, and the same history (``elapsed_seconds``
aside) as an uninterrupted run. An exception between generations (Ctrl-C, or an error
raised by the ``progress`` callback) checkpoints the last completed generation before it
propagates; ``run.json`` then says ``"interrupted"`` (``"failed"`` with the error for any other
exception, a write that failed included: :class:`RunWriteError` names the file and the way out).
``resume`` never reruns a complete run, and refuses an incomplete one whose checkpoint is gone
(``restart=True`` starts it again from zero, removing :func:`restart_overwrites`).

This module imports neither the command line nor plotting.
"""

from __future__ import annotations

import contextlib
import errno
import io
import math
import os
import platform
import time
from dataclasses import replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mechatron import __version__
from mechatron.algorithms.dominance import evaluate  # noqa: F401 (re-exported)
from mechatron.algorithms.engine import Engine, engine_spec
from mechatron.experiments.host import host_info
from mechatron.io import write_bytes_atomic, write_json_atomic
from mechatron.problems import problem_names
from mechatron.experiments.config import ALGORITHMS, BEST, CHECKPOINT, CHECKPOINT_VERSION, CheckpointError, FRONTS, FRONT_LIVE, FRONT_SNAPSHOTS, HISTORY, KEPT_DIR, LEGACY_CHECKPOINT, PARETO, PARETO_PARQUET, RUN_JSON, RunConfig, RunError, RunExistsError, RunFileError, RunInUseError, RunSummary, RunWriteError, _STOP, kept_checkpoint_name, request_stop
from mechatron.experiments.lock import _RunLock, _refuse_if_locked
from mechatron.experiments.recorded import (KERNEL_CHANGES, RECORDED_BEFORE, KernelRetiredError,  # noqa: F401
                                            kernel_change, problem_as_recorded)
from mechatron.experiments.checkpoints import _checkpoint_bytes, load_checkpoint, load_live_front
from mechatron.experiments.timings import EvaluationClock, recorded_seconds
from mechatron.experiments.historyfiles import HistoryEncoder
from mechatron.experiments.runfiles import _csv_bytes, _describe, _existing_run_files, _names, _now, _pareto_table, _remove_stale_temporaries, check_output_file, design_from_pareto, load_front, read_best, read_fronts, read_history, read_pareto, read_run_info, run_design

# The names the runner's parts define, re-exported: ``mechatron.experiments.runner`` stays the one
# place callers and tests import the run's API from (private helpers included).
from mechatron.experiments.runfiles import (  # noqa: E402,F401
    MAX_RUN_JSON_BYTES, MAX_TABLE_BYTES, RUN_STATUSES, _Fields, _HISTORY_TEXT, _cell, _check_run_info,
    _csv_rows, _decode_text, _dt, _history_cell, _is_finite_number, _is_number, _require_complete, csv,
    read_json_file, read_limited, short_repr
)
from mechatron.experiments.checkpoints import (  # noqa: E402,F401
    DataError, _CHECKPOINT_HINT, _EnvelopeUnpickler, _checked_checkpoint, _engine_kind,
    _load_legacy_checkpoint, data_file_bytes, hashlib, load_npz, pickle, read_data_file,
    restricted_loads
)
from mechatron.experiments.config import (  # noqa: E402,F401
    Archive, CHECKPOINT_FORMAT, Evaluation, LEGACY_CHECKPOINT_VERSION, LOCK, NUMPY_PICKLE_GLOBALS,
    PYMOO_PICKLE_GLOBALS, PYMOO_PREFIX, _Front, _LEGACY_GLOBALS, _RUN_FILES, _check_robust, _is_int,
    _json_canonical, dataclass, field, fields, get_problem, robust_problem, threading
)
from mechatron.experiments.lock import (  # noqa: E402,F401
    _in_use_message
)

__all__ = [
    "ALGORITHMS",
    "CHECKPOINT_VERSION",
    "CheckpointError",
    "KernelRetiredError",
    "RunConfig",
    "RunError",
    "RunExistsError",
    "RunFileError",
    "RunInUseError",
    "RunSummary",
    "RunWriteError",
    "check_new_run_dir",
    "check_output_file",
    "design_from_pareto",
    "load_checkpoint",
    "load_front",
    "load_live_front",
    "read_best",
    "read_fronts",
    "read_history",
    "read_pareto",
    "read_run_info",
    "problem_as_recorded",
    "request_stop",
    "restart_overwrites",
    "resume_run",
    "run_design",
    "start_run",
]


# -- the run ------------------------------------------------------------------------------
def _versions() -> dict:
    import numba
    import pymoo

    return {"mechatron": __version__, "numpy": np.__version__, "numba": numba.__version__,
            "pymoo": getattr(pymoo, "__version__", "unknown"), "python": platform.python_version(),
            "platform": platform.platform(), "host": host_info()}


def _engine(config: RunConfig, engine_cfg) -> Engine:
    """The engine of ``config.algorithm`` over its planned ``engine_cfg`` (:data:`~mechatron.algorithms.engine.ENGINES`)."""
    return engine_spec(config.algorithm).engine(engine_cfg)


def _initial_info(config: RunConfig, engine_cfg, problem) -> dict:
    now = _now()
    robust = {} if config.robust is None else {"simulations_per_evaluation": int(problem.n_scenarios)}
    return {
        **robust,
        "status": "running",
        "config": config.to_dict(),
        "seed": config.seed,
        "engine_config": _engine(config, engine_cfg).config_record(),
        "problem": _describe(problem, config),
        "variable_names": _names(problem, "variable_names", "x", int(problem.n_var)),
        "objective_names": _names(problem, "objective_names", "f", int(problem.n_obj)),
        "objective_labels": _names(problem, "objective_labels", "f", int(problem.n_obj)),
        "versions": _versions(),
        "mechatron_version": __version__,
        "timings": {"created": now, "last_started": now, "finished": None, "elapsed_seconds": 0.0,
                    "evaluation_seconds": 0.0, "sessions": 1},
        "files": {},
        "summary": None,
    }


def _paths(out_dir: Path, parquet: bool, artifacts=()) -> dict:
    """The files of a finished run by key; ``artifacts``: the engine's extra files (key: the name's stem)."""
    paths = {"run": out_dir / RUN_JSON, "checkpoint": out_dir / CHECKPOINT, "history": out_dir / HISTORY,
             "pareto": out_dir / PARETO}
    if parquet:
        paths["pareto_parquet"] = out_dir / PARETO_PARQUET
    paths.update({Path(name).stem: out_dir / name for name in artifacts})
    return paths


class _Driver:
    """The generation loop of one process on one run directory (the lock is held)."""

    def __init__(self, out_dir: Path, config: RunConfig, problem, engine_cfg, info: dict, state, history: list,
                 elapsed: float, progress, fronts: list | None = None, evaluation_seconds: float = 0.0, keep=()):
        self.out, self.config, self.problem, self.info = out_dir, config, problem, info
        self.clock = EvaluationClock(evaluation_seconds)
        self.engine = _engine(config, engine_cfg)
        self.state = state if state is not None else self.engine.start(problem, config.seed)
        self.fronts = list(fronts or [])  # (evaluations, archive F) snapshots, for indicator-vs-evaluations
        self.history, self.elapsed_before, self.progress = history, float(elapsed), progress
        self.started = time.perf_counter()
        self.saved_rows = len(history) if state is not None else -1  # rows in the checkpoint on disk
        self.keep = frozenset(int(g) for g in keep)  # generations whose checkpoint is kept, for forks (experiments.fork)
        self.encoder = HistoryEncoder()  # each history row encoded once, for every checkpoint after

    def elapsed(self) -> float:
        return self.elapsed_before + (time.perf_counter() - self.started)

    def write(self, name: str, data: bytes | None = None, info: dict | None = None) -> None:
        """``data`` (or ``info`` as JSON) into the run's file ``name``, atomically; an OSError (disk full,
        read-only directory, ...) becomes a :class:`RunWriteError` naming the file and the way out."""
        path = self.out / name
        try:
            if info is not None:
                write_json_atomic(path, info)
            else:
                write_bytes_atomic(path, data)
        except OSError as error:
            why = "the disk is full" if error.errno in (errno.ENOSPC, errno.EDQUOT) else \
                (error.strerror or str(error))
            free = "free some space" if error.errno in (errno.ENOSPC, errno.EDQUOT) else "fix that"
            raise RunWriteError(f"cannot write {path}: {why} ({type(error).__name__} {error.errno}); the last "
                                f"checkpoint is intact: {free}, then `mechatron resume {self.out}`") from None

    def checkpoint(self) -> None:
        self.write(CHECKPOINT, self.checkpoint_bytes())
        self.saved_rows = len(self.history)
        if (self.out / LEGACY_CHECKPOINT).exists():  # superseded by the data checkpoint just written
            with contextlib.suppress(OSError):
                (self.out / LEGACY_CHECKPOINT).unlink()
        self.write_live_front()
        self.write_history()

    def keep_checkpoint(self) -> None:
        """A copy of this generation's checkpoint, ``kept/checkpoint_G.npz``, that forks start from."""
        (self.out / KEPT_DIR).mkdir(exist_ok=True)
        self.write(kept_checkpoint_name(int(self.state.generation)), self.checkpoint_bytes())

    def checkpoint_bytes(self) -> bytes:
        return _checkpoint_bytes(self.config, self.state, self.history, self.elapsed(), self.fronts, self.clock.seconds,
                                 history_json=self.encoder.json_text(self.history))

    def write_live_front(self) -> None:
        """``front_live.npz``: the front at this checkpoint, data only, for the explorer (module docstring)."""
        state, n_var, n_obj = self.state, int(self.problem.n_var), int(self.problem.n_obj)
        archive = self.engine.front(state) if self.engine.keeps_archive else None
        X = np.zeros((0, n_var)) if archive is None else np.asarray(archive[0], dtype=float).reshape(-1, n_var)
        F = np.zeros((0, n_obj)) if archive is None else np.asarray(archive[1], dtype=float).reshape(-1, n_obj)
        buffer = io.BytesIO()
        np.savez(buffer, X=X, F=F, generation=np.int64(state.generation), n_evaluations=np.int64(state.n_evaluations),
                 archive=np.bool_(archive is not None))
        self.write(FRONT_LIVE, buffer.getvalue())

    def write_history(self) -> None:
        self.write(HISTORY, self.encoder.csv_bytes(self.history))

    def write_info(self) -> None:
        self.write(RUN_JSON, info=self.info)

    def run(self) -> RunSummary:
        with self.clock.timing(self.problem):
            return self._run()

    def _run(self) -> RunSummary:
        c, engine, state = self.config, self.engine, self.state
        last_time, since = time.perf_counter(), 0
        consistent = True  # state and history agree (between generations)
        try:
            while not engine.finished(state):
                consistent, before = False, int(state.generation)
                state = self.state = engine.step(state, self.problem)  # a generation (hybrid: or the fine search)
                self.snapshot()
                row = engine.history_row(state)
                row["elapsed_seconds"] = self.elapsed()
                self.history.append(row)
                consistent = True
                since += 1
                if int(state.generation) != before and int(state.generation) in self.keep:
                    self.keep_checkpoint()
                now = time.perf_counter()
                if (c.checkpoint_generations is not None and since >= c.checkpoint_generations) or \
                        (c.checkpoint_seconds is not None and now - last_time >= c.checkpoint_seconds):
                    self.checkpoint()
                    last_time, since = time.perf_counter(), 0
                if self.progress is not None:
                    self.progress(dict(row))
                if _STOP.is_set():
                    raise KeyboardInterrupt  # between generations (request_stop): this one is checkpointed
            return self.finish()  # a write that fails here (disk full) leaves run.json "failed", not "running"
        except BaseException as error:
            self.record_stop(error, consistent)
            raise

    def record_stop(self, error: BaseException, consistent: bool) -> None:
        """After ``error`` stopped the run: checkpoint the last completed generation if it is not saved
        (mid-generation: the last checkpoint stands), then ``run.json`` says interrupted (Ctrl-C, SIGTERM,
        SIGHUP) or failed with the error, even when the checkpoint could not be written (disk full)."""
        with contextlib.suppress(Exception):
            if consistent and self.saved_rows != len(self.history):
                self.checkpoint()
        with contextlib.suppress(Exception):
            if isinstance(error, (KeyboardInterrupt, SystemExit)):
                self.info["status"] = "interrupted"
            else:
                self.info.update(status="failed", error=f"{type(error).__name__}: {error}")
            self.info["timings"].update(elapsed_seconds=self.elapsed(), evaluation_seconds=self.clock.seconds)
            self.write_info()

    def snapshot(self) -> None:
        """Keep the front's objectives each time another ``1 / FRONT_SNAPSHOTS`` of the budget is spent."""
        if not self.engine.keeps_archive:
            return
        step = self.config.evaluations / FRONT_SNAPSHOTS
        done = self.fronts[-1][0] if self.fronts else 0
        n = int(self.state.n_evaluations)
        if not self.fronts or n >= self.config.evaluations or math.floor(n / step) > math.floor(done / step):
            self.fronts.append((n, np.array(self.engine.front(self.state)[1], dtype=float)))

    def write_fronts(self) -> None:
        arrays = {"evaluations": np.array([n for n, _ in self.fronts], dtype=np.int64)}
        arrays.update({f"F_{k}": F for k, (_, F) in enumerate(self.fronts)})
        buffer = io.BytesIO()
        np.savez(buffer, **arrays)
        self.write(FRONTS, buffer.getvalue())

    def finish(self) -> RunSummary:
        state, out = self.state, self.out
        if self.saved_rows != len(self.history):
            self.checkpoint()
        else:
            self.write_history()
        engine = self.engine
        artifacts = engine.artifacts(state, self.problem)  # e.g. best.json: the single objective's best design
        run = {"problem": self.config.problem, "problem_options": self.config.problem_options,
               "algorithm": self.config.algorithm}
        for name, record in artifacts.items():
            self.write(name, info={**run, **record})
        front_X, front_F = engine.front(state)
        header, columns = _pareto_table(self.problem, front_X, front_F)
        self.write(PARETO, _csv_bytes(header, zip(*columns) if len(front_X) else []))
        parquet = _write_parquet(out / PARETO_PARQUET, header, columns, self.write)
        if engine.keeps_archive:
            self.write_fronts()
        elapsed = self.elapsed()
        paths = _paths(out, parquet, artifacts)
        if engine.keeps_archive:
            paths["fronts"] = out / FRONTS
        summary = {"generations": int(state.generation), "evaluations": int(state.n_evaluations),
                   "failed_evaluations": int(state.n_failed), "archive_size": len(front_X),
                   "elapsed_seconds": elapsed, **engine.summary(artifacts)}
        self.info.update(status="complete", summary=summary, files={k: p.name for k, p in paths.items()})
        self.info["timings"].update(finished=_now(), elapsed_seconds=elapsed, evaluation_seconds=self.clock.seconds)
        self.write_info()  # last: "complete" means every file above is final
        return RunSummary(out_dir=out, status="complete", generations=summary["generations"],
                          evaluations=summary["evaluations"], archive_size=summary["archive_size"],
                          elapsed_seconds=elapsed, paths=paths, budget=self.config.evaluations,
                          best=summary.get("best"), evaluation_seconds=self.clock.seconds)


def _write_parquet(path: Path, header: list[str], columns: list[np.ndarray], write) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    table = pa.table({name: pa.array(np.asarray(col, dtype=float)) for name, col in zip(header, columns)})
    buffer = pa.BufferOutputStream()
    pq.write_table(table, buffer)
    write(path.name, buffer.getvalue().to_pybytes())
    return True


def _refuse_existing(out: Path) -> None:
    existing = _existing_run_files(out)
    if existing:
        raise RunExistsError(f"{out} already holds a run ({', '.join(existing)}); nothing was changed. "
                             f"Continue it with `mechatron resume {out}` or choose another --out")


def check_new_run_dir(out_dir: str | os.PathLike) -> None:
    """Whether a new run may start in ``out_dir`` (touches nothing): :class:`RunError` if it is
    not a directory, :class:`RunInUseError` if a process runs there, :class:`RunExistsError` if
    it already holds a run."""
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise RunError(f"{out} exists and is not a directory; choose another --out")
    if out.exists():
        _refuse_if_locked(out)
        _refuse_existing(out)


def _with_executor(problem, executor):
    """``problem`` evaluating on ``executor`` (a ``distributed.Client``); results are unchanged."""
    if executor is None:
        return problem
    from mechatron.problems.base import CoDesignProblem

    if not isinstance(problem, CoDesignProblem):
        raise ValueError(f"evaluations on a cluster need a mechatron problem ({', '.join(problem_names())}); "
                         f"run the whole run as a task instead")
    problem.executor = executor
    return problem


def start_run(config: RunConfig, out_dir: str | os.PathLike,
              progress: Callable[[dict], Any] | None = None, executor=None, keep_checkpoints_at=()) -> RunSummary:
    """Run ``config`` to completion in a new run directory ``out_dir`` (created if needed).

    ``progress(row)`` is called after each generation with its history row; ``executor`` (a
    ``distributed.Client``) evaluates each generation on a cluster, with the same results. Raises
    ValueError for a problem that cannot be built, :class:`RunExistsError` if ``out_dir``
    already holds a run (nothing is touched: use :func:`resume_run` or another directory),
    :class:`RunInUseError` if another process runs in it. ``keep_checkpoints_at``: generations whose
    checkpoint is also kept as ``kept/checkpoint_G.npz``, for :func:`mechatron.experiments.fork.fork_run`.
    """
    if not isinstance(config, RunConfig):
        raise TypeError(f"config must be a RunConfig, got {type(config).__name__}")
    out = Path(out_dir)
    check_new_run_dir(out)
    problem = _with_executor(config.build_problem(), executor)  # before touching anything
    engine_cfg = config.engine_config()
    out.mkdir(parents=True, exist_ok=True)
    with _RunLock(out):
        _refuse_existing(out)  # again, now that no one else can be starting here
        info = _initial_info(config, engine_cfg, problem)
        driver = _Driver(out, config, problem, engine_cfg, info, None, [], 0.0, progress, keep=keep_checkpoints_at)
        driver.write_info()
        return driver.run()


def _result_files(info: dict) -> dict:
    """The result files ``run.json`` lists (name -> file name), the checkpoint aside: a complete run
    does not need it."""
    files = info.get("files") if isinstance(info.get("files"), dict) else {}
    return {k: v for k, v in files.items() if k != "checkpoint" and isinstance(v, str)}


def _completed_summary(out: Path, info: dict) -> RunSummary | None:
    summary = info.get("summary") or {}
    paths = {k: out / v for k, v in _result_files(info).items()}
    if info.get("status") != "complete" or not paths or not all(p.exists() for p in paths.values()):
        return None
    if (out / CHECKPOINT).exists():
        paths["checkpoint"] = out / CHECKPOINT
    return RunSummary(out_dir=out, status="complete", generations=int(summary.get("generations", 0)),
                      evaluations=int(summary.get("evaluations", 0)),
                      archive_size=int(summary.get("archive_size", 0)),
                      elapsed_seconds=float(summary.get("elapsed_seconds", 0.0)), paths=paths,
                      already_complete=True, message=f"the run in {out} is already complete; nothing to do",
                      evaluation_seconds=recorded_seconds(info, "evaluation_seconds"),
                      budget=(info.get("config") or {}).get("evaluations"), best=summary.get("best"))


_PROGRESS_FILES = (CHECKPOINT, LEGACY_CHECKPOINT, FRONT_LIVE, HISTORY, FRONTS, PARETO, PARETO_PARQUET, BEST)


def restart_overwrites(out_dir: str | os.PathLike) -> list[str]:
    """The files of ``out_dir`` that ``resume_run(out_dir, restart=True)`` removes before starting the run
    again from zero (its checkpoint, history and any results)."""
    return [name for name in _PROGRESS_FILES if (Path(out_dir) / name).exists()]


def resume_run(out_dir: str | os.PathLike, progress: Callable[[dict], Any] | None = None,
               executor=None, restart: bool = False, accept_kernel_change: bool = False,
               keep_checkpoints_at=()) -> RunSummary:
    """Continue the run in ``out_dir`` from its last checkpoint (or from the start if it was
    killed before its first checkpoint) to completion.

    A completed run is never rerun: its summary comes back with ``already_complete=True`` (or, with a
    result file missing, :class:`RunError`). An incomplete run whose checkpoint is gone after it had
    checkpointed (``history.csv`` is there) raises :class:`RunError` naming the way out:
    ``restart=True`` removes :func:`restart_overwrites` and starts it again from zero (same seed,
    same results). A corrupt checkpoint or ``run.json`` raises :class:`CheckpointError` naming the
    file. A run recorded on a retired kernel raises :class:`KernelRetiredError` naming the release
    that resumes it bit for bit; ``accept_kernel_change=True`` continues it on the current kernel and
    appends ``{session, old, new, date}`` to ``run.json``'s ``kernel_changes``. Whatever is refused
    changes nothing in the directory. ``keep_checkpoints_at``: as for :func:`start_run`.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise RunError(f"no run directory {out}")
    if not _existing_run_files(out):
        raise RunError(f"{out} holds no run (no {RUN_JSON} or {CHECKPOINT}); start one with `mechatron optimize "
                       f"--out {out}`")
    with _RunLock(out):
        info = read_run_info(out) if (out / RUN_JSON).exists() else None
        if info is not None and info.get("status") == "complete":  # left as it is, always
            done = _completed_summary(out, info)
            if done is not None:
                return done
            missing = [v for v in _result_files(info).values() if not (out / v).exists()] or ["its list of files"]
            raise RunError(f"the run in {out} is complete, but {', '.join(missing)} is missing; nothing was changed "
                           f"(a complete run is never run again): restore the file from a copy, or start the run "
                           f"anew into another --out with the configuration in {out / RUN_JSON}")
        checkpoint = next((out / n for n in (CHECKPOINT, LEGACY_CHECKPOINT) if (out / n).exists()), None)
        if restart:
            if info is None:
                raise RunError(f"{out} has no {RUN_JSON}, so it cannot be started again; nothing was changed")
            checkpoint = None
        if checkpoint is not None:
            data = load_checkpoint(checkpoint)
            try:
                config = RunConfig.from_dict(data["config"])
            except ValueError as error:
                raise CheckpointError(f"the checkpoint {checkpoint} holds an invalid configuration: "
                                      f"{error}") from None
            if info is not None and info["config"] != config.to_dict():
                raise CheckpointError(f"{out / RUN_JSON} and {checkpoint} describe different runs; "
                                      "nothing was changed")
            if data["engine"] != engine_spec(config.algorithm).state_kind:
                raise CheckpointError(f"the checkpoint {checkpoint} holds a {data['engine']!r} state, not the "
                                      f"{config.algorithm!r} run's; nothing was changed")
            state, history, elapsed = data["state"], data["history"], float(data.get("elapsed_seconds", 0.0))
            fronts, evaluating = data.get("fronts", []), float(data.get("evaluation_seconds", 0.0))
        elif info is not None:
            lost = restart_overwrites(out)
            if lost and not restart:  # it had checkpointed: starting over would overwrite its history
                raise RunError(f"the run in {out} is {info.get('status', 'incomplete')} and its checkpoint "
                               f"{CHECKPOINT} is missing, so it cannot continue; nothing was changed. "
                               f"`mechatron resume {out} --restart` starts it again from zero (same configuration "
                               f"and seed, same results) and overwrites {', '.join(lost)}")
            try:  # killed before its first checkpoint, or --restart: start again (same seed, same run)
                config = RunConfig.from_dict(info["config"])
            except ValueError as error:
                raise CheckpointError(f"{out / RUN_JSON} holds an invalid configuration: {error}") from None
            elapsed = 0.0 if restart else recorded_seconds(info, "elapsed_seconds") or 0.0
            evaluating = 0.0 if restart else recorded_seconds(info, "evaluation_seconds") or 0.0
            state, history, fronts = None, [], []
            if restart:
                problem_as_recorded(config, info, out, accept_kernel_change)  # before anything is removed
                for name in lost:
                    (out / name).unlink()
        else:
            raise RunError(f"{out} holds no {RUN_JSON} or {CHECKPOINT} to resume from")
        retired = kernel_change(config, info, out)
        problem = _with_executor(problem_as_recorded(config, info, out, accept_kernel_change), executor)
        engine_cfg = config.engine_config()
        fresh = _initial_info(config, engine_cfg, problem)
        if info is None:
            info = fresh
        else:
            info.pop("error", None)
            info.update(status="running", engine_config=fresh["engine_config"], versions=fresh["versions"],
                        summary=None, files={})
            timings = info.setdefault("timings", {})
            timings.update(last_started=_now(), finished=None, elapsed_seconds=elapsed, evaluation_seconds=evaluating,
                           sessions=int(timings.get("sessions", 1)) + 1)
            if retired is not None:  # accepted: the run goes on on the current kernel, and says so
                info["problem"] = fresh["problem"]
                info[KERNEL_CHANGES] = [*info.get(KERNEL_CHANGES, []), {
                    "session": timings["sessions"], "old": retired.kernel, "new": retired.current,
                    "date": timings["last_started"], "mechatron": __version__}]
        _remove_stale_temporaries(out)
        driver = _Driver(out, config, problem, engine_cfg, info, state, history, elapsed, progress, fronts,
                         evaluating, keep=keep_checkpoints_at)
        driver.write_info()
        if state is not None:
            driver.write_history()  # history.csv matches the checkpoint we continue from
        return driver.run()
