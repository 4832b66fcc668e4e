"""Running costs shared by the problems: tracking error and control effort integrands."""

from __future__ import annotations

import numba


@numba.njit(cache=True, inline="always")
def tracking_and_effort_cost(theta, t, q, dq, e, u, cost):
    """Running cost ``[sum_i e_i^2, sum_j u_j^2]`` (seed 000 eq. 14-15 integrands)."""
    s = 0.0
    for i in range(e.size):
        s += e[i] * e[i]
    w = 0.0
    for j in range(u.size):
        w += u[j] * u[j]
    cost[0] = s
    cost[1] = w


@numba.njit(cache=True, inline="always")
def tracking_and_effort_cost_lanes(S, at, t, l):
    """:func:`tracking_and_effort_cost` on lane ``l`` of the lane buffer (see :class:`LaneParts`)."""
    L = at.lanes
    e, u = at.e * L + l, at.u * L + l
    s = 0.0
    for i in range(at.n_outputs):
        s += S[e + i * L] * S[e + i * L]
    w = 0.0
    for j in range(at.n_inputs):
        w += S[u + j * L] * S[u + j * L]
    S[at.cost * L + l] = s
    S[(at.cost + 1) * L + l] = w
