"""Lip seal: the lips shut over every /m b p/ closure of a clip whose phoneme timing is known.

The network hears where a bilabial is, but it tells the lips' place of articulation from
the tongue's only in part: on held-out speakers its /m b p/ frames stay 10-40% of the lip
gap's range open (docs/real-speech.md, "Bilabial closures"). When the bake knows *when*
the clip's bilabials sound, it closes them exactly:

1. timing: a phoneme file (``gdpnet speak --phonemes``, ``gdpnet.phonemes.write_phonemes``:
   espeak-ng's events), an alignment file (``gdpnet align-real``, pocketsphinx's phone
   spans), a transcript aligned with pocketsphinx at bake time (``align_transcript``), or
   the holds themselves;
2. holds: the interval of each bilabial where the lips are shut, by the corpus's rule
   (gdpnet.phonemes: /m/ from 15 ms before its sound to the next phoneme, an espeak-ng
   /p b/ over the 45 ms of silence before its burst; an aligned phone over its span from
   15 ms before it starts);
3. the seal weight of each scene frame, 1 inside a hold and fading to 0 over ``RAMP_S``
   on either side (a raised cosine), holds less than ``RAMP_S`` apart joined;
4. one more column of the bake's basis, the mouth rig's closure field on the model's head
   (gdpnet._native.MouthRig, channel "close") scaled so that a coefficient of 1 closes 1 m
   of lip gap, with per frame the coefficient ``seal_j * max(0, gap_j - closed)``: the
   frame's predicted lip gap less the rig's closed gap, times the seal weight.

The bake stays exact and linear: vertices_j = template + bias + basis @ c_j + u * a_j, so a
basis-mode bake writes the seal as one more shape key (``gdpnet:seal``), per-frame bakes and
retargeting see the sealed vertices, and frames away from every bilabial are unchanged.
Nothing here needs bpy.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass, replace
from typing import Optional, Sequence

import numpy as np

from . import _native as nat
from . import alignment, jsonfile, phonemes

__all__ = ["RAMP_S", "ARPABET_BILABIALS", "COLUMN", "SealError", "SealTiming", "timing", "read_timing", "holds_from_phonemes",
           "holds_from_alignment", "align_transcript", "seal_weights", "seal_field", "apply"]

#: How long the seal takes to fade in before a hold and out after it (seconds).
RAMP_S = 0.03
#: The aligner's (CMUdict's) bilabial phones.
ARPABET_BILABIALS = frozenset({"M", "P", "B", "EM"})
#: The name of the basis column the seal adds (a basis-mode bake's key "gdpnet:seal").
COLUMN = "seal"
#: The close channel of the mouth rig (gdpnet._native.articulation_track's column order).
_CLOSE = 4


class SealError(ValueError):
    """Timing the seal cannot use; the message names the file or the problem."""


@dataclass(frozen=True)
class SealTiming:
    """Where a clip's lips are shut: ``holds`` ((start, end) seconds from the audio's start,
    in time order) and where the timing came from (``source``, for messages and records)."""
    holds: tuple
    source: str

    def summary(self) -> dict:
        return {"source": self.source, "bilabials": len(self.holds)}


def _check_holds(holds, what: str) -> tuple:
    out = []
    for h in holds:
        try:
            a, b = (float(x) for x in h)
        except (TypeError, ValueError):
            raise SealError(f"{what}: a hold is a (start, end) pair of seconds, not {h!r}") from None
        if not (math.isfinite(a) and math.isfinite(b)) or b < a:
            raise SealError(f"{what}: hold ({a!r}, {b!r}) must be finite with start <= end")
        out.append((a, b))
    return tuple(sorted(out))


def holds_from_phonemes(events, duration_s: Optional[float] = None) -> list:
    """The lip holds of espeak-ng phoneme events (gdpnet.synthesize's ``phonemes``, or
    read_phonemes' list): the holds gdpnet.phonemes.candidates gives the bilabials."""
    return [tuple(c["hold"]) for c in phonemes.candidates(events, 1000.0, ("bilabial",), duration_s)]


def holds_from_alignment(al) -> list:
    """The lip holds of an alignment (gdpnet.alignment.Alignment): each /m b p/ phone's
    span, from ``phonemes.CLOSURE_LEAD_S`` before it starts to its end."""
    return [(max(0.0, a - phonemes.CLOSURE_LEAD_S), b) for p, a, b, _ in al.phones if p in ARPABET_BILABIALS]


def read_timing(path) -> SealTiming:
    """The holds of a phoneme file (``{"phonemes": [...]}``) or an alignment file
    (``{"phones": [...]}``); SealError naming the file for anything else."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise SealError(f"phoneme timing file {path} does not exist")
    try:
        doc = jsonfile.read_json(path, "a phoneme or alignment file")
    except ValueError as exc:
        raise SealError(str(exc)) from None
    if isinstance(doc, dict) and isinstance(doc.get("phones"), list):
        try:
            al = alignment.read_alignment(path)
        except ValueError as exc:
            raise SealError(str(exc)) from None
        return SealTiming(_check_holds(holds_from_alignment(al), path), f"alignment {os.path.basename(path)}")
    if isinstance(doc, dict) and isinstance(doc.get("phonemes"), list):
        try:
            ph = phonemes.read_phonemes(path)
            holds = holds_from_phonemes(ph["phonemes"], ph.get("seconds"))
        except ValueError as exc:
            raise SealError(str(exc)) from None
        return SealTiming(_check_holds(holds, path), f"phonemes {os.path.basename(path)}")
    raise SealError(f"{path}: not a phoneme file (an object with a 'phonemes' list, as 'gdpnet speak "
                    "--phonemes' writes) nor an alignment file (an object with a 'phones' list, as "
                    "'gdpnet align-real' writes)")


def timing(source) -> SealTiming:
    """A SealTiming from ``source``: a SealTiming, the path of a phoneme or alignment file, an
    utterance (gdpnet.synthesize's dict or a phoneme file's, with 'phonemes'), an Alignment,
    or a sequence of (start, end) holds."""
    if isinstance(source, SealTiming):
        return source
    if isinstance(source, (str, os.PathLike)):
        return read_timing(source)
    if isinstance(source, alignment.Alignment):
        return SealTiming(_check_holds(holds_from_alignment(source), "alignment"), f"alignment of {source.clip}")
    if isinstance(source, dict):
        if "phonemes" not in source:
            raise SealError("phoneme timing given as a dict needs its 'phonemes' list")
        try:
            known = "seconds" in source or ("samples" in source and "sample_rate" in source)
            seconds = phonemes._utterance_seconds(source) if known else None
            holds = holds_from_phonemes(source["phonemes"], seconds)
        except ValueError as exc:
            raise SealError(f"phoneme timing: {exc}") from None
        return SealTiming(_check_holds(holds, "phoneme timing"), "phonemes")
    if isinstance(source, (list, tuple)):
        return SealTiming(_check_holds(source, "lip holds"), "holds")
    raise SealError(f"phoneme timing must be a phoneme or alignment file, an utterance or a list of "
                    f"holds, not {type(source).__name__}")


def align_transcript(audio: str, transcript: str) -> SealTiming:
    """The holds of ``transcript`` aligned to ``audio`` (any file the core decodes) with
    pocketsphinx (gdpnet.alignment); SealError saying how to install it where it is missing."""
    if not isinstance(transcript, str) or not transcript.strip():
        raise SealError("the transcript is empty")
    try:
        al = alignment.align_audio(os.fspath(audio), transcript)
    except alignment.AlignerUnavailable:
        raise SealError(f"aligning the transcript needs PyPI's pocketsphinx, which this Python cannot import: "
                        f"install it ({alignment.PIN}; 'bash scripts/real_speech_env.sh' makes .venv-align with "
                        "it), or give a phoneme or alignment file instead (--seal FILE)") from None
    except ValueError as exc:
        raise SealError(f"the transcript could not be aligned to {os.path.basename(os.fspath(audio))}: {exc}") \
            from None
    return SealTiming(_check_holds(holds_from_alignment(al), "alignment"), f"transcript ({al.aligner})")


def seal_weights(holds: Sequence, times: np.ndarray, ramp_s: Optional[float] = None) -> np.ndarray:
    """(J,) seal weight at ``times`` (seconds): 1 inside a hold, a raised cosine down to 0
    over ``ramp_s`` on either side, the largest over the holds. Holds less than ``ramp_s``
    apart are one (the lips do not part between two bilabials that close so soon)."""
    ramp_s = RAMP_S if ramp_s is None else float(ramp_s)
    t = np.asarray(times, np.float64)
    w = np.zeros(t.shape, np.float64)
    merged = []
    for a, b in sorted((float(a), float(b)) for a, b in holds):
        if merged and a - merged[-1][1] < ramp_s:
            merged[-1] = (merged[-1][0], max(merged[-1][1], b))
        else:
            merged.append((a, b))
    for a, b in merged:
        d = np.maximum(a - t, t - b)  # distance outside the hold (<= 0 inside)
        if ramp_s > 0:
            x = np.clip(d / ramp_s, 0.0, 1.0)
            w = np.maximum(w, 0.5 * (1.0 + np.cos(np.pi * x)))  # 0 from d = ramp_s on
        else:
            w = np.maximum(w, (d <= 0).astype(np.float64))
    return w.astype(np.float32)


def seal_field(template: np.ndarray, mouth_loop: Sequence[int]) -> tuple:
    """(u, closed, rig) on a head: u (N, 3) the rig's closure field per metre of lip gap it
    closes, ``closed`` the rig's lip gap with the lips shut (metres), and the MouthRig."""
    v = np.ascontiguousarray(template, np.float32)
    rig = nat.MouthRig(v, [int(i) for i in mouth_loop])
    track = np.zeros((1, 6), np.float32)
    track[0, _CLOSE] = 1.0
    shut = np.asarray(rig.animate(track, len(v)), np.float64).reshape(len(v), 3)
    rest_gap, closed = float(rig.lip_gap(v)), float(rig.lip_gap(shut.astype(np.float32)))
    drop = rest_gap - closed
    if not drop > 1e-6:
        raise SealError("the mouth rig's closure does not close this head's lips")
    return ((shut - v) / drop).astype(np.float32), closed, rig


def apply(plan, field: tuple, seal: SealTiming):
    """The bake plan ``plan`` (gdpnet.bake.BakePlan, basis layout) with the seal added as
    one more basis column (see the module docstring); ``field``: seal_field of the plan's
    template. The plan's own arrays are not changed. Timing without a bilabial adds no
    column (the record says 0 bilabials)."""
    n = plan.num_vertices
    u, closed, rig = field
    if not seal.holds:  # nothing to close: no key, but the record says the seal found nothing
        return replace(plan, seal=dict(seal.summary(), frames=0, closed_gap_mm=round(closed * 1e3, 3),
                                       largest_mm=0.0))
    t = plan.template.astype(np.float32)
    base = rig.lip_gap(t)
    g_bias = rig.lip_gap(np.ascontiguousarray(t + plan.bias.reshape(n, 3))) - base
    basis = np.asarray(plan.basis, np.float32)
    g_cols = np.array([rig.lip_gap(np.ascontiguousarray(t + basis[:, k].reshape(n, 3))) - base
                       for k in range(basis.shape[1])], np.float64)
    gaps = base + g_bias + plan.coefficients.astype(np.float64) @ g_cols
    times = np.arange(plan.num_frames, dtype=np.float64) / plan.scene_fps
    weight = seal_weights(seal.holds, times).astype(np.float64)
    amount = (weight * np.maximum(0.0, gaps - closed)).astype(np.float32)
    sealed = int(np.count_nonzero(weight >= 0.5))
    info = dict(seal.summary(), frames=sealed, closed_gap_mm=round(closed * 1e3, 3),
                largest_mm=round(float(amount.max(initial=0.0)) * 1e3, 3))
    return replace(plan, coefficients=np.ascontiguousarray(np.hstack([plan.coefficients, amount[:, None]])),
                   basis=np.ascontiguousarray(np.hstack([basis, u.reshape(3 * n, 1)])),
                   extra_columns=list(plan.extra_columns) + [COLUMN], seal=info,
                   seal_weights=weight.astype(np.float32), _scales=None)
