"""Phoneme classes of espeak-ng's IPA names, and the frames of a clip that show them best.

A contact sheet of a speech bake is most telling when its cells show the mouth *at*
phonemes whose shape is unmistakable: an open vowel, the closed lips of /m b p/, the
lower lip under the teeth for /f v/, the rounded lips of /u o w/. ``pick_frames`` finds
such moments in an utterance's phoneme events (``gdpnet.synthesize(text)["phonemes"]``,
or a file written by ``write_phonemes`` / ``python3 -m gdpnet speak --phonemes``).

Timing (docs/spec.md §5, the articulation track of the synthetic corpus):

- espeak-ng reports each phoneme with the time its sound starts, ``s_i``; phoneme i
  lasts until the next one starts (the last one 0.15 s, or to the end of the clip). A
  phoneme of several segments (a diphthong "aɪ") splits that interval evenly.
- The mouth reaches a phoneme's shape *before* its sound: the articulation track holds
  each target from ``s_i - lead`` to ``s_{i+1} - lead`` with ``lead`` = 0.05 s (the
  native ``Coarticulation::anticipation_s``), and a model trained on that corpus
  reproduces the lead. ``pick_frames`` takes it as ``lead_s``.
- The lips themselves do not anticipate: they are shut while a bilabial's closure
  sounds and part at its release (the native ``Coarticulation::closure_lead_s``). For /m/
  the sound *is* the closure (a nasal murmur): its hold is ``[s_i - CLOSURE_LEAD_S,
  s_{i+1}]``. A /p/ event marks its *release*: espeak-ng puts the silent closure of /p/
  (30-50 ms) at the end of the phoneme before, and the event at the burst, so the hold of
  /p/ is ``[s_i - closure_s - CLOSURE_LEAD_S, s_i]`` with ``closure_s`` = ``STOP_CLOSURE_S``
  (0.045 s). A /b/ is voiced: espeak-ng's event starts its closure (a quiet murmur of
  50-130 ms, the burst at the next phoneme), so its hold is that of /m/; only a /b/ shorter
  than ``SHORT_STOP_S`` (45 ms) is played like /p/, its closure silent before the event.

Each candidate is scored by how far the mouth gets into the shape at the frame shown:
the class's strength of the segment times the Gaussian blend of its hold at the frame
time, ``Phi((t - a) / sigma) - Phi((t - b) / sigma)`` for a hold [a, b] (sigma: the
track's smoothing, 35 ms, 12 ms for the lip channels). A long hold picked in its middle
scores near 1; a hold much shorter than sigma stays low.

Everything here is plain Python (no bpy, no native calls): it runs in Blender too.
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from typing import Iterable, Mapping, Optional, Sequence

from . import atomic, jsonfile


@dataclass(frozen=True)
class PhonemeClass:
    """A class of mouth shapes: the IPA segments in it with a strength in (0, 1] each
    (how clearly the segment shows the shape; 1: the clearest), and the smoothing of the
    articulation channel that carries it (sigma_s, seconds)."""
    name: str
    segments: Mapping[str, float]
    sigma_s: float
    description: str


#: The classes pick_frames knows, by name. The strengths follow the articulation
#: targets (jaw opening for open vowels, rounding for rounded ones).
CLASSES = {c.name: c for c in (
    PhonemeClass("open", {"ɑ": 1.0, "a": 0.9, "æ": 0.85, "ɒ": 0.85, "ʌ": 0.7, "ɐ": 0.7, "ɛ": 0.6},
                 0.035, "open vowels: the jaw drops"),
    PhonemeClass("bilabial", {"p": 1.0, "b": 1.0, "m": 1.0}, 0.012, "/m b p/: the lips closed"),
    PhonemeClass("labiodental", {"f": 1.0, "v": 1.0}, 0.012, "/f v/: the lower lip under the upper teeth"),
    PhonemeClass("rounded", {"u": 1.0, "w": 0.95, "ʍ": 0.95, "y": 0.9, "ɥ": 0.9, "o": 0.8, "ø": 0.8,
                             "ʊ": 0.75, "ɔ": 0.65}, 0.035, "rounded vowels and /w/: the lips pushed forward"),
    PhonemeClass("spread", {"i": 1.0, "ɪ": 0.75, "e": 0.7, "j": 0.6}, 0.035, "spread vowels: wide lips"),
)}

#: The classes of a phoneme contact sheet, in column-preference order.
DEFAULT_CLASSES = ("open", "bilabial", "labiodental", "rounded")

#: Stops whose event marks the release, the closure coming before it: /p/ always, /b/ when
#: shorter than SHORT_STOP_S (``Coarticulation::short_stop_s``).
STOPS = frozenset({"p", "b"})
SHORT_STOP_S = 0.045

#: How long before a bilabial's closure sounds the lips are shut (the articulation track's
#: ``Coarticulation::closure_lead_s``).
CLOSURE_LEAD_S = 0.015

#: The silent closure before an espeak-ng /p b/ event (``Coarticulation::stop_closure_s``).
STOP_CLOSURE_S = 0.045

#: Length of the last phoneme when the clip's duration is not given (the track's rule).
LAST_PHONEME_S = 0.15

# Length, tie and diacritic marks espeak-ng may attach to a name; ignored for the class.
_MARKS = ("ː", "ˑ", "\u0303", "ʲ", "˞", "\u0329", "\u0361", "\u035C", "ʰ", "ʷ", "-", "ˈ", "ˌ")
# Segments of two code points (affricates); every other segment is one code point.
_PAIRS = frozenset({"tʃ", "dʒ"})


def split_segments(ipa: str) -> list[str]:
    """An espeak-ng IPA name as segments, marks dropped: "aɪ" -> ["a", "ɪ"], "tʃ" -> ["tʃ"],
    "uː" -> ["u"] (the rule of the native articulation table's split_segments)."""
    s = str(ipa)
    for m in _MARKS:
        s = s.replace(m, "")
    out, i = [], 0
    while i < len(s):
        if s[i:i + 2] in _PAIRS:
            out.append(s[i:i + 2])
            i += 2
        else:
            out.append(s[i])
            i += 1
    return out


def classify(segment: str) -> Optional[str]:
    """The class name of one segment (first match in CLASSES), or None."""
    for c in CLASSES.values():
        if segment in c.segments:
            return c.name
    return None


def _events(phonemes) -> list[tuple[str, float, bool]]:
    """(ipa, start, stressed) from gdpnet.synthesize's tuples or read_phonemes' dicts."""
    if isinstance(phonemes, (str, bytes)) or not isinstance(phonemes, Iterable):
        raise ValueError("phonemes must be a list of (ipa, start_s[, stressed]) tuples or "
                         "{'phoneme', 'start'} dicts")
    out = []
    for k, p in enumerate(phonemes):
        if isinstance(p, Mapping):
            if "phoneme" not in p or "start" not in p:
                raise ValueError(f"phoneme {k}: a dict needs 'phoneme' and 'start' (has {sorted(p)})")
            ipa, start, stressed = p["phoneme"], p["start"], p.get("stressed", False)
        elif isinstance(p, Sequence) and not isinstance(p, (str, bytes)) and len(p) >= 2:
            ipa, start, stressed = p[0], p[1], (p[2] if len(p) > 2 else False)
        else:
            raise ValueError(f"phoneme {k}: {p!r} is neither (ipa, start_s[, stressed]) nor "
                             "{'phoneme', 'start'}")
        if not isinstance(ipa, str):
            raise ValueError(f"phoneme {k}: the name must be a string, not {type(ipa).__name__}")
        try:
            start = float(start)
        except (TypeError, ValueError):
            raise ValueError(f"phoneme {k} ({ipa!r}): start {start!r} is not a number") from None
        if not math.isfinite(start) or start < 0:
            raise ValueError(f"phoneme {k} ({ipa!r}): start {start} must be a finite time >= 0")
        if out and start < out[-1][1]:
            raise ValueError(f"phoneme {k} ({ipa!r}): starts at {start} s, before the one before it "
                             f"({out[-1][1]} s): phonemes must be in time order")
        out.append((ipa, start, bool(stressed)))
    return out


def _phi(x: float) -> float:
    return 0.5 * (1.0 + math.erf(x / math.sqrt(2.0)))


def _reach(t: float, a: float, b: float, sigma: float) -> float:
    """The Gaussian-blended indicator of the hold [a, b] at time t, in [0, 1]."""
    return max(0.0, _phi((t - a) / sigma) - _phi((t - b) / sigma))


def _number(value, name: str, low: Optional[float] = None, positive: bool = False) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number, not {value!r}") from None
    if not math.isfinite(v) or (positive and v <= 0) or (low is not None and v < low):
        raise ValueError(f"{name} must be {'> 0' if positive else f'>= {low}'} and finite (got {value!r})")
    return v


def _clip_end(events, duration_s) -> float:
    """The clip's length: ``duration_s``, or the last phoneme's start + LAST_PHONEME_S."""
    if duration_s is None:
        return events[-1][1] + LAST_PHONEME_S if events else 0.0
    return _number(duration_s, "duration_s", low=0.0)


def candidates(phonemes, fps: float, classes: Sequence[str] = DEFAULT_CLASSES,
               duration_s: Optional[float] = None, lead_s: float = 0.05, closure_s: float = STOP_CLOSURE_S) -> list[dict]:
    """Every segment of ``phonemes`` in one of ``classes``, with its hold, best frame and
    score (see the module docstring): dicts with index (of the phoneme), phoneme, segment,
    cls, hold (a, b), k (frame index from the clip's start, time k / fps) and score.
    Segments whose hold lies outside the clip are left out."""
    fps = _number(fps, "fps", positive=True)
    lead_s = _number(lead_s, "lead_s", low=0.0)
    closure_s = _number(closure_s, "closure_s", low=0.0)
    if isinstance(classes, str):
        raise ValueError(f"classes must be a list of class names, not the string {classes!r}")
    unknown = [c for c in classes if c not in CLASSES]
    if unknown:
        raise ValueError(f"unknown phoneme class {unknown[0]!r} (known: {', '.join(CLASSES)})")
    ev = _events(phonemes)
    if not ev:
        return []
    end = _clip_end(ev, duration_s)
    frames = int(round(end * fps))  # frame k shows time k / fps, k < frames (the bake's count)
    out = []
    for i, (ipa, s, _) in enumerate(ev):
        e = ev[i + 1][1] if i + 1 < len(ev) else min(end, s + LAST_PHONEME_S)
        segs = split_segments(ipa)
        if not segs or e <= s:
            continue
        for j, seg in enumerate(segs):
            cls = classify(seg)
            if cls not in classes:
                continue
            sa = s + (e - s) * j / len(segs)
            sb = s + (e - s) * (j + 1) / len(segs)
            if cls == "bilabial" and (seg == "p" or (seg == "b" and sb - sa < SHORT_STOP_S)):
                a, b = sa - closure_s - CLOSURE_LEAD_S, sa
            elif cls == "bilabial":
                a, b = sa - CLOSURE_LEAD_S, sb
            else:
                a, b = sa - lead_s, sb - lead_s
            a, b = max(a, 0.0), min(b, end)
            if b <= a or frames < 1:
                continue
            c = CLASSES[cls]
            mid = 0.5 * (a + b) * fps
            best = None
            for k in {math.floor(mid), math.ceil(mid), int(round(mid))}:
                k = min(max(k, 0), frames - 1)
                score = c.segments[seg] * _reach(k / fps, a, b, c.sigma_s)
                if best is None or score > best[1] + 1e-12:
                    best = (k, score)
            out.append(dict(index=i, phoneme=ipa, segment=seg, cls=cls, hold=(a, b), k=best[0],
                            score=best[1]))
    return out


def pick_frames(phonemes, fps: float, start_frame: int = 1, per_class: int = 2,
                classes: Sequence[str] = DEFAULT_CLASSES, duration_s: Optional[float] = None,
                lead_s: float = 0.05, closure_s: float = STOP_CLOSURE_S, min_score: float = 0.5) -> list[dict]:
    """The frames that show each class of ``classes`` most clearly, sorted by time.

    ``phonemes``: gdpnet.synthesize's (ipa, start_s[, stressed]) tuples or read_phonemes'
    {'phoneme', 'start'} dicts, in time order; ``fps``: the scene's frame rate; frame
    ``start_frame + k`` shows time ``k / fps`` (the bake's convention); ``duration_s``:
    the clip's length (default: the last phoneme's start + 0.15 s); ``lead_s`` and
    ``closure_s``: the timing of the module docstring; ``min_score``: candidates scoring
    less are never picked (a class may then have fewer picks, or none).

    Per class, up to ``per_class`` picks, spread over the clip: the clip is cut into
    ``per_class`` equal parts and each part gives its best-scoring candidate; parts
    without one leave their pick to the best remaining candidates anywhere. No frame
    and no phoneme is picked twice (classes are served in the order given).

    Returns dicts: frame (int), time (the frame's time, seconds), phoneme (espeak-ng's
    name, e.g. "aɪ"), segment (the part shown, e.g. "a"), cls, score, label ("p  1.42 s").
    """
    if isinstance(per_class, bool) or not isinstance(per_class, int) or per_class < 1:
        raise ValueError(f"per_class must be an integer >= 1 (got {per_class!r})")
    if isinstance(start_frame, bool) or not isinstance(start_frame, int):
        raise ValueError(f"start_frame must be an integer (got {start_frame!r})")
    min_score = _number(min_score, "min_score", low=0.0)
    cands = candidates(phonemes, fps, classes, duration_s, lead_s, closure_s)
    fps = float(fps)
    if not cands:
        return []
    end = _clip_end(_events(phonemes), duration_s)
    used_frames, used_phonemes, picks = set(), set(), []

    def free(c):
        return c["k"] not in used_frames and c["index"] not in used_phonemes and c["score"] >= min_score

    def take(c):
        used_frames.add(c["k"])
        used_phonemes.add(c["index"])
        picks.append(c)

    for name in classes:
        mine = sorted((c for c in cands if c["cls"] == name), key=lambda c: (-c["score"], c["k"]))
        got = 0
        for part in range(per_class):
            lo, hi = end * part / per_class, end * (part + 1) / per_class
            for c in mine:
                t = c["k"] / fps
                if free(c) and (lo <= t < hi or (part == per_class - 1 and t >= hi)):
                    take(c)
                    got += 1
                    break
        for c in mine:
            if got >= per_class:
                break
            if free(c):
                take(c)
                got += 1
    order = {n: i for i, n in enumerate(classes)}
    picks.sort(key=lambda c: (c["k"], order[c["cls"]]))
    out = []
    for c in picks:
        t = round(c["k"] / fps, 6)
        out.append(dict(frame=int(start_frame) + c["k"], time=t, phoneme=c["phoneme"], segment=c["segment"],
                        cls=c["cls"], score=round(c["score"], 4), label=f"{c['phoneme']}  {t:.2f} s"))
    return out


# --- files ---------------------------------------------------------------------------------

def _utterance_seconds(utterance: Mapping) -> float:
    if "seconds" in utterance:
        return _number(utterance["seconds"], "seconds", low=0.0)
    if "samples" in utterance and "sample_rate" in utterance:
        rate = _number(utterance["sample_rate"], "sample_rate", positive=True)
        return len(utterance["samples"]) / rate
    raise ValueError("the utterance needs 'seconds' (or 'samples' and 'sample_rate')")


def write_phonemes(path: str, utterance: Mapping, text: Optional[str] = None) -> dict:
    """Writes an utterance's phoneme timing as JSON: {"text", "seconds", "phonemes":
    [{"phoneme", "start", "stressed"}, ...]}. ``utterance``: gdpnet.synthesize's dict
    (seconds from its samples) or one in this file's form; ``text`` overrides its
    "text". Returns what was written."""
    if not isinstance(utterance, Mapping) or "phonemes" not in utterance:
        raise ValueError("the utterance must be a dict with 'phonemes' (gdpnet.synthesize's result)")
    text = utterance.get("text", "") if text is None else text
    if not isinstance(text, str):
        raise ValueError(f"text must be a string, not {type(text).__name__}")
    doc = {"text": text, "seconds": round(_utterance_seconds(utterance), 6),
           "phonemes": [{"phoneme": ipa, "start": round(s, 6), "stressed": st}
                        for ipa, s, st in _events(utterance["phonemes"])]}
    folder = os.path.dirname(os.path.abspath(path))
    if not os.path.isdir(folder):
        raise FileNotFoundError(f"{path}: folder {folder} does not exist")
    rows = ",\n  ".join(json.dumps(p, ensure_ascii=False) for p in doc["phonemes"])
    with atomic.open_atomic(path, "w") as f:  # one phoneme a line
        f.write(f'{{"text": {json.dumps(text, ensure_ascii=False)}, "seconds": {doc["seconds"]},\n'
                f' "phonemes": [\n  {rows}\n ]}}\n' if rows else
                f'{{"text": {json.dumps(text, ensure_ascii=False)}, "seconds": {doc["seconds"]}, "phonemes": []}}\n')
    return doc


def read_phonemes(path: str) -> dict:
    """Reads a file of write_phonemes: {"text", "seconds", "phonemes": [{"phoneme", "start",
    "stressed"}]} (ValueError naming the problem for a file of another form)."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"phoneme file {path} does not exist")
    doc = jsonfile.read_json(path, "a JSON phoneme file")
    if not isinstance(doc, dict) or not isinstance(doc.get("phonemes"), list):
        raise ValueError(f"{path}: a phoneme file is an object with a 'phonemes' list")
    try:
        seconds = _utterance_seconds(doc)
        events = _events(doc["phonemes"])
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    text = doc.get("text", "")
    if not isinstance(text, str):
        raise ValueError(f"{path}: 'text' must be a string")
    return {"text": text, "seconds": seconds,
            "phonemes": [{"phoneme": ipa, "start": s, "stressed": st} for ipa, s, st in events]}
