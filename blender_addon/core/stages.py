"""The pipeline's stages: one smooth progress with its cancel, and the timings.

A computation reports one progress from 0 to 1 over its stages, each
weighted by its usual share of the time; the progress callback's answer
cancels it (:func:`cancels`).
"""

from __future__ import annotations

import time
from typing import Dict


class ComputationCancelled(Exception):
    """The progress callback asked to stop; nothing was written anywhere."""


def cancels(answer) -> bool:
    """Whether a progress callback's ``answer`` asks to stop: any falsy value
    but ``None`` (``False``, ``0``, ``np.False_``); ``None``, what a callback
    that returns nothing gives, and any truthy value go on."""
    return answer is not None and not answer


# Share of the total time each stage takes, to report one smooth progress.
STAGE_WEIGHTS = (
    ("smoothing", 0.62),
    ("curvature", 0.04),
    ("curvature_smoothed", 0.04),
    ("average", 0.15),
    ("average_smoothed", 0.15),
)


class Stages:
    """One smooth progress over the stages of :data:`STAGE_WEIGHTS`, their timings, and the cancel."""

    def __init__(self, progress):
        self.progress = progress
        self.timings: Dict[str, float] = {}
        total = sum(weight for _, weight in STAGE_WEIGHTS)
        self.weights = {name: weight / total for name, weight in STAGE_WEIGHTS}
        self.offsets = {}
        acc = 0.0
        for name, _ in STAGE_WEIGHTS:
            self.offsets[name] = acc
            acc += self.weights[name]

    def _reporter(self, name):
        if self.progress is None:
            return None
        offset, weight = self.offsets[name], self.weights[name]

        def report(fraction):
            if cancels(self.progress(offset + weight * fraction, name)):
                raise ComputationCancelled(f"cancelled during {name}")

        report(0.0)
        return report

    def timed(self, name, fn):
        t0 = time.perf_counter()
        out = fn(self._reporter(name))
        self.timings[name] = time.perf_counter() - t0
        return out

    def done(self):
        if self.progress is not None and cancels(self.progress(1.0, "done")):
            raise ComputationCancelled("cancelled at the end")
