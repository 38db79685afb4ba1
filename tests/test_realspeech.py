"""The real-speech check: its metrics on constructed cases, the alignment files, the clips'
manifest, and one eval-real run of the ready model (docs/real-speech.md)."""
import json
import math
import os

import numpy as np
import pytest

from gdpnet import alignment, cli, realclips
from gdpnet import realspeech as rs

TUNING = {"librivox-0870", "librivox-0890", "cards-001", "cards-002", "cards-003"}
REPORTING = {"librivox-0880", "librivox-0920", "librivox-0930", "goforward", "cards-004", "cards-005"}


def _run(capsys, *argv):
    capsys.readouterr()
    rc = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return rc, out, [line for line in err.replace("\r", "\n").splitlines() if line.strip()]


# --- token scores -----------------------------------------------------------------------

def test_span_means_average_the_middle_half_of_a_linear_track():
    fps = 10.0
    gap = np.arange(20, dtype=np.float64)  # gap(t) = 10 t
    # [0.4, 1.2]: middle half [0.6, 1.0], mean 8; a span inside one frame interval; a point
    got = rs.span_means(gap, fps, [(0.4, 1.2), (0.52, 0.56), (0.7, 0.7)])
    np.testing.assert_allclose(got, [8.0, 5.4, 7.0], atol=1e-9)


def test_span_means_hold_the_edges_and_refuse_reversed_spans():
    got = rs.span_means([2.0, 4.0], 1.0, [(-4.0, -2.0), (3.0, 5.0)])
    np.testing.assert_allclose(got, [2.0, 4.0])
    with pytest.raises(ValueError, match="ends before"):
        rs.span_means([1.0, 2.0], 10.0, [(0.5, 0.1)])
    with pytest.raises(ValueError, match="no frames"):
        rs.span_means([], 10.0, [(0.0, 0.1)])


def test_span_means_see_a_step_only_where_the_middle_half_reaches_it():
    fps = 100.0
    gap = np.zeros(100)
    gap[50:] = 10.0
    # the step at 0.5 s falls in the outer quarters of [0.2, 0.52] and inside the middle of [0.4, 0.6]
    a, b = rs.span_means(gap, fps, [(0.2, 0.52), (0.4, 0.6)])
    assert a == pytest.approx(0.0, abs=1e-9)
    assert 4.0 < b < 6.0


# --- AUC and contrast ---------------------------------------------------------------------

def test_auc_of_perfect_reversed_and_tied_scores():
    assert rs.auc([5.0, 6.0, 7.0], [0.5, 1.0]) == 1.0
    assert rs.auc([0.5, 1.0], [5.0, 6.0, 7.0]) == 0.0
    assert rs.auc([2.0, 2.0], [2.0, 2.0, 2.0]) == 0.5


def test_auc_counts_ties_half_over_all_pairs():
    # pairs (open, bilabial): (2,1) 1, (2,2) 1/2, (3,1) 1, (3,2) 1 -> 3.5 / 4
    assert rs.auc([2.0, 3.0], [1.0, 2.0]) == pytest.approx(0.875)
    assert rs.auc([], [1.0]) is None and rs.auc([1.0], []) is None


def test_contrast_is_the_difference_of_the_class_means():
    assert rs.contrast([8.0, 10.0, 12.0], [1.0, 3.0]) == pytest.approx(8.0)
    assert rs.contrast([1.0], [4.0]) == pytest.approx(-3.0)
    assert rs.contrast([], [1.0]) is None


# --- silences -----------------------------------------------------------------------------

def test_silence_offset_leaves_out_the_margin_next_to_speech():
    fps, duration, rest = 100.0, 1.0, 1.0
    gap = np.full(100, rest)
    t = np.arange(100) / fps
    silences = [("<sil>", 0.0, 0.3), ("<sil>", 0.6, 0.75), ("[NOISE]", 0.4, 0.45), ("</s>", 0.85, 1.0)]
    counted = (t < 0.2) | (t >= 0.95)  # clip edges keep their frames; 0.1 s lost next to speech
    margin = ((t >= 0.2) & (t < 0.3)) | ((t >= 0.85) & (t < 0.95))
    gap[counted] = rest + 0.5
    gap[margin] = rest + 3.0  # the return to rest: must not count
    gap[(t >= 0.6) & (t < 0.75)] = rest + 7.0  # 0.15 s between words: nothing left after the margins
    gap[(t >= 0.4) & (t < 0.45)] = rest + 9.0  # shorter than the margin: skipped
    mask = rs.silence_mask(len(gap), fps, silences, duration)
    np.testing.assert_array_equal(mask, counted)
    assert rs.silence_offset(gap, rest, mask) == pytest.approx(0.5)


def test_touching_silences_are_one_and_an_empty_mask_gives_none():
    fps = 100.0
    t = np.arange(100) / fps
    # <sil> then [NOISE] touching: one silence 0.3-0.7 between words -> 0.4-0.6
    mask = rs.silence_mask(100, fps, [(0.3, 0.5), (0.5, 0.7)], 1.0)
    np.testing.assert_array_equal(mask, (t >= 0.4) & (t < 0.6))
    assert rs.silence_offset(np.ones(100), 1.0, np.zeros(100, bool)) is None
    with pytest.raises(ValueError, match="frames"):
        rs.silence_offset(np.ones(10), 1.0, np.zeros(9, bool))


# --- tokens -------------------------------------------------------------------------------

def test_arpabet_tokens_pick_bilabials_and_open_vowels():
    phones = [("M", 0.0, 0.1, 0), ("AY1", 0.1, 0.3, 0), ("T", 0.3, 0.4, 0), ("B", 0.4, 0.5, 1),
              ("AH", 0.5, 0.6, 1), ("AO", 0.6, 0.7, 2), ("P", 0.7, 0.8, 2)]
    toks = rs.arpabet_tokens(phones)
    assert [(t.label, t.cls) for t in toks] == [("M", "bilabial"), ("AY", "open"), ("B", "bilabial"),
                                                ("AO", "open"), ("P", "bilabial")]
    assert (toks[1].start, toks[1].end) == (0.1, 0.3)


def test_espeak_tokens_give_a_stop_its_closure():
    events = [("ɐ", 0.0, False), ("b", 0.2, False), ("aɪ", 0.3, True), ("m", 0.5, False), ("ɑː", 0.6, True)]
    toks = rs.espeak_tokens(events, duration_s=2.0, closure_s=0.04)
    got = [(t.label, t.cls, round(t.start, 6), round(t.end, 6)) for t in toks]
    assert got == [("b", "bilabial", 0.16, 0.3), ("aɪ", "open", 0.3, 0.5), ("m", "bilabial", 0.5, 0.6),
                   ("ɑː", "open", 0.6, 0.75)]  # the last phoneme: at most 0.15 s
    assert rs.espeak_class("ʌ") is None and rs.espeak_class("ɔɪ") is None and rs.espeak_class("ɒ") == "open"


# --- alignment files --------------------------------------------------------------------

def _alignment():
    return alignment.Alignment(
        clip="x", duration_s=1.0, transcript="ma", audio="x.wav",
        words=[("ma", "ma", 0.2, 0.6)], phones=[("M", 0.2, 0.3, 0), ("AA", 0.3, 0.6, 0)],
        silences=[("<sil>", 0.0, 0.2), ("</s>", 0.6, 1.0)])


def test_alignment_files_round_trip(tmp_path):
    path = tmp_path / "x.json"
    alignment.write_alignment(str(path), _alignment())
    back = alignment.read_alignment(str(path))
    assert back.words == [("ma", "ma", 0.2, 0.6)]
    assert back.phones == [("M", 0.2, 0.3, 0), ("AA", 0.3, 0.6, 0)]
    assert back.silences == [("<sil>", 0.0, 0.2), ("</s>", 0.6, 1.0)]
    assert back.duration_s == 1.0


def test_a_missing_or_damaged_alignment_is_a_value_error_naming_the_file(tmp_path):
    missing = tmp_path / "none.json"
    with pytest.raises(ValueError, match="none.json"):
        alignment.read_alignment(str(missing))
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(ValueError, match="bad.json.*not valid JSON"):
        alignment.read_alignment(str(bad))
    doc = _alignment().to_json()
    doc["phones"][1]["word"] = 3
    wrong = tmp_path / "wrong.json"
    wrong.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="wrong.json.*word index"):
        alignment.read_alignment(str(wrong))
    doc = _alignment().to_json()
    doc["phones"][0]["end"] = "late"
    wrong.write_text(json.dumps(doc))
    with pytest.raises(ValueError, match="wrong.json.*phone 0 end"):
        alignment.read_alignment(str(wrong))


def test_an_alignment_with_a_malformed_entry_is_refused_naming_the_file(tmp_path):
    wrong = tmp_path / "wrong.json"
    for change, problem in ((lambda d: d["silences"][0].pop("label"), "silence 0 must be an object"),
                            (lambda d: d.update(frame_s=[1]), "frame_s"),
                            (lambda d: d.update(frame_s=-0.01), "frame_s")):
        doc = _alignment().to_json()
        change(doc)
        wrong.write_text(json.dumps(doc))
        with pytest.raises(alignment.AlignmentError, match=f"wrong.json: {problem}"):
            alignment.read_alignment(str(wrong))


def test_boundary_difference_matches_phones_in_order(tmp_path):
    ref = tmp_path / "u.phone.json"
    ref.write_text(json.dumps({"b": 0, "d": 1, "t": "ma", "w": [
        {"b": 0.0, "d": 0.2, "t": "<sil>", "w": [{"b": 0.0, "d": 0.2, "t": "SIL"}]},
        {"b": 0.2, "d": 0.4, "t": "ma", "w": [{"b": 0.2, "d": 0.12, "t": "M"}, {"b": 0.32, "d": 0.28, "t": "AA"}]}]}))
    theirs = alignment.read_pocketsphinx_phones(str(ref))
    assert [p[0] for p in theirs] == ["M", "AA"]
    d = alignment.boundary_difference(_alignment().phones, theirs)
    # boundaries: M 0.2/0.2, 0.3/0.32; AA 0.3/0.32, 0.6/0.6 -> mean 0.01, max 0.02
    assert d["matched"] == 2 and d["boundaries"] == 4
    assert d["mean_s"] == pytest.approx(0.01) and d["max_s"] == pytest.approx(0.02)
    with pytest.raises(ValueError, match="nothing.json"):
        alignment.read_pocketsphinx_phones(str(tmp_path / "nothing.json"))


# --- the manifest -----------------------------------------------------------------------

def test_every_clip_of_the_manifest_is_there_with_its_licence_role_and_alignment():
    clips = realclips.load_manifest()
    assert {c.id for c in clips} == TUNING | REPORTING
    for c in clips:
        assert os.path.isfile(c.path), c.path
        seconds = realclips.check_wav(c.path)  # 16 kHz mono 16-bit, or ValueError
        assert c.role in realclips.ROLES
        assert c.role == ("tuning" if c.id in TUNING else "reporting"), c.id
        assert c.licence.strip() and c.speaker.strip() and c.source["path"]
        al = alignment.read_alignment(c.alignment_path())
        assert [w[0] for w in al.words] == realclips.words_of(c.transcript), c.id
        assert al.duration_s == pytest.approx(seconds, abs=1e-6)
        assert al.phones and all(a <= b for _, a, b, _ in al.phones)
    licences = open(os.path.join(realclips.DATA_DIR, "LICENSES.md"), encoding="utf-8").read()
    assert "Carnegie Mellon University" in licences and "public domain" in licences
    assert all(c.file in licences for c in clips)


def test_a_damaged_manifest_is_refused_naming_the_problem(tmp_path):
    good = json.load(open(os.path.join(realclips.DATA_DIR, realclips.MANIFEST), encoding="utf-8"))
    entry = dict(good["clips"][0], role="training")
    (tmp_path / realclips.MANIFEST).write_text(json.dumps({"clips": [entry]}))
    with pytest.raises(ValueError, match="role 'training'"):
        realclips.load_manifest(str(tmp_path))
    (tmp_path / realclips.MANIFEST).write_text(json.dumps({"clips": [dict(good["clips"][0], licence=" ")]}))
    with pytest.raises(ValueError, match="'licence'"):
        realclips.load_manifest(str(tmp_path))
    clips = realclips.load_manifest()
    assert {c.id for c in realclips.select_clips(clips, "tuning")} == TUNING
    assert [c.id for c in realclips.select_clips(clips, "cards-002,goforward")] == ["cards-002", "goforward"]
    with pytest.raises(ValueError, match="unknown clip 'nope'"):
        realclips.select_clips(clips, "nope")


def test_check_wav_refuses_another_format(tmp_path):
    from conftest import write_tone_wav

    path = write_tone_wav(tmp_path / "t.wav", seconds=0.2, rate=22050)
    with pytest.raises(ValueError, match="22050 Hz"):
        realclips.check_wav(path)


def test_check_wav_refuses_a_chunk_longer_than_the_file(tmp_path):
    from conftest import write_tone_wav

    path = write_tone_wav(tmp_path / "t.wav", seconds=0.1, rate=16000)
    data = bytearray(open(path, "rb").read())
    fmt = data.index(b"fmt ")
    bad = data[:fmt] + b"LIST" + (1 << 30).to_bytes(4, "little") + b"junk"  # an unknown chunk past the end
    (tmp_path / "bad.wav").write_bytes(bytes(bad))
    with pytest.raises(ValueError, match="bad.wav: not a PCM WAV file"):
        realclips.check_wav(str(tmp_path / "bad.wav"))


# --- the commands -----------------------------------------------------------------------

def _finite(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def test_eval_real_on_one_clip_gives_finite_figures(capsys, tmp_path):
    pytest.importorskip("matplotlib")
    rc, out, err = _run(capsys, "eval-real", "--clips", "cards-002", "--json", "--no-espeak",
                        "--plots", tmp_path / "plots")
    assert rc == 0, err
    report = json.loads(out)
    assert [c["id"] for c in report["clips"]] == ["cards-002"]
    clip, pool = report["clips"][0], report["pooled"]
    assert clip["role"] == "tuning" and "espeak" not in clip and "contrast_ratio" not in pool
    assert clip["tokens"]["bilabial"] >= 1 and clip["tokens"]["open"] >= 1
    for r in (clip, pool):
        for key in ("auc", "contrast_mm", "silence_offset_mm", "open_mean_mm", "bilabial_mean_mm"):
            assert _finite(r[key]), (key, r[key])
        assert 0.0 <= r["auc"] <= 1.0
    assert _finite(report["rest_gap_mm"]) and report["rest_gap_mm"] > 0
    assert os.path.getsize(tmp_path / "plots" / "cards-002.png") > 0


def test_eval_real_refuses_an_unknown_clip_and_a_missing_alignment(capsys, tmp_path):
    rc, _, err = _run(capsys, "eval-real", "--clips", "nosuch", "--no-espeak")
    assert rc == 2 and len(err) == 1 and err[0].startswith("gdpnet eval-real: error: ") and "nosuch" in err[0]
    rc, _, err = _run(capsys, "eval-real", "--clips", "cards-001", "--no-espeak", "--alignments", tmp_path)
    assert rc == 2 and "cards-001.json" in err[-1] and "align-real" in err[-1]


def test_align_real_says_how_to_install_the_aligner(capsys, tmp_path):
    try:
        import pocketsphinx  # noqa: F401
        pytest.skip("pocketsphinx is installed for this Python")
    except ImportError:
        pass
    rc, _, err = _run(capsys, "align-real", "--clips", "cards-001", "--out", tmp_path)
    assert rc == 2 and len(err) == 1 and "real_speech_env.sh" in err[0]
