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
  corrections), the status (``"running"``, ``"interrupted"``, ``"failed"`` with ``"error"``,
  ``"complete"``) and timings.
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
import csv
import datetime as _dt
import errno
import hashlib
import io
import json
import math
import os
import pickle
import platform
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mechatron import __version__
from mechatron.algorithms.archive import Archive
from mechatron.algorithms.dominance import Evaluation, evaluate
from mechatron.algorithms.hybrid import HybridConfig, HybridEngine, HybridState
from mechatron.algorithms.moeed import EngineState, MOEEDConfig, MOEEDEngine, check_moeed_eef
from mechatron.algorithms import ALGORITHMS as _ALGORITHM_CLASSES, SINGLE_OBJECTIVE
from mechatron.algorithms.pymoo_engine import (PYMOO_ALGORITHMS, PYMOO_PICKLE_GLOBALS, PymooConfig, PymooEngine,
                                               PymooState, _Front)
from mechatron.experiments.host import host_info
from mechatron.algorithms.pymoo_peers import PEERS, check_applies
from mechatron.io import read_json_file, read_limited, short_repr, write_bytes_atomic, write_json_atomic
from mechatron.statedata import (NUMPY_PICKLE_GLOBALS, DataError, data_file_bytes, load_npz, read_data_file,
                                 restricted_loads)
from mechatron.problems import get_problem, problem_names

__all__ = [
    "ALGORITHMS",
    "CHECKPOINT_VERSION",
    "CheckpointError",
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

ALGORITHMS = tuple(_ALGORITHM_CLASSES) + tuple(PYMOO_ALGORITHMS)
"""Algorithm names accepted by :class:`RunConfig`: ours, then pymoo's (:mod:`mechatron.algorithms.pymoo_engine`)."""

PYMOO_PREFIX = "pymoo:"
CHECKPOINT_FORMAT = "mechatron.run-checkpoint"
CHECKPOINT_VERSION = 2  # 2: checkpoint.npz (data); 1: checkpoint.pkl (a pickle; read with an allow-list)
LEGACY_CHECKPOINT_VERSION = 1

RUN_JSON, CHECKPOINT, HISTORY, PARETO, PARETO_PARQUET, LOCK = (
    "run.json", "checkpoint.npz", "history.csv", "pareto.csv", "pareto.parquet", ".lock")
LEGACY_CHECKPOINT, FRONT_LIVE = "checkpoint.pkl", "front_live.npz"
BEST, FRONTS = "best.json", "fronts.npz"
FRONT_SNAPSHOTS = 40  # fronts.npz: the front each time another 1/40 of the budget is spent
_RUN_FILES = (RUN_JSON, CHECKPOINT, LEGACY_CHECKPOINT, FRONT_LIVE, HISTORY, PARETO, PARETO_PARQUET, BEST, FRONTS)
_STATE_CLASSES = {"moeed": EngineState, "hybrid": HybridState, "pymoo": PymooState}  # engine kind -> state
_LEGACY_GLOBALS = NUMPY_PICKLE_GLOBALS | PYMOO_PICKLE_GLOBALS | {
    f"{cls.__module__}.{cls.__qualname__}" for cls in (EngineState, HybridState, PymooState, _Front, Evaluation,
                                                        Archive)}
"""What a version-1 ``checkpoint.pkl`` may refer to: our state classes, numpy's data and pymoo's
algorithms (:data:`~mechatron.algorithms.pymoo_engine.PYMOO_PICKLE_GLOBALS`); nothing else is resolved."""
_ENGINE_FIELDS = tuple(f.name for f in fields(MOEEDConfig))
_OPTION_FIELDS = tuple(n for n in _ENGINE_FIELDS if n not in ("max_generations", "max_evaluations"))  # the budget's
_HYBRID_OPTIONS = tuple(f.name for f in fields(HybridConfig) if f.name != "switch_generation")  # derived from the budget
_DE_OPTIONS = ("pop_size", "F", "CR", "bound_handling")


# -- errors ---------------------------------------------------------------------------
class RunError(RuntimeError):
    """A run directory cannot be used as asked (the message says why and what to do)."""


class RunInUseError(RunError):
    """Another process holds the run directory's lock."""


class RunExistsError(RunError):
    """``start_run`` into a directory that already holds a run."""


class CheckpointError(RunError):
    """A checkpoint (or ``run.json``) is unreadable, corrupt or inconsistent; nothing was changed."""


class RunWriteError(RunError):
    """A file of the run could not be written (e.g. the disk is full); the message names it and the way out."""


_STOP = threading.Event()


def request_stop(stop: bool = True) -> None:
    """Ask every run going on in this process to stop after its current generation: it checkpoints
    it, ``run.json`` says interrupted and KeyboardInterrupt propagates (what the command line does on
    a first Ctrl-C, SIGTERM or SIGHUP). Safe to call from a signal handler. ``stop=False`` withdraws it."""
    if stop:
        _STOP.set()
    else:
        _STOP.clear()


class RunFileError(CheckpointError):
    """A file of a run directory (``run.json``, ``pareto.csv``, ``history.csv``, ``best.json``,
    ``fronts.npz``) is unreadable, corrupt, of wrong types, or disagrees with the run; the message
    names the file (and the field or line); nothing was changed."""


# -- configuration ----------------------------------------------------------------------
def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _json_canonical(name: str, value: Any) -> Any:
    """``value`` through a JSON round trip (tuples -> lists), or a ValueError naming ``name``."""
    try:
        return json.loads(json.dumps(value, allow_nan=False))
    except (TypeError, ValueError) as error:
        raise ValueError(f"{name} must be JSON-serialisable (numbers, strings, lists, dicts): {error}") from None


def _check_robust(value, problem: str) -> dict:
    """``RunConfig.robust`` checked (keys, statistic, allowance) and canonical; the scenarios are
    checked against the problem when it is built."""
    keys = ("scenarios", "statistic", "max_failure_share")
    if not isinstance(value, dict):
        raise ValueError(f"robust must be None or a dict with {', '.join(keys)}, got {type(value).__name__}")
    if problem.startswith(PYMOO_PREFIX):
        raise ValueError(f"robust: scenarios perturb a mechatron problem's closed loop; {problem} has none")
    value = _json_canonical("robust", {"statistic": "mean", "max_failure_share": 0.0, **value})
    unknown = [k for k in value if k not in keys]
    if unknown or "scenarios" not in value:
        raise ValueError(f"robust: unknown key(s) {', '.join(map(repr, unknown))}; valid keys: {', '.join(keys)}"
                         if unknown else "robust: give 'scenarios' (Scenarios.to_dict())")
    from mechatron.robust import check_statistic

    try:
        kind, alpha = check_statistic(tuple(value["statistic"]) if isinstance(value["statistic"], list)
                                      else value["statistic"])
    except ValueError as error:
        raise ValueError(f"robust: {error}") from None
    value["statistic"] = [kind, alpha] if kind == "cvar" else kind
    share = value["max_failure_share"]
    if not isinstance(share, (int, float)) or isinstance(share, bool) or not 0 <= share < 1:
        raise ValueError(f"robust: max_failure_share must be a number in [0, 1), got {share!r}")
    value["max_failure_share"] = float(share)
    return value


def robust_problem(problem, value: dict):
    """``problem`` over the scenarios of ``value`` (a ``RunConfig.robust`` dict, e.g. a design
    file's ``robust``: checked first); ValueError prefixed ``robust:`` for bad input."""
    from mechatron.robust import Scenarios, robust

    value = _check_robust(value, "")
    statistic = value["statistic"]
    try:
        return robust(problem, Scenarios.from_dict(value["scenarios"]),
                      tuple(statistic) if isinstance(statistic, list) else statistic, value["max_failure_share"])
    except (TypeError, ValueError) as error:
        raise ValueError(f"robust: {error}") from None


@dataclass(frozen=True, kw_only=True)
class RunConfig:
    """Everything that determines a run's results (plus when to checkpoint).

    Parameters
    ----------
    problem : a name from :func:`mechatron.problems.problem_names` (e.g.
        ``"serial-parallel-3dof"``) or ``"pymoo:NAME"`` for a pymoo test problem
        (``pymoo.problems.get_problem(NAME, **problem_options)``, e.g. ``"pymoo:zdt1"``)
    problem_options : keyword arguments of the problem (e.g. ``variant``, ``integrator``);
        JSON-serialisable
    algorithm : ``"moeed"`` or ``"mode"`` (MOEED with ``eef = 1``, no exhaustive exploitation);
        ``"hybrid"`` (DE then SQP) or ``"de"`` (DE alone) for single-objective problems
    algorithm_options : :class:`MOEEDConfig` fields except ``max_generations`` (derived from
        the budget), e.g. ``eef``, ``pop_size``, ``second_pop_size``; ``mode`` takes no ``eef``;
        ``hybrid``: :class:`~mechatron.algorithms.HybridConfig` fields except
        ``switch_generation`` (derived from the budget), e.g. ``pop_size``, ``sqp_max_iter``;
        ``de``: ``pop_size``, ``F``, ``CR``, ``bound_handling``; pymoo's ``nsga2``, ``gde3``,
        ``spea2``, ``smsemoa``, ``agemoea``, ``ctaea``, ``nsga3``, ``moead`` (reference directions from
        ``n_obj`` and ``pop_size``: :mod:`mechatron.algorithms.pymoo_peers`):
        :data:`~mechatron.algorithms.pymoo_engine.PYMOO_ALGORITHM_OPTIONS`
    evaluations : budget; the engine runs ``MOEEDConfig.for_budget(evaluations, **options)``
        until the budget is spent (at most one generation more); at least the initial
        population plus one generation (200 with the defaults); for ``hybrid`` the budget of
        the DE phase (``HybridConfig.for_budget``), the SQP's evaluations coming on top
    seed : non-negative integer seeding ``numpy.random.default_rng``
    checkpoint_seconds : checkpoint when this many seconds passed since the last one
        (``None``: never on time)
    checkpoint_generations : checkpoint every this many generations (``None``: never on count)
    robust : None (the problem as it is), or ``{"scenarios": Scenarios.to_dict(), "statistic":
        "mean" | "worst" | ["cvar", alpha], "max_failure_share": s}``: the problem judged over
        those scenarios (:func:`mechatron.robust.robust`); ``evaluations`` then counts robust
        evaluations, each costing K simulations. Recorded in ``run.json`` (exactly, so a
        resumed run uses the same scenarios); left out of :meth:`to_dict` when None.

    Invalid values raise ValueError naming the field and the valid values.
    """

    problem: str
    problem_options: dict = field(default_factory=dict)
    algorithm: str = "moeed"
    algorithm_options: dict = field(default_factory=dict)
    evaluations: int
    seed: int
    checkpoint_seconds: float | None = 60.0
    checkpoint_generations: int | None = None
    robust: dict | None = None

    def __post_init__(self) -> None:
        # problem
        if not isinstance(self.problem, str) or not self.problem:
            raise ValueError(f"problem must be a problem name, got {self.problem!r}")
        if self.problem.startswith(PYMOO_PREFIX):
            if not self.problem[len(PYMOO_PREFIX):]:
                raise ValueError(f"problem: give a pymoo test problem after {PYMOO_PREFIX!r}, e.g. 'pymoo:zdt1'")
        elif self.problem not in problem_names():
            raise ValueError(f"problem: unknown problem {self.problem!r}; valid names: "
                             f"{', '.join(problem_names())}, or '{PYMOO_PREFIX}NAME' for a pymoo test problem "
                             f"(e.g. 'pymoo:zdt1')")
        if not isinstance(self.problem_options, dict):
            raise ValueError(f"problem_options must be a dict, got {type(self.problem_options).__name__}")
        object.__setattr__(self, "problem_options", _json_canonical("problem_options", self.problem_options))

        # algorithm
        if not isinstance(self.algorithm, str) or self.algorithm.lower() not in ALGORITHMS:
            raise ValueError(f"algorithm: unknown algorithm {self.algorithm!r}; valid names: {', '.join(ALGORITHMS)}")
        object.__setattr__(self, "algorithm", self.algorithm.lower())
        if not isinstance(self.algorithm_options, dict):
            raise ValueError(f"algorithm_options must be a dict, got {type(self.algorithm_options).__name__}")
        options = _json_canonical("algorithm_options", self.algorithm_options)
        if self.algorithm in PYMOO_ALGORITHMS:
            object.__setattr__(self, "algorithm_options", options)
            self._check_budget_and_checkpoints()
            self.engine_config()  # PymooConfig checks the options
            return
        valid = [n for n in _OPTION_FIELDS if not (self.algorithm == "mode" and n == "eef")]
        derived = ("max_generations", "max_evaluations")
        if self.algorithm in SINGLE_OBJECTIVE:
            valid = list(_HYBRID_OPTIONS if self.algorithm == "hybrid" else _DE_OPTIONS)
            derived = ("switch_generation",)
        for name in derived:
            if name in options:
                raise ValueError(f"algorithm_options: {name} is derived from evaluations; set evaluations instead")
        if self.algorithm == "mode" and "eef" in options:
            raise ValueError("algorithm_options: mode has no eef option (it is MOEED with eef = 1); "
                             "use algorithm 'moeed' to set eef")
        unknown = [k for k in options if k not in valid]
        if unknown:
            raise ValueError(f"algorithm_options: unknown option(s) {', '.join(map(repr, unknown))}; "
                             f"valid options: {', '.join(valid)}")
        if self.algorithm == "moeed" and "eef" in options:
            check_moeed_eef(options["eef"], alternative="algorithm 'mode'")
        for name in ("pop_size", "second_pop_size"):
            if name in options and _is_int(options[name]) and options[name] < (4 if name == "pop_size" else 1):
                if name == "pop_size":
                    raise ValueError(f"pop_size: population too small for rand/1 (needs >= 4), got {options[name]}")
                raise ValueError(f"{name} must be an integer >= 1, got {options[name]}")
        object.__setattr__(self, "algorithm_options", options)
        self._check_budget_and_checkpoints()
        self.engine_config()  # option values (F, CR, bound_handling, ...) checked by MOEEDConfig

    def _check_budget_and_checkpoints(self) -> None:
        if not _is_int(self.evaluations) or self.evaluations <= 0:
            raise ValueError(f"evaluations must be a positive integer (the budget), got {self.evaluations!r}")
        object.__setattr__(self, "evaluations", int(self.evaluations))
        if not _is_int(self.seed) or self.seed < 0:
            raise ValueError(f"seed must be a non-negative integer, got {self.seed!r}")
        object.__setattr__(self, "seed", int(self.seed))
        if self.checkpoint_seconds is not None:
            s = self.checkpoint_seconds
            if isinstance(s, bool) or not isinstance(s, (int, float, np.integer, np.floating)) or \
                    not (math.isfinite(s) and s > 0):
                raise ValueError(f"checkpoint_seconds must be a positive number or None, got {s!r}")
            object.__setattr__(self, "checkpoint_seconds", float(s))
        if self.checkpoint_generations is not None:
            if not _is_int(self.checkpoint_generations) or self.checkpoint_generations < 1:
                raise ValueError(f"checkpoint_generations must be a positive integer or None, "
                                 f"got {self.checkpoint_generations!r}")
            object.__setattr__(self, "checkpoint_generations", int(self.checkpoint_generations))

        if self.robust is not None:
            object.__setattr__(self, "robust", _check_robust(self.robust, self.problem))

    def engine_config(self) -> MOEEDConfig | HybridConfig | PymooConfig:
        """The resolved engine configuration: ``MOEEDConfig.for_budget(evaluations, ...)`` (or
        ``HybridConfig.for_budget``, with ``sqp_max_iter = 0`` for ``de``)."""
        options = dict(self.algorithm_options)
        if self.algorithm in PYMOO_ALGORITHMS:
            return PymooConfig(self.algorithm, options, self.evaluations)
        if self.algorithm in SINGLE_OBJECTIVE:
            if self.algorithm == "de":
                options["sqp_max_iter"] = 0
            try:
                return HybridConfig.for_budget(self.evaluations, **options)
            except ValueError as error:
                raise ValueError(f"algorithm_options: {error}") from None
        if self.algorithm == "mode":
            options["eef"] = 1.0
            options.setdefault("pop_size", 100)
        try:
            return MOEEDConfig.for_budget(self.evaluations, **options)
        except ValueError as error:
            prefix = "" if str(error).startswith("evaluations") else "algorithm_options: "
            raise ValueError(f"{prefix}{error}") from None

    def build_problem(self):
        """A fresh problem instance; ValueError naming ``problem``/``problem_options`` if it cannot be
        built, or ``algorithm`` if a single-objective algorithm meets several objectives."""
        problem = self._build_problem()
        if self.robust is not None:
            problem = robust_problem(problem, self.robust)
        if self.algorithm in SINGLE_OBJECTIVE and int(problem.n_obj) != 1:
            raise ValueError(f"algorithm: {self.algorithm} is single-objective (n_obj == 1), but {self.problem} "
                             f"has {problem.n_obj} objectives; use moeed or mode, or a single-objective form")
        if self.algorithm in PEERS:
            check_applies(self.algorithm, problem, self.algorithm_options)  # e.g. MOEA/D, constrained
        return problem

    def _build_problem(self):
        if self.problem.startswith(PYMOO_PREFIX):
            from pymoo.problems import get_problem as pymoo_get_problem

            name = self.problem[len(PYMOO_PREFIX):]
            try:
                return pymoo_get_problem(name, **self.problem_options)
            except Exception as error:  # pymoo raises a bare Exception("Problem not found.")
                if str(error) == "Problem not found.":
                    raise ValueError(f"problem: unknown pymoo test problem {name!r} (in {self.problem!r}); "
                                     f"see pymoo.problems.get_problem") from None
                raise ValueError(f"problem_options: cannot build {self.problem!r} with {self.problem_options}: "
                                 f"{error}") from None
        try:
            return get_problem(self.problem, **self.problem_options)
        except (TypeError, ValueError) as error:
            raise ValueError(f"problem_options: {error}") from None

    def to_dict(self) -> dict:
        """Plain JSON-able fields (the inverse of :meth:`from_dict`); ``robust`` only when set."""
        data = json.loads(json.dumps(asdict(self)))
        if data["robust"] is None:
            del data["robust"]  # nominal runs keep the run.json they always had
        return data

    @classmethod
    def from_dict(cls, data: dict) -> "RunConfig":
        if not isinstance(data, dict):
            raise ValueError(f"a run configuration must be a dict, got {type(data).__name__}")
        names = [f.name for f in fields(cls)]
        unknown = [k for k in data if k not in names]
        if unknown:
            raise ValueError(f"unknown run configuration field(s) {', '.join(unknown)}; valid: {', '.join(names)}")
        return cls(**data)


@dataclass
class RunSummary:
    """What a finished run produced (or, ``already_complete``, what it had produced)."""

    out_dir: Path
    status: str
    generations: int
    evaluations: int
    archive_size: int
    elapsed_seconds: float
    paths: dict = field(default_factory=dict)
    already_complete: bool = False
    message: str = ""
    budget: int | None = None  # the evaluations asked for (RunConfig.evaluations)
    best: dict | None = None  # hybrid and de: J, status, SQP iterations of the best design

    @property
    def warnings(self) -> list[str]:
        """What the user should know about the result, e.g. that no feasible design was found."""
        if self.status == "complete" and self.best is not None and self.best.get("status") != "feasible":
            return [f"no feasible design was found in {self.evaluations:,} evaluations: the best design is "
                    f"{self.best.get('status')} (best.json); a larger budget or another seed may find one"]
        if self.status == "complete" and self.best is None and self.archive_size == 0:
            return [f"the archive is empty: no feasible design was found in {self.evaluations:,} evaluations "
                    f"(pareto.csv has no rows); a larger budget or another seed may find one"]
        return []


# -- low-level file helpers ------------------------------------------------------------
def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _csv_bytes(header: list[str], rows) -> bytes:
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    writer.writerow(header)
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    return buffer.getvalue().encode("utf-8")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


class _RunLock:
    """``fcntl.flock`` (exclusive, non-blocking) on ``out_dir/.lock`` for a ``with`` block."""

    def __init__(self, out_dir: Path):
        self.path = out_dir / LOCK
        self.fd: int | None = None

    def __enter__(self) -> "_RunLock":
        import fcntl

        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as error:
            os.close(fd)
            if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise RunInUseError(_in_use_message(self.path.parent)) from None
            raise
        with contextlib.suppress(OSError):  # who holds it, for the message above (rewritten only if it changed)
            pid = f"{os.getpid()}\n".encode()
            if os.pread(fd, 64, 0) != pid:
                os.ftruncate(fd, 0)
                os.pwrite(fd, pid, 0)
        self.fd = fd
        return self

    def __exit__(self, *exc) -> None:
        import fcntl

        if self.fd is not None:
            with contextlib.suppress(OSError):
                fcntl.flock(self.fd, fcntl.LOCK_UN)
            os.close(self.fd)
            self.fd = None


def _in_use_message(out_dir: Path) -> str:
    holder = ""
    with contextlib.suppress(OSError, ValueError):
        pid = int((out_dir / LOCK).read_text().strip())
        holder = f" (process {pid})"
    return f"run directory {out_dir} is in use by another process{holder}; wait for it to finish or stop it first"


def _refuse_if_locked(out_dir: Path) -> None:
    """Raise :class:`RunInUseError` if ``out_dir/.lock`` is held, without creating anything."""
    import fcntl

    path = out_dir / LOCK
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError as error:
        if error.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
            raise RunInUseError(_in_use_message(out_dir)) from None
        raise
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def _existing_run_files(out_dir: Path) -> list[str]:
    return [name for name in _RUN_FILES if (out_dir / name).exists()]


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Temporary files a killed writer left behind (only ever called under the lock)."""
    for name in _RUN_FILES:
        for tmp in out_dir.glob(f".{name}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


# -- checkpoints ------------------------------------------------------------------------
class _EnvelopeUnpickler(pickle.Unpickler):
    """Unpickles the envelope (a dict of str, int, bytes) and refuses any class or function."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"unexpected object {module}.{name} in the checkpoint envelope")


def _engine_kind(state) -> str:
    for kind, cls in _STATE_CLASSES.items():
        if isinstance(state, cls):
            return kind
    raise TypeError(f"not an engine state: {type(state).__name__}")


def _checkpoint_bytes(config: RunConfig, state: EngineState | HybridState | PymooState, history: list,
                      elapsed: float, fronts: list | None = None) -> bytes:
    """``checkpoint.npz``: the checkpoint as data (:func:`mechatron.statedata.data_file_bytes`)."""
    tree = {"config": config.to_dict(), "engine": _engine_kind(state), "state": state.to_data(),
            "history": history, "elapsed_seconds": float(elapsed), "mechatron_version": __version__,
            "fronts": list(fronts or [])}
    return data_file_bytes(tree, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)


_CHECKPOINT_HINT = "it was left untouched; restore it from a copy, or start the run again (`mechatron resume RUN --restart`)"


def load_checkpoint(path: str | os.PathLike) -> dict:
    """The checkpoint in ``path``: ``{"config" (dict), "state" (EngineState, HybridState or PymooState),
    "history" (list of dicts), "elapsed_seconds", "mechatron_version", "fronts"}``.

    ``checkpoint.npz`` (version 2) is data, read without pickle; a ``.pkl`` path is read as a version-1
    checkpoint (:func:`_load_legacy_checkpoint`: a pickle resolving only :data:`_LEGACY_GLOBALS`).
    Raises :class:`CheckpointError` naming the file if it is unreadable, truncated, damaged
    (digest mismatch), of another format version or malformed; the file is never modified.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise CheckpointError(f"cannot read the checkpoint {path}: {error}") from None
    if path.suffix == ".pkl":
        return _load_legacy_checkpoint(path, raw)
    try:
        data = read_data_file(raw, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    except DataError as error:
        raise CheckpointError(f"the checkpoint {path} cannot be used: {error}; "
                              f"{_CHECKPOINT_HINT.replace('RUN', str(path.parent))}") from None
    return _checked_checkpoint(path, data)


def _checked_checkpoint(path: Path, data) -> dict:
    """``data`` (a decoded checkpoint tree) with its state built by the engine's ``from_data``."""
    hint = _CHECKPOINT_HINT.replace("RUN", str(path.parent))
    if not (isinstance(data, dict) and isinstance(data.get("config"), dict) and isinstance(data.get("history"), list)
            and data.get("engine") in _STATE_CLASSES and isinstance(data.get("state"), dict)
            and all(isinstance(row, dict) for row in data["history"])
            and isinstance(data.get("elapsed_seconds", 0.0), (int, float)) and isinstance(data.get("fronts", []), list)):
        raise CheckpointError(f"the checkpoint {path} does not hold a run (config, engine, state, history); {hint}")
    try:
        data["state"] = _STATE_CLASSES[data["engine"]].from_data(data["state"])
        fronts = data.get("fronts", [])
        for k, entry in enumerate(fronts):
            if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], int)
                    and isinstance(entry[1], np.ndarray) and entry[1].ndim == 2):
                raise DataError(f"fronts[{k}]: expected (evaluations, F (n, n_obj))")
    except DataError as error:
        raise CheckpointError(f"the checkpoint {path} is malformed ({error}); {hint}") from None
    return data


def _load_legacy_checkpoint(path: Path, raw: bytes) -> dict:
    """A version-1 ``checkpoint.pkl``: an envelope pickle (no classes at all) whose payload is checked
    against its digest, then unpickled resolving only :data:`_LEGACY_GLOBALS` (no function of the
    standard library, nothing of os, subprocess, builtins' eval...), then checked like a version-2 one."""
    hint = _CHECKPOINT_HINT.replace("RUN", str(path.parent))
    try:
        envelope = _EnvelopeUnpickler(io.BytesIO(raw)).load()
    except Exception as error:
        raise CheckpointError(f"the checkpoint {path} is corrupt or truncated ({type(error).__name__}: "
                              f"{error}); {hint}") from None
    if not (isinstance(envelope, dict) and envelope.get("format") == CHECKPOINT_FORMAT):
        raise CheckpointError(f"{path} is not a mechatron run checkpoint; {hint}")
    if envelope.get("version") != LEGACY_CHECKPOINT_VERSION:
        raise CheckpointError(f"the checkpoint {path} has format version {envelope.get('version')!r}; this "
                              f"mechatron ({__version__}) reads version {LEGACY_CHECKPOINT_VERSION} from a .pkl, "
                              f"{CHECKPOINT_VERSION} from {CHECKPOINT}")
    payload = envelope.get("payload")
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != envelope.get("sha256"):
        raise CheckpointError(f"the checkpoint {path} is corrupt (its digest does not match); {hint}")
    try:
        data = restricted_loads(payload, _LEGACY_GLOBALS)
        if not (isinstance(data, dict) and isinstance(data.get("state"), tuple(_STATE_CLASSES.values()))):
            raise DataError("it holds no engine state")
        state = data["state"]
        data = {**data, "engine": _engine_kind(state), "state": state.to_data()}  # checked as version 2 is
    except Exception as error:  # UnpicklingError (a refused class), DataError, AttributeError, ...
        raise CheckpointError(f"the checkpoint {path} cannot be loaded ({type(error).__name__}: {error}); "
                              f"{hint}") from None
    return _checked_checkpoint(path, data)


def load_live_front(out_dir: str | os.PathLike) -> dict:
    """``out_dir/front_live.npz``, the front at the last checkpoint (data only, no pickle):
    ``{"X" (n, n_var), "F" (n, n_obj), "generation", "n_evaluations", "archive"}`` (``archive``
    False for engines that keep none: hybrid, de; X and F are then empty). CheckpointError naming
    the file if it is missing, unreadable or malformed."""
    path = Path(out_dir) / FRONT_LIVE
    try:
        arrays = load_npz(path.read_bytes(), max_members=8)
        X, F = arrays["X"], arrays["F"]
        if X.ndim != 2 or F.ndim != 2 or len(X) != len(F) or X.dtype.kind != "f" or F.dtype.kind != "f":
            raise DataError(f"X {X.shape} and F {F.shape} must be float arrays (n, n_var), (n, n_obj)")
        counts = {k: arrays[k] for k in ("generation", "n_evaluations", "archive")}
        if any(v.shape != () for v in counts.values()) or counts["generation"].dtype.kind not in "iu" \
                or counts["n_evaluations"].dtype.kind not in "iu" or counts["archive"].dtype.kind != "b":
            raise DataError("generation, n_evaluations (integers) and archive (bool) must be scalars")
    except OSError as error:
        raise CheckpointError(f"cannot read {path}: {error}") from None
    except (DataError, KeyError) as error:
        raise CheckpointError(f"{path} is malformed ({error})") from None
    return {"X": X, "F": F, "generation": int(counts["generation"]), "n_evaluations": int(counts["n_evaluations"]),
            "archive": bool(counts["archive"])}


# -- problem-dependent names and tables ---------------------------------------------------
def _names(problem, attr: str, prefix: str, n: int) -> list[str]:
    names = getattr(problem, attr, None)
    if names is not None and len(names) == n:
        return [str(v) for v in names]
    return [f"{prefix}{k + 1}" for k in range(n)]


def _describe(problem, config: RunConfig) -> dict:
    describe = getattr(problem, "describe", None)
    if callable(describe):
        return json.loads(json.dumps(describe(), default=float))
    return {"problem": config.problem, "class": type(problem).__name__, "n_var": int(problem.n_var),
            "n_obj": int(problem.n_obj), "n_ieq_constr": int(getattr(problem, "n_ieq_constr", 0)),
            "n_eq_constr": int(getattr(problem, "n_eq_constr", 0)), "options": config.problem_options}


def _pareto_table(problem, X: np.ndarray, F: np.ndarray) -> tuple[list[str], list[np.ndarray]]:
    """Column names and (n,) columns of the archive table."""
    header = _names(problem, "variable_names", "x", X.shape[1]) + _names(problem, "objective_names", "f", F.shape[1])
    columns = [X[:, k] for k in range(X.shape[1])] + [F[:, k] for k in range(F.shape[1])]
    physical = getattr(problem, "physical_parameters", None)
    if callable(physical):
        probe = X if len(X) else np.asarray(problem.xl, dtype=float)[None, :]
        values = physical(probe)
        for key, value in values.items():
            value = np.asarray(value, dtype=float).reshape(len(probe), -1)[: len(X)]
            for j in range(value.shape[1]):
                header.append(f"{key}_{j + 1}")
                columns.append(value[:, j])
    return header, columns


def design_from_pareto(out_dir: str | os.PathLike, row: int) -> dict:
    """Row ``row`` (0 = the first archive member) of a completed run's ``pareto.csv`` as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x`` (the exact design vector) and a ``note`` naming the run, the row and its objectives.

    The files are checked first (:func:`read_run_info`, :func:`read_pareto`): RunError for an
    unfinished run (saying how to finish it) or a run on a pymoo test problem, RunFileError naming
    the file for a damaged one, ValueError for a row out of range."""
    out = Path(out_dir)
    info = read_run_info(out)
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"{out} is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    try:
        n_var = int(config.build_problem().n_var)
    except ValueError as error:
        raise RunFileError(f"{out / RUN_JSON}: its 'config' cannot build the problem ({error}); it was left "
                           f"untouched") from None
    variables = info.get("variable_names") or []
    if len(variables) != n_var:
        raise RunFileError(f"{out / RUN_JSON}: 'variable_names' must name the {n_var} variables of {config.problem}, "
                           f"got {len(variables)}; it was left untouched")
    header, values = read_pareto(out, info)
    if not len(values):
        raise RunError(f"{out / PARETO} has no rows: the run's archive is empty")
    if not (_is_int(row) and 0 <= row < len(values)):
        raise ValueError(f"row must be an integer in 0..{len(values) - 1} (the rows of {out / PARETO}), got {row!r}")
    x = values[row, [header.index(name) for name in variables]]
    objectives = ", ".join(f"{name} = {float(values[row, header.index(name)])!r}" for name in info["objective_names"])
    return run_design(info, x, f"row {row} of {out / PARETO} ({objectives})")


def run_design(info: dict, x, note: str) -> dict:
    """Design vector ``x`` (n_var,) of the run described by ``info`` (its ``run.json``) as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x``, ``note`` and ``robust`` (a robust run's scenarios). RunError for a run on a pymoo test problem."""
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"this is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    design = {"problem": config.problem, "x": [float(v) for v in x], "note": note}
    if "variant" in config.problem_options:
        design["variant"] = config.problem_options["variant"]
    if config.robust is not None:  # `mechatron evaluate --design` judges it over the same scenarios
        design["robust"] = config.robust
    return design


# -- reading run files (untrusted input: a run directory may come from anywhere) --------------
MAX_RUN_JSON_BYTES = 16 << 20
"""Largest ``run.json`` / ``best.json`` read (bytes); a run.json is a few kB (robust scenarios: more)."""

MAX_TABLE_BYTES = 256 << 20
"""Largest ``pareto.csv`` / ``history.csv`` / ``fronts.npz`` read (bytes)."""

RUN_STATUSES = ("running", "interrupted", "failed", "complete")
_HISTORY_TEXT = ("phase", "sqp_message")  # the history columns that hold text (hybrid, de)


def _is_number(value) -> bool:
    """An int or float (not a bool) within the float range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return not isinstance(value, int) or abs(value) <= 2 ** 1023


def _is_finite_number(value) -> bool:
    return _is_number(value) and math.isfinite(float(value))


class _Fields:
    """Type and range checks of one JSON object read from ``path``; each failure is one
    :class:`RunFileError` naming the file and the field (``where`` prefixes field names)."""

    def __init__(self, path: Path, data: Any, where: str = ""):
        self.path, self.data, self.where = path, data, where

    def fail(self, key: str, want: str, value: Any = None, got: bool = True):
        detail = f", got {short_repr(value)}" if got else ""
        raise RunFileError(f"{self.path}: '{self.where}{key}' must be {want}{detail}; it was left untouched")

    def get(self, key: str, kind: str, required: bool = False, **bounds) -> Any:
        """``data[key]`` checked as ``kind`` (``str``, ``int``, ``number``, ``dict``, ``names``:
        a list of distinct strings, ``numbers``: a list of numbers or None), or None if absent
        (an error if ``required``). ``low``/``choices`` bound ints, numbers and strings; ``none``
        allows null."""
        if key not in self.data:
            if required:
                raise RunFileError(f"{self.path}: '{self.where}{key}' is missing; it was left untouched")
            return None
        value = self.data[key]
        if value is None and bounds.get("none"):
            return None
        ok = {"str": isinstance(value, str), "dict": isinstance(value, dict), "int": _is_int(value),
              "number": _is_finite_number(value),
              "names": isinstance(value, list) and all(isinstance(v, str) for v in value)
              and len(set(value)) == len(value),
              "numbers": isinstance(value, list) and all(v is None or _is_number(v) for v in value)}[kind]
        want = {"str": "a string", "dict": "an object", "int": "an integer", "number": "a finite number",
                "names": "a list of distinct strings", "numbers": "a list of numbers"}[kind]
        if ok and "low" in bounds and value < bounds["low"]:
            ok, want = False, f"{want} >= {bounds['low']}"
        if ok and "choices" in bounds and value not in bounds["choices"]:
            ok, want = False, f"one of {', '.join(map(repr, bounds['choices']))}"
        if ok and kind == "names" and bounds.get("nonempty") and not value:
            ok, want = False, "a non-empty list of distinct strings"
        if not ok:
            self.fail(key, want + (" or null" if bounds.get("none") else ""), value)
        return value

    def sub(self, key: str, required: bool = False, none: bool = False) -> "_Fields | None":
        value = self.get(key, "dict", required=required, none=none)
        return None if value is None else _Fields(self.path, value, f"{self.where}{key}.")


def _check_run_info(path: Path, info: Any) -> dict:
    """``info`` (parsed ``run.json``) checked field by field (module docstring), or RunFileError."""
    if not isinstance(info, dict) or not isinstance(info.get("config"), dict):
        raise RunFileError(f"{path} does not describe a run (no 'config'); it was left untouched")
    f = _Fields(path, info)
    try:
        RunConfig.from_dict(info["config"])
    except (TypeError, ValueError) as error:
        raise RunFileError(f"{path}: 'config' is not a valid run configuration ({str(error)[:300]}); "
                           f"it was left untouched") from None
    status = f.get("status", "str", required=True, choices=RUN_STATUSES)
    f.get("error", "str")
    f.get("seed", "int", low=0)
    f.get("mechatron_version", "str")
    f.get("simulations_per_evaluation", "int", low=1)
    for key in ("engine_config", "versions"):
        f.get(key, "dict")
    problem = f.sub("problem")
    if problem is not None:
        problem.get("kernel", "str")
    for key in ("variable_names", "objective_names", "objective_labels"):
        f.get(key, "names", nonempty=key != "variable_names")
    timings = f.sub("timings")
    if timings is not None:
        for key in ("created", "last_started", "finished"):
            timings.get(key, "str", none=True)
        timings.get("elapsed_seconds", "number", low=0)
        timings.get("sessions", "int", low=1)
    files = f.sub("files")
    if files is not None:
        for key in files.data:
            name = files.get(key, "str")
            if Path(name).name != name or name in ("", ".", ".."):
                files.fail(key, "a file name in the run directory", name)
    summary = f.sub("summary", none=True)
    if summary is not None:
        for key in ("generations", "evaluations", "failed_evaluations", "archive_size"):
            summary.get(key, "int", required=key == "archive_size", low=0)
        summary.get("elapsed_seconds", "number", low=0)
        best = summary.sub("best", none=True)
        if best is not None:
            best.get("F", "numbers", required=True)
            best.get("status", "str", required=True, choices=("feasible", "infeasible", "failed"))
            best.get("found_by", "str", required=True)
            best.get("sqp_iterations", "int", low=0, none=True)
    return info


def read_run_info(out_dir: str | os.PathLike) -> dict:
    """The contents of ``out_dir/run.json``, checked: every field the readers use has its type and
    range (``status`` one of :data:`RUN_STATUSES`, ``config`` a valid :class:`RunConfig`, counts
    non-negative integers, ``timings`` an object, names lists of strings, ...), the file at most
    :data:`MAX_RUN_JSON_BYTES` bytes and :data:`~mechatron.io.MAX_JSON_DEPTH` deep.

    :class:`RunError` if absent; :class:`RunFileError` (a :class:`CheckpointError`) naming the file
    and the field if it is unreadable, corrupt or of wrong types. The file is never modified.
    """
    path = Path(out_dir) / RUN_JSON
    if not path.exists():
        raise RunError(f"{Path(out_dir)} holds no run ({RUN_JSON} is missing)")
    try:
        info = read_json_file(path, "a run's run.json", MAX_RUN_JSON_BYTES)
    except (OSError, ValueError) as error:  # the message names the file
        raise RunFileError(f"{error}; it was left untouched") from None
    return _check_run_info(path, info)


def _require_complete(out: Path, info: dict, needs: str) -> None:
    """RunError unless ``info`` (run.json of ``out``) says complete: what ``needs`` waits for, and the way on."""
    status = info["status"]
    if status == "complete":
        return
    try:
        _refuse_if_locked(out)
    except RunInUseError as error:
        raise RunError(f"the run in {out} is unfinished: {error}; {needs} is written when it completes") from None
    why = {"failed": f"it failed ({short_repr(info.get('error', 'no error recorded'), 200)})",
           "interrupted": "it was interrupted",
           "running": "run.json says running, but no process runs there (it was killed)"}[status]
    raise RunError(f"the run in {out} is unfinished: {why}; {needs} is written when it completes. "
                   f"Finish it with `mechatron resume {out}`")


def _decode_text(path: Path, what: str) -> str:
    try:
        data = read_limited(path, what, MAX_TABLE_BYTES)
    except FileNotFoundError:
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)") from None
    except ValueError as error:
        raise RunFileError(f"{error}; it was left untouched") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise RunFileError(f"{path} is not UTF-8 text (byte {error.start}: garbage or a binary file), not {what}; "
                           f"it was left untouched") from None
    if "\x00" in text:
        raise RunFileError(f"{path} contains NUL bytes (garbage or a binary file), not {what}; it was left untouched")
    return text


def _csv_rows(path: Path, what: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the CSV file ``path``, each row as long as the header, or RunFileError."""
    text = _decode_text(path, what)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise RunFileError(f"{path} is not a valid CSV file ({error}); it was left untouched") from None
    if not rows or not rows[0]:
        raise RunFileError(f"{path} is empty (no header), not {what}; it was left untouched")
    header = rows[0]
    if len(set(header)) != len(header):
        repeated = next(name for name in header if header.count(name) > 1)
        raise RunFileError(f"{path}: the column {short_repr(repeated)} appears twice in the header; it was left untouched")
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise RunFileError(f"{path}: line {k} has {len(row)} values, the header {len(header)} (a short or "
                               f"truncated row); it was left untouched")
    return header, rows[1:]


def read_pareto(out_dir: str | os.PathLike, info: dict | None = None) -> tuple[list[str], np.ndarray]:
    """The header and values (n, columns) of a completed run's ``pareto.csv``, checked against its
    ``run.json`` (``info``, read if not given): the run is complete (else RunError saying how to
    finish it), every variable and objective it names is a column, every row is complete, every
    cell a number (the design variables finite), and the rows are as many as run.json's
    ``summary.archive_size``. Any failure is a :class:`RunFileError` naming the file; nothing is
    modified."""
    out = Path(out_dir)
    info = read_run_info(out) if info is None else info
    _require_complete(out, info, PARETO)
    path = out / PARETO
    header, rows = _csv_rows(path, "a run's pareto.csv")
    names = {"variable": info.get("variable_names") or [], "objective": info.get("objective_names") or []}
    if not names["objective"]:
        raise RunFileError(f"{out / RUN_JSON} names no objectives ('objective_names' is missing), so {path} "
                           f"cannot be read; it was left untouched")
    for kind, listed in names.items():
        missing = [n for n in listed if n not in header]
        if missing:
            raise RunFileError(f"{path} lacks the {kind} column(s) {', '.join(map(short_repr, missing[:5]))} that "
                               f"{RUN_JSON} names; it was left untouched")
    values = np.empty((len(rows), len(header)), dtype=float)
    finite = {header.index(n) for n in names["variable"]}
    for i, row in enumerate(rows):
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                values[i, j] = math.nan
                ok = False
            else:
                ok = j not in finite or math.isfinite(values[i, j])
            if not ok:
                raise RunFileError(f"{path}: line {i + 2}, column {short_repr(header[j])}: {short_repr(cell)} is not "
                                   f"{'a finite number' if j in finite else 'a number'}; it was left untouched")
    recorded = (info.get("summary") or {}).get("archive_size")
    if recorded is not None and len(rows) != recorded:
        raise RunFileError(f"{path} has {len(rows)} rows but {RUN_JSON} records {recorded} archive members: the file "
                           f"and the run disagree (a truncated or replaced file?); it was left untouched")
    return header, values


def load_front(out_dir: str | os.PathLike) -> tuple[np.ndarray, list[str]]:
    """Objectives ``F`` (n, m) of a completed run's ``pareto.csv`` and their names (checked: :func:`read_pareto`)."""
    info = read_run_info(out_dir)
    header, values = read_pareto(out_dir, info)
    names = list(info["objective_names"])
    return values[:, [header.index(n) for n in names]].reshape(len(values), len(names)), names


def _history_cell(path: Path, line: int, column: str, cell: str):
    """A history.csv cell as written by ``_cell``: None (empty), bool, int, float, or text in ``_HISTORY_TEXT``."""
    if column in _HISTORY_TEXT:
        return cell or None
    if cell == "":
        return None
    if cell in ("True", "False"):
        return cell == "True"
    try:
        return int(cell) if cell.lstrip("-").isdigit() and len(cell) < 20 else float(cell)
    except ValueError:
        raise RunFileError(f"{path}: line {line}, column {short_repr(column)}: {short_repr(cell)} is not a number; "
                           f"it was left untouched") from None


def read_history(out_dir: str | os.PathLike) -> list[dict]:
    """The rows of ``out_dir/history.csv``, one dict per generation with typed values (int, float,
    bool, None for an empty cell, text in ``phase`` and ``sqp_message``), checked: ``generation`` and
    ``evaluations`` are non-negative integers in every row, never decreasing. Any failure is a
    :class:`RunFileError` naming the file, the line and the column; nothing is modified."""
    path = Path(out_dir) / HISTORY
    header, rows = _csv_rows(path, "a run's history.csv")
    missing = [n for n in ("generation", "evaluations") if n not in header]
    if missing:
        raise RunFileError(f"{path} lacks the column(s) {', '.join(missing)}; it was left untouched")
    out, last = [], {"generation": 0, "evaluations": 0}
    for line, row in enumerate(rows, start=2):
        record = {name: _history_cell(path, line, name, cell) for name, cell in zip(header, row)}
        for name in last:
            value = record[name]
            if not _is_int(value) or value < last[name]:
                raise RunFileError(f"{path}: line {line}, column {name!r}: {short_repr(value)} is not an integer >= "
                                   f"{last[name]} (the row before); it was left untouched")
            last[name] = value
        out.append(record)
    return out


def read_best(out_dir: str | os.PathLike) -> dict:
    """``out_dir/best.json`` (hybrid and de runs), checked: ``x`` a list of finite numbers, ``F`` of
    numbers or null, ``status`` feasible, infeasible or failed, counts non-negative integers.
    RunFileError naming the file and the field otherwise; nothing is modified."""
    path = Path(out_dir) / BEST
    try:
        best = read_json_file(path, "a run's best.json", MAX_RUN_JSON_BYTES)
    except FileNotFoundError:
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)") from None
    except (OSError, ValueError) as error:  # the message names the file
        raise RunFileError(f"{error}; it was left untouched") from None
    if not isinstance(best, dict):
        raise RunFileError(f"{path} must hold a JSON object, got {type(best).__name__}; it was left untouched")
    f = _Fields(path, best)
    x = f.get("x", "numbers", required=True)
    if not all(_is_finite_number(v) for v in x):
        f.fail("x", "a list of finite numbers", x)
    f.get("F", "numbers", required=True)
    f.get("status", "str", required=True, choices=("feasible", "infeasible", "failed"))
    f.get("violation_count", "int", low=0)
    f.get("constraint_distance", "number", none=True)
    f.get("found_by", "str", required=True)
    for key in ("objective_names", "variable_names"):
        f.get(key, "names")
    sqp = f.sub("sqp", none=True)
    if sqp is not None:
        for key in ("iterations", "evaluations", "fd_evaluations"):
            sqp.get(key, "int", low=0)
        for key in ("message", "gradients", "start_status"):
            sqp.get(key, "str", none=True)
        sqp.get("start_J", "number", none=True)
    return best


def read_fronts(out_dir: str | os.PathLike, n_obj: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """``out_dir/fronts.npz``: ``evaluations`` (K,) never decreasing and the fronts ``F_k`` (n_k, n_obj),
    read without pickles; RunFileError naming the file otherwise (nothing is modified)."""
    import zipfile

    path = Path(out_dir) / FRONTS
    if not path.exists():
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)")
    if not path.is_file() or path.stat().st_size > MAX_TABLE_BYTES:
        raise RunFileError(f"{path} is not a regular file of at most {MAX_TABLE_BYTES:,} bytes, not a run's "
                           f"fronts.npz; it was left untouched")
    try:
        with zipfile.ZipFile(path) as archive:
            if sum(i.file_size for i in archive.infolist()) > MAX_TABLE_BYTES:
                raise ValueError(f"it unpacks to more than {MAX_TABLE_BYTES:,} bytes")
        with np.load(path, allow_pickle=False) as data:
            evaluations = np.asarray(data["evaluations"])
            if evaluations.ndim != 1 or evaluations.dtype.kind not in "iu" or np.any(np.diff(evaluations) < 0) \
                    or np.any(evaluations < 0):
                raise ValueError("'evaluations' must be a never decreasing list of non-negative integers")
            fronts = []
            for k in range(len(evaluations)):
                F = np.asarray(data[f"F_{k}"])
                if F.ndim != 2 or F.shape[1] != n_obj or F.dtype.kind != "f":
                    raise ValueError(f"'F_{k}' must be an (n, {n_obj}) float array, got shape {F.shape} {F.dtype}")
                fronts.append(F)
    except (OSError, ValueError, KeyError, EOFError, MemoryError, zipfile.BadZipFile) as error:
        raise RunFileError(f"{path} is unreadable or corrupt ({short_repr(str(error), 200)}); it was left untouched") \
            from None
    return evaluations, fronts


def check_output_file(path: str | os.PathLike, force: bool = False) -> Path:
    """``path`` if a command may write a user-named file there, else :class:`RunError` saying why:
    it is a directory; its folder is missing; it is a file of a run directory's own (``run.json``,
    ``pareto.csv``, the checkpoint, ..., their temporaries, the lock: in any folder that holds a run,
    symlinks resolved; never, even with ``force``); it has other names (hard links: one may be a
    run's file); or it exists and ``force`` is not set. Touches nothing."""
    path = Path(path)
    target = path.resolve()  # symlinks, "..", in every part of the path
    if target.is_dir():
        raise RunError(f"cannot write {path}: it is a directory; give a file name")
    if not target.parent.is_dir():
        raise RunError(f"cannot write {path}: no directory {path.parent}")
    name = target.name
    own = name in _RUN_FILES or name == LOCK or any(name.startswith(f".{n}.") and name.endswith(".tmp")
                                                     for n in _RUN_FILES)
    if own and _existing_run_files(target.parent):
        shown = f"{path} (that is {target})" if target != path.absolute() else str(path)
        raise RunError(f"refusing to write {shown}: it is a file of the run in {target.parent}, and a run's files "
                       f"are never overwritten (not even with --force); choose another file name")
    if path.is_symlink() or path.exists():
        if target.exists() and target.stat().st_nlink > 1:
            raise RunError(f"refusing to write {path}: the file has other names (hard links), one of which may be a "
                           f"run's file; choose another file name")
        if not force:
            raise RunError(f"{path} exists; give --force to overwrite it, or choose another file name")
    return path


# -- the run ------------------------------------------------------------------------------
def _versions() -> dict:
    import numba
    import pymoo

    return {"mechatron": __version__, "numpy": np.__version__, "numba": numba.__version__,
            "pymoo": getattr(pymoo, "__version__", "unknown"), "python": platform.python_version(),
            "platform": platform.platform(), "host": host_info()}


def _engine_dict(cfg: MOEEDConfig | HybridConfig | PymooConfig) -> dict:
    out = json.loads(json.dumps(asdict(cfg)))
    if isinstance(cfg, PymooConfig):
        return out
    if isinstance(cfg, HybridConfig):
        out["de_evaluations"] = cfg.evaluations()  # the SQP's come on top
        return out
    out["phase1_generations"] = cfg.phase1_generations
    out["total_evaluations"] = cfg.evaluations()
    return out


def _engine(cfg: MOEEDConfig | HybridConfig | PymooConfig):
    if isinstance(cfg, PymooConfig):
        return PymooEngine(cfg)
    return HybridEngine(cfg) if isinstance(cfg, HybridConfig) else MOEEDEngine(cfg)


def _finite(value):
    """``value`` as a float, or None when not finite (strict JSON)."""
    value = float(value)
    return value if math.isfinite(value) else None


def _best_record(problem, config: RunConfig, engine: HybridEngine, state: HybridState) -> dict:
    """What ``best.json`` holds (module docstring)."""
    x, ev = engine.best(state)
    tier = int(ev.tier[0])
    sqp = None
    if state.sqp_done:
        s = state.sqp
        sqp = {k: s[k] for k in ("iterations", "message", "success", "gradients", "evaluations", "fd_evaluations")}
        sqp.update(start_J=_finite(s["start_J"]), start_status=("feasible", "infeasible", "failed")[s["start_tier"]],
                   improved=bool(not np.array_equal(x, s["start_x"])))
    record = {"problem": config.problem, "problem_options": config.problem_options, "algorithm": config.algorithm,
              "x": [float(v) for v in x], "F": [_finite(v) for v in ev.F[0]],
              "objective_names": _names(problem, "objective_names", "f", int(problem.n_obj)),
              "variable_names": _names(problem, "variable_names", "x", int(problem.n_var)),
              "status": ("feasible", "infeasible", "failed")[tier],
              "violation_count": int(ev.violation_count[0]),
              "constraint_distance": _finite(ev.constraint_distance[0]),
              "found_by": "sqp" if sqp is not None and sqp["improved"] else "de", "sqp": sqp}
    physical = getattr(problem, "physical_parameters", None)
    if callable(physical):
        record["physical_parameters"] = {k: np.asarray(v, dtype=float).reshape(-1).tolist()
                                         for k, v in physical(x[None]).items()}
    return record


def _initial_info(config: RunConfig, engine_cfg: MOEEDConfig, problem) -> dict:
    now = _now()
    robust = {} if config.robust is None else {"simulations_per_evaluation": int(problem.n_scenarios)}
    return {
        **robust,
        "status": "running",
        "config": config.to_dict(),
        "seed": config.seed,
        "engine_config": _engine_dict(engine_cfg),
        "problem": _describe(problem, config),
        "variable_names": _names(problem, "variable_names", "x", int(problem.n_var)),
        "objective_names": _names(problem, "objective_names", "f", int(problem.n_obj)),
        "objective_labels": _names(problem, "objective_labels", "f", int(problem.n_obj)),
        "versions": _versions(),
        "mechatron_version": __version__,
        "timings": {"created": now, "last_started": now, "finished": None, "elapsed_seconds": 0.0,
                    "sessions": 1},
        "files": {},
        "summary": None,
    }


def _paths(out_dir: Path, parquet: bool, best: bool = False) -> dict:
    paths = {"run": out_dir / RUN_JSON, "checkpoint": out_dir / CHECKPOINT, "history": out_dir / HISTORY,
             "pareto": out_dir / PARETO}
    if parquet:
        paths["pareto_parquet"] = out_dir / PARETO_PARQUET
    if best:
        paths["best"] = out_dir / BEST
    return paths


class _Driver:
    """The generation loop of one process on one run directory (the lock is held)."""

    def __init__(self, out_dir: Path, config: RunConfig, problem, engine_cfg: MOEEDConfig | HybridConfig | PymooConfig,
                 info: dict, state: EngineState | HybridState | PymooState | None, history: list, elapsed: float,
                 progress, fronts: list | None = None):
        self.out, self.config, self.problem, self.info = out_dir, config, problem, info
        self.engine = _engine(engine_cfg)
        if state is not None:
            self.state = state
        elif isinstance(self.engine, PymooEngine):
            self.state = self.engine.start(problem, config.seed)  # pymoo seeds default_rng(seed) itself
        else:
            self.state = self.engine.start(problem.xl, problem.xu, np.random.default_rng(config.seed))
        self.fronts = list(fronts or [])  # (evaluations, archive F) snapshots, for indicator-vs-evaluations
        self.history, self.elapsed_before, self.progress = history, float(elapsed), progress
        self.started = time.perf_counter()
        self.saved_rows = len(history) if state is not None else -1  # rows in the checkpoint on disk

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
        self.write(CHECKPOINT, _checkpoint_bytes(self.config, self.state, self.history, self.elapsed(), self.fronts))
        self.saved_rows = len(self.history)
        if (self.out / LEGACY_CHECKPOINT).exists():  # superseded by the data checkpoint just written
            with contextlib.suppress(OSError):
                (self.out / LEGACY_CHECKPOINT).unlink()
        self.write_live_front()
        self.write_history()

    def write_live_front(self) -> None:
        """``front_live.npz``: the front at this checkpoint, data only, for the explorer (module docstring)."""
        state, n_var, n_obj = self.state, int(self.problem.n_var), int(self.problem.n_obj)
        archive = getattr(state, "archive", None) if not isinstance(self.engine, HybridEngine) else None
        X = np.zeros((0, n_var)) if archive is None else np.asarray(archive.X, dtype=float).reshape(-1, n_var)
        F = np.zeros((0, n_obj)) if archive is None else np.asarray(archive.F, dtype=float).reshape(-1, n_obj)
        buffer = io.BytesIO()
        np.savez(buffer, X=X, F=F, generation=np.int64(state.generation), n_evaluations=np.int64(state.n_evaluations),
                 archive=np.bool_(archive is not None))
        self.write(FRONT_LIVE, buffer.getvalue())

    def write_history(self) -> None:
        columns: list[str] = []
        for row in self.history:
            columns.extend(k for k in row if k not in columns and k != "elapsed_seconds")
        columns.append("elapsed_seconds")
        self.write(HISTORY, _csv_bytes(columns, ([row.get(k) for k in columns] for row in self.history)))

    def write_info(self) -> None:
        self.write(RUN_JSON, info=self.info)

    def run(self) -> RunSummary:
        c, engine, state = self.config, self.engine, self.state
        last_time, since = time.perf_counter(), 0
        consistent = True  # state and history agree (between generations)
        try:
            while not engine.finished(state):
                consistent = False
                if isinstance(engine, (HybridEngine, PymooEngine)):
                    engine.step(state, self.problem)  # a generation (hybrid: or the whole fine search)
                else:
                    X = engine.ask(state)
                    engine.tell(state, X, evaluate(self.problem, X))
                self.snapshot()
                row = engine.history_row(state)
                row["elapsed_seconds"] = self.elapsed()
                self.history.append(row)
                consistent = True
                since += 1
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
            self.info["timings"]["elapsed_seconds"] = self.elapsed()
            self.write_info()

    def snapshot(self) -> None:
        """Keep the front's objectives each time another ``1 / FRONT_SNAPSHOTS`` of the budget is spent."""
        if isinstance(self.engine, HybridEngine):
            return
        step = self.config.evaluations / FRONT_SNAPSHOTS
        done = self.fronts[-1][0] if self.fronts else 0
        n = int(self.state.n_evaluations)
        if not self.fronts or n >= self.config.evaluations or math.floor(n / step) > math.floor(done / step):
            self.fronts.append((n, np.array(self.state.archive.F, dtype=float)))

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
        hybrid = isinstance(self.engine, HybridEngine)
        best = None
        if hybrid:  # single objective: the best design is the front
            best = _best_record(self.problem, self.config, self.engine, state)
            X, ev = self.engine.best(state)
            front_X, front_F = X[None], ev.F
            self.write(BEST, info=best)
        else:
            front_X, front_F = state.archive.X, state.archive.F
        header, columns = _pareto_table(self.problem, front_X, front_F)
        self.write(PARETO, _csv_bytes(header, zip(*columns) if len(front_X) else []))
        parquet = _write_parquet(out / PARETO_PARQUET, header, columns, self.write)
        if not hybrid:
            self.write_fronts()
        elapsed = self.elapsed()
        paths = _paths(out, parquet, best=hybrid)
        if not hybrid:
            paths["fronts"] = out / FRONTS
        summary = {"generations": int(state.generation), "evaluations": int(state.n_evaluations),
                   "failed_evaluations": int(state.n_failed), "archive_size": len(front_X),
                   "elapsed_seconds": elapsed}
        if best is not None:
            summary["best"] = {"F": best["F"], "status": best["status"], "found_by": best["found_by"],
                               "sqp_iterations": best["sqp"]["iterations"] if best["sqp"] else None}
        self.info.update(status="complete", summary=summary, files={k: p.name for k, p in paths.items()})
        self.info["timings"].update(finished=_now(), elapsed_seconds=elapsed)
        self.write_info()  # last: "complete" means every file above is final
        return RunSummary(out_dir=out, status="complete", generations=summary["generations"],
                          evaluations=summary["evaluations"], archive_size=summary["archive_size"],
                          elapsed_seconds=elapsed, paths=paths, budget=self.config.evaluations,
                          best=summary.get("best"))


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
              progress: Callable[[dict], Any] | None = None, executor=None) -> RunSummary:
    """Run ``config`` to completion in a new run directory ``out_dir`` (created if needed).

    ``progress(row)`` is called after each generation with its history row; ``executor`` (a
    ``distributed.Client``) evaluates each generation on a cluster, with the same results. Raises
    ValueError for a problem that cannot be built, :class:`RunExistsError` if ``out_dir``
    already holds a run (nothing is touched: use :func:`resume_run` or another directory),
    :class:`RunInUseError` if another process runs in it.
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
        driver = _Driver(out, config, problem, engine_cfg, info, None, [], 0.0, progress)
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
                      budget=(info.get("config") or {}).get("evaluations"), best=summary.get("best"))


_PROGRESS_FILES = (CHECKPOINT, LEGACY_CHECKPOINT, FRONT_LIVE, HISTORY, FRONTS, PARETO, PARETO_PARQUET, BEST)


def restart_overwrites(out_dir: str | os.PathLike) -> list[str]:
    """The files of ``out_dir`` that ``resume_run(out_dir, restart=True)`` removes before starting the run
    again from zero (its checkpoint, history and any results)."""
    return [name for name in _PROGRESS_FILES if (Path(out_dir) / name).exists()]


RECORDED_BEFORE = {"kernel": "v1", "index_samples": "n"}
"""Problem options added after runs were recorded, each with the setting a run recorded before it
ran on (its ``run.json`` describes the problem without that key)."""


def problem_as_recorded(config: RunConfig, info: dict | None, out: Path | None = None):
    """The problem a resumed run continues on: the one its ``run.json`` describes, on the settings it
    ran (bit for bit). For each option of :data:`RECORDED_BEFORE` the problem has (as an attribute)
    and the run's options do not name: the recorded value, or, for a run recorded before the option
    existed, the old setting (``kernel="v1"``, ``index_samples="n"``)."""
    problem = config.build_problem()
    recorded = (info or {}).get("problem")
    if not isinstance(recorded, dict) or not recorded:
        return problem
    changed = {}
    for option, before in RECORDED_BEFORE.items():
        if getattr(problem, option, None) is None or option in config.problem_options:
            continue
        value = recorded.get(option, before)
        if value != getattr(problem, option):
            changed[option] = value
    if changed:
        try:
            problem = replace(config, problem_options={**config.problem_options, **changed}).build_problem()
        except ValueError as error:
            where = out / RUN_JSON if out is not None else RUN_JSON
            raise CheckpointError(f"{where}: the recorded problem cannot be rebuilt with {changed}: {error}; "
                                  "nothing was changed") from None
    return problem


def resume_run(out_dir: str | os.PathLike, progress: Callable[[dict], Any] | None = None,
               executor=None, restart: bool = False) -> RunSummary:
    """Continue the run in ``out_dir`` from its last checkpoint (or from the start if it was
    killed before its first checkpoint) to completion.

    A completed run is never rerun: its summary comes back with ``already_complete=True`` (or, with a
    result file missing, :class:`RunError`). An incomplete run whose checkpoint is gone after it had
    checkpointed (``history.csv`` is there) raises :class:`RunError` naming the way out:
    ``restart=True`` removes :func:`restart_overwrites` and starts it again from zero (same seed,
    same results). A corrupt checkpoint or ``run.json`` raises :class:`CheckpointError` naming the
    file. Whatever is refused changes nothing in the directory.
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
            state, history, elapsed = data["state"], data["history"], float(data.get("elapsed_seconds", 0.0))
            fronts = data.get("fronts", [])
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
            timings = info.get("timings") if isinstance(info.get("timings"), dict) else {}
            elapsed = 0.0 if restart else timings.get("elapsed_seconds", 0.0)
            state, history, fronts = None, [], []
            elapsed = float(elapsed) if isinstance(elapsed, (int, float)) and not isinstance(elapsed, bool) else 0.0
            if restart:
                config.build_problem()  # before anything is removed
                for name in lost:
                    (out / name).unlink()
        else:
            raise RunError(f"{out} holds no {RUN_JSON} or {CHECKPOINT} to resume from")
        problem = _with_executor(problem_as_recorded(config, info, out), executor)
        engine_cfg = config.engine_config()
        fresh = _initial_info(config, engine_cfg, problem)
        if info is None:
            info = fresh
        else:
            info.pop("error", None)
            info.update(status="running", engine_config=fresh["engine_config"], versions=fresh["versions"],
                        summary=None, files={})
            timings = info.setdefault("timings", {})
            timings.update(last_started=_now(), finished=None, elapsed_seconds=elapsed,
                           sessions=int(timings.get("sessions", 1)) + 1)
        _remove_stale_temporaries(out)
        driver = _Driver(out, config, problem, engine_cfg, info, state, history, elapsed, progress, fronts)
        driver.write_info()
        if state is not None:
            driver.write_history()  # history.csv matches the checkpoint we continue from
        return driver.run()
