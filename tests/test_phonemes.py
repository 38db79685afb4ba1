"""gdpnet.phonemes: the phoneme classes, the frames a phoneme contact sheet shows
(pick_frames: classes, the bilabial closure before a stop's release, spreading, edge
cases), the phoneme timing files and ``speak --phonemes``."""
import json
import os
import wave

import numpy as np
import pytest

import gdpnet
from gdpnet import cli, phonemes

LEAD = 0.05  # the articulation track's anticipation (native Coarticulation::anticipation_s)


def _speech(text):
    try:
        return gdpnet.synthesize(text)
    except RuntimeError as exc:
        if "no speech synthesiser" in str(exc):
            pytest.skip("this build has no speech synthesiser")
        raise


# --- classes -------------------------------------------------------------------------------

def test_segments_and_classes_of_espeak_names():
    assert phonemes.split_segments("aɪ") == ["a", "ɪ"]
    assert phonemes.split_segments("tʃ") == ["tʃ"]
    assert phonemes.split_segments("uː") == ["u"]
    assert phonemes.split_segments("ˈɑː") == ["ɑ"]
    assert phonemes.split_segments("") == []
    assert [phonemes.classify(s) for s in ("ɑ", "æ", "m", "b", "p", "f", "v", "u", "w", "o", "t", "ə")] == \
        ["open", "open", "bilabial", "bilabial", "bilabial", "labiodental", "labiodental", "rounded", "rounded",
         "rounded", None, None]


# --- pick_frames ---------------------------------------------------------------------------

def test_picks_each_class_at_its_clearest_and_labels_it():
    ph = [("t", 0.0), ("ɑː", 0.10), ("m", 0.30), ("ə", 0.40), ("f", 0.50), ("uː", 0.60), ("s", 0.90)]
    cells = phonemes.pick_frames(ph, fps=100, start_frame=10, per_class=1, duration_s=1.0)
    assert [(c["phoneme"], c["cls"]) for c in cells] == \
        [("ɑː", "open"), ("m", "bilabial"), ("f", "labiodental"), ("uː", "rounded")]
    for c in cells:
        start, end = next((s, e) for (p, s), (_, e) in zip(ph, ph[1:]) if p == c["phoneme"])
        # the middle of the phoneme, taken the anticipation earlier; the lips' closure as it
        # sounds (from the closure lead before it)
        want = (start - phonemes.CLOSURE_LEAD_S + end) / 2 if c["cls"] == "bilabial" else (start + end) / 2 - LEAD
        assert c["time"] == pytest.approx(want, abs=0.006)
        assert c["time"] == pytest.approx((c["frame"] - 10) / 100)
        assert c["label"] == f"{c['phoneme']}  {c['time']:.2f} s"
        assert 0 < c["score"] <= 1
    assert [c["time"] for c in cells] == sorted(c["time"] for c in cells)


def test_a_bilabial_stop_is_picked_in_its_closure_before_the_release():
    # espeak-ng's /p/ event is its burst; the closure is the silence before it, and the
    # lips do not anticipate (the articulation track's close channel)
    ph = [("ə", 0.0), ("p", 0.30), ("ɒ", 0.34), ("t", 0.50)]
    for lead in (LEAD, 0.0):
        (c,) = phonemes.pick_frames(ph, fps=1000, per_class=1, classes=("bilabial",), duration_s=0.6,
                                    lead_s=lead, closure_s=0.04)
        t = c["time"]
        assert c["phoneme"] == "p"
        assert 0.30 - 0.04 <= t < 0.30, t  # in the closure, before the release
        assert t == pytest.approx(0.30 - (0.04 + phonemes.CLOSURE_LEAD_S) / 2, abs=0.002)
    # /m/ sounds while the lips are closed: its own interval
    (m,) = phonemes.pick_frames([("ə", 0.0), ("m", 0.30), ("ɒ", 0.40), ("t", 0.5)], fps=1000, per_class=1,
                                classes=("bilabial",), duration_s=0.6)
    assert m["time"] == pytest.approx((0.30 - phonemes.CLOSURE_LEAD_S + 0.40) / 2, abs=0.002)


def test_picks_spread_over_the_clip_and_prefer_the_clearest():
    # three open vowels early (one long, two short), one late: two picks take one of each half
    ph = [("t", 0.0), ("a", 0.1), ("t", 0.3), ("a", 0.35), ("t", 0.45), ("ɑ", 0.5), ("t", 0.6),
          ("s", 1.0), ("a", 1.6), ("t", 1.7)]
    cells = phonemes.pick_frames(ph, fps=50, per_class=2, classes=("open",), duration_s=2.0)
    assert [c["time"] for c in cells] == [pytest.approx(0.2 - LEAD, abs=0.011), pytest.approx(1.65 - LEAD, abs=0.011)]
    # one pick: the long one
    (best,) = phonemes.pick_frames(ph, fps=50, per_class=1, classes=("open",), duration_s=2.0)
    assert best["time"] == pytest.approx(0.2 - LEAD, abs=0.02)
    # more picks than parts with an instance: the rest from anywhere, never a frame twice
    cells = phonemes.pick_frames(ph, fps=50, per_class=4, classes=("open",), duration_s=2.0, min_score=0.0)
    assert len(cells) == 4 and len({c["frame"] for c in cells}) == 4
    # a diphthong's open half counts as an open vowel, once per phoneme
    cells = phonemes.pick_frames([("t", 0.0), ("aɪ", 0.1), ("t", 0.5)], fps=100, per_class=3,
                                 classes=("open",), duration_s=0.6, min_score=0.0)
    assert [(c["phoneme"], c["segment"]) for c in cells] == [("aɪ", "a")]
    assert cells[0]["time"] == pytest.approx(0.2 - LEAD, abs=0.01)  # the middle of the first half


def test_edge_cases():
    assert phonemes.pick_frames([], fps=24) == []
    # no instance of a class: the class is left out
    cells = phonemes.pick_frames([("t", 0.0), ("ɑ", 0.1), ("t", 0.3)], fps=24, duration_s=0.5)
    assert {c["cls"] for c in cells} == {"open"}
    # a clip shorter than a frame, and phonemes past the clip's end: nothing outside the clip
    assert phonemes.pick_frames([("ɑ", 0.0)], fps=24, duration_s=0.01) == []
    cells = phonemes.pick_frames([("m", 0.0), ("ɑ", 0.2), ("m", 2.0), ("ɑ", 2.3)], fps=24, duration_s=0.45,
                                 min_score=0.0)
    assert cells and all(0 <= c["frame"] - 1 < round(0.45 * 24) for c in cells)
    # a phoneme too short to show its shape is not picked
    assert phonemes.pick_frames([("t", 0.0), ("ɑ", 0.10), ("t", 0.115)], fps=1000, classes=("open",)) == []
    # dicts of a phoneme file give the same picks as tuples
    ph = [("t", 0.0), ("ɑː", 0.10), ("m", 0.30), ("ə", 0.40)]
    as_dicts = [{"phoneme": p, "start": s} for p, s in ph]
    assert phonemes.pick_frames(ph, 30, duration_s=0.6) == phonemes.pick_frames(as_dicts, 30, duration_s=0.6)


@pytest.mark.parametrize("kwargs, match", [
    (dict(fps=0), "fps must be > 0"),
    (dict(fps=24, per_class=0), "per_class must be an integer >= 1"),
    (dict(fps=24, classes=("open", "nasal")), "unknown phoneme class 'nasal'"),
    (dict(fps=24, classes="open"), "not the string 'open'"),
    (dict(fps=24, duration_s=-1), "duration_s must be >= 0"),
    (dict(fps=24, start_frame=1.5), "start_frame must be an integer"),
])
def test_pick_frames_refuses_bad_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        phonemes.pick_frames([("ɑ", 0.0), ("m", 0.2)], **kwargs)


@pytest.mark.parametrize("ph, match", [
    ([("ɑ", 0.3), ("m", 0.2)], "before the one before it"),
    ([("ɑ",)], "is neither"),
    ([("ɑ", "soon")], "is not a number"),
    ([("ɑ", float("nan"))], "finite time"),
    ([{"phoneme": "ɑ"}], "needs 'phoneme' and 'start'"),
    ([(3, 0.0)], "must be a string"),
    ("ɑm", "must be a list"),
])
def test_pick_frames_refuses_bad_phonemes(ph, match):
    with pytest.raises(ValueError, match=match):
        phonemes.pick_frames(ph, 24)


def test_picks_of_real_speech_show_their_shapes_in_the_articulation_track():
    """On espeak-ng's timing, the articulation track at each picked frame holds the class's
    shape: lips closed for bilabials, tucked for labiodentals, rounded, or the jaw open."""
    text = "The boy wanted a cup of warm milk before lunch, and we found five blue pumpkins."
    utt = _speech(text)
    seconds = len(utt["samples"]) / utt["sample_rate"]
    for fps in (24, 30, 60):
        track = gdpnet.articulation_track(utt["phonemes"], seconds, fps)  # (F, 6)
        cells = phonemes.pick_frames(utt["phonemes"], fps, start_frame=1, per_class=2, duration_s=seconds)
        assert {c["cls"] for c in cells} == set(phonemes.DEFAULT_CLASSES)
        channel = {"open": 0, "rounded": 1, "bilabial": 4, "labiodental": 5}
        floor = {"open": 0.5, "rounded": 0.6, "bilabial": 0.7, "labiodental": 0.7}
        for c in cells:
            value = track[c["frame"] - 1, channel[c["cls"]]]
            assert value > floor[c["cls"]], (fps, c, track[c["frame"] - 1])
        # spread: the picks of each class do not bunch up in one half of the sentence
        for cls in phonemes.DEFAULT_CLASSES:
            times = [c["time"] for c in cells if c["cls"] == cls]
            assert len(times) == 2 and times[1] - times[0] > seconds / 4, (cls, times)


# --- files ---------------------------------------------------------------------------------

def test_phoneme_file_round_trip(tmp_path):
    utt = {"samples": np.zeros(22050, np.float32), "sample_rate": 22050,
           "phonemes": [("h", 0.0, False), ("ə", 0.051, False), ("l", 0.1, False), ("əʊ", 0.16, True)]}
    path = tmp_path / "p.json"
    written = phonemes.write_phonemes(str(path), utt, text="Hello")
    doc = json.loads(path.read_text(encoding="utf-8"))
    assert doc == written
    assert doc["text"] == "Hello" and doc["seconds"] == 1.0
    assert doc["phonemes"][3] == {"phoneme": "əʊ", "start": 0.16, "stressed": True}
    back = phonemes.read_phonemes(str(path))
    assert back == {"text": "Hello", "seconds": 1.0, "phonemes": doc["phonemes"]}
    # a file's dict writes the same file again
    again = tmp_path / "q.json"
    phonemes.write_phonemes(str(again), back)
    assert again.read_text(encoding="utf-8") == path.read_text(encoding="utf-8")
    # no phonemes
    phonemes.write_phonemes(str(again), {"phonemes": [], "seconds": 0.5})
    assert phonemes.read_phonemes(str(again)) == {"text": "", "seconds": 0.5, "phonemes": []}


def test_phoneme_files_refused(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist"):
        phonemes.read_phonemes(str(tmp_path / "none.json"))
    bad = tmp_path / "bad.json"
    for content, match in [("{nope", "is not a JSON phoneme file"), ("[1, 2]", "'phonemes' list"),
                           ('{"phonemes": []}', "needs 'seconds'"),
                           ('{"seconds": 1, "phonemes": [{"phoneme": "a", "start": -1}]}', "finite time >= 0"),
                           ('{"seconds": 1, "text": 3, "phonemes": []}', "'text' must be a string")]:
        bad.write_text(content, encoding="utf-8")
        with pytest.raises(ValueError, match=match):
            phonemes.read_phonemes(str(bad))
    with pytest.raises(ValueError, match="'phonemes'"):
        phonemes.write_phonemes(str(tmp_path / "x.json"), {"seconds": 1})
    with pytest.raises(FileNotFoundError, match="does not exist"):
        phonemes.write_phonemes(str(tmp_path / "no" / "x.json"), {"seconds": 1, "phonemes": []})


def test_speak_writes_the_phoneme_timing(tmp_path, capsys):
    wav, js = tmp_path / "s.wav", tmp_path / "s.json"
    _speech("Hi.")  # skips without a speech synthesiser
    capsys.readouterr()
    rc = cli.main(["speak", "We found five blue pumpkins.", "--out", str(wav), "--phonemes", str(js)])
    out = capsys.readouterr().out
    assert rc == 0 and str(js) in out
    doc = phonemes.read_phonemes(str(js))
    with wave.open(str(wav)) as w:
        seconds = w.getnframes() / w.getframerate()
    assert doc["text"] == "We found five blue pumpkins."
    assert doc["seconds"] == pytest.approx(seconds, abs=1e-5)
    assert f"{len(doc['phonemes'])} phonemes" in out
    assert doc["phonemes"] == phonemes.read_phonemes(str(js))["phonemes"]
    names = [p["phoneme"] for p in doc["phonemes"]]
    assert "f" in names and "p" in names
    cells = phonemes.pick_frames(doc["phonemes"], 25, duration_s=doc["seconds"])
    assert {"bilabial", "labiodental", "rounded"} <= {c["cls"] for c in cells}
    # the same timing as the synthesiser's own
    direct = gdpnet.synthesize("We found five blue pumpkins.", language="en", variant="m1", rate_wpm=160,
                               pitch=50)  # the command's default voice
    assert [(p["phoneme"], p["start"]) for p in doc["phonemes"]] == [(p, s) for p, s, _ in direct["phonemes"]]
    # without --phonemes: no timing file
    os.remove(js)
    assert cli.main(["speak", "We found five blue pumpkins.", "--out", str(wav)]) == 0 and not js.exists()


def test_speak_refuses_a_phoneme_file_in_a_missing_folder(tmp_path, capsys):
    wav = tmp_path / "s.wav"
    capsys.readouterr()
    rc = cli.main(["speak", "Hello.", "--out", str(wav), "--phonemes", str(tmp_path / "no" / "s.json")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "gdpnet speak: error:" in err[0] and "does not exist" in err[0]
    assert not wav.exists()


def test_read_phonemes_refuses_json_python_cannot_hold_naming_the_file(tmp_path):
    p = tmp_path / "deep.json"
    for data, problem in (("[" * 5000 + "]" * 5000, "nested deeper"), ("1" * 5000, "digits")):
        p.write_text(data)
        with pytest.raises(ValueError, match=f"deep.json is not a JSON phoneme file.*{problem}"):
            phonemes.read_phonemes(str(p))
