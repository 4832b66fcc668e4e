"""PID control laws (seed 000 eq. 9: operational space; seed 001 eq. 11: joint space)."""

from __future__ import annotations

import numba
import numpy as np


def pid_gain_names(n_outputs: int) -> list[str]:
    """``['kp1', 'ki1', 'kd1', 'kp2', ...]`` for ``n_outputs`` controlled outputs."""
    return [f"{k}{i + 1}" for i in range(n_outputs) for k in ("kp", "ki", "kd")]


@numba.njit(cache=True, inline="always")
def _pid_force(theta, e, de, ie, i):
    base = theta.size - 3 * e.size + 3 * i
    return theta[base] * e[i] + theta[base + 1] * ie[i] + theta[base + 2] * de[i]


@numba.njit(cache=True, inline="always")
def joint_pid(theta, e, de, ie, Jy, u):
    """Decoupled PID on the outputs: ``u_i = kp_i e_i + ki_i int e_i + kd_i de_i`` (needs n_inputs == n_outputs)."""
    for i in range(e.size):
        u[i] = _pid_force(theta, e, de, ie, i)


@numba.njit(cache=True, inline="always")
def operational_space_pid(theta, e, de, ie, Jy, u):
    """Operational-space PID: ``u = Jy^T (Kp e + Ki int e + Kd de)`` with diagonal gains.

    ``Jy`` (n_outputs, n_joints) is the output Jacobian supplied by the plant.
    """
    for j in range(u.size):
        u[j] = 0.0
    for i in range(e.size):
        force = _pid_force(theta, e, de, ie, i)
        for j in range(u.size):
            u[j] += Jy[i, j] * force


@numba.njit(cache=True, inline="always")
def dead_zone(v, b_r, b_l, m_r, m_l):
    """Actuator dead zone: ``m_r (v - b_r)`` above ``b_r``, ``m_l (v + b_l)`` below ``-b_l``, else 0."""
    if v.real >= b_r.real:
        return m_r * (v - b_r)
    if v.real <= -b_l.real:
        return m_l * (v + b_l)
    return 0.0 * v


@numba.njit(cache=True, inline="always")
def dead_zone_inverse(u, b_r, b_l, m_r, m_l):
    """Its inverse, seed 001 eq. 28: ``(u + m_r b_r) / m_r`` for ``u > 0``, ``(u - m_l b_l) / m_l`` for ``u < 0``.

    (Eq. 28 prints ``(u_d + m_l b_l) / m_l`` for ``u_d < 0``, which does not invert the dead
    zone; the sign is corrected so that ``dead_zone(dead_zone_inverse(u)) == u``.)
    """
    if u.real > 0:
        return (u + m_r * b_r) / m_r
    if u.real < 0:
        return (u - m_l * b_l) / m_l
    return 0.0 * u


@numba.njit(cache=True, inline="always")
def joint_pid_dead_zone(theta, e, de, ie, Jy, u):
    """:func:`joint_pid` through an actuator dead zone, optionally pre-compensated by its inverse.

    Reads ``[mode, b_r, b_l, m_r, m_l]`` from the five values before the gains: mode 0 no
    dead zone, 1 the dead zone alone, 2 the dead zone driven through its inverse (eq. 28).
    ``u`` is the torque the actuator delivers.
    """
    base = theta.size - 3 * e.size - 5
    mode = theta[base].real
    b_r, b_l, m_r, m_l = theta[base + 1], theta[base + 2], theta[base + 3], theta[base + 4]
    for i in range(e.size):
        v = _pid_force(theta, e, de, ie, i)
        if mode > 1.5:
            v = dead_zone_inverse(v, b_r, b_l, m_r, m_l)
        if mode > 0.5:
            v = dead_zone(v, b_r, b_l, m_r, m_l)
        u[i] = v


@numba.njit(cache=True, inline="always")
def summed_pid(theta, e, de, ie, Jy, u):
    """One input driven by a PID on every output, summed: ``u_0 = sum_i (kp_i e_i + ki_i int e_i +
    kd_i de_i)`` (n_inputs == 1; full state feedback of an under-actuated machine, a cart-pole)."""
    u[0] = 0.0
    for i in range(e.size):
        u[0] += _pid_force(theta, e, de, ie, i)


# Lane versions (see mechatron.simulation.LaneParts): lane ``l`` of the flat lane buffer ``S``
# laid out by ``at`` (a mechatron.simulation.LaneLayout): entry k of block b at S[(at.b + k) * at.lanes + l].


@numba.njit(cache=True, inline="always")
def _pid_force_lanes(S, at, i, l):
    L = at.lanes
    g = (at.theta + at.n_parameters - 3 * at.n_outputs + 3 * i) * L + l
    return S[g] * S[(at.e + i) * L + l] + S[g + L] * S[(at.ie + i) * L + l] + S[g + 2 * L] * S[(at.de + i) * L + l]


@numba.njit(cache=True, inline="always")
def joint_pid_lanes(S, at, l):
    """:func:`joint_pid` on lane ``l`` of the lane buffer."""
    for i in range(at.n_outputs):
        S[(at.u + i) * at.lanes + l] = _pid_force_lanes(S, at, i, l)


@numba.njit(cache=True, inline="always")
def operational_space_pid_lanes(S, at, l):
    """:func:`operational_space_pid` on lane ``l`` of the lane buffer: ``u = Jy^T (Kp e + Ki int e + Kd de)``."""
    L = at.lanes
    u, jy = at.u * L + l, at.Jy * L + l
    for j in range(at.n_inputs):
        S[u + j * L] = 0.0
    for i in range(at.n_outputs):
        force = _pid_force_lanes(S, at, i, l)
        for j in range(at.n_inputs):
            S[u + j * L] += S[jy + (i * at.n_joints + j) * L] * force


@numba.njit(cache=True, inline="always")
def summed_pid_lanes(S, at, l):
    """:func:`summed_pid` on lane ``l`` of the lane buffer."""
    total = 0.0
    for i in range(at.n_outputs):
        total += _pid_force_lanes(S, at, i, l)
    S[at.u * at.lanes + l] = total
