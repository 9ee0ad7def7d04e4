"""Masking Noise's copy lands beside the original at the original's own size
(the width of its bounding box, plus a tenth), not a fixed metre away: from
a script (no 3D view) along the world's -x, so that in the default front
view it is on the left, away from the sidebar. The window case (the view's
horizontal, the view widened when the copy would not be seen) is checked
in Blender 3.4's window by tests/blender/noise_in_window.py."""

import numpy as np
import pytest

bpy = pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

from blender_helpers import select_only  # noqa: E402

from blender_addon import bridge  # noqa: E402
from blender_addon.core.shapes import feature_shape  # noqa: E402
from blender_addon.tasks import noise as masking  # noqa: E402


def world_box(obj):
    n = len(obj.data.vertices)
    co = np.empty(3 * n)
    obj.data.vertices.foreach_get("co", co)
    m = np.array(obj.matrix_world)
    w = co.reshape(-1, 3) @ m[:3, :3].T + m[:3, 3]
    return w.min(axis=0), w.max(axis=0)


@pytest.mark.parametrize("scale", [0.01, 1.0, 40.0])
def test_the_copy_is_beside_the_original_at_its_size(clean, scale):
    v, f, _ = feature_shape(12, epsilon=0.01)
    obj = bridge.new_mesh_object("Shape", v * scale, f, bpy.context.scene.collection)
    obj.location = (3.0 * scale, 1.0 * scale, 0.5 * scale)
    select_only(obj)
    res = masking.apply_masking_noise(bpy.context, obj, masking.NoiseOptions(target="ROUGH"))
    copy = bpy.data.objects[res.object_name]
    assert copy is not obj
    lo, hi = world_box(obj)
    clo, chi = world_box(copy)
    width = hi[0] - lo[0]
    # Same size (the noise moves vertices by 0.15% of the box at most).
    np.testing.assert_allclose(chi - clo, hi - lo, atol=0.004 * width)
    # To the left along x, a tenth of the width apart; same height and depth.
    assert chi[0] < lo[0]
    assert lo[0] - chi[0] == pytest.approx(0.1 * width, abs=0.004 * width)
    np.testing.assert_allclose([clo[1], clo[2]], [lo[1], lo[2]], atol=0.004 * width)
