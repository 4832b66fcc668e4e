"""The batch entry point: :func:`simulate_batch` runs a population through the compiled kernels."""

from __future__ import annotations

import logging
from typing import Callable

import numba
import numpy as np
from numba.core import caching, event

from mechatron.simulation.loop import _HANDED_OFF, ClosedLoop, RawSimulation, SimulationSettings


def _check_thetas(thetas, settings: SimulationSettings, loop: ClosedLoop, initial_states=None):
    dtype = complex if np.iscomplexobj(thetas) else float  # complex: a complex-step evaluation
    thetas = np.ascontiguousarray(np.atleast_2d(np.asarray(thetas, dtype=dtype)))
    u_max = np.asarray(settings.input_limit, dtype=float)
    if thetas.ndim != 2 or thetas.shape[1] != loop.n_parameters:
        raise ValueError(f"theta must have shape (N, {loop.n_parameters}) (n_parameters), got {thetas.shape}")
    x0 = np.asarray(settings.initial_state, dtype=dtype)
    if x0.shape != (loop.n_states,):
        raise ValueError(f"initial_state must have {loop.n_states} entries [q, dq, int e], got {x0.shape}")
    if initial_states is None:
        x0 = x0[None, :]
    else:
        x0 = np.ascontiguousarray(np.asarray(initial_states, dtype=dtype))
        if x0.shape != (thetas.shape[0], loop.n_states):
            raise ValueError(f"initial_states must have shape (N, {loop.n_states}) = ({thetas.shape[0]}, "
                             f"{loop.n_states}), one [q, dq, int e] per design, got {x0.shape}")
    if u_max.shape != (loop.n_inputs,) or not np.all(u_max > 0):
        raise ValueError(f"input_limit must be {loop.n_inputs} positive values, got {u_max}")
    return thetas, x0, u_max


_CALLED: set = set()  # (kernel id, argument types) already compiled in this process

COMPILE_LOG = logging.getLogger("mechatron.simulation.compile")
"""Where a kernel's compilation (a cache miss) is announced, at INFO, when no notice hook is set."""

_LOOP_NAMES: dict = {}  # ClosedLoop -> the name its compile notice uses (name_closed_loop)
_notice: list = [None]  # the hook set by set_compile_notice


def name_closed_loop(loop: ClosedLoop, name: str) -> None:
    """Call ``loop``'s kernel ``name`` in its compile notice (e.g. the problem's registered name)."""
    _LOOP_NAMES[loop] = str(name)


def set_compile_notice(hook: Callable[[str], None] | None) -> Callable[[str], None] | None:
    """Have ``hook(message)`` called (instead of :data:`COMPILE_LOG`) when a kernel is about to be
    compiled rather than loaded from numba's cache; None: back to the log. Returns the previous hook.
    The command line sets one that prints on stderr; the numerical core never prints itself."""
    previous, _notice[0] = _notice[0], hook
    return previous


class _CompileNotice(event.Listener):
    """Announces, once, the start of ``kernel``'s compilation (numba's ``numba:compile`` event fires
    only on a cache miss: a kernel loaded from the disk cache stays silent)."""

    def __init__(self, kernel, loop: ClosedLoop | None, what: str, named: bool = True):
        self.kernel, self.loop, self.what, self.named, self.done = kernel, loop, what, named, False

    def on_start(self, event) -> None:
        if self.done or event.data.get("dispatcher") is not self.kernel:
            return
        self.done = True
        try:
            name = _LOOP_NAMES.get(self.loop, "closed-loop") + " " if self.named else ""
        except TypeError:  # a loop whose parts cannot be hashed
            name = "closed-loop "
        cached = not isinstance(getattr(self.kernel, "_cache", None), caching.NullCache)
        message = (f"compiling the {name}{self.what} ... (first use, " +
                   ("cached afterwards)" if cached else "not cached on disk: MECHATRON_CACHE_DIR is off)"))
        hook = _notice[0]
        if hook is None:
            COMPILE_LOG.info(message)
        else:
            hook(message)

    def on_end(self, event) -> None:
        pass


def _call_kernel(kernel, loop: ClosedLoop | None, thetas, *args, lanes: bool = False, what: str | None = None) -> None:
    """``kernel(thetas, *args)``; its first call per dtype compiles it (or loads it from the disk
    cache): a compile is announced (:func:`set_compile_notice`; "the NAME kernel", "the NAME lane
    kernel" or "the NAME complex-step kernel"; with ``what``: "the WHAT", for a kernel of no closed
    loop, such as the five-bar's sensitivities), and numba's
    ``NumbaIRAssumptionWarning`` about our generated code is silenced there, only around that
    compile (users' own numba code keeps its warnings)."""
    key = (id(kernel),) + tuple((a.dtype.str, a.ndim, a.flags.c_contiguous) if isinstance(a, np.ndarray)
                                else type(a) for a in (thetas,) + args)
    if key in _CALLED:
        kernel(thetas, *args)
        return
    import warnings

    named = what is None  # a kernel of a closed loop: "the NAME ... kernel"; else "the WHAT"
    what = what or ("complex-step " if np.iscomplexobj(thetas) else "") + ("lane kernel" if lanes else "kernel")
    with warnings.catch_warnings(), event.install_listener("numba:compile", _CompileNotice(kernel, loop, what, named)):
        warnings.filterwarnings("ignore", category=numba.core.errors.NumbaIRAssumptionWarning)
        kernel(thetas, *args)
    _CALLED.add(key)


def simulate_batch(loop: ClosedLoop, thetas, settings: SimulationSettings, record: bool = False,
                   initial_states=None) -> RawSimulation:
    """Simulate every design of ``thetas`` (N, n_theta) with the compiled kernel.

    ``initial_states`` (N, n_states), if given, starts row n from ``initial_states[n]``
    instead of ``settings.initial_state``.

    Complex ``thetas`` run the complex-step kernel (see :func:`compile_closed_loop`): then
    ``costs``, ``peak_value`` and the recorded arrays are complex too.
    """
    thetas, x0, u_max = _check_thetas(thetas, settings, loop, initial_states)
    n, n_samples = thetas.shape[0], settings.n_steps + 1
    import mechatron.simulation as simulation  # the package's name: the seam tools and tests replace

    kernel, lane_kernel = simulation._compiled_kernels(loop, settings.integrator == "rk4")
    shape_t = (n, n_samples) if record else (1, 1)
    dtype = thetas.dtype
    out = RawSimulation(
        status=np.empty(n, dtype=np.int64),
        costs=np.empty((n, loop.n_costs), dtype=dtype),
        peak_input=np.empty((n, loop.n_inputs)),
        input_excess=np.empty((n, loop.n_inputs)),
        samples=np.empty(n, dtype=np.int64),
        peak_value=np.empty((n, loop.n_inputs), dtype=dtype),
        output=np.full(shape_t + (loop.n_outputs,), np.nan, dtype=dtype),
        reference=np.full(shape_t + (loop.n_outputs,), np.nan, dtype=dtype),
        input=np.full(shape_t + (loop.n_inputs,), np.nan, dtype=dtype),
        state=np.full(shape_t + (loop.n_states,), np.nan, dtype=dtype),
    )
    args = (settings.dt, settings.n_steps, settings.integrator == "rk4", u_max, settings.divergence_limit)
    rows, start = np.arange(n), np.zeros(n, dtype=np.int64)
    if loop.lanes and not record and dtype == float and n > 0:
        # the lane kernel first; rows it hands off go on in the one-design kernel from where they left
        x0 = np.array(np.broadcast_to(x0, (n, loop.n_states)))  # a copy: handed-off states are written here
        _call_kernel(lane_kernel, loop, thetas, x0, *args, float(loop.lane_limit), out.costs, out.status, out.peak_input,
                    out.input_excess, out.samples, out.peak_value, numba.get_num_threads(), lanes=True)
        rows = np.flatnonzero(out.status == _HANDED_OFF)
        start = out.samples[rows].copy()
        if rows.size == 0:
            return _without_records(out, record)
        part = RawSimulation(status=out.status[rows], costs=out.costs[rows], peak_input=out.peak_input[rows],
                             input_excess=out.input_excess[rows], samples=out.samples[rows],
                             peak_value=out.peak_value[rows])
        _call_kernel(kernel, loop, thetas[rows], x0[rows], *args, False, part.costs, part.status, part.peak_input, part.input_excess,
               part.samples, part.peak_value, out.output, out.reference, out.input, out.state, start)
        for name in ("status", "costs", "peak_input", "input_excess", "samples", "peak_value"):
            getattr(out, name)[rows] = getattr(part, name)
        return _without_records(out, record)
    _call_kernel(kernel, loop, thetas, x0, *args, record, out.costs, out.status, out.peak_input,
           out.input_excess, out.samples, out.peak_value, out.output, out.reference, out.input, out.state, start)
    return _without_records(out, record)


def _without_records(out: RawSimulation, record: bool) -> RawSimulation:
    if not record:
        out.output = out.reference = out.input = out.state = None
    return out
