"""train / eval / speak commands on a tiny synthetic corpus."""
import json
import os
import wave

import numpy as np
import pytest

import gdpnet
from conftest import synth_corpus
from gdpnet import cli, experiment, vocaset


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "tiny", subjects=3, sentences=2, seed=1)


def test_train_then_eval(tiny, tmp_path, capsys):
    model = str(tmp_path / "m.safetensors")
    report = str(tmp_path / "r.json")
    assert cli.main(["train", "--data", tiny, "--out", model, "--variant", "a", "--epochs", "3",
                     "--learning-rate", "1e-3", "--report", report]) == 0
    rep = json.load(open(report))
    assert rep["completed"] and len(rep["history"]) == 3 and rep["constraint"] == "NONE"
    # Adam's eps is relative to the data's scale: 1e-8 times the mean squared displacement.
    ds = vocaset.VocaSet(tiny)
    disp = np.concatenate([(ds.sentence_vertices(s, q) - ds.templates[s]).reshape(-1, 3)
                           for s, q in ds.available("train")])
    assert rep["adam_eps_relative"] is True
    assert rep["adam_eps_effective"] == pytest.approx(1e-8 * float((disp.astype(np.float64) ** 2).sum(1).mean()),
                                                      rel=1e-4)
    m = gdpnet.Model.load(model)
    assert m.feature_type == gdpnet.NATIVE_FEATURE_TYPE and m.num_vertices == len(gdpnet.demo_head()["vertices"])
    capsys.readouterr()
    assert cli.main(["eval", "--model", model, "--data", tiny, "--split", "test", "--json", "--noise",
                     "--baseline"]) == 0
    res = json.loads(capsys.readouterr().out)
    (subj, s), = res["speakers"].items()
    assert subj == vocaset.VocaSet(tiny).corpus["split"]["test"][0]
    for key in ("mve_mm", "lve_mm", "noise_mm", "mve_gaussian_mm", "mve_natural_mm", "mve_outliers_mm"):
        assert np.isfinite(s[key]) and s[key] > 0, key
    assert res["mean"]["mve_mm"] == pytest.approx(s["mve_mm"])
    assert s["lve_mm"] ** 2 == pytest.approx(s["lve_mm2"])
    assert res["baseline"]["mean"]["mve_mm"] > 0


def test_train_with_absolute_eps(tiny, tmp_path):
    report = str(tmp_path / "r.json")
    assert cli.main(["train", "--data", tiny, "--out", str(tmp_path / "m.safetensors"), "--variant", "a",
                     "--epochs", "1", "--absolute-eps", "--augment", "0", "--report", report]) == 0
    rep = json.load(open(report))
    assert rep["adam_eps_relative"] is False and rep["adam_eps_effective"] == pytest.approx(1e-8)


def test_mean_displacement_baseline_by_hand(tiny):
    from gdpnet import ablation

    ds = vocaset.VocaSet(tiny)
    disp = [ds.sentence_vertices(s, q) - ds.templates[s] for s, q in ds.available("train")]
    want = np.concatenate(disp).mean(0)
    got = ablation.mean_displacement_baseline(ds)
    assert np.abs(got - want).max() < 1e-7
    res = ablation.evaluate_baseline(ds, "val", got, experiment.lip_vertices(ds))
    (subj, sent), = ds.available("val")[:1]
    gt = np.concatenate([ds.sentence_vertices(s, q) for s, q in ds.available("val")])
    pred = ds.templates[subj] + got
    assert res["mean"]["mve_mm"] == pytest.approx(1e3 * np.linalg.norm(gt - pred, axis=2).mean(), rel=1e-5)


def test_metrics_by_hand(tiny):
    """evaluate() agrees with the formulas of docs/spec.md §7 computed here from the predictions."""
    ds = vocaset.VocaSet(tiny)
    names = ds.train_subjects
    data, _ = experiment.load_split(ds, "train")
    model, _, _ = gdpnet.train(data, names, "a", epochs=1, seed=0)
    lips = experiment.lip_vertices(ds)
    res = experiment.evaluate(model, ds, "val", lips=lips)
    fn = experiment.native_features(60.0)
    num = lve = frames = 0.0
    for subj, sent in ds.available("val"):
        gt = ds.sentence_vertices(subj, sent)
        p = model.predict(ds.sentence_features(subj, sent, fn), ds.templates[subj],
                          style=experiment.resolve_style(model, "mean"))[:len(gt)]
        d = np.sqrt(((p - gt[:len(p)]) ** 2).sum(2))
        num += d.mean() * len(p)
        lve += (d[:, lips] ** 2).max(1).sum()
        frames += len(p)
    assert res["mean"]["mve_mm"] == pytest.approx(1e3 * num / frames, rel=1e-5)
    assert res["mean"]["lve_mm2"] == pytest.approx(1e6 * lve / frames, rel=1e-5)


def test_constrained_variant_needs_the_topology(tiny, tmp_path, capsys):
    rc = cli.main(["train", "--data", tiny, "--out", str(tmp_path / "m.safetensors"), "--variant", "f",
                   "--epochs", "1", "--mesh", str(tmp_path / "missing.ply")])
    assert rc != 0
    assert "mesh's faces" in capsys.readouterr().err
    assert not os.path.exists(tmp_path / "m.safetensors")


def test_a_damaged_lips_mask_file_is_a_value_error_naming_it(tiny, tmp_path):
    ds = vocaset.VocaSet(tiny)
    p = tmp_path / "masks.json"
    for text, problem in (("", "not a JSON file of masks"), ("[1, 2]", "no 'lips' mask"),
                          ('{"lips": [[1, 2], [3]]}', "not a list of vertex indices"),
                          ('{"lips": [-1]}', "do not fit"), (b"\xff{}", "not a JSON file of masks")):
        p.write_bytes(text if isinstance(text, bytes) else text.encode())
        with pytest.raises(ValueError, match=f"masks.json.*{problem}"):
            experiment.lip_vertices(ds, str(p))


def test_lips_mask_file(tiny, tmp_path, shared_dir):
    ds = vocaset.VocaSet(tiny)
    p = tmp_path / "masks.json"
    p.write_text(json.dumps({"lips": [3, 1, 2, 2]}))
    assert experiment.lip_vertices(ds, str(p)).tolist() == [1, 2, 3]
    p.write_text(json.dumps({"lips": [10 ** 7]}))
    with pytest.raises(ValueError, match="do not fit"):
        experiment.lip_vertices(ds, str(p))
    flame = os.path.join(shared_dir, "data", "flame", "FLAME_masks.json")
    if not os.path.exists(flame):
        pytest.skip(f"FLAME masks not found at {flame}")
    assert len(experiment.lip_vertices(ds, flame)) == 250  # 254 entries, 250 unique
    assert len(experiment.lip_vertices(ds, flame.replace(".json", ".pkl"))) == 250


def test_speak_writes_a_wav(tmp_path):
    out = str(tmp_path / "s.wav")
    assert cli.main(["speak", "Hello there, how are you?", "--out", out]) == 0
    with wave.open(out) as w:
        assert w.getnchannels() == 1 and w.getsampwidth() == 2 and w.getnframes() > 0.5 * w.getframerate()
    x, rate = gdpnet.decode_audio(out)
    assert rate == 16000 and np.abs(x).max() > 0.05


def test_variant_f_trains_with_geometry_latents(tiny, tmp_path):
    model, mgcn, report = (str(tmp_path / n) for n in ("f.safetensors", "mgcn.safetensors", "r.json"))
    assert cli.main(["train", "--data", tiny, "--out", model, "--variant", "f", "--epochs", "1",
                     "--mgcn", mgcn, "--mgcn-epochs", "1", "--report", report]) == 0
    rep = json.load(open(report))
    assert rep["constraint"] == "NORMALIZED_HSIC" and rep["geometry"]["frames"] == rep["frames"]
    assert os.path.exists(mgcn) and np.isfinite(rep["history"][0]["loss"])
    # the saved MGCN is reused: same latents, so the same model
    again = str(tmp_path / "f2.safetensors")
    assert cli.main(["train", "--data", tiny, "--out", again, "--variant", "f", "--epochs", "1",
                     "--mgcn", mgcn, "--report", report]) == 0
    assert json.load(open(report))["geometry"]["mgcn"].startswith("loaded")
    a, b = gdpnet.Model.load(model).parameters(), gdpnet.Model.load(again).parameters()
    assert all(np.array_equal(a[k], b[k]) for k in a)


def test_natural_noise_comes_from_another_speaker():
    pairs = [("s1", "a"), ("s1", "b"), ("s2", "c"), ("s2", "d")]
    assert [experiment.natural_noise_source(pairs, k) for k in range(4)] == \
        [("s2", "c"), ("s2", "c"), ("s1", "a"), ("s1", "a")]
    assert experiment.natural_noise_source([("s1", "a"), ("s1", "b")], 1) == ("s1", "a")


def test_ablation_report_and_evaluate_only(tiny, tmp_path, capsys):
    out = str(tmp_path / "report")
    assert cli.main(["ablation", "--data", tiny, "--out", out, "--variants", "a", "--epochs", "1",
                     "--no-noise", "--augment", "0"]) == 0
    for name in ("table1.md", "table1.json", "table2.md", "table2.json", "curves.png", "heatmap.png",
                 "runs.json", "models/variant_a_seed0.safetensors"):
        assert os.path.getsize(os.path.join(out, name)) > 0, name
    runs = json.load(open(os.path.join(out, "runs.json")))["runs"]
    assert [r["variant"] for r in runs] == ["a"] and runs[0]["val"]["style"] == "mean"
    before = open(os.path.join(out, "table2.md")).read()
    os.remove(os.path.join(out, "table2.md"))
    assert cli.main(["ablation", "--data", tiny, "--out", out, "--evaluate-only", "--no-noise"]) == 0
    assert open(os.path.join(out, "table2.md")).read() == before
    capsys.readouterr()
    assert cli.main(["ablation", "--data", tiny, "--out", str(tmp_path / "none"), "--evaluate-only"]) != 0
    assert "no ablation report" in capsys.readouterr().err
