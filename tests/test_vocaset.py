"""VOCASET reader, restricted unpickler and DeepSpeech windows (gdpnet.vocaset, gdpnet.deepspeech)."""
import io
import json
import os
import pickle
import struct
import warnings

import numpy as np
import pytest

from gdpnet import deepspeech as ds
from gdpnet import vocaset as vs

pytestmark = pytest.mark.filterwarnings("ignore::gdpnet.vocaset.VocasetWarning")

N = 20


# ----------------------------------------------------------------------------------------
# Python-2-style pickles: str and bytes both written as Python 2 'str' (BINSTRING opcodes),
# as VOCA's files were (protocol 2, numpy array data as a latin1 byte string).

class _Py2Pickler(pickle._Pickler):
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


def py2_dumps(obj):
    buf = io.BytesIO()
    _Py2Pickler(buf, protocol=2).dump(obj)
    return buf.getvalue()


def write_pickle(path, obj, py2=True):
    with open(path, "wb") as fh:
        fh.write(py2_dumps(obj) if py2 else pickle.dumps(obj, protocol=2))


# ----------------------------------------------------------------------------------------
# A tiny VOCASET in the real file format

SUBJ_SENTENCES = {
    vs.TRAIN_SUBJECTS[0]: [1, 2, 25],
    vs.TRAIN_SUBJECTS[3]: [5, 30],
    vs.VAL_SUBJECTS[0]: [21, 22, 3],     # sentence03 is not in the val split
    vs.TEST_SUBJECTS[1]: [40],
}


def frames_of(subj, sent):
    return 3 + (sent % 4)  # 3..6 mesh frames


def make_vocaset(root, n=N, ds_frames_delta=None, feature_dim=29, write_ds=True):
    """Writes data_verts.npy (float64) and the four pickles; rows are shuffled so frame order
    must come from subj_seq_to_idx. Vertex value encodes (subject, sentence, frame)."""
    rng = np.random.default_rng(0)
    os.makedirs(root, exist_ok=True)
    entries = []
    for si, (subj, sents) in enumerate(SUBJ_SENTENCES.items()):
        for sent in sents:
            for fr in range(frames_of(subj, sent)):
                entries.append((si, subj, sent, fr))
    order = rng.permutation(len(entries))
    extra = 5  # rows nobody references (NaN: reading them would be detected)
    verts = np.full((len(entries) + extra, n, 3), np.nan, np.float64)
    index, templates, raw, dsp = {}, {}, {}, {}
    for row, e in zip(order, entries):
        si, subj, sent, fr = e
        verts[row] = si * 1000 + sent * 10 + fr + rng.normal(0, 1e-3, (n, 3))
        key = vs.sentence_key(sent)
        index.setdefault(subj, {}).setdefault(key, {})[fr] = int(row)
    # Python 2 dicts have no order: store frames out of order so the reader must sort them.
    index = {s: {t: dict(reversed(list(fr.items()))) for t, fr in d.items()} for s, d in index.items()}
    for si, (subj, sents) in enumerate(SUBJ_SENTENCES.items()):
        templates[subj] = np.full((n, 3), float(si), np.float64)
        raw[subj], dsp[subj] = {}, {}
        for sent in sents:
            key = vs.sentence_key(sent)
            f = frames_of(subj, sent)
            raw[subj][key] = {"audio": np.full(f * 100, sent, np.int16), "sample_rate": 22000}
            fd = f + (ds_frames_delta or {}).get((subj, sent), 0)
            w = np.zeros((fd, 16, feature_dim), np.float64)
            w[:, 8, 0] = np.arange(fd) + 100 * sent   # centre row encodes frame and sentence
            dsp[subj][key] = {"audio": w, "sample_rate": 22000}
    np.save(os.path.join(root, "data_verts.npy"), verts)
    write_pickle(os.path.join(root, "templates.pkl"), templates)
    write_pickle(os.path.join(root, "subj_seq_to_idx.pkl"), index)
    write_pickle(os.path.join(root, "raw_audio_fixed.pkl"), raw)
    if write_ds:
        write_pickle(os.path.join(root, "processed_audio_deepspeech.pkl"), dsp)
    return verts, index


@pytest.fixture
def voca(tmp_path):
    root = tmp_path / "vocaset"
    verts, index = make_vocaset(str(root))
    return str(root), verts, index


def expected_frames(subjects_sents):
    return sum(frames_of(s, n) for s, n in subjects_sents)


# ----------------------------------------------------------------------------------------
# restricted unpickler

class _Evil:
    def __init__(self, func, arg):
        self.func, self.arg = func, arg

    def __reduce__(self):
        return (self.func, (self.arg,))


@pytest.mark.parametrize("proto", [0, 2, 4])
def test_unpickler_refuses_os_system(tmp_path, proto):
    marker = tmp_path / "pwned"
    path = tmp_path / "templates.pkl"
    path.write_bytes(pickle.dumps({"a": _Evil(os.system, f"touch {marker}")}, protocol=proto))
    with pytest.raises(vs.UnsafePickleError) as err:
        vs.safe_load_pickle(str(path))
    msg = str(err.value)
    assert "templates.pkl" in msg and "refused to load" in msg
    assert ("os.system" in msg) or ("posix.system" in msg)
    assert isinstance(err.value, ValueError)
    assert not marker.exists()


def test_unpickler_refuses_eval_and_getattr_tricks(tmp_path):
    import builtins
    marker = tmp_path / "pwned2"
    code = f"open({str(marker)!r}, 'w').close()"
    for evil in (_Evil(builtins.eval, code), _Evil(builtins.exec, code)):
        with pytest.raises(vs.UnsafePickleError, match="refused to load '(__builtin__|builtins).(eval|exec)'"):
            vs.safe_loads_pickle(pickle.dumps(evil, protocol=2), "x.pkl")
    assert not marker.exists()
    # A dotted name walking from an admitted module is refused too.
    crafted = b"\x80\x02cnumpy\nndarray.__class__\nq\x00."
    with pytest.raises(vs.UnsafePickleError, match="ndarray.__class__"):
        vs.safe_loads_pickle(crafted, "x.pkl")
    # Python 2 spelling of builtins.
    crafted = b"c__builtin__\neval\n(S'1+1'\ntR."
    with pytest.raises(vs.UnsafePickleError, match="__builtin__.eval"):
        vs.safe_loads_pickle(crafted, "x.pkl")
    # Arbitrary codecs through the admitted _codecs.encode are refused at call time.
    crafted = b"c_codecs\nencode\n(S'abc'\nS'rot13'\ntR."
    with pytest.raises(ValueError):
        vs.safe_loads_pickle(crafted, "x.pkl")


def test_unpickler_rejects_garbage(tmp_path):
    p = tmp_path / "bad.pkl"
    p.write_bytes(b"not a pickle at all")
    with pytest.raises(ValueError, match="bad.pkl"):
        vs.safe_load_pickle(str(p))
    with pytest.raises(ValueError, match="no such file"):
        vs.safe_load_pickle(str(tmp_path / "missing.pkl"))


@pytest.mark.parametrize("mode", ["py2", "py3-proto2", "py3-proto5"])
def test_unpickler_admits_arrays_and_nested_dicts(mode):
    obj = {"s": {"sentence01": {"audio": np.arange(12, dtype=np.float64).reshape(3, 4),
                                "sample_rate": 22000},
                 "ints": [np.int16(3), 2.5, (1, "x"), None, True],
                 "empty": np.zeros((0, 3), np.float32),
                 "f32": np.linspace(0, 1, 7, dtype=np.float32)}}
    if mode == "py2":
        data = py2_dumps(obj)
        assert b"_codecs" not in data and b"U\nsentence01" in data  # SHORT_BINSTRING keys
    else:
        data = pickle.dumps(obj, protocol=2 if mode == "py3-proto2" else 5)
    out = vs.safe_loads_pickle(data, "x.pkl")
    s = out["s"]
    np.testing.assert_array_equal(s["sentence01"]["audio"], obj["s"]["sentence01"]["audio"])
    assert s["sentence01"]["audio"].dtype == np.float64
    assert s["sentence01"]["sample_rate"] == 22000
    assert s["ints"][0] == 3 and s["ints"][1] == 2.5 and s["ints"][2] == (1, "x")
    assert s["ints"][3] is None and s["ints"][4] is True
    assert s["empty"].shape == (0, 3) and s["f32"].dtype == np.float32
    np.testing.assert_array_equal(s["f32"], obj["s"]["f32"])


# ----------------------------------------------------------------------------------------
# split and arrays

def test_split_tables():
    assert len(vs.TRAIN_SUBJECTS) == 8 and vs.TRAIN_SUBJECTS[0] == "FaceTalk_170728_03272_TA"
    assert vs.TRAIN_SUBJECTS[7] == "FaceTalk_170912_03278_TA"
    train = vs.split_sentences("train")
    assert len(train) == 8 * 40 and train[0] == ("FaceTalk_170728_03272_TA", "sentence01")
    val = vs.split_sentences("val")
    assert len(val) == 40 and val[0] == ("FaceTalk_170811_03275_TA", "sentence21")
    assert val[-1] == ("FaceTalk_170908_03277_TA", "sentence40")
    test = vs.split_sentences("test")
    assert {s for s, _ in test} == {"FaceTalk_170809_00138_TA", "FaceTalk_170731_00024_TA"}
    with pytest.raises(ValueError, match="unknown split"):
        vs.split_sentences("dev")


def _make_full_split_voca(root):
    """Every split subject present (VocaSet requires them); only a few sentences each."""
    global SUBJ_SENTENCES
    saved = SUBJ_SENTENCES
    SUBJ_SENTENCES = {s: [1, 25] for s in vs.TRAIN_SUBJECTS}
    SUBJ_SENTENCES[vs.TRAIN_SUBJECTS[3]] = [5, 30]
    for s in vs.VAL_SUBJECTS + vs.TEST_SUBJECTS:
        SUBJ_SENTENCES[s] = [3, 22, 21]  # unordered on purpose; 03 not in val/test
    try:
        return make_vocaset(root)
    finally:
        SUBJ_SENTENCES = saved


@pytest.fixture
def full(tmp_path):
    root = str(tmp_path / "full")
    verts, index = _make_full_split_voca(root)
    return root, verts, index


def _check_split(data, info, verts, index, split):
    F = len(data["features"])
    assert data["features"].shape == (F, 16, 29) and data["features"].dtype == np.float32
    assert data["vertices"].shape == (F, N, 3) and data["vertices"].dtype == np.float32
    assert data["template_index"].dtype == np.int32 and data["identity"].dtype == np.int32
    assert data["sequence_start"].dtype == np.uint8
    subjects = info["subjects"]
    assert data["templates"].shape == (len(subjects), N, 3)
    assert int(data["sequence_start"].sum()) == len(info["sequences"])
    for subj, sent, s0, n in info["sequences"]:
        rows = [index[subj][sent][k] for k in sorted(index[subj][sent])]
        np.testing.assert_allclose(data["vertices"][s0:s0 + n], verts[rows].astype(np.float32))
        # frame order: encoded value is ...+frame
        assert np.allclose(np.diff(data["vertices"][s0:s0 + n, 0, 0]), 1.0, atol=0.01)
        assert data["sequence_start"][s0] == 1 and not data["sequence_start"][s0 + 1:s0 + n].any()
        num = int(sent[-2:])
        np.testing.assert_array_equal(data["features"][s0:s0 + n, 8, 0], np.arange(n) + 100 * num)
        assert (data["template_index"][s0:s0 + n] == subjects.index(subj)).all()
        np.testing.assert_array_equal(data["templates"][subjects.index(subj)],
                                      np.full((N, 3), list(SUBJ_KEYS()).index(subj), np.float32))
    return F


def SUBJ_KEYS():
    keys = {s: None for s in vs.TRAIN_SUBJECTS}
    for s in vs.VAL_SUBJECTS + vs.TEST_SUBJECTS:
        keys[s] = None
    return keys


def test_build_train_split(full):
    root, verts, index = full
    v = vs.VocaSet(root)
    assert isinstance(v.verts, np.memmap)  # data_verts is memory-mapped, not loaded
    assert v.verts.dtype == np.float64
    data, info = v.build_split("train", return_info=True)
    F = _check_split(data, info, verts, index, "train")
    assert F == sum(frames_of(s, n) for s in vs.TRAIN_SUBJECTS
                    for n in ([5, 30] if s == vs.TRAIN_SUBJECTS[3] else [1, 25]))
    assert info["subjects"] == list(vs.TRAIN_SUBJECTS)
    # sentence order within a subject and identity one-hot order
    seq = [(s, t) for s, t, _, _ in info["sequences"]]
    assert seq[:2] == [(vs.TRAIN_SUBJECTS[0], "sentence01"), (vs.TRAIN_SUBJECTS[0], "sentence25")]
    for subj, _, s0, n in info["sequences"]:
        assert (data["identity"][s0:s0 + n] == vs.TRAIN_SUBJECTS.index(subj)).all()
    assert np.isfinite(data["vertices"]).all()  # the NaN rows nobody references were not read
    # missing train sentences (02..40 mostly) are warned about and skipped
    assert any("lacks sentences" in w for w in v.warnings)


@pytest.mark.parametrize("split,subjects", [("val", vs.VAL_SUBJECTS), ("test", vs.TEST_SUBJECTS)])
def test_build_val_test_split(full, split, subjects):
    root, verts, index = full
    v = vs.VocaSet(root)
    data, info = v.build_split(split, unseen_identity=vs.TRAIN_SUBJECTS[2], return_info=True)
    _check_split(data, info, verts, index, split)
    seq = [(s, t) for s, t, _, _ in info["sequences"]]
    assert seq == [(subjects[0], "sentence21"), (subjects[0], "sentence22"),
                   (subjects[1], "sentence21"), (subjects[1], "sentence22")]  # not sentence03
    assert (data["identity"] == 2).all()
    assert (vs.VocaSet(root).build_split(split)["identity"] == 0).all()  # default identity
    with pytest.raises(ValueError, match="unseen_identity"):
        v.build_split(split, unseen_identity=8)


def test_features_fn_and_cache(full, tmp_path):
    root, verts, index = full
    calls = []

    def feats(samples, rate):
        calls.append(rate)
        f = len(samples) // 100 + 1        # one window more than mesh frames -> trimmed
        w = np.zeros((f, 16, 5), np.float32)
        w[:, 8, 0] = samples[0]
        return w

    v = vs.VocaSet(root)
    with warnings.catch_warnings(record=True) as rec:
        warnings.simplefilter("always")
        data, info = v.build_split("val", feats, cache_dir=str(tmp_path / "cache"), return_info=True)
    assert calls and set(calls) == {22000}
    assert data["features"].shape[2] == 5
    assert any("kept the first" in str(r.message) for r in rec)
    for subj, sent, s0, n in info["sequences"]:
        assert n == frames_of(subj, int(sent[-2:]))
        assert (data["features"][s0:s0 + n, 8, 0] == int(sent[-2:])).all()
    assert isinstance(data["vertices"], np.memmap) and data["vertices"].dtype == np.float32
    again, info2 = vs.load_cached_split(str(tmp_path / "cache"), "val", return_info=True)
    assert isinstance(again["vertices"], np.memmap)
    for k in vs.TRAINER_KEYS:
        np.testing.assert_array_equal(again[k], data[k])
    assert info2["sequences"] == info["sequences"] and info2["subjects"] == info["subjects"]
    with pytest.raises(ValueError, match="no cached"):
        vs.load_cached_split(str(tmp_path / "cache"), "train")


def test_frame_count_mismatch_uses_common_prefix(tmp_path):
    global SUBJ_SENTENCES
    saved = SUBJ_SENTENCES
    SUBJ_SENTENCES = {s: [21] for s in vs.VAL_SUBJECTS}
    SUBJ_SENTENCES.update({s: [1] for s in vs.TRAIN_SUBJECTS})
    try:
        delta = {(vs.VAL_SUBJECTS[0], 21): -2, (vs.VAL_SUBJECTS[1], 21): +3}
        make_vocaset(str(tmp_path / "m"), ds_frames_delta=delta)
    finally:
        SUBJ_SENTENCES = saved
    v = vs.VocaSet(str(tmp_path / "m"))
    with pytest.warns(vs.VocasetWarning, match="kept the first"):
        data, info = v.build_split("val", return_info=True)
    n0, n1 = frames_of("", 21) - 2, frames_of("", 21)
    assert [s[3] for s in info["sequences"]] == [n0, n1]
    assert len(data["features"]) == len(data["vertices"]) == n0 + n1
    np.testing.assert_array_equal(data["features"][n0:, 8, 0], np.arange(n1) + 2100)


def test_vocaset_errors(tmp_path, full):
    root, verts, index = full
    with pytest.raises(ValueError, match="not a VOCASET folder"):
        vs.VocaSet(str(tmp_path / "nowhere"))
    # missing file
    os.rename(os.path.join(root, "templates.pkl"), os.path.join(root, "t.bak"))
    with pytest.raises(ValueError, match="templates.pkl"):
        vs.VocaSet(root)
    os.rename(os.path.join(root, "t.bak"), os.path.join(root, "templates.pkl"))
    # missing subject in the index
    idx = dict(index)
    del idx[vs.TEST_SUBJECTS[1]]
    write_pickle(os.path.join(root, "subj_seq_to_idx.pkl"), idx)
    v = vs.VocaSet(root)
    v.build_split("val")  # unaffected
    with pytest.raises(ValueError, match="subj_seq_to_idx.pkl.*FaceTalk_170731_00024_TA"):
        v.build_split("test")
    # row out of range
    idx = {s: {t: dict(fr) for t, fr in d.items()} for s, d in index.items()}
    idx[vs.VAL_SUBJECTS[0]]["sentence21"][0] = len(verts) + 7
    write_pickle(os.path.join(root, "subj_seq_to_idx.pkl"), idx)
    with pytest.raises(ValueError, match="out of range.*sentence21|sentence21.*out of range"):
        vs.VocaSet(root).build_split("val")
    write_pickle(os.path.join(root, "subj_seq_to_idx.pkl"), index)
    # data_verts with a wrong shape
    np.save(os.path.join(root, "data_verts.npy"), np.zeros((10, N, 2)))
    with pytest.raises(ValueError, match=r"data_verts.npy: shape \(10, 20, 2\)"):
        vs.VocaSet(root)
    # template size not matching data_verts
    np.save(os.path.join(root, "data_verts.npy"), np.zeros((len(verts), N + 1, 3)))
    with pytest.raises(ValueError, match="templates.pkl.*expected \\(21, 3\\)"):
        vs.VocaSet(root)
    np.save(os.path.join(root, "data_verts.npy"), verts)
    # missing DeepSpeech pickle
    os.remove(os.path.join(root, "processed_audio_deepspeech.pkl"))
    with pytest.raises(ValueError, match="processed_audio_deepspeech.pkl"):
        vs.VocaSet(root).build_split("val")
    # malicious template pickle is refused when the folder is opened
    with open(os.path.join(root, "templates.pkl"), "wb") as fh:
        pickle.dump(_Evil(os.system, "true"), fh, protocol=2)
    with pytest.raises(vs.UnsafePickleError, match="templates.pkl: refused to load"):
        vs.VocaSet(root)


def test_rows_gathered_lazily(full, monkeypatch):
    """Only the split's rows are converted: count the rows read from the memory map."""
    root, verts, index = full
    v = vs.VocaSet(root)
    real = v.verts
    read = []

    class Spy:
        shape, dtype, ndim = real.shape, real.dtype, real.ndim

        def __getitem__(self, key):
            out = real[key]
            read.append(np.asarray(key).size if not isinstance(key, slice) else len(out))
            return out

    v.verts = Spy()
    data = v.build_split("test")
    assert sum(read) == len(data["vertices"]) < len(real)


# ----------------------------------------------------------------------------------------
# DeepSpeech input

def test_deepspeech_npy(tmp_path):
    good = np.random.default_rng(1).normal(size=(7, 16, 29))
    p = tmp_path / "f.npy"
    np.save(p, good)
    out = ds.load_windows_npy(str(p))
    assert out.dtype == np.float32 and out.shape == (7, 16, 29)
    np.testing.assert_allclose(out, good.astype(np.float32))
    np.save(p, np.zeros((7, 16, 28)))
    with pytest.raises(ValueError, match=r"\(7, 16, 28\).*expected \(F, 16, 29\)"):
        ds.load_windows_npy(str(p))
    np.save(p, np.zeros((7, 29)))
    with pytest.raises(ValueError, match=r"\(7, 29\)"):
        ds.load_windows_npy(str(p))
    bad = good.copy()
    bad[3, 2, 1] = np.nan
    np.save(p, bad)
    with pytest.raises(ValueError, match="non-finite.*window 3, row 2, feature 1"):
        ds.load_windows_npy(str(p))
    np.save(p, np.array([{"a": 1}], dtype=object), allow_pickle=True)
    with pytest.raises(ValueError, match="f.npy"):
        ds.load_windows_npy(str(p))
    with pytest.raises(ValueError, match="no such"):
        ds.load_windows_npy(str(tmp_path / "none.npy"))


def test_deepspeech_pkl(voca):
    root, _, _ = voca
    path = os.path.join(root, "processed_audio_deepspeech.pkl")
    subj = vs.TRAIN_SUBJECTS[0]
    w = ds.load_windows_pkl(path, subj, "sentence02")
    assert w.shape == (frames_of(subj, 2), 16, 29) and w.dtype == np.float32
    np.testing.assert_array_equal(w[:, 8, 0], np.arange(len(w)) + 200)
    per_subject = ds.load_windows_pkl(path, subj)
    assert sorted(per_subject) == ["sentence01", "sentence02", "sentence25"]
    everything = ds.load_windows_pkl(path)
    assert set(everything) == set(SUBJ_SENTENCES)
    with pytest.raises(ValueError, match="no subject 'nobody'"):
        ds.load_windows_pkl(path, "nobody", "sentence01")
    with pytest.raises(ValueError, match="no sentence 'sentence09'"):
        ds.load_windows_pkl(path, subj, "sentence09")
    bad = {subj: {"sentence01": {"audio": np.zeros((4, 15, 29)), "sample_rate": 22000}}}
    write_pickle(path, bad)
    with pytest.raises(ValueError, match=r"sentence01.*\(4, 15, 29\).*\(F, 16, 29\)"):
        ds.load_windows_pkl(path, subj, "sentence01")
    with open(path, "wb") as fh:
        pickle.dump({subj: _Evil(os.system, "true")}, fh, protocol=2)
    with pytest.raises(vs.UnsafePickleError):
        ds.load_windows_pkl(path, subj, "sentence01")


def test_logits_to_windows_counts_and_padding():
    T = 10
    logits = np.arange(T * 29, dtype=np.float64).reshape(T, 29) + 1.0
    w = ds.logits_to_windows(logits)
    F = ds.output_frame_count(T)
    assert F == 12 and w.shape == (12, 16, 29) and w.dtype == np.float32
    assert ds.output_frame_count(5) == 6 and ds.output_frame_count(1) == 1
    assert ds.output_frame_count(3) == 4          # 3.6 -> 4
    assert ds.output_frame_count(12) == 14        # 14.4 -> 14
    # zero padding: window 0 rows 0..7 and last window rows 8+1.. beyond the end are zero
    assert (w[0, :8] == 0).all() and (w[0, 8:] != 0).all()
    assert (w[-1, 9:] == 0).all() and (w[-1, :9] != 0).all()
    # centre row alignment: window k's row 8 is frame k, and row 8+j is frame k+j
    centres = w[:, 8]
    for k in range(F):
        for j in range(-8, 8):
            if 0 <= k + j < F:
                np.testing.assert_array_equal(w[k, 8 + j], centres[k + j])
    # linear interpolation at 60 fps of the 50 fps logits, edge values held
    t_out = np.arange(F) / 60.0
    expect0 = np.interp(t_out, np.arange(T) / 50.0, logits[:, 0])
    np.testing.assert_allclose(centres[:, 0], expect0, rtol=1e-6)
    np.testing.assert_allclose(centres[0], logits[0])               # t=0 exact
    np.testing.assert_allclose(centres[6], logits[5])               # 0.1 s is logit 5
    np.testing.assert_allclose(centres[1], logits[0] + (logits[1] - logits[0]) * (50 / 60), rtol=1e-6)
    np.testing.assert_allclose(centres[11], logits[-1])             # 11/60 s > 9/50 s: held
    # explicit frame count
    assert ds.logits_to_windows(logits, num_frames=20).shape == (20, 16, 29)
    with pytest.raises(ValueError, match=r"\(10, 28\).*\(T, 29\)"):
        ds.logits_to_windows(np.zeros((10, 28)))
    bad = logits.copy()
    bad[2, 3] = np.inf
    with pytest.raises(ValueError, match="non-finite"):
        ds.logits_to_windows(bad)


# ----------------------------------------------------------------------------------------
# Hostile and damaged files (fuzz/python/regressions/ holds the inputs the fuzzer found)

def test_unpickler_refusals_of_codecs_and_bytes_name_the_file(tmp_path):
    p = tmp_path / "t.pkl"
    p.write_bytes(b"\x80\x02c_codecs\nencode\nX\x01\x00\x00\x00aX\x06\x00\x00\x00latin0\x86R.")
    with pytest.raises(vs.UnsafePickleError, match=r"t\.pkl: refused _codecs\.encode"):
        vs.safe_load_pickle(str(p))
    with pytest.raises(vs.UnsafePickleError, match=r"t\.pkl: refused builtins\.bytes"):
        vs.safe_loads_pickle(b"\x80\x02c__builtin__\nbytes\nK\x05\x85R.", "t.pkl")


@pytest.mark.parametrize("opcode", [b"\x8e", b"\x8d", b"\x96"])  # BINBYTES8, BINUNICODE8, BYTEARRAY8
@pytest.mark.parametrize("in_memory", [True, False])
def test_unpickler_refuses_a_length_past_the_file_without_allocating_it(tmp_path, monkeypatch, opcode, in_memory):
    import tracemalloc

    from gdpnet import pickles

    monkeypatch.setattr(pickles, "IN_MEMORY_BYTES", 1 << 20 if in_memory else 0)  # 0: bounded reads
    p = tmp_path / "big.pkl"
    p.write_bytes(b"\x80\x04" + opcode + (1 << 40).to_bytes(8, "little") + b"abc.")
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match="big.pkl: not a readable pickle") as err:
            vs.safe_load_pickle(str(p))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert not isinstance(err.value.__cause__, MemoryError)
    assert peak < 1 << 20


def test_unpickler_memo_index_does_not_size_a_table():
    import tracemalloc

    data = b"\x80\x02K\x01r" + (0x0FFFFFFF).to_bytes(4, "little") + b"."  # LONG_BINPUT 268435455
    tracemalloc.start()
    try:
        assert vs.safe_loads_pickle(data) == 1
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20, f"{peak} bytes for a {len(data)}-byte pickle"


def test_build_split_refuses_a_sentence_of_a_subject_without_template(tmp_path):
    root = str(tmp_path / "v")
    make_vocaset(root)
    templates = vs.safe_load_pickle(os.path.join(root, vs.TEMPLATES_FILE))
    subj = vs.TRAIN_SUBJECTS[0]
    del templates[subj]
    write_pickle(os.path.join(root, vs.TEMPLATES_FILE), templates)
    with pytest.raises(ValueError, match=f"templates.pkl: no subject '{subj}'"):
        vs.VocaSet(root).build_split("train", sentences=[(subj, "sentence01")])


def _npy_with_header(header: str, payload: bytes = b"\0" * 64) -> bytes:
    header = header + " " * (117 - len(header)) + "\n"
    return b"\x93NUMPY\x01\x00" + len(header).to_bytes(2, "little") + header.encode("latin1") + payload


def test_deepspeech_npy_refuses_an_absurd_header_shape_before_allocating(tmp_path):
    import tracemalloc

    p = tmp_path / "w.npy"
    p.write_bytes(_npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (10000000, 16, 29), }"))
    tracemalloc.start()
    try:
        with pytest.raises(ValueError, match=r"w\.npy: the header's shape \(10000000, 16, 29\).* needs"):
            ds.load_windows_npy(str(p))
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 1 << 20
    p.write_bytes(_npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (1, 16, 29"))
    with pytest.raises(ValueError, match=r"w\.npy: not a readable \.npy array \(damaged header"):
        ds.load_windows_npy(str(p))


def test_cached_split_refuses_damaged_files_naming_them(tmp_path, full):
    cache = tmp_path / "cache"
    vs.VocaSet(full[0]).build_split("val", None, cache_dir=str(cache))
    vpath, apath = cache / "val_vertices.npy", cache / "val_arrays.npz"
    good_v, good_a = vpath.read_bytes(), apath.read_bytes()
    vpath.write_bytes(_npy_with_header("{'descr': '<f4', 'fortran_order': False, 'shape': (3, 4, 3"))
    with pytest.raises(ValueError, match="val_vertices.npy: not a readable .npy array"):
        vs.load_cached_split(str(cache), "val")
    vpath.write_bytes(good_v)
    apath.write_bytes(good_a[:100])
    with pytest.raises(ValueError, match="val_arrays.npz: not a readable .npz archive"):
        vs.load_cached_split(str(cache), "val")
    np.savez(str(apath), features=np.zeros((2, 16, 29), np.float32))
    with pytest.raises(ValueError, match="val_arrays.npz: not a cached split"):
        vs.load_cached_split(str(cache), "val")


def test_corpus_json_nested_too_deep_is_refused_naming_it(voca):
    root = voca[0]
    with open(os.path.join(root, "corpus.json"), "w") as f:
        f.write("[" * 5000 + "]" * 5000)
    with pytest.raises(ValueError, match="corpus.json is not a valid corpus description.*nested deeper"):
        vs.VocaSet(root)


def test_unpickler_refuses_tuples_nested_deeper_than_hashing_survives():
    from gdpnet import pickles

    def nested(depth):  # {((...(1,)...),): 1}: TUPLE1 once per level, then the key is hashed
        return b"\x80\x02}K\x01" + b"\x85" * depth + b"K\x01s."
    assert len(next(iter(vs.safe_loads_pickle(nested(pickles.MAX_NESTING))))) == 1
    for depth in (pickles.MAX_NESTING + 1, 1_000_000):  # a million levels overflowed the C stack
        with pytest.raises(vs.UnsafePickleError, match="nested more than"):
            vs.safe_loads_pickle(nested(depth))
    with pytest.raises(vs.UnsafePickleError, match="nested more than"):
        vs.safe_loads_pickle(b"\x80\x04" + b"(" * 1000 + b"\x91" * 1000 + b".")  # frozensets


def test_unpickler_refuses_an_allowed_global_as_data(tmp_path):
    """The allow-list's classes and functions may only be called while unpickling, not be
    part of the result (a pickle of {'a': numpy.ndarray})."""
    with pytest.raises(vs.UnsafePickleError, match=r"g\.pkl: holds a builtins\.type"):
        vs.safe_loads_pickle(b"\x80\x02}X\x01\x00\x00\x00acnumpy\nndarray\ns.", "g.pkl")
    with pytest.raises(vs.UnsafePickleError, match="holds a"):
        vs.safe_loads_pickle(b"\x80\x02]cnumpy.core.multiarray\n_reconstruct\na.", "g.pkl")
    cyclic = vs.safe_loads_pickle(b"\x80\x02]q\x00h\x00a.")  # a list holding itself is plain data
    assert cyclic[0] is cyclic


def test_large_pickle_files_are_read_in_bounded_reads(tmp_path, monkeypatch):
    from gdpnet import pickles

    obj = {"s": {"sentence01": {"audio": np.arange(40, dtype=np.int16), "sample_rate": 16000}}}
    p = tmp_path / "a.pkl"
    write_pickle(str(p), obj)
    monkeypatch.setattr(pickles, "IN_MEMORY_BYTES", 0)
    np.testing.assert_array_equal(vs.safe_load_pickle(str(p))["s"]["sentence01"]["audio"], np.arange(40))


def test_damaged_audio_pickles_are_refused_on_every_call(voca):
    root = voca[0]
    subj, sent = vs.TRAIN_SUBJECTS[0], "sentence01"
    feats = lambda samples, rate: np.zeros((2, 16, 3), np.float32)  # noqa: E731
    write_pickle(os.path.join(root, vs.RAW_AUDIO_FILE), 7)
    v = vs.VocaSet(root)
    for _ in range(2):  # the refused pickle is not kept for the second call
        with pytest.raises(ValueError, match="raw_audio_fixed.pkl: expected a dict"):
            v.sentence_features(subj, sent, feats)
    for entry, problem in ((5, f"subject '{subj}' holds int"),
                           ({sent: {"audio": np.ones(10), "sample_rate": "fast"}}, "sample rate 'fast'"),
                           ({sent: {"audio": np.ones(10), "sample_rate": float("inf")}}, "sample rate inf"),
                           ({sent: {"audio": np.array(["a", "b"]), "sample_rate": 16000}}, "dtype <U1")):
        write_pickle(os.path.join(root, vs.RAW_AUDIO_FILE), {subj: entry}, py2=False)
        with pytest.raises(ValueError, match=f"raw_audio_fixed.pkl: .*{problem}"):
            vs.VocaSet(root).sentence_features(subj, sent, feats)
    write_pickle(os.path.join(root, vs.DEEPSPEECH_FILE), {subj: 3}, py2=False)
    with pytest.raises(ValueError, match=f"processed_audio_deepspeech.pkl: subject '{subj}' holds int"):
        vs.VocaSet(root).sentence_features(subj, sent)


def test_corpus_json_of_another_form_is_refused_naming_it(voca):
    root = voca[0]
    subj = vs.TRAIN_SUBJECTS[0]
    good = {"split": {"train": [subj], "val": [], "test": []}, "fps": 60.0, "lip_vertices": [0, 1]}
    for change, problem in (({"fps": [60]}, "fps"), ({"fps": float("inf")}, "fps"), ({"fps": -5}, "fps"),
                            ({"split": {"train": [subj], "val": 3}}, "split 'val'"),
                            ({"split": [subj]}, "'split' object"),
                            ({"lip_vertices": [[1, 2]]}, "lip_vertices")):
        with open(os.path.join(root, "corpus.json"), "w") as f:
            json.dump(dict(good, **change), f)
        with pytest.raises(ValueError, match=f"corpus.json: not a valid corpus description.*{problem}"):
            vs.VocaSet(root)
    with open(os.path.join(root, "corpus.json"), "w") as f:
        json.dump(good, f)
    assert vs.VocaSet(root).train_subjects == [subj]
