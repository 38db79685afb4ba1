"""predict writes its (F, N, 3) vertices in chunks (gdpnet.npystream): the same file as a
whole-array save, a refusal naming the size when the folder has no room, no partial file."""
import collections
import os

import numpy as np
import pytest

import gdpnet
from conftest import small_configs, toy_data, write_tone_wav
from gdpnet import cli, npystream


def test_write_npy_in_chunks_equals_np_save(tmp_path):
    a = np.random.default_rng(0).normal(size=(7, 5, 3)).astype(np.float32)
    path = str(tmp_path / "a.npy")
    npystream.write_npy(path, a.shape, np.float32, (a[i:i + 3] for i in range(0, 7, 3)))
    ref = str(tmp_path / "ref.npy")
    np.save(ref, a)
    with open(path, "rb") as f, open(ref, "rb") as g:
        assert f.read() == g.read()
    assert os.path.getsize(path) == npystream.npy_bytes(a.shape)
    assert sorted(os.listdir(tmp_path)) == ["a.npy", "ref.npy"]


@pytest.mark.parametrize("chunks, match", [
    ([np.zeros((2, 5, 3))], "2 rows, not 4"),
    ([np.zeros((3, 5, 3)), np.zeros((3, 5, 3))], "more than 4 rows"),
    ([np.zeros((4, 4, 3))], "does not fit"),
])
def test_write_npy_refuses_wrong_chunks_and_leaves_nothing(tmp_path, chunks, match):
    path = str(tmp_path / "a.npy")
    with pytest.raises(ValueError, match=match):
        npystream.write_npy(path, (4, 5, 3), np.float32, iter(chunks))
    assert os.listdir(tmp_path) == []


def test_check_room_names_the_size(tmp_path, monkeypatch):
    Usage = collections.namedtuple("Usage", "total used free")
    monkeypatch.setattr(npystream.shutil, "disk_usage", lambda p: Usage(10 << 30, 9 << 30, 1 << 30))
    npystream.check_room(str(tmp_path / "x.npy"), 1 << 29)
    with pytest.raises(ValueError, match=r"needs 2\.00 GiB.*1\.00 GiB free"):
        npystream.check_room(str(tmp_path / "x.npy"), 2 << 30)


@pytest.fixture(scope="module")
def model_files(tmp_path_factory):
    d = tmp_path_factory.mktemp("stream")
    mc, tc = small_configs("a", n=30, d=gdpnet.frontends.NATIVE.dim, epochs=1, pairs_per_batch=16, seed=2,
                           threads=2)
    mc.feature_type = gdpnet.NATIVE_FEATURE_TYPE
    data = toy_data(frames_per_seq=40, sequences=2, n=30, d=gdpnet.frontends.NATIVE.dim)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    t.run(data)
    model = t.model()
    path = str(d / "m.safetensors")
    model.save(path)
    mesh = str(d / "t.ply")
    gdpnet.write_mesh(mesh, data["templates"][0], np.arange(30, dtype=np.int32).reshape(10, 3))
    return model, path, mesh, write_tone_wav(d / "speech.wav", seconds=2.0)


def test_predict_in_many_chunks_matches_the_prediction(model_files, tmp_path, monkeypatch, capsys):
    model, path, mesh, wav = model_files
    monkeypatch.setattr(cli, "PREDICT_CHUNK_BYTES", 30 * 12 * 7)  # 7 frames a chunk
    out = tmp_path / "v"  # no extension: written as v.npy, as np.save names it
    assert cli.main(["predict", "--model", path, "--audio", str(wav), "--template", mesh, "--out", str(out),
                     "--fps", "25"]) == 0
    v = np.load(str(out) + ".npy")
    template = gdpnet.read_mesh(mesh)[0]
    ref = model.predict(gdpnet.audio_features(str(wav), fps=model.fps), template, style=np.array([0.5, 0.5]))
    ref = gdpnet.bake.resample(ref, model.fps, 25.0)
    assert v.shape == ref.shape and v.shape[0] > 7 and np.abs(v - ref).max() <= 1e-5
    assert f"{out}.npy: {v.shape[0]} frames of 30 vertices at 25 fps" in capsys.readouterr().out


def test_predict_refuses_an_output_larger_than_the_free_space(model_files, tmp_path, monkeypatch, capsys):
    _, path, mesh, wav = model_files
    Usage = collections.namedtuple("Usage", "total used free")
    monkeypatch.setattr(npystream.shutil, "disk_usage", lambda p: Usage(1 << 20, 1 << 20, 1000))
    out = tmp_path / "v.npy"
    capsys.readouterr()
    rc = cli.main(["predict", "--model", path, "--audio", str(wav), "--template", mesh, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "gdpnet predict: error: " in err and "the output (" in err and "frames x 30 vertices" in err and "GiB free" in err, err
    assert not out.exists() and os.listdir(tmp_path) == []
