"""A machine from its Lagrangian: symbolic equations of motion, numpy methods, the generated loop.

:class:`LagrangianModel` takes SymPy symbols and expressions (coordinates ``q`` (n,), velocities
``dq`` (n,), plant parameters ``p`` (n_p,), kinetic energy ``T(q, dq)``, potential energy
``V(q)``, controlled outputs ``y(q)`` (n_y,), input matrix ``B(q)`` (n, m)) and derives

    M(q) ddq + C(q, dq) dq + G(q) = B(q) u - diag(b) dq          (b: optional viscous friction)

with ``M = d^2 T / d dq^2``, ``C dq = (d(M dq)/dq) dq - dT/dq`` (the Christoffel form),
``G = dV/dq``, the output Jacobian ``Jy = dy/dq`` and ``dy = Jy dq``. Every model error is
reported when the model is built, naming the expression. Its numpy methods evaluate the
derived expressions directly (``sympy.lambdify``); :meth:`LagrangianModel.closed_loop` returns a
:class:`mechatron.simulation.ClosedLoop` whose plant parts (and their lane twins) are numba
source generated from them (:mod:`mechatron.modeling.codegen`).

The kernel parameter vector is ``theta = [p (n_p), gains (n_gains)]``: the plant parameters in
the order of ``parameters``, the controller's gains last (the library's convention);
:meth:`LagrangianModel.pack_parameters` builds it by name, so a design map cannot put them in
the wrong order.
"""

from __future__ import annotations

import keyword

import numpy as np
import sympy as sp

MAX_COORDINATES = 12
"""Largest number of coordinates the generated (unrolled) solve accepts."""


class ModelError(ValueError):
    """A model that cannot be built (the message names the expression and what is wrong)."""


def _symbols(name: str, values, *, allow_empty: bool = False) -> list[sp.Symbol]:
    values = list(values) if values is not None else []
    if not values and not allow_empty:
        raise ModelError(f"{name} must be a non-empty list of sympy Symbols")
    for v in values:
        if not isinstance(v, sp.Symbol):
            raise ModelError(f"{name} must hold sympy Symbols, got {v!r} ({type(v).__name__})")
    names = [v.name for v in values]
    duplicated = sorted({n for n in names if names.count(n) > 1})
    if duplicated:
        raise ModelError(f"{name} repeats symbol(s) {', '.join(duplicated)}")
    return values


def _expression(name: str, value) -> sp.Expr:
    try:
        expr = sp.sympify(value)
    except (sp.SympifyError, TypeError) as error:
        raise ModelError(f"{name} must be a sympy expression, got {value!r}: {error}") from None
    if not isinstance(expr, sp.Expr):
        raise ModelError(f"{name} must be a scalar sympy expression, got {type(expr).__name__} {expr}")
    return expr


def _identifier(name: str, taken: set) -> str:
    """A Python identifier for a symbol name, unique among ``taken``."""
    base = "".join(ch if ch.isalnum() or ch == "_" else "_" for ch in name) or "s"
    base = base if not base[0].isdigit() and not keyword.iskeyword(base) else f"s_{base}"
    out, k = base, 1
    while out in taken:
        out, k = f"{base}_{k}", k + 1
    taken.add(out)
    return out


class LagrangianModel:
    """Equations of motion of a machine from its kinetic and potential energy (module docstring).

    Parameters
    ----------
    coordinates, velocities : lists of n distinct sympy Symbols (q_i, dq_i)
    parameters : the plant's parameters, in ``theta`` order (the gains follow them)
    kinetic_energy : T(q, dq, p), a quadratic form in the velocities (J)
    potential_energy : V(q, p) (J)
    outputs : controlled outputs y_i(q, p) (n_y,)
    input_matrix : B(q, p) (n, m), generalised forces ``B u``; None: B = I (every coordinate actuated)
    viscous_friction : None, or n expressions b_i(p) >= 0: generalised force ``-b_i dq_i``
    """

    def __init__(self, *, coordinates, velocities, parameters, kinetic_energy, potential_energy, outputs,
                 input_matrix=None, viscous_friction=None):
        q = _symbols("coordinates", coordinates)
        dq = _symbols("velocities", velocities)
        p = _symbols("parameters", parameters, allow_empty=True)
        if len(q) != len(dq):
            raise ModelError(f"velocities must have one symbol per coordinate ({len(q)}), got {len(dq)}")
        if len(q) > MAX_COORDINATES:
            raise ModelError(f"at most {MAX_COORDINATES} coordinates are supported, got {len(q)}")
        names = [s.name for s in q + dq + p]
        shared = sorted({n for n in names if names.count(n) > 1})
        if shared:
            raise ModelError(f"symbol(s) {', '.join(shared)} appear in more than one of coordinates, velocities, "
                             f"parameters")
        self.coordinates, self.velocities, self.parameters = q, dq, p
        n = len(q)
        known = set(q) | set(dq) | set(p)
        T = _expression("kinetic_energy", kinetic_energy)
        V = _expression("potential_energy", potential_energy)
        self._check_symbols("kinetic_energy", T, known)
        self._check_symbols("potential_energy", V, known, without=dq, without_what="velocities")
        outputs = list(outputs) if outputs is not None else []
        if not outputs:
            raise ModelError("outputs must be a non-empty list of expressions y_i(q)")
        y = [_expression(f"outputs[{i}]", v) for i, v in enumerate(outputs)]
        for i, expr in enumerate(y):
            self._check_symbols(f"outputs[{i}]", expr, known, without=dq, without_what="velocities")
        if input_matrix is None:
            B = sp.eye(n)
        else:
            try:
                B = sp.Matrix(input_matrix)
            except (TypeError, ValueError) as error:
                raise ModelError(f"input_matrix must be an (n, m) = ({n}, m) matrix, got {input_matrix!r}: "
                                 f"{error}") from None
            if B.rows != n or B.cols < 1:
                raise ModelError(f"input_matrix must have shape ({n}, m): one row per coordinate and m >= 1 input "
                                 f"columns, got shape {B.shape}")
            for (i, j), expr in np.ndenumerate(np.array(B.tolist(), dtype=object)):
                self._check_symbols(f"input_matrix[{i}, {j}]", _expression(f"input_matrix[{i}, {j}]", expr), known,
                                    without=dq, without_what="velocities")
        if viscous_friction is None:
            friction = [sp.Integer(0)] * n
        else:
            friction = list(viscous_friction)
            if len(friction) != n:
                raise ModelError(f"viscous_friction must have one coefficient per coordinate ({n}), got "
                                 f"{len(friction)}")
            friction = [_expression(f"viscous_friction[{i}]", b) for i, b in enumerate(friction)]
            for i, b in enumerate(friction):
                self._check_symbols(f"viscous_friction[{i}]", b, known, without=q + dq,
                                    without_what="coordinates or velocities")

        # T as a polynomial in the velocities: every term of degree 2, M_ij from its coefficients
        try:
            quadratic = sp.Poly(sp.expand(T), *dq)
        except sp.PolynomialError:
            raise ModelError(f"kinetic_energy is not quadratic in the velocities (not a polynomial in "
                             f"{', '.join(s.name for s in dq)}): T = {T}") from None
        M = sp.zeros(n, n)
        for monom, coeff in quadratic.terms():
            if sum(monom) != 2:
                term = coeff * sp.Mul(*[v ** k for v, k in zip(dq, monom)])
                raise ModelError(f"kinetic_energy is not quadratic in the velocities: its term {term} has degree "
                                 f"{sum(monom)} in {', '.join(s.name for s in dq)} (T = {T})")
            i, j = [k for k, e in enumerate(monom) for _ in range(e)]
            if i == j:
                M[i, i] = 2 * coeff  # T holds M_ii dq_i^2 / 2
            else:
                M[i, j] = M[j, i] = coeff  # and M_ij dq_i dq_j once for i < j
        dqv = sp.Matrix(dq)
        momentum = M * dqv
        coriolis = momentum.jacobian(q) * dqv - sp.Matrix([sp.diff(T, s) for s in q])
        G = sp.Matrix([sp.diff(V, s) for s in q])
        self.kinetic_energy, self.potential_energy = T, V
        self.mass_matrix_expr = M
        self.coriolis_expr = coriolis  # C(q, dq) dq (n,)
        self.gravity_expr = G
        self.input_matrix_expr = B
        self.friction_expr = friction
        self.outputs_expr = sp.Matrix(y)
        self.output_jacobian_expr = self.outputs_expr.jacobian(q)
        self.n_coordinates, self.n_outputs, self.n_inputs = n, len(y), B.cols
        self.n_plant_parameters = len(p)
        taken: set = set()
        self.parameter_names = [s.name for s in p]
        self._identifiers = {s: _identifier(s.name, taken) for s in q + dq + p}
        self._generated: dict = {}
        self._lambdified: dict | None = None

    @property
    def _numeric(self) -> dict:
        """The derived expressions as numpy functions (``sympy.lambdify``), made at first use."""
        if self._lambdified is None:
            p, q, dq = self.parameters, self.coordinates, self.velocities
            bias = self.coriolis_expr + self.gravity_expr + sp.Matrix([b * v for b, v in zip(self.friction_expr, dq)])
            self._lambdified = {
                "M": sp.lambdify((p, q), self.mass_matrix_expr, modules="numpy", cse=True),
                "h": sp.lambdify((p, q, dq), bias, modules="numpy", cse=True),
                "B": sp.lambdify((p, q), self.input_matrix_expr, modules="numpy", cse=True),
                "y": sp.lambdify((p, q), self.outputs_expr, modules="numpy", cse=True),
                "Jy": sp.lambdify((p, q), self.output_jacobian_expr, modules="numpy", cse=True),
                "E": sp.lambdify((p, q, dq), self.kinetic_energy + self.potential_energy, modules="numpy", cse=True),
            }
        return self._lambdified

    @staticmethod
    def _check_symbols(name, expr, known, without=(), without_what=""):
        unknown = sorted(s.name for s in expr.free_symbols - set(known))
        if unknown:
            raise ModelError(f"{name} = {expr} uses symbol(s) {', '.join(unknown)} that are in none of coordinates, "
                             f"velocities, parameters")
        banned = sorted(s.name for s in expr.free_symbols & set(without))
        if banned:
            raise ModelError(f"{name} = {expr} must not depend on the {without_what}, but depends on "
                             f"{', '.join(banned)}")

    # -- parameters -----------------------------------------------------------------------
    def pack_parameters(self, values: dict, gains=None) -> np.ndarray:
        """``theta`` (N, n_p + n_gains) from plant parameters by name (each a scalar or (N,)) and the
        gains (N, n_gains) or (n_gains,) last; ValueError naming a missing or unknown parameter."""
        missing = [n for n in self.parameter_names if n not in values]
        unknown = sorted(set(values) - set(self.parameter_names))
        if missing or unknown:
            raise ValueError("parameters must be exactly " + ", ".join(self.parameter_names)
                             + (f"; missing {', '.join(missing)}" if missing else "")
                             + (f"; unknown {', '.join(unknown)}" if unknown else ""))
        columns = [np.atleast_1d(np.asarray(values[n])) for n in self.parameter_names]
        if gains is not None:
            gains = np.atleast_2d(np.asarray(gains))
            columns += [gains[:, k] for k in range(gains.shape[1])]
        n = max((len(c) for c in columns), default=1)
        dtype = complex if any(np.iscomplexobj(c) for c in columns) else float
        return np.ascontiguousarray(np.column_stack([np.broadcast_to(c, (n,)) for c in columns]).astype(dtype))

    def _plant(self, theta) -> list:
        theta = np.asarray(theta)
        if theta.ndim != 1 or theta.size < self.n_plant_parameters:
            raise ValueError(f"theta must be 1-d with at least {self.n_plant_parameters} entries (the parameters "
                             f"{', '.join(self.parameter_names)}, then any gains), got shape {theta.shape}")
        return list(theta[: self.n_plant_parameters])

    def _state(self, name, value) -> list:
        value = np.asarray(value)
        if value.shape != (self.n_coordinates,):
            raise ValueError(f"{name} must have shape ({self.n_coordinates},), got {value.shape}")
        return list(value)

    # -- numpy evaluation (the derived expressions, not the generated code) ------------------
    def mass_matrix(self, theta, q) -> np.ndarray:
        """M(q) (n, n) of one design ``theta`` (n_p or more entries)."""
        return np.asarray(self._numeric["M"](self._plant(theta), self._state("q", q)),
                          dtype=np.result_type(np.asarray(q), np.asarray(theta), 0.0))

    def bias_forces(self, theta, q, dq) -> np.ndarray:
        """``C(q, dq) dq + G(q) + diag(b) dq`` (n,)."""
        return np.asarray(self._numeric["h"](self._plant(theta), self._state("q", q), self._state("dq", dq)),
                          dtype=np.result_type(np.asarray(q), np.asarray(dq), np.asarray(theta), 0.0)).reshape(-1)

    def input_matrix(self, theta, q) -> np.ndarray:
        """B(q) (n, m)."""
        return np.asarray(self._numeric["B"](self._plant(theta), self._state("q", q)), dtype=float).reshape(
            self.n_coordinates, self.n_inputs)

    def forward_dynamics(self, theta, q, dq, u) -> np.ndarray:
        """``ddq`` (n,) solving ``M ddq = B u - C dq - G - b dq``; all NaN where M is not positive
        definite (a failed evaluation, not an exception)."""
        u = np.asarray(u, dtype=float)
        if u.shape != (self.n_inputs,):
            raise ValueError(f"u must have shape ({self.n_inputs},) (the input matrix's columns), got {u.shape}")
        M = self.mass_matrix(theta, q)
        rhs = self.input_matrix(theta, q) @ u - self.bias_forces(theta, q, dq)
        try:
            factor = np.linalg.cholesky(M)
        except np.linalg.LinAlgError:
            return np.full(self.n_coordinates, np.nan)
        return np.linalg.solve(factor.T, np.linalg.solve(factor, rhs))

    def output(self, theta, q) -> np.ndarray:
        """y(q) (n_y,)."""
        return np.asarray(self._numeric["y"](self._plant(theta), self._state("q", q)), dtype=float).reshape(-1)

    def output_jacobian(self, theta, q) -> np.ndarray:
        """dy/dq (n_y, n)."""
        return np.asarray(self._numeric["Jy"](self._plant(theta), self._state("q", q)), dtype=float).reshape(
            self.n_outputs, self.n_coordinates)

    def energy(self, theta, q, dq) -> float:
        """T + V (J)."""
        return float(self._numeric["E"](self._plant(theta), self._state("q", q), self._state("dq", dq)))

    # -- the generated closed loop ------------------------------------------------------------
    def generated(self, n_gains: int):
        """The generated numba module of this model for ``theta`` of n_p + ``n_gains`` entries
        (:func:`mechatron.modeling.codegen.generate`), cached per process and on disk."""
        if n_gains not in self._generated:
            from mechatron.modeling.codegen import generate

            self._generated[n_gains] = generate(self, n_gains)
        return self._generated[n_gains]

    def closed_loop(self, *, reference, control, running_cost, n_costs: int, n_gains: int | None = None,
                    reference_is_time_only: bool = False, lane_control=None, lane_running_cost=None,
                    lanes: int = 16):
        """A :class:`mechatron.simulation.ClosedLoop` with this model's generated output and dynamics.

        ``reference``, ``control``, ``running_cost``: numba parts in the simulator's convention
        (``running_cost`` receives the work vector, whose first n_p + n_gains entries are theta);
        ``n_gains``: the controller's gains at the end of theta (default 3 per output, the PID
        laws). With ``reference_is_time_only=True`` (the reference ignores theta) and lane twins
        of the control and running cost (found for the library's PID laws and tracking cost, or
        given as ``lane_control``, ``lane_running_cost``) the loop has the lane kernel, ``lanes``
        designs at a time; else it runs one design at a time.
        """
        from mechatron.controllers import (joint_pid, joint_pid_lanes, operational_space_pid,
                                           operational_space_pid_lanes, summed_pid, summed_pid_lanes)
        from mechatron.simulation import (ClosedLoop, LaneParts, tracking_and_effort_cost,
                                          tracking_and_effort_cost_lanes)

        n_gains = 3 * self.n_outputs if n_gains is None else n_gains
        if not (isinstance(n_gains, int) and n_gains >= 0):
            raise ValueError(f"n_gains must be an integer >= 0, got {n_gains!r}")
        if not (isinstance(n_costs, int) and n_costs >= 1):
            raise ValueError(f"n_costs must be an integer >= 1, got {n_costs!r}")
        module = self.generated(n_gains)
        twins = {joint_pid: joint_pid_lanes, operational_space_pid: operational_space_pid_lanes,
                 summed_pid: summed_pid_lanes, tracking_and_effort_cost: tracking_and_effort_cost_lanes}
        lane_control = lane_control or twins.get(control)
        lane_running_cost = lane_running_cost or twins.get(running_cost)
        use_lanes = bool(lanes) and reference_is_time_only and lane_control is not None and \
            lane_running_cost is not None
        return ClosedLoop(
            reference=reference, output=module.output, control=control, dynamics=module.dynamics,
            running_cost=running_cost, n_joints=self.n_coordinates, n_outputs=self.n_outputs,
            n_inputs=self.n_inputs, n_costs=n_costs, n_parameters=self.n_plant_parameters + n_gains,
            reference_is_time_only=reference_is_time_only, prepare=module.prepare, n_work=module.N_WORK,
            lanes=lanes if use_lanes else 0,
            lane_parts=LaneParts(module.output_lanes, lane_control, module.dynamics_lanes, lane_running_cost)
            if use_lanes else None,
            lane_limit=module.LANE_LIMIT)
