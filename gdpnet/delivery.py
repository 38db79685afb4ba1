"""How a synthetic sentence is delivered: silences, pauses, breaths, room tone, speaker and room.

A synthesiser reads a sentence from its first sample to its last, in one breath, in a dry
room. Human recordings start and end in silence, pause between phrases, breathe, have room
tone, and differ in vocal tract and microphone. ``render`` turns one sentence into such a
recording: it speaks each phrase separately (``speak(phrase) -> utterance dict`` as
``gdpnet.synthesize`` returns), joins the phrases with pauses, puts silence before and after,
and inserts an explicit pause event ("_") wherever the voice stops, so the articulation track
(``gdpnet.articulation_track``) brings the mouth back to rest there; the Gaussian blend of
the track makes the return gradual (about 0.1 s) rather than a snap.

Then, in this order, all drawn from the caller's generator:

* vocal-tract length: the samples are reinterpreted at ``formant_scale`` times their rate
  (every formant and the pitch move by that factor, the duration by its inverse; the phoneme
  times are scaled with it);
* a breath (band-limited noise with a rise and fall) in some pauses;
* microphone colour: a smooth random EQ curve (up to ``eq_db``), applied in the frequency domain;
* room: with ``reverb_probability``, a synthetic exponentially decaying impulse response
  (RT60 drawn from ``rt60_s``) mixed in;
* room tone: coloured noise under the whole clip at ``room_tone_db`` below the speech level.

The result is ``{'samples': float32 (S,), 'sample_rate': int, 'phonemes': [(ipa, start_s,
stressed), ...], 'delivery': dict}``, the last recording what was drawn (for corpus.json).
"""
from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Callable, Optional

import numpy as np

Utterance = dict
Speak = Callable[[str], Utterance]


@dataclass(frozen=True)
class Delivery:
    """Ranges the delivery of a sentence is drawn from (uniform unless said)."""
    lead_s: tuple = (0.2, 1.0)          # silence before the first phrase
    trail_s: tuple = (0.2, 1.0)         # silence after the last phrase
    pause_s: tuple = (0.15, 0.6)        # pause between phrases
    pause_probability: float = 0.3      # chance of a pause at a word gap chosen as a phrase break
    max_breaks: int = 2                 # phrase breaks at word gaps (besides punctuation)
    breath_probability: float = 0.5     # chance that a pause of >= 0.3 s holds a breath
    breath_db: tuple = (-34.0, -24.0)   # breath level against the speech RMS
    formant_scale: tuple = (0.92, 1.1)  # vocal-tract length factor (1 = the voice's own)
    eq_db: float = 6.0                  # largest boost or cut of the microphone EQ
    reverb_probability: float = 0.5
    rt60_s: tuple = (0.15, 0.5)
    reverb_wet: tuple = (0.08, 0.3)     # reverberant energy share
    room_tone_db: tuple = (-62.0, -42.0)  # room tone against the speech RMS
    trim_db: float = -45.0              # phrase ends: samples below this (against the peak) are silence

    def validate(self) -> None:
        for name in ("lead_s", "trail_s", "pause_s", "formant_scale", "rt60_s", "reverb_wet"):
            lo, hi = getattr(self, name)
            if not (0 <= lo <= hi):
                raise ValueError(f"delivery: {name} must be a range 0 <= low <= high, got {(lo, hi)}")
        if self.formant_scale[0] <= 0:
            raise ValueError("delivery: formant_scale must be positive")
        for name in ("pause_probability", "breath_probability", "reverb_probability"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"delivery: {name} must be in [0, 1]")


#: No added silence, pauses or colouring: the synthesiser's own reading.
DRY = Delivery(lead_s=(0, 0), trail_s=(0, 0), pause_probability=0.0, max_breaks=0, breath_probability=0.0,
               formant_scale=(1, 1), eq_db=0.0, reverb_probability=0.0, room_tone_db=(-300.0, -300.0))


def phrases(text: str, rng: np.random.Generator, d: Delivery) -> list[str]:
    """``text`` cut at commas, semicolons, colons and dashes, and at up to ``max_breaks``
    word gaps drawn with ``pause_probability`` each (at least two words either side)."""
    pieces = [p.strip() for p in re.split(r"\s*[,;:\u2013\u2014]\s*|\s+-\s+", text) if p.strip()]
    out = []
    for piece in pieces:
        words = piece.split()
        cuts = [i for i in range(2, len(words) - 1)]
        chosen = sorted(c for c in rng.permutation(cuts)[:d.max_breaks]
                        if rng.random() < d.pause_probability) if cuts else []
        start = 0
        for c in chosen:
            if c - start >= 2:
                out.append(" ".join(words[start:c]))
                start = c
        out.append(" ".join(words[start:]))
    return out


def _fft_size(n: int) -> int:
    """A fast FFT length >= n (a power of two): numpy's FFT is slow for lengths with large primes."""
    return 1 << max(1, int(np.ceil(np.log2(max(n, 2)))))


def _voiced_span(x: np.ndarray, sr: int, trim_db: float) -> tuple[int, int]:
    """First and last sample (exclusive) of ``x`` whose 10 ms envelope is above ``trim_db``
    against its peak, widened by 20 ms."""
    if x.size == 0:
        return 0, 0
    win = max(1, int(0.01 * sr))
    env = np.sqrt(np.convolve(x.astype(np.float64) ** 2, np.ones(win) / win, mode="same"))
    peak = env.max()
    if peak <= 0:
        return 0, 0
    loud = np.flatnonzero(env >= peak * 10 ** (trim_db / 20))
    pad = int(0.02 * sr)
    return max(0, int(loud[0]) - pad), min(x.size, int(loud[-1]) + 1 + pad)


def _breath(n: int, sr: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) an inhalation: noise band-limited to about 0.5-3 kHz under a raised-cosine envelope."""
    size = _fft_size(n)
    spec = np.fft.rfft(rng.standard_normal(size))
    f = np.fft.rfftfreq(size, 1 / sr)
    centre = rng.uniform(900, 1800)
    spec *= np.exp(-0.5 * (np.log(np.maximum(f, 1) / centre) / 0.6) ** 2)
    b = np.fft.irfft(spec, size)[:n]
    b *= 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(n) / max(1, n - 1))
    return b / (np.sqrt(np.mean(b ** 2)) + 1e-12)


def _eq(x: np.ndarray, sr: int, rng: np.random.Generator, db: float) -> np.ndarray:
    """``x`` through a smooth random EQ: a tilt plus two bell curves, each within ``db``."""
    if db <= 0 or x.size == 0:
        return x
    size = _fft_size(x.size)
    spec = np.fft.rfft(x, size)
    f = np.maximum(np.fft.rfftfreq(size, 1 / sr), 20.0)
    lf = np.log2(f / 1000.0)
    gain = rng.uniform(-db, db) * np.clip(lf / 3, -1, 1) / 2
    for _ in range(2):
        gain += rng.uniform(-db, db) * np.exp(-0.5 * ((lf - rng.uniform(-2.5, 2.5)) / rng.uniform(0.4, 1.2)) ** 2)
    return np.fft.irfft(spec * 10 ** (np.clip(gain, -db, db) / 20), size)[:x.size]


def _reverb(x: np.ndarray, sr: int, rng: np.random.Generator, rt60: float, wet: float) -> np.ndarray:
    """``x`` in a room: the dry signal plus its convolution with exponentially decaying noise
    (RT60 ``rt60`` s), scaled so the reverberant part carries ``wet`` of the energy."""
    n = int(rt60 * sr)
    if n < 2 or wet <= 0:
        return x
    t = np.arange(n) / sr
    ir = rng.standard_normal(n) * np.exp(-6.9078 * t / rt60)  # -60 dB at rt60
    ir[: int(0.003 * sr)] = 0  # the first reflection after 3 ms
    size = _fft_size(x.size + n - 1)
    tail = np.fft.irfft(np.fft.rfft(x, size) * np.fft.rfft(ir, size), size)[: x.size]
    ex, et = np.sum(x ** 2), np.sum(tail ** 2)
    if et <= 0:
        return x
    return np.sqrt(1 - wet) * x + np.sqrt(wet * ex / et) * tail


def _room_tone(n: int, sr: int, rng: np.random.Generator) -> np.ndarray:
    """(n,) unit-RMS noise with a 1/f-like spectrum (hum and hiss of a quiet room)."""
    size = _fft_size(n)
    spec = np.fft.rfft(rng.standard_normal(size))
    f = np.maximum(np.fft.rfftfreq(size, 1 / sr), 30.0)
    spec /= np.sqrt(f / 30.0)
    z = np.fft.irfft(spec, size)[:n]
    return z / (np.sqrt(np.mean(z ** 2)) + 1e-12)


def render(text: str, speak: Speak, rng: np.random.Generator, d: Delivery = Delivery()) -> Utterance:
    """One sentence delivered as a recording (see the module docstring)."""
    d.validate()
    parts, sr = [], None
    for phrase in phrases(text, rng, d):
        utt = speak(phrase)
        x = np.asarray(utt["samples"], np.float64)
        if sr is None:
            sr = int(utt["sample_rate"])
        elif int(utt["sample_rate"]) != sr:
            raise ValueError("delivery: the synthesiser changed its sample rate between phrases")
        a, b = _voiced_span(x, sr, d.trim_db)
        if b <= a:
            continue
        ph = [(p[0], float(p[1]) - a / sr, bool(p[2]) if len(p) > 2 else False) for p in utt["phonemes"]]
        ph = [(ipa, max(0.0, t), s) for ipa, t, s in ph if t < (b - a) / sr]
        parts.append((x[a:b], ph))
    if not parts:
        raise ValueError(f"the synthesiser produced no audible speech for {text!r}")
    lead = rng.uniform(*d.lead_s)
    trail = rng.uniform(*d.trail_s)
    pauses = [rng.uniform(*d.pause_s) for _ in parts[1:]]
    pieces, events, t = [np.zeros(int(round(lead * sr)))], [], int(round(lead * sr))
    breaths = []
    for i, (x, ph) in enumerate(parts):
        events += [(ipa, (t / sr) + pt, s) for ipa, pt, s in ph]
        pieces.append(x)
        t += x.size
        gap = int(round((pauses[i] if i < len(pauses) else trail) * sr))
        events.append(("_", t / sr, False))  # the voice stops: the mouth returns to rest
        if i < len(pauses) and gap >= int(0.3 * sr) and rng.random() < d.breath_probability:
            breaths.append((t + int(0.06 * sr), gap - int(0.12 * sr)))
        pieces.append(np.zeros(gap))
        t += gap
    y = np.concatenate(pieces)
    speech_rms = float(np.sqrt(np.mean(np.concatenate([x for x, _ in parts]) ** 2))) + 1e-12
    for start, n in breaths:
        level = speech_rms * 10 ** (rng.uniform(*d.breath_db) / 20)
        y[start:start + n] += level * _breath(n, sr, rng)
    scale = float(rng.uniform(*d.formant_scale))
    rt60, wet = float(rng.uniform(*d.rt60_s)), float(rng.uniform(*d.reverb_wet))
    reverb = rng.random() < d.reverb_probability
    y = _eq(y, sr, rng, d.eq_db)
    if reverb:
        y = _reverb(y, sr, rng, rt60, wet)
    tone_db = float(rng.uniform(*d.room_tone_db))
    y = y + speech_rms * 10 ** (tone_db / 20) * _room_tone(y.size, sr, rng)
    peak = np.abs(y).max()
    if peak > 0.99:
        y *= 0.99 / peak
    # Vocal-tract length last: the same samples at scale x the rate (times / scale).
    out_sr = int(round(sr * scale))
    events = [(ipa, round(pt / scale, 4), s) for ipa, pt, s in events]
    info = dict(phrases=len(parts), lead_s=round(lead, 3), trail_s=round(trail, 3),
                pauses_s=[round(p, 3) for p in pauses], breaths=len(breaths), formant_scale=round(scale, 4),
                reverb_rt60_s=round(rt60, 3) if reverb else 0.0, room_tone_db=round(tone_db, 1))
    return {"samples": y.astype(np.float32), "sample_rate": out_sr, "phonemes": events, "delivery": info}


def describe(d: Delivery) -> dict:
    """The settings as a JSON-ready dict (for corpus.json)."""
    return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(d).items()}
