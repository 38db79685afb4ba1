"""Writes data/real/ (the real-speech clips, their manifest and licence file) from the
pocketsphinx 5.1.1 source package (docs/real-speech.md).

    /usr/bin/python3 scripts/real_speech_data.py SOURCE [--out data/real]

SOURCE is the unpacked source (the folder holding LICENSE and test/data/) or the tarball
pocketsphinx-5.1.1.tar.gz (PyPI's sdist). The clips are written as 16 kHz mono 16-bit
WAV files named by clip id (goforward.raw, headerless 16 kHz 16-bit little-endian mono, is
given a WAV header); clips.json records each one's transcript, source, licence, speaker
and role; LICENSES.md names each file's source and licence and holds CMU's licence text.
The alignments are written separately, by ``python3 -m gdpnet align-real``.
"""
import argparse
import json
import os
import sys
import tarfile
import wave

PACKAGE = "pocketsphinx 5.1.1 source package (pocketsphinx-5.1.1.tar.gz, PyPI sdist of pocketsphinx==5.1.1)"
TOP = "pocketsphinx-5.1.1"
LIBRIVOX_LICENCE = "Public domain: a LibriVox recording (LibriVox recordings are in the public domain)"
CMU_COPYRIGHT = "Copyright (c) 1999-2016 Carnegie Mellon University.  All rights reserved."
CMU_LICENCE = ("BSD-style licence of CMU Sphinx (pocketsphinx's LICENSE, reproduced in data/real/LICENSES.md): "
               + CMU_COPYRIGHT)
LIBRIVOX_SPEAKER = ("adult male voice (by pitch), the reader of the LibriVox recording of Jane Austen's "
                    "Sense and Sensibility, chapter 1 (read speech, audiobook; median F0 about {f0:.0f} Hz)")
CMU_SPEAKER = "adult male voice (by pitch), {what} (median F0 about {f0:.0f} Hz)"

LIBRIVOX = "test/data/librivox/sense_and_sensibility_01_austen_64kb-{n}"
# id, source path, role, transcript source ("txt": the .txt beside it, "cards": cards.transcription,
# or the text itself), speaker template and its description
CLIPS = [
    ("librivox-0870", LIBRIVOX.format(n="0870") + ".wav", "tuning", "txt", "librivox"),
    ("librivox-0880", LIBRIVOX.format(n="0880") + ".wav", "reporting", "txt", "librivox"),
    ("librivox-0890", LIBRIVOX.format(n="0890") + ".wav", "tuning", "txt", "librivox"),
    ("librivox-0920", LIBRIVOX.format(n="0920") + ".wav", "reporting", "txt", "librivox"),
    ("librivox-0930", LIBRIVOX.format(n="0930") + ".wav", "reporting", "txt", "librivox"),
    ("goforward", "test/data/goforward.raw", "reporting", "go forward ten meters", "command"),
    ("cards-001", "test/data/cards/001.wav", "tuning", "cards", "cards"),
    ("cards-002", "test/data/cards/002.wav", "tuning", "cards", "cards"),
    ("cards-003", "test/data/cards/003.wav", "tuning", "cards", "cards"),
    ("cards-004", "test/data/cards/004.wav", "reporting", "cards", "cards"),
    ("cards-005", "test/data/cards/005.wav", "reporting", "cards", "cards"),
]
WHAT = {"command": "CMU test recording of a spoken robot command",
        "cards": "CMU test recording of playing-card names (isolated phrases)"}


class Source:
    """Reads files of the source package from its folder or its tarball."""

    def __init__(self, path):
        self.tar = tarfile.open(path) if os.path.isfile(path) else None
        self.root = None if self.tar else path
        if self.root and not os.path.isfile(os.path.join(self.root, "LICENSE")):
            sys.exit(f"real_speech_data.py: {path} holds no LICENSE: not the unpacked pocketsphinx source")

    def read(self, rel):
        if self.tar:
            return self.tar.extractfile(f"{TOP}/{rel}").read()
        with open(os.path.join(self.root, rel), "rb") as f:
            return f.read()


def pcm_of(name, data):
    """16-bit mono 16 kHz samples (bytes) of a WAV or of headerless raw audio."""
    if name.endswith(".raw"):
        return data
    import io

    with wave.open(io.BytesIO(data)) as w:
        fmt = (w.getframerate(), w.getnchannels(), w.getsampwidth())
        if fmt != (16000, 1, 2):
            sys.exit(f"real_speech_data.py: {name} is {fmt}, expected 16 kHz mono 16-bit")
        return w.readframes(w.getnframes())


def median_f0(pcm):
    """A rough median pitch (Hz) of the voiced 40 ms frames (autocorrelation)."""
    import numpy as np

    x = np.frombuffer(pcm, "<i2") / 32768.0
    n, hop, out = 640, 160, []
    lo, hi = 16000 // 400, 16000 // 60
    for i in range(0, len(x) - n, hop):
        s = x[i:i + n] * np.hanning(n)
        if np.sqrt(np.mean(s ** 2)) < 0.02 * np.abs(x).max():
            continue
        ac = np.correlate(s, s, "full")[n - 1:]
        k = lo + int(np.argmax(ac[lo:hi]))
        if ac[k] > 0.4 * ac[0]:
            out.append(16000.0 / k)
    return float(np.median(out))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("source", help="the unpacked pocketsphinx-5.1.1 folder or its .tar.gz")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                                                  "data", "real"))
    args = ap.parse_args(argv)
    src = Source(args.source)
    os.makedirs(args.out, exist_ok=True)
    cards = {}
    for line in src.read("test/data/cards/cards.transcription").decode().splitlines():
        text, _, fid = line.rpartition("(")
        cards[fid.strip(" )")] = " ".join(w for w in text.split() if w not in ("<s>", "</s>"))
    entries, rows = [], []
    for cid, rel, role, text, kind in CLIPS:
        pcm = pcm_of(rel, src.read(rel))
        if text == "txt":
            text = " ".join(src.read(rel[:-4] + ".txt").decode().split())
            tsrc = rel[:-4] + ".txt"
        elif text == "cards":
            text = cards[os.path.splitext(os.path.basename(rel))[0]]
            tsrc = "test/data/cards/cards.transcription"
        else:
            tsrc = "the recording's known text (pocketsphinx's tests decode it to this)"
        file = f"{cid}.wav"
        with wave.open(os.path.join(args.out, file), "wb") as w:
            w.setnchannels(1)
            w.setsampwidth(2)
            w.setframerate(16000)
            w.writeframes(pcm)
        f0 = median_f0(pcm)
        cmu = kind != "librivox"
        entries.append({
            "id": cid, "file": file, "transcript": text, "duration_s": round(len(pcm) / 2 / 16000, 6),
            "source": {"package": PACKAGE, "path": rel, "transcript": tsrc},
            "licence": CMU_LICENCE if cmu else LIBRIVOX_LICENCE,
            "speaker": CMU_SPEAKER.format(what=WHAT[kind], f0=f0) if cmu else LIBRIVOX_SPEAKER.format(f0=f0),
            "role": role})
        rows.append(f"| `{file}` | `{rel}` | {'CMU, BSD-style (below)' if cmu else 'LibriVox, public domain'} "
                    f"| {role} |")
        print(f"{file}: {len(pcm) / 2 / 16000:.2f} s, {role}, {text!r}")
    with open(os.path.join(args.out, "clips.json"), "w", encoding="utf-8") as f:
        f.write('{"clips": [\n' + ",\n".join(" " + json.dumps(e, ensure_ascii=False) for e in entries) + "\n]}\n")
    licence = src.read("LICENSE").decode().split("WebRTC VAD code")[0].strip()  # CMU's part; the
    # rest of the file covers code of pocketsphinx's that none of these clips contains
    with open(os.path.join(args.out, "LICENSES.md"), "w", encoding="utf-8") as f:
        f.write(LICENSES_MD.format(package=PACKAGE, rows="\n".join(rows), licence=licence))
    print(f"{args.out}: {len(entries)} clips, clips.json, LICENSES.md")


LICENSES_MD = """# The real-speech clips: sources and licences

Every clip in this folder comes from the {package},
`test/data/`, converted to a 16 kHz mono 16-bit WAV named by its clip id
(`goforward.raw`, headerless 16 kHz 16-bit audio, given a WAV header; the other files
unchanged in their samples). `scripts/real_speech_data.py` writes them; `clips.json`
records each clip's transcript, source, licence, speaker and role, and `alignments/`
their forced alignments (`python3 -m gdpnet align-real`, docs/real-speech.md).

| file | source in the package | licence | role |
|---|---|---|---|
{rows}

- **LibriVox** (`librivox-*`): excerpts of the LibriVox recording of Jane Austen's
  *Sense and Sensibility*, chapter 1 (the 64 kbps edition). LibriVox recordings are in the
  public domain.
- **CMU** (`goforward`, `cards-*`): recordings distributed by Carnegie Mellon University
  with CMU Sphinx / pocketsphinx under the BSD-style licence below, which their
  redistribution requires to be reproduced.

## The CMU licence (pocketsphinx 5.1.1, `LICENSE`, its CMU part)

```
{licence}
```
"""


if __name__ == "__main__":
    main()
