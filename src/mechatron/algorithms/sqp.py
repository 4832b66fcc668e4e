"""The hybrid's fine search (:mod:`mechatron.algorithms.hybrid`, its module docstring): batched
evaluations with derivatives on any pymoo problem, and the SQP's view of the problem (cached
points, finite values, forward differences, the best design seen)."""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from mechatron.algorithms.dominance import FAILED, Evaluation, best_index

FAILURE_VALUE = 1e10
"""J and every constraint of a failed design met by the SQP; values are clipped to +-FAILURE_VALUE."""


@dataclass
class Derivatives:
    """One batched evaluation with derivatives (pymoo's convention; batch axis first).

    F (N, n_obj), G (N, n_ieq), H (N, n_eq); dF (N, n_obj, n_var), dG (N, n_ieq, n_var),
    dH (N, n_eq, n_var), inf where the problem gave none; simulations (N,) int spent per row;
    provided: whether the problem gave derivatives (None: undecided, every row failed).
    """

    evaluation: Evaluation
    F: np.ndarray
    G: np.ndarray
    H: np.ndarray
    dF: np.ndarray | None
    dG: np.ndarray | None
    dH: np.ndarray | None
    simulations: np.ndarray
    provided: bool | None


def evaluate_with_gradients(problem, X, gradients: bool = True) -> Derivatives:
    """Evaluate ``X`` (N, n_var) on any pymoo problem, with ``dF``/``dG``/``dH`` if ``gradients``."""
    from mechatron.problems.base import CoDesignProblem

    X = np.atleast_2d(np.asarray(X, dtype=float))
    n_ieq, n_eq = int(getattr(problem, "n_ieq_constr", 0)), int(getattr(problem, "n_eq_constr", 0))
    ranked = isinstance(problem, CoDesignProblem)
    g, dg = ("constraint_values", "dconstraint_values") if ranked else ("G", "dG")  # a co-design G is a ranking code
    keys = ["F"] + ([g] if n_ieq else []) + (["H"] if n_eq else [])
    if gradients:
        keys += ["dF"] + ([dg] if n_ieq else []) + (["dH"] if n_eq else []) + ["simulations"]
    if ranked:
        keys += ["violation_count", "constraint_distance", "tier"]
    out = problem.evaluate(X, return_values_of=keys, return_as_dictionary=True)
    n = len(X)
    F = np.asarray(out["F"], dtype=float).reshape(n, -1)
    G = np.asarray(out.get(g, np.zeros((n, 0))), dtype=float).reshape(n, n_ieq)
    H = np.asarray(out.get("H", np.zeros((n, 0))), dtype=float).reshape(n, n_eq)
    if ranked:
        evaluation = Evaluation(F, np.asarray(out["violation_count"]).astype(int),
                                np.asarray(out["constraint_distance"], dtype=float),
                                np.asarray(out["tier"]).astype(int))
    else:
        evaluation = Evaluation.from_constraints(F, G, H)
    simulations = np.ones(n, dtype=int)
    dF = dG = dH = None
    provided = None
    if gradients:
        dF = np.asarray(out["dF"], dtype=float).reshape(n, F.shape[1], X.shape[1])
        dG = np.asarray(out.get(dg, np.zeros((n, 0, X.shape[1]))), dtype=float)
        if dG.size != n * n_ieq * X.shape[1]:  # not provided (pymoo fills only its own keys, with inf)
            dG = np.full((n, n_ieq, X.shape[1]), np.inf)
        dG = dG.reshape(n, n_ieq, X.shape[1])
        dH = np.asarray(out.get("dH", np.zeros((n, 0, X.shape[1]))), dtype=float).reshape(n, n_eq, X.shape[1])
        completed = evaluation.tier != FAILED
        if completed.any():  # pymoo fills what the problem did not set with inf
            provided = not np.all(np.isinf(dF[completed]))
        spent = np.asarray(out["simulations"], dtype=float).reshape(n)
        if np.all(np.isfinite(spent)):
            simulations = np.maximum(1, np.rint(spent)).astype(int)
    return Derivatives(evaluation, F, G, H, dF, dG, dH, simulations, provided)


class _FineSearch:
    """The SQP's view of the problem: cached evaluations by ``x``, finite values, counts, best seen."""

    def __init__(self, problem, config, start_x, start_eval: Evaluation, count):  # config: a HybridConfig
        self.problem, self.config, self.count = problem, config, count
        self.xl, self.xu = np.asarray(problem.xl, dtype=float), np.asarray(problem.xu, dtype=float)
        self.cache: dict[bytes, dict] = {}
        self.gradients: bool | None = None  # does the problem provide derivatives?
        self.fd_evaluations = 0
        self.evaluations = 0
        self.best_x, self.best_eval = np.array(start_x, dtype=float), start_eval
        self.callback_error: BaseException | None = None

    def _consider(self, X, evaluation: Evaluation) -> None:
        both = Evaluation.concatenate([self.best_eval, evaluation])
        k = best_index(both)
        if k > 0:
            self.best_x, self.best_eval = np.array(X[k - 1], dtype=float), evaluation.take([k - 1])

    def _spend(self, d: Derivatives) -> None:
        self.evaluations += int(d.simulations.sum())
        self.count(d)

    @staticmethod
    def _safe(values, failed: bool):
        if failed:
            return np.full(np.shape(values), FAILURE_VALUE)
        return np.clip(np.nan_to_num(values, nan=FAILURE_VALUE, posinf=FAILURE_VALUE, neginf=-FAILURE_VALUE),
                       -FAILURE_VALUE, FAILURE_VALUE)

    def point(self, x, need_gradient: bool) -> dict:
        x = np.asarray(x, dtype=float)
        key = x.tobytes()
        record = self.cache.get(key)
        if record is None:
            d = evaluate_with_gradients(self.problem, x[None], gradients=self.gradients is not False)
            self._spend(d)
            if d.provided is not None and self.gradients is None:
                self.gradients = d.provided
            failed = bool(d.evaluation.tier[0] == FAILED)
            G = self._safe(d.G[0], failed) + (0.0 if failed else self.config.sqp_margin)  # aim inside
            record = {"failed": failed, "f": float(self._safe(d.F[0, 0], failed)), "G": G,
                      "H": self._safe(d.H[0], failed), "grad": None}
            if d.dF is not None and d.provided:
                record["grad"] = self._gradients(failed, d.dF[0, :1], d.dG[0], d.dH[0])
            self._consider(x[None], d.evaluation)
            self.cache[key] = record
        if need_gradient and record["grad"] is None:
            record["grad"] = self._finite_differences(x, record)
        return record

    def _gradients(self, failed: bool, dF, dG, dH) -> dict:
        def safe(d):
            if failed:
                return np.zeros(np.shape(d))
            return np.clip(np.nan_to_num(d, nan=0.0, posinf=0.0, neginf=0.0), -FAILURE_VALUE, FAILURE_VALUE)

        return {"f": safe(dF[0]), "G": safe(dG), "H": safe(dH)}

    def _finite_differences(self, x, record) -> dict:
        """Forward differences, stepping backward where ``x + h`` leaves the box; one batch of n_var."""
        n = len(x)
        if record["failed"]:  # nothing to difference
            return self._gradients(True, np.zeros((1, n)), np.zeros((len(record["G"]), n)),
                                   np.zeros((len(record["H"]), n)))
        h = self.config.fd_step * np.maximum(1.0, np.abs(x))
        h = np.where(x + h > self.xu, -h, h)
        X = x[None, :] + np.diag(h)
        d = evaluate_with_gradients(self.problem, X, gradients=False)
        self._spend(d)
        self.fd_evaluations += n
        self._consider(X, d.evaluation)
        ok = (d.evaluation.tier != FAILED)[:, None]  # a failed neighbour: that partial derivative is 0
        f = np.where(ok[:, 0], (self._safe(d.F[:, 0], False) - record["f"]) / h, 0.0)
        G = np.where(ok, (self._safe(d.G, False) + self.config.sqp_margin - record["G"]) / h[:, None], 0.0).T
        H = np.where(ok, (self._safe(d.H, False) - record["H"]) / h[:, None], 0.0).T
        return self._gradients(False, f[None], G, H)

    def _guard(self, function):
        def wrapped(x):
            try:
                return function(x)
            except BaseException as error:
                self.callback_error = error
                raise

        return wrapped

    def run(self) -> dict:
        from scipy.optimize import BFGS, Bounds, NonlinearConstraint, minimize

        c = self.config
        # "box": the SQP works on z = (x - xl) / (xu - xl) in [0, 1] (gradients times the span)
        span = np.where(self.xu > self.xl, self.xu - self.xl, 1.0) if c.sqp_scaling == "box" else np.ones_like(self.xl)
        origin = self.xl if c.sqp_scaling == "box" else np.zeros_like(self.xl)

        def at(z):
            return np.clip(origin + span * np.asarray(z, dtype=float), self.xl, self.xu)

        def value(key):
            return self._guard(lambda z: self.point(at(z), False)[key])

        def derivative(key, sign=1.0):
            return self._guard(lambda z: sign * self.point(at(z), True)["grad"][key] * span)

        z0 = (np.clip(self.best_x, self.xl, self.xu) - origin) / span
        fun, jac = value("f"), derivative("f")
        bounds = Bounds((self.xl - origin) / span, (self.xu - origin) / span)
        n_ieq, n_eq = int(getattr(self.problem, "n_ieq_constr", 0)), int(getattr(self.problem, "n_eq_constr", 0))
        if c.sqp_method == "SLSQP":  # scipy's convention: c(x) >= 0
            constraints = []
            if n_ieq:
                negative = value("G")
                constraints.append({"type": "ineq", "fun": lambda z: -negative(z), "jac": derivative("G", -1.0)})
            if n_eq:
                constraints.append({"type": "eq", "fun": value("H"), "jac": derivative("H")})
            options = {"maxiter": c.sqp_max_iter, "ftol": c.sqp_tol}
            kwargs = {}
        else:
            constraints = []
            if n_ieq:
                constraints.append(NonlinearConstraint(value("G"), -np.inf, 0.0, jac=derivative("G"), hess=BFGS()))
            if n_eq:
                constraints.append(NonlinearConstraint(value("H"), 0.0, 0.0, jac=derivative("H"), hess=BFGS()))
            options = {"maxiter": c.sqp_max_iter, "gtol": c.sqp_tol, "xtol": c.sqp_tol}
            kwargs = {"hess": BFGS()}
            bounds = Bounds(bounds.lb, bounds.ub, keep_feasible=True)
        iterations, message, success = 0, "", False
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")  # scipy's remarks are kept in the message instead
                res = minimize(fun, z0, jac=jac, method=c.sqp_method, bounds=bounds, constraints=constraints,
                               options=options, **kwargs)
            iterations, message, success = int(res.nit), str(res.message), bool(res.success)
        except Exception as error:
            if error is self.callback_error:
                raise  # the problem itself failed: not an SQP outcome
            message = f"SQP stopped: {type(error).__name__}: {error}"
        return {"iterations": iterations, "message": message, "success": success,
                "gradients": "problem" if self.gradients else "finite differences",
                "fd_evaluations": self.fd_evaluations, "evaluations": self.evaluations,
                "distinct_points": len(self.cache)}
