"""The front-end registry (gdpnet.frontends): lookups, and a new front end as one registration
that the corpus loading, the train command and the predict path pick up."""
import numpy as np
import pytest

import gdpnet
from conftest import synth_corpus
from gdpnet import bake, cli, experiment, frontends, vocaset

FAKE_DIM = 7


def _fake_samples(samples, rate, fps):
    """The first FAKE_DIM bands of the native windows: a front end computed from audio."""
    return np.ascontiguousarray(gdpnet.samples_features(np.asarray(samples, np.float32), int(rate), fps=fps)
                                [:, :, :FAKE_DIM])


@pytest.fixture
def fake():
    fe = frontends.register(frontends.FrontEnd(name="test-fake-v1", alias="fake", dim=FAKE_DIM,
                                               from_samples=_fake_samples, description="fake windows"))
    try:
        yield fe
    finally:
        frontends.unregister(fe.name)


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "fe", subjects=3, sentences=2, seed=2)


class _Model:
    def __init__(self, feature_type):
        self.feature_type = feature_type


def test_the_two_front_ends():
    assert frontends.get("native") is frontends.NATIVE and frontends.get(gdpnet.NATIVE_FEATURE_TYPE) is frontends.NATIVE
    assert frontends.get("deepspeech") is frontends.DEEPSPEECH
    assert frontends.for_dim(frontends.NATIVE.dim) is frontends.NATIVE
    assert frontends.for_dim(frontends.DEEPSPEECH.dim) is frontends.DEEPSPEECH
    assert frontends.for_dim(3) is None
    assert frontends.for_model(_Model(gdpnet.NATIVE_FEATURE_TYPE)) is frontends.NATIVE
    assert frontends.for_type("deepspeech-0.1.0") is frontends.DEEPSPEECH  # a version of the family
    assert frontends.for_type(gdpnet.NATIVE_FEATURE_TYPE + "-x") is None  # the native type is exact
    assert frontends.aliases() == ["native", "deepspeech"]
    assert frontends.NATIVE.noise_augmentation and not frontends.DEEPSPEECH.noise_augmentation
    assert frontends.DEEPSPEECH.features_fn(60.0) is None
    assert frontends.DEEPSPEECH.corpus_file == vocaset.DEEPSPEECH_FILE
    with pytest.raises(ValueError, match="unknown features 'mfcc'.*native.*deepspeech"):
        frontends.get("mfcc")
    with pytest.raises(ValueError, match="cannot compute features from audio"):
        frontends.DEEPSPEECH.from_audio(np.zeros(1600, np.float32), 16000)


def test_native_entry_matches_what_the_core_computes():
    t = np.arange(16000) / 16000.0
    x = (0.2 * np.sin(2 * np.pi * 200 * t)).astype(np.float32)
    w = frontends.NATIVE.from_audio(x, 16000, fps=30.0)
    assert w.shape[1:] == (frontends.NATIVE.window, frontends.NATIVE.dim)
    assert np.array_equal(w, gdpnet.samples_features(x, 16000, fps=30.0))
    assert np.array_equal(frontends.NATIVE.features_fn(30.0)(x, 16000), w)


def test_registration_refuses_clashes(fake):
    with pytest.raises(ValueError, match="taken"):
        frontends.register(frontends.FrontEnd(name="other", alias="fake", dim=99))
    with pytest.raises(ValueError, match="7 features per row"):
        frontends.register(frontends.FrontEnd(name="other", alias="other", dim=FAKE_DIM))


def test_a_new_front_end_is_seen_everywhere(fake):
    assert frontends.get("fake") is fake and frontends.for_dim(FAKE_DIM) is fake
    assert frontends.for_model(_Model("test-fake-v1")) is fake
    assert "fake" in frontends.aliases()
    parser = cli.build_parser()
    train = parser.command_parsers["train"]
    choices = next(a.choices for a in train._actions if a.dest == "features")
    assert "fake" in choices


def test_a_new_front_end_trains_and_predicts(fake, corpus, tmp_path, capsys):
    ds = vocaset.VocaSet(corpus)
    data, _ = experiment.load_split(ds, "train", "fake")
    assert data["features"].shape[1:] == (16, FAKE_DIM)
    model_path = str(tmp_path / "fake.safetensors")
    assert cli.main(["train", "--data", corpus, "--out", model_path, "--variant", "a", "--epochs", "1",
                     "--features", "fake", "--augment", "0.5"]) == 0
    model = gdpnet.Model.load(model_path)
    assert model.feature_type == "test-fake-v1" and model.config.feature_dim == FAKE_DIM
    assert frontends.for_model(model) is fake
    # the predict path: audio through the model's front end, .npy windows told by their width
    wav = str(tmp_path / "s.wav")
    samples = np.asarray(ds.raw_audio[ds.train_subjects[0]]["sentence01"]["audio"], np.float32)
    rate = int(ds.raw_audio[ds.train_subjects[0]]["sentence01"]["sample_rate"])
    import wave
    with wave.open(wav, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((np.clip(samples, -1, 1) * 32767).astype("<i2").tobytes())
    got = bake.load_features(model, audio=wav)
    assert got.feature_type == "test-fake-v1" and got.windows.shape[2] == FAKE_DIM
    npy = tmp_path / "w.npy"
    np.save(npy, got.windows)
    assert bake.load_features(model, features=str(npy)).feature_type == "test-fake-v1"
    template = ds.templates[ds.train_subjects[0]]
    plan = bake.plan_bake(model, template, audio=wav, scene_fps=float(model.fps))
    assert plan.num_frames == len(got.windows)
    # eval reads the model's front end too
    capsys.readouterr()
    assert cli.main(["eval", "--model", model_path, "--data", corpus, "--split", "val", "--json"]) == 0


def test_deepspeech_windows_come_from_the_corpus_file(tmp_path, capsys):
    """train --features deepspeech reads processed_audio_deepspeech.pkl; augmentation and
    the noise column need audio features and say so."""
    import json
    import warnings

    from test_vocaset import _make_full_split_voca

    root = str(tmp_path / "voca")
    _make_full_split_voca(root)
    model, report, lips = (str(tmp_path / n) for n in ("m.safetensors", "r.json", "lips.json"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", vocaset.VocasetWarning)
        assert cli.main(["train", "--data", root, "--out", model, "--variant", "a", "--epochs", "1",
                         "--features", "deepspeech", "--report", report]) == 0
        assert "off for DeepSpeech windows" in capsys.readouterr().err
        rep = json.load(open(report))
        assert rep["augment_probability"] == 0.0 and rep["augment_copies"] == 0
        m = gdpnet.Model.load(model)
        assert frontends.for_model(m) is frontends.DEEPSPEECH and m.config.feature_dim == frontends.DEEPSPEECH.dim
        with open(lips, "w") as f:
            json.dump({"lips": [0, 1, 2]}, f)
        assert cli.main(["eval", "--model", model, "--data", root, "--split", "val", "--lips", lips, "--json"]) == 0
        capsys.readouterr()
        assert cli.main(["eval", "--model", model, "--data", root, "--split", "val", "--lips", lips, "--noise"]) == 2
        assert "the 'deepspeech' front end cannot compute them" in capsys.readouterr().err
