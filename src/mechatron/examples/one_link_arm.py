"""A one-link arm: the smallest study case, built without touching the simulator.

A uniform aluminium bar of length ``L`` (m), in-plane width ``w`` (m) and fixed
thickness :data:`THICKNESS` turns about a pivot at one end in a vertical plane. The
angle ``q`` (rad) is measured from the horizontal, counter-clockwise positive, with
gravity along -y, so the equation of motion is

    (I + m lc^2) ddq + m g lc cos q = u        (u: joint torque, N m)

with ``m`` (kg), ``lc = L/2`` (m) and ``I = m (L^2 + w^2)/12`` (kg m^2, about the centre
of mass). A joint PID tracks ``q_d(t) = 0.5 sin(2 t)`` rad.

Design ``X = [L, w, kp, ki, kd]`` (m, m, N m/rad, N m/(rad s), N m s/rad); kernel
parameters ``theta = [m, lc, I, kp, ki, kd]`` (plant first, gains last). Objectives:
tracking ISE ``int e^2 dt`` (rad^2 s) and effort ``int u^2 dt`` (N^2 m^2 s). Constraints:
``|u| <= 5 N m`` and ``w <= L/5``.
"""

from __future__ import annotations

import numba
import numpy as np

from mechatron.controllers import joint_pid, pid_gain_names
from mechatron.geometry import ALUMINIUM_DENSITY, LinkShape, inertial_parameters
from mechatron.problems import CoDesignProblem, register_problem
from mechatron.simulation import ClosedLoop, SimulationSettings, tracking_and_effort_cost

GRAVITY = 9.81  # m/s^2
THICKNESS = 0.01  # m, along the joint axis
TORQUE_LIMIT = 5.0  # N m
AMPLITUDE, FREQUENCY = 0.5, 2.0  # rad, rad/s


@numba.njit(cache=True)
def reference(theta, t, r, dr):
    """``q_d = A sin(w t)`` (rad) and its exact rate (rad/s)."""
    r[0] = AMPLITUDE * np.sin(FREQUENCY * t)
    dr[0] = AMPLITUDE * FREQUENCY * np.cos(FREQUENCY * t)
    return True


@numba.njit(cache=True)
def output(theta, q, dq, y, dy, Jy):
    """The controlled output is the joint angle: ``y = q``, ``dy = dq``, ``Jy = [[1]]``."""
    y[0] = q[0]
    dy[0] = dq[0]
    Jy[0, 0] = 1.0
    return True


@numba.njit(cache=True)
def dynamics(theta, q, dq, u, ddq):
    """``ddq = (u - m g lc cos q) / (I + m lc^2)`` (rad/s^2); False if the inertia is not positive."""
    m, lc, inertia = theta[0], theta[1], theta[2]
    j = inertia + m * lc * lc  # about the pivot, kg m^2
    if not j > 0.0:
        return False
    ddq[0] = (u[0] - m * GRAVITY * lc * np.cos(q[0])) / j
    return True


CLOSED_LOOP = ClosedLoop(reference=reference, output=output, control=joint_pid, dynamics=dynamics,
                         running_cost=tracking_and_effort_cost,
                         n_joints=1, n_outputs=1, n_inputs=1, n_costs=2, n_parameters=6)


class OneLinkArm(CoDesignProblem):
    """The one-link arm (5 variables, 2 objectives); see the module docstring.

    Parameters
    ----------
    integrator : "euler" or "rk4" (default); dt : s (0.001); final_time : s (5)
    torque_limit : N m; density : kg/m^3; executor : None or a ``distributed.Client``
    """

    def __init__(self, *, integrator="rk4", dt=0.001, final_time=5.0, torque_limit=TORQUE_LIMIT,
                 density=ALUMINIUM_DENSITY, executor=None):
        self.density = float(density)
        super().__init__(
            xl=[0.2, 0.01, 0.0, 0.0, 0.0], xu=[0.6, 0.06, 100.0, 100.0, 1.0],
            variable_names=["L", "w"] + pid_gain_names(1), objective_names=["ISE", "effort"],
            static_constraint_names=["w <= L/5"], static_constraint_scale=[0.05],
            closed_loop=CLOSED_LOOP,
            settings=SimulationSettings(initial_state=(0.0, 0.0, 0.0), input_limit=(torque_limit,),
                                        dt=dt, final_time=final_time, integrator=integrator),
            executor=executor)

    def design_map(self, X):
        """``[L, w, kp, ki, kd]`` (N, 5) -> ``theta = [m, lc, I, kp, ki, kd]`` (N, 6)."""
        bar = LinkShape(a=X[:, 0], b=0.0, c=X[:, 1], d=0.0, e=THICKNESS)
        p = inertial_parameters(bar, density=self.density)
        return np.column_stack([p.mass, p.com_distance, p.inertia, X[:, 2:5]])

    def static_constraints(self, X):
        """``w - L/5`` (m), <= 0 feasible."""
        return X[:, 1:2] - X[:, 0:1] / 5.0

    def objectives_from_costs(self, costs):
        """Integrals as they are (the default would divide by the horizon)."""
        return costs

    def describe(self):
        """Name and settings, for result files (read by :mod:`mechatron.io` where present)."""
        s = self.settings
        return {"problem": "one-link-arm", "integrator": s.integrator, "dt": s.dt,
                "final_time": s.final_time, "torque_limit": s.input_limit[0], "density": self.density}


register_problem("one-link-arm", OneLinkArm)
