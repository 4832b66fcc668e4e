"""Lane parts of the five-bar's v3 loop (:class:`mechatron.simulation.LaneParts`): the v3 parts of
:mod:`mechatron.plants.five_bar` on lane ``l`` of a block of designs stepped together.

Each lane part does the arithmetic of its one-design twin in the same order (the same functions
where they can be shared), without branches (the failure checks become flags), under the v3
loop's IEEE float flags (:data:`~mechatron.plants.five_bar.FASTMATH_V3`: no fused multiply-adds,
no reciprocals), so that the lane kernel gives every design the one-design kernel's results bit
for bit, whatever the vector width:

==========================  =====================================================================
lane part                   one-design twin
==========================  =====================================================================
:func:`reference_lanes`     :func:`~mechatron.plants.five_bar.reference_kernel_v3` (path, IK:
                            both :func:`~mechatron.plants.five_bar.reference_v3`)
:func:`output_lanes`        :func:`~mechatron.plants.five_bar.output_kernel_v3`
:func:`joint_pid_dead_zone_lanes`  :func:`mechatron.controllers.joint_pid_dead_zone`
:func:`dynamics_lanes`      :func:`~mechatron.plants.five_bar.dynamics_kernel_v3` (loop closure,
                            singularity check, reduced model)
:func:`cost_lanes`          :func:`~mechatron.plants.five_bar.cost_kernel_v3` (manipulability)
==========================  =====================================================================

The reference reads the link lengths (the inverse kinematics), so the lanes evaluate it, in the
vectorised loop over the lanes: the path's sine and cosine by :func:`sincos_lane`, the angles by
:func:`~mechatron.plants.five_bar.atan2_lane` (the one-design kernel uses the same; the C
library's ``atan2``/``acos`` cannot be vectorised bit for bit). A state component at or beyond
:data:`LANE_LIMIT` (where the branch-free sincos stops being exact) hands the design to the
one-design kernel, which goes on from that sample.
"""

from __future__ import annotations

import numba
import numpy as np

from mechatron.controllers.pid import _pid_force_lanes
from mechatron.plants import five_bar as plant
from mechatron.plants.five_bar import ASSEMBLY_INDEX, FASTMATH_V3, TASK, TOL_INDEX, reference_v3
from mechatron.plants.serial_parallel_3dof import LANE_LIMIT, sincos_lane

__all__ = ["LANE_LIMIT", "reference_lanes", "output_lanes", "joint_pid_dead_zone_lanes", "dynamics_lanes",
           "cost_lanes"]

@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def reference_lanes(S, at, t, l):
    """:func:`~mechatron.plants.five_bar.reference_kernel_v3` of lane ``l`` at ``t`` (s) into its r, dr
    (actuated angles, rad, rad/s), written whatever the outcome (no masked stores); False where the
    path point is out of reach."""
    L = at.lanes
    w = at.work * L + l  # the work vector starts with theta
    task = w + TASK.start * L
    n, c = sincos_lane(S[task + 5 * L] + S[task + 4 * L] * t)
    ok, r1, r2, dr1, dr2 = reference_v3(S[task], S[task + L], S[task + 2 * L], S[task + 3 * L], S[task + 4 * L],
                                        S[task + 5 * L], S[w], S[w + L], S[w + 2 * L], S[w + 3 * L], S[w + 4 * L],
                                        S[task + 6 * L], S[task + 7 * L], n, c)
    r, dr = at.r * L + l, at.dr * L + l
    S[r], S[r + L], S[dr], S[dr + L] = r1, r2, dr1, dr2
    return ok


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def output_lanes(S, at, l):
    """:func:`~mechatron.plants.five_bar.output_kernel_v3` on lane ``l``: the actuated angles."""
    L = at.lanes
    for i in range(2):
        S[(at.y + i) * L + l] = S[(at.q + i) * L + l]
        S[(at.dy + i) * L + l] = S[(at.dq + i) * L + l]
        for j in range(2):
            S[(at.Jy + 2 * i + j) * L + l] = 1.0 if i == j else 0.0
    return True


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def joint_pid_dead_zone_lanes(S, at, l):
    """:func:`mechatron.controllers.joint_pid_dead_zone` on lane ``l`` (the dead zone and its
    inverse as selects)."""
    L = at.lanes
    base = (at.theta + at.n_parameters - 3 * at.n_outputs - 5) * L + l
    mode = S[base]
    b_r, b_l, m_r, m_l = S[base + L], S[base + 2 * L], S[base + 3 * L], S[base + 4 * L]
    for i in range(at.n_outputs):
        v = _pid_force_lanes(S, at, i, l)
        inverse = (v + m_r * b_r) / m_r if v > 0 else ((v - m_l * b_l) / m_l if v < 0 else 0.0 * v)
        v = inverse if mode > 1.5 else v
        zone = m_r * (v - b_r) if v >= b_r else (m_l * (v + b_l) if v <= -b_l else 0.0 * v)
        S[(at.u + i) * L + l] = zone if mode > 0.5 else v


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def _closed_chain(a1, a2, a3, a4, a5, assembly, c1, s1, c2, s2):
    """:func:`~mechatron.plants.five_bar.closed_chain`, branch-free: ``(ok, c13, s13, c24, s24, c3,
    s3, c4, s4, S)``, ``ok`` False where the loop cannot close (then the rest is meaningless)."""
    ax, ay = a1 * c1, a1 * s1
    bx, by = a5 + a2 * c2, a2 * s2
    dx, dy = bx - ax, by - ay
    l2 = dx * dx + dy * dy
    length = np.sqrt(l2)
    inv_length = 1.0 / length  # reciprocals: one division each (v3)
    along = (a3 * a3 - a4 * a4 + l2) * (0.5 * inv_length)
    h2 = a3 * a3 - along * along
    ok = (l2 > 0) & (h2 >= 0)
    height = assembly * np.sqrt(h2)
    ex, ey = dx * inv_length, dy * inv_length
    px = ax + along * ex - height * ey
    py = ay + along * ey + height * ex
    inv_a3, inv_a4 = 1.0 / a3, 1.0 / a4
    c13, s13 = (px - ax) * inv_a3, (py - ay) * inv_a3
    c24, s24 = (px - bx) * inv_a4, (py - by) * inv_a4
    c3, s3 = c1 * c13 + s1 * s13, c1 * s13 - s1 * c13
    c4, s4 = c2 * c24 + s2 * s24, c2 * s24 - s2 * c24
    return ok, c13, s13, c24, s24, c3, s3, c4, s4, s13 * c24 - c13 * s24


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def dynamics_lanes(S, at, l):
    """:func:`~mechatron.plants.five_bar.dynamics_kernel_v3` on lane ``l``: False where the loop
    cannot close, the pose is singular (``|S| < tol``) or the reduced inertia is; leaves the pose
    in the lane's ``work[W_POSE:]`` for :func:`cost_lanes`. Exact for |q| < :data:`LANE_LIMIT`."""
    L = at.lanes
    w, q, dq, u, ddq = at.work * L + l, at.q * L + l, at.dq * L + l, at.u * L + l, at.ddq * L + l
    s1, c1 = sincos_lane(S[q])
    s2, c2 = sincos_lane(S[q + L])
    a1, a2, a3, a4, a5 = S[w], S[w + L], S[w + 2 * L], S[w + 3 * L], S[w + 4 * L]
    chain_ok, c13, s13, c24, s24, c3, s3, c4, s4, Sn = _closed_chain(
        a1, a2, a3, a4, a5, S[w + ASSEMBLY_INDEX * L], c1, s1, c2, s2)
    ok = chain_ok & (abs(Sn) >= S[w + TOL_INDEX * L])
    r30, r31, r40, r41 = plant.passive_rows(a1, a2, a3, a4, c1, s1, c2, s2, c13, s13, c24, s24)
    pose = w + plant.W_POSE * L
    S[pose], S[pose + L], S[pose + 2 * L] = c1, s1, c13
    S[pose + 3 * L], S[pose + 4 * L], S[pose + 5 * L] = s13, r30, r31
    dq1, dq2 = S[dq], S[dq + L]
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
    k3c = S[w + plant.W_A3C * L] * c3 - S[w + plant.W_A3S * L] * s3  # m3 a1 l3 cos(q3 + gamma3)
    k4c = S[w + plant.W_A4C * L] * c4 - S[w + plant.W_A4S * L] * s4
    h1 = -(S[w + plant.W_A3C * L] * s3 + S[w + plant.W_A3S * L] * c3)  # -m3 a1 l3 sin(q3 + gamma3)
    h2 = -(S[w + plant.W_A4C * L] * s4 + S[w + plant.W_A4S * L] * c4)
    d33, d44 = S[w + plant.W_D33 * L], S[w + plant.W_D44 * L]
    d11, d13 = S[w + plant.W_D11 * L] + 2.0 * k3c, d33 + k3c
    d22, d24 = S[w + plant.W_D22 * L] + 2.0 * k4c, d44 + k4c
    g3 = S[w + plant.W_G3C * L] * c13 - S[w + plant.W_G3S * L] * s13
    g4 = S[w + plant.W_G4C * L] * c24 - S[w + plant.W_G4S * L] * s24
    g1 = S[w + plant.W_G1C * L] * c1 - S[w + plant.W_G1S * L] * s1 + g3
    g2 = S[w + plant.W_G2C * L] * c2 - S[w + plant.W_G2S * L] * s2 + g4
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
    f0 = S[u] - (w1 + r30 * w3 + r40 * w4)
    f1 = S[u + L] - (w2 + r31 * w3 + r41 * w4)
    detm = m00 * m11 - m01 * m10
    inv = 1.0 / detm
    S[ddq] = (m11 * f0 - m01 * f1) * inv
    S[ddq + L] = (m00 * f1 - m10 * f0) * inv
    return ok & (abs(detm) > 0)


@numba.njit(cache=True, fastmath=FASTMATH_V3, error_model="numpy", inline="always")
def cost_lanes(S, at, t, l):
    """:func:`~mechatron.plants.five_bar.cost_kernel_v3` on lane ``l``: ``[e1^2, e2^2,
    sqrt(det A) / tr A]`` from the pose :func:`dynamics_lanes` left at this state."""
    L = at.lanes
    w, e, cost = at.work * L + l, at.e * L + l, at.cost * L + l
    pose = w + plant.W_POSE * L
    c1, s1, c13 = S[pose], S[pose + L], S[pose + 2 * L]
    s13, r30, r31 = S[pose + 3 * L], S[pose + 4 * L], S[pose + 5 * L]
    S[cost] = S[e] * S[e]
    S[cost + L] = S[e + L] * S[e + L]
    S[cost + 2 * L] = plant.manipulability_of(S[w], S[w + 2 * L], c1, s1, c13, s13, r30, r31)
