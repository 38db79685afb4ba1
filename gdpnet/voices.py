"""Speech synthesisers for the synthetic corpus: espeak-ng, festival and flite, with phone timing.

``synthesize(text, engine, voice)`` returns what ``gdpnet.synthesize`` (espeak-ng) returns,
whatever the engine, so the articulation track and the mouth rig (docs/spec.md §5) take
any of them::

    {'samples': (S,) float32 in [-1, 1], 'sample_rate': int,
     'phonemes': [(ipa, start_s, stressed), ...]}   # sorted by start, times inside the audio

Each ``ipa`` is a name the articulation table knows (``native/src/synth/articulation.cpp``,
listed in ``SEGMENTS``), a diphthong or affricate as one name of two segments ("aɪ", "tʃ"),
and ``"_"`` where the speaker pauses, so that the mouth rests there. A phone lasts until
the next event starts.

Engines (docs/voices.md: voices, licences, speed):

- **espeak-ng** through ``gdpnet._native.synthesize`` (rate 1 = 160 words per minute,
  pitch 1 = espeak-ng's pitch 50, pitch range 50). espeak-ng's pitch setting is not
  proportional to F0: a pitch factor is turned into the setting through the measured
  curve ``ESPEAK_F0_BY_SETTING`` (median F0 relative to setting 50, the same within 0.05
  for the variants en, m3, m7, f2, f4). espeak-ng reports when each phoneme
  starts but not its pauses: at a comma, a full stop or a clause boundary it lengthens
  the phoneme before with silence. Pauses are therefore found in the audio: frame
  energies (20 ms windows every 5 ms) are compared with the loud frames (their 95th
  percentile); a run of quiet frames lasting at least ``max(0.08, 0.1 / rate)`` s is a
  pause and becomes ``("_", run start)``. Quiet is ``QUIET_DB`` (50 dB) below the loud
  frames when the voice's silences are digital silence (the quietest frames, the 2nd
  percentile, lie more than 80 dB down), and ``BREATHY_QUIET_DB`` (30 dB) below for the
  variants that fill silences with breath noise (m2, f2-f5: about 35 dB down, while /θ/
  and /f/ stay within 33 dB). A stop's silent closure (30-40 ms at rate 1, 70 ms at rate
  0.5) is shorter than the bound and stays part of its phoneme. espeak-ng's names are kept
  (length marks such as "ɔː" included: the table drops them); a segment the table lacks
  is mapped by ``IPA_CLOSEST``.
- **festival** (``festival -b`` on a generated Scheme script: one process per call, or
  one per worker for all the texts of ``synthesize_many``): the utterance's Segment
  relation gives every phone's end time, syllable stress (``stressed``: the vowel of a
  stressed syllable) and phone features; its silences ("pau") are the pauses. Diphone
  voices take the rate by dividing their own ``Duration_Stretch`` (kal_diphone's is 1.1)
  by it, and the pitch by scaling the mean and spread of their F0 targets
  (``int_lr_params``); HTS voices (cmu_us_slt_arctic_hts) take the rate as the HTS
  engine's speed (``-r``; the phone times are the HTS model's durations), and their F0
  model takes no pitch setting. A text without phones (only punctuation or symbols, on
  which festival's synthesis crashes) is found before synthesis and refused.
- **flite** (the ``flite`` program: ``-psdur`` prints every phone with its end time): rate
  as ``duration_stretch`` = the voice's own (kal's 1.1, measured once per voice from two
  readings of one sentence) / rate, pitch as ``f0_shift`` (a factor on F0). flite's
  command line reports no stress: every event has ``stressed`` False. The rms voice
  ignores ``f0_shift``; awb_time speaks only clock times and is not offered.

A phone's event starts where the phone starts in the audio: a stop's event is the start of
its closure (espeak-ng's is its release, docs/spec.md §5, gdpnet/phonemes.py).

Pitch is honoured by espeak-ng, festival's diphone voices and flite's voices but rms;
``honours_pitch(engine, voice)`` checks it by synthesising a word at two pitches.

Phone map (festival's radio phone set and flite's cmu_us phones are lower-case ARPAbet;
festival's British voices use mrpa). A name not in the map (festival, flite) goes to the
closest symbol: digits (CMU stress) dropped and the map tried again; then, for festival,
the phone's own features (vowel height, frontness, rounding; consonant type, place,
voicing) pick the nearest entry; otherwise its longest known prefix decides, and "ə" is
the last resort. Nothing raises.

    ARPAbet   IPA    ARPAbet   IPA    ARPAbet    IPA    mrpa   IPA    mrpa    IPA
    aa        ɑ      ih, ix    ɪ      f          f      a      æ      o       ɒ
    ae        æ      iy        i      g          ɡ      aa     ɑ      oi      ɔɪ
    ah        ʌ      ow        oʊ     hh, hv     h      ai     aɪ     oo      ɔ
    ao        ɔ      oy        ɔɪ     jh         dʒ     au     aʊ     ou      əʊ
    aw        aʊ     uh        ʊ      k, l, m    k l m  e      ɛ      u       ʊ
    ax        ə      uw, ux    u      el, em     əl əm  e@     ɛə     u@      ʊə
    axr       ɚ      b         b      n, en      n ən   ei     eɪ     uh      ʌ
    ay        aɪ     ch        tʃ     ng, nx     ŋ      i      ɪ      uu      u
    eh        ɛ      d         d      p, q       p ʔ    i@     ɪə     @       ə
    er        ɚ      dh        ð      r          ɹ      ii     i      @@      ɜ
    ey        eɪ     dx        ɾ      s, sh      s ʃ    h      h      #       _
    pau, h#   _      t, th     t θ    v, w       v w    other mrpa names as ARPAbet
    sil, brth _      y         j      z, zh      z ʒ

Everything here is plain Python (subprocesses for festival and flite); the espeak-ng
engine needs the developer build of the native module.
"""
from __future__ import annotations

import functools
import glob
import math
import os
import re
import shutil
import subprocess
import tempfile
import wave
from typing import Optional, Sequence

import numpy as np

from .phonemes import split_segments

#: The engines ``synthesize`` drives, in the order docs/voices.md lists them.
ENGINES = ("espeak-ng", "festival", "flite")

#: The voice each engine speaks with when none is given (the engine's own default).
DEFAULT_VOICES = {"espeak-ng": "en", "festival": "kal_diphone", "flite": "kal"}

#: Accepted ``rate`` and ``pitch`` factors (espeak-ng: 80-320 words per minute, pitch
#: settings 0-100, which span F0 factors 0.70-1.65).
RATE_RANGE = (0.5, 2.0)
PITCH_RANGE = (0.7, 1.6)

#: espeak-ng's neutral settings: rate 1 and pitch 1 of ``synthesize``.
ESPEAK_WPM, ESPEAK_PITCH, ESPEAK_PITCH_RANGE = 160, 50, 50

#: espeak-ng's median F0 at each pitch setting, relative to setting 50 (measured on one
#: sentence, mean over the variants en, m3, m7, f2, f4).
ESPEAK_F0_BY_SETTING = ((0, 0.70), (10, 0.74), (20, 0.79), (30, 0.85), (40, 0.91), (50, 1.0),
                        (60, 1.10), (70, 1.21), (80, 1.34), (90, 1.49), (100, 1.65))

#: Pause detection in espeak-ng's audio: frames this far (dB) below the loud frames are
#: quiet (BREATHY_QUIET_DB when the quietest frames are not FLOOR_DB below, i.e. the
#: voice breathes into its silences); a quiet run lasting ``max(PAUSE_MIN_S,
#: PAUSE_S_AT_RATE_1 / rate)`` is a pause.
QUIET_DB, BREATHY_QUIET_DB, FLOOR_DB = 50.0, 30.0, 80.0
PAUSE_MIN_S, PAUSE_S_AT_RATE_1 = 0.08, 0.1

#: flite voices that speak only a limited domain (clock times), left out of ``voices``.
FLITE_LIMITED_DOMAIN = frozenset({"awb_time"})

#: The segments of the articulation table (native/src/synth/articulation.cpp); "_" is a pause.
SEGMENTS = frozenset({
    "a", "ɑ", "æ", "ɐ", "ʌ", "ɒ", "ɔ", "o", "ɛ", "e", "ə", "ɜ", "ɚ", "ɝ", "i", "ɪ", "u", "ʊ",
    "y", "ø", "œ", "ɨ", "p", "b", "m", "f", "v", "w", "ʍ", "ɹ", "r", "ʃ", "ʒ", "tʃ", "dʒ",
    "θ", "ð", "t", "d", "n", "l", "s", "z", "ɾ", "j", "k", "g", "ɡ", "ŋ", "x", "ç", "h", "ʔ",
    "ʁ", "ʀ", "ɲ", "ʎ", "β", "ɣ", "ɥ", "ʝ", "χ", "_",
})

PAUSE = "_"

#: Lower-case ARPAbet (festival's radio phone set, flite's cmu_us phones) to IPA.
ARPABET = {
    "aa": "ɑ", "ae": "æ", "ah": "ʌ", "ao": "ɔ", "aw": "aʊ", "ax": "ə", "axr": "ɚ", "ay": "aɪ",
    "eh": "ɛ", "er": "ɚ", "ey": "eɪ", "ih": "ɪ", "ix": "ɪ", "iy": "i", "ow": "oʊ", "oy": "ɔɪ",
    "uh": "ʊ", "uw": "u", "ux": "u",
    "b": "b", "ch": "tʃ", "d": "d", "dh": "ð", "dx": "ɾ", "f": "f", "g": "ɡ", "hh": "h", "hv": "h",
    "jh": "dʒ", "k": "k", "l": "l", "el": "əl", "m": "m", "em": "əm", "n": "n", "en": "ən",
    "ng": "ŋ", "nx": "ŋ", "p": "p", "q": "ʔ", "r": "ɹ", "s": "s", "sh": "ʃ", "t": "t", "th": "θ",
    "v": "v", "w": "w", "y": "j", "z": "z", "zh": "ʒ",
    "pau": PAUSE, "h#": PAUSE, "sil": PAUSE, "brth": PAUSE,
}

#: festival's mrpa phone set (British English voices) to IPA; names it lacks go to ARPABET.
MRPA = {
    "a": "æ", "aa": "ɑ", "ai": "aɪ", "au": "aʊ", "e": "ɛ", "e@": "ɛə", "ei": "eɪ", "i": "ɪ",
    "i@": "ɪə", "ii": "i", "o": "ɒ", "oi": "ɔɪ", "oo": "ɔ", "ou": "əʊ", "u": "ʊ", "u@": "ʊə",
    "uh": "ʌ", "uu": "u", "@": "ə", "@@": "ɜ", "h": "h", "#": PAUSE,
}

#: IPA segments outside the articulation table, to the closest one in it (espeak-ng's names).
IPA_CLOSEST = {
    "ᵻ": "ɪ", "ɘ": "ə", "ɵ": "ə", "ɞ": "ɜ", "ɤ": "o", "ɯ": "u", "ʉ": "u", "ɶ": "a", "ä": "a",
    "ʏ": "y", "ɫ": "l", "ɬ": "l", "ɮ": "l", "ɭ": "l", "ɺ": "l", "ʟ": "l", "ʋ": "v", "ⱱ": "v",
    "ɱ": "m", "ɳ": "n", "ɴ": "ŋ", "ɖ": "d", "ʈ": "t", "c": "k", "ɟ": "ɡ", "q": "k", "ɢ": "ɡ",
    "ɕ": "ʃ", "ʑ": "ʒ", "ʂ": "ʃ", "ʐ": "ʒ", "ɧ": "ʃ", "ɸ": "f", "ħ": "h", "ʕ": "h", "ɦ": "h",
    "ʜ": "h", "ɰ": "w", "ɽ": "ɾ", "ɻ": "ɹ", "ʙ": "b",
}

class EngineUnavailable(RuntimeError):
    """The engine is not installed here (scripts/setup.sh installs all three)."""


# --- the phone map ------------------------------------------------------------------------------

def closest_ipa(ipa: str) -> str:
    """An IPA name whose segments the articulation table knows: ``ipa`` itself when it
    does (length marks kept), otherwise each unknown segment by ``IPA_CLOSEST`` ("ə" for
    one it lacks too), marks dropped."""
    segs = split_segments(ipa)
    if segs and all(s in SEGMENTS for s in segs):
        return ipa
    mapped = [s if s in SEGMENTS else IPA_CLOSEST.get(s, "ə") for s in segs]
    return "".join(mapped) or "ə"


# Nearest vowel by (height 1-3, frontness 1-3, rounded) and consonant by (type, place, voiced)
# for festival's phone features (ph_vheight, ph_vfront, ph_vrnd; ph_ctype, ph_cplace, ph_cvox).
_VOWELS = {(1, 1, False): "i", (1, 1, True): "y", (1, 2, False): "ɨ", (1, 2, True): "ʊ",
           (1, 3, False): "u", (1, 3, True): "u", (2, 1, False): "e", (2, 1, True): "ø",
           (2, 2, False): "ə", (2, 2, True): "ɜ", (2, 3, False): "ʌ", (2, 3, True): "o",
           (3, 1, False): "æ", (3, 1, True): "œ", (3, 2, False): "a", (3, 2, True): "ɒ",
           (3, 3, False): "ɑ", (3, 3, True): "ɒ"}
_PLACE_TYPE = {
    ("l", "s"): ("p", "b"), ("l", "n"): ("m", "m"), ("l", "f"): ("f", "v"), ("l", "r"): ("w", "w"),
    ("b", "f"): ("f", "v"), ("b", "s"): ("p", "b"), ("d", "f"): ("θ", "ð"), ("d", "s"): ("t", "d"),
    ("a", "s"): ("t", "d"), ("a", "n"): ("n", "n"), ("a", "f"): ("s", "z"), ("a", "l"): ("l", "l"),
    ("a", "r"): ("ɹ", "ɹ"), ("a", "a"): ("tʃ", "dʒ"), ("p", "f"): ("ʃ", "ʒ"), ("p", "a"): ("tʃ", "dʒ"),
    ("p", "r"): ("j", "j"), ("p", "s"): ("k", "ɡ"), ("p", "n"): ("ɲ", "ɲ"), ("v", "s"): ("k", "ɡ"),
    ("v", "n"): ("ŋ", "ŋ"), ("v", "f"): ("x", "ɣ"), ("g", "f"): ("h", "h"), ("g", "s"): ("ʔ", "ʔ"),
}
_PLACE_DEFAULT = {"l": "b", "b": "f", "d": "θ", "a": "t", "p": "ʃ", "v": "k", "g": "h"}


def _from_features(feats: dict) -> Optional[str]:
    """The nearest table symbol for festival's phone features, or None when they say nothing."""
    def level(key):  # 1-3, 2 (mid) when the feature is missing
        try:
            v = int(float(feats.get(key, "0")))
        except ValueError:
            v = 0
        return min(max(v, 1), 3) if v else 2
    if feats.get("ph_vc") == "+":
        return _VOWELS[(level("ph_vheight"), level("ph_vfront"), feats.get("ph_vrnd") == "+")]
    place, ctype = feats.get("ph_cplace", "0"), feats.get("ph_ctype", "0")
    if place in _PLACE_DEFAULT:
        pair = _PLACE_TYPE.get((place, ctype))
        if pair is None:
            return _PLACE_DEFAULT[place]
        return pair[1] if feats.get("ph_cvox") == "+" else pair[0]
    return None


def phone_to_ipa(phone: str, phoneset: str = "radio", features: Optional[dict] = None) -> str:
    """The IPA name (a key of the articulation table, or a pair of them) of an engine's
    phone: ``phoneset`` "mrpa" reads festival's British phone set, anything else lower-case
    ARPAbet (festival's radio, flite's cmu_us). Unknown names go to the closest symbol
    (the module's rules; ``features``: festival's ph_* features of the phone). Never raises."""
    name = str(phone).strip().lower()
    tables = (MRPA, ARPABET) if phoneset == "mrpa" else (ARPABET,)
    for key in (name, re.sub(r"[0-9]+$", "", name)):
        for t in tables:
            if key in t:
                return t[key]
    if features:
        guess = _from_features(features)
        if guess is not None:
            return guess
    base = re.sub(r"[^a-z@#]", "", name)
    if not base:
        return PAUSE if name in ("", "-", "_") else "ə"
    for k in range(len(base), 0, -1):  # the longest known prefix
        for t in tables:
            if base[:k] in t:
                return t[base[:k]]
    return "ə"


# --- engines: availability and voices ------------------------------------------------------------

def _check_engine(engine) -> str:
    if not isinstance(engine, str) or engine not in ENGINES:
        raise ValueError(f"unknown speech engine {engine!r}; the engines are {', '.join(ENGINES)}")
    return engine


@functools.lru_cache(maxsize=None)
def _espeak_works() -> bool:
    try:
        from . import _native as nat
        nat.synthesize("a")
        return True
    except (ImportError, AttributeError, RuntimeError, ValueError):
        return False


def available(engine: str) -> bool:
    """Whether ``engine`` (one of ENGINES; ValueError for another) can speak here."""
    _check_engine(engine)
    if engine == "espeak-ng":
        return _espeak_works()
    return shutil.which(engine) is not None and bool(voices(engine))


def _espeak_data() -> Optional[str]:
    roots = [os.environ.get("ESPEAK_DATA_PATH", "")]
    roots += sorted(glob.glob("/usr/lib/*/espeak-ng-data")) + ["/usr/lib/espeak-ng-data",
                                                                "/usr/share/espeak-ng-data",
                                                                "/usr/local/share/espeak-ng-data"]
    for r in roots:
        if r and os.path.isdir(os.path.join(r, "espeak-ng-data", "lang")):
            return os.path.join(r, "espeak-ng-data")
        if r and os.path.isdir(os.path.join(r, "lang")):
            return r
    return None


@functools.lru_cache(maxsize=None)
def _espeak_languages_variants() -> tuple[tuple[str, ...], tuple[str, ...]]:
    """espeak-ng's language files and voice variants, or two empty tuples when its data
    folder is not found (then espeak-ng itself judges a voice name)."""
    data = _espeak_data()
    if data is None:
        return (), ()
    langs = sorted({os.path.basename(p) for p in glob.glob(os.path.join(data, "lang", "**", "*"), recursive=True)
                    if os.path.isfile(p)}, key=str.lower)
    variants = sorted(os.path.basename(p) for p in glob.glob(os.path.join(data, "voices", "!v", "*"))
                      if os.path.isfile(p) and " " not in os.path.basename(p))
    return tuple(langs), tuple(variants)


def _run(cmd: Sequence[str], timeout: float, what: str) -> subprocess.CompletedProcess:
    try:
        return subprocess.run(list(cmd), capture_output=True, timeout=timeout, check=False,
                              stdin=subprocess.DEVNULL)
    except FileNotFoundError:
        raise EngineUnavailable(f"{what}: {cmd[0]} is not installed (bash scripts/setup.sh installs it)") from None
    except subprocess.TimeoutExpired:
        raise RuntimeError(f"{what}: {cmd[0]} did not finish within {timeout:.0f} s") from None


@functools.lru_cache(maxsize=None)
def _festival_voices() -> tuple[str, ...]:
    if shutil.which("festival") is None:
        return ()
    r = _run(["festival", "-b", "(format t \"GDPNET-VOICES %l\\n\" (voice.list))"], 60, "festival voices")
    for line in r.stdout.decode("utf-8", "replace").splitlines():
        if line.startswith("GDPNET-VOICES"):
            return tuple(sorted(re.findall(r"[A-Za-z0-9_]+", line[len("GDPNET-VOICES"):])))
    return ()


@functools.lru_cache(maxsize=None)
def _flite_voices() -> tuple[str, ...]:
    if shutil.which("flite") is None:
        return ()
    r = _run(["flite", "-lv"], 30, "flite voices")
    text = r.stdout.decode("utf-8", "replace")
    if "Voices available:" not in text:
        return ()
    names = text.split("Voices available:", 1)[1].split()
    return tuple(v for v in names if v not in FLITE_LIMITED_DOMAIN)


def voices(engine: str) -> list[str]:
    """The installed voices of ``engine`` (empty when it is not installed).

    espeak-ng: its languages ("en", "en-US", "de", ...) and then "en+VARIANT" for each
    voice variant (m1..m7, f1..f5, ...); ``synthesize`` takes any LANGUAGE+VARIANT of
    these. festival: its voice names (kal_diphone, ...). flite: its voices (kal, slt, ...)."""
    _check_engine(engine)
    if engine == "festival":
        return list(_festival_voices())
    if engine == "flite":
        return list(_flite_voices())
    if not _espeak_works():
        return []
    langs, variants = _espeak_languages_variants()
    return list(langs or ("en",)) + [f"en+{v}" for v in variants]


def _resolve_voice(engine: str, voice) -> str:
    if voice is None:
        voice = DEFAULT_VOICES[engine]
        if engine != "espeak-ng":
            have = voices(engine)
            if voice not in have and have:
                voice = have[0]
    if not isinstance(voice, str) or not voice.strip():
        raise ValueError(f"{engine}: the voice must be a non-empty name, not {voice!r}")
    voice = voice.strip()
    if engine == "espeak-ng":
        _langs, variants = _espeak_languages_variants()
        lang, _, variant = voice.partition("+")  # espeak-ng itself judges the language
        if not lang:
            raise ValueError(f"espeak-ng: the voice {voice!r} names no language (LANGUAGE or LANGUAGE+VARIANT)")
        if variant and variants and variant not in variants:
            raise ValueError(f"espeak-ng has no voice variant {variant!r} (voice {voice!r}); "
                             f"variants: {', '.join(variants)}")
        return voice
    have = voices(engine)
    if voice not in have:
        hint = (f"installed: {', '.join(have)}" if have else
                f"none is installed (bash scripts/setup.sh installs {engine} and its voices)")
        raise ValueError(f"{engine} has no voice {voice!r}; {hint}")
    return voice


# --- shared post-processing ----------------------------------------------------------------------

def _read_wav(path: str, what: str) -> tuple[np.ndarray, int]:
    try:
        with wave.open(path, "rb") as w:
            width, channels, rate = w.getsampwidth(), w.getnchannels(), w.getframerate()
            raw = w.readframes(w.getnframes())
    except (FileNotFoundError, EOFError, wave.Error) as exc:
        raise RuntimeError(f"{what}: no readable audio came back ({exc})") from None
    if width != 2:
        raise RuntimeError(f"{what}: expected 16-bit audio, got {8 * width}-bit")
    x = np.frombuffer(raw, "<i2").astype(np.float32) / 32768.0
    if channels > 1:
        x = x.reshape(-1, channels).mean(1).astype(np.float32)
    return np.ascontiguousarray(x), int(rate)


def _tidy(events: list[tuple[str, float, bool]], duration: float) -> list[tuple[str, float, bool]]:
    """Sorted events inside [0, duration): one "_" for consecutive pauses, none of zero length."""
    events = sorted(((p, float(min(max(s, 0.0), duration)), bool(st)) for p, s, st in events),
                    key=lambda e: e[1])
    out: list[tuple[str, float, bool]] = []
    for p, s, st in events:
        if s >= duration:
            continue
        if out and s <= out[-1][1]:  # two events at one time: a phone wins over a pause,
            if p == PAUSE and out[-1][0] != PAUSE:  # else the later one (the earlier has no length)
                continue
            out.pop()
        if out and p == PAUSE and out[-1][0] == PAUSE:
            continue
        out.append((p, s, st))
    return out


def _segments_to_events(segs: list[tuple[str, float, bool]], duration: float) -> list[tuple[str, float, bool]]:
    """(ipa, end_s, stressed) phones in order to (ipa, start_s, stressed) events."""
    events, start = [], 0.0
    for ipa, end, st in segs:
        if end > start:
            events.append((ipa, start, st and ipa != PAUSE))
            start = end
    return _tidy(events, duration)


def _quiet_runs(x: np.ndarray, rate: int, min_s: float) -> list[tuple[float, float]]:
    """(start_s, end_s) of the quiet runs lasting at least ``min_s`` (module docstring:
    20 ms windows every 5 ms against their 95th percentile, QUIET_DB or BREATHY_QUIET_DB)."""
    hop, win = max(1, int(round(0.005 * rate))), max(2, int(round(0.02 * rate)))
    if len(x) < win:
        return []
    p = np.pad(np.asarray(x, np.float64), (win // 2, win // 2))
    c = np.concatenate([[0.0], np.cumsum(p * p)])
    starts = np.arange(0, len(p) - win + 1, hop)
    db = 10 * np.log10(np.maximum(c[starts + win] - c[starts], 0.0) / win + 1e-12)  # frame k at k * hop
    loud = np.percentile(db, 95)
    digital = np.percentile(db, 2) < loud - FLOOR_DB
    quiet = db < loud - (QUIET_DB if digital else BREATHY_QUIET_DB)
    edges = np.flatnonzero(np.diff(np.concatenate([[0], quiet.astype(np.int8), [0]])))
    runs = []
    for a, b in zip(edges[::2], edges[1::2]):
        t0, t1 = a * hop / rate, min(len(x), b * hop) / rate
        if t1 - t0 >= min_s:
            runs.append((t0, t1))
    return runs


def _espeak_pauses(events: list[tuple[str, float, bool]], x: np.ndarray, rate: int,
                   speed: float) -> list[tuple[str, float, bool]]:
    """espeak-ng's events with a "_" where the audio is silent for a pause (module docstring)."""
    if not events:
        return events
    min_s = max(PAUSE_MIN_S, PAUSE_S_AT_RATE_1 / speed)
    out = list(events)
    first = events[0][1]
    for t0, _t1 in _quiet_runs(x, rate, min_s):
        if t0 > first:  # silence before the first phoneme is not a pause inside the utterance
            out.append((PAUSE, t0, False))
    return _tidy(out, len(x) / rate)


# --- the engines ---------------------------------------------------------------------------------

def _espeak_pitch_setting(pitch: float) -> int:
    """espeak-ng's pitch setting (0-100) whose F0 is ``pitch`` times setting 50's."""
    settings, factors = zip(*ESPEAK_F0_BY_SETTING)
    return int(round(float(np.interp(pitch, factors, settings))))


def _synth_espeak(text: str, voice: str, rate: float, pitch: float) -> dict:
    from . import _native as nat

    lang, _, variant = voice.partition("+")
    try:
        utt = nat.synthesize(text, lang, variant, int(round(ESPEAK_WPM * rate)),
                             _espeak_pitch_setting(pitch), ESPEAK_PITCH_RANGE)
    except RuntimeError as exc:
        if "no speech synthesiser" in str(exc):
            raise EngineUnavailable(str(exc)) from exc
        raise
    x = np.clip(np.asarray(utt["samples"], np.float32), -1.0, 1.0)
    sr = int(utt["sample_rate"])
    events = [(closest_ipa(p), float(s), bool(st)) for p, s, st in utt["phonemes"]]
    return {"samples": x, "sample_rate": sr, "phonemes": _espeak_pauses(events, x, sr, rate)}


def _scheme_string(s: str) -> str:
    return '"' + s.replace("\\", "\\\\").replace('"', '\\"') + '"'


_FEATS = ("ph_vc", "ph_vheight", "ph_vfront", "ph_vrnd", "ph_ctype", "ph_cplace", "ph_cvox")

# The Scheme script festival runs: voice, rate (the voice's own Duration_Stretch or HTS
# speed scaled), pitch (the voice's F0 target mean and spread scaled), the phone set's name,
# then per text the synthesis, its wave, and one line per phone (name, end time, syllable
# stress, phone features). A text without phones (only punctuation or symbols, which makes
# festival's synthesis crash) is reported empty instead of synthesised.
_FESTIVAL_HEAD = """(voice_{voice})
(set! gdpnet-hts (string-equal (Parameter.get 'Synth_Method) "HTS"))
(set! gdpnet-stretch (Parameter.get 'Duration_Stretch))
(if (or (not gdpnet-stretch) (equal? gdpnet-stretch 0)) (set! gdpnet-stretch 1.0))
(if {scale_rate} (Parameter.set 'Duration_Stretch (/ gdpnet-stretch {rate})))
(if (and gdpnet-hts {scale_rate})
    (let ((speed (assoc_string "-r" hts_engine_params)))
      (set! hts_engine_params (cons (list "-r" (* {rate} (if speed (cadr speed) 1.0))) hts_engine_params))))
(set! gdpnet-pitch (and (not gdpnet-hts) (symbol-bound? 'int_lr_params) int_lr_params
                        (assoc 'target_f0_mean int_lr_params)
                        (eq? (Parameter.get 'Int_Target_Method) Int_Targets_LR)))
(if (and gdpnet-pitch {scale_pitch})
    (set! int_lr_params
          (mapcar (lambda (p) (if (or (eq? (car p) 'target_f0_mean) (eq? (car p) 'target_f0_std))
                                  (list (car p) (* {pitch} (cadr p))) p))
                  int_lr_params)))
(format t "GDPNET-PHONESET %s\\n" (cadr (assoc 'name (PhoneSet.description '(name)))))
(format t "GDPNET-PITCH %s\\n" (if gdpnet-pitch "1" "0"))
(define (gdpnet-phones text)
  (let ((utt (eval (list 'Utterance 'Text text))))
    (Initialize utt) (Text utt) (Token_POS utt) (Token utt) (POS utt) (Phrasify utt) (Word utt)
    (utt.relation.items utt 'Segment)))
(define (gdpnet-say text wav index)
  (format t "GDPNET-UTT %d\\n" index)
  (if (gdpnet-phones text)
      (let ((utt (utt.synth (eval (list 'Utterance 'Text text)))))
        (utt.save.wave utt wav 'riff)
        (mapcar (lambda (s)
                  (format t "GDPNET-SEG %s %f %s {feat_fmt}\\n" (item.name s) (item.feat s "end")
                          (item.feat s "R:SylStructure.parent.stress") {feat_args}))
                (utt.relation.items utt 'Segment)))
      (format t "GDPNET-EMPTY %d\\n" index))
  t)
"""


def _festival(texts: Sequence[str], voice: str, rate: float, pitch: float) -> tuple[list[dict], bool]:
    """Speaks every text in one festival process; the utterances and whether pitch applied."""
    what = f"festival ({voice})"
    with tempfile.TemporaryDirectory(prefix="gdpnet-festival-") as tmp:
        wavs = [os.path.join(tmp, f"{k}.wav") for k in range(len(texts))]
        script = os.path.join(tmp, "say.scm")
        with open(script, "w", encoding="utf-8") as f:
            f.write(_FESTIVAL_HEAD.format(
                voice=voice, rate=repr(float(rate)), pitch=repr(float(pitch)),
                scale_rate="t" if rate != 1.0 else "nil", scale_pitch="t" if pitch != 1.0 else "nil",
                feat_fmt=" ".join(["%s"] * len(_FEATS)),
                feat_args=" ".join(f'(item.feat s "{k}")' for k in _FEATS)))
            for k, (text, wav) in enumerate(zip(texts, wavs)):
                f.write(f"(gdpnet-say {_scheme_string(' '.join(text.split()))} {_scheme_string(wav)} {k})\n")
        r = _run(["festival", "-b", script], 60 + 0.2 * sum(len(t) for t in texts), what)
        out = r.stdout.decode("utf-8", "replace")
        if r.returncode != 0 or f"GDPNET-UTT {len(texts) - 1}" not in out:
            err = (r.stderr.decode("utf-8", "replace") + out).strip().splitlines()[-3:]
            raise RuntimeError(f"{what} failed (exit {r.returncode}): {' | '.join(err)}")
        empty = {int(line.split()[1]) for line in out.splitlines()
                 if line.startswith("GDPNET-EMPTY ") and line.split()[1].isdigit()}
        audio = [(np.zeros(0, np.float32), 16000) if k in empty else _read_wav(w, what)
                 for k, w in enumerate(wavs)]
    phoneset, honoured, segs = "radio", False, [[] for _ in texts]
    k = -1
    for line in out.splitlines():
        parts = line.split()
        if not parts:
            continue
        if parts[0] == "GDPNET-PHONESET" and len(parts) > 1:
            phoneset = parts[1]
        elif parts[0] == "GDPNET-PITCH":
            honoured = parts[-1] == "1"
        elif parts[0] == "GDPNET-UTT" and len(parts) == 2:
            k = int(parts[1])
        elif parts[0] == "GDPNET-SEG" and len(parts) == 4 + len(_FEATS) and 0 <= k < len(texts):
            name, end, stress = parts[1], float(parts[2]), parts[3]
            feats = dict(zip(_FEATS, parts[4:]))
            stressed = feats["ph_vc"] == "+" and stress not in ("0", "")
            segs[k].append((phone_to_ipa(name, phoneset, feats), end, stressed))
    return [{"samples": x, "sample_rate": sr, "phonemes": _segments_to_events(sg, len(x) / sr)}
            for (x, sr), sg in zip(audio, segs)], honoured


def _synth_festival(text: str, voice: str, rate: float, pitch: float) -> dict:
    return _festival([text], voice, rate, pitch)[0][0]


def _flite_run(text: str, voice: str, settings: Sequence[str]) -> tuple[np.ndarray, int, list]:
    """flite's audio, rate and (phone, end_s) list for ``text`` with ``--setf`` ``settings``."""
    what = f"flite ({voice})"
    with tempfile.TemporaryDirectory(prefix="gdpnet-flite-") as tmp:
        wav = os.path.join(tmp, "out.wav")
        cmd = ["flite", "-voice", voice]
        for setting in settings:
            cmd += ["--setf", setting]
        cmd += ["-psdur", "-o", wav, "-t", " ".join(text.split())]
        r = _run(cmd, 60 + 0.2 * len(text), what)
        if r.returncode != 0:
            err = r.stderr.decode("utf-8", "replace").strip().splitlines()[-3:]
            raise RuntimeError(f"{what} failed (exit {r.returncode}): {' | '.join(err)}")
        x, sr = _read_wav(wav, what)
    phones = []
    for tok in r.stdout.decode("utf-8", "replace").split():
        name, sep, end = tok.rpartition(":")
        try:
            if sep:
                phones.append((name, float(end)))
        except ValueError:
            continue
    return x, sr, phones


_FLITE_PROBE = "The quick brown fox jumps over the lazy dog."


@functools.lru_cache(maxsize=None)
def _flite_own_stretch(voice: str) -> float:
    """The voice's own duration_stretch (kal's is 1.1): its phones' length over their
    length at duration_stretch 1, which flite's command line cannot report directly."""
    own = _flite_run(_FLITE_PROBE, voice, [])[2]
    plain = _flite_run(_FLITE_PROBE, voice, ["duration_stretch=1"])[2]
    if not own or not plain or plain[-1][1] <= 0:
        return 1.0
    return round(own[-1][1] / plain[-1][1], 3)


def _synth_flite(text: str, voice: str, rate: float, pitch: float) -> dict:
    settings = []
    if rate != 1.0:  # the voice's own stretch, divided by the rate
        settings.append(f"duration_stretch={_flite_own_stretch(voice) / rate!r}")
    if pitch != 1.0:
        settings.append(f"f0_shift={float(pitch)!r}")
    x, sr, phones = _flite_run(text, voice, settings)
    segs = [(phone_to_ipa(name, "cmu_us"), end, False) for name, end in phones]
    return {"samples": x, "sample_rate": sr, "phonemes": _segments_to_events(segs, len(x) / sr)}


_SYNTH = {"espeak-ng": _synth_espeak, "festival": _synth_festival, "flite": _synth_flite}


def _factor(value, name: str, bounds: tuple[float, float]) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ValueError(f"{name} must be a number, not {value!r}")
    v = float(value)
    if not math.isfinite(v) or not bounds[0] <= v <= bounds[1]:
        raise ValueError(f"{name} must be in {bounds[0]}..{bounds[1]} (1 = the voice's default), got {value!r}")
    return v


def _check_text(text, where: str = "the text") -> str:
    if not isinstance(text, str):
        raise ValueError(f"{where} must be a string, not {type(text).__name__}")
    if not text.strip():
        raise ValueError(f"{where} is empty: there is nothing to say")
    if "\x00" in text:
        raise ValueError(f"{where} contains a NUL character")
    return text


def _prepare(engine, voice, rate, pitch, seed) -> tuple[str, str, float, float]:
    """Checks the arguments shared by synthesize and synthesize_many; (engine, voice, rate, pitch)."""
    _check_engine(engine)
    rate = _factor(rate, "rate", RATE_RANGE)
    pitch = _factor(pitch, "pitch", PITCH_RANGE)
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer))):
        raise ValueError(f"seed must be None or an integer, not {seed!r}")
    if not available(engine):
        raise EngineUnavailable(
            f"{engine} is not installed here" + (" (this build of gdpnet has no espeak-ng)"
                                                  if engine == "espeak-ng" else "")
            + "; bash scripts/setup.sh installs espeak-ng, festival and flite with their voices")
    return engine, _resolve_voice(engine, voice), rate, pitch


def _said(utt: dict, engine: str, voice: str, text: str) -> dict:
    if utt["samples"].size == 0 or not any(p != PAUSE for p, _, _ in utt["phonemes"]):
        raise ValueError(f"{engine} ({voice}) found nothing to say in {text!r}")
    return utt


def synthesize(text: str, engine: str = "espeak-ng", voice: Optional[str] = None, *, rate: float = 1.0,
               pitch: float = 1.0, seed: Optional[int] = None) -> dict:
    """Speaks ``text`` with ``engine``'s ``voice`` (None: ``DEFAULT_VOICES``) and returns
    {'samples': (S,) float32 in [-1, 1], 'sample_rate': int, 'phonemes': [(ipa, start_s,
    stressed), ...]}, the events sorted by time inside the audio, with ("_", start_s, False)
    where the speaker pauses (module docstring).

    ``rate`` scales the speaking rate (1: the voice's default, 1.2: 20 % faster; all
    engines). ``pitch`` scales the mean F0 where the engine allows it: espeak-ng, festival's
    diphone voices (kal_diphone, ked_diphone) and flite's voices except rms honour it;
    festival's HTS voices and flite's rms speak at their own pitch (``honours_pitch``).
    ``seed``: None or an integer, for a uniform call; the three engines are deterministic,
    so the same arguments give the same samples whatever it is.

    ValueError for an unknown engine or voice, an empty text, a rate or pitch out of
    RATE_RANGE / PITCH_RANGE, or a text the engine finds nothing to say in;
    EngineUnavailable when the engine is not installed."""
    _check_engine(engine)
    _check_text(text)
    engine, voice, rate, pitch = _prepare(engine, voice, rate, pitch, seed)
    return _said(_SYNTH[engine](text, voice, rate, pitch), engine, voice, text)


def synthesize_many(texts: Sequence[str], engine: str = "espeak-ng", voice: Optional[str] = None, *,
                    rate: float = 1.0, pitch: float = 1.0, seed: Optional[int] = None,
                    workers: int = 1) -> list[dict]:
    """``synthesize`` of every text with one voice, rate and pitch, in order; the same
    results, faster: festival speaks them in ``workers`` processes that load the voice
    once each (its start-up, about 0.2 s, is most of a diphone voice's time), flite in
    ``workers`` threads (each call is its own process); espeak-ng one after the other
    (the native module speaks one utterance at a time). A batch festival fails on is
    spoken again text by text, so that the error names the text."""
    if isinstance(texts, str) or not isinstance(texts, Sequence):
        raise ValueError("texts must be a list of strings")
    for k, t in enumerate(texts):
        _check_text(t, f"text {k}")
    if isinstance(workers, bool) or not isinstance(workers, (int, np.integer)) or workers < 1:
        raise ValueError(f"workers must be a positive integer, not {workers!r}")
    engine, voice, rate, pitch = _prepare(engine, voice, rate, pitch, seed)
    if not texts:
        return []
    from concurrent.futures import ThreadPoolExecutor

    if engine == "festival":
        n = min(int(workers), len(texts))
        chunks = [list(range(len(texts)))[k::n] for k in range(n)]

        def run(idx):
            try:
                return _festival([texts[i] for i in idx], voice, rate, pitch)[0]
            except RuntimeError:  # find the text it fails on
                return [_synth_festival(texts[i], voice, rate, pitch) for i in idx]

        with ThreadPoolExecutor(n) as pool:
            parts = list(pool.map(run, chunks))
        out: list = [None] * len(texts)
        for idx, utts in zip(chunks, parts):
            for i, u in zip(idx, utts):
                out[i] = u
    elif engine == "flite":
        with ThreadPoolExecutor(int(workers)) as pool:
            out = list(pool.map(lambda t: _synth_flite(t, voice, rate, pitch), texts))
    else:  # the native module synthesises one utterance at a time (in a forked child)
        out = [_synth_espeak(t, voice, rate, pitch) for t in texts]
    return [_said(u, engine, voice, t) for u, t in zip(out, texts)]


@functools.lru_cache(maxsize=None)
def _honours(engine: str, voice: str) -> bool:
    if engine == "espeak-ng":
        return True
    if engine == "festival":
        return _festival(["a"], voice, 1.0, 1.25)[1]
    a = _synth_flite("a", voice, 1.0, 1.0)["samples"]
    b = _synth_flite("a", voice, 1.0, 1.25)["samples"]
    return a.shape != b.shape or not np.array_equal(a, b)


def honours_pitch(engine: str, voice: Optional[str] = None) -> bool:
    """Whether ``synthesize``'s ``pitch`` changes this voice's F0: espeak-ng always;
    festival when the voice takes linear-regression F0 targets (its diphone voices);
    flite when a pitch of 1.25 changes the audio of a short word (not rms)."""
    _check_engine(engine)
    if not available(engine):
        raise EngineUnavailable(f"{engine} is not installed here (bash scripts/setup.sh installs it)")
    return _honours(engine, _resolve_voice(engine, voice))


def stops_at_release(engine: str) -> bool:
    """Whether ``engine``'s /p b/ events mark the stop's release (espeak-ng: the silent
    closure lies at the end of the phoneme before) rather than the start of its closure
    (festival, flite): the ``stops_at_release`` argument of gdpnet.articulation_track."""
    return _check_engine(engine) == "espeak-ng"


def event_spans(utt: dict) -> list[tuple[str, float, float]]:
    """(ipa, start, end) of every phoneme event of an utterance: an event lasts until the
    next one starts, the last one until the audio ends."""
    ph, dur = utt["phonemes"], len(utt["samples"]) / utt["sample_rate"]
    return [(p[0], p[1], ph[i + 1][1] if i + 1 < len(ph) else dur) for i, p in enumerate(ph)]


def interval_power_db(utt: dict, intervals, trim: float = 0.01) -> float:
    """Mean power (dB) of an utterance's samples inside ``intervals`` [(start, end) s], each
    trimmed by ``trim`` s at both ends; NaN when no interval is long enough to measure."""
    x, sr = np.asarray(utt["samples"], np.float64), utt["sample_rate"]
    parts = [x[int((a + trim) * sr):int((b - trim) * sr)] for a, b in intervals if b - a > 2 * trim + 0.01]
    parts = [q for q in parts if q.size]
    return 10 * math.log10(np.mean(np.concatenate(parts) ** 2) + 1e-12) if parts else float("nan")
