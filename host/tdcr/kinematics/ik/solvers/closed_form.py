"""Closed-form inverse of one segment's tip position: the arc through base and target.

An arc from the origin, tangent to z, reaching p lies in the plane through z and p, and its
chord makes half the bend angle with z: theta = 2 atan2(rho, z), phi = atan2(y, x). Its length
follows from the chord: s = |p| / sinc(theta / 2). Exact for targets on the segment's surface
(inextensible) or volume (extensible); elsewhere a good start for the refiner.
"""

from __future__ import annotations

import math
from typing import Sequence

from tdcr.kinematics.common import Bend, sinc


def single_segment_bend(target: Sequence[float], length: float | None = None) -> Bend:
    """The arc to a target; with `length` given (inextensible) keep that s instead."""
    x, y, z = target
    rho = math.hypot(x, y)
    theta = 2.0 * math.atan2(rho, z)
    if length is None:
        length = math.sqrt(x * x + y * y + z * z) / sinc(0.5 * theta)
    phi = math.atan2(y, x)
    return Bend(theta * math.cos(phi), theta * math.sin(phi), length)
