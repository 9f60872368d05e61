"""The IBPM plant's settings as one typed, frozen value: `IBPMConfig`.

What the IBPM gust plant is built from: the pivot, the flow solver's settings it passes
on (grid, Re, dt, kernel, cache use, precision) and its own (solver steps per control
step, saturation, pressure taps, pitch limit, warm-up length). It checks itself when
made, so a bad setting is refused before the expensive solver set-up; it gives the
solver its `FlowConfig` (`flow`); and it goes to and from a plain dict (`to_dict` /
`from_dict`, the keywords a config file's ``plant_kwargs`` holds) for checkpoint and
ONNX metadata.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from gustctrl.flow.config import FlowConfig, as_grid, check_placement_names
from gustctrl.flow.grid import PAPER_GRID, Grid
from gustctrl.plant.base import DEFAULT_SENSORS, pivot_offset

__all__ = ["IBPMConfig"]


@dataclass(frozen=True)
class IBPMConfig:
    """Settings of `IBPMPlant` and `BatchedIBPMPlant`.

    Parameters
    ----------
    pivot : "mid", "quarter" or float
        Pivot position (distance from mid-chord, positive downstream).
    grid, Re, dt, kernel
        Solver settings (defaults: the paper's box, dx = 0.015, Re = 200, dt = 0.006,
        the "roma3" kernel; see `FlowConfig`); the grid also in its `Grid.to_dict` form.
    substeps : int
        Solver steps per control step (zero-order hold); dt_control = substeps * dt.
    action_limits : (float, float)
        Saturation of the pitch acceleration.
    sensor_positions : sequence of float, optional
        Pressure-tap positions along the chord, from mid-chord (default `DEFAULT_SENSORS`).
    alpha_limit : float
        The run ends when |alpha| exceeds it; in (0, pi/2).
    warmup_time : float
        Length of the warm-up that develops the undisturbed flow.
    use_cache : bool
        Whether the developed flow and the lattice Green's function may come from the
        disk cache.
    dtype : "float64" or "float32"
        Precision of the flow fields.
    device : "cpu", "cuda" or "cuda:N"
        Where the flow fields live; CUDA only when asked for and present.
    """

    pivot: str | float = "mid"
    grid: Grid = PAPER_GRID
    Re: float = 200.0
    dt: float = 0.006
    substeps: int = 5
    action_limits: tuple[float, float] = (-10.0, 10.0)
    sensor_positions: tuple[float, ...] | None = None
    alpha_limit: float = math.pi / 4
    kernel: str = "roma3"
    warmup_time: float = 8.0
    use_cache: bool = True
    dtype: str = "float64"
    device: str = "cpu"

    def __post_init__(self) -> None:
        object.__setattr__(self, "grid", as_grid(self.grid))
        s = self.substeps
        if isinstance(s, bool) or not isinstance(s, int | np.integer) or s < 1:
            raise ValueError(f"substeps must be a positive integer, got {s!r}")
        lo, hi = (float(v) for v in self.action_limits)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"action_limits must be finite with low < high, got "
                             f"{self.action_limits}")
        if not (0 < self.alpha_limit < math.pi / 2):
            raise ValueError(f"alpha_limit must lie in (0, pi/2), got {self.alpha_limit}")
        sensors = DEFAULT_SENSORS if self.sensor_positions is None else self.sensor_positions
        taps = np.asarray(sensors, dtype=float)
        if taps.ndim != 1 or np.any(np.abs(taps) > 0.5):
            raise ValueError("sensor_positions must be chord positions within [-0.5, 0.5]")
        pivot_offset(self.pivot)
        # a bad precision is refused here, before the expensive set-up (and without torch)
        dtype, device = check_placement_names(self.dtype, self.device)
        set_ = object.__setattr__
        set_(self, "substeps", int(s))
        set_(self, "action_limits", (lo, hi))
        set_(self, "alpha_limit", float(self.alpha_limit))
        if self.sensor_positions is not None:
            set_(self, "sensor_positions", tuple(float(v) for v in taps))
        set_(self, "dtype", dtype)
        set_(self, "device", device)

    @classmethod
    def build(cls, config: IBPMConfig | None = None, **settings: Any) -> IBPMConfig:
        """A configuration from ``config`` (default `IBPMConfig()`) with ``settings``
        (the plant's keyword arguments, e.g. a config file's ``plant_kwargs``) replacing
        fields; TypeError naming a keyword that is not a field."""
        unknown = sorted(set(settings) - {f.name for f in dataclasses.fields(cls)})
        if unknown:
            raise TypeError(f"unexpected keyword argument {unknown[0]!r} (the IBPM plant "
                            "settings are the fields of IBPMConfig)")
        if config is None:
            return cls(**settings)
        if not isinstance(config, cls):
            raise TypeError(f"config must be an IBPMConfig, got {config!r}")
        return dataclasses.replace(config, **settings) if settings else config

    @property
    def pivot_offset(self) -> float:
        """The pivot as a distance from mid-chord."""
        return pivot_offset(self.pivot)

    @property
    def taps(self) -> np.ndarray:
        """The pressure-tap positions (the default ones when none are set)."""
        return np.asarray(DEFAULT_SENSORS if self.sensor_positions is None
                          else self.sensor_positions, dtype=float)

    @property
    def dt_control(self) -> float:
        """Time between control steps."""
        return self.substeps * self.dt

    def flow(self) -> FlowConfig:
        """The flow solver's settings: a plate pitching about the pivot."""
        return FlowConfig(grid=self.grid, Re=self.Re, dt=self.dt, pivot=self.pivot_offset,
                          kernel=self.kernel, use_cache=self.use_cache, dtype=self.dtype,
                          device=self.device)

    def to_dict(self) -> dict[str, Any]:
        """The settings as JSON-ready values (`from_dict` reads them back)."""
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["grid"] = self.grid.to_dict()
        d["action_limits"] = list(self.action_limits)
        if self.sensor_positions is not None:
            d["sensor_positions"] = list(self.sensor_positions)
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> IBPMConfig:
        """The configuration `to_dict` wrote (or a config file's ``plant_kwargs``)."""
        d = dict(d)
        if d.get("action_limits") is not None:
            d["action_limits"] = tuple(d["action_limits"])
        if d.get("sensor_positions") is not None:
            d["sensor_positions"] = tuple(d["sensor_positions"])
        return cls.build(None, **d)
