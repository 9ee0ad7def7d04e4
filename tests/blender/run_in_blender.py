"""The add-on's checks inside a real Blender binary, installed as a legacy
add-on the way a user of Blender 3.x installs it.

    blender --background --factory-startup --python-exit-code 1 \\
        --python tests/blender/run_in_blender.py [-- --zip PATH] [--keep]

- Builds the legacy zip (``scripts/build_addon.py``), unless ``--zip`` gives
  one.
- Points ``BLENDER_USER_SCRIPTS`` at a temporary folder, installs the zip with
  ``preferences.addon_install`` and enables it with
  ``preferences.addon_enable``, as the Preferences window does.
- Runs the checks below on the installed copy (``import mesh_roughness``),
  each from an empty scene, prints one line per check and exits non-zero if
  any failed.

Needs only Blender and the numpy it runs with (Debian: ``python3-numpy``).
Debian's blender finds its Python through PATH: with a pyenv or venv Python
first on PATH it cannot import numpy, so run it with ``/usr/bin`` first
(``test_blender_binary.py`` does).
"""

import importlib
import os
import shutil
import sys
import tempfile
import time
import traceback

import bpy
import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(os.path.dirname(HERE))
MODULE = "mesh_roughness"

sys.path.insert(0, HERE)
from blender_helpers import add_suzanne, select_only  # noqa: E402

CHECKS = []


def check(fn):
    CHECKS.append(fn)
    return fn


def parse_args():
    argv = sys.argv[sys.argv.index("--") + 1:] if "--" in sys.argv else []
    opts = {"zip": None, "keep": False}
    it = iter(argv)
    for arg in it:
        if arg == "--zip":
            opts["zip"] = os.path.abspath(next(it))
        elif arg == "--keep":
            opts["keep"] = True
        else:
            raise SystemExit("run_in_blender.py: unknown argument %r" % arg)
    return opts


def build_legacy_zip(out_dir):
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import build_addon
    finally:
        sys.path.pop(0)
    return build_addon.build_legacy(out_dir, build_addon.read_manifest())


def install(zip_path, user_dir):
    # Read by Blender each time it looks up the user's script folder.
    os.environ["BLENDER_USER_SCRIPTS"] = user_dir
    assert bpy.utils.user_resource('SCRIPTS') == user_dir, bpy.utils.user_resource('SCRIPTS')
    res = bpy.ops.preferences.addon_install(filepath=zip_path, overwrite=True)
    assert res == {'FINISHED'}, res
    res = bpy.ops.preferences.addon_enable(module=MODULE)
    assert res == {'FINISHED'}, res
    mod = importlib.import_module(MODULE)
    where = os.path.abspath(mod.__file__)
    assert where.startswith(os.path.abspath(user_dir)), where
    return mod


# -- helpers -------------------------------------------------------------------


def reset():
    # read_homefile keeps the enabled add-ons (read_factory_settings would
    # reset the preferences and disable it).
    bpy.ops.wm.read_homefile(use_empty=True)


def arrays(me):
    co = np.empty(3 * len(me.vertices), np.float32)
    me.vertices.foreach_get("co", co)
    me.calc_loop_triangles()
    tris = np.empty(3 * len(me.loop_triangles), np.int32)
    me.loop_triangles.foreach_get("vertices", tris)
    return co.reshape(-1, 3).astype(np.float64), tris.reshape(-1, 3).astype(np.int64)


def point_float(me, name="roughness"):
    out = np.empty(len(me.vertices), np.float32)
    me.attributes[name].data.foreach_get("value", out)
    return out


def user_attributes(me):
    return sorted(a.name for a in me.attributes if a.name in ("roughness", "roughness_color"))


def core_values(addon, vertices, faces):
    s = bpy.context.scene.roughness
    return addon.core.compute_roughness(
        vertices, faces, epsilon=s.epsilon_percent / 100.0,
        curvature_radius=s.curvature_radius_percent / 100.0,
        iterations=s.iterations).roughness.astype(np.float32)


def run_op(undo=False):
    return bpy.ops.mesh.roughness_compute('EXEC_DEFAULT', undo)


# -- checks ----------------------------------------------------------------------


@check
def registered(addon):
    assert hasattr(bpy.types, "MESH_OT_roughness_compute")
    assert hasattr(bpy.types, "VIEW3D_PT_roughness")
    assert bpy.context.scene.roughness.epsilon_percent == 1.0


@check
def suzanne_attributes_equal_core(addon):
    obj = add_suzanne()
    v, f = arrays(obj.data)
    assert run_op() == {'FINISHED'}
    me = obj.data
    r, c = me.attributes["roughness"], me.attributes["roughness_color"]
    assert (r.domain, r.data_type, len(r.data)) == ('POINT', 'FLOAT', len(v))
    assert (c.domain, c.data_type, len(c.data)) == ('POINT', 'FLOAT_COLOR', len(v))
    assert me.color_attributes.active_color.name == "roughness_color"
    np.testing.assert_array_equal(point_float(me), core_values(addon, v, f))
    assert bpy.context.scene.roughness.compute_result.vertices == len(v)


@check
def subdivided_mesh(addon):
    obj = add_suzanne(subdivisions=2)
    v, f = arrays(obj.data)
    assert len(v) > 7000
    assert run_op() == {'FINISHED'}
    np.testing.assert_array_equal(point_float(obj.data), core_values(addon, v, f))


@check
def rerun_replaces(addon):
    obj = add_suzanne()
    assert run_op() == {'FINISHED'}
    n = len(obj.data.attributes)
    bpy.context.scene.roughness.epsilon_percent = 2.0
    assert run_op() == {'FINISHED'}
    assert len(obj.data.attributes) == n
    assert user_attributes(obj.data) == ["roughness", "roughness_color"]


@check
def undo(addon):
    obj = add_suzanne()
    bpy.ops.ed.undo_push(message="start")
    obj.location.x = 1.0
    bpy.ops.ed.undo_push(message="moved")
    assert run_op(undo=True) == {'FINISHED'}
    assert bpy.ops.ed.undo() == {'FINISHED'}
    obj = bpy.data.objects["Suzanne"]
    assert user_attributes(obj.data) == [] and obj.location.x == 1.0


@check
def cancel_leaves_mesh_untouched(addon):
    compute = importlib.import_module(MODULE + ".operators.compute")
    obj = add_suzanne()
    assert run_op() == {'FINISHED'}
    before = point_float(obj.data)
    bpy.context.scene.roughness.epsilon_percent = 3.0
    summary = compute.compute_objects(bpy.context, progress=lambda f, s: f < 0.3)
    assert summary.cancelled and not summary.done
    np.testing.assert_array_equal(point_float(obj.data), before)


@check
def non_mesh_and_linked_objects_skipped(addon):
    compute = importlib.import_module(MODULE + ".operators.compute")
    lib = add_suzanne("LibMonkey")
    tmp = tempfile.mkdtemp()
    try:
        path = os.path.join(tmp, "lib.blend")
        bpy.data.libraries.write(path, {lib})
        reset()
        with bpy.data.libraries.load(path, link=True) as (src, dst):
            dst.objects = ["LibMonkey"]
        linked = dst.objects[0]
        bpy.context.collection.objects.link(linked)
        bpy.ops.object.camera_add()
        cam = bpy.context.active_object
        obj = add_suzanne()
        select_only(obj, cam, linked)
        summary = compute.compute_objects(bpy.context)
        assert summary.done == ["Suzanne"], summary
        assert sorted(n for n, _ in summary.skipped) == sorted([cam.name, "LibMonkey"])
        assert user_attributes(linked.data) == []
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@check
def edit_mode(addon):
    import bmesh

    obj = add_suzanne()
    bpy.ops.object.mode_set(mode='EDIT')
    bm = bmesh.from_edit_mesh(obj.data)
    bm.verts.ensure_lookup_table()
    bm.verts[0].co.x += 0.3
    bmesh.update_edit_mesh(obj.data)
    assert run_op() == {'FINISHED'}
    assert obj.mode == 'EDIT'
    bpy.ops.object.mode_set(mode='OBJECT')
    v, f = arrays(obj.data)
    np.testing.assert_array_equal(point_float(obj.data), core_values(addon, v, f))


@check
def modifiers(addon):
    obj = add_suzanne()
    smooth = obj.modifiers.new("Smooth", 'SMOOTH')
    smooth.factor, smooth.iterations = 1.0, 5
    bpy.context.scene.roughness.use_modifiers = True
    assert run_op() == {'FINISHED'}
    dg = bpy.context.evaluated_depsgraph_get()
    ev = obj.evaluated_get(dg)
    v, f = arrays(ev.to_mesh())
    ev.to_mesh_clear()
    np.testing.assert_array_equal(point_float(obj.data), core_values(addon, v, f))

    obj.modifiers.new("Subdivision", 'SUBSURF')
    before = point_float(obj.data)
    try:
        run_op()
    except RuntimeError as exc:
        assert "vertex count" in str(exc), exc
    else:
        raise AssertionError("a vertex-count-changing modifier was accepted")
    np.testing.assert_array_equal(point_float(obj.data), before)


# -- visual masking (classify, noise, demo) -------------------------------------------


def add_shape(addon, name="Shape", n=20):
    shapes = importlib.import_module(MODULE + ".core.shapes")
    bridge = importlib.import_module(MODULE + ".bridge")
    v, f, _ = shapes.feature_shape(n, epsilon=0.01)
    obj = bridge.new_mesh_object(name, v, f, bpy.context.scene.collection)
    select_only(obj)
    return obj


def group_mask(obj, name):
    index = obj.vertex_groups[name].index
    return np.array([any(g.group == index and g.weight == 1.0 for g in v.groups)
                     for v in obj.data.vertices])


def core_classes(addon, obj):
    values = point_float(obj.data).astype(np.float64)
    _, faces = arrays(obj.data)
    valid = np.zeros(len(values), bool)
    valid[faces.ravel()] = True
    return addon.core.classify_rough(values, valid), valid


@check
def worker_processes_in_background_blender(addon):
    """blender --background may fork: the installed core's workers give the same map."""
    from importlib import import_module
    parallel = import_module(MODULE + ".core.parallel")
    shapes = import_module(MODULE + ".core.shapes")
    assert parallel.default_workers() >= 1
    v, f = shapes.cube_sphere(24)
    v = shapes.displace(v, f, v[:, 2] > 0.3, 0.01, 0.05, seed=3)
    old = parallel.BLOCK_SOURCES
    parallel.BLOCK_SOURCES = 300
    try:
        one = addon.core.compute_roughness(v, f, epsilon=0.04, curvature_radius=0.02, workers=1)
        two = addon.core.compute_roughness(v, f, epsilon=0.04, curvature_radius=0.02, workers=2)
    finally:
        parallel.BLOCK_SOURCES = old
    assert one.roughness.max() > 0
    assert np.array_equal(one.roughness, two.roughness)
    assert np.array_equal(one.smoothed_vertices, two.smoothed_vertices)


@check
def classify_groups_and_colours(addon):
    obj = add_shape(addon)
    assert bpy.ops.mesh.roughness_classify() == {'FINISHED'}
    rough, valid = core_classes(addon, obj)
    assert 0 < rough.sum() < valid.sum()
    assert (group_mask(obj, "rough") == rough).all()
    assert (group_mask(obj, "smooth") == (valid & ~rough)).all()
    me = obj.data
    assert me.color_attributes.active_color.name == "roughness_classes"
    col = np.empty(4 * len(me.vertices), np.float32)
    me.attributes["roughness_classes"].data.foreach_get("color", col)
    col = col.reshape(-1, 4)
    assert (col[rough, 1] > col[rough, 2]).all() and (col[~rough, 2] > col[~rough, 1]).all()


@check
def noise_on_one_cluster_and_metrics(addon):
    obj = add_shape(addon)
    before, _ = arrays(obj.data)
    assert bpy.ops.mesh.roughness_masking_noise(target='SMOOTH', seed=1) == {'FINISHED'}
    copy = bpy.data.objects["Shape_noise_smooth"]
    after, _ = arrays(copy.data)
    rough, valid = core_classes(addon, obj)
    moved = np.any(after != before, axis=1)
    assert (moved == (valid & ~rough)).all()
    a = 0.0015 * float(np.ptp(before, axis=0).max())
    assert np.abs(after - before).max() <= a * (1 + 1e-5)
    assert (arrays(obj.data)[0] == before).all()       # the original is left alone
    s = bpy.context.scene.roughness
    assert s.masking_result.done and s.masking_result.moved == (valid & ~rough).sum()
    assert 0.0 < s.masking_result.hausdorff_relative < 0.0015 and 0.0 < s.masking_result.msdm2 < 1.0

    select_only(obj)
    assert bpy.ops.mesh.roughness_masking_noise(target='ROUGH', selection='EQUAL_COUNT') == {'FINISHED'}
    moved = np.any(arrays(bpy.data.objects["Shape_noise_rough_equal"].data)[0] != before, axis=1)
    assert moved.sum() == min(rough.sum(), (valid & ~rough).sum()) and not (moved & ~rough).any()


@check
def noise_in_place_and_undo(addon):
    obj = add_shape(addon)
    before, _ = arrays(obj.data)
    bpy.ops.ed.undo_push(message="start")
    assert bpy.ops.mesh.roughness_masking_noise('EXEC_DEFAULT', True, output='IN_PLACE') == {'FINISHED'}
    assert np.any(arrays(bpy.data.objects["Shape"].data)[0] != before)
    assert bpy.ops.ed.undo() == {'FINISHED'}
    assert (arrays(bpy.data.objects["Shape"].data)[0] == before).all()


@check
def masking_effect_equal_count(addon):
    masking = importlib.import_module(MODULE + ".operators.masking")
    obj = add_shape(addon, n=24)
    got = {}
    for target in ('ROUGH', 'SMOOTH'):
        got[target] = masking.apply_masking_noise(bpy.context, obj, target=target,
                                                  selection='EQUAL_COUNT').distortion
    assert got['ROUGH'].msdm2 < 0.6 * got['SMOOTH'].msdm2, got
    ratio = got['ROUGH'].hausdorff_relative / got['SMOOTH'].hausdorff_relative
    assert 0.5 < ratio < 2.0, ratio


@check
def demo_scene_renders_with_workbench(addon):
    demo = importlib.import_module(MODULE + ".operators.demo")
    add_shape(addon)
    assert bpy.ops.mesh.roughness_masking_demo() == {'FINISHED'}
    fig = bpy.data.scenes["Figure 7 - Shape"]
    assert len([o for o in fig.objects if o.type == 'FONT']) >= 5
    tmp = tempfile.mkdtemp()
    try:
        fig.render.resolution_x, fig.render.resolution_y = 600, 280
        path = demo.render_scene(fig, os.path.join(tmp, "figure7.png"))
        img = bpy.data.images.load(path)
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
        px = px.reshape(h, w, 4)[::-1, :, :3]
        assert (w, h) == (600, 280)
        top = px[: h // 8]                                  # the labels' band
        assert (top.mean(axis=2) > 0.4).mean() > 0.01       # light text on the dark ground
        left = px[:, : w // 3]
        assert (left[..., 2] > left[..., 0] + 0.3).mean() > 0.1   # blue smooth class
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


@check
def headless_demo_main_job(addon):
    import json

    job = importlib.import_module(MODULE + ".demo")
    tmp = tempfile.mkdtemp()
    try:
        assert job.main(["--shape-n", "16", "--width", "500", "-o", tmp]) == 0
        for name in ("figure7.png", "figure7_equal_count.png", "roughness.png", "masking.json",
                     "roughness.npz"):
            assert os.path.isfile(os.path.join(tmp, name)), name
        with open(os.path.join(tmp, "masking.json")) as fh:
            data = json.load(fh)
        for variant in ("cluster", "equal_count"):
            v = data["variants"][variant]
            assert v["rough"]["msdm2"] < v["smooth"]["msdm2"], v
        assert data["blender"].startswith(bpy.app.version_string.split()[0])
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


# -- main --------------------------------------------------------------------------


def main():
    opts = parse_args()
    print("Blender %s, Python %s, numpy %s" % (
        bpy.app.version_string, sys.version.split()[0], np.__version__))
    work = tempfile.mkdtemp(prefix="roughness-blender-")
    failures = []
    try:
        zip_path = opts["zip"] or build_legacy_zip(work)
        user_dir = os.path.join(work, "user_scripts")
        os.makedirs(user_dir)
        addon = install(zip_path, user_dir)
        print("installed %s from %s" % (addon.__file__, zip_path))
        addon.core = importlib.import_module(MODULE + ".core")
        for fn in CHECKS:
            reset()
            t0 = time.perf_counter()
            try:
                fn(addon)
            except Exception:  # noqa: BLE001 - reported, then the exit code
                failures.append(fn.__name__)
                print("FAIL %s" % fn.__name__)
                traceback.print_exc()
            else:
                print("ok   %s (%.2f s)" % (fn.__name__, time.perf_counter() - t0))
            finally:
                if bpy.context.object is not None and bpy.context.object.mode != 'OBJECT':
                    bpy.ops.object.mode_set(mode='OBJECT')
    finally:
        if opts["keep"]:
            print("kept", work)
        else:
            shutil.rmtree(work, ignore_errors=True)
    print("%d checks, %d failed%s" % (
        len(CHECKS), len(failures), (": " + ", ".join(failures)) if failures else ""))
    sys.exit(1 if failures else 0)


main()
