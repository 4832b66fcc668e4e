"""3-DOF serial-parallel manipulator of seed 000 (Villarreal-Cervantes 2017, Fig. 1).

Five links in the vertical X-Z plane, three actuated joints ``q = [q1, q2, q3]``:
link 1 and link 3 turn with ``q1``, link 2 and link 4 with ``q2`` (a parallelogram
between them), link 5 (the end effector) with ``q2 + q3`` at the end of link 4.
The centre of mass of each body, read off the printed energies (5)-(6), is a sum of
rotating vectors ``sum_t c_t [cos, sin](A_t . q + offset_t)``:

====  ==========================================================  ===============
body  centre-of-mass position                                     rotates with
====  ==========================================================  ===============
1     lc1 e(q1 + g1)                                              q1
2     lc2 e(q2 + g2)                                              q2
3     l2 e(q2) + lc3 e(q1 + g3)                                   q1
4     l1 e(q1) - lc4 e(q2 + g4)                                   q2
5     l1 e(q1) - l4 e(q2) - lc5 e(q2 + q3 + g5)                   q2 + q3
====  ==========================================================  ===============

with ``e(a) = [cos a, sin a]`` and gravity along ``-z``. The equations of motion are
``M(q) ddq + C(q, dq) dq + G(q) = tau``.

Two implementations live here:

- the *clear* one (public functions :func:`mass_matrix`, :func:`coriolis_matrix`,
  :func:`gravity_vector`, :func:`forward_kinematics`, :func:`jacobian`): numpy, built
  from the body table above by the generic rotating-vector formulas; it is the
  reference the tests hold the fast kernel against (and the SymPy derivation holds it);
- the *fast* one (kernel v3), numba closed forms with trigonometric identities:
  :func:`prepare_kernel` once per design, then :func:`output_kernel_v3` and
  :func:`dynamics_kernel_v3` (and their lane twins :func:`output_lanes`, :func:`dynamics_lanes`):
  sines and cosines of q1, q2, q3 once per state by :func:`sincos`. Kernels v1 and v2 were
  retired in 0.2.0 (:mod:`mechatron.problems.kernels`).

The printed mass matrix, Coriolis matrix and Jacobian contain errors; see
``docs/printed-equations.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from mechatron.layout import ParameterLayout

GRAVITY = 9.81  # m/s^2
N_LINKS = 5
N_JOINTS = 3

THETA = ParameterLayout("serial-parallel-3dof", (
    ("mass", 5), ("com_distance", 5), ("com_angle", 5), ("inertia", 5), ("length", 5), ("cos_angle", 5),
    ("sin_angle", 5), ("gains", 9)))
"""The flat per-design parameter vector ``theta`` the kernels read (SI units), links 1..5 per block:
masses, centre-of-mass distances l_ci, their angles gamma_i, inertias I_i, kinematic lengths, cos
and sin of gamma_i; then the PID gains kp1, ki1, kd1, kp2, ki2, kd2, kp3, ki3, kd3."""

MASS, COM_DISTANCE, COM_ANGLE, INERTIA, LENGTH, COS_ANGLE, SIN_ANGLE, GAINS = (THETA.slice(n) for n in THETA.names)
I_MASS, I_COM_DISTANCE, I_INERTIA, I_LENGTH, I_COS_ANGLE, I_SIN_ANGLE = (
    THETA.start(n) for n in ("mass", "com_distance", "inertia", "length", "cos_angle", "sin_angle"))
"""Where each block starts in ``theta`` (ints: numba reads them as constants)."""
N_PHYSICAL = THETA.start("gains")
N_THETA = THETA.size


@dataclass(frozen=True)
class Parameters:
    """Physical parameters of the five links (SI units), each an array of shape (5,).

    Attributes
    ----------
    mass : kg
    com_distance : m, distance from the link's joint to its centre of mass (l_ci)
    com_angle : rad, angle of the centre of mass from the link axis (gamma_i)
    inertia : kg m^2, about the centre of mass (I_i)
    length : m, kinematic length (l_i, the ``a`` geometry parameter)
    """

    mass: np.ndarray
    com_distance: np.ndarray
    com_angle: np.ndarray
    inertia: np.ndarray
    length: np.ndarray

    def __post_init__(self) -> None:
        for name in ("mass", "com_distance", "com_angle", "inertia", "length"):
            value = np.asarray(getattr(self, name), dtype=float)
            if value.shape[-1:] != (N_LINKS,):
                raise ValueError(f"Parameters.{name} must have last dimension 5 (links 1..5), got shape {value.shape}")
            object.__setattr__(self, name, value)


def pack_theta(mass, com_distance, com_angle, inertia, length, gains) -> np.ndarray:
    """Pack physical parameters and PID gains into the kernel layout.

    All arguments have shape (N, 5) except ``gains`` (N, 9); returns (N, 44).
    """
    mass, com_distance, com_angle, inertia, length = (
        np.atleast_2d(np.asarray(v, dtype=float)) for v in (mass, com_distance, com_angle, inertia, length)
    )
    gains = np.atleast_2d(np.asarray(gains, dtype=float))
    with np.errstate(invalid="ignore"):
        cos_angle, sin_angle = np.cos(com_angle), np.sin(com_angle)
    return THETA.pack(mass=mass, com_distance=com_distance, com_angle=com_angle, inertia=inertia, length=length,
                      cos_angle=cos_angle, sin_angle=sin_angle, gains=gains)


def parameters_from_theta(theta: np.ndarray) -> Parameters:
    """The :class:`Parameters` stored in one kernel parameter vector (44,)."""
    theta = np.asarray(theta, dtype=float)
    return Parameters(theta[MASS], theta[COM_DISTANCE], theta[COM_ANGLE], theta[INERTIA], theta[LENGTH])


# --------------------------------------------------------------------------------------
# Clear implementation: the body table and the generic rotating-vector formulas.
# --------------------------------------------------------------------------------------


def _bodies(p: Parameters):
    """Body table: per body a list of (coefficient, angle row A (3,), offset) and rotation row B (3,)."""
    m, lc, g, l = p.mass, p.com_distance, p.com_angle, p.length
    e1, e2, e23 = np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 1.0, 1.0])
    return [
        (m[0], p.inertia[0], [(lc[0], e1, g[0])], e1),
        (m[1], p.inertia[1], [(lc[1], e2, g[1])], e2),
        (m[2], p.inertia[2], [(l[1], e2, 0.0), (lc[2], e1, g[2])], e1),
        (m[3], p.inertia[3], [(l[0], e1, 0.0), (-lc[3], e2, g[3])], e2),
        (m[4], p.inertia[4], [(l[0], e1, 0.0), (-l[3], e2, 0.0), (-lc[4], e23, g[4])], e23),
    ]


def mass_matrix(params: Parameters, q) -> np.ndarray:
    """Inertia matrix M(q), shape (3, 3), kg m^2: sum over bodies of m Jv^T Jv + I B B^T."""
    q = np.asarray(q, dtype=float)
    M = np.zeros((3, 3))
    for mass, inertia, terms, rotation in _bodies(params):
        Jv = np.zeros((2, 3))
        for c, A, offset in terms:
            angle = A @ q + offset
            Jv += c * np.outer([-np.sin(angle), np.cos(angle)], A)
        M += mass * Jv.T @ Jv + inertia * np.outer(rotation, rotation)
    return M


def coriolis_matrix(params: Parameters, q, dq) -> np.ndarray:
    """Coriolis/centrifugal matrix C(q, dq), shape (3, 3), from the Christoffel symbols.

    ``C dq`` is the velocity-product force and ``dM/dt - 2 C`` is skew-symmetric.
    For a rotating-vector body, ``C_ij = m sum_{t,s} c_t c_s sin(a_t - a_s) (A_s . dq) A_ti A_sj``.
    """
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    C = np.zeros((3, 3))
    for mass, _, terms, _ in _bodies(params):
        for ct, At, ot in terms:
            for cs, As, os_ in terms:
                diff = (At @ q + ot) - (As @ q + os_)
                C += mass * ct * cs * np.sin(diff) * (As @ dq) * np.outer(At, As)
    return C


def gravity_vector(params: Parameters, q) -> np.ndarray:
    """Gravity torques G(q) = dP/dq, shape (3,), N m."""
    q = np.asarray(q, dtype=float)
    G = np.zeros(3)
    for mass, _, terms, _ in _bodies(params):
        for c, A, offset in terms:
            G += GRAVITY * mass * c * np.cos(A @ q + offset) * A
    return G


def forward_kinematics(params: Parameters, q) -> tuple[float, float, float]:
    """End-effector pose (x, z, phi) in m, m, rad (eq. 10)."""
    q1, q2, q3 = np.asarray(q, dtype=float)
    l1, l4, l5 = params.length[0], params.length[3], params.length[4]
    x = l1 * np.cos(q1) - l4 * np.cos(q2) - l5 * np.cos(q2 + q3)
    z = l1 * np.sin(q1) - l4 * np.sin(q2) - l5 * np.sin(q2 + q3)
    return float(x), float(z), float(q2 + q3 - np.pi)


def jacobian(params: Parameters, q) -> np.ndarray:
    """Analytic Jacobian d(x, z, phi)/dq, shape (3, 3), the derivative of :func:`forward_kinematics`."""
    q1, q2, q3 = np.asarray(q, dtype=float)
    l1, l4, l5 = params.length[0], params.length[3], params.length[4]
    s23, c23 = np.sin(q2 + q3), np.cos(q2 + q3)
    return np.array(
        [
            [-l1 * np.sin(q1), l4 * np.sin(q2) + l5 * s23, l5 * s23],
            [l1 * np.cos(q1), -l4 * np.cos(q2) - l5 * c23, -l5 * c23],
            [0.0, 1.0, 1.0],
        ]
    )


def energy(params: Parameters, q, dq) -> float:
    """Total mechanical energy K + P (J), for the energy-balance check."""
    q, dq = np.asarray(q, dtype=float), np.asarray(dq, dtype=float)
    kinetic = 0.5 * dq @ mass_matrix(params, q) @ dq
    potential = 0.0
    for mass, _, terms, _ in _bodies(params):
        potential += GRAVITY * mass * sum(c * np.sin(A @ q + offset) for c, A, offset in terms)
    return float(kinetic + potential)


# Clear per-part callables in the simulator's signatures (see mechatron.simulation).


def dynamics_reference(theta, q, dq, u, ddq) -> bool:
    """Clear version of :func:`dynamics_kernel_v3`: ``ddq = M^-1 (u - C dq - G)``."""
    p = parameters_from_theta(theta)
    M = mass_matrix(p, q)
    rhs = u - coriolis_matrix(p, q, dq) @ dq - gravity_vector(p, q)
    if not (np.all(np.isfinite(M)) and np.all(np.isfinite(rhs))) or np.linalg.det(M) <= 1e-300:
        return False
    ddq[:] = np.linalg.solve(M, rhs)
    return True


def output_reference(theta, q, dq, y, dy, Jy) -> bool:
    """Clear version of :func:`output_kernel_v3`: pose, its rate ``J dq`` and ``J``."""
    p = parameters_from_theta(theta)
    y[:] = forward_kinematics(p, q)
    Jy[:, :] = jacobian(p, q)
    dy[:] = Jy @ dq
    return bool(np.all(np.isfinite(y)))


# --------------------------------------------------------------------------------------
# Fast implementation (kernel v3): per-design constants once, six sin/cos per state.
# --------------------------------------------------------------------------------------

FASTMATH = {"contract", "arcp", "nsz", "afn"}
"""Relaxed float flags of the per-design parts (:func:`prepare_kernel`, the v3 parts): no ``nnan``/``ninf``, so NaN and inf stay detectable, and no
``reassoc``: reassociation may fold a product that overflows into one that does not (an inf
running cost became a finite 1e306, ``tests/test_simulation.py::test_cost_overflow_is_a_divergence``)."""

# Layout of the work vector written by :func:`prepare_kernel` (see ClosedLoop.prepare).
(W_M11, W_M22, W_M33, W_K6, W_K7, W_A12C, W_A12S, W_P1C, W_P1S, W_P2C, W_P2S, W_G3, W_CG5, W_SG5,
 W_L1, W_L4, W_L5) = range(17)
W_TRIG = 17  # scratch: sin, cos of q1, q2, q3 at the state the output was last evaluated at
N_WORK = W_TRIG + 6


# fdlibm's argument reduction (pi/2 in three parts) and its sin/cos kernels on [-pi/4, pi/4].
_TWO_OVER_PI = 6.36619772367581382433e-01
_PIO2_1, _PIO2_2, _PIO2_3 = 1.57079632673412561417e+00, 6.07710050630396597660e-11, 2.02226624871116645580e-21
_S1, _S2, _S3 = -1.66666666666666324348e-01, 8.33333333332248946124e-03, -1.98412698298579493134e-04
_S4, _S5, _S6 = 2.75573137070700676789e-06, -2.50507602534068634195e-08, 1.58969099521155010221e-10
_C1, _C2, _C3 = 4.16666666666666019037e-02, -1.38888888888741095749e-03, 2.48015872894767294178e-05
_C4, _C5, _C6 = -2.75573143513906633035e-07, 2.08757232129817482790e-09, -1.13596475577881948265e-11
_SINCOS_RANGE = 1e5  # |x| (rad) below which the three-part reduction is exact to ~1e-16 absolute


@numba.njit(cache=True, error_model="numpy", inline="always")
def sincos(x):
    """``(sin x, cos x)`` of a real angle ``x`` (rad) with one argument reduction, within about
    1 ulp of ``np.sin``/``np.cos``; ``np.sin``/``np.cos`` themselves for |x| >= 1e5, NaN and inf.

    Inlined into its caller, whose flags must not include ``reassoc`` (it would undo the
    reduction's error compensation); ``contract`` (fused multiply-adds) only sharpens it.
    """
    if not abs(x) < _SINCOS_RANGE:
        return np.sin(x), np.cos(x)
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    quadrant = int(k) & 3
    if quadrant == 0:
        return s, c
    if quadrant == 1:
        return c, -s
    if quadrant == 2:
        return -s, -c
    return -c, s


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def prepare_kernel(theta, work):
    """Per-design constants of :func:`dynamics_kernel_v3` (mass-matrix constants, gravity and
    Coriolis coefficients with the link angles folded in by angle addition) into ``work`` (N_WORK,)."""
    m1, m2, m3, m4, m5 = (theta[I_MASS], theta[I_MASS + 1], theta[I_MASS + 2], theta[I_MASS + 3],
                          theta[I_MASS + 4])
    lc1, lc2, lc3, lc4, lc5 = (theta[I_COM_DISTANCE], theta[I_COM_DISTANCE + 1], theta[I_COM_DISTANCE + 2],
                               theta[I_COM_DISTANCE + 3], theta[I_COM_DISTANCE + 4])
    I1, I2, I3, I4, I5 = (theta[I_INERTIA], theta[I_INERTIA + 1], theta[I_INERTIA + 2], theta[I_INERTIA + 3],
                          theta[I_INERTIA + 4])
    l1, l2, l4, l5 = theta[I_LENGTH], theta[I_LENGTH + 1], theta[I_LENGTH + 3], theta[I_LENGTH + 4]
    cg1, cg2, cg3, cg4, cg5 = (theta[I_COS_ANGLE], theta[I_COS_ANGLE + 1], theta[I_COS_ANGLE + 2],
                               theta[I_COS_ANGLE + 3], theta[I_COS_ANGLE + 4])
    sg1, sg2, sg3, sg4, sg5 = (theta[I_SIN_ANGLE], theta[I_SIN_ANGLE + 1], theta[I_SIN_ANGLE + 2],
                               theta[I_SIN_ANGLE + 3], theta[I_SIN_ANGLE + 4])
    k3, k4, k5 = m3 * l2 * lc3, m4 * l1 * lc4, m5 * l1 * l4
    M33 = m5 * lc5 * lc5 + I5
    work[W_M11] = m1 * lc1 * lc1 + I1 + m3 * lc3 * lc3 + I3 + (m4 + m5) * l1 * l1
    work[W_M22] = m2 * lc2 * lc2 + I2 + m3 * l2 * l2 + m4 * lc4 * lc4 + I4 + m5 * l4 * l4 + M33
    work[W_M33] = M33
    work[W_K6] = m5 * l1 * lc5
    work[W_K7] = m5 * l4 * lc5
    work[W_A12C] = k3 * cg3 - k4 * cg4 - k5  # M12 = A12C cos(q1 - q2) - A12S sin(q1 - q2) - k6 cos(q1 - q2 - q3 - g5)
    work[W_A12S] = k3 * sg3 + k4 * sg4
    work[W_P1C] = GRAVITY * (m1 * lc1 * cg1 + m3 * lc3 * cg3 + (m4 + m5) * l1)  # G1 = P1C c1 - P1S s1
    work[W_P1S] = GRAVITY * (m1 * lc1 * sg1 + m3 * lc3 * sg3)
    work[W_P2C] = GRAVITY * (m2 * lc2 * cg2 + m3 * l2 - m5 * l4 - m4 * lc4 * cg4)  # G2 = P2C c2 - P2S s2 + G3
    work[W_P2S] = GRAVITY * (m2 * lc2 * sg2 - m4 * lc4 * sg4)
    work[W_G3] = GRAVITY * m5 * lc5
    work[W_CG5], work[W_SG5] = cg5, sg5
    work[W_L1], work[W_L4], work[W_L5] = l1, l4, l5


# --------------------------------------------------------------------------------------
# v3: one arithmetic, shared by the one-design parts and the lane parts (16 designs at a time).
# --------------------------------------------------------------------------------------


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _pose(l1, l4, l5, s1, c1, s2, c2, s3, c3):
    """Pose (x, z) and the Jacobian's first two rows ``(J00, J01, J02, J10, J11, J12)`` from the
    lengths l1, l4, l5 (m) and the sines and cosines of q1..q3 (the one-design and lane outputs share it)."""
    s23, c23 = s2 * c3 + c2 * s3, c2 * c3 - s2 * s3
    return (l1 * c1 - l4 * c2 - l5 * c23, l1 * s1 - l4 * s2 - l5 * s23,
            -l1 * s1, l4 * s2 + l5 * s23, l5 * s23, l1 * c1, -l4 * c2 - l5 * c23, -l5 * c23)


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def _accelerations(M11, M22c, M33, k6, k7, a12c, a12s, p1c, p1s, p2c, p2s, g3, cg5, sg5,
                   s1, c1, s2, c2, s3, c3, w1, w2, w3, u1, u2, u3):
    """``(ok, ddq1, ddq2, ddq3)``: the dynamics from the per-design constants (the ``W_*`` work
    entries, in that order), the sines and cosines of q1..q3, the rates and the torques; ``ok`` is
    False where the mass matrix is singular or non-finite (the one-design and lane dynamics share it)."""
    w23 = w2 + w3
    c12, s12 = c1 * c2 + s1 * s2, s1 * c2 - c1 * s2  # q1 - q2
    c35, s35 = c3 * cg5 - s3 * sg5, s3 * cg5 + c3 * sg5  # q3 + g5
    cC, sC = c12 * c35 + s12 * s35, s12 * c35 - c12 * s35  # q1 - q2 - q3 - g5
    M23 = M33 + k7 * c35
    M22 = M22c + 2.0 * k7 * c35
    M13 = -k6 * cC
    M12 = a12c * c12 - a12s * s12 + M13
    S = a12c * s12 + a12s * c12  # k3 sin(q1-q2+g3) - k4 sin(q1-q2-g4) - k5 sin(q1-q2)
    a1, a2, a23 = w1 * w1, w2 * w2, w23 * w23
    k6sC, k7s35 = k6 * sC, k7 * s35
    h1 = S * a2 - k6sC * a23
    h2 = (k6sC - S) * a1 + k7s35 * (a2 - a23)
    h3 = k6sC * a1 + k7s35 * a2
    G3 = -g3 * (c2 * c35 - s2 * s35)  # cos(q2 + q3 + g5)
    G1 = p1c * c1 - p1s * s1
    G2 = p2c * c2 - p2s * s2 + G3
    r1, r2, r3 = u1 - h1 - G1, u2 - h2 - G2, u3 - h3 - G3
    # Cramer's rule on the symmetric 3 x 3 system.
    A11 = M22 * M33 - M23 * M23
    A12 = M13 * M23 - M12 * M33
    A13 = M12 * M23 - M13 * M22
    det = M11 * A11 + M12 * A12 + M13 * A13
    ok = det.real > 1e-300 and abs(det.real) < np.inf and abs(det.imag) < np.inf
    A22 = M11 * M33 - M13 * M13
    A23 = M12 * M13 - M11 * M23
    A33 = M11 * M22 - M12 * M12
    inv = 1.0 / det
    return (ok, (A11 * r1 + A12 * r2 + A13 * r3) * inv, (A12 * r1 + A22 * r2 + A23 * r3) * inv,
            (A13 * r1 + A23 * r2 + A33 * r3) * inv)


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def output_kernel_v3(work, q, dq, y, dy, Jy):
    """Pose ``y = (x, z, phi)`` (3,), its rate ``dy = J dq`` and the Jacobian ``Jy`` (3, 3) through
    :func:`_pose` (the one-design twin of :func:`output_lanes`, for rows the lane kernel hands off); leaves sin, cos of q1..q3 in ``work[W_TRIG:]``."""
    s1, c1 = sincos(q[0])
    s2, c2 = sincos(q[1])
    s3, c3 = sincos(q[2])
    work[W_TRIG], work[W_TRIG + 1], work[W_TRIG + 2] = s1, c1, s2
    work[W_TRIG + 3], work[W_TRIG + 4], work[W_TRIG + 5] = c2, s3, c3
    y[0], y[1], Jy[0, 0], Jy[0, 1], Jy[0, 2], Jy[1, 0], Jy[1, 1], Jy[1, 2] = _pose(
        work[W_L1], work[W_L4], work[W_L5], s1, c1, s2, c2, s3, c3)
    y[2] = q[1] + q[2] - np.pi
    Jy[2, 0] = 0.0
    Jy[2, 1] = 1.0
    Jy[2, 2] = 1.0
    for i in range(3):
        dy[i] = Jy[i, 0] * dq[0] + Jy[i, 1] * dq[1] + Jy[i, 2] * dq[2]
    return True


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def dynamics_kernel_v3(work, q, dq, u, ddq):
    """Joint accelerations ``ddq`` (3,) for torques ``u`` (3,) through :func:`_accelerations` (the
    one-design twin of :func:`dynamics_lanes`); False if M is singular or non-finite; reads the sines and cosines :func:`output_kernel_v3` left."""
    ok, ddq[0], ddq[1], ddq[2] = _accelerations(
        work[W_M11], work[W_M22], work[W_M33], work[W_K6], work[W_K7], work[W_A12C], work[W_A12S],
        work[W_P1C], work[W_P1S], work[W_P2C], work[W_P2S], work[W_G3], work[W_CG5], work[W_SG5],
        work[W_TRIG], work[W_TRIG + 1], work[W_TRIG + 2], work[W_TRIG + 3], work[W_TRIG + 4], work[W_TRIG + 5],
        dq[0], dq[1], dq[2], u[0], u[1], u[2])
    return ok


# --------------------------------------------------------------------------------------
# Lane parts (v3): the same arithmetic on lane ``l`` of a block of designs, branch-free.
# --------------------------------------------------------------------------------------

LANE_LIMIT = _SINCOS_RANGE
"""The lane parts are exact while every state component is below this (rad, rad/s): their
:func:`sincos_lane` has no fallback (see ClosedLoop.lane_limit)."""


@numba.njit(cache=True, error_model="numpy", inline="always")
def sincos_lane(x):
    """:func:`sincos` without its branches (vectorisable), for |x| < :data:`LANE_LIMIT` only."""
    k = np.floor(x * _TWO_OVER_PI + 0.5)
    r = ((x - k * _PIO2_1) - k * _PIO2_2) - k * _PIO2_3
    z = r * r
    s = r + r * z * (_S1 + z * (_S2 + z * (_S3 + z * (_S4 + z * (_S5 + z * _S6)))))
    c = 1.0 - 0.5 * z + z * z * (_C1 + z * (_C2 + z * (_C3 + z * (_C4 + z * (_C5 + z * _C6)))))
    quadrant = np.int64(k) & 3
    odd = (quadrant & 1) == 1
    sin_sign = -1.0 if quadrant >= 2 else 1.0
    cos_sign = -1.0 if (quadrant == 1 or quadrant == 2) else 1.0
    return (c if odd else s) * sin_sign, (s if odd else c) * cos_sign


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def output_lanes(S, at, l):
    """:func:`output_kernel_v3` on lane ``l`` of the flat lane buffer ``S`` laid out by ``at`` (a
    :class:`mechatron.simulation.LaneLayout`); exact for |q| < :data:`LANE_LIMIT`."""
    L = at.lanes
    w, q, dq, y, dy, jy = (at.work * L + l, at.q * L + l, at.dq * L + l, at.y * L + l, at.dy * L + l,
                           at.Jy * L + l)
    t = w + W_TRIG * L
    s1, c1 = sincos_lane(S[q])
    s2, c2 = sincos_lane(S[q + L])
    s3, c3 = sincos_lane(S[q + 2 * L])
    S[t], S[t + L], S[t + 2 * L], S[t + 3 * L], S[t + 4 * L], S[t + 5 * L] = s1, c1, s2, c2, s3, c3
    S[y], S[y + L], S[jy], S[jy + L], S[jy + 2 * L], S[jy + 3 * L], S[jy + 4 * L], S[jy + 5 * L] = _pose(
        S[w + W_L1 * L], S[w + W_L4 * L], S[w + W_L5 * L], s1, c1, s2, c2, s3, c3)
    S[y + 2 * L] = S[q + L] + S[q + 2 * L] - np.pi
    S[jy + 6 * L] = 0.0
    S[jy + 7 * L] = 1.0
    S[jy + 8 * L] = 1.0
    for i in range(3):
        S[dy + i * L] = (S[jy + 3 * i * L] * S[dq] + S[jy + (3 * i + 1) * L] * S[dq + L]
                         + S[jy + (3 * i + 2) * L] * S[dq + 2 * L])
    return True


@numba.njit(cache=True, fastmath=FASTMATH, error_model="numpy", inline="always")
def dynamics_lanes(S, at, l):
    """:func:`dynamics_kernel_v3` on lane ``l`` of the lane buffer (after :func:`output_lanes`)."""
    L = at.lanes
    w, dq, u, ddq = at.work * L + l, at.dq * L + l, at.u * L + l, at.ddq * L + l
    ok, S[ddq], S[ddq + L], S[ddq + 2 * L] = _accelerations(
        S[w + W_M11 * L], S[w + W_M22 * L], S[w + W_M33 * L], S[w + W_K6 * L], S[w + W_K7 * L], S[w + W_A12C * L],
        S[w + W_A12S * L], S[w + W_P1C * L], S[w + W_P1S * L], S[w + W_P2C * L], S[w + W_P2S * L],
        S[w + W_G3 * L], S[w + W_CG5 * L], S[w + W_SG5 * L], S[w + W_TRIG * L], S[w + (W_TRIG + 1) * L],
        S[w + (W_TRIG + 2) * L], S[w + (W_TRIG + 3) * L], S[w + (W_TRIG + 4) * L], S[w + (W_TRIG + 5) * L],
        S[dq], S[dq + L], S[dq + 2 * L], S[u], S[u + L], S[u + 2 * L])
    return ok
