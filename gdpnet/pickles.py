"""The restricted unpickler for VOCASET's pickles (and VOCA's DeepSpeech windows).

VOCASET's pickles were written by Python 2. :func:`safe_load_pickle` and
:func:`safe_loads_pickle` read them with an unpickler that only builds dicts, lists,
tuples, numbers, strings and NumPy arrays: any other global a pickle names is refused
with :class:`UnsafePickleError` before anything is called.

Only NumPy and the standard library are used.
"""
from __future__ import annotations

import functools
import io
import os
import pickle
import struct

import numpy as np

__all__ = ["UnsafePickleError", "safe_load_pickle", "safe_loads_pickle"]


class UnsafePickleError(ValueError):
    """A pickle asked for a global outside the allow-list (it was not loaded)."""


_NUMPY_GLOBALS = {
    ("multiarray", "_reconstruct"),
    ("multiarray", "scalar"),
    ("numeric", "_frombuffer"),   # protocol-5 pickles of arrays
}
_ALLOWED = {("numpy", "ndarray"), ("numpy", "dtype"),
            # Python 3 pickles at protocol <= 2 spell bytes as _codecs.encode(str, 'latin1')
            # and b'' as bytes(); both only build byte strings.
            ("_codecs", "encode"), ("builtins", "bytes")}
for _core in ("numpy.core", "numpy._core"):
    for _mod, _name in _NUMPY_GLOBALS:
        _ALLOWED.add((f"{_core}.{_mod}", _name))
_ALLOWED = frozenset(_ALLOWED)
#: Pickle files up to this size are read into memory before unpickling.
IN_MEMORY_BYTES = 64 << 20
#: How deep tuples and frozensets may nest in a pickle (VOCASET's nest 2 deep).
MAX_NESTING = 100
_PY2_MODULES = {"__builtin__": "builtins", "copy_reg": "copyreg"}
_CODECS_ALLOWED = {"latin1", "latin-1", "iso-8859-1", "iso8859-1", "l1"}


def _safe_codecs_encode(name, obj, encoding="utf-8", errors="strict"):
    import codecs
    if not isinstance(obj, str) or str(encoding).lower() not in _CODECS_ALLOWED | {"utf-8", "utf8"}:
        raise UnsafePickleError(f"{name}: refused _codecs.encode with {type(obj).__name__} / {encoding!r}")
    return codecs.encode(obj, encoding, errors)


def _safe_bytes(name, *args):
    if args and not (len(args) == 1 and isinstance(args[0], (bytes, bytearray))):
        raise UnsafePickleError(f"{name}: refused builtins.bytes with arguments other than a byte string")
    return bytes(*args)


class _BoundedFile:
    """A binary file whose reads never ask for more than the bytes left in it: the
    unpickler sizes its buffer by the length an opcode claims, which a damaged or hostile
    pickle sets to terabytes."""

    def __init__(self, fh):
        self._fh = fh
        self._left = os.fstat(fh.fileno()).st_size - fh.tell()

    def read(self, n=-1):
        n = self._left if n is None or n < 0 else min(n, self._left)
        data = self._fh.read(n)
        self._left -= len(data)
        return data

    def readinto(self, buf):
        view = memoryview(buf).cast("B")
        n = self._fh.readinto(view[:max(0, min(len(view), self._left))])
        self._left -= n
        return n

    def readline(self, limit=-1):
        limit = self._left if limit is None or limit < 0 else min(limit, self._left)
        line = self._fh.readline(limit)
        self._left -= len(line)
        return line


class _RestrictedUnpickler(pickle._Unpickler):
    """The standard library's Python unpickler with an allow-list of globals. Not the C
    one: that sizes its memo table by the largest index a PUT opcode names, so a 10-byte
    pickle makes it allocate and clear gigabytes; this one keeps the memo in a dict.
    Lengths the opcodes claim are read, never allocated ahead (BYTEARRAY8 included), and
    tuples and frozensets nest at most MAX_NESTING deep: hashing a million nested tuples
    (a 1 MB pickle) overflows the C stack."""

    dispatch = pickle._Unpickler.dispatch.copy()

    def _hashable(self, kind, items):
        """A tuple or frozenset of ``items``, refused when it would nest too deep."""
        depth = 1 + max((self._nesting[id(m)][1] for m in items
                         if type(m) in (tuple, frozenset) and id(m) in self._nesting), default=0)
        if depth > MAX_NESTING:
            raise UnsafePickleError(f"{self._name}: tuples or frozensets nested more than {MAX_NESTING} deep")
        obj = kind(items)
        self._nesting[id(obj)] = (obj, depth)  # the object is kept so that its id stays its own
        return obj

    def _load_tuple(self):
        items = self.pop_mark()  # before self.append is looked up: pop_mark rebinds it
        self.append(self._hashable(tuple, items))

    def _load_tuple_n(self, n):
        items = self.stack[-n:]
        del self.stack[-n:]
        self.append(self._hashable(tuple, items))

    def _load_frozenset(self):
        items = self.pop_mark()
        self.append(self._hashable(frozenset, items))

    dispatch[pickle.TUPLE[0]] = _load_tuple
    dispatch[pickle.TUPLE1[0]] = lambda self: self._load_tuple_n(1)
    dispatch[pickle.TUPLE2[0]] = lambda self: self._load_tuple_n(2)
    dispatch[pickle.TUPLE3[0]] = lambda self: self._load_tuple_n(3)
    dispatch[pickle.FROZENSET[0]] = _load_frozenset

    def _load_bytearray8(self):
        n, = struct.unpack("<Q", self.read(8))
        data = self.read(n)
        if len(data) != n:
            raise pickle.UnpicklingError(f"BYTEARRAY8 claims {n} bytes, the pickle holds {len(data)}")
        self.append(bytearray(data))

    dispatch[pickle.BYTEARRAY8[0]] = _load_bytearray8

    def __init__(self, file, name: str):
        super().__init__(file, encoding="latin1", fix_imports=True)
        self._name = name
        self._nesting = {}  # id -> (tuple or frozenset, nesting depth)

    def find_class(self, module, name):
        mod = _PY2_MODULES.get(module, module)
        if (mod, name) not in _ALLOWED:
            raise UnsafePickleError(
                f"{self._name}: refused to load '{module}.{name}' (pickles may only hold dicts, "
                "lists, numbers, strings and NumPy arrays)")
        if (mod, name) == ("_codecs", "encode"):
            return functools.partial(_safe_codecs_encode, self._name)
        if (mod, name) == ("builtins", "bytes"):
            return functools.partial(_safe_bytes, self._name)
        if mod.startswith("numpy._core") and not hasattr(np, "_core"):
            mod = "numpy.core" + mod[len("numpy._core"):]   # numpy-2 pickle read by numpy 1.x
        elif mod.startswith("numpy.core") and hasattr(np, "_core"):
            mod = "numpy._core" + mod[len("numpy.core"):]   # avoid numpy 2's deprecation shim
        return super().find_class(mod, name)

    def persistent_load(self, pid):
        raise UnsafePickleError(f"{self._name}: refused a persistent id (pickles may only hold dicts, "
                                "lists, numbers, strings and NumPy arrays)")


_SCALARS = {type(None), bool, int, float, complex, str, bytes, bytearray}
_PLAIN = tuple(_SCALARS) + (np.generic, np.dtype)
_CONTAINERS = (dict, list, tuple, set, frozenset)


def _plain_only(obj, name: str):
    """``obj`` when it holds only plain data; UnsafePickleError when a global the pickle
    named (a class or function of the allow-list) is part of the result itself."""
    stack, seen = [obj], set()  # seen: containers already walked (a pickle may hold cycles)
    while stack:
        o = stack.pop()
        t = type(o)
        if t in _CONTAINERS:
            if id(o) not in seen:
                seen.add(id(o))
                for part in ((o.keys(), o.values()) if t is dict else (o,)):
                    if not set(map(type, part)) <= _SCALARS:  # a dict of ints is checked at C speed
                        stack.extend(part)
        elif t is np.ndarray:
            if o.dtype.hasobject:
                stack.extend(o.flat)
        elif not isinstance(o, _PLAIN):
            raise UnsafePickleError(f"{name}: holds a {t.__module__}.{t.__name__} (pickles may only hold dicts, "
                                    "lists, numbers, strings and NumPy arrays)")
    return obj


def safe_loads_pickle(data: bytes, name: str = "pickle"):
    """Unpickles ``data`` (latin1 for Python 2 strings) admitting only plain data and NumPy arrays.

    Raises UnsafePickleError (a ValueError) naming the refused global, ValueError for a
    corrupt pickle."""
    try:
        obj = _RestrictedUnpickler(io.BytesIO(data), name).load()
    except UnsafePickleError:
        raise
    except Exception as exc:
        raise ValueError(f"{name}: not a readable pickle ({type(exc).__name__}: {exc})") from exc
    return _plain_only(obj, name)


def safe_load_pickle(path):
    """Reads a pickle file with the restricted unpickler (see :func:`safe_loads_pickle`)."""
    path = os.fspath(path)
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    with open(path, "rb") as fh:
        # A small pickle is read whole (the unpickler's many small reads are faster from
        # memory); a large one (VOCASET's audio, gigabytes) through bounded reads.
        small = os.fstat(fh.fileno()).st_size <= IN_MEMORY_BYTES
        try:
            obj = _RestrictedUnpickler(io.BytesIO(fh.read()) if small else _BoundedFile(fh), name).load()
        except UnsafePickleError:
            raise
        except Exception as exc:
            raise ValueError(f"{name}: not a readable pickle ({type(exc).__name__}: {exc})") from exc
    return _plain_only(obj, name)
