"""Writes the seed corpora of fuzz/python/corpus/<target>/ with the project's own writers.

    /usr/bin/python3 fuzz/python/make_corpus.py        # (re)writes every seed file

Pickles in VOCASET's layouts (Python 2 style, as VOCA's files are, and Python 3 protocols
2, 4 and 5), .npy/.npz files as numpy.save and the split cache write them, an alignment,
a phoneme file, a manifest, corpus.json, ready.json and a WAV as the package writes them.
"""
from __future__ import annotations

import io
import json
import os
import pickle
import struct
import sys
import wave

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import targets  # noqa: E402
from gdpnet import alignment, phonemes, ready, realclips, vocaset  # noqa: E402

S, Q = targets.SUBJECT, targets.SENTENCE


class _Py2Pickler(pickle._Pickler):
    """Strings as Python 2 'str' (BINSTRING opcodes), as VOCASET's pickles hold them."""
    dispatch = pickle._Pickler.dispatch.copy()

    def _save_py2_str(self, obj):
        data = obj.encode("latin1") if isinstance(obj, str) else bytes(obj)
        if len(data) < 256:
            self.write(pickle.SHORT_BINSTRING + bytes([len(data)]) + data)
        else:
            self.write(pickle.BINSTRING + struct.pack("<i", len(data)) + data)
        self.memoize(obj)

    dispatch[str] = _save_py2_str
    dispatch[bytes] = _save_py2_str


def py2(obj) -> bytes:
    buf = io.BytesIO()
    _Py2Pickler(buf, protocol=2).dump(obj)
    return buf.getvalue()


def npy(arr) -> bytes:
    buf = io.BytesIO()
    np.save(buf, arr)
    return buf.getvalue()


def wav(rate=16000, channels=1, width=2, frames=160) -> bytes:
    buf = io.BytesIO()
    with wave.open(buf, "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(width)
        w.setframerate(rate)
        w.writeframes(b"\x01\x00" * frames * channels * (width // 2 or 1))
    return buf.getvalue()


def seeds() -> dict:
    verts = (np.arange(targets.FRAMES * targets.N_VERTS * 3, dtype=np.float64)
             .reshape(targets.FRAMES, targets.N_VERTS, 3) * 1e-3)
    templates = {S: verts[0]}
    index = {S: {Q: {i: i for i in range(targets.FRAMES)}}}
    raw = {S: {Q: {"audio": np.arange(-80, 80, dtype=np.int16), "sample_rate": 16000}}}
    dsw = {S: {Q: {"audio": np.linspace(-1, 1, targets.FRAMES * 16 * 29, dtype=np.float32)
                   .reshape(targets.FRAMES, 16, 29), "sample_rate": 16000}}}
    out = {}
    out["pickles"] = {"py2_templates.pkl": py2(templates), "py2_index.pkl": py2(index),
                      "p0_raw.pkl": pickle.dumps(raw, protocol=0), "p2_ds.pkl": pickle.dumps(dsw, protocol=2),
                      "p4_index.pkl": pickle.dumps(index, protocol=4),
                      "p5_ds.pkl": pickle.dumps(dsw, protocol=5),
                      "p2_bytes.pkl": pickle.dumps({"b": b"\x00\xff", "e": b"", "s": "x", "f": 1.5,
                                                    "t": (1, None, True), "c": 1j}, protocol=2),
                      "refused_global.pkl": pickle.dumps(io.BytesIO, protocol=2)}
    out["vocaset_pickles"] = {"templates.pkl": b"\x00" + py2(templates), "index.pkl": b"\x01" + py2(index),
                              "raw_audio.pkl": b"\x02" + py2(raw), "deepspeech.pkl": b"\x03" + py2(dsw),
                              "index_list.pkl": b"\x01" + pickle.dumps({S: {Q: [0, 1, 2]}}, protocol=2)}
    out["vocaset_verts"] = {"verts_f64.npy": npy(verts), "verts_f32.npy": npy(verts.astype(np.float32)),
                            "verts_fortran.npy": npy(np.asfortranarray(verts))}
    out["deepspeech_pkl"] = {"deepspeech_py2.pkl": py2(dsw), "deepspeech_p4.pkl": pickle.dumps(dsw, protocol=4)}
    model = targets.ready_model()
    out["npy_windows"] = {
        "deepspeech.npy": npy(dsw[S][Q]["audio"]),
        "model_features.npy": npy(np.zeros((2, model.config.window, model.config.feature_dim), np.float32)),
        "float64.npy": npy(np.ones((1, 16, 29))), "int16.npy": npy(np.ones((1, 16, 29), np.int16))}
    cache = targets.scratch()
    os.makedirs(os.path.join(cache, "v"))
    ds = vocaset.VocaSet(targets.vocaset_folder(os.path.join(cache, "v")))
    ds.build_split("train", None, cache_dir=os.path.join(cache, "c"), sentences=[(S, Q)])
    with open(os.path.join(cache, "c", "train_vertices.npy"), "rb") as f:
        cv = f.read()
    with open(os.path.join(cache, "c", "train_arrays.npz"), "rb") as f:
        ca = f.read()
    out["cached_split"] = {"vertices.npy": b"\x00" + cv, "arrays.npz": b"\x01" + ca}
    with open(os.path.join(targets.ROOT, "data", "real", "alignments", "cards-004.json"), "rb") as f:
        real_alignment = f.read()
    al = alignment.read_alignment(os.path.join(targets.ROOT, "data", "real", "alignments", "cards-004.json"))
    p = os.path.join(cache, "a.json")
    alignment.write_alignment(p, al)
    with open(p, "rb") as f:
        written_alignment = f.read()
    phon = os.path.join(cache, "p.json")
    phonemes.write_phonemes(phon, {"text": "map of", "seconds": 0.6, "phonemes": [
        ("m", 0.0, False), ("æ", 0.08, True), ("p", 0.2, False), ("ʌ", 0.3, False), ("v", 0.4, False)]})
    with open(phon, "rb") as f:
        phon_doc = f.read()
    with open(os.path.join(realclips.DATA_DIR, realclips.MANIFEST), encoding="utf-8") as f:
        manifest = json.load(f)
    manifest_small = json.dumps({"clips": manifest["clips"][:2]}, indent=1).encode()
    corpus = {"split": {"train": [S], "val": [], "test": []}, "fps": 60.0, "num_vertices": targets.N_VERTS,
              "frames": targets.FRAMES, "lip_vertices": [0, 1], "mouth_loop": [0, 1, 2],
              "texts": {S: {Q: "map of"}}, "language": "en"}
    with open(os.path.join(ready.MODELS_DIR, ready.READY_PROVENANCE_FILE), "rb") as f:
        ready_doc = f.read()
    out["read_json"] = {"alignment.json": written_alignment, "phonemes.json": phon_doc}
    out["alignment"] = {"cards-004.json": real_alignment, "written.json": written_alignment}
    out["pocketsphinx"] = {"phone.json": json.dumps({"b": 0.0, "d": 0.5, "t": "", "w": [
        {"b": 0.0, "d": 0.1, "t": "<sil>", "w": [{"b": 0.0, "d": 0.1, "t": "SIL"}]},
        {"b": 0.1, "d": 0.3, "t": "ten", "w": [{"b": 0.1, "d": 0.1, "t": "T"}, {"b": 0.2, "d": 0.1, "t": "EH"},
                                                 {"b": 0.3, "d": 0.1, "t": "N"}]}]}).encode()}
    out["phonemes"] = {"phonemes.json": phon_doc}
    out["lip_seal"] = {"phonemes.json": phon_doc, "alignment.json": written_alignment}
    out["clips"] = {"clips.json": manifest_small}
    out["corpus"] = {"corpus.json": json.dumps(corpus, indent=1).encode()}
    out["ready"] = {"ready.json": ready_doc}
    out["lips"] = {"FLAME_masks.json": json.dumps({"lips": [0, 1, 3], "face": [2]}).encode()}
    out["wav"] = {"clip.wav": wav(), "stereo.wav": wav(channels=2), "8bit.wav": wav(width=1, frames=16)}
    out["batch_list"] = {"clips.txt": b"# clips\nline01.wav\n/abs/line02.npy\n\nsub/line03.flac\nf.pkl\n"}
    header, _ = targets._ready_model_parts()
    meta = header["__metadata__"]
    out["model_metadata"] = {"ready.json": json.dumps(meta).encode(),
                             "no_identities.json": json.dumps({k: v for k, v in meta.items()
                                                               if k != "identities"}).encode()}
    return out


def main() -> int:
    total = 0
    for target, files in seeds().items():
        folder = os.path.join(targets.CORPUS, target)
        os.makedirs(folder, exist_ok=True)
        for name, data in files.items():
            with open(os.path.join(folder, name), "wb") as f:
                f.write(data)
            total += 1
    print(json.dumps({"seed_files": total, "targets": len(targets.TARGETS)}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
