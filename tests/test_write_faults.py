"""Faults during writes: a SIGKILL at any point of a write leaves every output whole (the
previous version or the new one); a full disk is refused with a message naming the file
and "No space left on device", the previous file kept; a training killed and resumed ends
with the same model as one never interrupted.

The kills are made by tests/write_faults_driver.py (one JSON line per output kind); the
full disk is a small tmpfs (needs root: skipped, saying why, where mount is refused)."""
import hashlib
import json
import os
import signal
import struct
import subprocess
import sys
import time

import numpy as np
import pytest

import gdpnet
from conftest import ROOT, small_configs, synth_corpus, toy_data
from gdpnet import atomic

DRIVER = os.path.join(ROOT, "tests", "write_faults_driver.py")
PY = sys.executable
ENV = dict(os.environ, PYTHONPATH=ROOT, PYTHONDONTWRITEBYTECODE="1")
NO_SPACE = os.strerror(28)  # ENOSPC: "No space left on device"

#: output kind -> kill points (the driver's docstring says how they are spread)
KINDS = {"model": 24, "checkpoint": 24, "npy": 24, "json": 24, "text": 24, "mesh": 24, "objseq": 10, "corpus": 8}


def _driver(kind, folder, points):
    r = subprocess.run([PY, DRIVER, kind, str(folder), "--points", str(points), "--seed", "7"],
                       capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    report = json.loads(r.stdout.strip().splitlines()[-1])
    print(json.dumps(report))  # the figures (pytest -s shows them)
    return report


@pytest.mark.parametrize("kind", list(KINDS))
def test_a_kill_at_any_point_leaves_the_old_or_the_new_file(kind, tmp_path):
    r = _driver(kind, tmp_path, KINDS[kind])
    assert r["errors"] == []
    assert r["outcomes"]["torn"] == 0
    assert sum(r["outcomes"].values()) == r["points"] >= KINDS[kind]
    assert r["stale_after_rewrite"] == 0


# --- a full disk ------------------------------------------------------------------------

@pytest.fixture
def disk(tmp_path):
    """A 16 MB tmpfs; ``fill()`` then leaves it 32 KB free (a write starts, then fails)."""
    where = tmp_path / "disk"
    where.mkdir()
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=16m", "tmpfs", str(where)],
                       capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs for the full-disk tests (needs root): {r.stderr.strip()}")
    try:
        yield where
    finally:
        subprocess.run(["umount", "-l", str(where)], check=False)


def _fill(folder):
    with open(os.path.join(folder, "filler"), "wb") as f:
        try:
            while True:
                f.write(b"\0" * 65536)
                f.flush()
        except OSError:
            pass
        f.truncate(max(0, f.tell() - 32768))


def _digests(folder):
    out = {}
    for name in sorted(os.listdir(folder)):
        p = os.path.join(folder, name)
        if os.path.isfile(p) and name != "filler":
            with open(p, "rb") as f:
                out[name] = hashlib.sha256(f.read()).hexdigest()
    return out


def _big_trainer():
    data = toy_data(frames_per_seq=20, sequences=2, n=3000, d=6)
    mc, tc = small_configs("a", n=3000, d=6, epochs=1, pairs_per_batch=8, seed=1, threads=1)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    return t


def test_full_disk_native_writers_name_the_file_and_keep_the_previous_one(disk):
    t = _big_trainer()
    model, ck = str(disk / "m.safetensors"), str(disk / "ck.safetensors")
    rng = np.random.default_rng(0)
    mesh_v, mesh_f = rng.normal(0, 1, (30000, 3)).astype(np.float32), np.arange(30000, dtype=np.int32).reshape(-1, 3)
    obj, ply = str(disk / "head.obj"), str(disk / "head.ply")
    t.model().save(model)
    t.save_checkpoint(ck)
    gdpnet.write_mesh(obj, mesh_v[:300], mesh_f[:100])
    gdpnet.write_mesh(ply, mesh_v[:300], mesh_f[:100])
    before = _digests(disk)
    _fill(disk)
    writes = [(model, lambda: t.model().save(model)), (ck, lambda: t.save_checkpoint(ck)),
              (obj, lambda: gdpnet.write_mesh(obj, mesh_v, mesh_f)),
              (ply, lambda: gdpnet.write_mesh(ply, mesh_v, mesh_f)),
              (str(disk / "f_000000.obj"),
               lambda: gdpnet.write_obj_sequence(str(disk), "f", mesh_v[None].repeat(2, 0), mesh_f))]
    for path, write in writes:
        with pytest.raises(ValueError) as info:
            write()
        msg = str(info.value)
        assert NO_SPACE in msg and os.path.basename(path) in msg, msg
    assert _digests(disk) == before  # the previous files, and no temporary file left


def test_full_disk_python_writers_name_the_file_and_keep_the_previous_one(disk):
    from gdpnet import phonemes

    paths = {k: str(disk / n) for k, n in (("npy", "v.npy"), ("json", "r.json"), ("text", "take.json"))}
    atomic.save_npy(paths["npy"], np.zeros(10, np.float32))
    atomic.write_json(paths["json"], {"v": 0})
    utt = {"text": "x", "seconds": 9.0, "phonemes": [["a", i * 0.001, False] for i in range(3000)]}
    phonemes.write_phonemes(paths["text"], dict(utt, phonemes=utt["phonemes"][:2]))
    before = _digests(disk)
    _fill(disk)
    writes = {"npy": lambda: atomic.save_npy(paths["npy"], np.ones((100, 1000), np.float32)),
              "json": lambda: atomic.write_json(paths["json"], {"rows": list(range(30000))}),
              "text": lambda: phonemes.write_phonemes(paths["text"], utt)}
    for kind, write in writes.items():
        with pytest.raises(atomic.WriteError) as info:
            write()
        assert str(info.value) == f"cannot write {paths[kind]}: {NO_SPACE}"
    assert _digests(disk) == before


def _command(*argv, cwd=None):
    r = subprocess.run([PY, "-m", "gdpnet", *map(str, argv)], capture_output=True, text=True, env=ENV, cwd=cwd,
                       timeout=600)
    return r.returncode, r.stdout, r.stderr


def _one_line_refusal(rc, err, command, path):
    """Exit status 2 (refused output), no traceback, one line "COMMAND: error: ..." naming
    ``path`` and the full disk (progress lines aside)."""
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith(f"{command}: error:")]
    assert rc == 2 and "Traceback" not in err, err
    assert len(lines) == 1 and str(path) in lines[0] and NO_SPACE in lines[0], err


def test_full_disk_commands_fail_in_one_line(disk, tmp_path):
    wav = str(tmp_path / "speech.wav")
    from conftest import write_tone_wav

    write_tone_wav(wav, seconds=2.0)
    corpus = disk / "corpus"

    def synth(seed):
        return _command("synth", "--demo-head", "--out", corpus, "--subjects", 3, "--sentences", 1, "--fps", 10,
                        "--seed", seed, "--engines", "espeak-ng", "--dry", "--no-cross-language")

    rc, _, err = synth(0)
    assert rc == 0, err
    npy = disk / "f.npy"
    rc, _, err = _command("features", wav, "--out", npy)
    assert rc == 0, err
    before, before_corpus = _digests(disk), _digests(corpus)
    _fill(disk)
    rc, _, err = _command("features", wav, "--out", npy)
    _one_line_refusal(rc, err, "gdpnet features", npy)
    rc, _, err = synth(1)
    _one_line_refusal(rc, err, "gdpnet synth", corpus)
    assert _digests(disk) == before and _digests(corpus) == before_corpus


# --- resume after a kill -----------------------------------------------------------------

def _tensors(path):
    """{name: (dtype, shape, bytes)} of a safetensors file, and its metadata."""
    with open(path, "rb") as f:
        raw = f.read()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    meta = header.pop("__metadata__", {})
    data = raw[8 + n:]
    return {k: (v["dtype"], tuple(v["shape"]), data[v["data_offsets"][0]:v["data_offsets"][1]])
            for k, v in header.items()}, meta


def _inode(path):
    try:
        return os.stat(path).st_ino
    except FileNotFoundError:
        return None


def _kill_after_checkpoints(cmd, ck, writes, delay):
    """Runs ``cmd``; SIGKILLs it ``delay`` seconds after its ``writes``-th new checkpoint
    file appears (each write renames a new file over ``ck``: a new inode). False when the
    run ended by itself first."""
    last = _inode(ck)
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, env=ENV)
    seen = 0
    end = time.monotonic() + 300
    try:
        while seen < writes and time.monotonic() < end and p.poll() is None:
            ino = _inode(ck)
            if ino is not None and ino != last:
                seen, last = seen + 1, ino
            time.sleep(0.002)
        assert seen == writes or p.poll() == 0, f"no checkpoint {writes}: {p.stderr.read() if p.poll() else ''}"
        time.sleep(delay)
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    return p.returncode == -signal.SIGKILL


def test_training_killed_twice_and_resumed_equals_the_uninterrupted_run(tmp_path_factory, tmp_path):
    corpus = synth_corpus(tmp_path_factory, "faults_resume", subjects=3, sentences=1, seed=4)
    base = [PY, "-m", "gdpnet", "train", "--data", corpus, "--variant", "a", "--epochs", "3", "--augment", "0",
            "--threads", "1", "--seed", "3", "--no-validation"]
    whole, resumed, ck = (str(tmp_path / n) for n in ("whole.safetensors", "resumed.safetensors", "ck.safetensors"))
    r = subprocess.run(base + ["--out", whole], capture_output=True, text=True, env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr
    rng = np.random.default_rng(11)
    # killed after the checkpoint of epoch 1, then (resumed) after the next one, at random instants
    assert _kill_after_checkpoints(base + ["--out", resumed, "--checkpoint", ck], ck, 1, float(rng.uniform(0, 0.2)))
    gdpnet.Trainer.resume(ck)  # the checkpoint left by the kill is whole
    _kill_after_checkpoints(base + ["--out", resumed, "--checkpoint", ck, "--resume", ck], ck, 1,
                            float(rng.uniform(0, 0.2)))
    gdpnet.Trainer.resume(ck)
    r = subprocess.run(base + ["--out", resumed, "--checkpoint", ck, "--resume", ck], capture_output=True, text=True,
                       env=ENV, timeout=600)
    assert r.returncode == 0, r.stderr
    a, meta_a = _tensors(whole)
    b, meta_b = _tensors(resumed)
    assert sorted(a) == sorted(b)
    for name in a:
        assert a[name] == b[name], f"tensor {name} differs"
    print(json.dumps({"resume": "equal tensors", "tensors": len(a), "bytes_identical":
                      open(whole, "rb").read() == open(resumed, "rb").read(),
                      "metadata_keys_differing": sorted(k for k in set(meta_a) | set(meta_b)
                                                        if meta_a.get(k) != meta_b.get(k))}))
