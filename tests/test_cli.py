"""The command line's table and exit codes: every subcommand refuses a bad input with exit
status 2 and one line "gdpnet CMD: error: ...", a failure exits 1, a cancel 130."""
import json
import os
import wave

import numpy as np
import pytest

import gdpnet
from conftest import small_configs, synth_corpus, toy_data, write_tone_wav
from gdpnet import cli, console

NAMES = ["alice", "bob"]


def _run(capsys, *argv):
    """(exit status, stdout, the non-empty stderr lines) of cli.main(argv)."""
    capsys.readouterr()
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, [line for line in err.replace("\r", "\n").splitlines() if line.strip()]


def _refused(capsys, command, *argv, match):
    rc, _, err = _run(capsys, command, *argv)
    assert rc == 2, err
    assert len(err) == 1, err
    assert err[0].startswith(f"gdpnet {command}: error: ") and match in err[0], err[0]


def _write_wav(path, seconds=1.0):
    return write_tone_wav(path, seconds=seconds)


@pytest.fixture(scope="module")
def native_model(tmp_path_factory):
    """A small native-feature model, its file and a mesh of its topology."""
    d = tmp_path_factory.mktemp("cli")
    mc, tc = small_configs("a", n=30, d=gdpnet.frontends.NATIVE.dim, epochs=1, pairs_per_batch=16, seed=1,
                           threads=2)
    mc.feature_type = gdpnet.NATIVE_FEATURE_TYPE
    data = toy_data(frames_per_seq=40, sequences=2, n=30, d=gdpnet.frontends.NATIVE.dim)
    t = gdpnet.Trainer(mc, tc, NAMES)
    t.initialize(data)
    t.run(data)
    model = t.model()
    path = str(d / "m.safetensors")
    model.save(path)
    mesh = str(d / "t.ply")
    gdpnet.write_mesh(mesh, data["templates"][0], np.arange(30, dtype=np.int32).reshape(10, 3))
    return model, path, mesh, _write_wav(d / "speech.wav")


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "cli_tiny", subjects=3, sentences=2, seed=4)


# --- the table --------------------------------------------------------------------------

def test_every_command_is_in_the_table(capsys):
    names = [c.name for c in cli.COMMANDS]
    assert names == ["bench", "features", "synth", "predict", "train", "eval", "ablation", "eval-real", "align-real",
                     "speak", "check", "info"]
    assert set(cli.build_parser().command_parsers) == set(names)
    rc, out, _ = _run(capsys, "--help")
    assert rc == 0 and all(n in out for n in names) and "exit status" in out
    rc, out, _ = _run(capsys, "--version")
    assert rc == 0 and gdpnet.__version__ in out
    rc, out, _ = _run(capsys)
    assert rc == 2 and "COMMAND" in out


# --- refused inputs: 2 ------------------------------------------------------------------

def test_usage_errors_are_one_line(capsys):
    _refused(capsys, "check", "--bogus", match="unrecognized arguments: --bogus")
    _refused(capsys, "train", match="the following arguments are required: --data, --out")
    _refused(capsys, "predict", "--model", "m", "--template", "t", "--out", "o", "--fps", "fast",
             match="argument --fps: invalid float value: 'fast'")


def test_bench_refuses(capsys, tmp_path):
    _refused(capsys, "bench", "--repeats", "0", match="--repeats must be at least 1")
    _refused(capsys, "bench", "--portable", tmp_path, match="no gdpnet/ folder")


def test_features_refuses_and_runs(capsys, tmp_path):
    _refused(capsys, "features", tmp_path / "nope.wav", "--out", tmp_path / "f.npy", match="nope.wav")
    wav = _write_wav(tmp_path / "a.wav", seconds=0.5)
    _refused(capsys, "features", wav, "--out", tmp_path / "f.npy", "--fps", "0", match="--fps must be positive")
    rc, out, _ = _run(capsys, "features", wav, "--out", tmp_path / "f.npy", "--fps", "30")
    assert rc == 0 and "15 windows of 16 x 40" in out
    assert np.load(tmp_path / "f.npy").shape == (15, 16, gdpnet.frontends.NATIVE.dim)


def test_synth_refuses(capsys, tmp_path):
    _refused(capsys, "synth", "--template", tmp_path / "nope.ply", "--out", tmp_path / "c", match="nope.ply")
    _refused(capsys, "synth", "--demo-head", "--subjects", "2", "--out", tmp_path / "c",
             match="subjects must be at least 3")
    head = gdpnet.demo_head()
    mesh = tmp_path / "head.ply"
    gdpnet.write_mesh(str(mesh), head["vertices"], head["faces"])
    for name, text in (("cut.json", '{"a": 1'), ("words.json", '[1, "x"]'), ("dict.json", '{"loop": [1]}')):
        (tmp_path / name).write_text(text)
        _refused(capsys, "synth", "--template", mesh, "--mouth-loop", tmp_path / name, "--out", tmp_path / "c",
                 match=f"{name} is not a mouth loop")


def test_predict_refuses_and_runs(capsys, native_model, tmp_path):
    model, path, mesh, wav = native_model
    out = tmp_path / "v.npy"
    _refused(capsys, "predict", "--model", tmp_path / "no.safetensors", "--audio", wav, "--template", mesh,
             "--out", out, match="no.safetensors does not exist")
    _refused(capsys, "predict", "--model", path, "--audio", wav, "--template", mesh, "--out", out,
             "--style", "carol", match="identities: alice, bob")
    rc, stdout, _ = _run(capsys, "predict", "--model", path, "--audio", wav, "--template", mesh, "--out", out)
    assert rc == 0 and "frames of 30 vertices" in stdout
    v = np.load(out)
    # the default style is the mean of the identities
    template = gdpnet.read_mesh(mesh)[0]
    ref = model.predict(gdpnet.audio_features(wav, fps=model.fps), template, style=np.array([0.5, 0.5]))
    assert v.shape == ref.shape and np.abs(v - ref).max() <= 1e-5


def test_train_refuses(capsys, tmp_path, tiny):
    _refused(capsys, "train", "--data", tmp_path / "nowhere", "--out", tmp_path / "m.safetensors",
             match="not a VOCASET folder")
    _refused(capsys, "train", "--data", tiny, "--out", tmp_path / "m.safetensors", "--variant", "a",
             "--augment", "1.5", "--epochs", "1", match="augment_probability must be in [0, 1]")
    assert not os.path.exists(tmp_path / "m.safetensors")


def test_eval_refuses(capsys, tmp_path, tiny, native_model):
    _, path, _, _ = native_model
    _refused(capsys, "eval", "--model", tmp_path / "no.safetensors", "--data", tiny,
             match="no.safetensors does not exist")
    _refused(capsys, "eval", "--model", path, "--data", tiny, match="the model has 30 vertices")


def test_ablation_refuses(capsys, tmp_path, tiny):
    _refused(capsys, "ablation", "--data", tiny, "--out", tmp_path / "r", "--variants", "az",
             match="unknown variant 'z'")
    _refused(capsys, "ablation", "--data", tiny, "--out", tmp_path / "r", "--seeds", "one",
             match="--seeds 'one'")
    _refused(capsys, "ablation", "--data", tiny, "--out", tmp_path / "none", "--evaluate-only",
             match="no ablation report")


def test_speak_refuses(capsys, tmp_path, monkeypatch):
    _refused(capsys, "speak", "", "--out", tmp_path / "s.wav", match="the text is empty")

    def no_speech(text, **voice):
        raise RuntimeError("synthesize: this build of gdpnet has no speech synthesiser (built without "
                           "espeak-ng)")

    monkeypatch.setattr(gdpnet._native, "synthesize", no_speech)
    _refused(capsys, "speak", "Hello.", "--out", tmp_path / "s.wav", match="no speech synthesiser")
    assert not os.path.exists(tmp_path / "s.wav")


def test_check_refuses(capsys):
    _refused(capsys, "check", "--verbose", match="unrecognized arguments: --verbose")


def test_info_refuses_and_runs(capsys, tmp_path, native_model):
    _, path, _, _ = native_model
    _refused(capsys, "info", tmp_path / "nope.safetensors", match="nope.safetensors does not exist")
    junk = tmp_path / "junk.safetensors"
    junk.write_bytes(b"not a model")
    _refused(capsys, "info", junk, match="cannot use the model file")
    rc, out, _ = _run(capsys, "info", path, "--json")
    info = json.loads(out)
    assert rc == 0 and info["identities"] == NAMES and info["front_end"] == "native"


# --- failures: 1, cancels: 130 -----------------------------------------------------------

def test_an_unexpected_error_fails_with_one_line(capsys, monkeypatch, native_model):
    _, path, _, _ = native_model

    def broken(path):
        raise RuntimeError("the disk caught fire")

    monkeypatch.setattr(cli.bake, "load_model", broken)
    monkeypatch.delenv("GDPNET_DEBUG", raising=False)
    rc, _, err = _run(capsys, "info", path)
    assert rc == 1 and len(err) == 1
    assert err[0] == ("gdpnet info: failed: RuntimeError: the disk caught fire "
                      "(set GDPNET_DEBUG=1 for the traceback)")
    monkeypatch.setenv("GDPNET_DEBUG", "1")
    rc, _, err = _run(capsys, "info", path)
    assert rc == 1 and err[0].startswith("Traceback")
    assert err[-1] == "gdpnet info: failed: RuntimeError: the disk caught fire"


def _interrupt(text, end=False):
    raise KeyboardInterrupt


def test_predict_cancelled(capsys, monkeypatch, native_model, tmp_path):
    _, path, mesh, wav = native_model
    monkeypatch.setattr(console, "progress", _interrupt)
    out = tmp_path / "v.npy"
    rc, _, err = _run(capsys, "predict", "--model", path, "--audio", wav, "--template", mesh, "--out", out)
    assert rc == 130 and err == ["gdpnet predict: cancelled"] and not out.exists()


def test_train_cancelled(capsys, monkeypatch, tiny, tmp_path):
    monkeypatch.setattr(console, "progress", _interrupt)
    out = tmp_path / "m.safetensors"
    rc, _, err = _run(capsys, "train", "--data", tiny, "--out", out, "--variant", "a", "--epochs", "1",
                      "--augment", "0")
    assert rc == 130 and err[-1] == "gdpnet train: cancelled" and not out.exists()


def test_train_resumes_from_a_checkpoint(capsys, tiny, tmp_path):
    ck, first, second, report = (tmp_path / n for n in ("ck.bin", "a.safetensors", "b.safetensors", "r.json"))
    rc, _, err = _run(capsys, "train", "--data", tiny, "--out", first, "--variant", "a", "--epochs", "1",
                      "--checkpoint", ck, "--augment", "0.25")
    assert rc == 0 and ck.exists(), err
    rc, _, err = _run(capsys, "train", "--data", tiny, "--out", second, "--variant", "a", "--epochs", "2",
                      "--resume", ck, "--augment", "0", "--report", report)
    assert rc == 0, err
    rep = json.loads(report.read_text())
    # the checkpoint's configs decide: two epochs in all, its augmentation (not --augment 0)
    assert rep["epochs"] == 2 and len(rep["history"]) == 2 and rep["augment_probability"] == 0.25
