"""The 3-DOF serial-parallel arm of seed 000 through :mod:`mechatron.modeling` (``kernel="generated"``).

The same machine as :mod:`mechatron.plants.serial_parallel_3dof`, given by its Lagrangian: the
centres of mass of its body table (that module's docstring), each ``e(a + gamma_i)`` written
with the ``cos gamma_i``, ``sin gamma_i`` entries of ``theta``, the bodies' rotations and gravity
along -z. The parameters are ``theta``'s 35 plant entries in its own layout (masses, centre-of-mass
distances, angles, inertias, lengths, cosines and sines of the angles), so the generated loop
reads the same ``theta`` as the hand-written kernels.
"""

from __future__ import annotations

import functools

from mechatron.plants.serial_parallel_3dof import GRAVITY


@functools.lru_cache(maxsize=1)
def model():
    """The arm's :class:`~mechatron.modeling.LagrangianModel` (built once per process)."""
    import sympy as sp

    from mechatron.modeling import LagrangianModel

    q, dq = sp.symbols("q1:4", real=True), sp.symbols("dq1:4", real=True)
    m, lc, gamma, inertia, l, cg, sg = (sp.symbols(f"{name}1:6", real=True)
                                        for name in ("m", "lc", "gamma", "I", "l", "cg", "sg"))

    def e(angle, k=None):
        """``[cos, sin](angle + gamma_k)`` by angle addition (``angle`` alone without ``k``)."""
        c, s = sp.cos(angle), sp.sin(angle)
        return (c, s) if k is None else (c * cg[k] - s * sg[k], s * cg[k] + c * sg[k])

    def plus(*terms):
        return tuple(sum(t[i] for t in terms) for i in range(2))

    def times(a, v):
        return (a * v[0], a * v[1])

    q1, q2, q3 = q
    centres = [times(lc[0], e(q1, 0)), times(lc[1], e(q2, 1)), plus(times(l[1], e(q2)), times(lc[2], e(q1, 2))),
               plus(times(l[0], e(q1)), times(-lc[3], e(q2, 3))),
               plus(times(l[0], e(q1)), times(-l[3], e(q2)), times(-lc[4], e(q2 + q3, 4)))]
    spins = [dq[0], dq[1], dq[0], dq[1], dq[1] + dq[2]]

    def rate(expr):
        return sum(sp.diff(expr, qi) * dqi for qi, dqi in zip(q, dq))

    T = sum(m[i] * (rate(x) ** 2 + rate(z) ** 2) / 2 + inertia[i] * spins[i] ** 2 / 2
            for i, (x, z) in enumerate(centres))
    V = GRAVITY * sum(m[i] * z for i, (_, z) in enumerate(centres))
    c23, s23 = e(q2 + q3)
    outputs = [l[0] * sp.cos(q1) - l[3] * sp.cos(q2) - l[4] * c23, l[0] * sp.sin(q1) - l[3] * sp.sin(q2) - l[4] * s23,
               q2 + q3 - sp.pi]
    return LagrangianModel(coordinates=list(q), velocities=list(dq),
                           parameters=[*m, *lc, *gamma, *inertia, *l, *cg, *sg],
                           kinetic_energy=T, potential_energy=V, outputs=outputs)


@functools.lru_cache(maxsize=1)
def closed_loop():
    """Seed 000's loop (hypocycloid, operational-space PID, tracking and effort) on the generated
    plant parts, with the lane kernel."""
    from mechatron.controllers import operational_space_pid
    from mechatron.references import hypocycloid_reference
    from mechatron.simulation import tracking_and_effort_cost

    return model().closed_loop(reference=hypocycloid_reference, control=operational_space_pid,
                               running_cost=tracking_and_effort_cost, n_costs=2, reference_is_time_only=True)
