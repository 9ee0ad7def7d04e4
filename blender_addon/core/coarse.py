"""What a mean edge longer than epsilon means, and how to get out of it, in
numbers; and the same for a bounding box that is mostly empty (a few far
vertices make epsilon, a fraction of the whole box, cover most of the mesh).

Plain Python (no bpy; numpy only inside :func:`bulk_side`), so that the
batch's summary, the add-on's report and its panel say the same
(docs/ALGORITHM.md, Notation: coarse meshes).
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


#: The share of the vertices whose box :func:`bulk_side` measures: an
#: outlying vertex or triangle (a stray point, a far helper face) is left out.
BULK_SHARE = 0.98
#: Below this side (a fraction of the whole box) the box is mostly empty.
MOSTLY_EMPTY = 0.25


def bulk_side(vertices, share=BULK_SHARE):
    """The largest side of the box holding the central ``share`` of the
    vertices on each axis, as a fraction of the whole bounding box's largest
    side (1.0 for a box the mesh fills; numpy, imported here only)."""
    import numpy as np

    v = np.asarray(vertices, dtype=np.float64)
    if v.ndim != 2 or len(v) < 2:
        return 1.0
    whole = float((v.max(axis=0) - v.min(axis=0)).max())
    if not whole > 0:
        return 1.0
    cut = 50.0 * (1.0 - share)
    lo, hi = np.percentile(v, [cut, 100.0 - cut], axis=0)
    return float((hi - lo).max()) / whole


def sparse_box_advice(bulk, epsilon):
    """``None``, or the epsilon (percent) that gives the bulk of the mesh the
    scale ``epsilon`` gives a mesh that fills its box."""
    if not (0.0 <= bulk < MOSTLY_EMPTY and epsilon > 0):
        return None
    # Not below 0.01%, the smallest epsilon the settings take.
    return max(round(100.0 * epsilon * bulk, 4), 0.01)


def sparse_box_message(bulk, epsilon):
    """What a mostly empty box means (the batch's summary, the add-on's
    report), or ``""``: epsilon is a fraction of the whole box, so a few far
    vertices make every window hold most of the mesh (slow, and not local)."""
    advice = sparse_box_advice(bulk, epsilon)
    if advice is None:
        return ""
    return (
        "epsilon (%.3g%%) is relative to a box that is mostly empty: %.0f%% of the vertices lie within "
        "%.2g%% of its side, so each window holds most of the mesh (slow, and the map is not local): "
        "remove the outlying parts, or set epsilon to about %.3g%%"
        % (100 * epsilon, 100 * BULK_SHARE, 100 * bulk, advice)
    )


def sparse_box_warning(name, bulk, epsilon):
    """The add-on's report line for the object ``name``, or ``""``."""
    text = sparse_box_message(bulk, epsilon)
    return "%s: %s" % (name, text) if text else ""


def panel_lines(mean_edge, epsilon, bulk=1.0):
    """The panel's warning, short lines for the narrow sidebar: the coarse
    case, then the mostly empty box; ``[]`` when neither applies."""
    lines = []
    if mean_edge > epsilon > 0:
        levels, eps = coarse_advice(mean_edge, epsilon)
        lines += [
            "Edges > epsilon:",
            "the map shows the",
            "mesh's edges more",
            "than its relief.",
            "Subdivide %s," % times(levels),
            "or Epsilon \u2265 %.1f%%" % eps,
        ]
    advice = sparse_box_advice(bulk, epsilon)
    if advice is not None:
        lines += [
            "Box mostly empty:",
            "%.0f%% of vertices in" % (100 * BULK_SHARE),
            "%.2g%% of its side;" % (100 * bulk),
            "epsilon is relative",
            "to the whole box.",
            "Remove outliers, or",
            "Epsilon \u2248 %.3g%%" % advice,
        ]
    return lines
