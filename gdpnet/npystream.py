"""Writing a large .npy array in chunks, so that it never has to be held in memory whole.

``write_npy(path, shape, dtype, chunks)`` writes NumPy's .npy format (version 1.0 header,
C order) from an iterator of arrays that, stacked along their first axis, make the array
of ``shape``: memory is one chunk at a time. The file is written atomically
(gdpnet.atomic), so ``path`` is either the old file or the whole new one. ``check_room`` refuses, before any work, an array larger than the
free space of the folder it goes to.
"""
from __future__ import annotations

import os
import shutil
from typing import Iterable

import numpy as np

__all__ = ["npy_bytes", "check_room", "write_npy"]


def _header(shape: tuple, dtype: np.dtype) -> bytes:
    import io

    buf = io.BytesIO()
    np.lib.format.write_array_header_1_0(
        buf, {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": tuple(shape)})
    return buf.getvalue()


def npy_bytes(shape: tuple, dtype=np.float32) -> int:
    """Size in bytes of the .npy file of an array of ``shape`` and ``dtype``."""
    dtype = np.dtype(dtype)
    return len(_header(tuple(int(s) for s in shape), dtype)) + int(np.prod(shape, dtype=np.int64)) * dtype.itemsize


def check_room(path: str, nbytes: int, what: str = "the output") -> None:
    """ValueError naming the size when the folder of ``path`` has less than ``nbytes`` free."""
    folder = os.path.dirname(os.path.abspath(path)) or "."
    if not os.path.isdir(folder):
        raise ValueError(f"{path}: folder {folder} does not exist")
    free = shutil.disk_usage(folder).free
    if nbytes > free:
        raise ValueError(f"{path}: {what} needs {nbytes / 2**30:.2f} GiB, the folder {folder} has "
                         f"{free / 2**30:.2f} GiB free")


def write_npy(path: str, shape: tuple, dtype, chunks: Iterable[np.ndarray]) -> str:
    """Writes the array of ``shape`` (C order) whose rows come in ``chunks`` (arrays of shape
    (n_i,) + shape[1:], sum n_i = shape[0]) to ``path`` as .npy; returns ``path``.
    ValueError when the chunks do not make that shape; the partial file is removed then."""
    from . import atomic

    dtype = np.dtype(dtype)
    shape = tuple(int(s) for s in shape)
    rows = 0
    with atomic.open_atomic(path, "wb") as f:  # an error removes the partial file
        f.write(_header(shape, dtype))
        for c in chunks:
            c = np.ascontiguousarray(c, dtype=dtype)
            if c.shape[1:] != shape[1:]:
                raise ValueError(f"{path}: a chunk of shape {c.shape} does not fit rows of {shape[1:]}")
            rows += c.shape[0]
            if rows > shape[0]:
                raise ValueError(f"{path}: the chunks hold more than {shape[0]} rows")
            f.write(memoryview(c).cast("B"))
        if rows != shape[0]:
            raise ValueError(f"{path}: the chunks hold {rows} rows, not {shape[0]}")
    return path
