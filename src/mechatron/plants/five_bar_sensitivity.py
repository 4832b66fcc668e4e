"""Forward sensitivities of the five-bar closed loop in real arithmetic (exact gradients).

One run per design carries, next to the state ``x`` (6,) of the v3 loop
(:data:`mechatron.problems.five_bar.CLOSED_LOOP`: the reference and inverse kinematics, the
joint PID through the dead zone, the reduced dynamics, the running cost), its tangents
``dx / dp`` (6, 27) with respect to the 27 loop parameters ``p`` the loop
reads from the work vector of :func:`mechatron.plants.five_bar.prepare_kernel`:

- directions 0-4: ``a1..a5`` (``work[0:5]``),
- directions 5-20: the 16 per-design constants ``work[W_D11 .. W_G4S]`` (masses, inertias,
  centre-of-mass distances and angles enter the loop only through these),
- directions 21-26: the gains ``kp1, ki1, kd1, kp2, ki2, kd2`` (``work[GAINS]``).

Each closed-loop derivative (:func:`_derivative`, one compiled function called by the kernel at
every stage, so that it compiles once) is the v3 arithmetic once (the primal), then its
linearisation: the local derivatives of the accelerations along the dynamics' own 9 inputs
(``q1, q2, dq1, dq2, a1..a5``) and 16 constants, then for every direction the chain rule
through them and ``d ddq / d u = M^-1`` (straight-line scalar code per direction over a flat
buffer, so that the loops over the directions vectorise). The tangents go through the integrator's own steps
(explicit Euler or classical RK4): the result is the derivative of the discrete scheme, what
the complex step of the same scheme gives, to rounding. Non-smooth pieces are differentiated
on the branch the primal takes: the dead zone and its inverse by their slope there, ``|det J|``
by the sign of ``det J``, the peak torque at its peak sample (as the complex step does).
:data:`P_INDEX` maps the directions onto the work vector, so ``d out / d X`` is
``d out / d p`` times ``d work[P_INDEX] / d X`` (the problem layer's chain rule).
"""

from __future__ import annotations

import numba
import numpy as np

from mechatron.controllers.pid import dead_zone, dead_zone_inverse
from mechatron.plants.five_bar import (ACTUATOR, ASSEMBLY_INDEX, FASTMATH_V3, GAINS, N_WORK, TASK, TOL_INDEX,
                                       W_A3C, W_A3S, W_A4C, W_A4S, W_D11, W_D22, W_D33, W_D44, W_G1C, W_G1S,
                                       W_G2C, W_G2S, W_G3C, W_G3S, W_G4C, W_G4S, _sincos, ik_chain_v3,
                                       prepare_kernel)
from mechatron.references import path_point
from mechatron.simulation import COMPLETED, DIVERGED, DYNAMICS_FAILED, INVALID_DESIGN, REFERENCE_FAILED, _call_kernel

P_INDEX = np.array(list(range(5)) + list(range(W_D11, W_G4S + 1)) + list(range(GAINS.start, GAINS.stop)))
"""Work-vector entry of each direction (N_PARAMETERS,)."""
N_PARAMETERS = len(P_INDEX)  # 27
N_DIR = 28
"""Directions carried: the 27 parameters and one that no parameter seeds (always 0), so that the
loops over them are whole AVX2 vectors (7 x 4, no scalar remainder)."""
assert N_PARAMETERS == 27 and W_G4S - W_D11 == 15 and N_DIR % 4 == 0 and N_DIR >= N_PARAMETERS
N_STATES, N_COSTS = 6, 3
# rows of the per-design tangent buffer (flat, row r at r * N_DIR: every access a constant offset from
# one base, so that the loops over the directions vectorise): the state, the stage state the
# derivative is taken at, the RK4 sum, the derivative, the reference and its rate, the torques, the
# running cost, the running cost
R_X, R_XS, R_KS, R_DX, R_R, R_DR, R_U, R_C = 0, 6, 12, 18, 24, 26, 28, 30
N_LOCAL = 12  # room for the local inputs of the dynamics, in this order: (the positions) q1, q2, a1..a5 and one
N_POSITION = 8  # unseeded (whole AVX2 vectors), then (the velocities) dq1, dq2 and two unused
L_Q1, L_Q2, L_A, L_V1 = 0, 1, 2, 8  # where q1, q2, a1 (a1..a5) and dq1 (dq1, dq2) sit
# then, flat: the local derivatives of ddq0, ddq1, the manipulability (3 x N_LOCAL), of ddq0, ddq1 along
# the constants (2 x 16), and each direction's own partial of ddq0, ddq1, the manipulability (3 x N_DIR;
# 0 for the gains, whose effect goes through u, and for the padding)
O_LOCAL = 33 * N_DIR
O_CONST = O_LOCAL + 3 * N_LOCAL
O_PART = O_CONST + 32
N_BUFFER = O_PART + 3 * N_DIR


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy")
def prepare_rows(thetas, works):
    """:func:`~mechatron.plants.five_bar.prepare_kernel` of every row: ``works`` (N, N_WORK) from
    ``thetas`` (N, N_THETA), real or complex (complex step of the design map)."""
    for n in range(thetas.shape[0]):
        prepare_kernel(thetas[n], works[n])


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy")
def _reference(work, t, r, dr, T):
    """Reference ``r, dr`` (2,) at ``t`` (the inverse kinematics of the path, as
    :func:`~mechatron.plants.five_bar.reference_kernel_v3`) and their tangents into rows R_R, R_DR of
    ``T`` (nonzero along ``a1..a5`` only). False where the path point is out of reach."""
    task = TASK.start
    sin_s, cos_s = _sincos(work[task + 5] + work[task + 4] * t)
    x, y, vx, vy = path_point(work[task], work[task + 1], work[task + 2], work[task + 3], work[task + 4], sin_s, cos_s)
    for j in range(2):
        if j == 0:
            dx, dy, a, b, sign = x, y, work[0], work[2], work[task + 6]
        else:
            dx, dy, a, b, sign = x - work[4], y, work[1], work[3], work[task + 7]
        ok, r[j], dr[j] = ik_chain_v3(dx, dy, a, b, sign, vx, vy)  # the primal, as the simulator
        if not ok:
            return False
        rr2 = dx * dx + dy * dy
        rr = np.sqrt(rr2)
        irr, irr2, i2arr = 1.0 / rr, 1.0 / rr2, 1.0 / (2.0 * a * rr)
        i2arr2 = irr * i2arr
        c = (rr2 + a * a - b * b) * i2arr
        root = np.sqrt((1.0 - c) * (1.0 + c))
        iroot = 1.0 / root
        vr = (dx * vx + dy * vy) * irr
        qn = (rr2 - a * a + b * b) * i2arr2
        dcv = qn * vr
        m = (dx * vy - dy * vx) * irr2
        ia, ib = (0, 2) if j == 0 else (1, 3)
        for k in range(5):  # along a1..a5: this chain's two lengths (and a5 for the second); the other
            if k != ia and k != ib and not (j == 1 and k == 4):  # directions' rows stay 0 (the buffer starts at 0)
                continue
            da = 1.0 if k == ia else 0.0
            db = 1.0 if k == ib else 0.0
            ddx = -1.0 if k == 4 else 0.0
            t_rr2 = 2.0 * dx * ddx
            t_rr = t_rr2 * (0.5 * irr)
            t_c = (t_rr2 + 2.0 * a * da - 2.0 * b * db - c * 2.0 * (da * rr + a * t_rr)) * i2arr
            t_root = -c * t_c * iroot
            T[(R_R + j) * N_DIR + k] = -dy * ddx * irr2 - sign * t_c * iroot
            t_vr = (ddx * vx - vr * t_rr) * irr
            t_qn = (t_rr2 - 2.0 * a * da + 2.0 * b * db - qn * (2.0 * da * rr2 + 2.0 * a * t_rr2)) * i2arr2
            t_dcv = t_qn * vr + qn * t_vr
            t_m = (ddx * vy - m * t_rr2) * irr2
            T[(R_DR + j) * N_DIR + k] = t_m - sign * (t_dcv - dcv * iroot * t_root) * iroot
    return True


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def _slope(v, b_r, b_l, m_r, m_l, mode):
    """The delivered torque and d(delivered)/d(PID force) at force ``v`` under dead-zone ``mode``."""
    s = 1.0
    if mode > 1.5:
        s = 1.0 / m_r if v > 0 else (1.0 / m_l if v < 0 else 0.0)
        v = dead_zone_inverse(v, b_r, b_l, m_r, m_l)
    if mode > 0.5:
        s *= m_r if v >= b_r else (m_l if v <= -b_l else 0.0)
        v = dead_zone(v, b_r, b_l, m_r, m_l)
    return v, s


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy")
def _derivative(work, x, r, dr, dx, u, cost, T):
    """The closed loop's derivative ``dx`` (6,) at state ``x`` (6,), the torques ``u`` (2,) and the
    running cost ``cost`` (3,) there, and their tangents into rows R_DX, R_U, R_C of ``T`` from the
    state's (rows R_XS) and the reference's (R_R, R_DR).

    In three loops: (A) the linearised loop along the local inputs (torques held): the positions
    ``q1, q2, a1..a5`` move the kinematics (its tangent by implicit differentiation of the loop
    closure, one 2 x 2 solve with the passive Jacobian's matrix), the velocities ``dq1, dq2`` only
    the velocity terms (a short loop of their own); (B) along the 16 per-design constants (only the
    inertia and gravity terms move), both into ``T[O_LOCAL:]``; (C) for every direction, the chain
    rule through those local derivatives and ``d ddq / d u = M^-1`` (a few multiply-adds per
    direction, not the whole loop).
    Returns the outcome code (COMPLETED or the failure)."""
    q1, q2, v1, v2, i1, i2 = x[0], x[1], x[2], x[3], x[4], x[5]
    e0, e1 = r[0] - q1, r[1] - q2
    de0, de1 = dr[0] - v1, dr[1] - v2
    g = GAINS.start
    kp1, ki1, kd1, kp2, ki2, kd2 = work[g], work[g + 1], work[g + 2], work[g + 3], work[g + 4], work[g + 5]
    mode = work[ACTUATOR.start]
    b_r, b_l, m_r, m_l = work[ACTUATOR.start + 1], work[ACTUATOR.start + 2], work[ACTUATOR.start + 3], work[ACTUATOR.start + 4]
    u0, sl0 = _slope(kp1 * e0 + ki1 * i1 + kd1 * de0, b_r, b_l, m_r, m_l, mode)
    u1, sl1 = _slope(kp2 * e1 + ki2 * i2 + kd2 * de1, b_r, b_l, m_r, m_l, mode)
    u[0], u[1] = u0, u1
    if not (np.isfinite(u0) and np.isfinite(u1)):
        return DIVERGED
    # closed chain (mechatron.plants.five_bar.closed_chain)
    a1, a2, a3, a4, a5 = work[0], work[1], work[2], work[3], work[4]
    s1, c1 = _sincos(q1)
    s2, c2 = _sincos(q2)
    ax, ay = a1 * c1, a1 * s1
    bx, by = a5 + a2 * c2, a2 * s2
    gx, gy = bx - ax, by - ay
    l2 = gx * gx + gy * gy
    if not l2 > 0:
        return DYNAMICS_FAILED
    length = np.sqrt(l2)
    along = (a3 * a3 - a4 * a4 + l2) / (2.0 * length)
    h2 = a3 * a3 - along * along
    if not h2 >= 0:
        return DYNAMICS_FAILED
    asm = work[ASSEMBLY_INDEX]
    sq = np.sqrt(h2)
    height = asm * sq
    ex, ey = gx / length, gy / length
    px = ax + along * ex - height * ey
    py = ay + along * ey + height * ex
    c13, s13 = (px - ax) / a3, (py - ay) / a3
    c24, s24 = (px - bx) / a4, (py - by) / a4
    c3, s3 = c1 * c13 + s1 * s13, c1 * s13 - s1 * c13
    c4, s4 = c2 * c24 + s2 * s24, c2 * s24 - s2 * c24
    S = s13 * c24 - c13 * s24
    if not abs(S) >= work[TOL_INDEX]:
        return DYNAMICS_FAILED
    # passive jacobian
    p11, p12, p21, p22 = -a3 * s13, a4 * s24, a3 * c13, -a4 * c24
    det = p11 * p22 - p12 * p21
    bx1, by1 = a1 * s1 + a3 * s13, -(a1 * c1 + a3 * c13)
    n30, n40 = bx1 * p22 - p12 * by1, p11 * by1 - bx1 * p21
    r30, r40 = n30 / det, n40 / det
    bx2, by2 = -(a2 * s2 + a4 * s24), a2 * c2 + a4 * c24
    n31, n41 = bx2 * p22 - p12 * by2, p11 * by2 - bx2 * p21
    r31, r41 = n31 / det, n41 / det
    # dynamics (mechatron.plants.five_bar.dynamics_kernel_v3)
    dq3 = r30 * v1 + r31 * v2
    dq4 = r40 * v1 + r41 * v2
    w13, w24 = v1 + dq3, v2 + dq4
    vx = -(-a1 * c1 * v1 * v1 - a3 * c13 * w13 * w13 + a2 * c2 * v2 * v2 + a4 * c24 * w24 * w24)
    vy = -(-a1 * s1 * v1 * v1 - a3 * s13 * w13 * w13 + a2 * s2 * v2 * v2 + a4 * s24 * w24 * w24)
    bias3 = (vx * p22 - p12 * vy) / det
    bias4 = (p11 * vy - vx * p21) / det
    A3C, A3S, A4C, A4S = work[W_A3C], work[W_A3S], work[W_A4C], work[W_A4S]
    k3c = A3C * c3 - A3S * s3
    k4c = A4C * c4 - A4S * s4
    h1 = -(A3C * s3 + A3S * c3)
    hh2 = -(A4C * s4 + A4S * c4)
    d33, d44 = work[W_D33], work[W_D44]
    d11, d13 = work[W_D11] + 2.0 * k3c, d33 + k3c
    d22, d24 = work[W_D22] + 2.0 * k4c, d44 + k4c
    G1C, G1S, G2C, G2S = work[W_G1C], work[W_G1S], work[W_G2C], work[W_G2S]
    G3C, G3S, G4C, G4S = work[W_G3C], work[W_G3S], work[W_G4C], work[W_G4S]
    g3 = G3C * c13 - G3S * s13
    g4 = G4C * c24 - G4S * s24
    g1 = G1C * c1 - G1S * s1 + g3
    g2 = G2C * c2 - G2S * s2 + g4
    z1 = 2.0 * v1 * dq3 + dq3 * dq3
    z2 = 2.0 * v2 * dq4 + dq4 * dq4
    w1 = h1 * z1 + d13 * bias3 + g1
    w3 = -h1 * v1 * v1 + d33 * bias3 + g3
    w2 = hh2 * z2 + d24 * bias4 + g2
    w4 = -hh2 * v2 * v2 + d44 * bias4 + g4
    e10, e11 = d11 + d13 * r30, d13 * r31
    e30, e31 = d13 + d33 * r30, d33 * r31
    e20, e21 = d24 * r40, d22 + d24 * r41
    e40, e41 = d44 * r40, d24 + d44 * r41
    m00 = e10 + r30 * e30 + r40 * e40
    m01 = e11 + r30 * e31 + r40 * e41
    m10 = e20 + r31 * e30 + r41 * e40
    m11 = e21 + r31 * e31 + r41 * e41
    f0 = u0 - (w1 + r30 * w3 + r40 * w4)
    f1 = u1 - (w2 + r31 * w3 + r41 * w4)
    detm = m00 * m11 - m01 * m10
    if not abs(detm) > 0:
        return DYNAMICS_FAILED
    inv = 1.0 / detm
    dd0 = (m11 * f0 - m01 * f1) * inv
    dd1 = (m00 * f1 - m10 * f0) * inv
    dx[0], dx[1], dx[2], dx[3], dx[4], dx[5] = v1, v2, dd0, dd1, e0, e1
    # running cost (mechatron.plants.five_bar.cost_kernel_v3)
    wc = 1.0 + r30
    j00 = -a1 * s1 - a3 * s13 * wc
    j01 = -a3 * s13 * r31
    j10 = a1 * c1 + a3 * c13 * wc
    j11 = a3 * c13 * r31
    jdet = j00 * j11 - j01 * j10
    sgn = 1.0 if jdet >= 0 else -1.0
    nrm = j00 * j00 + j01 * j01 + j10 * j10 + j11 * j11
    cost[0], cost[1] = e0 * e0, e1 * e1
    cost[2] = sgn * jdet / nrm
    c2v = cost[2]
    # (A) local derivatives of ddq (u held) and of the manipulability along the local inputs, by
    # implicit differentiation of the loop closure (A + a3 u13 = B + a4 u24: the passive Jacobian's
    # matrix maps the link angles' rates onto the closure's residual). The position inputs
    # (q1, q2, a1..a5 and one unseeded: two AVX2 vectors) move the kinematics and not the velocities
    idet, inrm = 1.0 / det, 1.0 / nrm
    v1s, v2s, w13s, w24s = v1 * v1, v2 * v2, w13 * w13, w24 * w24
    k13c, k24c, k13s, k24s = 2.0 * a3 * c13 * w13, 2.0 * a4 * c24 * w24, 2.0 * a3 * s13 * w13, 2.0 * a4 * s24 * w24
    gam1, gam2 = -(G1C * s1 + G1S * c1), -(G2C * s2 + G2S * c2)
    gam3, gam4 = -(G3C * s13 + G3S * c13), -(G4C * s24 + G4S * c24)
    a3s13, a3c13 = a3 * s13, a3 * c13
    for j in range(N_POSITION):
        tq1, tq2 = (1.0 if j == L_Q1 else 0.0), (1.0 if j == L_Q2 else 0.0)
        da1, da2, da3, da4, da5 = (1.0 if j == L_A else 0.0), (1.0 if j == L_A + 1 else 0.0), \
            (1.0 if j == L_A + 2 else 0.0), (1.0 if j == L_A + 3 else 0.0), (1.0 if j == L_A + 4 else 0.0)
        tc1, ts1, tc2, ts2 = -s1 * tq1, c1 * tq1, -s2 * tq2, c2 * tq2
        tax, tay = da1 * c1 + a1 * tc1, da1 * s1 + a1 * ts1
        tbx, tby = da5 + da2 * c2 + a2 * tc2, da2 * s2 + a2 * ts2
        # closure: [p11 p12; p21 p22] (dphi13, dphi24) = dB - dA + da4 u24 - da3 u13
        rx = tbx - tax + da4 * c24 - da3 * c13
        ry = tby - tay + da4 * s24 - da3 * s13
        dphi13, dphi24 = (p22 * rx - p12 * ry) * idet, (p11 * ry - p21 * rx) * idet
        tc13, ts13, tc24, ts24 = -s13 * dphi13, c13 * dphi13, -s24 * dphi24, c24 * dphi24
        dth3, dth4 = dphi13 - tq1, dphi24 - tq2  # the relative angles q3, q4
        # passive jacobian
        tp11, tp12 = -(da3 * s13 + a3 * ts13), da4 * s24 + a4 * ts24
        tp21, tp22 = da3 * c13 + a3 * tc13, -(da4 * c24 + a4 * tc24)
        tdet = tp11 * p22 + p11 * tp22 - tp12 * p21 - p12 * tp21
        tbx1, tby1 = tay - tp11, -tax - tp21
        tr30 = (tbx1 * p22 + bx1 * tp22 - tp12 * by1 - p12 * tby1 - r30 * tdet) * idet
        tr40 = (tp11 * by1 + p11 * tby1 - tbx1 * p21 - bx1 * tp21 - r40 * tdet) * idet
        tbx2, tby2 = -tby - tp12, tbx - da5 - tp22
        tr31 = (tbx2 * p22 + bx2 * tp22 - tp12 * by2 - p12 * tby2 - r31 * tdet) * idet
        tr41 = (tp11 * by2 + p11 * tby2 - tbx2 * p21 - bx2 * tp21 - r41 * tdet) * idet
        # dynamics
        tdq3 = tr30 * v1 + tr31 * v2
        tdq4 = tr40 * v1 + tr41 * v2
        tvx = tax * v1s + tp21 * w13s + k13c * tdq3 - (tbx - da5) * v2s + tp22 * w24s - k24c * tdq4
        tvy = tay * v1s - tp11 * w13s + k13s * tdq3 - tby * v2s - tp12 * w24s - k24s * tdq4
        tbias3 = (tvx * p22 + vx * tp22 - tp12 * vy - p12 * tvy - bias3 * tdet) * idet
        tbias4 = (tp11 * vy + p11 * tvy - tvx * p21 - vx * tp21 - bias4 * tdet) * idet
        tk3c, tk4c = h1 * dth3, hh2 * dth4
        th1, thh2 = -k3c * dth3, -k4c * dth4
        tg3, tg4 = gam3 * dphi13, gam4 * dphi24
        tg1, tg2 = gam1 * tq1 + tg3, gam2 * tq2 + tg4
        tz1, tz2 = 2.0 * w13 * tdq3, 2.0 * w24 * tdq4
        tw1 = th1 * z1 + h1 * tz1 + tk3c * bias3 + d13 * tbias3 + tg1
        tw3 = -th1 * v1s + d33 * tbias3 + tg3
        tw2 = thh2 * z2 + hh2 * tz2 + tk4c * bias4 + d24 * tbias4 + tg2
        tw4 = -thh2 * v2s + d44 * tbias4 + tg4
        te10, te11 = 2.0 * tk3c + tk3c * r30 + d13 * tr30, tk3c * r31 + d13 * tr31
        te30, te31 = tk3c + d33 * tr30, d33 * tr31
        te20, te21 = tk4c * r40 + d24 * tr40, 2.0 * tk4c + tk4c * r41 + d24 * tr41
        te40, te41 = d44 * tr40, tk4c + d44 * tr41
        tm00 = te10 + tr30 * e30 + r30 * te30 + tr40 * e40 + r40 * te40
        tm01 = te11 + tr30 * e31 + r30 * te31 + tr40 * e41 + r40 * te41
        tm10 = te20 + tr31 * e30 + r31 * te30 + tr41 * e40 + r41 * te40
        tm11 = te21 + tr31 * e31 + r31 * te31 + tr41 * e41 + r41 * te41
        tf0 = -(tw1 + tr30 * w3 + r30 * tw3 + tr40 * w4 + r40 * tw4)
        tf1 = -(tw2 + tr31 * w3 + r31 * tw3 + tr41 * w4 + r41 * tw4)
        rhs0 = tf0 - (tm00 * dd0 + tm01 * dd1)  # M d(ddq) = d f - (d M) ddq
        rhs1 = tf1 - (tm10 * dd0 + tm11 * dd1)
        T[O_LOCAL + j] = (m11 * rhs0 - m01 * rhs1) * inv
        T[O_LOCAL + N_LOCAL + j] = (m00 * rhs1 - m10 * rhs0) * inv
        # running cost: the manipulability
        tj00 = -tay + tp11 * wc - a3s13 * tr30
        tj01 = tp11 * r31 - a3s13 * tr31
        tj10 = tax + tp21 * wc + a3c13 * tr30
        tj11 = tp21 * r31 + a3c13 * tr31
        tjdet = tj00 * j11 + j00 * tj11 - tj01 * j10 - j01 * tj10
        tnrm = 2.0 * (j00 * tj00 + j01 * tj01 + j10 * tj10 + j11 * tj11)
        T[O_LOCAL + 2 * N_LOCAL + j] = (sgn * tjdet - c2v * tnrm) * inrm
    # the velocity inputs dq1, dq2: the kinematics (and the manipulability) does not move
    for j in range(2):
        tv1, tv2 = (1.0 if j == 0 else 0.0), (1.0 if j == 1 else 0.0)
        tdq3, tdq4 = r30 * tv1 + r31 * tv2, r40 * tv1 + r41 * tv2
        tvx = 2.0 * a1 * c1 * v1 * tv1 + k13c * (tv1 + tdq3) - 2.0 * a2 * c2 * v2 * tv2 - k24c * (tv2 + tdq4)
        tvy = 2.0 * a1 * s1 * v1 * tv1 + k13s * (tv1 + tdq3) - 2.0 * a2 * s2 * v2 * tv2 - k24s * (tv2 + tdq4)
        tbias3 = (tvx * p22 - p12 * tvy) * idet
        tbias4 = (p11 * tvy - tvx * p21) * idet
        tz1, tz2 = 2.0 * (tv1 * dq3 + w13 * tdq3), 2.0 * (tv2 * dq4 + w24 * tdq4)
        tw1 = h1 * tz1 + d13 * tbias3
        tw3 = -2.0 * h1 * v1 * tv1 + d33 * tbias3
        tw2 = hh2 * tz2 + d24 * tbias4
        tw4 = -2.0 * hh2 * v2 * tv2 + d44 * tbias4
        tf0 = -(tw1 + r30 * tw3 + r40 * tw4)
        tf1 = -(tw2 + r31 * tw3 + r41 * tw4)
        T[O_LOCAL + L_V1 + j] = (m11 * tf0 - m01 * tf1) * inv
        T[O_LOCAL + N_LOCAL + L_V1 + j] = (m00 * tf1 - m10 * tf0) * inv
    # (B) local derivatives of ddq along the 16 per-design constants (the kinematics does not move)
    for c in range(16):
        tD11, tD33, tA3C, tA3S = (1.0 if c == 0 else 0.0), (1.0 if c == 1 else 0.0), (1.0 if c == 2 else 0.0), \
            (1.0 if c == 3 else 0.0)
        tG1C, tG1S, tG3C, tG3S = (1.0 if c == 4 else 0.0), (1.0 if c == 5 else 0.0), (1.0 if c == 6 else 0.0), \
            (1.0 if c == 7 else 0.0)
        tD22, tD44, tA4C, tA4S = (1.0 if c == 8 else 0.0), (1.0 if c == 9 else 0.0), (1.0 if c == 10 else 0.0), \
            (1.0 if c == 11 else 0.0)
        tG2C, tG2S, tG4C, tG4S = (1.0 if c == 12 else 0.0), (1.0 if c == 13 else 0.0), (1.0 if c == 14 else 0.0), \
            (1.0 if c == 15 else 0.0)
        tk3c = tA3C * c3 - tA3S * s3
        tk4c = tA4C * c4 - tA4S * s4
        th1 = -(tA3C * s3 + tA3S * c3)
        thh2 = -(tA4C * s4 + tA4S * c4)
        td11, td13 = tD11 + 2.0 * tk3c, tD33 + tk3c
        td22, td24 = tD22 + 2.0 * tk4c, tD44 + tk4c
        tg3 = tG3C * c13 - tG3S * s13
        tg4 = tG4C * c24 - tG4S * s24
        tg1 = tG1C * c1 - tG1S * s1 + tg3
        tg2 = tG2C * c2 - tG2S * s2 + tg4
        tw1 = th1 * z1 + td13 * bias3 + tg1
        tw3 = -th1 * v1 * v1 + tD33 * bias3 + tg3
        tw2 = thh2 * z2 + td24 * bias4 + tg2
        tw4 = -thh2 * v2 * v2 + tD44 * bias4 + tg4
        te10, te11 = td11 + td13 * r30, td13 * r31
        te30, te31 = td13 + tD33 * r30, tD33 * r31
        te20, te21 = td24 * r40, td22 + td24 * r41
        te40, te41 = tD44 * r40, td24 + tD44 * r41
        tm00 = te10 + r30 * te30 + r40 * te40
        tm01 = te11 + r30 * te31 + r40 * te41
        tm10 = te20 + r31 * te30 + r41 * te40
        tm11 = te21 + r31 * te31 + r41 * te41
        tf0 = -(tw1 + r30 * tw3 + r40 * tw4)
        tf1 = -(tw2 + r31 * tw3 + r41 * tw4)
        rhs0 = tf0 - (tm00 * dd0 + tm01 * dd1)
        rhs1 = tf1 - (tm10 * dd0 + tm11 * dd1)
        T[O_CONST + c] = (m11 * rhs0 - m01 * rhs1) * inv
        T[O_CONST + 16 + c] = (m00 * rhs1 - m10 * rhs0) * inv
    # each direction's partial along its own parameter: a1..a5 (A), the constants (B); gains act through u
    for k in range(5):
        T[O_PART + k] = T[O_LOCAL + L_A + k]
        T[O_PART + N_DIR + k] = T[O_LOCAL + N_LOCAL + L_A + k]
        T[O_PART + 2 * N_DIR + k] = T[O_LOCAL + 2 * N_LOCAL + L_A + k]
    for c in range(16):
        T[O_PART + 5 + c] = T[O_CONST + c]
        T[O_PART + N_DIR + 5 + c] = T[O_CONST + 16 + c]
    J0q1, J0q2, J0v1, J0v2 = T[O_LOCAL + L_Q1], T[O_LOCAL + L_Q2], T[O_LOCAL + L_V1], T[O_LOCAL + L_V1 + 1]
    b = O_LOCAL + N_LOCAL
    J1q1, J1q2, J1v1, J1v2 = T[b + L_Q1], T[b + L_Q2], T[b + L_V1], T[b + L_V1 + 1]
    C2q1, C2q2 = T[O_LOCAL + 2 * N_LOCAL + L_Q1], T[O_LOCAL + 2 * N_LOCAL + L_Q2]
    U00, U01, U10, U11 = m11 * inv, -m01 * inv, -m10 * inv, m00 * inv  # d ddq / d u = M^-1
    # (C) the tangents along every direction: the chain rule through the local derivatives
    for k in range(N_DIR):
        tkp1, tki1, tkd1 = (1.0 if k == 21 else 0.0), (1.0 if k == 22 else 0.0), (1.0 if k == 23 else 0.0)
        tkp2, tki2, tkd2 = (1.0 if k == 24 else 0.0), (1.0 if k == 25 else 0.0), (1.0 if k == 26 else 0.0)
        b = R_XS * N_DIR + k
        tq1, tq2, tv1, tv2 = T[b], T[b + N_DIR], T[b + 2 * N_DIR], T[b + 3 * N_DIR]
        ti1, ti2 = T[b + 4 * N_DIR], T[b + 5 * N_DIR]
        te0, te1 = T[R_R * N_DIR + k] - tq1, T[(R_R + 1) * N_DIR + k] - tq2
        tde0, tde1 = T[R_DR * N_DIR + k] - tv1, T[(R_DR + 1) * N_DIR + k] - tv2
        tu0 = sl0 * (tkp1 * e0 + kp1 * te0 + tki1 * i1 + ki1 * ti1 + tkd1 * de0 + kd1 * tde0)
        tu1 = sl1 * (tkp2 * e1 + kp2 * te1 + tki2 * i2 + ki2 * ti2 + tkd2 * de1 + kd2 * tde1)
        T[R_U * N_DIR + k], T[(R_U + 1) * N_DIR + k] = tu0, tu1
        b = R_DX * N_DIR + k
        T[b], T[b + N_DIR] = tv1, tv2
        T[b + 2 * N_DIR] = J0q1 * tq1 + J0q2 * tq2 + J0v1 * tv1 + J0v2 * tv2 + U00 * tu0 + U01 * tu1 + T[O_PART + k]
        T[b + 3 * N_DIR] = J1q1 * tq1 + J1q2 * tq2 + J1v1 * tv1 + J1v2 * tv2 + U10 * tu0 + U11 * tu1 \
            + T[O_PART + N_DIR + k]
        T[b + 4 * N_DIR], T[b + 5 * N_DIR] = te0, te1
        T[R_C * N_DIR + k], T[(R_C + 1) * N_DIR + k] = 2.0 * e0 * te0, 2.0 * e1 * te1
        T[(R_C + 2) * N_DIR + k] = C2q1 * tq1 + C2q2 * tq2 + T[O_PART + 2 * N_DIR + k]
    return COMPLETED


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def _fetch(work, t, r, dr, T, ref_t):
    """The reference at ``t``, reusing the held one where ``t`` repeats (as the simulator does)."""
    if t != ref_t[0]:
        if not _reference(work, t, r, dr, T):
            return False
        ref_t[0] = t
    return True


@numba.njit(cache=True, parallel=True, fastmath=FASTMATH_V3, error_model="numpy")
def sensitivity_kernel(works, x0, dt, n_steps, use_rk4, final_cost, u_max, tol,
                       costs, dcosts, peak_u, dpeak, status):
    """Simulate each design of ``works`` (N, N_WORK) with its forward sensitivities.

    Writes ``costs`` (N, 3) and ``dcosts`` (N, 3, N_DIR) (the cost integrals and their derivatives
    along the directions), ``peak_u`` (N, 2) the signed torque at each joint's peak sample and
    ``dpeak`` (N, 2, N_DIR) its derivatives, ``status`` (N,) the outcome code (as
    :func:`mechatron.simulation.compile_closed_loop`'s kernel: same samples, limits, checks).
    ``x0`` (6,) the initial state (its tangent is zero); ``final_cost``: sum the cost at ``t_n`` too.
    """
    M = N_STATES * N_DIR  # one block of state tangents
    for n in numba.prange(works.shape[0]):
        work = works[n]
        x = x0.copy()
        T = np.zeros(N_BUFFER)  # the state's tangent starts at 0: x0 does not depend on p
        dx, ks, xs = np.empty(N_STATES), np.empty(N_STATES), np.empty(N_STATES)
        r, dr, u = np.empty(2), np.empty(2), np.empty(2)
        cost = np.empty(N_COSTS)
        ref_t = np.full(1, np.nan)
        peak = np.zeros(2)
        for c in range(N_COSTS):
            costs[n, c] = 0.0
            for k in range(N_DIR):
                dcosts[n, c, k] = 0.0
        for j in range(2):
            peak_u[n, j] = 0.0
            for k in range(N_DIR):
                dpeak[n, j, k] = 0.0
        code = COMPLETED
        for p in range(work.size):
            if not np.isfinite(work[p]):
                code = INVALID_DESIGN
        i = 0
        while code == COMPLETED and i <= n_steps:
            t = i * dt
            if not _fetch(work, t, r, dr, T, ref_t):
                code = REFERENCE_FAILED
                break
            for m in range(M):
                T[R_XS * N_DIR + m] = T[R_X * N_DIR + m]
            code = _derivative(work, x, r, dr, dx, u, cost, T)
            if code != COMPLETED:
                break
            for j in range(2):
                a = abs(u[j])
                if a > peak[j]:
                    peak[j] = a
                    peak_u[n, j] = u[j]
                    for k in range(N_DIR):
                        dpeak[n, j, k] = T[(R_U + j) * N_DIR + k]
            if i == n_steps and not final_cost:
                break
            for c in range(N_COSTS):
                costs[n, c] += cost[c] * dt
                for k in range(N_DIR):
                    dcosts[n, c, k] += T[(R_C + c) * N_DIR + k] * dt
                if not np.isfinite(costs[n, c]):
                    code = DIVERGED
            if code != COMPLETED or i == n_steps:
                break
            if use_rk4:
                for s in range(N_STATES):
                    ks[s] = dx[s]
                    xs[s] = x[s] + 0.5 * dt * dx[s]
                for m in range(M):
                    T[R_KS * N_DIR + m] = T[R_DX * N_DIR + m]
                    T[R_XS * N_DIR + m] = T[R_X * N_DIR + m] + 0.5 * dt * T[R_DX * N_DIR + m]
                for stage in range(3):
                    t_stage = t + 0.5 * dt if stage < 2 else (i + 1) * dt  # the simulator's stage times
                    if not _fetch(work, t_stage, r, dr, T, ref_t):
                        code = REFERENCE_FAILED
                        break
                    code = _derivative(work, xs, r, dr, dx, u, cost, T)
                    if code != COMPLETED:
                        break
                    w = 2.0 if stage < 2 else 1.0
                    step_next = 0.5 * dt if stage == 0 else dt
                    for s in range(N_STATES):
                        ks[s] += w * dx[s]
                        xs[s] = x[s] + step_next * dx[s]
                    for m in range(M):
                        T[R_KS * N_DIR + m] += w * T[R_DX * N_DIR + m]
                        T[R_XS * N_DIR + m] = T[R_X * N_DIR + m] + step_next * T[R_DX * N_DIR + m]
                if code != COMPLETED:
                    break
                for s in range(N_STATES):
                    x[s] += dt / 6.0 * ks[s]
                for m in range(M):
                    T[R_X * N_DIR + m] += dt / 6.0 * T[R_KS * N_DIR + m]
            else:
                for s in range(N_STATES):
                    x[s] += dt * dx[s]
                for m in range(M):
                    T[R_X * N_DIR + m] += dt * T[R_DX * N_DIR + m]
            for s in range(N_STATES):
                if not (abs(x[s]) < tol):
                    code = DIVERGED
            i += 1
        status[n] = code


def sensitivities(works, settings, final_sample_cost: bool) -> dict:
    """Run :func:`sensitivity_kernel` on ``works`` (N, N_WORK) under ``settings``
    (:class:`mechatron.simulation.SimulationSettings`). Returns ``status`` (N,), ``costs`` (N, 3),
    ``dcosts`` (N, 3, N_PARAMETERS), ``peak_value`` (N, 2) (signed torque at the peak) and ``dpeak``
    (N, 2, N_PARAMETERS): derivatives along the parameters of :data:`P_INDEX`."""
    works = np.ascontiguousarray(works, dtype=float)
    if works.ndim != 2 or works.shape[1] != N_WORK:
        raise ValueError(f"works must have shape (N, {N_WORK}), got {works.shape}")
    x0 = np.asarray(settings.initial_state, dtype=float)
    if x0.shape != (N_STATES,):
        raise ValueError(f"initial_state must have {N_STATES} entries, got {x0.shape}")
    n = len(works)
    out = dict(costs=np.empty((n, N_COSTS)), dcosts=np.empty((n, N_COSTS, N_DIR)), peak_value=np.empty((n, 2)),
               dpeak=np.empty((n, 2, N_DIR)), status=np.empty(n, dtype=np.int64))
    _call_kernel(sensitivity_kernel, None, works, x0, float(settings.dt), int(settings.n_steps),
                 settings.integrator == "rk4", bool(final_sample_cost), np.asarray(settings.input_limit, dtype=float),
                 float(settings.divergence_limit), out["costs"], out["dcosts"], out["peak_value"], out["dpeak"],
                 out["status"], what="five-bar sensitivity kernel")
    out["dcosts"], out["dpeak"] = out["dcosts"][:, :, :N_PARAMETERS], out["dpeak"][:, :, :N_PARAMETERS]
    return out
