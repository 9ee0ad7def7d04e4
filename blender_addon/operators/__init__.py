"""The add-on's operators, one module per user action."""

from . import classify, compute, demo, masking

#: Every operator class, in registration order.
classes = compute.classes + classify.classes + masking.classes + demo.classes
