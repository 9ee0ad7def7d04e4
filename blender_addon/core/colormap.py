"""Values -> colours, with the colour map of Lavoué's roughness figures.

Dark blue means smooth; the map runs through blue, cyan, green and yellow to
red, which means rough.  Pure numpy, no Blender.

The stops are given in display (sRGB) space, since that is how a user reads
them.  Blender stores FLOAT_COLOR attributes in scene-linear space, so
:func:`roughness_colors` can return linear values directly
(``linear=True``); in Solid shading the viewport shows them with the same
hues as the stops.
"""

import numpy as np

__all__ = [
    "COLORMAP_STOPS",
    "DEFAULT_PERCENTILES",
    "NAN_COLOR",
    "auto_range",
    "colormap",
    "roughness_colors",
    "srgb_to_linear",
]

#: (position, (r, g, b)) stops of the map, sRGB, positions in [0, 1].
COLORMAP_STOPS = (
    (0.0, (0.0, 0.0, 0.5)),  # dark blue: smooth
    (0.2, (0.0, 0.0, 1.0)),  # blue
    (0.4, (0.0, 1.0, 1.0)),  # cyan
    (0.6, (0.0, 1.0, 0.0)),  # green
    (0.8, (1.0, 1.0, 0.0)),  # yellow
    (1.0, (1.0, 0.0, 0.0)),  # red: rough
)

#: Percentiles used for the automatic range.  Roughness maps are very skewed
#: (a few vertices carry most of the range), so the top is clipped at the
#: 99th percentile rather than the maximum.
DEFAULT_PERCENTILES = (1.0, 99.0)

#: Colour given to values that are not finite.
NAN_COLOR = (0.5, 0.5, 0.5)


def auto_range(values, percentiles=DEFAULT_PERCENTILES):
    """The range ``(vmin, vmax)`` spanned by the given percentiles of the
    finite values.  An empty or all-NaN input gives ``(0.0, 0.0)``."""
    values = np.asarray(values, dtype=np.float64).ravel()
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 0.0
    lo_p, hi_p = percentiles
    if not (0.0 <= lo_p <= hi_p <= 100.0):
        raise ValueError("percentiles must satisfy 0 <= low <= high <= 100, got %r" % (percentiles,))
    lo, hi = np.percentile(finite, [lo_p, hi_p])
    return float(lo), float(hi)


def colormap(t):
    """Map ``t`` in [0, 1] (clipped) to sRGB colours, shape ``t.shape + (3,)``.
    Non-finite ``t`` gives :data:`NAN_COLOR`."""
    t = np.asarray(t, dtype=np.float64)
    positions = np.array([p for p, _ in COLORMAP_STOPS])
    rgb = np.array([c for _, c in COLORMAP_STOPS])
    finite = np.isfinite(t)
    tc = np.clip(np.where(finite, t, 0.0), 0.0, 1.0)
    out = np.empty(t.shape + (3,), dtype=np.float64)
    for k in range(3):
        out[..., k] = np.interp(tc, positions, rgb[:, k])
    out[~finite] = NAN_COLOR
    return out


def srgb_to_linear(c):
    """The sRGB transfer function inverted (IEC 61966-2-1), elementwise."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def roughness_colors(
    values,
    vmin=None,
    vmax=None,
    percentiles=DEFAULT_PERCENTILES,
    linear=False,
    dtype=np.float32,
):
    """RGBA colours for ``values`` and the range used.

    ``vmin``/``vmax`` left as ``None`` are taken from :func:`auto_range`.
    Values at or below ``vmin`` are dark blue, at or above ``vmax`` red.  A
    degenerate range (``vmax <= vmin``) maps everything at or below ``vmin``
    to dark blue and everything above it to red.  With ``linear=True`` the
    RGB channels are converted to scene-linear (what Blender stores in a
    FLOAT_COLOR attribute).  Alpha is 1.

    Returns ``(colors, (vmin, vmax))``, ``colors`` of shape ``(N, 4)``.
    """
    values = np.asarray(values, dtype=np.float64).ravel()
    if vmin is None or vmax is None:
        auto_lo, auto_hi = auto_range(values, percentiles)
        vmin = auto_lo if vmin is None else float(vmin)
        vmax = auto_hi if vmax is None else float(vmax)
    vmin, vmax = float(vmin), float(vmax)
    if vmax > vmin:
        t = (values - vmin) / (vmax - vmin)
    else:
        t = np.where(values > vmin, 1.0, 0.0)
        t[~np.isfinite(values)] = np.nan
    rgb = colormap(t)
    if linear:
        rgb = srgb_to_linear(rgb)
    colors = np.empty((values.size, 4), dtype=dtype)
    colors[:, :3] = rgb
    colors[:, 3] = 1.0
    return colors, (vmin, vmax)
