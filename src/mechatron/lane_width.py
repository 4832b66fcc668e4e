"""How many designs a lane kernel steps together, from the instruction set numba compiles for.

The lane kernel (:class:`mechatron.simulation.LaneParts`) steps ``lanes`` designs per thread, its
loops over the lanes vectorised by LLVM: one vector register holds 2 doubles with SSE2, 4 with
AVX/AVX2 (ymm) and 8 with AVX-512 (zmm). :func:`lane_choice` reads the target's features as numba
does (``NUMBA_CPU_FEATURES`` if set, else the host's, without AVX under ``NUMBA_ENABLE_AVX=0``) and
takes :data:`REGISTERS` registers' worth of doubles: enough independent vectors to hide the
latency of the polynomial and Cramer chains, few enough that a block's rows stay in L1.

The lane count never changes a result: a design's result is the same bit for bit in every lane
count (and in the one-design kernel), so runs resume the same on any host.
"""

from __future__ import annotations

from typing import NamedTuple

from mechatron.simulation import MAX_LANES

REGISTERS = 4
"""Vector registers' worth of doubles per block of lanes (16 lanes on AVX2, measured best there:
docs/benchmarks/lanes-avx2.md)."""


class LaneChoice(NamedTuple):
    """The lane count chosen for a target: its instruction set, doubles per vector register and lanes."""

    isa: str
    doubles_per_vector: int
    lanes: int
    cpu: str


def _enabled(features: str) -> set[str]:
    """The ``+name`` entries of an LLVM feature string (``"+avx2,-avx512f,..."``)."""
    return {f.strip()[1:] for f in features.split(",") if f.strip().startswith("+")}


def vector_isa(features: str) -> tuple[str, int]:
    """``(isa, doubles per vector register)`` of an LLVM feature string: ("avx512", 8), ("avx2", 4),
    ("avx", 4) or ("sse2", 2) (x86-64's baseline, and what any other target is counted as)."""
    enabled = _enabled(features)
    if "avx512f" in enabled:
        return "avx512", 8
    if "avx2" in enabled:
        return "avx2", 4
    if "avx" in enabled:
        return "avx", 4
    return "sse2", 2


def lanes_for(features: str, registers: int = REGISTERS) -> int:
    """Lanes for an LLVM feature string: ``registers`` vector registers of doubles (SSE2 8, AVX/AVX2
    16, AVX-512 32), within [1, mechatron.simulation.MAX_LANES]."""
    if not (isinstance(registers, int) and registers >= 1):
        raise ValueError(f"registers must be an integer >= 1, got {registers!r}")
    return min(MAX_LANES, registers * vector_isa(features)[1])


def target_features() -> tuple[str, str]:
    """``(cpu name, feature string)`` numba compiles for: ``NUMBA_CPU_NAME``/``NUMBA_CPU_FEATURES``
    where set, else the host's (numba's own rule, :mod:`numba.core.codegen`)."""
    import llvmlite.binding as ll
    from numba.core import codegen, config

    cpu = config.CPU_NAME or ll.get_host_cpu_name()
    features = config.CPU_FEATURES if config.CPU_FEATURES is not None else codegen.get_host_cpu_features()
    return cpu, features


def lane_choice(registers: int = REGISTERS) -> LaneChoice:
    """The :class:`LaneChoice` of the target numba compiles for (see :func:`target_features`)."""
    cpu, features = target_features()
    isa, width = vector_isa(features)
    return LaneChoice(isa, width, lanes_for(features, registers), cpu)
