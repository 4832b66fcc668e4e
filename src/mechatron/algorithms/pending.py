"""The typed record MOEED's ask hands its tell (:class:`Pending`), in place of the dict of older
versions (still read: :meth:`Pending.of`, so older checkpoints and callers keep working)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mechatron.statedata import DataError, array_field

KINDS = ("initial", "phase1", "phase2")
ARRAYS = {"F": (1, "f"), "CR": (1, "f"), "shade_F": (1, "f"), "shade_CR": (1, "f"), "base": (1, "i"),
          "base_F": (2, "f")}
"""Each array field: (ndim, dtype kind: "f" float, "i" integers)."""


@dataclass(frozen=True)
class Pending:
    """What :meth:`MOEEDEngine.ask` hands :meth:`MOEEDEngine.tell`.

    ``kind``: ``"initial"``, ``"phase1"`` or ``"phase2"``; adaptation ``"jde"`` (phase 1): the
    trials' own ``F`` and ``CR`` (BP,); adaptation ``"shade"`` (phase 1): the F and CR each trial drew
    from the success history, ``shade_F`` and ``shade_CR`` (BP,); phase 2: each trial's base member ``base`` (BP2,), an index
    into the archive, and its objectives ``base_F`` (BP2, n_obj)."""

    kind: str
    F: np.ndarray | None = None
    CR: np.ndarray | None = None
    shade_F: np.ndarray | None = None
    shade_CR: np.ndarray | None = None
    base: np.ndarray | None = None
    base_F: np.ndarray | None = None

    @classmethod
    def of(cls, value, where: str = "state.pending", n_trials: int | None = None,
           n_obj: int | None = None) -> "Pending | None":
        """``value`` as a record: a Pending, None or ``{}`` (nothing pending), or the dict form of older
        checkpoints and callers (``{"kind": "phase1", "F": ..., "CR": ...}``), checked as
        :meth:`from_data` checks it."""
        if value is None or isinstance(value, cls):
            return value
        return cls.from_data(value, where, n_trials, n_obj)

    @classmethod
    def from_data(cls, data, where: str = "state.pending", n_trials: int | None = None,
                  n_obj: int | None = None) -> "Pending | None":
        """The record of the dict :meth:`to_data` wrote (``{}``: None), untrusted: DataError naming the
        key unless ``kind`` is one of :data:`KINDS`, the keys are ``kind`` and :data:`ARRAYS`' (each an
        array of its ndim and dtype), jDE's ``F`` and ``CR`` (or SHADE's ``shade_F`` and ``shade_CR``) come
        together with ``n_trials`` (BP, when given) entries each in phase 1 only, and phase 2 has ``base`` and ``base_F`` of one length
        (``base_F``: ``n_obj`` columns, when given; ``base`` >= 0)."""
        if not isinstance(data, dict):
            raise DataError(f"{where}: expected a dict, got {type(data).__name__}")
        if not data:
            return None
        unknown = sorted(str(k) for k in data if k != "kind" and k not in ARRAYS)
        if unknown:
            raise DataError(f"{where}: unknown key(s) {', '.join(unknown)}; valid keys: kind, {', '.join(ARRAYS)}")
        kind = data.get("kind")
        if kind not in KINDS:
            raise DataError(f"{where}.kind: must be one of {', '.join(KINDS)}, got {kind!r}")
        arrays = {name: array_field(data, name, where, ndim, dtype, optional=True)
                  for name, (ndim, dtype) in ARRAYS.items()}
        given = {name for name, value in arrays.items() if value is not None}
        allowed = {"initial": (set(),), "phase1": (set(), {"F", "CR"}, {"shade_F", "shade_CR"}),
                   "phase2": ({"base", "base_F"},)}[kind]
        if given not in allowed:
            want = " or ".join("{" + ", ".join(sorted(s)) + "}" if s else "no arrays" for s in allowed)
            raise DataError(f"{where}: kind {kind!r} takes {want}, got {{{', '.join(sorted(given))}}}")
        base, base_F = arrays["base"], arrays["base_F"]
        for f_name, cr_name in (("F", "CR"), ("shade_F", "shade_CR")):
            F, CR = arrays[f_name], arrays[cr_name]
            if F is not None and not (len(F) == len(CR) and (n_trials is None or len(F) == n_trials)):
                raise DataError(f"{where}: {f_name} {F.shape} and {cr_name} {CR.shape} must have one entry per "
                                "trial" + ("" if n_trials is None else f" ({n_trials})"))
        if base is not None and not (len(base) == len(base_F) and (n_obj is None or base_F.shape[1] == n_obj)
                                     and (base >= 0).all()):
            raise DataError(f"{where}: base {base.shape} (indices >= 0) and base_F {base_F.shape} must have one "
                            f"row per trial" + ("" if n_obj is None else f" and base_F {n_obj} columns"))
        return cls(kind, **arrays)

    def to_data(self) -> dict:
        """The dict form (``kind`` and the arrays that are set), as checkpoints hold it."""
        return {"kind": self.kind, **{name: getattr(self, name) for name in ARRAYS if getattr(self, name) is not None}}

    def __getitem__(self, name: str):  # the dict form's reads (``state.pending["F"]``) still work
        if name != "kind" and (name not in ARRAYS or getattr(self, name) is None):
            raise KeyError(name)
        return getattr(self, name)

    def __contains__(self, name: str) -> bool:
        return name == "kind" or (name in ARRAYS and getattr(self, name) is not None)
