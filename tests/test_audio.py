"""Audio decoding, native features, noise and speech synthesis from Python."""
import os
import subprocess
import sys
import wave

import numpy as np
import pytest

import gdpnet
from conftest import ROOT


def write_wav(path, samples, rate, channels=1):
    data = (np.clip(samples, -1, 1) * 32767).astype("<i2")
    with wave.open(str(path), "wb") as w:
        w.setnchannels(channels)
        w.setsampwidth(2)
        w.setframerate(rate)
        w.writeframes(data.tobytes())


def test_decode_resamples_stereo_to_16k_mono(tmp_path):
    rate, dur = 44100, 1.5
    t = np.arange(int(rate * dur)) / rate
    left, right = 0.5 * np.sin(2 * np.pi * 440 * t), np.zeros_like(t)
    write_wav(tmp_path / "s.wav", np.stack([left, right], 1).ravel(), rate, channels=2)
    x, r = gdpnet.decode_audio(str(tmp_path / "s.wav"))
    assert r == 16000 and x.dtype == np.float32
    assert abs(len(x) - round(len(t) * 16000 / rate)) <= 2
    assert 0.2 < np.abs(x).max() < 0.3  # mono = mean of the channels
    native, nr = gdpnet.decode_audio(str(tmp_path / "s.wav"), sample_rate=0)
    assert nr == rate and len(native) == len(t)


@pytest.mark.parametrize("fps", [24, 25, 30, 60])
def test_feature_frame_count(tmp_path, fps):
    rate, dur = 16000, 2.37
    write_wav(tmp_path / "a.wav", 0.1 * np.random.default_rng(0).normal(size=int(rate * dur)), rate)
    f = gdpnet.audio_features(str(tmp_path / "a.wav"), fps=fps)
    assert f.shape == (round(dur * fps), 16, 40)
    assert np.isfinite(f).all()
    assert np.array_equal(f[1:, 7], f[:-1, 8])  # window k+1 row 7 == window k row 8


def test_bad_audio_files(tmp_path):
    with pytest.raises(gdpnet.FormatError, match="cannot open"):
        gdpnet.decode_audio(str(tmp_path / "missing.wav"))
    (tmp_path / "text.wav").write_text("not audio at all")
    with pytest.raises(gdpnet.FormatError, match="text.wav"):
        gdpnet.decode_audio(str(tmp_path / "text.wav"))
    (tmp_path / "empty.wav").write_bytes(b"")
    with pytest.raises(gdpnet.FormatError, match="empty"):
        gdpnet.audio_features(str(tmp_path / "empty.wav"))


def test_noise_snr():
    x = np.sin(np.linspace(0, 200, 16000)).astype(np.float32)
    y = gdpnet.add_white_noise(x, 10.0, seed=1)
    snr = 10 * np.log10(np.mean(x.astype(np.float64) ** 2) / np.mean((y - x).astype(np.float64) ** 2))
    assert abs(snr - 10.0) < 0.5
    pink = gdpnet.coloured_noise(16000, 1.0, seed=2)
    z = gdpnet.mix_noise(x, pink, 5.0)
    snr = 10 * np.log10(np.mean(x.astype(np.float64) ** 2) / np.mean((z - x).astype(np.float64) ** 2))
    assert abs(snr - 5.0) < 0.5
    imp = gdpnet.add_impulses(x, 16000, 10.0, 0.9, seed=3)
    assert 5 <= int(np.sum(imp != x)) <= 10


def test_synthesize_is_deterministic_with_phonemes():
    a = gdpnet.synthesize("Maps of the moon.", variant="f2")
    b = gdpnet.synthesize("Maps of the moon.", variant="f2")
    assert a["sample_rate"] == 22050 and len(a["samples"]) > 10000
    assert np.array_equal(a["samples"], b["samples"])
    names = [p[0] for p in a["phonemes"]]
    assert "m" in names and "p" in names
    times = [p[1] for p in a["phonemes"]]
    assert times == sorted(times)
    feats = gdpnet.samples_features(a["samples"], a["sample_rate"], fps=60)
    assert feats.shape[0] == round(len(a["samples"]) / 22050 * 60)
    with pytest.raises(ValueError, match="no voice"):
        gdpnet.synthesize("hello", language="xx-none")


def test_features_cli(tmp_path):
    write_wav(tmp_path / "a.wav", 0.1 * np.sin(np.arange(24000) / 9.0), 16000)
    out = tmp_path / "f.npy"
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run([sys.executable, "-m", "gdpnet", "features", str(tmp_path / "a.wav"), "--out",
                        str(out), "--fps", "30"], capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 0, r.stderr
    assert np.load(out).shape == (45, 16, 40)
    r = subprocess.run([sys.executable, "-m", "gdpnet", "features", str(tmp_path / "nope.wav"), "--out",
                        str(out)], capture_output=True, text=True, env=env, cwd=ROOT)
    assert r.returncode == 2 and "gdpnet features: error:" in r.stderr and "cannot open" in r.stderr


def test_files_from_ffmpeg(tmp_path):
    """Files written by a real encoder (ffmpeg): 44.1 kHz stereo OGG/FLAC decode to the same
    16 kHz mono speech."""
    import shutil
    import subprocess
    import wave

    if shutil.which("ffmpeg") is None:
        pytest.skip("ffmpeg not installed (scripts/setup.sh installs it)")
    utt = gdpnet.synthesize("Seven silver spoons.", variant="f2")
    src = tmp_path / "speech.wav"
    with wave.open(str(src), "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(utt["sample_rate"]))
        w.writeframes((np.clip(utt["samples"], -1, 1) * 32767).astype("<i2").tobytes())
    ref, _ = gdpnet.decode_audio(str(src))
    for ext in ("ogg", "flac"):
        out = tmp_path / f"speech.{ext}"
        subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", str(src), "-ac", "2", "-ar", "44100", str(out)],
                       check=True)
        x, rate = gdpnet.decode_audio(str(out))
        assert rate == 16000 and abs(len(x) - len(ref)) <= 400, (ext, len(x), len(ref))
        n = min(len(x), len(ref))
        corr = np.corrcoef(x[:n], ref[:n])[0, 1]
        assert corr > 0.9, (ext, corr)
        feats = gdpnet.audio_features(str(out), fps=30)
        assert feats.shape[0] == round(len(utt["samples"]) / utt["sample_rate"] * 30)
    mp3 = tmp_path / "speech.mp3"
    if subprocess.run(["ffmpeg", "-loglevel", "error", "-y", "-i", str(src), str(mp3)]).returncode == 0:
        try:  # decoded like the others where libsndfile has MP3, else refused by name
            x, _ = gdpnet.decode_audio(str(mp3))
            assert np.abs(x).max() > 0.05
        except ValueError as exc:
            assert "speech.mp3" in str(exc)
