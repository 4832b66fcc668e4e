"""Independent SymPy/numpy oracles for the 5R parallel robot of seed 001.

Nothing here imports :mod:`mechatron.plants.five_bar`: this module is what the
plant is tested against (``tests/test_five_bar_plant.py``).

Free system (seed 001 section 2.1): two serial chains cut at the end effector.
Chain 1: motor at (0, 0), link 1 (angle ``q1``) then link 3 (relative angle
``q3``); chain 2: motor at (a5, 0), link 2 (``q2``) then link 4 (relative
``q4``); ``q' = [q1, q2, q3, q4]``.  Link i's centre of mass lies at distance
``lc_i`` and angle ``gamma_i`` from its own axis; ``I_i`` is about the centre
of mass.  Gravity ``g`` along -y.

* ``derive()`` builds D', C' (Christoffel symbols), g' from the Lagrangian,
  the loop closure phi, its Jacobian Phi, the end-effector position, and the
  printed eq. 2-9 and 17 as transcribed from the paper, all lambdified with
  arguments ``(*PARAM_SYMS, *Q, *DQ)`` (see :func:`param_args`).
* ``passive_angles_geometric`` closes the loop by intersecting two circles.
* ``printed_passive_angles`` evaluates eq. 7-8 as printed (atan or atan2).
* ``lagrange_accelerations`` solves the free chains with the closure enforced
  by Lagrange multipliers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import sympy as sp
from symbolic import christoffel_coriolis

# --------------------------------------------------------------------------
# Symbols
# --------------------------------------------------------------------------
A_SYM = sp.symbols("a1:6", positive=True)  # a1..a5, m
M_SYM = sp.symbols("m1:5", positive=True)  # kg
LC_SYM = sp.symbols("lc1:5", positive=True)  # m
GAM_SYM = sp.symbols("gm1:5", real=True)  # rad
I_SYM = sp.symbols("I1:5", positive=True)  # kg m^2
GRAV = sp.Symbol("g", positive=True)  # m/s^2
Q = sp.symbols("q1:5", real=True)  # q' = [q1, q2, q3, q4]
DQ = sp.symbols("dq1:5", real=True)

a1, a2, a3, a4, a5 = A_SYM
m1, m2, m3, m4 = M_SYM
lc1, lc2, lc3, lc4 = LC_SYM
gm1, gm2, gm3, gm4 = GAM_SYM
I1, I2, I3, I4 = I_SYM
q1, q2, q3, q4 = Q
dq1, dq2, dq3, dq4 = DQ
g = GRAV

PARAM_SYMS = (*A_SYM, *M_SYM, *LC_SYM, *GAM_SYM, *I_SYM, GRAV)
cos, sin = sp.cos, sp.sin


def _e(angle):
    return sp.Matrix([cos(angle), sin(angle)])


# --------------------------------------------------------------------------
# The mechanism, from its geometry
# --------------------------------------------------------------------------
def com_positions():
    """Centres of mass of links 1..4, each (2, 1), m."""
    base2 = sp.Matrix([a5, 0])
    return [
        lc1 * _e(q1 + gm1),
        base2 + lc2 * _e(q2 + gm2),
        a1 * _e(q1) + lc3 * _e(q1 + q3 + gm3),
        base2 + a2 * _e(q2) + lc4 * _e(q2 + q4 + gm4),
    ]


LINK_RATES = (dq1, dq2, dq1 + dq3, dq2 + dq4)  # absolute angular rates of links 1..4


def chain_tips():
    """End of chain 1 (link 3) and of chain 2 (link 4), each (2, 1), m."""
    tip1 = a1 * _e(q1) + a3 * _e(q1 + q3)
    tip2 = sp.Matrix([a5, 0]) + a2 * _e(q2) + a4 * _e(q2 + q4)
    return tip1, tip2


def kinetic_energy():
    dqv = sp.Matrix(DQ)
    K = 0
    for r, m, inertia, w in zip(com_positions(), M_SYM, I_SYM, LINK_RATES):
        v = r.jacobian(Q) * dqv
        K += m * (v.T * v)[0] / 2 + inertia * w**2 / 2
    return K


def potential_energy():
    return sum(m * g * r[1] for r, m in zip(com_positions(), M_SYM))


# --------------------------------------------------------------------------
# Printed forms (seed 001, eq. 2-9 and 17), transcribed as printed
# --------------------------------------------------------------------------
def printed_free_mass_matrix():
    """Eq. (2) with (5)."""
    D11 = m1 * lc1**2 + I1 + I3 + m3 * (a1**2 + lc3**2 + 2 * a1 * lc3 * cos(q3 + gm3))
    D22 = m2 * lc2**2 + I2 + I4 + m4 * (a2**2 + lc4**2 + 2 * a2 * lc4 * cos(q4 + gm4))
    D13 = m3 * (lc3**2 + a1 * lc3 * cos(q3 + gm3)) + I3
    D24 = m4 * (lc4**2 + a2 * lc4 * cos(q4 + gm4)) + I4
    D33 = m3 * lc3**2 + I3
    D44 = m4 * lc4**2 + I4
    return sp.Matrix(
        [[D11, 0, D13, 0], [0, D22, 0, D24], [D13, 0, D33, 0], [0, D24, 0, D44]]
    )


def printed_free_coriolis_matrix():
    """Eq. (3) with (5)."""
    h1 = -m3 * a1 * lc3 * sin(q3 + gm3)
    h2 = -m4 * a2 * lc4 * sin(q4 + gm4)
    return sp.Matrix(
        [
            [h1 * dq3, 0, h1 * (dq1 + dq3), 0],
            [0, h2 * dq4, 0, h2 * (dq2 + dq4)],
            [-h1 * dq1, 0, 0, 0],
            [0, -h2 * dq2, 0, 0],
        ]
    )


def printed_free_gravity():
    """Eq. (4)."""
    return g * sp.Matrix(
        [
            m1 * lc1 * cos(q1 + gm1) + m3 * a1 * cos(q1) + m3 * lc3 * cos(q1 + q3 + gm3),
            m2 * lc2 * cos(q2 + gm2) + m4 * a2 * cos(q2) + m4 * lc4 * cos(q2 + q4 + gm4),
            m3 * lc3 * cos(q1 + q3 + gm3),
            m4 * lc4 * cos(q2 + q4 + gm4),
        ]
    )


def printed_constraint():
    """Eq. (6)."""
    return sp.Matrix(
        [
            a1 * cos(q1) + a3 * cos(q1 + q3) - a2 * cos(q2) - a4 * cos(q2 + q4) - a5,
            a1 * sin(q1) + a3 * sin(q1 + q3) - a2 * sin(q2) - a4 * sin(q2 + q4),
        ]
    )


def _sin_s():
    return sin(q1 - q2 + q3 - q4)


def printed_rho():
    """Eq. (9), rho(q') (4, 2)."""
    s = _sin_s()
    return sp.Matrix(
        [
            [1, 0],
            [0, 1],
            [-a1 * sin(q1 - q2 - q4) / (a3 * s) - 1, -a2 * sin(q4) / (a3 * s)],
            [a1 * sin(q3) / (a4 * s), -a2 * sin(q1 - q2 + q3) / (a4 * s) - 1],
        ]
    )


def printed_psi(typo: bool = True):
    """psi_q'(q') of eq. (9) (4, 4); ``typo=True`` keeps the printed (2, 2) entry
    ``-a2 cos(q1') - a4 cos(q2'+q4')``, ``False`` puts ``cos(q2')`` there."""
    psi22 = -a2 * cos(q1 if typo else q2) - a4 * cos(q2 + q4)
    return sp.Matrix(
        [
            [-a1 * sin(q1) - a3 * sin(q1 + q3), a2 * sin(q2) + a4 * sin(q2 + q4),
             -a3 * sin(q1 + q3), a4 * sin(q2 + q4)],
            [a1 * cos(q1) + a3 * cos(q1 + q3), psi22, a3 * cos(q1 + q3), -a4 * cos(q2 + q4)],
            [1, 0, 0, 0],
            [0, 1, 0, 0],
        ]
    )


def printed_jacobian():
    """Eq. (17), d(x, y)/d(q1, q2) (2, 2)."""
    s = _sin_s()
    return sp.Matrix(
        [
            [-a1 * sin(q2 + q4) * sin(q3) / s, a2 * sin(q1 + q3) * sin(q4) / s],
            [a1 * cos(q2 + q4) * sin(q3) / s, -a2 * cos(q1 + q3) * sin(q4) / s],
        ]
    )


# --------------------------------------------------------------------------
# Derivation
# --------------------------------------------------------------------------
def _time_derivative(expr):
    return sum((sp.diff(expr, Q[k]) * DQ[k] for k in range(4)), sp.zeros(*expr.shape))


@dataclass
class Derived:
    """Lambdified functions of ``(*param_args, *q', [*dq'])``; see module doc."""

    sym: dict
    num: dict


def derive() -> Derived:
    """Derive the free and reduced model symbolically (no simplification)."""
    K = kinetic_energy()
    P = potential_energy()
    D = sp.hessian(K, DQ)
    C = christoffel_coriolis(D, Q, DQ)
    G = sp.Matrix([sp.diff(P, qi) for qi in Q])
    tip1, tip2 = chain_tips()
    phi = tip1 - tip2
    Phi = phi.jacobian(Q)
    Phidot = _time_derivative(Phi)
    rho_p = printed_rho()
    psi_typo = printed_psi(typo=True)
    psi_ok = printed_psi(typo=False)
    sym = dict(
        K=K, P=P, D=D, C=C, G=G, phi=phi, Phi=Phi, Phidot=Phidot, tip=tip1,
        tip_jac=tip1.jacobian(Q),
        printed_D=printed_free_mass_matrix(),
        printed_C=printed_free_coriolis_matrix(),
        printed_G=printed_free_gravity(),
        printed_phi=printed_constraint(),
        printed_rho=rho_p,
        printed_psi_typo=psi_typo,
        printed_psi_fixed=psi_ok,
        printed_psidot_typo=_time_derivative(psi_typo),
        printed_psidot_fixed=_time_derivative(psi_ok),
        printed_J=printed_jacobian(),
    )
    a_q = (*PARAM_SYMS, *Q)
    a_qd = (*PARAM_SYMS, *Q, *DQ)
    needs_dq = {"K", "C", "Phidot", "printed_C", "printed_psidot_typo", "printed_psidot_fixed"}
    num = {}
    for name, expr in sym.items():
        args = a_qd if name in needs_dq else a_q
        f = sp.lambdify(args, expr, modules="numpy")
        num[name] = _wrap(f)
    return Derived(sym=sym, num=num)


def printed_rho_dot(d: Derived, pargs, qp, dqp, typo=True):
    """rho_dot = -psi^-1 psi_dot rho of eq. (9), with the printed (``typo=True``)
    or the corrected psi(2, 2), (4, 2)."""
    key = "typo" if typo else "fixed"
    psi = d.num["printed_psi_" + key](*pargs, *qp)
    psidot = d.num["printed_psidot_" + key](*pargs, *qp, *dqp)
    rho = d.num["printed_rho"](*pargs, *qp)
    return -np.linalg.solve(psi, psidot @ rho)


def _wrap(f):
    def call(*args):
        return np.asarray(f(*args), dtype=float).squeeze()

    return call


# --------------------------------------------------------------------------
# Numeric parameter sets
# --------------------------------------------------------------------------
@dataclass
class NumParams:
    """Plain arrays: length (5,) a1..a5, m; mass, com_distance, com_angle, inertia (4,)."""

    length: np.ndarray
    mass: np.ndarray
    com_distance: np.ndarray
    com_angle: np.ndarray
    inertia: np.ndarray


def param_args(p: NumParams, gravity: float = 9.81) -> tuple:
    """Arguments matching :data:`PARAM_SYMS`."""
    return (*p.length, *p.mass, *p.com_distance, *p.com_angle, *p.inertia, gravity)


def random_params(rng: np.random.Generator) -> NumParams:
    """Random physical parameters of a 5R robot whose loop closes for many q."""
    return NumParams(
        length=np.array([
            rng.uniform(0.08, 0.2), rng.uniform(0.08, 0.2),
            rng.uniform(0.25, 0.4), rng.uniform(0.25, 0.4), rng.uniform(0.2, 0.4),
        ]),
        mass=rng.uniform(0.1, 1.0, 4),
        com_distance=rng.uniform(0.01, 0.25, 4),
        com_angle=rng.uniform(-math.pi, math.pi, 4),
        inertia=rng.uniform(1e-4, 1e-2, 4),
    )


# --------------------------------------------------------------------------
# Independent closed-chain computations (plain numpy)
# --------------------------------------------------------------------------
def elbows(length, q):
    """Distal joints A of link 1 and B of link 2, each (2,), m."""
    a = np.asarray(length, dtype=float)
    A = a[0] * np.array([math.cos(q[0]), math.sin(q[0])])
    B = np.array([a[4], 0.0]) + a[1] * np.array([math.cos(q[1]), math.sin(q[1])])
    return A, B


def _cross(u, v):
    return float(u[0] * v[1] - u[1] * v[0])


def passive_angles_geometric(length, q, assembly=1):
    """[q3, q4] by intersecting the circles (A, a3) and (B, a4).

    ``assembly=+1`` puts the end effector to the left of A -> B (above AB when
    A -> B points along +x), ``-1`` to the right.  Returns None when the loop
    cannot close.
    """
    a = np.asarray(length, dtype=float)
    A, B = elbows(a, q)
    d_vec = B - A
    d = float(np.hypot(*d_vec))
    if d > a[2] + a[3] or d < abs(a[2] - a[3]) or d == 0.0:
        return None
    u = d_vec / d
    along = (a[2] ** 2 - a[3] ** 2 + d * d) / (2 * d)
    h = math.sqrt(max(a[2] ** 2 - along * along, 0.0))
    normal = np.array([-u[1], u[0]])  # left of A -> B
    c = A + along * u + assembly * h * normal
    q13 = math.atan2(c[1] - A[1], c[0] - A[0])
    q24 = math.atan2(c[1] - B[1], c[0] - B[0])
    return np.array([q13 - q[0], q24 - q[1]])


def assembly_of(length, qp):
    """+1 when the end effector is left of A -> B, -1 when right."""
    A, B = elbows(length, qp[:2])
    c = A + length[2] * np.array([math.cos(qp[0] + qp[2]), math.sin(qp[0] + qp[2])])
    return 1 if _cross(B - A, c - A) > 0 else -1


def ik_mode_of(length, qp):
    """IK mode (s1, s2) of a configuration: the sign of each chain's acos term,
    i.e. on which side of the line motor -> end effector its elbow lies."""
    A, B = elbows(length, qp[:2])
    c = A + length[2] * np.array([math.cos(qp[0] + qp[2]), math.sin(qp[0] + qp[2])])
    base2 = np.array([length[4], 0.0])
    s1 = 1 if _cross(c, A) > 0 else -1
    s2 = 1 if _cross(c - base2, B - base2) > 0 else -1
    return s1, s2


def printed_passive_angles(length, q, root=1, use_atan2=True):
    """Eq. (7)-(8) as printed; ``use_atan2=False`` reads tan^-1 as the
    single-argument arctangent of the printed ratio."""
    a1_, a2_, a3_, a4_, a5_ = np.asarray(length, dtype=float)
    q1_, q2_ = q
    Z4 = a2_ * math.cos(q2_) - a1_ * math.cos(q1_) + a5_
    Z5 = a2_ * math.sin(q2_) - a1_ * math.sin(q1_)
    Z1 = 2 * a4_ * Z4
    Z2 = 2 * a4_ * Z5
    Z3 = a3_**2 - a4_**2 - Z4**2 - Z5**2
    disc = Z1**2 + Z2**2 - Z3**2
    if disc < 0:
        return None
    r = root * math.sqrt(disc)
    if use_atan2:
        q24 = math.atan2(Z2, Z1) + math.atan2(r, Z3)
    else:
        q24 = math.atan(Z2 / Z1) + math.atan(r / Z3)
    q4_ = q24 - q2_
    num = Z5 + a4_ * math.sin(q2_ + q4_)
    den = Z4 + a4_ * math.cos(q2_ + q4_)
    q13 = math.atan2(num, den) if use_atan2 else math.atan(num / den)
    return np.array([q13 - q1_, q4_])


def rho_from_null_space(Phi):
    """rho (4, 2) with Phi rho = 0 and top rows I: [I; -Phi_u^-1 Phi_a]."""
    Phi = np.asarray(Phi, dtype=float)
    return np.vstack([np.eye(2), -np.linalg.solve(Phi[:, 2:], Phi[:, :2])])


def lagrange_accelerations(d: Derived, pargs, qp, dqp, tau):
    """ddq' (4,) and lambda (2,) of the free chains with the loop closure held by
    Lagrange multipliers: [D' Phi^T; Phi 0][ddq'; -lambda] = [tau~ - C'dq' - g';
    -dPhi dq']."""
    D = d.num["D"](*pargs, *qp)
    C = d.num["C"](*pargs, *qp, *dqp)
    G = d.num["G"](*pargs, *qp)
    Phi = d.num["Phi"](*pargs, *qp)
    Phidot = d.num["Phidot"](*pargs, *qp, *dqp)
    kkt = np.zeros((6, 6))
    kkt[:4, :4] = D
    kkt[:4, 4:] = Phi.T
    kkt[4:, :4] = Phi
    tau_t = np.array([tau[0], tau[1], 0.0, 0.0])
    rhs = np.concatenate([tau_t - C @ dqp - G, -Phidot @ dqp])
    sol = np.linalg.solve(kkt, rhs)
    return sol[:4], -sol[4:]


def wrap(angle):
    """Angle(s) wrapped to (-pi, pi]."""
    return -((-np.asarray(angle, dtype=float) + math.pi) % (2 * math.pi) - math.pi)
