"""Float 3-vectors for the physics tick, and norms that decide exactly as numpy's do.

The physics, the controllers and the disturbances run on plain Python floats (tuples): on
3-vectors a numpy call costs a microsecond or more, several times the arithmetic itself.
Elementwise arithmetic on floats gives the same doubles as numpy's; a norm does not, since
numpy's dot may fuse the multiply-adds. So a norm is compared on the plain sum of squares
only where that cannot change the answer (further than a part in 1e9 from the limit), and
taken from ``np.linalg.norm`` otherwise, as before: the trajectory stays the same, bit for
bit, as the numpy code's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

Vec3 = tuple[float, float, float]
Mask3 = tuple[bool, bool, bool]
ZERO3: Vec3 = (0.0, 0.0, 0.0)
_SURE = 1e-9  # relative distance from the limit beyond which the sum of squares decides


def vec3(values: Sequence[float] | np.ndarray) -> Vec3:
    """Three floats from any 3-sequence (a numpy array included)."""
    x, y, z = np.asarray(values, dtype=float).tolist()
    return (x, y, z)


def norm(*xs: float) -> float:
    """numpy's norm of (x0, x1, ...), bit for bit."""
    return float(np.linalg.norm(xs))


def _clear_side(limit: float, xs: tuple[float, ...]) -> int:
    """-1 if the norm of xs is surely below ``limit``, 1 if surely above, 0 if too close."""
    s = 0.0
    for x in xs:
        s += x * x
    lim2 = limit * limit
    if s < lim2 * (1.0 - _SURE):
        return -1
    if s > lim2 * (1.0 + _SURE):
        return 1
    return 0


def norm_le(limit: float, *xs: float) -> bool:
    """``norm(*xs) <= limit``, exactly, mostly without numpy."""
    side = _clear_side(limit, xs)
    return side < 0 if side else norm(*xs) <= limit


def norm_lt(limit: float, *xs: float) -> bool:
    """``norm(*xs) < limit``, exactly, mostly without numpy."""
    side = _clear_side(limit, xs)
    return side < 0 if side else norm(*xs) < limit


def norm2_le(limit: float, x: float, y: float) -> bool:
    """norm_le of a 2-vector (the physics tick's case, without the loop)."""
    s, lim2 = x * x + y * y, limit * limit
    if s < lim2 * (1.0 - _SURE):
        return True
    if s > lim2 * (1.0 + _SURE):
        return False
    return norm(x, y) <= limit


def norm_limited(x: float, y: float, limit: float) -> tuple[float, float]:
    """(x, y) scaled down to norm ``limit`` if longer (unchanged when zero)."""
    if norm2_le(limit, x, y):
        return x, y
    n = norm(x, y)
    if n == 0.0:
        return x, y
    f = limit / n
    return x * f, y * f
