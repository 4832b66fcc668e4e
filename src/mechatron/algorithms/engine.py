"""One protocol for every run engine, and the table of engines by name.

The run driver (:mod:`mechatron.experiments.runner`) drives any :class:`Engine` through these
methods without knowing its type; :data:`ENGINES` names each one: its configuration dataclass
(where its defaults live, and only there), how a budget becomes that configuration
(:attr:`EngineSpec.plan`), which ``algorithm_options`` a run may set
(:attr:`EngineSpec.check_options`), its engine class and its state's kind and class (the
checkpoint's ``engine`` field and the state's ``to_data``/``from_data``,
:mod:`mechatron.statedata`). Add an engine: a config, a state with ``to_data``/``from_data``,
a class with the :class:`Engine` methods, then :func:`register_engine` (docs/architecture.md).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, fields
from typing import Any, Callable, Protocol, runtime_checkable

import numpy as np

from mechatron.algorithms.dominance import evaluate
from mechatron.algorithms.hybrid import (DE, DE_OPTIONS, HYBRID_OPTIONS, HybridConfig, HybridDESQP, HybridEngine,
                                         HybridState)
from mechatron.algorithms.moeed import MODE, MOEED, EngineState, MOEEDConfig, MOEEDEngine, check_moeed_eef
from mechatron.algorithms.pymoo_engine import PYMOO_ALGORITHMS, PymooConfig, PymooEngine, PymooState
from mechatron.algorithms.pymoo_peers import PEERS, check_applies


@runtime_checkable
class Engine(Protocol):
    """What the run driver asks of an engine (``config``: its planned configuration).

    Its state carries ``generation``, ``n_evaluations`` and ``n_failed`` (ints: the run's counts)
    and is checkpoint data: ``state.to_data()`` a :mod:`mechatron.statedata` tree and
    ``type(state).from_data(tree)`` its inverse, checking the untrusted tree (DataError naming the field)."""

    config: Any
    keeps_archive: bool  # a front of several designs (front_live.npz's ``archive``, fronts.npz snapshots)

    def start(self, problem, seed: int) -> Any:
        """A fresh state on ``problem`` (bounds ``xl``, ``xu``), all randomness seeded by ``seed``."""

    def step(self, state, problem) -> Any:
        """One generation on ``problem`` (evaluations included); returns the state (advanced in place)."""

    def finished(self, state) -> bool:
        """Whether the budget is spent."""

    def front(self, state) -> tuple[np.ndarray, np.ndarray]:
        """The result: designs X (n, n_var) and objectives F (n, n_obj)."""

    def history_row(self, state) -> dict:
        """The last generation's row of ``history.csv`` (JSON-able scalars)."""

    def artifacts(self, state, problem) -> dict[str, dict]:
        """Extra result files of a finished run: file name -> JSON record (e.g. the hybrid's ``best.json``)."""

    def summary(self, artifacts: dict[str, dict]) -> dict:
        """Extra fields of ``run.json``'s summary, from :meth:`artifacts` (e.g. ``best``)."""

    def config_record(self) -> dict:
        """``run.json``'s ``engine_config``: the planned configuration as JSON."""


def column_names(problem, attr: str, prefix: str, n: int) -> list[str]:
    """``problem.<attr>`` (n names) as strings, else ``prefix1 .. prefixn``."""
    names = getattr(problem, attr, None)
    if names is not None and len(names) == n:
        return [str(v) for v in names]
    return [f"{prefix}{k + 1}" for k in range(n)]


def _finite(value):
    """``value`` as a float, or None when not finite (strict JSON)."""
    value = float(value)
    return value if np.isfinite(value) else None


def _as_json(cfg) -> dict:
    return json.loads(json.dumps(asdict(cfg)))


class _CoreEngine:
    """The protocol over a ``core`` engine (``core_class(config)``) that has ``step``, ``finished`` and
    ``history_row``: the front is ``state.archive``; no artifacts; the config as JSON."""

    keeps_archive = True
    core_class: type

    def __init__(self, config):
        self.config, self.core = config, self.core_class(config)

    def step(self, state, problem):
        self.core.step(state, problem)
        return state

    def finished(self, state) -> bool:
        return self.core.finished(state)

    def front(self, state) -> tuple[np.ndarray, np.ndarray]:
        return state.archive.X, state.archive.F

    def history_row(self, state) -> dict:
        return self.core.history_row(state)

    def artifacts(self, state, problem) -> dict[str, dict]:
        return {}

    def summary(self, artifacts: dict[str, dict]) -> dict:
        return {}

    def config_record(self) -> dict:
        return _as_json(self.config)


class MOEEDRunEngine(_CoreEngine):
    """MOEED (and MODE) through the protocol: one ask, evaluate, tell per step; the front is the archive."""

    core_class = MOEEDEngine

    def start(self, problem, seed: int) -> EngineState:
        return self.core.start(problem.xl, problem.xu, np.random.default_rng(seed))

    def step(self, state: EngineState, problem) -> EngineState:
        X = self.core.ask(state)
        self.core.tell(state, X, evaluate(problem, X))
        return state

    def config_record(self) -> dict:
        return {**_as_json(self.config), "phase1_generations": self.config.phase1_generations,
                "total_evaluations": self.config.evaluations()}


class HybridRunEngine(_CoreEngine):
    """The hybrid DE + SQP (and DE alone) through the protocol: a DE generation, or the whole fine
    search, per step; the front is the best design, also written as ``best.json``."""

    keeps_archive = False
    core_class = HybridEngine

    def start(self, problem, seed: int) -> HybridState:
        return self.core.start(problem.xl, problem.xu, np.random.default_rng(seed))

    def front(self, state: HybridState) -> tuple[np.ndarray, np.ndarray]:
        X, ev = self.core.best(state)
        return X[None], ev.F

    def artifacts(self, state: HybridState, problem) -> dict[str, dict]:
        """``best.json``: the best design ``x``, ``F``, status, violations, constraint distance, who
        found it, the fine search's outcome and the problem's ``physical_parameters`` when it has them."""
        x, ev = self.core.best(state)
        tier = int(ev.tier[0])
        sqp = None
        if state.sqp_done:
            s = state.sqp
            sqp = {k: s[k] for k in ("iterations", "message", "success", "gradients", "evaluations",
                                     "fd_evaluations")}
            sqp.update(start_J=_finite(s["start_J"]),
                       start_status=("feasible", "infeasible", "failed")[s["start_tier"]],
                       improved=bool(not np.array_equal(x, s["start_x"])))
        record = {"x": [float(v) for v in x], "F": [_finite(v) for v in ev.F[0]],
                  "objective_names": column_names(problem, "objective_names", "f", int(problem.n_obj)),
                  "variable_names": column_names(problem, "variable_names", "x", int(problem.n_var)),
                  "status": ("feasible", "infeasible", "failed")[tier],
                  "violation_count": int(ev.violation_count[0]),
                  "constraint_distance": _finite(ev.constraint_distance[0]),
                  "found_by": "sqp" if sqp is not None and sqp["improved"] else "de", "sqp": sqp}
        physical = getattr(problem, "physical_parameters", None)
        if callable(physical):
            record["physical_parameters"] = {k: np.asarray(v, dtype=float).reshape(-1).tolist()
                                             for k, v in physical(x[None]).items()}
        return {"best.json": record}

    def summary(self, artifacts: dict[str, dict]) -> dict:
        best = artifacts["best.json"]
        return {"best": {"F": best["F"], "status": best["status"], "found_by": best["found_by"],
                         "sqp_iterations": best["sqp"]["iterations"] if best["sqp"] else None}}

    def config_record(self) -> dict:
        return {**_as_json(self.config), "de_evaluations": self.config.evaluations()}  # the SQP's come on top


class PymooRunEngine(_CoreEngine):
    """A pymoo algorithm through the protocol (:class:`~mechatron.algorithms.pymoo_engine.PymooEngine`);
    the front is the feasible non-dominated part of its ``opt``."""

    core_class = PymooEngine

    def start(self, problem, seed: int) -> PymooState:
        return self.core.start(problem, seed)  # pymoo seeds default_rng(seed) itself


# -- the table of engines -----------------------------------------------------------------
@dataclass(frozen=True)
class EngineSpec:
    """One engine of :data:`ENGINES`.

    ``plan(evaluations, options)``: the planned configuration (a ``config_class``) spending that
    budget, ValueError with the reason when it cannot be planned; ``check_options(options)``: the
    ``algorithm_options`` a run may give, ValueError naming the option and the valid ones;
    ``check_problem(problem, options, label)``: ValueError when the engine does not apply to ``problem``
    (``label``: its name in the message).
    ``state_kind`` names ``state_class`` in a checkpoint (several engines may share one).
    ``adapter``: its pymoo ``Algorithm`` for ``minimize`` (None for pymoo's own); ``single_objective``:
    it takes one objective only (``check_problem`` refuses more)."""

    name: str
    config_class: type
    engine_class: Callable[[Any], Engine]
    state_kind: str
    state_class: type
    plan: Callable[[int, dict], Any]
    check_options: Callable[[dict], None] = lambda options: None
    check_problem: Callable[..., None] = lambda problem, options, label="": None
    adapter: type | None = None
    single_objective: bool = False

    def engine(self, config) -> Engine:
        """The engine over a planned ``config`` (TypeError unless a ``config_class``)."""
        if not isinstance(config, self.config_class):
            raise TypeError(f"engine {self.name!r} takes a {self.config_class.__name__}, got {type(config).__name__}")
        return self.engine_class(config)


def _refuse_derived(options: dict, derived) -> None:
    for name in derived:
        if name in options:
            raise ValueError(f"algorithm_options: {name} is derived from evaluations; set evaluations instead")


def _refuse_unknown(options: dict, valid) -> None:
    unknown = [k for k in options if k not in valid]
    if unknown:
        raise ValueError(f"algorithm_options: unknown option(s) {', '.join(map(repr, unknown))}; "
                         f"valid options: {', '.join(valid)}")


def _is_int(value) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _check_population(options: dict, names) -> None:
    for name in names:
        if name in options and _is_int(options[name]) and options[name] < (4 if name == "pop_size" else 1):
            if name == "pop_size":
                raise ValueError(f"pop_size: population too small for rand/1 (needs >= 4), got {options[name]}")
            raise ValueError(f"{name} must be an integer >= 1, got {options[name]}")


MOEED_BUDGET_FIELDS = ("max_generations", "max_evaluations")
MOEED_RUN_OPTIONS = tuple(f.name for f in fields(MOEEDConfig) if f.name not in MOEED_BUDGET_FIELDS)
HYBRID_RUN_OPTIONS = tuple(name for name in HYBRID_OPTIONS if name != "switch_generation")
DE_RUN_OPTIONS = DE_OPTIONS
"""The ``algorithm_options`` of moeed (mode: all but ``eef``), hybrid and de (the rest is planned from the budget)."""


def _moeed_options(algorithm: str):
    def check(options: dict) -> None:
        valid = [n for n in MOEED_RUN_OPTIONS if not (algorithm == "mode" and n == "eef")]
        _refuse_derived(options, MOEED_BUDGET_FIELDS)
        if algorithm == "mode" and "eef" in options:
            raise ValueError("algorithm_options: mode has no eef option (it is MOEED with eef = 1); "
                             "use algorithm 'moeed' to set eef")
        _refuse_unknown(options, valid)
        if algorithm == "moeed" and "eef" in options:
            check_moeed_eef(options["eef"], alternative="algorithm 'mode'")
        _check_population(options, ("pop_size", "second_pop_size"))
    return check


def _moeed_plan(forced: dict):
    def plan(evaluations: int, options: dict) -> MOEEDConfig:
        try:
            return MOEEDConfig.for_budget(evaluations, **{**options, **forced})
        except ValueError as error:
            prefix = "" if str(error).startswith("evaluations") else "algorithm_options: "
            raise ValueError(f"{prefix}{error}") from None
    return plan


def _hybrid_options(valid):
    def check(options: dict) -> None:
        _refuse_derived(options, ("switch_generation",))
        _refuse_unknown(options, valid)
        _check_population(options, ("pop_size",))
    return check


def _hybrid_plan(forced: dict):
    def plan(evaluations: int, options: dict) -> HybridConfig:
        try:
            return HybridConfig.for_budget(evaluations, **{**options, **forced})
        except ValueError as error:
            raise ValueError(f"algorithm_options: {error}") from None
    return plan


def _single_objective(name: str):
    def check(problem, options: dict, label: str = "the problem") -> None:
        if int(problem.n_obj) != 1:
            raise ValueError(f"algorithm: {name} is single-objective (n_obj == 1), but {label} "
                             f"has {problem.n_obj} objectives; use moeed or mode, or a single-objective form")
    return check


def _pymoo_spec(name: str) -> EngineSpec:
    return EngineSpec(name, PymooConfig, PymooRunEngine, "pymoo", PymooState,
                      plan=lambda evaluations, options: PymooConfig(name, dict(options), evaluations),
                      check_problem=(lambda problem, options, label="": check_applies(name, problem, options))
                      if name in PEERS else (lambda problem, options, label="": None))


def _builtin_engines() -> dict[str, EngineSpec]:
    ours = {
        "moeed": EngineSpec("moeed", MOEEDConfig, MOEEDRunEngine, "moeed", EngineState, _moeed_plan({}),
                            _moeed_options("moeed"), adapter=MOEED),
        "mode": EngineSpec("mode", MOEEDConfig, MOEEDRunEngine, "moeed", EngineState, _moeed_plan({"eef": 1.0}),
                           _moeed_options("mode"), adapter=MODE),
        "de": EngineSpec("de", HybridConfig, HybridRunEngine, "hybrid", HybridState, _hybrid_plan({"sqp_max_iter": 0}),
                         _hybrid_options(DE_RUN_OPTIONS), _single_objective("de"), adapter=DE, single_objective=True),
        "hybrid": EngineSpec("hybrid", HybridConfig, HybridRunEngine, "hybrid", HybridState, _hybrid_plan({}),
                             _hybrid_options(HYBRID_RUN_OPTIONS), _single_objective("hybrid"), adapter=HybridDESQP,
                             single_objective=True),
    }
    return {**ours, **{name: _pymoo_spec(name) for name in PYMOO_ALGORITHMS}}


ENGINES: dict[str, EngineSpec] = _builtin_engines()
"""Every engine a run may use, by name (``RunConfig.algorithm``): ours (moeed, mode, de, hybrid), then pymoo's."""


def register_engine(spec: EngineSpec) -> EngineSpec:
    """Add ``spec`` to :data:`ENGINES` (ValueError if its name is taken or its state kind names another class)."""
    if not isinstance(spec, EngineSpec):
        raise TypeError(f"register_engine takes an EngineSpec, got {type(spec).__name__}")
    if spec.name in ENGINES:
        raise ValueError(f"engine name {spec.name!r} is taken; registered: {', '.join(ENGINES)}")
    if state_classes().get(spec.state_kind, spec.state_class) is not spec.state_class:
        raise ValueError(f"state kind {spec.state_kind!r} already names {state_classes()[spec.state_kind].__name__}")
    ENGINES[spec.name] = spec
    return spec


def engine_names() -> tuple[str, ...]:
    return tuple(ENGINES)


def engine_spec(name: str) -> EngineSpec:
    """The entry of ``name`` (case-insensitive); ValueError naming ``algorithm`` and the valid names."""
    if not isinstance(name, str) or name.lower() not in ENGINES:
        raise ValueError(f"algorithm: unknown algorithm {name!r}; valid names: {', '.join(ENGINES)}")
    return ENGINES[name.lower()]


def state_classes() -> dict[str, type]:
    """State kind -> state class, over every registered engine (what a checkpoint's ``engine`` may say)."""
    kinds: dict[str, type] = {}
    for spec in ENGINES.values():
        kinds.setdefault(spec.state_kind, spec.state_class)
    return kinds


def state_kind(state) -> str:
    """The kind a checkpoint records for ``state``; TypeError for no registered engine's state."""
    for kind, cls in state_classes().items():
        if isinstance(state, cls):
            return kind
    raise TypeError(f"not an engine state: {type(state).__name__}")


__all__ = ["ENGINES", "Engine", "EngineSpec", "HybridRunEngine", "MOEEDRunEngine", "PymooRunEngine",
           "column_names", "engine_names", "engine_spec", "register_engine", "state_classes", "state_kind"]
