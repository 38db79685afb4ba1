"""Delivery of synthetic sentences (gdpnet/delivery.py): silences, pauses, breaths, room, speaker."""
import numpy as np
import pytest

import gdpnet
from gdpnet import _native as nat
from gdpnet import delivery, synth

TEXT = "The boy wanted the huge blue map, near the harbour while it was raining."
VOICE = dict(language="en", variant="m1", rate_wpm=160, pitch=50)


def speak(phrase):
    return synth.synthesize(phrase, **VOICE)


def _rms(x):
    return float(np.sqrt(np.mean(np.asarray(x, np.float64) ** 2)))


def test_phrases_cut_at_punctuation_and_word_gaps():
    rng = np.random.default_rng(0)
    assert delivery.phrases("One two three, four five six.", rng, delivery.DRY) == ["One two three", "four five six."]
    d = delivery.Delivery(pause_probability=1.0, max_breaks=1)
    cut = delivery.phrases("alpha beta gamma delta epsilon zeta", np.random.default_rng(1), d)
    assert len(cut) == 2 and " ".join(cut) == "alpha beta gamma delta epsilon zeta"
    assert all(len(p.split()) >= 2 for p in cut)


def test_silence_before_and_after_and_rest_there():
    d = delivery.Delivery(lead_s=(0.5, 0.5), trail_s=(0.8, 0.8), formant_scale=(1, 1), reverb_probability=0.0)
    u = delivery.render(TEXT, speak, np.random.default_rng(2), d)
    sr, x, ph = u["sample_rate"], u["samples"], u["phonemes"]
    speech = [p for p in ph if p[0] != "_"]
    assert speech[0][1] == pytest.approx(0.5, abs=0.03)  # the first sound 0.5 s in
    last_stop = max(p[1] for p in ph if p[0] == "_")
    assert len(x) / sr - last_stop == pytest.approx(0.8, abs=0.01)
    lead, voiced = x[: int(0.45 * sr)], x[int(0.6 * sr): int(last_stop * sr)]
    assert _rms(lead) < 0.01 * _rms(voiced), "room tone, not speech, before the first phrase"
    assert _rms(x[int((last_stop + 0.1) * sr):]) < 0.01 * _rms(voiced)
    # the mouth is at rest in both silences, and moves in between
    fps = 60.0
    track = nat.articulation_track(ph, len(x) / sr, fps)
    assert np.abs(track[: int(0.3 * fps)]).max() == 0
    assert np.abs(track[int((last_stop + 0.25) * fps):]).max() == 0
    assert track[int(0.6 * fps): int(last_stop * fps), 0].max() > 0.3


def test_pauses_are_quiet_and_the_mouth_rests_in_them():
    d = delivery.Delivery(pause_s=(0.5, 0.5), breath_probability=0.0, reverb_probability=0.0, formant_scale=(1, 1))
    u = delivery.render(TEXT, speak, np.random.default_rng(3), d)
    sr, x, ph = u["sample_rate"], u["samples"], u["phonemes"]
    stops = [i for i, p in enumerate(ph) if p[0] == "_" and i + 1 < len(ph)]
    assert stops, "the comma makes at least one pause inside the sentence"
    loud = _rms(x)
    track = nat.articulation_track(ph, len(x) / sr, 100.0)
    for i in stops:
        t0, t1 = ph[i][1], ph[i + 1][1]
        assert t1 - t0 == pytest.approx(0.5, abs=0.05)
        assert _rms(x[int((t0 + 0.05) * sr): int((t1 - 0.05) * sr)]) < 0.02 * loud
        mid = int(round((t0 + t1) / 2 * 100))
        assert track[mid].max() < 0.05, "the mouth returns to rest in a pause"
        # the return is gradual: halfway between speech and rest 40 ms after the stop
        k = int(round((t0 - 0.05) * 100))
        assert track[k - 3: k + 4, 0].std() > 0


def test_breath_in_a_pause_is_audible_but_below_speech():
    d = delivery.Delivery(pause_s=(0.6, 0.6), breath_probability=1.0, reverb_probability=0.0,
                          formant_scale=(1, 1), room_tone_db=(-300, -300))
    u = delivery.render(TEXT, speak, np.random.default_rng(4), d)
    sr, x, ph = u["sample_rate"], u["samples"], u["phonemes"]
    assert u["delivery"]["breaths"] >= 1
    i = next(i for i, p in enumerate(ph) if p[0] == "_" and i + 1 < len(ph))
    gap = x[int((ph[i][1] + 0.1) * sr): int((ph[i + 1][1] - 0.1) * sr)]
    assert 0.005 * _rms(x) < _rms(gap) < 0.2 * _rms(x)


def test_vocal_tract_scale_moves_rate_and_times_together():
    base = dict(reverb_probability=0.0, eq_db=0.0, breath_probability=0.0, room_tone_db=(-300, -300))
    one = delivery.render(TEXT, speak, np.random.default_rng(5), delivery.Delivery(formant_scale=(1, 1), **base))
    big = delivery.render(TEXT, speak, np.random.default_rng(5), delivery.Delivery(formant_scale=(1.1, 1.1), **base))
    assert big["sample_rate"] == round(one["sample_rate"] * 1.1)
    assert len(big["samples"]) == len(one["samples"])  # the same samples, played faster
    t1 = np.array([p[1] for p in one["phonemes"]])
    t2 = np.array([p[1] for p in big["phonemes"]])
    np.testing.assert_allclose(t2, t1 / 1.1, atol=2e-4)


def test_deterministic_and_dry():
    a = delivery.render(TEXT, speak, np.random.default_rng(6))
    b = delivery.render(TEXT, speak, np.random.default_rng(6))
    assert np.array_equal(a["samples"], b["samples"]) and a["phonemes"] == b["phonemes"]
    dry = delivery.render(TEXT, speak, np.random.default_rng(6), delivery.DRY)
    whole = speak(TEXT)
    # DRY: no added silence, the synthesiser's rate
    assert dry["sample_rate"] == whole["sample_rate"]
    assert len(dry["samples"]) < len(a["samples"])


def test_bad_settings_and_silent_synthesiser_refused():
    with pytest.raises(ValueError, match="lead_s"):
        delivery.render(TEXT, speak, np.random.default_rng(0), delivery.Delivery(lead_s=(1.0, 0.5)))
    with pytest.raises(ValueError, match="no audible speech"):
        delivery.render(TEXT, lambda p: {"samples": np.zeros(100, np.float32), "sample_rate": 16000, "phonemes": []},
                        np.random.default_rng(0))


def test_corpus_records_each_sentences_delivery(tmp_path):
    head = gdpnet.demo_head()
    info = synth.generate(head["vertices"], head["mouth_loop"], str(tmp_path), subjects=3, sentences=2,
                          cross_language=False)
    assert info["delivery"]["lead_s"] == [0.2, 1.0]
    for name, sentences in info["deliveries"].items():
        for key, rec in sentences.items():
            assert 0.2 <= rec["lead_s"] <= 1.0 and rec["phrases"] >= 1


def test_corpus_voices_from_the_engines():
    cycle = synth.corpus_voices()
    assert {e for e, _ in cycle} == set(synth.ENGINES)
    assert synth.corpus_voices(["espeak-ng"]) == [("espeak-ng", v) for v in synth._VARIANTS]
    assert {e for e, _ in synth.corpus_voices(language="de")} == {"espeak-ng"}
    with pytest.raises(ValueError, match="unknown speech engine 'sapi'"):
        synth.corpus_voices(["espeak-ng", "sapi"])
    with pytest.raises(ValueError, match="English only"):
        synth.corpus_voices(["flite"], language="fr")


def test_every_engine_speaks_a_delivered_sentence_whose_mouth_rests_in_silence():
    for engine, voice in [("festival", "kal_diphone"), ("flite", "slt")]:
        v = dict(engine=engine, voice=voice, rate=1.0, pitch=1.0)
        u = synth._speak_sentence(TEXT, v, (0, 1), delivery.Delivery(formant_scale=(1, 1)))
        sr, x, ph = u["sample_rate"], u["samples"], u["phonemes"]
        assert 2.7 <= synth._speech_seconds(u) <= 5.0, engine
        first = next(p[1] for p in ph if p[0] != "_")
        # the first phone after the added silence (festival keeps a short lead-in of its own)
        assert u["delivery"]["lead_s"] - 0.03 <= first <= u["delivery"]["lead_s"] + 0.15, engine
        track = nat.articulation_track(ph, len(x) / sr, 60.0)
        assert np.abs(track[: max(1, int((first - 0.2) * 60))]).max() == 0, engine
        assert track[:, 4].max() > 0.8, f"{engine}: the bilabials of 'boy', 'blue', 'map' close the lips"
