"""Atomic file writes: a file on disk is either the previous version or the new one, complete.

Every file the Python package writes goes through this module. A write goes to a temporary
file in the target's folder (``.NAME.tmpPID-K.EXT``: hidden, same file system, the target's
extension kept for writers that look at it), is flushed and fsync'ed, renamed over the
target (``os.replace``, atomic on POSIX) and the folder is fsync'ed so that the rename
itself survives a power cut. On any error the temporary file is removed and ``WriteError``
is raised with one message form: ``cannot write PATH: REASON`` (REASON as the OS says it,
e.g. "No space left on device").

A process killed mid-write (SIGKILL, no clean-up possible) leaves its temporary file
behind. Such files are never read (readers open the target name only) and the next write
of the same target removes those of processes that are no longer running
(``clean_stale``).

    write_bytes(path, data)            bytes
    write_text(path, text)             str, UTF-8 by default
    write_json(path, obj, **dump)      json.dump of obj (plus a final newline)
    save_npy(path, array)              numpy's .npy format (the path is used as given)
    with open_atomic(path, "wb") as f  any writer taking a file object (pickle, wave, ...)
    with staged(path) as tmp           any writer taking a path (native writers)
    FileSet                            several files committed together (a corpus)
"""
from __future__ import annotations

import contextlib
import errno
import itertools
import json
import os
import re
from typing import IO, Iterator

_counter = itertools.count()


class WriteError(OSError):
    """A file could not be written; ``path`` names it and the message is
    "cannot write PATH: REASON". The previous file at ``path`` (if any) is unchanged."""

    def __init__(self, path: str, reason: str, err: int = 0):
        super().__init__(err or errno.EIO, f"cannot write {path}: {reason}")
        self.path = path
        self.reason = reason

    def __str__(self) -> str:
        return self.args[1]


def _split(path: str):
    folder, name = os.path.split(os.path.abspath(os.fspath(path)))
    stem, ext = os.path.splitext(name)
    return folder, name, ext


def temp_name(path: str) -> str:
    """A fresh temporary file name for a write of ``path``: in the same folder, hidden,
    with the writing process's id and ``path``'s extension."""
    folder, name, ext = _split(path)
    return os.path.join(folder, f".{name}.tmp{os.getpid()}-{next(_counter)}{ext}")


def _stale_pattern(name: str, ext: str) -> "re.Pattern[str]":
    # "@": Blender writes FILE@ and renames it to FILE (a .blend staged here)
    return re.compile(r"\." + re.escape(name) + r"\.tmp(\d+)-\d+" + re.escape(ext) + r"@?\Z")


def _running(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process
        return True
    return True


def clean_stale(path: str) -> list:
    """Removes the temporary files of writes of ``path`` whose process is no longer
    running (left by a kill); returns the names removed. Errors are ignored."""
    folder, name, ext = _split(path)
    pattern = _stale_pattern(name, ext)
    removed = []
    try:
        entries = os.listdir(folder)
    except OSError:
        return removed
    for entry in entries:
        m = pattern.match(entry)
        if m and not _running(int(m.group(1))):
            with contextlib.suppress(OSError):
                os.unlink(os.path.join(folder, entry))
                removed.append(entry)
    return removed


def _reason(exc: BaseException) -> str:
    if isinstance(exc, WriteError):
        return exc.reason
    if isinstance(exc, OSError) and exc.strerror:
        return exc.strerror
    return str(exc) or type(exc).__name__


def _errno(exc: BaseException) -> int:
    return exc.errno if isinstance(exc, OSError) and exc.errno else errno.EIO


def sync_folder(folder: str) -> None:
    """Best-effort fsync of ``folder`` (makes a rename in it durable); errors are ignored."""
    try:
        fd = os.open(folder, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _fsync_file(path: str) -> None:
    """fsyncs the file ``path`` (OSError when it cannot be opened or synced)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def commit(tmp: str, path: str) -> None:
    """fsyncs the finished temporary file ``tmp``, renames it over ``path`` and fsyncs the
    folder. WriteError (``tmp`` removed) when a step fails."""
    try:
        _fsync_file(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise WriteError(os.fspath(path), _reason(exc), _errno(exc)) from None
    sync_folder(os.path.dirname(os.path.abspath(path)))


def _as_write_error(exc: BaseException, path: str) -> BaseException:
    """The error to raise for ``exc`` raised while writing ``path``: an OSError (or a
    native writer's full-disk error) becomes WriteError naming ``path``; others as they are."""
    if isinstance(exc, WriteError):
        return exc
    if isinstance(exc, OSError):
        return WriteError(path, _reason(exc), _errno(exc))
    if isinstance(exc, ValueError) and os.strerror(errno.ENOSPC) in str(exc):  # native writers
        return WriteError(path, os.strerror(errno.ENOSPC), errno.ENOSPC)
    return exc


def _begin(path: str) -> str:
    """Checks that ``path`` can be written, cleans its stale temporary files and returns a
    temporary name for it."""
    if os.path.isdir(path):
        raise WriteError(path, "is a directory", errno.EISDIR)
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise WriteError(path, f"folder {folder} does not exist", errno.ENOENT)
    clean_stale(path)
    return temp_name(path)


@contextlib.contextmanager
def staged(path: str) -> Iterator[str]:
    """Yields a temporary path for a writer that takes a path; when the block ends without
    an error the file there becomes ``path`` (``commit``). An OSError in the block becomes
    WriteError naming ``path``; any error removes the temporary file."""
    path = os.fspath(path)
    tmp = _begin(path)
    try:
        yield tmp
        if not os.path.isfile(tmp):
            raise WriteError(path, "the writer produced no file", errno.EIO)
    except BaseException as exc:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        err = _as_write_error(exc, path)
        if err is exc:
            raise
        raise err from None
    commit(tmp, path)


class FileSet:
    """Files written as one set: each is written to its temporary name (``part``), and
    ``commit`` renames them all into place only once every one is complete. An error or
    an ``abort`` before that removes them and leaves every target as it was. Used as a
    context manager, leaving the block by an exception aborts.

        with atomic.FileSet() as files:
            with files.part(a) as tmp: write(tmp)
            with files.part(b) as tmp: write(tmp)
            files.commit()
    """

    def __init__(self):
        self._parts: list = []  # (temporary path, target path), in commit order

    @contextlib.contextmanager
    def part(self, path: str) -> Iterator[str]:
        """Yields the temporary path of ``path``'s new content; errors as ``staged``'s
        (and the whole set is aborted)."""
        path = os.fspath(path)
        tmp = _begin(path)
        self._parts.append((tmp, path))
        try:
            yield tmp
            if not os.path.isfile(tmp):
                raise WriteError(path, "the writer produced no file", errno.EIO)
        except BaseException as exc:
            self.abort()
            err = _as_write_error(exc, path)
            if err is exc:
                raise
            raise err from None

    def commit(self) -> None:
        """fsyncs every part, then renames each over its target (in the order the parts
        were written) and fsyncs their folders. WriteError naming the target when a step
        fails (the parts not yet renamed are removed)."""
        for tmp, path in self._parts:
            try:
                _fsync_file(tmp)
            except OSError as exc:
                self.abort()
                raise WriteError(path, _reason(exc), _errno(exc)) from None
        folders = []
        while self._parts:
            tmp, path = self._parts[0]
            try:
                os.replace(tmp, path)
            except OSError as exc:
                self.abort()
                raise WriteError(path, _reason(exc), _errno(exc)) from None
            self._parts.pop(0)
            folders.append(os.path.dirname(os.path.abspath(path)))
        for folder in dict.fromkeys(folders):
            sync_folder(folder)

    def abort(self) -> None:
        """Removes the parts not yet committed."""
        for tmp, _ in self._parts:
            with contextlib.suppress(OSError):
                os.unlink(tmp)
        self._parts = []

    def __enter__(self) -> "FileSet":
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.abort()  # committed parts are gone from the list: this removes only the rest


@contextlib.contextmanager
def open_atomic(path: str, mode: str = "wb", encoding: str = "utf-8") -> Iterator[IO]:
    """Yields a file object (``mode`` "wb" or "w") whose content becomes ``path`` when the
    block ends without an error; see ``staged``."""
    if mode not in ("wb", "w"):
        raise ValueError(f"open_atomic: mode must be 'wb' or 'w', got {mode!r}")
    with staged(path) as tmp:
        fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0), 0o666)
        kwargs = {} if mode == "wb" else {"encoding": encoding, "newline": ""}
        with os.fdopen(fd, mode, **kwargs) as f:
            yield f
            f.flush()  # a full disk shows here or at close: both inside ``staged``


def write_bytes(path: str, data: bytes) -> None:
    """Writes ``data`` to ``path`` atomically."""
    with open_atomic(path, "wb") as f:
        f.write(data)


def write_text(path: str, text: str, encoding: str = "utf-8") -> None:
    """Writes ``text`` to ``path`` atomically (``encoding``, newlines as given)."""
    write_bytes(path, text.encode(encoding))


def write_json(path: str, obj: object, **dump) -> None:
    """Writes ``json.dumps(obj, **dump)`` and a newline to ``path`` atomically (UTF-8)."""
    write_text(path, json.dumps(obj, **dump) + "\n")


def save_npy(path: str, array) -> None:
    """Writes ``array`` to ``path`` in numpy's .npy format, atomically (no pickled objects;
    the path is used as given, unlike numpy.save, which appends .npy)."""
    import numpy as np

    arr = np.asanyarray(array)
    if arr.dtype.hasobject:
        raise ValueError(f"{path}: an array of Python objects is not written (.npy without pickles)")
    if not arr.flags.c_contiguous:
        arr = np.ascontiguousarray(arr)  # (0-d arrays are contiguous: their shape stays ())
    with open_atomic(path, "wb") as f:
        # numpy.save's bytes, written with f.write (numpy's own tofile loses the OS reason)
        np.lib.format.write_array_header_1_0(f, np.lib.format.header_data_from_array_1_0(arr))
        flat = arr.reshape(-1).view(np.uint8)
        for start in range(0, flat.size, 1 << 24):
            f.write(flat[start:start + (1 << 24)])
