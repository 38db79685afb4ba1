"""What error is left when the speech is known exactly but the speaker's style is not.

The synthetic corpus (gdpnet.synth) gives every speaker random articulation gains and a
timing offset. A model that hears an unseen speaker cannot know them: they are drawn
independently of the voice. This script re-renders each sentence of a split from its own
phoneme events (espeak-ng, the same voice and rate as the corpus) with another style and
reports the mean vertex error against the corpus's frames, i.e. the error of an oracle
that knows every phoneme and its timing but assumes that style:

- ``own``: the speaker's own style (must be 0: checks the re-rendering);
- ``mean``: the mean of the training speakers' gains and offsets;
- ``unit``: gains 1, offset 0;
- each training speaker's style.

Each style is rendered twice: on the speaker's own mouth rig, and as the mean of the
displacements that the training speakers' rigs give (``.../train rigs``), added to the
speaker's template. The second is what a model that predicts displacements from the
audio and a training identity (VOCA, GDPnet) can at best know: it never sees how the
test speaker's mouth shape changes the motion. ``mean/train rigs`` is therefore the
floor of such a model's error conditioned on the mean style.

    /usr/bin/python3 scripts/style_floor.py --data DIR --split test [--json]
"""
import argparse
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from gdpnet import _native as nat  # noqa: E402
from gdpnet import vocaset  # noqa: E402


def rerender(info, subject, sentence, frames):
    """The speaker's utterance as the corpus made it: the phoneme timing corpus.json records
    (with the sentence's duration), or, for a corpus that does not record it, the same
    espeak-ng voice at the rate that gives ``frames`` frames (the corpus re-reads sentences
    outside 3-5 s at another rate)."""
    recorded = ((info.get("deliveries") or {}).get(subject) or {}).get(sentence)
    if recorded and "phonemes" in recorded:
        return {"phonemes": [(p[0], float(p[1]), False) for p in recorded["phonemes"]]}, frames / float(info["fps"])
    text = info["texts"][subject][sentence]
    spk = next(s for s in info["speakers"] if s["name"] == subject)
    voice = spk["voice"]
    if voice.get("engine", "espeak-ng") != "espeak-ng":
        raise ValueError(f"{subject}: a {voice['engine']} voice and no recorded phoneme timing")
    for rate in [voice["rate_wpm"]] + list(range(80, 451)):
        utt = nat.synthesize(text, **dict(voice, rate_wpm=rate))
        dur = len(utt["samples"]) / utt["sample_rate"]
        if len(nat.articulation_track(utt["phonemes"], dur, info["fps"], gains=spk["gains"],
                                      timing_offset_s=spk["timing_offset_s"])) == frames:
            return utt, dur
    raise ValueError(f"{subject}: could not re-read '{text}' with {frames} frames")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", required=True, help="a corpus written by gdpnet synth")
    ap.add_argument("--split", default="test", choices=["val", "test"])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    try:
        ds = vocaset.VocaSet(args.data)
    except (OSError, ValueError) as exc:
        raise SystemExit(f"style_floor: {exc}") from None
    info = ds.corpus
    if not info or "speakers" not in info:
        raise SystemExit(f"{args.data}: not a gdpnet synth corpus (no speakers in corpus.json)")
    speakers = {s["name"]: s for s in info["speakers"]}
    train = [s for s in info["speakers"] if s["role"] == "train"]
    styles = {"mean": (np.mean([s["gains"] for s in train], 0), float(np.mean([s["timing_offset_s"] for s in train]))),
              "unit": (np.ones(6), 0.0)}
    styles.update({s["name"]: (np.asarray(s["gains"]), s["timing_offset_s"]) for s in train})
    sums, frames, train_rigs = {}, 0, None
    for subj, sent in ds.available(args.split):
        gt = ds.sentence_vertices(subj, sent)
        utt, dur = rerender(info, subj, sent, len(gt))
        rig = nat.MouthRig(ds.templates[subj], info["mouth_loop"])
        if train_rigs is None:
            train_rigs = [(nat.MouthRig(ds.templates[s["name"]], info["mouth_loop"]), ds.templates[s["name"]])
                          for s in train]
        own = speakers[subj]
        for name, (gains, offset) in [("own", (own["gains"], own["timing_offset_s"]))] + list(styles.items()):
            track = nat.articulation_track(utt["phonemes"], dur, info["fps"], gains=[float(g) for g in gains],
                                           timing_offset_s=float(offset))
            pred = rig.animate(track, gt.shape[1])
            sums[name] = sums.get(name, 0.0) + np.linalg.norm(pred - gt, axis=2).mean() * len(gt)
            if name in ("own", "mean"):
                disp = np.mean([r.animate(track, gt.shape[1]) - t for r, t in train_rigs], 0)
                key = f"{name}/train rigs"
                sums[key] = sums.get(key, 0.0) + np.linalg.norm(ds.templates[subj] + disp - gt, axis=2).mean() * len(gt)
        frames += len(gt)
    res = {name: 1e3 * v / frames for name, v in sums.items()}
    if args.json:
        print(json.dumps({"split": args.split, "frames": frames, "mve_mm": res}))
    else:
        print(f"{args.split}: {frames} frames; mean vertex error (mm) of a phoneme oracle with the style (/rig) of")
        for name, v in res.items():
            print(f"  {name:<16} {v:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
