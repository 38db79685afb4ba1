"""Tests of gdpnet.bake, the bpy-free half of the Blender bake, and the predict command."""
import os
import pickle
import subprocess
import sys
import wave

import numpy as np
import pytest

import gdpnet
from gdpnet import bake
from conftest import ROOT, small_configs, toy_data

RATES = [(24, 1.0), (25, 1.0), (30, 1.001), (30, 1.0), (50, 1.0), (60, 1.0)]


def _model(feature_type, d, n=30):
    """A small model trained for two epochs (so that its bias is not zero)."""
    mc, tc = small_configs("f", n=n, d=d, epochs=2, pairs_per_batch=16, learning_rate=2e-3,
                           seed=3, threads=2)
    mc.feature_type = feature_type
    data = toy_data(frames_per_seq=40, sequences=2, n=n, d=d)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    t.run(data)
    return t.model(), data["templates"][0]


def write_wav(path, samples, rate):
    pcm = (np.clip(samples, -1, 1) * 32767).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())


@pytest.fixture(scope="module")
def native(tmp_path_factory):
    model, template = _model(gdpnet.NATIVE_FEATURE_TYPE, 40)
    d = tmp_path_factory.mktemp("native")
    model.save(str(d / "native.safetensors"))
    return model, template, d


@pytest.fixture(scope="module")
def speech(tmp_path_factory):
    s = gdpnet.synthesize("Bake the lips in sync.", rate_wpm=190)
    path = tmp_path_factory.mktemp("audio") / "speech.wav"
    write_wav(path, s["samples"], s["sample_rate"])
    return str(path)


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    model, template = _model("deepspeech", 29)
    d = tmp_path_factory.mktemp("ds")
    windows = np.random.default_rng(5).normal(0, 1, (47, 16, 29)).astype(np.float32)
    np.save(d / "ds.npy", windows)
    return model, template, windows, d


def test_scene_frame_count_rounds_the_duration():
    # 90 model frames at 60 fps = 1.5 s
    assert [bake.scene_frame_count(90, 60, f / b) for f, b in RATES] == [36, 38, 45, 45, 75, 90]
    assert bake.scene_frame_count(1, 60, 24) == 1  # never less than one frame
    assert bake.scene_frame_count(0, 60, 24) == 0


def test_resample_is_exact_for_linear_signals_and_holds_edges():
    t = np.arange(61) / 60.0
    v = np.stack([1 + 2 * t, -3 * t], 1)
    assert np.array_equal(bake.resample(v, 60, 60), v.astype(np.float32))
    for fps, base in RATES:
        rate = fps / base
        out = bake.resample(v, 60, rate)
        ts = np.arange(len(out)) / rate
        inside = ts <= t[-1]
        np.testing.assert_allclose(out[inside], np.stack([1 + 2 * ts, -3 * ts], 1)[inside], atol=1e-6)
        np.testing.assert_allclose(out[~inside], np.broadcast_to(v[-1], out[~inside].shape), atol=1e-6)
    # more frames asked than the clip has: the last value is held
    held = bake.resample(v[:3], 60, 60, frames=5)
    assert np.array_equal(held[3:], np.repeat(v[2:3].astype(np.float32), 2, 0))


def _reference(model, feats, template, style, rate):
    """Native prediction at the model's frames, linearly interpolated to the scene's frames."""
    v = model.predict(feats, template, style=style).astype(np.float64)
    frames = bake.scene_frame_count(len(v), model.fps, rate)
    out = np.empty((frames,) + v.shape[1:])
    for j in range(frames):
        x = j / rate * model.fps
        i = min(int(np.floor(x)), len(v) - 1)
        w = min(max(x - i, 0.0), 1.0) if i + 1 < len(v) else 0.0
        out[j] = v[i] * (1 - w) + (v[i + 1] * w if w else 0.0)
    return out


@pytest.mark.parametrize("fps,base", RATES)
def test_both_modes_reproduce_the_native_prediction(native, speech, fps, base):
    model, template, _ = native
    rate = fps / base
    feats = gdpnet.audio_features(speech, fps=model.fps)
    ref = _reference(model, feats, template, "bob", rate)
    plan = bake.plan_bake(model, template, audio=speech, style="bob", scene_fps=rate, start_frame=7)
    assert plan.num_frames == len(ref) and plan.end_frame == 7 + len(ref) - 1
    assert plan.audio == speech and plan.feature_type == gdpnet.NATIVE_FEATURE_TYPE
    # per-frame mode: the keys' vertices
    assert np.abs(plan.frame_vertices() - ref).max() <= 1e-5
    # basis mode: what Blender's relative shape key mix computes, in float32
    values = plan.key_values()
    assert np.abs(values).max() <= 1.0 and np.isclose(np.abs(values).max(), 1.0)
    t32 = plan.template.astype(np.float32)
    deltas = plan.column_keys() - t32  # (K, N, 3)
    mixed = t32 + (plan.offset_key() - t32) + np.einsum("jk,knc->jnc", values, deltas)
    assert np.abs(mixed - ref).max() <= 1e-5
    assert np.abs(plan.offset_key() - t32).max() > 0  # the bias is really there


def test_feature_type_mismatch_is_refused_naming_both(native, ds, speech):
    model, template, _ = native
    _, _, _, dsdir = ds
    with pytest.raises(bake.BakeError, match=r"ds\.npy holds 'deepspeech' \(29 features\) but the model "
                                             r"expects 'gdpnet-logmel40-v1' \(40 features\)"):
        bake.plan_bake(model, template, features=str(dsdir / "ds.npy"))
    dsmodel, dstemplate, windows, _ = ds
    with pytest.raises(bake.BakeError, match="'deepspeech' \\(29 features\\), which cannot be computed "
                                             "from audio"):
        bake.plan_bake(dsmodel, dstemplate, audio=speech)
    pkl = dsdir / "native.pkl"
    with open(pkl, "wb") as f:
        pickle.dump({"subj": {"s01": {"audio": windows, "sample_rate": 22000}}}, f)
    with pytest.raises(bake.BakeError, match="native.pkl holds 'deepspeech'.*expects 'gdpnet-logmel40-v1'"):
        bake.plan_bake(model, template, features=str(pkl))
    native_npy = dsdir / "native40.npy"
    np.save(native_npy, gdpnet.audio_features(speech))
    with pytest.raises(bake.BakeError, match="native40.npy holds 'gdpnet-logmel40-v1' \\(40 features\\) but "
                                             "the model expects 'deepspeech' \\(29 features\\)"):
        bake.plan_bake(dsmodel, dstemplate, features=str(native_npy))
    # the matching types are accepted
    assert bake.plan_bake(model, template, features=str(native_npy), scene_fps=60).num_frames == \
        len(gdpnet.audio_features(speech))


def test_deepspeech_inputs(ds, tmp_path):
    model, template, windows, d = ds
    plan = bake.plan_bake(model, template, features=str(d / "ds.npy"), scene_fps=60, mode="per-frame")
    ref = model.predict(windows, template, style=bake.mean_style(model))  # the bake's default style
    assert np.abs(plan.frame_vertices() - ref).max() <= 1e-5 and plan.audio is None
    one = tmp_path / "one.pkl"
    with open(one, "wb") as f:
        pickle.dump({"subj": {"s01": {"audio": windows[:20], "sample_rate": 22000}}}, f)
    assert bake.plan_bake(model, template, features=str(one), scene_fps=60).num_frames == 20
    two = tmp_path / "two.pkl"
    with open(two, "wb") as f:
        pickle.dump({"subj": {"s01": {"audio": windows[:20]}, "s02": {"audio": windows[:30]}}}, f)
    with pytest.raises(bake.BakeError, match="subject 'subj' has 2 sentences"):
        bake.plan_bake(model, template, features=str(two), subject="subj")
    with pytest.raises(bake.BakeError, match="holds 2 clips"):
        bake.plan_bake(model, template, features=str(two))
    assert bake.plan_bake(model, template, features=str(two), subject="subj", sentence="s02",
                          scene_fps=60).num_frames == 30


def test_template_and_file_errors(native, speech, tmp_path):
    model, template, d = native
    with pytest.raises(bake.BakeError, match="the mesh has 29 vertices but the model expects 30"):
        bake.plan_bake(model, template[:29], audio=speech)
    with pytest.raises(bake.BakeError, match="model file .*missing.safetensors does not exist"):
        bake.plan_bake(str(tmp_path / "missing.safetensors"), template, audio=speech)
    raw = (d / "native.safetensors").read_bytes()
    (tmp_path / "trunc.safetensors").write_bytes(raw[: len(raw) // 2])
    with pytest.raises(bake.BakeError, match="trunc.safetensors"):
        bake.plan_bake(str(tmp_path / "trunc.safetensors"), template, audio=speech)
    with pytest.raises(bake.BakeError, match="audio file .*nope.wav does not exist"):
        bake.plan_bake(model, template, audio=str(tmp_path / "nope.wav"))
    (tmp_path / "noise.wav").write_bytes(b"RIFF....WAVEjunk" * 4)
    with pytest.raises(bake.BakeError, match="noise.wav"):
        bake.plan_bake(model, template, audio=str(tmp_path / "noise.wav"))
    (tmp_path / "bad.npy").write_text("not an array")
    with pytest.raises(bake.BakeError, match="bad.npy: not a readable .npy"):
        bake.plan_bake(model, template, features=str(tmp_path / "bad.npy"))
    with pytest.raises(bake.BakeError, match="exactly one"):
        bake.plan_bake(model, template, audio=speech, features=str(tmp_path / "bad.npy"))
    with pytest.raises(bake.BakeError, match="bake mode 'keys'"):
        bake.plan_bake(model, template, audio=speech, mode="keys")
    with pytest.raises(bake.BakeError, match="start frame"):
        bake.plan_bake(model, template, audio=speech, start_frame=1.5)
    small = bake.PER_FRAME_LIMIT_BYTES
    try:  # a per-frame bake above the limit (2 GiB of keys) is refused; basis mode is not
        bake.PER_FRAME_LIMIT_BYTES = 30 * 12 * 10
        with pytest.raises(bake.BakeError, match=r"per-frame bake of \d+ frames .* use basis mode"):
            bake.plan_bake(model, template, audio=speech, mode="per-frame")
        assert bake.plan_bake(model, template, audio=speech, mode="basis").num_frames > 10
    finally:
        bake.PER_FRAME_LIMIT_BYTES = small


def test_styles(native):
    model, _, _ = native
    np.testing.assert_allclose(bake.resolve_style(model, None), [0.5, 0.5])  # the default: mean
    np.testing.assert_allclose(bake.mean_style(model), [0.5, 0.5])
    assert np.array_equal(bake.resolve_style(model, "alice"), [1, 0])
    assert np.array_equal(bake.resolve_style(model, 0), [1, 0])
    assert np.array_equal(bake.resolve_style(model, "bob"), [0, 1])
    assert np.array_equal(bake.resolve_style(model, "1"), [0, 1])
    np.testing.assert_allclose(bake.resolve_style(model, "alice=1, bob=3"), [0.25, 0.75])
    np.testing.assert_allclose(bake.resolve_style(model, {"alice": 2.0}), [1, 0])
    np.testing.assert_allclose(bake.resolve_style(model, "mean"), [0.5, 0.5])
    with pytest.raises(bake.BakeError, match="'carol' is not one of the model's identities \\(alice, bob\\)"):
        bake.resolve_style(model, "carol=1")
    with pytest.raises(bake.BakeError, match="identities: alice, bob"):
        bake.resolve_style(model, "carol")
    with pytest.raises(bake.BakeError, match="not name=weight"):
        bake.resolve_style(model, "alice=lots")


def test_progress_and_cancel(native, speech):
    model, template, _ = native
    seen = []
    plan = bake.plan_bake(model, template, audio=speech, progress=lambda a, b: seen.append((a, b)))
    assert seen and seen[-1] == (plan.model_frames, plan.model_frames)
    with pytest.raises(gdpnet.Cancelled):
        bake.plan_bake(model, template, audio=speech, cancel=lambda: True)


def test_parse_fps():
    assert bake.parse_fps("30000/1001") == (30, pytest.approx(1.001))
    assert bake.parse_fps(25) == (25, 1.0)
    fps, base = bake.parse_fps("29.97")
    assert fps == 30 and fps / base == pytest.approx(29.97)
    for bad in ("fast", "0", "1/0", "nan"):
        with pytest.raises(bake.BakeError):
            bake.parse_fps(bad)


def _run_cli(*args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "gdpnet", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env)


def test_predict_command(native, speech, ds, tmp_path):
    model, template, d = native
    mesh = tmp_path / "t.ply"
    gdpnet.write_mesh(str(mesh), template, np.arange(30, dtype=np.int32).reshape(10, 3))
    out = tmp_path / "v.npy"
    r = _run_cli("predict", "--model", str(d / "native.safetensors"), "--audio", speech, "--template",
                 str(mesh), "--out", str(out), "--style", "bob", "--fps", "25")
    assert r.returncode == 0, r.stderr
    assert "predict:" in r.stderr
    v = np.load(out)
    ref = _reference(model, gdpnet.audio_features(speech), gdpnet.read_mesh(str(mesh))[0], "bob", 25.0)
    assert v.dtype == np.float32 and v.shape == ref.shape and np.abs(v - ref).max() <= 1e-5
    r = _run_cli("predict", "--model", str(d / "native.safetensors"), "--features",
                 str(ds[3] / "ds.npy"), "--template", str(mesh), "--out", str(tmp_path / "x.npy"))
    assert r.returncode == 2 and "gdpnet predict: error: ds.npy holds 'deepspeech'" in r.stderr
    assert "Traceback" not in r.stderr and not (tmp_path / "x.npy").exists()
    r = _run_cli("predict", "--model", str(tmp_path / "no.safetensors"), "--audio", speech,
                 "--template", str(mesh), "--out", str(tmp_path / "x.npy"))
    assert r.returncode == 2 and "no.safetensors does not exist" in r.stderr
