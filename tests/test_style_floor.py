"""scripts/style_floor.py on a small synthetic corpus: the oracle re-renders exactly."""
import importlib.util
import json
import os

import pytest

from conftest import synth_corpus

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "floor", subjects=4, sentences=2, seed=5)


def _script():
    spec = importlib.util.spec_from_file_location("style_floor", os.path.join(ROOT, "scripts", "style_floor.py"))
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_own_style_reproduces_the_corpus_and_other_styles_do_not(corpus, capsys):
    assert _script().main(["--data", corpus, "--split", "test", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    mve = res["mve_mm"]
    assert res["frames"] > 0
    assert mve["own"] < 1e-6  # the re-rendering is the corpus's own
    # The training speakers' rigs differ from the test speaker's: their mean displacement
    # is not exact, and an unknown style costs more on top.
    assert mve["own/train rigs"] > 1e-4
    assert mve["mean"] > 1e-4
    assert mve["mean/train rigs"] > mve["own/train rigs"]


def test_refuses_a_folder_that_is_not_a_corpus(tmp_path):
    with pytest.raises(SystemExit, match="missing VOCASET file data_verts.npy"):
        _script().main(["--data", str(tmp_path), "--split", "val"])
