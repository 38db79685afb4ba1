"""scripts/style_floor.py on a small synthetic corpus: the oracle re-renders exactly."""
import importlib.util
import json
import os

import numpy as np
import pytest

from conftest import synth_corpus

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    return synth_corpus(tmp_path_factory, "floor", subjects=4, sentences=2, seed=5)


def _script():
    found = importlib.util.spec_from_file_location("style_floor", os.path.join(ROOT, "scripts", "style_floor.py"))
    mod = importlib.util.module_from_spec(found)
    found.loader.exec_module(mod)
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


def _basis_script():
    found = importlib.util.spec_from_file_location("basis_floor", os.path.join(ROOT, "scripts", "basis_floor.py"))
    mod = importlib.util.module_from_spec(found)
    found.loader.exec_module(mod)
    return mod


def test_basis_floor_is_below_the_model_error(corpus, tmp_path, capsys):
    from gdpnet import cli, experiment, vocaset
    import gdpnet

    model = str(tmp_path / "m.safetensors")
    assert cli.main(["train", "--data", corpus, "--out", model, "--variant", "a", "--epochs", "1",
                     "--augment", "0"]) == 0
    capsys.readouterr()
    assert _basis_script().main(["--model", model, "--data", corpus, "--train-every", "1", "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    ds = vocaset.VocaSet(corpus)
    # The projection is the least-squares best within the model's output space: below
    # what the model itself predicts, and a prediction of the model lies in that space.
    own = experiment.evaluate(gdpnet.Model.load(model), ds, "test")["mean"]["mve_mm"]
    assert 0 <= res["test"]["mve_mm"] < own
    m = gdpnet.Model.load(model)
    mod = _basis_script()
    pred = m.predict(ds.sentence_features(*ds.available("test")[0], experiment.native_features(
        experiment.corpus_fps(ds))), ds.templates[ds.available("test")[0][0]])
    p = m.parameters()
    d = pred.reshape(len(pred), -1).astype(np.float64) - ds.templates[ds.available("test")[0][0]].reshape(1, -1) \
        - p["dec.out.bias"]
    w = p["dec.out.weight"].astype(np.float64)
    assert np.abs(d - (d @ np.linalg.pinv(w).T) @ w.T).max() < 1e-6
    with pytest.raises(SystemExit, match="basis_floor"):
        mod.main(["--model", str(tmp_path / "missing.safetensors"), "--data", corpus])
