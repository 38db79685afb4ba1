"""Tests of the lip seal (gdpnet.lipseal): the lips shut over every /m b p/ of a clip whose
phoneme timing is known, the bake stays exact, frames away from the bilabials unchanged."""
import json
import os
import subprocess
import sys
import wave

import numpy as np
import pytest

import gdpnet
from gdpnet import alignment, bake, lipseal, phonemes
from gdpnet import _native as nat
from conftest import ROOT

TEXT = "My mother bought a warm pie for the boy, who saw a blue moon."


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """TEXT spoken by espeak-ng: (wav path, phoneme file, utterance)."""
    if not hasattr(nat, "synthesize"):
        pytest.skip("this build has no espeak-ng")
    d = tmp_path_factory.mktemp("seal")
    utt = nat.synthesize(TEXT)
    x = np.clip(np.asarray(utt["samples"], np.float64), -1, 1)
    wav = str(d / "sentence.wav")
    with wave.open(wav, "wb") as w:
        w.setnchannels(1)
        w.setsampwidth(2)
        w.setframerate(int(utt["sample_rate"]))
        w.writeframes(np.round(x * 32767).astype("<i2").tobytes())
    ph = str(d / "sentence.phonemes.json")
    phonemes.write_phonemes(ph, utt, text=TEXT)
    return wav, ph, utt


@pytest.fixture(scope="module")
def head():
    demo = nat.demo_head()
    v = np.asarray(demo["vertices"], np.float32)
    return v, demo["mouth_loop"], nat.MouthRig(v, demo["mouth_loop"])


def gaps_of(plan, rig):
    return np.array([rig.lip_gap(v) for v in plan.frame_vertices()])


def test_seal_weights_hold_ramp_and_vanish():
    t = np.arange(0.0, 1.0, 0.001)
    w = lipseal.seal_weights([(0.2, 0.3), (0.31, 0.35)], t, ramp_s=0.03)
    assert np.all(w[(t >= 0.2) & (t <= 0.35)] == 1)           # inside, and between close holds
    assert np.all(w[(t <= 0.17 - 1e-9) | (t >= 0.38 + 1e-9)] == 0)  # beyond the ramps
    up = w[(t > 0.17) & (t < 0.2)]
    assert np.all(np.diff(up) >= 0) and 0 < up.min() < up.max() < 1
    assert lipseal.seal_weights([], t).max() == 0


def test_holds_follow_the_corpus_rule(clip):
    """/m/ from 15 ms before its sound to the next phoneme; /p/ the 45 ms before its burst;
    a long /b/ over its own voiced closure (gdpnet.phonemes, Coarticulation)."""
    _, path, utt = clip
    t = lipseal.read_timing(path)
    assert t.source == "phonemes sentence.phonemes.json" and len(t.holds) == 8
    ev = [(p[0].strip("ˈˌ"), p[1]) for p in utt["phonemes"]]
    nxt = {i: ev[i + 1][1] for i in range(len(ev) - 1)}
    want = []
    for i, (seg, s) in enumerate(ev):
        if seg == "p":
            want.append((s - 0.045 - 0.015, s))
        elif seg == "m" or (seg == "b" and nxt[i] - s >= phonemes.SHORT_STOP_S):
            want.append((max(0.0, s - 0.015), nxt[i]))
        elif seg == "b":
            want.append((s - 0.045 - 0.015, s))
    np.testing.assert_allclose(np.array(t.holds), np.array(sorted(want)), atol=1e-9)


def test_alignment_files_give_holds(tmp_path):
    al = alignment.Alignment(clip="c", duration_s=1.0, transcript="a map",
                             words=[("a", "a", 0.1, 0.2), ("map", "map", 0.2, 0.6)],
                             phones=[("AH", 0.1, 0.2, 0), ("M", 0.2, 0.3, 1), ("AE", 0.3, 0.45, 1),
                                     ("P", 0.45, 0.6, 1)],
                             silences=[("<sil>", 0.0, 0.1), ("<sil>", 0.6, 1.0)])
    path = str(tmp_path / "c.alignment.json")
    alignment.write_alignment(path, al)
    t = lipseal.read_timing(path)
    np.testing.assert_allclose(t.holds, [(0.185, 0.3), (0.435, 0.6)])
    assert lipseal.timing(al).holds == t.holds


@pytest.mark.parametrize("content, message", [
    ("{", "not a phoneme or alignment file"),
    ('{"words": []}', "not a phoneme file"),
    ('{"seconds": 1, "phonemes": [{"phoneme": "m"}]}', "start"),
    ('[1, 2]', "not a phoneme file"),
])
def test_bad_timing_files_are_refused_by_name(tmp_path, content, message):
    path = tmp_path / "t.json"
    path.write_text(content)
    with pytest.raises(lipseal.SealError) as e:
        lipseal.read_timing(str(path))
    assert "t.json" in str(e.value) and message in str(e.value)


def test_missing_files_and_bad_holds_are_refused(tmp_path):
    with pytest.raises(lipseal.SealError, match="does not exist"):
        lipseal.read_timing(str(tmp_path / "missing.json"))
    with pytest.raises(lipseal.SealError, match="start <= end"):
        lipseal.timing([(0.3, 0.2)])
    with pytest.raises(lipseal.SealError, match="not int"):
        lipseal.timing(5)


@pytest.mark.parametrize("fps", [24.0, 30.0, 60.0])
def test_the_seal_closes_every_bilabial_and_leaves_the_rest(clip, head, fps):
    """The issue's measure on a held-out sentence: the gap at each bilabial's hold (its
    middle frame) within 15% of the clip's range; frames where no seal reaches are the
    unsealed bake's, to the bit; the bake stays template + bias + basis @ c."""
    wav, path, _ = clip
    v, loop, rig = head
    plain = bake.plan_bake(None, v, audio=wav, scene_fps=fps)
    sealed = bake.plan_bake(None, v, audio=wav, scene_fps=fps, seal=path)
    g0, g1 = gaps_of(plain, rig), gaps_of(sealed, rig)
    holds = lipseal.read_timing(path).holds
    mids = [int(round(0.5 * (a + b) * fps)) for a, b in holds]
    lo, span = g1.min(), np.ptp(g1)
    rel = [(g1[k] - lo) / span for k in mids]
    assert max(rel) <= 0.15, rel
    assert np.ptp(g1) > 0.8 * np.ptp(g0)  # the open vowels stay open
    w = lipseal.seal_weights(holds, np.arange(sealed.num_frames) / fps)
    far = w == 0
    assert far.sum() > 0.5 * len(w)
    np.testing.assert_array_equal(sealed.frame_vertices()[far], plain.frame_vertices()[far])
    assert np.all(g1 <= g0 + 1e-6)  # the seal only closes
    assert sealed.column_names()[-1] == "seal" and sealed.column_names()[0] == "c00"
    assert sealed.basis.shape[1] == plain.basis.shape[1] + 1
    assert sealed.summary()["lip_seal"]["bilabials"] == 8 and "lip_seal" not in plain.summary()
    # basis-mode keys reproduce the sealed vertices exactly (as the add-on writes them)
    keys = sealed.column_keys() - sealed.template
    rebuilt = sealed.offset_key()[None] + np.einsum("jk,knc->jnc", sealed.key_values().astype(np.float64), keys)
    np.testing.assert_allclose(rebuilt, sealed.frame_vertices(), atol=1e-5)


def test_seal_inputs_are_checked(clip, head, tmp_path):
    wav, path, _ = clip
    v, loop, _ = head
    with pytest.raises(bake.BakeError, match="not both"):
        bake.plan_bake(None, v, audio=wav, seal=path, transcript=TEXT)
    with pytest.raises(bake.BakeError, match="lip seal: .*does not exist"):
        bake.plan_bake(None, v, audio=wav, seal=str(tmp_path / "none.json"))
    with pytest.raises(bake.BakeError, match="mouth loop"):
        bake.plan_bake(None, v, audio=wav, seal=path, mouth_loop=[0, 1, 2])
    faces = np.asarray(nat.demo_head()["faces"], np.int32)
    a = bake.plan_bake(None, v, audio=wav, seal=path, faces=faces)
    b = bake.plan_bake(None, v, audio=wav, seal=path)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)  # the loop from the faces is the demo's


def test_timing_without_bilabials_adds_no_key(clip, head):
    wav, _, _ = clip
    v = head[0]
    plain = bake.plan_bake(None, v, audio=wav, scene_fps=24.0)
    p = bake.plan_bake(None, v, audio=wav, scene_fps=24.0, seal={"seconds": 1.0, "phonemes": [("a", 0.1), ("t", 0.3)]})
    assert p.column_names() == plain.column_names() and p.seal["bilabials"] == 0 and p.seal_weights is None
    np.testing.assert_array_equal(p.frame_vertices(), plain.frame_vertices())


def test_retargeting_sees_the_sealed_prediction(clip, head):
    from gdpnet import characters, retarget

    wav, path, _ = clip
    ch = characters.viseme_head()
    character = retarget.Character(name=ch["name"], rest=ch["vertices"], faces=ch["faces"], keys=ch["keys"],
                                   lips_group=ch["lips_group"])
    plain = retarget.plan_retarget(None, character, audio=wav, scene_fps=30.0)
    sealed = retarget.plan_retarget(None, character, audio=wav, scene_fps=30.0, seal=path)
    holds = lipseal.read_timing(path).holds
    mids = [int(round(0.5 * (a + b) * 30.0)) for a, b in holds]
    g = sealed.fit[:, 0]
    rel = [(g[k] - g.min()) / np.ptp(g) for k in mids]
    assert max(rel) <= 0.15, rel
    assert sealed.targets[mids, 0].max() < plain.targets[mids, 0].max()


def test_transcript_without_pocketsphinx_says_how_to_get_it(clip, head):
    try:
        import pocketsphinx  # noqa: F401
        pytest.skip("pocketsphinx is installed for this Python")
    except ImportError:
        pass
    wav, _, _ = clip
    with pytest.raises(bake.BakeError, match="lip seal: aligning the transcript needs PyPI's pocketsphinx.*"
                                             "real_speech_env.sh.*--seal FILE"):
        bake.plan_bake(None, head[0], audio=wav, transcript=TEXT)


ALIGN_PY = os.path.join(ROOT, ".venv-align", "bin", "python")


@pytest.mark.skipif(not os.path.exists(ALIGN_PY), reason="no .venv-align (bash scripts/real_speech_env.sh)")
def test_a_transcript_is_aligned_and_seals_the_same_bilabials(clip):
    """In the aligner's environment: the transcript's /m b p/ phones land on espeak-ng's own
    bilabials (each aligned hold overlaps the phoneme file's), and the predict command
    seals them."""
    wav, path, _ = clip
    code = ("import json, sys; from gdpnet import bake, lipseal, _native; "
            "t = lipseal.align_transcript(sys.argv[1], sys.argv[2]); "
            "p = bake.plan_bake(None, _native.demo_head()['vertices'], audio=sys.argv[1], transcript=sys.argv[2]); "
            "print(json.dumps([t.holds, p.seal]))")
    out = subprocess.run([ALIGN_PY, "-c", code, wav, TEXT], capture_output=True, text=True,
                         env=dict(os.environ, PYTHONPATH=ROOT), check=True).stdout
    aligned, record = json.loads(out)
    assert record["source"].startswith("transcript (pocketsphinx 5.1.1") and record["bilabials"] == 8
    espeak = lipseal.read_timing(path).holds
    assert len(aligned) == len(espeak) == 8
    for (a, b), (c, d) in zip(aligned, espeak):
        assert min(b, d) - max(a, c) > 0, (a, b, c, d)


def test_the_predict_command_seals(clip, tmp_path):
    wav, path, _ = clip
    demo = nat.demo_head()
    mesh = str(tmp_path / "head.ply")
    nat.write_mesh(mesh, demo["vertices"], demo["faces"])
    out = str(tmp_path / "v.npy")
    env = dict(os.environ, PYTHONPATH=ROOT)
    r = subprocess.run([sys.executable, "-m", "gdpnet", "predict", "--audio", wav, "--template", mesh, "--out", out,
                        "--fps", "30", "--seal", path], capture_output=True, text=True, env=env)
    assert r.returncode == 0 and "lip seal over 8 bilabials" in r.stdout, r.stderr
    want = bake.plan_bake(None, demo["vertices"], audio=wav, scene_fps=30.0, seal=path).frame_vertices()
    np.testing.assert_array_equal(np.load(out), want)
    r = subprocess.run([sys.executable, "-m", "gdpnet", "predict", "--audio", wav, "--template", mesh, "--out", out,
                        "--seal", path, "--transcript", "words"], capture_output=True, text=True, env=env)
    assert r.returncode == 2 and "not allowed with argument" in r.stderr
