"""The fuzz targets of the Python-side readers: one function per reader, bytes in.

Each target writes its input where the reader expects a file (a scratch folder per
process), calls the real reader and returns normally when the reader either accepts
the file or refuses it with its documented error (ValueError and its subclasses, whose
message must name the file). Anything else escapes: another exception type, a
ValueError raised from a MemoryError, a result of the wrong form, or an import a
hostile pickle caused. ``fuzz/python/fuzz_<target>.py`` runs one target
under atheris; tests/test_fuzz_regressions.py replays the corpus and regressions
through the same functions without it.

    TARGETS[name](data)      # raises on a finding
"""
from __future__ import annotations

import atexit
import codecs
import io
import os
import pickle
import shutil
import sys
import tempfile
from typing import Callable, Dict, Optional

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from gdpnet import alignment, deepspeech, jsonfile, lipseal, phonemes, pickles, ready, realclips, vocaset  # noqa: E402

#: Subjects and sizes of the small VOCASET folders the targets build.
SUBJECT = vocaset.TRAIN_SUBJECTS[0]
SENTENCE = "sentence01"
N_VERTS = 4
FRAMES = 3


class Finding(AssertionError):
    """A reader misbehaved on an input (the message says how)."""


_scratch = None


def scratch() -> str:
    """An empty scratch folder for this process (emptied on each call)."""
    global _scratch
    if _scratch is None or not os.path.isdir(_scratch):
        _scratch = tempfile.mkdtemp(prefix="gdpnet-pyfuzz-")
        atexit.register(shutil.rmtree, _scratch, True)
    for name in os.listdir(_scratch):
        p = os.path.join(_scratch, name)
        shutil.rmtree(p) if os.path.isdir(p) and not os.path.islink(p) else os.remove(p)
    return _scratch


def write(folder: str, name: str, data: bytes) -> str:
    path = os.path.join(folder, name)
    with open(path, "wb") as f:
        f.write(data)
    return path


def refused(exc: BaseException, *names: str) -> None:
    """Checks that a refusal is the documented kind: a ValueError, not one standing for a
    MemoryError (the reader tried an allocation the file's size does not justify), whose
    message names one of ``names`` (the file)."""
    if not isinstance(exc, ValueError):
        raise exc
    link = exc
    while link is not None:
        if isinstance(link, MemoryError):
            raise Finding(f"refusal hides a MemoryError: {exc}") from exc
        link = link.__cause__ if link.__cause__ is not None else link.__context__
    msg = str(exc)
    if names and not any(n in msg for n in names):
        raise Finding(f"the message does not name the file ({', '.join(names)}): {msg}") from exc


# --- pickles ----------------------------------------------------------------------------------

# The codecs the unpickler may look up (Python 2 strings, _codecs.encode): imported here so
# that any module import during unpickling is a finding.
for _codec in ("latin1", "utf-8", "ascii", "raw_unicode_escape"):
    codecs.lookup(_codec)

_PLAIN = (type(None), bool, int, float, complex, str, bytes, bytearray, np.ndarray, np.generic, np.dtype)


def _check_plain(obj) -> None:
    """The unpickled object holds only plain data (what pickles.py admits)."""
    stack = [obj]
    seen = 0
    while stack:
        o = stack.pop()
        seen += 1
        if isinstance(o, dict):
            stack.extend(o.keys())
            stack.extend(o.values())
        elif isinstance(o, (list, tuple, set, frozenset)):
            stack.extend(o)
        elif not isinstance(o, _PLAIN):
            raise Finding(f"the restricted unpickler built a {type(o).__module__}.{type(o).__name__}")
        elif isinstance(o, np.ndarray) and o.dtype.hasobject:
            stack.extend(o.reshape(-1).tolist() if o.size < 10000 else [])
        if seen > 1_000_000:
            return


def pickle_bytes(data: bytes) -> None:
    """safe_loads_pickle (bytes in memory) and safe_load_pickle (a file) on ``data``."""
    before = set(sys.modules)
    folder = scratch()
    path = write(folder, "input.pkl", data)
    results = []
    for load in (lambda: pickles.safe_loads_pickle(data, "input.pkl"), lambda: pickles.safe_load_pickle(path)):
        try:
            results.append(load())
        except Exception as exc:  # noqa: BLE001 - sorted by refused()
            refused(exc, "input.pkl")
    new = set(sys.modules) - before
    if new:
        raise Finding(f"unpickling imported {sorted(new)}")
    for r in results:
        _check_plain(r)


# --- VOCASET folders and DeepSpeech pickles -------------------------------------------------

def pickle_dumps(obj) -> bytes:
    return pickle.dumps(obj, protocol=2)


def vocaset_folder(folder: str, replace: Optional[Dict[str, bytes]] = None) -> str:
    """Writes a one-subject, one-sentence VOCASET folder (every file of vocaset.py's
    docstring) into ``folder``; ``replace`` maps file names to other bytes."""
    verts = np.arange(FRAMES * N_VERTS * 3, dtype=np.float64).reshape(FRAMES, N_VERTS, 3) * 1e-3
    files = {
        vocaset.TEMPLATES_FILE: pickle_dumps({SUBJECT: verts[0]}),
        vocaset.INDEX_FILE: pickle_dumps({SUBJECT: {SENTENCE: {i: i for i in range(FRAMES)}}}),
        vocaset.RAW_AUDIO_FILE: pickle_dumps({SUBJECT: {SENTENCE: {
            "audio": np.zeros(1600, np.int16), "sample_rate": 16000}}}),
        vocaset.DEEPSPEECH_FILE: pickle_dumps({SUBJECT: {SENTENCE: {
            "audio": np.zeros((FRAMES, 16, 29), np.float32), "sample_rate": 16000}}}),
    }
    buf = io.BytesIO()
    np.save(buf, verts)
    files[vocaset.VERTS_FILE] = buf.getvalue()
    files.update(replace or {})
    for name, data in files.items():
        write(folder, name, data)
    return folder


def _features(samples, rate):
    """A stand-in front end: one (16, 2) window per 0.05 s of audio."""
    n = max(1, len(samples) * 20 // max(int(rate), 1))
    return np.zeros((min(n, 64), 16, 2), np.float32)


def _use_vocaset(root: str) -> None:
    ds = vocaset.VocaSet(root)
    for subj, sent in [(SUBJECT, SENTENCE)] + [(s, q) for s, v in list(ds.index.items())[:2]
                                              if isinstance(v, dict) for q in list(v)[:2]]:
        for call in (lambda: ds.sentence_vertices(subj, sent),
                     lambda: ds.sentence_features(subj, sent),
                     lambda: ds.sentence_features(subj, sent, _features)):
            try:
                out = call()
            except Exception as exc:  # noqa: BLE001
                refused(exc)
                continue
            if out.dtype != np.float32 or out.ndim != 3 or not np.isfinite(out).all():
                raise Finding(f"VocaSet gave {out.dtype} {out.shape} (finite: {np.isfinite(out).all()})")
    for fn in (_features, None):
        try:
            data = ds.build_split("train", fn, sentences=[(SUBJECT, SENTENCE)])
        except Exception as exc:  # noqa: BLE001
            refused(exc)
            continue
        if data["features"].shape[0] != data["vertices"].shape[0]:
            raise Finding("build_split gave features and vertices of different lengths")


def _vocaset_file(name: str, data: bytes) -> None:
    root = vocaset_folder(_fresh("vocaset"), {name: data})
    try:
        _use_vocaset(root)
    except Exception as exc:  # noqa: BLE001
        refused(exc, name, root)


def _fresh(name: str) -> str:
    p = os.path.join(scratch(), name)
    os.makedirs(p)
    return p


def vocaset_pickles(data: bytes) -> None:
    """The first byte picks which of VOCASET's pickles the rest replaces."""
    if not data:
        return
    names = (vocaset.TEMPLATES_FILE, vocaset.INDEX_FILE, vocaset.RAW_AUDIO_FILE, vocaset.DEEPSPEECH_FILE)
    _vocaset_file(names[data[0] % len(names)], data[1:])


def vocaset_verts(data: bytes) -> None:
    """data_verts.npy replaced (the memory-mapped vertex file)."""
    _vocaset_file(vocaset.VERTS_FILE, data)


def corpus_json(data: bytes) -> None:
    """corpus.json beside a VOCASET folder (a synthetic corpus): VocaSet, its split, fps and lips."""
    root = vocaset_folder(_fresh("vocaset"))
    write(root, "corpus.json", data)
    try:
        ds = vocaset.VocaSet(root)
        for split in ("train", "val", "test"):
            try:
                ds.available(split)
            except Exception as exc:  # noqa: BLE001
                refused(exc)
        from gdpnet import experiment

        fps = experiment.corpus_fps(ds)
        if not (np.isfinite(fps) and fps > 0):
            raise Finding(f"corpus_fps gave {fps}")
        experiment.lip_vertices(ds)
    except Finding:
        raise
    except Exception as exc:  # noqa: BLE001
        refused(exc)


def deepspeech_pkl(data: bytes) -> None:
    """load_windows_pkl on processed_audio_deepspeech.pkl: the whole file, one subject, one sentence."""
    path = write(scratch(), vocaset.DEEPSPEECH_FILE, data)
    calls = [lambda: deepspeech.load_windows_pkl(path),
             lambda: deepspeech.load_windows_pkl(path, SUBJECT),
             lambda: deepspeech.load_windows_pkl(path, SUBJECT, SENTENCE, feature_dim=None)]
    for call in calls:
        try:
            out = call()
        except Exception as exc:  # noqa: BLE001
            refused(exc, vocaset.DEEPSPEECH_FILE)
            continue
        arrays = [out] if isinstance(out, np.ndarray) else list(out.values())
        while arrays:
            a = arrays.pop()
            if isinstance(a, dict):
                arrays.extend(a.values())
            elif a.dtype != np.float32 or a.ndim != 3 or not np.isfinite(a).all():
                raise Finding(f"load_windows_pkl gave {a.dtype} {a.shape}")


# --- .npy / .npz --------------------------------------------------------------------------

_model = None


def ready_model():
    global _model
    if _model is None:
        from gdpnet import bake

        _model = bake.load_model(None)
    return _model


def npy_windows(data: bytes) -> None:
    """An .npy feature file: deepspeech.load_windows_npy and the bake's load_features."""
    from gdpnet import bake

    path = write(scratch(), "windows.npy", data)
    try:
        out = deepspeech.load_windows_npy(path)
        if out.dtype != np.float32 or out.shape[1:] != (16, 29) or not np.isfinite(out).all():
            raise Finding(f"load_windows_npy gave {out.dtype} {out.shape}")
    except Finding:
        raise
    except Exception as exc:  # noqa: BLE001
        refused(exc, "windows.npy")
    model = ready_model()
    try:
        fi = bake.load_features(model, features=path)
        w = fi.windows
        if w.dtype != np.float32 or w.shape[1:] != (model.config.window, model.config.feature_dim) \
                or not np.isfinite(w).all():
            raise Finding(f"load_features gave {w.dtype} {w.shape}")
    except Finding:
        raise
    except Exception as exc:  # noqa: BLE001
        refused(exc, "windows.npy")


def cached_split(data: bytes) -> None:
    """A split cache folder (<split>_vertices.npy + <split>_arrays.npz): the first byte
    says which file the rest replaces; the other is a valid one."""
    if not data:
        return
    folder = scratch()
    verts = np.zeros((FRAMES, N_VERTS, 3), np.float32)
    np.save(os.path.join(folder, "train_vertices.npy"), verts)
    np.savez(os.path.join(folder, "train_arrays.npz"), features=np.zeros((FRAMES, 16, 29), np.float32),
             templates=verts[:1], template_index=np.zeros(FRAMES, np.int32),
             identity=np.zeros(FRAMES, np.int32), sequence_start=np.eye(1, FRAMES, dtype=np.uint8)[0],
             subjects=np.asarray([SUBJECT]), seq_subject=np.asarray([SUBJECT]),
             seq_sentence=np.asarray([SENTENCE]), seq_start=np.zeros(1, np.int64),
             seq_frames=np.full(1, FRAMES, np.int64))
    name = "train_vertices.npy" if data[0] % 2 == 0 else "train_arrays.npz"
    write(folder, name, data[1:])
    try:
        vocaset.load_cached_split(folder, "train", return_info=True)
    except Exception as exc:  # noqa: BLE001
        refused(exc, name)


# --- JSON -----------------------------------------------------------------------------------

#: What read_or_refuse returns for a file its reader refused.
REFUSED = object()


def read_or_refuse(data: bytes, name: str, reader: Callable[[str], object]):
    """Writes ``data`` as the scratch file ``name`` and reads it with ``reader(path)``: the
    reader's result, or REFUSED once the refusal is checked (``refused``: it must name ``name``)."""
    path = write(scratch(), name, data)
    try:
        return reader(path)
    except Exception as exc:  # noqa: BLE001
        refused(exc, name)
        return REFUSED


def read_json(data: bytes) -> None:
    read_or_refuse(data, "doc.json", lambda path: jsonfile.read_json(path, "a JSON file"))


def alignment_json(data: bytes) -> None:
    al = read_or_refuse(data, "clip.json", alignment.read_alignment)
    if al is not REFUSED:
        al.to_json()


def pocketsphinx_json(data: bytes) -> None:
    read_or_refuse(data, "clip.phone.json", alignment.read_pocketsphinx_phones)


def phonemes_json(data: bytes) -> None:
    doc = read_or_refuse(data, "line.json", phonemes.read_phonemes)
    if doc is REFUSED:
        return
    try:
        phonemes.pick_frames(doc["phonemes"], 24.0, duration_s=None)
    except Exception as exc:  # noqa: BLE001
        refused(exc)


def lip_seal_json(data: bytes) -> None:
    """The lip seal's timing file (a phoneme or an alignment file) and the weights of its holds."""
    t = read_or_refuse(data, "clip.phonemes.json", lipseal.read_timing)
    if t is REFUSED:
        return
    w = lipseal.seal_weights(t.holds, np.arange(0.0, 3.0, 1 / 24))
    if not (np.isfinite(w).all() and w.min(initial=0.0) >= 0 and w.max(initial=0.0) <= 1):
        raise Finding(f"seal weights outside [0, 1] for holds {t.holds[:4]}")


def clips_json(data: bytes) -> None:
    folder = scratch()
    write(folder, realclips.MANIFEST, data)
    try:
        clips = realclips.load_manifest(folder)
    except Exception as exc:  # noqa: BLE001
        refused(exc, realclips.MANIFEST)
        return
    for which in ("all", "tuning", clips[0].id):
        realclips.select_clips(clips, which)


def ready_json(data: bytes) -> None:
    folder = scratch()
    write(folder, ready.READY_PROVENANCE_FILE, data)
    saved = ready.MODELS_DIR
    ready.MODELS_DIR = folder
    try:
        ready.ready_provenance()
    except Exception as exc:  # noqa: BLE001
        refused(exc, ready.READY_PROVENANCE_FILE)
    finally:
        ready.MODELS_DIR = saved


def lips_json(data: bytes) -> None:
    """--lips FLAME_masks.json of the experiments (experiment.lip_vertices)."""
    from gdpnet import experiment

    root = vocaset_folder(_fresh("vocaset"))
    ds = vocaset.VocaSet(root)
    path = write(scratch_sub("lips"), "FLAME_masks.json", data)
    try:
        experiment.lip_vertices(ds, path)
    except Exception as exc:  # noqa: BLE001
        refused(exc, "FLAME_masks.json")


def scratch_sub(name: str) -> str:
    p = os.path.join(_scratch or scratch(), name)
    os.makedirs(p, exist_ok=True)
    return p


# --- WAV ------------------------------------------------------------------------------------

def wav_clip(data: bytes) -> None:
    """realclips.check_wav (the real-speech clips' format check)."""
    read_or_refuse(data, "clip.wav", realclips.check_wav)


# --- the add-on's batch list ----------------------------------------------------------------

def batch_list(data: bytes) -> None:
    """headless.py's --list reader (one input path a line, '#' comments)."""
    headless = _headless()
    folder = scratch()
    path = write(folder, "clips.txt", data)

    class Args:
        audio, features, batch_dir, list = [], [], None, path
    try:
        clips = headless._clips(Args)
    except Exception as exc:  # noqa: BLE001
        refused(exc, "clips.txt")
        return
    for p, kind in clips:
        if kind not in ("audio", "features") or not isinstance(p, str):
            raise Finding(f"--list gave {p!r} as {kind!r}")


_headless_mod = None


def _headless():
    """The add-on's headless module, imported with a stand-in bpy (the --list reader uses
    none of it); the stand-ins and the add-on leave sys.modules and sys.path again."""
    global _headless_mod
    if _headless_mod is None:
        from unittest import mock

        stubs = [n for n in ("bpy", "bpy.props", "bpy.types", "mathutils") if n not in sys.modules]
        for name in stubs:
            sys.modules[name] = mock.MagicMock(name=name)
        addon = os.path.join(ROOT, "addon")
        sys.path.insert(0, addon)
        try:
            from gdpnet_blender import headless
        finally:
            sys.path.remove(addon)
            for name in stubs + [n for n in sys.modules if n == "gdpnet_blender" or n.startswith("gdpnet_blender.")]:
                sys.modules.pop(name, None)
        _headless_mod = headless
    return _headless_mod


# --- model metadata as Python sees it ---------------------------------------------------------

_ready_parts = None


def _ready_model_parts():
    """(header dict, tensor bytes) of the shipped ready model (safetensors)."""
    global _ready_parts
    if _ready_parts is None:
        import json
        import struct

        with open(ready.ready_model_path(), "rb") as f:
            raw = f.read()
        n = struct.unpack("<Q", raw[:8])[0]
        _ready_parts = (json.loads(raw[8:8 + n]), raw[8 + n:])
    return _ready_parts


def model_metadata(data: bytes) -> None:
    """The ready model with its ``__metadata__`` replaced by ``data`` (a JSON object of
    strings, as safetensors holds it): bake.load_model, then what the bake and ``info``
    read from a model (front end, identities, style, metadata)."""
    import json
    import struct

    from gdpnet import bake, frontends

    header, tensors = _ready_model_parts()
    try:
        meta = json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, ValueError, RecursionError):
        return  # not a header a safetensors writer makes: the native reader's fuzzing covers bytes
    head = json.dumps(dict(header, __metadata__=meta)).encode()
    head += b" " * (-len(head) % 8)
    path = write(scratch(), "model.safetensors", struct.pack("<Q", len(head)) + head + tensors)
    try:
        model = bake.load_model(path)
    except Exception as exc:  # noqa: BLE001
        refused(exc, "model.safetensors")
        return
    c = model.config
    fe = frontends.for_model(model)
    json.dumps({"feature_type": c.feature_type, "fps": c.fps, "identities": list(model.identity_names),
                "front_end": fe.alias if fe else None, "metadata": dict(model.metadata)})
    for style in (None, "mean", 0, list(model.identity_names)[:1] and list(model.identity_names)[0]):
        try:
            w = bake.resolve_style(model, style)
        except Exception as exc:  # noqa: BLE001
            refused(exc)
            continue
        if not np.isfinite(w).all():
            raise Finding(f"resolve_style({style!r}) gave {w}")


# --- registry -------------------------------------------------------------------------------

TARGETS: Dict[str, Callable[[bytes], None]] = {
    "pickles": pickle_bytes,
    "vocaset_pickles": vocaset_pickles,
    "vocaset_verts": vocaset_verts,
    "deepspeech_pkl": deepspeech_pkl,
    "npy_windows": npy_windows,
    "cached_split": cached_split,
    "read_json": read_json,
    "alignment": alignment_json,
    "pocketsphinx": pocketsphinx_json,
    "phonemes": phonemes_json,
    "lip_seal": lip_seal_json,
    "clips": clips_json,
    "corpus": corpus_json,
    "ready": ready_json,
    "lips": lips_json,
    "wav": wav_clip,
    "batch_list": batch_list,
    "model_metadata": model_metadata,
}

#: Where each target's inputs live: fuzz/python/corpus/<target>/ and fuzz/python/regressions/<target>/.
HERE = os.path.dirname(os.path.abspath(__file__))
CORPUS = os.path.join(HERE, "corpus")
REGRESSIONS = os.path.join(HERE, "regressions")

__all__ = ["TARGETS", "Finding", "CORPUS", "REGRESSIONS", "vocaset_folder", "pickle_dumps"]
