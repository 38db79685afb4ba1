"""The ``python3 -m gdpnet`` command line."""
from __future__ import annotations

import argparse
import json
import sys


def _cmd_info(args) -> int:
    from ._native import Model

    model = Model.load(args.model)
    c = model.config
    info = {
        "path": args.model,
        "num_vertices": c.num_vertices, "feature_type": c.feature_type, "feature_dim": c.feature_dim,
        "fps": c.fps, "identities": list(model.identity_names), "dense": c.dense,
        "attention": c.attention, "latent": c.latent, "num_coeffs": c.num_coeffs,
        "metadata": dict(model.metadata),
    }
    print(json.dumps(info, indent=None if args.json else 2))
    return 0


def _cmd_check(args) -> int:
    from . import check

    return check.main(["--json"] if args.json else [])


def _cmd_features(args) -> int:
    import numpy as np

    from ._native import NATIVE_FEATURE_TYPE, audio_features

    feats = audio_features(args.audio, fps=args.fps)
    np.save(args.out, feats)
    print(f"{args.out}: {feats.shape[0]} windows of 16 x {feats.shape[2]} "
          f"({NATIVE_FEATURE_TYPE}, {args.fps:g} fps)")
    return 0


def _cmd_synth(args) -> int:
    import time

    from . import synth
    from ._native import demo_head, find_mouth_loop, read_mesh

    if args.demo_head:
        head = demo_head()
        template, loop, faces = head["vertices"], head["mouth_loop"], head["faces"]
    else:
        template, faces = read_mesh(args.template)
        if args.mouth_loop:
            with open(args.mouth_loop) as f:
                loop = json.load(f)
        else:
            loop = find_mouth_loop(template, faces)
            print(f"synth: mouth loop found on {args.template}: {len(loop)} vertices", file=sys.stderr)
    t0 = time.perf_counter()

    def progress(done, total):
        print(f"\rsynth: {done}/{total}", end="", file=sys.stderr, flush=True)

    info = synth.generate(template, loop, args.out, subjects=args.subjects, sentences=args.sentences,
                          seed=args.seed, language=args.language, fps=args.fps,
                          cross_language=not args.no_cross_language, faces=faces, progress=progress)
    print(file=sys.stderr)
    print(f"{args.out}: {len(info['speakers'])} speakers, {info['frames']} frames "
          f"in {time.perf_counter() - t0:.1f} s")
    return 0


def _cmd_predict(args) -> int:
    """Vertices (F, N, 3) of a clip at --fps (default: the model's rate), as in a bake."""
    import numpy as np

    from . import bake
    from ._native import Cancelled, read_mesh

    try:
        model = bake.load_model(args.model)
        try:
            template, _ = read_mesh(args.template)
        except ValueError as exc:
            raise bake.BakeError(str(exc)) from exc
        fps = float(model.fps) if args.fps is None else args.fps
        if not fps > 0:
            raise bake.BakeError(f"--fps must be positive, got {args.fps}")

        def progress(done, total):
            print(f"\rpredict: {done}/{total} frames", end="", file=sys.stderr, flush=True)

        plan = bake.plan_bake(model, template, audio=args.audio, features=args.features,
                              subject=args.subject, sentence=args.sentence, style=args.style,
                              scene_fps=fps, mode="per-frame", progress=progress)
        print(file=sys.stderr)
        verts = plan.frame_vertices()
        np.save(args.out, verts)
    except (ValueError, OSError) as exc:  # BakeError and FormatError are ValueErrors
        print(f"gdpnet predict: error: {exc}", file=sys.stderr)
        return 2
    except (Cancelled, KeyboardInterrupt):
        print("gdpnet predict: cancelled", file=sys.stderr)
        return 130
    print(f"{args.out}: {verts.shape[0]} frames of {verts.shape[1]} vertices at {fps:g} fps")
    return 0


def _cmd_speak(args) -> int:
    from . import synth

    info = synth.speak(args.text, args.out, language=args.language, variant=args.voice,
                       rate_wpm=args.rate, pitch=args.pitch)
    print(f"{args.out}: {info['seconds']:.2f} s at {info['sample_rate']} Hz, {info['phonemes']} phonemes")
    return 0


def _cmd_bench(args) -> int:
    from . import bench

    return bench.main(args)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python3 -m gdpnet",
        description="GDPnet: speech-driven 3D facial animation (C++ core). "
                    "Subcommands print their own --help.")
    from . import __version__
    p.add_argument("--version", action="version", version=f"gdpnet {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")

    b = sub.add_parser("bench", help="measure inference and training speed and peak memory",
                       description="Prints one line per figure; with --json each line is "
                                   '{"name": ..., "value": ..., "unit": ...}.')
    b.add_argument("--json", action="store_true", help="JSON lines instead of a table")
    b.add_argument("--repeats", type=int, default=30, help="timed repetitions (median reported)")
    b.add_argument("--frames", type=int, default=600, help="frames per inference call")
    b.add_argument("--vertices", type=int, default=5023, help="mesh size N")
    b.add_argument("--threads", type=int, default=0, help="threads (0 = all cores)")
    b.add_argument("--vocaset-epoch", action="store_true",
                   help="also time one real epoch on a VOCASET-sized set (needs about 6 GB RAM, ~1 min)")
    b.add_argument("--portable", metavar="DIR",
                   help="also time inference with the portable module unpacked in DIR (a folder "
                        "holding gdpnet/ and gdpnet.libs/; default build/portable/site when it "
                        "exists), interleaved with this build's runs")
    b.add_argument("--no-portable", action="store_true", help="skip the portable module's runs")
    b.add_argument("--rounds", type=int, default=3,
                   help="interleaved rounds of the inference figures when comparing builds")
    b.add_argument("--only", choices=["infer", "train", "vocaset"], help=argparse.SUPPRESS)
    b.set_defaults(func=_cmd_bench)

    f = sub.add_parser("features", help="native speech features of an audio file as (F, 16, D) .npy",
                       description="Decodes WAV/FLAC/OGG, resamples to 16 kHz and writes the "
                                   "native log-mel windows, one per output frame.")
    f.add_argument("audio", help="audio file (WAV, FLAC, OGG)")
    f.add_argument("--out", required=True, help="output .npy path")
    f.add_argument("--fps", type=float, default=60.0, help="output frame rate (default 60)")
    f.set_defaults(func=_cmd_features)

    y = sub.add_parser("synth", help="generate a synthetic talking-head corpus in VOCASET's format",
                       description="Speech by espeak-ng, mouth motion by a procedural rig driven by "
                                   "the phoneme timing; see gdpnet/synth.py.")
    src = y.add_mutually_exclusive_group(required=True)
    src.add_argument("--template", help="template mesh (PLY/OBJ) with an open mouth")
    src.add_argument("--demo-head", action="store_true", help="use the built-in demo head")
    y.add_argument("--mouth-loop", help="JSON list of the template's mouth boundary loop indices "
                                        "(default: found from the mesh's boundary loops)")
    y.add_argument("--out", required=True, help="output folder")
    y.add_argument("--subjects", type=int, default=12)
    y.add_argument("--sentences", type=int, default=40)
    y.add_argument("--seed", type=int, default=0)
    y.add_argument("--language", default="en")
    y.add_argument("--fps", type=float, default=60.0)
    y.add_argument("--no-cross-language", action="store_true",
                   help="skip OUT/cross_language (the test speakers reading German, French and Spanish)")
    y.set_defaults(func=_cmd_synth)

    pr = sub.add_parser("predict", help="predicted vertices of a clip as an (F, N, 3) .npy",
                        description="Predicts the animation of a template mesh for an audio file "
                                    "(native features) or a feature file (.npy windows, VOCA .pkl), "
                                    "resampled to --fps like a Blender bake (gdpnet/bake.py). "
                                    "Errors exit with status 2.")
    pr.add_argument("--model", required=True, help="model file (.safetensors)")
    src = pr.add_mutually_exclusive_group(required=True)
    src.add_argument("--audio", help="audio file (WAV, FLAC, OGG)")
    src.add_argument("--features", help="feature windows (.npy) or VOCA processed_audio_deepspeech.pkl")
    pr.add_argument("--subject", help="subject in a .pkl feature file")
    pr.add_argument("--sentence", help="sentence in a .pkl feature file")
    pr.add_argument("--template", required=True, help="template mesh (PLY/OBJ) in the model's topology")
    pr.add_argument("--out", required=True, help="output .npy path")
    pr.add_argument("--style", help="identity name or index, 'mean' (equal weights), or a mix 'name=w,name=w' (default: first)")
    pr.add_argument("--fps", type=float, help="output frame rate (default: the model's)")
    pr.set_defaults(func=_cmd_predict)

    from . import experiment

    experiment.add_parsers(sub)

    sp = sub.add_parser("speak", help="synthesise a sentence with espeak-ng into a WAV file")
    sp.add_argument("text")
    sp.add_argument("--out", required=True, help="output .wav (16-bit mono)")
    sp.add_argument("--language", default="en")
    sp.add_argument("--voice", default="m1", help="espeak-ng variant (m1-m7, f1-f5, ...)")
    sp.add_argument("--rate", type=int, default=160, help="words per minute")
    sp.add_argument("--pitch", type=int, default=50, help="0-99")
    sp.set_defaults(func=_cmd_speak)

    ck = sub.add_parser("check", help="check that this machine runs GDPnet (CPU, glibc, the native "
                        "module, a small prediction, audio and mesh I/O)")
    ck.add_argument("--json", action="store_true", help="one JSON object instead of lines")
    ck.set_defaults(func=_cmd_check)

    i = sub.add_parser("info", help="print a model file's configuration and metadata")
    i.add_argument("model", help="model file (.safetensors)")
    i.add_argument("--json", action="store_true", help="one-line JSON")
    i.set_defaults(func=_cmd_info)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from ._native import Cancelled, FormatError

    try:
        return args.func(args)
    except (FormatError, ValueError, FileNotFoundError) as exc:
        print(f"gdpnet {args.command}: error: {exc}", file=sys.stderr)
        return 1
    except (Cancelled, KeyboardInterrupt):
        print(f"gdpnet {args.command}: cancelled", file=sys.stderr)
        return 130
    except RuntimeError as exc:
        if "no speech synthesiser" not in str(exc):  # a build without espeak-ng (portable)
            raise
        print(f"gdpnet {args.command}: error: {exc}", file=sys.stderr)
        return 1
