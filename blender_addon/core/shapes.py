"""Meshes the project generates: for tests, benchmarks and the demo.

They need no file, so they work on a fresh clone. Each is a function of
its parameters only, and surface noise is a function of the position (not
of the vertex), so the same shape at two resolutions carries the same
noise: what the resolution-independence test needs.
"""

from __future__ import annotations

import numpy as np


def _weld(vertices, faces, decimals=9):
    """Merge vertices that coincide (after rounding); drop faces that collapse."""
    key = np.round(vertices, decimals)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.reshape(-1)
    # Keep the first occurrence's coordinates, in order of first appearance.
    order = np.argsort(first, kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    v = vertices[first[order]]
    f = rank[inverse[faces]]
    ok = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 2] != f[:, 0])
    return v, f[ok]


def grid(n: int, size: float = 1.0):
    """A flat square patch in the plane z = 0, (n + 1)^2 vertices, centred at 0."""
    t = np.linspace(-size / 2, size / 2, n + 1)
    x, y = np.meshgrid(t, t, indexing="ij")
    v = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], axis=1)
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (i * (n + 1) + j).ravel()
    b, c, d = a + (n + 1), a + 1, a + n + 2
    # Alternate the diagonal so that the patch has no preferred direction.
    flip = ((i + j) % 2 == 0).ravel()
    f1 = np.where(flip[:, None], np.stack([a, b, d], 1), np.stack([a, b, c], 1))
    f2 = np.where(flip[:, None], np.stack([a, d, c], 1), np.stack([c, b, d], 1))
    return v, np.concatenate([f1, f2]).astype(np.int64)


def cube(n: int, size: float = 2.0):
    """The surface of a cube, each face an n x n grid, outward-facing triangles."""
    v0, f0 = grid(n, 2.0)
    parts_v, parts_f = [], []
    # (axis permutation, sign) for each of the six faces.
    for axis in range(3):
        for sign in (1.0, -1.0):
            v = np.empty_like(v0)
            others = [a for a in range(3) if a != axis]
            v[:, axis] = sign
            v[:, others[0]] = v0[:, 0]
            v[:, others[1]] = v0[:, 1]
            f = f0.copy()
            # The grid's normal is +z; keep every face pointing outwards.
            normal = np.zeros(3)
            normal[axis] = sign
            e = np.cross(v[f[0, 1]] - v[f[0, 0]], v[f[0, 2]] - v[f[0, 0]])
            if np.dot(e, normal) < 0:
                f = f[:, [0, 2, 1]]
            parts_f.append(f + sum(len(p) for p in parts_v))
            parts_v.append(v)
    v, f = _weld(np.concatenate(parts_v), np.concatenate(parts_f))
    return v * (size / 2.0), f


def cube_sphere(n: int, radius: float = 1.0):
    """A sphere made by projecting a subdivided cube: near-uniform triangles, 6 n^2 + 2 vertices."""
    v, f = cube(n)
    return v / np.linalg.norm(v, axis=1, keepdims=True) * radius, f


def icosphere(level: int, radius: float = 1.0):
    """A subdivided icosahedron: 10 * 4^level + 2 vertices, all on the sphere."""
    t = (1.0 + 5**0.5) / 2.0
    v = np.array(
        [
            [-1, t, 0],
            [1, t, 0],
            [-1, -t, 0],
            [1, -t, 0],
            [0, -1, t],
            [0, 1, t],
            [0, -1, -t],
            [0, 1, -t],
            [t, 0, -1],
            [t, 0, 1],
            [-t, 0, -1],
            [-t, 0, 1],
        ],
        float,
    )
    f = np.array(
        [
            [0, 11, 5],
            [0, 5, 1],
            [0, 1, 7],
            [0, 7, 10],
            [0, 10, 11],
            [1, 5, 9],
            [5, 11, 4],
            [11, 10, 2],
            [10, 7, 6],
            [7, 1, 8],
            [3, 9, 4],
            [3, 4, 2],
            [3, 2, 6],
            [3, 6, 8],
            [3, 8, 9],
            [4, 9, 5],
            [2, 4, 11],
            [6, 2, 10],
            [8, 6, 7],
            [9, 8, 1],
        ],
        np.int64,
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        mid = v[uniq[:, 0]] + v[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(f)
        ab, bc, ca = inv[:m] + len(v), inv[m : 2 * m] + len(v), inv[2 * m :] + len(v)
        a, b, c = f[:, 0], f[:, 1], f[:, 2]
        f = np.concatenate(
            [np.stack([a, ab, ca], 1), np.stack([b, bc, ab], 1), np.stack([c, ca, bc], 1), np.stack([ab, bc, ca], 1)]
        )
        v = np.concatenate([v, mid])
    return v * radius, f


def cylinder(n_around: int, n_height: int, radius: float = 1.0, height: float = 2.0):
    """An open tube around the z axis (no caps): its two rims are boundaries."""
    theta = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    z = np.linspace(-height / 2, height / 2, n_height + 1)
    tt, zz = np.meshgrid(theta, z, indexing="ij")
    v = np.stack([radius * np.cos(tt).ravel(), radius * np.sin(tt).ravel(), zz.ravel()], axis=1)
    i, j = np.meshgrid(np.arange(n_around), np.arange(n_height), indexing="ij")
    a = (i * (n_height + 1) + j).ravel()
    b = (((i + 1) % n_around) * (n_height + 1) + j).ravel()
    f = np.concatenate([np.stack([a, b, b + 1], 1), np.stack([a, b + 1, a + 1], 1)])
    return v, f.astype(np.int64)


def capped_cylinder(n: int, radius: float = 1.0, height: float = 2.0):
    """A closed cylinder with sharp rims, from a cube whose square sections map to discs.

    The elliptical square-to-disc map sends the cube's side faces onto the
    round side and its top and bottom onto flat caps; the rims, where they
    meet at a right angle, are the sharp feature edges.
    """
    v, f = cube(n)
    x, y = v[:, 0], v[:, 1]
    u = x * np.sqrt(1.0 - y * y / 2.0)
    w = y * np.sqrt(1.0 - x * x / 2.0)
    return np.stack([u * radius, w * radius, v[:, 2] * height / 2.0], axis=1), f


def vertex_normals(vertices, faces):
    """Area-weighted vertex normals (unit; zero where a vertex has no face)."""
    fn = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    n = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(n, faces[:, k], fn)
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return np.divide(n, norm, out=np.zeros_like(n), where=norm > 0)


def noise_field(points, wavelength: float, seed: int = 0, waves: int = 24):
    """A smooth random field of unit variance and the given wavelength, defined in space.

    A sum of plane waves with random directions and phases: the same point
    gets the same value whatever mesh it belongs to.
    """
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(waves, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    phase = rng.uniform(0, 2 * np.pi, waves)
    arg = (2 * np.pi / wavelength) * points @ d.T + phase
    return np.sin(arg).sum(axis=1) * np.sqrt(2.0 / waves)


def displace(vertices, faces, mask, amplitude, wavelength, seed=0):
    """Move the vertices in ``mask`` along their normals by ``amplitude * noise_field``."""
    n = vertex_normals(vertices, faces)
    h = amplitude * noise_field(vertices, wavelength, seed)
    out = vertices.copy()
    out[mask] += (h[mask])[:, None] * n[mask]
    return out


def feature_shape(n: int = 48, epsilon: float = 0.01, seed: int = 0):
    """A closed cylinder with sharp rims, a smooth side and a noisy patch on the side.

    The noise has an amplitude of about ``epsilon / 4`` and a wavelength of
    about ``epsilon`` (both fractions of the bounding-box side), the regime
    the roughness is meant to detect. Returns ``(vertices, faces, noisy)``,
    ``noisy`` marking the vertices the noise moved.
    """
    v, f = capped_cylinder(n, radius=1.0, height=2.0)
    d = 2.0  # the bounding-box side
    angle = np.arctan2(v[:, 1], v[:, 0])
    side = np.hypot(v[:, 0], v[:, 1]) > 0.999
    noisy = side & (np.abs(angle) < 0.9) & (np.abs(v[:, 2]) < 0.55)
    out = displace(v, f, noisy, 0.25 * epsilon * d, epsilon * d, seed)
    return out, f, noisy


def folding_sphere(level: int = 5, epsilon: float = 0.03, seed: int = 7):
    """A dense, irregular, noisy sphere whose adaptive smoothing at ``epsilon`` folds faces.

    An icosphere (edges about a quarter of ``epsilon`` at level 5 and
    ``epsilon = 0.03``) with each vertex slid along the sphere by about half
    an edge, as the uneven triangles of a scan, then displaced along the
    normal by noise of amplitude ``epsilon / 2`` and wavelength ``epsilon``
    (fractions of the bounding-box side). The smoothing's tangential drift
    on the uneven triangles folds a few of them: the case of spec §2's fold
    guard.
    """
    v, f = icosphere(level)
    edge = np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1).mean()
    rng = np.random.default_rng(seed)
    slide = rng.normal(size=v.shape)
    slide -= (slide * v).sum(axis=1)[:, None] * v
    v = v + 0.45 * edge * slide
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    d = 2.0  # the bounding-box side
    return displace(v, f, np.ones(len(v), dtype=bool), 0.5 * epsilon * d, epsilon * d, seed), f
