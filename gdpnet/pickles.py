"""The restricted unpickler for VOCASET's pickles (and VOCA's DeepSpeech windows).

VOCASET's pickles were written by Python 2. :func:`safe_load_pickle` and
:func:`safe_loads_pickle` read them with an unpickler that only builds dicts, lists,
tuples, numbers, strings and NumPy arrays: any other global a pickle names is refused
with :class:`UnsafePickleError` before anything is called.

Only NumPy and the standard library are used.
"""
from __future__ import annotations

import io
import os
import pickle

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
_PY2_MODULES = {"__builtin__": "builtins", "copy_reg": "copyreg"}
_CODECS_ALLOWED = {"latin1", "latin-1", "iso-8859-1", "iso8859-1", "l1"}


def _safe_codecs_encode(obj, encoding="utf-8", errors="strict"):
    import codecs
    if not isinstance(obj, str) or str(encoding).lower() not in _CODECS_ALLOWED | {"utf-8", "utf8"}:
        raise UnsafePickleError(f"refused _codecs.encode with {type(obj).__name__} / {encoding!r}")
    return codecs.encode(obj, encoding, errors)


def _safe_bytes(*args):
    if args and not (len(args) == 1 and isinstance(args[0], (bytes, bytearray))):
        raise UnsafePickleError("refused builtins.bytes with arguments other than a byte string")
    return bytes(*args)


class _RestrictedUnpickler(pickle.Unpickler):
    def __init__(self, file, name: str):
        super().__init__(file, encoding="latin1", fix_imports=True)
        self._name = name

    def find_class(self, module, name):
        mod = _PY2_MODULES.get(module, module)
        if (mod, name) not in _ALLOWED:
            raise UnsafePickleError(
                f"{self._name}: refused to load '{module}.{name}' (pickles may only hold dicts, "
                "lists, numbers, strings and NumPy arrays)")
        if (mod, name) == ("_codecs", "encode"):
            return _safe_codecs_encode
        if (mod, name) == ("builtins", "bytes"):
            return _safe_bytes
        if mod.startswith("numpy._core") and not hasattr(np, "_core"):
            mod = "numpy.core" + mod[len("numpy._core"):]   # numpy-2 pickle read by numpy 1.x
        elif mod.startswith("numpy.core") and hasattr(np, "_core"):
            mod = "numpy._core" + mod[len("numpy.core"):]   # avoid numpy 2's deprecation shim
        return super().find_class(mod, name)

    def persistent_load(self, pid):
        raise UnsafePickleError(f"{self._name}: refused a persistent id (pickles may only hold dicts, "
                                "lists, numbers, strings and NumPy arrays)")


def safe_loads_pickle(data: bytes, name: str = "pickle"):
    """Unpickles ``data`` (latin1 for Python 2 strings) admitting only plain data and NumPy arrays.

    Raises UnsafePickleError (a ValueError) naming the refused global, ValueError for a
    corrupt pickle."""
    try:
        return _RestrictedUnpickler(io.BytesIO(data), name).load()
    except UnsafePickleError:
        raise
    except Exception as exc:
        raise ValueError(f"{name}: not a readable pickle ({type(exc).__name__}: {exc})") from exc


def safe_load_pickle(path):
    """Reads a pickle file with the restricted unpickler (see :func:`safe_loads_pickle`)."""
    path = os.fspath(path)
    name = os.path.basename(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such file")
    with open(path, "rb") as fh:
        try:
            return _RestrictedUnpickler(fh, name).load()
        except UnsafePickleError:
            raise
        except Exception as exc:
            raise ValueError(f"{name}: not a readable pickle ({type(exc).__name__}: {exc})") from exc
