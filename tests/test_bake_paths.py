"""Untrusted paths of a batch: output names stay in the output folder, odd names are refused
with a clear message or get a safe output name (gdpnet.bake.output_name, check_path_text)."""
import os

import pytest

from gdpnet import bake


def inside(folder, name):
    """True when folder/<name>.blend lies directly in folder."""
    path = os.path.normpath(os.path.join(folder, name + ".blend"))
    return os.path.dirname(path) == os.path.normpath(folder)


@pytest.mark.parametrize("path", [
    "../x.wav", "../../etc/passwd.wav", "/abs/olute/clip.wav", "a/b/../../../up.wav", "..", ".", ".wav",
    "..wav", "dir/", "", "./.hidden.wav", "a\\..\\..\\b.wav", "C:\\clips\\c.wav", "new\nline.wav",
    "tab\there.wav", "nul\0byte.wav", "bad\udcffbyte.wav", "ctl\x1b[31mred.wav", "x" * 300 + ".wav",
    "é" * 200 + ".wav", 'star*?<>|:".wav', " spaced .wav",
])
def test_output_name_stays_in_the_folder(tmp_path, path):
    name = bake.output_name(path, set())
    assert name and name not in (".", "..")
    assert not name.startswith(".")
    assert "/" not in name and "\\" not in name and "\0" not in name
    assert all(ord(c) >= 0x20 and not 0xD800 <= ord(c) <= 0xDFFF for c in name), repr(name)
    assert len((name + ".blend").encode("utf-8")) <= 255
    assert inside(str(tmp_path), name)
    # the name can be created as a file there
    (tmp_path / (name + ".blend")).write_bytes(b"")


def test_output_names_keep_plain_names():
    used = set()
    assert bake.output_name("clips/short1.wav", used) == "short1"
    assert bake.output_name("/x/short2.flac", used) == "short2"
    assert bake.output_name("café.ogg", used) == "café"


def test_colliding_names_get_distinct_outputs():
    used = set()
    paths = ["a/clip.wav", "b/clip.wav", "c/clip.wav", "clip.flac", "CLIP.wav", "clip_wav.wav",
             "../clip.wav", "new\nclip.wav", "new_clip.wav", "x" * 300 + "1.wav", "x" * 300 + "2.wav"]
    names = [bake.output_name(p, used) for p in paths]
    assert len({n.casefold() for n in names}) == len(paths), names
    assert names[:3] == ["clip", "clip_wav", "clip_wav_2"]
    assert names[3] == "clip_flac"


def test_long_names_are_cut_with_a_hash():
    a = bake.output_name("y" * 250 + "a.wav", set())
    b = bake.output_name("y" * 250 + "b.wav", set())
    assert a != b and len(a.encode()) <= bake.OUTPUT_NAME_BYTES and "~" in a


def test_check_path_text_refuses_nul_and_non_utf8():
    with pytest.raises(bake.BakeError, match="NUL byte"):
        bake.check_path_text("a\0b.wav", "audio file")
    with pytest.raises(bake.BakeError, match=r"not valid UTF-8.*rename") as e:
        bake.check_path_text(os.fsdecode(b"caf\xe9.wav"), "audio file")
    assert "\\xe9" in str(e.value)  # the byte shown as an escape, the message itself is clean text
    str(e.value).encode("utf-8")
    assert bake.check_path_text(b"ok.wav", "audio file") == "ok.wav"
    assert bake.check_path_text("new\nline.wav", "audio file") == "new\nline.wav"


def test_display_name_escapes_control_characters_and_bytes():
    assert bake.display_name("dir/new\nline.wav") == "new\\nline.wav"
    assert bake.display_name(os.fsdecode(b"/x/caf\xe9.wav")) == "caf\\xe9.wav"
    assert bake.display_name("a\x1bb") == "a\\x1bb"
    assert bake.display_name("plain.wav") == "plain.wav"


def test_load_features_refuses_odd_paths_with_a_message(tmp_path):
    from gdpnet import Model  # noqa: F401  (the module must import)

    for bad, msg in (("x\0.wav", "NUL byte"), (os.fsdecode(b"\xff.wav"), "not valid UTF-8")):
        with pytest.raises(bake.BakeError, match=msg):
            bake.load_features(None, audio=str(tmp_path / bad))
