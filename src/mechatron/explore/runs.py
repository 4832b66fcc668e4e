"""Run directories as the explorer sees them: read tolerantly, refreshed as files change.

A :class:`RunView` follows one run directory (:mod:`mechatron.experiments.runner`):
``run.json``, ``history.csv`` and the front, from ``pareto.csv`` once the run is complete,
else from ``front_live.npz``, the front the runner writes at each checkpoint (a live run;
:func:`~mechatron.experiments.runner.load_live_front`). A file that is missing, half-written
or corrupt never raises: the view keeps what it last read and says what is wrong in
``message``. Every file is read as data (JSON, CSV, ``.npz`` without pickle); the checkpoint
is never read, so opening a run directory from anywhere runs none of its contents.

This module imports no web framework and no plotting library.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import threading
from pathlib import Path

import numpy as np

from mechatron.experiments.runner import (
    BEST,
    FRONT_LIVE,
    HISTORY,
    PARETO,
    RUN_JSON,
    CheckpointError,
    RunConfig,
    load_live_front,
    problem_as_recorded,
)
from mechatron.experiments.recorded import kernel_change, kernel_note
from mechatron.problems.base import FAILED_OBJECTIVE

SERVED_FILES = (RUN_JSON, PARETO, HISTORY, BEST, "front.png")
"""The files of a run directory the explorer serves for download (nothing else)."""


_BOOLEANS = {"True": 1.0, "False": 0.0}  # how the runner writes a bool cell (history.csv's best_feasible)


def read_csv_rows(text: str, text_columns=()) -> tuple[list[str], np.ndarray, int]:
    """Header, float rows (n, n_columns) of CSV ``text`` and the number of data lines dropped,
    tolerating a file being written: a last line without its newline, rows of the wrong width
    and unparsable cells are dropped (empty cells are NaN, True/False 1/0). Columns named in ``text_columns``
    are not parsed (NaN). ``([], (0, 0), 0)`` for an empty text."""
    if not text.strip():
        return [], np.zeros((0, 0)), 0
    dropped = 0
    if not text.endswith("\n"):
        cut = text.rfind("\n") + 1
        dropped += bool(cut) and bool(text[cut:].strip())  # the last line is still being written
        text = text[:cut]
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return [], np.zeros((0, 0)), 0
    header, body = rows[0], []
    text_at = {k for k, name in enumerate(header) if name in text_columns}
    for row in rows[1:]:
        if len(row) != len(header):
            dropped += 1
            continue
        try:
            body.append([np.nan if v == "" or k in text_at else _BOOLEANS[v] if v in _BOOLEANS else float(v)
                         for k, v in enumerate(row)])
        except ValueError:
            dropped += 1
            continue
    return header, np.array(body, dtype=float).reshape(len(body), len(header)), dropped


def read_csv_table(text: str, text_columns=()) -> tuple[list[str], np.ndarray]:
    """Header and float rows (n, n_columns) of CSV ``text`` (:func:`read_csv_rows` without the count)."""
    header, table, _ = read_csv_rows(text, text_columns)
    return header, table


HISTORY_TEXT_COLUMNS = ("phase", "sqp_message")
"""Columns of ``history.csv`` that hold words, not numbers (hybrid runs: "de"/"sqp", the SQP's message)."""

NO_FRONT_YET = "no feasible design yet"
"""What the page says of a run whose front is empty."""


def _stamp(path: Path):
    try:
        st = path.stat()
    except OSError:
        return None
    return (st.st_mtime_ns, st.st_size)


class RunView:
    """One run directory, re-read when its files change (:meth:`refresh`).

    Attributes
    ----------
    path : the run directory; label : its name for legends
    info : ``run.json`` (dict) or None; status : ``"running"``, ``"complete"``, ... or ``"unreadable"``
    objective_names, variable_names : from ``run.json``; objective_labels : {name: label with
        meaning and units} where ``run.json`` gives one
    X : (n, n_var) front designs; F : (n, n_obj) their objectives; rows : (n,) their row in the
        source; source : where the front comes from (``"pareto.csv"``, ``"checkpoint (generation g)"``)
    history : dict column -> (n_generations,) floats from ``history.csv`` (text columns NaN)
    best : ``best.json`` of a single-objective run (hybrid, de) checked (``x`` (n_var,) floats,
        ``F`` (n_obj,) floats or None, ``status``), else None
    recorded_size : the number of front designs ``run.json`` records (``summary.archive_size``) or None
    message : what is wrong or missing ("" when all is well; :data:`NO_FRONT_YET` while the
        front is empty); version : increases at each change
    """

    def __init__(self, path: str | os.PathLike, label: str | None = None):
        self.path = Path(path)
        self.label = label or self.path.name or str(self.path)
        self.info: dict | None = None
        self.status = "unreadable"
        self.objective_names: list[str] = []
        self.objective_labels: dict[str, str] = {}
        self.variable_names: list[str] = []
        self.X = np.zeros((0, 0))
        self.F = np.zeros((0, 0))
        self.rows = np.zeros(0, dtype=int)
        self.source = ""
        self.history: dict[str, np.ndarray] = {}
        self.best: dict | None = None
        self.recorded_size: int | None = None
        self.message = ""
        self._info_problems: list[str] = []
        self._history_problems: list[str] = []
        self._front_problems: list[str] = []
        self.version = 0
        self._stamps: dict = {}
        self._problem = None
        self._lock = threading.Lock()
        self.refresh()

    # -- reading ------------------------------------------------------------------------
    def refresh(self) -> bool:
        """Re-read what changed on disk; True if anything did."""
        with self._lock:
            stamps = {name: _stamp(self.path / name) for name in (RUN_JSON, HISTORY, PARETO, FRONT_LIVE, BEST)}
            if stamps == self._stamps:
                return False
            changed = {name for name in stamps if stamps[name] != self._stamps.get(name)}
            self._stamps = stamps
            if not self.path.is_dir():
                self.message = f"{self.path} is not a directory (missing or a file): give a run directory"
                self.status = "unreadable"
                self.version += 1
                return True
            if RUN_JSON in changed or self.info is None:
                self._info_problems = self._read_info()
            if self.info is None:
                self.message = "; ".join(self._info_problems)
                self.version += 1
                return True
            if HISTORY in changed:
                self._history_problems = self._read_history()
            if changed & {PARETO, FRONT_LIVE, BEST, RUN_JSON}:
                self._front_problems = self._read_front()
                if not len(self.F) and not self._front_problems:  # a live run before its first feasible design
                    self._front_problems = [f"{NO_FRONT_YET}: the front appears here as soon as the run's "
                                            f"archive holds one"]
            problems = self._info_problems + self._history_problems + self._front_problems
            self.message = "; ".join(p for p in problems if p)
            self.version += 1
            return True

    def _read_info(self) -> list[str]:
        path = self.path / RUN_JSON
        if not path.exists():
            what = "is empty" if not any(self.path.iterdir()) else "holds no run"
            return [f"{self.path} {what} ({RUN_JSON} is missing): give a directory written by `mechatron optimize` "
                    f"or `mechatron demo`"]
        try:
            info = json.loads(path.read_text(encoding="utf-8"))
            if not isinstance(info, dict) or not isinstance(info.get("config"), dict):
                raise ValueError("it has no 'config'")
            RunConfig.from_dict(info["config"])
        except (OSError, UnicodeDecodeError, ValueError) as error:  # JSONDecodeError is a ValueError
            self._stamps[RUN_JSON] = None  # read it again next time
            if self.info is not None:
                return [f"{path} could not be read just now ({error}); showing what was read before"]
            return [f"{path} is corrupt or not a run description ({error})"]
        self.info = info
        self.status = str(info.get("status", "unknown"))
        self.objective_names = [str(n) for n in info.get("objective_names") or []]
        labels = info.get("objective_labels")
        self.objective_labels = {n: str(label) for n, label in zip(self.objective_names, labels)
                                 if isinstance(label, str)} if isinstance(labels, list) else {}
        self.variable_names = [str(n) for n in info.get("variable_names") or []]
        summary = info.get("summary")
        size = summary.get("archive_size") if isinstance(summary, dict) else None
        self.recorded_size = size if isinstance(size, int) and not isinstance(size, bool) and size >= 0 else None
        return []

    def _read_history(self) -> list[str]:
        path = self.path / HISTORY
        if not path.exists():
            return []  # not yet written (before the first checkpoint)
        try:
            header, table = read_csv_table(path.read_text(encoding="utf-8"), HISTORY_TEXT_COLUMNS)
        except (OSError, UnicodeDecodeError, csv.Error) as error:  # csv.Error: e.g. a NUL byte
            return [f"{path} is unreadable ({error})"]
        self.history = {name: table[:, k] for k, name in enumerate(header)}
        return []

    def _read_front(self) -> list[str]:
        pareto, live = self.path / PARETO, self.path / FRONT_LIVE
        if self.status == "complete" and pareto.exists():
            return self._read_pareto(pareto)
        if live.exists():
            return self._read_live_front()
        if self.status == "complete":
            return [f"the run is complete but {pareto} is missing: the directory is damaged"]
        return []  # a run that has not checkpointed yet

    def _set_front(self, X, F, rows, source) -> None:
        """Keep the feasible, finite members of ``X`` (n, n_var), ``F`` (n, n_obj) (n may be 0)."""
        X, F = np.asarray(X, dtype=float), np.asarray(F, dtype=float)
        X = X.reshape(len(X), X.shape[1] if X.ndim == 2 and X.size else len(self.variable_names))
        F = F.reshape(len(F), F.shape[1] if F.ndim == 2 and F.size else len(self.objective_names))
        keep = np.all(np.isfinite(F), axis=1) & np.all(F < FAILED_OBJECTIVE, axis=1)
        self.X, self.F, self.rows, self.source = X[keep], F[keep], np.asarray(rows, dtype=int)[keep], source

    def _read_pareto(self, path: Path) -> list[str]:
        try:
            header, table, dropped = read_csv_rows(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, csv.Error) as error:  # csv.Error: e.g. a NUL byte
            self._stamps[PARETO] = None
            return [f"{path} is unreadable ({error})"]
        missing = [n for n in self.variable_names + self.objective_names if n not in header]
        if not header or missing or not self.objective_names:
            return [f"{path} does not hold this run's columns (missing: {', '.join(missing[:5]) or 'a header'})"]
        X = table[:, [header.index(n) for n in self.variable_names]]
        F = table[:, [header.index(n) for n in self.objective_names]]
        rows = np.arange(len(table))
        problems = []
        if dropped or (self.recorded_size is not None and len(table) != self.recorded_size):
            recorded = (f"{RUN_JSON} records {self.recorded_size}" if self.recorded_size is not None
                        else f"{RUN_JSON} records no archive size")
            problems.append(f"{path} and the run disagree: the file holds {len(table)} designs"
                            + (f" ({dropped} line(s) unreadable)" if dropped else "")
                            + f", {recorded}: it is truncated or damaged; showing the {len(table)} it holds")
        self.best = None
        if (self.path / BEST).exists():  # hybrid, de: one row, the best design, feasible or not
            best, error = self._read_best()
            if error:
                return problems + [error]
            self.best = best
            if best["status"] != "feasible":
                self._set_front(X[:0], F[:0], rows[:0], "pareto.csv")
                return problems + [f"{NO_FRONT_YET}: the run is complete and its best design is {best['status']} "
                                   f"({BEST}; open its card with the button)"]
        self._set_front(X, F, rows, "pareto.csv")
        if not len(self.F):
            summary = self.info.get("summary")
            evaluations = summary.get("evaluations") if isinstance(summary, dict) else None
            problems.append(f"{NO_FRONT_YET}: the run is complete and its archive is empty"
                            + (f" after {evaluations:,} evaluations" if isinstance(evaluations, int) else "")
                            + (" (pareto.csv has no rows)" if not len(table) else " (no row of pareto.csv is feasible)")
                            + "; a larger budget or another seed may find one")
        return problems

    def _read_best(self) -> tuple[dict | None, str]:
        """``best.json`` checked: (``{"x": (n_var,) floats, "F": (n_obj,) floats (NaN where null),
        "status"}``, "") or (None, what is wrong)."""
        path = self.path / BEST
        try:
            best = json.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, ValueError, RecursionError) as error:
            return None, f"{path} is unreadable ({error})"
        n_var, n_obj = len(self.variable_names), len(self.objective_names)
        x, F = best.get("x") if isinstance(best, dict) else None, best.get("F") if isinstance(best, dict) else None

        def numbers(values, n, allow_none):
            return (isinstance(values, list) and len(values) == n
                    and all((v is None and allow_none) or (isinstance(v, (int, float)) and not isinstance(v, bool)
                                                           and math.isfinite(v)) for v in values))
        if not (numbers(x, n_var, False) and (F is None or numbers(F, n_obj, True))
                and best.get("status") in ("feasible", "infeasible", "failed")):
            return None, (f"{path} is not a best design of this run: give x ({n_var} finite numbers), F ({n_obj} "
                          f"numbers or null) and status (feasible, infeasible or failed)")
        F = [np.nan if v is None else float(v) for v in F] if F is not None else [np.nan] * n_obj
        return {"x": [float(v) for v in x], "F": F, "status": best["status"]}, ""

    def _read_live_front(self) -> list[str]:
        try:
            live = load_live_front(self.path)
        except CheckpointError as error:
            self._stamps[FRONT_LIVE] = None
            return [f"{error} (showing what was read before)" if len(self.F) else str(error)]
        if not live["archive"]:  # hybrid, de: the best design is known at the end
            self._set_front(np.zeros((0, 0)), np.zeros((0, 0)), [], f"checkpoint (generation {live['generation']})")
            return ["the front appears when the run completes (hybrid/de runs keep no archive)"]
        self._set_front(live["X"], live["F"], np.arange(len(live["X"])),
                        f"checkpoint (generation {live['generation']}, live)")
        return []

    # -- the problem ------------------------------------------------------------------------
    def problem(self):
        """The problem the run recorded, on the settings it ran (its kernel, its index samples:
        :func:`~mechatron.experiments.runner.problem_as_recorded`, as a resume would; a run recorded
        on a retired kernel on the current one, see :meth:`kernel_note`), built once, through the
        registry or pymoo's test problems; nothing a request names is imported. Raises ValueError if
        it cannot be built."""
        if self._problem is None:
            if self.info is None:
                raise ValueError(f"{self.path}: no readable {RUN_JSON}")
            try:
                self._problem = problem_as_recorded(RunConfig.from_dict(self.info["config"]), self.info,
                                                    accept_kernel_change=True)
            except CheckpointError as error:
                raise ValueError(str(error)) from None
        return self._problem

    def kernel_note(self) -> str:
        """What a card of this run says when the run was recorded on a retired kernel (else "")."""
        if self.info is None:
            return ""
        try:
            return kernel_note(kernel_change(RunConfig.from_dict(self.info["config"]), self.info))
        except (CheckpointError, ValueError):
            return ""

    def design(self, k: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Front member ``k``: its design ``x`` (n_var,), objectives (n_obj,) and source row."""
        if not (isinstance(k, int) and 0 <= k < len(self.F)):
            raise IndexError(f"point {k!r} is not on the front of {self.label} ({len(self.F)} points)")
        return self.X[k].copy(), self.F[k].copy(), int(self.rows[k])


PICKS_SPACE = ("picks (knee ◇, pseudo-weights ☆) are computed in the plane as drawn: each objective "
               "normalised to [0, 1] over the designs shown, after log10 where its axis is logarithmic")
"""What the page says of how :func:`mcdm_picks` is computed."""


def mcdm_picks(F: np.ndarray, weights=None, log=None) -> dict[str, list[int]]:
    """Decision-making picks among the front ``F`` (n, m), by pymoo's ``mcdm`` modules on the
    objectives normalised to [0, 1] over the front (after log10 of objective j where ``log[j]``,
    (m,) bools, is true and its values are all positive: the space a log axis shows):
    ``"knee"`` (``HighTradeoffPoints``: the high trade-off points, none for fronts too small to
    tell) and ``"pseudo-weights w"`` (``PseudoWeights(w)``: the design whose pseudo-weights are
    nearest ``weights``, (m,), default equal). Returns {label: [member indices]}."""
    import warnings

    from pymoo.mcdm.high_tradeoff import HighTradeoffPoints
    from pymoo.mcdm.pseudo_weights import PseudoWeights

    F = np.asarray(F, dtype=float)
    n, m = F.shape if F.ndim == 2 else (0, 0)
    if n == 0 or m < 2:
        return {}
    if log is not None:
        F = F.copy()
        for j, on in enumerate(log):
            if on and np.all(F[:, j] > 0):
                F[:, j] = np.log10(F[:, j])
    span = F.max(axis=0) - F.min(axis=0)
    N = (F - F.min(axis=0)) / np.where(span > 0, span, 1.0)
    weights = np.full(m, 1.0 / m) if weights is None else np.asarray(weights, dtype=float)
    out: dict[str, list[int]] = {}
    if n >= 3:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                knee = HighTradeoffPoints().do(N)
            except (ValueError, IndexError, ZeroDivisionError):
                knee = None
        if knee is not None and len(np.atleast_1d(knee)):
            out["knee"] = sorted(int(k) for k in np.atleast_1d(knee))
    if n >= 2 and np.all(span > 0):
        out["pseudo-weights " + ", ".join(f"{w:.3g}" for w in weights)] = [int(PseudoWeights(weights).do(N))]
    return out


def parse_weights(text: str | None, m: int) -> np.ndarray:
    """Pseudo-weights from text such as ``"0.3, 0.7"``: m non-negative numbers, normalised to sum 1.
    ValueError naming the field and the valid values."""
    if text is None or not str(text).strip():
        return np.full(m, 1.0 / m)
    try:
        w = np.array([float(v) for v in str(text).replace(";", ",").split(",")], dtype=float)
    except ValueError:
        raise ValueError(f"pseudo-weights: give {m} numbers separated by commas, e.g. "
                         f"{', '.join(['0.5'] * m)}; got {text!r}") from None
    if w.shape != (m,) or not np.all(np.isfinite(w)) or np.any(w < 0) or w.sum() <= 0:
        raise ValueError(f"pseudo-weights: give {m} non-negative numbers, not all zero, e.g. "
                         f"{', '.join(['0.5'] * m)}; got {text!r}")
    return w / w.sum()
