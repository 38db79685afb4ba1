"""Replays the Python fuzz corpora and regressions (fuzz/python/) through the fuzz targets.

Each file of fuzz/python/corpus/<target>/ and fuzz/python/regressions/<target>/ goes
through the same function of fuzz/python/targets.py that atheris runs
(scripts/fuzz_python.sh), in plain Python: the reader must accept it or refuse it with
its documented error naming the file. The peak of Python's traced allocations is
bounded too: a small hostile file must not make a reader allocate more than a few
times its size.
"""
import os
import sys
import tracemalloc

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
FUZZ = os.path.join(os.path.dirname(HERE), "fuzz", "python")
sys.path.insert(0, FUZZ)

import targets  # noqa: E402

pytestmark = pytest.mark.filterwarnings("ignore::gdpnet.vocaset.VocasetWarning")

#: Traced bytes a replayed input may allocate at its peak: the readers' own small
#: folders and the model load (npy_windows) stay far below, a bomb far above.
PEAK_LIMIT = 256 << 20


def _inputs():
    out = []
    for kind, root in (("corpus", targets.CORPUS), ("regressions", targets.REGRESSIONS)):
        if not os.path.isdir(root):
            continue
        for target in sorted(os.listdir(root)):
            folder = os.path.join(root, target)
            for name in sorted(os.listdir(folder)):
                out.append(pytest.param(target, os.path.join(folder, name), id=f"{kind}/{target}/{name}"))
    return out


INPUTS = _inputs()


def test_every_input_folder_is_a_target():
    folders = {p.values[0] for p in INPUTS}
    assert folders, "no fuzz inputs found"
    assert folders <= set(targets.TARGETS), folders - set(targets.TARGETS)
    assert set(targets.TARGETS) <= {p.values[0] for p in INPUTS if "corpus" in p.id}, \
        "every target has seeds in fuzz/python/corpus/<target>/"


@pytest.fixture(scope="module", autouse=True)
def _model_loaded_once():
    targets.ready_model()  # outside the traced peak of the first npy_windows input


@pytest.mark.parametrize("target,path", INPUTS)
def test_replay(target, path):
    with open(path, "rb") as f:
        data = f.read()
    tracemalloc.start()
    try:
        targets.TARGETS[target](data)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < PEAK_LIMIT, f"{path}: peak traced allocation {peak / 2**20:.0f} MiB"


def test_a_harness_reports_a_finding():
    """The targets fail on a reader that crashes (the replay can fail)."""
    saved = targets.alignment.read_alignment

    def broken(path):
        raise KeyError("label")
    targets.alignment.read_alignment = broken
    try:
        with pytest.raises(KeyError):
            targets.TARGETS["alignment"](b"{}")
    finally:
        targets.alignment.read_alignment = saved
    with pytest.raises(targets.Finding):
        targets.refused(ValueError("a message without the file"), "clip.json")


def _list_clips(path):
    headless = targets._headless()

    class Args:
        audio, features, batch_dir, list = [], [], None, str(path)
    return headless._clips(Args)


def test_batch_list_reader(tmp_path):
    """The add-on's --list reader (headless.py): a list naming no clips is refused naming the
    list; lines with bytes that are not UTF-8 or a NUL are kept as they are, so that the clip
    fails alone when it is baked (gdpnet.bake.check_path_text), not the whole batch."""
    import os

    lst = tmp_path / "clips.txt"
    lst.write_text("# clips\nline01.wav\nf.npy\n")
    assert _list_clips(lst) == [(str(tmp_path / "line01.wav"), "audio"), (str(tmp_path / "f.npy"), "features")]
    lst.write_bytes(b"# only comments\n\n")
    with pytest.raises(ValueError, match=f"--list {lst}.*names no clips"):
        _list_clips(lst)
    lst.write_bytes(b"a.wav\n\xff.wav\na\x00b.wav\n")
    got = [os.fsencode(p) for p, _ in _list_clips(lst)]
    assert got == [os.fsencode(str(tmp_path)) + b"/" + n for n in (b"a.wav", b"\xff.wav", b"a\x00b.wav")]
