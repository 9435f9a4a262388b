"""The `o3dface` command: thin sub-commands over the library, each imported only when run.

Each entry names a module and a function `main(argv) -> int`. A sub-command's module owns its
own argparse parser; errors a user can fix (bad files, bad names: any o3dface.errors.O3DFaceError)
come back as one line on stderr and exit code 2, never as a traceback.
"""

from __future__ import annotations

import importlib
import sys

from .errors import O3DFaceError, UserError, message  # noqa: F401  (o3dface.cli.UserError still works)

# command words -> (module, function, one-line help)
COMMANDS = {
    ("app",): ("o3dface.app.retarget_app", "main", "open the GUI: live side-by-side retargeting and the 38-point picker"),
    ("retarget",): ("o3dface.take.cli", "main", "headless retargeting of recordings onto targets, with export"),
    ("faces",): ("o3dface.tracking.cli", "main", "list the people in a clip (P1 = the performer; retarget --face ID picks one)"),
    ("fit",): ("o3dface.correspondence.cli", "main", "find the 38 control points (and --dense, all 468) on a target mesh with no clicks"),
    ("view",): ("o3dface.view.cli", "main", "look at a take in a web browser (served from here, or one --html file)"),
    ("sample",): ("o3dface.sample.recording", "main", "make the embedded sample RGB-D recording with ground truth"),
    ("bench", "deform"): ("o3dface.bench.deform", "main", "deformation benchmark (the paper's Fig. 7 and beyond)"),
    ("bench", "app"): ("o3dface.bench.app", "main", "the app's frame rate and memory over a long playback (soak)"),
    ("bench", "export"): ("o3dface.bench.export", "main", "export benchmark: seconds, peak memory, file size per writer"),
    ("evaluate", "tracking"): ("o3dface.evaluate.tracking", "main", "tracking accuracy on a recording with ground truth"),
    ("evaluate", "fit"): ("o3dface.evaluate.fit", "main", "zero-click fit accuracy and dense vs 38-point driving against ground truth"),
    ("evaluate", "quality"): ("o3dface.evaluate.quality", "main", "retargeting error of every method against ground truth"),
    ("evaluate", "arkit"): ("o3dface.evaluate.arkit", "main", "the 52 ARKit weights solved from tracking against ground truth"),
    ("rig",): ("o3dface.arkit.rig", "main", "give a head ARKit's 52 blendshapes as glTF morph targets (no clicks)"),
    ("stream",): ("o3dface.arkit.stream", "main", "stream ARKit weights live: Live Link Face UDP or VMC OSC"),
    ("bench", "stream"): ("o3dface.arkit.stream", "bench_main", "latency capture -> packet of o3dface stream"),
}


def _usage():
    lines = ["usage: o3dface COMMAND [options]   (o3dface COMMAND --help for its options)", "", "commands:"]
    for words, (_, _, text) in COMMANDS.items():
        lines.append(f"  {' '.join(words):<20} {text}")
    return "\n".join(lines)


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(_usage())
        return 0
    if argv[0] == "--version":
        from o3dface import __version__

        print(__version__)
        return 0
    for words, (module, func, _) in sorted(COMMANDS.items(), key=lambda kv: -len(kv[0])):
        if tuple(argv[: len(words)]) == words:
            entry = getattr(importlib.import_module(module), func)
            try:
                return int(entry(argv[len(words):]) or 0)
            except O3DFaceError as exc:      # UserError and every library error: one line, exit 2
                print(f"o3dface {' '.join(words)}: error: {message(exc)}", file=sys.stderr)
                return 2
            except OSError as exc:  # unwritable output folder, full disk, permissions: the user's to fix
                where = f": {exc.filename}" if exc.filename else ""
                print(f"o3dface {' '.join(words)}: error: {exc.strerror or exc}{where}", file=sys.stderr)
                return 2
            except KeyboardInterrupt:
                print("interrupted", file=sys.stderr)
                return 130
    print(f"o3dface: unknown command {' '.join(argv[:2])!r}\n\n{_usage()}", file=sys.stderr)
    return 2


if __name__ == "__main__":
    sys.exit(main())
