"""Checkpoints: ``checkpoint.npz`` (data) and the legacy ``checkpoint.pkl`` (read with an allow-list)."""

from __future__ import annotations

import hashlib
import io
import os
import pickle
from pathlib import Path

import numpy as np

from mechatron import __version__
from mechatron.algorithms.hybrid import HybridState
from mechatron.algorithms.moeed import EngineState
from mechatron.algorithms.pymoo_engine import PymooState
from mechatron.algorithms.engine import state_classes, state_kind
from mechatron.statedata import DataError, data_file_bytes, load_npz, read_data_file, restricted_loads
from mechatron.experiments.config import CHECKPOINT, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, CheckpointError, FRONT_LIVE, LEGACY_CHECKPOINT_VERSION, RunConfig, _LEGACY_GLOBALS


# -- checkpoints ------------------------------------------------------------------------
class _EnvelopeUnpickler(pickle.Unpickler):
    """Unpickles the envelope (a dict of str, int, bytes) and refuses any class or function."""

    def find_class(self, module, name):
        raise pickle.UnpicklingError(f"unexpected object {module}.{name} in the checkpoint envelope")


def _engine_kind(state) -> str:
    """The checkpoint's ``engine``: the kind a registered engine gives ``state`` (TypeError for none)."""
    return state_kind(state)


def _checkpoint_bytes(config: RunConfig, state: EngineState | HybridState | PymooState, history: list,
                      elapsed: float, fronts: list | None = None, evaluation_seconds: float = 0.0,
                      history_json: str | None = None) -> bytes:
    """``checkpoint.npz``: the checkpoint as data (:func:`mechatron.statedata.data_file_bytes`);
    ``elapsed`` and ``evaluation_seconds``: the run's wall time and the time inside its evaluations (s);
    ``history_json``: ``history``'s JSON text where the caller keeps it
    (:meth:`mechatron.experiments.historyfiles.HistoryEncoder.json_text`; the same bytes either way)."""
    tree = {"config": config.to_dict(), "engine": _engine_kind(state), "state": state.to_data(),
            "history": history, "elapsed_seconds": float(elapsed), "evaluation_seconds": float(evaluation_seconds),
            "mechatron_version": __version__, "fronts": list(fronts or [])}
    encoded = None if history_json is None else {"history": history_json}
    return data_file_bytes(tree, CHECKPOINT_FORMAT, CHECKPOINT_VERSION, encoded=encoded)


_CHECKPOINT_HINT = "it was left untouched; restore it from a copy, or start the run again (`mechatron resume RUN --restart`)"


def load_checkpoint(path: str | os.PathLike) -> dict:
    """The checkpoint in ``path``: ``{"config" (dict), "state" (EngineState, HybridState, PymooState or a
    registered engine's state), "history" (list of dicts), "elapsed_seconds", "evaluation_seconds"
    (0.0 in checkpoints written before it was recorded), "mechatron_version", "fronts"}``.

    ``checkpoint.npz`` (version 2) is data, read without pickle; a ``.pkl`` path is read as a version-1
    checkpoint (:func:`_load_legacy_checkpoint`: a pickle resolving only :data:`_LEGACY_GLOBALS`).
    Raises :class:`CheckpointError` naming the file if it is unreadable, truncated, damaged
    (digest mismatch), of another format version or malformed; the file is never modified.
    """
    path = Path(path)
    try:
        raw = path.read_bytes()
    except OSError as error:
        raise CheckpointError(f"cannot read the checkpoint {path}: {error}") from None
    if path.suffix == ".pkl":
        return _load_legacy_checkpoint(path, raw)
    try:
        data = read_data_file(raw, CHECKPOINT_FORMAT, CHECKPOINT_VERSION)
    except DataError as error:
        raise CheckpointError(f"the checkpoint {path} cannot be used: {error}; "
                              f"{_CHECKPOINT_HINT.replace('RUN', str(path.parent))}") from None
    return _checked_checkpoint(path, data)


def _checked_checkpoint(path: Path, data) -> dict:
    """``data`` (a decoded checkpoint tree) with its state built by the engine's ``from_data``."""
    hint = _CHECKPOINT_HINT.replace("RUN", str(path.parent))
    if not (isinstance(data, dict) and isinstance(data.get("config"), dict) and isinstance(data.get("history"), list)
            and data.get("engine") in state_classes() and isinstance(data.get("state"), dict)
            and all(isinstance(row, dict) for row in data["history"])
            and isinstance(data.get("elapsed_seconds", 0.0), (int, float)) and isinstance(data.get("fronts", []), list)):
        raise CheckpointError(f"the checkpoint {path} does not hold a run (config, engine, state, history); {hint}")
    seconds = data.setdefault("evaluation_seconds", 0.0)
    if isinstance(seconds, bool) or not isinstance(seconds, (int, float)) or not 0 <= seconds < float("inf"):
        raise CheckpointError(f"the checkpoint {path}: evaluation_seconds must be a finite number >= 0, "
                              f"got {seconds!r}; {hint}")
    try:
        data["state"] = state_classes()[data["engine"]].from_data(data["state"])
        fronts = data.get("fronts", [])
        for k, entry in enumerate(fronts):
            if not (isinstance(entry, tuple) and len(entry) == 2 and isinstance(entry[0], int)
                    and isinstance(entry[1], np.ndarray) and entry[1].ndim == 2):
                raise DataError(f"fronts[{k}]: expected (evaluations, F (n, n_obj))")
    except DataError as error:
        raise CheckpointError(f"the checkpoint {path} is malformed ({error}); {hint}") from None
    return data


def _load_legacy_checkpoint(path: Path, raw: bytes) -> dict:
    """A version-1 ``checkpoint.pkl``: an envelope pickle (no classes at all) whose payload is checked
    against its digest, then unpickled resolving only :data:`_LEGACY_GLOBALS` (no function of the
    standard library, nothing of os, subprocess, builtins' eval...), then checked like a version-2 one."""
    hint = _CHECKPOINT_HINT.replace("RUN", str(path.parent))
    try:
        envelope = _EnvelopeUnpickler(io.BytesIO(raw)).load()
    except Exception as error:
        raise CheckpointError(f"the checkpoint {path} is corrupt or truncated ({type(error).__name__}: "
                              f"{error}); {hint}") from None
    if not (isinstance(envelope, dict) and envelope.get("format") == CHECKPOINT_FORMAT):
        raise CheckpointError(f"{path} is not a mechatron run checkpoint; {hint}")
    if envelope.get("version") != LEGACY_CHECKPOINT_VERSION:
        raise CheckpointError(f"the checkpoint {path} has format version {envelope.get('version')!r}; this "
                              f"mechatron ({__version__}) reads version {LEGACY_CHECKPOINT_VERSION} from a .pkl, "
                              f"{CHECKPOINT_VERSION} from {CHECKPOINT}")
    payload = envelope.get("payload")
    if not isinstance(payload, bytes) or hashlib.sha256(payload).hexdigest() != envelope.get("sha256"):
        raise CheckpointError(f"the checkpoint {path} is corrupt (its digest does not match); {hint}")
    try:
        data = restricted_loads(payload, _LEGACY_GLOBALS)
        if not (isinstance(data, dict) and isinstance(data.get("state"), tuple(state_classes().values()))):
            raise DataError("it holds no engine state")
        state = data["state"]
        data = {**data, "engine": _engine_kind(state), "state": state.to_data()}  # checked as version 2 is
    except Exception as error:  # UnpicklingError (a refused class), DataError, AttributeError, ...
        raise CheckpointError(f"the checkpoint {path} cannot be loaded ({type(error).__name__}: {error}); "
                              f"{hint}") from None
    return _checked_checkpoint(path, data)


def load_live_front(out_dir: str | os.PathLike) -> dict:
    """``out_dir/front_live.npz``, the front at the last checkpoint (data only, no pickle):
    ``{"X" (n, n_var), "F" (n, n_obj), "generation", "n_evaluations", "archive"}`` (``archive``
    False for engines that keep none: hybrid, de; X and F are then empty). CheckpointError naming
    the file if it is missing, unreadable or malformed."""
    path = Path(out_dir) / FRONT_LIVE
    try:
        arrays = load_npz(path.read_bytes(), max_members=8)
        X, F = arrays["X"], arrays["F"]
        if X.ndim != 2 or F.ndim != 2 or len(X) != len(F) or X.dtype.kind != "f" or F.dtype.kind != "f":
            raise DataError(f"X {X.shape} and F {F.shape} must be float arrays (n, n_var), (n, n_obj)")
        counts = {k: arrays[k] for k in ("generation", "n_evaluations", "archive")}
        if any(v.shape != () for v in counts.values()) or counts["generation"].dtype.kind not in "iu" \
                or counts["n_evaluations"].dtype.kind not in "iu" or counts["archive"].dtype.kind != "b":
            raise DataError("generation, n_evaluations (integers) and archive (bool) must be scalars")
    except OSError as error:
        raise CheckpointError(f"cannot read {path}: {error}") from None
    except (DataError, KeyError) as error:
        raise CheckpointError(f"{path} is malformed ({error})") from None
    return {"X": X, "F": F, "generation": int(counts["generation"]), "n_evaluations": int(counts["n_evaluations"]),
            "archive": bool(counts["archive"])}
