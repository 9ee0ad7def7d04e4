"""Headless render of the roughness colours with Workbench.

A flat grid, noisy on its left half (x < 0) and smooth on its right half,
is seen from above by an orthographic camera.  Flat lighting shows the
colour attribute unshaded, so the pixels are the colour map itself: the
noisy half must come out warm (red over blue), the smooth half dark blue.

Set ``ROUGHNESS_RENDER_DIR`` to keep the PNG for a look."""

import os

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

RES = 160


def make_half_rough_grid(subdivisions=100, amplitude=0.006, seed=1):
    bpy.ops.mesh.primitive_grid_add(x_subdivisions=subdivisions, y_subdivisions=subdivisions, size=2.0)
    obj = bpy.context.active_object
    me = obj.data
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    co = co.reshape(-1, 3)
    rng = np.random.default_rng(seed)
    rough = co[:, 0] < 0.0
    co[rough, 2] += rng.uniform(-amplitude, amplitude, rough.sum())
    me.vertices.foreach_set("co", co.ravel())
    me.update()
    return obj


def setup_render(scene, path):
    cam_data = bpy.data.cameras.new("Camera")
    cam_data.type = "ORTHO"
    cam_data.ortho_scale = 2.0
    cam = bpy.data.objects.new("Camera", cam_data)
    cam.location = (0.0, 0.0, 5.0)  # looking down -Z, x to the right
    scene.collection.objects.link(cam)
    scene.camera = cam

    scene.render.engine = "BLENDER_WORKBENCH"
    scene.display.shading.light = "FLAT"
    scene.display.shading.color_type = "VERTEX"
    scene.view_settings.view_transform = "Standard"
    scene.render.resolution_x = scene.render.resolution_y = RES
    scene.render.resolution_percentage = 100
    scene.render.image_settings.file_format = "PNG"
    scene.render.filepath = path


def read_png(path):
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]  # top row first, as the PNG is seen


def test_workbench_render_shows_rough_red_and_smooth_blue(clean, tmp_path):
    obj = make_half_rough_grid()
    scene = bpy.context.scene
    scene.roughness.epsilon_percent = 2.0
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    assert obj.data.color_attributes.active_color.name == "roughness_color"

    out_dir = os.environ.get("ROUGHNESS_RENDER_DIR") or str(tmp_path)
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "roughness_render.png")
    setup_render(scene, path)
    bpy.ops.render.render(write_still=True)
    assert os.path.isfile(path)

    px = read_png(path)[..., :3]
    assert px.shape == (RES, RES, 3)
    # Stay clear of the middle line (the windows reach across it) and of
    # the grid's border.
    band = slice(int(0.1 * RES), int(0.9 * RES))
    left = px[band, int(0.08 * RES) : int(0.38 * RES)].reshape(-1, 3)
    right = px[band, int(0.62 * RES) : int(0.92 * RES)].reshape(-1, 3)

    # Smooth half: the map's dark blue (0, 0, 0.5) nearly everywhere.
    r_mean = right.mean(axis=0)
    assert r_mean[2] > 0.4 and r_mean[0] < 0.05 and r_mean[1] < 0.05, r_mean
    # Rough half: warm colours, red well above blue on average, and a good
    # share of the pixels red-dominated (yellow to red).
    l_mean = left.mean(axis=0)
    assert l_mean[0] > 0.5 and l_mean[0] > l_mean[2] + 0.3, l_mean
    warm = (left[:, 0] > 0.6) & (left[:, 2] < 0.3)
    assert warm.mean() > 0.5, warm.mean()
