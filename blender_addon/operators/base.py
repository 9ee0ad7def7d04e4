"""What every operator of the add-on shares: the poll rules, once."""

from ..tasks.compute import target_objects


class RoughnessOperator:
    """Mixin of the add-on's operators (as Node Wrangler's ``NWBase``).

    ``poll_modes``: the modes the operator works in.  ``poll_target``:
    ``"selection"`` needs a mesh among the targets (the objects in Edit mode,
    else the selected objects); ``"any"`` any selected object, so that
    ``execute`` can say why none was usable; ``"active"`` an active mesh
    object.
    """

    bl_options = {"REGISTER", "UNDO"}
    poll_modes = {"OBJECT", "EDIT_MESH"}
    poll_target = "selection"

    @classmethod
    def poll(cls, context):
        if context.mode not in cls.poll_modes:
            cls.poll_message_set(
                "Works in Object mode and in mesh Edit mode" if len(cls.poll_modes) > 1 else "Works in Object mode"
            )
            return False
        if cls.poll_target == "active":
            obj = context.active_object
            if obj is None or obj.type != "MESH":
                cls.poll_message_set("Make a mesh object active")
                return False
        elif cls.poll_target == "any":
            if context.mode == "OBJECT" and not context.selected_objects:
                cls.poll_message_set("Select one or more mesh objects")
                return False
        elif not any(o.type == "MESH" for o in target_objects(context)):
            cls.poll_message_set("Select one or more mesh objects")
            return False
        return True


def fill_from_settings(properties, settings, mapping):
    """Set each operator property of ``mapping`` (pairs of property and
    setting names) that the caller did not set from the Scene's settings."""
    for prop, setting in mapping:
        if not properties.is_property_set(prop):
            setattr(properties, prop, getattr(settings, setting))
