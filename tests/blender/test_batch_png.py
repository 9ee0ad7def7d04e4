"""The batch's png: the demo's camera rules (a front view, orthographic,
framed) and, for a .blend of several objects, one colour range for the
whole image with a legend. Run with the bpy module (``python -m
blender_addon.cli``), as a user's batch would be."""

import json
import os
import subprocess
import sys
import textwrap

import numpy as np
import pytest

pytest.importorskip("bpy", reason="needs the bpy module (pip install bpy)")

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

MAKE_BLEND = """
    import sys
    import bpy
    bpy.ops.wm.read_homefile(use_empty=True, use_factory_startup=True)
    bpy.ops.mesh.primitive_monkey_add(location=(0, 0, 0))
    monkey = bpy.context.object
    monkey.name = "Suzanne"
    mod = monkey.modifiers.new("s", "SUBSURF")
    mod.levels = 2
    bpy.ops.object.modifier_apply(modifier="s")
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, location=(3, 0, 0))
    bpy.context.object.name = "Ball"
    bpy.ops.wm.save_as_mainfile(filepath=sys.argv[1])
"""

# Pixels of the png (rows top-down), and the colour the core gives the
# legend's ends, as the png shows them (sRGB bytes).
READ_PNG = """
    import sys, json
    import bpy
    import numpy as np
    img = bpy.data.images.load(sys.argv[1])
    w, h = img.size
    px = np.empty(w * h * img.channels, np.float32)
    img.pixels.foreach_get(px)
    px = px.reshape(h, w, img.channels)[::-1, :, :3]
    print("RESULT " + json.dumps({"w": w, "h": h, "px": np.round(px * 255).astype(int).tolist()}))
"""


CAMERA = """
    import sys, json
    import bpy
    bpy.ops.wm.open_mainfile(filepath=sys.argv[1], load_ui=False)
    cam = bpy.context.scene.camera
    view = cam.matrix_world.to_3x3() @ __import__("mathutils").Vector((0, 0, -1))
    legend = [o.name for o in bpy.data.objects if o.name.startswith("Roughness Legend")]
    print("RESULT " + json.dumps({"type": cam.data.type, "view": list(view), "legend": legend}))
"""


def python(code, *args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    proc = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *map(str, args)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]
    lines = [ln for ln in proc.stdout.splitlines() if ln.startswith("RESULT ")]
    return json.loads(lines[-1][len("RESULT ") :]) if lines else None


def batch(*args):
    env = dict(os.environ, PYTHONPATH=ROOT)
    cmd = [sys.executable, "-m", "blender_addon.cli", "roughness", *map(str, args), "-q"]
    proc = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


def test_a_blend_of_two_objects_has_one_range_and_a_legend(tmp_path):
    blend = tmp_path / "scene.blend"
    python(MAKE_BLEND, blend)
    out = tmp_path / "out"
    batch(blend, "-o", out, "--formats", "png,blend")
    # The demo's camera: orthographic, looking along +y, tilted down by 12 degrees.
    cam = python(CAMERA, out / "scene_roughness.blend")
    assert cam["type"] == "ORTHO"
    np.testing.assert_allclose(cam["view"], [0.0, np.cos(np.radians(12)), -np.sin(np.radians(12))], atol=1e-6)
    assert cam["legend"] == []  # the legend is the png's; the .blend is saved without it
    png = python(READ_PNG, out / "scene_roughness.png")
    px = np.array(png["px"], dtype=float)
    h, w = png["h"], png["w"]
    bg = px[0, 0]
    fg = np.abs(px - bg).max(axis=2) > 5
    # The legend's band (the bottom 17%) holds the colour bar: dark blue at
    # its left end through red at its right.
    band = fg[int(0.83 * h) :]
    assert band.any()
    bar_rows = px[int(0.83 * h) :]
    reds = (bar_rows[..., 0] > 150) & (bar_rows[..., 2] < 100)
    blues = (bar_rows[..., 2] > 80) & (bar_rows[..., 0] < 60)
    assert reds.any() and blues.any()
    assert np.nonzero(reds)[1].mean() > np.nonzero(blues)[1].mean()  # red on the right
    # Above the band: Suzanne on the left, the ball on the right (front view),
    # the ball all dark blue on the image's range (its own would stretch its
    # small values to red), Suzanne with warm colours.
    top = fg[: int(0.8 * h)]
    cols = np.nonzero(top.any(axis=0))[0]
    assert cols.min() < 0.1 * w and cols.max() > 0.9 * w  # framed: the pair spans the width
    ball = px[: int(0.8 * h), int(0.62 * w) : int(0.95 * w)][top[:, int(0.62 * w) : int(0.95 * w)]]
    monkey = px[: int(0.8 * h), : int(0.5 * w)][top[:, : int(0.5 * w)]]
    assert len(ball) > 1000 and len(monkey) > 1000
    ball_warm = (ball[:, 0] > ball[:, 2]).mean()
    monkey_warm = (monkey[:, 0] > monkey[:, 2]).mean()
    assert ball_warm < 0.01, ball_warm
    assert monkey_warm > 0.02, monkey_warm
