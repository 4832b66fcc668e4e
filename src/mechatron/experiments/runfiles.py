"""Run files: the tables written (CSV helpers, Pareto designs) and reading a run directory's files
(untrusted input: a run directory may come from anywhere)."""

from __future__ import annotations

import contextlib
import csv
import datetime as _dt
import io
import json
import math
import os
from pathlib import Path
from typing import Any

import numpy as np

from mechatron.algorithms.engine import column_names
from mechatron.io import read_json_file, read_limited, short_repr
from mechatron.problems import problem_names
from mechatron.experiments.config import BEST, FRONTS, HISTORY, LOCK, PARETO, PYMOO_PREFIX, RUN_JSON, CheckpointError, RunConfig, RunError, RunFileError, RunInUseError, _RUN_FILES, _is_int
from mechatron.experiments.lock import _refuse_if_locked
from mechatron.experiments.recorded import kernel_change, kernel_note, problem_as_recorded


# -- low-level file helpers ------------------------------------------------------------
def _cell(value) -> str:
    kind = type(value)  # the common exact types first (a history has thousands of cells), as below
    if kind is float:
        return repr(value)
    if kind is int:
        return str(value)
    if value is None:
        return ""
    if isinstance(value, (bool, np.bool_)):
        return str(bool(value))
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return repr(float(value))
    return str(value)


def _csv_lines(rows) -> str:
    """The CSV lines of ``rows`` (each a sequence of values, written by :func:`_cell`)."""
    buffer = io.StringIO()
    writer = csv.writer(buffer, lineterminator="\n")
    for row in rows:
        writer.writerow([_cell(v) for v in row])
    return buffer.getvalue()


def _csv_bytes(header: list[str], rows) -> bytes:
    return (_csv_lines([header]) + _csv_lines(rows)).encode("utf-8")


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).isoformat(timespec="seconds")


def _existing_run_files(out_dir: Path) -> list[str]:
    return [name for name in _RUN_FILES if (out_dir / name).exists()]


def _remove_stale_temporaries(out_dir: Path) -> None:
    """Temporary files a killed writer left behind (only ever called under the lock)."""
    for name in _RUN_FILES:
        for tmp in out_dir.glob(f".{name}.*.tmp"):
            with contextlib.suppress(OSError):
                tmp.unlink()


# -- problem-dependent names and tables ---------------------------------------------------
_names = column_names  # problem.<attr> as n strings, else prefix1 .. prefixn


def _describe(problem, config: RunConfig) -> dict:
    describe = getattr(problem, "describe", None)
    if callable(describe):
        described = json.loads(json.dumps(describe(), default=float))
        layout = getattr(problem, "theta_layout", None)
        if layout is not None and isinstance(described, dict):
            described.setdefault("theta_layout", layout.to_dict())  # the names of the kernels' theta
        return described
    return {"problem": config.problem, "class": type(problem).__name__, "n_var": int(problem.n_var),
            "n_obj": int(problem.n_obj), "n_ieq_constr": int(getattr(problem, "n_ieq_constr", 0)),
            "n_eq_constr": int(getattr(problem, "n_eq_constr", 0)), "options": config.problem_options}


def _pareto_table(problem, X: np.ndarray, F: np.ndarray) -> tuple[list[str], list[np.ndarray]]:
    """Column names and (n,) columns of the archive table."""
    header = _names(problem, "variable_names", "x", X.shape[1]) + _names(problem, "objective_names", "f", F.shape[1])
    columns = [X[:, k] for k in range(X.shape[1])] + [F[:, k] for k in range(F.shape[1])]
    physical = getattr(problem, "physical_parameters", None)
    if callable(physical):
        probe = X if len(X) else np.asarray(problem.xl, dtype=float)[None, :]
        values = physical(probe)
        for key, value in values.items():
            value = np.asarray(value, dtype=float).reshape(len(probe), -1)[: len(X)]
            for j in range(value.shape[1]):
                header.append(f"{key}_{j + 1}")
                columns.append(value[:, j])
    return header, columns


def design_from_pareto(out_dir: str | os.PathLike, row: int) -> dict:
    """Row ``row`` (0 = the first archive member) of a completed run's ``pareto.csv`` as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x`` (the exact design vector) and a ``note`` naming the run, the row and its objectives.

    The files are checked first (:func:`read_run_info`, :func:`read_pareto`): RunError for an
    unfinished run (saying how to finish it) or a run on a pymoo test problem, RunFileError naming
    the file for a damaged one, ValueError for a row out of range."""
    out = Path(out_dir)
    info = read_run_info(out)
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"{out} is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    try:  # a run on a retired kernel: its designs are exact, and evaluated now on the current kernel
        n_var = int(problem_as_recorded(config, info, out, accept_kernel_change=True).n_var)
    except (ValueError, CheckpointError) as error:
        raise RunFileError(f"{out / RUN_JSON}: its 'config' cannot build the problem ({error}); it was left "
                           f"untouched") from None
    variables = info.get("variable_names") or []
    if len(variables) != n_var:
        raise RunFileError(f"{out / RUN_JSON}: 'variable_names' must name the {n_var} variables of {config.problem}, "
                           f"got {len(variables)}; it was left untouched")
    header, values = read_pareto(out, info)
    if not len(values):
        raise RunError(f"{out / PARETO} has no rows: the run's archive is empty")
    if not (_is_int(row) and 0 <= row < len(values)):
        raise ValueError(f"row must be an integer in 0..{len(values) - 1} (the rows of {out / PARETO}), got {row!r}")
    x = values[row, [header.index(name) for name in variables]]
    objectives = ", ".join(f"{name} = {float(values[row, header.index(name)])!r}" for name in info["objective_names"])
    note = kernel_note(kernel_change(config, info, out))
    return run_design(info, x, f"row {row} of {out / PARETO} ({objectives})" + (f"; {note}" if note else ""))


def run_design(info: dict, x, note: str) -> dict:
    """Design vector ``x`` (n_var,) of the run described by ``info`` (its ``run.json``) as a design
    dict for :func:`mechatron.io.save_design`: ``problem``, ``variant`` (where the run set one),
    ``x``, ``note`` and ``robust`` (a robust run's scenarios). RunError for a run on a pymoo test problem."""
    config = RunConfig.from_dict(info["config"])
    if config.problem.startswith(PYMOO_PREFIX):
        raise RunError(f"this is a run on {config.problem}; design files are for {', '.join(problem_names())}")
    design = {"problem": config.problem, "x": [float(v) for v in x], "note": note}
    if "variant" in config.problem_options:
        design["variant"] = config.problem_options["variant"]
    if config.robust is not None:  # `mechatron evaluate --design` judges it over the same scenarios
        design["robust"] = config.robust
    return design


# -- reading run files (untrusted input: a run directory may come from anywhere) --------------
MAX_RUN_JSON_BYTES = 16 << 20
"""Largest ``run.json`` / ``best.json`` read (bytes); a run.json is a few kB (robust scenarios: more)."""

MAX_TABLE_BYTES = 256 << 20
"""Largest ``pareto.csv`` / ``history.csv`` / ``fronts.npz`` read (bytes)."""

RUN_STATUSES = ("running", "interrupted", "failed", "complete")
_HISTORY_TEXT = ("phase", "sqp_message")  # the history columns that hold text (hybrid, de)


def _is_number(value) -> bool:
    """An int or float (not a bool) within the float range."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return False
    return not isinstance(value, int) or abs(value) <= 2 ** 1023


def _is_finite_number(value) -> bool:
    return _is_number(value) and math.isfinite(float(value))


class _Fields:
    """Type and range checks of one JSON object read from ``path``; each failure is one
    :class:`RunFileError` naming the file and the field (``where`` prefixes field names)."""

    def __init__(self, path: Path, data: Any, where: str = ""):
        self.path, self.data, self.where = path, data, where

    def fail(self, key: str, want: str, value: Any = None, got: bool = True):
        detail = f", got {short_repr(value)}" if got else ""
        raise RunFileError(f"{self.path}: '{self.where}{key}' must be {want}{detail}; it was left untouched")

    def get(self, key: str, kind: str, required: bool = False, **bounds) -> Any:
        """``data[key]`` checked as ``kind`` (``str``, ``int``, ``number``, ``dict``, ``names``:
        a list of distinct strings, ``numbers``: a list of numbers or None), or None if absent
        (an error if ``required``). ``low``/``choices`` bound ints, numbers and strings; ``none``
        allows null."""
        if key not in self.data:
            if required:
                raise RunFileError(f"{self.path}: '{self.where}{key}' is missing; it was left untouched")
            return None
        value = self.data[key]
        if value is None and bounds.get("none"):
            return None
        ok = {"str": isinstance(value, str), "dict": isinstance(value, dict), "int": _is_int(value),
              "number": _is_finite_number(value),
              "names": isinstance(value, list) and all(isinstance(v, str) for v in value)
              and len(set(value)) == len(value),
              "numbers": isinstance(value, list) and all(v is None or _is_number(v) for v in value)}[kind]
        want = {"str": "a string", "dict": "an object", "int": "an integer", "number": "a finite number",
                "names": "a list of distinct strings", "numbers": "a list of numbers"}[kind]
        if ok and "low" in bounds and value < bounds["low"]:
            ok, want = False, f"{want} >= {bounds['low']}"
        if ok and "choices" in bounds and value not in bounds["choices"]:
            ok, want = False, f"one of {', '.join(map(repr, bounds['choices']))}"
        if ok and kind == "names" and bounds.get("nonempty") and not value:
            ok, want = False, "a non-empty list of distinct strings"
        if not ok:
            self.fail(key, want + (" or null" if bounds.get("none") else ""), value)
        return value

    def sub(self, key: str, required: bool = False, none: bool = False) -> "_Fields | None":
        value = self.get(key, "dict", required=required, none=none)
        return None if value is None else _Fields(self.path, value, f"{self.where}{key}.")


def _check_run_info(path: Path, info: Any) -> dict:
    """``info`` (parsed ``run.json``) checked field by field (module docstring), or RunFileError."""
    if not isinstance(info, dict) or not isinstance(info.get("config"), dict):
        raise RunFileError(f"{path} does not describe a run (no 'config'); it was left untouched")
    f = _Fields(path, info)
    try:
        RunConfig.from_dict(info["config"])
    except (TypeError, ValueError) as error:
        raise RunFileError(f"{path}: 'config' is not a valid run configuration ({str(error)[:300]}); "
                           f"it was left untouched") from None
    status = f.get("status", "str", required=True, choices=RUN_STATUSES)
    f.get("error", "str")
    f.get("seed", "int", low=0)
    f.get("mechatron_version", "str")
    f.get("simulations_per_evaluation", "int", low=1)
    for key in ("engine_config", "versions"):
        f.get(key, "dict")
    problem = f.sub("problem")
    if problem is not None:
        problem.get("kernel", "str")
    for key in ("variable_names", "objective_names", "objective_labels"):
        f.get(key, "names", nonempty=key != "variable_names")
    timings = f.sub("timings")
    if timings is not None:
        for key in ("created", "last_started", "finished"):
            timings.get(key, "str", none=True)
        elapsed = timings.get("elapsed_seconds", "number", low=0)
        evaluating = timings.get("evaluation_seconds", "number", low=0)  # absent in runs before it was recorded
        if elapsed is not None and evaluating is not None and evaluating > elapsed * (1 + 1e-9) + 1e-6:
            timings.fail("evaluation_seconds", f"a number of seconds <= elapsed_seconds ({elapsed})", evaluating)
        timings.get("sessions", "int", low=1)
    files = f.sub("files")
    if files is not None:
        for key in files.data:
            name = files.get(key, "str")
            if Path(name).name != name or name in ("", ".", ".."):
                files.fail(key, "a file name in the run directory", name)
    summary = f.sub("summary", none=True)
    if summary is not None:
        for key in ("generations", "evaluations", "failed_evaluations", "archive_size"):
            summary.get(key, "int", required=key == "archive_size", low=0)
        summary.get("elapsed_seconds", "number", low=0)
        best = summary.sub("best", none=True)
        if best is not None:
            best.get("F", "numbers", required=True)
            best.get("status", "str", required=True, choices=("feasible", "infeasible", "failed"))
            best.get("found_by", "str", required=True)
            best.get("sqp_iterations", "int", low=0, none=True)
    return info


def read_run_info(out_dir: str | os.PathLike) -> dict:
    """The contents of ``out_dir/run.json``, checked: every field the readers use has its type and
    range (``status`` one of :data:`RUN_STATUSES`, ``config`` a valid :class:`RunConfig`, counts
    non-negative integers, ``timings`` an object, names lists of strings, ...), the file at most
    :data:`MAX_RUN_JSON_BYTES` bytes and :data:`~mechatron.io.MAX_JSON_DEPTH` deep.

    :class:`RunError` if absent; :class:`RunFileError` (a :class:`CheckpointError`) naming the file
    and the field if it is unreadable, corrupt or of wrong types. The file is never modified.
    """
    path = Path(out_dir) / RUN_JSON
    if not path.exists():
        raise RunError(f"{Path(out_dir)} holds no run ({RUN_JSON} is missing)")
    try:
        info = read_json_file(path, "a run's run.json", MAX_RUN_JSON_BYTES)
    except (OSError, ValueError) as error:  # the message names the file
        raise RunFileError(f"{error}; it was left untouched") from None
    return _check_run_info(path, info)


def _require_complete(out: Path, info: dict, needs: str) -> None:
    """RunError unless ``info`` (run.json of ``out``) says complete: what ``needs`` waits for, and the way on."""
    status = info["status"]
    if status == "complete":
        return
    try:
        _refuse_if_locked(out)
    except RunInUseError as error:
        raise RunError(f"the run in {out} is unfinished: {error}; {needs} is written when it completes") from None
    why = {"failed": f"it failed ({short_repr(info.get('error', 'no error recorded'), 200)})",
           "interrupted": "it was interrupted",
           "running": "run.json says running, but no process runs there (it was killed)"}[status]
    raise RunError(f"the run in {out} is unfinished: {why}; {needs} is written when it completes. "
                   f"Finish it with `mechatron resume {out}`")


def _decode_text(path: Path, what: str) -> str:
    try:
        data = read_limited(path, what, MAX_TABLE_BYTES)
    except FileNotFoundError:
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)") from None
    except ValueError as error:
        raise RunFileError(f"{error}; it was left untouched") from None
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise RunFileError(f"{path} is not UTF-8 text (byte {error.start}: garbage or a binary file), not {what}; "
                           f"it was left untouched") from None
    if "\x00" in text:
        raise RunFileError(f"{path} contains NUL bytes (garbage or a binary file), not {what}; it was left untouched")
    return text


def _csv_rows(path: Path, what: str) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the CSV file ``path``, each row as long as the header, or RunFileError."""
    text = _decode_text(path, what)
    try:
        rows = list(csv.reader(io.StringIO(text, newline="")))
    except csv.Error as error:
        raise RunFileError(f"{path} is not a valid CSV file ({error}); it was left untouched") from None
    if not rows or not rows[0]:
        raise RunFileError(f"{path} is empty (no header), not {what}; it was left untouched")
    header = rows[0]
    if len(set(header)) != len(header):
        repeated = next(name for name in header if header.count(name) > 1)
        raise RunFileError(f"{path}: the column {short_repr(repeated)} appears twice in the header; it was left untouched")
    for k, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise RunFileError(f"{path}: line {k} has {len(row)} values, the header {len(header)} (a short or "
                               f"truncated row); it was left untouched")
    return header, rows[1:]


def read_pareto(out_dir: str | os.PathLike, info: dict | None = None) -> tuple[list[str], np.ndarray]:
    """The header and values (n, columns) of a completed run's ``pareto.csv``, checked against its
    ``run.json`` (``info``, read if not given): the run is complete (else RunError saying how to
    finish it), every variable and objective it names is a column, every row is complete, every
    cell a number (the design variables finite), and the rows are as many as run.json's
    ``summary.archive_size``. Any failure is a :class:`RunFileError` naming the file; nothing is
    modified."""
    out = Path(out_dir)
    info = read_run_info(out) if info is None else info
    _require_complete(out, info, PARETO)
    path = out / PARETO
    header, rows = _csv_rows(path, "a run's pareto.csv")
    names = {"variable": info.get("variable_names") or [], "objective": info.get("objective_names") or []}
    if not names["objective"]:
        raise RunFileError(f"{out / RUN_JSON} names no objectives ('objective_names' is missing), so {path} "
                           f"cannot be read; it was left untouched")
    for kind, listed in names.items():
        missing = [n for n in listed if n not in header]
        if missing:
            raise RunFileError(f"{path} lacks the {kind} column(s) {', '.join(map(short_repr, missing[:5]))} that "
                               f"{RUN_JSON} names; it was left untouched")
    values = np.empty((len(rows), len(header)), dtype=float)
    finite = {header.index(n) for n in names["variable"]}
    for i, row in enumerate(rows):
        for j, cell in enumerate(row):
            try:
                values[i, j] = float(cell)
            except ValueError:
                values[i, j] = math.nan
                ok = False
            else:
                ok = j not in finite or math.isfinite(values[i, j])
            if not ok:
                raise RunFileError(f"{path}: line {i + 2}, column {short_repr(header[j])}: {short_repr(cell)} is not "
                                   f"{'a finite number' if j in finite else 'a number'}; it was left untouched")
    recorded = (info.get("summary") or {}).get("archive_size")
    if recorded is not None and len(rows) != recorded:
        raise RunFileError(f"{path} has {len(rows)} rows but {RUN_JSON} records {recorded} archive members: the file "
                           f"and the run disagree (a truncated or replaced file?); it was left untouched")
    return header, values


def load_front(out_dir: str | os.PathLike) -> tuple[np.ndarray, list[str]]:
    """Objectives ``F`` (n, m) of a completed run's ``pareto.csv`` and their names (checked: :func:`read_pareto`)."""
    info = read_run_info(out_dir)
    header, values = read_pareto(out_dir, info)
    names = list(info["objective_names"])
    return values[:, [header.index(n) for n in names]].reshape(len(values), len(names)), names


def _history_cell(path: Path, line: int, column: str, cell: str):
    """A history.csv cell as written by ``_cell``: None (empty), bool, int, float, or text in ``_HISTORY_TEXT``."""
    if column in _HISTORY_TEXT:
        return cell or None
    if cell == "":
        return None
    if cell in ("True", "False"):
        return cell == "True"
    try:
        return int(cell) if cell.lstrip("-").isdigit() and len(cell) < 20 else float(cell)
    except ValueError:
        raise RunFileError(f"{path}: line {line}, column {short_repr(column)}: {short_repr(cell)} is not a number; "
                           f"it was left untouched") from None


def read_history(out_dir: str | os.PathLike) -> list[dict]:
    """The rows of ``out_dir/history.csv``, one dict per generation with typed values (int, float,
    bool, None for an empty cell, text in ``phase`` and ``sqp_message``), checked: ``generation`` and
    ``evaluations`` are non-negative integers in every row, never decreasing. Any failure is a
    :class:`RunFileError` naming the file, the line and the column; nothing is modified."""
    path = Path(out_dir) / HISTORY
    header, rows = _csv_rows(path, "a run's history.csv")
    missing = [n for n in ("generation", "evaluations") if n not in header]
    if missing:
        raise RunFileError(f"{path} lacks the column(s) {', '.join(missing)}; it was left untouched")
    out, last = [], {"generation": 0, "evaluations": 0}
    for line, row in enumerate(rows, start=2):
        record = {name: _history_cell(path, line, name, cell) for name, cell in zip(header, row)}
        for name in last:
            value = record[name]
            if not _is_int(value) or value < last[name]:
                raise RunFileError(f"{path}: line {line}, column {name!r}: {short_repr(value)} is not an integer >= "
                                   f"{last[name]} (the row before); it was left untouched")
            last[name] = value
        out.append(record)
    return out


def read_best(out_dir: str | os.PathLike) -> dict:
    """``out_dir/best.json`` (hybrid and de runs), checked: ``x`` a list of finite numbers, ``F`` of
    numbers or null, ``status`` feasible, infeasible or failed, counts non-negative integers.
    RunFileError naming the file and the field otherwise; nothing is modified."""
    path = Path(out_dir) / BEST
    try:
        best = read_json_file(path, "a run's best.json", MAX_RUN_JSON_BYTES)
    except FileNotFoundError:
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)") from None
    except (OSError, ValueError) as error:  # the message names the file
        raise RunFileError(f"{error}; it was left untouched") from None
    if not isinstance(best, dict):
        raise RunFileError(f"{path} must hold a JSON object, got {type(best).__name__}; it was left untouched")
    f = _Fields(path, best)
    x = f.get("x", "numbers", required=True)
    if not all(_is_finite_number(v) for v in x):
        f.fail("x", "a list of finite numbers", x)
    f.get("F", "numbers", required=True)
    f.get("status", "str", required=True, choices=("feasible", "infeasible", "failed"))
    f.get("violation_count", "int", low=0)
    f.get("constraint_distance", "number", none=True)
    f.get("found_by", "str", required=True)
    for key in ("objective_names", "variable_names"):
        f.get(key, "names")
    sqp = f.sub("sqp", none=True)
    if sqp is not None:
        for key in ("iterations", "evaluations", "fd_evaluations"):
            sqp.get(key, "int", low=0)
        for key in ("message", "gradients", "start_status"):
            sqp.get(key, "str", none=True)
        sqp.get("start_J", "number", none=True)
    return best


def read_fronts(out_dir: str | os.PathLike, n_obj: int) -> tuple[np.ndarray, list[np.ndarray]]:
    """``out_dir/fronts.npz``: ``evaluations`` (K,) never decreasing and the fronts ``F_k`` (n_k, n_obj),
    read without pickles; RunFileError naming the file otherwise (nothing is modified)."""
    import zipfile

    path = Path(out_dir) / FRONTS
    if not path.exists():
        raise RunFileError(f"{path} is missing: the run directory is damaged (restore it from a copy)")
    if not path.is_file() or path.stat().st_size > MAX_TABLE_BYTES:
        raise RunFileError(f"{path} is not a regular file of at most {MAX_TABLE_BYTES:,} bytes, not a run's "
                           f"fronts.npz; it was left untouched")
    try:
        with zipfile.ZipFile(path) as archive:
            if sum(i.file_size for i in archive.infolist()) > MAX_TABLE_BYTES:
                raise ValueError(f"it unpacks to more than {MAX_TABLE_BYTES:,} bytes")
        with np.load(path, allow_pickle=False) as data:
            evaluations = np.asarray(data["evaluations"])
            if evaluations.ndim != 1 or evaluations.dtype.kind not in "iu" or np.any(np.diff(evaluations) < 0) \
                    or np.any(evaluations < 0):
                raise ValueError("'evaluations' must be a never decreasing list of non-negative integers")
            fronts = []
            for k in range(len(evaluations)):
                F = np.asarray(data[f"F_{k}"])
                if F.ndim != 2 or F.shape[1] != n_obj or F.dtype.kind != "f":
                    raise ValueError(f"'F_{k}' must be an (n, {n_obj}) float array, got shape {F.shape} {F.dtype}")
                fronts.append(F)
    except (OSError, ValueError, KeyError, EOFError, MemoryError, zipfile.BadZipFile) as error:
        raise RunFileError(f"{path} is unreadable or corrupt ({short_repr(str(error), 200)}); it was left untouched") \
            from None
    return evaluations, fronts


def check_output_file(path: str | os.PathLike, force: bool = False) -> Path:
    """``path`` if a command may write a user-named file there, else :class:`RunError` saying why:
    it is a directory; its folder is missing; it is a file of a run directory's own (``run.json``,
    ``pareto.csv``, the checkpoint, ..., their temporaries, the lock: in any folder that holds a run,
    symlinks resolved; never, even with ``force``); it has other names (hard links: one may be a
    run's file); or it exists and ``force`` is not set. Touches nothing."""
    path = Path(path)
    target = path.resolve()  # symlinks, "..", in every part of the path
    if target.is_dir():
        raise RunError(f"cannot write {path}: it is a directory; give a file name")
    if not target.parent.is_dir():
        raise RunError(f"cannot write {path}: no directory {path.parent}")
    name = target.name
    own = name in _RUN_FILES or name == LOCK or any(name.startswith(f".{n}.") and name.endswith(".tmp")
                                                     for n in _RUN_FILES)
    if own and _existing_run_files(target.parent):
        shown = f"{path} (that is {target})" if target != path.absolute() else str(path)
        raise RunError(f"refusing to write {shown}: it is a file of the run in {target.parent}, and a run's files "
                       f"are never overwritten (not even with --force); choose another file name")
    if path.is_symlink() or path.exists():
        if target.exists() and target.stat().st_nlink > 1:
            raise RunError(f"refusing to write {path}: the file has other names (hard links), one of which may be a "
                           f"run's file; choose another file name")
        if not force:
            raise RunError(f"{path} exists; give --force to overwrite it, or choose another file name")
    return path
