"""The 3-DOF serial-parallel arm rebuilt from its Lagrangian (``kernel="generated"``) against the
hand-written plant and kernel (issue 18, point 2)."""

from __future__ import annotations

import numpy as np
import pytest

from mechatron.plants import serial_parallel_3dof as plant
from mechatron.problems import get_problem


@pytest.fixture(scope="module")
def generated():
    from mechatron.plants.serial_parallel_3dof_model import model

    return model()


def random_thetas(rng, n):
    """(n, 44) random positive physical parameters (angles in [-pi, pi]) and gains."""
    mass, lc, inertia = rng.uniform(0.1, 2, (n, 5)), rng.uniform(0.01, 0.3, (n, 5)), rng.uniform(1e-4, 0.05, (n, 5))
    angle, length = rng.uniform(-np.pi, np.pi, (n, 5)), rng.uniform(0.1, 0.5, (n, 5))
    return plant.pack_theta(mass, lc, angle, inertia, length, rng.uniform(0, 100, (n, 9)))


def test_mass_matrix_coriolis_gravity_equal_the_hand_written_plant(generated):
    rng = np.random.default_rng(0)
    parts = generated.generated(9)
    for theta in random_thetas(rng, 100):
        params = plant.parameters_from_theta(theta)
        q, dq, u = rng.uniform(-np.pi, np.pi, 3), rng.uniform(-3, 3, 3), rng.uniform(-10, 10, 3)
        M = plant.mass_matrix(params, q)
        bias = plant.coriolis_matrix(params, q, dq) @ dq + plant.gravity_vector(params, q)
        np.testing.assert_allclose(generated.mass_matrix(theta, q), M, rtol=1e-12, atol=1e-12 * np.abs(M).max())
        np.testing.assert_allclose(generated.bias_forces(theta, q, dq), bias, rtol=1e-12,
                                   atol=1e-12 * np.abs(bias).max())
        # the generated parts (prepare, output, dynamics) against the hand-written v3 kernel parts
        work, work_v3 = np.zeros(parts.N_WORK), np.zeros(plant.N_WORK)
        parts.prepare(theta, work)
        plant.prepare_kernel(theta, work_v3)
        out = [np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros(3)]
        ref = [np.zeros(3), np.zeros(3), np.zeros((3, 3)), np.zeros(3)]
        assert parts.output(work, q, dq, *out[:3]) and plant.output_kernel_v3(work_v3, q, dq, *ref[:3])
        ok = parts.dynamics(work, q, dq, u, out[3])
        ok_v3 = plant.dynamics_kernel_v3(work_v3, q, dq, u, ref[3])
        assert ok == ok_v3
        for a, b in zip(out, ref):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(b).max()))


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_costs_peaks_and_statuses_equal_the_default_kernel(integrator, problem, moderate_design):
    """200 designs about a moderate one (gains and geometry spread) on both kernels."""
    rng = np.random.default_rng(1)
    X = np.repeat(moderate_design[None], 200, axis=0)
    X[:, 55:] *= rng.uniform(0.5, 2.0, (200, 9))
    X[:, 5:25] *= rng.uniform(0.8, 1.2, (200, 20))
    hand = get_problem("serial-parallel-3dof", integrator=integrator, final_time=2.0)
    gen = get_problem("serial-parallel-3dof", integrator=integrator, final_time=2.0, kernel="generated")
    assert gen.describe()["kernel"] == "generated" and gen.closed_loop.lanes == 16
    a, b = gen.simulate(X), hand.simulate(X)
    np.testing.assert_array_equal(a.status, b.status)
    np.testing.assert_array_equal(a.failure, b.failure)
    done = a.status != "failed"
    assert done.sum() >= 150
    np.testing.assert_allclose(a.objectives[done], b.objectives[done], rtol=1e-10)
    np.testing.assert_allclose(a.max_abs_torque[done], b.max_abs_torque[done], rtol=1e-10)
