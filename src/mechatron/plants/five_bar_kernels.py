"""The five-bar's compiled parts and their layout: ``theta``'s blocks (:data:`THETA`), the
parameters, the complex-safe scalar helpers, the kinematics and dynamics of one state, and the
closed loop's parts (per-design constants once, one sincos per joint angle).

:mod:`mechatron.plants.five_bar` re-exports every name here and adds the clear one-state model
(plain numpy) the tests check these parts against; see its docstring for the model and the layout.
"""

from __future__ import annotations

from typing import NamedTuple

import numba
import numpy as np
from numba import types
from numba.extending import overload

from mechatron.layout import ParameterLayout
from mechatron.references import path_point, planar_path

FASTMATH = {"nsz", "arcp", "contract", "afn", "reassoc"}
"""LLVM's relaxed floating-point flags for the kernels, without ``nnan`` and ``ninf`` so
that NaN and inf still propagate and divergence is detected. The kernels also use numba's
``error_model="numpy"``: a division by zero gives inf or NaN (a failed design downstream),
never an exception, and the per-division zero checks go (about 10 % faster)."""
GRAVITY = 9.81  # m/s^2, along -y
SINGULARITY_TOLERANCE = 1e-3
"""Default: a pose with ``|sin(q1 - q2 + q3 - q4)| < 1e-3`` is singular (the passive
Jacobian ``Phi_p`` has ``det = a3 a4 sin(...)``; at 1e-3 its condition number is ~1e3)."""

THETA = ParameterLayout("five-bar", (
    ("length", 5), ("mass", 4), ("com_distance", 4), ("cos_com_angle", 4), ("sin_com_angle", 4), ("inertia", 4),
    ("gravity", 1), ("assembly", 1), ("singularity_tolerance", 1), ("task", 8), ("actuator", 5), ("gains", 6)))
"""The flat per-design parameter vector ``theta`` the kernels read (SI units): a1..a5, then links
1..4 per block (masses, centre-of-mass distances, cos and sin of their angles, inertias); g, the
assembly sign, the singularity tolerance; the task (kind, cx, cy, radius, omega, phase, ik sign 1,
ik sign 2); the actuator (dead-zone mode, b_r, b_l, m_r, m_l); the PID gains."""

LENGTH, MASS, COM_DISTANCE, COS_COM_ANGLE, SIN_COM_ANGLE, INERTIA = (
    THETA.slice(n) for n in ("length", "mass", "com_distance", "cos_com_angle", "sin_com_angle", "inertia"))
TASK, ACTUATOR, GAINS = THETA.slice("task"), THETA.slice("actuator"), THETA.slice("gains")
G_INDEX, ASSEMBLY_INDEX, TOL_INDEX = (THETA.start(n) for n in ("gravity", "assembly", "singularity_tolerance"))
I_LENGTH, I_MASS, I_COM_DISTANCE, I_COS_COM_ANGLE, I_SIN_COM_ANGLE, I_INERTIA = (
    THETA.start(n) for n in ("length", "mass", "com_distance", "cos_com_angle", "sin_com_angle", "inertia"))
"""Where each block starts in ``theta`` (ints: numba reads them as constants)."""
N_THETA = THETA.size
# the dead zone and its inverse share b_r, b_l, m_r, m_l (eq. 28: an exact inverse)
DEAD_ZONE_MODES = {"none": 0, "uncompensated": 1, "compensated": 2}
PATHS = {"circle": 0, "lemniscate": 1}
IK_MODES = ((1, -1), (-1, 1), (1, 1), (-1, -1))


class AssemblyError(ValueError):
    """The closed chain cannot be assembled (loop open, point out of reach) or is singular."""


class Parameters(NamedTuple):
    """Physical parameters of one 5R robot (SI units).

    length (5,) ``a1..a5`` (``a5`` the base); mass, com_distance, com_angle, inertia (4,)
    of links 1..4.
    """

    length: np.ndarray
    mass: np.ndarray
    com_distance: np.ndarray
    com_angle: np.ndarray
    inertia: np.ndarray


# -- complex-safe scalar helpers -------------------------------------------------------
def _atan2(y, x):
    return np.arctan2(y, x)


@overload(_atan2, inline="always")
def _atan2_overload(y, x):
    if isinstance(y, types.Complex) or isinstance(x, types.Complex):
        def impl(y, x):  # real atan2, exact first-order imaginary part (complex step)
            yr, xr = y.real, x.real
            return complex(np.arctan2(yr, xr), (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr))
        return impl
    return lambda y, x: np.arctan2(y, x)


# Cephes' atan (a rational approximation on |t| <= 0.66 after reduction), branch-free
_AT_P = (-8.750608600031904122785e-1, -1.615753718733365076637e1, -7.500855792314704667340e1,
         -1.228866684490136173410e2, -6.485021904942025371773e1)
_AT_Q = (2.485846490142306297962e1, 1.650270098316988542046e2, 4.328810604912902668951e2,
         4.853903996359136964868e2, 1.945506571482613964425e2)
_MOREBITS = 6.123233995736765886130e-17  # pi/2 - float(pi/2)


@numba.njit(cache=True, error_model="numpy", inline="always")
def atan2_lane(y, x):
    """``atan2(y, x)`` (rad, in [-pi, pi]) of reals without branches (selects only, so that a loop
    over designs vectorises), within 2 ulp of the C library's: the angle of ``min(|x|, |y|) /
    max(|x|, |y|)`` reduced by pi/4 above 0.66, Cephes' rational approximation, then the octant.
    ``atan2(0, 0)`` is 0; the signs of zeros are not told apart (``y < 0`` decides: ``atan2(-0.0, -1)`` is pi)."""
    ax, ay = abs(x), abs(y)
    swap = ay > ax
    big = ay if swap else ax
    small = ax if swap else ay
    reduced = small > 0.66 * big
    num = small - big if reduced else small
    den = small + big if reduced else big
    t = num / den if den > 0 else 0.0 * den
    z = t * t
    z2 = z * z  # Estrin's scheme: shorter dependency chains than Horner's
    p = (_AT_P[0] * z2 + (_AT_P[1] * z + _AT_P[2])) * z2 + (_AT_P[3] * z + _AT_P[4])
    q = ((z + _AT_Q[0]) * z2 + (_AT_Q[1] * z + _AT_Q[2])) * z2 + (_AT_Q[3] * z + _AT_Q[4])
    a = t + t * (z * p / q)
    a = np.pi / 4 + (a + 0.5 * _MOREBITS) if reduced else a
    a = (np.pi / 2 - a) + _MOREBITS if swap else a
    a = (np.pi - a) + 2.0 * _MOREBITS if x < 0 else a
    return -a if y < 0 else a


def _atan2_imag(y, x):
    return 0.0


@overload(_atan2_imag, inline="always")
def _atan2_imag_overload(y, x):
    """0.0 for reals; for complex arguments (complex step) ``i`` times the exact first-order
    imaginary part of ``atan2(y, x)``, as :func:`_atan2` has it."""
    if isinstance(y, types.Complex) or isinstance(x, types.Complex):
        def impl(y, x):
            yr, xr = y.real, x.real
            return complex(0.0, (xr * y.imag - yr * x.imag) / (xr * xr + yr * yr))
        return impl

    def impl_real(y, x):
        return 0.0
    return impl_real


@numba.njit(cache=True, error_model="numpy", inline="always")
def _atan2_v3(y, x):
    """:func:`atan2_lane` of the real parts, plus the complex step's imaginary part (a real sum is
    the angle plus 0.0). Not an overload of :func:`atan2_lane` itself: numba's inlining of an
    overload whose body has conditional expressions fails its own SSA checks (warnings)."""
    return atan2_lane(y.real, x.real) + _atan2_imag(y, x)


@numba.njit(cache=True, inline="always")
def _abs_real(z):
    """``|z|`` decided on the real part (analytic for the complex step)."""
    return z if z.real >= 0 else -z


# -- kinematics ------------------------------------------------------------------------
@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def configuration(theta, q1, q2):
    """Closed-chain pose of actuated angles ``(q1, q2)``.

    Returns ``(ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py)``: the
    cosines and sines of ``q1, q2, q1 + q3, q2 + q4, q3, q4``, ``S = sin(q1 - q2 + q3 - q4)``
    and the end effector ``(px, py)``. ``ok`` is False when the loop cannot close; the
    assembly sign ``theta[ASSEMBLY_INDEX]`` (+1: the end effector left of ``A -> B``) picks
    the circle intersection.
    """
    a1, a2, a3, a4, a5 = (theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 2],
                          theta[I_LENGTH + 3], theta[I_LENGTH + 4])
    c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
    ax, ay = a1 * c1, a1 * s1
    bx, by = a5 + a2 * c2, a2 * s2
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    zero = 0.0 * c1
    if not l2.real > 0:
        return False, c1, s1, c2, s2, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero
    length = np.sqrt(l2)
    inv_length = 1.0 / length  # reciprocals: one division each (v3)
    along = (a3 * a3 - a4 * a4 + l2) * (0.5 * inv_length)
    h2 = a3 * a3 - along * along
    if not h2.real >= 0:
        return False, c1, s1, c2, s2, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero
    height = theta[ASSEMBLY_INDEX] * np.sqrt(h2)
    ex, ey = dx * inv_length, dy * inv_length
    px = ax + along * ex - height * ey
    py = ay + along * ey + height * ex
    inv_a3, inv_a4 = 1.0 / a3, 1.0 / a4
    c13, s13 = (px - ax) * inv_a3, (py - ay) * inv_a3
    c24, s24 = (px - bx) * inv_a4, (py - by) * inv_a4
    c3, s3 = c1 * c13 + s1 * s13, c1 * s13 - s1 * c13
    c4, s4 = c2 * c24 + s2 * s24, c2 * s24 - s2 * c24
    S = s13 * c24 - c13 * s24
    return True, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def passive_jacobian(theta, c1, s1, c2, s2, c13, s13, c24, s24):
    """Passive rows of ``rho``: ``(r30, r31, r40, r41)`` with ``[dq3, dq4] = [[r30, r31], [r40, r41]] dq``.

    Solves ``Phi_p [dq3, dq4] = -Phi_a [dq1, dq2]`` by Cramer's rule (``det Phi_p = a3 a4 S``).
    Phi's columns (x row, y row): q1 ``(-a1 s1 - a3 s13, a1 c1 + a3 c13)``, q2 ``(a2 s2 + a4 s24,
    -a2 c2 - a4 c24)``, q3 ``(-a3 s13, a3 c13)``, q4 ``(a4 s24, -a4 c24)``.
    """
    return passive_rows(theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 2], theta[I_LENGTH + 3],
                        c1, s1, c2, s2, c13, s13, c24, s24)


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def passive_rows(a1, a2, a3, a4, c1, s1, c2, s2, c13, s13, c24, s24):
    """:func:`passive_jacobian` of the link lengths ``a1..a4`` (m) as scalars, branch-free (the lane
    kernel's dynamics share it)."""
    p11, p12 = -a3 * s13, a4 * s24
    p21, p22 = a3 * c13, -a4 * c24
    det = p11 * p22 - p12 * p21  # = a3 a4 S
    bx, by = a1 * s1 + a3 * s13, -(a1 * c1 + a3 * c13)
    inv_det = 1.0 / det
    r30, r40 = (bx * p22 - p12 * by) * inv_det, (p11 * by - bx * p21) * inv_det
    bx, by = -(a2 * s2 + a4 * s24), a2 * c2 + a4 * c24
    r31, r41 = (bx * p22 - p12 * by) * inv_det, (p11 * by - bx * p21) * inv_det
    return r30, r31, r40, r41


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def cartesian_jacobian(theta, c1, s1, c13, s13, r30, r31):
    """End-effector Jacobian d(x, y)/d(q1, q2) through links 1-3 (eq. 17): ``(J00, J01, J10, J11)``."""
    a1, a3 = theta[I_LENGTH], theta[I_LENGTH + 2]
    w1 = 1.0 + r30
    return -a1 * s1 - a3 * s13 * w1, -a3 * s13 * r31, a1 * c1 + a3 * c13 * w1, a3 * c13 * r31


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def inverse_kinematics_kernel(theta, x, y, vx, vy, r, dr):
    """Actuated angles ``r`` (2,) and rates ``dr`` (2,) reaching ``(x, y)`` at ``(vx, vy)``.

    SPEC 5: ``q1 = atan2(y, x) + s1 acos((r1^2 + a1^2 - a3^2) / (2 a1 r1))``,
    ``q2 = atan2(y, x - a5) + s2 acos((r2^2 + a2^2 - a4^2) / (2 a2 r2))``, with the signs
    ``s1, s2`` = ``theta[TASK][6:8]``. False where the point is out of reach.
    """
    a1, a2, a3, a4, a5 = (theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 2],
                          theta[I_LENGTH + 3], theta[I_LENGTH + 4])
    for k in range(2):
        if k == 0:
            dx, dy, a, b, sign = x, y, a1, a3, theta[TASK.start + 6]
        else:
            dx, dy, a, b, sign = x - a5, y, a2, a4, theta[TASK.start + 7]
        rr2 = dx * dx + dy * dy
        if not rr2.real > 0:
            return False
        rr = np.sqrt(rr2)
        c = (rr2 + a * a - b * b) / (2.0 * a * rr)
        if not (c.real > -1.0 and c.real < 1.0):
            return False
        root = np.sqrt(1.0 - c * c)
        r[k] = _atan2(dy, dx) + sign * np.arccos(c)
        drr = (dx * vx + dy * vy) / rr
        dc = (rr2 - a * a + b * b) / (2.0 * a * rr2) * drr
        dr[k] = (dx * vy - dy * vx) / rr2 - sign * dc / root
    return True


# -- compiled one-state parts (the plain functions below call them) -----------------------
@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def dynamics_kernel(theta, q, dq, u, ddq):
    """Reduced-model accelerations ``ddq`` (2,) under torques ``u`` (2,), eq. 9.

    False when the loop cannot close at ``q`` or the pose is singular
    (``|sin(q1 - q2 + q3 - q4)| < theta[TOL_INDEX]``).
    """
    ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py = configuration(theta, q[0], q[1])
    if not ok or not abs(S.real) >= theta[TOL_INDEX].real:
        return False
    a1, a2, a3, a4 = theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 2], theta[I_LENGTH + 3]
    m1, m2, m3, m4 = theta[I_MASS], theta[I_MASS + 1], theta[I_MASS + 2], theta[I_MASS + 3]
    l1, l2, l3, l4 = (theta[I_COM_DISTANCE], theta[I_COM_DISTANCE + 1],
                      theta[I_COM_DISTANCE + 2], theta[I_COM_DISTANCE + 3])
    cg1, cg2, cg3, cg4 = (theta[I_COS_COM_ANGLE], theta[I_COS_COM_ANGLE + 1],
                          theta[I_COS_COM_ANGLE + 2], theta[I_COS_COM_ANGLE + 3])
    sg1, sg2, sg3, sg4 = (theta[I_SIN_COM_ANGLE], theta[I_SIN_COM_ANGLE + 1],
                          theta[I_SIN_COM_ANGLE + 2], theta[I_SIN_COM_ANGLE + 3])
    i1, i2, i3, i4 = theta[I_INERTIA], theta[I_INERTIA + 1], theta[I_INERTIA + 2], theta[I_INERTIA + 3]
    g = theta[G_INDEX]
    r30, r31, r40, r41 = passive_jacobian(theta, c1, s1, c2, s2, c13, s13, c24, s24)
    dq1, dq2 = dq[0], dq[1]
    dq3 = r30 * dq1 + r31 * dq2
    dq4 = r40 * dq1 + r41 * dq2
    w13, w24 = dq1 + dq3, dq2 + dq4
    # rho_dot dq = [0, 0, a3, a4 terms]: Phi_p (rho_dot dq)_p = -(dPhi/dt) dq'
    vx = -(-a1 * c1 * dq1 * dq1 - a3 * c13 * w13 * w13 + a2 * c2 * dq2 * dq2 + a4 * c24 * w24 * w24)
    vy = -(-a1 * s1 * dq1 * dq1 - a3 * s13 * w13 * w13 + a2 * s2 * dq2 * dq2 + a4 * s24 * w24 * w24)
    p11, p12, p21, p22 = -a3 * s13, a4 * s24, a3 * c13, -a4 * c24
    det = p11 * p22 - p12 * p21
    inv_det = 1.0 / det
    bias3 = (vx * p22 - p12 * vy) * inv_det
    bias4 = (p11 * vy - vx * p21) * inv_det
    # free-system terms, chain 1 (q1, q3) and chain 2 (q2, q4)
    cos3 = c3 * cg3 - s3 * sg3  # cos(q3 + gamma3)
    sin3 = s3 * cg3 + c3 * sg3
    cos4 = c4 * cg4 - s4 * sg4
    sin4 = s4 * cg4 + c4 * sg4
    d11 = m1 * l1 * l1 + i1 + i3 + m3 * (a1 * a1 + l3 * l3 + 2.0 * a1 * l3 * cos3)
    d13 = m3 * (l3 * l3 + a1 * l3 * cos3) + i3
    d33 = m3 * l3 * l3 + i3
    d22 = m2 * l2 * l2 + i2 + i4 + m4 * (a2 * a2 + l4 * l4 + 2.0 * a2 * l4 * cos4)
    d24 = m4 * (l4 * l4 + a2 * l4 * cos4) + i4
    d44 = m4 * l4 * l4 + i4
    h1 = -m3 * a1 * l3 * sin3
    h2 = -m4 * a2 * l4 * sin4
    g1 = g * (m1 * l1 * (c1 * cg1 - s1 * sg1) + m3 * a1 * c1 + m3 * l3 * (c13 * cg3 - s13 * sg3))
    g2 = g * (m2 * l2 * (c2 * cg2 - s2 * sg2) + m4 * a2 * c2 + m4 * l4 * (c24 * cg4 - s24 * sg4))
    g3 = g * m3 * l3 * (c13 * cg3 - s13 * sg3)
    g4 = g * m4 * l4 * (c24 * cg4 - s24 * sg4)
    # W = C' dq' + D' (rho_dot dq) + g'   (rho_dot dq has zero actuated rows)
    w1 = h1 * (2.0 * dq1 * dq3 + dq3 * dq3) + d13 * bias3 + g1
    w3 = -h1 * dq1 * dq1 + d33 * bias3 + g3
    w2 = h2 * (2.0 * dq2 * dq4 + dq4 * dq4) + d24 * bias4 + g2
    w4 = -h2 * dq2 * dq2 + d44 * bias4 + g4
    # D = rho^T D' rho with rho = [I; R], R = the passive rows
    # rows of D' rho: q1 [d11 + d13 r30, d13 r31], q3 [d13 + d33 r30, d33 r31],
    # q2 [d24 r40, d22 + d24 r41], q4 [d44 r40, d24 + d44 r41]
    e10, e11 = d11 + d13 * r30, d13 * r31
    e30, e31 = d13 + d33 * r30, d33 * r31
    e20, e21 = d24 * r40, d22 + d24 * r41
    e40, e41 = d44 * r40, d24 + d44 * r41
    m00 = e10 + r30 * e30 + r40 * e40
    m01 = e11 + r30 * e31 + r40 * e41
    m10 = e20 + r31 * e30 + r41 * e40
    m11 = e21 + r31 * e31 + r41 * e41
    f0 = u[0] - (w1 + r30 * w3 + r40 * w4)
    f1 = u[1] - (w2 + r31 * w3 + r41 * w4)
    detm = m00 * m11 - m01 * m10
    if not abs(detm.real) > 0:
        return False
    ddq[0] = (m11 * f0 - m01 * f1) / detm
    ddq[1] = (m00 * f1 - m10 * f0) / detm
    return True


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def reference_kernel(theta, t, r, dr):
    """Task: the planar path of ``theta[TASK]`` at ``t`` mapped to actuated angles by the IK."""
    x, y, vx, vy = planar_path(theta[TASK.start], theta[TASK.start + 1], theta[TASK.start + 2],
                               theta[TASK.start + 3], theta[TASK.start + 4], theta[TASK.start + 5], t)
    return inverse_kinematics_kernel(theta, x, y, vx, vy, r, dr)


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy")
def manipulability_kernel(theta, q1, q2):
    """``sqrt(det A) / tr A`` with ``A = J^-1 J^-T`` (= ``|det J| / ||J||_F^2``); 0 if no pose."""
    ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py = configuration(theta, q1, q2)
    if not ok or not abs(S.real) > 0:
        return 0.0 * c1
    r30, r31, r40, r41 = passive_jacobian(theta, c1, s1, c2, s2, c13, s13, c24, s24)
    j00, j01, j10, j11 = cartesian_jacobian(theta, c1, s1, c13, s13, r30, r31)
    det = j00 * j11 - j01 * j10
    norm2 = j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11
    return _abs_real(det) / norm2


# -- v3 closed-loop parts: per-design constants once, one sincos per joint angle -------------
FASTMATH_V3 = set()
"""Float flags of the v3 loop: none (IEEE arithmetic). With no contraction into fused multiply-adds
and no reciprocal for a division, every expression rounds the same compiled one design at a time
(the one-design kernel, the complex step) or vectorised across lanes (the lane kernel), on any
host and whatever LLVM decides around it: the two kernels agree bit for bit by construction
(v2's relaxed flags cost the lanes that, and measured only about 6 % of speed)."""

# v3 work vector (ClosedLoop.prepare): theta itself (so the theta-reading helpers take it), then
# the per-design constants of the dynamics, then the pose the dynamics leaves for the cost.
(W_D11, W_D33, W_A3C, W_A3S, W_G1C, W_G1S, W_G3C, W_G3S,
 W_D22, W_D44, W_A4C, W_A4S, W_G2C, W_G2S, W_G4C, W_G4S) = range(N_THETA, N_THETA + 16)
W_POSE = N_THETA + 16  # scratch: c1, s1, c13, s13, r30, r31 at the state last given to the dynamics
N_WORK = W_POSE + 6


def _sincos(x):
    return np.sin(x), np.cos(x)


@overload(_sincos, inline="always")
def _sincos_overload(x):
    """``(sin x, cos x)`` by :func:`mechatron.plants.serial_parallel_3dof.sincos` (one reduction);
    for complex ``x = a + i b`` (complex step), ``sin a cosh b + i cos a sinh b`` and its twin."""
    from mechatron.plants.serial_parallel_3dof import sincos

    if isinstance(x, types.Complex):
        def impl(x):
            s, c = sincos(x.real)
            ch, sh = np.cosh(x.imag), np.sinh(x.imag)
            return complex(s * ch, c * sh), complex(c * ch, -s * sh)
        return impl

    def impl_real(x):
        return sincos(x)
    return impl_real


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def closed_chain(theta, c1, s1, c2, s2):
    """:func:`configuration` from the cosines and sines ``c1, s1, c2, s2`` of ``q1, q2`` (same returns).

    The same circle intersection as :func:`configuration` (which the plain one-state functions
    use, under :data:`FASTMATH`), kept apart from it so that the loop's results do not move when
    the one-state code is restructured (``tests/test_regression_five_bar.py``).
    """
    a1, a2, a3, a4, a5 = (theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 2],
                          theta[I_LENGTH + 3], theta[I_LENGTH + 4])
    ax, ay = a1 * c1, a1 * s1
    bx, by = a5 + a2 * c2, a2 * s2
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    zero = 0.0 * c1
    if not l2.real > 0:
        return False, c1, s1, c2, s2, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero
    length = np.sqrt(l2)
    inv_length = 1.0 / length  # reciprocals: one division each (v3)
    along = (a3 * a3 - a4 * a4 + l2) * (0.5 * inv_length)
    h2 = a3 * a3 - along * along
    if not h2.real >= 0:
        return False, c1, s1, c2, s2, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero, zero
    height = theta[ASSEMBLY_INDEX] * np.sqrt(h2)
    ex, ey = dx * inv_length, dy * inv_length
    px = ax + along * ex - height * ey
    py = ay + along * ey + height * ex
    inv_a3, inv_a4 = 1.0 / a3, 1.0 / a4
    c13, s13 = (px - ax) * inv_a3, (py - ay) * inv_a3
    c24, s24 = (px - bx) * inv_a4, (py - by) * inv_a4
    c3, s3 = c1 * c13 + s1 * s13, c1 * s13 - s1 * c13
    c4, s4 = c2 * c24 + s2 * s24, c2 * s24 - s2 * c24
    S = s13 * c24 - c13 * s24
    return True, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def prepare_kernel(theta, work):
    """Work vector (N_WORK,) of one design: ``theta`` (N_THETA,), then the state-independent
    inertia, Coriolis and gravity coefficients of :func:`dynamics_kernel` with the centre-of-mass
    angles folded in by angle addition (``m3 a1 l3 cos(q3 + gamma3) = A3C c3 - A3S s3``, ...)."""
    for p in range(N_THETA):
        work[p] = theta[p]
    a1, a2 = theta[I_LENGTH], theta[I_LENGTH + 1]
    m1, m2, m3, m4 = theta[I_MASS], theta[I_MASS + 1], theta[I_MASS + 2], theta[I_MASS + 3]
    l1, l2, l3, l4 = (theta[I_COM_DISTANCE], theta[I_COM_DISTANCE + 1],
                      theta[I_COM_DISTANCE + 2], theta[I_COM_DISTANCE + 3])
    cg1, cg2, cg3, cg4 = (theta[I_COS_COM_ANGLE], theta[I_COS_COM_ANGLE + 1],
                          theta[I_COS_COM_ANGLE + 2], theta[I_COS_COM_ANGLE + 3])
    sg1, sg2, sg3, sg4 = (theta[I_SIN_COM_ANGLE], theta[I_SIN_COM_ANGLE + 1],
                          theta[I_SIN_COM_ANGLE + 2], theta[I_SIN_COM_ANGLE + 3])
    i1, i2, i3, i4 = theta[I_INERTIA], theta[I_INERTIA + 1], theta[I_INERTIA + 2], theta[I_INERTIA + 3]
    g = theta[G_INDEX]
    work[W_D11] = m1 * l1 * l1 + i1 + i3 + m3 * (a1 * a1 + l3 * l3)  # d11 = D11 + 2 (A3C c3 - A3S s3)
    work[W_D33] = m3 * l3 * l3 + i3  # d33; d13 = D33 + (A3C c3 - A3S s3)
    work[W_A3C], work[W_A3S] = m3 * a1 * l3 * cg3, m3 * a1 * l3 * sg3  # h1 = -(A3C s3 + A3S c3)
    work[W_G1C], work[W_G1S] = g * (m1 * l1 * cg1 + m3 * a1), g * m1 * l1 * sg1  # g1 = G1C c1 - G1S s1 + g3
    work[W_G3C], work[W_G3S] = g * m3 * l3 * cg3, g * m3 * l3 * sg3  # g3 = G3C c13 - G3S s13
    work[W_D22] = m2 * l2 * l2 + i2 + i4 + m4 * (a2 * a2 + l4 * l4)
    work[W_D44] = m4 * l4 * l4 + i4
    work[W_A4C], work[W_A4S] = m4 * a2 * l4 * cg4, m4 * a2 * l4 * sg4
    work[W_G2C], work[W_G2S] = g * (m2 * l2 * cg2 + m4 * a2), g * m2 * l2 * sg2
    work[W_G4C], work[W_G4S] = g * m4 * l4 * cg4, g * m4 * l4 * sg4


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def output_kernel_v3(work, q, dq, y, dy, Jy):
    """Outputs are the actuated angles (joint-space control); :func:`dynamics_kernel_v3` checks the pose."""
    for i in range(2):
        y[i] = q[i]
        dy[i] = dq[i]
        for j in range(2):
            Jy[i, j] = 1.0 if i == j else 0.0
    return True


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def dynamics_kernel_v3(work, q, dq, u, ddq):
    """:func:`dynamics_kernel` on the work vector of :func:`prepare_kernel`: one sincos per
    actuated angle, two square roots; leaves ``c1, s1, c13, s13, r30, r31`` in ``work[W_POSE:]``
    for :func:`cost_kernel_v3`."""
    s1, c1 = _sincos(q[0])
    s2, c2 = _sincos(q[1])
    ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py = closed_chain(work, c1, s1, c2, s2)
    if not ok or not abs(S.real) >= work[TOL_INDEX].real:
        return False
    a1, a2, a3, a4 = work[0], work[1], work[2], work[3]
    r30, r31, r40, r41 = passive_jacobian(work, c1, s1, c2, s2, c13, s13, c24, s24)
    work[W_POSE], work[W_POSE + 1], work[W_POSE + 2] = c1, s1, c13
    work[W_POSE + 3], work[W_POSE + 4], work[W_POSE + 5] = s13, r30, r31
    dq1, dq2 = dq[0], dq[1]
    dq3 = r30 * dq1 + r31 * dq2
    dq4 = r40 * dq1 + r41 * dq2
    w13, w24 = dq1 + dq3, dq2 + dq4
    vx = -(-a1 * c1 * dq1 * dq1 - a3 * c13 * w13 * w13 + a2 * c2 * dq2 * dq2 + a4 * c24 * w24 * w24)
    vy = -(-a1 * s1 * dq1 * dq1 - a3 * s13 * w13 * w13 + a2 * s2 * dq2 * dq2 + a4 * s24 * w24 * w24)
    p11, p12, p21, p22 = -a3 * s13, a4 * s24, a3 * c13, -a4 * c24
    det = p11 * p22 - p12 * p21
    inv_det = 1.0 / det
    bias3 = (vx * p22 - p12 * vy) * inv_det
    bias4 = (p11 * vy - vx * p21) * inv_det
    k3c = work[W_A3C] * c3 - work[W_A3S] * s3  # m3 a1 l3 cos(q3 + gamma3)
    k4c = work[W_A4C] * c4 - work[W_A4S] * s4
    h1 = -(work[W_A3C] * s3 + work[W_A3S] * c3)  # -m3 a1 l3 sin(q3 + gamma3)
    h2 = -(work[W_A4C] * s4 + work[W_A4S] * c4)
    d33, d44 = work[W_D33], work[W_D44]
    d11, d13 = work[W_D11] + 2.0 * k3c, d33 + k3c
    d22, d24 = work[W_D22] + 2.0 * k4c, d44 + k4c
    g3 = work[W_G3C] * c13 - work[W_G3S] * s13
    g4 = work[W_G4C] * c24 - work[W_G4S] * s24
    g1 = work[W_G1C] * c1 - work[W_G1S] * s1 + g3
    g2 = work[W_G2C] * c2 - work[W_G2S] * s2 + g4
    w1 = h1 * (2.0 * dq1 * dq3 + dq3 * dq3) + d13 * bias3 + g1
    w3 = -h1 * dq1 * dq1 + d33 * bias3 + g3
    w2 = h2 * (2.0 * dq2 * dq4 + dq4 * dq4) + d24 * bias4 + g2
    w4 = -h2 * dq2 * dq2 + d44 * bias4 + g4
    e10, e11 = d11 + d13 * r30, d13 * r31
    e30, e31 = d13 + d33 * r30, d33 * r31
    e20, e21 = d24 * r40, d22 + d24 * r41
    e40, e41 = d44 * r40, d24 + d44 * r41
    m00 = e10 + r30 * e30 + r40 * e40
    m01 = e11 + r30 * e31 + r40 * e41
    m10 = e20 + r31 * e30 + r41 * e40
    m11 = e21 + r31 * e31 + r41 * e41
    f0 = u[0] - (w1 + r30 * w3 + r40 * w4)
    f1 = u[1] - (w2 + r31 * w3 + r41 * w4)
    detm = m00 * m11 - m01 * m10
    if not abs(detm.real) > 0:
        return False
    inv = 1.0 / detm
    ddq[0] = (m11 * f0 - m01 * f1) * inv
    ddq[1] = (m00 * f1 - m10 * f0) * inv
    return True


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def ik_chain_v3(dx, dy, a, b, sign, vx, vy):
    """One chain of the inverse kinematics (:func:`inverse_kinematics_kernel`'s angles, SPEC 5),
    branch-free: ``(ok, r, dr)``, the driven angle (rad) and its rate (rad/s) reaching the point
    ``(dx, dy)`` seen from the chain's motor at ``(vx, vy)``, links ``a`` (driven) and ``b`` (m),
    working-mode sign ``sign``; ``ok`` False where the point is out of reach (then r, dr are
    meaningless).

    ``atan2(dy, dx) + sign acos(c)`` as one angle, that of ``(dx, dy)`` turned by ``sign acos(c)``
    (:func:`atan2_lane`), unwrapped onto the side of ``atan2(dy, dx)`` that ``sign`` names; the
    cosine and sine of the chain angle scaled by ``2 a rho`` (``rho = |(dx, dy)|``), ``nc = rho^2 +
    a^2 - b^2`` and ``ns = sqrt(4 a^2 rho^2 - nc^2)``, so that neither ``rho`` nor a division is on
    the way to the angle; the rate with one division."""
    rr2 = dx * dx + dy * dy
    nc = rr2 + a * a - b * b
    ns2 = 4.0 * (a * a) * rr2 - nc * nc
    ok = (rr2.real > 0) & (ns2.real > 0)
    ns = np.sqrt(ns2)
    turned = _atan2_v3(dy * nc + sign * (dx * ns), dx * nc - sign * (dy * ns))
    upper = (dy.real > 0) | ((dy.real == 0) & (dx.real < 0))  # atan2(dy, dx) > 0
    lift = (sign.real > 0) & upper & (turned.real < 0)
    drop = (sign.real < 0) & (dy.real < 0) & (turned.real > 0)
    r = turned + (2.0 * np.pi) * (1.0 * lift - 1.0 * drop)
    rate = ((dx * vy - dy * vx) * ns - sign * ((rr2 - a * a + b * b) * (dx * vx + dy * vy))) / (rr2 * ns)
    return ok, r, rate


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def reference_v3(kind, cx, cy, radius, omega, phase, a1, a2, a3, a4, a5, sign1, sign2, n, c):
    """The v3 reference from the task's path parameters, the link lengths (m), the IK signs and
    ``n, c`` = sine and cosine of the path angle ``phase + omega t``: ``(ok, r1, r2, dr1, dr2)``
    (rad, rad/s), branch-free (the one-design and the lane kernels share it)."""
    x, y, vx, vy = path_point(kind, cx, cy, radius, omega, n, c)
    ok1, r1, dr1 = ik_chain_v3(x, y, a1, a3, sign1, vx, vy)
    ok2, r2, dr2 = ik_chain_v3(x - a5, y, a2, a4, sign2, vx, vy)
    return ok1 & ok2, r1, r2, dr1, dr2


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def reference_kernel_v3(theta, t, r, dr):
    """:func:`reference_kernel` as the v3 loop computes it (:func:`reference_v3`: the path's sine and
    cosine by :func:`_sincos`, the angles by :func:`atan2_lane`)."""
    task = TASK.start
    n, c = _sincos(theta[task + 5] + theta[task + 4] * t)
    ok, r1, r2, dr1, dr2 = reference_v3(theta[task], theta[task + 1], theta[task + 2], theta[task + 3],
                                        theta[task + 4], theta[task + 5], theta[I_LENGTH], theta[I_LENGTH + 1],
                                        theta[I_LENGTH + 2], theta[I_LENGTH + 3], theta[I_LENGTH + 4],
                                        theta[task + 6], theta[task + 7], n, c)
    if ok:
        r[0], r[1], dr[0], dr[1] = r1, r2, dr1, dr2
    return ok


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def cost_kernel_v3(work, t, q, dq, e, u, cost):
    """Running cost ``[e1^2, e2^2, sqrt(det A) / tr A]`` (eq. 15 and 16 integrands, as
    :func:`manipulability_kernel`) from the pose :func:`dynamics_kernel_v3` left at this state (no trigonometry)."""
    cost[0] = e[0] * e[0]
    cost[1] = e[1] * e[1]
    cost[2] = manipulability_of(work[I_LENGTH], work[I_LENGTH + 2], work[W_POSE], work[W_POSE + 1],
                                work[W_POSE + 2], work[W_POSE + 3], work[W_POSE + 4], work[W_POSE + 5])


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def manipulability_of(a1, a3, c1, s1, c13, s13, r30, r31):
    """``sqrt(det A) / tr A`` (J3's integrand) from the link lengths ``a1, a3`` (m) and the pose
    :func:`dynamics_kernel_v3` leaves (:func:`cartesian_jacobian`'s expressions), branch-free (the
    lane kernel's cost shares it)."""
    w1 = 1.0 + r30
    j00, j01, j10, j11 = -a1 * s1 - a3 * s13 * w1, -a3 * s13 * r31, a1 * c1 + a3 * c13 * w1, a3 * c13 * r31
    return _abs_real(j00 * j11 - j01 * j10) / (j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11)
