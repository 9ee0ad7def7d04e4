"""The settings split: the user's inputs on ``scene.roughness``, the results
in nested groups, and the flat result values of older files moved once."""

import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

from blender_helpers import add_suzanne  # noqa: E402

from blender_addon import properties  # noqa: E402


def test_results_live_in_nested_groups_apart_from_the_inputs(clean):
    s = bpy.context.scene.roughness
    groups = {"compute_result", "classes_result", "masking_result", "demo_result"}
    names = {p.identifier for p in s.bl_rna.properties} - {"rna_type", "name"}
    assert groups <= names
    assert not any(n.startswith(("last_", "has_")) for n in names)
    assert "use_workers" not in names
    for g in groups:
        assert getattr(s, g).done is False


def test_old_flat_results_are_migrated_once_on_load(clean, tmp_path):
    """A file saved before the split keeps its results as flat values of
    scene.roughness: they are written here as the old version stored them,
    then the file is saved and opened, which runs the load_post handler."""
    add_suzanne()
    s = bpy.context.scene.roughness
    old = {
        "has_result": True,
        "last_objects": 2,
        "last_vertices": 507,
        "last_min": 0.25,
        "last_object_names": "Suzanne, Cube",
        "has_classes": True,
        "last_rough_count": 40,
        "last_masking_object": "Suzanne_noise_rough",
        "last_msdm2": 0.31,
        "has_demo": True,
        "last_demo_msdm2_rough": 0.12,
        "use_workers": True,
    }
    for key, value in old.items():
        s[key] = value
    s.epsilon_percent = 2.5
    path = str(tmp_path / "old.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)

    s = bpy.context.scene.roughness
    assert s.epsilon_percent == pytest.approx(2.5)  # inputs untouched
    r = s.compute_result
    assert r.done and r.objects == 2 and r.vertices == 507
    assert r.min == pytest.approx(0.25) and r.object_names == "Suzanne, Cube"
    assert s.classes_result.done and s.classes_result.rough_count == 40
    assert s.masking_result.object == "Suzanne_noise_rough"
    assert s.masking_result.msdm2 == pytest.approx(0.31)
    assert s.demo_result.done and s.demo_result.msdm2_rough == pytest.approx(0.12)
    left = set(s.keys())
    assert not left & set(old), left & set(old)  # the old values are gone: migrated once

    s.compute_result.objects = 5  # a second run changes nothing
    assert properties.migrate_settings(s) == 0
    assert s.compute_result.objects == 5
