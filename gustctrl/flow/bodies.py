"""Immersed bodies as surface point sets (body-fixed coordinates).

A body is a set of Lagrangian points with a length weight ``ds`` each (the segment it
represents) and, for open surfaces, a unit normal. The flat plate has no thickness: the
constraint force at a point is the jump of traction across it, whose normal component
is the pressure jump.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["Body", "cylinder", "plate", "point_body"]


@dataclass(frozen=True)
class Body:
    """Lagrangian points of a rigid body in body-fixed coordinates.

    Attributes
    ----------
    points : (N, 2) array
    ds : (N,) array
        Length of surface each point represents.
    normals : (N, 2) array or None
        Unit normals (for a plate: the "upper" side, +y in body coordinates).
    kind : str
        "plate", "cylinder" or "points".
    params : dict
        Construction parameters (chord, radius, ...), for saving and cache keys.
    """

    points: np.ndarray
    ds: np.ndarray
    normals: np.ndarray | None = None
    kind: str = "points"
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        pts = np.ascontiguousarray(self.points, dtype=float)
        ds = np.ascontiguousarray(self.ds, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError(f"points must be an (N >= 2, 2) array, got shape {pts.shape}")
        if ds.shape != (len(pts),) or not (ds > 0).all():
            raise ValueError("ds must hold one positive length per point")
        if not np.isfinite(pts).all():
            raise ValueError("body points must be finite")
        object.__setattr__(self, "points", pts)
        object.__setattr__(self, "ds", ds)
        if self.normals is not None:
            object.__setattr__(self, "normals", np.ascontiguousarray(self.normals, dtype=float))

    @property
    def n(self) -> int:
        return len(self.points)

    def to_dict(self) -> dict:
        return {"kind": self.kind, "params": self.params, "n": self.n}


def plate(
    chord: float = 1.0, dx: float = 0.015, spacing: float = 1.4, n: int | None = None
) -> Body:
    """Infinitely thin flat plate along the body x-axis, mid-chord at the origin.

    Points sit at the centres of ``n`` equal segments (default spacing ``spacing * dx``),
    so every point carries the same weight and neither edge is a point.
    """
    if chord <= 0 or not math.isfinite(chord):
        raise ValueError(f"chord must be positive, got {chord}")
    if n is None:
        n = max(2, round(chord / (spacing * dx)))
    s = chord / n
    x = -0.5 * chord + s * (np.arange(n) + 0.5)
    pts = np.column_stack([x, np.zeros(n)])
    normals = np.tile([0.0, 1.0], (n, 1))
    return Body(pts, np.full(n, s), normals, "plate", {"chord": chord, "n": n})


def cylinder(
    radius: float = 0.5,
    center: tuple[float, float] = (0.0, 0.0),
    dx: float = 0.02,
    spacing: float = 1.4,
    n: int | None = None,
) -> Body:
    """Circular cylinder of the given radius (points on its circumference)."""
    if radius <= 0 or not math.isfinite(radius):
        raise ValueError(f"radius must be positive, got {radius}")
    if n is None:
        n = max(8, round(2 * np.pi * radius / (spacing * dx)))
    th = 2 * np.pi * np.arange(n) / n
    pts = np.column_stack([center[0] + radius * np.cos(th), center[1] + radius * np.sin(th)])
    normals = np.column_stack([np.cos(th), np.sin(th)])
    return Body(
        pts,
        np.full(n, 2 * np.pi * radius / n),
        normals,
        "cylinder",
        {"radius": radius, "center": list(center), "n": n},
    )


def point_body(points: np.ndarray, ds: np.ndarray | None = None, closed: bool = False) -> Body:
    """A body from user points; ``ds`` defaults to half the distance to each neighbour."""
    pts = np.asarray(points, dtype=float)
    if ds is None:
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        if closed:
            seg = np.append(seg, np.linalg.norm(pts[0] - pts[-1]))
            ds = 0.5 * (seg + np.roll(seg, 1))
        else:
            ds = 0.5 * (np.concatenate([[seg[0]], seg]) + np.concatenate([seg, [seg[-1]]]))
    return Body(pts, np.asarray(ds, dtype=float), None, "points", {"closed": closed})
