"""Shared fixtures of the Python tests: a small learnable dataset in the module's format."""
import os
import sys

import numpy as np
import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)


def write_tone_wav(path, seconds=1.0, rate=16000, pitch=180.0, wobble=3.0):
    """A 16-bit mono WAV of an amplitude-modulated tone (a stand-in for speech); its path."""
    import wave

    t = np.arange(int(seconds * rate)) / rate
    x = 0.3 * np.sin(2 * np.pi * pitch * t) * (1 + np.sin(2 * np.pi * wobble * t))
    with wave.open(str(path), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes((np.clip(x, -1, 1) * 32767).astype("<i2").tobytes())
    return str(path)


def toy_data(frames_per_seq=80, sequences=4, n=30, d=6, seed=0):
    """A smooth hidden signal drives both the features and the displacements."""
    rng = np.random.default_rng(seed)
    fmap = rng.normal(0, 1, (d, 3))
    basis = rng.normal(0, 0.01, (3 * n, 3))
    templates = rng.normal(0, 0.1, (2, n, 3)).astype(np.float32)
    feats, verts, tidx, ident, starts = [], [], [], [], []
    for q in range(sequences):
        s = q % 2
        t = np.arange(frames_per_seq + 16)
        a = np.stack([np.sin(0.07 * (k + 1) * t + k) + 0.5 * np.sin(0.13 * t + 2 * k)
                      for k in range(3)], 1)
        sig = a @ fmap.T  # (T+16, d)
        for i in range(frames_per_seq):
            w = np.zeros((16, d))
            for j in range(16):
                src = i - 8 + j
                if 0 <= src < frames_per_seq:
                    w[j] = sig[src + 8]
            feats.append(w)
            disp = (basis @ np.tanh(a[i + 8])) * (1.0 if s == 0 else 1.5)
            verts.append(templates[s] + disp.reshape(n, 3))
            tidx.append(s)
            ident.append(s)
            starts.append(1 if i == 0 else 0)
    verts = np.asarray(verts, np.float32)
    rmap = rng.normal(0, 1, (3 * n, 16))
    disp = (verts - templates[np.asarray(tidx)]).reshape(len(verts), -1)
    return {
        "features": np.asarray(feats, np.float32),
        "vertices": verts,
        "templates": templates,
        "template_index": np.asarray(tidx, np.int32),
        "identity": np.asarray(ident, np.int32),
        "sequence_start": np.asarray(starts, np.uint8),
        "rhat": np.tanh(disp @ rmap * 20).astype(np.float32),
    }


@pytest.fixture(scope="session")
def data():
    return toy_data()


@pytest.fixture(scope="session")
def small_options():
    # Small layers so the tests run in seconds; lr raised for the short schedule.
    return dict(epochs=15, pairs_per_batch=16, learning_rate=2e-3, seed=3, threads=2)


def small_configs(variant="f", n=30, d=6, **train):
    import gdpnet

    mc, tc = gdpnet.make_configs(variant, num_vertices=n, feature_dim=d, num_identities=2,
                                 feature_type="toy", **train)
    mc.num_coeffs, mc.latent, mc.decoder_hidden, mc.filters = 8, 16, 32, [8, 8, 16, 16]
    return mc, tc


@pytest.fixture(scope="session")
def trained(data, small_options):
    import gdpnet

    mc, tc = small_configs("f", **small_options)
    t = gdpnet.Trainer(mc, tc, ["alice", "bob"])
    t.initialize(data)
    t.run(data)
    return t.model()


@pytest.fixture(scope="session")
def shared_dir():
    """The data folder beside the repository (FLAME data under data/flame; GDPNET_SHARED_DIR overrides)."""
    return os.environ.get("GDPNET_SHARED_DIR", os.path.join(os.path.dirname(ROOT), "shared"))


def synth_corpus(tmp_path_factory, name, **options):
    """A small demo-head corpus from gdpnet.synth (no cross-language set) in a temp folder."""
    import gdpnet
    from gdpnet import synth

    head = gdpnet.demo_head()
    out = str(tmp_path_factory.mktemp(name))
    synth.generate(head["vertices"], head["mouth_loop"], out, cross_language=False, faces=head["faces"], **options)
    return out
