"""The add-on installed from its legacy zip, as a user of Blender 3.x installs it
(Preferences > Add-ons > Install), in the real Blender binary.

Run by ``test_blender_binary.py`` in a Blender of its own
(``blender -b --python tests/blender/run.py -- tests/blender/test_blender_legacy_addon.py``),
apart from the other tests, which register the checkout's copy: two copies
would register the same classes.  Elsewhere these tests skip."""

import importlib
import json
import os
import sys

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs Blender")

from blender_helpers import add_suzanne  # noqa: E402

pytestmark = pytest.mark.in_blender
ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
MODULE = "mesh_roughness"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import build_addon
    finally:
        sys.path.pop(0)
    work = tmp_path_factory.mktemp("legacy")
    zip_path = build_addon.build_legacy(str(work), build_addon.read_manifest())
    user_dir = str(work / "user_scripts")
    os.makedirs(user_dir)
    # Read by Blender each time it looks up the user's script folder.
    os.environ["BLENDER_USER_SCRIPTS"] = user_dir
    assert bpy.utils.user_resource("SCRIPTS") == user_dir
    assert bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True) == {"FINISHED"}
    assert bpy.ops.preferences.addon_enable(module=MODULE) == {"FINISHED"}
    mod = importlib.import_module(MODULE)
    assert os.path.abspath(mod.__file__).startswith(os.path.abspath(user_dir)), mod.__file__
    yield mod
    bpy.ops.preferences.addon_disable(module=MODULE)


@pytest.fixture
def home(installed):
    # read_homefile keeps the enabled add-ons (read_factory_settings would not).
    bpy.ops.wm.read_homefile(use_empty=True)
    return installed


def test_the_installed_copy_writes_the_cores_map(home):
    core = importlib.import_module(MODULE + ".core")
    obj = add_suzanne(subdivisions=1)
    me = obj.data
    n = len(me.vertices)
    co = np.empty(3 * n, np.float32)
    me.vertices.foreach_get("co", co)
    me.calc_loop_triangles()
    tris = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    assert bpy.ops.mesh.roughness_compute("EXEC_DEFAULT") == {"FINISHED"}
    got = np.empty(n, np.float32)
    me.attributes["roughness"].data.foreach_get("value", got)
    expected = core.compute_roughness(
        co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3).astype(np.int64)
    ).roughness
    np.testing.assert_array_equal(got, expected.astype(np.float32))
    assert me.color_attributes.active_color.name == "roughness_color"
    s = bpy.context.scene.roughness
    assert s.compute_result.vertices == n and "roughness_fingerprint" in me
    # Classify reuses the map (no "computed first") and writes the groups.
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert {"rough", "smooth"} <= set(obj.vertex_groups.keys())


def test_the_installed_copy_builds_and_renders_figure_7(home, tmp_path):
    figure = importlib.import_module(MODULE + ".tasks.figure")
    shapes = importlib.import_module(MODULE + ".core.shapes")
    bridge = importlib.import_module(MODULE + ".bridge")
    v, f, _ = shapes.feature_shape(16, epsilon=0.01)
    obj = bridge.new_mesh_object("Shape", v, f, bpy.context.scene.collection)
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    assert bpy.ops.mesh.roughness_masking_demo() == {"FINISHED"}
    fig = bpy.data.scenes["Figure 7 - Shape"]
    assert len([o for o in fig.objects if o.type == "FONT"]) >= 5
    fig.render.resolution_x, fig.render.resolution_y = 600, 280
    path = figure.render_scene(fig, str(tmp_path / "figure7.png"))
    img = bpy.data.images.load(path)
    w, h = img.size
    px = np.empty(w * h * 4, np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, 4)[::-1, :, :3]
    assert (w, h) == (600, 280)
    assert (px[: h // 8].mean(axis=2) > 0.4).mean() > 0.01  # light labels
    left = px[:, : w // 3]
    assert (left[..., 2] > left[..., 0] + 0.3).mean() > 0.1  # blue smooth class


def test_the_installed_copys_headless_demo(home, tmp_path):
    job = importlib.import_module(MODULE + ".demo")
    assert job.main(["--shape-n", "16", "--width", "500", "-o", str(tmp_path)]) == 0
    data = json.loads((tmp_path / "masking.json").read_text())
    assert data["schema"].startswith("mesh-roughness/masking/")
    for variant in ("cluster", "equal_count"):
        v = data["variants"][variant]
        assert v["rough"]["msdm2"] < v["smooth"]["msdm2"], v
    assert data["blender"].startswith(bpy.app.version_string.split()[0])
