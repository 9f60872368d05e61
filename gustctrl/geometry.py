"""The plate's geometric conventions, shared by every layer: named pivots and pressure taps.

They sit below the plants and the aerodynamic models (`gustctrl.aero`), which both need
them; `gustctrl.plant.base` re-exports them. Lengths are in chords from mid-chord,
positive downstream (README, "Conventions").
"""

from __future__ import annotations

import math

__all__ = ["DEFAULT_SENSORS", "PIVOTS", "pivot_offset"]

#: The paper's 10 pressure taps, from leading to trailing edge (chords from mid-chord):
#: five on each half of the plate, at the centres of five equal segments between
#: mid-chord and the edge. Centring keeps the outermost tap 0.05 c from the edge, where
#: the pressure jump of a sharp edge is singular and the immersed-boundary traction is
#: least reliable.
DEFAULT_SENSORS = (-0.45, -0.35, -0.25, -0.15, -0.05, 0.05, 0.15, 0.25, 0.35, 0.45)

#: Named pivots: distance d from mid-chord, positive downstream (README, "Conventions").
PIVOTS = {"mid": 0.0, "quarter": -0.25}


def pivot_offset(pivot: str | float) -> float:
    """Distance ``d`` of the pivot from mid-chord (chords, positive downstream)."""
    if isinstance(pivot, str):
        try:
            return PIVOTS[pivot]
        except KeyError:
            raise ValueError(
                f"pivot must be one of {sorted(PIVOTS)} or a number, got {pivot!r}"
            ) from None
    d = float(pivot)
    if not -0.5 <= d <= 0.5 or not math.isfinite(d):
        raise ValueError(f"pivot offset d must lie on the chord, in [-0.5, 0.5], got {pivot!r}")
    return d
