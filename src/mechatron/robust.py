"""Robust co-design: designs judged over a set of perturbed starts and plants.

Seed 000 ends with "the inclusion of mechatronic system initial condition uncertainties in
the structure-control design framework" as future work; Villarreal-Cervantes et al. (2013,
IEEE/ASME Trans. Mechatronics 18(5)) and Alyaqout, Papalambros and Ulsoy (2011) treat the
plant's parameters the same way. This module gives

- :class:`Scenarios`: K perturbations of a problem, each an initial state ``x0`` (n_states,)
  and a perturbation of the kernel parameters, ``theta_k = theta * scale_k + offset_k``
  (n_theta,) — ``Scenarios.initial_state`` (Table 5's ``x(0)(1 +- spread k)`` or random draws
  in a box), ``Scenarios.parameters`` (masses, inertias, a payload), ``S1 * S2`` (every pair)
  and ``S1 + S2`` (both sets), with ``to_dict``/``from_dict`` so a run saves and resumes them;
- :func:`robust`: a :class:`RobustProblem`, itself a
  :class:`~mechatron.problems.CoDesignProblem`, whose objectives are a statistic of the
  scenarios' objectives and whose constraints hold in every scenario.

Evaluation (:meth:`RobustProblem.simulate`): N designs x K scenarios are one kernel batch of
N K rows (row ``n K + k``: design n in scenario k). Per design, over its K scenarios:

- ``objectives``: the statistic (``"mean"``, ``"worst"`` = the largest, ``("cvar", alpha)`` =
  the mean of the ``ceil(alpha K')`` largest) over the K' scenarios that did not fail;
  ``FAILED_OBJECTIVE`` if every scenario failed;
- ``failure_share``: share of failed scenarios; ``G``: every column the largest over the
  scenarios, except the failure column, which becomes ``(failure_share - max_failure_share)
  * FAILED_CONSTRAINT`` (plus, for a design that survives, its survivors' largest non-physical
  charge, see :mod:`mechatron.problems.base`) (so a design failing in fewer scenarios ranks better, and one failing
  beyond the allowance ranks below every surviving design);
- ``status``: "failed" if every scenario failed (the values of all scenarios then aggregated
  as above); else "infeasible" if a surviving scenario violates a constraint or the failure
  share exceeds ``max_failure_share``; else "feasible". ``violation_count``: the largest over
  the surviving scenarios plus the number of failed scenarios beyond the allowance;
  ``constraint_distance``: the largest over them plus the excess failure share.

With one nominal scenario (:meth:`Scenarios.nominal`) every array equals the problem's own,
bit for bit. This module imports neither plotting nor the command line.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import dataclass, fields

import numpy as np

from mechatron.problems.base import FAILED_CONSTRAINT, FAILED_OBJECTIVE, CoDesignProblem, SimulationResult

SCHEMES = ("box", "table5")
STATISTICS = ("mean", "worst", "cvar")
FAILURE_COLUMN = "simulation_failed"
FORMAT = "mechatron.scenarios"


def table5_offsets(n: int = 20, spread: float = 0.1) -> list[float]:
    """Signed relative offsets ``+-spread k``, k = 1..n/2, in the order ``+s, -s, +2s, -2s, ...``
    (n = 20, spread = 0.1: seed 000's Table 5)."""
    if not (isinstance(n, (int, np.integer)) and n >= 2 and n % 2 == 0):
        raise ValueError(f"n must be an even integer >= 2 for the table5 scheme (pairs 1 +- spread k), got {n!r}")
    return [sign * spread * k for k in range(1, n // 2 + 1) for sign in (1, -1)]


def problem_key(problem) -> str:
    """The name a scenario set records for ``problem``: ``describe()["problem"]``, else its class name."""
    describe = getattr(problem, "describe", None)
    name = describe().get("problem") if callable(describe) else None
    return str(name or type(problem).__name__)


def _check_count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"n must be an integer >= 1 (number of scenarios), got {n!r}")
    return int(n)


def _check_spread(spread, upper: float | None = None) -> float:
    ok = isinstance(spread, (int, float, np.integer, np.floating)) and not isinstance(spread, bool) \
        and math.isfinite(spread) and spread >= 0 and (upper is None or spread < upper)
    if not ok:
        valid = f"in [0, {upper:g})" if upper is not None else ">= 0"
        raise ValueError(f"spread must be a finite number {valid} (relative perturbation), got {spread!r}")
    return float(spread)


def _check_seed(seed) -> int:
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer, got {seed!r}")
    return int(seed)


@dataclass(frozen=True, eq=False)
class Scenarios:
    """K perturbations of one problem (build them with the class methods).

    Attributes
    ----------
    problem : name of the problem they were built for (:func:`problem_key`)
    n_states, n_theta : the problem's state and kernel-parameter widths
    nominal_state : (n_states,) the problem's own x(0)
    states : (K, n_states) initial state of each scenario
    theta_scale, theta_offset : (K, n_theta) ``theta_k = theta * scale + offset`` (1 and 0: untouched)
    labels : K short descriptions; recipe : how the set was built (seeds included), JSON-able
    """

    problem: str
    n_states: int
    n_theta: int
    nominal_state: tuple
    states: np.ndarray
    theta_scale: np.ndarray
    theta_offset: np.ndarray
    labels: tuple
    recipe: dict

    def __post_init__(self) -> None:
        K = len(self.labels)
        if K == 0:
            raise ValueError("a scenario set must hold at least one scenario (got an empty set)")
        for name, width in (("states", self.n_states), ("theta_scale", self.n_theta), ("theta_offset", self.n_theta)):
            value = np.ascontiguousarray(np.asarray(getattr(self, name), dtype=float))
            if value.shape != (K, width):
                raise ValueError(f"Scenarios.{name} must have shape ({K}, {width}), got {value.shape}")
            if not np.all(np.isfinite(value)):
                raise ValueError(f"Scenarios.{name} must be finite")
            value.setflags(write=False)
            object.__setattr__(self, name, value)
        if len(self.nominal_state) != self.n_states:
            raise ValueError(f"nominal_state must have {self.n_states} entries, got {len(self.nominal_state)}")

    def __len__(self) -> int:
        return len(self.labels)

    # -- construction ---------------------------------------------------------------------
    @classmethod
    def _of(cls, problem, states, scale, offset, labels, recipe) -> "Scenarios":
        loop = problem.closed_loop
        return cls(problem=problem_key(problem), n_states=loop.n_states, n_theta=loop.n_parameters,
                   nominal_state=tuple(float(v) for v in problem.settings.initial_state), states=states,
                   theta_scale=scale, theta_offset=offset, labels=tuple(labels), recipe=recipe)

    @classmethod
    def nominal(cls, problem) -> "Scenarios":
        """One scenario: the problem as it is (its x(0), its parameters)."""
        _check_problem_type(problem)
        x0 = np.asarray(problem.settings.initial_state, dtype=float)[None]
        n_theta = problem.closed_loop.n_parameters
        return cls._of(problem, x0, np.ones((1, n_theta)), np.zeros((1, n_theta)), ["nominal"], {"kind": "nominal"})

    @classmethod
    def initial_state(cls, problem, n: int, spread: float, seed: int = 0, scheme: str = "box",
                      scale=None) -> "Scenarios":
        """``n`` perturbed initial states ``x0_i (1 + d_i)`` of ``problem`` (zero entries stay zero),
        or ``x0_i + d_i scale_i`` with ``scale`` (n_states,) in the state's units.

        ``scheme="box"``: ``d_i`` drawn uniformly in ``[-spread, spread]``, independently per entry
        and scenario (``numpy.random.default_rng(seed)``); ``scheme="table5"``: one common
        ``d = +-spread k``, k = 1..n/2 (n = 20, spread = 0.1 is seed 000's Table 5; ``seed`` unused).
        """
        _check_problem_type(problem)
        n, spread, seed = _check_count(n), _check_spread(spread), _check_seed(seed)
        if scheme not in SCHEMES:
            raise ValueError(f"scheme must be one of {SCHEMES}, got {scheme!r}")
        x0 = np.asarray(problem.settings.initial_state, dtype=float)
        if scale is not None:
            scale = np.asarray(scale, dtype=float)
            if scale.shape != x0.shape or not np.all(np.isfinite(scale) & (scale >= 0)):
                raise ValueError(f"scale must be {len(x0)} finite values >= 0 (one per state entry), got {scale}")
        if scheme == "table5":
            offsets = table5_offsets(n, spread)
            d = np.repeat(np.asarray(offsets)[:, None], len(x0), axis=1)
            labels = [f"x0 (1 {'+' if f >= 0 else '-'} {abs(f):.3g})" for f in offsets]
        else:
            d = np.random.default_rng(seed).uniform(-spread, spread, size=(n, len(x0)))
            labels = [f"x0 box {k}" for k in range(n)]
        n_theta = problem.closed_loop.n_parameters
        recipe = {"kind": "initial-state", "n": n, "spread": spread, "seed": seed, "scheme": scheme,
                  "scale": None if scale is None else scale.tolist()}
        states = x0[None] * (1 + d) if scale is None else x0[None] + d * scale[None]
        return cls._of(problem, states, np.ones((n, n_theta)), np.zeros((n, n_theta)), labels, recipe)

    @classmethod
    def parameters(cls, problem, n: int, spread: float, seed: int = 0, payload: float = 0.0) -> "Scenarios":
        """``n`` perturbed plants: every mass and inertia of the kernel parameters times ``1 + d``,
        ``d`` uniform in ``[-spread, spread]`` (0 <= spread < 1), independently per entry and
        scenario, plus a payload of mass uniform in ``[0, payload]`` kg on the link that carries
        the end effector, lumped at its centre of mass (its inertia there unchanged).

        The problem says which entries those are through ``physical_parameter_slices()``
        (:func:`physical_parameter_slices`).
        """
        _check_problem_type(problem)
        n, spread, seed = _check_count(n), _check_spread(spread, upper=1.0), _check_seed(seed)
        if not (isinstance(payload, (int, float, np.integer, np.floating)) and math.isfinite(payload) and payload >= 0):
            raise ValueError(f"payload must be a finite mass >= 0 (kg), got {payload!r}")
        slices = physical_parameter_slices(problem)
        n_theta = problem.closed_loop.n_parameters
        rng = np.random.default_rng(seed)
        scale, offset = np.ones((n, n_theta)), np.zeros((n, n_theta))
        for name in ("mass", "inertia"):
            index = np.arange(n_theta)[slices[name]]
            scale[:, index] = 1 + rng.uniform(-spread, spread, size=(n, len(index)))
        if payload > 0:
            offset[:, slices["payload"]] = rng.uniform(0.0, payload, size=n)
        x0 = np.asarray(problem.settings.initial_state, dtype=float)
        recipe = {"kind": "parameters", "n": n, "spread": spread, "seed": seed, "payload": float(payload)}
        return cls._of(problem, np.repeat(x0[None], n, axis=0), scale, offset,
                       [f"plant {k}" for k in range(n)], recipe)

    # -- combination ----------------------------------------------------------------------
    def _same_problem(self, other: "Scenarios", op: str) -> None:
        if not isinstance(other, Scenarios):
            raise TypeError(f"Scenarios {op} {type(other).__name__}: both sides must be Scenarios")
        if (self.problem, self.n_states, self.n_theta) != (other.problem, other.n_states, other.n_theta):
            raise ValueError(f"cannot combine scenarios of {self.problem!r} (n_states {self.n_states}, n_theta "
                             f"{self.n_theta}) with scenarios of {other.problem!r} (n_states {other.n_states}, "
                             f"n_theta {other.n_theta})")

    def __mul__(self, other: "Scenarios") -> "Scenarios":
        """Every pair (K1 K2 scenarios, ``self`` outer): the state deviations from x(0) add (an
        entry one side leaves nominal is the other side's, exactly), the scales multiply, the
        offsets add."""
        self._same_problem(other, "*")
        x0 = np.asarray(self.nominal_state)
        i, j = np.divmod(np.arange(len(self) * len(other)), len(other))
        a, b = self.states[i], other.states[j]
        states = np.where(b == x0, a, np.where(a == x0, b, a + b - x0))  # exact where one side is nominal
        labels = [f"{self.labels[a]} * {other.labels[b]}" for a, b in zip(i, j)]
        return Scenarios(self.problem, self.n_states, self.n_theta, self.nominal_state, states,
                         self.theta_scale[i] * other.theta_scale[j], self.theta_offset[i] + other.theta_offset[j],
                         tuple(labels), {"kind": "product", "of": [self.recipe, other.recipe]})

    def __add__(self, other: "Scenarios") -> "Scenarios":
        """Both sets, ``self`` first (K1 + K2 scenarios)."""
        self._same_problem(other, "+")
        return Scenarios(self.problem, self.n_states, self.n_theta, self.nominal_state,
                         np.concatenate([self.states, other.states]),
                         np.concatenate([self.theta_scale, other.theta_scale]),
                         np.concatenate([self.theta_offset, other.theta_offset]),
                         self.labels + other.labels, {"kind": "union", "of": [self.recipe, other.recipe]})

    def __eq__(self, other) -> bool:
        return isinstance(other, Scenarios) and self.to_dict() == other.to_dict()

    # -- checks and application -----------------------------------------------------------
    def check(self, problem) -> None:
        """ValueError unless the set was built for ``problem`` (name, state and parameter widths)."""
        loop = problem.closed_loop
        mine = (self.problem, self.n_states, self.n_theta)
        theirs = (problem_key(problem), loop.n_states, loop.n_parameters)
        if mine != theirs:
            raise ValueError(f"these scenarios were built for problem {mine[0]!r} (n_states {mine[1]}, n_theta "
                             f"{mine[2]}), not for {theirs[0]!r} (n_states {theirs[1]}, n_theta {theirs[2]}); "
                             f"build them with Scenarios.initial_state/parameters(problem, ...)")

    def apply(self, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rows of N designs x K scenarios: ``theta`` (N, n_theta) -> (N K, n_theta) and the
        initial states (N K, n_states); row ``n K + k`` is design n in scenario k. Entries a
        scenario leaves untouched are copied, not recomputed (bit-identical nominal rows)."""
        N, K = len(theta), len(self)
        rows = np.repeat(theta, K, axis=0)
        scale, offset = np.tile(self.theta_scale, (N, 1)), np.tile(self.theta_offset, (N, 1))
        touched = (scale != 1.0) | (offset != 0.0)
        with np.errstate(all="ignore"):
            rows = np.where(touched, rows * scale + offset, rows)
        return np.ascontiguousarray(rows), np.ascontiguousarray(np.tile(self.states, (N, 1)))

    # -- files ----------------------------------------------------------------------------
    def to_dict(self) -> dict:
        """JSON-able, exact (floats as Python floats); :meth:`from_dict` inverts it."""
        return {"format": FORMAT, "problem": self.problem, "n_states": self.n_states, "n_theta": self.n_theta,
                "nominal_state": list(self.nominal_state), "states": self.states.tolist(),
                "theta_scale": self.theta_scale.tolist(), "theta_offset": self.theta_offset.tolist(),
                "labels": list(self.labels), "recipe": json.loads(json.dumps(self.recipe))}

    @classmethod
    def from_dict(cls, data: dict) -> "Scenarios":
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise ValueError(f"not a scenario set (expected a dict with format {FORMAT!r})")
        names = [f.name for f in fields(cls)]
        missing = [n for n in names if n not in data]
        if missing:
            raise ValueError(f"scenario set lacks {', '.join(missing)}")
        values = {n: data[n] for n in names}
        values["nominal_state"] = tuple(values["nominal_state"])
        values["labels"] = tuple(values["labels"])
        return cls(**values)


def _check_problem_type(problem) -> None:
    if not isinstance(problem, CoDesignProblem):
        raise TypeError(f"scenarios need a mechatron CoDesignProblem (a closed loop to perturb), "
                        f"got {type(problem).__name__}")


def physical_parameter_slices(problem) -> dict:
    """The problem's ``physical_parameter_slices()``: ``{"mass": slice|indices, "inertia": slice|indices,
    "payload": index}`` into its kernel parameters ``theta``; ValueError naming the hook if it has none."""
    hook = getattr(problem, "physical_parameter_slices", None)
    if not callable(hook):
        raise ValueError(f"{type(problem).__name__} has no physical_parameter_slices() hook, so its masses and "
                         f"inertias are unknown; add one returning {{'mass': slice, 'inertia': slice, 'payload': "
                         f"index}} into theta, or use Scenarios.initial_state")
    slices = hook()
    missing = [k for k in ("mass", "inertia", "payload") if k not in slices]
    if missing:
        raise ValueError(f"{type(problem).__name__}.physical_parameter_slices() lacks {', '.join(missing)}")
    return slices


# -- statistics ---------------------------------------------------------------------------------


def check_statistic(statistic) -> tuple[str, float | None]:
    """``("mean", None)``, ``("worst", None)`` or ``("cvar", alpha)`` with 0 < alpha <= 1."""
    if isinstance(statistic, str) and statistic in ("mean", "worst"):
        return statistic, None
    if isinstance(statistic, (tuple, list)) and len(statistic) == 2 and statistic[0] == "cvar":
        alpha = statistic[1]
        if isinstance(alpha, (int, float, np.integer, np.floating)) and not isinstance(alpha, bool) \
                and 0 < alpha <= 1:
            return "cvar", float(alpha)
        raise ValueError(f"statistic ('cvar', alpha) needs 0 < alpha <= 1 (share of worst scenarios), got {alpha!r}")
    raise ValueError(f"unknown statistic {statistic!r}; valid: 'mean', 'worst', ('cvar', alpha) with 0 < alpha <= 1")


def scenario_statistic(values: np.ndarray, keep: np.ndarray, statistic) -> np.ndarray:
    """Statistic over the scenario axis of ``values`` (N, K, m), over entries where ``keep`` (N, K);
    rows with nothing kept get ``FAILED_OBJECTIVE``. Returns (N, m)."""
    kind, alpha = check_statistic(statistic)
    count = keep.sum(axis=1)
    with np.errstate(all="ignore"):
        if kind == "mean":
            out = np.where(keep[:, :, None], values, 0.0).sum(axis=1) / np.maximum(count, 1)[:, None]
        else:
            ordered = -np.sort(-np.where(keep[:, :, None], values, -np.inf), axis=1)  # largest first
            if kind == "worst":
                out = ordered[:, 0]
            else:
                take = np.maximum(1, np.ceil(alpha * count - 1e-12)).astype(int)  # (N,)
                mask = np.arange(values.shape[1])[None, :] < take[:, None]
                out = np.where(mask[:, :, None], ordered, 0.0).sum(axis=1) / take[:, None]
    return np.where(count[:, None] > 0, out, FAILED_OBJECTIVE)


# -- the robust problem ---------------------------------------------------------------------------


@dataclass
class RobustResult(SimulationResult):
    """:class:`SimulationResult` aggregated over K scenarios, plus ``failure_share`` (N,) and
    ``per_scenario``: the problem's own result with every array reshaped to (N, K, ...)."""

    failure_share: np.ndarray | None = None
    per_scenario: SimulationResult | None = None


def _per_scenario(result: SimulationResult, N: int, K: int) -> SimulationResult:
    values = {}
    for f in fields(result):
        v = getattr(result, f.name)
        if f.name == "time" or v is None:
            values[f.name] = v
        elif isinstance(v, dict):
            values[f.name] = {k: np.asarray(a).reshape((N, K) + np.shape(a)[1:]) for k, a in v.items()}
        else:
            values[f.name] = np.asarray(v).reshape((N, K) + np.shape(v)[1:])
    return type(result)(**values)


class RobustProblem(CoDesignProblem):
    """``problem`` judged over ``scenarios`` (see the module docstring); build it with :func:`robust`.

    Attributes other than the evaluation's (e.g. ``physical_parameters``, ``link_shapes``) are
    the nominal problem's. One evaluation of N designs costs N K simulations.
    """

    def __init__(self, problem: CoDesignProblem, scenarios: Scenarios, statistic="mean",
                 max_failure_share: float = 0.0):
        _check_problem_type(problem)
        if not isinstance(scenarios, Scenarios):
            raise TypeError(f"scenarios must be a mechatron.robust.Scenarios, got {type(scenarios).__name__}")
        if len(scenarios) == 0:
            raise ValueError("scenarios: the set is empty; give at least one scenario")
        scenarios.check(problem)
        kind, alpha = check_statistic(statistic)
        if isinstance(max_failure_share, bool) or not isinstance(max_failure_share, (int, float, np.integer,
                                                                                     np.floating)) \
                or not (0.0 <= max_failure_share < 1.0):
            raise ValueError(f"max_failure_share must be a number in [0, 1) (share of scenarios a design may "
                             f"fail in), got {max_failure_share!r}")
        self.nominal = problem
        self.scenarios = scenarios
        self.statistic = (kind, alpha) if kind == "cvar" else kind
        self.max_failure_share = float(max_failure_share)
        self.failure_names = problem.failure_names
        what = f"cvar {alpha:g}" if kind == "cvar" else kind
        labels = [f"{label} ({what} over {len(scenarios)} scenarios)" if len(scenarios) > 1 else label
                  for label in problem.objective_labels]
        super().__init__(xl=problem.xl, xu=problem.xu, variable_names=problem.variable_names,
                         objective_names=problem.objective_names, objective_labels=labels,
                         static_constraint_names=problem.static_constraint_names,
                         static_constraint_scale=problem.static_constraint_scale,
                         closed_loop=problem.closed_loop, settings=problem.settings, executor=None)
        if FAILURE_COLUMN not in self.constraint_names:
            raise ValueError(f"{type(problem).__name__} has no {FAILURE_COLUMN!r} constraint column")
        self._failure_column = self.constraint_names.index(FAILURE_COLUMN)
        self.constraint_names = list(self.constraint_names)
        self.constraint_names[self._failure_column] = "failure_share"

    def __getattr__(self, name):
        nominal = self.__dict__.get("nominal")
        if nominal is None or name.startswith("__"):
            raise AttributeError(name)
        return getattr(nominal, name)

    @property
    def n_scenarios(self) -> int:
        return len(self.scenarios)

    def describe(self) -> dict:
        """The nominal problem's description plus ``robust``: scenarios (exact), statistic, allowance."""
        out = dict(self.nominal.describe()) if callable(getattr(self.nominal, "describe", None)) else {}
        out["robust"] = {"statistic": list(self.statistic) if isinstance(self.statistic, tuple) else self.statistic,
                         "max_failure_share": self.max_failure_share, "n_scenarios": self.n_scenarios,
                         "scenario_recipe": json.loads(json.dumps(self.scenarios.recipe)),
                         "scenario_labels": list(self.scenarios.labels)}  # the arrays: Scenarios.to_dict()
        return out

    def gradients(self, X):
        """Not provided (the nominal problem's would be wrong here): algorithms fall back to finite
        differences."""
        raise NotImplementedError("a robust problem has no exact gradients; use finite differences")

    def _evaluate(self, X, out, *args, **kwargs):
        super()._evaluate(X, out, *args, **kwargs)
        out["simulations"] = np.full(len(X), self.n_scenarios)  # each evaluation costs K simulations

    def simulate(self, X, record: bool = False) -> RobustResult:
        """Evaluate designs ``X`` (N, n_var) over the K scenarios in one batch of N K rows."""
        p, K = self.nominal, self.n_scenarios
        X = p.check_designs(X)
        N = len(X)
        theta, static, box = p.design_terms(X)
        rows, x0 = self.scenarios.apply(np.asarray(theta))
        flat = p.simulate_rows(np.repeat(X, K, axis=0), rows, np.repeat(static, K, axis=0),
                                np.repeat(box, K, axis=0), record, initial_states=x0)
        per = _per_scenario(flat, N, K)
        return self._aggregate(per, N, K, record)

    def _aggregate(self, per: SimulationResult, N: int, K: int, record: bool) -> RobustResult:
        failed = per.status == "failed"  # (N, K)
        n_failed = failed.sum(axis=1)
        share = n_failed / K
        survive = ~failed
        alive = survive.any(axis=1)
        keep = np.where(alive[:, None], survive, True)  # scenarios aggregated: survivors, else all
        allowed = int(math.floor(self.max_failure_share * K + 1e-9))
        excess_count = np.where(alive, np.maximum(0, n_failed - allowed), 0)
        excess_share = np.where(alive, np.maximum(0.0, share - self.max_failure_share), 0.0)

        def largest(a):  # (N, K, ...) -> (N, ...) over the kept scenarios
            k = keep.reshape(keep.shape + (1,) * (a.ndim - 2))
            return np.where(k, a, -np.inf).max(axis=1)

        objectives = scenario_statistic(per.objectives, survive, self.statistic)
        G = largest(per.G)
        failure_term = (share - self.max_failure_share) * FAILED_CONSTRAINT
        # a surviving design keeps its scenarios' largest charge for not being simulable (non-physical, 1)
        G[:, self._failure_column] = np.where(alive, np.maximum(0.0, G[:, self._failure_column]), 0.0) + failure_term
        values = None if per.constraint_values is None else largest(per.constraint_values)
        if values is not None:  # the smooth values behind G (problems.base), aggregated the same way
            values[:, self._failure_column] = failure_term
        violation_count = largest(per.violation_count) + excess_count
        distance = largest(per.constraint_distance) + excess_share
        status = np.where(~alive, "failed", np.where(violation_count > 0, "infeasible", "feasible"))
        failure = np.array([Counter(per.failure[n][keep[n]]).most_common(1)[0][0] for n in range(N)],
                           dtype=object).astype(str)  # the commonest among the aggregated scenarios
        return RobustResult(status=status, failure=failure, objectives=objectives,
                            violation_count=violation_count.astype(int), constraint_distance=distance,
                            max_abs_torque=largest(per.max_abs_torque), G=G,
                            samples=np.where(keep, per.samples, np.iinfo(np.int64).max).min(axis=1),
                            time=self.settings.time if record else None,
                            failure_share=share, per_scenario=per, constraint_values=values)

    def scenario_rows(self, result: RobustResult, i: int = 0) -> list[dict]:
        """Design ``i`` of ``result`` (from :meth:`simulate`) scenario by scenario: K dicts
        ``{"label", "status", "failure", "objectives"}``, objectives (n_obj,) floats, None where
        the scenario failed or the value is not finite (``evaluate --robust``'s table, the
        explorer's card)."""
        per = result.per_scenario
        rows = []
        for k, label in enumerate(self.scenarios.labels):
            failed = per.status[i, k] == "failed"
            rows.append({"label": str(label), "status": str(per.status[i, k]), "failure": str(per.failure[i, k]),
                         "objectives": [None if failed or not np.isfinite(v) else float(v)
                                        for v in per.objectives[i, k]]})
        return rows

    def simulate_theta(self, theta, record: bool = False) -> RobustResult:
        """Kernel parameter vectors (N, n_theta) over the scenarios (box and static terms not evaluated)."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        rows, x0 = self.scenarios.apply(theta)
        flat = self.nominal.simulate_theta(rows, record, initial_states=x0)
        return self._aggregate(_per_scenario(flat, len(theta), self.n_scenarios), len(theta), self.n_scenarios,
                               record)

    def simulate_physical(self, *args, **kwargs) -> RobustResult:
        """The nominal problem's ``simulate_physical`` (physical parameters, bypassing the geometry),
        over the scenarios."""
        method = getattr(type(self.nominal), "simulate_physical", None)
        if method is None:
            raise AttributeError(f"{type(self.nominal).__name__} has no simulate_physical")
        return method(self, *args, **kwargs)  # it packs theta and calls self.simulate_theta


def robust(problem: CoDesignProblem, scenarios: Scenarios, statistic="mean",
           max_failure_share: float = 0.0) -> RobustProblem:
    """``problem`` over ``scenarios``: objectives the ``statistic`` ("mean", "worst" or ("cvar",
    alpha)) over the scenarios, constraints in every scenario, at most ``max_failure_share`` of
    them failed (a constraint). Any pymoo algorithm and ours run the result."""
    return RobustProblem(problem, scenarios, statistic, max_failure_share)


# -- specifications (command line, run files) -------------------------------------------------------


def parse_scenarios(problem, spec: str, seed: int = 0) -> Scenarios:
    """Scenarios from a text ``spec``: terms joined by ``*`` (product, binds first) and ``+`` (union).

    Terms: ``nominal``; ``initial-state:K:SPREAD[:box|table5]``; ``parameters:K:SPREAD[:PAYLOAD_KG]``.
    The j-th random term (left to right) is drawn with seed ``seed + j``.
    """
    if not isinstance(spec, str) or not spec.strip():
        raise ValueError("robust: give a scenario spec, e.g. 'initial-state:20:0.1' or "
                         "'initial-state:5:0.1*parameters:4:0.1'")
    counter = iter(range(10 ** 6))
    union = None
    for part in spec.split("+"):
        product = None
        for term in part.split("*"):
            s = _parse_term(problem, term.strip(), seed + next(counter))
            product = s if product is None else product * s
        union = product if union is None else union + product
    return union


def _parse_term(problem, term: str, seed: int) -> Scenarios:
    fields_ = term.split(":")
    kind = fields_[0]
    usage = ("valid terms: nominal, initial-state:K:SPREAD[:box|table5], parameters:K:SPREAD[:PAYLOAD_KG], "
             "joined by * (product) or + (union)")
    if kind == "nominal" and len(fields_) == 1:
        return Scenarios.nominal(problem)
    if kind not in ("initial-state", "parameters") or len(fields_) not in (3, 4):
        raise ValueError(f"robust: cannot read scenario term {term!r}; {usage}")
    try:
        n, spread = int(fields_[1]), float(fields_[2])
    except ValueError:
        raise ValueError(f"robust: in {term!r}, K must be an integer and SPREAD a number; {usage}") from None
    if kind == "initial-state":
        scheme = fields_[3] if len(fields_) == 4 else "box"
        return Scenarios.initial_state(problem, n, spread, seed, scheme=scheme)
    try:
        payload = float(fields_[3]) if len(fields_) == 4 else 0.0
    except ValueError:
        raise ValueError(f"robust: in {term!r}, PAYLOAD_KG must be a number; {usage}") from None
    return Scenarios.parameters(problem, n, spread, seed, payload=payload)


def parse_statistic(text: str):
    """``mean``, ``worst`` or ``cvar:ALPHA`` -> a statistic for :func:`robust`."""
    if text.startswith("cvar:"):
        try:
            alpha = float(text[5:])
        except ValueError:
            raise ValueError(f"robust statistic: cannot read alpha in {text!r}; valid: mean, worst, "
                             f"cvar:ALPHA (0 < ALPHA <= 1)") from None
        return check_statistic(("cvar", alpha))
    if text in ("mean", "worst"):
        return text
    raise ValueError(f"unknown robust statistic {text!r}; valid: mean, worst, cvar:ALPHA (0 < ALPHA <= 1)")
