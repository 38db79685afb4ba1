"""Tests of the gdpnet Python module: training, inference, files, callbacks, errors."""
import json
import os
import subprocess
import sys
import threading

import numpy as np
import pytest

import gdpnet
from conftest import ROOT, small_configs, toy_data


def test_version_and_exports():
    assert gdpnet.__version__.count(".") == 2
    assert issubclass(gdpnet.FormatError, ValueError)
    assert issubclass(gdpnet.Cancelled, RuntimeError)


@pytest.mark.parametrize("variant", list("abcdef"))
def test_training_cuts_the_loss(data, small_options, variant):
    # lambda1 on the toy's scale (L_r ~1e-4, HSIC ~3e-2; see docs/evaluation.md)
    mc, tc = small_configs(variant, lambda1=1e-3, **small_options)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    before = t.evaluate(data)["val_loss"]
    assert t.run(data) is True
    after = t.evaluate(data)["val_loss"]
    assert after < before / 10, (variant, before, after)
    assert len(t.history) == small_options["epochs"]


def test_save_load_predict_bit_identical(trained, data, tmp_path):
    path = str(tmp_path / "m.safetensors")
    trained.save(path)
    back = gdpnet.Model.load(path)
    a = trained.predict(data["features"], data["templates"][0], style="bob")
    b = back.predict(data["features"], data["templates"][0], style="bob")
    assert a.dtype == np.float32 and a.shape == (len(data["features"]), 30, 3)
    assert np.array_equal(a, b)
    assert back.identity_names == ["alice", "bob"]
    assert back.feature_type == "toy"


def test_vertices_equal_basis_decomposition(trained, data):
    c = trained.predict_coefficients(data["features"][:40], style=0)
    v = trained.predict(data["features"][:40], data["templates"][0], style=0)
    recon = data["templates"][0].reshape(-1) + trained.bias + c @ trained.basis.T
    np.testing.assert_allclose(v.reshape(40, -1), recon, atol=1e-6)


def test_style_forms(trained, data):
    f = data["features"][:20]
    t = data["templates"][0]
    by_index = trained.predict(f, t, style=1)
    by_name = trained.predict(f, t, style="bob")
    by_weights = trained.predict(f, t, style=np.array([0.0, 2.0]))
    assert np.array_equal(by_index, by_name)
    assert np.array_equal(by_index, by_weights)
    mixed = trained.predict(f, t, style=[0.5, 0.5])
    assert not np.array_equal(mixed, by_index)
    with pytest.raises(ValueError, match="carol"):
        trained.predict(f, t, style="carol")
    with pytest.raises(ValueError, match="out of range"):
        trained.predict(f, t, style=5)
    with pytest.raises(ValueError, match="sum to zero"):
        trained.predict(f, t, style=[0.0, 0.0])


def test_bad_inputs_raise_with_messages(trained, data):
    t = data["templates"][0]
    with pytest.raises(ValueError, match=r"features has shape \(10, 16, 5\)"):
        trained.predict(np.zeros((10, 16, 5), np.float32), t)
    with pytest.raises(ValueError, match="template has 29 vertices but the model was trained for 30"):
        trained.predict(data["features"][:5], np.zeros((29, 3), np.float32))
    bad = data["features"][:5].copy()
    bad[2, 3, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite.*frame 2"):
        trained.predict(bad, t)
    # float64 input is converted, not refused
    out = trained.predict(data["features"][:5].astype(np.float64), t.astype(np.float64))
    assert out.shape == (5, 30, 3)
    empty = trained.predict(np.zeros((0, 16, 6), np.float32), t)
    assert empty.shape == (0, 30, 3)


def test_bad_model_files(tmp_path, trained):
    with pytest.raises(gdpnet.FormatError, match="cannot open"):
        gdpnet.Model.load(str(tmp_path / "missing.safetensors"))
    good = tmp_path / "good.safetensors"
    trained.save(str(good))
    raw = good.read_bytes()
    (tmp_path / "trunc.safetensors").write_bytes(raw[: len(raw) // 3])
    with pytest.raises(gdpnet.FormatError, match="trunc.safetensors"):
        gdpnet.Model.load(str(tmp_path / "trunc.safetensors"))
    # A header length that claims far more than the file holds.
    lying = (2**40).to_bytes(8, "little") + raw[8:]
    (tmp_path / "lying.safetensors").write_bytes(lying)
    with pytest.raises(gdpnet.FormatError, match="header length"):
        gdpnet.Model.load(str(tmp_path / "lying.safetensors"))
    (tmp_path / "text.safetensors").write_text("hello, I am not a model")
    with pytest.raises(gdpnet.FormatError):
        gdpnet.Model.load(str(tmp_path / "text.safetensors"))
    # Bytes that are not UTF-8 in the header: the message survives (escaped), naming the file.
    hdr = b'{"__metadata__":{"a":"\xff"}}'
    (tmp_path / "bytes.safetensors").write_bytes(len(hdr).to_bytes(8, "little") + hdr)
    with pytest.raises(gdpnet.FormatError, match="bytes.safetensors"):
        gdpnet.Model.load(str(tmp_path / "bytes.safetensors"))


def test_progress_cancel_and_callback_errors(trained, data):
    seen = []
    trained.predict(data["features"], data["templates"][0], chunk_frames=40, threads=1,
                    progress=lambda done, total: seen.append((done, total)))
    assert seen[-1] == (len(data["features"]), len(data["features"]))
    with pytest.raises(gdpnet.Cancelled):
        trained.predict(data["features"], data["templates"][0], chunk_frames=40, threads=1,
                        cancel=lambda: True)
    for threads in (1, 2):  # a short clip: thread 0 may get no chunk, cancel still counts
        with pytest.raises(gdpnet.Cancelled):
            trained.predict_coefficients(data["features"][:3], threads=threads, cancel=lambda: True)

    def boom(done, total):
        raise KeyError("from the callback")

    with pytest.raises(KeyError, match="from the callback"):
        trained.predict(data["features"], data["templates"][0], chunk_frames=40, threads=1,
                        progress=boom)


def test_concurrent_predict_threads(trained, data):
    ref = trained.predict(data["features"], data["templates"][0], threads=1)
    outs = [None] * 4

    def work(i):
        outs[i] = trained.predict(data["features"], data["templates"][0], threads=1)

    threads = [threading.Thread(target=work, args=(i,)) for i in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    for o in outs:
        assert np.array_equal(o, ref)


def test_training_progress_cancel_and_resume(data, small_options, tmp_path):
    opts = dict(small_options, epochs=3)
    mc, tc = small_configs("f", **opts)
    full = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    full.initialize(data)
    assert full.run(data)

    ckpt = str(tmp_path / "run.ckpt")
    mc2, tc2 = small_configs("f", checkpoint_path=ckpt, progress_every=5, **opts)
    part = gdpnet.Trainer(mc2, tc2, ["alice", "bob"])
    part.initialize(data)
    events, polls = [], [0]

    def cancel():
        polls[0] += 1
        return polls[0] > 27

    assert part.run(data, validation=data, progress=events.append, cancel=cancel) is False
    assert any(e["epoch_end"] and e["val_loss"] is not None for e in events)
    assert all(set(e) >= {"epoch", "step", "loss", "seconds"} for e in events)
    resumed = gdpnet.Trainer.resume(ckpt)
    assert resumed.global_step == 27
    assert resumed.run(data, validation=data)
    assert np.array_equal(resumed.parameters_flat(), full.parameters_flat())
    assert [h["epoch"] for h in resumed.history] == [0, 1, 2]


def test_train_data_errors(small_options):
    mc, tc = small_configs("f", **small_options)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    d = toy_data(sequences=2)
    with pytest.raises(ValueError, match="vertices has shape"):
        t.initialize(dict(d, vertices=d["vertices"][:, :10]))
    with pytest.raises(ValueError, match="'templates' is missing"):
        t.initialize({k: v for k, v in d.items() if k != "templates"})
    with pytest.raises(ValueError, match="unknown key 'verts'"):
        t.initialize(dict(d, verts=d["vertices"]))
    bad = dict(d, vertices=d["vertices"].copy())
    bad["vertices"][7, 3, 0] = np.inf
    with pytest.raises(ValueError, match="vertices of frame 7"):
        t.initialize(bad)
    with pytest.raises(ValueError, match="r_hat"):
        t.initialize({k: v for k, v in d.items() if k != "rhat"})
    with pytest.raises(ValueError, match="call initialize"):
        t.run(d)


def test_pca_matches_numpy_svd():
    rng = np.random.default_rng(0)
    x = (rng.normal(size=(300, 6)) @ rng.normal(size=(6, 40)) + 0.01 * rng.normal(size=(300, 40))).astype(np.float32)
    r = gdpnet.pca(x, components=5)
    xc = x.astype(np.float64) - x.mean(0)
    _, s, vt = np.linalg.svd(xc, full_matrices=False)
    np.testing.assert_allclose(np.abs(np.sum(r["components"] * vt[:5], 1)), 1, atol=1e-4)
    np.testing.assert_allclose(r["singular_values"], s[:5], rtol=1e-4)
    np.testing.assert_allclose(r["components"] @ r["components"].T, np.eye(5), atol=1e-5)


def _run_cli(*args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    return subprocess.run([sys.executable, "-m", "gdpnet", *args], capture_output=True, text=True,
                          cwd=ROOT, env=env)


def test_cli_help_and_info(trained, tmp_path):
    r = _run_cli("--help")
    assert r.returncode == 0 and "bench" in r.stdout
    path = str(tmp_path / "m.safetensors")
    trained.save(path)
    r = _run_cli("info", path, "--json")
    assert r.returncode == 0, r.stderr
    info = json.loads(r.stdout)
    assert info["identities"] == ["alice", "bob"] and info["num_vertices"] == 30
    r = _run_cli("info", str(tmp_path / "nope.safetensors"))
    assert r.returncode == 2 and "nope.safetensors does not exist" in r.stderr


def test_cli_bench_json_lines():
    r = _run_cli("bench", "--json", "--repeats", "2", "--frames", "50", "--vertices", "300")
    assert r.returncode == 0, r.stderr
    rows = [json.loads(line) for line in r.stdout.splitlines()]
    names = {row["name"] for row in rows}
    assert {"infer_frames_per_s", "train_step_ms", "infer_peak_mib", "train_peak_mib"} <= names
    for row in rows:
        assert set(row) >= {"name", "value", "unit"} and row["value"] > 0
