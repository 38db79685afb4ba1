"""Forced alignment of the real-speech clips: the alignment files and the aligner.

An alignment file (``data/real/alignments/<id>.json``, docs/real-speech.md) holds where
each word and phone of a clip's transcript lies in its audio, in seconds from the start:

    {"clip": "cards-001", "audio": "cards-001.wav", "duration_s": 1.095375,
     "transcript": "ten of clubs", "aligner": "pocketsphinx 5.1.1 ...", "frame_s": 0.01,
     "words":    [{"word": "ten", "entry": "ten", "start": 0.21, "end": 0.5}, ...],
     "phones":   [{"phone": "T", "start": 0.21, "end": 0.3, "word": 0}, ...],
     "silences": [{"label": "<sil>", "start": 0.0, "end": 0.21}, ...]}

Phones are ARPAbet names without stress marks (CMUdict's, as pocketsphinx's US English
model uses them); ``word`` is the index of the phone's word; ``entry`` is the dictionary
entry the aligner chose (``and(2)``: the second pronunciation of "and"). ``silences`` are
the aligner's silence and noise segments (``<sil>``, ``<s>``, ``</s>``, ``[NOISE]``...),
the clip's leading and trailing silence included; the first and last segment are
stretched to 0 and to the clip's end, so that words and silences tile the clip.

``python3 -m gdpnet align-real`` writes them with PyPI's pocketsphinx 5 (a Viterbi
alignment of the transcript with its US English acoustic model and dictionary, first at
word level, then at phone level), which is imported only there; ``bash
scripts/real_speech_env.sh`` makes an environment that has it. ``--compare DIR`` measures
the mean distance between the phone boundaries written and those of pocketsphinx's own
``<name>.phone.json`` files in DIR (the source package's test/data/librivox).
"""
from __future__ import annotations

import difflib
import json
import math
import os
import re
import wave
from dataclasses import dataclass, field
from typing import List, Sequence, Tuple

import numpy as np

from . import atomic, console, jsonfile, realclips

__all__ = ["Alignment", "AlignmentError", "AlignerUnavailable", "PIN", "SILENCE_WORDS", "is_silence",
           "read_alignment", "write_alignment", "align_clip", "align_audio", "read_pocketsphinx_phones",
           "boundary_difference", "add_arguments", "run"]

#: The aligner the environment of scripts/real_speech_env.sh pins.
PIN = "pocketsphinx==5.1.1"
#: Words of pocketsphinx's that mark silence or noise rather than speech.
SILENCE_WORDS = frozenset({"<sil>", "<s>", "</s>"})

_STRESS = re.compile(r"[0-9]+$")


class AlignmentError(ValueError):
    """A missing or damaged alignment file; the message names the file."""


class AlignerUnavailable(ValueError):
    """pocketsphinx is not installed for this Python; the message says how to get it."""


def is_silence(label: str) -> bool:
    """A word or phone label that marks silence or noise: <sil>, <s>, </s>, [NOISE] and
    the like, SIL, +NSN+ and other +FILLER+ phones."""
    s = str(label)
    return s in SILENCE_WORDS or s == "SIL" or (s.startswith("[") and s.endswith("]")) or \
        (s.startswith("+") and s.endswith("+")) or (s.startswith("<") and s.endswith(">"))


@dataclass
class Alignment:
    """One clip's alignment (times in seconds).

    words     (word, entry, start, end): the transcript's words in order
    phones    (phone, start, end, word index): ARPAbet names, no stress marks
    silences  (label, start, end): silence and noise segments
    """
    clip: str
    duration_s: float
    words: List[Tuple[str, str, float, float]] = field(default_factory=list)
    phones: List[Tuple[str, float, float, int]] = field(default_factory=list)
    silences: List[Tuple[str, float, float]] = field(default_factory=list)
    transcript: str = ""
    audio: str = ""
    aligner: str = ""
    frame_s: float = 0.01

    def to_json(self) -> dict:
        r = lambda t: round(float(t), 6)  # noqa: E731
        return {"clip": self.clip, "audio": self.audio, "duration_s": r(self.duration_s),
                "transcript": self.transcript, "aligner": self.aligner, "frame_s": self.frame_s,
                "words": [{"word": w, "entry": e, "start": r(a), "end": r(b)} for w, e, a, b in self.words],
                "phones": [{"phone": p, "start": r(a), "end": r(b), "word": k} for p, a, b, k in self.phones],
                "silences": [{"label": s, "start": r(a), "end": r(b)} for s, a, b in self.silences]}


def write_alignment(path: str, alignment: Alignment) -> None:
    """Writes ``alignment`` as JSON, one word, phone or silence a line."""
    doc = alignment.to_json()
    head = {k: v for k, v in doc.items() if k not in ("words", "phones", "silences")}
    parts = [json.dumps(head, ensure_ascii=False)[:-1]]
    for key in ("words", "phones", "silences"):
        rows = ",\n  ".join(json.dumps(x, ensure_ascii=False) for x in doc[key])
        parts.append(f' "{key}": [\n  {rows}\n ]' if rows else f' "{key}": []')
    atomic.write_text(path, ",\n".join(parts) + "}\n")


def _time(value, what: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value < 0:
        raise ValueError(f"{what}: {value!r} is not a finite time >= 0")
    return float(value)


def _span(item, k: int, kind: str, names: Sequence[str]) -> tuple:
    if not isinstance(item, dict) or any(n not in item for n in names + ("start", "end")):
        raise ValueError(f"{kind} {k} must be an object with {', '.join(names + ('start', 'end'))}")
    a, b = _time(item["start"], f"{kind} {k} start"), _time(item["end"], f"{kind} {k} end")
    if b < a:
        raise ValueError(f"{kind} {k} ends ({b}) before it starts ({a})")
    for n in names:
        if n != "word" and (not isinstance(item[n], str) or not item[n]):
            raise ValueError(f"{kind} {k}: '{n}' must be a non-empty string")
    return a, b


def _parse(doc) -> Alignment:
    if not isinstance(doc, dict):
        raise ValueError("an alignment is a JSON object")
    for key in ("words", "phones", "silences"):
        if not isinstance(doc.get(key), list):
            raise ValueError(f"'{key}' must be a list")
    dur = _time(doc.get("duration_s"), "duration_s")
    words = []
    for k, w in enumerate(doc["words"]):
        a, b = _span(w, k, "word", ("word",))
        words.append((w["word"], str(w.get("entry", w["word"])), a, b))
    phones = []
    for k, p in enumerate(doc["phones"]):
        a, b = _span(p, k, "phone", ("phone", "word"))
        wi = p["word"]
        if isinstance(wi, bool) or not isinstance(wi, int) or not 0 <= wi < len(words):
            raise ValueError(f"phone {k}: word index {wi!r} is not one of the {len(words)} words")
        if phones and a < phones[-1][1] - 1e-9:
            raise ValueError(f"phone {k} ({p['phone']}) starts before the phone before it")
        phones.append((_STRESS.sub("", p["phone"]).upper(), a, b, wi))
    silences = []
    for k, s in enumerate(doc["silences"]):
        a, b = _span(s, k, "silence", ("label",))  # checks the entry before s["label"] is read
        silences.append((s["label"], a, b))
    for kind, items, at in (("phone", phones, 2), ("word", words, 3), ("silence", silences, 2)):
        for k, it in enumerate(items):
            if it[at] > dur + 0.05:
                raise ValueError(f"{kind} {k} ends at {it[at]} s, after the clip's end ({dur} s)")
    frame_s = doc.get("frame_s", 0.01) or 0.01
    if isinstance(frame_s, bool) or not isinstance(frame_s, (int, float)) or not 0 < frame_s < math.inf:
        raise ValueError(f"frame_s: {frame_s!r} is not a positive frame length in seconds")
    return Alignment(clip=str(doc.get("clip", "")), duration_s=dur, words=words, phones=phones,
                     silences=silences, transcript=str(doc.get("transcript", "")), audio=str(doc.get("audio", "")),
                     aligner=str(doc.get("aligner", "")), frame_s=float(frame_s))


def read_alignment(path: str) -> Alignment:
    """Reads an alignment file; AlignmentError (a ValueError) naming the file when it is
    missing, is not JSON or is not an alignment."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise AlignmentError(f"{path}: no alignment file there (write it with 'python3 -m gdpnet align-real', "
                             "docs/real-speech.md)")
    doc = jsonfile.read_json(path, "valid JSON", AlignmentError)
    try:
        return _parse(doc)
    except ValueError as exc:
        raise AlignmentError(f"{path}: {exc}") from None


# --- the aligner ------------------------------------------------------------------------

def _pocketsphinx():
    try:
        import pocketsphinx
    except ImportError:
        raise AlignerUnavailable(
            f"the aligner needs PyPI's pocketsphinx, which this Python cannot import; make its "
            f"environment with 'bash scripts/real_speech_env.sh' ({PIN}) and run "
            "'.venv-align/bin/python -m gdpnet align-real' from the repository root") from None
    return pocketsphinx


def _version() -> str:
    try:
        from importlib.metadata import version

        return version("pocketsphinx")
    except Exception:  # noqa: BLE001 - the version is only recorded
        return "5"


def _pcm(path: str) -> bytes:
    realclips.check_wav(path)
    with wave.open(path, "rb") as w:
        return w.readframes(w.getnframes())


def _decoder(ps):
    """A 16 kHz decoder set up as pocketsphinx's own ``align`` command sets it: no
    language model and no best-path rescoring, which would drop the optional silences
    between words."""
    return ps.Decoder(samprate=realclips.SAMPLE_RATE, bestpath=False, lm=None, loglevel="ERROR")


def align_clip(clip: realclips.Clip, decoder=None) -> Alignment:
    """Aligns a clip's transcript to its audio with pocketsphinx (word level, then phone
    level). ``decoder``: a pocketsphinx Decoder at 16 kHz to reuse (default: a new one).
    ValueError naming a transcript word the dictionary lacks, or when the alignment fails."""
    return _align(_pcm(clip.path), clip.transcript, clip.id, clip.file, decoder)


def align_audio(path: str, transcript: str, decoder=None) -> Alignment:
    """Aligns ``transcript`` to any audio file the core decodes (WAV, FLAC, OGG; mixed to mono
    and resampled to 16 kHz first), as align_clip does a clip's."""
    from . import _native as nat

    try:
        samples, _ = nat.decode_audio(path, realclips.SAMPLE_RATE)
    except (ValueError, OSError) as exc:
        raise ValueError(f"{path}: {exc}") from None
    pcm = (np.clip(np.asarray(samples, np.float64), -1.0, 1.0) * 32767.0).round().astype("<i2").tobytes()
    name = os.path.basename(path)
    return _align(pcm, transcript, name, name, decoder)


def _align(pcm: bytes, transcript: str, name: str, audio: str, decoder=None) -> Alignment:
    ps = _pocketsphinx()
    if decoder is None:
        decoder = _decoder(ps)
    words = realclips.words_of(transcript)
    if not words:
        raise ValueError(f"clip {name}: the transcript has no words")
    missing = [w for w in words if decoder.lookup_word(w) is None]
    if missing:
        raise ValueError(f"clip {name}: the aligner's dictionary has no word {missing[0]!r}")
    duration = len(pcm) / 2 / realclips.SAMPLE_RATE
    try:
        decoder.set_align_text(" ".join(words))
        for phase in ("words", "phones"):
            if phase == "phones":
                decoder.set_alignment()
            decoder.start_utt()
            decoder.process_raw(pcm, full_utt=True)
            decoder.end_utt()
        result = decoder.get_alignment()
    except RuntimeError as exc:
        raise ValueError(f"clip {name}: pocketsphinx could not align the transcript ({exc})") from None
    if result is None:
        raise ValueError(f"clip {name}: pocketsphinx gave no alignment")
    frame = 1.0 / float(decoder.config["frate"])
    out = Alignment(clip=name, duration_s=duration, transcript=" ".join(words), audio=audio,
                    aligner=f"pocketsphinx {_version()} (acoustic model "
                            f"{os.path.basename(str(decoder.config['hmm']))}, dictionary "
                            f"{os.path.basename(str(decoder.config['dict']))})",
                    frame_s=frame)
    segments = []  # (is silence, entry, start, end, phones)
    for w in result:
        a, b = w.start * frame, (w.start + w.duration) * frame
        phones = [(p.name, p.start * frame, (p.start + p.duration) * frame) for p in w]
        segments.append((is_silence(w.name), w.name, a, b, phones))
    if not segments or not any(not s[0] for s in segments):
        raise ValueError(f"clip {name}: the alignment holds no words")
    segments[0] = segments[0][:2] + (0.0,) + segments[0][3:]
    last = segments[-1]
    segments[-1] = last[:3] + (max(last[3], duration),) + last[4:]
    for sil, entry, a, b, phones in segments:
        if sil:
            out.silences.append((entry, a, b))
            continue
        k = len(out.words)
        out.words.append((re.sub(r"\(\d+\)$", "", entry), entry, a, b))
        for j, (p, pa, pb) in enumerate(phones):
            pa = a if j == 0 else pa
            pb = b if j == len(phones) - 1 else pb
            out.phones.append((_STRESS.sub("", p).upper(), pa, pb, k))
    if [w[0] for w in out.words] != words:
        raise ValueError(f"clip {name}: the alignment's words {[w[0] for w in out.words]} are not the "
                         f"transcript's")
    return out


# --- comparison with pocketsphinx's own alignments -----------------------------------------

def read_pocketsphinx_phones(path: str) -> List[Tuple[str, float, float]]:
    """(phone, start, end) of the speech phones of a pocketsphinx ``.phone.json`` file (its
    JSON alignment output: words under "w", each with its phones under "w", times "b"
    and durations "d" in seconds). ValueError naming the file when it is of another form."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = json.load(f)
        out = []
        for w in doc["w"]:
            if is_silence(w["t"]):
                continue
            for p in w["w"]:
                out.append((_STRESS.sub("", p["t"]).upper(), float(p["b"]), float(p["b"]) + float(p["d"])))
        return out
    except FileNotFoundError:
        raise ValueError(f"{path}: no pocketsphinx alignment there") from None
    except RecursionError:
        raise ValueError(f"{path}: not a pocketsphinx phone alignment (nested too deep)") from None
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f"{path}: not a pocketsphinx phone alignment ({exc})") from None


def boundary_difference(ours: Sequence[tuple], theirs: Sequence[tuple]) -> dict:
    """The distance between two phone segmentations of one utterance: the phone labels are
    matched in order (difflib, so a different pronunciation leaves its phones out), and
    every start and end of a matched phone counts as a boundary. ``ours``/``theirs``:
    (phone, start, end, ...) tuples. Returns matched (phones), boundaries, mean_s, max_s
    (None when nothing matched)."""
    a, b = [p[0] for p in ours], [p[0] for p in theirs]
    diffs, matched = [], 0
    for block in difflib.SequenceMatcher(a=a, b=b, autojunk=False).get_matching_blocks():
        for k in range(block.size):
            p, q = ours[block.a + k], theirs[block.b + k]
            diffs += [abs(p[1] - q[1]), abs(p[2] - q[2])]
            matched += 1
    if not diffs:
        return {"matched": 0, "of": (len(a), len(b)), "boundaries": 0, "mean_s": None, "max_s": None}
    return {"matched": matched, "of": (len(a), len(b)), "boundaries": len(diffs),
            "mean_s": sum(diffs) / len(diffs), "max_s": max(diffs)}


# --- the align-real command -------------------------------------------------------------

def add_arguments(p) -> None:
    p.add_argument("--clips", default="all",
                   help="tuning, reporting, all (default) or comma-separated clip ids of data/real/clips.json")
    p.add_argument("--data", help="the clips' folder (default: the repository's data/real)")
    p.add_argument("--out", help="folder of the alignment files (default: DATA/alignments)")
    p.add_argument("--compare", metavar="DIR",
                   help="also compare the phone boundaries with pocketsphinx's <name>.phone.json files in DIR "
                        "(its source package's test/data/librivox), by the name of each clip's source file")


def run(args) -> int:
    clips = realclips.select_clips(realclips.load_manifest(args.data), args.clips)
    ps = _pocketsphinx()
    out_dir = args.out or os.path.join(clips[0].folder, realclips.ALIGNMENTS)
    if not os.path.isdir(out_dir):
        parent = os.path.dirname(os.path.abspath(out_dir))
        if not os.path.isdir(parent):
            raise FileNotFoundError(f"--out {out_dir}: folder {parent} does not exist")
        os.makedirs(out_dir)
    if args.compare and not os.path.isdir(args.compare):
        raise NotADirectoryError(f"--compare {args.compare}: not a folder")
    decoder = _decoder(ps)
    diffs = []
    for clip in clips:
        al = align_clip(clip, decoder)
        path = clip.alignment_path(out_dir)
        write_alignment(path, al)
        line = f"{path}: {len(al.words)} words, {len(al.phones)} phones, {len(al.silences)} silences"
        if args.compare:
            stem = os.path.splitext(os.path.basename(clip.source["path"]))[0]
            ref = os.path.join(args.compare, stem + ".phone.json")
            if os.path.isfile(ref):
                d = boundary_difference(al.phones, read_pocketsphinx_phones(ref))
                diffs.append(d)
                if d["mean_s"] is not None:
                    line += (f"; vs {os.path.basename(ref)}: {d['matched']}/{d['of'][0]} phones matched, mean "
                             f"boundary difference {1e3 * d['mean_s']:.1f} ms (max {1e3 * d['max_s']:.0f} ms)")
        print(line)
    if diffs:
        n = sum(d["boundaries"] for d in diffs)
        mean = sum(d["mean_s"] * d["boundaries"] for d in diffs if d["boundaries"]) / max(n, 1)
        print(f"align-real: mean phone boundary difference vs pocketsphinx's alignments {1e3 * mean:.2f} ms "
              f"over {n} boundaries of {len(diffs)} clips")
    console.say(f"align-real: {len(clips)} alignments in {out_dir}")
    return 0
