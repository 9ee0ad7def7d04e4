"""Compute the roughness of the shared meshes under the old and the new rule of spec §2.

    .venv/bin/python scripts/fold_guard_maps.py OUT_DIR [mesh names...]

For each mesh (default: dragon_vrip.ply armadillo.obj bimba_original.off
fandisk.obj from ../shared/meshes) and each rule, writes
``OUT_DIR/<stem>_<rule>.npz`` (vertices, faces, R, C, C_s, smoothed
vertices) and prints the share of R = 0 and the share of vertices whose
smoothed curvature exceeds the input's maximum. The dragon takes minutes
per rule with the numpy backend: run this once, not in a loop.
"""

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from blender_addon.core import compute_roughness, load_mesh
from blender_addon.core.mesh import referenced_vertices

MESHES = Path(__file__).resolve().parents[2] / "shared" / "meshes"
RULES = {"old": dict(dihedral="angle", fold_guard=False), "new": dict()}


def main(argv):
    out = Path(argv[0])
    out.mkdir(parents=True, exist_ok=True)
    names = argv[1:] or ["armadillo.obj", "bimba_original.off", "fandisk.obj", "dragon_vrip.ply"]
    for name in names:
        v, f = load_mesh(MESHES / name)
        used = referenced_vertices(len(v), f)
        for rule, kw in RULES.items():
            t = time.perf_counter()
            r = compute_roughness(v, f, **kw)
            dt = time.perf_counter() - t
            zero = float((r.roughness[used] == 0).mean())
            spike = float((r.curvature_smoothed[used] > r.curvature[used].max()).mean())
            print(
                f"{name:22s} {rule}: {len(v):7d} vertices  R=0 {100 * zero:5.1f}%  "
                f"C_s > max C {100 * spike:.4f}%  max R {r.roughness.max():.3g}  {dt:.0f} s",
                flush=True,
            )
            np.savez_compressed(
                out / f"{Path(name).stem}_{rule}.npz",
                vertices=v,
                faces=f,
                R=r.roughness,
                C=r.curvature,
                C_s=r.curvature_smoothed,
                smoothed=r.smoothed_vertices,
            )


if __name__ == "__main__":
    main(sys.argv[1:])
