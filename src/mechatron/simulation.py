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
implies) before stepping with explicit Euler or classical RK4. A state component that
is non-finite or reaches ``divergence_limit`` (seed 000's ``Tol_Max = 1e100``) is a
failure too.

:func:`compile_closed_loop` builds the parallel kernel for a :class:`ClosedLoop`;
:func:`simulate_reference` is the slow, plain-Python twin the tests hold it against.
"""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numba
import numpy as np

# Per-design outcome codes written by the kernel.
COMPLETED = 0
DIVERGED = 1
DYNAMICS_FAILED = 2  # e.g. singular mass matrix
OUTPUT_FAILED = 3  # e.g. kinematic singularity
REFERENCE_FAILED = 4  # e.g. reference out of reach (assembly failure)
INVALID_DESIGN = 5  # non-finite parameters
NONPHYSICAL = 6  # e.g. a link of non-positive mass: not simulated (set by the problem layer)
FAILURE_NAMES = {
    COMPLETED: "",
    DIVERGED: "diverged",
    DYNAMICS_FAILED: "dynamics-singular",
    OUTPUT_FAILED: "kinematic-singularity",
    REFERENCE_FAILED: "reference-unreachable",
    INVALID_DESIGN: "invalid-design",
    NONPHYSICAL: "non-physical-geometry",
}
INTEGRATORS = ("euler", "rk4")


@dataclass(frozen=True)
class ClosedLoop:
    """The parts of a closed loop and its dimensions (see the module docstring).

    ``n_parameters`` is the width of ``theta`` the parts read (plant parameters, then
    the controller's gains last); the simulator refuses other widths.
    ``reference_is_time_only``: the reference ignores ``theta`` (tabulated once per batch).
    ``prepare``: optional ``prepare(theta, work) -> None`` writing ``work`` (n_work,), which
    ``output``, ``dynamics`` and ``running_cost`` then receive in place of ``theta``.
    ``fastmath``: numba float flags of the kernel and of the parts it inlines (empty: strict
    IEEE); ``nnan`` and ``ninf`` are refused, as they would hide NaN and inf from the checks,
    and ``reassoc``, which can fold an overflowing product into a finite one.
    """

    reference: Callable
    output: Callable
    control: Callable
    dynamics: Callable
    running_cost: Callable
    n_joints: int
    n_outputs: int
    n_inputs: int
    n_costs: int
    n_parameters: int
    reference_is_time_only: bool = False
    prepare: Callable | None = None
    n_work: int = 0
    fastmath: frozenset = frozenset()

    def __post_init__(self) -> None:
        allowed = {"contract", "arcp", "nsz", "afn"}
        if not set(self.fastmath) <= allowed:
            raise ValueError(f"fastmath flags must be among {sorted(allowed)} (no nnan/ninf: they would hide "
                             f"NaN and inf from the failure checks; no reassoc: it can fold away an overflow), "
                             f"got {sorted(self.fastmath)}")
        object.__setattr__(self, "fastmath", frozenset(self.fastmath))
        if self.prepare is None and self.n_work != 0:
            raise ValueError(f"n_work must be 0 without a prepare part, got {self.n_work!r}")
        if self.prepare is not None and not (isinstance(self.n_work, int) and self.n_work >= 1):
            raise ValueError(f"n_work must be an integer >= 1 with a prepare part, got {self.n_work!r}")

    @property
    def work_size(self) -> int:
        """Width of the vector ``output`` and ``dynamics`` receive (n_work, or n_parameters)."""
        return self.n_work if self.prepare is not None else self.n_parameters

    @property
    def n_states(self) -> int:
        return 2 * self.n_joints + self.n_outputs


@dataclass(frozen=True)
class SimulationSettings:
    """Time grid, integrator, initial state and limits of a simulation.

    Attributes
    ----------
    initial_state : (n_states,) ``[q, dq, int e]`` at t = 0
    input_limit : (n_inputs,) actuator limits u_max (N m)
    dt : step (s); final_time : horizon (s); the grid has ``round(final_time / dt) + 1`` samples
    integrator : "euler" or "rk4"
    divergence_limit : a state component reaching it is a failure
    """

    initial_state: tuple
    input_limit: tuple
    dt: float = 0.005
    final_time: float = 10.0
    integrator: str = "euler"
    divergence_limit: float = 1e100

    def __post_init__(self) -> None:
        if self.integrator not in INTEGRATORS:
            raise ValueError(f"integrator must be one of {INTEGRATORS}, got {self.integrator!r}")
        if not (np.isfinite(self.dt) and self.dt > 0):
            raise ValueError(f"dt must be a positive number of seconds, got {self.dt!r}")
        if not (np.isfinite(self.final_time) and self.final_time >= self.dt):
            raise ValueError(f"final_time must be >= dt ({self.dt}), got {self.final_time!r}")
        steps = self.final_time / self.dt
        if abs(steps - round(steps)) > 1e-9 * max(1.0, steps):
            raise ValueError(f"final_time ({self.final_time} s) must be a whole number of steps dt ({self.dt} s)")
        if not self.divergence_limit > 0:
            raise ValueError(f"divergence_limit must be > 0, got {self.divergence_limit!r}")

    @property
    def n_steps(self) -> int:
        return int(round(self.final_time / self.dt))

    @property
    def time(self) -> np.ndarray:
        """Sample times (n_steps + 1,), s."""
        return np.arange(self.n_steps + 1) * self.dt


@dataclass
class RawSimulation:
    """Per-design kernel outputs (arrays with the batch axis first).

    status (N,) outcome code; costs (N, n_costs) cost integrals; peak_input (N, n_inputs)
    max |u_j| over the samples; peak_value (N, n_inputs) the signed u_j at that sample;
    input_excess (N, n_inputs) sum over samples of max(0, |u_j| - u_max_j) / u_max_j;
    samples (N,) samples completed; and with
    ``record``: output/reference (N, T, n_outputs), input (N, T, n_inputs), state (N, T, n_states).
    """

    status: np.ndarray
    costs: np.ndarray
    peak_input: np.ndarray
    input_excess: np.ndarray
    samples: np.ndarray
    peak_value: np.ndarray | None = None
    output: np.ndarray | None = None
    reference: np.ndarray | None = None
    input: np.ndarray | None = None
    state: np.ndarray | None = None


_KERNELS: dict = {}


def compile_closed_loop(loop: ClosedLoop):
    """The compiled, parallel kernel of ``loop`` (cached per loop).

    The kernel's signature is ``kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol,
    record, costs, status, peak, excess, samples, peak_u, rec_y, rec_r, rec_u, rec_x)``;
    ``x0`` is (1, n_states), one initial state for every design, or (N, n_states), one per row.

    The kernel is generic in the scalar type of ``thetas``: with complex ``thetas`` (and
    ``x0``, ``costs``, ``peak_u`` of the same dtype) every decision (limits, peaks,
    divergence) is taken on real parts, so a complex-step perturbation ``theta + i h e_k``
    carries ``h d/d theta_k`` of the costs and of the peak inputs in the imaginary parts
    (:func:`simulate_batch` with complex ``thetas``). Parts used that way must be
    complex-safe themselves (real parts in their comparisons).
    """
    key = (loop.reference, loop.output, loop.control, loop.dynamics, loop.running_cost,
           loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs,
           loop.reference_is_time_only, loop.prepare, loop.work_size, loop.fastmath)
    if key in _KERNELS:
        return _KERNELS[key]
    reference, output, control = loop.reference, loop.output, loop.control
    dynamics, running_cost = loop.dynamics, loop.running_cost
    prepare = loop.prepare if loop.prepare is not None else copy_parameters
    time_only, nw = bool(loop.reference_is_time_only), loop.work_size
    fastmath = set(loop.fastmath) or False
    nq, ny, nu, nc = loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs
    nx = 2 * nq + ny
    cached = _disk_cached_kernel(loop)  # the same source, compiled from a module numba caches on disk
    if cached is not None:
        _KERNELS[key] = cached
        return cached

    @numba.njit(inline="always", fastmath=fastmath)
    def fetch_reference(theta, t, row, r, dr, ref_t, tab_r, tab_dr, tab_ok):
        # r, dr at time t: row ``row`` of the batch's table (a time-only reference), else
        # evaluated, reusing the held value where t repeats (RK4's two mid-step stages)
        if time_only:
            if not tab_ok[row]:
                return False
            for k in range(ny):
                r[k] = tab_r[row, k]
                dr[k] = tab_dr[row, k]
            return True
        if t != ref_t[0]:
            if not reference(theta, t, r, dr):
                return False
            ref_t[0] = t
        return True

    @numba.njit(inline="always", fastmath=fastmath)
    def derivative(theta, work, x, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u, ddq):
        for i in range(nq):  # the parts get whole arrays, not views of x (no view per call)
            q[i] = x[i]
            dq[i] = x[nq + i]
        for i in range(ny):
            ie[i] = x[2 * nq + i]
        if not output(work, q, dq, y, dy, Jy):
            return OUTPUT_FAILED
        for i in range(ny):
            e[i] = r[i] - y[i]
            de[i] = dr[i] - dy[i]
        control(theta, e, de, ie, Jy, u)
        for j in range(nu):
            if not np.isfinite(u[j]):
                return DIVERGED
        if not dynamics(work, q, dq, u, ddq):
            return DYNAMICS_FAILED
        for i in range(nq):
            dx[i] = dq[i]
            dx[nq + i] = ddq[i]
        for i in range(ny):
            dx[2 * nq + i] = e[i]
        return COMPLETED

    @numba.njit(parallel=True, fastmath=fastmath)
    def kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol, record,
               costs, status, peak, excess, samples, peak_u, rec_y, rec_r, rec_u, rec_x):
        # a time-only reference, tabulated once for the batch: row sub*i at t_i, sub*i + 1 at t_i + dt/2
        sub = 2 if use_rk4 else 1
        n_rows = sub * n_steps + 1 if time_only else 1
        tab_r = np.zeros((n_rows, ny), dtype=thetas.dtype)
        tab_dr = np.zeros((n_rows, ny), dtype=thetas.dtype)
        tab_ok = np.zeros(n_rows, dtype=np.bool_)
        if time_only and thetas.shape[0] > 0:
            r0, dr0 = np.zeros(ny, dtype=thetas.dtype), np.zeros(ny, dtype=thetas.dtype)
            for row in range(n_rows):
                t = (row // sub) * dt + (0.5 * dt if row % sub == 1 else 0.0)
                tab_ok[row] = reference(thetas[0], t, r0, dr0)
                for k in range(ny):
                    tab_r[row, k] = r0[k]
                    tab_dr[row, k] = dr0[k]
        for n in numba.prange(thetas.shape[0]):
            theta = thetas[n]
            real = theta.dtype
            x = (x0[n] if x0.shape[0] > 1 else x0[0]).copy()  # one start for all rows, or one per row
            dx = np.empty(nx, dtype=real)
            k_sum = np.empty(nx, dtype=real)
            x_stage = np.empty(nx, dtype=real)
            r, dr = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
            ref_t = np.full(1, np.nan)  # time of the reference held in r, dr
            y, dy = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
            Jy = np.empty((ny, nq), dtype=real)
            e, de = np.empty(ny, dtype=real), np.empty(ny, dtype=real)
            u, u_stage = np.empty(nu, dtype=real), np.empty(nu, dtype=real)
            ddq = np.empty(nq, dtype=real)
            cost = np.empty(nc, dtype=real)
            work = np.zeros(nw, dtype=real)
            q, dq, ie = np.empty(nq, dtype=real), np.empty(nq, dtype=real), np.empty(ny, dtype=real)
            for c in range(nc):
                costs[n, c] = 0.0
            for j in range(nu):
                peak[n, j] = 0.0
                peak_u[n, j] = 0.0
                excess[n, j] = 0.0
            code = COMPLETED
            for p in range(theta.size):
                if not np.isfinite(theta[p]):
                    code = INVALID_DESIGN
            if code == COMPLETED:
                prepare(theta, work)  # once per design
            done = 0
            i = 0
            while code == COMPLETED and i <= n_steps:
                t = i * dt
                if not fetch_reference(theta, t, sub * i, r, dr, ref_t, tab_r, tab_dr, tab_ok):
                    code = REFERENCE_FAILED
                    break
                code = derivative(theta, work, x, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u, ddq)
                if code != COMPLETED:
                    break
                for j in range(nu):
                    a = abs(u[j].real)
                    if a > peak[n, j]:
                        peak[n, j] = a
                        peak_u[n, j] = u[j]
                    if a > u_max[j]:
                        excess[n, j] += (a - u_max[j]) / u_max[j]
                if record:
                    for k in range(ny):
                        rec_y[n, i, k] = y[k]
                        rec_r[n, i, k] = r[k]
                    for k in range(nu):
                        rec_u[n, i, k] = u[k]
                    for k in range(nx):
                        rec_x[n, i, k] = x[k]
                done = i + 1
                if i == n_steps:
                    break
                running_cost(work, t, q, dq, e, u, cost)  # q, dq still hold x (stage 1 at t_i)
                for c in range(nc):
                    costs[n, c] += cost[c] * dt
                    if not np.isfinite(costs[n, c]):
                        code = DIVERGED
                if code != COMPLETED:
                    break
                if use_rk4:
                    # classical RK4: k1 = dx (already evaluated at t_i)
                    for k in range(nx):
                        k_sum[k] = dx[k]
                        x_stage[k] = x[k] + 0.5 * dt * dx[k]
                    for stage in range(3):
                        h = 0.5 * dt if stage < 2 else dt
                        row = sub * i + 1 if stage < 2 else sub * (i + 1)
                        if not fetch_reference(theta, t + h, row, r, dr, ref_t, tab_r, tab_dr, tab_ok):
                            code = REFERENCE_FAILED
                            break
                        code = derivative(theta, work, x_stage, q, dq, ie, dx, r, dr, y, dy, Jy, e, de, u_stage, ddq)
                        if code != COMPLETED:
                            break
                        w = 2.0 if stage < 2 else 1.0
                        step_next = 0.5 * dt if stage == 0 else dt
                        for k in range(nx):
                            k_sum[k] += w * dx[k]
                            x_stage[k] = x[k] + step_next * dx[k]
                    if code != COMPLETED:
                        break
                    for k in range(nx):
                        x[k] += dt / 6.0 * k_sum[k]
                else:
                    for k in range(nx):
                        x[k] += dt * dx[k]
                for k in range(nx):
                    if not (abs(x[k].real) < tol):  # also catches NaN
                        code = DIVERGED
                i += 1
            status[n] = code
            samples[n] = done

    _KERNELS[key] = kernel
    return kernel


@numba.njit(cache=True, inline="always")
def copy_parameters(theta, work):
    """The default ``prepare``: ``work = theta`` (n_parameters,)."""
    for p in range(theta.size):
        work[p] = theta[p]


# -- the kernel cache on disk ----------------------------------------------------------------
CACHE_ENV = "MECHATRON_CACHE_DIR"
"""Environment variable naming the kernel cache directory (``none``: no disk cache)."""

_KERNEL_BEGIN = '    @numba.njit(inline="always", fastmath=fastmath)\n    def fetch_reference('
_KERNEL_END = "    _KERNELS[key] = kernel\n    return kernel\n"


def kernel_cache_dir() -> Path | None:
    """Where generated kernel modules and numba's cache of them live: ``$MECHATRON_CACHE_DIR``,
    else ``$XDG_CACHE_HOME/mechatron`` (``~/.cache/mechatron``); None if set to ``none``."""
    value = os.environ.get(CACHE_ENV)
    if value is not None:
        return None if value.strip().lower() in ("", "none", "off", "0") else Path(value)
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "mechatron"


def _import_name(part) -> tuple[str, str] | None:
    """``(module, name)`` a numba part can be imported by, or None (a closure, ``__main__``, ...)."""
    func = getattr(part, "py_func", None)
    if func is None:
        return None
    module = sys.modules.get(func.__module__)
    name = func.__qualname__
    if module is None or func.__module__ == "__main__" or "<" in name or "." in name or \
            not getattr(module, "__file__", None) or getattr(module, name, None) is not part:
        return None
    return func.__module__, name


def _source_files(parts) -> list[str]:
    """Files whose code the kernel compiles: the parts' modules and those of the numba functions
    they call (followed through module globals), sorted."""
    files, seen, todo = set(), set(), list(parts)
    while todo:
        part = todo.pop()
        func = getattr(part, "py_func", None)
        if func is None or id(func) in seen:
            continue
        seen.add(id(func))
        module = sys.modules.get(func.__module__)
        if module is not None and getattr(module, "__file__", None):
            files.add(os.path.abspath(module.__file__))
        for name in func.__code__.co_names:
            value = func.__globals__.get(name)
            if isinstance(value, numba.core.registry.CPUDispatcher):
                todo.append(value)
    return sorted(files)


def _kernel_module_source(loop: ClosedLoop) -> tuple[str, str] | None:
    """``(digest, source)`` of the generated kernel module of ``loop``, or None if a part cannot be
    imported by name. The digest covers the kernel's source, the files of the parts (and of what
    they call), the dimensions and the numba version."""
    roles = ("reference", "output", "control", "dynamics", "running_cost", "prepare")
    parts = {role: getattr(loop, role) for role in roles}
    parts["prepare"] = parts["prepare"] if parts["prepare"] is not None else copy_parameters
    names = {role: _import_name(part) for role, part in parts.items()}
    if any(v is None for v in names.values()):
        return None
    text = inspect.getsource(compile_closed_loop)
    body = text[text.index(_KERNEL_BEGIN): text.index(_KERNEL_END)]
    body = textwrap.dedent(body).replace('@numba.njit(inline="always"', '@numba.njit(cache=True, inline="always"')
    body = body.replace("@numba.njit(parallel=True", "@numba.njit(cache=True, parallel=True")
    header = ["# Generated by mechatron.simulation.compile_closed_loop; numba caches it (cache=True).",
              "import numba", "import numpy as np", "",
              "from mechatron.simulation import (COMPLETED, DIVERGED, DYNAMICS_FAILED, INVALID_DESIGN, "
              "OUTPUT_FAILED, REFERENCE_FAILED)"]
    header += [f"from {module} import {name} as {role}" for role, (module, name) in names.items()]
    nq, ny, nu, nc = loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs
    header += ["", f"nq, ny, nu, nc, nx = {nq}, {ny}, {nu}, {nc}, {2 * nq + ny}",
               f"time_only, nw = {bool(loop.reference_is_time_only)}, {loop.work_size}",
               f"fastmath = {sorted(loop.fastmath) or False}".replace("[", "{").replace("]", "}"), "", ""]
    source = "\n".join(header) + body
    digest = hashlib.sha256()
    for path in [os.path.abspath(__file__)] + _source_files(list(parts.values())):
        digest.update(path.encode() + b"\0" + Path(path).read_bytes() + b"\0")
    digest.update(f"{numba.__version__}\0{source}".encode())
    return digest.hexdigest()[:20], source


def _disk_cached_kernel(loop: ClosedLoop):
    """The kernel compiled from a generated module under :func:`kernel_cache_dir` (so numba's
    cache on disk serves the next process), or None where that cannot be (no cache directory,
    parts not importable by name, an unwritable directory)."""
    directory = kernel_cache_dir()
    generated = _kernel_module_source(loop) if directory is not None else None
    if generated is None:
        return None
    digest, source = generated
    name = f"mechatron_kernel_{digest}"
    path = directory / "kernels" / f"{name}.py"
    try:
        if not path.exists() or path.read_text() != source:
            from mechatron.io import write_bytes_atomic

            path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(path, source.encode())
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache finds the kernel's globals by module name
        spec.loader.exec_module(module)
    except OSError:
        return None
    return module.kernel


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
    kernel = compile_closed_loop(loop)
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
    kernel(thetas, x0, settings.dt, settings.n_steps, settings.integrator == "rk4", u_max,
           settings.divergence_limit, record, out.costs, out.status, out.peak_input,
           out.input_excess, out.samples, out.peak_value, out.output, out.reference, out.input, out.state)
    if not record:
        out.output = out.reference = out.input = out.state = None
    return out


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
        if i == n_steps:
            break
        cost = np.zeros(loop.n_costs)
        loop.running_cost(work, t, x[:nq], x[nq : 2 * nq], e, u, cost)
        result["costs"] = result["costs"] + cost * dt
        if not np.all(np.isfinite(result["costs"])):
            result["status"] = DIVERGED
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


@numba.njit(cache=True, inline="always")
def tracking_and_effort_cost(theta, t, q, dq, e, u, cost):
    """Running cost ``[sum_i e_i^2, sum_j u_j^2]`` (seed 000 eq. 14-15 integrands)."""
    s = 0.0
    for i in range(e.size):
        s += e[i] * e[i]
    w = 0.0
    for j in range(u.size):
        w += u[j] * u[j]
    cost[0] = s
    cost[1] = w
