"""The IBPM gust plant: the viscous flow solver as a sampled pitch-acceleration system.

Each control step holds the commanded pitch acceleration (after saturation) for
``substeps`` solver steps, integrating the kinematics exactly, and then reads the
pressure taps, lift, drag and pitch state at the end of the step. Every run starts from
the fully developed undisturbed flow at alpha = alpha_dot = 0, computed once per
(grid, Re, dt, kernel) by a warm-up from an impulsive start and cached on disk
(`gustctrl.cache`, subfolder ``developed``; a damaged entry is recomputed with a warning).
Gusts are body forces fixed in the inertial frame.
"""

from __future__ import annotations

import hashlib
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gustctrl import __version__, cache
from gustctrl.flow import FlowSolver, FlowState, Grid, SolverDivergedError, ZeroOrderHoldPitch
from gustctrl.flow.grid import PAPER_GRID
from gustctrl.gusts import Gust, GustSequence, as_gust_sequence
from gustctrl.plant.base import (
    DEFAULT_SENSORS,
    Measurement,
    PitchLimitReached,
    Plant,
    pivot_offset,
)

__all__ = ["IBPMPlant", "IBPMPlantState", "developed_flow"]

_REST = {"type": "zoh", "t0": 0.0, "alpha0": 0.0, "alpha_dot0": 0.0, "alpha_ddot": 0.0}


def developed_flow(
    grid: Grid = PAPER_GRID,
    Re: float = 200.0,
    dt: float = 0.006,
    kernel: str = "roma3",
    warmup_time: float = 8.0,
    use_cache: bool = True,
    progress: bool = False,
) -> tuple[FlowState, dict]:
    """The undisturbed flow past the plate at alpha = 0 after ``warmup_time``.

    Returns the state (with t reset to 0) and a report of how settled the loads are:
    the change of C_D over the last time unit of the warm-up.
    """
    key = cache.cache_key({"grid": grid.to_dict(), "Re": Re, "dt": dt, "kernel": kernel,
                           "T": warmup_time, "v": 2})
    path = cache.cache_dir("developed") / f"developed_{key}.npz" if use_cache else None

    def compute() -> tuple[FlowState, dict]:
        solver = FlowSolver(grid, Re=Re, dt=dt, kernel=kernel, motion=ZeroOrderHoldPitch())
        n = round(warmup_time / dt)
        last_unit = round(1.0 / dt)
        cd = np.empty(n)
        steps = range(n)
        if progress:
            from tqdm import tqdm

            steps = tqdm(steps, desc="developing the undisturbed flow", unit="step")
        for k in steps:
            cd[k] = solver.step().cd
        state = solver.get_state()
        state.t, state.step, state.motion = 0.0, 0, dict(_REST)
        report = {
            "warmup_time": warmup_time,
            "cd_final": float(cd[-1]),
            "cd_change_last_unit": float(abs(cd[-1] - cd[-last_unit])),
            "cl_final": float(solver.output().cl),
            # Which developed flow a run started from: a locally rebuilt one may differ in
            # the last bits (thread count), so evaluation cache keys include this digest.
            "state_sha256": hashlib.sha256(state.to_bytes()).hexdigest(),
        }
        return state, report

    def encode(value: tuple[FlowState, dict]) -> bytes:
        state, report = value
        return cache.encode_arrays({"state": np.frombuffer(state.to_bytes(), dtype=np.uint8),
                                    "report": np.array(json.dumps(report))})

    def decode(payload: bytes) -> tuple[FlowState, dict]:
        arrays = cache.decode_arrays(payload, ("state", "report"))
        raw = arrays["state"].tobytes()
        report = json.loads(str(arrays["report"]))
        if report.get("state_sha256") != hashlib.sha256(raw).hexdigest():
            raise ValueError("the stored flow state does not match its report")
        return FlowState.from_bytes(raw, source=str(path)), report

    state, report = cache.cached(path, compute, encode, decode, use_cache=use_cache)
    return state, dict(report)


@dataclass
class IBPMPlantState:
    """Everything needed to continue a run: flow, kinematics, gusts and run status."""

    flow: FlowState
    motion: dict
    gusts: GustSequence
    ended: bool
    steps: int
    last: Measurement | None

    def copy(self) -> IBPMPlantState:
        return IBPMPlantState(
            self.flow.copy(), dict(self.motion), self.gusts, self.ended, self.steps, self.last
        )


class IBPMPlant(Plant):
    """Pitching plate in the viscous IBPM solver, sampled every ``substeps`` solver steps.

    Parameters
    ----------
    pivot : "mid", "quarter" or float
        Pivot position (distance from mid-chord, positive downstream).
    grid, Re, dt, kernel
        Solver settings (defaults: the paper's box, dx = 0.015, Re = 200, dt = 0.006).
    substeps : int
        Solver steps per control step (zero-order hold); dt_control = substeps * dt.
    action_limits : (float, float)
        Saturation of the pitch acceleration.
    sensor_positions : sequence of float, optional
        Pressure-tap positions along the chord, from mid-chord (default `DEFAULT_SENSORS`).
    alpha_limit : float
        The run ends when |alpha| exceeds it.
    warmup_time : float
        Length of the warm-up that develops the undisturbed flow.
    """

    def __init__(
        self,
        pivot: str | float = "mid",
        grid: Grid = PAPER_GRID,
        Re: float = 200.0,
        dt: float = 0.006,
        substeps: int = 5,
        action_limits: tuple[float, float] = (-10.0, 10.0),
        sensor_positions: Sequence[float] | None = None,
        alpha_limit: float = math.pi / 4,
        kernel: str = "roma3",
        warmup_time: float = 8.0,
        use_cache: bool = True,
    ):
        if not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
        lo, hi = (float(v) for v in action_limits)
        if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
            raise ValueError(f"action_limits must be finite with low < high, got {action_limits}")
        if not (0 < alpha_limit < math.pi / 2):
            raise ValueError(f"alpha_limit must lie in (0, pi/2), got {alpha_limit}")
        sensors = DEFAULT_SENSORS if sensor_positions is None else sensor_positions
        self.sensor_positions = np.asarray(sensors, dtype=float)
        if self.sensor_positions.ndim != 1 or np.any(np.abs(self.sensor_positions) > 0.5):
            raise ValueError("sensor_positions must be chord positions within [-0.5, 0.5]")
        self.pivot = pivot_offset(pivot)
        self.substeps = substeps
        self.action_limits = (lo, hi)
        self.alpha_limit = float(alpha_limit)
        self.dt_control = substeps * dt
        self._motion = ZeroOrderHoldPitch()
        self.solver = FlowSolver(
            grid, Re=Re, dt=dt, motion=self._motion, pivot=self.pivot, kernel=kernel,
            use_cache=use_cache,
        )
        self._initial, self.warmup_report = developed_flow(
            grid, Re, dt, kernel, warmup_time, use_cache=use_cache
        )
        self._gusts = GustSequence()
        self._ended = True
        self._steps = 0
        self._last: Measurement | None = None
        self._settings = {"Re": Re, "dt": dt, "kernel": kernel, "warmup_time": warmup_time}

    # -- Plant interface ------------------------------------------------------------------
    def reset(self, gusts: GustSequence | Sequence[Gust] | None = None) -> Measurement:
        seq = as_gust_sequence(gusts)
        grid = self.solver.grid
        seq.validate_in_box(grid.xlim, grid.ylim)
        self.solver.forcing = list(seq.gusts)
        self._motion.set_state(_REST)
        self.solver.set_state(self._initial, check=False)
        self._gusts = seq
        self._ended = False
        self._steps = 0
        self._last = self._measure(0.0)
        return self._last

    def step(self, alpha_ddot: float) -> tuple[Measurement, bool]:
        if self._ended:
            if self._last is not None and abs(self._last.alpha) > self.alpha_limit:
                raise PitchLimitReached(
                    f"the run ended at the pitch limit (|alpha| = {abs(self._last.alpha):.3f} "
                    f"> {self.alpha_limit:.3f}); call reset() first"
                )
            raise RuntimeError("call reset() before step()")
        _, applied = self._check_action(alpha_ddot)
        before = self.snapshot()
        try:
            self._motion.hold(self.solver.t, applied)
            self.solver.step(self.substeps)
        except SolverDivergedError:
            self.restore(before)
            raise
        self._steps += 1
        self._last = self._measure(applied)
        cut = abs(self._last.alpha) > self.alpha_limit
        self._ended = cut
        return self._last, cut

    def snapshot(self) -> IBPMPlantState:
        return IBPMPlantState(
            self.solver.get_state(), self._motion.get_state(), self._gusts, self._ended,
            self._steps, self._last,
        )

    def restore(self, state: IBPMPlantState) -> None:
        self.solver.forcing = list(state.gusts.gusts)
        self._motion.set_state(state.motion)
        self.solver.set_state(state.flow, check=False)
        self._gusts, self._ended = state.gusts, state.ended
        self._steps, self._last = state.steps, state.last

    def config(self) -> dict[str, Any]:
        return {
            "kind": "ibpm",
            "pivot": self.pivot,
            "grid": self.solver.grid.to_dict(),
            **self._settings,
            "substeps": self.substeps,
            "dt_control": self.dt_control,
            "action_limits": list(self.action_limits),
            "sensor_positions": [float(v) for v in self.sensor_positions],
            "alpha_limit": self.alpha_limit,
            "version": __version__,
        }

    # -- helpers ----------------------------------------------------------------------------
    @property
    def gusts(self) -> GustSequence:
        return self._gusts

    @property
    def time(self) -> float:
        return self.solver.t

    def _measure(self, applied: float) -> Measurement:
        out = self.solver.output()
        return Measurement(
            t=out.t,
            cdp=self.solver.pressure_jump(self.sensor_positions),
            cl=float(out.cl),
            cd=float(out.cd),
            alpha=float(out.alpha),
            alpha_dot=float(out.alpha_dot),
            action=float(applied),
        )

    def added_mass_jump(self, alpha_ddot: float = 4.0) -> float:
        """Lift jump per unit alpha_ddot when a step in alpha_ddot starts from rest.

        Resets the plant (no gusts), holds alpha_ddot = 0 for one step, then steps to
        ``alpha_ddot`` for two; the lift just after the switch is extrapolated linearly
        from those two samples back to the switching instant, which removes the part
        that grows with alpha_dot. Potential flow gives (pi d / 2) per unit alpha_ddot.
        """
        self.reset()
        before, _ = self.step(0.0)
        c1 = self.step(alpha_ddot)[0].cl
        c2 = self.step(alpha_ddot)[0].cl
        self.reset()
        return ((2 * c1 - c2) - before.cl) / alpha_ddot

    def tap_roughness(self) -> np.ndarray:
        """Per tap: |C_dp(tap) - mean of C_dp one surface-point spacing either side|, over
        the peak |C_dp| on the plate. A grid-scale (point-to-point) oscillation of the
        immersed-boundary traction would make this large; a smooth distribution keeps
        it at the size of its curvature."""
        s, taps = self.solver, self.sensor_positions
        ds = s.body.ds[0]
        side = 0.5 * (s.pressure_jump(taps - ds) + s.pressure_jump(taps + ds))
        return np.abs(side - s.pressure_jump(taps)) / np.abs(s.pressure_jump()).max()

    def render(self, path, pressure_arrows: bool = True, **kw) -> None:
        """Write a vorticity picture with the plate, pivot, sensors and pressure jumps."""
        from gustctrl.viz import save_vorticity

        save_vorticity(
            self.solver, path, sensors=self.sensor_positions, pressure_arrows=pressure_arrows,
            **kw,
        )
