"""The parameters of the roughness measure, their defaults and their limits, once.

The panel, the operators, Live, the command line and the batch all build a
:class:`RoughnessParams`; none of them repeats a default or a limit.  Each
unit has its own name:

- ``epsilon`` and ``curvature_radius`` are **fractions** of ``D``, the
  largest side of the mesh's axis-aligned bounding box (the core's unit;
  the paper's 1% is ``epsilon=0.01``);
- ``epsilon_percent`` and ``curvature_radius_percent`` are the same in
  percent (the panel's and the command line's unit);
- a length in scene units is an ``*_length`` (``RoughnessResult.epsilon``
  is one: the result knows ``D``).

:meth:`RoughnessParams.fingerprint` names the parameters together with
:data:`ALGORITHM_VERSION`, so that a map stored by an older version of the
measure never passes for one of this version.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import asdict, dataclass

import numpy as np

from .mesh import DIHEDRAL_CONVENTIONS

#: The version of the measure: raise it whenever the same mesh and parameters
#: would give a different map (a new rule, a fixed bug), so that every stored
#: map and batch record made before says it is stale.  History: 1, the
#: fingerprints written as "v1 eps=..." (no version, no dihedral rule);
#: 2, the MEPP2 dihedral rule and the fold guard as defaults.
ALGORITHM_VERSION = 2


class ParameterError(ValueError):
    """A parameter out of its range or of the wrong type; the message says
    which, what was given, and what is allowed, in the units given."""


@dataclass(frozen=True)
class Limits:
    """The range and default of one parameter (radii as fractions of ``D``)."""

    minimum: float
    maximum: float
    default: float


#: epsilon: below 0.01% of the box a window holds one vertex on any mesh this
#: add-on can hold; above 50% the measure is no longer local (spec §4).
EPSILON = Limits(minimum=1e-4, maximum=0.5, default=0.01)
#: rho, the radius of the curvature's geodesic ball: the same bounds.
CURVATURE_RADIUS = Limits(minimum=1e-4, maximum=0.5, default=0.005)
#: Iterations of the epsilon-driven Taubin smoothing; 0 leaves the copy
#: unsmoothed, and so the roughness 0 everywhere.
ITERATIONS = Limits(minimum=0, maximum=100, default=5)
DEFAULT_DIHEDRAL = "mepp2"
DEFAULT_FOLD_GUARD = True


def _shown(value, limit=None):
    """``value`` with the fewest digits that still tell it from ``limit``
    (0.5000001 is not "0.5" beside a limit of 0.5)."""
    for digits in range(3, 18):
        text = format(value, ".%dg" % digits)
        if limit is None or (float(text) != limit) == (value != limit):
            return text
    return repr(value)


def _percent(fraction, limit=None):
    return _shown(100.0 * fraction, None if limit is None else 100.0 * limit) + "%"


def check_radius(name, relative, limits, given=None):
    """``relative`` (a fraction of ``D``) as a float, or a :class:`ParameterError`.

    ``given`` is how the caller wrote it, when not as that fraction (scene
    units): the message starts with it."""
    if isinstance(relative, (bool, str, bytes)) or not isinstance(relative, numbers.Real):
        raise ParameterError(f"{name} must be a number, got {relative!r}")
    relative = float(relative)
    if not math.isfinite(relative) or relative <= 0:
        raise ParameterError(f"{name} must be positive, got {_shown(relative) if given is None else given}")
    local = "the roughness is a local measure, the paper uses 1%%"
    for out, bound, rule in (
        (relative > limits.maximum, limits.maximum, "most %s (%s; " + local + ")"),
        (relative < limits.minimum, limits.minimum, "least %s (%s; a smaller window holds a single vertex)"),
    ):
        if out:
            head = _shown(relative, bound) if given is None else given
            raise ParameterError(
                f"{name} = {head} ({_percent(relative, bound)} of the bounding-box side) is out of range: "
                f"it must be at " + rule % (_shown(bound), _percent(bound))
            )
    return relative


def check_iterations(iterations):
    """``iterations`` as an int, or a :class:`ParameterError`."""
    # A bool is an int to Python, and int(2.7) is 2: both would be silently wrong.
    if isinstance(iterations, bool) or not isinstance(iterations, numbers.Real):
        raise ParameterError(f"iterations must be a whole number, got {iterations!r}")
    if not math.isfinite(iterations) or iterations != int(iterations):
        raise ParameterError(f"iterations must be a whole number, got {iterations!r}")
    iterations = int(iterations)
    if not ITERATIONS.minimum <= iterations <= ITERATIONS.maximum:
        raise ParameterError(
            f"iterations must be between {ITERATIONS.minimum} and {ITERATIONS.maximum}, got {iterations}"
        )
    return iterations


def check_dihedral(dihedral):
    if dihedral not in DIHEDRAL_CONVENTIONS:
        raise ParameterError(f"dihedral convention must be one of {DIHEDRAL_CONVENTIONS}, got {dihedral!r}")
    return dihedral


@dataclass(frozen=True)
class RoughnessParams:
    """What the roughness map depends on besides the mesh; checked when made.

    ``epsilon`` and ``curvature_radius`` are fractions of ``D``; use
    :meth:`from_percent` for percentages.  ``dihedral`` and ``fold_guard``
    are the rules of :func:`~.mesh.dihedral_angles`.  ``asdict(params)`` (or
    :meth:`as_kwargs`) are the keyword arguments of
    :func:`~.roughness.compute_roughness`.
    """

    epsilon: float = EPSILON.default
    curvature_radius: float = CURVATURE_RADIUS.default
    iterations: int = ITERATIONS.default
    dihedral: str = DEFAULT_DIHEDRAL
    fold_guard: bool = DEFAULT_FOLD_GUARD

    def __post_init__(self):
        # Frozen: the checked (and converted) values are set through object.
        object.__setattr__(self, "epsilon", check_radius("epsilon", self.epsilon, EPSILON))
        object.__setattr__(
            self, "curvature_radius", check_radius("curvature_radius", self.curvature_radius, CURVATURE_RADIUS)
        )
        object.__setattr__(self, "iterations", check_iterations(self.iterations))
        object.__setattr__(self, "dihedral", check_dihedral(self.dihedral))
        if not isinstance(self.fold_guard, (bool, np.bool_)):
            raise ParameterError(f"fold_guard must be True or False, got {self.fold_guard!r}")
        object.__setattr__(self, "fold_guard", bool(self.fold_guard))

    @classmethod
    def from_percent(cls, epsilon_percent=None, curvature_radius_percent=None, **others):
        """The parameters from percentages of ``D`` (the panel, the command line).

        Each percentage is divided by 100 exactly as the panel always did,
        so that a map is the same bit for bit whichever way it was asked."""
        if epsilon_percent is not None:
            others["epsilon"] = _from_percent("epsilon", epsilon_percent)
        if curvature_radius_percent is not None:
            others["curvature_radius"] = _from_percent("curvature_radius", curvature_radius_percent)
        return cls(**others)

    @property
    def epsilon_percent(self):
        return 100.0 * self.epsilon

    @property
    def curvature_radius_percent(self):
        return 100.0 * self.curvature_radius

    def as_kwargs(self):
        """The keyword arguments of :func:`~.roughness.compute_roughness`."""
        return asdict(self)

    def fingerprint(self):
        """A string equal for two parameter sets exactly when the measure,
        in this version, gives the same map with them on the same mesh."""
        return "roughness-v%d eps=%r rho=%r it=%d dihedral=%s fold_guard=%d" % (
            ALGORITHM_VERSION,
            self.epsilon,
            self.curvature_radius,
            self.iterations,
            self.dihedral,
            self.fold_guard,
        )


def _from_percent(name, percent):
    if isinstance(percent, (bool, str, bytes)) or not isinstance(percent, numbers.Real):
        raise ParameterError(f"{name} must be a number, got {percent!r}")
    return float(percent) / 100.0
