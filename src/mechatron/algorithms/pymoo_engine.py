"""pymoo's own algorithms (NSGA-II, GDE3, ...) as resumable run engines, for ``mechatron compare``.

A :class:`PymooEngine` drives a pymoo ``Algorithm`` through its ask/tell interface, one
generation per :meth:`PymooEngine.step`; its :class:`PymooState` holds the set-up algorithm
(with its ``numpy.random.Generator``, seeded by the run's seed), so a checkpoint is the state
and a resumed run is bit-identical to an uninterrupted one. pymoo ranks by its own ``CV``
(for a :class:`mechatron.problems.CoDesignProblem`, the ``G`` encoded to agree with our
constrained dominance). The run's front is the feasible non-dominated members of the
algorithm's ``opt`` (its final population's best): never an infeasible design.
"""

from __future__ import annotations

import io
import pickle
import types
from dataclasses import dataclass, field as dataclass_field

import numpy as np

from mechatron.algorithms.pymoo_peers import PEER_OPTIONS, PEER_PICKLE_GLOBALS, PEERS, build_peer, check_applies
from mechatron.statedata import NUMPY_PICKLE_GLOBALS, DataError, array_field, field, restricted_loads

PYMOO_ALGORITHMS = {
    "nsga2": ("pymoo.algorithms.moo.nsga2", "NSGA2"),
    "gde3": ("pymoo.algorithms.moo.gde3", "GDE3"),
    "spea2": ("pymoo.algorithms.moo.spea2", "SPEA2"),
    "smsemoa": ("pymoo.algorithms.moo.sms", "SMSEMOA"),
    "agemoea": ("pymoo.algorithms.moo.age", "AGEMOEA"),
    **PEERS,  # ctaea, nsga3, moead: reference directions from n_obj and pop_size (mechatron.algorithms.pymoo_peers)
}
"""Names accepted by :class:`PymooConfig` -> (module, class) in pymoo."""

PYMOO_ALGORITHM_OPTIONS = {
    "nsga2": ("pop_size", "n_offsprings"),
    "gde3": ("pop_size", "variant", "CR", "F", "gamma"),
    "spea2": ("pop_size", "n_offsprings"),
    "smsemoa": ("pop_size", "n_offsprings"),
    "agemoea": ("pop_size", "n_offsprings"),
    **PEER_OPTIONS,
}
"""The constructor options a run may set (numbers and strings: they go to ``run.json``)."""


def pymoo_class(name: str):
    import importlib

    module, cls = PYMOO_ALGORITHMS[name]
    return getattr(importlib.import_module(module), cls)


@dataclass(frozen=True)
class PymooConfig:
    """A pymoo algorithm ``name`` with constructor ``options``, run until ``evaluations`` are spent
    (at most one generation more). ValueError naming the option and the valid ones."""

    name: str
    options: dict = dataclass_field(default_factory=dict)
    evaluations: int = 0

    def __post_init__(self):
        if self.name not in PYMOO_ALGORITHMS:
            raise ValueError(f"unknown pymoo algorithm {self.name!r}; valid names: {', '.join(PYMOO_ALGORITHMS)}")
        valid = PYMOO_ALGORITHM_OPTIONS[self.name]
        unknown = [k for k in self.options if k not in valid]
        if unknown:
            raise ValueError(f"algorithm_options: unknown option(s) {', '.join(map(repr, unknown))} for "
                             f"{self.name}; valid options: {', '.join(valid)}")
        pop = self.options.get("pop_size", 100)
        if isinstance(pop, bool) or not isinstance(pop, int) or pop < 4:
            raise ValueError(f"pop_size must be an integer >= 4, got {pop!r}")
        if self.evaluations < pop:
            raise ValueError(f"evaluations must be at least the initial population (pop_size = {pop}), "
                             f"got {self.evaluations}")
        self.build()  # pymoo checks the values (e.g. GDE3's variant)

    def build(self, n_obj: int = 2):
        """A fresh pymoo algorithm (not set up); ``n_obj`` sets a peer's reference directions."""
        cls = pymoo_class(self.name)
        try:
            if self.name in PEERS:
                return build_peer(cls, self.name, self.options, n_obj)
            return cls(**self.options)
        except (TypeError, ValueError) as error:
            raise ValueError(f"algorithm_options: {self.name} refuses {self.options}: {error}") from None


PYMOO_PICKLE_GLOBALS = frozenset({
    "pymoo.algorithms.moo.age.AGEMOEA", "pymoo.algorithms.moo.age.AGEMOEASurvival",
    "pymoo.algorithms.moo.gde3.GDE3", "pymoo.algorithms.moo.nsde.VariantDE",
    "pymoo.algorithms.moo.nsga2.NSGA2", "pymoo.algorithms.moo.nsga2.binary_tournament",
    "pymoo.algorithms.moo.nsga3.HyperplaneNormalization",
    "pymoo.algorithms.moo.sms.LeastHypervolumeContributionSurvival", "pymoo.algorithms.moo.sms.SMSEMOA",
    "pymoo.algorithms.moo.sms.cv_and_dom_tournament",
    "pymoo.algorithms.moo.spea2.SPEA2", "pymoo.algorithms.moo.spea2.SPEA2Survival",
    "pymoo.algorithms.moo.spea2.spea_binary_tournament",
    "pymoo.core.callback.Callback", "pymoo.core.duplicate.DefaultDuplicateElimination",
    "pymoo.core.duplicate.NoDuplicateElimination", "pymoo.core.duplicate.default_attr",
    "pymoo.core.evaluator.Evaluator", "pymoo.core.individual.Individual", "pymoo.core.initialization.Initialization",
    "pymoo.core.mating.Mating", "pymoo.core.population.Population", "pymoo.core.repair.NoRepair",
    "pymoo.core.termination.NoTermination", "pymoo.core.variable.Real",
    "pymoo.operators.crossover.dex.bounce_back", "pymoo.operators.crossover.sbx.SBX",
    "pymoo.operators.mutation.nom.NoMutation", "pymoo.operators.mutation.pm.PM",
    "pymoo.operators.sampling.lhs.LHS", "pymoo.operators.sampling.lhs.criterion_maxmin",
    "pymoo.operators.sampling.rnd.FloatRandomSampling", "pymoo.operators.selection.des.DES",
    "pymoo.operators.selection.tournament.TournamentSelection",
    "pymoo.operators.survival.rank_and_crowding.classes.RankAndCrowding",
    "pymoo.operators.survival.rank_and_crowding.metrics.FunctionalDiversity",
    "pymoo.operators.survival.rank_and_crowding.metrics.calc_crowding_distance",
    "pymoo.termination.cv.ConstraintViolationTermination", "pymoo.termination.default.DefaultMultiObjectiveTermination",
    "pymoo.termination.ftol.MultiObjectiveSpaceTermination", "pymoo.termination.max_eval.MaximumFunctionCallTermination",
    "pymoo.termination.max_gen.MaximumGenerationTermination", "pymoo.termination.robust.RobustTermination",
    "pymoo.termination.xtol.DesignSpaceTermination",
    "pymoo.util.display.column.Column", "pymoo.util.display.display.Display",
    "pymoo.util.display.multi.MultiObjectiveOutput", "pymoo.util.display.multi.NumberOfNondominatedSolutions",
    "pymoo.util.display.output.NumberOfEvaluations", "pymoo.util.display.output.NumberOfGenerations",
    "pymoo.util.display.single.AverageConstraintViolation", "pymoo.util.display.single.MinimumConstraintViolation",
    "pymoo.util.nds.non_dominated_sorting.NonDominatedSorting", "pymoo.util.sliding_window.SlidingWindow",
    "numpy.sum",
    "mechatron.algorithms.pymoo_engine._pymoo_global",
}) | PEER_PICKLE_GLOBALS
"""Every class and function a pickled, set-up pymoo algorithm of :data:`PYMOO_ALGORITHMS` refers to
(pymoo 0.6.2; its problem detached), found by recording them over runs of the first five on ZDT1, ZDT3 and
``serial-parallel-3dof`` and of the peers (:data:`~mechatron.algorithms.pymoo_peers.PEER_PICKLE_GLOBALS`) on
ZDT1 and DTLZ2 (``tests/test_checkpoint_data.py`` and ``tests/test_compare.py`` check it still covers them). With
:data:`mechatron.statedata.NUMPY_PICKLE_GLOBALS`, the only globals :func:`load_algorithm` resolves."""


def _pymoo_global(name: str):
    """The allowed pymoo function ``name`` (``module.name``); how a decorated one (whose own name is a
    closure's, e.g. SMS-EMOA's tournament) is pickled."""
    import importlib

    if name not in PYMOO_PICKLE_GLOBALS or name.startswith("mechatron."):
        raise ValueError(f"{name} is not an allowed pymoo function")
    module, _, attribute = name.rpartition(".")
    return getattr(importlib.import_module(module), attribute)


class _AlgorithmPickler(pickle.Pickler):
    """Pickles decorated pymoo functions by their allowed name (:func:`_pymoo_global`)."""

    def reducer_override(self, obj):
        if isinstance(obj, types.FunctionType) and "<locals>" in obj.__qualname__:
            for name in PYMOO_PICKLE_GLOBALS:
                if name.startswith("pymoo.") and _resolves_to(name, obj):
                    return _pymoo_global, (name,)
        return NotImplemented


def _resolves_to(name: str, obj) -> bool:
    import importlib
    import sys

    module, _, attribute = name.rpartition(".")
    if module not in sys.modules:
        return False
    return getattr(importlib.import_module(module), attribute, None) is obj


def dump_algorithm(algorithm) -> bytes:
    """The pickle of a set-up pymoo ``algorithm`` without its problem (rebuilt from the run's configuration)."""
    problem = getattr(algorithm, "problem", None)
    algorithm.problem = None
    try:
        buffer = io.BytesIO()
        _AlgorithmPickler(buffer, protocol=5).dump(algorithm)
        return buffer.getvalue()
    finally:
        algorithm.problem = problem


def load_algorithm(data: bytes):
    """The pymoo algorithm :func:`dump_algorithm` wrote, resolving only :data:`PYMOO_PICKLE_GLOBALS` and
    numpy's data constructors; ``pickle.UnpicklingError`` (before anything is called) for anything else,
    ValueError if it is not a pymoo algorithm."""
    from pymoo.core.algorithm import Algorithm

    algorithm = restricted_loads(data, PYMOO_PICKLE_GLOBALS | NUMPY_PICKLE_GLOBALS)
    if not isinstance(algorithm, Algorithm):
        raise ValueError(f"expected a pymoo algorithm, got {type(algorithm).__name__}")
    return algorithm


@dataclass
class _Front:
    X: np.ndarray
    F: np.ndarray

    def __len__(self) -> int:
        return len(self.X)


@dataclass
class PymooState:
    """The set-up pymoo algorithm and the counts of the run (the problem is re-attached at the next step).

    As data (:meth:`to_data`), the algorithm is its pickle (:func:`dump_algorithm`) in a uint8 array,
    read back by :func:`load_algorithm` (allowed classes only)."""

    algorithm: object
    generation: int = 0  # completed generations (0: initial population evaluated)
    n_evaluations: int = 0
    n_failed: int = 0
    n_feasible: int = 0  # feasible designs evaluated so far
    archive: _Front | None = None

    def to_data(self) -> dict:
        """The state as a :mod:`mechatron.statedata` tree."""
        return {"algorithm_pickle": np.frombuffer(dump_algorithm(self.algorithm), dtype=np.uint8),
                "generation": self.generation, "n_evaluations": self.n_evaluations, "n_failed": self.n_failed,
                "n_feasible": self.n_feasible,
                "archive": None if self.archive is None else {"X": self.archive.X, "F": self.archive.F}}

    @classmethod
    def from_data(cls, data: dict, where: str = "state") -> "PymooState":
        """The state :meth:`to_data` wrote, checked (``DataError`` naming the field or the refused class)."""
        raw = array_field(data, "algorithm_pickle", where, 1, "u")
        try:
            algorithm = load_algorithm(raw.tobytes())
        except Exception as error:  # UnpicklingError, ValueError, EOFError, ...
            raise DataError(f"{where}.algorithm_pickle: not a pymoo algorithm of the allowed classes "
                            f"({type(error).__name__}: {error})") from None
        archive = field(data, "archive", dict, where, optional=True)
        if archive is not None:
            X = array_field(archive, "X", f"{where}.archive", 2)
            archive = _Front(X, array_field(archive, "F", f"{where}.archive", 2, shape=(len(X), None)))
        counts = {name: field(data, name, int, where, minimum=0)
                  for name in ("generation", "n_evaluations", "n_failed", "n_feasible")}
        return cls(algorithm=algorithm, archive=archive, **counts)

    def __getstate__(self):  # pickling (e.g. old checkpoints): the algorithm's own pickle, without its problem
        state = self.__dict__.copy()
        state["algorithm_bytes"] = dump_algorithm(state.pop("algorithm"))
        return state

    def __setstate__(self, state):
        if "algorithm_bytes" in state:
            state["algorithm"] = load_algorithm(state.pop("algorithm_bytes"))
        self.__dict__.update(state)


class PymooEngine:
    """One pymoo generation per :meth:`step`; the same interface the run driver uses for ours."""

    def __init__(self, config: PymooConfig):
        self.config = config

    def start(self, problem, seed: int) -> PymooState:
        from pymoo.core.evaluator import Evaluator
        from pymoo.core.termination import NoTermination

        from mechatron.problems.base import CoDesignProblem

        if self.config.name in PEERS:
            check_applies(self.config.name, problem, self.config.options)
        algorithm = self.config.build(int(problem.n_obj))
        keys = ["F", "G", "H"]
        if isinstance(problem, CoDesignProblem):
            keys = ["F", "G", "tier"]
        algorithm.setup(problem, termination=NoTermination(), seed=int(seed), verbose=False,
                        evaluator=Evaluator(evaluate_values_of=keys))
        return PymooState(algorithm=algorithm)

    def finished(self, state: PymooState) -> bool:
        return state.n_evaluations >= self.config.evaluations

    def step(self, state: PymooState, problem) -> None:
        """Ask, evaluate on ``problem``, tell: one generation (the first: the initial population)."""
        algorithm = state.algorithm
        if getattr(algorithm, "problem", None) is None:
            algorithm.problem = problem
        pop = algorithm.ask()
        algorithm.evaluator.eval(problem, pop)
        algorithm.tell(infills=pop)
        F = pop.get("F")
        tier = pop.get("tier")
        if tier is None or np.size(tier) != len(pop) or tier.dtype == object:
            failed = ~np.all(np.isfinite(F), axis=1)
            feasible = ~failed & (pop.get("CV")[:, 0] <= 0)
        else:
            tier = np.asarray(tier, dtype=int)
            failed, feasible = tier == 2, tier == 0
        state.n_evaluations += len(pop)
        state.n_failed += int(failed.sum())
        state.n_feasible += int(feasible.sum())
        state.generation = int(algorithm.n_gen) - 1
        opt = algorithm.opt
        keep = (np.asarray(opt.get("CV"), dtype=float).reshape(-1) <= 0) if opt is not None else np.zeros(0, bool)
        n_var, n_obj = int(problem.n_var), int(problem.n_obj)
        if opt is None or not keep.any():
            state.archive = _Front(np.zeros((0, n_var)), np.zeros((0, n_obj)))
        else:
            state.archive = _Front(np.asarray(opt.get("X")[keep], dtype=float), np.asarray(opt.get("F")[keep], dtype=float))

    def history_row(self, state: PymooState) -> dict:
        """Per-generation record: generation, evaluations, failed and feasible counts, front size, minima."""
        A = state.archive
        row = {"generation": state.generation, "evaluations": state.n_evaluations,
               "failed_evaluations": state.n_failed, "feasible_evaluations": state.n_feasible,
               "archive_size": len(A)}
        for k in range(A.F.shape[1] if len(A) else 0):
            row[f"min_f{k + 1}"] = float(A.F[:, k].min())
        return row

