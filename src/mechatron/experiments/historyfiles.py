"""A run's history as written at each checkpoint, encoded incrementally.

Every checkpoint writes the whole history twice: as ``history.csv`` and inside ``checkpoint.npz``.
:class:`HistoryEncoder` encodes each row once (its CSV line and its JSON text) and keeps them, so a
checkpoint late in a long run encodes only the rows added since the last one. The bytes written are
those of encoding the whole history again (``tests/test_checkpoint_data.py`` holds them equal).
"""

from __future__ import annotations

from mechatron.experiments.runfiles import _csv_lines
from mechatron.statedata import plain_record_json

__all__ = ["HistoryEncoder"]

LAST_COLUMN = "elapsed_seconds"
"""history.csv's columns: every key of the rows in order of first appearance, this one last."""


class HistoryEncoder:
    """The encodings of a growing history (a list of dicts that is only appended to)."""

    def __init__(self):
        self._keys: list[str] = []  # the columns but the last, of the rows encoded so far
        self._lines: list[str] = []  # CSV text of rows [0, _csv_rows), in chunks
        self._csv_rows = 0
        self._json: list[str | None] = []  # per row: its JSON text (None: not a plain record)

    def _grow_keys(self, rows) -> bool:
        """Add the new keys of ``rows``; True where there were any (the CSV lines must be redone)."""
        grown = False
        for row in rows:
            for k in row:
                if k != LAST_COLUMN and k not in self._keys:
                    self._keys.append(k)
                    grown = True
        return grown

    def csv_bytes(self, history: list[dict]) -> bytes:
        """``history.csv`` of ``history``: header (:data:`LAST_COLUMN`) and one line per row."""
        if len(history) < self._csv_rows:  # not the history encoded so far: start again
            self.__init__()
        if self._grow_keys(history[self._csv_rows:]):
            self._lines, self._csv_rows = [], 0
        columns = self._keys + [LAST_COLUMN]
        if self._csv_rows < len(history):
            self._lines.append(_csv_lines([row.get(k) for k in columns] for row in history[self._csv_rows:]))
            self._csv_rows = len(history)
        return (_csv_lines([columns]) + "".join(self._lines)).encode("utf-8")

    def json_text(self, history: list[dict]) -> str | None:
        """The JSON text of ``history`` as a tree's list (for :func:`mechatron.statedata.data_file_bytes`'s
        ``encoded``), or None where a row is not a flat record of plain values (then the tree's own
        encoding must write it)."""
        if len(history) < len(self._json):
            self._json = []
        self._json.extend(plain_record_json(row) for row in history[len(self._json):])
        if any(text is None for text in self._json):
            return None
        return "[" + ",".join(self._json) + "]"
