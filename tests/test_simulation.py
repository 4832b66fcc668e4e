"""The compiled kernel against the slow reference simulator, energy balance, tiers."""

import dataclasses

import numba
import numpy as np
import pytest

from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems.serial_parallel_3dof import CLEAR_LOOP, CLOSED_LOOP
from rounding import assert_within_rounding, rounding_spread

from mechatron.simulation import (
    COMPLETED,
    DIVERGED,
    SimulationSettings,
    simulate_batch,
    simulate_reference,
)



def _theta(d):
    return plant.pack_theta(d["mass"], d["com_distance"], d["com_angle"], d["inertia"], d["length"], d["gains"])


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kernel_matches_clear_reference(problem, moderate_design, tm_design, integrator):
    """The compiled kernel and the numpy reference differ only in rounding (operation order, libm): their
    results agree within the trajectory's own sensitivity to rounding (tests/rounding.py), measured on the
    kernel by moving theta by one rounding unit (for a recorded signal, its largest over the trajectory);
    statuses and sample counts exactly."""
    settings = dataclasses.replace(problem.settings, integrator=integrator, final_time=2.0)
    over = moderate_design.copy()
    over[55:64] *= 1.3  # |u_1| peaks near 11.9 N m: over the 10 N m limit on many samples
    thetas = np.concatenate([problem.design_map(np.stack([moderate_design, over])), _theta(tm_design)])
    names = ("costs", "peak_input", "input_excess", "state", "input")

    def fast_outputs(th):
        r = simulate_batch(CLOSED_LOOP, th, settings, record=True)
        return {name: getattr(r, name) for name in names}

    fast = simulate_batch(CLOSED_LOOP, thetas, settings, record=True)
    spread = rounding_spread(fast_outputs, (thetas,))
    for name in ("state", "input"):  # a recorded signal's sensitivity is its largest over the trajectory
        spread[name] = np.broadcast_to(spread[name].max(axis=1, keepdims=True), spread[name].shape)
    assert fast.input_excess[1, 0] > 1.0
    for n, theta in enumerate(thetas):
        slow = simulate_reference(CLEAR_LOOP, theta, settings)
        assert fast.status[n] == slow["status"] == COMPLETED
        assert fast.samples[n] == slow["samples"] == settings.n_steps + 1
        for name in names:
            assert_within_rounding(getattr(fast, name)[n], slow[name], spread[name][n], name=f"design {n} {name}")
        # and both against the definition, from the recorded torques (sum over samples of the relative excess)
        np.testing.assert_allclose(fast.input_excess[n], np.sum(np.maximum(0, np.abs(fast.input[n]) - 10) / 10, axis=0),
                                   rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kernel_matches_reference_on_failures(problem, tm_design, integrator):
    """Diverging designs stop at the same sample with the same outcome and costs in both."""
    rng = np.random.default_rng(3)
    base = _theta(tm_design)
    thetas = np.repeat(base, 8, axis=0)
    thetas[:, plant.GAINS] *= rng.uniform(0.999, 1.001, (8, 9))
    thetas[4:, plant.GAINS] *= rng.uniform(5.0, 30.0, (4, 9))  # these diverge
    settings = dataclasses.replace(problem.settings, final_time=1.0, integrator=integrator)
    fast = simulate_batch(CLOSED_LOOP, thetas, settings)
    assert np.any(fast.status == DIVERGED) and np.any(fast.status == COMPLETED)
    for n, theta in enumerate(thetas):
        slow = simulate_reference(CLEAR_LOOP, theta, settings)
        assert fast.status[n] == slow["status"]
        assert fast.samples[n] == slow["samples"]
        if fast.status[n] == COMPLETED:  # a diverging run amplifies rounding: compare where it stopped only
            np.testing.assert_allclose(fast.costs[n], slow["costs"], rtol=1e-6)


@numba.njit
def _overflowing_cost(theta, t, q, dq, e, u, cost):
    cost[0] = 1e308 * (2.0 + t)  # overflows to inf
    cost[1] = 0.0


@numba.njit
def _overflowing_cost_lanes(S, at, t, l):
    S[at.cost * at.lanes + l] = 1e308 * (2.0 + t)
    S[(at.cost + 1) * at.lanes + l] = 0.0


@pytest.mark.parametrize("lanes", [False, True])
@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_cost_overflow_is_a_divergence(tm_design, integrator, lanes):
    """A cost integral that overflows stops the simulation as diverged, with either integrator, in
    the one-design kernel and in the lane kernel."""
    loop = dataclasses.replace(CLOSED_LOOP, running_cost=_overflowing_cost, lanes=0, lane_parts=None)
    if lanes:
        loop = dataclasses.replace(CLOSED_LOOP, running_cost=_overflowing_cost, lane_parts=dataclasses.replace(
            CLOSED_LOOP.lane_parts, running_cost=_overflowing_cost_lanes))
    settings = SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0, 0, 0, 0, 0, 0), input_limit=(10.0,) * 3,
                                  final_time=0.1, integrator=integrator)
    fast = simulate_batch(loop, _theta(tm_design), settings)
    slow = simulate_reference(loop, _theta(tm_design)[0], settings)
    assert fast.status[0] == slow["status"] == DIVERGED
    assert fast.samples[0] == slow["samples"] == 1


def test_dynamics_kernel_matches_clear_version_at_random_states():
    rng = np.random.default_rng(11)
    for _ in range(200):
        theta = plant.pack_theta(rng.uniform(0.05, 5, 5), rng.uniform(0.001, 0.3, 5), rng.uniform(-np.pi, np.pi, 5),
                                 rng.uniform(1e-4, 0.1, 5), rng.uniform(0.05, 0.5, 5), rng.uniform(0, 1e4, 9))[0]
        q, dq, u = rng.uniform(-np.pi, np.pi, 3), rng.normal(0, 3, 3), rng.normal(0, 10, 3)
        slow = np.empty(3)
        assert plant.dynamics_reference(theta, q, dq, u, slow)
        y, dy, J = np.empty(3), np.empty(3), np.empty((3, 3))
        y2, dy2, J2 = np.empty(3), np.empty(3), np.empty((3, 3))
        plant.output_reference(theta, q, dq, y2, dy2, J2)
        # constants once per design, then the output (which leaves the state's sin/cos) and the dynamics
        work, fast = np.zeros(plant.N_WORK), np.empty(3)
        plant.prepare_kernel(theta, work)
        assert plant.output_kernel_v3(work, q, dq, y, dy, J) and plant.dynamics_kernel_v3(work, q, dq, u, fast)
        np.testing.assert_allclose(fast, slow, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.concatenate([y, dy, J.ravel()]), np.concatenate([y2, dy2, J2.ravel()]),
                                   rtol=1e-12, atol=1e-14)


def _drift(theta, dt):
    settings = SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0.5, -0.3, 0.8, 0, 0, 0),
                                  input_limit=(10.0,) * 3, dt=dt, final_time=2.0, integrator="rk4")
    raw = simulate_batch(CLOSED_LOOP, theta, settings, record=True)
    assert raw.status[0] == COMPLETED
    params = plant.parameters_from_theta(theta[0])
    states = raw.state[0]
    energies = np.array([plant.energy(params, s[:3], s[3:6]) for s in states])
    kinetic = np.array([0.5 * s[3:6] @ plant.mass_matrix(params, s[:3]) @ s[3:6] for s in states])
    return np.max(np.abs(energies - energies[0])) / np.max(kinetic)


def test_energy_is_conserved_without_input(tm_design):
    """Zero gains: no input, no damping, so K + P stays constant to integrator accuracy."""
    d = dict(tm_design, gains=np.zeros(9))
    theta = _theta(d)
    assert _drift(theta, 5e-3) < 1e-8  # the paper's step
    # fourth-order integrator: halving the step divides the drift by about 16
    coarse, fine = _drift(theta, 4e-2), _drift(theta, 2e-2)
    assert 8 < coarse / fine < 40, (coarse, fine)


def test_euler_drift_is_first_order(tm_design):
    theta = _theta(dict(tm_design, gains=np.zeros(9)))
    settings = lambda dt: SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0, 0, 0, 0, 0, 0),
                                             input_limit=(10.0,) * 3, dt=dt, final_time=0.5)
    ref = simulate_batch(CLOSED_LOOP, theta, dataclasses.replace(settings(1e-4), integrator="rk4"), record=True)
    errors = []
    for dt in (2e-3, 1e-3):
        raw = simulate_batch(CLOSED_LOOP, theta, settings(dt), record=True)
        errors.append(np.abs(raw.state[0, -1, :3] - ref.state[0, -1, :3]).max())
    assert 1.6 < errors[0] / errors[1] < 2.5


def test_divergence_is_a_failure_not_an_exception(tm_design):
    d = dict(tm_design, gains=np.asarray(tm_design["gains"]) * 50)
    settings = SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0, 0, 0, 0, 0, 0), input_limit=(10.0,) * 3)
    raw = simulate_batch(CLOSED_LOOP, _theta(d), settings)
    assert raw.status[0] == DIVERGED
    assert raw.samples[0] < settings.n_steps + 1
    assert np.all(np.isfinite(raw.costs))


def test_batch_rows_are_independent(problem, moderate_design, tm_design):
    """A design's result does not depend on its neighbours in the batch."""
    one = _theta(tm_design)
    rng = np.random.default_rng(0)
    others = problem.design_map(rng.uniform(problem.xl, problem.xu, (7, problem.n_var)))
    batch = np.concatenate([others[:3], one, others[3:]])
    a = simulate_batch(CLOSED_LOOP, one, problem.settings)
    b = simulate_batch(CLOSED_LOOP, batch, problem.settings)
    np.testing.assert_array_equal(a.costs[0], b.costs[3])
    np.testing.assert_array_equal(a.peak_input[0], b.peak_input[3])


def test_initial_states_per_row(problem, moderate_design):
    """``initial_states`` starts each row from its own state, exactly as a run with that state in
    the settings does; a wrong shape is refused naming the expected one."""
    theta = problem.design_map(np.repeat(moderate_design[None, :], 3, axis=0))
    base = np.asarray(problem.settings.initial_state)
    starts = np.stack([base, base * 1.1, base * 0.9])
    settings = dataclasses.replace(problem.settings, final_time=1.0)
    batch = simulate_batch(CLOSED_LOOP, theta, settings, initial_states=starts)
    for n, x0 in enumerate(starts):
        alone = simulate_batch(CLOSED_LOOP, theta[:1], dataclasses.replace(settings, initial_state=tuple(x0)))
        np.testing.assert_array_equal(batch.costs[n], alone.costs[0])
        np.testing.assert_array_equal(batch.peak_input[n], alone.peak_input[0])
        slow = simulate_reference(CLEAR_LOOP, theta[n], settings, initial_state=x0)
        assert batch.status[n] == slow["status"] == COMPLETED
        np.testing.assert_allclose(batch.costs[n], slow["costs"], rtol=1e-8)
    assert not np.array_equal(batch.costs[0], batch.costs[1])
    with pytest.raises(ValueError, match=r"initial_states must have shape \(N, 9\) = \(3, 9\)"):
        simulate_batch(CLOSED_LOOP, theta, settings, initial_states=starts[:2])


def test_settings_validation():
    with pytest.raises(ValueError, match="integrator must be one of"):
        SimulationSettings(initial_state=(0,) * 9, input_limit=(1,) * 3, integrator="rk45")
    with pytest.raises(ValueError, match="dt must be"):
        SimulationSettings(initial_state=(0,) * 9, input_limit=(1,) * 3, dt=-1)
    with pytest.raises(ValueError, match="initial_state must have 9"):
        simulate_batch(CLOSED_LOOP, np.zeros((1, plant.N_THETA)),
                       SimulationSettings(initial_state=(0,) * 8, input_limit=(1,) * 3))


def test_final_sample_cost(problem, tm_design):
    """``final_sample_cost`` adds the running cost at t_n (n + 1 samples, a loop "for k = 0 to n")
    and changes nothing else; the lane kernel sums it as the one-design kernel does, bit for bit."""
    with pytest.raises(ValueError, match="final_sample_cost must be True or False"):
        dataclasses.replace(CLEAR_LOOP, final_sample_cost=1)
    settings = dataclasses.replace(problem.settings, final_time=0.05)
    theta = _theta(tm_design)[0]
    lanes = dataclasses.replace(CLOSED_LOOP, final_sample_cost=True)
    thetas = np.repeat(_theta(tm_design), 21, axis=0)
    rng = np.random.default_rng(2)  # rows 0-10: TM's gains +-10% (some complete, some diverge late); 11-20: 20-40x
    thetas[:, plant.GAINS] *= np.where(np.arange(21)[:, None] < 11, rng.uniform(0.9, 1.1, (21, 9)),
                                       rng.uniform(20.0, 40.0, (21, 9)))
    longer = dataclasses.replace(settings, final_time=1.0)
    summed = simulate_batch(lanes, thetas, longer)
    one = simulate_batch(dataclasses.replace(lanes, lanes=0), thetas, longer)
    for name in ("status", "samples", "costs", "peak_input", "input_excess", "peak_value"):
        np.testing.assert_array_equal(getattr(summed, name), getattr(one, name), err_msg=name)
    assert DIVERGED in summed.status and COMPLETED in summed.status
    assert not np.array_equal(summed.costs, simulate_batch(CLOSED_LOOP, thetas, longer).costs)
    left = simulate_reference(CLEAR_LOOP, theta, settings)
    closed = simulate_reference(dataclasses.replace(CLEAR_LOOP, final_sample_cost=True), theta, settings)
    assert left["status"] == closed["status"] == COMPLETED and left["samples"] == closed["samples"] == 11
    for key in ("state", "input", "peak_input", "input_excess"):
        np.testing.assert_array_equal(closed[key], left[key])
    e, u = closed["reference"][-1] - closed["output"][-1], closed["input"][-1]
    last = np.array([np.sum(e ** 2), np.sum(u ** 2)]) * settings.dt
    np.testing.assert_allclose(closed["costs"] - left["costs"], last, rtol=1e-9)
    assert np.all(last > 0)


def test_theta_width_is_checked():
    settings = SimulationSettings(initial_state=(0,) * 9, input_limit=(1,) * 3)
    with pytest.raises(ValueError, match=r"theta must have shape \(N, 44\)"):
        simulate_batch(CLOSED_LOOP, np.zeros((2, 43)), settings)


# -- independent numpy oracles for the parts the kernel and its twin share (issue 11, point 1) --

def _paper_reference(t):
    """Seed 000 eq. (16)-(18) written out again in numpy: (T, 3) desired x (m), z (m), phi (rad)."""
    t = np.asarray(t, dtype=float)
    return np.stack([0.32 + 0.0801 * np.cos(1.2566 * t) + 0.0178 * np.cos(5.6548 * t),
                     0.2 + 0.0801 * np.sin(1.2566 * t) - 0.0178 * np.sin(5.6548 * t),
                     0.4363 * np.cos(1.2566 * t)], axis=-1)


def _pid_oracle(theta, e, de, ie, J):
    """Seed 000 eq. (9): ``u = J^T (kp e + ki int e + kd de)``, gains (kp_i, ki_i, kd_i) last in theta."""
    gains = np.asarray(theta)[len(theta) - 3 * len(e):].reshape(len(e), 3)
    kp, ki, kd = gains.T
    return J.T @ (kp * e + ki * ie + kd * de)


@pytest.mark.parametrize("n_outputs, n_joints", [(3, 3), (2, 4)])
def test_operational_space_pid_matches_numpy(n_outputs, n_joints):
    """The numba control law against eq. (9) in numpy at random inputs (non-square Jy too)."""
    from mechatron.controllers import joint_pid, operational_space_pid

    rng = np.random.default_rng(21)
    for _ in range(50):
        theta = np.concatenate([rng.normal(size=7), rng.uniform(-100, 100, 3 * n_outputs)])
        e, de, ie = rng.normal(size=(3, n_outputs))
        J = rng.normal(size=(n_outputs, n_joints))
        u = np.full(n_joints, np.nan)
        operational_space_pid(theta, e, de, ie, J, u)
        np.testing.assert_allclose(u, _pid_oracle(theta, e, de, ie, J), rtol=1e-12, atol=1e-12)
        if n_outputs == n_joints:
            v = np.full(n_joints, np.nan)
            joint_pid(theta, e, de, ie, J, v)
            np.testing.assert_allclose(v, _pid_oracle(theta, e, de, ie, np.eye(n_outputs)), rtol=1e-12, atol=1e-12)


def test_hypocycloid_reference_and_its_rate():
    """r(t) is eq. (16)-(18); dr(t) is its derivative (central difference of r, h = 1e-5 s)."""
    from mechatron.references import hypocycloid_reference

    theta, h = np.zeros(plant.N_THETA), 1e-5
    for t in np.random.default_rng(22).uniform(0, 10, 200):
        r, dr, rp, rm, scratch = (np.empty(3) for _ in range(5))
        assert hypocycloid_reference(theta, t, r, dr)
        hypocycloid_reference(theta, t + h, rp, scratch)
        hypocycloid_reference(theta, t - h, rm, scratch)
        np.testing.assert_allclose(r, _paper_reference(t), rtol=0, atol=1e-15)
        # truncation ~ h^2 |r'''| / 6 < 1e-9, rounding ~ 1e-16 / h = 1e-11
        np.testing.assert_allclose(dr, (rp - rm) / (2 * h), rtol=0, atol=2e-9)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_kernel_loop_against_numpy_oracles(tm_design, integrator):
    """Every recorded sample of the compiled loop, recomputed in numpy: the reference from
    eq. (16)-(18), the torques from eq. (9) with the clear Jacobian and the recorded state
    ``[q, dq, int e]``, and J1, J2 (eq. 14-15 before the 1/tf) as left Riemann sums."""
    settings = SimulationSettings(initial_state=(1.6, 2.76, 0.82, 0, 0, 0, 0, 0, 0), input_limit=(10.0,) * 3,
                                  final_time=1.0, integrator=integrator)
    theta = _theta(tm_design)
    raw = simulate_batch(CLOSED_LOOP, theta, settings, record=True)
    assert raw.status[0] == COMPLETED
    t, x, y, u = settings.time, raw.state[0], raw.output[0], raw.input[0]
    r = _paper_reference(t)
    np.testing.assert_allclose(raw.reference[0], r, rtol=0, atol=1e-15)
    params = plant.parameters_from_theta(theta[0])
    rate = lambda s: np.stack([-0.0801 * 1.2566 * np.sin(1.2566 * s) - 0.0178 * 5.6548 * np.sin(5.6548 * s),
                               0.0801 * 1.2566 * np.cos(1.2566 * s) - 0.0178 * 5.6548 * np.cos(5.6548 * s),
                               -0.4363 * 1.2566 * np.sin(1.2566 * s)], axis=-1)  # d/dt of eq. (16)-(18)
    for i in range(len(t)):
        q, dq, ie = x[i, :3], x[i, 3:6], x[i, 6:]
        J = plant.jacobian(params, q)
        np.testing.assert_allclose(y[i], plant.forward_kinematics(params, q), rtol=0, atol=1e-12)
        expected = _pid_oracle(theta[0], r[i] - y[i], rate(t[i]) - J @ dq, ie, J)
        np.testing.assert_allclose(u[i], expected, rtol=1e-9, atol=1e-9 * np.abs(expected).max())
    if integrator == "euler":  # the integral state integrates the error: ie_{i+1} = ie_i + dt e_i
        np.testing.assert_allclose(np.diff(x[:, 6:], axis=0), settings.dt * (r - y)[:-1], rtol=1e-9, atol=1e-15)
    J1 = np.sum((r - y)[:-1] ** 2) * settings.dt
    J2 = np.sum(u[:-1] ** 2) * settings.dt
    np.testing.assert_allclose(raw.costs[0], [J1, J2], rtol=1e-12)


def test_numba_ir_warnings_of_our_kernel_compile_are_silenced(problem, tm_design, monkeypatch):
    """The first call of a kernel (its compile) prints no NumbaIRAssumptionWarning; other
    warnings, and the same warning outside our compile, still reach the user."""
    import warnings

    import mechatron.simulation as simulation
    from numba.core.errors import NumbaIRAssumptionWarning

    def compiling(*args):
        warnings.warn(NumbaIRAssumptionWarning("variable 'x' is not in scope."))

    def other(*args):
        warnings.warn("something else", UserWarning)

    thetas = _theta(tm_design)
    monkeypatch.setattr(simulation, "_compiled_kernels", lambda loop, rk4=False: (compiling, compiling))
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        simulation.simulate_batch(CLOSED_LOOP, thetas, problem.settings, record=True)
    with pytest.warns(NumbaIRAssumptionWarning):
        warnings.warn(NumbaIRAssumptionWarning("users' own code"))  # not filtered for good
    monkeypatch.setattr(simulation, "_compiled_kernels", lambda loop, rk4=False: (other, other))
    with pytest.warns(UserWarning, match="something else"):
        simulation.simulate_batch(CLOSED_LOOP, thetas, problem.settings, record=True)
