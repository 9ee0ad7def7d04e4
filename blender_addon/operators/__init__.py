"""The add-on's operators, one module per user action."""

from . import compute

#: Every operator class, in registration order.
classes = compute.classes
