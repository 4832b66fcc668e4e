"""The co-design problem base: a vectorised pymoo ``Problem`` over a closed loop.

A study case subclasses :class:`CoDesignProblem` and supplies

- ``closed_loop`` (:class:`mechatron.simulation.ClosedLoop`) and ``settings``
  (:class:`mechatron.simulation.SimulationSettings`),
- :meth:`design_map`: design vectors ``X`` (N, n_var) -> kernel parameters ``theta`` (N, n_theta),
- :meth:`static_constraints`: ``X`` -> (N, n_static) values, ``<= 0`` feasible, with
  ``static_constraint_names`` and positive normalisers ``static_constraint_scale``,
- :meth:`objectives_from_costs`: cost integrals (N, n_costs) -> objectives (N, n_obj).

Outcome tiers and constraint measures (SPEC section 2), for every design:

- ``violation_count``: number of violated constraints among the input limits (one per
  actuator, violated if violated at any sample), the box bounds (one per variable) and
  the static constraints;
- ``constraint_distance``: zeta = sum over input limits of sum over samples of
  ``max(0, |u_j| - u_max_j) / u_max_j`` (normaliser g_jMAX = the limit itself), plus
  each box violation divided by the variable's range, plus each static violation divided
  by its normaliser;
- ``status``: "failed" when the simulation could not finish (divergence, singularity,
  unreachable reference, non-finite design); else "infeasible" when
  ``violation_count > 0``; else "feasible". A design whose parameters are not physical
  (:meth:`CoDesignProblem.physically_valid`, e.g. a link of negative mass, which only
  designs outside the box or the static constraints reach) is not simulated: it is
  "infeasible", ranked by its box and static violations (so an optimiser is guided back)
  with every input limit and one more counted violated, and objectives
  ``FAILED_OBJECTIVE``; "failed" if it violates neither.

pymoo sees ``F`` (objectives) and ``G``, one column per constraint of
``constraint_names``: ``[input limits (n_inputs), box bounds (1), static constraints
(n_static), simulation failed (1)]``, encoded so that pymoo's constraint violation
``CV = sum max(0, G)`` orders designs as our constrained dominance does (tier, then
``violation_count``, then ``constraint_distance``):

- a satisfied column keeps its value (``peak |u_j| / u_max_j - 1``, 0, the static value,
  0), ``<= 0``; a feasible design has ``CV = 0``;
- a violated column reads its share of ``violation_count``: 1 (an input limit, a static
  constraint), the number of variables outside the box (the box column), 1 in the failure
  column of a non-physical design, whose input-limit columns all read 1 too (it is charged
  every dynamic constraint plus one); so one large torque overshoot counts 1, as in our ranking;
- the first violated column also carries ``s = 1 - 1 / (1 + log1p(zeta))`` in ``[0, 1)``
  (``zeta`` = ``constraint_distance``), floored to a multiple of ``2**-40`` so that every sum
  is exact: an infeasible design has ``CV = violation_count + s``, and a smaller distance
  never gives a larger CV at an equal count;
- a failed design's failure column reads ``FAILED_CONSTRAINT``, larger than the CV of any
  infeasible design (at most ``n_inputs + n_var + n_static + 2``).

The smooth constraint values (violated columns too: ``peak / u_max - 1``, the summed box
violation, the static value, 0 or ``FAILED_CONSTRAINT``) are ``constraint_values`` (and the
evaluation output ``"constraint_values"``), for gradient methods (the hybrid's SQP) and for
reading. Every value is finite: completed objectives and constraint values are clipped at
``CLIP``, a failed design has objectives ``FAILED_OBJECTIVE``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pymoo.core.problem import Problem

from mechatron.simulation import (
    COMPLETED,
    FAILURE_NAMES,
    INVALID_DESIGN,
    NONPHYSICAL,
    ClosedLoop,
    RawSimulation,
    SimulationSettings,
    simulate_batch,
)

CLIP = 1e200
FAILED_OBJECTIVE = 1e300
FAILED_CONSTRAINT = 1e250
SHARE_QUANTUM = 2.0 ** -40  # the distance share in G is a multiple of this (exact sums, module docstring)
STATUSES = ("feasible", "infeasible", "failed")


@dataclass
class SimulationResult:
    """Evaluation of N designs; every attribute is an array with the batch axis first.

    Attributes
    ----------
    status : (N,) str, "feasible" | "infeasible" | "failed"
    failure : (N,) str, why a failed design failed ("" otherwise)
    objectives : (N, n_obj) finite; ``FAILED_OBJECTIVE`` for failed designs
    violation_count : (N,) int
    constraint_distance : (N,) float, finite
    max_abs_torque : (N, n_inputs) peak |u_j| over the completed samples (N m)
    G : (N, n_ieq_constr) pymoo inequality constraints (<= 0 feasible), finite, encoded so that
        pymoo's CV orders designs as our ranking does (module docstring)
    samples : (N,) samples simulated before stopping
    time : (T,) s, with ``record=True``; path, reference : (N, T, n_outputs);
    torque : (N, T, n_inputs); state : (N, T, n_states) — NaN after a failure.
    """

    status: np.ndarray
    failure: np.ndarray
    objectives: np.ndarray
    violation_count: np.ndarray
    constraint_distance: np.ndarray
    max_abs_torque: np.ndarray
    G: np.ndarray
    samples: np.ndarray
    time: np.ndarray | None = None
    path: np.ndarray | None = None
    reference: np.ndarray | None = None
    torque: np.ndarray | None = None
    state: np.ndarray | None = None
    constraint_values: np.ndarray | None = None  # (N, n_ieq_constr) the smooth values behind G

    @property
    def tier(self) -> np.ndarray:
        """(N,) int: 0 feasible, 1 infeasible, 2 failed."""
        return np.array([STATUSES.index(s) for s in self.status], dtype=int)

    def __len__(self) -> int:
        return len(self.status)


class CoDesignProblem(Problem):
    """Base of every co-design problem (see the module docstring).

    Parameters
    ----------
    xl, xu : (n_var,) box bounds
    variable_names, objective_names, static_constraint_names : labels
    objective_labels : axis labels of the objectives, with meaning and units (default: the names)
    static_constraint_scale : (n_static,) positive normalisers of the static constraints
    closed_loop, settings : what :func:`mechatron.simulation.simulate_batch` runs
    executor : None (in-process, parallel over the cores) or a ``distributed.Client``
    """

    closed_loop: ClosedLoop
    settings: SimulationSettings
    failure_names: dict = FAILURE_NAMES  # outcome code -> why a design failed (a study case may rename)
    theta_layout = None  # the named blocks of theta (mechatron.layout.ParameterLayout), recorded in run.json

    def __init__(self, *, xl, xu, variable_names, objective_names, static_constraint_names,
                 static_constraint_scale, closed_loop, settings, executor=None, objective_labels=None):
        xl, xu = np.asarray(xl, dtype=float), np.asarray(xu, dtype=float)
        if xl.shape != xu.shape or xl.ndim != 1 or np.any(xl > xu):
            raise ValueError("xl and xu must be 1-d of equal length with xl <= xu")
        self.variable_names = list(variable_names)
        self.objective_names = list(objective_names)
        self.objective_labels = list(objective_labels) if objective_labels is not None else list(objective_names)
        if len(self.objective_labels) != len(self.objective_names):
            raise ValueError(f"objective_labels must have {len(self.objective_names)} entries (one per objective), "
                             f"got {len(self.objective_labels)}")
        self.static_constraint_names = list(static_constraint_names)
        self.static_constraint_scale = np.asarray(static_constraint_scale, dtype=float)
        if self.static_constraint_scale.shape != (len(self.static_constraint_names),) or np.any(
                ~(self.static_constraint_scale > 0)):
            raise ValueError(f"static_constraint_scale must be {len(self.static_constraint_names)} positive "
                             f"values (one per static constraint), got {self.static_constraint_scale}")
        if len(settings.initial_state) != closed_loop.n_states:
            raise ValueError(f"initial_state must have {closed_loop.n_states} entries [q, dq, int e], "
                             f"got {len(settings.initial_state)}")
        self.closed_loop = closed_loop
        self.settings = settings
        self.constraint_names = (
            [f"input_limit_{j + 1}" for j in range(closed_loop.n_inputs)]
            + ["box_bounds"] + self.static_constraint_names + ["simulation_failed"]
        )
        super().__init__(n_var=len(xl), n_obj=len(self.objective_names),
                         n_ieq_constr=len(self.constraint_names), xl=xl, xu=xu)
        self.executor = executor

    # -- hooks for a study case ------------------------------------------------------
    def design_map(self, X: np.ndarray) -> np.ndarray:
        """Design vectors (N, n_var) -> kernel parameters theta (N, n_theta)."""
        raise NotImplementedError

    def static_constraints(self, X: np.ndarray) -> np.ndarray:
        """Static constraints (N, n_static), <= 0 feasible (default: none)."""
        return np.zeros((len(X), 0))

    def physically_valid(self, theta: np.ndarray) -> np.ndarray:
        """(N,) bool: parameters the plant can be simulated with (default: all)."""
        return np.ones(len(theta), dtype=bool)

    def objectives_from_costs(self, costs: np.ndarray) -> np.ndarray:
        """Cost integrals (N, n_costs) -> objectives (N, n_obj); default: time averages."""
        return costs / self.settings.final_time

    output_labels: tuple | None = None  # ((name, unit), ...) per controlled output; None: y1, y2, ...

    def describe(self) -> dict:
        """Configuration for result files (a study case adds its name, variant, corrections)."""
        s = self.settings
        return {"problem": type(self).__name__, "integrator": s.integrator, "dt": s.dt,
                "final_time": s.final_time, "initial_state": list(s.initial_state),
                "input_limit": list(s.input_limit)}

    # -- evaluation -------------------------------------------------------------------
    def check_designs(self, X) -> np.ndarray:
        """``X`` as a float (N, n_var) array; ValueError naming the expected width."""
        X = np.asarray(X, dtype=float)
        if X.ndim == 1:
            X = X[None, :]
        if X.ndim != 2 or X.shape[1] != self.n_var:
            raise ValueError(f"designs must have shape (N, {self.n_var}) (n_var = {self.n_var}), got {X.shape}")
        return X

    def simulate(self, X, record: bool = False) -> SimulationResult:
        """Evaluate designs ``X`` (N, n_var); never raises for bad values in ``X``."""
        X = self.check_designs(X)
        theta, static, box = self.design_terms(X)
        return self.simulate_rows(X, theta, static, box, record)

    def design_terms(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``theta`` (N, n_theta), static constraints (N, n_static) and box violations (N, n_var) of
        checked designs ``X`` (N, n_var; see :meth:`check_designs`): what a simulation needs besides
        the closed loop. Public so that wrappers (:class:`mechatron.robust.RobustProblem`) reuse it."""
        with np.errstate(all="ignore"):
            theta = self.design_map(X)
            static = np.asarray(self.static_constraints(X), dtype=float)
        if static.shape != (len(X), len(self.static_constraint_names)):
            raise ValueError(f"{type(self).__name__}.static_constraints must return shape "
                             f"(N, {len(self.static_constraint_names)}), got {static.shape}")
        with np.errstate(all="ignore"):
            span = np.where(self.xu > self.xl, self.xu - self.xl, 1.0)
            box = np.maximum(0.0, np.maximum(self.xl - X, X - self.xu)) / span
        return theta, static, box

    def simulate_rows(self, X, theta, static, box, record: bool, initial_states=None) -> SimulationResult:
        """Simulate rows (designs ``X``, parameters ``theta``, their static and box terms), each from
        ``initial_states[n]`` (N, n_states) if given; non-physical rows are not simulated. The
        rows of :meth:`design_terms`, possibly repeated (a wrapper's scenarios)."""
        with np.errstate(all="ignore"):
            nonphysical = ~np.asarray(self.physically_valid(theta), dtype=bool) & np.all(np.isfinite(theta), axis=1)
        theta = np.where(nonphysical[:, None], np.nan, theta)  # the kernel skips them at once
        raw = self._run(theta, record, initial_states)
        raw.status[nonphysical] = NONPHYSICAL
        return self._assemble(X, raw, static, box, record)

    _design_terms = design_terms  # the former private names, kept for callers outside the package
    _simulate_rows = simulate_rows

    def simulate_theta(self, theta, record: bool = False, initial_states=None) -> SimulationResult:
        """Evaluate kernel parameter vectors directly (N, n_theta), bypassing the design map;
        row n from ``initial_states[n]`` (N, n_states) if given.

        Box bounds and static constraints are not evaluated (counted as satisfied).
        """
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        raw = self._run(theta, record, initial_states)
        n = len(theta)
        return self._assemble(None, raw, np.zeros((n, len(self.static_constraint_names))),
                              np.zeros((n, self.n_var)), record)

    def _run(self, theta: np.ndarray, record: bool, initial_states=None) -> RawSimulation:
        """The kernel on ``theta`` (N, n_theta), row n from ``initial_states[n]`` if given (N, n_states)."""
        if self.executor is None:
            return simulate_batch(self.closed_loop, theta, self.settings, record=record,
                                  initial_states=initial_states)
        from mechatron.executors import simulate_distributed

        return simulate_distributed(self.executor, self.closed_loop, theta, self.settings, record=record,
                                    initial_states=initial_states)

    def _assemble(self, X, raw: RawSimulation, static, box, record) -> SimulationResult:
        code = raw.status.copy()
        if X is not None:
            code[~np.all(np.isfinite(X), axis=1)] = INVALID_DESIGN
        failed = code != COMPLETED
        static = np.nan_to_num(static, nan=CLIP, posinf=CLIP, neginf=-CLIP)
        box = np.nan_to_num(box, nan=CLIP, posinf=CLIP)
        u_max = np.asarray(self.settings.input_limit, dtype=float)
        with np.errstate(all="ignore"):
            objectives = np.clip(np.nan_to_num(self.objectives_from_costs(raw.costs), nan=CLIP, posinf=CLIP,
                                               neginf=-CLIP), -CLIP, CLIP)
            input_g = np.clip(np.nan_to_num(raw.peak_input / u_max - 1.0, nan=CLIP, posinf=CLIP), -CLIP, CLIP)
        static_violation = np.clip(np.maximum(0.0, static) / self.static_constraint_scale, 0.0, CLIP)
        violation_count = (input_g > 0).sum(axis=1) + (box > 0).sum(axis=1) + (static > 0).sum(axis=1)
        distance = (np.clip(np.nan_to_num(raw.input_excess, nan=CLIP, posinf=CLIP), 0, CLIP).sum(axis=1)
                    + np.clip(box, 0, CLIP).sum(axis=1) + static_violation.sum(axis=1))
        distance = np.minimum(distance, CLIP)
        objectives[failed] = FAILED_OBJECTIVE
        # a non-physical design that breaks a static or box constraint is ranked by those, and
        # is charged every dynamic constraint plus one (it cannot be simulated at all)
        nonphysical = (code == NONPHYSICAL) & (violation_count > 0)
        violation_count = violation_count + nonphysical * (self.closed_loop.n_inputs + 1)
        failed &= ~nonphysical
        status = np.where(failed, "failed", np.where(violation_count > 0, "infeasible", "feasible"))
        values = np.concatenate(
            [input_g, np.minimum(box.sum(axis=1, keepdims=True), CLIP), np.clip(static, -CLIP, CLIP),
             np.where(failed, FAILED_CONSTRAINT, 0.0)[:, None]], axis=1)
        G = self._pymoo_constraints(values, input_g > 0, (box > 0).sum(axis=1), static > 0, nonphysical, failed,
                                    distance)
        result = SimulationResult(
            status=status,
            failure=np.array([self.failure_names[int(c)] for c in code], dtype=object).astype(str),
            objectives=objectives,
            violation_count=violation_count.astype(int),
            constraint_distance=distance,
            max_abs_torque=raw.peak_input,
            G=G,
            samples=raw.samples,
            constraint_values=values,
        )
        if record:
            result.time = self.settings.time
            result.path, result.reference = raw.output, raw.reference
            result.torque, result.state = raw.input, raw.state
        return result

    @staticmethod
    def _pymoo_constraints(values, input_violated, box_violated, static_violated, charged, failed, distance):
        """G (N, n_ieq) from the smooth ``values`` and what is violated (module docstring).

        input_violated (N, n_inputs) bool; box_violated (N,) int, variables outside the box;
        static_violated (N, n_static) bool; charged (N,) bool, non-physical designs charged every
        dynamic constraint; failed (N,) bool; distance (N,) constraint distance zeta.
        """
        counts = np.concatenate([np.where(charged[:, None], 1, input_violated), box_violated[:, None],
                                 static_violated, charged[:, None]], axis=1).astype(float)
        counted = counts > 0
        G = np.where(counted, counts, values)
        G[:, -1] = np.where(failed, FAILED_CONSTRAINT, G[:, -1])
        # the distance share in [0, 1), on a 2**-40 grid: count + share is exact and monotone
        share = 1.0 - 1.0 / (1.0 + np.log1p(np.clip(distance, 0.0, CLIP)))
        share = np.floor(share / SHARE_QUANTUM) * SHARE_QUANTUM
        rows = np.flatnonzero(counted.any(axis=1) & ~failed)
        G[rows, counted[rows].argmax(axis=1)] += share[rows]
        return G

    def _evaluate(self, X, out, *args, **kwargs):
        result = self.simulate(X)
        out["F"] = result.objectives
        out["G"] = result.G
        out["constraint_values"] = result.constraint_values  # smooth, for gradient methods
        # ranking keys for algorithms that use them (mechatron.algorithms); pymoo ignores them
        out["violation_count"] = result.violation_count
        out["constraint_distance"] = result.constraint_distance
        out["tier"] = result.tier

    def __getstate__(self):
        state = self.__dict__.copy()
        state["executor"] = None  # a client does not travel; workers evaluate in-process
        return state
