"""The modelling layer (mechatron.modeling): a two-link arm from its Lagrangian.

The arm's forward dynamics are checked against the textbook closed form written out here
(Spong, Hutchinson, Vidyasagar, Robot Modeling and Control, section 6.4), energy conservation
of unforced RK4 to fourth order, the generated lane kernel against the generated one-design
kernel bit for bit, complex-step derivatives, the disk cache and each bad-model error.
"""

from __future__ import annotations

import dataclasses

import numba
import numpy as np
import pytest
import sympy as sp

from mechatron.controllers import operational_space_pid
from mechatron.modeling import LagrangianModel, ModelError
from mechatron.modeling import codegen
from mechatron.references import planar_path
from mechatron.simulation import (COMPLETED, DYNAMICS_FAILED, INVALID_DESIGN, SimulationSettings, simulate_batch,
                                  simulate_reference, tracking_and_effort_cost)

q1, q2, dq1, dq2 = sp.symbols("q1 q2 dq1 dq2", real=True)
m1, m2, l1, l2, lc1, lc2, I1, I2, g = PARAMS = sp.symbols("m1 m2 l1 l2 lc1 lc2 I1 I2 g", real=True)


def _rate(expr):
    return sp.diff(expr, q1) * dq1 + sp.diff(expr, q2) * dq2


def two_link(**changes):
    """The planar two-link arm in a vertical plane (gravity along -y), q1 from the horizontal."""
    x1, y1 = lc1 * sp.cos(q1), lc1 * sp.sin(q1)
    x2, y2 = l1 * sp.cos(q1) + lc2 * sp.cos(q1 + q2), l1 * sp.sin(q1) + lc2 * sp.sin(q1 + q2)
    T = (m1 * (_rate(x1) ** 2 + _rate(y1) ** 2) + m2 * (_rate(x2) ** 2 + _rate(y2) ** 2)
         + I1 * dq1 ** 2 + I2 * (dq1 + dq2) ** 2) / 2
    V = g * (m1 * y1 + m2 * y2)
    options = dict(coordinates=[q1, q2], velocities=[dq1, dq2], parameters=list(PARAMS), kinetic_energy=T,
                   potential_energy=V,
                   outputs=[l1 * sp.cos(q1) + l2 * sp.cos(q1 + q2), l1 * sp.sin(q1) + l2 * sp.sin(q1 + q2)])
    options.update(changes)
    return LagrangianModel(**options)


def textbook_ddq(theta, q, dq, u):
    """Spong's closed form: M ddq + C dq + G = u for the two-link planar elbow arm."""
    m1, m2, l1, l2, lc1, lc2, I1, I2, g = theta[:9]
    c2, s2 = np.cos(q[1]), np.sin(q[1])
    d11 = m1 * lc1 ** 2 + m2 * (l1 ** 2 + lc2 ** 2 + 2 * l1 * lc2 * c2) + I1 + I2
    d12 = m2 * (lc2 ** 2 + l1 * lc2 * c2) + I2
    d22 = m2 * lc2 ** 2 + I2
    h = -m2 * l1 * lc2 * s2
    c = np.array([h * dq[1] ** 2 + 2 * h * dq[0] * dq[1], -h * dq[0] ** 2])
    phi2 = m2 * lc2 * g * np.cos(q[0] + q[1])
    phi1 = (m1 * lc1 + m2 * l1) * g * np.cos(q[0]) + phi2
    return np.linalg.solve(np.array([[d11, d12], [d12, d22]]), u - c - np.array([phi1, phi2]))


GAINS = [300.0, 20.0, 30.0, 300.0, 20.0, 30.0]


def random_theta(rng, n):
    """(n, 15): masses, lengths, inertias in [0.2, 2], g = 9.81, then the gains."""
    plant = rng.uniform(0.2, 2.0, (n, 9))
    plant[:, 8] = 9.81
    return np.column_stack([plant, np.tile(GAINS, (n, 1))])


@pytest.fixture(scope="module")
def model():
    return two_link()


@pytest.fixture(scope="module")
def parts(model):
    return model.generated(6)


def generated_ddq(parts, theta, q, dq, u):
    """The generated one-design prepare, output and dynamics at one state: (ok, ddq, y, Jy)."""
    theta, q, dq, u = (np.asarray(v) for v in (theta, q, dq, u))
    dtype = np.result_type(theta, q, dq, u, 0.0)
    work = np.zeros(parts.N_WORK, dtype=dtype)
    parts.prepare(np.asarray(theta, dtype=dtype), work)
    y, dy, Jy, ddq = np.zeros(2, dtype), np.zeros(2, dtype), np.zeros((2, 2), dtype), np.zeros(2, dtype)
    assert parts.output(work, np.asarray(q, dtype), np.asarray(dq, dtype), y, dy, Jy)
    ok = parts.dynamics(work, np.asarray(q, dtype), np.asarray(dq, dtype), np.asarray(u, dtype), ddq)
    return ok, ddq, y, dy, Jy


def test_forward_dynamics_equals_the_textbook_closed_form(model, parts):
    rng = np.random.default_rng(1)
    thetas = random_theta(rng, 1000)
    worst_model = worst_generated = 0.0
    for theta in thetas:
        q, dq, u = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2), rng.uniform(-20, 20, 2)
        expected = textbook_ddq(theta, q, dq, u)
        scale = max(1.0, np.abs(expected).max())
        worst_model = max(worst_model, np.abs(model.forward_dynamics(theta, q, dq, u) - expected).max() / scale)
        ok, ddq, *_ = generated_ddq(parts, theta, q, dq, u)
        assert ok
        worst_generated = max(worst_generated, np.abs(ddq - expected).max() / scale)
    assert worst_model < 1e-12
    assert worst_generated < 1e-12


def test_outputs_and_jacobian(model, parts):
    rng = np.random.default_rng(2)
    for theta in random_theta(rng, 50):
        q, dq = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        a, b = theta[2], theta[3]  # l1, l2
        y = [a * np.cos(q[0]) + b * np.cos(q[0] + q[1]), a * np.sin(q[0]) + b * np.sin(q[0] + q[1])]
        J = [[-a * np.sin(q[0]) - b * np.sin(q[0] + q[1]), -b * np.sin(q[0] + q[1])],
             [a * np.cos(q[0]) + b * np.cos(q[0] + q[1]), b * np.cos(q[0] + q[1])]]
        np.testing.assert_allclose(model.output(theta, q), y, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(model.output_jacobian(theta, q), J, rtol=1e-13, atol=1e-13)
        _, _, y_gen, dy_gen, J_gen = generated_ddq(parts, theta, q, dq, [0.0, 0.0])
        np.testing.assert_allclose(y_gen, y, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(J_gen, J, rtol=1e-13, atol=1e-13)
        np.testing.assert_allclose(dy_gen, np.array(J) @ dq, rtol=1e-13, atol=1e-13)


@numba.njit(cache=True)
def zero_torque(theta, e, de, ie, Jy, u):
    """No control: u = 0."""
    for j in range(u.size):
        u[j] = 0.0


@numba.njit(cache=True)
def circle_reference(theta, t, r, dr):
    """A circle of radius 0.05 m about (0.3, 0.2) m, once every pi s."""
    r[0], r[1], dr[0], dr[1] = planar_path(0.0, 0.3, 0.2, 0.05, 2.0, 0.0, t)
    return True


def test_unforced_rk4_conserves_energy_to_fourth_order(model):
    """The generated parts in the simulator's RK4 (its plain-Python twin), no torque: halving dt
    divides the largest energy drift over the run by about 2^4 = 16."""
    loop = model.closed_loop(reference=circle_reference, control=zero_torque, running_cost=tracking_and_effort_cost,
                             n_costs=2)
    theta = np.array([1.0, 0.8, 0.5, 0.4, 0.25, 0.2, 0.02, 0.015, 9.81, *GAINS])
    x0 = np.array([0.3, -0.5, 2.0, -1.0, 0.0, 0.0])
    e0 = model.energy(theta, x0[:2], x0[2:4])
    drift = []
    for dt in (0.005, 0.0025, 0.00125):
        settings = SimulationSettings(initial_state=tuple(x0), input_limit=(1.0, 1.0), dt=dt, final_time=1.0,
                                      integrator="rk4")
        run = simulate_reference(loop, theta, settings)
        assert run["status"] == COMPLETED
        drift.append(max(abs(model.energy(theta, x[:2], x[2:4]) - e0) for x in run["state"]))
    assert drift[-1] > 1e-10  # well above round-off
    for coarse, fine in zip(drift, drift[1:]):
        assert 12.0 < coarse / fine < 20.0, drift


def test_lane_kernel_equals_one_design_kernel_bit_for_bit(model):
    loop = model.closed_loop(reference=circle_reference, control=operational_space_pid,
                             running_cost=tracking_and_effort_cost, n_costs=2, reference_is_time_only=True)
    assert loop.lanes == 16 and loop.lane_parts is not None
    one = dataclasses.replace(loop, lanes=0, lane_parts=None)
    rng = np.random.default_rng(3)
    thetas = random_theta(rng, 45)
    thetas[:, 9:] *= rng.uniform(0.2, 3.0, (45, 6))  # a spread of gains: some designs exceed the limits
    thetas[5, 6] = thetas[5, 7] = -50.0  # inertias making M not positive definite: a failed evaluation
    thetas[7, 0] = np.nan
    for integrator in ("euler", "rk4"):
        settings = SimulationSettings(initial_state=(0.3, 1.2, 0.0, 0.0, 0.0, 0.0), input_limit=(40.0, 40.0),
                                      dt=0.002, final_time=1.0, integrator=integrator)
        a, b = simulate_batch(loop, thetas, settings), simulate_batch(one, thetas, settings)
        for name in ("status", "costs", "peak_input", "input_excess", "samples", "peak_value"):
            np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=f"{integrator} {name}")
        assert a.status[5] == DYNAMICS_FAILED and a.status[7] == INVALID_DESIGN
        assert np.sum(a.status == COMPLETED) >= 40
        assert np.all(a.costs[a.status == COMPLETED] > 0)
        # and the compiled kernel agrees with the plain-Python simulation of the same parts
        reference = simulate_reference(loop, thetas[0], settings)
        np.testing.assert_allclose(a.costs[0], reference["costs"], rtol=1e-12)


def test_non_positive_definite_mass_matrix_is_a_status(model, parts):
    theta = random_theta(np.random.default_rng(4), 1)[0]
    theta[6] = theta[7] = -50.0  # I1, I2
    q, dq, u = [0.1, 0.2], [0.0, 0.0], [1.0, 1.0]
    assert np.all(np.isnan(model.forward_dynamics(theta, q, dq, u)))
    ok, *_ = generated_ddq(parts, theta, q, dq, u)
    assert not ok


def test_complex_step_through_the_generated_parts(model, parts):
    """d ddq / d m2 by complex step equals a central finite difference of the numpy model."""
    rng = np.random.default_rng(5)
    theta = random_theta(rng, 1)[0]
    q, dq, u = rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2), rng.uniform(-5, 5, 2)
    h = 1e-30
    perturbed = theta.astype(complex)
    perturbed[1] += 1j * h
    ok, ddq, *_ = generated_ddq(parts, perturbed, q.astype(complex), dq.astype(complex), u.astype(complex))
    assert ok
    step = 1e-6
    up, down = theta.copy(), theta.copy()
    up[1] += step
    down[1] -= step
    central = (model.forward_dynamics(up, q, dq, u) - model.forward_dynamics(down, q, dq, u)) / (2 * step)
    np.testing.assert_allclose(ddq.imag / h, central, rtol=1e-7)
    np.testing.assert_allclose(ddq.real, model.forward_dynamics(theta, q, dq, u), rtol=1e-13)


def test_generated_source_is_cached_on_disk_by_the_expressions(tmp_path, monkeypatch):
    monkeypatch.setenv("MECHATRON_CACHE_DIR", str(tmp_path))
    friction = sp.symbols("b1 b2", real=True)
    model = two_link(parameters=list(PARAMS) + list(friction), viscous_friction=list(friction))
    key = codegen.model_key(model, 6)
    assert key != codegen.model_key(two_link(), 6) and key != codegen.model_key(model, 0)
    module = model.generated(6)
    path = tmp_path / "models" / f"mechatron_model_{key}.py"
    assert module.__file__ == str(path) and module.MODEL_KEY == key
    text = path.read_text()
    assert "def dynamics_lanes(S, at, l):" in text and "p_b1" in text
    # a tampered file is not trusted: regenerated
    import sys

    del sys.modules[module.__name__]
    path.write_text(text.replace("return ok", "return True", 1))
    again = two_link(parameters=list(PARAMS) + list(friction), viscous_friction=list(friction)).generated(6)
    assert path.read_text() == text and again.MODEL_KEY == key
    # viscous friction: -b dq in the generalised forces
    theta = np.concatenate([random_theta(np.random.default_rng(6), 1)[0][:9], [0.3, 0.7], GAINS])
    q, dq, u = np.array([0.2, -0.4]), np.array([1.5, -2.0]), np.array([1.0, 2.0])
    expected = textbook_ddq(theta, q, dq, u - np.array([0.3, 0.7]) * dq)
    np.testing.assert_allclose(model.forward_dynamics(theta, q, dq, u), expected, rtol=1e-12)
    work = np.zeros(again.N_WORK)
    again.prepare(theta, work)
    y, dy, Jy, ddq = np.zeros(2), np.zeros(2), np.zeros((2, 2)), np.zeros(2)
    again.output(work, q, dq, y, dy, Jy)
    assert again.dynamics(work, q, dq, u, ddq)
    np.testing.assert_allclose(ddq, expected, rtol=1e-12)


def test_pack_parameters_by_name(model):
    theta = model.pack_parameters(dict(m1=1.0, m2=2.0, l1=0.5, l2=0.4, lc1=np.array([0.2, 0.25]), lc2=0.2, I1=0.1,
                                       I2=0.05, g=9.81), gains=GAINS)
    assert theta.shape == (2, 15)
    np.testing.assert_array_equal(theta[:, 4], [0.2, 0.25])
    np.testing.assert_array_equal(theta[1, 9:], GAINS)
    with pytest.raises(ValueError, match=r"parameters must be exactly m1, m2, l1, l2, lc1, lc2, I1, I2, g; "
                                         r"missing g; unknown gravity"):
        model.pack_parameters(dict(m1=1.0, m2=2.0, l1=0.5, l2=0.4, lc1=0.2, lc2=0.2, I1=0.1, I2=0.05, gravity=9.81))


@pytest.mark.parametrize("changes, message", [
    (dict(kinetic_energy=m1 * dq1 ** 3 / 2), r"kinetic_energy is not quadratic in the velocities: its term "
                                            r"dq1\*\*3\*m1/2 has degree 3 in dq1, dq2"),
    (dict(kinetic_energy=m1 * dq1 ** 2 / 2 + m2 * dq1), r"kinetic_energy is not quadratic in the velocities: its term "
                                                     r"dq1\*m2 has degree 1"),
    (dict(kinetic_energy=m1 * sp.sqrt(dq1 ** 2 + 1)), r"kinetic_energy is not quadratic in the velocities \(not a "
                                                     r"polynomial in dq1, dq2\)"),
    (dict(outputs=[l1 * sp.cos(q1), dq2]), r"outputs\[1\] = dq2 must not depend on the velocities"),
    (dict(potential_energy=g * m1 * lc1 * sp.sin(q1) * sp.Symbol("k")),
     r"potential_energy = .* uses symbol\(s\) k that are in none of coordinates, velocities, parameters"),
    (dict(input_matrix=sp.Matrix([[1, 0, 0]])), r"input_matrix must have shape \(2, m\).*got shape \(1, 3\)"),
    (dict(input_matrix=[[1], [sp.Symbol("r")]]), r"input_matrix\[1, 0\] = r uses symbol\(s\) r"),
    (dict(viscous_friction=[m1 * q1, 0]), r"viscous_friction\[0\] = m1\*q1 must not depend on the coordinates"),
    (dict(viscous_friction=[m1]), r"viscous_friction must have one coefficient per coordinate \(2\), got 1"),
    (dict(parameters=list(PARAMS) + [q1]), r"symbol\(s\) q1 appear in more than one of coordinates"),
    (dict(parameters=[m1, m2, m1]), r"parameters repeats symbol\(s\) m1"),
    (dict(velocities=[dq1]), r"velocities must have one symbol per coordinate \(2\), got 1"),
    (dict(outputs=[]), r"outputs must be a non-empty list"),
])
def test_bad_models_fail_at_build_time_naming_the_expression(changes, message):
    with pytest.raises(ModelError, match=message):
        two_link(**changes)


def test_the_modelling_guide_example_runs():
    """docs/modelling.md's one-file machine: it builds, its design map packs theta by name, and its
    loop simulates (the plain-Python twin over the generated parts); extending.md points there."""
    import re
    from pathlib import Path

    from mechatron.problems import _REGISTRY

    root = Path(__file__).resolve().parents[1]
    assert "(modelling.md)" in (root / "docs" / "extending.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", (root / "docs" / "modelling.md").read_text(), re.S)
    namespace = {"__name__": "modelling_guide"}
    try:
        code = blocks[0].replace("cache=True", "cache=False")  # exec'd code has no file for numba's cache
        exec(compile(code, "docs/modelling.md", "exec"), namespace)
        problem = _REGISTRY["my-arm"]()
    finally:
        _REGISTRY.pop("my-arm", None)
    x = np.array([[0.3, 0.3, 400.0, 200.0, 20.0, 400.0, 200.0, 20.0]])
    theta = problem.design_map(x)
    assert theta.shape == (1, 14) and theta[0, 2] == 0.3 and theta[0, 8:].tolist() == x[0, 2:].tolist()
    settings = dataclasses.replace(problem.settings, final_time=0.5)
    run = simulate_reference(problem.closed_loop, theta[0], settings)
    assert run["status"] == COMPLETED and np.all(run["costs"] > 0)
    assert problem.closed_loop.lanes == 16


def test_the_layer_imports_no_plotting_or_cli():
    import subprocess
    import sys

    code = ("import sys, mechatron.modeling, mechatron.problems.planar_rr as rr; rr.closed_loop(); "
            "print(sorted(m for m in ('dash', 'plotly', 'flask', 'matplotlib', 'typer', 'mechatron.cli', "
            "'mechatron.plotting') if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
