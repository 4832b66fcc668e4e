"""The compiled kernels of a closed loop: the one-design kernel (``kernel``) and the lane kernel
(``lane_kernel``), built together from one template (:mod:`mechatron.simulation.kernel_template`),
rendered as a module numba caches on disk, or run in a namespace (:mod:`mechatron.simulation.cache`)."""

from __future__ import annotations

from mechatron.simulation.cache import _disk_cached_kernel, exec_kernel_template
from mechatron.simulation.loop import ClosedLoop


_KERNELS: dict = {}


def compile_closed_loop(loop: ClosedLoop):
    """The compiled, parallel one-design-at-a-time kernel of ``loop`` (cached per loop).

    The kernel's signature is ``kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol,
    record, costs, status, peak, excess, samples, peak_u, rec_y, rec_r, rec_u, rec_x)``;
    ``x0`` is (1, n_states), one initial state for every design, or (N, n_states), one per row.

    The kernel is generic in the scalar type of ``thetas``: with complex ``thetas`` (and
    ``x0``, ``costs``, ``peak_u`` of the same dtype) every decision (limits, peaks,
    divergence) is taken on real parts, so a complex-step perturbation ``theta + i h e_k``
    carries ``h d/d theta_k`` of the costs and of the peak inputs in the imaginary parts
    (:func:`simulate_batch` with complex ``thetas``). Parts used that way must be
    complex-safe themselves (real parts in their comparisons).

    ``start`` (N,) int64, the last argument, is the sample each row starts at (0: from ``x0`` with
    zeroed accumulators; later: a row the lane kernel handed off, from its state and accumulators).
    """
    return _compiled_kernels(loop)[0]


def _compiled_kernels(loop: ClosedLoop, rk4: bool = False):
    """``(kernel, lane_kernel)`` of ``loop``, compiled (see :func:`compile_closed_loop`): the lane
    kernel for RK4 (``rk4``) or Euler. The template is rendered once per integrator (its constant
    ``lane_rk4``), so that a first call compiles only the lane stages its integrator runs (RK4: four,
    Euler: one); the one-design kernel, which takes either integrator, always comes from the Euler
    module, so it compiles once. numba compiles a function at its first call only."""
    return _module_kernels(loop, False)[0], _module_kernels(loop, rk4)[1]


def _module_kernels(loop: ClosedLoop, rk4: bool):
    """``(kernel, lane_kernel)`` of the template rendered for ``loop`` and one integrator (cached)."""
    key = (loop.reference, loop.output, loop.control, loop.dynamics, loop.running_cost,
           loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs,
           loop.reference_is_time_only, loop.prepare, loop.work_size, loop.fastmath, loop.lanes, loop.lane_parts,
           loop.final_sample_cost, bool(rk4))
    if key in _KERNELS:
        return _KERNELS[key]
    cached = _disk_cached_kernel(loop, rk4)  # the template as a module numba caches on disk
    if cached is None:
        cached = exec_kernel_template(loop, rk4)  # parts that cannot be imported by name: the template run here
    _KERNELS[key] = cached
    return cached
