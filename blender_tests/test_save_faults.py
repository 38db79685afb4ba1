"""The .blend of a headless bake (gdpnet_blender.headless._save_blend) under a kill and a full
disk: the file at the output path is the previous .blend or the new one, whole; a full disk
is refused with "cannot write PATH: No space left on device" (exit 2 from the command, no
traceback) and the previous file kept.

    blender -b --factory-startup --python-exit-code 1 -P blender_tests/test_save_faults.py -- --fixtures DIR

The kills: the scene is forked (os.fork) and the child saves while the parent SIGKILLs it
after a delay; 16 delays spread evenly over 1.25 times one save's duration in such a child,
each moved by a random fraction of its slot (numpy's generator, seed 0). The file left must
be the previous one, byte for byte, or a whole new .blend (its closing ENDB block written).
Prints one JSON line with the outcomes.
"""
import hashlib
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import harness as h  # noqa: E402

from gdpnet_blender import headless  # noqa: E402

bpy = h.bpy
FX = h.Fixtures(h.parse_args().fixtures)
TMP = tempfile.mkdtemp(prefix="gdpnet_save_faults_")
POINTS = 16


def _digest(path):
    with open(path, "rb") as f:
        return hashlib.sha256(f.read()).hexdigest()


def _scene(subdivisions=250):
    """A scene heavy enough that a save takes a while (250: about 9 MB); its object."""
    h.empty_scene()
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=subdivisions, y_subdivisions=subdivisions)
    return bpy.context.active_object


def _save(path):
    headless._save_blend(path, h.core)


def _state(path, previous):
    """"old" (the bytes of digest ``previous``), "new" (a whole .blend, from its "BLENDER"
    header to its closing ENDB block, holding the object "new"), "absent" or "torn"."""
    if not os.path.exists(path):
        return "absent"
    if _digest(path) == previous:
        return "old"
    with open(path, "rb") as f:
        data = _uncompressed(f.read())
    whole = data is not None and data.startswith(b"BLENDER") and b"ENDB" in data[-32:]
    return "new" if whole and b"OBnew\0" in data else "torn"


ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"


def _uncompressed(data):
    """The .blend bytes of ``data``: Blender 5 writes zstd-compressed files by default; None
    when the compressed stream is cut short."""
    if not data.startswith(ZSTD_MAGIC):
        return data
    try:
        import zstandard  # bundled with the bpy module
    except ImportError:
        r = subprocess.run(["zstd", "-dc"], input=data, capture_output=True)
        return r.stdout if r.returncode == 0 else None
    try:
        with zstandard.ZstdDecompressor().stream_reader(io.BytesIO(data), read_across_frames=True) as z:
            return z.read()
    except zstandard.ZstdError:
        return None


def _in_child(path, delay=None):
    """Forks; the child saves the scene to ``path``. With ``delay``, the parent SIGKILLs the
    child ``delay`` seconds after it says it starts and returns whether the kill ended it;
    without, it waits for the child and returns the seconds the save took there."""
    r, w = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            os.close(r)
            os.write(w, b"1")
            _save(path)
            if delay is not None:
                time.sleep(60)
        finally:
            os._exit(0)
    os.close(w)
    os.read(r, 1)
    os.close(r)
    t0 = time.perf_counter()
    if delay is None:
        os.waitpid(pid, 0)
        return time.perf_counter() - t0
    if delay > 0:
        time.sleep(delay)
    os.kill(pid, signal.SIGKILL)
    _, status = os.waitpid(pid, 0)
    return os.WIFSIGNALED(status)


def test_kill_during_save_leaves_the_old_or_the_new_file():
    import numpy as np

    folder = os.path.join(TMP, "kill")
    os.makedirs(folder)
    obj = _scene()
    out = os.path.join(folder, "out")
    os.makedirs(out)
    target = os.path.join(out, "bake.blend")
    save_s = _in_child(target)  # one save's duration in a forked child
    rng = np.random.default_rng(0)
    outcomes, stale_after_kill, bad = {"old": 0, "new": 0, "absent": 0, "torn": 0}, 0, []
    for i in range(POINTS):
        obj.name = "old"  # the version is the object's name
        _save(target)
        previous = _digest(target)
        obj.name = "new"
        delay = (i + rng.uniform()) / POINTS * 1.25 * save_s
        assert _in_child(target, delay)
        state = _state(target, previous)
        outcomes[state] += 1
        if state in ("torn", "absent"):
            bad.append((i, delay, state))
        stale_after_kill += len(os.listdir(out)) > 1
        _save(target)  # the next save cleans what the killed one left
        assert os.listdir(out) == ["bake.blend"], os.listdir(out)
    print(json.dumps({"kind": "blend", "points": POINTS, "write_s": save_s, "outcomes": outcomes,
                      "stale_after_kill": stale_after_kill, "stale_after_rewrite": 0}), flush=True)
    assert not bad, bad


def _mount_tmpfs(folder, size):
    os.makedirs(folder)
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", folder], capture_output=True,
                       text=True)
    return r.returncode == 0, r.stderr.strip()


def _fill(folder):
    """Fills the file system of ``folder`` (a filler file) up to its last bytes."""
    with open(os.path.join(folder, "filler"), "wb") as f:
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
        try:
            f.truncate(max(0, f.tell() - 32768))  # a little room: the write starts, then fails
        except OSError:
            pass


def test_full_disk_keeps_the_previous_file_and_says_so():
    disk = os.path.join(TMP, "disk")
    ok, why = _mount_tmpfs(disk, "32m")
    if not ok:
        print(f"SKIP test_full_disk_keeps_the_previous_file_and_says_so: cannot mount a tmpfs ({why})")
        return
    try:
        obj = _scene()
        target = os.path.join(disk, "bake.blend")
        _save(target)
        before = _digest(target)
        _fill(disk)
        obj.name = "new"
        try:
            _save(target)
        except h.core.BakeError as exc:
            message = str(exc)
        else:
            raise AssertionError("the save onto a full disk did not fail")
        assert message == f"cannot write {target}: No space left on device", message
        assert _digest(target) == before
        assert sorted(os.listdir(disk)) == ["bake.blend", "filler"], os.listdir(disk)
        # the command: exit 2, one line, no traceback
        h.empty_scene()
        h.demo_head()
        line = os.path.join(disk, "line.blend")
        err, real = io.StringIO(), sys.stderr
        sys.stderr = err
        try:
            code = headless.main(["--model", FX.model, "--audio", FX.speech, "--object", "head", "--out", line,
                                  "--quiet"])
        finally:
            sys.stderr = real
        assert code == 2, (code, err.getvalue())
        assert err.getvalue().strip().splitlines()[-1] == \
            f"{headless.PROG}: error: cannot write {line}: No space left on device", err.getvalue()
        assert "Traceback" not in err.getvalue()
        assert not os.path.exists(line)
        assert all(not f.startswith(".") for f in os.listdir(disk)), os.listdir(disk)
        print(json.dumps({"kind": "blend", "full_disk_message": message}), flush=True)
    finally:
        subprocess.run(["umount", "-l", disk], check=False)


h.main(globals())
