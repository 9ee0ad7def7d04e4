"""The value types of the batch command line's options (``mesh-roughness roughness``).

Each parses the text of one option and, where it is wrong, says why in the
user's terms (argparse prints it as ``argument --epsilon: ...``). The ranges
of the measure's parameters come from :mod:`..core.params`, so the command
line takes exactly what the core does.
"""

import argparse
import math
import os

from ..core import params
from .options import FORMATS


def _parse(text, kind, what):
    """``kind(text)``, or argparse's error saying the text is not ``what``."""
    try:
        return kind(text)
    except ValueError:
        raise argparse.ArgumentTypeError("%r is not %s" % (text, what)) from None


def percent(text, lo=0.0, hi=50.0):
    value = _parse(text, float, "a number")
    if not (lo < value <= hi):
        raise argparse.ArgumentTypeError(
            "%g is out of range: it must be > %g and <= %g (percent of the bounding-box side)" % (value, lo, hi)
        )
    return value


def radius_percent(limits):
    """A radius in percent of the bounding-box side, within the core's limits."""
    lo, hi = 100.0 * limits.minimum, 100.0 * limits.maximum

    def parse(text):
        value = _parse(text, float, "a number")
        if not (lo <= value <= hi):
            raise argparse.ArgumentTypeError(
                "%s is out of range: it must be between %g and %g (percent of the bounding-box side)" % (text, lo, hi)
            )
        return value

    return parse


def iterations(text):
    value = _parse(text, int, "an integer")
    if not params.ITERATIONS.minimum <= value <= params.ITERATIONS.maximum:
        raise argparse.ArgumentTypeError(
            "%d is out of range %d..%d" % (value, params.ITERATIONS.minimum, params.ITERATIONS.maximum)
        )
    return value


def jobs(text):
    value = _parse(text, int, "an integer")
    if value < 0:
        raise argparse.ArgumentTypeError("must be >= 1 (or 0 for one per CPU)")
    return value or (os.cpu_count() or 1)


def formats(text):
    items = [t.strip().lower() for t in text.split(",") if t.strip()]
    if not items:
        raise argparse.ArgumentTypeError("empty list")
    bad = [t for t in items if t not in FORMATS]
    if bad:
        raise argparse.ArgumentTypeError(
            "unknown format %s (choose from %s)" % (", ".join(repr(b) for b in bad), ",".join(FORMATS))
        )
    return tuple(dict.fromkeys(items))


def png_size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError("%r is not WIDTHxHEIGHT, e.g. 640x480" % text) from None
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        raise argparse.ArgumentTypeError("%dx%d is out of range 16..8192" % (w, h))
    return (w, h)


def finite_float(text):
    value = _parse(text, float, "a number")
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError("%r is not a finite number" % text)
    return value


def seconds(text):
    value = _parse(text, float, "a number of seconds")
    if not (0 < value < math.inf):
        raise argparse.ArgumentTypeError("%r: the timeout must be a number of seconds > 0" % text)
    return value


def seed(text):
    value = _parse(text, int, "an integer")
    if value < 0:
        raise argparse.ArgumentTypeError("%d: the seed must be >= 0" % value)
    return value
