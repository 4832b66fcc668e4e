"""An under-actuated cart-pole (``"cart-pole"``), built only through :mod:`mechatron.modeling`.

A cart of mass :data:`CART_MASS` on a horizontal rail carries a pole: an aluminium bar
(:class:`~mechatron.geometry.LinkShape`, length ``L`` between the pivot hole and the tip hole,
width ``w``, overhangs :data:`OVERHANG`, thickness :data:`THICKNESS`) with a tip mass ``m_tip``
at the far hole. Coordinates: the cart's position ``x`` (m) and the pole's angle ``th`` from
the upright (rad, positive leaning toward +x); the only input is the force on the cart, so the
input matrix is ``B = [1, 0]^T`` (N). Balanced from the initial tilt :data:`INITIAL_TILT` back to
``x = th = 0`` by full state feedback with integral action, ``u = sum_i (kp_i e_i + ki_i int e_i +
kd_i de_i)`` over the outputs ``(x, th)`` (:func:`mechatron.controllers.summed_pid`; the gains of a
stabilising law are negative), under the force limit :data:`FORCE_LIMIT`.

Design ``X = [L, w, m_tip, kp1, ki1, kd1, kp2, ki2, kd2]`` (m, m, kg, then the gains);
``theta = [M, m, lc, I, gains]`` (cart mass, pole mass, pivot to centre of mass, pole inertia
about its centre of mass). Objectives (time averages): ``J1 = (1/tf) int x^2 + th^2 dt`` (m^2 + rad^2),
``J2 = (1/tf) int u^2 dt`` (N^2). Static constraint: the width at most a tenth of the length.
"""

from __future__ import annotations

import functools

import numba
import numpy as np

from mechatron.controllers import pid_gain_names, summed_pid
from mechatron.geometry import ALUMINIUM_DENSITY, LinkShape, PointMass, inertial_parameters
from mechatron.problems.base import CoDesignProblem
from mechatron.simulation import SimulationSettings, tracking_and_effort_cost

GRAVITY = 9.81  # m/s^2
CART_MASS = 0.5  # kg
THICKNESS = 0.01  # m
OVERHANG = 0.01  # m
FORCE_LIMIT = 20.0  # N
INITIAL_TILT = 0.2  # rad
VARIABLE_NAMES = ["L", "w", "m_tip"] + pid_gain_names(2)
XL = [0.2, 0.01, 0.0, -100.0, -20.0, -60.0, -300.0, -50.0, -60.0]
XU = [0.8, 0.05, 0.3, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]


@functools.lru_cache(maxsize=1)
def model():
    """The cart-pole's :class:`~mechatron.modeling.LagrangianModel`, input matrix ``[1, 0]^T``."""
    import sympy as sp

    from mechatron.modeling import LagrangianModel

    x, th, dx, dth = sp.symbols("x th dx dth", real=True)
    M, m, lc, I = params = sp.symbols("M m lc I", real=True)
    px, py = x + lc * sp.sin(th), lc * sp.cos(th)  # the pole's centre of mass
    vx, vy = sp.diff(px, x) * dx + sp.diff(px, th) * dth, sp.diff(py, th) * dth
    T = M * dx ** 2 / 2 + m * (vx ** 2 + vy ** 2) / 2 + I * dth ** 2 / 2
    return LagrangianModel(coordinates=[x, th], velocities=[dx, dth], parameters=list(params), kinetic_energy=T,
                           potential_energy=GRAVITY * m * py, outputs=[x, th], input_matrix=[[1], [0]])


@numba.njit(cache=True)
def upright(theta, t, r, dr):
    """The set point: the cart at 0 m, the pole upright (0 rad), at rest."""
    r[0], r[1], dr[0], dr[1] = 0.0, 0.0, 0.0, 0.0
    return True


@functools.lru_cache(maxsize=1)
def closed_loop():
    """The cart-pole's closed loop: generated plant parts and lane twins, the summed PID."""
    return model().closed_loop(reference=upright, control=summed_pid, running_cost=tracking_and_effort_cost,
                               n_costs=2, reference_is_time_only=True)


class CartPole(CoDesignProblem):
    """The cart-pole (9 variables, 2 objectives); see the module docstring.

    Parameters
    ----------
    integrator : "rk4" (default) or "euler"; dt : s (0.005); final_time : s (5)
    force_limit : N; density : kg/m^3 of the pole; executor : None or a ``distributed.Client``
    """

    output_labels = (("x", "m"), ("th", "rad"))

    def __init__(self, *, integrator: str = "rk4", dt: float = 0.005, final_time: float = 5.0,
                 force_limit: float = FORCE_LIMIT, density: float = ALUMINIUM_DENSITY, executor=None):
        if not (np.isfinite(density) and density > 0):
            raise ValueError(f"density must be a positive number (kg/m^3), got {density!r}")
        if not (np.isfinite(force_limit) and force_limit > 0):
            raise ValueError(f"force_limit must be a positive number (N), got {force_limit!r}")
        self.density = float(density)
        super().__init__(
            xl=XL, xu=XU, variable_names=VARIABLE_NAMES, objective_names=["J1", "J2"],
            objective_labels=["J1, mean squared deviation (m² + rad²)", "J2, mean squared force (N²)"],
            static_constraint_names=["w <= L/10"], static_constraint_scale=[0.01],
            closed_loop=closed_loop(),
            settings=SimulationSettings(initial_state=(0.0, INITIAL_TILT, 0.0, 0.0, 0.0, 0.0),
                                        input_limit=(float(force_limit),), dt=dt, final_time=final_time,
                                        integrator=integrator),
            executor=executor)

    def link_shapes(self, X) -> list[LinkShape]:
        """The pole's :class:`LinkShape` of designs ``X`` (N, 9), fields (N,)."""
        X = self.check_designs(X)
        return [LinkShape(a=X[:, 0], b=OVERHANG, c=X[:, 1], d=OVERHANG, e=THICKNESS)]

    def physical_parameters(self, X) -> dict[str, np.ndarray]:
        """Cart and pole masses (kg), pivot to centre of mass (m), pole inertia about it (kg m^2), gains."""
        X = self.check_designs(X)
        (shape,) = self.link_shapes(X)
        p = inertial_parameters(shape, (PointMass(mass=X[:, 2], x=X[:, 0], y=0.0),), self.density)
        n = len(X)
        return dict(cart_mass=np.full(n, CART_MASS), pole_mass=np.broadcast_to(p.mass, (n,)).copy(),
                    com_distance=np.broadcast_to(p.com_distance, (n,)).copy(),
                    inertia=np.broadcast_to(p.inertia, (n,)).copy(), gains=X[:, 3:9].copy())

    def design_map(self, X):
        """``X`` (N, 9) -> ``theta = [M, m, lc, I, gains]`` (N, 10), through the model's names."""
        p = self.physical_parameters(X)
        return model().pack_parameters(dict(M=p["cart_mass"], m=p["pole_mass"], lc=p["com_distance"], I=p["inertia"]),
                                       gains=p["gains"])

    def physically_valid(self, theta):
        """Positive masses, centre-of-mass distance and inertia."""
        return np.all(theta[:, :4] > 0, axis=1)

    def static_constraints(self, X):
        """``w - L/10`` (m), <= 0 feasible."""
        return X[:, 1:2] - X[:, 0:1] / 10.0

    def describe(self) -> dict:
        """Name, settings and the generated model's key, for result files."""
        s = self.settings
        return {"problem": "cart-pole", "integrator": s.integrator, "dt": s.dt, "final_time": s.final_time,
                "initial_state": list(s.initial_state), "force_limit": s.input_limit[0], "density": self.density,
                "cart_mass": CART_MASS, "model_key": model().generated(6).MODEL_KEY}
