"""The synthetic corpus: VOCASET file set, determinism, disjoint split, motion follows phonemes."""
import json
import os

import numpy as np
import pytest

import gdpnet
from gdpnet import synth, vocaset


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    head = gdpnet.demo_head()
    out = str(tmp_path_factory.mktemp("corpus"))
    info = synth.generate(head["vertices"], head["mouth_loop"], out, subjects=4, sentences=4, seed=5,
                          faces=head["faces"])
    return out, info, head


def test_files_and_split(corpus):
    out, info, head = corpus
    for name in ("data_verts.npy", "templates.pkl", "raw_audio_fixed.pkl", "subj_seq_to_idx.pkl", "corpus.json"):
        assert os.path.exists(os.path.join(out, name)), name
    assert json.load(open(os.path.join(out, "corpus.json")))["frames"] == info["frames"]
    split = info["split"]
    assert len(split["train"]) == 2 and len(split["val"]) == 1 and len(split["test"]) == 1
    train_texts = {t for s in split["train"] for t in info["texts"][s].values()}
    held = {t for s in split["val"] + split["test"] for t in info["texts"][s].values()}
    assert train_texts and held and not (train_texts & held)
    assert info["lip_vertices"]
    v, f = gdpnet.read_mesh(os.path.join(out, synth.TEMPLATE_MESH))
    assert np.array_equal(v, head["vertices"]) and np.array_equal(f, head["faces"])
    ds = vocaset.VocaSet(out)
    # The speech of each sentence lasts 3-5 s as VOCASET's; silence before and after and the
    # pauses come on top (gdpnet/delivery.py), all of them recorded in corpus.json.
    speech = []
    for subj, per in ds.raw_audio.items():
        for key, a in per.items():
            d = info["deliveries"][subj][key]
            seconds = len(a["audio"]) / a["sample_rate"] * d["formant_scale"]  # before the vocal-tract scaling
            assert seconds > d["lead_s"] + d["trail_s"] + sum(d["pauses_s"])
            speech.append(seconds - d["lead_s"] - d["trail_s"] - sum(d["pauses_s"]))
    assert min(speech) >= 2.7 and max(speech) <= 5.0, (min(speech), max(speech))


def test_read_back_with_the_vocaset_reader(corpus):
    out, info, head = corpus
    ds = vocaset.VocaSet(out)
    subj = info["split"]["train"][0]
    v = ds.sentence_vertices(subj, "sentence01")
    assert v.dtype == np.float32 and v.shape[1:] == head["vertices"].shape
    audio = ds.raw_audio[subj]["sentence01"]
    dur = len(audio["audio"]) / audio["sample_rate"]
    assert 3.0 <= dur <= (5.0 + 2 * 1.0 + 2 * 0.6) / 0.92  # speech, silences, pauses; vocal-tract scale
    assert len(v) == round(dur * 60)


def test_deterministic(corpus, tmp_path):
    out, info, head = corpus
    again = synth.generate(head["vertices"], head["mouth_loop"], str(tmp_path), subjects=4, sentences=4, seed=5,
                           cross_language=False)
    assert again["texts"] == info["texts"]
    a = np.load(os.path.join(out, "data_verts.npy"), mmap_mode="r")
    b = np.load(os.path.join(str(tmp_path), "data_verts.npy"), mmap_mode="r")
    assert np.array_equal(a, b)


def test_mouth_follows_phonemes(corpus):
    out, info, head = corpus
    ds = vocaset.VocaSet(out)
    subj = info["split"]["train"][0]
    rig = gdpnet.MouthRig(ds.templates[subj], head["mouth_loop"])
    closed, opened = [], []
    for sent, text in info["texts"][subj].items():
        v = ds.sentence_vertices(subj, sent)
        ph = info["deliveries"][subj][sent]["phonemes"]  # as spoken, pauses included
        for (ipa, t0), (_, t1) in zip(ph, ph[1:]):
            if t1 - t0 < 0.05:
                continue
            f = min(len(v) - 1, int(round(((t0 + t1) / 2 - 0.05) * 60)))
            gap = rig.lip_gap(v[f])
            if ipa in ("m", "p", "b"):
                closed.append(gap)
            elif ipa in ("ɑː", "æ", "ɑ", "a", "aɪ", "aʊ"):
                opened.append(gap)
    assert closed and opened
    assert np.median(opened) > np.median(closed) + 0.004  # open vowels open the lips 4+ mm more


def test_build_split_uses_the_corpus_split(corpus):
    out, info, head = corpus
    ds = vocaset.VocaSet(out)
    train = ds.build_split("train", features_fn=lambda x, r: gdpnet.samples_features(x, r, fps=60))
    val = ds.build_split("val", features_fn=lambda x, r: gdpnet.samples_features(x, r, fps=60))
    assert sorted(set(train["identity"].tolist())) == [0, 1]
    assert set(val["identity"].tolist()) == {0}
    assert train["features"].shape[1:] == (16, 40)
    assert len(train["features"]) == len(train["vertices"])
    assert train["sequence_start"].sum() == 2 * 4


def test_train_on_the_synthetic_corpus(corpus):
    out, info, head = corpus
    ds = vocaset.VocaSet(out)
    fn = lambda x, r: gdpnet.samples_features(x, r, fps=60)  # noqa: E731
    train = ds.build_split("train", features_fn=fn)
    model, history, done = gdpnet.train(train, info["split"]["train"], "a", epochs=4, seed=0,
                                        pairs_per_batch=32, learning_rate=1e-3)
    assert done and history[-1]["loss"] < history[0]["loss"]
    assert model.num_vertices == len(head["vertices"])


def test_lip_opening_amplitude(corpus):
    """Open vowels open the demo head's lips by about 10-15 mm at their peak (docs/spec.md §5)."""
    out, info, head = corpus
    ds = vocaset.VocaSet(out)
    peaks = []
    for subj in info["split"]["train"]:
        rig = gdpnet.MouthRig(ds.templates[subj], head["mouth_loop"])
        rest = rig.lip_gap(ds.templates[subj])
        for sent in info["texts"][subj]:
            v = ds.sentence_vertices(subj, sent)
            peaks.append(max(rig.lip_gap(x) for x in v) - rest)
    assert 0.010 <= max(peaks) <= 0.016, f"peak lip opening {max(peaks) * 1e3:.1f} mm"
    assert np.median(peaks) >= 0.008, f"median peak {np.median(peaks) * 1e3:.1f} mm"


# English phonemes (espeak-ng's British English inventory): consonants and vowels.
ENGLISH = {"p", "b", "t", "d", "k", "ɡ", "f", "v", "θ", "ð", "s", "z", "ʃ", "ʒ", "h", "tʃ", "dʒ", "m", "n", "ŋ",
           "l", "ɹ", "w", "j", "iː", "ɪ", "ɛ", "a", "ɑː", "ɒ", "ɔː", "ʊ", "uː", "ʌ", "ɜː", "ə",
           "eɪ", "aɪ", "ɔɪ", "aʊ", "əʊ", "iə", "eə", "ʊə"}  # espeak-ng writes NEAR as iə


def test_training_sentences_cover_every_english_phoneme():
    texts = synth._sentence_pool(np.random.default_rng(0), 15, set(), cover=True)
    heard = set()
    for t in texts:
        heard |= {p[0].replace("ˈ", "").replace("ˌ", "") for p in gdpnet.synthesize(t, variant="m1")["phonemes"]}
    # espeak-ng writes some vowels with or without length marks depending on context
    norm = heard | {h.rstrip("ː") for h in heard} | {h + "ː" for h in heard}
    missing = sorted(p for p in ENGLISH if p not in norm)
    assert not missing, f"phonemes never spoken: {missing}; heard {sorted(heard)}"


def test_cross_language_test_set(corpus):
    out, info, head = corpus
    cross = os.path.join(out, "cross_language")
    meta = json.load(open(os.path.join(cross, "corpus.json")))
    assert meta["split"]["test"] == info["split"]["test"] and not meta["split"]["train"]
    langs = {lang for per in meta["languages"].values() for lang in per.values()}
    assert langs == set(synth.CROSS_LANGUAGES)
    ds = vocaset.VocaSet(cross)
    pairs = ds.split_sentences("test")
    assert len(pairs) == len(info["split"]["test"]) * sum(len(v) for v in synth.CROSS_LANGUAGES.values())
    subj, sent = pairs[0]
    v = ds.sentence_vertices(subj, sent)
    rig = gdpnet.MouthRig(ds.templates[subj], head["mouth_loop"])
    gaps = np.array([rig.lip_gap(x) for x in v])
    assert np.ptp(gaps) > 0.005  # the mouth moves while speaking German
    # same identity shape as in the main corpus
    assert np.array_equal(ds.templates[subj], vocaset.VocaSet(out).templates[subj])


def test_mouth_loop_found_on_meshes(shared_dir):
    head = gdpnet.demo_head()
    assert sorted(gdpnet.find_mouth_loop(head["vertices"], head["faces"])) == sorted(head["mouth_loop"])
    flame = os.path.join(shared_dir, "data", "flame", "FLAME_sample.ply")
    if not os.path.exists(flame):
        pytest.skip(f"FLAME sample not found at {flame}")
    v, f = gdpnet.read_mesh(flame)
    loop = gdpnet.find_mouth_loop(v, f)
    assert len(loop) == 32 and abs(v[loop, 1].mean() + 0.048) < 0.002
    with pytest.raises(ValueError, match="no open mouth"):
        gdpnet.find_mouth_loop(v[:4], np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]], np.int32))
