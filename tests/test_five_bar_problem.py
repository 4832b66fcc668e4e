"""The seed 001 problem: layout, the published designs, indices against independent
recomputations, complex-step gradients against finite differences, bad input, options.

The plant itself (reduced model against Lagrange multipliers, Jacobian, energy) is held in
tests/test_five_bar_plant.py.
"""

import numpy as np
import pytest

from mechatron.plants import five_bar as plant
from mechatron.problems import get_problem
from mechatron.problems.base import FAILED_CONSTRAINT
from mechatron.problems.five_bar import N_VAR, VARIABLE_NAMES, bounds
from mechatron.simulation import simulate_reference

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def problem():
    return get_problem("five-bar")


@pytest.fixture(scope="module")
def designs(problem):
    return problem.reference_designs()


@pytest.fixture(scope="module")
def recorded(problem, designs):
    X = np.stack([designs["synergetic"], designs["sequential"]])
    return problem.simulate(X, record=True)


def _params(problem, x):
    p = problem.physical_parameters(x[None])
    return plant.Parameters(p["length"][0], p["mass"][0], p["com_distance"][0], p["com_angle"][0], p["inertia"][0])


def test_layout_and_variants(problem, designs):
    assert N_VAR == 51 and problem.n_var == 51
    assert VARIABLE_NAMES[:6] == ["a1", "a2", "a3", "a4", "a5", "b1"]
    assert VARIABLE_NAMES[45:] == ["kp1", "ki1", "kd1", "kp2", "ki2", "kd2"]
    assert VARIABLE_NAMES[41:45] == ["k1", "k2", "k3", "k4"]
    xl, xu = bounds("as-printed")
    assert np.all(xl[:5] == 0.35) and np.all(problem.xl[:5] == 0.035)
    for name, x in designs.items():
        assert np.all(x >= problem.xl) and np.all(x <= problem.xu), name
        assert np.all(problem.static_constraints(x[None]) <= 0), name  # Grashof and dependent bounds hold
    # with the printed bounds the published optimum is outside the box
    printed = get_problem("five-bar", variant="as-printed")
    assert printed.simulate(designs["synergetic"][None]).status[0] == "infeasible"
    # the printed a bounds make Grashof unsatisfiable: a1 + a2 - a3 >= 0.35 + 0.35 - 0.5 > 0
    assert 2 * 0.35 - 0.5 > 0


def test_published_synergetic_design(recorded, problem, designs):
    """SPEC 5's checks: J3 near -0.929283, both peak torques near 5 N m and within it, unactuated
    ranges near the paper's; J1 + J2 pinned (0.00203 in our model against the paper's 0.001160)."""
    r = recorded
    assert r.status[0] == "feasible" and r.samples[0] == 1001
    assert abs(r.indices["J3"][0] - (-0.929283)) < 1.5e-3
    assert np.all(r.max_abs_torque[0] <= 5.0) and np.all(r.max_abs_torque[0] > 4.95)
    j12 = r.indices["J1"][0] + r.indices["J2"][0]
    assert j12 == pytest.approx(0.0020299, rel=1e-3)  # measured: python -m mechatron evaluate five-bar
    assert r.objectives[0, 0] == pytest.approx(j12 + r.indices["J3"][0], rel=1e-12)
    params = _params(problem, designs["synergetic"])
    q34 = np.array([plant.passive_angles(params, q) for q in r.state[0, :, :2]])
    assert q34[:, 0].min() == pytest.approx(-2.58, abs=0.06) and q34[:, 0].max() == pytest.approx(-0.92, abs=0.06)
    assert q34[:, 1].min() == pytest.approx(0.77, abs=0.06) and q34[:, 1].max() == pytest.approx(2.49, abs=0.06)
    # the paper's trade-off (Table 5): synergetic tracks better, sequential has the better manipulability
    assert j12 < r.indices["J1"][1] + r.indices["J2"][1]
    assert r.indices["J3"][1] < r.indices["J3"][0]


def _recomputed_indices(problem, designs, r, i, samples):
    """J1, J2 from the recorded errors and J3 from a finite-difference Jacobian of the forward
    kinematics, each a sum over the first ``samples`` recorded samples times dt."""
    dt, tf = problem.settings.dt, problem.settings.final_time
    e = r.reference[i, :samples] - r.path[i, :samples]
    params = _params(problem, designs[("synergetic", "sequential")[i]])
    h = 1e-6
    total = 0.0
    for q in r.state[i, :samples, :2]:
        J = np.column_stack([(plant.forward_kinematics(params, q + h * d) - plant.forward_kinematics(params, q - h * d))
                             / (2 * h) for d in np.eye(2)])
        A = np.linalg.inv(J) @ np.linalg.inv(J).T
        total += np.sqrt(np.linalg.det(A)) / np.trace(A) * dt
    return np.sum(e[:, 0] ** 2) * dt, np.sum(e[:, 1] ** 2) * dt, -2 / tf * total


@pytest.fixture(scope="module")
def recorded_n(designs):
    """The published designs on ``index_samples="n"`` (the left Riemann sum, the earlier default)."""
    problem = get_problem("five-bar", index_samples="n")
    return problem, problem.simulate(np.stack([designs["synergetic"], designs["sequential"]]), record=True)


def test_indices_recomputed_from_the_recorded_motion(recorded, recorded_n, problem, designs):
    """Default ("paper", Fig. 4's "For k = 0 to n"): the sums take all n + 1 samples t_0 .. t_n;
    ``index_samples="n"``: the n samples t_0 .. t_{n-1}."""
    for r, samples in ((recorded, 1001), (recorded_n[1], 1000)):
        J1, J2, J3 = _recomputed_indices(problem, designs, r, 0, samples)
        assert r.indices["J1"][0] == pytest.approx(J1, rel=1e-12)
        assert r.indices["J2"][0] == pytest.approx(J2, rel=1e-12)
        assert r.indices["J3"][0] == pytest.approx(J3, rel=1e-7)


def test_index_samples_follow_fig4s_loop(recorded, recorded_n, problem, designs):
    """Issue 21: with the n + 1 samples of Fig. 4's loop the synergetic J3 is Table 5's -0.929283
    to 2e-5 (the left sum of n samples is 1e-3 short); the two readings move the robot identically
    and differ by exactly the last sample's integrand times dt."""
    old_problem, old = recorded_n
    assert problem.index_samples == "paper" and problem.describe()["index_samples"] == "paper"
    assert old_problem.describe()["index_samples"] == "n"
    assert abs(recorded.indices["J3"][0] - (-0.929283)) < 2e-5
    assert abs(old.indices["J3"][0] - (-0.929283)) > 9e-4
    np.testing.assert_array_equal(recorded.state, old.state)
    np.testing.assert_array_equal(recorded.max_abs_torque, old.max_abs_torque)
    np.testing.assert_array_equal(recorded.status, old.status)
    dt, tf = problem.settings.dt, problem.settings.final_time
    for i, name in enumerate(("synergetic", "sequential")):
        last = problem.task_kinematics(designs[name], recorded.path[i])["manipulability"][-1]
        assert recorded.indices["J3"][i] - old.indices["J3"][i] == pytest.approx(-2 / tf * last * dt, rel=1e-9)
        e = recorded.reference[i, -1] - recorded.path[i, -1]
        for k, key in enumerate(("J1", "J2")):
            assert recorded.indices[key][i] - old.indices[key][i] == pytest.approx(e[k] ** 2 * dt, rel=1e-6)


def test_reference_is_the_inverse_kinematics_of_the_circle(recorded, problem, designs):
    params = _params(problem, designs["synergetic"])
    t = problem.settings.time
    for i in (0, 137, 500, 1000):
        point = (0.15 + 0.1 * np.cos(np.pi / 2 * t[i]), 0.30 + 0.1 * np.sin(np.pi / 2 * t[i]))
        q = recorded.reference[0, i]
        assert plant.forward_kinematics(params, q) == pytest.approx(point, abs=1e-12)
    theta = problem.design_map(designs["synergetic"][None])[0]
    r, dr, rp, rm = (np.empty(2) for _ in range(4))
    h = 1e-6
    for ti in (0.3, 1.7, 4.2):
        assert plant.reference_kernel(theta, ti, r, dr)
        plant.reference_kernel(theta, ti + h, rp, np.empty(2))
        plant.reference_kernel(theta, ti - h, rm, np.empty(2))
        assert dr == pytest.approx((rp - rm) / (2 * h), rel=1e-7)


def test_kernel_matches_the_plain_python_simulator(problem, designs):
    theta = problem.design_map(designs["synergetic"][None])[0]
    ref = simulate_reference(problem.closed_loop, theta, problem.settings)
    r = problem.simulate_theta(theta[None])
    assert ref["samples"] == r.samples[0] == 1001
    np.testing.assert_allclose(r.indices["J1"][0], ref["costs"][0], rtol=1e-12)
    np.testing.assert_allclose(r.indices["J3"][0], -2 / problem.settings.final_time * ref["costs"][2], rtol=1e-12)
    np.testing.assert_allclose(r.max_abs_torque[0], ref["peak_input"], rtol=1e-12)


def test_gradients_against_central_differences(problem, designs):
    """Complex-step dF and the torque constraints' dG at the published optimum: norm-wise relative
    error against central differences at most 1e-5 (measured ~2e-7: the differences' own error)."""
    x = designs["synergetic"]
    out = problem.evaluate(x[None], return_values_of=["F", "dF", "G", "dG", "constraint_values",
                                                      "dconstraint_values"], return_as_dictionary=True)
    assert out["dF"].shape == (1, 1, 51) and out["dG"].shape == (1, problem.n_ieq_constr, 51)
    assert out["simulations"][0] > 1
    steps = 1e-6 * np.maximum(np.abs(x), 1e-2)
    plus = x[None] + np.diag(steps)
    minus = x[None] - np.diag(steps)
    rp, rm = problem.simulate(plus), problem.simulate(minus)
    fd_F = (rp.objectives[:, 0] - rm.objectives[:, 0]) / (2 * steps)
    fd_G = ((rp.constraint_values[:, :2] - rm.constraint_values[:, :2]) / (2 * steps)[:, None]).T
    dF, dG = out["dF"][0, 0], out["dconstraint_values"][0, :2]
    assert np.linalg.norm(dF - fd_F) / np.linalg.norm(fd_F) < 1e-5
    assert np.linalg.norm(dG - fd_G) / np.linalg.norm(fd_G) < 1e-5
    # the static columns are linear: exact
    static = slice(3, 3 + len(problem.static_constraint_names))
    fd_S = ((rp.constraint_values[:, static] - rm.constraint_values[:, static]) / (2 * steps)[:, None]).T
    np.testing.assert_allclose(out["dconstraint_values"][0, static], fd_S, atol=1e-6)
    # pymoo's dG is the derivative of its G: the smooth one where satisfied, 0 where G is a count
    violated = out["G"][0] > 0
    np.testing.assert_array_equal(out["dG"][0][~violated], out["dconstraint_values"][0][~violated])
    assert np.all(out["dG"][0][violated] == 0)


def test_the_link_by_link_complex_step_is_the_whole_maps(problem, designs):
    """The gradients' complex step of the design map, each link's geometry on its own 11 columns'
    rows only (``_stepped_design_map``), against ``design_map`` of every stepped row: the same
    derivatives (imaginary parts) and values (real parts) to rounding, on the published designs and
    random ones in the box; and the derivatives are not all zero where a link's column moves them."""
    rng = np.random.default_rng(3)
    X = np.vstack([np.stack(list(designs.values())), problem.xl + (problem.xu - problem.xl) * rng.random((6, N_VAR))])
    h = 1e-30
    Xc = (X[:, None, :] + 1j * h * np.eye(N_VAR)[None]).reshape(-1, N_VAR)
    whole, stepped = problem.design_map(Xc), problem._stepped_design_map(X, Xc)
    assert stepped.shape == whole.shape and np.iscomplexobj(stepped)
    np.testing.assert_allclose(stepped.real, whole.real, rtol=1e-13, atol=0)
    scale = np.max(np.abs(whole.imag), axis=0, keepdims=True)
    np.testing.assert_allclose(stepped.imag, whole.imag, rtol=1e-12, atol=1e-13 * scale.max())
    moved = np.abs(stepped.imag[:, plant.MASS]).reshape(len(X), N_VAR, -1) > 0  # (design, column, link)
    for l in range(4):
        assert np.all(moved[:, [5 + 4 * k + l for k in range(10)], l].any(axis=1))  # its shape moves it
        others = [c for c in range(N_VAR) if c != l and not (c >= 5 and c < 45 and (c - 5) % 4 == l)]
        assert not np.any(moved[:, others, l])  # nothing else does


def test_bad_input_is_an_outcome(problem, designs):
    x = designs["synergetic"]
    bad = np.stack([x] * 6)
    bad[0, 0] = np.nan
    bad[1, 47] = np.inf
    bad[2, 45] = 201.0  # kp1 just out of the box (<= 200): simulated, infeasible
    bad[3, 4] = 0.5  # a5 = 0.5 with a1 + a2 + ... : the reference point is out of reach of link 2-4
    bad[3, 1] = 0.05
    bad[4, 2], bad[4, 3] = 0.2, 0.2  # short distal links: the circle is out of reach
    bad[5, 5] = -1.0  # negative overhang: non-physical or out of box
    r = problem.simulate(bad)
    assert np.all(np.isfinite(r.objectives)) and np.all(np.isfinite(r.G))
    assert np.all(np.isfinite(r.constraint_distance))
    assert list(r.status[:2]) == ["failed", "failed"]
    assert r.status[2] == "infeasible"
    assert r.status[3] == "failed" and r.status[4] == "failed"
    assert r.failure[3] in ("reference-unreachable", "singular-or-unassembled")
    # failed designs rank below every infeasible one in pymoo's CV too
    cv = np.maximum(r.G, 0).sum(axis=1)
    assert cv[r.status == "failed"].min() >= FAILED_CONSTRAINT > cv[r.status == "infeasible"].max()
    g = problem.gradients(bad)
    assert np.all(np.isfinite(g["dF"])) and np.all(np.isfinite(g["dG"]))
    # the non-physical design is not simulated, but its box and static derivatives lead back
    assert np.all(g["dF"][5] == 0) and np.all(g["dG"][5, :2] == 0)
    assert g["dG"][5, 2, 5] < 0  # raising b1 back towards its lower bound lowers the box violation


def test_divergence_is_detected_under_the_relaxed_float_flags(problem, designs):
    """The plant kernels use LLVM's relaxed flags without nnan/ninf (plant.FASTMATH): a closed loop
    that blows up (kd1 = 5.5 with RK4 at 5 ms) must still end as 'diverged', not run on with NaN."""
    assert "nnan" not in plant.FASTMATH and "ninf" not in plant.FASTMATH
    x = designs["synergetic"].copy()
    x[47] = 5.5
    r = problem.simulate(x[None])
    assert r.status[0] == "failed" and r.failure[0] == "diverged" and r.samples[0] < 1001
    assert np.all(np.isfinite(r.objectives)) and np.all(np.isfinite(r.G))


def test_singular_pose_fails(problem, designs):
    """A pose at the parallel singularity (links 3 and 4 aligned) is a failed design."""
    x = designs["synergetic"].copy()
    params = _params(problem, x)
    r = problem.simulate(x[None])
    assert r.status[0] == "feasible"
    tight = get_problem("five-bar", singularity_tolerance=0.999)  # nearly every pose counts as singular
    assert tight.simulate(x[None]).failure[0] == "singular-or-unassembled"
    assert plant.is_singular(params, [1.7453, 0.0], tolerance=0.999)


def test_dead_zone_and_forms(problem, designs):
    x = designs["synergetic"][None]
    base = problem.simulate(x)
    raw = get_problem("five-bar", dead_zone="uncompensated").simulate(x)
    comp = get_problem("five-bar", dead_zone="compensated").simulate(x)
    j = lambda r: r.indices["J1"][0] + r.indices["J2"][0]
    assert j(raw) > j(base)
    assert j(comp) == pytest.approx(j(base), rel=1e-9)
    multi = get_problem("five-bar", form="multi-objective")
    F = multi.simulate(x).objectives[0]
    assert F == pytest.approx([j(base), base.indices["J3"][0]], rel=1e-12)
    weighted = get_problem("five-bar", weights=(2.0, 1.0, 0.5)).simulate(x)
    assert weighted.objectives[0, 0] == pytest.approx(
        2 * base.indices["J1"][0] + base.indices["J2"][0] + 0.5 * base.indices["J3"][0], rel=1e-12)


@pytest.mark.parametrize("option, value", [("form", "pareto"), ("path", "square"), ("dead_zone", "yes"),
                                           ("ik_mode", (1, 0)), ("assembly", 2), ("weights", (1, 1)),
                                           ("radius", -0.1), ("variant", "printed"), ("index_samples", "n+1"),
                                           ("index_samples", ["n"]), ("kernel", ["v1"])])
def test_bad_options_name_the_field(option, value):
    with pytest.raises(ValueError, match=option):
        get_problem("five-bar", **{option: value})
