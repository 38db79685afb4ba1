"""File names the native module takes and gives back: str, bytes, pathlib, and names that are
not UTF-8 (Linux allows any bytes but "/" and NUL; os.listdir returns them as surrogate escapes)."""
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from conftest import write_tone_wav

ODD = b"clip \xff\xfe \xc3("  # not UTF-8: a lone 0xff, 0xfe and a cut two-byte sequence


def odd(tmp_path, suffix):
    return os.path.join(str(tmp_path), os.fsdecode(ODD + suffix.encode()))


@pytest.fixture()
def nat():
    from gdpnet import _native

    return _native


def test_mesh_round_trip_under_odd_names(tmp_path, nat):
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    f = np.array([[0, 1, 2]], np.int32)
    for ext in (".ply", ".obj"):
        path = odd(tmp_path, ext)
        nat.write_mesh(path, v, f)
        assert os.fsencode(os.path.basename(path)) in os.listdir(os.fsencode(str(tmp_path)))
        for form in (path, pathlib.Path(path), os.fsencode(path)):
            got_v, got_f = nat.read_mesh(form)
            np.testing.assert_array_equal(got_v, v)
            np.testing.assert_array_equal(got_f, f)


def test_obj_sequence_names_come_back_as_the_os_gives_them(tmp_path, nat):
    folder = odd(tmp_path, " frames")
    os.makedirs(folder)
    v = np.zeros((2, 3, 3), np.float32)
    v[:, 1, 0] = v[:, 2, 1] = 1
    paths = nat.write_obj_sequence(folder, os.fsdecode(b"take\xff"), v, np.array([[0, 1, 2]], np.int32))
    assert sorted(paths) == sorted(os.path.join(folder, n) for n in os.listdir(folder))
    for p in paths:
        assert nat.read_mesh(p)[0].shape == (3, 3)


def test_missing_odd_name_is_a_format_error_quoting_it(tmp_path, nat):
    with pytest.raises(nat.FormatError, match=r"file not found") as e:
        nat.read_mesh(odd(tmp_path, ".obj"))
    assert "clip" in str(e.value)


def test_audio_model_and_checkpoint_paths(tmp_path, nat, trained):
    wav = odd(tmp_path, ".wav")
    write_tone_wav(pathlib.Path(wav), seconds=0.5)
    x, rate = nat.decode_audio(wav)
    assert rate == 16000 and len(x) == 8000
    assert nat.audio_features(pathlib.Path(wav)).shape[1:] == (16, 40)
    model = odd(tmp_path, ".safetensors")
    trained.save(model)
    assert nat.Model.load(os.fsencode(model)).config.num_vertices == trained.config.num_vertices
    c = nat.TrainConfig()
    c.checkpoint_path = pathlib.Path(odd(tmp_path, ".ckpt"))
    assert os.fsencode(c.checkpoint_path) == os.fsencode(str(tmp_path)) + b"/" + ODD + b".ckpt"


def test_cli_speaks_and_reads_odd_names(tmp_path):
    """As a shell runs it: the names print as their bytes on stdout (ls does the same)."""
    from conftest import ROOT

    wav, out = odd(tmp_path, ".wav"), odd(tmp_path, ".npy")
    env = dict(os.environ, PYTHONPATH=ROOT, PYTHONIOENCODING="utf-8")
    for argv in (["speak", "a test", "--out", wav], ["features", wav, "--out", out]):
        r = subprocess.run([sys.executable, "-m", "gdpnet", *argv], env=env, capture_output=True)
        assert r.returncode == 0, r.stderr.decode(errors="replace")
        assert ODD in r.stdout + r.stderr
    assert np.load(out).shape[1:] == (16, 40)
