"""The decoder's length limit (kMaxSeconds, 4 h; native/include/gdpnet/io/audio.h): a file
over it is refused from its header, with the limit, the length and why; one just under it
decodes; a header that claims more than the file holds is not taken at its word."""
import struct

import pytest

import gdpnet
from gdpnet import _native

LIMIT_S = 4 * 3600
RATE = 1000  # the lowest accepted rate keeps a 4 h file small (28.8 MB, written sparse)


def sparse_wav(path, frames, rate=RATE, channels=1, data_bytes=None):
    """A 16-bit PCM WAV of silence whose data chunk claims ``data_bytes`` (default: the
    frames'), holding ``frames`` frames of zeros as a sparse hole."""
    data = frames * channels * 2
    claimed = data if data_bytes is None else data_bytes
    head = b"RIFF" + struct.pack("<I", 36 + claimed) + b"WAVEfmt " + struct.pack(
        "<IHHIIHH", 16, 1, channels, rate, rate * channels * 2, channels * 2, 16) + b"data" + struct.pack("<I", claimed)
    with open(path, "wb") as f:
        f.write(head)
        f.truncate(len(head) + data)
    return str(path)


def test_over_the_limit_is_refused_from_the_header(tmp_path):
    path = sparse_wav(tmp_path / "long.wav", (LIMIT_S + 1) * RATE)
    with pytest.raises(gdpnet.FormatError) as e:
        _native.decode_audio(path, 0)
    msg = str(e.value)
    assert msg.startswith(path + ": longer than 4 hours of audio (4.00 h;"), msg
    assert "at least" not in msg  # the header's length, not a count reached while reading
    assert "split the file" in msg
    with pytest.raises(gdpnet.FormatError, match="longer than 4 hours"):
        gdpnet.audio_features(path, fps=30.0)


def test_stereo_over_the_limit_is_refused_too(tmp_path):
    path = sparse_wav(tmp_path / "long2.wav", (LIMIT_S + 60) * RATE, channels=2)
    with pytest.raises(gdpnet.FormatError, match=r"longer than 4 hours of audio \(4\.02 h"):
        _native.decode_audio(path, 0)


def test_just_under_the_limit_decodes(tmp_path):
    frames = (LIMIT_S - 1) * RATE
    samples, rate = _native.decode_audio(sparse_wav(tmp_path / "under.wav", frames), 0)
    assert rate == RATE and samples.shape == (frames,) and not samples.any()


def test_a_header_claiming_more_than_the_file_is_not_believed(tmp_path):
    # the data chunk claims 5 h, the file holds 2 s: truncated, not "longer than 4 hours"
    path = sparse_wav(tmp_path / "liar.wav", 2 * RATE, data_bytes=5 * 3600 * RATE * 2)
    with pytest.raises(gdpnet.FormatError, match="corrupt or truncated"):
        _native.decode_audio(path, 0)
