"""Generated meshes with thin parts: two sheets closer than a window's radius.

A ball then holds vertices of both sheets, but the window W(v, r) is only
the part connected to v inside the ball (spec §1): any search that shares
work between vertices (gangs, clusters) must still keep the far sheet out.

- :func:`folded_strip`: a strip bent into a hairpin, its two halves ``gap`` apart;
- :func:`thin_tube`: a tube whose wall (inner and outer cylinder, joined at
  both ends) is ``gap`` thick: a closed surface of genus one;
- :func:`fin_comb`: a strip folded into a square wave, fins of height
  ``height`` whose walls are ``gap`` apart.
"""

import numpy as np


def _resample(points, step, closed=False):
    """A polyline (P, 2) with vertices about ``step`` apart along it, its corners kept."""
    pts = np.vstack([points, points[:1]]) if closed else points
    out = []
    for a, b in zip(pts[:-1], pts[1:]):
        k = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        out.append(a + (b - a) * (np.arange(k)[:, None] / k))
    if not closed:
        out.append(pts[-1:])
    return np.vstack(out)


def _grid_faces(nu, nv, wrap_u=False, wrap_v=False):
    """Two triangles per cell of a (nu, nv) vertex grid, index u * nv + v, optionally wrapped."""
    cu = nu if wrap_u else nu - 1
    cv = nv if wrap_v else nv - 1
    u, v = np.meshgrid(np.arange(cu), np.arange(cv), indexing="ij")
    u, v = u.ravel(), v.ravel()
    u1, v1 = (u + 1) % nu, (v + 1) % nv
    a, b, c, d = u * nv + v, u1 * nv + v, u1 * nv + v1, u * nv + v1
    # Alternate the diagonal, so that no direction is favoured.
    flip = (u + v) % 2 == 1
    t1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    t2 = np.where(flip[:, None], np.stack([b, c, d], 1), np.stack([a, c, d], 1))
    return np.vstack([t1, t2]).astype(np.int64)


def extrude(profile, width, step):
    """The open strip swept by a polyline ``profile`` (P, 2) in the x-z plane along y over ``width``."""
    xz = _resample(np.asarray(profile, float), step)
    ny = max(2, int(np.ceil(width / step)) + 1)
    y = np.linspace(0.0, width, ny)
    v = np.empty((len(xz), ny, 3))
    v[:, :, 0] = xz[:, None, 0]
    v[:, :, 1] = y[None, :]
    v[:, :, 2] = xz[:, None, 1]
    return v.reshape(-1, 3), _grid_faces(len(xz), ny)


def revolve(profile, step):
    """The closed surface swept by a closed polyline ``profile`` (P, 2) of (radius, z) about the z axis."""
    rz = _resample(np.asarray(profile, float), step, closed=True)
    n_around = max(8, int(np.ceil(2 * np.pi * rz[:, 0].max() / step)))
    phi = 2 * np.pi * np.arange(n_around) / n_around
    v = np.empty((len(rz), n_around, 3))
    v[:, :, 0] = rz[:, None, 0] * np.cos(phi)[None, :]
    v[:, :, 1] = rz[:, None, 0] * np.sin(phi)[None, :]
    v[:, :, 2] = rz[:, None, 1]
    return v.reshape(-1, 3), _grid_faces(len(rz), n_around, wrap_u=True, wrap_v=True)


def folded_strip(length=1.0, width=0.3, gap=0.04, step=0.035):
    turn = np.pi * np.linspace(-0.5, 0.5, 9)
    bend = np.stack([length + 0.5 * gap * np.cos(turn), 0.5 * gap + 0.5 * gap * np.sin(turn)], 1)
    profile = np.vstack([[[0.0, 0.0]], bend, [[0.0, gap]]])
    return extrude(profile, width, step)


def thin_tube(radius=0.2, length=0.5, gap=0.03, step=0.04):
    profile = np.array([[radius, 0.0], [radius + gap, 0.0], [radius + gap, length], [radius, length]])
    return revolve(profile, step)


def fin_comb(fins=4, height=0.25, thickness=0.03, gap=0.03, width=0.2, step=0.03):
    profile = [[0.0, 0.0]]
    x = 0.0
    for _ in range(fins):
        profile += [[x, height], [x + thickness, height], [x + thickness, 0.0]]
        x += thickness + gap
        profile.append([x, 0.0])
    return extrude(np.array(profile), width, step)


THIN = {
    "folded strip": (folded_strip, 0.06),
    "thin tube": (thin_tube, 0.07),
    "fin comb": (fin_comb, 0.06),
}
"""name -> (generator, a window radius that spans the gap)."""
