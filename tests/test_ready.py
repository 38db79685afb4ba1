"""The ready model the package ships (gdpnet/ready.py, scripts/ready_model.sh,
docs/ready-model.md): its path, the default model of the bake and of predict, the
determinism of saved model files, its provenance record and its place in the add-on zips.

The tests that need the model itself skip when gdpnet/models/ready.safetensors is absent
(a checkout where bash scripts/ready_model.sh was not run)."""
import glob
import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
import wave
import zipfile

import numpy as np
import pytest

import gdpnet
from conftest import ROOT, small_configs, toy_data, write_tone_wav
from gdpnet import bake, cli, ready

SHIPPED = os.path.join(ROOT, "gdpnet", "models", "ready.safetensors")
needs_model = pytest.mark.skipif(
    not os.path.isfile(SHIPPED),
    reason="no gdpnet/models/ready.safetensors in this checkout (bash scripts/ready_model.sh builds it)")


def _script():
    """scripts/ready_model.py as a module."""
    found = importlib.util.spec_from_file_location("ready_model", os.path.join(ROOT, "scripts", "ready_model.py"))
    mod = importlib.util.module_from_spec(found)
    found.loader.exec_module(mod)
    return mod


def _write_wav(path, seconds=1.2):
    return write_tone_wav(path, seconds=seconds, pitch=170.0, wobble=4.0)


@pytest.fixture
def no_ready_model(tmp_path, monkeypatch):
    """The package seen as a checkout without the ready model."""
    monkeypatch.setattr(ready, "MODELS_DIR", str(tmp_path / "models"))
    return tmp_path


# --- the path -----------------------------------------------------------------------------

def test_path_is_inside_the_package(tmp_path, monkeypatch):
    assert ready.MODELS_DIR == os.path.join(os.path.dirname(os.path.abspath(gdpnet.__file__)), "models")
    assert gdpnet.ready_model_path is ready.ready_model_path and "ready_model_path" in gdpnet.__all__
    models = tmp_path / "models"
    models.mkdir()
    (models / "ready.safetensors").write_bytes(b"x")
    monkeypatch.setattr(ready, "MODELS_DIR", str(models))
    assert gdpnet.ready_model_path() == str(models / "ready.safetensors")


def test_a_missing_model_names_the_command(no_ready_model):
    with pytest.raises(ready.ReadyModelMissing) as exc:
        gdpnet.ready_model_path()
    assert isinstance(exc.value, FileNotFoundError)
    assert "bash scripts/ready_model.sh" in str(exc.value) and "ready.safetensors" in str(exc.value)
    # The bake's entry points refuse with a BakeError (the add-on shows its message).
    for call in (lambda: bake.load_model(None), lambda: bake.plan_bake(None, np.zeros((3, 3), np.float32))):
        with pytest.raises(bake.BakeError, match="bash scripts/ready_model.sh"):
            call()


def test_predict_without_a_model_refuses_when_none_is_shipped(no_ready_model, capsys):
    mesh = str(no_ready_model / "t.ply")
    gdpnet.write_mesh(mesh, np.eye(3, dtype=np.float32), np.array([[0, 1, 2]], np.int32))
    wav = _write_wav(no_ready_model / "a.wav")
    capsys.readouterr()
    rc = cli.main(["predict", "--audio", wav, "--template", mesh, "--out", str(no_ready_model / "o.npy")])
    err = [line for line in capsys.readouterr().err.splitlines() if line.strip()]
    assert rc == 2 and len(err) == 1, err
    assert err[0].startswith("gdpnet predict: error: ") and "bash scripts/ready_model.sh" in err[0]
    assert not (no_ready_model / "o.npy").exists()


# --- the default model in use -------------------------------------------------------------

@needs_model
def test_plan_bake_uses_the_ready_model_on_the_demo_head(tmp_path):
    head = gdpnet.demo_head()
    model = bake.load_model(None)
    assert model.num_vertices == len(head["vertices"]), "the ready model is not in the demo head's topology"
    wav = _write_wav(tmp_path / "speech.wav")
    plan = bake.plan_bake(None, head["vertices"], audio=wav, scene_fps=24.0, mode="basis")
    assert plan.model_path == gdpnet.ready_model_path()
    explicit = bake.plan_bake(gdpnet.ready_model_path(), head["vertices"], audio=wav, scene_fps=24.0,
                              mode="basis")
    np.testing.assert_array_equal(plan.coefficients, explicit.coefficients)
    assert plan.num_frames == bake.scene_frame_count(plan.model_frames, model.fps, 24.0) > 0
    verts = plan.frame_vertices()
    assert verts.shape == (plan.num_frames, len(head["vertices"]), 3) and np.isfinite(verts).all()


@needs_model
def test_predict_defaults_to_the_ready_model(tmp_path, capsys):
    head = gdpnet.demo_head()
    mesh = str(tmp_path / "head.ply")
    gdpnet.write_mesh(mesh, head["vertices"], head["faces"])
    wav = _write_wav(tmp_path / "speech.wav")
    out = tmp_path / "v.npy"
    assert cli.main(["predict", "--audio", wav, "--template", mesh, "--out", str(out)]) == 0
    model = gdpnet.Model.load(gdpnet.ready_model_path())
    ref = model.predict(gdpnet.audio_features(wav, fps=model.fps), gdpnet.read_mesh(mesh)[0],
                        style=bake.mean_style(model))
    v = np.load(out)
    assert v.shape == ref.shape and np.abs(v - ref).max() <= 1e-5


# --- deterministic model files ------------------------------------------------------------

def _train_and_save(path):
    mc, tc = small_configs("f", epochs=3, pairs_per_batch=16, learning_rate=2e-3, seed=7, threads=2)
    data = toy_data(frames_per_seq=40, sequences=4)
    val = toy_data(frames_per_seq=40, sequences=2, seed=1)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    t.run(data, val)
    t.model().save(str(path))
    return t.history


def test_identical_trainings_write_identical_files(tmp_path):
    history_a = _train_and_save(tmp_path / "a.safetensors")
    history_b = _train_and_save(tmp_path / "b.safetensors")
    a, b = (tmp_path / "a.safetensors").read_bytes(), (tmp_path / "b.safetensors").read_bytes()
    assert a == b, _script().compare_models(str(tmp_path / "a.safetensors"), str(tmp_path / "b.safetensors"))
    training = json.loads(gdpnet.Model.load(str(tmp_path / "a.safetensors")).metadata["training"])
    assert training["epochs"] == 3 and "val_loss" in training["last_epoch"]
    assert "seconds" not in training["last_epoch"], "wall-clock time in the model file"
    # The timings stay in the training history (the report).
    assert len(history_a) == len(history_b) == 3 and all("seconds" in e for e in history_a)


def test_compare_models_finds_a_changed_tensor(tmp_path):
    _train_and_save(tmp_path / "a.safetensors")
    script = _script()
    same = script.compare_models(str(tmp_path / "a.safetensors"), str(tmp_path / "a.safetensors"))
    assert same["identical_bytes"] and same["identical_tensors"] and not same["metadata_differs"]
    meta, tensors = script.read_safetensors(str(tmp_path / "a.safetensors"))
    model = gdpnet.Model.load(str(tmp_path / "a.safetensors"))
    assert tensors["dec.out.weight"].shape == (3 * model.num_vertices, model.config.num_coeffs)
    raw = bytearray((tmp_path / "a.safetensors").read_bytes())
    header = 8 + int.from_bytes(raw[:8], "little")
    begin = json.loads(raw[8:header])["dec.out.bias"]["data_offsets"][0]
    value = np.frombuffer(raw, "<f4", 1, header + begin)[0]
    raw[header + begin:header + begin + 4] = np.float32(value + 0.25).tobytes()
    (tmp_path / "b.safetensors").write_bytes(bytes(raw))
    diff = script.compare_models(str(tmp_path / "b.safetensors"), str(tmp_path / "a.safetensors"))
    assert not diff["identical_bytes"] and not diff["identical_tensors"] and not diff["metadata_differs"]
    assert [d["tensor"] for d in diff["tensors_differing"]] == ["dec.out.bias"]
    assert diff["tensors_differing"][0]["max_abs_diff"] == pytest.approx(0.25, rel=1e-3)


# --- the provenance record ----------------------------------------------------------------

@needs_model
def test_provenance_matches_the_model_file():
    record = ready.ready_provenance()
    path = gdpnet.ready_model_path()
    assert record["format"] == "gdpnet-ready-model-provenance"
    assert record["model"]["file"] == "ready.safetensors"
    assert record["model"]["sha256"] == ready.file_sha256(path), "ready.json does not describe this model file"
    assert record["model"]["bytes"] == os.path.getsize(path)
    script = _script()
    assert record["settings"] == script.SETTINGS and record["shipped_settings"] is True
    commands = record["commands"]
    assert [c.split()[3] for c in commands] == ["synth", "train", "eval", "eval-real"], commands
    for flag in ("--demo-head", "--no-cross-language", "--subjects 12", "--sentences 20", "--seed 0"):
        assert flag in commands[0]
    for flag in ("--variant f", f"--epochs {record['settings']['epochs']}", "--seed 0", "--threads 2",
                 f"--lip-weight {record['settings']['lip_weight']}"):
        assert flag in commands[1]

    assert "--split test --baseline" in commands[2]
    training = json.loads(gdpnet.Model.load(path).metadata["training"])
    assert training["epochs"] == record["settings"]["epochs"] == len(record["training"]["history"])
    assert training["seed"] == record["settings"]["seed"]
    assert training.get("lip_weight", 1.0) == record["settings"]["lip_weight"]
    head = gdpnet.demo_head()
    assert record["data"]["head"]["vertices"] == len(head["vertices"]) == gdpnet.Model.load(path).num_vertices
    assert record["data"]["flame_data"].startswith("none")
    assert record["source"]["git_revision"] and record["tools"]["espeak_ng"]["version"]
    mean, baseline = record["test"]["mean"], record["test"]["baseline"]
    for figures in (mean, baseline):
        assert math.isfinite(figures["mve_mm"]) and figures["mve_mm"] > 0 and figures["lve_mm"] > 0
    assert record["times_s"]["total"] > 0 and record["times_s"]["training_loop"] > 0
    real = record["real_speech"]
    assert real["pooled"]["clips"] == 11 and set(real["pooled_by_role"]) == {"tuning", "reporting"}
    for figures in [real["pooled"], *real["pooled_by_role"].values()]:
        assert math.isfinite(figures["silence_offset_mm"]) and math.isfinite(figures["contrast_mm"])


# --- the model in the packages ------------------------------------------------------------

@needs_model
def test_setuptools_installs_the_ready_model(tmp_path):
    """pip install . (pyproject.toml's package data) copies gdpnet/models/ with the package."""
    proc = subprocess.run([sys.executable, "setup.py", "-q", "egg_info", "--egg-base", str(tmp_path),
                           "build_py", "-d", str(tmp_path)], cwd=ROOT, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "deprecated" not in proc.stderr.lower(), proc.stderr
    for name in ("ready.safetensors", "ready.json"):
        copied = tmp_path / "gdpnet" / "models" / name
        assert copied.read_bytes() == open(os.path.join(ROOT, "gdpnet", "models", name), "rb").read()


def _tracked_models():
    out = subprocess.run(["git", "-C", ROOT, "ls-files", "--", "gdpnet/models"], capture_output=True, text=True)
    return sorted(p for p in out.stdout.split() if os.path.dirname(p) == "gdpnet/models")


@needs_model
def test_the_addon_zips_carry_the_ready_model(tmp_path):
    if "gdpnet/models/ready.safetensors" not in _tracked_models():
        pytest.skip("git does not track gdpnet/models/ready.safetensors (git add it)")
    if not glob.glob(os.path.join(ROOT, "gdpnet", "_native*.so")) or not shutil.which("git"):
        pytest.skip("no developer module (bash scripts/build.sh)")
    proc = subprocess.run(["bash", os.path.join(ROOT, "scripts", "build_addon.sh"), "--dev", "--out-dir",
                           str(tmp_path)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    want = open(SHIPPED, "rb").read()
    legacy = zipfile.ZipFile(tmp_path / "gdpnet_blender.zip")
    assert legacy.read("gdpnet_blender/vendor/gdpnet/models/ready.safetensors") == want
    assert "gdpnet_blender/vendor/gdpnet/models/ready.json" in legacy.namelist()
    ext, = glob.glob(str(tmp_path / "gdpnet_blender-*-linux_x64.zip"))
    with zipfile.ZipFile(ext) as z:
        wheel_name, = [n for n in z.namelist() if n.startswith("wheels/") and n.endswith(".whl")]
        z.extract(wheel_name, tmp_path)
    with zipfile.ZipFile(tmp_path / wheel_name) as w:
        assert w.read("gdpnet/models/ready.safetensors") == want
        record = json.loads(w.read("gdpnet/models/ready.json"))
    assert record["model"]["sha256"] == ready.file_sha256(SHIPPED)


def test_a_damaged_provenance_record_is_a_value_error_naming_it(tmp_path, monkeypatch):
    monkeypatch.setattr(ready, "MODELS_DIR", str(tmp_path))
    record = tmp_path / ready.READY_PROVENANCE_FILE
    for data in (b'{"format": "\xff"}', b"{", b"[1]"):
        record.write_bytes(data)
        with pytest.raises(ValueError, match="ready.json"):
            ready.ready_provenance()
