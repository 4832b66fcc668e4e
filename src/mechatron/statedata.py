"""Engine states as data: a tree of JSON values and numpy arrays, in one ``.npz``, read without pickle.

A *tree* is built from ``None``, ``bool``, ``int``, ``float``, ``str``, lists, tuples, dicts,
numpy arrays of numbers, numpy scalars and ``numpy.random.Generator`` objects (written as
their ``bit_generator.state`` dict). :func:`data_file_bytes` writes one as an ``.npz`` holding
``header`` (UTF-8 JSON: format, version, sha256), ``tree`` (UTF-8 JSON with references to the
arrays) and the arrays ``a0, a1, ...``; :func:`read_data_file` reads it back with
``numpy.load(allow_pickle=False)``, checking the digest and every member's declared size, so
a file from anywhere can at worst be refused (:class:`DataError`), never run code.

Classes (engine states) turn themselves into trees with ``to_data()`` and back with
``from_data(tree)``, checking types and shapes with :func:`field`, :func:`array_field`.

Where a third-party object cannot be written as data (pymoo's ``Algorithm``), its pickle is
read with :func:`restricted_loads`: an unpickler that resolves only the named classes and
functions of an allow-list (anything else, e.g. ``os.system``, ``builtins.eval``,
``subprocess.Popen``, ``functools.partial`` or ``importlib``, is refused before it is called).

This module imports neither the command line nor plotting.
"""

from __future__ import annotations

import hashlib
import io
import json
import math
import pickle
import secrets
import zipfile

import numpy as np

__all__ = ["DataError", "NUMPY_PICKLE_GLOBALS", "array_field", "data_file_bytes", "decode", "encode", "field",
           "plain_record_json", "read_data_file", "restricted_loads"]

BIT_GENERATORS = ("PCG64", "PCG64DXSM", "MT19937", "Philox", "SFC64")
"""The ``numpy.random`` bit generators a tree may hold (by name)."""

NUMPY_PICKLE_GLOBALS = frozenset({
    # arrays, dtypes and scalars (numpy 2 and numpy 1 spellings)
    "numpy._core.multiarray._reconstruct", "numpy._core.multiarray.scalar", "numpy._core.numeric._frombuffer",
    "numpy.core.multiarray._reconstruct", "numpy.core.multiarray.scalar", "numpy.core.numeric._frombuffer",
    "numpy.ndarray", "numpy.dtype",
    # random generators
    "numpy.random._pickle.__generator_ctor", "numpy.random._pickle.__bit_generator_ctor",
    "numpy.random._pickle.__randomstate_ctor", "numpy.random._generator.Generator",
    "numpy.random._pcg64.PCG64", "numpy.random._pcg64.PCG64DXSM", "numpy.random._mt19937.MT19937",
    "numpy.random._philox.Philox", "numpy.random._sfc64.SFC64",
    "numpy.random.bit_generator.SeedSequence", "numpy.random.bit_generator.__pyx_unpickle_SeedSequence",
})
"""What numpy's arrays, scalars and generators need in a pickle: constructors of data only."""


class DataError(ValueError):
    """A data file or tree is malformed (the message names the field or member and what was expected)."""


# -- trees <-> JSON + arrays -------------------------------------------------------------------
_PLAIN_TYPES = frozenset((str, int, bool, type(None)))


def _plain(value) -> bool:
    """A value :func:`encode` returns as it is: None, bool, str, int or a finite float, of exactly
    those types (a numpy scalar is a subclass of some: it goes into the arrays)."""
    kind = type(value)
    return kind in _PLAIN_TYPES or (kind is float and math.isfinite(value))


def encode(value, arrays: dict, where: str = "state"):
    """``value`` as a JSON value; arrays (and numpy scalars, as 0-d arrays) go into ``arrays``
    (name -> array) and are referenced by name. TypeError for anything that is not data."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, np.generic):  # before float: np.float64 is a float
        if value.dtype.hasobject:
            raise TypeError(f"{where}: an object scalar is not data")
        name = f"a{len(arrays)}"
        arrays[name] = np.asarray(value)
        return {"$scalar": name}
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return value if math.isfinite(value) else {"$float": repr(value)}
    if isinstance(value, np.ndarray):
        if value.dtype.hasobject or value.dtype.names is not None:
            raise TypeError(f"{where}: an array of dtype {value.dtype} is not data")
        name = f"a{len(arrays)}"
        arrays[name] = np.asarray(value)  # a subclass becomes a plain array
        return {"$array": name}
    if isinstance(value, np.random.Generator):
        return {"$generator": encode(value.bit_generator.state, arrays, f"{where}.bit_generator")}
    if isinstance(value, list):
        return [encode(v, arrays, f"{where}[{k}]") for k, v in enumerate(value)]
    if isinstance(value, tuple):
        return {"$tuple": [encode(v, arrays, f"{where}[{k}]") for k, v in enumerate(value)]}
    if isinstance(value, dict):
        if all(isinstance(k, str) and not k.startswith("$") for k in value):
            if all(_plain(v) for v in value.values()):  # a flat record (a history row): its own JSON, as below
                return dict(value)
            return {k: encode(v, arrays, f"{where}.{k}") for k, v in value.items()}
        return {"$dict": [[encode(k, arrays, where), encode(v, arrays, f"{where}.{k}")] for k, v in value.items()]}
    raise TypeError(f"{where}: {type(value).__name__} is not data (numbers, strings, lists, dicts, arrays)")


def decode(value, arrays: dict, where: str = "state"):
    """The inverse of :func:`encode`; :class:`DataError` naming ``where`` for anything malformed."""
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    if isinstance(value, list):
        return [decode(v, arrays, f"{where}[{k}]") for k, v in enumerate(value)]
    if not isinstance(value, dict):
        raise DataError(f"{where}: unexpected {type(value).__name__}")
    tags = [k for k in value if k.startswith("$")]
    if not tags:
        return {k: decode(v, arrays, f"{where}.{k}") for k, v in value.items()}
    if len(value) != 1:
        raise DataError(f"{where}: a tagged value has one key, got {sorted(value)[:5]}")
    tag, body = tags[0], value[tags[0]]
    if tag in ("$array", "$scalar"):
        if not isinstance(body, str) or body not in arrays:
            raise DataError(f"{where}: refers to a missing array {body!r}")
        array = arrays[body]
        if tag == "$scalar":
            if array.ndim != 0:
                raise DataError(f"{where}: a scalar's array must be 0-d, got shape {array.shape}")
            return array[()]
        return array
    if tag == "$float":
        if body not in ("nan", "inf", "-inf"):
            raise DataError(f"{where}: $float must be 'nan', 'inf' or '-inf', got {body!r}")
        return float(body)
    if tag == "$tuple":
        if not isinstance(body, list):
            raise DataError(f"{where}: $tuple must hold a list")
        return tuple(decode(v, arrays, f"{where}[{k}]") for k, v in enumerate(body))
    if tag == "$dict":
        if not (isinstance(body, list) and all(isinstance(p, list) and len(p) == 2 for p in body)):
            raise DataError(f"{where}: $dict must hold [key, value] pairs")
        out = {}
        for k, v in body:
            key = decode(k, arrays, where)
            try:
                out[key] = decode(v, arrays, f"{where}.{key}")
            except TypeError:  # an unhashable key
                raise DataError(f"{where}: a key must be a number, string or tuple, got {type(key).__name__}") from None
        return out
    if tag == "$generator":
        return _generator(decode(body, arrays, f"{where}.bit_generator"), where)
    raise DataError(f"{where}: unknown tag {tag!r}")


def _generator(state, where: str) -> np.random.Generator:
    name = state.get("bit_generator") if isinstance(state, dict) else None
    if name not in BIT_GENERATORS:
        raise DataError(f"{where}: the generator's bit_generator must be one of {', '.join(BIT_GENERATORS)}, "
                        f"got {name!r}")
    bit_generator = getattr(np.random, name)(0)
    try:
        bit_generator.state = state
    except (TypeError, ValueError, KeyError, OverflowError) as error:
        raise DataError(f"{where}: not a valid {name} state ({type(error).__name__}: {error})") from None
    return np.random.Generator(bit_generator)


# -- checking fields of a decoded tree ------------------------------------------------------------
def field(data: dict, name: str, kinds, where: str, optional: bool = False, minimum=None):
    """``data[name]`` if it is one of ``kinds`` (a type or tuple; bools are not ints) and, for a
    number, at least ``minimum``; None if ``optional`` and absent or None; else DataError."""
    if not isinstance(data, dict):
        raise DataError(f"{where}: expected a dict, got {type(data).__name__}")
    if name not in data:
        if optional:
            return None
        raise DataError(f"{where}: missing field {name!r}")
    value = data[name]
    if value is None and optional:
        return None
    kinds = kinds if isinstance(kinds, tuple) else (kinds,)
    if (isinstance(value, bool) and bool not in kinds) or not isinstance(value, kinds):
        raise DataError(f"{where}.{name}: expected {' or '.join(k.__name__ for k in kinds)}, "
                        f"got {type(value).__name__}")
    if minimum is not None and not value >= minimum:
        raise DataError(f"{where}.{name}: must be >= {minimum}, got {value}")
    return value


def array_field(data: dict, name: str, where: str, ndim: int, kind: str = "f", shape=None,
                optional: bool = False) -> np.ndarray | None:
    """``data[name]`` as an array of ``ndim`` dimensions whose dtype kind is in ``kind`` ("f": float,
    "i": integers, "b": bool), with ``shape`` (None entries: any) if given; else DataError."""
    value = field(data, name, np.ndarray, where, optional)
    if value is None:
        return None
    kinds = {"f": "f", "i": "iu", "b": "b"}[kind] if kind in ("f", "i", "b") else kind
    if value.ndim != ndim or value.dtype.kind not in kinds:
        raise DataError(f"{where}.{name}: expected a {ndim}-d array of {kind!r} numbers, "
                        f"got shape {value.shape} dtype {value.dtype}")
    if shape is not None and any(s is not None and s != v for s, v in zip(shape, value.shape)):
        want = "(" + ", ".join("n" if s is None else str(s) for s in shape) + ")"
        raise DataError(f"{where}.{name}: expected shape {want}, got {value.shape}")
    return value


# -- the file -------------------------------------------------------------------------------
def _digest(tree_bytes: bytes, arrays: dict) -> str:
    h = hashlib.sha256(tree_bytes)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"\n{name} {a.dtype.str} {a.shape}\n".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def plain_record_json(record: dict) -> str | None:
    """The JSON text :func:`data_file_bytes` writes for ``record`` inside a tree, where it is a flat
    record of plain values (its own JSON, no arrays: a history row); None where it is not."""
    if not all(type(k) is str and not k.startswith("$") for k in record) or not all(map(_plain, record.values())):
        return None
    return json.dumps(record, allow_nan=False, separators=(",", ":"))


def data_file_bytes(tree, format: str, version: int, encoded: dict[str, str] | None = None) -> bytes:
    """The ``.npz`` bytes holding ``tree`` (module docstring), stamped with ``format`` and ``version``.

    ``encoded``: top-level entries of the dict ``tree`` given as their JSON text already (the same
    text the tree's encoding would give: e.g. a list of :func:`plain_record_json`), written as they
    are, so that a caller can keep a long list's encoding between writes."""
    arrays: dict = {}
    tokens = {}
    if encoded:
        tree = dict(tree)
        for key, text in encoded.items():
            token = f"\x00encoded {key} {secrets.token_hex(16)}\x00"  # a string no tree holds
            tree[key] = token
            tokens[json.dumps(token)] = text
    tree_text = json.dumps(encode(tree, arrays), allow_nan=False, separators=(",", ":"))
    for token, text in tokens.items():
        tree_text = tree_text.replace(token, text, 1)
    tree_bytes = tree_text.encode("utf-8")
    header = {"format": format, "version": int(version), "sha256": _digest(tree_bytes, arrays)}
    members = {"header": np.frombuffer(json.dumps(header).encode("utf-8"), dtype=np.uint8),
               "tree": np.frombuffer(tree_bytes, dtype=np.uint8), **arrays}
    buffer = io.BytesIO()
    np.savez(buffer, **members)
    return buffer.getvalue()


def load_npz(raw: bytes, max_members: int = 100_000) -> dict:
    """Every array of the ``.npz`` bytes ``raw``, read with ``allow_pickle=False``: DataError for a
    file that is not an uncompressed npz, a member that is not a plain array or whose header
    declares more data than the member holds (nothing is allocated for it)."""
    try:
        archive = zipfile.ZipFile(io.BytesIO(raw))
        infos = archive.infolist()
        if len(infos) > max_members:
            raise DataError(f"it has {len(infos)} members, more than the {max_members} allowed")
        out = {}
        for info in infos:
            if not info.filename.endswith(".npy") or info.compress_type != zipfile.ZIP_STORED:
                raise DataError(f"member {info.filename!r} is not an uncompressed .npy array")
            with archive.open(info) as member:
                version = np.lib.format.read_magic(member)
                if version not in ((1, 0), (2, 0)):
                    raise DataError(f"member {info.filename!r} has .npy format version {version}")
                read_header = np.lib.format.read_array_header_1_0 if version == (1, 0) \
                    else np.lib.format.read_array_header_2_0
                shape, _, dtype = read_header(member)
                if dtype.hasobject:
                    raise DataError(f"member {info.filename!r} holds Python objects (dtype {dtype}); "
                                    f"only plain arrays are read")
                size = dtype.itemsize * math.prod(shape)
                if size != info.file_size - member.tell():
                    raise DataError(f"member {info.filename!r} declares {size} bytes of data, "
                                    f"holds {info.file_size - member.tell()}")
            with archive.open(info) as member:
                out[info.filename[:-4]] = np.lib.format.read_array(member, allow_pickle=False)
        return out
    except DataError:
        raise
    except Exception as error:  # zipfile.BadZipFile, ValueError, EOFError, ...: not a readable npz
        raise DataError(f"it is not a readable .npz file ({type(error).__name__}: {error})") from None


def read_data_file(raw: bytes, format: str, version: int):
    """The tree in the data file bytes ``raw`` written by :func:`data_file_bytes` (DataError if it is
    truncated, damaged (digest), of another format or version, or malformed)."""
    members = load_npz(raw)
    if "header" not in members or "tree" not in members:
        raise DataError("it has no header or tree member")
    try:
        header = json.loads(members.pop("header").tobytes().decode("utf-8"))
        tree_bytes = members.pop("tree").tobytes()
    except (ValueError, UnicodeDecodeError, RecursionError) as error:
        raise DataError(f"its header is not JSON ({error})") from None
    if not isinstance(header, dict) or header.get("format") != format:
        raise DataError(f"it is not a {format} file")
    if header.get("version") != version:
        raise DataError(f"it has format version {header.get('version')!r}; this mechatron reads version {version}")
    if header.get("sha256") != _digest(tree_bytes, members):
        raise DataError("it is corrupt (its digest does not match)")
    try:
        tree = json.loads(tree_bytes.decode("utf-8"))
    except (ValueError, UnicodeDecodeError, RecursionError) as error:
        raise DataError(f"its tree is not JSON ({error})") from None
    try:
        return decode(tree, members)
    except RecursionError:
        raise DataError("its tree is nested too deeply") from None


# -- pickles of allowed classes only ---------------------------------------------------------
class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, allowed: frozenset, resolve=None):
        super().__init__(file)
        self.allowed, self.resolve = allowed, resolve

    def find_class(self, module, name):
        qualified = f"{module}.{name}"
        if qualified not in self.allowed:
            raise pickle.UnpicklingError(f"{qualified} is not an allowed class or function")
        if self.resolve is not None:
            found = self.resolve(qualified)
            if found is not None:
                return found
        return super().find_class(module, name)

    def persistent_load(self, pid):
        raise pickle.UnpicklingError("persistent references are not allowed")


def restricted_loads(data: bytes, allowed: frozenset, resolve=None):
    """``pickle.loads(data)`` resolving only the ``"module.name"`` globals in ``allowed`` (through
    ``resolve(name)`` first where it returns an object); ``pickle.UnpicklingError`` naming the first
    other global, before anything is called."""
    return _RestrictedUnpickler(io.BytesIO(data), frozenset(allowed), resolve).load()
