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
)
from mechatron.problems.base import FAILED_OBJECTIVE

SERVED_FILES = (RUN_JSON, PARETO, HISTORY, BEST, "front.png")
"""The files of a run directory the explorer serves for download (nothing else)."""


def read_csv_table(text: str) -> tuple[list[str], np.ndarray]:
    """Header and float rows (n, n_columns) of CSV ``text``, tolerating a file being written:
    a last line without its newline, rows of the wrong width and unparsable cells are dropped
    (empty cells are NaN). ``([], (0, 0))`` for an empty text."""
    if not text.strip():
        return [], np.zeros((0, 0))
    if not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # the last line is still being written
    rows = list(csv.reader(io.StringIO(text)))
    if not rows:
        return [], np.zeros((0, 0))
    header, body = rows[0], []
    for row in rows[1:]:
        if len(row) != len(header):
            continue
        try:
            body.append([float(v) if v != "" else np.nan for v in row])
        except ValueError:
            continue
    return header, np.array(body, dtype=float).reshape(len(body), len(header))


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
    objective_names, variable_names : from ``run.json``
    X : (n, n_var) front designs; F : (n, n_obj) their objectives; rows : (n,) their row in the
        source; source : where the front comes from (``"pareto.csv"``, ``"checkpoint (generation g)"``)
    history : dict column -> (n_generations,) floats from ``history.csv``
    message : what is wrong or missing ("" when all is well); version : increases at each change
    """

    def __init__(self, path: str | os.PathLike, label: str | None = None):
        self.path = Path(path)
        self.label = label or self.path.name or str(self.path)
        self.info: dict | None = None
        self.status = "unreadable"
        self.objective_names: list[str] = []
        self.variable_names: list[str] = []
        self.X = np.zeros((0, 0))
        self.F = np.zeros((0, 0))
        self.rows = np.zeros(0, dtype=int)
        self.source = ""
        self.history: dict[str, np.ndarray] = {}
        self.message = ""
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
            problems = []
            if not self.path.is_dir():
                self.message = f"{self.path} is not a directory (missing or a file): give a run directory"
                self.status = "unreadable"
                self.version += 1
                return True
            if RUN_JSON in changed or self.info is None:
                problems += self._read_info()
            if self.info is None:
                self.message = "; ".join(problems)
                self.version += 1
                return True
            if HISTORY in changed:
                problems += self._read_history()
            if changed & {PARETO, FRONT_LIVE, BEST, RUN_JSON}:
                problems += self._read_front()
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
        self.variable_names = [str(n) for n in info.get("variable_names") or []]
        return []

    def _read_history(self) -> list[str]:
        path = self.path / HISTORY
        if not path.exists():
            return []  # not yet written (before the first checkpoint)
        try:
            header, table = read_csv_table(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as error:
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
        X = np.asarray(X, dtype=float).reshape(len(X), -1)
        F = np.asarray(F, dtype=float).reshape(len(F), -1)
        keep = np.all(np.isfinite(F), axis=1) & np.all(F < FAILED_OBJECTIVE, axis=1)
        self.X, self.F, self.rows, self.source = X[keep], F[keep], np.asarray(rows, dtype=int)[keep], source

    def _read_pareto(self, path: Path) -> list[str]:
        try:
            header, table = read_csv_table(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError) as error:
            self._stamps[PARETO] = None
            return [f"{path} is unreadable ({error})"]
        missing = [n for n in self.variable_names + self.objective_names if n not in header]
        if not header or missing or not self.objective_names:
            return [f"{path} does not hold this run's columns (missing: {', '.join(missing[:5]) or 'a header'})"]
        X = table[:, [header.index(n) for n in self.variable_names]]
        F = table[:, [header.index(n) for n in self.objective_names]]
        rows = np.arange(len(table))
        if (self.path / BEST).exists():  # hybrid, de: one row, the best design, feasible or not
            try:
                best = json.loads((self.path / BEST).read_text(encoding="utf-8"))
            except (OSError, UnicodeDecodeError, ValueError) as error:
                return [f"{self.path / BEST} is unreadable ({error})"]
            if best.get("status") != "feasible":
                self._set_front(X[:0], F[:0], rows[:0], "pareto.csv")
                return [f"no feasible design: the best design is {best.get('status')} ({BEST})"]
        self._set_front(X, F, rows, "pareto.csv")
        return [] if len(self.F) else ["the archive is empty: the run found no feasible design"]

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
        """The problem the run recorded (built once, through the registry or pymoo's test problems;
        nothing a request names is imported). Raises ValueError if it cannot be built."""
        if self._problem is None:
            if self.info is None:
                raise ValueError(f"{self.path}: no readable {RUN_JSON}")
            self._problem = RunConfig.from_dict(self.info["config"]).build_problem()
        return self._problem

    def design(self, k: int) -> tuple[np.ndarray, np.ndarray, int]:
        """Front member ``k``: its design ``x`` (n_var,), objectives (n_obj,) and source row."""
        if not (isinstance(k, int) and 0 <= k < len(self.F)):
            raise IndexError(f"point {k!r} is not on the front of {self.label} ({len(self.F)} points)")
        return self.X[k].copy(), self.F[k].copy(), int(self.rows[k])


def mcdm_picks(F: np.ndarray, weights=None) -> dict[str, list[int]]:
    """Decision-making picks among the front ``F`` (n, m), by pymoo's ``mcdm`` modules on the
    objectives normalised to [0, 1] over the front: ``"knee"`` (``HighTradeoffPoints``: the
    high trade-off points, none for fronts too small to tell) and ``"pseudo-weights w"``
    (``PseudoWeights(w)``: the design whose pseudo-weights are nearest ``weights``, (m,),
    default equal). Returns {label: [member indices]}."""
    import warnings

    from pymoo.mcdm.high_tradeoff import HighTradeoffPoints
    from pymoo.mcdm.pseudo_weights import PseudoWeights

    F = np.asarray(F, dtype=float)
    n, m = F.shape if F.ndim == 2 else (0, 0)
    if n == 0 or m < 2:
        return {}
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
