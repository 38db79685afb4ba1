"""gdpnet.voices: espeak-ng, festival and flite in gdpnet.synthesize's format, with real phone timing.

Every installed voice of every engine is spoken; an engine that is not installed is skipped
with the reason (bash scripts/setup.sh installs all three).
"""
import math
import os
import re

import numpy as np
import pytest

from gdpnet import phonemes, voices

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
COMMA = "My mother bought a pie, and then laughed."
BILABIAL = "my mother bought a pie"

# espeak-ng voices spoken here: the default, a plain variant and a breathy one (f2 breathes
# into its pauses, so the pause detector's breath-noise rule is exercised).
ESPEAK_VOICES = ["en", "en+m3", "en+f2"]


def _voice_params():
    out = []
    for engine in voices.ENGINES:
        if not voices.available(engine):
            reason = (f"{engine} is not installed (bash scripts/setup.sh installs it)" if engine != "espeak-ng"
                      else "this build of gdpnet has no espeak-ng (the portable module)")
            out.append(pytest.param(engine, None, marks=pytest.mark.skip(reason=reason), id=f"{engine}-missing"))
            continue
        names = ESPEAK_VOICES if engine == "espeak-ng" else voices.voices(engine)
        out += [pytest.param(engine, v, id=f"{engine}-{v}") for v in names]
    return out


VOICES = _voice_params()
_CACHE = {}


def say(text, engine, voice, **kw):
    key = (text, engine, voice, tuple(sorted(kw.items())))
    if key not in _CACHE:
        _CACHE[key] = voices.synthesize(text, engine, voice, **kw)
    return _CACHE[key]


def table_segments():
    """The keys of the native articulation table, read from its source."""
    with open(os.path.join(ROOT, "native", "src", "synth", "articulation.cpp"), encoding="utf-8") as f:
        return set(re.findall(r'\{"([^"]+)",\s*\{', f.read()))


def mean_db(utt, intervals):
    """Mean power (dB) inside the intervals; at least one must be long enough to measure."""
    db = voices.interval_power_db(utt, intervals)
    assert not math.isnan(db), "no interval long enough to measure"
    return db


VOWELS = {"a", "ɑ", "æ", "ɐ", "ʌ", "ɒ", "ɔ", "o", "ɛ", "e", "ə", "ɜ", "ɚ", "ɝ", "i", "ɪ", "u", "ʊ"}


def test_segments_match_the_articulation_table():
    assert voices.SEGMENTS == table_segments()


def test_phone_map_gives_table_symbols():
    table = table_segments()
    for mapping in (voices.ARPABET, voices.MRPA, voices.IPA_CLOSEST):
        for name, ipa in mapping.items():
            assert ipa == "_" or all(s in table for s in phonemes.split_segments(ipa)), (name, ipa)
    assert voices.phone_to_ipa("aa") == "ɑ" and voices.phone_to_ipa("uh") == "ʊ"
    assert voices.phone_to_ipa("uh", "mrpa") == "ʌ" and voices.phone_to_ipa("ii", "mrpa") == "i"
    assert voices.phone_to_ipa("pau") == voices.phone_to_ipa("h#") == voices.phone_to_ipa("#", "mrpa") == "_"
    assert voices.phone_to_ipa("AH1") == "ʌ" and voices.phone_to_ipa("ey2") == "eɪ"


def test_unknown_phones_go_to_the_closest_symbol():
    table = table_segments()
    for odd in ("xx", "zz9", "q7", "", "@@@", "ʘ", "bx", "ae_long"):
        ipa = voices.phone_to_ipa(odd)
        assert ipa == "_" or all(s in table for s in phonemes.split_segments(ipa)), (odd, ipa)
    assert voices.phone_to_ipa("bx") == "b"  # the longest known prefix
    high_front = {"ph_vc": "+", "ph_vheight": "1", "ph_vfront": "1", "ph_vrnd": "-"}
    assert voices.phone_to_ipa("iy_x", features=high_front) == "i"
    voiced_labial_stop = {"ph_vc": "-", "ph_ctype": "s", "ph_cplace": "l", "ph_cvox": "+"}
    assert voices.phone_to_ipa("xyz", features=voiced_labial_stop) == "b"
    assert voices.closest_ipa("ᵻ") == "ɪ" and voices.closest_ipa("ɔː") == "ɔː"
    assert all(s in table for s in phonemes.split_segments(voices.closest_ipa("ʘq")))


def test_pause_detector_on_known_audio():
    """Tone bursts with a silent gap, a breath-noise gap and a 40 ms closure: the gaps are pauses
    at their start, the closure is not."""
    sr = 16000
    rng = np.random.default_rng(0)
    t = np.arange(int(0.3 * sr)) / sr
    tone = (0.5 * np.sin(2 * np.pi * 150 * t)).astype(np.float32)
    for gap in (np.zeros(int(0.2 * sr), np.float32),
                (0.5 * 10 ** (-36 / 20) * rng.standard_normal(int(0.2 * sr))).astype(np.float32)):
        closure = np.zeros(int(0.04 * sr), np.float32)
        x = np.concatenate([tone, closure, tone, gap, tone])
        events = [("a", 0.0, False), ("p", 0.34, False), ("a", 0.36, False), ("b", 0.84, False)]
        out = voices._espeak_pauses(events, x, sr, 1.0)
        pauses = [s for p, s, _ in out if p == "_"]
        assert len(pauses) == 1 and abs(pauses[0] - 0.64) < 0.02, out
        assert [p for p, _, _ in out] == ["a", "p", "a", "_", "b"]


def test_errors():
    with pytest.raises(ValueError, match="unknown speech engine"):
        voices.synthesize("hello", "sam")
    with pytest.raises(ValueError, match="unknown speech engine"):
        voices.voices("mbrola")
    with pytest.raises(ValueError, match="unknown speech engine"):
        voices.available(None)
    for text in ("", "   \n\t"):
        with pytest.raises(ValueError, match="empty"):
            voices.synthesize(text)
    with pytest.raises(ValueError, match="string"):
        voices.synthesize(b"hello")


@pytest.mark.parametrize("engine", [p for p in voices.ENGINES])
def test_unknown_voice_and_bad_settings(engine):
    if not voices.available(engine):
        pytest.skip(f"{engine} is not installed (bash scripts/setup.sh installs it)")
    with pytest.raises(ValueError, match="voice|variant"):
        voices.synthesize("hello", engine, "no_such_voice+nope" if engine == "espeak-ng" else "no_such_voice")
    for bad in (0.1, 5.0, float("nan"), "fast", None):
        with pytest.raises(ValueError, match="rate"):
            voices.synthesize("hello", engine, rate=bad)
    with pytest.raises(ValueError, match="pitch"):
        voices.synthesize("hello", engine, pitch=float("inf"))
    with pytest.raises(ValueError, match="seed"):
        voices.synthesize("hello", engine, seed="abc")
    with pytest.raises(ValueError, match="empty"):
        voices.synthesize(" ", engine)


@pytest.mark.parametrize("engine,voice", VOICES)
def test_format_and_timing(engine, voice):
    utt = say(COMMA, engine, voice)
    assert set(utt) == {"samples", "sample_rate", "phonemes"}
    x = utt["samples"]
    assert isinstance(x, np.ndarray) and x.dtype == np.float32 and x.ndim == 1 and x.size > 0
    assert np.all(np.isfinite(x)) and np.abs(x).max() <= 1.0 and np.abs(x).max() > 0.05
    assert isinstance(utt["sample_rate"], int) and utt["sample_rate"] >= 8000
    dur = x.size / utt["sample_rate"]
    table = table_segments()
    times = []
    for ev in utt["phonemes"]:
        assert isinstance(ev, tuple) and len(ev) == 3
        ipa, start, stressed = ev
        assert isinstance(ipa, str) and isinstance(start, float) and isinstance(stressed, bool)
        assert ipa == "_" or all(s in table for s in phonemes.split_segments(ipa)), ipa
        assert 0.0 <= start < dur
        times.append(start)
    assert all(b > a for a, b in zip(times, times[1:])), times
    names = [p for p, _, _ in utt["phonemes"]]
    assert sum(p != "_" for p in names) >= 20
    # the comma's pause is an explicit event between speech
    inner = [i for i, p in enumerate(names) if p == "_" and 0 < i < len(names) - 1
             and any(q != "_" for q in names[:i])]
    assert inner, names
    assert all(not (a == "_" and b == "_") for a, b in zip(names, names[1:]))
    assert not any(st for p, _, st in utt["phonemes"] if p == "_")


@pytest.mark.parametrize("engine,voice", VOICES)
def test_bilabials(engine, voice):
    utt = say(BILABIAL, engine, voice)
    lips = [s for p, _, _ in utt["phonemes"] for s in phonemes.split_segments(p) if s in ("m", "b", "p")]
    assert lips == ["m", "m", "b", "p"], utt["phonemes"]


@pytest.mark.parametrize("engine,voice", VOICES)
def test_pauses_are_quiet_and_vowels_loud(engine, voice):
    """The timing is real: the audio inside the pause events is far quieter than inside the
    vowels; the same events shifted by 0.25 s do not separate the two."""
    utt = say(COMMA, engine, voice)
    sp = voices.event_spans(utt)
    pause = [(a, b) for p, a, b in sp if p == "_"]
    vowel = [(a, b) for p, a, b in sp if phonemes.split_segments(p)[0] in VOWELS]
    assert pause and vowel
    quiet, loud = mean_db(utt, pause), mean_db(utt, vowel)
    assert quiet < loud - 20, (quiet, loud)
    dur = len(utt["samples"]) / utt["sample_rate"]
    shifted = lambda iv: [(min(a + 0.25, dur), min(b + 0.25, dur)) for a, b in iv]  # noqa: E731
    assert mean_db(utt, shifted(pause)) > quiet + 10


@pytest.mark.parametrize("engine,voice", VOICES)
def test_rate_and_determinism(engine, voice):
    normal = say(COMMA, engine, voice)
    fast = say(COMMA, engine, voice, rate=1.3)
    d = lambda u: len(u["samples"]) / u["sample_rate"]  # noqa: E731
    assert d(fast) < 0.9 * d(normal), (d(fast), d(normal))
    last = lambda u: [s for p, s, _ in u["phonemes"] if p != "_"][-1]  # noqa: E731
    assert last(fast) < 0.9 * last(normal)
    again = voices.synthesize(COMMA, engine, voice, seed=7)
    assert np.array_equal(again["samples"], normal["samples"]) and again["phonemes"] == normal["phonemes"]


def test_pitch_honoured_where_documented():
    if voices.available("espeak-ng"):
        assert voices.honours_pitch("espeak-ng")
    if voices.available("festival"):
        have = voices.voices("festival")
        if "kal_diphone" in have:
            assert voices.honours_pitch("festival", "kal_diphone")
            low = voices.synthesize("a pie", "festival", "kal_diphone")
            high = voices.synthesize("a pie", "festival", "kal_diphone", pitch=1.3)
            assert not np.array_equal(low["samples"][:1000], high["samples"][:1000])
        if "cmu_us_slt_arctic_hts" in have:
            assert not voices.honours_pitch("festival", "cmu_us_slt_arctic_hts")
    if voices.available("flite"):
        have = voices.voices("flite")
        if "slt" in have:
            assert voices.honours_pitch("flite", "slt")
        if "rms" in have:
            assert not voices.honours_pitch("flite", "rms")
        assert not set(have) & voices.FLITE_LIMITED_DOMAIN


def test_articulation_track_takes_every_engine():
    """The corpus's articulation track accepts each engine's events as they are."""
    from gdpnet import _native as nat

    for engine in voices.ENGINES:
        if not voices.available(engine):
            continue
        voice = ESPEAK_VOICES[0] if engine == "espeak-ng" else None
        utt = say(COMMA, engine, voice)
        dur = len(utt["samples"]) / utt["sample_rate"]
        track = nat.articulation_track(utt["phonemes"], dur, 60.0)
        assert track.shape == (int(round(dur * 60)), 6) and np.all(np.isfinite(track))
        # the mouth is nearly closed in the middle of the comma's pause, open in the vowels
        names = [p for p, _, _ in utt["phonemes"]]
        sp = voices.event_spans(utt)
        a, b = max(((a, b) for p, a, b in sp[1:-1] if p == "_"), key=lambda ab: ab[1] - ab[0])
        mid = int(((a + b) / 2) * 60)
        assert track[mid, 0] < track[:, 0].max() * 0.5, (engine, names)


@pytest.mark.parametrize("engine", list(voices.ENGINES))
def test_synthesize_many_gives_what_synthesize_gives(engine):
    if not voices.available(engine):
        pytest.skip(f"{engine} is not installed (bash scripts/setup.sh installs it)")
    texts = [COMMA, BILABIAL, "The thin fisherman found a thick rope."]
    voice = "en+m3" if engine == "espeak-ng" else voices.voices(engine)[-1]
    for workers in (1, 2):
        many = voices.synthesize_many(texts, engine, voice, rate=1.1, workers=workers)
        assert len(many) == len(texts)
        for text, got in zip(texts, many):
            one = voices.synthesize(text, engine, voice, rate=1.1)
            assert got["sample_rate"] == one["sample_rate"] and got["phonemes"] == one["phonemes"]
            assert np.array_equal(got["samples"], one["samples"])
    assert voices.synthesize_many([], engine, voice) == []
    with pytest.raises(ValueError, match="text 1 is empty"):
        voices.synthesize_many(["hello", " "], engine, voice)
    with pytest.raises(ValueError, match="workers"):
        voices.synthesize_many(["hello"], engine, voice, workers=0)
    with pytest.raises(ValueError, match="list of strings"):
        voices.synthesize_many("hello", engine, voice)


@pytest.mark.parametrize("engine", list(voices.ENGINES))
def test_nothing_to_say(engine):
    if not voices.available(engine):
        pytest.skip(f"{engine} is not installed (bash scripts/setup.sh installs it)")
    with pytest.raises(ValueError, match="nothing to say"):
        voices.synthesize("...", engine)


def median_f0(x, sr, lo=60.0, hi=400.0):
    """Median F0 (Hz) of the loud frames by autocorrelation (40 ms windows every 10 ms)."""
    x = np.asarray(x, np.float64)
    n, hop = int(0.04 * sr), int(0.01 * sr)
    frames = [x[i:i + n] - x[i:i + n].mean() for i in range(0, len(x) - n, hop)]
    energy = np.array([np.mean(f ** 2) for f in frames])
    out = []
    for f, e in zip(frames, energy):
        if e < 0.1 * np.percentile(energy, 90):
            continue
        ac = np.correlate(f, f, "full")[n - 1:]
        a, b = int(sr / hi), int(sr / lo)
        j = a + int(np.argmax(ac[a:b]))
        if ac[0] > 0 and ac[j] > 0.5 * ac[0]:
            out.append(sr / j)
    return float(np.median(out))


@pytest.mark.parametrize("engine,voice", [("espeak-ng", "en"), ("espeak-ng", "en+f2"),
                                          ("festival", "kal_diphone"), ("flite", "slt")])
def test_pitch_scales_f0(engine, voice):
    if not voices.available(engine) or (engine != "espeak-ng" and voice not in voices.voices(engine)):
        pytest.skip(f"{engine} {voice} is not installed (bash scripts/setup.sh installs it)")
    f = {p: median_f0(u["samples"], u["sample_rate"])
         for p in (0.8, 1.0, 1.25) for u in [say(COMMA, engine, voice, pitch=p)]}
    assert 0.72 < f[0.8] / f[1.0] < 0.88, f
    assert 1.15 < f[1.25] / f[1.0] < 1.35, f


@pytest.mark.parametrize("engine", list(voices.ENGINES))
def test_the_lips_close_over_a_stops_silence_with_every_engine(engine):
    """espeak-ng marks /p b/ at the burst, festival and flite at the closure: with
    voices.stops_at_release the close channel is shut over the silence before the burst
    either way, and open again 25 ms after it."""
    from gdpnet import _native as nat

    if not voices.available(engine):
        pytest.skip(f"{engine} is not installed (bash scripts/setup.sh installs it)")
    utt = say("Please pass the apple pie, Bob.", engine, ESPEAK_VOICES[0] if engine == "espeak-ng" else None)
    x, sr = np.asarray(utt["samples"], np.float64), utt["sample_rate"]
    fps = 1000.0
    track = nat.articulation_track(utt["phonemes"], len(x) / sr, fps,
                                   stops_at_release=voices.stops_at_release(engine))
    hop = int(0.005 * sr)
    db = np.array([10 * np.log10(np.mean(x[i:i + 2 * hop] ** 2) + 1e-12) for i in range(0, len(x), hop)])
    quiet = db < np.percentile(db, 95) - 25
    shut, after = [], []
    for ipa, a, b in voices.event_spans(utt):
        if ipa not in ("p", "b"):
            continue
        lo, hi = (a - 0.1, a) if voices.stops_at_release(engine) else (a, b)
        ks = [k for k in range(int(lo / 0.005), min(len(db), int(hi / 0.005) + 1)) if quiet[k]]
        if len(ks) < 3:  # a voiced closure that is not quiet: nothing to measure
            continue
        times = (np.asarray(ks) + 1) * 0.005  # the middle of each 10 ms frame
        shut.append(np.median(track[np.minimum((times * fps).astype(int), len(track) - 1), 4]))
        after.append(track[min(len(track) - 1, int((times.max() + 0.03) * fps)), 4])
    assert len(shut) >= 2, (engine, utt["phonemes"])
    assert np.median(shut) > 0.8 and np.median(after) < 0.3, (engine, shut, after)


@pytest.mark.parametrize("voice", ESPEAK_VOICES)
def test_espeak_voiced_b_is_its_own_closure(voice):
    """espeak-ng's /b/ event starts its voiced closure (a quiet murmur, the burst at the
    next phoneme), unlike its /p/ event, the burst after a silent closure: the quietest
    30 ms around each long /b/ lies inside the phoneme, and the close channel is shut
    there and over the middle of the phoneme."""
    from gdpnet import _native as nat

    if not voices.available("espeak-ng"):
        pytest.skip("espeak-ng is not installed (bash scripts/setup.sh installs it)")
    utt = say("Bob bought a big blue bag for the baby.", "espeak-ng", voice)
    x, sr = np.asarray(utt["samples"], np.float64), utt["sample_rate"]
    track = nat.articulation_track(utt["phonemes"], len(x) / sr, 1000.0, stops_at_release=True)
    hop = int(0.005 * sr)
    db = np.array([10 * np.log10(np.mean(x[i:i + hop] ** 2) + 1e-12) for i in range(0, len(x) - hop, hop)])
    checked = 0
    for ipa, a, b in voices.event_spans(utt):
        if ipa != "b" or b - a < phonemes.SHORT_STOP_S:
            continue
        k = int(a / 0.005)
        starts = range(max(0, k - 16), min(len(db) - 6, k + 11))
        j = min(starts, key=lambda s: db[s:s + 6].mean())  # the quietest 30 ms within -80..+55 ms
        assert a - 0.005 <= j * 0.005 and (j + 6) * 0.005 <= b + 0.01, (voice, a, b, j * 0.005)
        mid = np.arange(int((a + 0.2 * (b - a)) * 1000), int((a + 0.8 * (b - a)) * 1000))
        quiet = np.arange(j * 5, (j + 6) * 5)
        assert np.median(track[np.minimum(quiet, len(track) - 1), 4]) > 0.8, (voice, a, b)
        assert track[np.minimum(mid, len(track) - 1), 4].min() > 0.8, (voice, a, b)
        checked += 1
    assert checked >= 3, (voice, utt["phonemes"])
