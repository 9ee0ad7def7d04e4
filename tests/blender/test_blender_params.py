"""One set of parameters and one write-back in Blender (issue 22 items 1, 2, 5;
issue 21 items 5, 6, 12): the panel's limits are the core's, the operators'
properties are the Scene's, Compute and Live write through one path, and the
panel marks figures that no longer describe the current maps."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")
from blender_helpers import FakeLayout, add_suzanne, select_only  # noqa: E402

from blender_addon import bridge, live  # noqa: E402
from blender_addon.core import RoughnessParams, compute_roughness  # noqa: E402
from blender_addon.core import params as P  # noqa: E402
from blender_addon.operators.figure7 import MESH_OT_roughness_masking_demo  # noqa: E402
from blender_addon.operators.masking import MESH_OT_roughness_masking_noise  # noqa: E402
from blender_addon.properties import RoughnessSettings  # noqa: E402
from blender_addon.tasks import compute, writeback  # noqa: E402


def rna(cls, name):
    return cls.bl_rna.properties[name]


@pytest.mark.parametrize(
    "name, limits", [("epsilon_percent", P.EPSILON), ("curvature_radius_percent", P.CURVATURE_RADIUS)]
)
def test_the_panels_radius_limits_are_the_cores(addon, name, limits):
    prop = rna(RoughnessSettings, name)
    # Blender keeps single floats: the bounds are the nearest float32 on the inside.
    assert prop.hard_min == pytest.approx(100 * limits.minimum, rel=1e-6) and prop.hard_min / 100 >= limits.minimum
    assert prop.hard_max == pytest.approx(100 * limits.maximum, rel=1e-6) and prop.hard_max / 100 <= limits.maximum
    assert prop.default == pytest.approx(100 * limits.default, rel=1e-6)
    # Both ends are accepted by the core: the panel can reach no value it refuses.
    RoughnessParams.from_percent(epsilon_percent=prop.hard_min, curvature_radius_percent=prop.hard_max)


def test_the_panels_iterations_are_the_cores(addon):
    prop = rna(RoughnessSettings, "iterations")
    assert (prop.hard_min, prop.hard_max, prop.default) == (
        P.ITERATIONS.minimum,
        P.ITERATIONS.maximum,
        P.ITERATIONS.default,
    )


def test_the_settings_typed_beyond_the_limits_are_clamped_to_accepted_values(clean):
    s = bpy.context.scene.roughness
    s.epsilon_percent, s.curvature_radius_percent, s.iterations = 0.0, 80.0, 0
    p = s.params()
    assert p.epsilon >= P.EPSILON.minimum and p.curvature_radius == P.CURVATURE_RADIUS.maximum
    assert p.iterations == 0


def test_dragging_epsilon_70_pixels_moves_it_by_less_than_two_percent(addon):
    # Blender moves a float step / 100 a pixel where it grabs the cursor, and
    # its soft range in about 100 px where not (3.4 under Xvfb, measured): with
    # step 10 and 0.1-5% a drag of 70 px went from 2% to the 0.1% floor (issue 21.12).
    for name in ("epsilon_percent", "curvature_radius_percent"):
        prop = rna(RoughnessSettings, name)
        assert 70 * prop.step / 100.0 <= 1.0
        assert 70 * (prop.soft_max - prop.soft_min) / 100.0 < 2.0 - 0.1
        assert prop.soft_min <= 100 * P.EPSILON.default <= prop.soft_max
        assert prop.hard_min < prop.soft_min and prop.hard_max > prop.soft_max  # typing reaches further


def test_settings_params_divide_the_percent_as_the_core_expects(clean):
    s = bpy.context.scene.roughness
    s.epsilon_percent, s.curvature_radius_percent, s.iterations = 2.5, 0.3, 7
    p = s.params()
    assert p == RoughnessParams(
        epsilon=s.epsilon_percent / 100.0, curvature_radius=s.curvature_radius_percent / 100.0, iterations=7
    )
    assert compute.ComputeOptions.from_settings(s).measure == p


@pytest.mark.parametrize(
    "operator, pairs",
    [
        ("roughness_masking_noise", MESH_OT_roughness_masking_noise.SETTINGS),
        ("roughness_masking_demo", MESH_OT_roughness_masking_demo.SETTINGS),
    ],
)
def test_operator_properties_are_the_scenes(addon, operator, pairs):
    op_rna = getattr(bpy.ops.mesh, operator).get_rna_type()
    for prop, setting in pairs:
        a, b = op_rna.properties[prop], rna(RoughnessSettings, setting)
        for attr in ("type", "name", "description", "subtype"):
            assert getattr(a, attr) == getattr(b, attr), (prop, attr)
        if a.type == "ENUM":
            assert [i.identifier for i in a.enum_items] == [i.identifier for i in b.enum_items]
            assert a.default == b.default
        elif a.type in ("FLOAT", "INT"):
            for attr in ("default", "hard_min", "hard_max", "soft_min", "soft_max", "step"):
                assert getattr(a, attr) == getattr(b, attr), (prop, attr)
        else:
            assert a.default == b.default


# -- one write-back --------------------------------------------------------------


def stored(obj, name):
    a = obj.data.attributes[name]
    width = 4 if a.data_type == "FLOAT_COLOR" else 1
    out = np.empty(len(a.data) * width, np.float32)
    a.data.foreach_get("color" if width == 4 else "value", out)
    return out.reshape(-1, width) if width == 4 else out


def test_start_job_runs_small_targets_now_and_large_ones_in_a_thread(clean):
    obj = add_suzanne(subdivisions=1)
    select_only(obj)
    context = bpy.context
    job, summary = compute.start_job(context, thread_from=10**9)
    assert job.finished and len(job.maps) == 1 and not summary.failed
    job2, _ = compute.start_job(context, thread_from=1)
    job2.join(120)
    assert job2.finished and not job2.cancelled
    assert np.array_equal(job.maps[0].roughness, job2.maps[0].roughness)
    assert job.maps[0].fingerprint == job2.maps[0].fingerprint


def live_until_written(settings, **changes):
    """Turn Live on, make ``changes`` to the settings, poll until a map is written, turn Live off."""
    live.clear()
    live.status.writes.clear()
    settings.live = True
    for name, value in changes.items():
        setattr(settings, name, value)
    for _ in range(400):
        live._poll()
        live.wait_idle(30)
        if live.status.writes:
            break
    live._poll()
    settings.live = False
    assert live.status.writes, live.status.message


def classified_suzanne():
    """Suzanne subdivided once, selected and classified; the Scene's settings."""
    obj = add_suzanne(subdivisions=1)
    select_only(obj)
    s = bpy.context.scene.roughness
    assert bpy.ops.mesh.roughness_classify() == {"FINISHED"}
    assert writeback.stale_reason(s.classes_result.maps) is None
    return obj, s


def test_compute_and_live_write_the_same_map_colours_and_figures(clean):
    obj = add_suzanne(subdivisions=1)
    select_only(obj)
    s = bpy.context.scene.roughness
    s.epsilon_percent = 2.0
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    written = (stored(obj, "roughness"), stored(obj, "roughness_color"), obj.data[writeback.FINGERPRINT_PROPERTY])
    figures = dict((k, getattr(s.compute_result, k)) for k in ("vertices", "min", "max", "rough_share", "maps"))

    for a in ("roughness", "roughness_color"):
        obj.data.attributes.remove(obj.data.attributes[a])
    del obj.data[writeback.FINGERPRINT_PROPERTY]
    s.compute_result.done = False
    live_until_written(s)
    assert np.array_equal(stored(obj, "roughness"), written[0])
    assert np.array_equal(stored(obj, "roughness_color"), written[1])
    assert obj.data[writeback.FINGERPRINT_PROPERTY] == written[2]
    assert {k: getattr(s.compute_result, k) for k in figures} == figures
    v, f = bridge.mesh_arrays(obj)
    assert written[2].startswith(s.params().fingerprint() + " ")
    ref = compute_roughness(v, f, **s.params().as_kwargs()).roughness.astype(np.float32)
    assert np.array_equal(written[0], ref)


# -- figures that no longer describe the current map (issue 21.5) -------------------


def draw(panel_cls):
    log = []
    panel_cls.draw(type("P", (), {"layout": FakeLayout(log)})(), bpy.context)
    return [t for kind, t in log if kind == "label"]


def test_classes_figures_go_stale_when_the_map_changes_or_the_object_goes(clean):
    from blender_addon.ui import panels

    obj, s = classified_suzanne()
    labels = draw(panels.VIEW3D_PT_roughness_masking)
    assert any(t.startswith("Rough: ") for t in labels) and "Out of date:" not in labels

    s.epsilon_percent = 2.0  # Compute writes another map: the classes split the old one
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    assert writeback.stale_reason(s.classes_result.maps) == "Suzanne's map changed"
    assert writeback.stale_reason(s.compute_result.maps) is None
    labels = draw(panels.VIEW3D_PT_roughness_masking)
    assert "Out of date:" in labels and "Suzanne's map changed" in labels
    assert not any(t.startswith("Rough: ") for t in labels)  # the old share is not shown

    bpy.data.objects.remove(obj)
    assert writeback.stale_reason(s.classes_result.maps) == "Suzanne is gone"
    assert writeback.stale_reason(s.compute_result.maps) == "Suzanne is gone"
    labels = draw(panels.VIEW3D_PT_roughness)
    assert "Suzanne is gone" in labels and not any(t.startswith("Rough cluster") for t in labels)


def test_masking_figures_go_stale_when_the_copy_is_deleted(clean):
    from blender_addon.ui import panels

    obj = add_suzanne(subdivisions=1)
    select_only(obj)
    bpy.context.view_layer.objects.active = obj
    s = bpy.context.scene.roughness
    s.masking_measure = False
    assert bpy.ops.mesh.roughness_masking_noise() == {"FINISHED"}
    copy = bpy.data.objects[s.masking_result.object]
    assert copy is not obj and writeback.stale_reason(s.masking_result.maps) is None
    assert any(t.endswith("vertices moved") for t in draw(panels.VIEW3D_PT_roughness_masking))
    bpy.data.objects.remove(copy)
    assert writeback.stale_reason(s.masking_result.maps) == "%s is gone" % s.masking_result.object
    labels = draw(panels.VIEW3D_PT_roughness_masking)
    assert "Out of date:" in labels and not any(t.endswith("vertices moved") for t in labels)


def test_a_record_of_an_older_file_counts_as_current(clean):
    assert writeback.stale_reason("") is None


def test_live_writing_another_map_makes_the_classes_stale(clean):
    obj, s = classified_suzanne()
    live_until_written(s, epsilon_percent=2.0)
    assert writeback.stale_reason(s.classes_result.maps) == "Suzanne's map changed"
    assert writeback.stale_reason(s.compute_result.maps) is None  # Live's own figures describe its map


@pytest.mark.parametrize("answer", [False, 0, np.False_])
def test_a_falsy_progress_answer_cancels_compute_and_writes_nothing(clean, answer):
    obj = add_suzanne()
    select_only(obj)
    summary = compute.compute_objects(bpy.context, progress=lambda fraction, stage: answer)
    assert summary.cancelled and "roughness" not in obj.data.attributes


def test_a_progress_callback_that_returns_nothing_goes_on(clean):
    obj = add_suzanne()
    select_only(obj)
    summary = compute.compute_objects(bpy.context, progress=lambda fraction, stage: None)
    assert not summary.cancelled and summary.done == ["Suzanne"]


def test_a_map_of_an_older_version_of_the_measure_is_recomputed(clean):
    from blender_addon.core import ALGORITHM_VERSION
    from blender_addon.tasks import clusters

    obj = add_suzanne()
    select_only(obj)
    assert bpy.ops.mesh.roughness_compute() == {"FINISHED"}
    fp = obj.data[writeback.FINGERPRINT_PROPERTY]
    assert fp.startswith("roughness-v%d " % ALGORITHM_VERSION)
    assert not clusters.ensure_roughness(bpy.context, obj).computed  # fresh: reused
    older = fp.replace("roughness-v%d " % ALGORITHM_VERSION, "roughness-v%d " % (ALGORITHM_VERSION - 1), 1)
    obj.data[writeback.FINGERPRINT_PROPERTY] = older
    assert clusters.ensure_roughness(bpy.context, obj).computed  # the older version's map is not taken as fresh
    assert obj.data[writeback.FINGERPRINT_PROPERTY] == fp
