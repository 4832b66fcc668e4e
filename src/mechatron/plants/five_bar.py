"""Seed 001 plant: the 5R 2-DoF planar parallel robot (five-bar linkage), reduced model.

Conventions (SPEC section 5). Motor 1 at ``(0, 0)``, motor 2 at ``(a5, 0)``; the robot moves
in a vertical plane (gravity ``GRAVITY`` along ``-y``). ``q' = [q1, q2, q3, q4]``: ``q1, q2``
the absolute angles of the actuated links 1, 2 from the x axis; ``q3`` the angle of link 3
relative to link 1, ``q4`` that of link 4 relative to link 2. Link 1 runs from motor 1 to the
elbow ``A = a1 u(q1)``, link 3 from ``A`` to the end effector ``c = A + a3 u(q1 + q3)``; link 2
from motor 2 to ``B = (a5, 0) + a2 u(q2)``, link 4 from ``B`` to ``c`` (``u(t) = (cos t,
sin t)``). Link ``i``'s centre of mass lies at distance ``lc_i`` and angle ``gamma_i`` from its
own axis (proximal joint towards distal joint); ``I_i`` is about the centre of mass.

The reduced model (Ghorbel et al. 2000; seed 001 eq. 1-9): the free system is two serial
two-link chains with inertia ``D'``, Coriolis ``C'`` and gravity ``g'`` in ``q'``; the loop
closure ``phi(q') = 0`` (eq. 6) gives ``dq' = rho dq`` with ``rho = [I; -Phi_p^-1 Phi_a]``
(``Phi = d phi / d q'`` split in actuated and passive columns), and
``D = rho^T D' rho``, ``D ddq = tau - rho^T (C' dq' + D' rho_dot dq + g')``.
``det Phi_p = a3 a4 sin(q1 - q2 + q3 - q4)``: where it vanishes (the parallel singularity of
section 2.7, where also ``det J^-1 = 0``) the model does not exist.

Two layers, one implementation:

- numba kernels over a flat parameter vector ``theta`` (layout below), complex-safe so that
  a complex-step perturbation of ``theta`` gives exact derivatives (every decision is taken
  on real parts): the one-state parts :func:`dynamics_kernel`, :func:`reference_kernel`,
  :func:`manipulability_kernel`, and the closed-loop parts of :mod:`mechatron.problems.five_bar`
  (kernel v3: :func:`prepare_kernel`, :func:`output_kernel_v3`, :func:`dynamics_kernel_v3`,
  :func:`reference_kernel_v3`, :func:`cost_kernel_v3`);
- plain functions of one state with :class:`Parameters` (``forward_kinematics``,
  ``inverse_kinematics``, ``passive_angles``, ``rho``, ``jacobian``, ``forward_dynamics``, ...)
  that call the same compiled code; they raise :class:`AssemblyError` where the kernels
  report a failure.

``theta`` layout (``N_THETA`` = 47 values): ``a1..a5`` (m), ``m1..m4`` (kg), ``lc1..lc4`` (m),
``cos gamma1..4``, ``sin gamma1..4``, ``I1..I4`` (kg m^2), gravity (m/s^2), assembly sign,
singularity tolerance, the task (path kind, centre x, y (m), radius (m), angular rate
(rad/s), phase (rad), IK signs of q1 and q2), the actuator (dead-zone mode, ``b_r, b_l,
m_r, m_l`` of the dead zone and of its inverse) and the six gains ``kp1, ki1, kd1, kp2, ki2,
kd2`` last (as :func:`mechatron.controllers.joint_pid` reads them).
"""

from __future__ import annotations

import numpy as np

from mechatron.plants.five_bar_kernels import (  # noqa: F401 (re-exported: the compiled parts live there)
    _abs_real, _atan2, _atan2_overload, _atan2_v3, _sincos, _sincos_overload, ACTUATOR, ASSEMBLY_INDEX, AssemblyError, atan2_lane,
    cartesian_jacobian, closed_chain, COM_DISTANCE, configuration, COS_COM_ANGLE, cost_kernel_v3,
    DEAD_ZONE_MODES, dynamics_kernel, dynamics_kernel_v3, FASTMATH, FASTMATH_V3, G_INDEX, GAINS, GRAVITY,
    I_COM_DISTANCE, I_COS_COM_ANGLE, I_INERTIA, ik_chain_v3, I_LENGTH, I_MASS, I_SIN_COM_ANGLE, IK_MODES, INERTIA,
    inverse_kinematics_kernel, LENGTH, manipulability_kernel, manipulability_of, MASS, N_THETA, N_WORK, output_kernel_v3,
    Parameters, passive_jacobian, passive_rows, PATHS, prepare_kernel, reference_kernel, reference_kernel_v3, reference_v3, SIN_COM_ANGLE,
    SINGULARITY_TOLERANCE, TASK, THETA, TOL_INDEX, W_A3C, W_A3S, W_A4C, W_A4S, W_D11, W_D22, W_D33, W_D44, W_G1C,
    W_G1S, W_G2C, W_G2S, W_G3C, W_G3S, W_G4C, W_G4S, W_POSE)


# -- plain functions of one state ---------------------------------------------------------
def pack_theta(length, mass, com_distance, com_angle, inertia, gains, *, gravity=GRAVITY, assembly=1,
               singularity_tolerance=SINGULARITY_TOLERANCE, task=(0, 0.15, 0.30, 0.1, np.pi / 2, 0.0, 1, -1),
               actuator=(0, 0.01, 0.01, 0.4, 0.4)):
    """Kernel parameters ``theta`` (N, N_THETA) from physical parameters ((N, 5), (N, 4) x 4, (N, 6)).

    Scalars and 1-d rows broadcast; complex inputs give a complex ``theta`` (complex step).
    """
    length, mass, com_distance, com_angle, inertia, gains = (np.atleast_2d(v) for v in (
        length, mass, com_distance, com_angle, inertia, gains))
    dtype = np.result_type(*(v.dtype for v in (length, mass, com_distance, com_angle, inertia, gains)), float)
    return THETA.pack(dtype, length=length, mass=mass, com_distance=com_distance, cos_com_angle=np.cos(com_angle),
                      sin_com_angle=np.sin(com_angle), inertia=inertia, gravity=gravity, assembly=assembly,
                      singularity_tolerance=singularity_tolerance, task=np.asarray(task, dtype=float),
                      actuator=np.asarray(actuator, dtype=float), gains=gains)


def _theta(params: Parameters, assembly=1, singularity_tolerance=0.0, ik_mode=(1, -1)) -> np.ndarray:
    p = Parameters(*(np.asarray(v, dtype=float) for v in params))
    for name, value, width in zip(Parameters._fields, p, (5, 4, 4, 4, 4)):
        if value.shape != (width,):
            raise ValueError(f"Parameters.{name} must have {width} values, got shape {value.shape}")
    if assembly not in (1, -1):
        raise ValueError(f"assembly must be +1 or -1, got {assembly!r}")
    if tuple(ik_mode) not in IK_MODES:
        raise ValueError(f"mode must be one of {IK_MODES}, got {ik_mode!r}")
    task = (0, 0.0, 0.0, 0.0, 0.0, 0.0, ik_mode[0], ik_mode[1])
    return pack_theta(p.length, p.mass, p.com_distance, p.com_angle, p.inertia, np.zeros(6), assembly=assembly,
                      singularity_tolerance=singularity_tolerance, task=task)[0]


def _pose(params, q, assembly):
    theta = _theta(params, assembly)
    pose = configuration(theta, float(q[0]), float(q[1]))
    if not pose[0]:
        raise AssemblyError(f"the loop cannot close at q = {list(map(float, q))} (assembly {assembly})")
    return theta, pose


def passive_angles(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """``[q3, q4]`` (rad, in (-pi, pi]) closing the loop at actuated angles ``q`` (2,)."""
    _, (ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py) = _pose(params, q, assembly)
    return np.array([np.arctan2(s3, c3), np.arctan2(s4, c4)])


def full_coordinates(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """``q' = [q1, q2, q3, q4]`` (4,)."""
    return np.concatenate([np.asarray(q, dtype=float), passive_angles(params, q, assembly)])


def forward_kinematics(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """End effector ``(x, y)`` (2,), m."""
    pose = _pose(params, q, assembly)[1]
    return np.array([pose[14], pose[15]])


def inverse_kinematics(params: Parameters, point, mode=(1, -1)) -> np.ndarray:
    """Actuated angles ``[q1, q2]`` reaching ``point`` (2,) in working mode ``mode`` (signs)."""
    theta = _theta(params, ik_mode=mode)
    r, dr = np.empty(2), np.empty(2)
    if not inverse_kinematics_kernel(theta, float(point[0]), float(point[1]), 0.0, 0.0, r, dr):
        raise AssemblyError(f"point {list(map(float, point))} is out of reach")
    return r


def constraint(params: Parameters, qp) -> np.ndarray:
    """Loop-closure residual ``phi(q')`` (2,), eq. 6."""
    a1, a2, a3, a4, a5 = np.asarray(params.length, dtype=float)
    q1, q2, q3, q4 = qp
    return np.array([a1 * np.cos(q1) + a3 * np.cos(q1 + q3) - a2 * np.cos(q2) - a4 * np.cos(q2 + q4) - a5,
                     a1 * np.sin(q1) + a3 * np.sin(q1 + q3) - a2 * np.sin(q2) - a4 * np.sin(q2 + q4)])


def _trig(qp):
    """Cosines and sines of ``q1, q2, q1 + q3, q2 + q4`` (the arguments of :func:`passive_jacobian`)."""
    q1, q2, q3, q4 = (float(v) for v in qp)
    return (np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2), np.cos(q1 + q3), np.sin(q1 + q3),
            np.cos(q2 + q4), np.sin(q2 + q4))


def rho(params: Parameters, qp) -> np.ndarray:
    """``rho(q')`` (4, 2): ``dq' = rho dq`` (eq. 9)."""
    r30, r31, r40, r41 = passive_jacobian(_theta(params), *_trig(qp))
    return np.array([[1.0, 0.0], [0.0, 1.0], [r30, r31], [r40, r41]])


def rho_dot(params: Parameters, qp, dqp) -> np.ndarray:
    """Time derivative of ``rho`` (4, 2) along ``dq'`` (4,)."""
    a1, a2, a3, a4, _ = np.asarray(params.length, dtype=float)
    q1, q2, q3, q4 = qp
    d1, d2, d3, d4 = dqp
    c13, s13, c24, s24 = np.cos(q1 + q3), np.sin(q1 + q3), np.cos(q2 + q4), np.sin(q2 + q4)
    c1, s1, c2, s2 = np.cos(q1), np.sin(q1), np.cos(q2), np.sin(q2)
    w13, w24 = d1 + d3, d2 + d4
    phi = np.array([[-a1 * s1 - a3 * s13, a2 * s2 + a4 * s24, -a3 * s13, a4 * s24],
                    [a1 * c1 + a3 * c13, -a2 * c2 - a4 * c24, a3 * c13, -a4 * c24]])
    dphi = np.array([[-a1 * c1 * d1 - a3 * c13 * w13, a2 * c2 * d2 + a4 * c24 * w24, -a3 * c13 * w13, a4 * c24 * w24],
                     [-a1 * s1 * d1 - a3 * s13 * w13, a2 * s2 * d2 + a4 * s24 * w24, -a3 * s13 * w13, a4 * s24 * w24]])
    r = rho(params, qp)
    return np.vstack([np.zeros((2, 2)), -np.linalg.solve(phi[:, 2:], dphi @ r)])


def jacobian(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """Cartesian Jacobian ``d(x, y)/d(q1, q2)`` (2, 2), eq. 17."""
    theta, (ok, c1, s1, c2, s2, c13, s13, c24, s24, c3, s3, c4, s4, S, px, py) = _pose(params, q, assembly)
    r30, r31, r40, r41 = passive_jacobian(theta, c1, s1, c2, s2, c13, s13, c24, s24)
    return np.array(cartesian_jacobian(theta, c1, s1, c13, s13, r30, r31)).reshape(2, 2)


def singularity_measure(params: Parameters, qp) -> float:
    """``sin(q1 - q2 + q3 - q4)``: zero at the parallel singularity (section 2.7)."""
    q1, q2, q3, q4 = qp
    return float(np.sin(q1 - q2 + q3 - q4))


def is_singular(params: Parameters, q, assembly: int = 1, tolerance: float = SINGULARITY_TOLERANCE) -> bool:
    """True when the loop cannot close at ``q`` or ``|sin(q1 - q2 + q3 - q4)| < tolerance``."""
    try:
        qp = full_coordinates(params, q, assembly)
    except AssemblyError:
        return True
    return abs(singularity_measure(params, qp)) < tolerance


def free_mass_matrix(params: Parameters, qp) -> np.ndarray:
    """Free-system inertia ``D'(q')`` (4, 4), eq. 2 and 5."""
    a1, a2 = float(params.length[0]), float(params.length[1])
    m, lc, gam, inertia = (np.asarray(v, dtype=float) for v in params[1:])
    q3, q4 = qp[2], qp[3]
    D = np.zeros((4, 4))
    for (i, j), (ml, mp, a, q, gp) in {(0, 2): (0, 2, a1, q3, gam[2]), (1, 3): (1, 3, a2, q4, gam[3])}.items():
        c = np.cos(q + gp)
        D[i, i] = m[ml] * lc[ml] ** 2 + inertia[ml] + inertia[mp] + m[mp] * (a * a + lc[mp] ** 2 + 2 * a * lc[mp] * c)
        D[i, j] = D[j, i] = m[mp] * (lc[mp] ** 2 + a * lc[mp] * c) + inertia[mp]
        D[j, j] = m[mp] * lc[mp] ** 2 + inertia[mp]
    return D


def free_coriolis_matrix(params: Parameters, qp, dqp) -> np.ndarray:
    """Free-system Coriolis matrix ``C'(q', dq')`` (4, 4), eq. 3."""
    a1, a2 = float(params.length[0]), float(params.length[1])
    m, lc, gam = (np.asarray(v, dtype=float) for v in params[1:4])
    C = np.zeros((4, 4))
    for (i, j), (mp, a, q, gp) in {(0, 2): (2, a1, qp[2], gam[2]), (1, 3): (3, a2, qp[3], gam[3])}.items():
        h = -m[mp] * a * lc[mp] * np.sin(q + gp)
        C[i, i], C[i, j], C[j, i] = h * dqp[j], h * (dqp[i] + dqp[j]), -h * dqp[i]
    return C


def free_gravity(params: Parameters, qp) -> np.ndarray:
    """Free-system gravity vector ``g'(q')`` (4,), eq. 4."""
    a1, a2 = float(params.length[0]), float(params.length[1])
    m, lc, gam = (np.asarray(v, dtype=float) for v in params[1:4])
    q1, q2, q3, q4 = qp
    g3 = m[2] * lc[2] * np.cos(q1 + q3 + gam[2])
    g4 = m[3] * lc[3] * np.cos(q2 + q4 + gam[3])
    return GRAVITY * np.array([m[0] * lc[0] * np.cos(q1 + gam[0]) + m[2] * a1 * np.cos(q1) + g3,
                               m[1] * lc[1] * np.cos(q2 + gam[1]) + m[3] * a2 * np.cos(q2) + g4, g3, g4])


def mass_matrix(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """Reduced inertia ``D = rho^T D' rho`` (2, 2)."""
    qp = full_coordinates(params, q, assembly)
    r = rho(params, qp)
    return r.T @ free_mass_matrix(params, qp) @ r


def coriolis_matrix(params: Parameters, q, dq, assembly: int = 1) -> np.ndarray:
    """Reduced Coriolis matrix ``C = rho^T C' rho + rho^T D' rho_dot`` (2, 2)."""
    qp = full_coordinates(params, q, assembly)
    r = rho(params, qp)
    dqp = r @ np.asarray(dq, dtype=float)
    return r.T @ free_coriolis_matrix(params, qp, dqp) @ r + r.T @ free_mass_matrix(params, qp) @ rho_dot(params, qp, dqp)


def gravity_vector(params: Parameters, q, assembly: int = 1) -> np.ndarray:
    """Reduced gravity ``rho^T g'`` (2,)."""
    qp = full_coordinates(params, q, assembly)
    return rho(params, qp).T @ free_gravity(params, qp)


def forward_dynamics(params: Parameters, q, dq, tau, assembly: int = 1) -> np.ndarray:
    """Actuated accelerations ``ddq`` (2,) under joint torques ``tau`` (2,), N m (the kernel's code)."""
    theta = _theta(params, assembly)
    ddq = np.empty(2)
    if not dynamics_kernel(theta, np.asarray(q, dtype=float), np.asarray(dq, dtype=float),
                           np.asarray(tau, dtype=float), ddq):
        raise AssemblyError(f"no dynamics at q = {list(map(float, q))}: the loop cannot close or is singular")
    return ddq


def kinetic_energy(params: Parameters, q, dq, assembly: int = 1) -> float:
    """``0.5 dq^T D dq``, J."""
    dq = np.asarray(dq, dtype=float)
    return float(0.5 * dq @ mass_matrix(params, q, assembly) @ dq)


def potential_energy(params: Parameters, q, assembly: int = 1) -> float:
    """Gravitational potential energy ``g sum m_i y_ci`` (zero at y = 0), J."""
    a1, a2 = float(params.length[0]), float(params.length[1])
    m, lc, gam = (np.asarray(v, dtype=float) for v in params[1:4])
    q1, q2, q3, q4 = full_coordinates(params, q, assembly)
    y = [lc[0] * np.sin(q1 + gam[0]), lc[1] * np.sin(q2 + gam[1]),
         a1 * np.sin(q1) + lc[2] * np.sin(q1 + q3 + gam[2]), a2 * np.sin(q2) + lc[3] * np.sin(q2 + q4 + gam[3])]
    return float(GRAVITY * np.dot(m, y))


def manipulability(params: Parameters, q, assembly: int = 1) -> float:
    """``sqrt(det A) / tr A`` with ``A = J^-1 J^-T`` at ``q`` (J3's integrand, in [0, 1/2])."""
    _pose(params, q, assembly)
    return float(manipulability_kernel(_theta(params, assembly), float(q[0]), float(q[1])))
