"""Headless and batch bakes, in Blender or in a Python with the ``bpy`` module.

In Blender: ``blender -b [scene.blend] --python-exit-code 1 -P <this file or scripts/bake.py> -- ARGS``.
With PyPI's ``bpy`` (Blender as a Python module): ``python <this file or scripts/bake.py> [--] ARGS``;
there is no ``blender scene.blend`` there, so ``--scene scene.blend`` opens the scene to start
from (it works in Blender too).

One clip:
    blender -b --python-exit-code 1 -P scripts/bake.py -- --model m.safetensors \\
        --audio line.wav --mesh head.ply --out line.blend [--preview line.png]
    python scripts/bake.py --model m.safetensors --audio line.wav --mesh head.ply --out line.blend
Several clips (one .blend each, in the --out folder):
    blender -b scene.blend --python-exit-code 1 -P scripts/bake.py -- --model m.safetensors \\
        --batch-dir clips/ --object Head --out baked/
    python scripts/bake.py --scene scene.blend --model m.safetensors --batch-dir clips/ \\
        --object Head --out baked/

Batch outputs: <out>/<name>.blend (and .png, .abc) where <name> is the clip's file name
without its extension, made safe by gdpnet.bake.output_name: path separators, control
characters (NUL, newlines), bytes that are not UTF-8 and <>:"|?* become "_", a leading "."
becomes "_", a name over 200 bytes is cut and ends in "~<hash>", and a name already used in
the batch (case-insensitively) gets "_<extension>", then "_2", "_3", ...; so whatever a
--list line or a file name holds, nothing is written outside --out. A clip whose path has a
NUL byte or is not UTF-8 fails alone with a message saying so, as does any clip whose input
is refused (one line each; the batch goes on and exits 1). What one clip made in Blender (its sound datablock) is freed once the next clip replaced it, so a long
batch keeps a flat memory (scripts/bench_batch.py).

Exit status: 0 done; 2 an input was refused or the arguments are wrong (the message says
why; no traceback); 1 some clips of a batch failed (the others are written); 130
interrupted. In Blender, ``--python-exit-code 1`` makes any unexpected Python error exit 1
as well (a plain Python does so by itself).
"""
import os
import sys

if __name__ == "__main__" and not __package__:  # run as a file (-P, or python FILE): import the package
    sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    from gdpnet_blender import headless as _self

    sys.exit(_self.main())

import argparse  # noqa: E402
import errno  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import bpy  # noqa: E402

from . import baking, preview  # noqa: E402
from ._deps import core, gdpnet  # noqa: E402

PROG = "gdpnet bake"


def build_parser():
    B = core()
    if in_blender():
        prog = "blender -b [scene.blend] --python-exit-code 1 -P scripts/bake.py --"
    else:
        prog = f"{os.path.basename(sys.executable)} scripts/bake.py [--]"
    p = argparse.ArgumentParser(
        prog=prog,
        description="Bakes GDPnet lipsync onto a mesh and saves .blend files (see docs/blender.md).",
        epilog="Run in Blender (blender -b [scene.blend] --python-exit-code 1 -P scripts/bake.py -- ARGS) "
               "or in a Python with the bpy module (python scripts/bake.py ARGS); there, --scene opens "
               "the .blend to start from.")
    p.add_argument("--scene", metavar="BLEND",
                   help="open this .blend first and bake into it (with --object: onto its object); "
                        "the way to start from a scene where the bpy module has no 'blender FILE' "
                        "command line (default: the .blend Blender opened, else an empty scene)")
    p.add_argument("--model", help="model file (.safetensors; default: the shipped ready model, "
                                   "trained on the demo head)")
    src = p.add_argument_group("input clips (one or more)")
    src.add_argument("--audio", nargs="+", action="extend", default=[], metavar="FILE",
                     help="audio files (WAV, FLAC, OGG)")
    src.add_argument("--features", nargs="+", action="extend", default=[], metavar="FILE",
                     help="feature files (.npy windows, VOCA .pkl)")
    src.add_argument("--batch-dir", metavar="DIR", help="every audio and .npy feature file in DIR")
    src.add_argument("--list", metavar="FILE", help="text file with one input path per line (# comments)")
    src.add_argument("--subject", help="subject in a .pkl feature file")
    src.add_argument("--sentence", help="sentence in a .pkl feature file")
    tgt = p.add_mutually_exclusive_group(required=True)
    tgt.add_argument("--mesh", help="mesh (PLY/OBJ) imported as a new object: in the model's topology, or any "
                                    "head with a mouth (see --retarget)")
    tgt.add_argument("--object", help="mesh object of the opened .blend to bake onto")
    tgt.add_argument("--demo-head", action="store_true", help="the built-in demo head")
    p.add_argument("--up", choices=("y", "z"), default="y",
                   help="up axis of --mesh/--demo-head (y: FLAME's convention, turned to Blender's z up "
                        "by the object's rotation; the vertex data keeps the model's coordinates)")
    p.add_argument("--out", required=True,
                   help="output .blend (one clip) or output folder (several clips: <clip>.blend each)")
    p.add_argument("--retarget", choices=baking.TARGETS, default="auto",
                   help="what the bake drives: topology (the model's vertices: the mesh has its topology), "
                        "keys (the mesh's own shape keys), rig (a mouth rig built on the mesh), auto "
                        "(topology when the vertex count is the model's, else keys when the mesh has "
                        "shape keys, else rig; the default)")
    p.add_argument("--keys", metavar="PRESET_OR_LIST",
                   help="keys target: a preset (arkit, visemes, preston-blair), 'auto' (the preset that "
                        "matches; the default) or key names 'jawOpen,mouthClose,...'")
    p.add_argument("--strength", type=float, default=1.0, help="retargeting: scale of the mouth motion (0..3)")
    p.add_argument("--smoothing", type=float, default=1.0,
                   help="retargeting: temporal smoothing, relative to the default (0: none; up to 10)")
    p.add_argument("--asymmetric", action="store_true",
                   help="retargeting: fit left and right keys separately (default: a pair shares a weight)")
    p.add_argument("--model-head", metavar="MESH",
                   help="retargeting with a model of another head than the demo head: its template mesh")
    p.add_argument("--seal", metavar="JSON|auto",
                   help="lip seal: the clip's phoneme timing (a phoneme file of 'gdpnet speak --phonemes' or "
                        "an alignment file of 'gdpnet align-real'); the lips shut over every /m b p/. 'auto': "
                        "each audio file's <name>.phonemes.json or <name>.alignment.json beside it, where "
                        "there is one")
    p.add_argument("--transcript", metavar="TEXT",
                   help="lip seal from the clip's words, aligned to its audio with pocketsphinx (one clip)")
    p.add_argument("--mode", choices=list(baking.WRITERS), default="basis",
                   help="bake mode of the topology target (default: basis)")
    p.add_argument("--style", default=baking.MEAN_STYLE,
                   help="identity name or index, 'mean' (equal weights over the model's identities), or a "
                        "mix 'name=w,name=w' (default: mean)")
    p.add_argument("--fps", help="scene frame rate: 24, 25, 29.97, 30000/1001, ... (default: the scene's)")
    p.add_argument("--start-frame", type=int, help="frame where the audio starts (default: the scene's start)")
    p.add_argument("--no-sound", action="store_true", help="no sound strip")
    p.add_argument("--pack-audio", action="store_true", help="pack the audio into the .blend")
    p.add_argument("--keep-range", action="store_true", help="keep the scene's frame range (default: fit it)")
    p.add_argument("--preview", metavar="PNG",
                   help="render a preview: a PNG (one clip) or a folder (<clip>.png each, batch)")
    p.add_argument("--preview-frames", type=int, default=6,
                   help="frames on the preview's contact sheet (1: a still of the middle frame)")
    p.add_argument("--preview-size", type=int, default=256, help="pixels per preview frame")
    p.add_argument("--preview-focus", choices=("head", "mouth"), default="head",
                   help="frame the whole mesh, or a close-up of the vertices that move most")
    p.add_argument("--preview-yaw", type=float, default=30.0, help="camera angle around the head (degrees)")
    p.add_argument("--preview-phonemes", metavar="JSON",
                   help="the clip's phoneme timing (gdpnet speak --phonemes): the preview shows frames at "
                        "open vowels, /m b p/, /f v/ and rounded vowels, labelled, framed on the mouth")
    p.add_argument("--engine", choices=("workbench", "cycles"), default="workbench", help="preview renderer")
    p.add_argument("--alembic", metavar="ABC",
                   help="also export Alembic (a file, or a folder in a batch); skipped with a warning "
                        "where Blender was built without Alembic")
    p.add_argument("--threads", type=int, default=0, help="prediction threads (0: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    return p


def _clips(args):
    B = core()
    clips = [(a, "audio") for a in args.audio] + [(f, "features") for f in args.features]
    if args.batch_dir:
        if not os.path.isdir(args.batch_dir):
            raise B.BakeError(f"--batch-dir {args.batch_dir} is not a folder")
        for name in sorted(os.listdir(args.batch_dir)):
            ext = os.path.splitext(name)[1].lower()
            path = os.path.join(args.batch_dir, name)
            if ext in B.AUDIO_EXTENSIONS:
                clips.append((path, "audio"))
            elif ext == ".npy":
                clips.append((path, "features"))
        if not clips:
            raise B.BakeError(f"--batch-dir {args.batch_dir} holds no audio (.wav .flac .ogg) or .npy files")
    if args.list:
        try:
            # bytes that are not UTF-8 come through as the file system's own (surrogateescape):
            # the clip that names them is refused alone (gdpnet.bake.check_path_text)
            with open(args.list, encoding="utf-8", errors="surrogateescape", newline=None) as f:
                lines = [ln.strip() for ln in f]
        except OSError as exc:
            raise B.BakeError(f"--list {args.list}: {exc.strerror}") from None
        base = os.path.dirname(os.path.abspath(args.list))
        listed = 0
        for ln in lines:
            if ln and not ln.startswith("#"):
                path = ln if os.path.isabs(ln) else os.path.join(base, ln)
                kind = "features" if os.path.splitext(ln)[1].lower() in B.FEATURE_EXTENSIONS else "audio"
                clips.append((path, kind))
                listed += 1
        if not listed:
            raise B.BakeError(f"--list {args.list} names no clips (one audio or feature file a line, "
                              "'#' starts a comment)")
    if not clips:
        raise B.BakeError("no input: give --audio, --features, --batch-dir or --list")
    return clips


def _target(args, scene):
    B = core()
    g = gdpnet()
    if args.object:
        obj = bpy.data.objects.get(args.object)
        if obj is None or obj.type != "MESH":
            meshes = sorted(o.name for o in bpy.data.objects if o.type == "MESH")
            what = "is not a mesh" if obj is not None else "does not exist"
            raise B.BakeError(f"object '{args.object}' {what} (mesh objects here: "
                              f"{', '.join(meshes) if meshes else 'none'})")
        return obj
    if args.demo_head:
        head = g.demo_head()
        verts, faces, name = head["vertices"], head["faces"], "demo_head"
    else:
        if not os.path.isfile(args.mesh):
            raise B.BakeError(f"mesh file {args.mesh} does not exist")
        try:
            verts, faces = g.read_mesh(args.mesh)
        except ValueError as exc:
            raise B.BakeError(str(exc)) from None
        name = os.path.splitext(os.path.basename(args.mesh))[0]
    me = bpy.data.meshes.new(name)
    me.from_pydata(verts.tolist(), [], faces.tolist())
    me.validate(verbose=False)
    me.polygons.foreach_set("use_smooth", [True] * len(me.polygons))
    me.materials.append(preview.skin_material())
    me.update()
    obj = bpy.data.objects.new(name, me)
    if args.up == "y":
        obj.rotation_euler = (math.pi / 2, 0.0, 0.0)
    scene.collection.objects.link(obj)
    return obj


def _alembic(obj, scene, rec, path, warn):
    if not bpy.app.build_options.alembic:
        warn(f"Alembic skipped ({path}): this Blender was built without Alembic "
             f"(bpy.app.build_options.alembic is False)")
        return
    for o in scene.objects:
        o.select_set(o == obj)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.wm.alembic_export(filepath=os.path.abspath(path), start=rec["start_frame"],
                              end=rec["start_frame"] + rec["frames"] - 1, selected=True)


def _phoneme_preview(obj, scene, rec, path, args):
    from gdpnet import phonemes

    try:
        utt = phonemes.read_phonemes(args.preview_phonemes)
    except (OSError, ValueError) as exc:
        raise core().BakeError(f"--preview-phonemes {args.preview_phonemes}: {exc}") from None
    cells = phonemes.pick_frames(utt["phonemes"], rec["scene_fps"], start_frame=rec["start_frame"],
                                 duration_s=utt.get("seconds"))
    if not cells:
        raise core().BakeError(f"--preview-phonemes {args.preview_phonemes}: no phoneme to show")
    preview.phoneme_sheet(scene, [obj], cells, path, size=args.preview_size, engine=args.engine,
                          yaw_deg=args.preview_yaw)


def _preview(obj, scene, rec, path, args):
    if args.preview_phonemes:
        return _phoneme_preview(obj, scene, rec, path, args)
    first, n = rec["start_frame"], rec["frames"]
    k = max(1, min(args.preview_frames, n))
    frames = [first + (n - 1) // 2] if k == 1 else \
        [first + int(round(i * (n - 1) / (k - 1))) for i in range(k)]
    made = []
    old_camera = scene.camera
    try:
        if scene.camera is None:
            if args.preview_focus == "mouth":
                centre, radius = preview.moving_bounds(obj, frames, scene)
            else:
                centre, radius = preview.object_bounds([obj], frames, scene)
            made = preview.add_camera_and_lights(scene, centre, radius, yaw_deg=args.preview_yaw)
        preview.configure_render(scene, args.preview_size, args.engine)
        saved = preview.stamp_frame_numbers(scene) if k > 1 else {}
        try:
            preview.contact_sheet(scene, frames, path)
        finally:
            preview.restore_stamp(scene, saved)
    finally:
        preview.remove_objects(made)
        scene.camera = old_camera


#: The names of a clip's phoneme timing beside its audio file, for ``--seal auto``.
SEAL_SIDECARS = (".phonemes.json", ".alignment.json")


def _seal_for(args, path: str, kind: str, warn):
    """The lip seal's timing file for one clip: --seal's file, or for ``--seal auto`` the
    clip's sidecar (None, with a warning, where it has none)."""
    if args.seal != "auto":
        return args.seal
    stem = os.path.splitext(path)[0]
    found = [stem + ext for ext in SEAL_SIDECARS if kind == "audio" and os.path.isfile(stem + ext)]
    if found:
        return found[0]
    warn(f"{os.path.basename(path)}: no {' or '.join('<name>' + e for e in SEAL_SIDECARS)} beside it; "
         "baked without the lip seal")
    return None


def _free_unused_sounds(keep):
    """Removes the sound datablocks a batch's earlier clips left behind: those not in
    ``keep`` (the scene's own before the batch) that nothing uses any more (the next clip's
    bake replaced their strip). Blender keeps such datablocks, and their audio handles, until
    the file is reloaded; a batch of 1,000 clips would hold 1,000 of them."""
    for s in list(bpy.data.sounds):
        if s not in keep and s.users == 0:
            bpy.data.sounds.remove(s)


def in_blender() -> bool:
    """True inside the Blender program, False in a Python that imported the bpy module."""
    return bool(bpy.app.binary_path)


def command_args(argv=None):
    """The command's arguments: what follows ``--``; in a plain Python without ``--``, all."""
    argv = sys.argv if argv is None else argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    return [] if in_blender() else argv[1:]


def open_scene(path):
    """Opens the .blend ``path`` (BakeError naming the problem when it cannot)."""
    B = core()
    if not os.path.isfile(path):
        raise B.BakeError(f"--scene {path} does not exist")
    try:
        # use_scripts=False: a scene from elsewhere never runs its own Python (text blocks
        # registered to run, driver expressions), whatever the Blender preferences allow
        bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False, use_scripts=False)
    except RuntimeError as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else "unreadable"
        raise B.BakeError(f"--scene {path} cannot be opened as a .blend file ({msg})") from None


def _save_blend(path, B):
    """Saves the scene as a copy at ``path``, atomically: Blender writes a temporary .blend
    beside it (gdpnet.atomic.staged), which replaces ``path`` once complete. BakeError
    "cannot write PATH: REASON" when Blender cannot write it (the file at ``path`` is kept)."""
    import importlib

    atomic = importlib.import_module(gdpnet().__name__ + ".atomic")
    try:
        with atomic.staged(path) as tmp:
            bpy.ops.wm.save_as_mainfile(filepath=tmp, copy=True, check_existing=False)
    except atomic.WriteError as exc:
        raise B.BakeError(str(exc)) from None
    except RuntimeError as exc:  # Blender's report: on a full disk it may give another errno's text
        reason = str(exc).strip()
        try:
            st = os.statvfs(os.path.dirname(os.path.abspath(path)))
            needed = max(1 << 20, os.path.getsize(path) if os.path.isfile(path) else 0)
            if os.strerror(errno.ENOSPC) in reason or st.f_bavail * st.f_frsize < needed:
                reason = os.strerror(errno.ENOSPC)
        except OSError:
            pass
        raise B.BakeError(f"cannot write {path}: {reason}") from None


def run(args, log, warn):
    B = core()
    g = gdpnet()
    clips = _clips(args)
    batch = len(clips) > 1 or bool(args.batch_dir) or bool(args.list)
    out = os.path.abspath(args.out)
    if batch and (args.transcript or (args.seal and args.seal != "auto")):
        raise B.BakeError("--transcript and --seal FILE describe one clip; in a batch use --seal auto "
                          "(each clip's <name>.phonemes.json or <name>.alignment.json)")
    if not batch and not out.lower().endswith(".blend"):
        raise B.BakeError(f"--out {args.out}: one clip is saved as a .blend file (give a name ending in .blend)")
    if batch:
        if os.path.exists(out) and not os.path.isdir(out):
            raise B.BakeError(f"--out {args.out}: several clips need an output folder")
        os.makedirs(out, exist_ok=True)
    elif not os.path.isdir(os.path.dirname(out)):
        raise B.BakeError(f"--out {args.out}: folder {os.path.dirname(out)} does not exist")
    if args.preview_frames < 1 or not 16 <= args.preview_size <= 4096:
        raise B.BakeError("--preview-frames must be >= 1 and --preview-size in 16 .. 4096")
    B.load_model(args.model)  # refuse a bad model (or a missing ready model) before touching the scene
    if args.scene:
        open_scene(args.scene)
    if not bpy.data.filepath and not args.object:
        bpy.ops.wm.read_factory_settings(use_empty=True)  # no .blend opened: an empty scene
    scene = bpy.context.scene
    if args.fps is not None:
        scene.render.fps, scene.render.fps_base = B.parse_fps(args.fps)
    obj = _target(args, scene)
    used, failed = set(), []
    sounds_before = set(bpy.data.sounds)
    for i, (path, kind) in enumerate(clips):
        if batch:
            _free_unused_sounds(sounds_before)
        # a name of its own in the --out folder, whatever the clip's path holds
        stem = B.output_name(path, used)
        shown = B.display_name(path)
        label = f"[{i + 1}/{len(clips)}] {shown}: " if batch else ""
        t0 = time.perf_counter()
        last = [-1]

        def progress(f):
            pct = int(f * 100)
            if not args.quiet and pct // 10 != last[0]:
                last[0] = pct // 10
                print(f"\r{PROG}: {label}{pct}%", end="", file=sys.stderr, flush=True)

        try:
            B.check_path_text(path, "audio file" if kind == "audio" else "feature file")
            rec = baking.bake(obj, args.model, audio=path if kind == "audio" else None,
                              features=path if kind == "features" else None, subject=args.subject,
                              sentence=args.sentence, style=args.style, mode=args.mode,
                              target=args.retarget, keys=args.keys, strength=args.strength,
                              smoothing=args.smoothing, symmetric=not args.asymmetric,
                              model_head=args.model_head, seal=_seal_for(args, path, kind, warn),
                              transcript=args.transcript, start_frame=args.start_frame, scene=scene,
                              add_sound=not args.no_sound,
                              fit_range=not args.keep_range, pack_audio=args.pack_audio,
                              threads=args.threads, progress=progress)
            blend = os.path.join(out, stem + ".blend") if batch else out
            _save_blend(blend, B)  # a folder that fills up fails this clip, with its message
        except B.BakeError as exc:
            if not args.quiet:
                print(file=sys.stderr)
            if not batch:
                raise
            warn(f"{shown} failed: {exc}")
            failed.append(path)
            continue
        if not args.quiet:
            print(file=sys.stderr)
        for w in rec["warnings"]:
            warn(w)
        if args.alembic:
            _alembic(obj, scene, rec, os.path.join(args.alembic, stem + ".abc") if batch else args.alembic, warn)
        png = None
        if args.preview:
            if batch:
                os.makedirs(args.preview, exist_ok=True)
            png = os.path.join(args.preview, stem + ".png") if batch else args.preview
            _preview(obj, scene, rec, png, args)
        what = rec["mode"] if rec["mode"] != "retarget" else f"{rec['target']}: {len(rec['driven'] or rec['keys'])} keys"
        if rec.get("lip_seal"):
            what += f", lip seal over {rec['lip_seal']['bilabials']} bilabials"
        log(f"{blend}: {rec['frames']} frames ({what}, {rec['scene_fps']:g} fps) from frame "
            f"{rec['start_frame']} on '{obj.name}' in {time.perf_counter() - t0:.2f} s"
            + (f"; preview {png}" if png else ""))
    if batch:
        _free_unused_sounds(sounds_before)
    if failed:
        warn(f"{len(failed)} of {len(clips)} clips failed")
        return 1
    return 0


def main(argv=None):
    """Entry point; ``argv`` defaults to the command's arguments (command_args)."""
    if argv is None:
        argv = command_args()

    def log(msg):
        print(f"{PROG}: {msg}")

    def warn(msg):
        print(f"{PROG}: warning: {msg}", file=sys.stderr)

    try:
        B = core()
        g = gdpnet()
    except ImportError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    args = build_parser().parse_args(argv)
    try:
        return run(args, log, warn)
    except B.BakeError as exc:
        print(f"{PROG}: error: {exc}", file=sys.stderr)
        return 2
    except (g.Cancelled, KeyboardInterrupt):
        print(f"{PROG}: interrupted", file=sys.stderr)
        return 130
