"""The ``python3 -m gdpnet`` command line: the table of its subcommands and their exit codes.

Every subcommand is one row of COMMANDS: its name, its help, the function that adds its
arguments to its parser and the function that runs it (``run(args) -> int``). The small
commands (features, synth, predict, speak, info) are written here; bench, check, train,
eval, ablation, eval-real and align-real live beside the code they drive (gdpnet.bench,
gdpnet.check, gdpnet.experiment, gdpnet.ablation, gdpnet.realspeech, gdpnet.alignment).

Exit status, the same for every command:

    0    done
    1    failed: an unexpected error. One line "gdpnet CMD: failed: <error>" on stderr; with
         the environment variable GDPNET_DEBUG set (to anything but 0) the traceback too.
         ``check`` also exits 1 when one of its checks fails.
    2    refused input or output. One line "gdpnet CMD: error: <problem>" on stderr: a bad
         argument, a missing, unreadable or damaged file, an input a format reader or the
         bake refuses (ValueError: FormatError, BakeError, ...), a build without a speech
         synthesiser asked to speak, an output that cannot be written (a full disk, a
         read-only or missing folder: "cannot write PATH: REASON", from the Python writers,
         gdpnet.atomic.WriteError, and the native ones alike; the file at PATH is then as
         it was).
    130  cancelled (Ctrl+C, or gdpnet.Cancelled).
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
import traceback
from dataclasses import dataclass
from typing import Callable, Optional

from . import ablation, alignment, atomic, bake, bench, check, console, experiment, frontends, jsonfile, realspeech, synth
from ._native import Cancelled, demo_head, find_mouth_loop, read_mesh

#: Exit statuses (see the module docstring).
EXIT_DONE, EXIT_FAILED, EXIT_REFUSED, EXIT_CANCELLED = 0, 1, 2, 130

#: Errors that mean the input was refused rather than that the command failed.
REFUSED = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
           PermissionError, synth.SpeechUnavailable)

EPILOG = ("exit status: 0 done, 1 failed (an unexpected error; set GDPNET_DEBUG=1 for its traceback), "
          "2 refused input or output (bad arguments or files, an output that cannot be written; one line "
          "'gdpnet CMD: error: ...'), 130 cancelled")


# --- the small commands -----------------------------------------------------------------

def _info_arguments(p) -> None:
    p.add_argument("model", help="model file (.safetensors)")
    p.add_argument("--json", action="store_true", help="one-line JSON")


def _run_info(args) -> int:
    model = bake.load_model(args.model)
    c = model.config
    fe = frontends.for_model(model)
    info = {
        "path": args.model,
        "num_vertices": c.num_vertices, "feature_type": c.feature_type, "feature_dim": c.feature_dim,
        "front_end": fe.alias if fe else None,
        "fps": c.fps, "identities": list(model.identity_names), "dense": c.dense,
        "attention": c.attention, "latent": c.latent, "num_coeffs": c.num_coeffs,
        "metadata": dict(model.metadata),
    }
    print(json.dumps(info, indent=None if args.json else 2))
    return 0


def _npy_path(path: str) -> str:
    """Where an --out .npy goes: ``path``, with ".npy" appended when it lacks it (as numpy.save)."""
    return path if path.endswith(".npy") else path + ".npy"


def _features_arguments(p) -> None:
    p.add_argument("audio", help="audio file (WAV, FLAC, OGG)")
    p.add_argument("--out", required=True, help="output .npy path")
    p.add_argument("--fps", type=float, default=60.0, help="output frame rate (default 60)")


def _run_features(args) -> int:
    if not args.fps > 0:
        raise ValueError(f"--fps must be positive, got {args.fps:g}")
    fe = frontends.NATIVE
    feats = fe.from_audio(args.audio, fps=args.fps)
    atomic.save_npy(_npy_path(args.out), feats)
    print(f"{args.out}: {feats.shape[0]} windows of {feats.shape[1]} x {feats.shape[2]} "
          f"({fe.name}, {args.fps:g} fps)")
    return 0


def _synth_arguments(y) -> None:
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
    y.add_argument("--engines", default=",".join(synth.ENGINES),
                   help="comma-separated speech synthesisers of the speakers' voices (default: "
                        f"{','.join(synth.ENGINES)}; gdpnet/voices.py, docs/voices.md)")
    y.add_argument("--dry", action="store_true",
                   help="read every sentence as the synthesiser does (no silence before and after, no pauses, "
                        "breaths, room tone, vocal-tract, microphone or room variation; gdpnet/delivery.py)")


def _run_synth(args) -> int:
    if args.demo_head:
        head = demo_head()
        template, loop, faces = head["vertices"], head["mouth_loop"], head["faces"]
    else:
        template, faces = read_mesh(args.template)
        if args.mouth_loop:
            what = "a mouth loop (a JSON list of vertex indices)"
            loop = jsonfile.read_json(args.mouth_loop, what)
            if not isinstance(loop, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in loop):
                raise ValueError(f"{args.mouth_loop} is not {what}")
        else:
            loop = find_mouth_loop(template, faces)
            console.say(f"synth: mouth loop found on {args.template}: {len(loop)} vertices")
    t0 = time.perf_counter()

    def progress(done, total):
        console.progress(f"synth: {done}/{total}")

    info = synth.generate(template, loop, args.out, subjects=args.subjects, sentences=args.sentences,
                          seed=args.seed, language=args.language, fps=args.fps,
                          cross_language=not args.no_cross_language, faces=faces, progress=progress,
                          how=synth.delivery.DRY if args.dry else synth.delivery.Delivery(),
                          engines=[e.strip() for e in args.engines.split(",") if e.strip()])
    console.end_line()
    print(f"{args.out}: {len(info['speakers'])} speakers, {info['frames']} frames "
          f"in {time.perf_counter() - t0:.1f} s")
    return 0


def _predict_arguments(pr) -> None:
    pr.add_argument("--model", help="model file (.safetensors; default: the shipped ready model, "
                                    "gdpnet/models/ready.safetensors, docs/ready-model.md)")
    src = pr.add_mutually_exclusive_group(required=True)
    src.add_argument("--audio", help="audio file (WAV, FLAC, OGG)")
    src.add_argument("--features", help="feature windows (.npy) or VOCA processed_audio_deepspeech.pkl")
    pr.add_argument("--subject", help="subject in a .pkl feature file")
    pr.add_argument("--sentence", help="sentence in a .pkl feature file")
    pr.add_argument("--template", required=True, help="template mesh (PLY/OBJ) in the model's topology")
    pr.add_argument("--out", required=True, help="output .npy path")
    pr.add_argument("--style", default=bake.MEAN_STYLE,
                    help="identity name or index, 'mean' (equal weights), or a mix 'name=w,name=w' "
                         "(default: mean)")
    pr.add_argument("--fps", type=float, help="output frame rate (default: the model's)")
    seal = pr.add_mutually_exclusive_group()
    seal.add_argument("--seal", metavar="JSON",
                      help="lip seal: the clip's phoneme timing (a phoneme file of 'speak --phonemes' or an "
                           "alignment file of 'align-real'); the lips shut over every /m b p/")
    seal.add_argument("--transcript", metavar="TEXT",
                      help="lip seal from the clip's words, aligned to its audio with pocketsphinx")


#: predict writes its (F, N, 3) output in chunks of about this many bytes (gdpnet.npystream)
PREDICT_CHUNK_BYTES = 32 << 20


def _run_predict(args) -> int:
    """Vertices (F, N, 3) of a clip at --fps (default: the model's rate), as in a bake.

    Memory does not grow with F x N: the plan holds the clip's coefficients (F, K), and the
    vertices are computed and written PREDICT_CHUNK_BYTES at a time; an output larger than
    the free space of its folder is refused before the prediction."""
    import numpy as np

    from . import npystream

    model = bake.load_model(args.model)  # None: the ready model
    try:
        template, faces = read_mesh(args.template)
    except ValueError as exc:
        raise bake.BakeError(str(exc)) from exc
    fps = float(model.fps) if args.fps is None else args.fps
    if not fps > 0:
        raise bake.BakeError(f"--fps must be positive, got {args.fps}")

    def progress(done, total):
        console.progress(f"predict: {done}/{total} frames")

    out = _npy_path(args.out)

    def room(frames, vertices):  # before the prediction: refuse an output the disk cannot take
        try:
            npystream.check_room(out, npystream.npy_bytes((frames, vertices, 3), np.float32),
                                 f"the output ({frames} frames x {vertices} vertices x 3 float32)")
        except ValueError as exc:
            raise bake.BakeError(f"{exc}; give a lower --fps or a shorter clip") from None

    plan = bake.plan_bake(model, template, audio=args.audio, features=args.features,
                          subject=args.subject, sentence=args.sentence, style=args.style,
                          scene_fps=fps, mode="basis", progress=progress, check_frames=room,
                          seal=args.seal, transcript=args.transcript, faces=faces)
    console.end_line()
    shape = (plan.num_frames, plan.num_vertices, 3)
    rows = max(1, PREDICT_CHUNK_BYTES // (shape[1] * 12))
    npystream.write_npy(out, shape, np.float32,
                        (plan.frame_vertices(j, min(j + rows, shape[0])) for j in range(0, shape[0], rows)))
    sealed = f"; lip seal over {plan.seal['bilabials']} bilabials" if plan.seal else ""
    print(f"{out}: {shape[0]} frames of {shape[1]} vertices at {fps:g} fps{sealed}")
    return 0


def _speak_arguments(sp) -> None:
    sp.add_argument("text")
    sp.add_argument("--out", required=True, help="output .wav (16-bit mono)")
    sp.add_argument("--language", default="en")
    sp.add_argument("--voice", default="m1", help="espeak-ng variant (m1-m7, f1-f5, ...)")
    sp.add_argument("--rate", type=int, default=160, help="words per minute")
    sp.add_argument("--pitch", type=int, default=50, help="0-99")
    sp.add_argument("--phonemes", metavar="FILE",
                    help="also write the phoneme timing as JSON ({text, seconds, phonemes: [{phoneme, start}]}), "
                         "e.g. for a phoneme contact sheet of a bake of the WAV")


def _run_speak(args) -> int:
    info = synth.speak(args.text, args.out, phonemes_path=args.phonemes, language=args.language,
                       variant=args.voice, rate_wpm=args.rate, pitch=args.pitch)
    print(f"{args.out}: {info['seconds']:.2f} s at {info['sample_rate']} Hz, {info['phonemes']} phonemes"
          + (f"; timing in {args.phonemes}" if args.phonemes else ""))
    return 0


# --- the table --------------------------------------------------------------------------

@dataclass(frozen=True)
class Command:
    """One subcommand: ``add_arguments(parser)`` fills its parser, ``run(args)`` returns
    its exit status (or raises: see main)."""
    name: str
    help: str
    add_arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]
    description: Optional[str] = None


COMMANDS = (
    Command("bench", "measure inference and training speed and peak memory", bench.add_arguments, bench.run,
            'Prints one line per figure; with --json each line is {"name": ..., "value": ..., "unit": ...}.'),
    Command("features", "native speech features of an audio file as (F, 16, D) .npy", _features_arguments,
            _run_features, "Decodes WAV/FLAC/OGG, resamples to 16 kHz and writes the native log-mel windows, "
                           "one per output frame."),
    Command("synth", "generate a synthetic talking-head corpus in VOCASET's format", _synth_arguments, _run_synth,
            "Speech by espeak-ng, mouth motion by a procedural rig driven by the phoneme timing; see "
            "gdpnet/synth.py."),
    Command("predict", "predicted vertices of a clip as an (F, N, 3) .npy", _predict_arguments, _run_predict,
            "Predicts the animation of a template mesh for an audio file (the model's front end computes "
            "its features) or a feature file (.npy windows, VOCA .pkl), resampled to --fps like a Blender "
            "bake (gdpnet/bake.py)."),
    Command("train", "train a model on a VOCASET-format folder", experiment.add_train_arguments,
            experiment.run_train, "Trains one of the paper's variants (a-f) on the folder's training split, "
                                  "validating on its validation split each epoch."),
    Command("eval", "mean vertex error and LVE of a model on a split", experiment.add_eval_arguments,
            experiment.run_eval),
    Command("ablation", "train variants a-f and write the paper's Tables 1 and 2", ablation.add_arguments,
            ablation.run),
    Command("eval-real", "how a model articulates on the real-speech clips of data/real (lips closed at "
                         "M B P, open at open vowels, at rest in silence)", realspeech.add_arguments, realspeech.run,
            "Predicts each clip with the model and reads the lip gap against its forced alignment: AUC and "
            "contrast of open vowels vs bilabials, offset from rest in silences, and the contrast relative to "
            "the same text spoken by espeak-ng (docs/real-speech.md)."),
    Command("align-real", "forced phone alignment of the real-speech clips with pocketsphinx",
            alignment.add_arguments, alignment.run,
            "Writes data/real/alignments/<id>.json with PyPI's pocketsphinx 5 (bash scripts/real_speech_env.sh "
            "makes an environment that has it; docs/real-speech.md)."),
    Command("speak", "synthesise a sentence with espeak-ng into a WAV file", _speak_arguments, _run_speak),
    Command("check", "check that this machine runs GDPnet (CPU, glibc, the native module, a small "
                     "prediction, audio and mesh I/O)", check.add_arguments, check.run),
    Command("info", "print a model file's configuration and metadata", _info_arguments, _run_info),
)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line "gdpnet CMD: error: ...", exit 2."""
    label = "gdpnet"

    def error(self, message):
        self.exit(EXIT_REFUSED, f"{self.label}: error: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    p = _Parser(prog="python3 -m gdpnet", epilog=EPILOG,
                description="GDPnet: speech-driven 3D facial animation (C++ core). "
                            "Subcommands print their own --help.")
    p.add_argument("--version", action="version", version=f"gdpnet {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND")
    p.command_parsers = {}
    for cmd in COMMANDS:
        c = sub.add_parser(cmd.name, help=cmd.help, description=cmd.description or cmd.help.capitalize() + ".",
                           epilog=EPILOG)
        c.label = f"gdpnet {cmd.name}"
        cmd.add_arguments(c)
        c.set_defaults(command_run=cmd.run)
        p.command_parsers[cmd.name] = c
    return p


def parse(parser: argparse.ArgumentParser, argv=None) -> argparse.Namespace:
    """parse_args, with unknown arguments reported by the command that got them."""
    args, extra = parser.parse_known_args(argv)
    if extra:
        where = parser.command_parsers.get(getattr(args, "command", None) or "", parser)
        where.error(f"unrecognized arguments: {' '.join(extra)}")
    return args


def _debug() -> bool:
    return os.environ.get("GDPNET_DEBUG", "") not in ("", "0")


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text or type(exc).__name__


def _printable_file_names() -> None:
    """File names that are not UTF-8 (surrogate escapes in Python) print as their own bytes on
    stdout, as ls prints them, and with backslash escapes on stderr, instead of failing."""
    for stream, errors in ((sys.stdout, "surrogateescape"), (sys.stderr, "backslashreplace")):
        reconfigure = getattr(stream, "reconfigure", None)
        # only the process's own streams: one a caller put in their place stays as it is
        if reconfigure is not None and stream in (sys.__stdout__, sys.__stderr__):
            try:
                reconfigure(errors=errors)
            except (ValueError, OSError):  # a stream that cannot change (closed, or not text)
                pass


def main(argv=None) -> int:
    """Runs one command line; returns its exit status (see the module docstring)."""
    _printable_file_names()
    parser = build_parser()
    try:
        args = parse(parser, argv)
    except SystemExit as exc:  # --help, --version (0) and usage errors (2)
        return exc.code if isinstance(exc.code, int) else EXIT_DONE
    if not getattr(args, "command_run", None):
        parser.print_help()
        return EXIT_REFUSED
    label = f"gdpnet {args.command}"
    try:
        return args.command_run(args)
    except (Cancelled, KeyboardInterrupt):
        console.say(f"{label}: cancelled")
        return EXIT_CANCELLED
    except atomic.WriteError as exc:  # the previous file at exc.path is kept
        console.say(f"{label}: error: {_one_line(exc)}")
        return EXIT_REFUSED
    except REFUSED as exc:
        console.say(f"{label}: error: {_one_line(exc)}")
        if _debug():
            traceback.print_exc()
        return EXIT_REFUSED
    except Exception as exc:  # noqa: BLE001 - every other error is a failure of the command
        console.end_line()
        if _debug():
            traceback.print_exc()
        console.say(f"{label}: failed: {type(exc).__name__}: {_one_line(exc)}"
                    + ("" if _debug() else " (set GDPNET_DEBUG=1 for the traceback)"))
        return EXIT_FAILED
