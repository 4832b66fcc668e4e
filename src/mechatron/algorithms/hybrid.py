"""Hybrid DE + SQP (seed 001 section 3, Fig. 5) as an ask/tell engine and a pymoo algorithm.

Exploratory search (generations ``1 .. switch_generation``): DE/rand/1/bin on ``pop_size``
members, ``F`` and ``CR`` drawn per generation from ``U[F]`` and ``U[CR]`` (paper:
U[0.3, 0.9] and U[0.8, 1]); a trial replaces its target when it constrained-dominates it
(:func:`mechatron.algorithms.dominance.constrained_dominates`: feasible by J, feasible
over infeasible over failed, infeasible by violation count then distance, a coin between
two failed designs: section 3.1). Trial components outside the box go half-way between
the base vector and the violated bound (``bound_handling="midpoint"``; the paper is silent).

Fine search (one step after the last DE generation): the population's Mezura-Coello best
(:func:`~mechatron.algorithms.dominance.best_index`) starts ``scipy.optimize.minimize``
(``"SLSQP"``, or ``"trust-constr"`` with BFGS Hessians) on ``F[:, 0]`` subject to ``G <= 0``
(and ``H == 0``), the box as bounds, ``maxiter = sqp_max_iter``, ``ftol = sqp_tol``
(SLSQP; trust-constr: ``gtol = xtol = sqp_tol``), each ``G`` tightened by ``sqp_margin``
(1e-9) so that a converged point, which SQP meets to ~1e-12, is feasible by the problem's
strict ``G <= 0`` (else the best *feasible* point seen, an earlier iterate, would win).
Derivatives come from the problem in pymoo's convention (``dF`` (N, n_obj, n_var), ``dG`` (N, n_ieq, n_var)); a problem that does not
provide them (pymoo returns inf) gets forward differences (one batch of ``n_var``
evaluations per gradient, relative step ``fd_step``), counted like any evaluation. F, G and
their derivatives at an ``x`` are evaluated once and shared by the objective, constraint and
gradient callbacks. A failed design met by the SQP (tier 2, or non-finite values) is given
``FAILURE_VALUE`` for J and every constraint, zero gradients, and values are clipped to
``+-FAILURE_VALUE``, so SLSQP backtracks instead of crashing; the result is the
Mezura-Coello best of every design the SQP evaluated and the start, so never worse than the
start. With ``sqp_max_iter = 0`` there is no fine search (DE alone).

Counting: ``n_evaluations`` counts every closed-loop simulation: one per design, plus, where
the problem reports ``out["simulations"]`` (N,) for a gradient evaluation, those. FE are
the completed ones and FNE the failed ones (tier 2), so ``FE + FNE = n_evaluations``. Of FE,
``unsimulated`` (history) counts the designs a :class:`~mechatron.problems.base.CoDesignProblem`
ranked without simulating them (non-physical: outside the box or static bounds; J is
``FAILED_OBJECTIVE``); seed 001 simulates every design, so its FE are our FE minus those.

The state (:class:`HybridState`) is plain and picklable with its own generator; the SQP is
one step, so a run resumed during it repeats it from its (deterministic) start.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.core.termination import NoTermination

from mechatron.algorithms.de import BOUND_HANDLING, handle_bounds, rand1_bin
from mechatron.algorithms.dominance import (FAILED, FEASIBLE, Evaluation, best_index, constrained_dominates,
                                            population_evaluation)
from mechatron.algorithms.moeed import _population_state
from mechatron.algorithms.moeed_config import PYMOO_OPTIONS, _interval, refuse_unknown_options
from mechatron.algorithms.sqp import FAILURE_VALUE, Derivatives, _FineSearch, evaluate_with_gradients  # noqa: F401
from mechatron.statedata import field as _field

SQP_METHODS = ("SLSQP", "trust-constr")
SQP_SCALING = ("box", "none")
"""J and every constraint value handed to the SQP for a failed design; the clip for all others."""

def _integer(name: str, value, minimum: int) -> None:
    if not (isinstance(value, (int, np.integer)) and not isinstance(value, bool) and value >= minimum):
        raise ValueError(f"{name} must be an integer >= {minimum}, got {value!r}")


@dataclass(frozen=True)
class HybridConfig:
    """Frozen hyper-parameters (seed 001 section 3.3 defaults); see the module docstring."""

    pop_size: int = 100
    switch_generation: int = 1600
    sqp_max_iter: int = 50
    sqp_tol: float = 1e-10
    F: tuple = (0.3, 0.9)
    CR: tuple = (0.8, 1.0)
    bound_handling: str = "midpoint"
    sqp_method: str = "SLSQP"
    fd_step: float = 1.4901161193847656e-08  # sqrt(machine epsilon)
    sqp_margin: float = 1e-9
    sqp_scaling: str = "box"

    def __post_init__(self) -> None:
        _integer("pop_size", self.pop_size, 4)  # rand/1: r1, r2, r3 distinct and distinct from the target
        _integer("switch_generation", self.switch_generation, 0)
        _integer("sqp_max_iter", self.sqp_max_iter, 0)
        for name in ("sqp_tol", "fd_step", "sqp_margin"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (0 < value < 1):
                raise ValueError(f"{name} must be a number in (0, 1), got {value!r}")
        object.__setattr__(self, "F", _interval("F", self.F, 0.0, 2.0))
        object.__setattr__(self, "CR", _interval("CR", self.CR, 0.0, 1.0))
        if self.bound_handling not in BOUND_HANDLING:
            raise ValueError(f"bound_handling must be one of {BOUND_HANDLING}, got {self.bound_handling!r}")
        if self.sqp_scaling not in SQP_SCALING:
            raise ValueError(f"sqp_scaling must be one of {SQP_SCALING}, got {self.sqp_scaling!r}")
        if self.sqp_method not in SQP_METHODS:
            raise ValueError(f"sqp_method must be one of {SQP_METHODS}, got {self.sqp_method!r}")

    def evaluations(self, generations: int | None = None) -> int:
        """Evaluations of the DE phase after ``generations`` (default: ``switch_generation``),
        the initial population included; the SQP's come on top."""
        g = self.switch_generation if generations is None else generations
        return self.pop_size * (1 + g)

    @classmethod
    def for_budget(cls, evaluations: int, **options) -> "HybridConfig":
        """The configuration whose DE phase is the fewest generations reaching ``evaluations``."""
        if not (isinstance(evaluations, (int, np.integer)) and not isinstance(evaluations, bool) and evaluations > 0):
            raise ValueError(f"evaluations must be a positive integer, got {evaluations!r}")
        probe = cls(**{**options, "switch_generation": 0})
        return replace(probe, switch_generation=max(0, -(-int(evaluations) // probe.pop_size) - 1))


@dataclass
class HybridState:
    """Evolving state of a run (picklable; holds its generator)."""

    rng: np.random.Generator
    xl: np.ndarray
    xu: np.ndarray
    generation: int = 0  # completed DE generations (0: initial population evaluated)
    n_evaluations: int = 0  # every simulation, gradients included
    n_completed: int = 0  # FE
    n_failed: int = 0  # FNE
    n_unsimulated: int = 0  # of FE: designs ranked without a simulation (non-physical: out of the box/static bounds)
    X: np.ndarray | None = None  # population (NP, n_var)
    evaluation: Evaluation | None = None
    sqp_done: bool = False
    sqp: dict = field(default_factory=dict)  # the fine search's outcome (iterations, message, x, ...)
    pending: dict = field(default_factory=dict)
    last: dict = field(default_factory=dict)  # statistics of the last step

    def to_data(self) -> dict:
        """The state as a :mod:`mechatron.statedata` tree (the generator as its bit generator's state)."""
        sqp = dict(self.sqp)
        if isinstance(sqp.get("evaluation"), Evaluation):
            sqp["evaluation"] = sqp["evaluation"].to_data()
        return {"rng": self.rng, "xl": self.xl, "xu": self.xu, "generation": self.generation,
                "n_evaluations": self.n_evaluations, "n_completed": self.n_completed, "n_failed": self.n_failed,
                "n_unsimulated": self.n_unsimulated, "X": self.X,
                "evaluation": None if self.evaluation is None else self.evaluation.to_data(),
                "sqp_done": self.sqp_done, "sqp": sqp, "pending": self.pending, "last": self.last}

    @classmethod
    def from_data(cls, data: dict, where: str = "state") -> "HybridState":
        """The state :meth:`to_data` wrote, types and shapes checked (``DataError`` naming the field)."""
        sqp = dict(_field(data, "sqp", dict, where))
        if isinstance(sqp.get("evaluation"), dict):
            sqp["evaluation"] = Evaluation.from_data(sqp["evaluation"], f"{where}.sqp.evaluation")
        counts = {name: _field(data, name, int, where, minimum=0) for name in ("n_completed", "n_failed", "n_unsimulated")}
        return cls(**_population_state(data, where), **counts, sqp_done=_field(data, "sqp_done", bool, where),
                   sqp=sqp, pending=_field(data, "pending", dict, where), last=_field(data, "last", dict, where))


class HybridEngine:
    """Ask/tell engine over a :class:`HybridConfig`; all randomness from ``state.rng``."""

    def __init__(self, config: HybridConfig):
        self.config = config

    def start(self, xl, xu, rng: np.random.Generator) -> HybridState:
        return HybridState(rng=rng, xl=np.asarray(xl, dtype=float), xu=np.asarray(xu, dtype=float))

    def phase(self, state: HybridState) -> str:
        """Phase of the *next* step: ``"de"`` or ``"sqp"`` (``"done"`` when finished)."""
        c = self.config
        if state.X is None or state.generation < c.switch_generation:
            return "de"
        if c.sqp_max_iter > 0 and not state.sqp_done:
            return "sqp"
        return "done"

    def finished(self, state: HybridState) -> bool:
        return self.phase(state) == "done"

    def ask(self, state: HybridState) -> np.ndarray:
        """Designs to evaluate next: the initial population, or one generation of DE trials."""
        c, rng = self.config, state.rng
        if state.X is None:
            state.pending = {"kind": "initial"}
            return state.xl + rng.random((c.pop_size, len(state.xl))) * (state.xu - state.xl)
        F, CR = rng.uniform(*c.F), rng.uniform(*c.CR)
        trial, parent = rand1_bin(state.X, F, CR, rng)
        state.pending = {"kind": "de", "F": F, "CR": CR}
        return handle_bounds(trial, state.xl, state.xu, c.bound_handling, rng, parent=parent)

    def _count(self, state: HybridState, evaluation: Evaluation, simulations=None) -> tuple[int, int, int]:
        """Adds the evaluations to the state's counts; returns (completed, failed, not simulated)."""
        from mechatron.problems.base import CLIP

        spent = np.ones(len(evaluation), dtype=int) if simulations is None else np.asarray(simulations, dtype=int)
        failed = int(spent[evaluation.tier == FAILED].sum())
        completed = int(spent.sum()) - failed
        # not failed, yet without a J: a CoDesignProblem ranks such designs without simulating them
        unsimulated = int(spent[(evaluation.tier != FAILED) & (np.abs(evaluation.F[:, 0]) > CLIP)].sum())
        state.n_evaluations += completed + failed
        state.n_completed += completed
        state.n_failed += failed
        state.n_unsimulated = getattr(state, "n_unsimulated", 0) + unsimulated  # (older checkpoints lack it)
        return completed, failed, unsimulated

    def tell(self, state: HybridState, X: np.ndarray, evaluation: Evaluation) -> None:
        """Selection (section 3.1) for the designs of the last :meth:`ask`."""
        kind = state.pending.get("kind")
        completed, failed, unsimulated = self._count(state, evaluation)
        if kind == "initial":
            state.X, state.evaluation = np.array(X, dtype=float), evaluation
            replaced = len(X)
        elif kind == "de":
            wins = constrained_dominates(evaluation, state.evaluation, state.rng)
            state.X = np.where(wins[:, None], X, state.X)
            state.evaluation = evaluation.where(wins, state.evaluation)
            state.generation += 1
            replaced = int(wins.sum())
        else:
            raise RuntimeError("tell() without a matching ask()")
        state.last = {"phase": "de", "evaluated": completed + failed, "FE_generation": completed,
                      "FNE_generation": failed, "unsimulated_generation": unsimulated, "replaced": replaced}
        state.pending = {}

    def sqp(self, state: HybridState, problem, count=None) -> None:
        """The fine search from the population's best; ``count(Derivatives)`` hears of every evaluation."""
        if self.phase(state) != "sqp":
            raise RuntimeError("sqp() outside the fine-search phase")
        k = best_index(state.evaluation)
        totals = {"completed": 0, "failed": 0, "unsimulated": 0}

        def spend(d: Derivatives) -> None:
            completed, failed, unsimulated = self._count(state, d.evaluation, d.simulations)
            totals["completed"] += completed
            totals["failed"] += failed
            totals["unsimulated"] += unsimulated
            if count is not None:
                count(d)

        search = _FineSearch(problem, self.config, state.X[k], state.evaluation.take([k]), spend)
        outcome = search.run()
        state.sqp = {**outcome, "start_x": state.X[k].copy(), "start_J": float(state.evaluation.F[k, 0]),
                     "start_tier": int(state.evaluation.tier[k]), "x": search.best_x,
                     "evaluation": search.best_eval}
        state.sqp_done = True
        state.last = {"phase": "sqp", "evaluated": totals["completed"] + totals["failed"],
                      "FE_generation": totals["completed"], "FNE_generation": totals["failed"],
                      "unsimulated_generation": totals["unsimulated"], "sqp_iterations": outcome["iterations"], "sqp_evaluations": outcome["evaluations"],
                      "sqp_fd_evaluations": outcome["fd_evaluations"], "sqp_message": outcome["message"]}

    def step(self, state: HybridState, problem) -> None:
        """One generation (DE: ask, evaluate, tell) or the whole fine search, on ``problem``."""
        from mechatron.algorithms.dominance import evaluate

        if self.phase(state) == "sqp":
            self.sqp(state, problem)
        else:
            X = self.ask(state)
            self.tell(state, X, evaluate(problem, X))

    def best(self, state: HybridState) -> tuple[np.ndarray, Evaluation]:
        """The Mezura-Coello best design (n_var,) and its :class:`Evaluation` (1 row): of the
        population, and of the fine search when it ran."""
        k = best_index(state.evaluation)
        x, ev = state.X[k], state.evaluation.take([k])
        if state.sqp_done:
            both = Evaluation.concatenate([ev, state.sqp["evaluation"]])
            if best_index(both) == 1:
                x, ev = state.sqp["x"], state.sqp["evaluation"]
        return np.array(x, dtype=float), ev

    def history_row(self, state: HybridState) -> dict:
        """Per-step record: counts (cumulative and of the step), best J and feasibility, means."""
        from mechatron.problems.base import CLIP

        ev = state.evaluation
        _, best = self.best(state)
        # members with a J: not failed, and simulated (a CoDesignProblem gives its non-physical,
        # unsimulated designs FAILED_OBJECTIVE, above any clipped J)
        completed = (ev.tier != FAILED) & (np.abs(ev.F[:, 0]) <= CLIP)
        row = {"generation": state.generation + (1 if state.last.get("phase") == "sqp" else 0),
               "phase": state.last.get("phase", "de"), "evaluations": state.n_evaluations,
               "evaluated": state.last.get("evaluated", 0), "FE": state.n_completed, "FNE": state.n_failed,
               "FE_generation": state.last.get("FE_generation", 0),
               "FNE_generation": state.last.get("FNE_generation", 0),
               "unsimulated": getattr(state, "n_unsimulated", 0),
               "unsimulated_generation": state.last.get("unsimulated_generation", 0),
               "best_J": float(best.F[0, 0]), "best_feasible": bool(best.tier[0] == FEASIBLE),
               "best_tier": int(best.tier[0]), "best_violation_count": int(best.violation_count[0]),
               "mean_J": float(ev.F[completed, 0].mean()) if completed.any() else None,
               "mean_violations": float(ev.violation_count.mean()),
               "feasible_fraction": float(np.mean(ev.tier == FEASIBLE)),
               "failed_fraction": float(np.mean(ev.tier == FAILED))}
        if state.last.get("phase") == "sqp":
            row.update({k: state.last[k] for k in ("sqp_iterations", "sqp_evaluations", "sqp_fd_evaluations",
                                                   "sqp_message")})
        return row


HYBRID_OPTIONS = tuple(f.name for f in fields(HybridConfig))
DE_OPTIONS = ("pop_size", "F", "CR", "bound_handling")
"""The options of :class:`HybridDESQP` (every :class:`HybridConfig` field) and of :class:`DE` (besides
its budget: ``max_generations`` or ``max_evaluations``)."""


class HybridDESQP(Algorithm):
    """Hybrid DE + SQP (seed 001 Fig. 5) as a pymoo algorithm, for single-objective problems.

    ``minimize(problem, HybridDESQP(pop_size=60, switch_generation=150), seed=4)`` runs DE for
    ``switch_generation`` generations, then the SQP from the best member; ``res.X``/``res.F``
    are the best design and its J (returned even when infeasible; ``res.G``/``res.CV`` are then one
    value: 0 feasible, else the constraint distance, inf failed), ``res.algorithm.state`` the
    :class:`HybridState` (``.sqp``: the fine search) and ``res.algorithm.history_rows`` the
    per-step rows of :meth:`HybridEngine.history_row`. With ``sqp_max_iter=0`` it is DE
    alone: stopped by the termination given to ``minimize`` (e.g. ``("n_eval", 10_000)``),
    else after ``switch_generation`` generations. A termination given also stops the hybrid
    early. ``res.algorithm.evaluator.n_eval`` counts every simulation (gradients included).
    Options are the fields of :class:`HybridConfig`, ``termination`` and pymoo's
    ``PYMOO_OPTIONS``; others raise TypeError. ``max_evaluations=N`` (instead of
    ``switch_generation``) plans the DE phase as runs do (``HybridConfig.for_budget``: the
    fewest generations reaching N, the SQP's evaluations on top).
    """

    def __init__(self, pop_size=HybridConfig.pop_size, switch_generation=None, sqp_max_iter=HybridConfig.sqp_max_iter,
                 sqp_tol=HybridConfig.sqp_tol, F=HybridConfig.F, CR=HybridConfig.CR,
                 bound_handling=HybridConfig.bound_handling, sqp_method=HybridConfig.sqp_method,
                 fd_step=HybridConfig.fd_step, sqp_margin=HybridConfig.sqp_margin, sqp_scaling=HybridConfig.sqp_scaling,
                 max_evaluations=None, termination=None, **kwargs):  # the defaults: HybridConfig's, and only there
        refuse_unknown_options(type(self).__name__, kwargs,
                               [*HYBRID_OPTIONS, "max_evaluations", "termination", *PYMOO_OPTIONS])
        options = dict(pop_size=pop_size, sqp_max_iter=sqp_max_iter, sqp_tol=sqp_tol, F=F, CR=CR,
                       bound_handling=bound_handling, sqp_method=sqp_method, fd_step=fd_step,
                       sqp_margin=sqp_margin, sqp_scaling=sqp_scaling)
        self.config = self._budget_config(options, switch_generation, max_evaluations, termination)
        self.engine_decides = termination is None
        super().__init__(termination=NoTermination() if termination is None else termination, **kwargs)
        self.engine = HybridEngine(self.config)
        self.state: HybridState | None = None
        self.history_rows: list = []  # (pymoo's own ``history`` holds copies with save_history=True)
        self._ranked = False

    _generations_name = "switch_generation"

    def _budget_config(self, options: dict, generations, max_evaluations, termination) -> HybridConfig:
        """``switch_generation`` (default ``HybridConfig.switch_generation``) or the DE phase planned by ``HybridConfig.for_budget``
        from ``max_evaluations`` (the SQP's evaluations on top); ValueError naming the fields when both,
        or a budget and a ``termination``, are given, or the budget is below the initial population."""
        name = self._generations_name
        if max_evaluations is None:
            return HybridConfig(**options, **({} if generations is None else {"switch_generation": generations}))
        if generations is not None:
            raise ValueError(f"{name} and max_evaluations: give one, not both (the budget "
                             f"max_evaluations={max_evaluations!r} plans {name})")
        if termination is not None:
            raise ValueError("max_evaluations and termination: give one, not both")
        try:
            config = HybridConfig.for_budget(max_evaluations, **options)
        except ValueError as error:
            raise ValueError(f"max_evaluations={max_evaluations!r} cannot be planned: {error}") from None
        if max_evaluations < config.pop_size:
            raise ValueError(f"max_evaluations={max_evaluations!r} cannot be planned: it must be >= pop_size "
                             f"{config.pop_size} (the initial population)")
        return config

    def _setup(self, problem, **kwargs):
        from mechatron.problems.base import CoDesignProblem

        if int(problem.n_obj) != 1:
            raise ValueError(f"{type(self).__name__} is single-objective (n_obj == 1); the problem has "
                             f"n_obj = {problem.n_obj}: use MOEED or MODE, or the problem's weighted-sum form")
        if not isinstance(self.termination, NoTermination):
            self.engine_decides = False  # minimize() was given a termination
        self.return_least_infeasible = True  # res.X is the best design, feasible or not
        self.history_rows = []
        self._ranked = isinstance(problem, CoDesignProblem)
        if self._ranked:
            self.evaluator = Evaluator(evaluate_values_of=["F", "G", "violation_count", "constraint_distance", "tier"])

    def _finished(self) -> bool:
        if self.config.sqp_max_iter == 0 and not self.engine_decides:
            return False  # DE alone runs until the termination given
        return self.engine.finished(self.state)

    def _record(self) -> None:
        self.history_rows.append(self.engine.history_row(self.state))
        if self._finished():
            self.termination.terminate()

    def _initialize_infill(self):
        self.state = self.engine.start(self.problem.xl, self.problem.xu, self.random_state)
        return Population.new(X=self.engine.ask(self.state))

    def _initialize_advance(self, infills=None, **kwargs):
        self.engine.tell(self.state, infills.get("X"), population_evaluation(infills, self._ranked))
        self._record()

    def _infill(self):
        if self.engine.phase(self.state) == "sqp":
            return None  # the fine search evaluates on its own in _advance
        return Population.new(X=self.engine.ask(self.state))  # DE alone may go past switch_generation

    def _advance(self, infills=None, **kwargs):
        if infills is None:
            before = self.state.n_evaluations
            self.engine.sqp(self.state, self.problem)
            self.evaluator.n_eval += self.state.n_evaluations - before
        else:
            self.engine.tell(self.state, infills.get("X"), population_evaluation(infills, self._ranked))
            self.pop = infills
        self._record()

    def _set_optimum(self):
        x, ev = self.engine.best(self.state)
        # one ranking column for pymoo's feasibility: 0 feasible, else the constraint distance (inf: failed)
        cv = np.where(ev.tier == FEASIBLE, 0.0,
                      np.where(ev.tier == FAILED, np.inf, np.maximum(ev.constraint_distance, 1e-300)))
        self.opt = Population.new(X=x[None], F=ev.F[:, :1], G=cv[:, None])


class DE(HybridDESQP):
    """Differential evolution alone with the section 3.1 selection (``HybridDESQP`` with
    ``sqp_max_iter = 0``): ``max_generations`` generations (default 1600), ``max_evaluations``
    (the fewest generations reaching it), or the termination given."""

    _generations_name = "max_generations"

    def __init__(self, pop_size=HybridConfig.pop_size, max_generations=None, F=HybridConfig.F, CR=HybridConfig.CR,
                 bound_handling=HybridConfig.bound_handling, max_evaluations=None, termination=None, **kwargs):
        refuse_unknown_options("DE", kwargs, [*DE_OPTIONS, "max_generations", "max_evaluations", "termination",
                                              *PYMOO_OPTIONS])
        super().__init__(pop_size=pop_size, switch_generation=max_generations, sqp_max_iter=0, F=F, CR=CR,
                         bound_handling=bound_handling, max_evaluations=max_evaluations, termination=termination,
                         **kwargs)
