"""Run configuration: :class:`RunConfig`, :class:`RunSummary`, the run files' names and formats, and the run errors."""

from __future__ import annotations

import json
import math
import threading
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any

import numpy as np

from mechatron.algorithms.archive import Archive
from mechatron.algorithms.dominance import Evaluation
from mechatron.algorithms.engine import ENGINES, engine_spec
from mechatron.algorithms.hybrid import HybridState
from mechatron.algorithms.moeed import EngineState
from mechatron.algorithms.pymoo_engine import PYMOO_PICKLE_GLOBALS, PymooState, _Front
from mechatron.statedata import NUMPY_PICKLE_GLOBALS
from mechatron.problems import get_problem, problem_names


ALGORITHMS = tuple(ENGINES)
"""Algorithm names accepted by :class:`RunConfig` (the built-in engines of
:data:`mechatron.algorithms.engine.ENGINES`): ours, then pymoo's; an engine registered later is accepted too."""

PYMOO_PREFIX = "pymoo:"
CHECKPOINT_FORMAT = "mechatron.run-checkpoint"
CHECKPOINT_VERSION = 2  # 2: checkpoint.npz (data); 1: checkpoint.pkl (a pickle; read with an allow-list)
LEGACY_CHECKPOINT_VERSION = 1

RUN_JSON, CHECKPOINT, HISTORY, PARETO, PARETO_PARQUET, LOCK = (
    "run.json", "checkpoint.npz", "history.csv", "pareto.csv", "pareto.parquet", ".lock")
LEGACY_CHECKPOINT, FRONT_LIVE = "checkpoint.pkl", "front_live.npz"
BEST, FRONTS = "best.json", "fronts.npz"
KEPT_DIR = "kept"  # checkpoints kept at chosen generations, for forks (mechatron.experiments.fork)


def kept_checkpoint_name(generation: int) -> str:
    """The kept checkpoint of ``generation``, relative to its run directory."""
    return f"{KEPT_DIR}/checkpoint_{int(generation)}.npz"

FRONT_SNAPSHOTS = 40  # fronts.npz: the front each time another 1/40 of the budget is spent
_RUN_FILES = (RUN_JSON, CHECKPOINT, LEGACY_CHECKPOINT, FRONT_LIVE, HISTORY, PARETO, PARETO_PARQUET, BEST, FRONTS)
_LEGACY_GLOBALS = NUMPY_PICKLE_GLOBALS | PYMOO_PICKLE_GLOBALS | {
    f"{cls.__module__}.{cls.__qualname__}" for cls in (EngineState, HybridState, PymooState, _Front, Evaluation,
                                                        Archive)}
"""What a version-1 ``checkpoint.pkl`` may refer to: our state classes, numpy's data and pymoo's
algorithms (:data:`~mechatron.algorithms.pymoo_engine.PYMOO_PICKLE_GLOBALS`); nothing else is resolved."""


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

        # algorithm: the engine's entry checks its options (mechatron.algorithms.engine.ENGINES)
        spec = engine_spec(self.algorithm)
        object.__setattr__(self, "algorithm", spec.name)
        if not isinstance(self.algorithm_options, dict):
            raise ValueError(f"algorithm_options must be a dict, got {type(self.algorithm_options).__name__}")
        options = _json_canonical("algorithm_options", self.algorithm_options)
        spec.check_options(options)
        object.__setattr__(self, "algorithm_options", options)
        self._check_budget_and_checkpoints()
        self.engine_config()  # option values (F, CR, bound_handling, ...) checked by the engine's config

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

    def engine_config(self):
        """The resolved engine configuration, planned from the budget by the engine's entry
        (``MOEEDConfig.for_budget(evaluations, ...)``, ``HybridConfig.for_budget`` with
        ``sqp_max_iter = 0`` for ``de``, a :class:`PymooConfig` for pymoo's)."""
        return engine_spec(self.algorithm).plan(self.evaluations, dict(self.algorithm_options))

    def build_problem(self):
        """A fresh problem instance; ValueError naming ``problem``/``problem_options`` if it cannot be
        built, or ``algorithm`` if a single-objective algorithm meets several objectives."""
        problem = self._build_problem()
        if self.robust is not None:
            problem = robust_problem(problem, self.robust)
        engine_spec(self.algorithm).check_problem(problem, self.algorithm_options, self.problem)  # n_obj, MOEA/D...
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
    evaluation_seconds: float | None = None  # wall time inside the problem's evaluations (None: not recorded)

    @property
    def evaluation_share(self) -> float | None:
        """``evaluation_seconds / elapsed_seconds`` (the evaluator's share of the wall time), or None."""
        if self.evaluation_seconds is None or not self.elapsed_seconds > 0:
            return None
        return self.evaluation_seconds / self.elapsed_seconds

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
