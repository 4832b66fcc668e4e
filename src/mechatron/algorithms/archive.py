"""External archive with a self-adaptive grid (PAES-like) and per-cell crowding pruning.

The grid divides the archive's current objective range into ``grid_divisions`` cells
per objective; it is rebuilt from the members whenever it is needed, so it always
spans the current front. Acceptance (seed 000 Def. 2.8, read as the usual rule; the
literal reading only admits a point that dominates a member, which keeps an empty
archive empty): a feasible candidate that no member or other candidate dominates
enters, and the members it dominates leave; exact objective duplicates are dropped
(the older copy stays). Then each cell holding more than ``cell_capacity`` members,
and then the whole archive while it holds more than ``archive_size``, loses its most
crowded member: the member of the fullest cell with the smallest crowding distance
within that cell (a cell's end points have infinite distance and stay).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mechatron.metrics import non_dominated
from mechatron.statedata import array_field


@dataclass
class Archive:
    """Members' design vectors X (n, n_var) and objectives F (n, n_obj)."""

    X: np.ndarray
    F: np.ndarray

    @classmethod
    def empty(cls, n_var: int, n_obj: int) -> "Archive":
        return cls(np.empty((0, n_var)), np.empty((0, n_obj)))

    def __len__(self) -> int:
        return len(self.F)

    def to_data(self) -> dict:
        """``{"X", "F"}``, for :mod:`mechatron.statedata` (the inverse of :meth:`from_data`)."""
        return {"X": self.X, "F": self.F}

    @classmethod
    def from_data(cls, data: dict, where: str = "archive", n_var: int | None = None) -> "Archive":
        """An Archive from :meth:`to_data`'s dict, shapes checked (``DataError`` naming ``where``)."""
        X = array_field(data, "X", where, 2, shape=(None, n_var))
        return cls(X, array_field(data, "F", where, 2, shape=(len(X), None)))


def grid_cells(F: np.ndarray, divisions: int) -> np.ndarray:
    """Cell index (n,) of each point on a grid spanning the points' own range."""
    if len(F) == 0:
        return np.empty(0, dtype=np.int64)
    low, high = F.min(axis=0), F.max(axis=0)
    span = np.where(high > low, high - low, 1.0)
    coords = np.clip(np.floor((F - low) / span * divisions).astype(np.int64), 0, divisions - 1)
    return np.ravel_multi_index(coords.T, (divisions,) * F.shape[1])


def crowding_distance(F: np.ndarray) -> np.ndarray:
    """NSGA-II crowding distance (n,) within a set; end points get ``inf``."""
    n, m = F.shape
    if n <= 2:
        return np.full(n, np.inf)
    distance = np.zeros(n)
    for k in range(m):
        order = np.argsort(F[:, k], kind="stable")
        values = F[order, k]
        span = values[-1] - values[0]
        distance[order[0]] = distance[order[-1]] = np.inf
        if span > 0:
            distance[order[1:-1]] += (values[2:] - values[:-2]) / span
    return distance


def _prune(F: np.ndarray, keep: np.ndarray, cells: np.ndarray, capacity: int | None, total: int | None) -> None:
    """Drop members (in ``keep``, in place) from over-full cells, then down to ``total``."""
    while True:
        alive = np.flatnonzero(keep)
        occupied, counts = np.unique(cells[alive], return_counts=True)  # divisions**m may be huge
        fullest = occupied[int(np.argmax(counts))]
        over_cell = capacity is not None and counts.max() > capacity
        over_total = total is not None and len(alive) > total
        if not (over_cell or over_total):
            return
        members = alive[cells[alive] == fullest]
        crowd = crowding_distance(F[members])
        keep[members[int(np.argmin(crowd))]] = False


def accept(archive: Archive, X, F, archive_size: int, divisions: int, cell_capacity: int) -> Archive:
    """The archive after offering it feasible candidates ``X`` (k, n_var), ``F`` (k, n_obj)."""
    if len(F) == 0:
        return archive
    allX = np.concatenate([archive.X, np.asarray(X, dtype=float)])
    allF = np.concatenate([archive.F, np.asarray(F, dtype=float)])
    keep = non_dominated(allF)  # first occurrence of duplicates wins: members before candidates
    index = np.flatnonzero(keep)
    allX, allF = allX[index], allF[index]
    keep = np.ones(len(allF), dtype=bool)
    cells = grid_cells(allF, divisions)
    _prune(allF, keep, cells, cell_capacity, None)
    _prune(allF, keep, cells, None, archive_size)
    return Archive(allX[keep], allF[keep])
