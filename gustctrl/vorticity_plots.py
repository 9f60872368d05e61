"""Pictures of the flow field: vorticity with the plate, pivot, sensors and pressure-jump
arrows (`plot_vorticity`, `save_vorticity`), and GIFs of an episode (`FrameRecorder`,
`animate`). The closed-loop results (lift and action histories, gain sweeps) are drawn by
`gustctrl.result_plots`.

Drawn in the inertial frame (the body-frame grid is rotated back), with a symmetric
colour scale so that positive (counter-clockwise) and negative vorticity read alike.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any, Protocol

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes

__all__ = ["plot_vorticity", "save_vorticity"]


# What the pictures read of a `gustctrl.flow.FlowSolver` and its body; described here
# rather than imported because gustctrl.flow lies above this module in the import
# contract (docs/architecture.md). The plant that `FrameRecorder` wraps is above it too,
# so its arguments and results are typed Any.
class _Body(Protocol):
    @property
    def points(self) -> np.ndarray: ...

    @property
    def kind(self) -> str: ...


class _Solver(Protocol):
    @property
    def body(self) -> _Body | None: ...

    @property
    def pivot(self) -> float: ...

    @property
    def omega(self) -> np.ndarray: ...

    @property
    def t(self) -> float: ...

    @property
    def motion(self) -> Callable[[float], tuple[float, float, float]]: ...

    def node_coords_lab(self) -> tuple[np.ndarray, np.ndarray]: ...

    def to_lab(self, x: np.ndarray, y: np.ndarray,
               alpha: float | None = None) -> tuple[np.ndarray, np.ndarray]: ...

    def pressure_jump(self, x: np.ndarray | None = None) -> np.ndarray: ...


def plot_vorticity(
    solver: _Solver,
    ax: Axes | None = None,
    vmax: float | None = None,
    sensors: Sequence[float] | None = None,
    pressure_arrows: bool = False,
    arrow_scale: float = 0.05,
    title: str | None = None,
) -> Axes:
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


def save_vorticity(solver: _Solver, path: str | Path, **kw: Any) -> None:
    fig, ax = plt.subplots(figsize=(9, 4.5))
    plot_vorticity(solver, ax=ax, **kw)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


class FrameRecorder:
    """Wraps an IBPM plant and keeps a copy of the flow every ``every`` control steps.

    It forwards the whole `Plant` interface, so it can be handed to any closed-loop
    runner; `animate` turns the frames into a GIF.
    """

    def __init__(self, plant, every: int = 2):
        self.plant, self.every, self.frames = plant, max(1, int(every)), []

    def __getattr__(self, name):
        return getattr(self.plant, name)

    def _grab(self) -> None:
        s = self.plant.solver
        self.frames.append((s.t, s.omega.copy(), s.motion(s.t)[0],
                            s.pressure_jump(self.plant.sensor_positions)))

    def reset(self, gusts: Any = None) -> Any:
        self.frames = []
        m = self.plant.reset(gusts)
        self._grab()
        return m

    def step(self, alpha_ddot: float) -> tuple[Any, bool]:
        out = self.plant.step(alpha_ddot)
        if self.plant.steps % self.every == 0 or out[1]:
            self._grab()
        return out


def animate(recorder: FrameRecorder, path: str | Path, fps: int = 12,
            vmax: float | None = None) -> None:
    """Write the recorded frames as an animated GIF (vorticity, plate, sensors, arrows)."""
    from matplotlib.animation import FuncAnimation, PillowWriter

    solver = recorder.plant.solver
    if not recorder.frames:
        raise ValueError("no frames recorded; run an episode through the recorder first")
    if vmax is None:
        vmax = float(np.percentile(np.abs(recorder.frames[-1][1]), 99.5)) or 1.0
    fig, ax = plt.subplots(figsize=(9, 4.5))
    x, y = solver.grid.node_coords()
    px, py = solver.body.points[:, 0], solver.body.points[:, 1]
    taps = np.asarray(recorder.plant.sensor_positions)

    def draw(k: int) -> list[Artist]:
        t, w, alpha, cdp = recorder.frames[k]
        ax.clear()
        xl, yl = solver.to_lab(x, y, alpha)
        ax.pcolormesh(xl, yl, w, cmap="RdBu_r", vmin=-vmax, vmax=vmax, shading="gouraud")
        bx, by = solver.to_lab(px, py, alpha)
        ax.plot(bx, by, "k-", lw=2.5)
        sx, sy = solver.to_lab(taps, np.zeros(len(taps)), alpha)
        ax.plot(sx, sy, "o", color="red", ms=4)
        nx, ny = -math.sin(alpha), math.cos(alpha)
        ax.quiver(sx, sy, 0.05 * cdp * nx, 0.05 * cdp * ny, angles="xy", scale_units="xy",
                  scale=1.0, color="k", width=0.004)
        ax.set_aspect("equal")
        ax.set_xlim(solver.grid.xlim)
        ax.set_ylim(solver.grid.ylim)
        ax.set_title(f"t = {t:.2f}, alpha = {math.degrees(alpha):.1f} deg")
        return []

    anim = FuncAnimation(fig, draw, frames=len(recorder.frames), blit=False)
    anim.save(str(path), writer=PillowWriter(fps=fps))
    plt.close(fig)
