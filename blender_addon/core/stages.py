"""The pipeline's stages: one smooth progress with its cancel, the timings, and a chain run beside.

A computation reports one progress from 0 to 1 over its stages, each
weighted by its usual share of the time; the progress callback's answer
cancels it (:func:`cancels`). On two threads or more the roughness runs the
input mesh's chain in a :class:`Beside` thread: each chain then stops as
soon as the other one failed or was cancelled.
"""

from __future__ import annotations

import threading
import time
from typing import Dict, Optional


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


class Stopped(ComputationCancelled):
    """A chain stopped because the other one failed or was cancelled."""


class Stages:
    """One smooth progress over the stages ``names`` (of :data:`STAGE_WEIGHTS`), their timings, and the cancel.

    ``stop()``, where given, is asked at each report too: when it is true
    the stage raises :class:`ComputationCancelled` (the other chain of the
    pipeline failed or was cancelled).
    """

    def __init__(self, progress, names=None, stop=None):
        self.progress = progress
        self.stop = stop
        self.timings: Dict[str, float] = {}
        weights = dict(STAGE_WEIGHTS)
        names = [name for name, _ in STAGE_WEIGHTS] if names is None else list(names)
        total = sum(weights[name] for name in names)
        self.weights = {name: weights[name] / total for name in names}
        self.offsets = {}
        acc = 0.0
        for name in names:
            self.offsets[name] = acc
            acc += self.weights[name]

    def _reporter(self, name):
        if self.progress is None and self.stop is None:
            return None
        offset, weight = self.offsets[name], self.weights[name]

        def report(fraction):
            if self.stop is not None and self.stop():
                raise Stopped(f"stopped during {name}")
            if self.progress is not None and cancels(self.progress(offset + weight * fraction, name)):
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


class Beside(threading.Thread):
    """A chain of stages run in a thread of its own beside the caller's, its error kept for the caller."""

    def __init__(self, chain, stages):
        super().__init__(name="roughness-original-mesh", daemon=True)
        self.chain, self.stages = chain, stages
        self.result = None
        self.error: Optional[BaseException] = None

    def run(self):
        try:
            self.result = self.chain(self.stages)
        except BaseException as exc:  # raised again in the caller's thread
            self.error = exc
