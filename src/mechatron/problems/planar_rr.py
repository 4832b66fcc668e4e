"""A two-link planar arm (``"planar-rr"``), built only through :mod:`mechatron.modeling`.

Two aluminium bars (:class:`~mechatron.geometry.LinkShape` plates: length ``a = L_i`` between
the joint holes, width ``c = w_i``, overhangs :data:`OVERHANG` behind and beyond the holes,
thickness :data:`THICKNESS`) turn in a vertical plane, gravity along -y, ``q1`` from the
horizontal, ``q2`` relative to link 1. Link 1 carries the elbow motor (:data:`MOTOR_MASS` at its
hole B), link 2 the payload (:data:`PAYLOAD_MASS` at its hole B, the end effector). The
end effector tracks the circle :data:`TASK` (centre, radius, rate) in the plane with
operational-space PID ``u = J^T (Kp e + Ki int e + Kd de)`` under the torque limits
:data:`TORQUE_LIMIT`.

Design ``X = [L1, w1, L2, w2, kp1, ki1, kd1, kp2, ki2, kd2]`` (m, then N/m, N/(m s), N s/m);
kernel parameters ``theta = [m1, lc1, gamma1, I1, l1, m2, lc2, gamma2, I2, l2, gains]``.
Objectives (time averages): ``J1 = (1/tf) int |e|^2 dt`` (m^2), ``J2 = (1/tf) int |u|^2 dt``
(N^2 m^2). Static constraints: the whole circle within reach (``L1 + L2`` and ``|L1 - L2|``
with a margin :data:`REACH_MARGIN`), each width at most a fifth of its length.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from mechatron.controllers import operational_space_pid, pid_gain_names
from mechatron.geometry import ALUMINIUM_DENSITY, LinkShape, PointMass, inertial_parameters
from mechatron.problems.base import CoDesignProblem
from mechatron.references import planar_path
from mechatron.simulation import SimulationSettings, tracking_and_effort_cost

GRAVITY = 9.81  # m/s^2
THICKNESS = 0.01  # m, along the joint axes
OVERHANG = 0.015  # m, plate behind hole C and beyond hole B
MOTOR_MASS, PAYLOAD_MASS = 0.3, 0.2  # kg, point masses at hole B of link 1 and link 2
TORQUE_LIMIT = (10.0, 5.0)  # N m, shoulder and elbow
TASK = (0.35, 0.15, 0.1, 2.0 * np.pi / 2.5)  # circle centre x, y (m), radius (m), rate (rad/s)
REACH_MARGIN = 0.02  # m
NOMINAL_LENGTHS = (0.3, 0.3)  # m: the initial joint angles put this arm's end effector on the path start
VARIABLE_NAMES = ["L1", "w1", "L2", "w2"] + pid_gain_names(2)
XL = [0.15, 0.01, 0.15, 0.01, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
XU = [0.45, 0.06, 0.45, 0.06, 20000.0, 20000.0, 300.0, 20000.0, 20000.0, 300.0]
PARAMETER_NAMES = ("m1", "lc1", "gamma1", "I1", "l1", "m2", "lc2", "gamma2", "I2", "l2")


@functools.lru_cache(maxsize=1)
def model():
    """The arm's :class:`~mechatron.modeling.LagrangianModel` (built once per process)."""
    import sympy as sp

    from mechatron.modeling import LagrangianModel

    q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2", real=True)
    m1, lc1, gamma1, I1, l1, m2, lc2, gamma2, I2, l2 = params = sp.symbols(" ".join(PARAMETER_NAMES), real=True)

    def rate(expr):
        return sp.diff(expr, q1) * dq1 + sp.diff(expr, q2) * dq2

    com1 = (lc1 * sp.cos(q1 + gamma1), lc1 * sp.sin(q1 + gamma1))
    com2 = (l1 * sp.cos(q1) + lc2 * sp.cos(q1 + q2 + gamma2), l1 * sp.sin(q1) + lc2 * sp.sin(q1 + q2 + gamma2))
    T = (m1 * (rate(com1[0]) ** 2 + rate(com1[1]) ** 2) + I1 * dq1 ** 2
         + m2 * (rate(com2[0]) ** 2 + rate(com2[1]) ** 2) + I2 * (dq1 + dq2) ** 2) / 2
    V = GRAVITY * (m1 * com1[1] + m2 * com2[1])
    tip = [l1 * sp.cos(q1) + l2 * sp.cos(q1 + q2), l1 * sp.sin(q1) + l2 * sp.sin(q1 + q2)]
    return LagrangianModel(coordinates=[q1, q2], velocities=[dq1, dq2], parameters=list(params),
                           kinetic_energy=T, potential_energy=V, outputs=tip)


@numba.njit(cache=True)
def circle_reference(theta, t, r, dr):
    """The end effector's desired position (m) on the circle :data:`TASK` and its rate (m/s)."""
    r[0], r[1], dr[0], dr[1] = planar_path(0.0, TASK[0], TASK[1], TASK[2], TASK[3], 0.0, t)
    return True


def initial_angles(lengths=NOMINAL_LENGTHS) -> tuple[float, float]:
    """Elbow-down joint angles (rad) putting an arm of ``lengths`` on the path's start ``(cx + R, cy)``."""
    a, b = lengths
    x, y = TASK[0] + TASK[2], TASK[1]
    q2 = -np.arccos((x * x + y * y - a * a - b * b) / (2 * a * b))
    q1 = np.arctan2(y, x) - np.arctan2(b * np.sin(q2), a + b * np.cos(q2))
    return float(q1), float(q2)


@functools.lru_cache(maxsize=1)
def closed_loop():
    """The arm's closed loop: generated plant parts and lane twins, the library's PID and cost."""
    return model().closed_loop(reference=circle_reference, control=operational_space_pid,
                               running_cost=tracking_and_effort_cost, n_costs=2, reference_is_time_only=True)


class PlanarRR(CoDesignProblem):
    """The two-link planar arm (10 variables, 2 objectives); see the module docstring.

    Parameters
    ----------
    integrator : "rk4" (default) or "euler"; dt : s (0.005); final_time : s (5)
    torque_limit : (2,) N m; density : kg/m^3 of the links; executor : None or a ``distributed.Client``
    """

    output_labels = (("x", "m"), ("y", "m"))

    def __init__(self, *, integrator: str = "rk4", dt: float = 0.005, final_time: float = 5.0,
                 torque_limit=TORQUE_LIMIT, density: float = ALUMINIUM_DENSITY, executor=None):
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density must be a positive number (kg/m^3), got {density!r}")
        limits = tuple(float(v) for v in np.broadcast_to(np.asarray(torque_limit, dtype=float), (2,)))
        if not all(np.isfinite(v) and v > 0 for v in limits):
            raise ValueError(f"torque_limit must be two positive numbers (N m), got {torque_limit!r}")
        self.density = float(density)
        reach = float(np.hypot(TASK[0], TASK[1]))
        self.reach = (reach - TASK[2], reach + TASK[2])  # nearest and farthest points of the circle, m
        super().__init__(
            xl=XL, xu=XU, variable_names=VARIABLE_NAMES, objective_names=["J1", "J2"],
            objective_labels=["J1, mean squared tracking error (m²)", "J2, mean squared torque (N² m²)"],
            static_constraint_names=["farthest point within reach", "nearest point within reach",
                                     "w1 <= L1/5", "w2 <= L2/5"],
            static_constraint_scale=[0.1, 0.1, 0.01, 0.01],
            closed_loop=closed_loop(),
            settings=SimulationSettings(initial_state=(*initial_angles(), 0.0, 0.0, 0.0, 0.0), input_limit=limits,
                                        dt=dt, final_time=final_time, integrator=integrator),
            executor=executor)

    def link_shapes(self, X) -> list[LinkShape]:
        """The two links' :class:`LinkShape` of designs ``X`` (N, 10), fields (N,)."""
        X = self.check_designs(X)
        return [LinkShape(a=X[:, 2 * k], b=OVERHANG, c=X[:, 2 * k + 1], d=OVERHANG, e=THICKNESS) for k in range(2)]

    def physical_parameters(self, X) -> dict[str, np.ndarray]:
        """Masses (kg), centre-of-mass distances (m) and angles (rad), inertias about the centres
        of mass (kg m^2), lengths (m), each (N, 2), and the gains (N, 6)."""
        X = self.check_designs(X)
        props = []
        for k, shape in enumerate(self.link_shapes(X)):
            lump = PointMass(mass=MOTOR_MASS if k == 0 else PAYLOAD_MASS, x=shape.a, y=0.0)
            props.append(inertial_parameters(shape, (lump,), self.density))

        def stack(attr):
            return np.stack([np.broadcast_to(getattr(p, attr), (len(X),)) for p in props], axis=1)

        return dict(mass=stack("mass"), com_distance=stack("com_distance"), com_angle=stack("com_angle"),
                    inertia=stack("inertia"), length=X[:, [0, 2]].copy(), gains=X[:, 4:10].copy())

    def design_map(self, X):
        """``X`` (N, 10) -> ``theta`` (N, 16) through the model's parameter names."""
        p = self.physical_parameters(X)
        values = {}
        for k in range(2):
            values.update({f"m{k + 1}": p["mass"][:, k], f"lc{k + 1}": p["com_distance"][:, k],
                           f"gamma{k + 1}": p["com_angle"][:, k], f"I{k + 1}": p["inertia"][:, k],
                           f"l{k + 1}": p["length"][:, k]})
        return model().pack_parameters(values, gains=p["gains"])

    def physically_valid(self, theta):
        """Positive masses, inertias and lengths of both links."""
        return np.all(theta[:, [0, 3, 4, 5, 8, 9]] > 0, axis=1)

    def static_constraints(self, X):
        """Reach (m) and the width ratios (m), each ``<= 0`` feasible."""
        L1, w1, L2, w2 = X[:, 0], X[:, 1], X[:, 2], X[:, 3]
        near, far = self.reach
        return np.column_stack([far + REACH_MARGIN - (L1 + L2), np.abs(L1 - L2) - (near - REACH_MARGIN),
                                w1 - L1 / 5.0, w2 - L2 / 5.0])

    def describe(self) -> dict:
        """Name, settings, task and the generated model's key, for result files."""
        s = self.settings
        return {"problem": "planar-rr", "integrator": s.integrator, "dt": s.dt, "final_time": s.final_time,
                "initial_state": list(s.initial_state), "torque_limit": list(s.input_limit), "density": self.density,
                "task": {"centre": list(TASK[:2]), "radius": TASK[2], "rate": TASK[3]},
                "model_key": model().generated(3 * 2).MODEL_KEY}
