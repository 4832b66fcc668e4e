"""Symbolic cross-check of the 3-DOF serial-parallel manipulator (seed 000).

The kinetic energy (5) and potential energy (6) are transcribed *exactly as
printed* in the paper; M, C (Christoffel symbols) and G are derived from them
with SymPy and compared with ``mechatron.plants.serial_parallel_3dof`` at
random states and random positive parameters.  The Jacobian is derived from
the forward kinematics (10).

``test_printed_forms_discrepancies`` transcribes the printed M, C, G (after
eq. 8), the printed Jacobian (11)-(12) and the printed state-space form (8),
and asserts that they differ from the derived forms in exactly the entries
listed in ``docs/printed-equations.md``.

The derivation is done once per module (fixture ``derived``); no
simplification is attempted, so the whole file runs in a few seconds.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp
from symbolic import christoffel_coriolis

from mechatron.plants import serial_parallel_3dof as _plant_module

N_STATES = 20
RTOL = 1e-10
ATOL = 1e-10

# --------------------------------------------------------------------------
# Symbols
# --------------------------------------------------------------------------
m1, m2, m3, m4, m5 = M_SYM = sp.symbols("m1:6", positive=True)
lc1, lc2, lc3, lc4, lc5 = LC_SYM = sp.symbols("lc1:6", positive=True)
g1, g2, g3, g4, g5 = GAM_SYM = sp.symbols("g1:6", real=True)  # gamma_i
I1, I2, I3, I4, I5 = I_SYM = sp.symbols("I1:6", positive=True)
l1, l2, l3, l4, l5 = L_SYM = sp.symbols("l1:6", positive=True)
q1, q2, q3 = Q = sp.symbols("q1:4", real=True)
dq1, dq2, dq3 = DQ = sp.symbols("dq1:4", real=True)
ddq1, ddq2, ddq3 = DDQ = sp.symbols("ddq1:4", real=True)
g = sp.Symbol("g", positive=True)

PARAM_SYMS = (*M_SYM, *LC_SYM, *GAM_SYM, *I_SYM, *L_SYM, g)
cos, sin, pi = sp.cos, sp.sin, sp.pi


# --------------------------------------------------------------------------
# Eq. (5) and (6), transcribed exactly as printed (term order kept)
# --------------------------------------------------------------------------
def printed_kinetic_energy():
    return (
        dq1**2 * (m1 * lc1**2 + I1) / 2
        + dq2**2 * (m2 * lc2**2 + I2) / 2
        + m3 * (l2 * dq2 * cos(q2) + lc3 * dq1 * cos(g3 + q1)) ** 2 / 2
        + I5 * (dq2 / 2 + dq3 / 2) * (dq2 + dq3)
        + I4 * dq2**2 / 2
        + m5
        * (
            dq2 * (l4 * cos(q2) + lc5 * cos(g5 + q2 + q3))
            - l1 * dq1 * cos(q1)
            + lc5 * dq3 * cos(g5 + q2 + q3)
        )
        ** 2
        / 2
        + m4 * (l1 * dq1 * sin(q1) - lc4 * dq2 * sin(g4 + q2)) ** 2 / 2
        + m3 * (l2 * dq2 * sin(q2) + lc3 * dq1 * sin(g3 + q1)) ** 2 / 2
        + m5
        * (
            dq2 * (l4 * sin(q2) + lc5 * sin(g5 + q2 + q3))
            - l1 * dq1 * sin(q1)
            + lc5 * dq3 * sin(g5 + q2 + q3)
        )
        ** 2
        / 2
        + m4 * (l1 * dq1 * cos(q1) - lc4 * dq2 * cos(g4 + q2)) ** 2 / 2
        + I3 * dq1**2 / 2
    )


def printed_potential_energy():
    return (
        m1 * g * (lc1 * sin(q1 + g1))
        + m2 * g * (lc2 * sin(q2 + g2))
        + m3 * g * (l2 * sin(q2) + lc3 * sin(q1 + g3))
        + m4 * g * (l1 * sin(q1) - lc4 * sin(q2 + g4))
        + m5 * g * (l1 * sin(q1) - l4 * sin(q2))
        - m5 * g * lc5 * sin(q2 + q3 + g5)
    )


def printed_forward_kinematics():
    """Eq. (10) (the paper calls the second coordinate y-hat; it is z)."""
    x = l1 * cos(q1) - l4 * cos(q2) - l5 * cos(q2 + q3)
    z = l1 * sin(q1) - l4 * sin(q2) - l5 * sin(q2 + q3)
    phi = q2 + q3 - pi
    return sp.Matrix([x, z, phi])


# --------------------------------------------------------------------------
# Printed M, C, G (after eq. 8) and Jacobian (11)-(12), transcribed as printed
# --------------------------------------------------------------------------
def printed_mass_matrix():
    M11 = I1 + I3 + l1**2 * m5 + lc3**2 * m3
    M22 = (
        m3 * l2**2
        + m5 * l4**2
        + 2 * m5 * cos(q3 + g5) * l4 * lc5
        + m2 * lc2**2
        + m4 * lc4**2
        + m5 * lc5**2
        + I2
        + I4
        + I5
    )
    M33 = m5 * lc5**2 + I5
    M23 = m5 * lc5**2 + l4 * m5 * cos(q3 + g5) * lc5 + I5
    M13 = -l1 * lc5 * m5 * cos(-q1 + q2 + q3 + g5)
    M12 = (
        l2 * lc3 * m3 * cos(q1 - q2 + g3)
        - l1 * lc4 * m4 * cos(-q1 + q2 + g4)
        - l1 * lc5 * m5 * cos(-q1 + q2 + q3 + g5)
        - l1 * l4 * m5 * cos(q1 - q2)
    )
    return sp.Matrix([[M11, M12, M13], [M12, M22, M23], [M13, M23, M33]])


def printed_coriolis_matrix():
    s5 = sin(-q1 + q2 + q3 + g5)
    C12 = (
        l2 * lc3 * m3 * sin(q1 - q2 + g3)
        + l1 * lc4 * m4 * sin(-q1 + q2 + g4)
        + l1 * lc5 * m5 * s5
        - l1 * l4 * m5 * sin(q1 - q2)
    ) * dq2 + l1 * lc5 * m5 * s5 * dq3
    C13 = l1 * lc5 * m5 * s5 * (dq2 + dq3)
    C21 = (
        l1 * l4 * m5 * sin(q1 - q2) * dq1
        - l1 * lc5 * m5 * s5 * dq1
        - l2 * lc3 * m3 * sin(q1 - q2 + g3) * dq1
        - l1 * lc4 * m4 * sin(-q1 + q2 + g4) * dq1
    )
    C22 = -l4 * lc5 * m5 * sin(q3 + g5) * dq3
    C23 = -l4 * lc5 * m5 * sin(q3 + g5) * (dq2 + dq3)
    C31 = -l1 * lc5 * m5 * s5 * dq1
    C32 = l4 * lc5 * m5 * sin(q3 + g5) * dq2
    C11 = C33 = 0
    return sp.Matrix([[C11, C12, C13], [C21, C22, C23], [C31, C32, C33]])


def printed_gravity_vector():
    G1 = g * (
        l1 * m4 * cos(q1)
        + l1 * m5 * cos(q1)
        + lc1 * m1 * cos(q1 + g1)
        + lc3 * m3 * cos(q1 + g3)
    )
    G3 = -g * lc5 * m5 * cos(q2 + q3 + g5)
    G2 = (
        g * lc2 * m2 * cos(q2 + g2)
        - g * m5 * (l4 * cos(q2) + lc5 * cos(q2 + q3 + g5))
        - g * lc4 * m4 * cos(q2 + g4)
        + g * l2 * m3 * cos(q2)
    )
    return sp.Matrix([G1, G2, G3])


def printed_jacobian():
    J11 = l1 * sin(q1)
    J12 = l4 * sin(q2) + l5 * sin(q2 + q3)
    J13 = l5 * sin(q2 + q3)
    J31 = 0
    J32 = J33 = 1
    J21 = l1 * cos(q1)
    J22 = -l4 * cos(q2) - l5 * cos(q2 + q3)
    J23 = -l5 * cos(q2 + q3)
    return sp.Matrix([[J11, J12, J13], [J21, J22, J23], [J31, J32, J33]])


# Entries (1-based) in which the printed forms differ from the derived ones.
# Keep in sync with docs/printed-equations.md.
EXPECTED_DISCREPANCIES = {
    "M": {(1, 1)},
    "C": set(),
    "G": set(),
    "J": {(1, 1)},
}


# --------------------------------------------------------------------------
# Derivation fixture
# --------------------------------------------------------------------------
def _lam(expr, args):
    return sp.lambdify(args, expr, modules="numpy")


@pytest.fixture(scope="module")
def derived():
    K = printed_kinetic_energy()
    P = printed_potential_energy()
    dqv = sp.Matrix(DQ)

    M = sp.hessian(K, DQ)
    C = christoffel_coriolis(M, Q, DQ)  # Christoffel symbols of the first kind
    G = sp.Matrix([sp.diff(P, qi) for qi in Q])
    Mdot = sum((sp.diff(M, Q[k]) * DQ[k] for k in range(3)), sp.zeros(3, 3))

    # Euler-Lagrange (7) directly, independent of the Christoffel construction:
    # tau_i = d/dt dL/ddq_i - dL/dq_i, with d/dt by the chain rule.
    L = K - P
    tau_el = sp.zeros(3, 1)
    for i in range(3):
        p_i = sp.diff(L, DQ[i])
        dp_dt = sum(sp.diff(p_i, Q[k]) * DQ[k] + sp.diff(p_i, DQ[k]) * DDQ[k] for k in range(3))
        tau_el[i] = dp_dt - sp.diff(L, Q[i])

    fk = printed_forward_kinematics()
    J = fk.jacobian(Q)

    a_q = (*PARAM_SYMS, *Q)
    a_qd = (*PARAM_SYMS, *Q, *DQ)
    a_qdd = (*PARAM_SYMS, *Q, *DQ, *DDQ)
    d = {
        "K": _lam(K, a_qd),
        "P": _lam(P, a_q),
        "M": _lam(M, a_q),
        "C": _lam(C, a_qd),
        "G": _lam(G, a_q),
        "Cdq": _lam(C * dqv, a_qd),
        "Mdot": _lam(Mdot, a_qd),
        "tau_el": _lam(tau_el, a_qdd),
        "fk": _lam(fk, a_q),
        "J": _lam(J, a_q),
        "printed_M": _lam(printed_mass_matrix(), a_q),
        "printed_C": _lam(printed_coriolis_matrix(), a_qd),
        "printed_G": _lam(printed_gravity_vector(), a_q),
        "printed_J": _lam(printed_jacobian(), a_q),
    }
    return d


# --------------------------------------------------------------------------
# Random parameters / states
# --------------------------------------------------------------------------
GRAV = 9.81


def _random_param_arrays(rng):
    return dict(
        mass=rng.uniform(0.05, 2.0, 5),
        com_distance=rng.uniform(0.01, 0.4, 5),
        com_angle=rng.uniform(-math.pi, math.pi, 5),
        inertia=rng.uniform(1e-4, 5e-2, 5),
        length=rng.uniform(0.05, 0.5, 5),
    )


def _sym_args(pa, gravity=GRAV):
    return (
        *pa["mass"],
        *pa["com_distance"],
        *pa["com_angle"],
        *pa["inertia"],
        *pa["length"],
        gravity,
    )


def _cases(seed=20240501, n=N_STATES):
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        pa = _random_param_arrays(rng)
        q = rng.uniform(-math.pi, math.pi, 3)
        dq = rng.uniform(-3.0, 3.0, 3)
        ddq = rng.uniform(-10.0, 10.0, 3)
        out.append((pa, q, dq, ddq))
    return out


CASES = _cases()


@pytest.fixture(scope="module")
def plant():
    return _plant_module


def _params(plant, pa):
    return plant.Parameters(
        mass=np.array(pa["mass"]),
        com_distance=np.array(pa["com_distance"]),
        com_angle=np.array(pa["com_angle"]),
        inertia=np.array(pa["inertia"]),
        length=np.array(pa["length"]),
    )


def _close(actual, expected, rtol=RTOL, atol=ATOL, what=""):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    np.testing.assert_allclose(actual, expected.reshape(actual.shape), rtol=rtol, atol=atol, err_msg=what)


# --------------------------------------------------------------------------
# 1. Dynamics against the derivation from (5)-(6)
# --------------------------------------------------------------------------
def test_gravity_constant(plant):
    assert plant.GRAVITY == 9.81


@pytest.mark.parametrize("k", range(N_STATES))
def test_mass_matrix_matches_derivation(plant, derived, k):
    pa, q, dq, _ = CASES[k]
    Mm = np.asarray(plant.mass_matrix(_params(plant, pa), q), dtype=float)
    assert Mm.shape == (3, 3)
    _close(Mm, derived["M"](*_sym_args(pa), *q), what="M")
    np.testing.assert_allclose(Mm, Mm.T, rtol=0, atol=1e-14)
    assert np.all(np.linalg.eigvalsh(Mm) > 0.0), "M must be positive definite"


@pytest.mark.parametrize("k", range(N_STATES))
def test_coriolis_matrix_matches_christoffel(plant, derived, k):
    pa, q, dq, _ = CASES[k]
    p = _params(plant, pa)
    Cm = np.asarray(plant.coriolis_matrix(p, q, dq), dtype=float)
    assert Cm.shape == (3, 3)
    _close(Cm, derived["C"](*_sym_args(pa), *q, *dq), what="C")
    _close(Cm @ dq, derived["Cdq"](*_sym_args(pa), *q, *dq), what="C dq")


@pytest.mark.parametrize("k", range(N_STATES))
def test_gravity_vector_matches_dP_dq(plant, derived, k):
    pa, q, _, _ = CASES[k]
    Gm = np.asarray(plant.gravity_vector(_params(plant, pa), q), dtype=float)
    assert Gm.shape == (3,)
    _close(Gm, derived["G"](*_sym_args(pa, plant.GRAVITY), *q), what="G")


@pytest.mark.parametrize("k", range(N_STATES))
def test_mdot_minus_2c_skew_symmetric(plant, derived, k):
    pa, q, dq, _ = CASES[k]
    p = _params(plant, pa)
    Cm = np.asarray(plant.coriolis_matrix(p, q, dq), dtype=float)
    # symbolic Mdot
    Md = np.asarray(derived["Mdot"](*_sym_args(pa), *q, *dq), dtype=float)
    S = Md - 2.0 * Cm
    np.testing.assert_allclose(S, -S.T, rtol=0, atol=1e-10 * max(1.0, np.abs(Md).max()))
    # Mdot of the module by central differencing along dq
    h = 1e-6
    Md_fd = (
        np.asarray(plant.mass_matrix(p, q + h * dq), dtype=float)
        - np.asarray(plant.mass_matrix(p, q - h * dq), dtype=float)
    ) / (2 * h)
    np.testing.assert_allclose(Md_fd, Md, rtol=0, atol=1e-7 * max(1.0, np.abs(Md).max()))
    S_fd = Md_fd - 2.0 * Cm
    np.testing.assert_allclose(S_fd, -S_fd.T, rtol=0, atol=1e-7 * max(1.0, np.abs(Md).max()))


@pytest.mark.parametrize("k", range(N_STATES))
def test_equations_of_motion_match_euler_lagrange(plant, derived, k):
    """M ddq + C dq + G of the module equals d/dt dL/ddq - dL/dq from (5)-(6)."""
    pa, q, dq, ddq = CASES[k]
    p = _params(plant, pa)
    tau_mod = (
        np.asarray(plant.mass_matrix(p, q), dtype=float) @ ddq
        + np.asarray(plant.coriolis_matrix(p, q, dq), dtype=float) @ dq
        + np.asarray(plant.gravity_vector(p, q), dtype=float)
    )
    tau_el = derived["tau_el"](*_sym_args(pa, plant.GRAVITY), *q, *dq, *ddq)
    _close(tau_mod, tau_el, rtol=1e-10, atol=1e-9, what="tau")


# --------------------------------------------------------------------------
# 2. Kinematics
# --------------------------------------------------------------------------
@pytest.mark.parametrize("k", range(N_STATES))
def test_forward_kinematics_matches_eq10(plant, derived, k):
    pa, q, _, _ = CASES[k]
    fk = plant.forward_kinematics(_params(plant, pa), q)
    assert len(fk) == 3
    _close(np.array([float(v) for v in fk]), derived["fk"](*_sym_args(pa), *q), what="FK")


@pytest.mark.parametrize("k", range(N_STATES))
def test_jacobian_matches_derivative_of_fk(plant, derived, k):
    pa, q, _, _ = CASES[k]
    p = _params(plant, pa)
    Jm = np.asarray(plant.jacobian(p, q), dtype=float)
    assert Jm.shape == (3, 3)
    _close(Jm, derived["J"](*_sym_args(pa), *q), what="J vs symbolic d(10)/dq")
    # central finite difference of the module's own forward kinematics
    h = 1e-6
    J_fd = np.empty((3, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fp = np.array([float(v) for v in plant.forward_kinematics(p, q + e)])
        fm = np.array([float(v) for v in plant.forward_kinematics(p, q - e)])
        J_fd[:, j] = (fp - fm) / (2 * h)
    np.testing.assert_allclose(Jm, J_fd, rtol=0, atol=1e-8)


# --------------------------------------------------------------------------
# 3. Energy consistency
# --------------------------------------------------------------------------
@pytest.mark.parametrize("k", range(N_STATES))
def test_kinetic_energy_equals_quadratic_form(plant, derived, k):
    pa, q, dq, _ = CASES[k]
    Mm = np.asarray(plant.mass_matrix(_params(plant, pa), q), dtype=float)
    K = derived["K"](*_sym_args(pa), *q, *dq)
    assert 0.5 * dq @ Mm @ dq == pytest.approx(float(K), rel=1e-12, abs=1e-14)


def _com_positions():
    """Centre-of-mass positions implied by (6): z_i = h_i, x_i the matching cosines."""
    e = lambda a: sp.Matrix([cos(a), sin(a)])  # noqa: E731
    return [
        lc1 * e(q1 + g1),
        lc2 * e(q2 + g2),
        l2 * e(q2) + lc3 * e(q1 + g3),
        l1 * e(q1) - lc4 * e(q2 + g4),
        l1 * e(q1) - l4 * e(q2) - lc5 * e(q2 + q3 + g5),
    ]


def test_energies_5_and_6_describe_the_same_mechanism():
    """K of (5) equals sum 1/2 m_i |d r_i/dt|^2 + 1/2 I_i w_i^2 with r_i the centres
    of mass whose heights are the h_i of (6); link angular rates dq1, dq2, dq1, dq2,
    dq2+dq3 (links 3 // 1 and 4 // 2 form the parallelogram)."""
    K = printed_kinetic_energy()
    P = printed_potential_energy()
    r = _com_positions()
    w = [dq1, dq2, dq1, dq2, dq2 + dq3]
    K_rebuilt = 0
    P_rebuilt = 0
    for ri, mi, Ii, wi in zip(r, M_SYM, I_SYM, w):
        v = ri.jacobian(Q) * sp.Matrix(DQ)
        K_rebuilt += mi * (v.T * v)[0] / 2 + Ii * wi**2 / 2
        P_rebuilt += mi * g * ri[1]
    fK = _lam(K - K_rebuilt, (*PARAM_SYMS, *Q, *DQ))
    fP = _lam(P - P_rebuilt, (*PARAM_SYMS, *Q))
    for pa, q, dq, _ in CASES:
        assert abs(fK(*_sym_args(pa), *q, *dq)) < 1e-12
        assert abs(fP(*_sym_args(pa), *q)) < 1e-12


def test_potential_energy_consistent_with_forward_kinematics(derived):
    """Link 5's centre of mass with l_c5 = l5, gamma5 = 0 is the tip of (10); link 4's
    with l_c4 = l4, gamma4 = 0 is the wrist, i.e. the tip of (10) with l5 = 0."""
    rng = np.random.default_rng(7)
    for pa, q, _, _ in CASES:
        pa = {k: v.copy() for k, v in pa.items()}
        # isolate link 5
        only5 = {k: v.copy() for k, v in pa.items()}
        only5["mass"] = np.array([0, 0, 0, 0, rng.uniform(0.1, 2.0)])
        only5["com_distance"][4] = only5["length"][4]
        only5["com_angle"][4] = 0.0
        P5 = derived["P"](*_sym_args(only5), *q)
        z_tip = derived["fk"](*_sym_args(only5), *q)[1]
        assert P5 == pytest.approx(only5["mass"][4] * GRAV * float(np.ravel(z_tip)[0]), rel=1e-12, abs=1e-14)
        # isolate link 4
        only4 = {k: v.copy() for k, v in pa.items()}
        only4["mass"] = np.array([0, 0, 0, rng.uniform(0.1, 2.0), 0])
        only4["com_distance"][3] = only4["length"][3]
        only4["com_angle"][3] = 0.0
        only4["length"][4] = 0.0
        P4 = derived["P"](*_sym_args(only4), *q)
        z_wrist = derived["fk"](*_sym_args(only4), *q)[1]
        assert P4 == pytest.approx(only4["mass"][3] * GRAV * float(np.ravel(z_wrist)[0]), rel=1e-12, abs=1e-14)


def test_potential_energy_consistent_with_module_kinematics(plant):
    """Same check through the module: with all mass in link 5 at the tool point,
    G = m5 g J[1, :] (gradient of m5 g z_tip)."""
    rng = np.random.default_rng(11)
    for pa, q, _, _ in CASES:
        pa = {k: v.copy() for k, v in pa.items()}
        pa["mass"] = np.array([0, 0, 0, 0, rng.uniform(0.1, 2.0)])
        pa["com_distance"][4] = pa["length"][4]
        pa["com_angle"][4] = 0.0
        p = _params(plant, pa)
        Gm = np.asarray(plant.gravity_vector(p, q), dtype=float)
        Jm = np.asarray(plant.jacobian(p, q), dtype=float)
        _close(Gm, pa["mass"][4] * plant.GRAVITY * Jm[1, :], what="G vs m5 g dz/dq")


# --------------------------------------------------------------------------
# 4. Printed forms vs derived forms (backs docs/printed-equations.md)
# --------------------------------------------------------------------------
def _differing_entries(f_printed, f_derived, arg_sets):
    bad = set()
    for args in arg_sets:
        A = np.asarray(f_printed(*args), dtype=float)
        B = np.asarray(f_derived(*args), dtype=float).reshape(A.shape)
        diff = np.abs(A - B) > 1e-9 * (1.0 + np.abs(B))
        for idx in zip(*np.nonzero(diff)):
            bad.add(tuple(int(i) + 1 for i in idx) if A.ndim == 2 else (int(idx[0]) + 1,))
    return bad


def test_printed_forms_discrepancies(derived):
    args_q = [(*_sym_args(pa), *q) for pa, q, _, _ in CASES]
    args_qd = [(*_sym_args(pa), *q, *dq) for pa, q, dq, _ in CASES]

    bad_M = _differing_entries(derived["printed_M"], derived["M"], args_q)
    bad_C = _differing_entries(derived["printed_C"], derived["C"], args_qd)
    bad_G = _differing_entries(derived["printed_G"], derived["G"], args_q)
    bad_J = _differing_entries(derived["printed_J"], derived["J"], args_q)
    assert bad_M == EXPECTED_DISCREPANCIES["M"]
    assert bad_C == EXPECTED_DISCREPANCIES["C"]
    assert bad_G == EXPECTED_DISCREPANCIES["G"]
    assert bad_J == EXPECTED_DISCREPANCIES["J"]

    # The precise nature of each discrepancy, as stated in the doc.
    for pa, q, dq, _ in CASES:
        a = (*_sym_args(pa), *q)
        Mp = np.asarray(derived["printed_M"](*a), dtype=float)
        Md = np.asarray(derived["M"](*a), dtype=float)
        m, lc, ln = pa["mass"], pa["com_distance"], pa["length"]
        # printed M11 lacks m1 lc1^2 + m4 l1^2
        assert Md[0, 0] - Mp[0, 0] == pytest.approx(m[0] * lc[0] ** 2 + m[3] * ln[0] ** 2, rel=1e-12)
        # printed J11 has the wrong sign
        Jp = np.asarray(derived["printed_J"](*a), dtype=float)
        Jd = np.asarray(derived["J"](*a), dtype=float)
        assert Jp[0, 0] == pytest.approx(-Jd[0, 0], rel=1e-12, abs=1e-15)

    # State-space form (8): printed C [x3 x4 x5]^T (uses q3, dq1, dq2) differs from the
    # Coriolis vector C [x4 x5 x6]^T = C dq of the Euler-Lagrange equations.
    n_diff = 0
    for pa, q, dq, _ in CASES:
        x = np.concatenate([q, dq])
        a = (*_sym_args(pa), *q, *dq)
        Cd = np.asarray(derived["C"](*a), dtype=float)
        printed_vec = Cd @ x[2:5]
        correct_vec = Cd @ x[3:6]
        _close(correct_vec, derived["Cdq"](*a), what="C dq")
        n_diff += not np.allclose(printed_vec, correct_vec, rtol=1e-6, atol=1e-9)
    assert n_diff == len(CASES)
