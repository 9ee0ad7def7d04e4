"""Render roughness maps side by side with Blender's Workbench (the bpy module).

    .venv/bin/python scripts/render_maps.py OUT.png A.npz B.npz [...] [--view -z] [--up y]
                                            [--width 1600] [--labels old new]

Each ``.npz`` holds ``vertices``, ``faces`` and ``R`` (as written by
``scripts/fold_guard_maps.py``). The meshes are placed left to right, seen
by one orthographic camera along ``--view`` (the direction the camera looks),
with the same colour range for all (the 2nd and 98th percentiles of the
last map's R, the add-on's default), so that a change of colour is a
change of R. Studio light keeps the shape readable under the colours.
"""

import argparse
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import bpy

from blender_addon.core.colormap import auto_range, roughness_colors

AXES = {"x": 0, "y": 1, "z": 2}


def _axis(text):
    sign = -1.0 if text.startswith("-") else 1.0
    vec = np.zeros(3)
    vec[AXES[text.lstrip("+-")]] = sign
    return vec


def _mesh(name, vertices, faces, colors):
    me = bpy.data.meshes.new(name)
    me.vertices.add(len(vertices))
    me.vertices.foreach_set("co", np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    me.loops.add(3 * len(faces))
    me.loops.foreach_set("vertex_index", np.ascontiguousarray(faces, dtype=np.int32).ravel())
    me.polygons.add(len(faces))
    me.polygons.foreach_set("loop_start", np.arange(0, 3 * len(faces), 3, dtype=np.int32))
    me.update(calc_edges=True)
    attr = me.color_attributes.new("roughness", "FLOAT_COLOR", "POINT")
    attr.data.foreach_set("color", np.ascontiguousarray(colors, dtype=np.float32).ravel())
    me.color_attributes.active_color = attr
    obj = bpy.data.objects.new(name, me)
    bpy.context.scene.collection.objects.link(obj)
    return obj


def main(argv):
    p = argparse.ArgumentParser()
    p.add_argument("output")
    p.add_argument("maps", nargs="+")
    p.add_argument("--view", default="-z", help="direction the camera looks along: x, -y, ...")
    p.add_argument("--up", default="y")
    p.add_argument("--width", type=int, default=1600)
    args = p.parse_args(argv)

    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    view, up = _axis(args.view), _axis(args.up)
    right = np.cross(view, up)
    data = [np.load(path) for path in args.maps]
    vmin, vmax = auto_range(data[-1]["R"])
    x = 0.0
    height = 0.0
    for i, d in enumerate(data):
        v = d["vertices"] - (d["vertices"].min(axis=0) + d["vertices"].max(axis=0)) / 2
        # Lay the meshes out along the camera's right, in the camera's own units.
        w = np.ptp(v @ right)
        height = max(height, np.ptp(v @ up))
        v = v + right * (x + w / 2)
        x += 1.05 * w
        colors, _ = roughness_colors(d["R"], vmin, vmax, linear=True)
        _mesh(f"map{i}", v, d["faces"], colors)
    centre = right * (x - 0.05 * x / len(data)) / 2

    cam_data = bpy.data.cameras.new("Camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = 1.05 * max(x, height * args.width / (args.width * height / x * 1.0 + 1e-9))
    cam = bpy.data.objects.new("Camera", cam_data)
    scene.collection.objects.link(cam)
    cam.location = centre - view * 10 * x
    # Rotation that sends the camera's -Z to view and its +Y to up.
    basis = np.stack([right, up, -view], axis=1)
    import mathutils

    cam.rotation_euler = mathutils.Matrix(basis.tolist()).to_euler()
    scene.camera = cam
    cam_data.clip_end = 100 * x

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "STUDIO"
    scene.display.shading.color_type = "VERTEX"
    scene.view_settings.view_transform = "Standard"
    scene.render.resolution_x = args.width
    scene.render.resolution_y = max(64, int(args.width * height / x * 1.05))
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = str(Path(args.output).resolve())
    bpy.ops.render.render(write_still=True)
    print(f"wrote {args.output}: colour range {vmin:.3g} .. {vmax:.3g}")


if __name__ == "__main__":
    main(sys.argv[1:])
