"""Writes the inputs of the Blender tests into one folder (run with /usr/bin/python3).

    PYTHONPATH=. /usr/bin/python3 blender_tests/make_fixtures.py OUT_DIR

head.safetensors  a model for the demo head (4961 vertices, native log-mel features, identities
                  alice/bob/carol), trained for two epochs on random motion: its weights are not
                  meaningful, but every part (bias, all 50 basis columns, styles) is non-zero
speech.wav, short1.wav, short2.wav   sentences spoken by espeak-ng (gdpnet.synthesize)
native.npy        native feature windows of speech.wav; ds.npy: DeepSpeech-shaped (F, 16, 29) windows
head.ply          the demo head; small.ply: a mesh of another topology
truncated.safetensors, corrupt.safetensors   damaged copies of head.safetensors
"""
import os
import sys
import wave

import numpy as np

import gdpnet

SENTENCES = {
    "speech": "Bake the lips in sync with the voice.",
    "short1": "Hello there.",
    "short2": "Good morning, Blender.",
}


def write_wav(path, samples, rate):
    """16-bit mono WAV with the standard library (the native module reads, it does not write)."""
    pcm = (np.clip(samples, -1, 1) * 32767).astype("<i2")
    with wave.open(path, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(pcm.tobytes())


def random_motion_model(template, names, feature_dim=40, feature_type=gdpnet.NATIVE_FEATURE_TYPE,
                        frames=256, epochs=2, seed=0):
    """A model of the template's size trained briefly on random smooth motion."""
    rng = np.random.default_rng(seed)
    n = template.shape[0]
    t = np.arange(frames)[:, None]
    drive = np.sin(t * rng.uniform(0.02, 0.3, (1, 8)) + rng.uniform(0, 6, (1, 8)))  # (frames, 8)
    disp = (drive @ rng.normal(0, 2e-3, (8, 3 * n))).reshape(frames, n, 3) + 1e-3
    feats = np.repeat(drive[:, None, :], 16, 1) @ rng.normal(0, 1, (8, feature_dim))
    data = {
        "features": feats.astype(np.float32),
        "vertices": (template + disp).astype(np.float32),
        "templates": template[None].astype(np.float32),
        "template_index": np.zeros(frames, np.int32),
        "identity": (np.arange(frames) * len(names) // frames).astype(np.int32),
        "sequence_start": (np.arange(frames) % 64 == 0).astype(np.uint8),
        "rhat": rng.normal(0, 0.5, (frames, 64)).astype(np.float32),
    }
    mc, tc = gdpnet.make_configs("f", num_vertices=n, feature_dim=feature_dim, num_identities=len(names),
                                 feature_type=feature_type, epochs=epochs, threads=2, seed=seed)
    trainer = gdpnet.Trainer(mc, tc, list(names))
    trainer.initialize(data)
    trainer.run(data)
    return trainer.model()


def main(out):
    os.makedirs(out, exist_ok=True)
    head = gdpnet.demo_head()
    gdpnet.write_mesh(os.path.join(out, "head.ply"), head["vertices"], head["faces"])
    small = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0]], np.float32) * 0.1
    gdpnet.write_mesh(os.path.join(out, "small.ply"), small, np.array([[0, 1, 2], [1, 3, 2]], np.int32))
    model = random_motion_model(head["vertices"], ["alice", "bob", "carol"])
    path = os.path.join(out, "head.safetensors")
    model.save(path)
    raw = open(path, "rb").read()
    with open(os.path.join(out, "truncated.safetensors"), "wb") as f:
        f.write(raw[: len(raw) * 2 // 3])
    bad = bytearray(raw)
    bad[8:24] = b"#" * 16  # the JSON header no longer parses
    with open(os.path.join(out, "corrupt.safetensors"), "wb") as f:
        f.write(bytes(bad))
    for name, text in SENTENCES.items():
        s = gdpnet.synthesize(text, rate_wpm=175)
        write_wav(os.path.join(out, name + ".wav"), s["samples"], s["sample_rate"])
    feats = gdpnet.audio_features(os.path.join(out, "speech.wav"), fps=model.fps)
    np.save(os.path.join(out, "native.npy"), feats)
    rng = np.random.default_rng(1)
    np.save(os.path.join(out, "ds.npy"), rng.normal(0, 1, (len(feats), 16, 29)).astype(np.float32))
    print(f"make_fixtures: wrote {out} ({len(feats)} model frames of speech)")


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: make_fixtures.py OUT_DIR")
    main(sys.argv[1])
