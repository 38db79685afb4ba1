"""VOCASET reader and the official split (docs/spec.md §5).

A VOCASET folder holds::

    data_verts.npy                   (frames, 5023, 3), float64 metres, ~15 GB: memory-mapped
    templates.pkl                    subject -> (5023, 3)
    raw_audio_fixed.pkl              subject -> sentence -> {'audio': 1-D samples, 'sample_rate'}
    subj_seq_to_idx.pkl              subject -> sentence -> frame -> row of data_verts
    processed_audio_deepspeech.pkl   subject -> sentence -> {'audio': (F,16,D) DeepSpeech windows,
                                     'sample_rate'}  (optional)

The pickles were written by Python 2 and are read with :func:`safe_load_pickle`, a
restricted unpickler that only builds dicts, lists, tuples, numbers, strings and NumPy
arrays (gdpnet.pickles). :class:`VocaSet` builds per-split arrays in the layout
``gdpnet.Trainer`` takes.

This module needs only NumPy and the standard library; it does not import the native core.
"""
from __future__ import annotations

import os
import warnings
import zipfile
import zlib
from typing import Callable, Dict, List, Optional, Sequence, Tuple, Union

import numpy as np

from . import deepspeech as _ds
from .npyfile import check_npy, check_npz
from .pickles import UnsafePickleError, safe_load_pickle, safe_loads_pickle

__all__ = [
    "TRAIN_SUBJECTS", "VAL_SUBJECTS", "TEST_SUBJECTS", "SPLITS", "UnsafePickleError",
    "VocasetWarning", "safe_load_pickle", "safe_loads_pickle", "sentence_key", "split_sentences",
    "VocaSet", "load_split", "load_cached_split",
]

TRAIN_SUBJECTS = (
    "FaceTalk_170728_03272_TA", "FaceTalk_170904_00128_TA", "FaceTalk_170725_00137_TA",
    "FaceTalk_170915_00223_TA", "FaceTalk_170811_03274_TA", "FaceTalk_170913_03279_TA",
    "FaceTalk_170904_03276_TA", "FaceTalk_170912_03278_TA",
)  # one-hot identity order 0..7
VAL_SUBJECTS = ("FaceTalk_170811_03275_TA", "FaceTalk_170908_03277_TA")
TEST_SUBJECTS = ("FaceTalk_170809_00138_TA", "FaceTalk_170731_00024_TA")

SPLITS = {
    "train": (TRAIN_SUBJECTS, tuple(range(1, 41))),
    "val": (VAL_SUBJECTS, tuple(range(21, 41))),
    "test": (TEST_SUBJECTS, tuple(range(21, 41))),
}

VERTS_FILE = "data_verts.npy"
TEMPLATES_FILE = "templates.pkl"
RAW_AUDIO_FILE = "raw_audio_fixed.pkl"
INDEX_FILE = "subj_seq_to_idx.pkl"
DEEPSPEECH_FILE = "processed_audio_deepspeech.pkl"

TRAINER_KEYS = ("features", "vertices", "templates", "template_index", "identity", "sequence_start")


class VocasetWarning(UserWarning):
    """A recoverable problem in a VOCASET folder (skipped sentence, trimmed frames)."""


# ---------------------------------------------------------------------------------------
# Split

def sentence_key(number: int) -> str:
    """VOCASET's sentence key: 1 -> 'sentence01'."""
    return f"sentence{int(number):02d}"


def split_sentences(split: str) -> List[Tuple[str, str]]:
    """(subject, sentence) pairs of the official split, subjects in the order of docs/spec.md §5."""
    if split not in SPLITS:
        raise ValueError(f"unknown split '{split}' (expected one of {', '.join(SPLITS)})")
    subjects, numbers = SPLITS[split]
    return [(s, sentence_key(n)) for s in subjects for n in numbers]


def _to_int(key, where):
    try:
        return int(key)
    except (TypeError, ValueError):
        raise ValueError(f"{where}: frame key {key!r} is not an integer") from None


FeaturesFn = Callable[[np.ndarray, int], np.ndarray]


def _check_corpus(corpus, path: str) -> None:
    """The parts of a synthetic corpus's corpus.json the reader uses: "split" (name ->
    list of subjects, "train" among them), "fps" (a positive frame rate) and
    "lip_vertices" (vertex indices), the last two optional. ValueError naming the file."""
    def bad(what):
        return ValueError(f"{path}: not a valid corpus description ({what})")
    if not isinstance(corpus, dict) or not isinstance(corpus.get("split"), dict) or "train" not in corpus["split"]:
        raise bad("an object with a 'split' object of subject lists, 'train' among them")
    for name, subjects in corpus["split"].items():
        if not isinstance(subjects, list) or not all(isinstance(s, str) for s in subjects):
            raise bad(f"split '{name}' is not a list of subject names")
    fps = corpus.get("fps", 60.0)
    if isinstance(fps, bool) or not isinstance(fps, (int, float)) or not 0 < fps < float("inf"):
        raise bad(f"fps {fps!r} is not a positive frame rate")
    lips = corpus.get("lip_vertices", [])
    if not isinstance(lips, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in lips):
        raise bad("lip_vertices is not a list of vertex indices")


class VocaSet:
    """An opened VOCASET folder.

    ``VocaSet(root)`` checks that the files exist, memory-maps ``data_verts.npy`` and reads
    the small pickles (templates, index); the audio pickles are read on first use.
    ``build_split('train')`` returns the dict ``gdpnet.Trainer`` takes.
    """

    def __init__(self, root):
        self.root = os.fspath(root)
        if not os.path.isdir(self.root):
            raise ValueError(f"{self.root}: not a VOCASET folder (no such directory)")
        for f in (VERTS_FILE, TEMPLATES_FILE, INDEX_FILE):
            if not os.path.isfile(self._path(f)):
                raise ValueError(f"{self.root}: missing VOCASET file {f}")
        try:
            self.verts = np.load(self._path(VERTS_FILE), mmap_mode="r", allow_pickle=False)
        except Exception as exc:
            raise ValueError(f"{VERTS_FILE}: cannot memory-map ({exc})") from exc
        if self.verts.ndim != 3 or self.verts.shape[2] != 3 or self.verts.shape[0] == 0:
            raise ValueError(f"{VERTS_FILE}: shape {tuple(self.verts.shape)}, expected (frames, N, 3)")
        if not np.issubdtype(self.verts.dtype, np.floating):
            raise ValueError(f"{VERTS_FILE}: dtype {self.verts.dtype}, expected floating point")
        self.num_vertices = int(self.verts.shape[1])
        self.templates = self._load_templates()
        self.index = self._load_index()
        self._raw_audio = None
        self._stored: Dict[str, dict] = {}
        self.warnings: List[str] = []

    # -- files --------------------------------------------------------------------------
        # A synthetic corpus (gdpnet.synth) names its own split and training subjects.
        self.corpus = None
        self.train_subjects = list(TRAIN_SUBJECTS)
        cpath = self._path("corpus.json")
        if os.path.isfile(cpath):
            from .jsonfile import read_json

            corpus = read_json(cpath, "a valid corpus description")
            _check_corpus(corpus, cpath)
            self.train_subjects = [str(x) for x in corpus["split"]["train"]]
            self.corpus = corpus

    def _path(self, f):
        return os.path.join(self.root, f)

    def _load_templates(self) -> Dict[str, np.ndarray]:
        raw = safe_load_pickle(self._path(TEMPLATES_FILE))
        if not isinstance(raw, dict):
            raise ValueError(f"{TEMPLATES_FILE}: expected a dict subject -> (N,3), found {type(raw).__name__}")
        out = {}
        for subj, t in raw.items():
            a = np.asarray(t)
            if a.shape != (self.num_vertices, 3):
                raise ValueError(f"{TEMPLATES_FILE}: template of '{subj}' has shape {a.shape}, "
                                 f"expected ({self.num_vertices}, 3) to match {VERTS_FILE}")
            out[subj] = np.ascontiguousarray(a, dtype=np.float32)
        return out

    def _load_index(self):
        raw = safe_load_pickle(self._path(INDEX_FILE))
        if not isinstance(raw, dict):
            raise ValueError(f"{INDEX_FILE}: expected a dict subject -> sentence -> frame -> row")
        return raw

    @property
    def raw_audio(self) -> dict:
        if self._raw_audio is None:
            if not os.path.isfile(self._path(RAW_AUDIO_FILE)):
                raise ValueError(f"{self.root}: missing VOCASET file {RAW_AUDIO_FILE} "
                                 "(needed to compute features from audio)")
            raw = safe_load_pickle(self._path(RAW_AUDIO_FILE))
            if not isinstance(raw, dict):  # checked before it is kept: a second call must see it too
                raise ValueError(f"{RAW_AUDIO_FILE}: expected a dict subject -> sentence -> audio")
            self._raw_audio = raw
        return self._raw_audio

    def stored_windows(self, name: str = DEEPSPEECH_FILE) -> dict:
        """A file of the folder holding precomputed feature windows (subject -> sentence ->
        {'audio': windows}), read on first use."""
        if name not in self._stored:
            if not os.path.isfile(self._path(name)):
                raise ValueError(f"{self.root}: missing {name} (pass features_fn to "
                                 "compute features from raw_audio_fixed.pkl instead)")
            data = safe_load_pickle(self._path(name))
            if not isinstance(data, dict):
                raise ValueError(f"{name}: expected a dict subject -> sentence -> windows")
            self._stored[name] = data
        return self._stored[name]

    @property
    def deepspeech(self) -> dict:
        """processed_audio_deepspeech.pkl (VOCA's DeepSpeech windows)."""
        return self.stored_windows(DEEPSPEECH_FILE)

    def _warn(self, msg):
        self.warnings.append(msg)
        warnings.warn(msg, VocasetWarning, stacklevel=3)

    # -- per sentence -------------------------------------------------------------------
    def sentence_rows(self, subject: str, sentence: str) -> np.ndarray:
        """Rows of data_verts for the sentence's mesh frames, in frame order (int64)."""
        if subject not in self.index:
            raise ValueError(f"{INDEX_FILE}: no subject '{subject}'")
        seqs = self.index[subject]
        if not isinstance(seqs, dict) or sentence not in seqs:
            raise ValueError(f"{INDEX_FILE}: subject '{subject}' has no sentence '{sentence}'")
        frames = seqs[sentence]
        where = f"{INDEX_FILE}: {subject}/{sentence}"
        if isinstance(frames, dict):
            items = sorted((_to_int(k, where), v) for k, v in frames.items())
            keys = [k for k, _ in items]
            if len(set(keys)) != len(keys):
                raise ValueError(f"{where}: duplicate frame numbers")
            rows = [v for _, v in items]
        else:  # a list/array of rows in frame order
            rows = list(np.asarray(frames).reshape(-1))
        if not rows:
            raise ValueError(f"{where}: no frames")
        try:
            rows = np.asarray([int(r) for r in rows], dtype=np.int64)
        except (TypeError, ValueError):
            raise ValueError(f"{where}: rows must be integers") from None
        bad = (rows < 0) | (rows >= self.verts.shape[0])
        if bad.any():
            raise ValueError(f"{where}: row {int(rows[bad][0])} out of range for {VERTS_FILE} with "
                             f"{self.verts.shape[0]} frames")
        return rows

    def sentence_vertices(self, subject: str, sentence: str) -> np.ndarray:
        """The sentence's meshes (frames, N, 3) float32, read from the memory map."""
        rows = self.sentence_rows(subject, sentence)
        return self._gather(rows)

    def _gather(self, rows, out=None):
        # Sorted unique reads keep the access pattern sequential on the memory map.
        uniq, inv = np.unique(rows, return_inverse=True)
        block = np.asarray(self.verts[uniq], dtype=np.float32)
        if not np.isfinite(block).all():
            raise ValueError(f"{VERTS_FILE}: non-finite vertex values in rows {uniq[0]}..{uniq[-1]}")
        if out is None:
            return block[inv]
        out[...] = block[inv]
        return out

    def sentence_features(self, subject: str, sentence: str, features_fn: Optional[FeaturesFn] = None, *,
                          windows_file: str = DEEPSPEECH_FILE) -> np.ndarray:
        """(F, 16, D) float32 windows: from ``features_fn(samples, sample_rate)`` on the raw
        audio, or when ``features_fn`` is None from ``windows_file`` (a file of precomputed
        windows; by default processed_audio_deepspeech.pkl)."""
        where = f"{subject}/{sentence}"
        if features_fn is None:
            stored = self.stored_windows(windows_file)
            if subject not in stored:
                raise ValueError(f"{windows_file}: no subject '{subject}'")
            if not isinstance(stored[subject], dict):
                raise ValueError(f"{windows_file}: subject '{subject}' holds {type(stored[subject]).__name__}, "
                                 "expected a dict sentence -> windows")
            if sentence not in stored[subject]:
                raise ValueError(f"{windows_file}: subject '{subject}' has no sentence '{sentence}'")
            # VOCA's file holds DeepSpeech windows: their width is checked here too.
            dim = _ds.NUM_CHARS if windows_file == DEEPSPEECH_FILE else None
            return _ds.load_windows_pkl(windows_file, subject, sentence, data=stored, feature_dim=dim)
        audio = self.raw_audio
        if subject not in audio:
            raise ValueError(f"{RAW_AUDIO_FILE}: no subject '{subject}'")
        if not isinstance(audio[subject], dict):
            raise ValueError(f"{RAW_AUDIO_FILE}: subject '{subject}' holds {type(audio[subject]).__name__}, "
                             "expected a dict sentence -> audio")
        if sentence not in audio[subject]:
            raise ValueError(f"{RAW_AUDIO_FILE}: subject '{subject}' has no sentence '{sentence}'")
        entry = audio[subject][sentence]
        if not isinstance(entry, dict) or "audio" not in entry or "sample_rate" not in entry:
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: expected {{'audio', 'sample_rate'}}")
        try:
            samples = np.asarray(entry["audio"])
        except ValueError as exc:  # ragged lists
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: audio is not an array ({exc})") from None
        if samples.ndim != 1 or samples.size == 0:
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: audio has shape {samples.shape}, "
                             "expected non-empty 1-D samples")
        if not (np.issubdtype(samples.dtype, np.integer) or np.issubdtype(samples.dtype, np.floating)):
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: audio of dtype {samples.dtype}, expected numbers")
        rate = entry["sample_rate"]
        if isinstance(rate, bool) or not isinstance(rate, (int, float, np.integer, np.floating)) \
                or not np.isfinite(rate):
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: sample rate {rate!r} is not a number")
        rate = int(rate)
        if rate <= 0:
            raise ValueError(f"{RAW_AUDIO_FILE}: {where}: sample rate {rate}")
        return _ds.check_windows(features_fn(samples, rate), f"features of {where}", feature_dim=None)

    # -- split --------------------------------------------------------------------------
    def split_sentences(self, split: str) -> List[Tuple[str, str]]:
        """(subject, sentence) pairs of a split: VOCASET's official split, or for a synthetic
        corpus (a corpus.json beside the files) the split it was generated with, its
        subjects' sentences in the index in sentence order."""
        if self.corpus is None:
            return split_sentences(split)
        if split not in self.corpus["split"]:
            raise ValueError(f"unknown split '{split}' (expected train, val or test)")
        return [(subj, sent) for subj in self.corpus["split"][split]
                for sent in sorted(self.index.get(subj, {}))]

    def available(self, split: str) -> List[Tuple[str, str]]:
        """The split's (subject, sentence) pairs that the index holds. A missing subject is an
        error; missing sentences (VOCASET lacks a few) are skipped with a warning."""
        pairs, missing = [], {}
        for subj, sent in self.split_sentences(split):
            if subj not in self.index:
                raise ValueError(f"{INDEX_FILE}: no subject '{subj}' (needed by the {split} split)")
            if subj not in self.templates:
                raise ValueError(f"{TEMPLATES_FILE}: no subject '{subj}' (needed by the {split} split)")
            if sent not in self.index[subj]:
                missing.setdefault(subj, []).append(sent[len("sentence"):])
                continue
            pairs.append((subj, sent))
        for subj, nums in missing.items():
            self._warn(f"{INDEX_FILE}: {subj} lacks sentences {', '.join(nums)} of the {split} "
                       "split; skipped")
        return pairs

    def build_split(self, split: str, features_fn: Optional[FeaturesFn] = None, *,
                    windows_file: str = DEEPSPEECH_FILE, unseen_identity: Union[int, str] = 0, cache_dir=None,
                    sentences: Optional[Sequence[Tuple[str, str]]] = None,
                    return_info: bool = False):
        """Arrays of one split in ``gdpnet.Trainer``'s layout.

        features (F,16,D) float32, vertices (F,N,3) float32, templates (T,N,3) float32 (the
        split's subjects in order), template_index (F,) int32, identity (F,) int32 (training
        subjects 0..7 in the order of docs/spec.md §5; val/test subjects get ``unseen_identity``, an index
        or a training subject's name), sequence_start (F,) uint8. ``features_fn`` and
        ``windows_file`` say where the windows come from, as in :meth:`sentence_features`.

        Mesh frame i pairs with window i; when a sentence's counts differ the common prefix is
        kept and a warning recorded. With ``cache_dir`` the vertices are written batch by
        batch to ``<cache_dir>/<split>_vertices.npy`` (float32) and returned memory-mapped;
        the other arrays go to ``<split>_arrays.npz`` (see :func:`load_cached_split`).
        ``return_info`` also returns {'subjects', 'sequences': [(subject, sentence, start,
        frames)], 'warnings'}.
        """
        if isinstance(unseen_identity, str):
            if unseen_identity not in self.train_subjects:
                raise ValueError(f"unseen_identity '{unseen_identity}' is not a training subject")
            unseen_identity = self.train_subjects.index(unseen_identity)
        unseen_identity = int(unseen_identity)
        if not 0 <= unseen_identity < len(self.train_subjects):
            raise ValueError(f"unseen_identity {unseen_identity} out of range 0..{len(self.train_subjects) - 1}")
        pairs = list(sentences) if sentences is not None else self.available(split)
        subjects: List[str] = []
        feats, rows_all, seqs = [], [], []
        start = 0
        dim = None
        for subj, sent in pairs:
            if subj not in self.templates:
                raise ValueError(f"{TEMPLATES_FILE}: no subject '{subj}'")
            rows = self.sentence_rows(subj, sent)
            try:
                f = self.sentence_features(subj, sent, features_fn, windows_file=windows_file)
            except ValueError as exc:
                msg = str(exc)
                if (" no sentence " in msg) and sentences is None:
                    self._warn(f"{msg}; skipped")
                    continue
                raise
            if dim is None:
                dim = f.shape[2]
            elif f.shape[2] != dim:
                raise ValueError(f"features of {subj}/{sent} have {f.shape[2]} features per row, "
                                 f"earlier sentences {dim}")
            n = min(len(rows), len(f))
            if len(rows) != len(f):
                self._warn(f"{subj}/{sent}: {len(rows)} mesh frames but {len(f)} feature windows; "
                           f"kept the first {n}")
            if subj not in subjects:
                subjects.append(subj)
            feats.append(f[:n])
            rows_all.append(rows[:n])
            seqs.append((subj, sent, start, n))
            start += n
        if start == 0:
            raise ValueError(f"{self.root}: the {split} split has no usable frames")

        total = start
        tidx = np.empty(total, np.int32)
        ident = np.empty(total, np.int32)
        starts = np.zeros(total, np.uint8)
        for subj, _, s0, n in seqs:
            tidx[s0:s0 + n] = subjects.index(subj)
            ident[s0:s0 + n] = (self.train_subjects.index(subj) if subj in self.train_subjects
                                else unseen_identity)
            starts[s0] = 1
        templates = np.stack([self.templates[s] for s in subjects]).astype(np.float32)

        shape = (total, self.num_vertices, 3)
        if cache_dir is not None:
            cache_dir = os.fspath(cache_dir)
            os.makedirs(cache_dir, exist_ok=True)
            vpath = os.path.join(cache_dir, f"{split}_vertices.npy")
            tmp = vpath + ".partial.npy"
            mm = np.lib.format.open_memmap(tmp, mode="w+", dtype=np.float32, shape=shape)
            for (_, _, s0, n), rows in zip(seqs, rows_all):
                self._gather(rows, out=mm[s0:s0 + n])
            mm.flush()
            del mm
            os.replace(tmp, vpath)
            vertices = np.load(vpath, mmap_mode="r")
        else:
            vertices = np.empty(shape, np.float32)
            for (_, _, s0, n), rows in zip(seqs, rows_all):
                self._gather(rows, out=vertices[s0:s0 + n])

        data = {
            "features": np.ascontiguousarray(np.concatenate(feats), dtype=np.float32),
            "vertices": vertices,
            "templates": templates,
            "template_index": tidx,
            "identity": ident,
            "sequence_start": starts,
        }
        info = {"subjects": subjects, "sequences": seqs, "warnings": list(self.warnings)}
        if cache_dir is not None:
            np.savez(os.path.join(cache_dir, f"{split}_arrays.npz"),
                     **{k: v for k, v in data.items() if k != "vertices"},
                     subjects=np.asarray(subjects),
                     seq_subject=np.asarray([s[0] for s in seqs]),
                     seq_sentence=np.asarray([s[1] for s in seqs]),
                     seq_start=np.asarray([s[2] for s in seqs], np.int64),
                     seq_frames=np.asarray([s[3] for s in seqs], np.int64))
        return (data, info) if return_info else data


def load_split(root, split: str, features_fn: Optional[FeaturesFn] = None, **options):
    """``VocaSet(root).build_split(split, features_fn, **options)``."""
    return VocaSet(root).build_split(split, features_fn, **options)


def load_cached_split(cache_dir, split: str, return_info: bool = False):
    """Reopens a split written by ``build_split(..., cache_dir=...)``; vertices memory-mapped."""
    cache_dir = os.fspath(cache_dir)
    vpath = os.path.join(cache_dir, f"{split}_vertices.npy")
    apath = os.path.join(cache_dir, f"{split}_arrays.npz")
    for p in (vpath, apath):
        if not os.path.isfile(p):
            raise ValueError(f"{p}: no cached {split} split")
    check_npy(vpath)
    members = check_npz(apath)
    keys = [k for k in TRAINER_KEYS if k != "vertices"] + ["subjects", "seq_subject", "seq_sentence",
                                                           "seq_start", "seq_frames"]
    missing = [k for k in keys if k + ".npy" not in members]
    if missing:
        raise ValueError(f"{apath}: not a cached split (no array {', '.join(missing)})")
    damaged = (ValueError, TypeError, OSError, EOFError, zipfile.BadZipFile, zlib.error)
    try:
        vertices = np.load(vpath, mmap_mode="r", allow_pickle=False)
    except damaged as exc:
        raise ValueError(f"{vpath}: damaged cached {split} vertices ({type(exc).__name__}: {exc})") from None
    try:
        with np.load(apath, allow_pickle=False) as z:
            data = {k: z[k] for k in TRAINER_KEYS if k != "vertices"}
            info = {"subjects": [str(s) for s in z["subjects"]],
                    "sequences": [(str(a), str(b), int(c), int(d)) for a, b, c, d in
                                  zip(z["seq_subject"], z["seq_sentence"], z["seq_start"], z["seq_frames"])],
                    "warnings": []}
    except damaged as exc:
        raise ValueError(f"{apath}: damaged cached {split} split ({type(exc).__name__}: {exc})") from None
    if vertices.ndim != 3 or data["features"].ndim != 3:
        raise ValueError(f"{vpath}: cached vertices {vertices.shape} and features {data['features'].shape} "
                         "are not (F, N, 3) and (F, 16, D)")
    data["vertices"] = vertices
    if vertices.shape[0] != data["features"].shape[0]:
        raise ValueError(f"{vpath}: {vertices.shape[0]} frames but the cached features have "
                         f"{data['features'].shape[0]}")
    return (data, info) if return_info else data
