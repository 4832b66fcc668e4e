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
  versions (mechatron, numpy, numba, pymoo, python), ``problem.describe()`` (variant,
  corrections), the status (``"running"``, ``"interrupted"``, ``"failed"`` with ``"error"``,
  ``"complete"``) and timings.
  Written at the start (and at each resume) and last of all at the end: ``"complete"`` in
  ``run.json`` means every other file is final.
- ``checkpoint.pkl``: configuration, engine state (with its random generator) and the
  history so far, written atomically (temporary file, fsync, ``os.replace``, directory
  fsync) every ``checkpoint_seconds`` and/or every ``checkpoint_generations`` generations,
  and at the end. It is a pickle of an envelope ``{"format", "version", "sha256",
  "payload"}`` whose ``payload`` (the pickled checkpoint) is checked against its digest
  before it is unpickled, so a truncated or damaged file is reported, never half-read.
  Load one with :func:`load_checkpoint`. Pickles execute code when loaded: resume only
  run directories you trust.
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

Determinism: every random draw comes from the generator in the engine state, seeded by
``seed``; checkpoints are taken only between generations and change nothing, so timing
never affects results. A run killed at any moment (SIGKILL included) and resumed ends
with the same ``pareto.csv``, byte for byte, and the same history (``elapsed_seconds``
aside) as an uninterrupted run. An exception between generations (Ctrl-C, or an error
raised by the ``progress`` callback) checkpoints the last completed generation before it
propagates.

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
import time
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Callable

import numpy as np

from mechatron import __version__
from mechatron.algorithms.dominance import evaluate
from mechatron.algorithms.hybrid import HybridConfig, HybridEngine, HybridState
from mechatron.algorithms.moeed import EngineState, MOEEDConfig, MOEEDEngine, check_moeed_eef
from mechatron.algorithms import ALGORITHMS as _ALGORITHM_CLASSES, SINGLE_OBJECTIVE
from mechatron.algorithms.pymoo_engine import PYMOO_ALGORITHMS, PymooConfig, PymooEngine, PymooState
from mechatron.io import write_bytes_atomic, write_json_atomic
from mechatron.problems import get_problem, problem_names

__all__ = [
    "ALGORITHMS",
    "CHECKPOINT_VERSION",
    "CheckpointError",
    "RunConfig",
    "RunError",
    "RunExistsError",
    "RunInUseError",
    "RunSummary",
    "check_new_run_dir",
    "design_from_pareto",
    "load_checkpoint",
    "load_front",
    "read_run_info",
    "resume_run",
    "run_design",
    "start_run",
]

ALGORITHMS = tuple(_ALGORITHM_CLASSES) + tuple(PYMOO_ALGORITHMS)
"""Algorithm names accepted by :class:`RunConfig`: ours, then pymoo's (:mod:`mechatron.algorithms.pymoo_engine`)."""

PYMOO_PREFIX = "pymoo:"
CHECKPOINT_FORMAT = "mechatron.run-checkpoint"
CHECKPOINT_VERSION = 1

RUN_JSON, CHECKPOINT, HISTORY, PARETO, PARETO_PARQUET, LOCK = (
    "run.json", "checkpoint.pkl", "history.csv", "pareto.csv", "pareto.parquet", ".lock")
BEST, FRONTS = "best.json", "fronts.npz"
FRONT_SNAPSHOTS = 40  # fronts.npz: the front each time another 1/40 of the budget is spent
_RUN_FILES = (RUN_JSON, CHECKPOINT, HISTORY, PARETO, PARETO_PARQUET, BEST, FRONTS)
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
        ``spea2``, ``smsemoa``, ``agemoea``: :data:`~mechatron.algorithms.pymoo_engine.PYMOO_ALGORITHM_OPTIONS`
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
            from mechatron.robust import Scenarios, robust

            statistic = self.robust["statistic"]
            try:
                problem = robust(problem, Scenarios.from_dict(self.robust["scenarios"]),
                                 tuple(statistic) if isinstance(statistic, list) else statistic,
                                 self.robust["max_failure_share"])
            except (TypeError, ValueError) as error:
                raise ValueError(f"robust: {error}") from None
        if self.algorithm in SINGLE_OBJECTIVE and int(problem.n_obj) != 1:
            raise ValueError(f"algorithm: {self.algorithm} is single-objective (n_obj == 1), but {self.problem} "
                             f"has {problem.n_obj} objectives; use moeed or mode, or a single-objective form")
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


def _checkpoint_bytes(config: RunConfig, state: EngineState | HybridState | PymooState, history: list,
                      elapsed: float, fronts: list | None = None) -> bytes:
    payload = pickle.dumps({"config": config.to_dict(), "state": state, "history": history,
                            "elapsed_seconds": float(elapsed), "mechatron_version": __version__,
                            "fronts": fronts or []},
                           protocol=pickle.HIGHEST_PROTOCOL)
    envelope = {"format": CHECKPOINT_FORMAT, "version": CHECKPOINT_VERSION,
                "sha256": hashlib.sha256(payload).hexdigest(), "payload": payload}
    return pickle.dumps(envelope, protocol=pickle.HIGHEST_PROTOCOL)


def load_checkpoint(path: str | os.PathLike) -> dict:
    """The checkpoint in ``path``: ``{"config" (dict), "state" (EngineState or HybridState), "history" (list of
    dicts), "elapsed_seconds", "mechatron_version"}``.

    Raises :class:`CheckpointError` naming the file if it is unreadable, truncated, damaged
    (digest mismatch) or of another format version; the file is never modified.
    """
    path = Path(path)
    hint = "it was left untouched; restore it from a copy, or start the run again into another --out"
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise CheckpointError(f"cannot read the checkpoint {path}: {error}") from None
    try:
        envelope = _EnvelopeUnpickler(io.BytesIO(raw)).load()
    except Exception as error:
        raise CheckpointError(f"the checkpoint {path} is corrupt or truncated ({type(error).__name__}: "
                              f"{error}); {hint}") from None
    if not (isinstance(envelope, dict) and envelope.get("format") == CHECKPOINT_FORMAT):
        raise CheckpointError(f"{path} is not a mechatron run checkpoint; {hint}")
    if envelope.get("version") != CHECKPOINT_VERSION:
        raise CheckpointError(f"the checkpoint {path} has format version {envelope.get('version')!r}; this "
                              f"mechatron ({__version__}) reads version {CHECKPOINT_VERSION}")
    payload = envelope.get("payload")
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != envelope.get("sha256"):
        raise CheckpointError(f"the checkpoint {path} is corrupt (its digest does not match); {hint}")
    try:
        data = pickle.loads(payload)
    except Exception as error:
        raise CheckpointError(f"the checkpoint {path} cannot be loaded ({type(error).__name__}: {error}); "
                              f"{hint}") from None
    if not (isinstance(data, dict) and isinstance(data.get("config"), dict)
            and isinstance(data.get("state"), (EngineState, HybridState, PymooState)) and isinstance(data.get("history"), list)):
        raise CheckpointError(f"the checkpoint {path} does not hold a run (config, engine state, history); {hint}")
    return data


def read_run_info(out_dir: str | os.PathLike) -> dict:
    """The contents of ``out_dir/run.json``; :class:`RunError` if absent, CheckpointError if unreadable."""
    path = Path(out_dir) / RUN_JSON
    if not path.exists():
        raise RunError(f"{Path(out_dir)} holds no run ({RUN_JSON} is missing)")
    try:
        info = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as error:
        raise CheckpointError(f"{path} is unreadable or corrupt ({error}); it was left untouched") from None
    if not isinstance(info, dict) or not isinstance(info.get("config"), dict):
        raise CheckpointError(f"{path} does not describe a run (no 'config'); it was left untouched")
    return info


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


def load_front(out_dir: str | os.PathLike) -> tuple[np.ndarray, list[str]]:
    """Objectives ``F`` (n, m) of a completed run's ``pareto.csv`` and their names."""
    out = Path(out_dir)
    info = read_run_info(out)
    names = info.get("objective_names")
    with open(out / PARETO, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    if not names:
        raise RunError(f"{out / RUN_JSON} names no objectives")
    index = [header.index(n) for n in names]
    F = np.array([[float(r[i]) for i in index] for r in body], dtype=float).reshape(len(body), len(names))
    return F, list(names)


def design_from_pareto(out_dir: str | os.PathLike, row: int) -> dict:
    """Row ``row`` (0 = the first archive member) of a completed run's ``pareto.csv`` as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x`` (the exact design vector) and a ``note`` naming the run, the row and its objectives."""
    out = Path(out_dir)
    info = read_run_info(out)
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"{out} is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    with open(out / PARETO, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    header, body = rows[0], rows[1:]
    if not body:
        raise RunError(f"{out / PARETO} has no rows: the run's archive is empty")
    if not (_is_int(row) and 0 <= row < len(body)):
        raise ValueError(f"row must be an integer in 0..{len(body) - 1} (the rows of {out / PARETO}), got {row!r}")
    values = dict(zip(header, body[row]))
    x = [float(values[name]) for name in info["variable_names"]]
    objectives = ", ".join(f"{name} = {values[name]}" for name in info["objective_names"])
    return run_design(info, x, f"row {row} of {out / PARETO} ({objectives})")


def run_design(info: dict, x, note: str) -> dict:
    """Design vector ``x`` (n_var,) of the run described by ``info`` (its ``run.json``) as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x`` and ``note``. RunError for a run on a pymoo test problem."""
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"this is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    design = {"problem": config.problem, "x": [float(v) for v in x], "note": note}
    if "variant" in config.problem_options:
        design["variant"] = config.problem_options["variant"]
    return design


# -- the run ------------------------------------------------------------------------------
def _versions() -> dict:
    import numba
    import pymoo

    return {"mechatron": __version__, "numpy": np.__version__, "numba": numba.__version__,
            "pymoo": getattr(pymoo, "__version__", "unknown"), "python": platform.python_version(),
            "platform": platform.platform()}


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

    def checkpoint(self) -> None:
        write_bytes_atomic(self.out / CHECKPOINT,
                            _checkpoint_bytes(self.config, self.state, self.history, self.elapsed(), self.fronts))
        self.saved_rows = len(self.history)
        self.write_history()

    def write_history(self) -> None:
        columns: list[str] = []
        for row in self.history:
            columns.extend(k for k in row if k not in columns and k != "elapsed_seconds")
        columns.append("elapsed_seconds")
        write_bytes_atomic(self.out / HISTORY,
                            _csv_bytes(columns, ([row.get(k) for k in columns] for row in self.history)))

    def write_info(self) -> None:
        write_json_atomic(self.out / RUN_JSON, self.info)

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
        except BaseException as error:
            with contextlib.suppress(Exception):
                if consistent and self.saved_rows != len(self.history):
                    self.checkpoint()  # the last completed generation (mid-generation: the last checkpoint)
                if isinstance(error, (KeyboardInterrupt, SystemExit)):
                    self.info["status"] = "interrupted"
                else:
                    self.info.update(status="failed", error=f"{type(error).__name__}: {error}")
                self.info["timings"]["elapsed_seconds"] = self.elapsed()
                self.write_info()
            raise
        return self.finish()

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
        write_bytes_atomic(self.out / FRONTS, buffer.getvalue())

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
            write_json_atomic(out / BEST, best)
        else:
            front_X, front_F = state.archive.X, state.archive.F
        header, columns = _pareto_table(self.problem, front_X, front_F)
        write_bytes_atomic(out / PARETO, _csv_bytes(header, zip(*columns) if len(front_X) else []))
        parquet = _write_parquet(out / PARETO_PARQUET, header, columns)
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


def _write_parquet(path: Path, header: list[str], columns: list[np.ndarray]) -> bool:
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return False
    table = pa.table({name: pa.array(np.asarray(col, dtype=float)) for name, col in zip(header, columns)})
    buffer = pa.BufferOutputStream()
    pq.write_table(table, buffer)
    write_bytes_atomic(path, buffer.getvalue().to_pybytes())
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


def _completed_summary(out: Path, info: dict) -> RunSummary | None:
    summary = info.get("summary") or {}
    files = info.get("files") or {}
    paths = {k: out / v for k, v in files.items()}
    if info.get("status") != "complete" or not paths or not all(p.exists() for p in paths.values()):
        return None
    return RunSummary(out_dir=out, status="complete", generations=int(summary.get("generations", 0)),
                      evaluations=int(summary.get("evaluations", 0)),
                      archive_size=int(summary.get("archive_size", 0)),
                      elapsed_seconds=float(summary.get("elapsed_seconds", 0.0)), paths=paths,
                      already_complete=True, message=f"the run in {out} is already complete; nothing to do",
                      budget=(info.get("config") or {}).get("evaluations"), best=summary.get("best"))


RECORDED_BEFORE = {"kernel": "v1", "index_samples": "n"}
"""Problem options added after runs were recorded, each with the setting a run recorded before it
ran on (its ``run.json`` describes the problem without that key)."""


def _problem_as_recorded(config: RunConfig, info: dict | None, out: Path | None = None):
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
               executor=None) -> RunSummary:
    """Continue the run in ``out_dir`` from its last checkpoint (or from the start if it was
    killed before its first checkpoint) to completion.

    A completed run is not rerun: its summary comes back with ``already_complete=True``.
    A corrupt checkpoint or ``run.json`` raises :class:`CheckpointError` naming the file,
    and nothing in the directory is changed.
    """
    out = Path(out_dir)
    if not out.is_dir():
        raise RunError(f"no run directory {out}")
    if not _existing_run_files(out):
        raise RunError(f"{out} holds no run (no {RUN_JSON} or {CHECKPOINT}); start one with `mechatron optimize "
                       f"--out {out}`")
    with _RunLock(out):
        info = read_run_info(out) if (out / RUN_JSON).exists() else None
        if info is not None:
            done = _completed_summary(out, info)
            if done is not None:
                return done
        if (out / CHECKPOINT).exists():
            data = load_checkpoint(out / CHECKPOINT)
            try:
                config = RunConfig.from_dict(data["config"])
            except ValueError as error:
                raise CheckpointError(f"the checkpoint {out / CHECKPOINT} holds an invalid configuration: "
                                      f"{error}") from None
            if info is not None and info["config"] != config.to_dict():
                raise CheckpointError(f"{out / RUN_JSON} and {out / CHECKPOINT} describe different runs; "
                                      "nothing was changed")
            state, history, elapsed = data["state"], data["history"], float(data.get("elapsed_seconds", 0.0))
            fronts = data.get("fronts", [])
        elif info is not None:  # killed before the first checkpoint: start again (same seed, same run)
            try:
                config = RunConfig.from_dict(info["config"])
            except ValueError as error:
                raise CheckpointError(f"{out / RUN_JSON} holds an invalid configuration: {error}") from None
            state, history, elapsed = None, [], float(info.get("timings", {}).get("elapsed_seconds", 0.0))
            fronts = []
        else:
            raise RunError(f"{out} holds no {RUN_JSON} or {CHECKPOINT} to resume from")
        problem = _with_executor(_problem_as_recorded(config, info, out), executor)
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
