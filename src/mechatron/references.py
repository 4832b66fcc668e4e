"""Reference trajectories (tasks).

A reference is a numba function ``reference(theta, t, r, dr) -> bool`` that writes the
desired output ``r`` and its time derivative ``dr`` (both shape ``(n_outputs,)``) at time
``t`` (s); it returns False where the reference cannot be realised by the design
(e.g. a point out of reach), which the simulator counts as a failed evaluation.
"""

from __future__ import annotations

import numba
import numpy as np

# Seed 000, eq. (16)-(18): hypocycloid in the X-Z plane and a cosine in phi.
_W1, _W2 = 1.2566, 5.6548  # rad/s
_X0, _Z0, _R1, _R2, _PHI = 0.32, 0.2, 0.0801, 0.0178, 0.4363


@numba.njit(cache=True, inline="always")
def hypocycloid_reference(theta, t, r, dr):
    """Seed 000 task: ``(x, z, phi)`` in m, m, rad and their exact rates (eq. 16-18)."""
    c1, s1 = np.cos(_W1 * t), np.sin(_W1 * t)
    c2, s2 = np.cos(_W2 * t), np.sin(_W2 * t)
    r[0] = _X0 + _R1 * c1 + _R2 * c2
    r[1] = _Z0 + _R1 * s1 - _R2 * s2
    r[2] = _PHI * c1
    dr[0] = -_R1 * _W1 * s1 - _R2 * _W2 * s2
    dr[1] = _R1 * _W1 * c1 - _R2 * _W2 * c2
    dr[2] = -_PHI * _W1 * s1
    return True


@numba.njit(cache=True, inline="always")
def path_point(kind, cx, cy, radius, omega, n, c):
    """:func:`planar_path` from the sine ``n`` and cosine ``c`` of its angle ``s``: ``(x, y, dx/dt,
    dy/dt)``, branch-free (``kind`` picks by selects, ``sin 2s = 2 n c`` and ``cos 2s = (c - n)(c +
    n)``), so that a loop over designs vectorises; real or complex (complex step)."""
    n2, c2 = 2.0 * n * c, (c - n) * (c + n)
    lemniscate = kind.real > 0.5
    x = cx + radius * (n if lemniscate else c)
    y = cy + (0.5 * radius * n2 if lemniscate else radius * n)
    vx = radius * omega * c if lemniscate else -radius * omega * n
    vy = radius * omega * (c2 if lemniscate else c)
    return x, y, vx, vy


@numba.njit(cache=True)
def planar_path(kind, cx, cy, radius, omega, phase, t):
    """A planar end-effector path at ``t`` (s): ``(x, y, dx/dt, dy/dt)``, m and m/s.

    ``s = phase + omega t`` (rad; ``omega`` > 0 counter-clockwise). ``kind`` 0: the circle
    ``(cx + R cos s, cy + R sin s)`` (seed 001's task: R = 0.1 m about (0.15, 0.30) m);
    kind 1: a lemniscate of Gerono of the same half-width, ``(cx + R sin s, cy + R sin s cos s)``.
    Through :func:`path_point` (the five-bar's loop takes the sine and cosine from its own sincos).
    """
    s = phase + omega * t
    return path_point(kind, cx, cy, radius, omega, np.sin(s), np.cos(s))
