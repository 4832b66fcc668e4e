"""MOEED (seed 000 Algorithms 1-3) and its MODE baseline, as ask/tell engines and pymoo algorithms.

Phase 1 (generations ``1 .. round(eef * max_generations)``): DE/rand/1/bin on the base
population (``pop_size`` = BP); a trial replaces its target when it constrained-dominates
it, and each replacing trial is offered to the external archive.

Phase 2 (the remaining generations, the exhaustive exploitation): ``second_pop_size`` (BP2)
trials per generation are bred from the archive, ``n_iog = BP2 // n_oe`` per occupied grid
cell (the ``BP2 mod n_oe`` left over go one each to cells drawn at random). With 3 or more
members in the cell, ``r1, r2, r3`` all come from the cell; else ``r1`` comes from the cell
and ``r2, r3`` from the whole archive (Def. 2.9); with fewer than 3 archive members in all,
``r2, r3`` come from the base population, and with an empty archive the generation is a
phase-1 generation. The crossover's other parent is the base vector ``z^r1``. By default
(``phase2_selection="non-dominated"``) a feasible trial that ``z^r1`` does not dominate is
offered to the archive, whose acceptance rule then decides (the paper: "the non-dominated
solutions are stored in y"). Algorithm 2's step 45 read literally keeps only a trial that
constrained-dominates ``z^r1`` (``"dominates-base"``); that rule makes the archive shrink
instead of grow (ZDT1, 30,100 evaluations: 7 members against 306), the opposite of the
paper's Tables 2-3, so it is an option, not the default (see docs/algorithms.md).

``F`` is drawn per generation from ``U[F_low, F_high]`` (paper: U[0.3, 0.9]), ``CR`` likewise
from an interval or fixed (paper: 0.85). The feasible members of the initial population are
offered to the archive (``archive_initial=True``; the paper's Algorithm 1 leaves the archive
empty until the first successful trial). Trial components outside the box are clipped to
it (``bound_handling="clip"``; the paper is silent; ``"midpoint"``, ``"reflect"`` and
``"reinitialize"`` are options: on ZDT1-3, whose optima lie on a bound, clipping converged
best and reinitialising worst). MODE is MOEED with ``eef = 1`` (no phase 2).

``preset="paper"`` (the default) is the algorithm above; ``preset="improved"`` (:data:`PRESETS`)
selects GDE3's selection in phase 1 (``phase1_selection="crowding"``: a trial and its target
that do not dominate each other both stay, and the pool is cut back to BP by non-dominated
fronts and crowding distance), ``CR = 0.3`` and ``eef = 0.9`` (docs/moeed-improved.md).

``adaptation="jde"`` (an option, default ``"none"``; :data:`ADAPTATION`) gives each base
member its own ``F`` and ``CR`` in phase 1, self-adapted as in jDE (issue 19; ablation in
docs/compare/).

The options, presets and :class:`MOEEDConfig` live in :mod:`mechatron.algorithms.moeed_config`
(re-exported here). The engine's state is a plain picklable value (:class:`EngineState`, holding its own
``numpy.random.Generator``), so a checkpoint is the state itself and a resumed run is
bit-identical to an uninterrupted one.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field, fields

import numpy as np
from pymoo.core.algorithm import Algorithm
from pymoo.core.evaluator import Evaluator
from pymoo.core.population import Population
from pymoo.termination.max_eval import MaximumFunctionCallTermination
from pymoo.termination.max_gen import MaximumGenerationTermination

from mechatron.algorithms.archive import Archive, accept, grid_cells
from mechatron.algorithms.moeed_config import (  # noqa: F401 (re-exported: the configuration lives there)
    ADAPTATION, CONSTRAINT_HANDLING, EPSILON_CP, EPSILON_SHARE, EPSILON_THETA, JDE_TAU, PHASE1_SELECTION,
    PHASE2_SELECTION, PRESETS, PYMOO_OPTIONS, SHADE_MEMORY, EmptyArchiveWarning, MOEEDConfig, _interval,
    check_moeed_eef, refuse_unknown_options)
from mechatron.algorithms.pending import Pending
from mechatron.statedata import DataError, array_field, field as _field
from mechatron.algorithms.de import binomial_crossover, distinct_indices, handle_bounds, rand1_bin
from mechatron.algorithms.dominance import (FEASIBLE, Evaluation, constrained_dominates, crowded_survivors,
                                           epsilon_relaxed, initial_epsilon, pareto_dominates,
                                           population_evaluation)
@dataclass
class EngineState:
    """Evolving state of a run (picklable; holds its generator)."""

    rng: np.random.Generator
    xl: np.ndarray
    xu: np.ndarray
    generation: int = 0  # completed DE generations (0: initial population evaluated)
    n_evaluations: int = 0
    n_failed: int = 0
    X: np.ndarray | None = None  # base population (BP, n_var)
    evaluation: Evaluation | None = None
    archive: Archive | None = None
    pending: Pending | None = None  # what the last ask produced for tell (None after tell; a dict is read as one)
    last: dict = field(default_factory=dict)  # statistics of the last tell
    member_F: np.ndarray | None = None  # adaptation "jde": each base member's F (BP,) and CR (BP,)
    member_CR: np.ndarray | None = None
    memory_F: np.ndarray | None = None  # adaptation "shade": the success history (SHADE_MEMORY,) of F and CR
    memory_CR: np.ndarray | None = None
    memory_index: int = 0  # the slot the next success updates
    epsilon_start: float | None = None  # constraint_handling "epsilon": epsilon(0), set by the initial population

    def to_data(self) -> dict:
        """The state as a :mod:`mechatron.statedata` tree (the generator as its bit generator's state)."""
        pending = Pending.of(self.pending)
        return {"rng": self.rng, "xl": self.xl, "xu": self.xu, "generation": self.generation,
                "n_evaluations": self.n_evaluations, "n_failed": self.n_failed, "X": self.X,
                "evaluation": None if self.evaluation is None else self.evaluation.to_data(),
                "archive": None if self.archive is None else self.archive.to_data(),
                "pending": {} if pending is None else pending.to_data(), "last": self.last,
                "member_F": self.member_F, "member_CR": self.member_CR,
                "memory_F": self.memory_F, "memory_CR": self.memory_CR, "memory_index": self.memory_index,
                "epsilon_start": self.epsilon_start}

    @classmethod
    def from_data(cls, data: dict, where: str = "state") -> "EngineState":
        """The state :meth:`to_data` wrote, types and shapes checked (``DataError`` naming the field)."""
        common = _population_state(data, where)
        return cls(**common, n_failed=_field(data, "n_failed", int, where, minimum=0),
                   archive=_optional(Archive.from_data, data, "archive", where, n_var=len(common["xl"])),
                   pending=Pending.from_data(_field(data, "pending", dict, where), f"{where}.pending",
                                             n_trials=None if common["X"] is None else len(common["X"]),
                                             n_obj=None if common["evaluation"] is None
                                             else common["evaluation"].F.shape[1]),
                   last=_field(data, "last", dict, where),
                   **{name: array_field(data, name, where, 1, optional=True)
                      for name in ("member_F", "member_CR", "memory_F", "memory_CR")},
                   memory_index=_field(data, "memory_index", int, where, optional=True, minimum=0) or 0,
                   epsilon_start=_field(data, "epsilon_start", float, where, optional=True, minimum=0.0))


def _optional(from_data, data: dict, name: str, where: str, **options):
    value = _field(data, name, dict, where, optional=True)
    return None if value is None else from_data(value, f"{where}.{name}", **options)


def _population_state(data: dict, where: str) -> dict:
    """The fields MOEED's and the hybrid's states share (generator, bounds, counts, population), checked."""
    rng = _field(data, "rng", np.random.Generator, where)
    xl = array_field(data, "xl", where, 1)
    xu = array_field(data, "xu", where, 1, shape=xl.shape)
    X = array_field(data, "X", where, 2, shape=(None, len(xl)), optional=True)
    evaluation = _optional(Evaluation.from_data, data, "evaluation", where)
    if (X is None) != (evaluation is None) or (X is not None and len(X) != len(evaluation)):
        raise DataError(f"{where}: the population X and its evaluation disagree")
    return {"rng": rng, "xl": xl, "xu": xu, "X": X, "evaluation": evaluation,
            "generation": _field(data, "generation", int, where, minimum=0),
            "n_evaluations": _field(data, "n_evaluations", int, where, minimum=0)}




class MOEEDEngine:
    """Ask/tell engine over a :class:`MOEEDConfig`; all randomness from ``state.rng``."""

    def __init__(self, config: MOEEDConfig):
        self.config = config

    def start(self, xl, xu, rng: np.random.Generator) -> EngineState:
        xl, xu = np.asarray(xl, dtype=float), np.asarray(xu, dtype=float)
        return EngineState(rng=rng, xl=xl, xu=xu, archive=Archive.empty(len(xl), 0))

    def finished(self, state: EngineState) -> bool:
        """Budget spent (``max_evaluations``), else ``max_generations`` generations done."""
        if state.X is None:
            return False
        if self.config.max_evaluations is not None:
            return state.n_evaluations >= self.config.max_evaluations
        return state.generation >= self.config.max_generations

    def phase(self, state: EngineState) -> int:
        """Phase of the *next* generation: 1 or 2."""
        return 1 if state.generation + 1 <= self.config.phase1_generations else 2

    def ask(self, state: EngineState) -> np.ndarray:
        """Designs to evaluate next: the initial population, or one generation of trials."""
        c, rng = self.config, state.rng
        if state.X is None:
            X = state.xl + rng.random((c.pop_size, len(state.xl))) * (state.xu - state.xl)
            state.pending = Pending("initial")
            return X
        if c.adaptation == "jde" and (self.phase(state) == 1 or len(state.archive) == 0):
            F, CR = self._jde_parameters(state)
            trial, parent = rand1_bin(state.X, F[:, None], CR[:, None], rng)
            state.pending = Pending("phase1", F=F, CR=CR)
            return handle_bounds(trial, state.xl, state.xu, c.bound_handling, rng, parent=parent)
        if c.adaptation == "shade" and (self.phase(state) == 1 or len(state.archive) == 0):
            F, CR = self._shade_parameters(state)
            trial, parent = rand1_bin(state.X, F[:, None], CR[:, None], rng)
            state.pending = Pending("phase1", shade_F=F, shade_CR=CR)
            return handle_bounds(trial, state.xl, state.xu, c.bound_handling, rng, parent=parent)
        F = rng.uniform(*c.F)
        CR = rng.uniform(*c.CR)
        if self.phase(state) == 1 or len(state.archive) == 0:
            trial, parent = rand1_bin(state.X, F, CR, rng)
            state.pending = Pending("phase1")
        else:
            base, r2, r3 = self._phase2_parents(state)
            mutant = base + F * (r2 - r3)
            trial = binomial_crossover(base, mutant, CR, rng)
            parent = base
        return handle_bounds(trial, state.xl, state.xu, c.bound_handling, rng, parent=parent)

    def _jde_parameters(self, state: EngineState) -> tuple[np.ndarray, np.ndarray]:
        """Each target's ``F`` and ``CR`` (BP,) for this generation: its own, each redrawn with
        probability ``JDE_TAU`` (:data:`ADAPTATION`)."""
        c, rng, n = self.config, state.rng, len(state.X)
        if state.member_F is None:
            state.member_F, state.member_CR = np.full(n, np.mean(c.F)), np.full(n, np.mean(c.CR))
        u = rng.random((4, n))
        F = np.where(u[0] < JDE_TAU, c.F[0] + u[1] * (c.F[1] - c.F[0]), state.member_F)
        CR = np.where(u[2] < JDE_TAU, u[3], state.member_CR)
        return F, CR

    def _shade_parameters(self, state: EngineState) -> tuple[np.ndarray, np.ndarray]:
        """Each trial's ``F`` and ``CR`` (BP,) drawn around a random slot of the success history
        (:data:`ADAPTATION`)."""
        c, rng, n = self.config, state.rng, len(state.X)
        if state.memory_F is None:
            state.memory_F = np.full(SHADE_MEMORY, np.mean(c.F))
            state.memory_CR = np.full(SHADE_MEMORY, np.mean(c.CR))
        slot = rng.integers(0, len(state.memory_F), n)
        CR = np.clip(rng.normal(state.memory_CR[slot], 0.1), 0.0, 1.0)
        F = np.clip(state.memory_F[slot] + 0.1 * rng.standard_cauchy(n), c.F[0], c.F[1])
        return F, CR

    def _update_memory(self, state: EngineState, survived: np.ndarray) -> None:
        """SHADE's memory update from the trials that survived into the base population (N,) bool."""
        if not survived.any():
            return
        F, CR = state.pending.shade_F[survived], state.pending.shade_CR[survived]
        state.memory_F = state.memory_F.copy()
        state.memory_CR = state.memory_CR.copy()
        state.memory_F[state.memory_index] = float(np.sum(F ** 2) / np.sum(F)) if np.sum(F) > 0 else np.mean(F)
        state.memory_CR[state.memory_index] = float(np.mean(CR))
        state.memory_index = (state.memory_index + 1) % len(state.memory_F)

    def epsilon(self, state: EngineState) -> float | None:
        """The epsilon level of the selection after the next generation (None: constrained dominance)."""
        if self.config.constraint_handling != "epsilon" or state.epsilon_start is None:
            return None
        t, T = state.generation, self.config.epsilon_generations
        return state.epsilon_start * (1.0 - t / T) ** EPSILON_CP if t < T else 0.0

    def _phase2_parents(self, state: EngineState):
        c, rng, A = self.config, state.rng, state.archive
        cells = grid_cells(A.F, c.grid_divisions)
        occupied, counts = np.unique(cells, return_counts=True)
        n_oe = len(occupied)
        per_cell = np.full(n_oe, c.second_pop_size // n_oe)
        extra = rng.choice(n_oe, size=c.second_pop_size - per_cell.sum(), replace=False)
        per_cell[extra] += 1
        base_idx, r2_idx, r3_idx = [], [], []
        pool = A.X if len(A) >= 3 else state.X
        source, offset = (A.X, 0) if pool is A.X else (np.concatenate([A.X, pool]), len(A))  # pool's rows after A's
        by_cell = np.argsort(cells, kind="stable")  # rows grouped by cell (ascending, as occupied), ascending within
        for cell, count, k, end in zip(occupied, counts, per_cell, np.cumsum(counts)):
            if k == 0:
                continue
            members = by_cell[end - count:end]  # np.flatnonzero(cells == cell), without a pass over the archive
            if count >= 3:
                pick = members[distinct_indices(rng, count, 3, rows=k)]
                base_idx.append(pick[:, 0])
                r2_idx.append(pick[:, 1])
                r3_idx.append(pick[:, 2])
            else:
                b = members[rng.integers(0, count, k)]
                others = distinct_indices(rng, len(pool), 2, exclude=b) if pool is A.X else \
                    distinct_indices(rng, len(pool), 2, rows=k)
                base_idx.append(b)
                r2_idx.append(others[:, 0] + offset)
                r3_idx.append(others[:, 1] + offset)
        base_idx = np.concatenate(base_idx)
        state.pending = Pending("phase2", base=base_idx, base_F=A.F[base_idx])
        return A.X[base_idx], source[np.concatenate(r2_idx)], source[np.concatenate(r3_idx)]  # one gather each

    def tell(self, state: EngineState, X: np.ndarray, evaluation: Evaluation) -> None:
        """Selection and archive update for the designs from the last :meth:`ask`."""
        pending = state.pending = Pending.of(state.pending)
        c, rng, kind = self.config, state.rng, None if pending is None else pending.kind
        state.n_evaluations += len(X)
        state.n_failed += int(np.sum(evaluation.tier == 2))
        feasible = evaluation.tier == FEASIBLE
        if kind == "initial":
            state.X, state.evaluation = X, evaluation
            state.archive = Archive.empty(X.shape[1], evaluation.F.shape[1])
            offered = feasible if c.archive_initial else np.zeros(len(X), dtype=bool)
            if c.constraint_handling == "epsilon":
                state.epsilon_start = initial_epsilon(evaluation, EPSILON_THETA)
        elif kind == "phase1" and c.phase1_selection == "crowding":
            offered, survived = self._crowding_selection(state, X, evaluation)
            if pending.shade_F is not None:
                self._update_memory(state, survived)
            state.generation += 1
        elif kind == "phase1":
            epsilon = self.epsilon(state)
            wins = constrained_dominates(epsilon_relaxed(evaluation, epsilon),
                                         epsilon_relaxed(state.evaluation, epsilon), rng)
            if pending.shade_F is not None:
                self._update_memory(state, wins)
            if pending.F is not None:  # adaptation "jde": a winning trial's F and CR replace its target's
                state.member_F = np.where(wins, pending.F, state.member_F)
                state.member_CR = np.where(wins, pending.CR, state.member_CR)
            state.X = np.where(wins[:, None], X, state.X)
            state.evaluation = evaluation.where(wins, state.evaluation)
            offered = wins & feasible
            state.generation += 1
        elif kind == "phase2":
            base_F = pending.base_F
            if c.phase2_selection == "dominates-base":
                offered = feasible & pareto_dominates(evaluation.F, base_F)
            else:
                offered = feasible & ~pareto_dominates(base_F, evaluation.F)
            state.generation += 1
        else:
            raise RuntimeError("tell() without a matching ask()")
        before = len(state.archive)
        state.archive = accept(state.archive, X[offered], evaluation.F[offered], c.archive_size,
                               c.grid_divisions, c.cell_capacity)
        state.last = {"phase": 0 if kind == "initial" else (1 if kind == "phase1" else 2),
                      "evaluated": len(X), "feasible_fraction": float(feasible.mean()),
                      "failed_fraction": float(np.mean(evaluation.tier == 2)),
                      "offered": int(offered.sum()), "archive_before": before}
        state.pending = None

    def _crowding_selection(self, state: EngineState, X: np.ndarray, evaluation: Evaluation) -> np.ndarray:
        """GDE3's selection (Kukkonen and Lampinen 2005): a trial that constrained-dominates its target
        replaces it, one its target dominates is dropped, and a feasible trial and feasible target that
        do not dominate each other both stay; the pool (``pop_size`` to ``2 pop_size`` designs) is cut
        back to ``pop_size`` by :func:`crowded_survivors`. Under the epsilon level (:meth:`epsilon`) the
        comparisons see :func:`epsilon_relaxed` evaluations; the base population keeps the true ones.
        Returns (the trials offered to the archive (N,), the trials now in the base population (N,))."""
        rng, epsilon = state.rng, self.epsilon(state)
        old, new = epsilon_relaxed(state.evaluation, epsilon), epsilon_relaxed(evaluation, epsilon)
        wins = constrained_dominates(new, old, rng)
        loses = constrained_dominates(old, new, rng)
        both = (new.tier == FEASIBLE) & (old.tier == FEASIBLE) & ~wins & ~loses
        keep_target, keep_trial = ~wins, wins | both
        pool_X = np.concatenate([state.X[keep_target], X[keep_trial]])
        pool = Evaluation.concatenate([state.evaluation.take(keep_target), evaluation.take(keep_trial)])
        ranked = Evaluation.concatenate([old.take(keep_target), new.take(keep_trial)])
        origin = np.concatenate([np.full(int(keep_target.sum()), -1), np.flatnonzero(keep_trial)])
        pending = state.pending
        jde = pending.F is not None  # adaptation "jde": F and CR travel with their members
        if jde:
            pool_F = np.concatenate([state.member_F[keep_target], pending.F[keep_trial]])
            pool_CR = np.concatenate([state.member_CR[keep_target], pending.CR[keep_trial]])
        if len(pool) > self.config.pop_size:
            survivors = np.sort(crowded_survivors(ranked, self.config.pop_size, rng))
            pool_X, pool, origin = pool_X[survivors], pool.take(survivors), origin[survivors]
            if jde:
                pool_F, pool_CR = pool_F[survivors], pool_CR[survivors]
        state.X, state.evaluation = pool_X, pool
        if jde:
            state.member_F, state.member_CR = pool_F, pool_CR
        survived = np.zeros(len(X), dtype=bool)
        survived[origin[origin >= 0]] = True
        return keep_trial & (evaluation.tier == FEASIBLE), survived

    def history_row(self, state: EngineState) -> dict:
        """Per-generation record: generation, evaluations, archive size, occupied cells, shares."""
        A = state.archive
        cells = len(np.unique(grid_cells(A.F, self.config.grid_divisions))) if len(A) else 0
        row = {"generation": state.generation, "evaluations": state.n_evaluations, "failed_evaluations": state.n_failed,
               **state.last, "archive_size": len(A), "occupied_cells": cells}
        for k in range(A.F.shape[1] if len(A) else 0):
            row[f"min_f{k + 1}"] = float(A.F[:, k].min())
        return row


def budget_config(options: dict, max_generations, max_evaluations, termination, default_max_generations: int
                  ) -> MOEEDConfig:
    """The :class:`MOEEDConfig` of a constructor's ``options``: ``max_generations`` (default
    ``default_max_generations``), or ``MOEEDConfig.for_budget(max_evaluations, **options)``.

    ValueError naming the fields when both, or a budget and a ``termination``, are given, and
    when the budget cannot be planned (with the reason)."""
    if max_evaluations is None:
        return MOEEDConfig(**options, max_generations=default_max_generations if max_generations is None
                           else max_generations)
    if max_generations is not None:
        raise ValueError(f"max_generations and max_evaluations: give one, not both (the budget "
                         f"max_evaluations={max_evaluations!r} plans max_generations)")
    if termination is not None:
        raise ValueError("max_evaluations and termination: give one, not both (max_evaluations=N is the "
                         "termination ('n_eval', N))")
    try:
        return MOEEDConfig.for_budget(max_evaluations, **options)
    except ValueError as error:
        raise ValueError(f"max_evaluations={max_evaluations!r} cannot be planned: {error}") from None


class MOEED(Algorithm):
    """Multi-objective exhaustive-exploitation DE as a pymoo algorithm.

    ``minimize(problem, MOEED(eef=0.54, max_generations=6000), seed=1)`` runs it on any
    pymoo problem; ``res.X``/``res.F`` are the final external archive. Options are the
    fields of :class:`MOEEDConfig`; the default termination is ``max_generations``
    generations after the initial population (default 6000). ``max_evaluations=N`` is a
    budget instead: the configuration is ``MOEEDConfig.for_budget(N, ...)`` (the phase switch
    planned from it) and the run stops at the first generation reaching N evaluations, as
    ``minimize(problem, MOEED(), ("n_eval", N))`` does. A termination given to ``minimize``
    wins over the constructor's (pymoo's rule) and sets the horizon again.
    """

    default_max_generations = MOEEDConfig.max_generations

    def __init__(self, pop_size=MOEEDConfig.pop_size, second_pop_size=MOEEDConfig.second_pop_size,
                 archive_size=MOEEDConfig.archive_size, grid_divisions=MOEEDConfig.grid_divisions,
                 cell_capacity=MOEEDConfig.cell_capacity, eef=MOEEDConfig.eef, max_generations=None,
                 F=MOEEDConfig.F, CR=MOEEDConfig.CR, bound_handling=MOEEDConfig.bound_handling,
                 phase2_selection=MOEEDConfig.phase2_selection, archive_initial=MOEEDConfig.archive_initial,
                 phase1_selection=MOEEDConfig.phase1_selection, preset=MOEEDConfig.preset, max_evaluations=None,
                 adaptation=MOEEDConfig.adaptation,
                 constraint_handling=MOEEDConfig.constraint_handling, termination=None,
                 **kwargs):  # the defaults: MOEEDConfig's
        refuse_unknown_options(type(self).__name__, kwargs,
                               [*(f.name for f in fields(MOEEDConfig)), "termination", *PYMOO_OPTIONS])
        if type(self) is MOEED and eef is not None:
            check_moeed_eef(eef)
        options = dict(pop_size=pop_size, second_pop_size=second_pop_size, archive_size=archive_size,
                       grid_divisions=grid_divisions, cell_capacity=cell_capacity, eef=eef, F=F, CR=CR,
                       bound_handling=bound_handling, phase2_selection=phase2_selection,
                       archive_initial=archive_initial, phase1_selection=phase1_selection, preset=preset,
                       adaptation=adaptation, constraint_handling=constraint_handling)
        self.config = budget_config(options, max_generations, max_evaluations, termination,
                                    self.default_max_generations)
        if termination is None:
            termination = (MaximumGenerationTermination(self.config.max_generations + 1)  # pymoo counts the
                           if max_evaluations is None else MaximumFunctionCallTermination(max_evaluations))  # initial pop.
        super().__init__(termination=termination, **kwargs)
        self.engine = MOEEDEngine(self.config)
        self.state: EngineState | None = None

    def _setup(self, problem, **kwargs):
        from mechatron.problems.base import CoDesignProblem

        # a termination given to minimize() sets the horizon the phase switch is taken from
        options = {k: v for k, v in self.config.__dict__.items() if k not in ("max_generations", "max_evaluations")}
        if isinstance(self.termination, MaximumGenerationTermination):
            generations = max(1, int(self.termination.n_max_gen) - 1)
            if generations != self.config.max_generations or self.config.max_evaluations is not None:
                self.config = MOEEDConfig(**options, max_generations=generations)
        elif isinstance(self.termination, MaximumFunctionCallTermination) and np.isfinite(self.termination.n_max_evals):
            budget = self.termination.n_max_evals
            budget = int(budget) if float(budget).is_integer() else budget  # for_budget refuses a fraction
            try:
                self.config = MOEEDConfig.for_budget(budget, **options)
            except ValueError as error:
                raise ValueError(f"termination ('n_eval', {budget!r}) cannot be planned: {error}") from None
        self.engine = MOEEDEngine(self.config)

        if isinstance(problem, CoDesignProblem):
            self.evaluator = Evaluator(evaluate_values_of=["F", "G", "violation_count", "constraint_distance", "tier"])

    def _evaluation(self, pop: Population) -> Evaluation:
        return population_evaluation(pop, "tier" in self.evaluator.evaluate_values_of)

    def _initialize_infill(self):
        self.state = self.engine.start(self.problem.xl, self.problem.xu, self.random_state)
        return Population.new(X=self.engine.ask(self.state))

    def _initialize_advance(self, infills=None, **kwargs):
        self.engine.tell(self.state, infills.get("X"), self._evaluation(infills))

    def _infill(self):
        return Population.new(X=self.engine.ask(self.state))

    def _advance(self, infills=None, **kwargs):
        self.engine.tell(self.state, infills.get("X"), self._evaluation(infills))
        self.pop = infills

    def _finalize(self):
        if self.state is not None and len(self.state.archive) == 0:
            warnings.warn(f"{type(self).__name__} ended with an empty archive: no feasible design was found in "
                          f"{self.state.n_evaluations:,} evaluations (res.X and res.F are None); a larger budget "
                          f"or another seed may find one", EmptyArchiveWarning, stacklevel=2)

    def _set_optimum(self):
        A = self.state.archive
        n_ieq = getattr(self.problem, "n_ieq_constr", 0)
        self.opt = Population.new(X=A.X, F=A.F, G=np.zeros((len(A), n_ieq)))


class MODE(MOEED):
    """The MODE baseline (seed 000 experiment 5): MOEED without exhaustive exploitation (``eef = 1``)."""

    default_max_generations = 9600

    def __init__(self, pop_size=MOEEDConfig.pop_size, **kwargs):
        if "eef" in kwargs:
            raise TypeError("MODE has no eef option (it is MOEED with eef = 1)")
        super().__init__(pop_size=pop_size, eef=1.0, **kwargs)
