"""Named parameter layouts: the blocks of a flat per-design parameter vector ``theta``.

A study case declares its ``theta`` once, as named blocks of fixed length::

    THETA = ParameterLayout("serial-parallel-3dof", [("mass", 5), ("com_distance", 5), ..., ("gains", 9)])
    theta = THETA.pack(mass=m, com_distance=lc, ..., gains=k)   # (N, THETA.size), batch first
    THETA.unpack(theta)["mass"]                                 # (N, 5)
    MASS = THETA.slice("mass")                                  # for numpy code
    I_MASS = THETA.start("mass")                                # an int: numba reads it as a constant

Kernels index ``theta`` by the blocks' starts (``theta[I_MASS + 2]``: the mass of link 3), so a
layout change moves every reader with it. ``to_dict`` is what ``run.json`` records (``problem``
``theta_layout``), ``from_dict`` reads it back checked.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ParameterLayout:
    """Named blocks ``(name, length)`` of a parameter vector, in order, with no gaps.

    ``name``: whose vector it is (a study case). ``blocks``: a sequence of ``(block name, length)``,
    names unique identifiers, lengths >= 1."""

    name: str
    blocks: tuple

    def __post_init__(self) -> None:
        blocks = tuple((str(n), int(k)) for n, k in self.blocks)
        names = [n for n, _ in blocks]
        if not blocks:
            raise ValueError(f"ParameterLayout {self.name!r}: no blocks")
        bad = [n for n in names if not n.isidentifier()]
        if bad or len(set(names)) != len(names):
            raise ValueError(f"ParameterLayout {self.name!r}: block names must be unique identifiers, got {names}")
        if any(k < 1 for _, k in blocks):
            raise ValueError(f"ParameterLayout {self.name!r}: every block needs length >= 1, got {dict(blocks)}")
        object.__setattr__(self, "blocks", blocks)

    @property
    def names(self) -> tuple[str, ...]:
        """The block names, in order."""
        return tuple(n for n, _ in self.blocks)

    @property
    def size(self) -> int:
        """Length of ``theta`` (the sum of the block lengths)."""
        return sum(k for _, k in self.blocks)

    def _block(self, name: str) -> tuple[int, int]:
        start = 0
        for n, k in self.blocks:
            if n == name:
                return start, k
            start += k
        raise KeyError(f"{self.name} theta has no block {name!r}; blocks: {', '.join(self.names)}")

    def start(self, name: str) -> int:
        """Index of the first entry of block ``name``."""
        return self._block(name)[0]

    def length(self, name: str) -> int:
        """Number of entries of block ``name``."""
        return self._block(name)[1]

    def slice(self, name: str) -> slice:
        """``theta[..., layout.slice(name)]`` is block ``name``."""
        start, k = self._block(name)
        return slice(start, start + k)

    def entry_names(self) -> list[str]:
        """One name per entry of ``theta``: ``block`` for a block of one, else ``block_1 .. block_k``."""
        return [n if k == 1 else f"{n}_{j + 1}" for n, k in self.blocks for j in range(k)]

    def pack(self, dtype=float, **values) -> np.ndarray:
        """``theta`` (N, size) from every block by name: each (N, length), (length,) or a scalar
        (broadcast over the designs and, for a scalar, the block); a block of length 1 also takes
        (N,), one value per design. ``dtype``: the least dtype (complex inputs give complex). ValueError naming a missing,
        unknown or misshapen block."""
        missing, unknown = [n for n in self.names if n not in values], sorted(set(values) - set(self.names))
        if missing or unknown:
            raise ValueError(f"{self.name} theta: missing blocks {missing}, unknown blocks {unknown}; "
                             f"blocks: {', '.join(self.names)}")
        arrays = {n: np.asarray(v) for n, v in values.items()}
        for name, k in self.blocks:  # a block of one: a 1-d array is one value per design
            if k == 1 and arrays[name].ndim == 1:
                arrays[name] = arrays[name][:, None]
        n_rows = max([len(a) for a in arrays.values() if a.ndim == 2] or [1])
        dtype = np.result_type(dtype, *(a.dtype for a in arrays.values()))
        theta = np.empty((n_rows, self.size), dtype=dtype)
        for name, k in self.blocks:
            value = arrays[name]
            if value.ndim > 2 or (value.ndim >= 1 and value.shape[-1] not in (1, k)) or \
                    (value.ndim == 2 and len(value) not in (1, n_rows)):
                raise ValueError(f"{self.name} theta block {name!r}: expected shape (N, {k}), ({k},) or a scalar, "
                                 f"got {value.shape}")
            theta[:, self.slice(name)] = value
        return theta

    def unpack(self, theta) -> dict[str, np.ndarray]:
        """Block name -> ``theta[..., block]`` (views) of ``theta`` (..., size)."""
        theta = np.asarray(theta)
        if theta.shape[-1:] != (self.size,):
            raise ValueError(f"{self.name} theta must have last dimension {self.size}, got shape {theta.shape}")
        return {n: theta[..., self.slice(n)] for n in self.names}

    def to_dict(self) -> dict:
        """Plain data for result files: ``{"name", "size", "blocks": [{"name", "start", "length"}]}``."""
        return {"name": self.name, "size": self.size,
                "blocks": [{"name": n, "start": self.start(n), "length": k} for n, k in self.blocks]}

    @classmethod
    def from_dict(cls, data) -> "ParameterLayout":
        """The layout :meth:`to_dict` wrote (untrusted: ValueError naming what is wrong; the starts
        must follow from the lengths, and the size must be their sum)."""
        if not isinstance(data, dict) or not isinstance(data.get("blocks"), list):
            raise ValueError(f"a theta layout must be a dict with a 'blocks' list, got {type(data).__name__}")
        blocks, start = [], 0
        for k, block in enumerate(data["blocks"]):
            if not (isinstance(block, dict) and isinstance(block.get("name"), str)
                    and all(isinstance(block.get(f), int) and not isinstance(block.get(f), bool)
                            for f in ("start", "length"))):
                raise ValueError(f"theta layout block {k}: expected {{'name': str, 'start': int, 'length': int}}, "
                                 f"got {block!r}")
            if block["start"] != start:
                raise ValueError(f"theta layout block {block['name']!r}: starts at {block['start']}, expected {start}")
            blocks.append((block["name"], block["length"]))
            start += block["length"]
        layout = cls(str(data.get("name", "")), tuple(blocks))
        if data.get("size", layout.size) != layout.size:
            raise ValueError(f"theta layout: size {data.get('size')!r} is not the blocks' total {layout.size}")
        return layout
