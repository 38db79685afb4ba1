"""Noise augmentation of the training audio (gdpnet.augment) and its use by train."""
import json

import numpy as np
import pytest

import gdpnet
from conftest import synth_corpus
from gdpnet import augment, cli, experiment, vocaset


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "aug", subjects=4, sentences=2, seed=3)


def _snr_db(clean, noisy):
    return 10 * np.log10(np.mean(clean.astype(np.float64) ** 2) / np.mean((noisy - clean).astype(np.float64) ** 2))


@pytest.mark.parametrize("kind", ["white", "pink", "babble"])
def test_additive_degradations_keep_length_and_snr(kind):
    rng = np.random.default_rng(0)
    t = np.arange(16000) / 16000.0
    clean = (0.3 * np.sin(2 * np.pi * 220 * t)).astype(np.float32)
    other = (0.2 * np.sin(2 * np.pi * 330 * t[:5000])).astype(np.float32)
    cfg = augment.AugmentConfig(snr_db=(7.0, 7.0))
    noisy = augment.degrade(clean, 16000, kind, rng, other, cfg)
    assert noisy.shape == clean.shape and np.isfinite(noisy).all()
    assert _snr_db(clean, noisy) == pytest.approx(7.0, abs=0.3)


def test_impulses_and_bad_kinds():
    clean = np.zeros(32000, np.float32)
    cfg = augment.AugmentConfig(impulses_per_s=(10.0, 10.0), impulse_amplitude=(0.5, 0.5))
    noisy = augment.degrade(clean, 16000, "impulses", np.random.default_rng(1), None, cfg)
    assert noisy.shape == clean.shape and 0.4 <= np.abs(noisy).max() <= 0.5 + 1e-6
    with pytest.raises(ValueError, match="unknown degradation 'hum'"):
        augment.degrade(clean, 16000, "hum", np.random.default_rng(1))
    with pytest.raises(ValueError, match="babble needs"):
        augment.degrade(clean, 16000, "babble", np.random.default_rng(1))


def test_augmented_features_align_with_the_split(corpus):
    ds = vocaset.VocaSet(corpus)
    train, info = experiment.load_split(ds, "train")
    fn = experiment.native_features(experiment.corpus_fps(ds))
    a = augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(seed=5))
    assert a.shape == train["features"].shape and a.dtype == np.float32 and np.isfinite(a).all()
    # every sentence changed, deterministically; another seed draws other degradations
    for _, _, s0, n in info["sequences"]:
        assert not np.allclose(a[s0:s0 + n], train["features"][s0:s0 + n])
    assert np.array_equal(a, augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(seed=5)))
    assert not np.array_equal(a, augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(seed=6)))


def test_several_copies_cycle_the_kinds(corpus, monkeypatch):
    ds = vocaset.VocaSet(corpus)
    train, info = experiment.load_split(ds, "train")
    fn = experiment.native_features(experiment.corpus_fps(ds))
    kinds = []
    real = augment.degrade

    def spy(samples, rate, kind, rng, other=None, config=augment.AugmentConfig()):
        kinds.append(kind)
        return real(samples, rate, kind, rng, other, config)

    monkeypatch.setattr(augment, "degrade", spy)
    one = augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(seed=5))
    kinds.clear()
    four = augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(seed=5, copies=4))
    assert four.shape == (4,) + train["features"].shape and np.isfinite(four).all()
    assert np.array_equal(four[0], one), "copy 0 must be the one-copy rendering"
    for k in range(len(info["sequences"])):  # each sentence gets all four kinds, one per copy
        assert sorted(kinds[4 * k:4 * k + 4]) == sorted(augment.KINDS)
    for c in range(1, 4):
        assert not np.array_equal(four[c], four[0])
    with pytest.raises(ValueError, match="copies must be 1 to 255"):
        augment.augmented_features(ds, info["sequences"], fn, augment.AugmentConfig(copies=0))


def test_train_with_several_copies(corpus, tmp_path):
    out, report = str(tmp_path / "m.safetensors"), str(tmp_path / "r.json")
    assert cli.main(["train", "--data", corpus, "--out", out, "--variant", "a", "--epochs", "1",
                     "--augment-copies", "2", "--report", report]) == 0
    rep = json.load(open(report))
    assert rep["augment_copies"] == 2 and rep["augment_probability"] == 0.5
    assert gdpnet.Model.load(out).parameters()


def test_train_records_the_augmentation(corpus, tmp_path):
    out, report = str(tmp_path / "m.safetensors"), str(tmp_path / "r.json")
    args = ["train", "--data", corpus, "--out", out, "--variant", "a", "--epochs", "1", "--report", report]
    assert cli.main(args) == 0
    rep = json.load(open(report))
    assert rep["augment_probability"] == 0.5 and rep["augment_s"] > 0
    plain = str(tmp_path / "plain.safetensors")
    assert cli.main(["train", "--data", corpus, "--out", plain, "--variant", "a", "--epochs", "1",
                     "--augment", "0", "--report", report]) == 0
    assert json.load(open(report))["augment_probability"] == 0.0
    a, b = gdpnet.Model.load(out).parameters(), gdpnet.Model.load(plain).parameters()
    assert any(not np.array_equal(a[k], b[k]) for k in a)


def test_unseen_speakers_use_the_mean_style(corpus, tmp_path):
    """eval's default conditioning: equal weights over the training identities."""
    out = str(tmp_path / "m.safetensors")
    assert cli.main(["train", "--data", corpus, "--out", out, "--variant", "a", "--epochs", "1", "--augment", "0"]) == 0
    model = gdpnet.Model.load(out)
    ds = vocaset.VocaSet(corpus)
    assert len(ds.train_subjects) == 2
    np.testing.assert_allclose(experiment.resolve_style(model, "mean"), [0.5, 0.5])
    mean = experiment.evaluate(model, ds, "val")
    assert mean["style"] == "mean"
    explicit = experiment.evaluate(model, ds, "val", style=np.array([0.5, 0.5], np.float32))
    assert mean["mean"]["mve_mm"] == pytest.approx(explicit["mean"]["mve_mm"], rel=1e-6)
    first = experiment.evaluate(model, ds, "val", style=0)
    assert first["mean"]["mve_mm"] != pytest.approx(mean["mean"]["mve_mm"], rel=1e-6)
