"""What a mean edge longer than epsilon means, and how to get out of it, in numbers.

Plain Python (no bpy, no numpy), so that the batch's summary, the add-on's
report and its panel say the same (docs/ALGORITHM.md, Notation: coarse
meshes).
"""

import math


def coarse_advice(mean_edge, epsilon):
    """What to do when the mean edge is longer than epsilon, with numbers.

    Both are fractions of the bounding box.  A subdivision halves the edges,
    so ``ceil(log2(mean_edge / epsilon))`` levels bring them under epsilon;
    or epsilon can be raised to the mean edge.  Returns ``(levels,
    epsilon_percent)``, rounded up so that following the advice clears the
    warning."""
    if not (mean_edge > epsilon > 0):
        return 0, 100.0 * epsilon
    levels = int(math.ceil(math.log2(mean_edge / epsilon) - 1e-9))
    # round() first: 0.035 * 1000 is 35.000000000000004, which must not become 3.6%.
    return max(levels, 1), math.ceil(round(1000.0 * mean_edge, 6)) / 10.0


def times(levels):
    return {1: "once", 2: "twice"}.get(levels, "%d times" % levels)


def coarse_message(mean_edge, epsilon):
    """What happened, what it means for the map, what to do (the batch's
    summary message)."""
    levels, eps_percent = coarse_advice(mean_edge, epsilon)
    return (
        "the mean edge (%.2f%% of the box) is longer than epsilon (%.2f%%), so most "
        "windows hold only a vertex and its neighbours and the map shows the "
        "tessellation more than the surface's roughness: subdivide %s, or set epsilon "
        "to at least %.1f%%" % (100 * mean_edge, 100 * epsilon, times(levels), eps_percent)
    )


def coarse_warning(name, mean_edge, epsilon):
    """The add-on's report line: :func:`coarse_message` for the object ``name``."""
    return "%s: %s" % (name, coarse_message(mean_edge, epsilon))
