"""The problem a recorded run continues on, and the runs recorded on a retired kernel.

A run's ``run.json`` describes its problem (``problem``, with the ``kernel`` it ran on) and, once a
resume accepted a change of kernel, lists the changes (``kernel_changes``: ``session``, ``old``,
``new``, ``date``). Everything in it is untrusted input. A run recorded on a kernel that
:mod:`mechatron.problems.kernels` lists as retired is refused on resume
(:class:`KernelRetiredError`, naming the release that resumes it bit for bit) unless the change is
accepted; the explorer's cards and ``export`` use the current kernel and say so
(:func:`kernel_note`).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

from mechatron.experiments.config import RUN_JSON, CheckpointError, RunConfig
from mechatron.problems.kernels import RetiredKernel, retired_kernel

RECORDED_BEFORE = {"kernel": "v1", "index_samples": "n"}
"""Problem options added after runs were recorded, each with the setting a run recorded before it
ran on (its ``run.json`` describes the problem without that key)."""

KERNEL_CHANGES = "kernel_changes"
"""The ``run.json`` key listing the accepted changes of kernel (``session``, ``old``, ``new``, ``date``)."""


class KernelRetiredError(CheckpointError):
    """A run recorded on a retired kernel, resumed without accepting the change (nothing changed)."""


def _where(out: Path | None) -> str:
    return str(out / RUN_JSON) if out is not None else RUN_JSON


def _last_accepted(info: dict, out: Path | None) -> str | None:
    """The ``new`` kernel of the last entry of ``info['kernel_changes']`` (None if there is none);
    CheckpointError naming the file if the list is malformed."""
    changes = info.get(KERNEL_CHANGES)
    if changes is None:
        return None
    if not (isinstance(changes, list) and changes and all(isinstance(c, dict) and isinstance(c.get("new"), str)
                                                           and isinstance(c.get("old"), str) for c in changes)):
        raise CheckpointError(f"{_where(out)}: '{KERNEL_CHANGES}' must be a non-empty list of "
                              "{session, old, new, date} entries with kernel names; nothing was changed")
    return changes[-1]["new"]


def recorded_kernel(config: RunConfig, info: dict | None, out: Path | None = None) -> str | None:
    """The kernel the run of ``info`` (its run.json) last ran on: that of its last accepted change,
    else the run's ``kernel`` option, else the described problem's ``kernel`` (``"v1"`` for a run
    recorded before the field existed); None if nothing is recorded."""
    info = info if isinstance(info, dict) else {}
    accepted = _last_accepted(info, out)
    if accepted is not None:
        return accepted
    if "kernel" in config.problem_options:
        return config.problem_options["kernel"]
    described = info.get("problem")
    if isinstance(described, dict) and described:
        return described.get("kernel", RECORDED_BEFORE["kernel"])
    return None


def kernel_change(config: RunConfig, info: dict | None, out: Path | None = None) -> RetiredKernel | None:
    """The :class:`~mechatron.problems.kernels.RetiredKernel` the run was recorded on, or None if its
    kernel is a current one."""
    return retired_kernel(config.problem, recorded_kernel(config, info, out))


def retired_message(out: Path | None, retired: RetiredKernel) -> str:
    """The one-line refusal of a resume on a retired kernel."""
    run = f"run {out}" if out is not None else "the run"
    return (f"{run} was recorded on {retired.describe()}; `pip install mechatron=={retired.last_version}` "
            f"resumes it bit for bit, or pass --accept-kernel-change to continue it on kernel {retired.current} "
            "(results change at rounding level)")


def kernel_note(retired: RetiredKernel | None) -> str:
    """What a view of a run recorded on a retired kernel says (empty for a current kernel)."""
    if retired is None:
        return ""
    return (f"recorded on {retired.describe()}: simulated here on kernel {retired.current} "
            f"(results differ at rounding level; mechatron {retired.last_version} reproduces them bit for bit)")


def problem_as_recorded(config: RunConfig, info: dict | None, out: Path | None = None,
                        accept_kernel_change: bool = False):
    """The problem a resumed run continues on: the one its ``run.json`` describes, on the settings it
    ran (bit for bit). For each option of :data:`RECORDED_BEFORE` the problem has (as an attribute)
    and the run's options do not name: the recorded value, or, for a run recorded before the option
    existed, the old setting (``kernel="v1"``, ``index_samples="n"``). A run recorded on a retired
    kernel raises :class:`KernelRetiredError` (:func:`retired_message`), or, with
    ``accept_kernel_change``, gets the current kernel."""
    retired = kernel_change(config, info, out)
    if retired is not None and not accept_kernel_change:
        raise KernelRetiredError(retired_message(out, retired))
    options = dict(config.problem_options)
    in_options = retired_kernel(config.problem, options.get("kernel"))
    if in_options is not None:  # refused above unless accepted now or by an earlier resume
        options["kernel"] = in_options.current
    built = replace(config, problem_options=options) if options != config.problem_options else config
    problem = built.build_problem()
    recorded = (info or {}).get("problem")
    if not isinstance(recorded, dict) or not recorded:
        return problem
    changed = {}
    for option, before in RECORDED_BEFORE.items():
        if getattr(problem, option, None) is None or option in options:
            continue
        if option == "kernel":
            value = retired.current if retired is not None else recorded_kernel(config, info, out)
        else:
            value = recorded.get(option, before)
        if value != getattr(problem, option):
            changed[option] = value
    if changed:
        try:
            problem = replace(built, problem_options={**options, **changed}).build_problem()
        except ValueError as error:
            raise CheckpointError(f"{_where(out)}: the recorded problem cannot be rebuilt with {changed}: {error}; "
                                  "nothing was changed") from None
    return problem
