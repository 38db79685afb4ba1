"""Speed and timing figures of every installed voice of gdpnet.voices, one JSON line per voice.

    PYTHONPATH=. /usr/bin/python3 scripts/bench_voices.py [--sentences 20] [--workers 2]

Per voice, over corpus sentences (gdpnet.synth's word lists, seeded):

- ``s_per_sentence``: median wall time of one ``synthesize`` call; ``s_per_sentence_parallel``:
  wall time per sentence of ``synthesize`` calls in ``--workers`` threads (each call runs in
  its own process for festival and flite, in a forked child for espeak-ng);
  ``s_per_sentence_many_W``: the same through ``synthesize_many`` with W workers (festival:
  one process per worker for all its texts); ``corpus_500_s``: 500 sentences at the best
  of these, the size of the synthetic corpus;
- ``audio_s``: mean length of the audio; ``rate_1.3``: length at rate 1.3 over length at 1;
- ``pause_db`` / ``vowel_db``: mean power inside the pause events and inside the vowels
  (the timing is real when the pauses are far quieter); ``shifted_pause_db``: the same
  pause intervals moved 0.25 s later (speech: loud);
- ``onset_ms``: median distance between the end of a pause event and the first frame
  within 20 dB of the loud frames (where the speech after it starts in the audio), over
  pauses followed by a vowel, nasal or liquid (a stop's closure is silent);
- ``f0_hz``: median F0 (autocorrelation, voiced frames) at pitch 0.8, 1 and 1.25.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from gdpnet import phonemes, synth, voices  # noqa: E402

VOWELS = set("aɑæɐʌɒɔoɛeəɜɚɝiɪuʊ")
SONORANT_ONSETS = VOWELS | {"m", "n", "l", "ɹ", "w", "j"}
ESPEAK_VOICES = ["en", "en+m3", "en+f2"]


def frame_db(x: np.ndarray, sr: int, hop_s=0.005, win_s=0.02) -> tuple[np.ndarray, float]:
    hop, win = int(round(hop_s * sr)), int(round(win_s * sr))
    p = np.pad(np.asarray(x, np.float64), (win // 2, win // 2))
    c = np.concatenate([[0.0], np.cumsum(p * p)])
    st = np.arange(0, len(p) - win + 1, hop)
    return 10 * np.log10(np.maximum(c[st + win] - c[st], 0) / win + 1e-12), hop / sr


def f0(x: np.ndarray, sr: int, lo=60.0, hi=400.0) -> float:
    n, hop = int(0.04 * sr), int(0.01 * sr)
    db, _ = frame_db(x, sr, 0.01, 0.04)
    loud = np.percentile(db, 90)
    out = []
    for i in range(0, len(x) - n, hop):
        if db[min(len(db) - 1, (i + n // 2) // hop)] < loud - 10:
            continue
        f = x[i:i + n] - x[i:i + n].mean()
        ac = np.correlate(f, f, "full")[n - 1:]
        a, b = int(sr / hi), int(sr / lo)
        j = a + int(np.argmax(ac[a:b]))
        if ac[0] > 0 and ac[j] > 0.5 * ac[0]:
            out.append(sr / j)
    return float(np.median(out)) if out else float("nan")


def measure(engine: str, voice: str, texts: list[str], workers: int) -> dict:
    times, utts = [], []
    for t in texts:
        t0 = time.perf_counter()
        utts.append(voices.synthesize(t, engine, voice))
        times.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    with ThreadPoolExecutor(workers) as pool:
        list(pool.map(lambda t: voices.synthesize(t, engine, voice), texts))
    parallel = (time.perf_counter() - t0) / len(texts)
    batched = {}
    for w in (1, workers):
        t0 = time.perf_counter()
        voices.synthesize_many(texts, engine, voice, workers=w)
        batched[w] = (time.perf_counter() - t0) / len(texts)
    pause, vowel, shifted, onsets, rate_ratio = [], [], [], [], []
    for t, u in zip(texts, utts):
        sp, sr = voices.event_spans(u), u["sample_rate"]
        dur = len(u["samples"]) / sr
        ps = [(a, b) for p, a, b in sp if p == "_"]
        vs = [(a, b) for p, a, b in sp if phonemes.split_segments(p)[0] in VOWELS]
        pause.append(voices.interval_power_db(u, ps))
        vowel.append(voices.interval_power_db(u, vs))
        shifted.append(voices.interval_power_db(u, [(min(a + 0.25, dur), min(b + 0.25, dur)) for a, b in ps]))
        db, dt = frame_db(u["samples"], sr)
        loud = np.percentile(db, 95)
        for k, (p, a, b) in enumerate(sp[:-1]):
            nxt = sp[k + 1][0]
            if p != "_" or phonemes.split_segments(nxt)[0] not in SONORANT_ONSETS:
                continue
            i = int(a / dt) + 2
            above = np.flatnonzero(db[i:] > loud - 20)
            if above.size:
                onsets.append(abs((i + above[0]) * dt - b) * 1000)
    for t, u in list(zip(texts, utts))[:5]:
        fast = voices.synthesize(t, engine, voice, rate=1.3)
        rate_ratio.append(len(fast["samples"]) / len(u["samples"]))
    f0s = {}
    probe = texts[0]
    for pitch in (0.8, 1.0, 1.25):
        u = voices.synthesize(probe, engine, voice, pitch=pitch)
        f0s[str(pitch)] = round(f0(u["samples"], u["sample_rate"]), 1)
    finite = lambda v: [q for q in v if math.isfinite(q)]  # noqa: E731
    return {
        "engine": engine, "voice": voice, "sentences": len(texts), "sample_rate": utts[0]["sample_rate"],
        "s_per_sentence": round(statistics.median(times), 4),
        "s_per_sentence_parallel": round(parallel, 4), "workers": workers,
        "s_per_sentence_many_1": round(batched[1], 4), f"s_per_sentence_many_{workers}": round(batched[workers], 4),
        "corpus_500_s": round(500 * min(batched.values()), 1),
        "audio_s": round(float(np.mean([len(u["samples"]) / u["sample_rate"] for u in utts])), 3),
        "rate_1.3": round(float(np.mean(rate_ratio)), 3),
        "pause_db": round(statistics.mean(finite(pause)), 1), "vowel_db": round(statistics.mean(vowel), 1),
        "shifted_pause_db": round(statistics.mean(finite(shifted)), 1),
        "pauses_per_sentence": round(float(np.mean([sum(p == "_" for p, _, _ in u["phonemes"]) for u in utts])), 2),
        "onset_ms": round(statistics.median(onsets), 1) if onsets else None, "onsets": len(onsets),
        "f0_hz": f0s, "honours_pitch": voices.honours_pitch(engine, voice),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sentences", type=int, default=20)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--engine", choices=voices.ENGINES, action="append")
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    texts = synth._sentence_pool(rng, args.sentences, set(), cover=True)
    # a comma in every other sentence, so that each voice shows pauses inside the utterance
    texts = [t.replace(" while", ", while").replace(" and ", ", and ") if k % 2 else t for k, t in enumerate(texts)]
    for engine in args.engine or voices.ENGINES:
        if not voices.available(engine):
            print(json.dumps({"engine": engine, "available": False}), flush=True)
            continue
        for voice in (ESPEAK_VOICES if engine == "espeak-ng" else voices.voices(engine)):
            print(json.dumps(measure(engine, voice, texts, args.workers), ensure_ascii=False), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
