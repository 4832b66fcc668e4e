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

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
import textwrap
from collections import namedtuple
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
_HANDED_OFF = -1  # lane kernel: the row left lane_limit and continues in the one-design kernel
MAX_LANES = 64


LaneLayout = namedtuple("LaneLayout", "theta work x q dq ie r dr y dy Jy e de u ddq cost "
                                      "lanes n_parameters n_joints n_outputs n_inputs n_costs")
"""Rows of the lane buffer the lane parts read and write, and the dimensions, all constants when
compiled. The buffer ``S`` is flat, row after row: entry ``k`` of block ``b`` for lane ``l`` is
``S[(at.b + k) * at.lanes + l]`` (``x``: the state the derivative is taken at; ``Jy``: entry
``i * n_joints + j`` holds d y_i / d q_j). Flat, so that the compiler sees every access as a
constant offset from one base and steps the lanes with vector instructions."""


@dataclass(frozen=True)
class LaneParts:
    """A closed loop's output, control, dynamics and running cost on one lane of a block of designs
    stepped together (structure of arrays), for the lane kernel (see :class:`ClosedLoop`).

    Each reads and writes lane ``l`` of the flat lane buffer ``S``, laid out by the
    :class:`LaneLayout` ``at``: ``output(S, at, l) -> bool`` (from q, dq, work: y, dy, Jy),
    ``control(S, at, l)`` (from theta, e, de, ie, Jy: u), ``dynamics(S, at, l) -> bool`` (from
    work, q, dq, u: ddq), ``running_cost(S, at, t, l)`` (into cost). Written with loops over the
    layout's constant dimensions and without branches that call functions (a ``sin`` behind an
    ``if``), the compiler steps the lanes with vector instructions.
    """

    output: Callable
    control: Callable
    dynamics: Callable
    running_cost: Callable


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
    ``lanes``: step that many designs together per thread, through ``lane_parts`` (0: one design
    at a time); needs a time-only reference and a ``prepare`` part. The lane parts need only be
    exact while every state component is below ``lane_limit`` in magnitude: a row whose state (or
    an RK4 stage state) leaves it continues from there in the one-design kernel, with the scalar
    parts. Recording and complex-step runs always take the one-design kernel. The lane parts must
    compute what their scalar twins compute: replacing a part of a loop with lanes means replacing
    its lane twin too (or ``lanes=0``).
    ``final_sample_cost``: add the running cost at the last sample ``t_n`` too (the cost integrals
    then sum ``n + 1`` samples, ``t_0 .. t_n``; default False: ``n`` samples, ``t_0 .. t_{n-1}``,
    the left Riemann sum). One-design kernel only (``lanes`` must be 0).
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
    lanes: int = 0
    lane_parts: LaneParts | None = None
    lane_limit: float = np.inf
    final_sample_cost: bool = False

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
        if not (isinstance(self.lanes, int) and 0 <= self.lanes <= MAX_LANES):
            raise ValueError(f"lanes must be an integer in [0, {MAX_LANES}] (0: one design at a time), got {self.lanes!r}")
        if self.lanes and (self.lane_parts is None or not self.reference_is_time_only or self.prepare is None):
            raise ValueError("lanes > 0 needs lane_parts, a time-only reference (reference_is_time_only=True) "
                             "and a prepare part")
        if not self.lane_limit > 0:
            raise ValueError(f"lane_limit must be > 0, got {self.lane_limit!r}")
        if not isinstance(self.final_sample_cost, bool):
            raise ValueError(f"final_sample_cost must be True or False, got {self.final_sample_cost!r}")
        if self.final_sample_cost and self.lanes:
            raise ValueError("final_sample_cost needs lanes=0 (the lane kernel sums the left Riemann sum only)")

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


def lane_layout(loop: ClosedLoop) -> tuple[LaneLayout, tuple]:
    """The :class:`LaneLayout` of ``loop``'s lane buffer and the kernel's own rows after it
    (xx, ks, dx, u0, acc, peak, peak_u, excess, ref_ok, time, first_code, handed, stage_code,
    stage_left, and the lane's design row, sample and outcome code), with the number of rows last."""
    nq, ny, nu, nc = loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs
    nx = 2 * nq + ny
    sizes = dict(theta=loop.n_parameters, work=loop.work_size, x=nx, q=nq, dq=nq, ie=ny, r=ny, dr=ny, y=ny, dy=ny,
                 Jy=ny * nq, e=ny, de=ny, u=nu, ddq=nq, cost=nc,
                 xx=nx, ks=nx, dx=nx, u0=nu, acc=nc, peak=nu, peak_u=nu, excess=nu, ref_ok=1, time=1,
                 first_code=1, handed=1, stage_code=1, stage_left=1, row=1, step=1, code=1)
    starts = np.concatenate([[0], np.cumsum(list(sizes.values()))]).tolist()
    row = dict(zip(sizes, starts))
    at = LaneLayout(*(row[name] for name in LaneLayout._fields[:16]), max(loop.lanes, 1), loop.n_parameters,
                    nq, ny, nu, nc)
    own = tuple(row[name] for name in list(sizes)[16:]) + (starts[-1],)
    return at, own


def _compiled_kernels(loop: ClosedLoop):
    """``(kernel, lane_kernel)`` of ``loop``, compiled (see :func:`compile_closed_loop`)."""
    key = (loop.reference, loop.output, loop.control, loop.dynamics, loop.running_cost,
           loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs,
           loop.reference_is_time_only, loop.prepare, loop.work_size, loop.fastmath, loop.lanes, loop.lane_parts,
           loop.final_sample_cost)
    if key in _KERNELS:
        return _KERNELS[key]
    reference, output, control = loop.reference, loop.output, loop.control
    dynamics, running_cost = loop.dynamics, loop.running_cost
    prepare = loop.prepare if loop.prepare is not None else copy_parameters
    lane = loop.lane_parts if loop.lane_parts is not None else LaneParts(output, control, dynamics, running_cost)
    lane_output, lane_control, lane_dynamics, lane_cost = lane.output, lane.control, lane.dynamics, lane.running_cost
    n_lanes, n_theta = max(loop.lanes, 1), loop.n_parameters
    at, (L_XX, L_KS, L_DX, L_U0, L_ACC, L_PEAK, L_PEAK_U, L_EXCESS, L_REF_OK, L_TIME, L_FIRST_CODE, L_HANDED,
         L_STAGE_CODE, L_STAGE_LEFT, L_ROW, L_STEP, L_CODE, L_ROWS) = lane_layout(loop)
    time_only, nw = bool(loop.reference_is_time_only), loop.work_size
    fastmath = set(loop.fastmath) or False
    final_cost = bool(loop.final_sample_cost)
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

    @numba.njit(fastmath=fastmath)
    def tabulate(thetas, dt, n_steps, sub):
        # a time-only reference, tabulated once for the batch: row sub*i at t_i, sub*i + 1 at t_i + dt/2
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
        return tab_r, tab_dr, tab_ok

    @numba.njit(parallel=True, fastmath=fastmath)
    def kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol, record,
               costs, status, peak, excess, samples, peak_u, rec_y, rec_r, rec_u, rec_x, start):
        # start (N,): the sample each row starts at; a row starting later than 0 resumes one the
        # lane kernel handed over, from x0[n] with its accumulators as given
        sub = 2 if use_rk4 else 1
        tab_r, tab_dr, tab_ok = tabulate(thetas, dt, n_steps, sub)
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
            first = start[n]
            if first == 0:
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
            done = first
            i = first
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
                    if final_cost:  # a compile-time constant: without it the loop is the left sum's, as compiled before
                        running_cost(work, t, q, dq, e, u, cost)
                        for c in range(nc):
                            costs[n, c] += cost[c] * dt
                            if not np.isfinite(costs[n, c]):
                                code = DIVERGED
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

    @numba.njit(inline="always", fastmath=fastmath, error_model="numpy")
    def lane_derivative(S, l):
        # the closed loop's derivative on lane l at its state x, into dx (no early exit, so that
        # it vectorises): the first failure's code
        for i in range(nq):
            S[(at.q + i) * n_lanes + l] = S[(at.x + i) * n_lanes + l]
            S[(at.dq + i) * n_lanes + l] = S[(at.x + nq + i) * n_lanes + l]
        for i in range(ny):
            S[(at.ie + i) * n_lanes + l] = S[(at.x + 2 * nq + i) * n_lanes + l]
        ok_out = lane_output(S, at, l)
        for i in range(ny):
            S[(at.e + i) * n_lanes + l] = S[(at.r + i) * n_lanes + l] - S[(at.y + i) * n_lanes + l]
            S[(at.de + i) * n_lanes + l] = S[(at.dr + i) * n_lanes + l] - S[(at.dy + i) * n_lanes + l]
        lane_control(S, at, l)
        finite = True
        for j in range(nu):
            finite = finite & (abs(S[(at.u + j) * n_lanes + l]) < np.inf)
        ok_dyn = lane_dynamics(S, at, l)
        for i in range(nq):
            S[(L_DX + i) * n_lanes + l] = S[(at.dq + i) * n_lanes + l]
            S[(L_DX + nq + i) * n_lanes + l] = S[(at.ddq + i) * n_lanes + l]
        for i in range(ny):
            S[(L_DX + 2 * nq + i) * n_lanes + l] = S[(at.e + i) * n_lanes + l]
        code = COMPLETED if ok_dyn else DYNAMICS_FAILED
        code = code if finite else DIVERGED
        return code if ok_out else OUTPUT_FAILED

    @numba.njit(inline="always", fastmath=fastmath, error_model="numpy")
    def lane_stage(S, l, stage, use_rk4, dt, h, weight, limit):
        # stage ``stage`` of lane l's sample (see lane_chunk); a function of its own, so that no
        # value of the loop over the lanes lives past it (the loop would not vectorise)
        if stage == 0:
            for k in range(nx):
                S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l]
        inside = True
        for k in range(nx):
            inside = inside & (abs(S[(at.x + k) * n_lanes + l]) < limit)
        code = lane_derivative(S, l)
        code = code if S[(L_REF_OK) * n_lanes + l] > 0.5 else REFERENCE_FAILED
        if stage == 0:
            S[(L_FIRST_CODE) * n_lanes + l] = code
            S[(L_HANDED) * n_lanes + l] = 0.0 if inside else 1.0
            S[(L_STAGE_CODE) * n_lanes + l] = COMPLETED
            S[(L_STAGE_LEFT) * n_lanes + l] = 0.0
            for j in range(nu):
                S[(L_U0 + j) * n_lanes + l] = S[(at.u + j) * n_lanes + l]
            lane_cost(S, at, S[(L_TIME) * n_lanes + l], l)
        elif S[(L_STAGE_CODE) * n_lanes + l] == COMPLETED:  # a stage's failure ends the step there
            S[(L_STAGE_LEFT) * n_lanes + l] = S[(L_STAGE_LEFT) * n_lanes + l] if inside else 1.0
            S[(L_STAGE_CODE) * n_lanes + l] = code
        if not use_rk4:
            for k in range(nx):
                S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + dt * S[(L_DX + k) * n_lanes + l]
        elif stage == 3:
            for k in range(nx):
                S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + dt / 6.0 * (S[(L_KS + k) * n_lanes + l] + S[(L_DX + k) * n_lanes + l])
        else:
            for k in range(nx):
                S[(L_KS + k) * n_lanes + l] = (S[(L_KS + k) * n_lanes + l] if stage > 0 else 0.0) + weight * S[(L_DX + k) * n_lanes + l]
                S[(at.x + k) * n_lanes + l] = S[(L_XX + k) * n_lanes + l] + h * S[(L_DX + k) * n_lanes + l]

    @numba.njit(fastmath=fastmath, error_model="numpy")
    def lane_stages(S, stage, use_rk4, dt, limit):
        # stage ``stage`` of every lane's sample (Euler: stage 0 only): the derivative at x (stage 0:
        # the sample's state xx; its torques and running cost kept), k summed into ks, the next
        # stage's state (after the last: the next sample's) into x. A function of its own, compiled
        # (and vectorised over the lanes) apart from lane_chunk's bookkeeping.
        weight = 1.0 if stage == 0 or stage == 3 else 2.0
        h = dt if stage == 2 else 0.5 * dt
        for l in range(n_lanes):
            lane_stage(S, l, stage, use_rk4, dt, h, weight, limit)

    @numba.njit(fastmath=fastmath, error_model="numpy")
    def lane_commit(S, dt, n_steps, u_max, tol):
        # every lane's sample after its stages, in the one-design kernel's order of checks (peaks,
        # samples, cost, stage failures, the next state), or handed off with nothing committed;
        # without branches, so that it vectorises. Returns how many lanes ended.
        ended = 0
        for l in range(n_lanes):
            live = S[L_ROW * n_lanes + l] >= 0.0
            i = S[L_STEP * n_lanes + l]
            code = S[L_FIRST_CODE * n_lanes + l]
            last = i == n_steps
            cost_ok = True
            for c in range(nc):
                cost_ok = cost_ok & (abs(S[(L_ACC + c) * n_lanes + l] + S[(at.cost + c) * n_lanes + l] * dt) < np.inf)
            handed = live & ((S[L_HANDED * n_lanes + l] > 0.5)
                             | ((code == COMPLETED) & (not last) & cost_ok & (S[L_STAGE_LEFT * n_lanes + l] > 0.5)))
            ok = live & (not handed) & (code == COMPLETED)
            for j in range(nu):
                v = S[(L_U0 + j) * n_lanes + l]
                a = abs(v)
                higher = ok & (a > S[(L_PEAK + j) * n_lanes + l])
                S[(L_PEAK + j) * n_lanes + l] = a if higher else S[(L_PEAK + j) * n_lanes + l]
                S[(L_PEAK_U + j) * n_lanes + l] = v if higher else S[(L_PEAK_U + j) * n_lanes + l]
                over = ok & (a > u_max[j])
                S[(L_EXCESS + j) * n_lanes + l] += (a - u_max[j]) / u_max[j] if over else 0.0
            going = ok & (not last)
            for c in range(nc):
                S[(L_ACC + c) * n_lanes + l] += S[(at.cost + c) * n_lanes + l] * dt if going else 0.0
            stage_code = S[L_STAGE_CODE * n_lanes + l]
            later = DIVERGED if not cost_ok else stage_code
            move = going & (later == COMPLETED)
            diverged = False
            for k in range(nx):
                x = S[(at.x + k) * n_lanes + l]
                S[(L_XX + k) * n_lanes + l] = x if move else S[(L_XX + k) * n_lanes + l]
                diverged = diverged | (not (abs(x) < tol))
            later = DIVERGED if (move & diverged) else later
            code = (COMPLETED if last else later) if ok else code
            code = _HANDED_OFF if handed else code
            S[L_STEP * n_lanes + l] = i + 1.0 if ok else i
            S[L_CODE * n_lanes + l] = code if live else S[L_CODE * n_lanes + l]
            ended += 1 if live & ((code != COMPLETED) | (ok & last)) else 0
        return ended

    @numba.njit(fastmath=fastmath, error_model="numpy")
    def lane_chunk(thetas, x0, lo, hi, tables, dt, n_steps, use_rk4, u_max, tol, limit,
                   costs, status, peak, excess, samples, peak_u):
        # rows lo..hi-1 through n_lanes lanes: entry l of each row of the flat lane buffer S is
        # lane l, which takes the chunk's next design when its own ends
        tab_r, tab_dr, tab_ok = tables
        sub = 2 if use_rk4 else 1
        n_stages = 4 if use_rk4 else 1
        S = np.empty(L_ROWS * n_lanes)
        for k in range(L_ROWS * n_lanes):
            S[k] = 0.0
        for l in range(n_lanes):
            S[L_ROW * n_lanes + l] = -1.0
            S[L_CODE * n_lanes + l] = INVALID_DESIGN  # an idle lane reads as ended
        theta_n, work_n = np.empty(n_theta), np.zeros(nw)
        following, ended = lo, n_lanes
        while True:
            if ended > 0:
                live = 0
                for l in range(n_lanes):
                    code = int(S[L_CODE * n_lanes + l])
                    step = int(S[L_STEP * n_lanes + l])
                    if code != COMPLETED or step > n_steps:  # ended: write its row, take the next
                        n = int(S[L_ROW * n_lanes + l])
                        if n >= 0:
                            status[n] = code
                            samples[n] = step
                            for c in range(nc):
                                costs[n, c] = S[(L_ACC + c) * n_lanes + l]
                            for j in range(nu):
                                peak[n, j] = S[(L_PEAK + j) * n_lanes + l]
                                peak_u[n, j] = S[(L_PEAK_U + j) * n_lanes + l]
                                excess[n, j] = S[(L_EXCESS + j) * n_lanes + l]
                            if code == _HANDED_OFF:
                                for k in range(nx):
                                    x0[n, k] = S[(L_XX + k) * n_lanes + l]
                        for k in range(L_ROWS):
                            S[k * n_lanes + l] = 0.0  # an idle lane steps a harmless state
                        S[L_ROW * n_lanes + l] = -1.0
                        S[L_CODE * n_lanes + l] = INVALID_DESIGN
                        while following < hi and S[L_ROW * n_lanes + l] < 0.0:
                            n = following
                            following += 1
                            for c in range(nc):
                                costs[n, c] = 0.0
                            for j in range(nu):
                                peak[n, j] = peak_u[n, j] = excess[n, j] = 0.0
                            finite = True
                            for p in range(n_theta):
                                theta_n[p] = thetas[n, p]
                                finite = finite and np.isfinite(theta_n[p])
                            if not finite:
                                status[n], samples[n] = INVALID_DESIGN, 0
                                continue
                            S[L_ROW * n_lanes + l] = n
                            S[L_CODE * n_lanes + l] = COMPLETED
                            prepare(theta_n, work_n)
                            for p in range(n_theta):
                                S[(at.theta + p) * n_lanes + l] = theta_n[p]
                            for k in range(nw):
                                S[(at.work + k) * n_lanes + l] = work_n[k]
                            for k in range(nx):
                                S[(L_XX + k) * n_lanes + l] = x0[n, k]
                    if S[L_ROW * n_lanes + l] >= 0.0:
                        live += 1
                if live == 0:
                    return
            for stage in range(n_stages):
                row_offset = (stage + 1) // 2  # RK4 stages at t_i, t_i + dt/2 (twice), t_i + dt
                for l in range(n_lanes):  # each lane's reference row (a gather, not vectorised)
                    step = int(S[L_STEP * n_lanes + l])
                    row = min(sub * step + row_offset, sub * n_steps)
                    for k in range(ny):
                        S[(at.r + k) * n_lanes + l] = tab_r[row, k]
                        S[(at.dr + k) * n_lanes + l] = tab_dr[row, k]
                    S[L_REF_OK * n_lanes + l] = 1.0 if tab_ok[row] else 0.0
                    S[L_TIME * n_lanes + l] = step * dt
                lane_stages(S, stage, use_rk4, dt, limit)
            ended = lane_commit(S, dt, n_steps, u_max, tol)

    @numba.njit(parallel=True, fastmath=fastmath)
    def lane_kernel(thetas, x0, dt, n_steps, use_rk4, u_max, tol, limit, costs, status, peak, excess, samples, peak_u,
                    n_threads):
        # the rows in one chunk per thread (n_threads: numba's thread count, from the caller, as
        # reading it here would keep numba from caching the kernel), each through lane_chunk. A row
        # handed off (status _HANDED_OFF) leaves its state in x0[n], its next sample in samples[n]
        # and its accumulators so far.
        N = thetas.shape[0]
        tables = tabulate(thetas, dt, n_steps, 2 if use_rk4 else 1)
        n_chunks = min(n_threads, (N + n_lanes - 1) // n_lanes)
        for chunk in numba.prange(n_chunks):
            lane_chunk(thetas, x0, chunk * N // n_chunks, (chunk + 1) * N // n_chunks, tables, dt, n_steps,
                       use_rk4, u_max, tol, limit, costs, status, peak, excess, samples, peak_u)

    _KERNELS[key] = kernel, lane_kernel
    return _KERNELS[key]


@numba.njit(cache=True, inline="always")
def copy_parameters(theta, work):
    """The default ``prepare``: ``work = theta`` (n_parameters,)."""
    for p in range(theta.size):
        work[p] = theta[p]


# -- the kernel cache on disk ----------------------------------------------------------------
CACHE_ENV = "MECHATRON_CACHE_DIR"
"""Environment variable naming the kernel cache directory (``none``: no disk cache)."""

_KERNEL_BEGIN = '    @numba.njit(inline="always", fastmath=fastmath)\n    def fetch_reference('
_KERNEL_END = "    _KERNELS[key] = kernel, lane_kernel\n    return _KERNELS[key]\n"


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
    lane = loop.lane_parts or LaneParts(loop.output, loop.control, loop.dynamics, loop.running_cost)
    parts.update(lane_output=lane.output, lane_control=lane.control, lane_dynamics=lane.dynamics,
                 lane_cost=lane.running_cost)
    names = {role: _import_name(part) for role, part in parts.items()}
    if any(v is None for v in names.values()):
        return None
    text = inspect.getsource(_compiled_kernels)
    body = text[text.index(_KERNEL_BEGIN): text.index(_KERNEL_END)]
    body = textwrap.dedent(body).replace('@numba.njit(inline="always"', '@numba.njit(cache=True, inline="always"')
    body = body.replace("@numba.njit(parallel=True", "@numba.njit(cache=True, parallel=True")
    body = body.replace("@numba.njit(fastmath=", "@numba.njit(cache=True, fastmath=")
    header = ["# Generated by mechatron.simulation.compile_closed_loop; numba caches it (cache=True).",
              "import numba", "import numpy as np", "",
              "from mechatron.simulation import (COMPLETED, DIVERGED, DYNAMICS_FAILED, INVALID_DESIGN, "
              "OUTPUT_FAILED, REFERENCE_FAILED, _HANDED_OFF, LaneLayout)"]
    header += [f"from {module} import {name} as {role}" for role, (module, name) in names.items()]
    nq, ny, nu, nc = loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs
    header += ["", f"nq, ny, nu, nc, nx = {nq}, {ny}, {nu}, {nc}, {2 * nq + ny}",
               f"time_only, nw = {bool(loop.reference_is_time_only)}, {loop.work_size}",
               f"n_lanes, n_theta = {max(loop.lanes, 1)}, {loop.n_parameters}",
               f"at = LaneLayout{tuple(lane_layout(loop)[0])}",
               "(L_XX, L_KS, L_DX, L_U0, L_ACC, L_PEAK, L_PEAK_U, L_EXCESS, L_REF_OK, L_TIME, L_FIRST_CODE, L_HANDED, "
               f"L_STAGE_CODE, L_STAGE_LEFT, L_ROW, L_STEP, L_CODE, L_ROWS) = {lane_layout(loop)[1]}",
               f"fastmath = {sorted(loop.fastmath) or False}".replace("[", "{").replace("]", "}"),
               f"final_cost = {bool(loop.final_sample_cost)}", "", ""]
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
    return module.kernel, module.lane_kernel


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


def _call_kernel(kernel, thetas, *args) -> None:
    """``kernel(thetas, *args)``; its first call per dtype compiles it (or loads it from the disk
    cache), and numba's ``NumbaIRAssumptionWarning`` about our generated code is silenced there,
    only around that compile (users' own numba code keeps its warnings)."""
    key = (id(kernel),) + tuple((a.dtype.str, a.ndim, a.flags.c_contiguous) if isinstance(a, np.ndarray)
                                else type(a) for a in (thetas,) + args)
    if key in _CALLED:
        kernel(thetas, *args)
        return
    import warnings

    with warnings.catch_warnings():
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
    kernel, lane_kernel = _compiled_kernels(loop)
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
        _call_kernel(lane_kernel, thetas, x0, *args, float(loop.lane_limit), out.costs, out.status, out.peak_input,
                    out.input_excess, out.samples, out.peak_value, numba.get_num_threads())
        rows = np.flatnonzero(out.status == _HANDED_OFF)
        start = out.samples[rows].copy()
        if rows.size == 0:
            return _without_records(out, record)
        part = RawSimulation(status=out.status[rows], costs=out.costs[rows], peak_input=out.peak_input[rows],
                             input_excess=out.input_excess[rows], samples=out.samples[rows],
                             peak_value=out.peak_value[rows])
        _call_kernel(kernel, thetas[rows], x0[rows], *args, False, part.costs, part.status, part.peak_input, part.input_excess,
               part.samples, part.peak_value, out.output, out.reference, out.input, out.state, start)
        for name in ("status", "costs", "peak_input", "input_excess", "samples", "peak_value"):
            getattr(out, name)[rows] = getattr(part, name)
        return _without_records(out, record)
    _call_kernel(kernel, thetas, x0, *args, record, out.costs, out.status, out.peak_input,
           out.input_excess, out.samples, out.peak_value, out.output, out.reference, out.input, out.state, start)
    return _without_records(out, record)


def _without_records(out: RawSimulation, record: bool) -> RawSimulation:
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


@numba.njit(cache=True, inline="always")
def tracking_and_effort_cost_lanes(S, at, t, l):
    """:func:`tracking_and_effort_cost` on lane ``l`` of the lane buffer (see :class:`LaneParts`)."""
    L = at.lanes
    e, u = at.e * L + l, at.u * L + l
    s = 0.0
    for i in range(at.n_outputs):
        s += S[e + i * L] * S[e + i * L]
    w = 0.0
    for j in range(at.n_inputs):
        w += S[u + j * L] * S[u + j * L]
    S[at.cost * L + l] = s
    S[(at.cost + 1) * L + l] = w
