"""The IBPM gust plant: the viscous flow solver as a sampled pitch-acceleration system.

Each control step holds the commanded pitch acceleration (after saturation) for
``substeps`` solver steps, integrating the kinematics exactly, and then reads the
pressure taps, lift, drag and pitch state at the end of the step. Every run starts from
the fully developed undisturbed flow at alpha = alpha_dot = 0, computed once per
(grid, Re, dt, kernel) by a warm-up from an impulsive start and cached on disk
(`gustctrl.cache`, subfolder ``developed``; a damaged entry is recomputed with a warning).
Gusts are body forces fixed in the inertial frame. The settings are one `IBPMConfig`
(`gustctrl.plant.ibpm_config`), which hands the solver its `FlowConfig`.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch

from gustctrl import __version__, cache
from gustctrl.flow import FlowSolver, FlowState, Grid, ZeroOrderHoldPitch
from gustctrl.flow.grid import PAPER_GRID
from gustctrl.flow.solver import SOLVER_REVISION, BatchedFlowSolver
from gustctrl.gusts import Gust, GustSequence, as_gust_sequence
from gustctrl.plant.base import BatchStep, Measurement, PitchLimitReached, Plant, PlantBatch
from gustctrl.plant.ibpm_config import IBPMConfig
from gustctrl.progress import notice

__all__ = ["BatchedIBPMPlant", "IBPMConfig", "IBPMPlant", "IBPMPlantState", "developed_flow"]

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
                           "T": warmup_time, "v": 2}, solver_revision=SOLVER_REVISION)
    path = cache.cache_dir("developed") / f"developed_{key}.npz" if use_cache else None

    def compute() -> tuple[FlowState, dict]:
        solver = FlowSolver(grid, Re=Re, dt=dt, kernel=kernel, motion=ZeroOrderHoldPitch())
        n = round(warmup_time / dt)
        last_unit = round(1.0 / dt)
        cd = np.empty(n)
        steps = range(n)
        # the first plant on a new grid is silent for seconds otherwise: say what it does
        notice(f"developing the undisturbed flow ({n} solver steps, done once; cached in "
               f"{path.parent if path is not None else 'memory only'})")
        if progress:
            from gustctrl.progress import progress_bar as tqdm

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


class BatchedIBPMPlant(PlantBatch):
    """B independent IBPM gust plants marched together by one `BatchedFlowSolver`.

    Every slot is a plant with the semantics of `IBPMPlant` (zero-order hold of the
    saturated command over ``substeps`` solver steps, pitch limit, the cached developed
    flow at reset, snapshot and restore) with its own gusts, kinematics, time and flow;
    the slots share the grid and every precomputed operator, so a control step of the
    whole batch is one batched solver call. `IBPMPlant` is the one-slot case.

    Parameters
    ----------
    batch : int
        Number of slots.
    config : IBPMConfig, optional
        The plant's settings (default `IBPMConfig()`: the paper's grid, Re and dt, a
        mid-chord pivot, float64 on the CPU).
    **settings
        Fields of `IBPMConfig` replacing those of ``config`` (``pivot``, ``grid``,
        ``Re``, ``dt``, ``substeps``, ``action_limits``, ``sensor_positions``,
        ``alpha_limit``, ``kernel``, ``warmup_time``, ``use_cache``, ``dtype``,
        ``device``), as a config file's ``plant_kwargs`` gives them.

    Attributes
    ----------
    settings : IBPMConfig
        The settings it was built with (`IBPMConfig.flow` is its solver's).
    """

    def __init__(self, batch: int = 1, config: IBPMConfig | None = None, *,
                 _single: bool = False, **settings: Any) -> None:
        self.settings = cfg = IBPMConfig.build(config, **settings)
        self.sensor_positions = cfg.taps
        self.pivot = cfg.pivot_offset
        self.substeps = cfg.substeps
        self.action_limits = cfg.action_limits
        self.alpha_limit = cfg.alpha_limit
        self.dt_control = cfg.dt_control
        self.dtype, self.device = cfg.dtype, cfg.device
        flow = cfg.flow()
        if _single:
            self._motions = [ZeroOrderHoldPitch()]
            self.solver: BatchedFlowSolver = FlowSolver(flow, motion=self._motions[0])
        else:
            self._motions = [ZeroOrderHoldPitch() for _ in range(int(batch))]
            self.solver = BatchedFlowSolver(flow, batch=batch, motions=self._motions)
        self.batch = self.solver.batch
        self._initial, self.warmup_report = developed_flow(
            cfg.grid, cfg.Re, cfg.dt, cfg.kernel, cfg.warmup_time, use_cache=cfg.use_cache
        )
        if self.solver.dtype != torch.float64:
            # float32 keeps only the perturbation of the developed flow in its round-off
            self.solver.set_reference(self._initial.omega)
        self._gusts = [GustSequence() for _ in range(self.batch)]
        self._ended = np.ones(self.batch, dtype=bool)
        self._steps = np.zeros(self.batch, dtype=np.int64)
        self._last: list[Measurement | None] = [None] * self.batch

    # -- the batch ------------------------------------------------------------------------
    def reset(self, gusts: Sequence[GustSequence | Sequence[Gust] | None],
              indices: Sequence[int] | None = None) -> list[Measurement]:
        """Start new runs in the slots ``indices`` (default all) from the developed flow,
        each with its gusts; return their first measurements."""
        idx = self._slots(gusts, indices)
        seqs = [as_gust_sequence(g) for g in gusts]
        grid = self.solver.grid
        for seq in seqs:  # all checked before any slot changes
            seq.validate_in_box(grid.xlim, grid.ylim)
        for b, seq in zip(idx, seqs, strict=True):
            self.solver.forcings[b] = list(seq.gusts)
            self._motions[b].set_state(_REST)
            self._gusts[b] = seq
        self.solver.set_states(self._initial, idx, check=False)
        self._ended[idx] = False
        self._steps[idx] = 0
        return list(self._measure(idx, np.zeros(self.batch)).values())

    def step(self, alpha_ddot: Sequence[float] | np.ndarray,
             active: Sequence[bool] | np.ndarray | None = None) -> BatchStep:
        """Hold each slot's pitch acceleration (saturated) for one control step.

        ``active`` (default: every slot with a run in progress) selects the slots that
        step; the others keep their state. A slot that diverges is returned to its state
        before the step and reported in `BatchStep.diverged`; the others go on.
        """
        mask = ~self._ended if active is None else np.asarray(active, dtype=bool).copy()
        if mask.shape != (self.batch,):
            raise ValueError(f"active must hold one flag per slot ({self.batch})")
        if np.any(mask & self._ended):
            raise RuntimeError(f"slots {np.flatnonzero(mask & self._ended).tolist()} have no "
                               "run in progress; reset them first")
        applied = self.saturate(alpha_ddot, mask)
        idx = np.flatnonzero(mask).tolist()
        before = self.solver.snapshot()
        motions_before = [m.get_state() for m in self._motions]
        for b in idx:
            self._motions[b].hold(float(self.solver.times[b]), float(applied[b]))
        self.solver.advance(self.substeps, active=mask)
        diverged = {b: self.solver.diverged[b] for b in idx if b in self.solver.diverged}
        if diverged:
            bad = sorted(diverged)
            self.solver.restore(before, bad)
            for b in bad:
                self._motions[b].set_state(motions_before[b])
        ok = [b for b in idx if b not in diverged]
        self._steps[ok] += 1
        measured = self._measure(ok, applied)
        cut = np.zeros(self.batch, dtype=bool)
        for b, m in measured.items():
            cut[b] = abs(m.alpha) > self.alpha_limit
        self._ended |= cut
        return BatchStep(measured, cut, diverged)

    def saturate(self, alpha_ddot: Sequence[float] | np.ndarray,
                 mask: np.ndarray | None = None) -> np.ndarray:
        """The commands after saturation; refuses non-finite or non-numeric ones (in the
        slots of ``mask``) before anything changes."""
        try:
            a = np.asarray(alpha_ddot, dtype=float).reshape(-1)
        except (TypeError, ValueError):
            raise TypeError(f"alpha_ddot must be real numbers, got {alpha_ddot!r}") from None
        if a.shape != (self.batch,):
            raise ValueError(f"alpha_ddot must hold one command per slot ({self.batch}), "
                             f"got shape {np.shape(alpha_ddot)}")
        check = np.ones(self.batch, dtype=bool) if mask is None else mask
        if not np.isfinite(a[check]).all():
            bad = np.flatnonzero(check & ~np.isfinite(a)).tolist()
            raise ValueError(f"alpha_ddot must be finite (slots {bad}); the plant state is "
                             "unchanged")
        lo, hi = self.action_limits
        return np.where(check, np.clip(np.nan_to_num(a), lo, hi), 0.0)

    def _measure(self, idx: list[int], applied: np.ndarray) -> dict[int, Measurement]:
        if not idx:
            return {}
        loads = self.solver.loads()
        cdp = self.solver.pressure_jumps(self.sensor_positions)
        out = {}
        for b in idx:
            out[b] = self._last[b] = Measurement(
                t=float(loads["t"][b]), cdp=cdp[b], cl=float(loads["cl"][b]),
                cd=float(loads["cd"][b]), alpha=float(loads["alpha"][b]),
                alpha_dot=float(loads["alpha_dot"][b]), action=float(applied[b]))
        return out

    # -- one slot --------------------------------------------------------------------------
    def slot_state(self, index: int) -> IBPMPlantState:
        """A copy of slot ``index``'s complete state (restorable with `set_slot_state`)."""
        return IBPMPlantState(
            self.solver.get_state(index), self._motions[index].get_state(),
            self._gusts[index], bool(self._ended[index]), int(self._steps[index]),
            self._last[index],
        )

    def set_slot_state(self, index: int, state: IBPMPlantState) -> None:
        self.solver.forcings[index] = list(state.gusts.gusts)
        self._motions[index].set_state(state.motion)
        self.solver.set_state(state.flow, check=False, index=index)
        self._gusts[index], self._ended[index] = state.gusts, state.ended
        self._steps[index], self._last[index] = state.steps, state.last

    def config(self) -> dict[str, Any]:
        """The plant's description, JSON-ready (part of the keys of cached evaluations,
        so its form stays as it was)."""
        return {
            "kind": "ibpm",
            "pivot": self.pivot,
            "grid": self.solver.grid.to_dict(),
            "Re": self.settings.Re,
            "dt": self.settings.dt,
            "kernel": self.settings.kernel,
            "warmup_time": self.settings.warmup_time,
            "substeps": self.substeps,
            "dt_control": self.dt_control,
            "action_limits": list(self.action_limits),
            "sensor_positions": [float(v) for v in self.sensor_positions],
            "alpha_limit": self.alpha_limit,
            "dtype": self.dtype,
            "version": __version__,
            # results of another revision are not comparable (`gustctrl.evaluation.paired`)
            "solver_revision": SOLVER_REVISION,
        }


class IBPMPlant(Plant):
    """Pitching plate in the viscous IBPM solver, sampled every ``substeps`` solver steps
    (the one-slot `BatchedIBPMPlant`, with `FlowSolver` as its solver).

    Parameters
    ----------
    config : IBPMConfig, "mid", "quarter" or float, optional
        The plant's settings (default `IBPMConfig()`), or the pivot alone.
    **settings
        Fields of `IBPMConfig` replacing those of ``config``: ``pivot`` ("mid",
        "quarter" or the distance from mid-chord, positive downstream); the solver's
        ``grid``, ``Re``, ``dt`` and ``kernel``; ``substeps`` (solver steps per control
        step, dt_control = substeps * dt); ``action_limits`` (saturation of the pitch
        acceleration); ``sensor_positions`` (pressure taps from mid-chord, default
        `DEFAULT_SENSORS`); ``alpha_limit`` (the run ends when |alpha| exceeds it);
        ``warmup_time`` (of the developed flow); ``use_cache``; ``dtype`` and ``device``
        of the flow fields (default float64 on the CPU).
    """

    def __init__(self, config: IBPMConfig | str | float | None = None,
                 **settings: Any) -> None:
        if config is not None and not isinstance(config, IBPMConfig):
            config, settings = None, {"pivot": config, **settings}
        self._batch = BatchedIBPMPlant(1, config, _single=True, **settings)
        b = self._batch
        self.settings = b.settings
        self.sensor_positions, self.pivot, self.substeps = b.sensor_positions, b.pivot, b.substeps
        self.action_limits, self.alpha_limit = b.action_limits, b.alpha_limit
        self.dt_control, self.warmup_report = b.dt_control, b.warmup_report
        self.solver: FlowSolver = b.solver

    # -- Plant interface ------------------------------------------------------------------
    def reset(self, gusts: GustSequence | Sequence[Gust] | None = None) -> Measurement:
        return self._batch.reset([gusts])[0]

    def step(self, alpha_ddot: float) -> tuple[Measurement, bool]:
        b = self._batch
        if b.ended[0]:
            last = b._last[0]
            if last is not None and abs(last.alpha) > self.alpha_limit:
                raise PitchLimitReached(
                    f"the run ended at the pitch limit (|alpha| = {abs(last.alpha):.3f} "
                    f"> {self.alpha_limit:.3f}); call reset() first"
                )
            raise RuntimeError("call reset() before step()")
        _, applied = self._check_action(alpha_ddot)
        res = b.step([applied])
        if res.diverged:
            raise res.diverged[0]
        return res.measurements[0], bool(res.cut[0])

    def snapshot(self) -> IBPMPlantState:
        return self._batch.slot_state(0)

    def restore(self, state: IBPMPlantState) -> None:
        self._batch.set_slot_state(0, state)

    def config(self) -> dict[str, Any]:
        cfg = self._batch.config()
        if cfg["dtype"] == "float64":
            # the reference precision keeps the configuration (and cache keys) of the
            # plant before precision became an option
            del cfg["dtype"]
        return cfg

    # -- helpers ----------------------------------------------------------------------------
    @property
    def gusts(self) -> GustSequence:
        return self._batch._gusts[0]

    @property
    def time(self) -> float:
        return self.solver.t

    @property
    def steps(self) -> int:
        """Control steps taken in the current run."""
        return int(self._batch._steps[0])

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

    def render(self, path: str | Path, pressure_arrows: bool = True, **kw: Any) -> None:
        """Write a vorticity picture with the plate, pivot, sensors and pressure jumps."""
        from gustctrl.vorticity_plots import save_vorticity

        save_vorticity(
            self.solver, path, sensors=self.sensor_positions, pressure_arrows=pressure_arrows,
            **kw,
        )
