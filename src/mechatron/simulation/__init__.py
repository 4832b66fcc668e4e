"""Batched closed-loop simulation: one compiled kernel for a whole population.

A closed loop is assembled from five parts, each a numba function over one design's
flat parameter vector ``theta`` (the plant's physical parameters followed by the
controller's gains):

=============  ============================================  ===========================
part           signature                                     writes
=============  ============================================  ===========================
reference      ``(theta, t, r, dr) -> bool``                 desired output, its rate
output         ``(theta, q, dq, y, dy, Jy) -> bool``         output, its rate, Jacobian
control        ``(theta, e, de, ie, Jy, u) -> None``         actuator inputs
dynamics       ``(theta, q, dq, u, ddq) -> bool``            joint accelerations
running_cost   ``(theta, t, q, dq, e, u, cost) -> None``     cost integrands (n_costs,)
=============  ============================================  ===========================

The reference must depend on ``(theta, t)`` alone (not on the state): the kernel reuses
its value where two evaluations fall at the same time (RK4's two mid-step stages; a step's
end and the next step's start). A loop declaring ``reference_is_time_only`` (a reference
that ignores ``theta``) has it tabulated once per batch at every sample time (and, for
RK4, every mid-step time) and shared by all rows. An optional ``prepare(theta, work)``
part writes a per-design work vector (n_work,) once, before the first step; ``output``,
``dynamics`` and ``running_cost`` then receive ``work`` in place of ``theta``
(state-independent terms computed once per design; ``output`` may leave state-dependent
terms there for ``dynamics``, which the simulator always calls next at the same state, and
both for ``running_cost``, which it calls at ``t_i`` right after them at ``x(t_i)``). Without
``prepare`` they receive a copy of ``theta``. A part returning False stops that design's
simulation (a *failed* evaluation). The
state is ``x = [q, dq, int e]`` (n_joints, n_joints, n_outputs). At each of the
``n_steps + 1`` samples ``t_i = i dt`` the simulator evaluates the loop, checks the
input limits ``|u_j(t_i)| <= u_max_j``, and (for ``i < n_steps``) adds
``cost(t_i) dt`` to the cost integrals (left Riemann sum, as the explicit Euler scheme
implies) before stepping with explicit Euler or classical RK4; a loop declaring
``final_sample_cost`` adds ``cost(t_n) dt`` too (``n + 1`` samples, a loop "for k = 0 to n"
such as seed 001's Fig. 4). A state component that
is non-finite or reaches ``divergence_limit`` (seed 000's ``Tol_Max = 1e100``) is a
failure too.

:func:`compile_closed_loop` builds the parallel kernel for a :class:`ClosedLoop`;
:func:`simulate_reference` is the slow, plain-Python twin the tests hold it against.

A loop with ``lanes > 0`` and :class:`LaneParts` also has a *lane kernel*: each thread steps that
many designs together, their variables in one flat buffer laid out as a structure of arrays
(:class:`LaneLayout`), so that the compiler turns the loop over the lanes into vector
instructions; a lane whose design ends takes the next one. A design whose state leaves
``lane_limit`` is handed to the one-design kernel, which goes on from that sample.
"""

from mechatron.simulation.loop import (COMPLETED, DIVERGED, DYNAMICS_FAILED, FAILURE_NAMES,  # noqa: F401
                                       INTEGRATORS, INVALID_DESIGN, MAX_LANES, NONPHYSICAL, OUTPUT_FAILED,
                                       REFERENCE_FAILED, _HANDED_OFF, ClosedLoop, LaneLayout, LaneParts,
                                       RawSimulation, SimulationSettings, copy_parameters, lane_layout,
                                       no_lane_reference, relative_excess)
from mechatron.simulation.cache import (CACHE_ENV, _disk_cached_kernel, _import_name,  # noqa: F401
                                        _kernel_module_source, _source_files, kernel_cache_dir)
from mechatron.simulation.kernels import _KERNELS, _compiled_kernels, compile_closed_loop  # noqa: F401
from mechatron.simulation.batch import (COMPILE_LOG, _CALLED, _call_kernel, _check_thetas, name_closed_loop,  # noqa: F401
                                        set_compile_notice, simulate_batch)
from mechatron.simulation.reference import simulate_reference  # noqa: F401
from mechatron.simulation.costs import tracking_and_effort_cost, tracking_and_effort_cost_lanes  # noqa: F401
