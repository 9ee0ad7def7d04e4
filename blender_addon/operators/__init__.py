"""The add-on's operators, one module per user action; each registers its own classes."""

from . import classify, compute, demo, masking

_MODULES = (compute, classify, masking, demo)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
