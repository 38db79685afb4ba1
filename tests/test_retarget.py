"""Retargeting without Blender: key names, presets, pairs, head frames, the characters and
plans onto them (gdpnet.retarget, gdpnet.characters; docs/retarget.md)."""
import numpy as np
import pytest

from gdpnet import _native as nat
from gdpnet import bake as B
from gdpnet import characters, retarget as R


@pytest.mark.parametrize("name, norm", [
    ("mouthSmile_L", "mouthsmileleft"), ("mouthSmileLeft", "mouthsmileleft"), ("mouthSmile.R", "mouthsmileright"),
    ("Mouth Smile Left", "mouthsmileleft"), ("eyeBlinkL", "eyeblinkleft"), ("viseme_PP", "pp"), ("V_aa", "aa"),
    ("MBP", "mbp"), ("jawOpen", "jawopen"), ("E", "e")])
def test_normalise_name(name, norm):
    assert R.normalise_name(name) == norm


def test_presets_are_recognised_in_other_spellings():
    names = ["Basis", "viseme_sil", "viseme_PP", "viseme_aa", "viseme_oh", "extra"]
    keys, how = R.match_keys(names, None)
    assert keys == ["viseme_sil", "viseme_PP", "viseme_aa", "viseme_oh"] and how == "preset visemes"
    arkit_l = [n.replace("Left", "_L").replace("Right", "_R") for n in R.ARKIT]
    keys, how = R.match_keys(arkit_l, "auto")
    assert how == "preset arkit" and len(keys) == 52
    keys, how = R.match_keys(["AI", "E", "O", "U", "MBP", "FV", "rest"], "preston-blair")
    assert how == "preset preston-blair" and "MBP" in keys


def test_explicit_keys_and_refusals():
    assert R.match_keys(["a", "b", "c"], "b, c") == (["b", "c"], "chosen keys")
    assert R.match_keys(["a", "b"], ["a"]) == (["a"], "chosen keys")
    with pytest.raises(B.BakeError, match="no shape key 'zzz'"):
        R.match_keys(["a", "b"], "a,zzz")
    with pytest.raises(B.BakeError, match="none of the key presets"):
        R.match_keys(["foo", "bar"], None)
    with pytest.raises(B.BakeError, match="none of the keys of preset"):
        R.match_keys(["foo"], "arkit")
    assert R.match_keys(["gdpnet:rig jaw", "jawOpen", "mouthClose", "mouthFunnel"], None)[0] == \
        ["jawOpen", "mouthClose", "mouthFunnel"]  # a bake's own keys are never the user's


def test_symmetric_pairs():
    names = ["jawOpen", "mouthSmile_L", "mouthSmile_R", "mouthStretchLeft", "mouthStretchRight",
             "mouthLeft", "mouthRight", "browDown_R"]
    assert R.symmetric_pairs(names) == [(0,), (1, 2), (3, 4), (5,), (6,), (7,)]


def test_head_frame_of_both_conventions():
    ch = characters.arkit_head()
    loop = nat.find_mouth_loop(ch["vertices"], ch["faces"])
    assert R.head_frame(ch["vertices"], loop)[0] == "flame"
    bl = characters.to_blender(ch)
    name, rot = R.head_frame(bl["vertices"], loop)
    assert name == "blender"
    np.testing.assert_allclose(bl["vertices"] @ rot.T, ch["vertices"], atol=1e-6)
    with pytest.raises(B.BakeError, match="head frame"):
        R.head_frame(ch["vertices"], loop, "sideways")
    backwards = ch["vertices"] * np.array([-1, 1, -1], np.float32)  # facing -z, y up
    with pytest.raises(B.BakeError, match="not at the front"):
        R.head_frame(backwards, loop)


def _character(ch, **kw):
    keys = {k: np.asarray(v, np.float32) - ch["vertices"] for k, v in ch["keys"].items()}
    return R.Character(name=ch["name"], rest=ch["vertices"], faces=ch["faces"], keys=keys,
                       lips_group=ch["lips_group"], **kw)


def test_characters_are_what_they_claim():
    a = characters.arkit_head()
    assert list(a["keys"]) == list(R.ARKIT)
    assert np.abs(a["keys"]["tongueOut"] - a["vertices"]).max() == 0  # no tongue
    v = characters.viseme_head()
    demo = nat.demo_head()
    assert len(v["vertices"]) != len(demo["vertices"]) and len(v["keys"]) == 15
    c = characters.closed_head()
    assert len(nat.boundary_loops(c["faces"])) == 1  # the neck only: the mouth is sewn
    with pytest.raises(ValueError):
        nat.find_mouth_loop(c["vertices"], c["faces"])
    assert R.find_lips(_character(c))[1] == "group"
    assert R.find_lips(_character(a))[1] == "loop"
    p = characters.plain_head()
    assert p["keys"] == {} and np.ptp(p["vertices"][:, 1]) > 2.0  # ten times the size


def test_no_mouth_and_no_group_is_refused():
    c = characters.closed_head()
    with pytest.raises(B.BakeError, match="gdpnet_lips"):
        R.find_lips(_character(c, frame="auto").__class__(name="x", rest=c["vertices"], faces=c["faces"]))


def test_rig_keys_scale_with_the_character():
    small = _character(characters.plain_head(1.0))
    big = _character(characters.plain_head(10.0))
    ks, kb = R.rig_keys(small), R.rig_keys(big)
    assert list(ks) == [R.RIG_KEY_PREFIX + c for c in R.RIG_CHANNELS]
    for name in ks:
        np.testing.assert_allclose(kb[name], 10 * ks[name], rtol=1e-4, atol=1e-6)
    # in Blender's frame the rig's keys are turned with the character
    bl = characters.to_blender(characters.plain_head(1.0))
    kbl = R.rig_keys(_character(bl))
    jaw = ks[R.RIG_KEY_PREFIX + "jaw"]
    np.testing.assert_allclose(kbl[R.RIG_KEY_PREFIX + "jaw"], np.stack([jaw[:, 0], -jaw[:, 2], jaw[:, 1]], 1),
                               atol=1e-6)
