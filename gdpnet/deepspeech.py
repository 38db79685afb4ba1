"""DeepSpeech feature input (VOCA-compatible windows), docs/spec.md §5.

DeepSpeech itself cannot run here; these helpers read windows that were computed
elsewhere, and turn raw DeepSpeech logits into the model's windows:

* :func:`load_windows_npy` reads an (F, 16, 29) ``.npy`` file;
* :func:`load_windows_pkl` reads VOCA's ``processed_audio_deepspeech.pkl``
  (subject -> sentence -> {'audio': (F,16,29), 'sample_rate'}) through the
  restricted unpickler of :mod:`gdpnet.pickles`;
* :func:`logits_to_windows` converts (T, 29) logits at 50 fps into (F, 16, 29)
  windows at 60 fps with ``F = round(T * 60 / 50)`` (halves round up).

Only NumPy and the standard library are used; the native module is not imported.
"""
from __future__ import annotations

import math
import os
from typing import Optional

import numpy as np

from .npyfile import check_npy
from .pickles import safe_load_pickle

NUM_CHARS = 29      # DeepSpeech v0.1.0 alphabet size (logits per step)
WINDOW = 16         # rows per window
PAD = 8             # zero rows padded at both ends; the current frame sits at row 8
INPUT_FPS = 50.0    # DeepSpeech logit rate
OUTPUT_FPS = 60.0   # model frame rate

__all__ = ["NUM_CHARS", "WINDOW", "PAD", "INPUT_FPS", "OUTPUT_FPS", "check_windows",
           "load_windows_npy", "load_windows_pkl", "logits_to_windows", "output_frame_count"]


def check_windows(array, name: str = "features", feature_dim: Optional[int] = NUM_CHARS) -> np.ndarray:
    """Validates (F, 16, feature_dim) windows and returns them as C-contiguous float32.

    Raises ValueError naming ``name``, the shape found and the shape expected, or the
    first non-finite value. ``feature_dim=None`` accepts any last dimension.
    """
    try:
        arr = np.asarray(array)
    except Exception as exc:  # ragged lists etc.
        raise ValueError(f"{name}: not an array ({exc})") from exc
    want = f"(F, {WINDOW}, {feature_dim if feature_dim is not None else 'D'})"
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating)
                                   or np.issubdtype(arr.dtype, np.integer)):
        raise ValueError(f"{name}: expected a numeric array of shape {want}, found dtype {arr.dtype}")
    if (arr.ndim != 3 or arr.shape[1] != WINDOW
            or (feature_dim is not None and arr.shape[2] != feature_dim)):
        raise ValueError(f"{name}: windows have shape {tuple(arr.shape)}, expected {want}")
    if arr.shape[0] == 0:
        raise ValueError(f"{name}: no windows (shape {tuple(arr.shape)}, expected {want} with F > 0)")
    if arr.shape[2] == 0:
        raise ValueError(f"{name}: windows have shape {tuple(arr.shape)}, expected {want} with D > 0")
    out = np.ascontiguousarray(arr, dtype=np.float32)
    finite = np.isfinite(out)
    if not finite.all():
        f, r, c = (int(v) for v in np.argwhere(~finite)[0])
        raise ValueError(f"{name}: non-finite value {out[f, r, c]} at window {f}, row {r}, "
                         f"feature {c} ({int((~finite).sum())} non-finite values in all)")
    if not np.isfinite(arr).all():  # finite in float64 but overflowing float32
        raise ValueError(f"{name}: values overflow float32")
    return out


def load_windows_npy(path: str) -> np.ndarray:
    """Reads (F, 16, 29) DeepSpeech windows from a ``.npy`` file (no pickled objects)."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise ValueError(f"{path}: no such DeepSpeech feature file")
    check_npy(path)  # the header before np.load allocates what it claims
    try:
        arr = np.load(path, allow_pickle=False)
    except Exception as exc:
        raise ValueError(f"{path}: not a readable .npy array ({exc})") from exc
    return check_windows(arr, os.path.basename(path))


def _sentence_entry(entry, where: str, feature_dim: Optional[int] = NUM_CHARS) -> np.ndarray:
    if isinstance(entry, dict):
        if "audio" not in entry:
            raise ValueError(f"{where}: entry has no 'audio' key (keys: {sorted(map(str, entry))})")
        entry = entry["audio"]
    return check_windows(entry, where, feature_dim)


def load_windows_pkl(path: str, subject: Optional[str] = None, sentence: Optional[str] = None,
                     data: Optional[dict] = None, feature_dim: Optional[int] = NUM_CHARS):
    """Reads VOCA's ``processed_audio_deepspeech.pkl`` with the restricted unpickler.

    With ``subject`` and ``sentence``: returns that sentence's (F, 16, 29) float32 windows.
    With only ``subject``: returns {sentence: windows} for that subject.
    With neither: returns {subject: {sentence: windows}} for the whole file.
    ``data`` may pass an already unpickled file (so a large pickle is read once);
    ``feature_dim`` is the width the windows must have (None: any).
    """
    name = os.path.basename(os.fspath(path)) if path is not None else "processed_audio_deepspeech.pkl"
    if data is None:
        data = safe_load_pickle(path)
    if not isinstance(data, dict):
        raise ValueError(f"{name}: expected a dict subject -> sentence -> {{'audio', 'sample_rate'}}, "
                         f"found {type(data).__name__}")

    def subject_dict(subj):
        if subj not in data:
            raise ValueError(f"{name}: no subject '{subj}' (found {len(data)} subjects)")
        sd = data[subj]
        if not isinstance(sd, dict):
            raise ValueError(f"{name}: subject '{subj}' holds {type(sd).__name__}, expected a dict")
        return sd

    if sentence is not None and subject is None:
        raise ValueError("load_windows_pkl: a sentence needs its subject")
    if subject is not None:
        sd = subject_dict(subject)
        if sentence is not None:
            if sentence not in sd:
                raise ValueError(f"{name}: subject '{subject}' has no sentence '{sentence}'")
            return _sentence_entry(sd[sentence], f"{name}: {subject}/{sentence}", feature_dim)
        return {s: _sentence_entry(e, f"{name}: {subject}/{s}", feature_dim) for s, e in sd.items()}
    return {subj: {s: _sentence_entry(e, f"{name}: {subj}/{s}", feature_dim) for s, e in subject_dict(subj).items()}
            for subj in data}


def output_frame_count(steps: int, fps_in: float = INPUT_FPS, fps_out: float = OUTPUT_FPS) -> int:
    """Frames at ``fps_out`` for ``steps`` logits at ``fps_in``: round(steps * fps_out / fps_in),
    halves rounded up (so 5 logits at 50 fps give 6 frames, 1 gives 1)."""
    return int(math.floor(steps * float(fps_out) / float(fps_in) + 0.5))


def logits_to_windows(logits, fps_in: float = INPUT_FPS, fps_out: float = OUTPUT_FPS,
                      num_frames: Optional[int] = None) -> np.ndarray:
    """Turns raw DeepSpeech logits (T, 29) at ``fps_in`` into (F, 16, 29) windows at ``fps_out``.

    Each feature is linearly interpolated from input times j / fps_in to output times
    k / fps_out (values beyond the last logit hold the edge value); the interpolated
    (F, 29) sequence is padded with 8 zero rows at both ends and window k is rows
    k..k+15 of the padded sequence, so its row 8 is output frame k.
    ``F = num_frames`` when given (e.g. the mesh frame count), else round(T * fps_out / fps_in).
    """
    arr = np.asarray(logits, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != NUM_CHARS or arr.shape[0] == 0:
        raise ValueError(f"DeepSpeech logits have shape {tuple(np.shape(logits))}, "
                         f"expected (T, {NUM_CHARS}) with T > 0")
    if not np.isfinite(arr).all():
        raise ValueError("DeepSpeech logits contain non-finite values")
    if fps_in <= 0 or fps_out <= 0:
        raise ValueError("frame rates must be positive")
    t = arr.shape[0]
    f = output_frame_count(t, fps_in, fps_out) if num_frames is None else int(num_frames)
    if f <= 0:
        raise ValueError(f"number of output frames must be positive (got {f})")
    src = np.arange(t, dtype=np.float64) / fps_in
    dst = np.arange(f, dtype=np.float64) / fps_out
    inter = np.empty((f, NUM_CHARS), np.float64)
    for c in range(NUM_CHARS):
        inter[:, c] = np.interp(dst, src, arr[:, c])  # np.interp holds the edge values
    padded = np.zeros((f + 2 * PAD, NUM_CHARS), np.float32)
    padded[PAD:PAD + f] = inter
    idx = np.arange(f)[:, None] + np.arange(WINDOW)[None, :]
    return np.ascontiguousarray(padded[idx])
