"""The clear reference: :func:`simulate_reference`, the slow plain-Python twin of the kernels."""

from __future__ import annotations

import numpy as np

from mechatron.simulation.loop import (COMPLETED, DIVERGED, DYNAMICS_FAILED, INVALID_DESIGN,  # noqa: F401
                                       OUTPUT_FAILED, REFERENCE_FAILED, ClosedLoop, SimulationSettings)


def simulate_reference(loop: ClosedLoop, theta, settings: SimulationSettings, initial_state=None) -> dict:
    """Slow, plain-Python simulation of one design ``theta`` (n_theta,) from ``initial_state``
    (n_states,; default ``settings.initial_state``).

    ``loop``'s parts may be any Python callables with the part signatures (the clear
    numpy versions, or the numba ones called from Python); ``prepare``, if any, runs once
    and ``output``/``dynamics``/``running_cost`` receive its work vector, as in the kernel. Returns a dict with
    ``status, costs, peak_input, input_excess, samples`` and the recorded
    ``output, reference, input, state`` (samples, ...) arrays.
    """
    theta = np.asarray(theta, dtype=float)
    x = np.asarray(settings.initial_state if initial_state is None else initial_state, dtype=float).copy()
    u_max = np.asarray(settings.input_limit, dtype=float)
    nq, ny, nu = loop.n_joints, loop.n_outputs, loop.n_inputs
    dt, n_steps = settings.dt, settings.n_steps
    work = theta.copy()
    if loop.prepare is not None:
        work = np.zeros(loop.n_work)
        loop.prepare(theta, work)

    def evaluate(t, state):
        """Closed-loop derivative at (t, state): returns (code, dx, e, u, y, r)."""
        q, dq, ie = state[:nq], state[nq : 2 * nq], state[2 * nq :]
        r, dr, y, dy = np.zeros(ny), np.zeros(ny), np.zeros(ny), np.zeros(ny)
        Jy, u, ddq = np.zeros((ny, nq)), np.zeros(nu), np.zeros(nq)
        if not loop.reference(theta, t, r, dr):
            return REFERENCE_FAILED, None, None, None, None, None
        if not loop.output(work, q, dq, y, dy, Jy):
            return OUTPUT_FAILED, None, None, None, None, None
        e, de = r - y, dr - dy
        loop.control(theta, e, de, ie, Jy, u)
        if not np.all(np.isfinite(u)):
            return DIVERGED, None, None, None, None, None
        if not loop.dynamics(work, q, dq, u, ddq):
            return DYNAMICS_FAILED, None, None, None, None, None
        return COMPLETED, np.concatenate([dq, ddq, e]), e, u, y, r

    result = dict(status=COMPLETED, costs=np.zeros(loop.n_costs), peak_input=np.zeros(nu),
                  input_excess=np.zeros(nu), samples=0, output=[], reference=[], input=[], state=[])
    if not np.all(np.isfinite(theta)):
        result["status"] = INVALID_DESIGN
    for i in range(n_steps + 1):
        if result["status"] != COMPLETED:
            break
        t = i * dt
        code, dx, e, u, y, r = evaluate(t, x)
        if code != COMPLETED:
            result["status"] = code
            break
        result["peak_input"] = np.maximum(result["peak_input"], np.abs(u))
        result["input_excess"] += np.maximum(0.0, np.abs(u) - u_max) / u_max
        for name, value in (("output", y), ("reference", r), ("input", u), ("state", x.copy())):
            result[name].append(value)
        result["samples"] = i + 1
        if i == n_steps and not loop.final_sample_cost:
            break
        cost = np.zeros(loop.n_costs)
        loop.running_cost(work, t, x[:nq], x[nq : 2 * nq], e, u, cost)
        result["costs"] = result["costs"] + cost * dt
        if not np.all(np.isfinite(result["costs"])):
            result["status"] = DIVERGED
            break
        if i == n_steps:
            break
        if settings.integrator == "euler":
            x = x + dt * dx
        else:
            k1 = dx
            code2, k2, *_ = evaluate(t + dt / 2, x + dt / 2 * k1)
            code3, k3, *_ = (code2, None) if code2 else evaluate(t + dt / 2, x + dt / 2 * k2)
            code4, k4, *_ = (code3, None) if code3 else evaluate(t + dt, x + dt * k3)
            if code2 or code3 or code4:
                result["status"] = code2 or code3 or code4
                break
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        if not np.all(np.abs(x) < settings.divergence_limit):
            result["status"] = DIVERGED
    for name in ("output", "reference", "input", "state"):
        result[name] = np.array(result[name])
    return result
