"""Independent oracles for the 5R parallel robot plant (seed 001, issue 6 point 1).

``mechatron.plants.five_bar`` is checked against ``five_bar_symbolic`` (SymPy
derivation from the Lagrangian of the two free chains, a circle-intersection
loop closure, and the closed chain solved with Lagrange multipliers), against
finite differences of its own kinematics, and by energy conservation.

The ``test_printed_*`` tests back ``docs/printed-equations.md`` (seed 001
section): each asserts that a printed form agrees with the derivation, or that
it really differs where the doc says so.

Parameter sets: random physical ones (random ``gamma`` included) and the two
published designs of Table 3 (Table 1 minima where it prints a minimum)
through :func:`mechatron.geometry.inertial_parameters`.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import sympy as sp

import five_bar_symbolic as fbs
from mechatron.geometry import LinkShape, five_bar_lumped_masses, inertial_parameters

RTOL = 1e-10
ATOL = 1e-10

# --------------------------------------------------------------------------
# Parameter sets and states
# --------------------------------------------------------------------------
# Table 3 of seed 001 (a1..a5, b1..b4); c, d, e at their Table 1 minima, f = g = 0.
_TABLE3 = {
    "synergetic": dict(a=[0.1361, 0.1343, 0.3393, 0.3619, 0.3619], b=[0.0360, 0.0202, 0.015, 0.015]),
    "sequential": dict(a=[0.1361, 0.1361, 0.3414, 0.3569, 0.3569], b=[0.0409, 0.01905, 0.015, 0.015]),
}
_C_MIN = [0.0381, 0.0381, 0.03175, 0.03175]
_D_MIN = 0.015
_E_MIN = 0.00635

CIRCLE_CENTRE = np.array([0.15, 0.30])  # m, seed 001 section 2.4
CIRCLE_RADIUS = 0.1  # m


def published_params(design: str) -> fbs.NumParams:
    """m, lc, gamma, I of Table 3's design through the link-geometry model."""
    g = _TABLE3[design]
    out = []
    for i in range(4):
        shape = LinkShape(a=g["a"][i], b=g["b"][i], c=_C_MIN[i], d=_D_MIN, e=_E_MIN)
        out.append(inertial_parameters(shape, five_bar_lumped_masses(i + 1, shape)))
    return fbs.NumParams(
        length=np.array(g["a"], dtype=float),
        mass=np.array([float(o.mass) for o in out]),
        com_distance=np.array([float(o.com_distance) for o in out]),
        com_angle=np.array([float(o.com_angle) for o in out]),
        inertia=np.array([float(o.inertia) for o in out]),
    )


def _random_state(rng, p: fbs.NumParams, assembly: int, min_sin=0.2, min_sin34=0.05):
    """Random assembled (q', dq) away from singular poses, by rejection."""
    for _ in range(10_000):
        q = rng.uniform(-math.pi, math.pi, 2)
        pas = fbs.passive_angles_geometric(p.length, q, assembly)
        if pas is None:
            continue
        qp = np.concatenate([q, pas])
        if abs(math.sin(qp[0] - qp[1] + qp[2] - qp[3])) < min_sin:
            continue
        if min(abs(math.sin(qp[2])), abs(math.sin(qp[3]))) < min_sin34:
            continue
        return qp, rng.uniform(-3.0, 3.0, 2)
    raise RuntimeError("no assembled state found")


def _make_cases(seed=20260601, n_random=6, per_set=3):
    rng = np.random.default_rng(seed)
    sets = [(f"random{k}", fbs.random_params(rng)) for k in range(n_random)]
    sets += [(name, published_params(name)) for name in _TABLE3]
    cases = []
    for name, p in sets:
        for k in range(per_set):
            assembly = 1 if k % 3 != 2 else -1
            qp, dq = _random_state(rng, p, assembly)
            tau = rng.uniform(-5.0, 5.0, 2)
            cases.append(pytest.param(p, assembly, qp, dq, tau, id=f"{name}-{k}-asm{assembly:+d}"))
    return cases


CASES = _make_cases()


def _free_cases(seed=99, n=12):
    """Random free-system states q', dq' (no loop closure needed)."""
    rng = np.random.default_rng(seed)
    return [
        pytest.param(fbs.random_params(rng), rng.uniform(-math.pi, math.pi, 4),
                     rng.uniform(-3, 3, 4), id=f"free{k}")
        for k in range(n)
    ]


FREE_CASES = _free_cases()


# --------------------------------------------------------------------------
# Fixtures
# --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def derived():
    return fbs.derive()


@pytest.fixture(scope="module")
def plant():
    from mechatron.plants import five_bar

    return five_bar


def _P(plant, p: fbs.NumParams):
    return plant.Parameters(
        length=np.array(p.length), mass=np.array(p.mass), com_distance=np.array(p.com_distance),
        com_angle=np.array(p.com_angle), inertia=np.array(p.inertia),
    )


def _close(actual, expected, rtol=RTOL, atol=ATOL, what=""):
    actual = np.asarray(actual, dtype=float)
    expected = np.asarray(expected, dtype=float)
    np.testing.assert_allclose(actual, expected.reshape(actual.shape), rtol=rtol, atol=atol, err_msg=what)


def _same_angles(actual, expected, atol=1e-10, what=""):
    diff = fbs.wrap(np.asarray(actual, dtype=float) - np.asarray(expected, dtype=float))
    np.testing.assert_allclose(diff, 0.0, atol=atol, err_msg=what)


def _rho_dot_oracle(derived, pargs, qp, dqp):
    """d rho/dt = -psi^-1 psi_dot rho with psi = [Phi; I 0] of the derived Phi."""
    Phi = derived.num["Phi"](*pargs, *qp)
    Phidot = derived.num["Phidot"](*pargs, *qp, *dqp)
    psi = np.vstack([Phi, np.eye(2, 4)])
    psidot = np.vstack([Phidot, np.zeros((2, 4))])
    rho = fbs.rho_from_null_space(Phi)
    return -np.linalg.solve(psi, psidot @ rho)


def _tip(p, qp):
    return fbs.elbows(p.length, qp[:2])[0] + p.length[2] * np.array(
        [math.cos(qp[0] + qp[2]), math.sin(qp[0] + qp[2])]
    )


# ==========================================================================
# 1. Free system: D', C', g' (eq. 2-5) against the Lagrangian
# ==========================================================================
def test_printed_free_model_equals_derivation_symbolically(derived):
    """Eq. (2)-(5) as printed equal the Lagrangian derivation identically."""
    d = derived
    for name in ("D", "C", "G"):
        diff = (d.sym["printed_" + name] - d.sym[name]).applyfunc(
            lambda e: sp.simplify(sp.expand(sp.expand_trig(e)))
        )
        assert diff == sp.zeros(*diff.shape), f"printed {name}' differs: {diff}"
    diff = sp.simplify(sp.expand(sp.expand_trig(d.sym["printed_phi"] - d.sym["phi"])))
    assert diff == sp.zeros(2, 1), "printed phi (6) differs from chain 1 tip - chain 2 tip"


@pytest.mark.parametrize("p, qp, dqp", FREE_CASES)
def test_free_model_matches_derivation(plant, derived, p, qp, dqp):
    P, a = _P(plant, p), fbs.param_args(p, plant.GRAVITY)
    D = np.asarray(plant.free_mass_matrix(P, qp), dtype=float)
    assert D.shape == (4, 4)
    _close(D, derived.num["D"](*a, *qp), what="D'")
    assert np.all(np.linalg.eigvalsh(D) > 0)
    C = np.asarray(plant.free_coriolis_matrix(P, qp, dqp), dtype=float)
    assert C.shape == (4, 4)
    _close(C, derived.num["C"](*a, *qp, *dqp), what="C' (Christoffel)")
    G = np.asarray(plant.free_gravity(P, qp), dtype=float)
    assert G.shape == (4,)
    _close(G, derived.num["G"](*a, *qp), what="g'")
    _close(plant.constraint(P, qp), derived.num["phi"](*a, *qp), what="phi (6)")


@pytest.mark.parametrize("p, qp, dqp", FREE_CASES)
def test_free_coriolis_gives_skew_symmetric_ddot_minus_2c(plant, p, qp, dqp):
    """dD'/dt - 2C' is skew (checked on the plant, dD'/dt by central difference)."""
    P = _P(plant, p)
    h = 1e-6
    Ddot = (np.asarray(plant.free_mass_matrix(P, qp + h * dqp))
            - np.asarray(plant.free_mass_matrix(P, qp - h * dqp))) / (2 * h)
    S = Ddot - 2.0 * np.asarray(plant.free_coriolis_matrix(P, qp, dqp))
    np.testing.assert_allclose(S, -S.T, atol=1e-7 * max(1.0, np.abs(Ddot).max()))


def test_gravity_and_parameter_api(plant):
    assert plant.GRAVITY == 9.81
    assert issubclass(plant.AssemblyError, ValueError)
    assert plant.Parameters._fields == ("length", "mass", "com_distance", "com_angle", "inertia")
    assert 0.0 < plant.SINGULARITY_TOLERANCE < 0.5


# ==========================================================================
# 2. Closed chain: loop closure, rho, rho_dot, reduced model, dynamics
# ==========================================================================
@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_passive_angles_close_the_loop(plant, derived, p, assembly, qp, dq, tau):
    P = _P(plant, p)
    pas = np.asarray(plant.passive_angles(P, qp[:2], assembly=assembly), dtype=float)
    assert pas.shape == (2,)
    _same_angles(pas, qp[2:], what="passive angles vs circle intersection")
    full = np.asarray(plant.full_coordinates(P, qp[:2], assembly=assembly), dtype=float)
    assert full.shape == (4,)
    _close(full[:2], qp[:2], what="full_coordinates keeps q")
    _same_angles(full[2:], qp[2:], what="full_coordinates passive part")
    _close(derived.num["phi"](*fbs.param_args(p), *full), np.zeros(2), atol=1e-12, what="phi = 0")
    assert fbs.assembly_of(p.length, full) == assembly


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_rho_spans_null_space_of_phi(plant, derived, p, assembly, qp, dq, tau):
    P, a = _P(plant, p), fbs.param_args(p)
    R = np.asarray(plant.rho(P, qp), dtype=float)
    assert R.shape == (4, 2)
    Phi = derived.num["Phi"](*a, *qp)
    np.testing.assert_allclose(Phi @ R, 0.0, atol=1e-11)
    np.testing.assert_allclose(R[:2], np.eye(2), atol=0)
    _close(R, fbs.rho_from_null_space(Phi), what="rho")
    _close(R, derived.num["printed_rho"](*a, *qp), what="rho vs printed (9)")


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_rho_dot_matches_finite_difference_along_the_motion(plant, derived, p, assembly, qp, dq, tau):
    P, a = _P(plant, p), fbs.param_args(p)
    dqp = np.asarray(plant.rho(P, qp)) @ dq
    Rd = np.asarray(plant.rho_dot(P, qp, dqp), dtype=float)
    assert Rd.shape == (4, 2)
    h = 1e-6

    def rho_at(t):  # rho along q(t) = q + t dq, loop closed by the oracle
        q = qp[:2] + t * dq
        return np.asarray(plant.rho(P, np.concatenate([q, fbs.passive_angles_geometric(p.length, q, assembly)])))

    fd = (rho_at(h) - rho_at(-h)) / (2 * h)
    np.testing.assert_allclose(Rd, fd, rtol=0, atol=1e-6 * max(1.0, np.abs(fd).max()))
    _close(Rd, _rho_dot_oracle(derived, a, qp, dqp), rtol=1e-9, atol=1e-9, what="rho_dot")
    _close(Rd, fbs.printed_rho_dot(derived, a, qp, dqp, typo=False), rtol=1e-9, atol=1e-9,
           what="rho_dot vs (9) with psi(2,2) corrected")


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_reduced_model_is_rho_projection_of_free_model(plant, derived, p, assembly, qp, dq, tau):
    """Eq. (9): D = rho^T D' rho, C = rho^T C' rho + rho^T D' rho_dot, g = rho^T g'."""
    P, a = _P(plant, p), fbs.param_args(p, plant.GRAVITY)
    q = qp[:2]
    R = fbs.rho_from_null_space(derived.num["Phi"](*a, *qp))
    dqp = R @ dq
    Dp = derived.num["D"](*a, *qp)
    D = R.T @ Dp @ R
    C = R.T @ derived.num["C"](*a, *qp, *dqp) @ R + R.T @ Dp @ _rho_dot_oracle(derived, a, qp, dqp)
    G = R.T @ derived.num["G"](*a, *qp)
    Dm = np.asarray(plant.mass_matrix(P, q, assembly=assembly), dtype=float)
    assert Dm.shape == (2, 2)
    _close(Dm, D, rtol=1e-9, atol=1e-12, what="D")
    np.testing.assert_allclose(Dm, Dm.T, atol=1e-14)
    _close(plant.coriolis_matrix(P, q, dq, assembly=assembly), C, rtol=1e-9, atol=1e-11, what="C")
    _close(plant.gravity_vector(P, q, assembly=assembly), G, rtol=1e-9, atol=1e-11, what="g")


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_reduced_ddot_minus_2c_is_skew_and_power_balances(plant, p, assembly, qp, dq, tau):
    """dD/dt - 2C is skew for the reduced model (dD/dt by central difference along
    the motion), so d(K + V)/dt = tau . dq; checked with forward_dynamics."""
    P = _P(plant, p)
    q = qp[:2]
    h = 1e-6
    Ddot = (np.asarray(plant.mass_matrix(P, q + h * dq, assembly=assembly))
            - np.asarray(plant.mass_matrix(P, q - h * dq, assembly=assembly))) / (2 * h)
    S = Ddot - 2.0 * np.asarray(plant.coriolis_matrix(P, q, dq, assembly=assembly))
    np.testing.assert_allclose(S, -S.T, atol=1e-6 * max(1.0, np.abs(Ddot).max()))
    ddq = np.asarray(plant.forward_dynamics(P, q, dq, tau, assembly=assembly))

    def energy(t):  # along q + t dq + t^2/2 ddq, velocity dq + t ddq
        qt, dqt = q + t * dq + 0.5 * t * t * ddq, dq + t * ddq
        return float(plant.kinetic_energy(P, qt, dqt, assembly=assembly)
                     + plant.potential_energy(P, qt, assembly=assembly))

    power = (energy(h) - energy(-h)) / (2 * h)
    assert power == pytest.approx(float(np.dot(tau, dq)), rel=1e-5, abs=1e-6)


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_forward_dynamics_matches_lagrange_multipliers(plant, derived, p, assembly, qp, dq, tau):
    """Free chains + loop closure by Lagrange multipliers give the same ddq."""
    P, a = _P(plant, p), fbs.param_args(p, plant.GRAVITY)
    R = fbs.rho_from_null_space(derived.num["Phi"](*a, *qp))
    dqp = R @ dq
    ddqp, lam = fbs.lagrange_accelerations(derived, a, qp, dqp, tau)
    ddq = np.asarray(plant.forward_dynamics(P, qp[:2], dq, tau, assembly=assembly), dtype=float)
    assert ddq.shape == (2,)
    _close(ddq, ddqp[:2], rtol=1e-9, atol=1e-9, what="ddq vs Lagrange multipliers")
    # the passive accelerations follow: ddq' = rho ddq + rho_dot dq
    Rd = np.asarray(plant.rho_dot(P, qp, dqp), dtype=float)
    _close(np.asarray(plant.rho(P, qp)) @ ddq + Rd @ dq, ddqp, rtol=1e-9, atol=1e-8, what="ddq'")


# ==========================================================================
# 3. Kinematics
# ==========================================================================
@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_jacobian_is_derivative_of_forward_kinematics(plant, derived, p, assembly, qp, dq, tau):
    P, a = _P(plant, p), fbs.param_args(p)
    q = qp[:2]
    fk = np.asarray(plant.forward_kinematics(P, q, assembly=assembly), dtype=float)
    assert fk.shape == (2,)
    _close(fk, _tip(p, qp), atol=1e-12, what="FK vs tip of chain 1")
    _close(fk, derived.num["tip"](*a, *qp), atol=1e-12, what="FK vs tip (symbolic)")
    J = np.asarray(plant.jacobian(P, q, assembly=assembly), dtype=float)
    assert J.shape == (2, 2)
    h = 1e-6
    fd = np.empty((2, 2))
    for j in range(2):
        e = np.zeros(2)
        e[j] = h
        fd[:, j] = (np.asarray(plant.forward_kinematics(P, q + e, assembly=assembly))
                    - np.asarray(plant.forward_kinematics(P, q - e, assembly=assembly))) / (2 * h)
    np.testing.assert_allclose(J, fd, rtol=0, atol=1e-7 * max(1.0, np.abs(J).max()))
    _close(J, derived.num["tip_jac"](*a, *qp) @ fbs.rho_from_null_space(derived.num["Phi"](*a, *qp)),
           what="J = d tip/dq' rho")
    _close(J, derived.num["printed_J"](*a, *qp), what="J vs printed (17)")


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_manipulability_from_singular_values(plant, p, assembly, qp, dq, tau):
    """sqrt(det A)/tr A with A = J^-1 J^-T equals s1 s2 / (s1^2 + s2^2) of J."""
    P = _P(plant, p)
    s = np.linalg.svd(np.asarray(plant.jacobian(P, qp[:2], assembly=assembly)), compute_uv=False)
    w = float(plant.manipulability(P, qp[:2], assembly=assembly))
    assert w == pytest.approx(s[0] * s[1] / (s[0] ** 2 + s[1] ** 2), rel=1e-10)
    assert 0.0 < w <= 0.5


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_inverse_kinematics_round_trip(plant, p, assembly, qp, dq, tau):
    """IK(FK(q)) = q in q's own mode, and FK(IK(x)) = x in all four modes."""
    P = _P(plant, p)
    point = _tip(p, qp)
    mode = fbs.ik_mode_of(p.length, qp)
    _same_angles(plant.inverse_kinematics(P, point, mode=mode), qp[:2], atol=1e-9, what=f"IK mode {mode}")
    for m in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        q = np.asarray(plant.inverse_kinematics(P, point, mode=m), dtype=float)
        assert q.shape == (2,)
        A, B = fbs.elbows(p.length, q)
        assert np.hypot(*(A - point)) == pytest.approx(p.length[2], abs=1e-12)
        assert np.hypot(*(B - point)) == pytest.approx(p.length[3], abs=1e-12)
        cross = (B - A)[0] * (point - A)[1] - (B - A)[1] * (point - A)[0]
        asm = 1 if cross > 0 else -1
        _close(plant.forward_kinematics(P, q, assembly=asm), point, atol=1e-9, what=f"FK(IK) mode {m}")
        assert fbs.ik_mode_of(p.length, np.concatenate([q, fbs.passive_angles_geometric(p.length, q, asm)])) == m


def test_inverse_kinematics_default_is_elbows_out(plant):
    P = _P(plant, published_params("synergetic"))
    point = np.array([0.25, 0.30])
    np.testing.assert_array_equal(plant.inverse_kinematics(P, point),
                                  plant.inverse_kinematics(P, point, mode=(1, -1)))


def test_working_mode_on_the_task_matches_the_paper(plant, derived):
    """Synergetic design along the circle: default IK + assembly +1 give the
    unactuated-angle ranges of SPEC 5 (ours [-2.58, -0.92], [0.77, 2.49];
    paper [-2.62, -0.98], [0.76, 2.47]), and eq. (7)'s "+" root (atan2) is that
    assembly."""
    p = published_params("synergetic")
    P = _P(plant, p)
    th = np.linspace(0, 2 * math.pi, 181)
    q3s, q4s = [], []
    for t in th:
        point = CIRCLE_CENTRE + CIRCLE_RADIUS * np.array([math.cos(t), math.sin(t)])
        q = np.asarray(plant.inverse_kinematics(P, point), dtype=float)
        pas = np.asarray(plant.passive_angles(P, q, assembly=1), dtype=float)
        _close(plant.forward_kinematics(P, q, assembly=1), point, atol=1e-10)
        _same_angles(pas, fbs.printed_passive_angles(p.length, q, root=1), what="eq. 7-8, + root")
        pas = fbs.wrap(pas)
        q3s.append(pas[0])
        q4s.append(pas[1])
    assert min(q3s) == pytest.approx(-2.58, abs=0.03) and max(q3s) == pytest.approx(-0.92, abs=0.03)
    assert min(q4s) == pytest.approx(0.77, abs=0.03) and max(q4s) == pytest.approx(2.49, abs=0.03)


@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_passive_angles_equal_printed_eq_7_8(plant, p, assembly, qp, dq, tau):
    """Eq. (7)-(8) with tan^-1 read as atan2: "+" root is assembly +1, "-" is -1."""
    pas = np.asarray(plant.passive_angles(_P(plant, p), qp[:2], assembly=assembly), dtype=float)
    _same_angles(pas, fbs.printed_passive_angles(p.length, qp[:2], root=assembly), atol=1e-9)


def test_assembly_failure_raises(plant):
    p = published_params("synergetic")
    p.length[4] = 0.5  # a Grashof design (Table 3) closes for every q; widen the base
    P = _P(plant, p)
    # links 1, 2 pointing away from each other: |AB| = a5 + a1 + a2 > a3 + a4
    q = np.array([math.pi, 0.0])
    assert fbs.passive_angles_geometric(p.length, q) is None
    for f in (plant.passive_angles, plant.full_coordinates, plant.forward_kinematics, plant.jacobian,
              plant.mass_matrix, plant.manipulability):
        with pytest.raises(plant.AssemblyError):
            f(P, q)
    with pytest.raises(plant.AssemblyError):
        plant.forward_dynamics(P, q, np.zeros(2), np.zeros(2))
    for point in ([1.0, 1.0], [0.0, 0.0], [0.18, 0.0]):  # too far; too close to a motor
        with pytest.raises(plant.AssemblyError):
            plant.inverse_kinematics(P, np.array(point))


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises_value_error(plant, bad):
    """Bad input gives a clear error (AssemblyError is a ValueError), never NaN."""
    P = _P(plant, published_params("synergetic"))
    for q in ([bad, 0.5], [1.7, bad]):
        for f in (plant.passive_angles, plant.forward_kinematics, plant.jacobian, plant.mass_matrix):
            with pytest.raises(ValueError):
                f(P, np.array(q))
        with pytest.raises(ValueError):
            plant.forward_dynamics(P, np.array(q), np.zeros(2), np.zeros(2))
        with pytest.raises(ValueError):
            plant.inverse_kinematics(P, np.array(q))


def test_parameter_shapes_are_checked(plant):
    p = published_params("synergetic")
    P = _P(plant, p)._replace(mass=np.ones(3))
    with pytest.raises(ValueError, match="mass"):
        plant.forward_dynamics(P, np.array([1.7, 0.0]), np.zeros(2), np.zeros(2))


@pytest.mark.parametrize("stretched", [True, False], ids=["stretched", "folded"])
def test_singularity_measure_vanishes_at_a_built_singular_pose(plant, stretched):
    """Links 3 and 4 collinear (end effector on line AB): sin(q1'-q2'+q3'-q4') = 0."""
    p = published_params("synergetic")
    q = np.array([2.0, 1.0])
    A, B = fbs.elbows(p.length, q)
    d = float(np.hypot(*(B - A)))
    length = p.length.copy()
    if stretched:  # c between A and B
        length[2] = 0.6 * d
        length[3] = 0.4 * d
        c = A + 0.6 * (B - A)
    else:  # c beyond B
        length[2] = 1.3 * d
        length[3] = 0.3 * d
        c = A + 1.3 * (B - A)
    ps = fbs.NumParams(length, p.mass, p.com_distance, p.com_angle, p.inertia)
    qp = np.array([q[0], q[1], math.atan2(*(c - A)[::-1]) - q[0], math.atan2(*(c - B)[::-1]) - q[1]])
    P = _P(plant, ps)
    np.testing.assert_allclose(plant.constraint(P, qp), 0.0, atol=1e-14)
    s = float(plant.singularity_measure(P, qp))
    assert abs(s) < 1e-12 < plant.SINGULARITY_TOLERANCE
    # and away from it the measure is the sine itself
    qp2 = qp + np.array([0, 0, 0.3, 0])
    assert float(plant.singularity_measure(P, qp2)) == pytest.approx(
        math.sin(qp2[0] - qp2[1] + qp2[2] - qp2[3]), rel=1e-14)


# ==========================================================================
# 4. Energies and energy balance
# ==========================================================================
@pytest.mark.parametrize("p, assembly, qp, dq, tau", CASES)
def test_energies_match_lagrangian(plant, derived, p, assembly, qp, dq, tau):
    P, a = _P(plant, p), fbs.param_args(p, plant.GRAVITY)
    R = fbs.rho_from_null_space(derived.num["Phi"](*a, *qp))
    K = float(plant.kinetic_energy(P, qp[:2], dq, assembly=assembly))
    assert K == pytest.approx(float(derived.num["K"](*a, *qp, *(R @ dq))), rel=1e-10)
    Dm = np.asarray(plant.mass_matrix(P, qp[:2], assembly=assembly))
    assert K == pytest.approx(0.5 * dq @ Dm @ dq, rel=1e-10)
    # potential: sum m_i g y_i, zero at the motor axis
    V = float(plant.potential_energy(P, qp[:2], assembly=assembly))
    assert V == pytest.approx(float(derived.num["P"](*a, *qp)), rel=1e-10, abs=1e-12)


def _rk4_energy_drift(plant, P, x0, dt, t_end):
    def f(x):
        return np.concatenate([x[2:], plant.forward_dynamics(P, x[:2], x[2:], np.zeros(2))])

    def energy(x):
        return float(plant.kinetic_energy(P, x[:2], x[2:]) + plant.potential_energy(P, x[:2]))

    x = np.array(x0, dtype=float)
    e0 = energy(x)
    kin = [0.0]
    min_sing = 1.0
    for _ in range(int(round(t_end / dt))):
        k1 = f(x)
        k2 = f(x + 0.5 * dt * k1)
        k3 = f(x + 0.5 * dt * k2)
        k4 = f(x + dt * k3)
        x = x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        kin.append(float(plant.kinetic_energy(P, x[:2], x[2:])))
        min_sing = min(min_sing, abs(float(plant.singularity_measure(P, plant.full_coordinates(P, x[:2])))))
    return abs(energy(x) - e0), max(kin) - min(kin), min_sing


def test_energy_balance_rk4_fourth_order(plant):
    """tau = 0, synergetic design released from x(0) of SPEC 5: the robot swings
    through more than a revolution of q1 under gravity; RK4 keeps K + V to
    ~1e-8 of the kinetic-energy swing, and halving dt divides the drift by ~16."""
    P = _P(plant, published_params("synergetic"))
    x0 = [1.7453, 0.0, 0.0, 0.0]
    drift1, swing, min_sing = _rk4_energy_drift(plant, P, x0, 1e-3, 0.5)
    drift2, _, _ = _rk4_energy_drift(plant, P, x0, 5e-4, 0.5)
    assert min_sing > 0.2, "the test motion must stay clear of singular poses"
    assert swing > 0.5  # J
    assert drift1 < 3e-8 * swing
    assert 12.0 < drift1 / drift2 < 21.0


# ==========================================================================
# 5. Printed forms against the derivation (backs docs/printed-equations.md)
# ==========================================================================
def _assembled_states(n=20, seed=5):
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        p = fbs.random_params(rng) if len(out) % 2 else published_params("synergetic")
        qp, dq = _random_state(rng, p, 1)
        out.append((p, qp, dq))
    return out


def test_printed_rho_is_correct_and_printed_psi_has_an_index_typo(derived):
    """rho (9) spans the null space of Phi; psi(2,2) prints cos(q1') where the
    derivative of phi_2 w.r.t. q2' has cos(q2').  In rho_dot = -psi^-1 psi_dot rho
    the entry psi(2,2) itself drops out (rows 3-4 of psi force the first two
    components of psi^-1 b to zero when b's last two rows vanish), but its time
    derivative does not: with psi_dot of the printed psi, rho_dot is wrong (by
    4 % to 340 % of its largest entry at these states) unless q1' = +-q2', and so
    are C of (9) and the accelerations; with cos(q2') it equals d rho/dt."""
    rel_errs, acc_errs = [], []
    for p, qp, dq in _assembled_states():
        a = fbs.param_args(p)
        Phi = derived.num["Phi"](*a, *qp)
        R = derived.num["printed_rho"](*a, *qp)
        np.testing.assert_allclose(Phi @ R, 0.0, atol=1e-12)
        dqp = R @ dq
        # corrected psi = [Phi; I 0] exactly
        psi_fixed = derived.num["printed_psi_fixed"](*a, *qp)
        _close(psi_fixed, np.vstack([Phi, np.eye(2, 4)]), atol=1e-14)
        psi_typo = derived.num["printed_psi_typo"](*a, *qp)
        diff = psi_typo - psi_fixed
        assert {tuple(ix) for ix in np.argwhere(np.abs(diff) > 1e-12)} == {(1, 1)}
        assert diff[1, 1] == pytest.approx(-p.length[1] * (math.cos(qp[0]) - math.cos(qp[1])), rel=1e-12)
        good = fbs.printed_rho_dot(derived, a, qp, dqp, typo=False)
        _close(good, _rho_dot_oracle(derived, a, qp, dqp), rtol=1e-9, atol=1e-10)
        # psi(2,2) alone is harmless: printed psi with the corrected psi_dot is exact
        psidot_fixed = derived.num["printed_psidot_fixed"](*a, *qp, *dqp)
        _close(-np.linalg.solve(psi_typo, psidot_fixed @ R), good, rtol=1e-9, atol=1e-10)
        bad = fbs.printed_rho_dot(derived, a, qp, dqp, typo=True)
        rel_errs.append(np.abs(bad - good).max() / np.abs(good).max())
        # reduced dynamics (9)-(10) with the printed rho_dot, tau = 0
        Dp = derived.num["D"](*a, *qp)
        rhs = -R.T @ (derived.num["C"](*a, *qp, *dqp) @ R + Dp @ bad) @ dq - R.T @ derived.num["G"](*a, *qp)
        ddq_printed = np.linalg.solve(R.T @ Dp @ R, rhs)
        ddq_true = fbs.lagrange_accelerations(derived, a, qp, dqp, np.zeros(2))[0][:2]
        acc_errs.append(np.abs(ddq_printed - ddq_true).max() / np.abs(ddq_true).max())
    assert min(rel_errs) > 0.01
    assert np.median(rel_errs) > 0.3
    assert np.median(acc_errs) > 1e-3 and max(acc_errs) > 1e-2


def test_printed_jacobian_and_singularity_conditions(derived):
    """(17) equals d tip/dq' rho; det J = -a1 a2 sin q3' sin q4' / sin S, so
    section 2.7's two conditions det(J^-1) = 0 and sin S = 0 are the same one,
    and the serial singularities (sin q3' = 0 or sin q4' = 0, det J = 0) are not
    in Omega'."""
    for p, qp, _ in _assembled_states():
        a = fbs.param_args(p)
        J = derived.num["printed_J"](*a, *qp)
        _close(J, derived.num["tip_jac"](*a, *qp) @ fbs.rho_from_null_space(derived.num["Phi"](*a, *qp)))
        s = math.sin(qp[0] - qp[1] + qp[2] - qp[3])
        detJ = -p.length[0] * p.length[1] * math.sin(qp[2]) * math.sin(qp[3]) / s
        assert np.linalg.det(J) == pytest.approx(detJ, rel=1e-10)
        assert np.linalg.det(np.linalg.inv(J)) == pytest.approx(1 / detJ, rel=1e-10)


def test_printed_passive_angles_need_atan2():
    """Eq. (7)-(8) print tan^-1 of ratios; read as the single-argument
    arctangent, q4' lands in the wrong half-plane (off by pi) and the loop does
    not close at the task poses of the synergetic design, because Z3 < 0 there;
    read as atan2 (the "+" root), it closes everywhere."""
    p = published_params("synergetic")
    a1_, a2_, a3_, a4_, a5_ = p.length
    n_open = 0
    n = 0
    for t in np.linspace(0, 2 * math.pi, 73):
        point = CIRCLE_CENTRE + CIRCLE_RADIUS * np.array([math.cos(t), math.sin(t)])
        r1, r2 = np.hypot(*point), np.hypot(point[0] - a5_, point[1])
        q = np.array([
            math.atan2(point[1], point[0]) + math.acos((r1**2 + a1_**2 - a3_**2) / (2 * a1_ * r1)),
            math.atan2(point[1], point[0] - a5_) - math.acos((r2**2 + a2_**2 - a4_**2) / (2 * a2_ * r2)),
        ])
        good = fbs.printed_passive_angles(p.length, q, root=1, use_atan2=True)
        _close(_tip(p, np.concatenate([q, good])), point, atol=1e-12)
        plain = fbs.printed_passive_angles(p.length, q, root=1, use_atan2=False)
        qp = np.concatenate([q, plain])
        _, B = fbs.elbows(p.length, q)
        tip2 = B + a4_ * np.array([math.cos(q[1] + plain[1]), math.sin(q[1] + plain[1])])
        n += 1
        n_open += bool(np.hypot(*(_tip(p, qp) - tip2)) > 1e-3)
        assert abs(fbs.wrap(plain[1] - good[1])) == pytest.approx(math.pi, abs=1e-9)
    assert n_open == n, f"plain atan leaves the loop open at {n_open} of {n} task poses"


def test_printed_integral_upper_limit_tf_is_a_typo():
    """Eq. (10)-(11) define x5 = int_0^tf e1 dt: a constant, whose time derivative
    0 is not the e1 of (10)'s last block (and u of (11) would use future errors).
    int_0^t e1 dt has derivative e1."""
    tf = 5.0
    t = np.linspace(0.0, tf, 5001)
    e1 = np.cos(3.0 * t) + 0.5
    running = np.concatenate([[0.0], np.cumsum(0.5 * (e1[1:] + e1[:-1]) * np.diff(t))])
    printed = np.full_like(t, running[-1])
    d_running = np.gradient(running, t)
    d_printed = np.gradient(printed, t)
    np.testing.assert_allclose(d_running[1:-1], e1[1:-1], atol=1e-5)
    assert np.abs(d_printed - e1).max() > 1.0
    assert running[0] == 0.0 != printed[0]


def test_printed_fig4_row12_trapezoid_lacks_one_half():
    """Fig. 4 row 12, Integration = (J(t_k) + J(t_k+1)) dt, is twice the
    trapezoid rule: summed over the horizon it gives 2 int_0^tf."""
    tf, dt = 5.0, 5e-3
    t = np.arange(0.0, tf + dt / 2, dt)
    e2 = (0.1 * np.sin(1.3 * t) + 0.02) ** 2
    exact = 0.1**2 * (tf / 2 - np.sin(2.6 * tf) / 5.2) + 2 * 0.1 * 0.02 * (1 - np.cos(1.3 * tf)) / 1.3 + 0.02**2 * tf
    printed = np.sum((e2[:-1] + e2[1:]) * dt)
    trapezoid = np.sum(0.5 * (e2[:-1] + e2[1:]) * dt)
    assert trapezoid == pytest.approx(exact, rel=1e-5)
    assert printed / exact == pytest.approx(2.0, rel=1e-5)


def test_printed_tables_violate_printed_constraints():
    """Table 3 prints a4 = a5 for both designs (0.3619, 0.3569): Grashof (18)
    a4 - a5 < 0 holds only with equality at the printed digits; the other four
    conditions hold.  Table 1's a bounds [0.35, 0.5] make a1 + a2 - a3 < 0
    impossible (0.70 > 0.5)."""
    for g in _TABLE3.values():
        a1_, a2_, a3_, a4_, a5_ = g["a"]
        assert a5_ + a1_ + a2_ - a3_ - a4_ < 0
        assert a1_ + a2_ - a3_ < 0 and a1_ + a2_ - a4_ < 0 and a3_ - a5_ < 0
        assert not (a4_ - a5_ < 0)
    lo, hi = 0.35, 0.5
    assert lo + lo - hi > 0
