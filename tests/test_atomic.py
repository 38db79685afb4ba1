"""gdpnet.atomic: a write leaves the previous file or the complete new one, never a torn or
temporary one; its errors name the file and the cause."""
import errno
import json
import os
import subprocess
import sys

import numpy as np
import pytest

from gdpnet import atomic


def _listing(folder):
    return sorted(os.listdir(folder))


def test_write_replaces_and_leaves_no_temporary_file(tmp_path):
    p = tmp_path / "a.bin"
    atomic.write_bytes(str(p), b"one")
    atomic.write_bytes(str(p), b"two two")
    assert p.read_bytes() == b"two two"
    assert _listing(tmp_path) == ["a.bin"]


def test_error_in_the_block_keeps_the_previous_file(tmp_path):
    p = tmp_path / "a.json"
    atomic.write_json(str(p), {"v": 1})
    with pytest.raises(RuntimeError, match="boom"):
        with atomic.open_atomic(str(p), "w") as f:
            f.write('{"v": 2, "half')
            raise RuntimeError("boom")
    assert json.loads(p.read_text()) == {"v": 1}
    assert _listing(tmp_path) == ["a.json"]


def test_os_error_becomes_write_error_naming_the_target(tmp_path):
    p = tmp_path / "out.npy"
    with pytest.raises(atomic.WriteError) as info:
        with atomic.staged(str(p)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/somewhere/.tmp")
    assert str(info.value) == f"cannot write {p}: No space left on device"
    assert info.value.errno == errno.ENOSPC and info.value.path == str(p)
    assert _listing(tmp_path) == []


def test_missing_folder_and_directory_target(tmp_path):
    with pytest.raises(atomic.WriteError, match="does not exist"):
        atomic.write_bytes(str(tmp_path / "nope" / "x.bin"), b"x")
    with pytest.raises(atomic.WriteError, match="is a directory"):
        atomic.write_bytes(str(tmp_path), b"x")


def test_save_npy_uses_the_path_as_given(tmp_path):
    a = np.arange(12, dtype=np.float32).reshape(2, 2, 3)
    atomic.save_npy(str(tmp_path / "v.data"), a)
    assert _listing(tmp_path) == ["v.data"]
    np.testing.assert_array_equal(np.load(str(tmp_path / "v.data")), a)


def test_stale_temporary_files_of_dead_processes_are_cleaned(tmp_path):
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"],
                          capture_output=True, text=True, check=True).stdout.strip()
    target = tmp_path / "m.json"
    stale = tmp_path / f".m.json.tmp{dead}-0.json"
    stale_blend = tmp_path / f".m.json.tmp{dead}-3.json@"
    live = tmp_path / f".m.json.tmp{os.getppid()}-0.json"   # a running process: kept
    other = tmp_path / f".n.json.tmp{dead}-0.json"           # another target: kept
    for f in (stale, stale_blend, live, other):
        f.write_bytes(b"torn")
    atomic.write_json(str(target), [1, 2])
    assert _listing(tmp_path) == sorted([live.name, other.name, "m.json"])
    assert json.loads(target.read_text()) == [1, 2]


def test_file_set_commits_all_or_nothing(tmp_path):
    a, b = tmp_path / "a.txt", tmp_path / "b.txt"
    a.write_text("old a")
    b.write_text("old b")
    with pytest.raises(ValueError):
        with atomic.FileSet() as files:
            with files.part(str(a)) as tmp:
                with open(tmp, "w") as f:
                    f.write("new a")
            with files.part(str(b)) as tmp:
                raise ValueError("the second file cannot be made")
    assert (a.read_text(), b.read_text()) == ("old a", "old b")
    assert _listing(tmp_path) == ["a.txt", "b.txt"]
    with atomic.FileSet() as files:
        for p, text in ((a, "new a"), (b, "new b")):
            with files.part(str(p)) as tmp:
                with open(tmp, "w") as f:
                    f.write(text)
        assert (a.read_text(), b.read_text()) == ("old a", "old b")  # nothing in place before commit
        files.commit()
    assert (a.read_text(), b.read_text()) == ("new a", "new b")
    assert _listing(tmp_path) == ["a.txt", "b.txt"]


def test_file_set_part_that_writes_nothing_is_an_error(tmp_path):
    with pytest.raises(atomic.WriteError, match="produced no file"):
        with atomic.FileSet() as files:
            with files.part(str(tmp_path / "x.bin")):
                pass
    assert _listing(tmp_path) == []
