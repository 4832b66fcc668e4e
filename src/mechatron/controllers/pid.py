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
