"""Seed 001 study case: the 5R parallel robot with joint-space PID (51 variables).

Design vector (SPEC 5 order): ``a1..a5``, then the shape ``b, c, d, e, f, g, h, i, j, k`` of
links 1-4 (``b1..b4, c1..c4, ...``), then ``kp1, ki1, kd1, kp2, ki2, kd2``. Task: the circle
of radius 0.1 m about (0.15, 0.30) m with ``s(t) = phase + omega t`` (default ``pi t / 2``
from the point (0.25, 0.30), the SPEC reconstruction), tracked in joint space through the
inverse kinematics; RK4, 5 ms, 5 s; ``x(0) = [1.7453, 0, 0, 0, 0, 0]``.

Indices: ``J1 = int e1^2 dt``, ``J2 = int e2^2 dt`` (rad^2 s, eq. 15) and
``J3 = -(2 / tf) int sqrt(det A) / tr A dt`` (eq. 16, in [-1, 0]), each integral a sum of
``integrand(t_k) dt``: ``index_samples="paper"`` (default) over ``k = 0 .. n`` (``n = tf / dt``,
``n + 1`` samples: Fig. 4's evaluation loop "For k = 0 to n"), ``index_samples="n"`` over
``k = 0 .. n - 1`` (the left Riemann sum; the setting of runs recorded before the option). Two forms:

- ``form="weighted-sum"`` (default, the paper): one objective ``J = w1 J1 + w2 J2 + w3 J3``
  (unit weights, Table 5);
- ``form="multi-objective"``: ``[J1 + J2, J3]``, for MOEED, MODE or any pymoo algorithm.

Constraints: ``|u_j| <= 5 N m`` (21), the box, the dependent bounds of ``h, i, j, k`` and the
five Grashof conditions (18) as static constraints. A kinematic singularity or a loop that
cannot close (section 2.7) and a reference out of reach are *failed* designs.

Gradients: :meth:`FiveBar.gradients` gives exact derivatives of the objectives and of every
constraint with respect to all 51 variables, by forward sensitivities in real arithmetic (one
run per design, :mod:`mechatron.plants.five_bar_sensitivity`; ``gradient="sensitivity"``, the
default) or by the complex step (``gradient="complex-step"``: the geometry and the simulation
kernel are complex-safe; the oracle, and the setting of runs recorded before the option), so
``problem.evaluate(X, return_values_of=["F", "dF", "G", "dG"])`` works in pymoo's convention.

Variants: ``"as-printed"`` is Table 1 as printed (whose ``a`` bounds make Grashof
unsatisfiable); ``"corrected"`` (default) applies :data:`CORRECTIONS`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from mechatron.controllers import joint_pid_dead_zone, pid_gain_names
from mechatron.geometry import ALUMINIUM_DENSITY, LinkShape, five_bar_lumped_masses, inertial_parameters
from mechatron.lane_width import lane_choice
from mechatron.plants import five_bar as plant
from mechatron.plants import five_bar_lanes as lane_plant
from mechatron.problems.base import CoDesignProblem, SimulationResult
from mechatron.problems.kernels import CURRENT_KERNELS, check_kernel
from mechatron.references import planar_path
from mechatron.simulation import (COMPLETED, DYNAMICS_FAILED, FAILURE_NAMES, ClosedLoop, LaneParts,
                                  SimulationSettings)

SHAPE_FIELDS = ("b", "c", "d", "e", "f", "g", "h", "i", "j", "k")
N_LINKS = 4
VARIABLE_NAMES = ([f"a{l}" for l in range(1, 6)] + [f"{p}{l}" for p in SHAPE_FIELDS for l in range(1, 5)]
                  + pid_gain_names(2))
N_VAR = len(VARIABLE_NAMES)  # 51
INITIAL_STATE = (1.7453, 0.0, 0.0, 0.0, 0.0, 0.0)
TORQUE_LIMIT = 5.0  # N m
VARIANTS = ("corrected", "as-printed")
FORMS = ("weighted-sum", "multi-objective")
COMPLEX_STEP = 1e-30
GRASHOF_NAMES = ["a5 + a1 + a2 - a3 - a4 <= 0", "a1 + a2 - a3 <= 0", "a1 + a2 - a4 <= 0", "a4 - a5 <= 0",
                 "a3 - a5 <= 0"]

# (variable, printed bound, corrected bound, reason)
CORRECTIONS = [
    *[(f"a{l} lower", 0.35, 0.035,
       "with every a >= 0.35 the Grashof conditions (a1 + a2 < a3 <= a5 <= 0.5) cannot hold, and the "
       "published optimum has a1 = 0.1361 (Table 3)") for l in range(1, 6)],
]
GAIN_BOUNDS = (0.0, 200.0, 0.0, 200.0, 0.0, 5.0)  # kp lo, hi, ki lo, hi, kd lo, hi (not printed; SPEC 5)


def bounds(variant: str = "corrected") -> tuple[np.ndarray, np.ndarray]:
    """Box bounds ``(xl, xu)`` (51,); dependent rows (h..k) get their largest possible value."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    a_lo = 0.035 if variant == "corrected" else 0.35
    rows = {"b": ([0.01905] * 2 + [0.015] * 2, [0.3] * 4), "c": ([0.0381] * 2 + [0.03175] * 2, [0.1] * 4),
            "d": ([0.015] * 4, [0.3] * 4), "e": ([0.00635] * 4, [0.03] * 4), "f": ([0.0] * 4, [0.1] * 4),
            "g": ([0.0] * 4, [0.1] * 4)}
    longest = 0.5 + 0.3 + 0.3  # a + b + d at their largest
    for name in ("h", "i", "j", "k"):
        rows[name] = ([0.0] * 4, [longest] * 4)
    kp_lo, kp_hi, ki_lo, ki_hi, kd_lo, kd_hi = GAIN_BOUNDS
    gains_lo, gains_hi = [kp_lo, ki_lo, kd_lo] * 2, [kp_hi, ki_hi, kd_hi] * 2
    xl = np.concatenate([[a_lo] * 5] + [rows[n][0] for n in SHAPE_FIELDS] + [gains_lo])
    xu = np.concatenate([[0.5] * 5] + [rows[n][1] for n in SHAPE_FIELDS] + [gains_hi])
    return xl.astype(float), xu.astype(float)


def _link_shape(fields: dict, l: int) -> LinkShape:
    """Link ``l + 1``'s :class:`LinkShape` from :func:`_fields` (fields (N,))."""
    return LinkShape(a=fields["a"][:, l], **{name: fields[name][:, l] for name in SHAPE_FIELDS})


_INERTIAL = ("mass", "com_distance", "com_angle", "inertia")
_LINK_COLUMNS = [[l] + [5 + 4 * k + l for k in range(len(SHAPE_FIELDS))] for l in range(N_LINKS)]
"""The columns of X that move link l+1's geometry (its length ``a`` and its 10 shape fields)."""


def _fields(X: np.ndarray) -> dict[str, np.ndarray]:
    """``a`` (N, 5), each shape row (N, 4) by name, and ``gains`` (N, 6)."""
    out = {"a": X[:, 0:5]}
    out.update({name: X[:, 5 + 4 * k : 9 + 4 * k] for k, name in enumerate(SHAPE_FIELDS)})
    out["gains"] = X[:, 45:51]
    return out


PROBLEM = "five-bar"
"""The registered name (:mod:`mechatron.problems.kernels` keys its kernels by it)."""

LANES = lane_choice().lanes
"""Designs the lane kernel steps together per thread: the 3-DOF's count for the instruction set
numba compiles for (:func:`mechatron.lane_width.lane_choice`: SSE2 8, AVX2 16, AVX-512 32)."""

CLOSED_LOOP = ClosedLoop(
    reference=plant.reference_kernel_v3,
    output=plant.output_kernel_v3,
    control=joint_pid_dead_zone,
    dynamics=plant.dynamics_kernel_v3,
    running_cost=plant.cost_kernel_v3,
    n_joints=2,
    n_outputs=2,
    n_inputs=2,
    n_costs=3,
    n_parameters=plant.N_THETA,
    prepare=plant.prepare_kernel,
    n_work=plant.N_WORK,
    fastmath=plant.FASTMATH_V3,
    lanes=LANES,
    lane_limit=lane_plant.LANE_LIMIT,
    lane_parts=LaneParts(output=lane_plant.output_lanes, control=lane_plant.joint_pid_dead_zone_lanes,
                         dynamics=lane_plant.dynamics_lanes, running_cost=lane_plant.cost_lanes,
                         reference=lane_plant.reference_lanes),
)
"""The loop (kernel v3): per-design constants once, one sincos per actuated angle per state, the pose
shared by the dynamics and the cost, every part inlined, IEEE float flags; :data:`LANES` designs at
a time per thread through the lane parts (:mod:`mechatron.plants.five_bar_lanes`), equal to the
one-design kernel bit for bit (``tests/test_five_bar_lanes.py``; a design whose state leaves
|x| < 1e5 goes on in the one-design kernel, complex-step runs use it throughout)."""

DEFAULT_KERNEL = CURRENT_KERNELS[PROBLEM]
KERNELS = {DEFAULT_KERNEL: CLOSED_LOOP}
"""Accepted ``kernel`` options (v1 was retired in 0.2.0, v2 in 0.3.0: :mod:`mechatron.problems.kernels`)."""

INDEX_SAMPLES = {"paper": True, "n": False}
"""``index_samples`` -> whether the index integrals take the last sample ``t_n`` too
(:attr:`mechatron.simulation.ClosedLoop.final_sample_cost`): ``"paper"`` sums ``n + 1`` samples
(Fig. 4's "For k = 0 to n"), ``"n"`` the ``n`` samples of the left Riemann sum."""
DEFAULT_INDEX_SAMPLES = "paper"

GRADIENT_METHODS = ("sensitivity", "complex-step")
"""How :meth:`FiveBar.gradients` differentiates the simulation: ``"sensitivity"`` (default: forward
sensitivities in real arithmetic, one run per design, :mod:`mechatron.plants.five_bar_sensitivity`)
or ``"complex-step"`` (one complex run per kernel parameter, about 30 per design: the oracle, and
the gradients of runs recorded before this option). Both exact; they differ at the rounding level."""
DEFAULT_GRADIENT = "sensitivity"


def closed_loop(kernel: str = DEFAULT_KERNEL, index_samples: str = DEFAULT_INDEX_SAMPLES) -> ClosedLoop:
    """The loop of ``kernel`` (:data:`KERNELS`) whose index integrals sum the samples ``index_samples``
    names ("paper": ``t_0 .. t_n``; "n": ``t_0 .. t_{n-1}``, exactly :data:`KERNELS`' loops)."""
    check_kernel(PROBLEM, kernel, tuple(KERNELS))
    if not isinstance(index_samples, str) or index_samples not in INDEX_SAMPLES:
        raise ValueError(f"index_samples must be one of {tuple(INDEX_SAMPLES)}, got {index_samples!r}")
    loop = KERNELS[kernel]
    return dataclasses.replace(loop, final_sample_cost=True) if INDEX_SAMPLES[index_samples] else loop


@dataclass
class FiveBarResult(SimulationResult):
    """:class:`SimulationResult` plus ``indices``: ``{"J1", "J2", "J3"}`` arrays (N,)."""

    indices: dict | None = None


class FiveBar(CoDesignProblem):
    """The seed 001 problem (51 variables); see the module docstring.

    Parameters
    ----------
    variant : "corrected" (default) or "as-printed"
    form : "weighted-sum" (default) or "multi-objective"; weights : (w1, w2, w3)
    integrator : "rk4" (paper) or "euler"; dt : s (0.005); final_time : s (5)
    path : "circle" (the task) or "lemniscate"; center : m; radius : m
    angular_rate : rad/s of the path parameter (pi/2: one turn in 4 s); phase : rad at t = 0
    ik_mode : signs of the acos terms of q1, q2 (SPEC 5: (1, -1)); assembly : +1 (default) or -1
    singularity_tolerance : |sin(q1 - q2 + q3 - q4)| below it is a failure
    dead_zone : "none" (default), "uncompensated" or "compensated" (with the inverse, eq. 28);
    dead_zone_parameters : (b_r, b_l, m_r, m_l), default (0.01, 0.01, 0.4, 0.4)
    initial_state : (6,); torque_limit : N m; density : kg/m^3; executor : None or a Dask client
    kernel : "v3" (the compiled loop; v1 was retired in 0.2.0, v2 in 0.3.0)
    index_samples : "paper" (default: the index integrals sum t_0 .. t_n, Fig. 4's loop) or "n"
        (t_0 .. t_{n-1}, the left Riemann sum: the results of runs recorded before this option)
    gradient : "sensitivity" (default) or "complex-step": how :meth:`gradients` differentiates
        (:data:`GRADIENT_METHODS`; "complex-step" for runs recorded before this option)
    """

    theta_layout = plant.THETA

    failure_names = {**FAILURE_NAMES, DYNAMICS_FAILED: "singular-or-unassembled"}

    def __init__(self, variant: str = "corrected", *, form: str = "weighted-sum", weights=(1.0, 1.0, 1.0),
                 integrator: str = "rk4", dt: float = 0.005, final_time: float = 5.0, path: str = "circle",
                 center=(0.15, 0.30), radius: float = 0.1, angular_rate: float = np.pi / 2, phase: float = 0.0,
                 ik_mode=(1, -1), assembly: int = 1, singularity_tolerance: float = plant.SINGULARITY_TOLERANCE,
                 dead_zone: str = "none", dead_zone_parameters=(0.01, 0.01, 0.4, 0.4),
                 initial_state=INITIAL_STATE, torque_limit: float = TORQUE_LIMIT,
                 density: float = ALUMINIUM_DENSITY, executor=None, kernel: str = DEFAULT_KERNEL,
                 index_samples: str = DEFAULT_INDEX_SAMPLES, gradient: str = DEFAULT_GRADIENT):
        xl, xu = bounds(variant)
        if not isinstance(gradient, str) or gradient not in GRADIENT_METHODS:
            raise ValueError(f"gradient must be one of {GRADIENT_METHODS}, got {gradient!r}")
        self.gradient = gradient
        loop = closed_loop(kernel, index_samples)
        self.kernel, self.index_samples = kernel, index_samples
        if form not in FORMS:
            raise ValueError(f"form must be one of {FORMS}, got {form!r}")
        if path not in plant.PATHS:
            raise ValueError(f"path must be one of {tuple(plant.PATHS)}, got {path!r}")
        if dead_zone not in plant.DEAD_ZONE_MODES:
            raise ValueError(f"dead_zone must be one of {tuple(plant.DEAD_ZONE_MODES)}, got {dead_zone!r}")
        if tuple(ik_mode) not in plant.IK_MODES:
            raise ValueError(f"ik_mode must be one of {plant.IK_MODES}, got {ik_mode!r}")
        if assembly not in (1, -1):
            raise ValueError(f"assembly must be +1 or -1, got {assembly!r}")
        weights = np.asarray(weights, dtype=float)
        if weights.shape != (3,) or not np.all(np.isfinite(weights)):
            raise ValueError(f"weights must be 3 finite numbers (w1, w2, w3), got {weights}")
        dz = np.asarray(dead_zone_parameters, dtype=float)
        if dz.shape != (4,) or not np.all(dz[:2] >= 0) or not np.all(dz[2:] > 0):
            raise ValueError(f"dead_zone_parameters must be (b_r >= 0, b_l >= 0, m_r > 0, m_l > 0), got {dz}")
        for name, value in (("radius", radius), ("density", density), ("torque_limit", torque_limit),
                            ("singularity_tolerance", singularity_tolerance)):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{name} must be a positive number, got {value!r}")
        center = np.asarray(center, dtype=float)
        if center.shape != (2,) or not np.all(np.isfinite(center)):
            raise ValueError(f"center must be two finite coordinates (m), got {center}")
        if not (np.isfinite(angular_rate) and np.isfinite(phase)):
            raise ValueError(f"angular_rate and phase must be finite, got {angular_rate!r}, {phase!r}")
        self.variant, self.form, self.weights, self.density = variant, form, weights, float(density)
        self.options = dict(path=path, center=center.tolist(), radius=float(radius), angular_rate=float(angular_rate),
                            phase=float(phase), ik_mode=list(ik_mode), assembly=int(assembly),
                            singularity_tolerance=float(singularity_tolerance), dead_zone=dead_zone,
                            dead_zone_parameters=dz.tolist())
        self._task = (plant.PATHS[path], center[0], center[1], radius, angular_rate, phase, ik_mode[0], ik_mode[1])
        self._actuator = (plant.DEAD_ZONE_MODES[dead_zone], *dz)
        names = ([f"{p}{l} <= a{l} + b{l} + d{l}" + (f" - {q}{l}" if q else "")
                  for p, q in (("h", ""), ("i", "h"), ("j", ""), ("k", "j")) for l in range(1, 5)]
                 + GRASHOF_NAMES)
        span = (xu - xl)
        scale = np.concatenate([span[29:45], np.full(5, 0.5)])  # dependent rows: their span; Grashof: 0.5 m
        objective_names = ["J"] if form == "weighted-sum" else ["J1+J2", "J3"]
        super().__init__(
            xl=xl, xu=xu, variable_names=VARIABLE_NAMES, objective_names=objective_names,
            static_constraint_names=names, static_constraint_scale=scale, closed_loop=loop,
            settings=SimulationSettings(initial_state=tuple(initial_state), input_limit=(torque_limit,) * 2,
                                        dt=dt, final_time=final_time, integrator=integrator),
            executor=executor,
        )

    # -- design map -------------------------------------------------------------------
    def _designs(self, X) -> np.ndarray:
        """``X`` checked as (N, 51); complex designs (complex step) pass through as they are."""
        return np.asarray(X) if np.iscomplexobj(X) else self.check_designs(X)

    def link_shapes(self, X) -> list[LinkShape]:
        """The four :class:`LinkShape` of designs ``X`` (N, 51), fields (N,)."""
        f = _fields(self._designs(X))
        return [_link_shape(f, l) for l in range(N_LINKS)]

    def _link_parameters(self, X, links=range(N_LINKS)) -> list[dict[str, np.ndarray]]:
        """Mass, centre-of-mass distance and angle, inertia (N,) of each link in ``links`` (0-based),
        of designs ``X`` (N, 51)."""
        f = _fields(X)
        out = []
        for l in links:
            shape = _link_shape(f, l)
            p = inertial_parameters(shape, five_bar_lumped_masses(l + 1, shape), self.density)
            out.append({attr: np.broadcast_to(getattr(p, attr), (len(X),)) for attr in _INERTIAL})
        return out

    def physical_parameters(self, X) -> dict[str, np.ndarray]:
        """Masses, centre-of-mass distances and angles, inertias (N, 4), lengths (N, 5), gains (N, 6)."""
        X = self._designs(X)
        links = self._link_parameters(X)
        out = {attr: np.stack([link[attr] for link in links], axis=1) for attr in _INERTIAL}
        return dict(out, length=X[:, 0:5].copy(), gains=X[:, 45:51].copy())

    def _stepped_design_map(self, X, Xc) -> np.ndarray:
        """:meth:`design_map` of ``Xc`` (N * 51, 51), the rows ``X + i h e_c`` of designs ``X`` (N, 51),
        design by design, column by column: each link's geometry is computed only on the rows of its
        own 11 columns (its length and shape: no other column moves it), the others' from ``X``."""
        n, n_var = X.shape
        out = {attr: np.repeat(np.stack([link[attr] for link in self._link_parameters(X)], axis=1), n_var,
                               axis=0).astype(complex) for attr in _INERTIAL}
        for l in range(N_LINKS):
            rows = (np.arange(n)[:, None] * n_var + np.asarray(_LINK_COLUMNS[l])[None, :]).ravel()
            moved, = self._link_parameters(Xc[rows], [l])
            for attr in _INERTIAL:
                out[attr][rows, l] = moved[attr]
        return self.pack(**out, length=Xc[:, 0:5].copy(), gains=Xc[:, 45:51].copy())

    def pack(self, mass, com_distance, com_angle, inertia, length, gains) -> np.ndarray:
        """Kernel parameters (N, N_THETA) of physical parameters, with this problem's task and actuator."""
        return plant.pack_theta(length, mass, com_distance, com_angle, inertia, gains,
                                assembly=self.options["assembly"],
                                singularity_tolerance=self.options["singularity_tolerance"],
                                task=self._task, actuator=self._actuator)

    def design_map(self, X):
        return self.pack(**self.physical_parameters(X))

    def physical_parameter_slices(self) -> dict:
        """Where ``theta`` holds the masses (4) and inertias (4) of links 1-4, and the mass of
        link 3, whose tip is the end effector (a payload's place): for
        :meth:`mechatron.robust.Scenarios.parameters`."""
        return {"mass": plant.MASS, "inertia": plant.INERTIA, "payload": plant.MASS.start + 2}

    def physically_valid(self, theta):
        """Positive masses, inertias and lengths."""
        t = theta.real
        return (np.all(t[:, plant.MASS] > 0, axis=1) & np.all(t[:, plant.INERTIA] > 0, axis=1)
                & np.all(t[:, plant.LENGTH] > 0, axis=1))

    def static_constraints(self, X):
        f = _fields(X)
        a = f["a"]
        total = a[:, :4] + f["b"] + f["d"]
        a1, a2, a3, a4, a5 = (a[:, k : k + 1] for k in range(5))
        grashof = [a5 + a1 + a2 - a3 - a4, a1 + a2 - a3, a1 + a2 - a4, a4 - a5, a3 - a5]
        return np.concatenate([f["h"] - total, f["i"] - (total - f["h"]), f["j"] - total,
                               f["k"] - (total - f["j"]), *grashof], axis=1)

    def objectives_from_costs(self, costs):
        J = self.indices_from_costs(costs)
        if self.form == "weighted-sum":
            return (self.weights[0] * J["J1"] + self.weights[1] * J["J2"] + self.weights[2] * J["J3"])[:, None]
        return np.stack([J["J1"] + J["J2"], J["J3"]], axis=1)

    def indices_from_costs(self, costs) -> dict[str, np.ndarray]:
        """``J1, J2`` (rad^2 s) and ``J3`` (in [-1, 0]) from the cost integrals (N, 3) (sums over the
        samples ``index_samples`` names, times dt; J3 normalised by ``2 / tf`` either way, eq. 16)."""
        return {"J1": costs[:, 0], "J2": costs[:, 1], "J3": -2.0 / self.settings.final_time * costs[:, 2]}

    # -- evaluation ---------------------------------------------------------------------
    def simulate_physical(self, mass, com_distance, com_angle, inertia, length, gains, record: bool = False):
        """Simulate designs given as physical parameters ((N, 4) x 4, length (N, 5), gains (N, 6)).

        Box and dependent bounds are not evaluated; the dynamic constraints are.
        """
        for name, value, width in (("mass", mass, 4), ("com_distance", com_distance, 4), ("com_angle", com_angle, 4),
                                   ("inertia", inertia, 4), ("length", length, 5), ("gains", gains, 6)):
            if np.shape(value)[-1:] != (width,):
                raise ValueError(f"{name} must have last dimension {width}, got shape {np.shape(value)}")
        return self.simulate_theta(self.pack(mass, com_distance, com_angle, inertia, length, gains), record=record)

    def _assemble(self, X, raw, static, box, record) -> FiveBarResult:
        """The base result plus ``indices`` ``J1, J2, J3`` (N,), NaN where the simulation failed."""
        out = FiveBarResult(**super()._assemble(X, raw, static, box, record).__dict__)
        completed = out.failure == ""
        with np.errstate(all="ignore"):
            out.indices = {k: np.where(completed, v, np.nan) for k, v in self.indices_from_costs(raw.costs.real).items()}
        return out

    # -- gradients ------------------------------------------------------------------------
    def gradients(self, X, method: str | None = None) -> dict[str, np.ndarray]:
        """Exact derivatives for designs ``X`` (N, 51), by ``method`` (default: this problem's
        ``gradient`` option, see :data:`GRADIENT_METHODS`).

        Returns ``F`` (N, n_obj), ``G`` (N, n_ieq) the smooth ``constraint_values`` (not pymoo's
        ranking code, see :mod:`mechatron.problems.base`), ``dF`` (N, n_obj, 51), ``dG`` (N, n_ieq, 51),
        ``simulations`` (N,) closed-loop runs spent per design (complex step: 1 + directions;
        sensitivity: 2, the evaluation and the one run carrying the tangents).

        ``"complex-step"``: the kernel is run once per design along each kernel parameter that the
        design map moves (the lengths, inertial parameters and gains: about 30 directions, not 51).
        ``"sensitivity"``: one run of :mod:`mechatron.plants.five_bar_sensitivity` carries the
        tangents along the 27 loop parameters in real arithmetic. Either way the chain rule through
        the complex-stepped design map gives all 51 columns. Failed or unsimulated designs get zero
        objective and torque derivatives (their box and static derivatives are kept); the
        peak-torque constraint is differentiated at its peak sample (a subgradient where two
        samples tie).
        """
        method = self.gradient if method is None else method
        if not isinstance(method, str) or method not in GRADIENT_METHODS:
            raise ValueError(f"gradient method must be one of {GRADIENT_METHODS}, got {method!r}")
        X = self.check_designs(X)
        n, h = len(X), COMPLEX_STEP
        result = self.simulate(X)
        Xc = (X[:, None, :] + 1j * h * np.eye(self.n_var)[None]).reshape(n * self.n_var, self.n_var)
        ok = result.failure == ""  # simulated to the end (not failed, not non-physical)
        with np.errstate(all="ignore"):
            theta0 = self.design_map(X)
            thetac = self._stepped_design_map(X, Xc)  # = design_map(Xc), link by link
            dstatic = (np.asarray(self.static_constraints(Xc)).imag / h).reshape(n, self.n_var, -1)
        if method == "complex-step":
            chain, dcost, dpeak, same, spent = self._complex_step_directions(theta0, thetac, ok)
        else:
            chain, dcost, dpeak, same, spent = self._sensitivity_directions(theta0, thetac, ok)
        dcost_dx = np.einsum("nvk,nkc->ncv", chain, dcost)  # (N, n_costs, 51)
        dF = self._objective_jacobian(dcost_dx)
        dinput = np.einsum("nvk,nkj->njv", chain, dpeak)
        span = np.where(self.xu > self.xl, self.xu - self.xl, 1.0)
        dbox = (np.where(X > self.xu, 1.0, 0.0) - np.where(X < self.xl, 1.0, 0.0)) / span
        dG = np.concatenate([dinput, dbox[:, None, :], np.transpose(dstatic, (0, 2, 1)),
                             np.zeros((n, 1, self.n_var))], axis=1)
        # no simulation to differentiate: zero objective and torque derivatives; the box and
        # static columns keep theirs (analytic), so a gradient method is led back into the box
        bad = ~ok | ~same | ~np.all(np.isfinite(dF), axis=(1, 2)) | ~np.all(np.isfinite(dinput), axis=(1, 2))
        dF[bad] = 0.0
        dG[bad, : self.closed_loop.n_inputs] = 0.0
        dG = np.nan_to_num(dG, nan=0.0, posinf=0.0, neginf=0.0)
        return dict(F=result.objectives, G=result.constraint_values, dF=dF, dG=dG,
                    simulations=np.where(ok, spent, 1), result=result)

    def _complex_step_directions(self, theta0, thetac, ok):
        """``(chain, dcost, dpeak, same, spent)`` by the complex step along each kernel parameter the
        design map moves: ``chain`` (N, 51, k) = d theta_active / d X, ``dcost`` (N, k, n_costs),
        ``dpeak`` (N, k, n_inputs) (d peak |u| / d theta_active, over u_max), ``same`` (N,) every
        perturbed run completed, ``spent`` simulations per design."""
        n, h = len(theta0), COMPLEX_STEP
        dtheta = np.nan_to_num((thetac.imag / h).reshape(n, self.n_var, -1))  # (N, 51, n_theta)
        active = np.flatnonzero(np.any(dtheta != 0, axis=(0, 1)))
        k = len(active)
        directions = np.repeat(theta0[:, None, :], k, axis=1).astype(complex)
        directions[:, np.arange(k), active] += 1j * h
        directions[~ok] = np.nan  # not simulated again
        raw = self._run(directions.reshape(n * k, -1), False)
        dcost = (raw.costs.imag / h).reshape(n, k, -1)  # d cost / d theta_active
        u_max = np.asarray(self.settings.input_limit, dtype=float)
        sign = np.sign(raw.peak_value.real)
        dpeak = (sign * raw.peak_value.imag / h / u_max).reshape(n, k, -1)
        same = np.all((raw.status == COMPLETED).reshape(n, k) | ~ok[:, None], axis=1)
        return dtheta[:, :, active], dcost, dpeak, same, 1 + k

    def _sensitivity_directions(self, theta0, thetac, ok):
        """:meth:`_complex_step_directions` by forward sensitivities: one real run per design along
        the 27 loop parameters (``chain`` = d work[P_INDEX] / d X by the complex step of the design
        map and the per-design constants, no simulation)."""
        from mechatron.plants import five_bar_sensitivity as sens

        n, h = len(theta0), COMPLEX_STEP
        with np.errstate(all="ignore"):
            works = np.zeros((n, plant.N_WORK))
            sens.prepare_rows(np.ascontiguousarray(theta0, dtype=float), works)
            worksc = np.zeros((len(thetac), plant.N_WORK), dtype=complex)
            sens.prepare_rows(np.ascontiguousarray(thetac, dtype=complex), worksc)
        chain = np.nan_to_num((worksc.imag / h)[:, sens.P_INDEX].reshape(n, self.n_var, sens.N_PARAMETERS))
        works[~ok] = np.nan  # not simulated again
        raw = sens.sensitivities(works, self.settings, self.closed_loop.final_sample_cost)
        u_max = np.asarray(self.settings.input_limit, dtype=float)
        sign = np.sign(raw["peak_value"])
        dpeak = np.transpose(sign[:, :, None] * raw["dpeak"] / u_max[None, :, None], (0, 2, 1))
        same = (raw["status"] == COMPLETED) | ~ok
        return chain, np.transpose(raw["dcosts"], (0, 2, 1)), dpeak, same, 2

    def _objective_jacobian(self, dcost_dx):
        """d objectives / d X (N, n_obj, 51) from d cost integrals / d X (N, 3, 51)."""
        w = -2.0 / self.settings.final_time
        dJ1, dJ2, dJ3 = dcost_dx[:, 0], dcost_dx[:, 1], w * dcost_dx[:, 2]
        if self.form == "weighted-sum":
            return (self.weights[0] * dJ1 + self.weights[1] * dJ2 + self.weights[2] * dJ3)[:, None, :]
        return np.stack([dJ1 + dJ2, dJ3], axis=1)

    def _evaluate(self, X, out, *args, **kwargs):
        if out.get("dF", 0) is None or out.get("dG", 0) is None:  # gradients requested
            g = self.gradients(X)
            result = g["result"]
            out["dF"], out["simulations"] = g["dF"], g["simulations"]
            out["F"], out["G"] = result.objectives, result.G
            # pymoo's G is a ranking code: a violated column (G > 0) is piecewise constant in X
            out["dG"] = np.where((result.G > 0)[:, :, None], 0.0, g["dG"])
            out["constraint_values"], out["dconstraint_values"] = result.constraint_values, g["dG"]
            out["violation_count"] = result.violation_count
            out["constraint_distance"] = result.constraint_distance
            out["tier"] = result.tier
            return
        super()._evaluate(X, out, *args, **kwargs)

    # -- along the task (post-processing of recorded results) ------------------------------
    def plant_parameters(self, x) -> plant.Parameters:
        """:class:`mechatron.plants.five_bar.Parameters` of one design ``x`` (51,)."""
        phys = self.physical_parameters(np.atleast_2d(x))
        return plant.Parameters(phys["length"][0], phys["mass"][0], phys["com_distance"][0], phys["com_angle"][0],
                                phys["inertia"][0])

    def task_kinematics(self, x, q) -> dict[str, np.ndarray]:
        """Kinematics of design ``x`` (51,) along actuated angles ``q`` (T, 2) rad (e.g. ``result.path[i]``).

        Returns ``end_effector`` (T, 2) m (forward kinematics), ``passive`` (T, 2) rad
        (``q3, q4`` of :func:`~mechatron.plants.five_bar.passive_angles`) and
        ``manipulability`` (T,) (J3's integrand, in [0, 1/2]); NaN where ``q`` is NaN
        (samples after a failure) or the loop cannot close.
        """
        params = self.plant_parameters(x)
        assembly = self.options["assembly"]
        q = np.asarray(q, dtype=float)
        out = {"end_effector": np.full((len(q), 2), np.nan), "passive": np.full((len(q), 2), np.nan),
               "manipulability": np.full(len(q), np.nan)}
        for t, qt in enumerate(q):
            if not np.all(np.isfinite(qt)):
                continue
            try:
                out["passive"][t] = plant.passive_angles(params, qt, assembly)
                out["end_effector"][t] = plant.forward_kinematics(params, qt, assembly)
                out["manipulability"][t] = plant.manipulability(params, qt, assembly)
            except plant.AssemblyError:
                pass
        return out

    def task_points(self, time) -> np.ndarray:
        """The desired end-effector path (T, 2) m at ``time`` (T,) s (this problem's path and time law)."""
        kind, cx, cy, radius, omega, phase = self._task[:6]
        return np.array([planar_path(float(kind), cx, cy, radius, omega, phase, float(t))[:2] for t in time])

    def trajectory_summary(self, x, result, i: int = 0) -> dict:
        """JSON-able facts of design ``x`` (51,), design ``i`` of a recorded ``result``, along the task.

        Keys: ``J1``, ``J2``, ``J3``, ``J1+J2`` (None where failed); ``q3_range``, ``q4_range``
        (rad, [min, max] of the unactuated angles), ``manipulability_range``; ``max_path_error``
        (m, largest end-effector distance from the desired path) and ``max_path_error_after_0.5s``;
        None where no sample was simulated.
        """
        if result.path is None:
            raise ValueError("trajectory_summary needs a result simulated with record=True")
        kin = self.task_kinematics(x, result.path[i])
        desired = self.task_points(result.time)
        error = np.linalg.norm(kin["end_effector"] - desired, axis=1)

        def span(values):
            values = values[np.isfinite(values)]
            return [float(values.min()), float(values.max())] if values.size else None

        def peak(values):
            values = values[np.isfinite(values)]
            return float(values.max()) if values.size else None

        indices = getattr(result, "indices", None) or {}
        out = {k: (float(v[i]) if np.isfinite(v[i]) else None) for k, v in indices.items()}
        if indices:
            total = indices["J1"][i] + indices["J2"][i]
            out["J1+J2"] = float(total) if np.isfinite(total) else None
        out.update(q3_range=span(kin["passive"][:, 0]), q4_range=span(kin["passive"][:, 1]),
                   manipulability_range=span(kin["manipulability"]), max_path_error=peak(error),
                   **{"max_path_error_after_0.5s": peak(error[np.asarray(result.time) > 0.5])})
        return out

    def initial_torque(self, X) -> np.ndarray:
        """The PID's torques at t = 0 (N, 2) N m of designs ``X`` (N, 51) (before any dead zone): ``kp e(0) + kd de(0)``
        (``int e = 0`` then), with ``e(0) = r(0) - q(0)`` and ``de(0) = dr(0) - dq(0)`` from this
        problem's reference and ``initial_state``; NaN where the path's first point is out of reach.
        For the published designs this is the peak torque (``docs/five-bar.md``)."""
        X = self.check_designs(X)
        thetas = self.design_map(X)
        x0 = np.asarray(self.settings.initial_state, dtype=float)
        out = np.full((len(X), 2), np.nan)
        r, dr = np.empty(2), np.empty(2)
        for n, theta in enumerate(thetas):
            if self.closed_loop.reference(theta, 0.0, r, dr):
                gains = X[n, 45:51]
                out[n] = gains[[0, 3]] * (r - x0[0:2]) + gains[[2, 5]] * (dr - x0[2:4])
        return out

    # -- reference designs and description --------------------------------------------------
    def reference_designs(self) -> dict[str, np.ndarray]:
        """Table 3's synergetic and sequential designs as 51-vectors (Table 1 minima where it
        prints a minimum; ``f = g = h = i = j = k = 0``, which have no effect when ``f = g = 0``)."""
        xl, _ = bounds("corrected")
        out = {}
        table3 = {"synergetic": ([0.1361, 0.1343, 0.3393, 0.3619, 0.3619], [0.0360, 0.0202],
                                 [37.3806, 154.6058, 0.9067, 19.1429, 146.4211, 0.4931]),
                  "sequential": ([0.1361, 0.1361, 0.3414, 0.3569, 0.3569], [0.0409, None],
                                 [33.5587, 127.2387, 0.8255, 17.7888, 90.8849, 0.4522])}
        for name, (a, (b1, b2), gains) in table3.items():
            x = xl.copy()
            x[0:5] = a
            x[5] = b1
            if b2 is not None:
                x[6] = b2
            x[45:51] = gains
            out[name] = x
        return out

    def describe(self) -> dict:
        """Variant, form, task, actuator, settings and corrections, for result files."""
        s = self.settings
        return {"problem": "five-bar", "variant": self.variant, "form": self.form, "weights": self.weights.tolist(),
                "kernel": self.kernel, "index_samples": self.index_samples, "gradient": self.gradient,
                "integrator": s.integrator, "dt": s.dt, "final_time": s.final_time,
                "initial_state": list(s.initial_state), "torque_limit": s.input_limit[0], "density": self.density,
                **self.options, "gain_bounds": list(GAIN_BOUNDS),
                "corrections": [] if self.variant == "as-printed" else
                [dict(bound=w, printed=a, corrected=b, reason=r) for w, a, b, r in CORRECTIONS]}
