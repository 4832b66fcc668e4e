"""Which compiled kernel each robot runs on now, and the kernel generations retired before it.

One compiled kernel per robot (plus the clear reference and, for the 3-DOF, the SymPy-``generated``
option): a run recorded on a retired generation resumes bit for bit only on the mechatron version
named here (:class:`RetiredKernel`); :mod:`mechatron.experiments.recorded` refuses such a resume
unless the change of kernel is accepted.
"""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class RetiredKernel:
    """Kernel ``kernel`` of problem ``problem``, removed in mechatron ``retired_in``; the last release
    that has it is ``last_version`` (it resumes such runs bit for bit); ``current`` replaces it."""

    problem: str
    kernel: str
    retired_in: str
    last_version: str
    current: str

    def describe(self) -> str:
        """``kernel v1 of serial-parallel-3dof, retired in mechatron 0.2.0``."""
        return f"kernel {self.kernel} of {self.problem}, retired in mechatron {self.retired_in}"


CURRENT_KERNELS = {"serial-parallel-3dof": "v3", "five-bar": "v3"}
"""Problem name -> its one compiled kernel (the default of its ``kernel`` option)."""

RETIRED_KERNELS = {
    ("serial-parallel-3dof", "v1"): RetiredKernel("serial-parallel-3dof", "v1", "0.2.0", "0.1.0", "v3"),
    ("serial-parallel-3dof", "v2"): RetiredKernel("serial-parallel-3dof", "v2", "0.2.0", "0.1.0", "v3"),
    ("five-bar", "v1"): RetiredKernel("five-bar", "v1", "0.2.0", "0.1.0", "v2"),
    ("five-bar", "v2"): RetiredKernel("five-bar", "v2", "0.3.0", "0.2.0", "v3"),
}
"""(problem name, kernel name) -> :class:`RetiredKernel`."""


def retired_kernel(problem: str, kernel) -> RetiredKernel | None:
    """The :class:`RetiredKernel` of ``kernel`` in ``problem``, or None if it is not a retired one."""
    return RETIRED_KERNELS.get((problem, kernel)) if isinstance(kernel, str) else None


def check_kernel(problem: str, kernel, valid: tuple[str, ...]) -> str:
    """``kernel`` if it is one of ``valid``; else ValueError naming the valid ones (and, for a retired
    name, the release that still has it)."""
    if isinstance(kernel, str) and kernel in valid:
        return kernel
    retired = retired_kernel(problem, kernel)
    if retired is not None:
        raise ValueError(f"kernel must be one of {valid}, got {kernel!r}: {retired.describe()} "
                         f"(`pip install mechatron=={retired.last_version}` has it)")
    raise ValueError(f"kernel must be one of {valid}, got {kernel!r}")
