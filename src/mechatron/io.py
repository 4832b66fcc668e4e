"""Design files (JSON) and result summaries.

A design file holds one design in one of two forms:

- *design vector*: ``{"problem": "serial-parallel-3dof", "variant": "corrected", "x": [64 numbers]}``,
  evaluated through the problem's design map (geometry -> inertial parameters);
- *physical*: ``{"problem": ..., "parameters": {"mass": [5], "com_distance": [5],
  "com_angle": [5], "inertia": [5], "length": [5]}, "gains": [9]}``, evaluated with
  ``problem.simulate_physical`` (bypasses the geometry, the box and the static constraints).

``problem`` and ``variant`` are optional (the caller then chooses), and so is ``note``
(free text, e.g. where the values come from) and ``robust`` (the scenarios, statistic and
failure allowance of the robust run a design comes from: ``mechatron evaluate`` judges the
design over them). Any other top-level key is an error.

>>> from mechatron.io import example_design_path, load_design, evaluate_design
>>> from mechatron.problems import get_problem
>>> design = load_design(example_design_path("tm"))
>>> result = evaluate_design(get_problem("serial-parallel-3dof"), design)

This module imports no plotting library.
"""

from __future__ import annotations

import atexit
import contextlib
import importlib.resources
import json
import math
import os
import re
import stat
from pathlib import Path
from typing import Any

import numpy as np

from mechatron.atomic import write_bytes_atomic, write_json_atomic  # noqa: F401  (re-exported)
from mechatron.problems import get_problem, problem_names
from mechatron.problems.base import CoDesignProblem, SimulationResult

__all__ = [
    "DESIGN_KEYS",
    "EXAMPLE_DESIGNS",
    "PHYSICAL_FIELDS",
    "evaluate_design",
    "example_design_path",
    "reference_design",
    "load_design",
    "read_json_file",
    "read_limited",
    "replicate_design",
    "resolve_design_path",
    "result_summary",
    "save_design",
    "short_repr",
    "validate_design",
    "write_json_atomic",
]

DESIGN_KEYS = ("problem", "variant", "x", "parameters", "gains", "note", "robust")
"""Top-level keys accepted in a design file."""

PHYSICAL_FIELDS = {"mass": 5, "com_distance": 5, "com_angle": 5, "inertia": 5, "length": 5}
"""Fields of ``parameters`` in the physical form and their lengths (one value per link)."""

N_GAINS = 9

MAX_DESIGN_BYTES = 1 << 20
"""Largest design file read (bytes): a design is about 2 kB; anything far larger is not one."""

MAX_JSON_DEPTH = 32
"""Deepest nesting of arrays and objects accepted in a JSON file read here (run.json needs 5)."""
"""Length of ``gains`` in the physical form (``kp1, ki1, kd1, ..., kd3``)."""

EXAMPLE_DESIGNS = {
    "tm": "tm_design.json",  # seed 000 Table 6, triangle marker
    "sm": "sm_design.json",  # seed 000 Table 6, square marker
}
"""Bundled example designs (package data under ``mechatron/data``), by short name."""

_RESOURCES = contextlib.ExitStack()
atexit.register(_RESOURCES.close)


# -- paths ------------------------------------------------------------------------------
def example_design_path(name: str) -> Path:
    """Filesystem path of a bundled example design: ``"tm"`` or ``"sm"``."""
    if name not in EXAMPLE_DESIGNS:
        raise ValueError(f"unknown example design {name!r}; valid names: {', '.join(EXAMPLE_DESIGNS)}")
    ref = importlib.resources.files("mechatron") / "data" / EXAMPLE_DESIGNS[name]
    # A regular install gives a real path; a zipped one is extracted until exit.
    return Path(_RESOURCES.enter_context(importlib.resources.as_file(ref)))


def reference_design(problem: CoDesignProblem, name: str) -> dict | None:
    """``problem.reference_designs()[name]`` as a design dict (``problem``, ``variant``, ``x``,
    ``note``), or None when ``problem`` has no reference design of that name (e.g. five-bar's
    ``"synergetic"`` and ``"sequential"``, seed 001 Table 3)."""
    designs = getattr(problem, "reference_designs", None)
    if not callable(designs) or name not in designs():
        return None
    described = problem.describe() if callable(getattr(problem, "describe", None)) else {}
    design = {"x": np.asarray(designs()[name], dtype=float).tolist(), "note": f"reference design {name!r}"}
    for key in ("problem", "variant"):
        if key in described:
            design[key] = described[key]
    return validate_design(design, name, problem)


def resolve_design_path(spec: str | os.PathLike) -> Path:
    """``spec`` as a path: a bundled example's name (``"tm"``, ``"sm"``) unless a file of
    that name exists, else the path itself."""
    if isinstance(spec, str) and spec in EXAMPLE_DESIGNS and not Path(spec).exists():
        return example_design_path(spec)
    return Path(spec)


# -- validation -------------------------------------------------------------------------
def short_repr(value: Any, limit: int = 60) -> str:
    """``repr(value)`` cut to ``limit`` characters (an error message quoting untrusted input); a huge
    integer is described by its number of digits."""
    if isinstance(value, int) and not isinstance(value, bool) and abs(value) >= 10 ** 30:
        return f"an integer of {len(str(abs(value)))} digits"
    text = repr(value)
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _numbers(where: str, field: str, value: Any, length: int) -> list[float]:
    """``value`` as a list of ``length`` finite floats, or a ValueError naming ``field``."""
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if not isinstance(value, (list, tuple)):
        raise ValueError(f"{where}: {field} must be a list of {length} numbers, got {type(value).__name__}")
    if len(value) != length:
        raise ValueError(f"{where}: {field} must have {length} values, got {len(value)}")
    out = []
    for k, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float, np.integer, np.floating)):
            raise ValueError(f"{where}: {field}[{k}] must be a number, got {short_repr(v)}")
        try:
            value = float(v)
        except OverflowError:  # an integer beyond the float range, e.g. 10**400
            value = math.inf
        if not math.isfinite(value):
            raise ValueError(f"{where}: {field}[{k}] must be finite, got {short_repr(v)}")
        out.append(value)
    return out


def _n_var(problem: CoDesignProblem | None, name: str | None) -> int:
    """Design vector length: ``problem``'s, else that of the problem named (building it is cheap)."""
    if problem is not None:
        return int(problem.n_var)
    return int(get_problem(name or "serial-parallel-3dof").n_var)


def validate_design(design: Any, where: str = "design", problem: CoDesignProblem | None = None) -> dict:
    """Check a design mapping and return it normalised (lists of floats).

    ``where`` prefixes every error message (the file name). The length of ``x`` is
    ``problem.n_var`` when ``problem`` is given, else that of the problem the design
    names (default ``"serial-parallel-3dof"``).
    """
    if not isinstance(design, dict):
        raise ValueError(f"{where}: a design must be a JSON object, got {type(design).__name__}")
    unknown = [k for k in design if k not in DESIGN_KEYS]
    if unknown:
        raise ValueError(f"{where}: unknown key(s) {', '.join(short_repr(k) for k in unknown[:5])}; "
                         f"valid keys: {', '.join(DESIGN_KEYS)}")
    out: dict[str, Any] = {}
    for key in ("problem", "variant", "note"):
        if key in design:
            if not isinstance(design[key], str):
                raise ValueError(f"{where}: '{key}' must be a string, got {short_repr(design[key])}")
            out[key] = design[key]
    if "robust" in design:  # the scenarios of a robust run (checked where they are used)
        if not isinstance(design["robust"], dict):
            raise ValueError(f"{where}: 'robust' must be an object (a robust run's scenarios, statistic and "
                             f"max_failure_share), got {type(design['robust']).__name__}")
        out["robust"] = design["robust"]
    if "problem" in out and out["problem"] not in problem_names():
        raise ValueError(f"{where}: 'problem': unknown problem {short_repr(out['problem'])}; "
                         f"valid names: {', '.join(problem_names())}")
    has_x = "x" in design
    has_physical = "parameters" in design or "gains" in design
    if has_x and has_physical:
        raise ValueError(f"{where}: give either 'x' (design vector) or 'parameters' + 'gains' "
                         "(physical form), not both")
    if not has_x and not has_physical:
        raise ValueError(f"{where}: missing the design: give 'x' (design vector) or "
                         "'parameters' + 'gains' (physical form)")
    if has_x:
        n_var = _n_var(problem, out.get("problem"))
        out["x"] = _numbers(where, "'x'", design["x"], n_var)
        return out
    for key in ("parameters", "gains"):
        if key not in design:
            raise ValueError(f"{where}: the physical form needs both 'parameters' and 'gains'; '{key}' is missing")
    parameters = design["parameters"]
    if not isinstance(parameters, dict):
        raise ValueError(f"{where}: 'parameters' must be an object with keys {', '.join(PHYSICAL_FIELDS)}")
    missing = [k for k in PHYSICAL_FIELDS if k not in parameters]
    extra = [k for k in parameters if k not in PHYSICAL_FIELDS]
    if missing or extra:
        raise ValueError(f"{where}: 'parameters' must have exactly the keys {', '.join(PHYSICAL_FIELDS)}"
                         + (f"; missing {', '.join(missing)}" if missing else "")
                         + (f"; unknown {', '.join(extra)}" if extra else ""))
    out["parameters"] = {k: _numbers(where, f"'parameters.{k}'", parameters[k], n)
                         for k, n in PHYSICAL_FIELDS.items()}
    out["gains"] = _numbers(where, "'gains'", design["gains"], N_GAINS)
    return out


def load_design(path: str | os.PathLike, problem: CoDesignProblem | None = None) -> dict:
    """Read and validate a design file; returns the normalised design (see the module docstring).

    Raises ValueError naming the file and the offending field (e.g.
    ``"design.json: 'x' must have 64 values, got 63"``), or what is wrong with the file itself
    (not a regular file, over :data:`MAX_DESIGN_BYTES`, not UTF-8, not JSON, nested deeper than
    :data:`MAX_JSON_DEPTH`); FileNotFoundError if absent.
    """
    if Path(path).is_dir():
        raise ValueError(f"{os.fspath(path)} is a directory, not a design file; give a JSON design file "
                         f"(or a bundled example: {', '.join(EXAMPLE_DESIGNS)})")
    design = read_json_file(path, "a design file", MAX_DESIGN_BYTES)
    return validate_design(design, os.fspath(path), problem)


# -- reading untrusted files ---------------------------------------------------------------
def read_limited(path: str | os.PathLike, what: str, max_bytes: int) -> bytes:
    """The bytes of the regular file ``path``, refusing (ValueError naming ``path`` and ``what`` it
    should be) a directory, a device or pipe, or more than ``max_bytes`` bytes (only that much is
    read). FileNotFoundError if absent; other OS errors become ValueError naming the file."""
    where = os.fspath(path)
    try:
        info = os.stat(path)
    except FileNotFoundError:
        raise
    except OSError as error:
        raise ValueError(f"cannot read {where}: {error.strerror or error}") from None
    if stat.S_ISDIR(info.st_mode):
        raise ValueError(f"{where} is a directory, not {what}")
    if not stat.S_ISREG(info.st_mode):
        raise ValueError(f"{where} is not a regular file (a device or a pipe?), not {what}")
    if info.st_size > max_bytes:
        raise ValueError(f"{where} is larger than {max_bytes:,} bytes ({info.st_size:,}): too large for {what}")
    try:
        with open(path, "rb") as handle:
            data = handle.read(max_bytes + 1)
    except OSError as error:
        raise ValueError(f"cannot read {where}: {error.strerror or error}") from None
    if len(data) > max_bytes:
        raise ValueError(f"{where} is larger than {max_bytes:,} bytes: too large for {what}")
    return data


def _unique_keys(pairs: list) -> dict:
    """``json`` object hook refusing a key given twice (which value counts would be a guess)."""
    out = {}
    for key, value in pairs:
        if key in out:
            raise ValueError(f"the key {key[:40]!r} appears twice in one object")
        out[key] = value
    return out


def _depth(obj: Any) -> int:
    """Nesting depth of lists and dicts in ``obj`` (a scalar: 0), without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, (list, dict)):
            deepest = max(deepest, depth)
            stack.extend((v, depth + 1) for v in (value.values() if isinstance(value, dict) else value))
    return deepest


def read_json_file(path: str | os.PathLike, what: str, max_bytes: int, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """The JSON value in ``path`` (an untrusted file), read with bounds: at most ``max_bytes`` bytes
    (:func:`read_limited`), UTF-8, valid JSON, no key twice in an object, lists and objects nested at
    most ``max_depth`` deep. Any failure is one ValueError naming the file (``what`` says what it
    should have been, e.g. ``"a design file"``); FileNotFoundError if absent. Numbers are Python's
    (``NaN``, ``1e400`` -> inf, big integers): the caller checks their types and ranges."""
    where = os.fspath(path)
    data = read_limited(path, what, max_bytes)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ValueError(f"{where}: not a UTF-8 text file (byte {error.start}: {error.reason}), not {what}") from None
    try:
        value = json.loads(text, object_pairs_hook=_unique_keys)
    except json.JSONDecodeError as error:
        raise ValueError(f"{where}: invalid JSON at line {error.lineno}, column {error.colno}: {error.msg}") from None
    except RecursionError:
        raise ValueError(f"{where}: nested deeper than {max_depth} levels, not {what}") from None
    except ValueError as error:  # a repeated key, an integer of more than 4300 digits
        why = "an integer of more than 4,300 digits" if "integer string conversion" in str(error) else str(error)
        raise ValueError(f"{where}: invalid JSON: {why[:200]}") from None
    if _depth(value) > max_depth:
        raise ValueError(f"{where}: nested deeper than {max_depth} levels, not {what}")
    return value


def save_design(path: str | os.PathLike, *, problem: str = "serial-parallel-3dof", x=None,
                variant: str | None = None, parameters: dict | None = None, gains=None,
                note: str | None = None, robust: dict | None = None) -> dict:
    """Validate and write a design file atomically; returns the design written.

    Give ``x`` (design vector form, with an optional ``variant``) or ``parameters`` and
    ``gains`` (physical form). Arrays are accepted. ``robust``: the scenarios of the robust
    run the design comes from (``RunConfig.robust``), which ``mechatron evaluate`` uses.
    """
    design: dict[str, Any] = {"problem": problem}
    if variant is not None:
        design["variant"] = variant
    if note is not None:
        design["note"] = note
    if robust is not None:
        design["robust"] = robust
    if x is not None:
        design["x"] = np.asarray(x, dtype=float).tolist()
    if parameters is not None:
        design["parameters"] = {k: np.asarray(v, dtype=float).tolist() for k, v in parameters.items()}
    if gains is not None:
        design["gains"] = np.asarray(gains, dtype=float).tolist()
    design = validate_design(design, os.fspath(path))
    write_json_atomic(path, design)
    return design


# -- evaluation -------------------------------------------------------------------------
def evaluate_design(problem: CoDesignProblem, design: dict, record: bool = False) -> SimulationResult:
    """Simulate a design (a dict from :func:`load_design`) on ``problem``.

    The values may also be batched arrays (``x`` (N, n_var); ``parameters`` (N, 5) and
    ``gains`` (N, 9)), e.g. from :func:`replicate_design`; the result has N designs.

    The design vector form goes through ``problem.simulate(x)``, the physical form
    through ``problem.simulate_physical(**parameters, gains=...)``. The variant, the
    integrator etc. are those ``problem`` was built with; a ``"problem"`` named in the
    design must match ``problem`` (ValueError otherwise).
    """
    named = design.get("problem")
    describe = getattr(problem, "describe", None)
    if named is not None and callable(describe):
        actual = describe().get("problem")
        if actual is not None and actual != named:
            raise ValueError(f"the design is for problem {named!r}, not {actual!r}")
    if "x" in design:
        return problem.simulate(np.atleast_2d(np.asarray(design["x"], dtype=float)), record=record)
    if "parameters" in design:
        simulate_physical = getattr(problem, "simulate_physical", None)
        if simulate_physical is None:
            raise ValueError(f"{type(problem).__name__} does not accept designs in physical form")
        return simulate_physical(**physical_arguments(design), record=record)
    raise ValueError("a design needs 'x' or 'parameters' + 'gains'")


def physical_arguments(design: dict) -> dict[str, np.ndarray]:
    """A physical-form design as keyword arrays ``mass, com_distance, com_angle, inertia, length, gains``."""
    if "parameters" not in design:
        raise ValueError("the design is not in physical form ('parameters' + 'gains')")
    out = {k: np.asarray(v, dtype=float) for k, v in design["parameters"].items()}
    out["gains"] = np.asarray(design["gains"], dtype=float)
    return out


def replicate_design(design: dict, n: int, gain_jitter: float = 1e-3, seed: int = 0,
                     problem: CoDesignProblem | None = None) -> dict:
    """A batch of ``n`` copies of ``design`` whose gains are scaled by independent factors
    uniform in ``[1 - gain_jitter, 1 + gain_jitter]`` (e.g. for benchmarks: nearly the
    same closed loop, so every copy runs as long as the original).

    Returns a design dict with batched arrays (``x`` (n, n_var), or ``parameters``
    (n, 5) and ``gains`` (n, 9)), accepted by :func:`evaluate_design`. For the design
    vector form the gains are the variables of ``problem`` named ``kp<j>``, ``ki<j>``,
    ``kd<j>`` (e.g. five-bar's last six), or without ``problem`` the last nine variables.
    """
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    if not (0 <= gain_jitter < 1):
        raise ValueError(f"gain_jitter must be in [0, 1), got {gain_jitter}")
    rng = np.random.default_rng(seed)
    batch = {k: v for k, v in design.items() if k in ("problem", "variant", "note")}
    if "x" in design:
        x = np.tile(np.asarray(design["x"], dtype=float), (n, 1))
        columns = np.arange(x.shape[1] - N_GAINS, x.shape[1])
        if problem is not None:
            names = getattr(problem, "variable_names", None) or []
            columns = np.array([k for k, name in enumerate(names) if re.fullmatch(r"k[pid]\d+", str(name))], dtype=int)
        x[:, columns] *= rng.uniform(1 - gain_jitter, 1 + gain_jitter, (n, len(columns)))
        batch["x"] = x
        return batch
    gains = np.asarray(design["gains"], dtype=float)
    batch["parameters"] = {k: np.tile(np.asarray(v, dtype=float), (n, 1)) for k, v in design["parameters"].items()}
    batch["gains"] = gains * rng.uniform(1 - gain_jitter, 1 + gain_jitter, (n, gains.size))
    return batch


def _float(value) -> float | None:
    """A JSON-safe float (None for NaN or infinity)."""
    value = float(value)
    return value if math.isfinite(value) else None


def result_summary(problem: CoDesignProblem, result: SimulationResult, i: int = 0) -> dict:
    """Plain-python (JSON-able) summary of design ``i`` of ``result``.

    Keys: one per objective name (e.g. ``J1``, ``J2``), ``status``, ``failure``,
    ``violation_count``, ``constraint_distance``, ``max_abs_torque`` (per joint, N m),
    ``torque_limit`` (per joint, N m), ``samples`` (completed) and ``n_samples`` (of the
    time grid), the result's ``indices`` where it has them (five-bar: ``J1``, ``J2``, ``J3``),
    and ``problem`` (``problem.describe()`` where available). Non-finite
    numbers become ``None``.
    """
    n = len(result)
    if not -n <= i < n:
        raise IndexError(f"design index {i} out of range for {n} designs")
    summary: dict[str, Any] = {}
    for name, value in zip(problem.objective_names, result.objectives[i]):
        summary[str(name)] = _float(value)
    summary.update(
        status=str(result.status[i]),
        failure=str(result.failure[i]),
        violation_count=int(result.violation_count[i]),
        constraint_distance=_float(result.constraint_distance[i]),
        max_abs_torque=[_float(v) for v in result.max_abs_torque[i]],
        torque_limit=[float(v) for v in problem.settings.input_limit],
        samples=int(result.samples[i]),
        n_samples=int(problem.settings.n_steps + 1),
    )
    for name, values in (getattr(result, "indices", None) or {}).items():  # e.g. five-bar's J1, J2, J3
        summary[str(name)] = _float(values[i])
    describe = getattr(problem, "describe", None)
    if callable(describe):
        summary["problem"] = json.loads(json.dumps(describe(), default=float))
    return summary
