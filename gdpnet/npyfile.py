"""Checks of .npy and .npz files before NumPy reads them (no pickled objects, no data
larger than the file holds).

``np.load`` trusts an array's header: a shape of 10^12 elements in a 100-byte file makes
it ask for terabytes before it finds the data missing, and a damaged header raises
whatever NumPy's header parser raises (SyntaxError, TokenError, ...). These functions
read the headers first and raise ValueError naming the file and the problem.

    check_npy(path)          # -> (shape, fortran_order, dtype) of the array in path
    check_npz(path)          # -> {member name: (shape, fortran_order, dtype)}

Only NumPy and the standard library are used.
"""
from __future__ import annotations

import os
import zipfile
import zlib
from typing import Dict, Tuple

import numpy as np

__all__ = ["check_npy", "check_npz"]

Header = Tuple[tuple, bool, np.dtype]


def _header(f, name: str, size: int) -> Header:
    """Reads the header of the array at f's position; ``size``: the bytes from there to
    the end of the file (or zip member)."""
    fmt = np.lib.format
    start = f.tell()
    try:
        version = fmt.read_magic(f)
        if version == (1, 0):
            shape, fortran, dtype = fmt.read_array_header_1_0(f)
        elif version in ((2, 0), (3, 0)):
            shape, fortran, dtype = fmt.read_array_header_2_0(f)
        else:
            raise ValueError(f"version {version[0]}.{version[1]}")
    except Exception as exc:  # noqa: BLE001 - NumPy's header parser raises many types
        raise ValueError(f"{name}: not a readable .npy array (damaged header: {type(exc).__name__}: {exc})") from None
    if dtype.hasobject:
        raise ValueError(f"{name}: holds Python objects (dtype {dtype}), which are not read")
    count = 1
    for n in shape:
        count *= int(n)
    need = count * dtype.itemsize
    have = size - (f.tell() - start)
    if need > have:
        raise ValueError(f"{name}: the header's shape {tuple(shape)} of {dtype} needs {need} bytes of data, "
                         f"the file holds {max(have, 0)}")
    return tuple(shape), bool(fortran), dtype


def check_npy(path) -> Header:
    """(shape, fortran_order, dtype) of the .npy file ``path``; ValueError naming it when
    the header is damaged, the dtype holds objects or the data is shorter than the shape."""
    path = os.fspath(path)
    with open(path, "rb") as f:
        return _header(f, path, os.fstat(f.fileno()).st_size)


def check_npz(path) -> Dict[str, Header]:
    """The headers of every array of the .npz file ``path`` (as :func:`check_npy`), read
    from the zip without decompressing any data; ValueError naming the file and member."""
    path = os.fspath(path)
    out = {}
    try:
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                with z.open(info) as f:
                    out[info.filename] = _header(f, f"{path} ({info.filename})", info.file_size)
    except ValueError:
        raise
    except (zipfile.BadZipFile, zipfile.LargeZipFile, NotImplementedError, EOFError, OSError, RuntimeError,
            zlib.error) as exc:
        raise ValueError(f"{path}: not a readable .npz archive ({type(exc).__name__}: {exc})") from None
    return out
