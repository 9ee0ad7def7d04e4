"""The add-on's operators, one module per user action; each registers its own classes."""

from . import classify, compute, figure7, masking

_MODULES = (compute, classify, masking, figure7)


def register():
    for module in _MODULES:
        module.register()


def unregister():
    for module in reversed(_MODULES):
        module.unregister()
