"""The closed loop's definition: outcome codes, :class:`ClosedLoop` and its :class:`LaneParts`,
:class:`SimulationSettings`, :class:`RawSimulation` and the lane buffer's :class:`LaneLayout`."""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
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

    ``reference(S, at, t, l) -> bool`` (optional): the reference of lane ``l`` at time ``t`` into r,
    dr, for a loop whose reference reads ``theta`` (not time-only); False where it fails (the
    loop's reference failing there). The kernel calls it in the vectorised loop over the lanes of
    a stage, on every lane (idle ones too: its result there is ignored), at the one-design
    kernel's stage times (``i dt``; ``i dt + dt / 2`` once for RK4's two mid-step stages; ``i dt +
    dt``), so it must be branch-free like the other parts, write r and dr whatever the outcome, and
    round as the one-design reference does. Without it the loop's reference must be time-only (the
    kernel reads the batch's table).
    """

    output: Callable
    control: Callable
    dynamics: Callable
    running_cost: Callable
    reference: Callable | None = None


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
    at a time); needs a ``prepare`` part, and a time-only reference or a lane reference
    (:attr:`LaneParts.reference`). The lane parts need only be
    exact while every state component is below ``lane_limit`` in magnitude: a row whose state (or
    an RK4 stage state) leaves it continues from there in the one-design kernel, with the scalar
    parts. Recording and complex-step runs always take the one-design kernel. The lane parts must
    compute what their scalar twins compute: replacing a part of a loop with lanes means replacing
    its lane twin too (or ``lanes=0``).
    ``final_sample_cost``: add the running cost at the last sample ``t_n`` too (the cost integrals
    then sum ``n + 1`` samples, ``t_0 .. t_n``; default False: ``n`` samples, ``t_0 .. t_{n-1}``,
    the left Riemann sum).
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
        if self.lanes and (self.lane_parts is None or self.prepare is None or not (
                self.reference_is_time_only or self.lane_parts.reference is not None)):
            raise ValueError("lanes > 0 needs lane_parts, a time-only reference (reference_is_time_only=True) "
                             "or a lane reference (LaneParts.reference), and a prepare part")
        if not self.lane_limit > 0:
            raise ValueError(f"lane_limit must be > 0, got {self.lane_limit!r}")
        if not isinstance(self.final_sample_cost, bool):
            raise ValueError(f"final_sample_cost must be True or False, got {self.final_sample_cost!r}")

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


def lane_layout(loop: ClosedLoop) -> tuple[LaneLayout, tuple]:
    """The :class:`LaneLayout` of ``loop``'s lane buffer and the kernel's own rows after it
    (xx, ks, dx, u0, acc, peak, peak_u, excess, ref_ok, time, first_code, handed, stage_code,
    stage_left, and the lane's design row, sample and outcome code, commit), with the number of rows last."""
    nq, ny, nu, nc = loop.n_joints, loop.n_outputs, loop.n_inputs, loop.n_costs
    nx = 2 * nq + ny
    sizes = dict(theta=loop.n_parameters, work=loop.work_size, x=nx, q=nq, dq=nq, ie=ny, r=ny, dr=ny, y=ny, dy=ny,
                 Jy=ny * nq, e=ny, de=ny, u=nu, ddq=nq, cost=nc,
                 xx=nx, ks=nx, dx=nx, u0=nu, acc=nc, peak=nu, peak_u=nu, excess=nu, ref_ok=1, time=1,
                 first_code=1, handed=1, stage_code=1, stage_left=1, row=1, step=1, code=1, commit=nx + 2 * nu + 2)
    starts = np.concatenate([[0], np.cumsum(list(sizes.values()))]).tolist()
    row = dict(zip(sizes, starts))
    at = LaneLayout(*(row[name] for name in LaneLayout._fields[:16]), max(loop.lanes, 1), loop.n_parameters,
                    nq, ny, nu, nc)
    own = tuple(row[name] for name in list(sizes)[16:]) + (starts[-1],)
    return at, own


@numba.njit(cache=True, inline="always")
def copy_parameters(theta, work):
    """The default ``prepare``: ``work = theta`` (n_parameters,)."""
    for p in range(theta.size):
        work[p] = theta[p]


@numba.njit(cache=True)
def relative_excess(a, limit):
    """``(a - limit) / limit``, a true division whatever the caller's float flags (not inlined by
    numba, so that the lane kernel's ``arcp`` cannot turn it into a hoisted reciprocal: the
    one-design kernel divides)."""
    return (a - limit) / limit


@numba.njit(cache=True, inline="always")
def no_lane_reference(S, at, t, l):
    """Stands in for :attr:`LaneParts.reference` where a loop has none (never called)."""
    return False
