"""The real-speech clips of ``data/real/``: their manifest and how a set of them is chosen.

``data/real/clips.json`` (docs/real-speech.md) lists every clip:

    {"clips": [{"id": "librivox-0870", "file": "librivox-0870.wav", "transcript": "...",
                "duration_s": 7.1, "source": {"package": "...", "path": "test/data/..."},
                "licence": "...", "speaker": "...", "role": "tuning"}, ...]}

``role`` is ``tuning`` (a clip that may be looked at while choosing training settings) or
``reporting`` (held out: its figures are only reported). Every clip is a 16 kHz mono
16-bit WAV beside the manifest; its forced alignment is ``alignments/<id>.json``
(gdpnet.alignment).

    clips = load_manifest()                 # the repository's data/real
    chosen = select_clips(clips, "tuning")  # or "reporting", "all", "id,id"

Plain Python and NumPy: no native calls.
"""
from __future__ import annotations

import os
import re
import struct
import wave
from dataclasses import dataclass, field
from typing import List, Optional

from . import jsonfile

__all__ = ["DATA_DIR", "MANIFEST", "ALIGNMENTS", "ROLES", "SELECTIONS", "SAMPLE_RATE", "Clip",
           "load_manifest", "select_clips", "check_wav", "words_of"]

#: The repository's real-speech folder (next to the package in a checkout).
DATA_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "real")
#: The manifest's file name inside the folder, and the folder of the alignments.
MANIFEST = "clips.json"
ALIGNMENTS = "alignments"
#: The roles a clip can have: looked at while tuning, or held out for the reported figures.
ROLES = ("tuning", "reporting")
#: The names select_clips takes besides clip ids.
SELECTIONS = ROLES + ("all",)
#: Every clip's format: 16 kHz, mono, 16-bit PCM.
SAMPLE_RATE = 16000

_FIELDS = ("id", "file", "transcript", "source", "licence", "speaker", "role")
_ID = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")


@dataclass(frozen=True)
class Clip:
    """One clip of the manifest; ``path`` is the WAV's absolute path, ``folder`` the
    manifest's folder."""
    id: str
    file: str
    transcript: str
    source: dict
    licence: str
    speaker: str
    role: str
    folder: str
    duration_s: Optional[float] = None
    extra: dict = field(default_factory=dict, compare=False)

    @property
    def path(self) -> str:
        return os.path.join(self.folder, self.file)

    def alignment_path(self, folder: Optional[str] = None) -> str:
        """``alignments/<id>.json`` beside the manifest, or ``<folder>/<id>.json``."""
        return os.path.join(folder or os.path.join(self.folder, ALIGNMENTS), f"{self.id}.json")


def words_of(transcript: str) -> List[str]:
    """The words of a transcript as an aligner takes them: lower case, letters, digits and
    apostrophes only ("Go forward, ten meters." -> ["go", "forward", "ten", "meters"])."""
    return re.findall(r"[a-z0-9']+", str(transcript).lower())


def _clip(entry, k: int, folder: str, where: str) -> Clip:
    if not isinstance(entry, dict):
        raise ValueError(f"{where}: clip {k} is a {type(entry).__name__}, not an object")
    missing = [f for f in _FIELDS if f not in entry]
    if missing:
        raise ValueError(f"{where}: clip {k} ({entry.get('id', '?')}) lacks {', '.join(missing)}")
    cid = entry["id"]
    if not isinstance(cid, str) or not _ID.match(cid):
        raise ValueError(f"{where}: clip {k}: id {cid!r} must be letters, digits, '_', '-' or '.'")
    for name in ("file", "transcript", "licence", "speaker"):
        if not isinstance(entry[name], str) or not entry[name].strip():
            raise ValueError(f"{where}: clip {cid}: '{name}' must be a non-empty string")
    if os.path.basename(entry["file"]) != entry["file"]:
        raise ValueError(f"{where}: clip {cid}: file {entry['file']!r} must be a name in the manifest's folder")
    if not words_of(entry["transcript"]):
        raise ValueError(f"{where}: clip {cid}: the transcript has no words")
    src = entry["source"]
    if not isinstance(src, dict) or not all(isinstance(src.get(n), str) and src[n] for n in ("package", "path")):
        raise ValueError(f"{where}: clip {cid}: 'source' must be an object with 'package' and 'path'")
    if entry["role"] not in ROLES:
        raise ValueError(f"{where}: clip {cid}: role {entry['role']!r} is not one of {', '.join(ROLES)}")
    dur = entry.get("duration_s")
    if dur is not None and not (isinstance(dur, (int, float)) and dur > 0):
        raise ValueError(f"{where}: clip {cid}: duration_s {dur!r} must be a positive number")
    extra = {n: v for n, v in entry.items() if n not in _FIELDS and n != "duration_s"}
    return Clip(id=cid, file=entry["file"], transcript=entry["transcript"], source=dict(src),
                licence=entry["licence"], speaker=entry["speaker"], role=entry["role"], folder=folder,
                duration_s=None if dur is None else float(dur), extra=extra)


def load_manifest(folder: Optional[str] = None) -> List[Clip]:
    """The clips of ``<folder>/clips.json`` (default: the repository's data/real), in the
    manifest's order. ValueError naming the file and the problem for a damaged manifest;
    the WAV files are not opened (check_wav does that)."""
    folder = os.path.abspath(folder or DATA_DIR)
    path = os.path.join(folder, MANIFEST)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no real-speech manifest there (docs/real-speech.md)")
    doc = jsonfile.read_json(path, "valid JSON")
    if not isinstance(doc, dict) or not isinstance(doc.get("clips"), list) or not doc["clips"]:
        raise ValueError(f"{path}: a manifest is an object with a non-empty 'clips' list")
    clips = [_clip(e, k, folder, path) for k, e in enumerate(doc["clips"])]
    seen = set()
    for c in clips:
        if c.id in seen:
            raise ValueError(f"{path}: clip id {c.id} appears twice")
        seen.add(c.id)
    return clips


def select_clips(clips: List[Clip], which: str) -> List[Clip]:
    """``tuning``, ``reporting``, ``all`` or comma-separated clip ids (manifest order for a
    role, the order given for ids). ValueError naming an unknown id."""
    text = str(which).strip()
    if text == "all":
        return list(clips)
    if text in ROLES:
        return [c for c in clips if c.role == text]
    by_id = {c.id: c for c in clips}
    ids = [s.strip() for s in text.split(",") if s.strip()]
    if not ids:
        raise ValueError(f"--clips {which!r}: give tuning, reporting, all or clip ids")
    unknown = [i for i in ids if i not in by_id]
    if unknown:
        raise ValueError(f"--clips: unknown clip {unknown[0]!r} (choose from {', '.join(SELECTIONS)} or "
                         f"the ids {', '.join(by_id)})")
    return [by_id[i] for i in dict.fromkeys(ids)]


def check_wav(path: str) -> float:
    """The duration (seconds) of a 16 kHz mono 16-bit PCM WAV; ValueError naming the file
    when it is missing or of another format."""
    if not os.path.isfile(path):
        raise ValueError(f"{path}: the clip's audio file does not exist")
    try:
        with wave.open(path, "rb") as w:
            rate, channels, width, frames = w.getframerate(), w.getnchannels(), w.getsampwidth(), w.getnframes()
    except (wave.Error, EOFError, RuntimeError, struct.error, OverflowError) as exc:
        # wave raises RuntimeError for a chunk that claims more bytes than the file has
        raise ValueError(f"{path}: not a PCM WAV file ({type(exc).__name__}: {exc})") from None
    if (rate, channels, width) != (SAMPLE_RATE, 1, 2):
        raise ValueError(f"{path}: {rate} Hz, {channels} channel(s), {8 * width}-bit; the clips are "
                         f"{SAMPLE_RATE} Hz mono 16-bit")
    if frames == 0:
        raise ValueError(f"{path}: holds no samples")
    return frames / rate
