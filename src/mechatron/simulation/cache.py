"""The kernels' template rendered: on disk as a module with the parts imported by name (so that
numba's ``cache=True`` serves the next process), or run in a namespace holding the parts
(:mod:`mechatron.simulation.kernel_template`)."""

from __future__ import annotations

import hashlib
import importlib.util
import inspect
import os
import sys
from pathlib import Path

import numba
import numpy as np

import mechatron.simulation.loop as loop_module
from mechatron.simulation.loop import ClosedLoop, LaneParts, copy_parameters, lane_layout, no_lane_reference


CACHE_ENV = "MECHATRON_CACHE_DIR"
"""Environment variable naming the kernel cache directory (``none``: no disk cache)."""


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


TEMPLATE = Path(__file__).with_name("kernel_template.py")
"""The kernels' template (:mod:`mechatron.simulation.kernel_template`)."""

_PART_ROLES = ("reference", "output", "control", "dynamics", "running_cost", "prepare", "lane_output",
               "lane_control", "lane_dynamics", "lane_cost", "lane_reference")


def kernel_parts(loop: ClosedLoop) -> dict:
    """The numba functions the template calls, by role (:data:`_PART_ROLES`): the loop's parts, its
    lane parts (the one-design parts where it has none), the defaults for ``prepare`` and the lane
    reference."""
    lane = loop.lane_parts or LaneParts(loop.output, loop.control, loop.dynamics, loop.running_cost)
    return {"reference": loop.reference, "output": loop.output, "control": loop.control,
            "dynamics": loop.dynamics, "running_cost": loop.running_cost,
            "prepare": loop.prepare if loop.prepare is not None else copy_parameters,
            "lane_output": lane.output, "lane_control": lane.control, "lane_dynamics": lane.dynamics,
            "lane_cost": lane.running_cost,
            "lane_reference": lane.reference if lane.reference is not None else no_lane_reference}


def kernel_constants(loop: ClosedLoop, rk4: bool = False) -> dict:
    """The dimensions, flags and lane layout the template reads, as plain values (``at``: a
    :class:`~mechatron.simulation.loop.LaneLayout`; ``lane_rk4``: the lane kernel's integrator)."""
    at, rows = lane_layout(loop)
    nq, ny = loop.n_joints, loop.n_outputs
    constants = {"nq": nq, "ny": ny, "nu": loop.n_inputs, "nc": loop.n_costs, "nx": 2 * nq + ny,
                 "time_only": bool(loop.reference_is_time_only), "nw": loop.work_size,
                 "n_lanes": max(loop.lanes, 1), "n_theta": loop.n_parameters, "at": at,
                 "fastmath": set(loop.fastmath) or False, "final_cost": bool(loop.final_sample_cost),
                 "lane_ref": loop.lane_parts is not None and loop.lane_parts.reference is not None,
                 "lane_rk4": bool(rk4)}
    constants.update(zip(_LANE_ROWS, rows))
    return constants


_LANE_ROWS = ("L_XX", "L_KS", "L_DX", "L_U0", "L_ACC", "L_PEAK", "L_PEAK_U", "L_EXCESS", "L_REF_OK", "L_TIME",
              "L_FIRST_CODE", "L_HANDED", "L_STAGE_CODE", "L_STAGE_LEFT", "L_ROW", "L_STEP", "L_CODE", "L_COMMIT",
              "L_ROWS")
_SHARED = ("COMPLETED", "DIVERGED", "DYNAMICS_FAILED", "INVALID_DESIGN", "OUTPUT_FAILED", "REFERENCE_FAILED",
           "_HANDED_OFF", "LaneLayout", "relative_excess")
"""The names of :mod:`mechatron.simulation.loop` the template reads (imported by the rendered module,
bound in the namespace)."""


def exec_kernel_template(loop: ClosedLoop, rk4: bool = False):
    """``(kernel, lane_kernel)`` of ``loop`` from the template run in a namespace holding its parts
    (compiled in this process only: ``cache = False``); the lane kernel for RK4 (``rk4``) or Euler."""
    namespace = {"__name__": "mechatron_kernel_template_run", "numba": numba, "np": np, "cache": False,
                 **{name: getattr(loop_module, name) for name in _SHARED},
                 **kernel_parts(loop), **kernel_constants(loop, rk4)}
    exec(compile(TEMPLATE.read_text(), str(TEMPLATE), "exec"), namespace)
    return namespace["kernel"], namespace["lane_kernel"]


def _literal(value) -> str:
    if isinstance(value, set):
        return "{" + ", ".join(repr(v) for v in sorted(value)) + "}"
    return repr(value)


def _kernel_module_source(loop: ClosedLoop, rk4: bool = False) -> tuple[str, str] | None:
    """``(digest, source)`` of the kernel module of ``loop`` rendered from the template (a header
    importing the parts by name and setting the constants, then the template), or None if a part
    cannot be imported by name. The digest covers the source, the template, the files of the parts
    (and of what they call), the dimensions and the numba version."""
    parts = kernel_parts(loop)
    names = {role: _import_name(part) for role, part in parts.items()}
    if any(v is None for v in names.values()):
        return None
    header = ["# Generated by mechatron.simulation.cache from mechatron/simulation/kernel_template.py;",
              "# numba caches it on disk (cache = True).", "import numba", "import numpy as np", "",
              f"from mechatron.simulation import ({', '.join(_SHARED)})"]
    header += [f"from {module} import {name} as {role}" for role, (module, name) in names.items()]
    header += ["", "cache = True"]
    header += [f"{name} = {_literal(value)}" for name, value in kernel_constants(loop, rk4).items()]
    source = "\n".join(header) + "\n\n" + TEMPLATE.read_text()
    digest = hashlib.sha256()
    own = [os.path.abspath(f) for f in (__file__, TEMPLATE, inspect.getsourcefile(lane_layout))]
    for path in own + _source_files(list(parts.values())):
        digest.update(path.encode() + b"\0" + Path(path).read_bytes() + b"\0")
    digest.update(f"{numba.__version__}\0{source}".encode())
    return digest.hexdigest()[:20], source


def _disk_cached_kernel(loop: ClosedLoop, rk4: bool = False):
    """The kernels compiled from the module rendered under :func:`kernel_cache_dir` (so numba's
    cache on disk serves the next process), or None where that cannot be (no cache directory,
    parts not importable by name, an unwritable directory); the lane kernel for RK4 or Euler."""
    directory = kernel_cache_dir()
    generated = _kernel_module_source(loop, rk4) if directory is not None else None
    if generated is None:
        return None
    digest, source = generated
    name = f"mechatron_kernel_{digest}"
    path = directory / "kernels" / f"{name}.py"
    try:
        if not path.exists() or path.read_text() != source:
            from mechatron.atomic import write_bytes_atomic

            path.parent.mkdir(parents=True, exist_ok=True)
            write_bytes_atomic(path, source.encode())
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module  # numba's cache finds the kernel's globals by module name
        spec.loader.exec_module(module)
    except OSError:
        return None
    return module.kernel, module.lane_kernel
