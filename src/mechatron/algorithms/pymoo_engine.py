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

import pickle
from dataclasses import dataclass, field

import numpy as np

from mechatron.algorithms.pymoo_peers import PEER_OPTIONS, PEERS, build_peer, check_applies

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
    options: dict = field(default_factory=dict)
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


@dataclass
class _Front:
    X: np.ndarray
    F: np.ndarray

    def __len__(self) -> int:
        return len(self.X)


@dataclass
class PymooState:
    """The set-up pymoo algorithm and the counts of the run (picklable; the problem is re-attached)."""

    algorithm: object
    generation: int = 0  # completed generations (0: initial population evaluated)
    n_evaluations: int = 0
    n_failed: int = 0
    n_feasible: int = 0  # feasible designs evaluated so far
    archive: _Front | None = None

    def __getstate__(self):
        state = self.__dict__.copy()
        algorithm = state["algorithm"]
        problem = getattr(algorithm, "problem", None)
        if problem is not None:  # the problem is rebuilt from the run's configuration
            algorithm.problem = None
            try:
                state["algorithm_bytes"] = pickle.dumps(algorithm, protocol=5)
            finally:
                algorithm.problem = problem
            del state["algorithm"]
        return state

    def __setstate__(self, state):
        if "algorithm_bytes" in state:
            state["algorithm"] = pickle.loads(state.pop("algorithm_bytes"))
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

