"""Seed 000 study case: the 3-DOF serial-parallel arm with operational-space PID.

64 design variables (Table 1): ``p1-p55`` the geometry ``a, b, c, d, e, f, g, h, i, j, k``
of links 1..5 (``p1-p5`` = ``a`` of links 1..5, ``p6-p10`` = ``b``, ...), ``p56-p64`` the
gains ``kp1, ki1, kd1, kp2, ki2, kd2, kp3, ki3, kd3``. Objectives (eq. 14-15):
``J1 = (1/tf) sum_i int e_i^2 dt`` (m^2 and rad^2, summed) and
``J2 = (1/tf) int ||u||^2 dt`` (N^2 m^2). Constraints: ``|u_j| <= 10 N m`` (20),
divergence ``|x_j| < 1e100`` (21, a failure), the box (22) and the twenty dependent
upper bounds of rows p36-p55 as static constraints.

Two variants (SPEC section 4):

- ``"as-printed"``: Table 1 exactly;
- ``"corrected"`` (default): the changes in :data:`CORRECTIONS`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from mechatron.controllers import operational_space_pid, operational_space_pid_lanes, pid_gain_names
from mechatron.geometry import ALUMINIUM_DENSITY, LinkShape, inertial_parameters
from mechatron.lane_width import lane_choice
from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems.base import CoDesignProblem
from mechatron.problems.kernels import CURRENT_KERNELS, check_kernel
from mechatron.references import hypocycloid_reference
from mechatron.simulation import (ClosedLoop, LaneParts, SimulationSettings, tracking_and_effort_cost,
                                  tracking_and_effort_cost_lanes)

SHAPE_FIELDS = ("a", "b", "c", "d", "e", "f", "g", "h", "i", "j", "k")
N_LINKS = 5
VARIABLE_NAMES = [f"{p}{link}" for p in SHAPE_FIELDS for link in range(1, N_LINKS + 1)] + pid_gain_names(3)
N_VAR = len(VARIABLE_NAMES)  # 64
INITIAL_STATE = (1.6, 2.76, 0.82, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
TORQUE_LIMIT = 10.0  # N m
OBJECTIVE_LABELS = ("J1, mean squared tracking error (m² + rad²)", "J2, mean squared torque (N² m²)")
VARIANTS = ("corrected", "as-printed")


def _printed_bounds() -> tuple[np.ndarray, np.ndarray]:
    """Table 1 of seed 000 as box bounds (dependent rows get their largest possible value)."""
    lo, hi = {}, {}
    rows = {  # name: (lower per link 1..5, upper per link 1..5)
        "a": ([0.35] * 5, [0.5] * 5),
        "b": ([0.01905] * 2 + [0.015] * 3, [0.3] * 5),
        "c": ([0.0381] * 2 + [0.03175] * 3, [0.1] * 5),
        "d": ([0.015] * 5, [0.3] * 4 + [0.03]),
        "e": ([0.00635] * 5, [0.03] * 5),
        "f": ([0.0] * 5, [0.1] * 5),
        "g": ([0.0] * 5, [0.1] * 5),
    }
    for name, (low, high) in rows.items():
        lo[name], hi[name] = np.array(low), np.array(high)
    longest = hi["a"] + hi["b"] + hi["d"]  # b + a + d at its largest
    for name in ("h", "i", "j", "k"):
        lo[name], hi[name] = np.zeros(5), longest
    gains_lo = np.zeros(9)
    gains_hi = np.array([15000, 155000, 50, 10000, 55000, 50, 1000, 5000, 50], dtype=float)
    xl = np.concatenate([lo[n] for n in SHAPE_FIELDS] + [gains_lo])
    xu = np.concatenate([hi[n] for n in SHAPE_FIELDS] + [gains_hi])
    return xl, xu


# (variable, printed bound, corrected bound, reason)
CORRECTIONS = [
    *[(f"a{l} lower", 0.35, 0.035,
       "with every a >= 0.35 the arm cannot start on the reference (x(0) >= 0.63 m against 0.418 m), "
       "yet the paper's J1 ~ 5e-8 (section 4) needs a start on the reference") for l in range(1, 6)],
    ("kd1 upper", 50.0, 250.0, "Table 6 reports kd1 = 165.46 (TM) and 248.00 (SM)"),
    ("kp2 upper", 10000.0, 15000.0, "Table 6 reports kp2 = 14996.48 (TM)"),
    ("kd2 upper", 50.0, 150.0, "Table 6 reports kd2 = 108.39 (TM) and 50.68 (SM)"),
]


def bounds(variant: str = "corrected") -> tuple[np.ndarray, np.ndarray]:
    """Box bounds ``(xl, xu)`` (64,) of a variant."""
    if variant not in VARIANTS:
        raise ValueError(f"variant must be one of {VARIANTS}, got {variant!r}")
    xl, xu = _printed_bounds()
    if variant == "corrected":
        index = {name: k for k, name in enumerate(VARIABLE_NAMES)}
        for what, _, value, _ in CORRECTIONS:
            name, side = what.split()
            (xl if side == "lower" else xu)[index[name]] = value
    return xl, xu


def _fields(X: np.ndarray) -> dict[str, np.ndarray]:
    """Geometry rows (N, 5) by name, and 'gains' (N, 9)."""
    out = {name: X[:, 5 * k : 5 * k + 5] for k, name in enumerate(SHAPE_FIELDS)}
    out["gains"] = X[:, 55:64]
    return out


PROBLEM = "serial-parallel-3dof"
"""The registered name (:mod:`mechatron.problems.kernels` keys its kernels by it)."""

LANE_CHOICE = lane_choice()
"""The instruction set numba compiles for here, its doubles per vector register and the lane count
taken from them (:func:`mechatron.lane_width.lane_choice`)."""

LANES = LANE_CHOICE.lanes
"""Designs the loop steps together per thread: four vector registers of doubles (16 on AVX2, 32
on AVX-512, 8 on SSE2). Results do not depend on it (every count gives the one-design kernel's)."""

_TASK_AND_CONTROL = dict(reference=hypocycloid_reference, control=operational_space_pid,
                         running_cost=tracking_and_effort_cost, n_joints=3, n_outputs=3, n_inputs=3, n_costs=2,
                         n_parameters=plant.N_THETA)
"""What the compiled loop and its clear twin share: the task, the controller, the cost, the sizes."""

CLOSED_LOOP = ClosedLoop(
    **_TASK_AND_CONTROL,
    output=plant.output_kernel_v3,
    dynamics=plant.dynamics_kernel_v3,
    reference_is_time_only=True,
    prepare=plant.prepare_kernel,
    n_work=plant.N_WORK,
    lanes=LANES,
    lane_limit=plant.LANE_LIMIT,
    lane_parts=LaneParts(output=plant.output_lanes, control=operational_space_pid_lanes,
                         dynamics=plant.dynamics_lanes, running_cost=tracking_and_effort_cost_lanes),
)
"""The loop (kernel v3): the reference tabulated per batch, per-design constants once
(:func:`~mechatron.plants.serial_parallel_3dof.prepare_kernel`), six sin/cos per state, :data:`LANES`
designs at a time in vector registers (the lane kernel); a design whose state leaves |x| < 1e5 goes on in
the one-design kernel. Strict IEEE arithmetic, so that both kernels give every design the same
result bit for bit (and no design's result depends on its neighbours in the batch or on the thread
count)."""

CLEAR_LOOP = ClosedLoop(**_TASK_AND_CONTROL, output=plant.output_reference, dynamics=plant.dynamics_reference)
"""The clear numpy plant in the same loop, for :func:`mechatron.simulation.simulate_reference` (the oracle)."""

KERNELS = {CURRENT_KERNELS[PROBLEM]: CLOSED_LOOP}
KERNEL_NAMES = (*KERNELS, "generated")
"""Accepted ``kernel`` options: the compiled loop and ``"generated"``, the same machine from its
Lagrangian through :mod:`mechatron.modeling` (:mod:`mechatron.plants.serial_parallel_3dof_model`,
built at first use). Kernels v1 and v2 were retired in 0.2.0 (:mod:`mechatron.problems.kernels`)."""


def closed_loop_of(kernel: str) -> ClosedLoop:
    """The closed loop of a ``kernel`` name (:data:`KERNEL_NAMES`)."""
    if kernel == "generated":
        from mechatron.plants.serial_parallel_3dof_model import closed_loop

        return closed_loop()
    return KERNELS[kernel]


class SerialParallel3DOF(CoDesignProblem):
    """The seed 000 problem (64 variables, 2 objectives); see the module docstring.

    Parameters
    ----------
    variant : "corrected" (default) or "as-printed"
    integrator : "euler" (paper) or "rk4"; dt : s (0.005); final_time : s (10)
    density : kg/m^3 of the links (aluminium)
    lumped : optional ``lumped(link, shape) -> tuple[PointMass, ...]`` (no lumps by default:
        seed 000 gives no shaft data)
    initial_state : (9,) ``[q, dq, int e]``; torque_limit : N m
    executor : None or a ``distributed.Client``
    kernel : "v3" (default: the compiled loop, LANES designs at a time in vector registers) or
        "generated": the plant parts generated from the arm's Lagrangian (:mod:`mechatron.modeling`),
        with lanes
    """

    theta_layout = plant.THETA

    def __init__(self, variant: str = "corrected", *, integrator: str = "euler", dt: float = 0.005,
                 final_time: float = 10.0, density: float = ALUMINIUM_DENSITY,
                 lumped: Callable | None = None, initial_state=INITIAL_STATE,
                 torque_limit: float = TORQUE_LIMIT, executor=None, kernel: str = "v3"):
        xl, xu = bounds(variant)
        self.kernel = check_kernel(PROBLEM, kernel, KERNEL_NAMES)
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density must be a positive number (kg/m^3), got {density!r}")
        if not (np.isfinite(torque_limit) and torque_limit > 0):
            raise ValueError(f"torque_limit must be a positive number (N m), got {torque_limit!r}")
        self.variant = variant
        self.density = float(density)
        self.lumped = lumped
        names = [f"{p}{l} <= a{l} + b{l} + d{l}" + (f" - {q}{l}" if q else "")
                 for p, q in (("h", ""), ("i", "h"), ("j", ""), ("k", "j")) for l in range(1, 6)]
        super().__init__(
            xl=xl, xu=xu, variable_names=VARIABLE_NAMES, objective_names=["J1", "J2"],
            objective_labels=OBJECTIVE_LABELS,
            static_constraint_names=names,
            static_constraint_scale=np.concatenate([(xu - xl)[35:55]]),
            closed_loop=closed_loop_of(kernel),
            settings=SimulationSettings(initial_state=tuple(initial_state), input_limit=(torque_limit,) * 3,
                                        dt=dt, final_time=final_time, integrator=integrator),
            executor=executor,
        )

    output_labels = (("X", "m"), ("Z", "m"), ("phi", "rad"))  # the end-effector pose (card views, figures)

    def link_shapes(self, X) -> list[LinkShape]:
        """The five :class:`LinkShape` of designs ``X`` (N, 64), fields of shape (N,)."""
        f = _fields(self.check_designs(X))
        return [LinkShape(**{name: f[name][:, l] for name in SHAPE_FIELDS}) for l in range(N_LINKS)]

    def physical_parameters(self, X) -> dict[str, np.ndarray]:
        """Masses, centre-of-mass distances and angles, inertias, lengths (N, 5) and gains (N, 9)."""
        X = self.check_designs(X)
        props = [inertial_parameters(shape, self.lumped(l + 1, shape) if self.lumped else (), self.density)
                 for l, shape in enumerate(self.link_shapes(X))]
        stack = lambda attr: np.stack([np.broadcast_to(getattr(p, attr), (len(X),)) for p in props], axis=1)
        return dict(mass=stack("mass"), com_distance=stack("com_distance"), com_angle=stack("com_angle"),
                    inertia=stack("inertia"), length=X[:, 0:5].copy(), gains=X[:, 55:64].copy())

    def design_map(self, X):
        p = self.physical_parameters(X)
        return plant.pack_theta(p["mass"], p["com_distance"], p["com_angle"], p["inertia"], p["length"], p["gains"])

    def physical_parameter_slices(self) -> dict:
        """Where ``theta`` holds the masses (5) and inertias (5) of links 1-5, and the mass of
        link 5, which carries the end effector (a payload's place): for
        :meth:`mechatron.robust.Scenarios.parameters`."""
        return {"mass": plant.MASS, "inertia": plant.INERTIA, "payload": plant.MASS.start + 4}

    def physically_valid(self, theta):
        """Positive masses, inertias and lengths of all five links."""
        return (np.all(theta[:, plant.MASS] > 0, axis=1) & np.all(theta[:, plant.INERTIA] > 0, axis=1)
                & np.all(theta[:, plant.LENGTH] > 0, axis=1))

    def static_constraints(self, X):
        f = _fields(X)
        total = f["a"] + f["b"] + f["d"]
        return np.concatenate([f["h"] - total, f["i"] - (total - f["h"]),
                               f["j"] - total, f["k"] - (total - f["j"])], axis=1)

    def simulate_physical(self, mass, com_distance, com_angle, inertia, length, gains, record: bool = False):
        """Simulate designs given as physical parameters, bypassing the geometry.

        ``mass, com_distance, com_angle, inertia, length``: (N, 5) or (5,), SI;
        ``gains``: (N, 9) or (9,) as ``kp1, ki1, kd1, ...``. Box and dependent bounds
        are not evaluated; the dynamic constraints are.
        """
        for name, value, width in (("mass", mass, 5), ("com_distance", com_distance, 5),
                                   ("com_angle", com_angle, 5), ("inertia", inertia, 5),
                                   ("length", length, 5), ("gains", gains, 9)):
            if np.shape(value)[-1:] != (width,):
                raise ValueError(f"{name} must have last dimension {width}, got shape {np.shape(value)}")
        theta = plant.pack_theta(mass, com_distance, com_angle, inertia, length, gains)
        return self.simulate_theta(theta, record=record)

    def describe(self) -> dict:
        """Variant, settings and corrections, for result files."""
        return {
            "problem": "serial-parallel-3dof",
            "variant": self.variant,
            "integrator": self.settings.integrator,
            "dt": self.settings.dt,
            "final_time": self.settings.final_time,
            "initial_state": list(self.settings.initial_state),
            "torque_limit": self.settings.input_limit[0],
            "density": self.density,
            "kernel": self.kernel,
            "lumped_masses": getattr(self.lumped, "__name__", None) if self.lumped else None,
            "corrections": [] if self.variant == "as-printed" else
            [dict(bound=w, printed=a, corrected=b, reason=r) for w, a, b, r in CORRECTIONS],
        }
