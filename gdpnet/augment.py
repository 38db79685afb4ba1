"""Noise augmentation of the training audio.

Real recordings carry noise, other voices and clicks; the synthetic corpus is clean. For
every training sentence this module renders K degraded copies of its audio
(``AugmentConfig.copies``) and computes their feature windows; the trainer then takes each
training pair from the clean windows or from one of the copies
(``TrainConfig.augment_probability``, default 0.5), so an epoch keeps its length and its
cost.

A sentence's degradation is drawn from a generator seeded by (seed, sentence number) for
the first copy and (seed, sentence number, copy) for the others:

- ``white``: Gaussian white noise, SNR uniform in ``snr_db``;
- ``pink``: 1/f noise, same SNR range;
- ``babble``: another *training* speaker's sentence, looped to length, same SNR range;
- ``impulses``: clicks, ``impulses_per_s`` per second at ``impulse_amplitude`` of full scale.

The windows of every degraded copy are computed by the training front end (``features_fn``).

Only training audio is used (the babble comes from other training speakers), so nothing
of the validation or test speakers is seen. The evaluation's noise column (gdpnet.experiment)
uses its own fixed degradations at 10 dB on the evaluated split.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional, Sequence, Tuple

import numpy as np

from . import _native as nat

KINDS = ("white", "pink", "babble", "impulses")


@dataclass
class AugmentConfig:
    snr_db: Tuple[float, float] = (0.0, 20.0)
    impulses_per_s: Tuple[float, float] = (2.0, 16.0)
    impulse_amplitude: Tuple[float, float] = (0.3, 1.0)
    kinds: Sequence[str] = KINDS
    seed: int = 0
    copies: int = 1  # degraded renderings per sentence (K); each copy takes the next kind


def degrade(samples: np.ndarray, rate: int, kind: str, rng: np.random.Generator,
            other: Optional[np.ndarray] = None, config: AugmentConfig = AugmentConfig()) -> np.ndarray:
    """One degraded copy of ``samples`` (same length). ``other`` is the babble source."""
    x = np.asarray(samples, np.float32)
    seed = int(rng.integers(0, 2**63 - 1))
    snr = float(rng.uniform(*config.snr_db))
    if kind == "white":
        return nat.add_white_noise(x, snr, seed=seed)
    if kind == "pink":
        return nat.mix_noise(x, nat.coloured_noise(len(x), 1.0, seed=seed), snr)
    if kind == "babble":
        if other is None or len(other) == 0:
            raise ValueError("babble needs another sentence's samples")
        return nat.mix_noise(x, np.resize(np.asarray(other, np.float32), len(x)), snr)
    if kind == "impulses":
        return nat.add_impulses(x, int(rate), float(rng.uniform(*config.impulses_per_s)),
                                float(rng.uniform(*config.impulse_amplitude)), seed=seed)
    raise ValueError(f"unknown degradation '{kind}' (expected one of {', '.join(KINDS)})")


def augmented_features(ds, sequences: Sequence[tuple], features_fn: Callable[[np.ndarray, int], np.ndarray],
                       config: AugmentConfig = AugmentConfig(),
                       progress: Optional[Callable[[int, int], None]] = None) -> np.ndarray:
    """Windows of degraded audio aligned with a split built by
    ``VocaSet.build_split(..., return_info=True)``: ``sequences`` is its info['sequences']
    ((subject, sentence, start, frames) in row order). (F, W, D) for one copy, else
    (K, F, W, D) for ``config.copies`` = K: copy c of a sentence uses the kind after copy
    c - 1's (so four copies give every sentence all four kinds) and its own SNR, babble
    sentence and noise; copy 0 is the one-copy rendering."""
    for k in config.kinds:
        if k not in KINDS:
            raise ValueError(f"unknown degradation '{k}' (expected one of {', '.join(KINDS)})")
    if not sequences:
        raise ValueError("no sequences to augment")
    copies = int(config.copies)
    if not 1 <= copies <= 255:
        raise ValueError(f"augmentation copies must be 1 to 255, got {config.copies}")
    total = max(s0 + n for _, _, s0, n in sequences)
    out: Optional[np.ndarray] = None
    done = 0
    for k, (subj, sent, s0, n) in enumerate(sequences):
        entry = ds.raw_audio[subj][sent]
        samples, rate = np.asarray(entry["audio"], np.float32), int(entry["sample_rate"])
        first_kind = None
        for c in range(copies):
            rng = np.random.default_rng([config.seed, k] if c == 0 else [config.seed, k, c])
            drawn = int(rng.integers(len(config.kinds)))
            if first_kind is None:
                first_kind = drawn
            kind = config.kinds[(first_kind + c) % len(config.kinds)]
            other = None
            if kind == "babble":
                others = [i for i, s in enumerate(sequences) if s[0] != subj] or \
                         [i for i in range(len(sequences)) if i != k] or [k]
                o = sequences[others[int(rng.integers(len(others)))]]
                other = np.asarray(ds.raw_audio[o[0]][o[1]]["audio"], np.float32)
                if o[0] == subj and o[1] == sent:
                    other = other[::-1].copy()  # a one-sentence split: its reversal is the babble
            windows = features_fn(degrade(samples, rate, kind, rng, other, config), rate)
            if len(windows) < n:
                raise ValueError(f"{subj}/{sent}: degraded audio gave {len(windows)} windows, expected {n}")
            if out is None:
                out = np.empty((copies, total) + windows.shape[1:], np.float32)
            out[c, s0:s0 + n] = windows[:n]
            done += 1
            if progress:
                progress(done, len(sequences) * copies)
    return out[0] if copies == 1 else out
