"""The rotation axes of (17): one meaning for every consumer.

A spec gives each axis ``z_li``, ``z_mi`` as a 3-vector whose length the loader requires to be 1 within
``loader.UNIT_TOL`` (a typo guard: (17) is written for unit vectors). The spec stores the vector as
typed; what every consumer uses is its *direction* ``z / |z|``:

* the plant takes :func:`unit_axis` (float);
* exact conditions (``verify``, Property 2) never round a normalised vector: they compare squared
  quantities of the vectors as given, in exact rationals, e.g. ``|ẑ_m · ẑ_l| <= 1`` as
  ``(z_m · z_l)² <= |z_m|² |z_l|²``;
* planarity (without a URDF every command refuses a non-planar arm: the ``[plant.links]`` tables
  describe a planar one) is decided by :func:`first_non_parallel` on the exact squared sine.

So an oblique axis such as (0.8, 0.6, 0), whose binary floats are not exactly of length 1, means
exactly the direction it names.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from fractions import Fraction

#: link axes with sin(angle to z_link[0]) at most this count as parallel (a planar arm)
PARALLEL_SIN = Fraction(1, 10**9)


def unit_axis(z: Sequence[float]) -> tuple[float, float, float]:
    """The direction z / |z| in floats (for the plant)."""
    norm = math.sqrt(sum(c * c for c in z))
    x, y, w = (c / norm for c in z)
    return (x, y, w)


def _exact(z: Sequence[float]) -> tuple[Fraction, ...]:
    return tuple(Fraction(c) for c in z)


def sin_squared(a: Sequence[float], b: Sequence[float]) -> Fraction:
    """sin² of the angle between two nonzero vectors, |a × b|² / (|a|² |b|²), exactly."""
    A, B = _exact(a), _exact(b)
    cross = (A[1] * B[2] - A[2] * B[1], A[2] * B[0] - A[0] * B[2], A[0] * B[1] - A[1] * B[0])
    return sum(c * c for c in cross) / (sum(c * c for c in A) * sum(c * c for c in B))


def first_non_parallel(z_link: Sequence[Sequence[float]]) -> int | None:
    """Index of the first link axis not parallel to ``z_link[0]`` (None: the arm is planar)."""
    for i, z in enumerate(z_link):
        if sin_squared(z, z_link[0]) > PARALLEL_SIN**2:
            return i
    return None
