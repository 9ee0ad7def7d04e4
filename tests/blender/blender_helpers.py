"""Helpers shared by the add-on's tests, in the bpy module and inside the real
Blender binary (``run.py``), and by ``panel_in_window.py``. ``bpy`` is imported
only where a helper needs it, so the module imports anywhere.
"""


def script_args():
    """A window script's own arguments: those after ``--`` on Blender's command line."""
    import sys

    return sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []


def script_option(name, default=None, n=1):
    """The value of ``name`` among :func:`script_args`, ``n`` values as a list
    when ``n > 1``, or ``default`` when it is not given."""
    argv = script_args()
    if name not in argv:
        return default
    i = argv.index(name)
    return argv[i + 1] if n == 1 else argv[i + 1 : i + 1 + n]


def add_suzanne(name="Suzanne", subdivisions=0):
    """Suzanne, named ``name``, with ``subdivisions`` levels of Subdivision applied."""
    import bpy

    bpy.ops.mesh.primitive_monkey_add()
    obj = bpy.context.active_object
    obj.name = obj.data.name = name
    if subdivisions:
        mod = obj.modifiers.new("Subdivision", "SUBSURF")
        mod.levels = subdivisions
        bpy.ops.object.modifier_apply(modifier=mod.name)
    return obj


def select_only(*objs):
    """Select exactly ``objs``; the first becomes active."""
    import bpy

    for o in bpy.context.view_layer.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0] if objs else None


class FakeLayout:
    """Records what a panel draws; enough of UILayout for our panels."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False
        self.use_property_decorate = True
        self.enabled = True
        self.alert = False
        self.alignment = "EXPAND"

    def _child(self, *args, **kwargs):
        return FakeLayout(self.log)

    column = row = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        self.log.append(("prop", name))

    def operator(self, idname, **kwargs):
        self.log.append(("operator", idname))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def separator(self, **kwargs):
        pass
