"""The batch command line: the roughness map of many mesh files, headless.

One command line, three ways to start it::

    blender --background --python-exit-code 1 --python blender_addon/cli.py -- roughness IN... [options]
    python -m blender_addon.cli roughness IN... [options]
    blender --command roughness IN... [options]        # Blender 4.2+, extension installed

The third one is registered by :func:`register_cli_command`, which the
add-on's ``register()`` calls.  This module only parses the options; the work
is in :mod:`.batch`.
"""

import argparse
import os
import sys

if not __package__:
    # Run as a script (``blender --python blender_addon/cli.py``, ``python
    # blender_addon/cli.py``): make the folder above this one importable and
    # import the package this file belongs to by the name of its folder
    # (``blender_addon`` in the repository, ``mesh_roughness`` in an
    # installed add-on), so that the relative imports below work.
    _HERE = os.path.dirname(os.path.abspath(__file__))
    if sys.path and os.path.abspath(sys.path[0] or ".") == _HERE:
        del sys.path[0]  # `python cli.py` put the package folder itself first
    if os.path.dirname(_HERE) not in sys.path:
        sys.path.insert(0, os.path.dirname(_HERE))
    __package__ = os.path.basename(_HERE)

from . import (
    _requires,  # noqa: F401  (one line, not a traceback, without numpy)
    batch,
)
from .batch import arguments
from .core import params

__all__ = ["main", "build_parser", "register_cli_command", "unregister_cli_command"]

COMMAND = "roughness"

DESCRIPTION = """\
Compute Lavoue's perceptual roughness map (APGV 2007) of mesh files, without
Blender's window.  Inputs are files, folders or glob patterns: OBJ, PLY, STL
and OFF (read by the core's readers, float64, in the file's vertex order, in
every context) and .blend (every mesh object in it; needs Blender; each
.blend is opened with its scripts off, in a child process, so that a crash
of Blender costs that file only).  Each output is written under a temporary
name and renamed when complete; a summary table is printed and written to
OUTPUT_DIR/summary.json and summary.csv, also when the batch is interrupted.

Exit code: 0 when every file succeeded, 1 when some failed, 2 for a usage
error (nothing computed), 130 when interrupted by SIGINT (Ctrl-C), 143 by
SIGTERM."""

EPILOG = """\
output formats (--formats, comma-separated; outputs are OUTPUT_DIR/NAME_roughness.EXT):
  ply    binary PLY with the colour map as vertex colours (red/green/blue
         uchar, as MeshLab reads them): dark blue smooth, red rough
  npz    numpy arrays: roughness, curvature, curvature_smoothed, rough (the
         rough cluster, bool), vertices, faces, and the parameters
  csv    one line per vertex: index,x,y,z,roughness,curvature,curvature_smoothed,rough
  blend  Blender file with the 'roughness' float attribute and the
         'roughness_color' colour attribute on each mesh, attribute colours
         in the viewport and a camera (needs Blender)
  png    Workbench render of the colour map on a grey background (needs
         Blender); --up says which axis of the file points up
  With --masking, also NAME_noise_rough.ply and NAME_noise_smooth.ply (the
  same noise on the rough and on the smooth cluster) and NAME_masking.json,
  the demo's masking report (schema mesh-roughness/masking/1): their
  Hausdorff mean distance (relative to the bounding-box side) and MSDM2
  against the original.

Objects of a .blend input are named NAME_OBJECT; the blend and png outputs
hold all of them.  With a folder input the relative paths are kept:
--recursive meshes/ gives OUTPUT_DIR/sub/NAME_roughness.ply.

examples:
  python -m blender_addon.cli roughness bunny.obj
  python -m blender_addon.cli roughness meshes/ --recursive --formats ply,npz,csv --jobs 2
  python -m blender_addon.cli roughness 'scans/*.ply' --epsilon 2 -o out --skip-existing
  python -m blender_addon.cli roughness model.off --masking --formats npz
  blender --background --python-exit-code 1 --python blender_addon/cli.py -- \\
      roughness scene.blend part.stl --formats blend,png,npz -o out
  blender --command roughness meshes/ --jobs 2 -o out    (Blender 4.2+, extension installed)
"""


class UsageError(Exception):
    """A bad option or value: one line on stderr, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse with a one-line error instead of usage + traceback."""

    def error(self, message):
        raise UsageError(message)


def build_parser(prog=None):
    """The top-level parser (``PROG COMMAND ...``), for its help."""
    parser = _Parser(
        prog=prog or _prog(),
        description="Batch mesh roughness (Lavoue 2007).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="Run '%(prog)s roughness --help' for the options.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    sub.add_parser(COMMAND, help="compute the roughness map of mesh files")
    return parser


def build_roughness_parser(prog=None):
    """The parser of ``PROG roughness IN... [options]``."""
    p = _Parser(
        prog="%s %s" % (prog or _prog(), COMMAND),
        description=DESCRIPTION,
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    add_roughness_arguments(p)
    return p


def add_roughness_arguments(p):
    """The options of ``roughness``, by group: the inputs, the measure, the outputs, the running."""
    _input_arguments(p)
    _measure_arguments(p.add_argument_group("the measure"))
    _output_arguments(p.add_argument_group("outputs"))
    _running_arguments(p.add_argument_group("running"))


def _input_arguments(p):
    p.add_argument(
        "inputs", nargs="*", metavar="IN", help="mesh files (.obj .ply .stl .off .blend), folders or glob patterns"
    )
    g = p.add_argument_group("inputs")
    g.add_argument(
        "-r", "--recursive", action="store_true", help="also look in the sub-folders of folder inputs; '**' in patterns"
    )


def _measure_arguments(g):
    for flags, limits, what in (
        (("-e", "--epsilon"), params.EPSILON, "scale of the roughness"),
        (("--curvature-radius",), params.CURVATURE_RADIUS, "radius of the curvature tensor's window"),
    ):
        default = 100.0 * limits.default
        g.add_argument(
            *flags,
            type=arguments.radius_percent(limits),
            default=default,
            metavar="PERCENT",
            help="%s, in percent of the bounding-cube side (default %g%s)"
            % (what, default, ", the paper's" if limits is params.EPSILON else ""),
        )
    g.add_argument(
        "--iterations",
        type=arguments.iterations,
        default=params.ITERATIONS.default,
        metavar="N",
        help="iterations of the epsilon-driven Taubin smoothing (default %d)" % params.ITERATIONS.default,
    )


def _output_arguments(g):
    g.add_argument(
        "-o",
        "--output-dir",
        default="roughness_output",
        metavar="DIR",
        help="folder of the outputs and of the summary (default ./roughness_output)",
    )
    g.add_argument(
        "-f",
        "--formats",
        type=arguments.formats,
        default=batch.DEFAULT_FORMATS,
        metavar="LIST",
        help="comma-separated output formats among %s (default ply,npz); see below" % ",".join(batch.FORMATS),
    )
    g.add_argument(
        "--color-range",
        nargs=2,
        type=arguments.finite_float,
        metavar=("MIN", "MAX"),
        help="roughness values mapped to dark blue and red (default: the 1st and 99th percentiles of each mesh)",
    )
    g.add_argument(
        "--png-size",
        type=arguments.png_size,
        default=(640, 480),
        metavar="WxH",
        help="size of the png render (default 640x480)",
    )
    g.add_argument(
        "--up",
        choices=batch.UP_AXES,
        default="auto",
        help="the axis that points up in the png and blend outputs: 'auto' (default) "
        "Y for OBJ/PLY/OFF/STL files (their usual convention), Z for .blend",
    )
    g.add_argument(
        "--masking",
        action="store_true",
        help="also write the two noised variants (noise on the rough cluster, on the "
        "smooth cluster) and their Hausdorff mean and MSDM2",
    )
    g.add_argument(
        "--masking-amplitude",
        type=lambda t: arguments.percent(t, hi=10.0),
        default=0.15,
        metavar="PERCENT",
        help="noise amplitude for --masking, percent of the bounding-cube side (default 0.15, the paper's)",
    )
    g.add_argument("--seed", type=arguments.seed, default=0, help="seed of the masking noise (default 0)")


def _running_arguments(g):
    g.add_argument(
        "-j",
        "--jobs",
        type=arguments.jobs,
        default=1,
        metavar="N",
        help="files in N parallel processes (default 1; 0: one per CPU). In Blender "
        "these are background Blenders running this script",
    )
    g.add_argument(
        "--executor",
        choices=("local", "dask"),
        default="local",
        help="'local' (default): this process or --jobs processes; 'dask': each file "
        'one task of a Dask cluster (pip install "dask[distributed]"), a '
        "local one of --jobs workers unless --scheduler is given",
    )
    g.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="with --executor dask, the scheduler's address (tcp://host:8786); "
        "default $DASK_SCHEDULER_ADDRESS, else a local cluster. The output "
        "folder must be storage every worker shares",
    )
    g.add_argument(
        "--skip-existing",
        action="store_true",
        help="skip the files whose outputs all exist and were made with the same settings "
        "(to resume an interrupted batch)",
    )
    g.add_argument(
        "--timeout",
        type=arguments.seconds,
        metavar="SECONDS",
        help="time budget per file: a file that takes longer fails with that reason (its outputs "
        "removed) and the batch goes on (default: none)",
    )
    g.add_argument("-q", "--quiet", action="store_true", help="no per-file progress lines")
    g.add_argument(
        "--backend",
        choices=("auto", "native", "numpy"),
        default="auto",
        help="the roughness kernel: 'auto' (default) the native one where it is built, else numpy",
    )
    g.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    # Kept so that scripts written for earlier versions still run: the core
    # reads every mesh format now, Blender's importers are no longer used.
    g.add_argument("--reader", choices=("auto", "core"), help=argparse.SUPPRESS)


def _prog():
    """The command that was run, as the user would type it again (``--help``'s
    usage line and the errors name it)."""
    bpy = sys.modules.get("bpy")
    if bpy is not None and getattr(bpy.app, "binary_path", ""):
        if _running_as_command():
            return "blender --command"
        argv = sys.argv
        script = argv[argv.index("--python") + 1] if "--python" in argv[:-1] else "blender_addon/cli.py"
        return "blender --background --python %s --" % script
    main_spec = getattr(sys.modules.get("__main__"), "__spec__", None)
    if main_spec is not None and main_spec.name.endswith("cli"):
        return "python -m " + main_spec.name  # python -m blender_addon.cli
    argv0 = sys.argv[0] if sys.argv and sys.argv[0] else ""
    name = os.path.basename(argv0)
    if name.startswith("mesh-roughness"):  # pip's console script (mesh-roughness.exe on Windows)
        return "mesh-roughness"
    if name.endswith(".py") and os.path.abspath(argv0) == os.path.abspath(__file__):
        return "python " + argv0
    return "python -m blender_addon.cli"


def needs_blender_message():
    """What to run when a format needs Blender and this Python has no bpy:
    a command that works from wherever the user is (this file's own path,
    which after ``pip install`` is in site-packages, not a repository path)."""
    return (
        "needs Blender: run `blender --background --python-exit-code 1 --python %s -- roughness ...` "
        "(Blender 4.2+ with the extension installed: `blender --command roughness ...`), "
        "or use a Python with the bpy module (pip install bpy)" % _quote(os.path.abspath(__file__))
    )


def _quote(path):
    if sys.platform == "win32":
        return '"%s"' % path if " " in path else path
    import shlex

    return shlex.quote(path)


def _running_as_command():
    argv = sys.argv
    return any(a in ("-c", "--command") for a in argv) and "--python" not in argv


def options_from_args(args):
    if args.color_range is not None and not args.color_range[0] < args.color_range[1]:
        raise UsageError("--color-range: MIN must be below MAX")
    measure = params.RoughnessParams.from_percent(
        epsilon_percent=args.epsilon, curvature_radius_percent=args.curvature_radius, iterations=args.iterations
    )
    return batch.Options(
        epsilon=measure.epsilon,
        curvature_radius=measure.curvature_radius,
        iterations=measure.iterations,
        output_dir=os.path.abspath(args.output_dir),
        formats=tuple(args.formats),
        masking=args.masking,
        masking_amplitude=args.masking_amplitude / 100.0,
        seed=args.seed,
        skip_existing=args.skip_existing,
        up=args.up,
        backend=args.backend,
        color_range=tuple(args.color_range) if args.color_range else None,
        png_size=tuple(args.png_size),
        timeout=args.timeout,
    )


def main(argv=None, prog=None):
    """Parse ``argv`` (default: the process's arguments) and run; return the
    exit code.  Never raises for a usage error, nor for ``--help``."""
    if argv is None:
        argv = script_argv()
    argv = list(argv)
    prog = prog or _prog()
    where = prog
    try:
        if not argv or argv[0] in ("-h", "--help"):
            build_parser(prog).print_help()
            return 0 if argv else 2
        if argv[0] != COMMAND:
            raise UsageError("unknown command %r (the command is %r)" % (argv[0], COMMAND))
        where = "%s %s" % (prog, COMMAND)
        parser = build_roughness_parser(prog)
        try:
            # Options and inputs in any order: `roughness a.obj -o out b.ply`.
            args = parser.parse_intermixed_args(argv[1:])
        except SystemExit as exc:  # --help
            return int(exc.code or 0)
        if args.worker:
            return batch.worker_main()
        if not args.inputs:
            raise UsageError("no input: give mesh files, folders or patterns (see --help)")
        if args.scheduler and args.executor != "dask":
            raise UsageError("--scheduler needs --executor dask")
        opts = options_from_args(args)
        return batch.run_batch(
            args.inputs,
            opts,
            recursive=args.recursive,
            jobs=args.jobs,
            quiet=args.quiet,
            argv=argv,
            executor=args.executor,
            scheduler=args.scheduler,
        )
    except (UsageError, batch.BatchUsageError) as exc:
        sys.stderr.write("%s: error: %s\n" % (where, exc))
        sys.stderr.flush()
        return 2


def script_argv():
    """The arguments meant for this script: those after ``--`` inside
    Blender's executable, all of them in Python."""
    argv = sys.argv
    if "bpy" in sys.modules and getattr(sys.modules["bpy"].app, "binary_path", ""):
        return argv[argv.index("--") + 1 :] if "--" in argv else []
    return argv[1:]


# ---------------------------------------------------------------------------
# `blender --command roughness` (Blender 4.2+)

_cli_handle = None


def _command(argv):
    code = main([COMMAND] + list(argv), prog="blender --command")
    sys.stdout.flush()
    return code


def register_cli_command():
    """Register ``blender --command roughness`` where Blender has command
    registration (4.2+); does nothing elsewhere.  Called by the add-on's
    ``register()``."""
    global _cli_handle
    import bpy

    reg = getattr(bpy.utils, "register_cli_command", None)
    if reg is None or _cli_handle is not None:
        return
    _cli_handle = reg(COMMAND, _command)


def unregister_cli_command():
    """Undo :func:`register_cli_command`."""
    global _cli_handle
    import bpy

    if _cli_handle is None:
        return
    unreg = getattr(bpy.utils, "unregister_cli_command", None)
    if unreg is not None:
        unreg(_cli_handle)
    _cli_handle = None


def run():
    """The process's entry point (``mesh-roughness``, ``python -m blender_addon.cli``):
    :func:`main`, then the exit with its code."""
    code = main()
    sys.stdout.flush()
    sys.stderr.flush()
    bpy = sys.modules.get("bpy")
    if bpy is not None and not getattr(bpy.app, "binary_path", "") and tuple(bpy.app.version[:2]) < (5, 1):
        # The bpy module before 5.1 can crash (4.2: SIGSEGV) or deadlock (4.5:
        # a static destructor waits on its own thread) in its C++ exit handlers
        # once a .blend's drivers or a render ran. Every output is written and
        # renamed, the summary flushed: leave without them.
        os._exit(code)
    sys.exit(code)


if __name__ == "__main__":
    run()
