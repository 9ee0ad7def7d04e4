"""What a batch computes and writes, the errors it reports, and the checks
that can be made before the first file is read."""

from __future__ import annotations

import math
import os
import tempfile
import time
from dataclasses import asdict, dataclass
from typing import Optional, Tuple

from ..core.params import CURVATURE_RADIUS, EPSILON, ITERATIONS, ParameterError, RoughnessParams

#: Output formats: per mesh (ply, npz, csv) and per input file (blend, png).
FORMATS = ("ply", "npz", "csv", "blend", "png")
MESH_FORMATS = ("ply", "npz", "csv")
FILE_FORMATS = ("blend", "png")
BLENDER_FORMATS = FILE_FORMATS
DEFAULT_FORMATS = ("ply", "npz")

#: Input extensions; only ``.blend`` needs Blender (the core reads the rest).
MESH_EXTENSIONS = (".obj", ".ply", ".stl", ".off", ".blend")
BLENDER_ONLY_EXTENSIONS = (".blend",)

#: Suffix of the outputs: ``<base>_roughness.<ext>``.
OUTPUT_SUFFIX = "_roughness"
MASKING_SUFFIXES = ("_noise_rough.ply", "_noise_smooth.ply", "_masking.json")
SUMMARY_NAME = "summary"

#: Exit codes of the command.
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_SIGINT, EXIT_SIGTERM = 0, 1, 2, 130, 143

UP_AXES = ("auto", "y", "z")


class BatchUsageError(ValueError):
    """Options that cannot work here: one line on stderr, exit code 2."""


class InputError(Exception):
    """A file that cannot be processed, with the reason for its row."""


class TimedOut(InputError):
    """A file that took longer than ``--timeout``: it fails, the batch goes on."""


def timeout_message(seconds, where=""):
    return "took longer than --timeout %g s%s" % (seconds, " (%s)" % where if where else "")


class Deadline:
    """The end of a file's time (``--timeout``), measured from its start."""

    def __init__(self, seconds: Optional[float]):
        self.seconds = seconds
        self.end = None if seconds is None else time.monotonic() + float(seconds)

    def passed(self) -> bool:
        return self.end is not None and time.monotonic() > self.end

    def check(self, where=""):
        if self.passed():
            raise TimedOut(timeout_message(self.seconds, where))


class Interrupted(BaseException):
    """SIGINT or SIGTERM: a BaseException, so that no ``except Exception``
    of a file's pipeline takes it for that file's failure."""

    def __init__(self, signum):
        super().__init__(signum)
        self.signum = signum


@dataclass
class Options:
    """What to compute and write.  Radii are fractions of the bounding-box
    side (the command line takes percentages); :attr:`params` are the
    measure's."""

    epsilon: float = EPSILON.default
    curvature_radius: float = CURVATURE_RADIUS.default
    iterations: int = ITERATIONS.default
    output_dir: str = "roughness_output"
    formats: Tuple[str, ...] = DEFAULT_FORMATS
    masking: bool = False
    masking_amplitude: float = 0.0015
    seed: int = 0
    skip_existing: bool = False
    color_range: Optional[Tuple[float, float]] = None
    png_size: Tuple[int, int] = (640, 480)
    up: str = "auto"  # auto | y | z: the up axis of the png and blend outputs
    backend: str = "auto"
    threads: Optional[int] = None  # per file; 1 when files run in parallel
    timeout: Optional[float] = None  # seconds per file: past it the file fails and the batch goes on
    use_blender: bool = False  # decided by run_batch: blend/png outputs or .blend inputs
    isolate_blend: bool = True  # open each .blend in a child process (False in that child)

    @property
    def params(self) -> RoughnessParams:
        """The measure's parameters (a :class:`ParameterError` if they are out of range)."""
        return RoughnessParams(epsilon=self.epsilon, curvature_radius=self.curvature_radius, iterations=self.iterations)

    def to_dict(self):
        return asdict(self)

    @classmethod
    def from_dict(cls, d):
        d = dict(d)
        for key in ("formats", "png_size", "color_range"):
            if d.get(key) is not None:
                d[key] = tuple(d[key])
        return cls(**d)


def check_values(opts: Options):
    """The values the command line may not have checked (the API's callers)."""
    try:
        _ = opts.params  # refused here in one line, not in each worker
    except ParameterError as exc:
        raise BatchUsageError(str(exc)) from None
    if opts.color_range is not None:
        lo, hi = opts.color_range
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise BatchUsageError("--color-range: MIN and MAX must be finite numbers")
        if not lo < hi:
            raise BatchUsageError("--color-range: MIN must be below MAX")
    if not isinstance(opts.seed, int) or not 0 <= opts.seed < 2**63:
        raise BatchUsageError("--seed must be an integer >= 0, got %r" % (opts.seed,))
    if opts.timeout is not None and not (
        isinstance(opts.timeout, (int, float)) and not isinstance(opts.timeout, bool) and 0 < opts.timeout < math.inf
    ):
        raise BatchUsageError("--timeout must be a number of seconds > 0, got %r" % (opts.timeout,))
    if opts.up not in UP_AXES:
        raise BatchUsageError("--up must be one of %s" % "|".join(UP_AXES))
    bad = [f for f in opts.formats if f not in FORMATS]
    if bad:
        raise BatchUsageError("unknown format %s" % ", ".join(bad))


def check_environment(environ=None):
    """``ROUGHNESS_THREADS``, read by the core at import: a bad value must be
    a usage error here, not a traceback there."""
    environ = os.environ if environ is None else environ
    text = environ.get("ROUGHNESS_THREADS", "").strip()
    if text:
        try:
            value = int(text)
        except ValueError:
            raise BatchUsageError(
                "ROUGHNESS_THREADS=%r is not an integer (unset it, or give a number of threads >= 1)" % text
            ) from None
        if value < 1:
            raise BatchUsageError("ROUGHNESS_THREADS=%d: it must be >= 1" % value)


def check_output_dir(path):
    """Create the output folder and prove it writable, before any file is
    computed; a usage error names what is wrong."""
    probe = os.path.abspath(path)
    while probe and not os.path.lexists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if os.path.lexists(probe) and not os.path.isdir(probe):
        if probe == os.path.abspath(path):
            raise BatchUsageError("-o %s: this is a file, not a folder" % show_path(path))
        raise BatchUsageError("-o %s: %s is a file, not a folder" % (show_path(path), show_path(probe)))
    try:
        os.makedirs(path, exist_ok=True)
        with tempfile.TemporaryFile(dir=path):
            pass
    except OSError as exc:
        raise BatchUsageError(
            "-o %s: the output folder cannot be written (%s)" % (show_path(path), exc.strerror or exc)
        ) from None


def show_path(path):
    """A path as text that any stream and any JSON can hold: bytes that are
    not UTF-8 (kept by ``os.fsdecode`` as surrogates) become ``\\xNN``."""
    if isinstance(path, bytes):
        path = os.fsdecode(path)
    return path.encode("utf-8", "surrogateescape").decode("utf-8", "backslashreplace")
