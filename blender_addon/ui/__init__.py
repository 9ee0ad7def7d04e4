"""The add-on's interface: the sidebar panels and the menu entries."""

from . import menus, panels

#: Every UI class, in registration order (parents before sub-panels).
classes = panels.classes


def register_menus():
    menus.register_menus()


def unregister_menus():
    menus.unregister_menus()
