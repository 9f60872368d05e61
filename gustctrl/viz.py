"""Pictures of the flow: vorticity with the plate, pivot, sensors and pressure-jump arrows.

Drawn in the inertial frame (the body-frame grid is rotated back), with a symmetric
colour scale so that positive (counter-clockwise) and negative vorticity read alike.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

__all__ = ["plot_vorticity", "save_vorticity"]


def plot_vorticity(
    solver,
    ax=None,
    vmax: float | None = None,
    sensors: Sequence[float] | None = None,
    pressure_arrows: bool = False,
    arrow_scale: float = 0.05,
    title: str | None = None,
):
    """Draw the vorticity field of a `FlowSolver` in lab coordinates; returns the axes."""
    if ax is None:
        _, ax = plt.subplots(figsize=(9, 4.5))
    x, y = solver.node_coords_lab()
    w = solver.omega
    if vmax is None:
        vmax = float(np.percentile(np.abs(w), 99.5)) or 1.0
    mesh = ax.pcolormesh(x, y, w, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="gouraud")
    plt.colorbar(mesh, ax=ax, label=r"$\omega c/U$", shrink=0.8)
    if solver.body is not None:
        px, py = solver.to_lab(solver.body.points[:, 0], solver.body.points[:, 1])
        closed = solver.body.kind == "cylinder"
        ax.plot(
            np.append(px, px[0]) if closed else px,
            np.append(py, py[0]) if closed else py,
            "k-",
            lw=2.5,
        )
        if solver.body.kind == "plate":
            pv = solver.to_lab(np.array([solver.pivot]), np.array([0.0]))
            ax.plot(pv[0], pv[1], "o", color="0.5", ms=7, mec="k", zorder=5)
            if sensors is not None:
                sx, sy = solver.to_lab(np.asarray(sensors), np.zeros(len(sensors)))
                ax.plot(sx, sy, "o", color="red", ms=4, zorder=6)
                if pressure_arrows:
                    cdp = solver.pressure_jump(np.asarray(sensors))
                    alpha = solver.motion(solver.t)[0]
                    nx, ny = -math.sin(alpha), math.cos(alpha)
                    ax.quiver(
                        sx,
                        sy,
                        arrow_scale * cdp * nx,
                        arrow_scale * cdp * ny,
                        angles="xy",
                        scale_units="xy",
                        scale=1.0,
                        color="k",
                        width=0.004,
                        zorder=7,
                    )
    ax.set_aspect("equal")
    ax.set_xlabel("x/c")
    ax.set_ylabel("y/c")
    ax.set_title(title or f"t = {solver.t:.3f}")
    return ax


def save_vorticity(solver, path, **kw) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5))
    plot_vorticity(solver, ax=ax, **kw)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
