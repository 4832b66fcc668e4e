"""The machine a result was made on, for ``run.json`` and the reproduction summaries.

Results are bit for bit reproducible on one machine and build; across CPUs the last bits of
compiled code and of libm may differ (see ``docs/reproducibility.md``), so every record names
the CPU model, the instruction sets that decide those bits, and the target numba compiled for.
"""

from __future__ import annotations

import contextlib
import os
import platform

ISA_FLAGS = ("avx512f", "avx2", "fma", "sse4_2", "neon", "asimd")
"""The instruction-set flags reported (those that change which code numba and libm run)."""


def host_info() -> dict:
    """``{"cpu": model name, "isa": [flags of ISA_FLAGS present], "llvm_cpu": numba's target, "cores",
    "platform"}``; fields that cannot be read are ``"unknown"`` (never an exception)."""
    model, flags = "", set()
    with contextlib.suppress(OSError, UnicodeDecodeError):
        with open("/proc/cpuinfo", encoding="utf-8") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                key = key.strip()
                if key == "model name" and not model:
                    model = value.strip()
                elif key in ("flags", "Features") and not flags:
                    flags = set(value.split())
    llvm_cpu = "unknown"
    with contextlib.suppress(Exception):
        import llvmlite.binding as llvm

        llvm_cpu = llvm.get_host_cpu_name()
    return {"cpu": model or platform.processor() or platform.machine() or "unknown",
            "isa": [f for f in ISA_FLAGS if f in flags], "llvm_cpu": llvm_cpu,
            "cores": os.cpu_count() or 0, "platform": platform.platform()}


def host_line(info: dict | None) -> str:
    """One line for a summary: ``Host: AMD EPYC (znver2; avx2, fma, no AVX-512), 2 cores, Linux-...``, or
    that the host was not recorded (``info`` None: results made before hosts were recorded)."""
    if not isinstance(info, dict):
        return "Host: not recorded (these results predate the record of the CPU they were made on)."
    isa = list(info.get("isa", []))
    if "avx512f" not in isa and "sse4_2" in isa:  # an x86-64 CPU without AVX-512
        isa.append("no AVX-512")
    return (f"Host: {info.get('cpu', 'unknown')} ({info.get('llvm_cpu', 'unknown')}; {', '.join(isa) or 'ISA unknown'}), "
            f"{info.get('cores', '?')} cores, {info.get('platform', 'unknown')}.")
