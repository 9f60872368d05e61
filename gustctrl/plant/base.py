"""The discrete-time plant interface shared by the IBPM gust plant and the linear plants.

A plant takes a pitch acceleration command, holds it constant over one control step
(zero-order hold), saturates it to its input limits, and returns the next `Measurement`.
The measurement after step k is taken at the end of that step, so the lift it reports
already feels the command of step k (the quarter-chord added-mass feedthrough).
"""

from __future__ import annotations

import math
import numbers
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gustctrl.errors import DivergenceError
from gustctrl.geometry import DEFAULT_SENSORS, PIVOTS, pivot_offset
from gustctrl.gusts import GustSequence

# (n_features under another name: check_trained_setup's keyword of that name shadows it)
from gustctrl.plant.observation import n_features as feature_count
from gustctrl.plant.observation import observation_vector

__all__ = ["DEFAULT_SENSORS", "PIVOTS", "BatchStep", "Measurement", "PitchLimitReached", "Plant",
           "PlantBatch", "PlantList", "SensorLayout", "check_plant_kind", "check_trained_setup",
           "pivot_offset", "plant_kind", "require_plant"]

class PitchLimitReached(RuntimeError):
    """Raised when a plant whose run ended at the pitch limit is stepped again."""


@dataclass(frozen=True)
class Measurement:
    """What a plant reports after a step (or at reset).

    Attributes
    ----------
    t : float
        Time (convective units).
    cdp : numpy.ndarray
        Pressure-jump coefficients (P_lower - P_upper) / (0.5 rho U^2) at the sensors.
    cl, cd : float
        Lift and drag coefficients (inertial frame).
    alpha, alpha_dot : float
        Pitch angle (positive counter-clockwise, i.e. nose down) and rate.
    action : float
        The pitch acceleration actually applied over the step that ended here (after
        saturation); 0 at reset.
    """

    t: float
    cdp: np.ndarray
    cl: float
    cd: float
    alpha: float
    alpha_dot: float
    action: float = 0.0
    extra: dict[str, Any] = field(default_factory=dict, compare=False)

    def observation(self, extras: tuple[str, ...] = ()) -> np.ndarray:
        """The observation vector of this measurement
        (`gustctrl.plant.observation.observation_vector`)."""
        return observation_vector(self, extras)

    def nonfinite(self) -> str | None:
        """Which value is NaN or infinite (``"C_L = inf"``), or None if all are finite."""
        for name, label in (("cl", "C_L"), ("alpha", "alpha"), ("alpha_dot", "alpha_dot"),
                            ("cd", "C_D")):
            value = float(getattr(self, name))
            if not math.isfinite(value):
                return f"{label} = {value}"
        cdp = np.asarray(self.cdp, dtype=float)
        if not np.all(np.isfinite(cdp)):
            i = int(np.flatnonzero(~np.isfinite(cdp))[0])
            return f"C_dp at sensor {i + 1} = {cdp[i]}"
        return None

    def to_dict(self) -> dict[str, Any]:
        return {
            "t": float(self.t),
            "cdp": [float(v) for v in self.cdp],
            "cl": float(self.cl),
            "cd": float(self.cd),
            "alpha": float(self.alpha),
            "alpha_dot": float(self.alpha_dot),
            "action": float(self.action),
        }


class SensorLayout:
    """Sizes that follow from ``sensor_positions`` (shared by plants and plant batches)."""

    sensor_positions: np.ndarray

    @property
    def n_sensors(self) -> int:
        return len(self.sensor_positions)

    @property
    def observation_size(self) -> int:
        """Length of the observation vector [C_dp(1..n), C_L, alpha]."""
        return feature_count(self.n_sensors)


class Plant(SensorLayout, ABC):
    """A sampled pitching-plate plant.

    Subclasses set the attributes below and implement `reset`, `step`, `snapshot` and
    `restore`. ``step`` must refuse NaN/inf commands without touching the state.
    """

    #: Control step (convective time units).
    dt_control: float
    #: Input limits (low, high) for the pitch acceleration.
    action_limits: tuple[float, float]
    #: Chord positions of the pressure sensors, measured from mid-chord (chords).
    sensor_positions: np.ndarray
    #: Pivot offset d from mid-chord.
    pivot: float
    #: Pitch-angle limit; the run ends when |alpha| exceeds it.
    alpha_limit: float = math.pi / 4

    @abstractmethod
    def reset(self, gusts: GustSequence | None = None) -> Measurement:
        """Start a run in the undisturbed flow with ``gusts``; return the first measurement."""

    @abstractmethod
    def step(self, alpha_ddot: float) -> tuple[Measurement, bool]:
        """Apply ``alpha_ddot`` for one control step; return (measurement, ended_at_limit)."""

    @abstractmethod
    def snapshot(self) -> Any:
        """A copy of the complete plant state (restorable with `restore`)."""

    @abstractmethod
    def restore(self, state: Any) -> None:
        """Return the plant to a state taken by `snapshot`."""

    @abstractmethod
    def config(self) -> dict[str, Any]:
        """JSON-serialisable description of the plant (used as a cache key)."""

    def _finite(self, m: Measurement, step: int) -> Measurement:
        """``m``, or `gustctrl.errors.DivergenceError` if one of its values is NaN or inf:
        a plant calls this before it keeps the state of a step, so a diverged plant stays
        at its last good state, as the IBPM plant's solver does."""
        reason = m.nonfinite()
        if reason is not None:
            raise DivergenceError(f"the {plant_kind(self) or type(self).__name__} plant", step,
                                  m.t, f"{reason}; the plant is back at its state before "
                                  "the step")
        return m

    def _check_action(self, alpha_ddot: float) -> tuple[float, float]:
        """Validate a command and return (commanded, applied-after-saturation)."""
        value = alpha_ddot
        if isinstance(value, np.ndarray) and value.size == 1:
            value = value.reshape(()).item()  # a one-element array, as a policy returns it
        # A string or a bool converts to float, but passing one is a mistake, not a command.
        if not isinstance(value, numbers.Real) or isinstance(value, bool | np.bool_):
            raise TypeError(f"alpha_ddot must be a real number, got {alpha_ddot!r} "
                            f"({type(alpha_ddot).__name__}); the plant state is unchanged")
        a = float(value)
        if not math.isfinite(a):
            raise ValueError(
                f"alpha_ddot must be finite, got {alpha_ddot!r}; the plant state is unchanged"
            )
        lo, hi = self.action_limits
        return a, min(max(a, lo), hi)


@dataclass
class BatchStep:
    """What a batch of plants reports for one control step of its stepped slots.

    Attributes
    ----------
    measurements : dict[int, Measurement]
        The new measurement of every slot that stepped (diverged slots excluded).
    cut : numpy.ndarray of bool
        Per slot: the run ended at the pitch limit in this step.
    diverged : dict[int, Exception]
        Slots whose flow blew up in this step; each is back at its state before the step.
    """

    measurements: dict[int, Measurement]
    cut: np.ndarray
    diverged: dict[int, Exception]


class PlantBatch(SensorLayout):
    """What every batch of plants shares: ``batch`` slots and which of them have no run
    in progress (`ended`)."""

    batch: int
    _ended: np.ndarray

    @property
    def ended(self) -> np.ndarray:
        """Per slot: no run in progress (never reset, or ended at the pitch limit)."""
        return self._ended.copy()

    def _slots(self, gusts, indices) -> list[int]:
        """The slots a reset addresses (default all), one gust sequence each."""
        idx = list(range(self.batch)) if indices is None else [int(i) for i in indices]
        if len(gusts) != len(idx):
            raise ValueError(f"give one gust sequence per slot reset ({len(idx)}), "
                             f"got {len(gusts)}")
        return idx


class PlantList(PlantBatch):
    """Independent plants behind the batch interface of
    `gustctrl.plant.ibpm.BatchedIBPMPlant` (``reset(gusts, indices)``,
    ``step(commands, active) -> BatchStep``), stepped one after another: the batch for
    plants that have no batched implementation of their own (the linear plants, whose
    step costs microseconds)."""

    def __init__(self, plants: list[Plant]) -> None:
        if not plants:
            raise ValueError("PlantList needs at least one plant")
        self.plants = list(plants)
        first = self.plants[0]
        self.batch = len(self.plants)
        self.sensor_positions = first.sensor_positions
        self.pivot, self.dt_control = first.pivot, first.dt_control
        self.action_limits, self.alpha_limit = first.action_limits, first.alpha_limit
        self._ended = np.ones(self.batch, dtype=bool)

    def reset(self, gusts: Sequence[GustSequence | None],
              indices: Sequence[int] | None = None) -> list[Measurement]:
        idx = self._slots(gusts, indices)
        out = [self.plants[b].reset(g) for b, g in zip(idx, gusts, strict=True)]
        self._ended[idx] = False
        return out

    def step(self, alpha_ddot: Sequence[float] | np.ndarray,
             active: Sequence[bool] | np.ndarray | None = None) -> BatchStep:
        mask = ~self._ended if active is None else np.asarray(active, dtype=bool)
        a = np.asarray(alpha_ddot, dtype=float).reshape(-1)
        measured, diverged = {}, {}
        cut = np.zeros(self.batch, dtype=bool)
        # imported here: gustctrl.flow brings torch, which the deployment path of a
        # linear plant (plant -> ONNX controller) must not load
        from gustctrl.flow.errors import SolverDivergedError

        for b in np.flatnonzero(mask).tolist():
            try:
                measured[b], cut[b] = self.plants[b].step(float(a[b]))
            except (SolverDivergedError, DivergenceError) as exc:
                diverged[b] = exc
        self._ended |= cut
        return BatchStep(measured, cut, diverged)

    def config(self) -> dict[str, Any]:
        return self.plants[0].config()


_PLANT_ATTRS = ("reset", "step", "dt_control", "action_limits", "config")


def require_plant(obj: Any, what: str = "plant", *, batch: bool = False) -> Any:
    """``obj`` if it is a plant (or, with ``batch``, a plant batch), else a TypeError naming
    ``what``: the API's answer to ``simulate("linear", ...)``, instead of an AttributeError
    from deep inside the loop. Any object with the `Plant` interface passes."""
    if all(hasattr(obj, a) for a in _PLANT_ATTRS) and (batch or not isinstance(obj, PlantBatch)):
        return obj
    want = "a Plant (e.g. gustctrl.LinearPlant() or gustctrl.make_plant('linear'))" + (
        " or a PlantBatch (gustctrl.make_plant_batch)" if batch else "")
    hint = (f"; the kind name {obj!r} is not a plant, build one with "
            f"gustctrl.make_plant({obj!r})" if isinstance(obj, str) else "")
    raise TypeError(f"{what} must be {want}, got {type(obj).__name__} {_short(obj)}{hint}")


def _short(obj: Any) -> str:
    text = repr(obj)
    return text if len(text) <= 60 else text[:57] + "..."


def plant_kind(plant: Plant) -> str | None:
    """The kind of a plant (``"ibpm"``, ``"linear"``...) as its `Plant.config` names it."""
    config = plant.config()
    kind = config.get("kind", config.get("plant"))
    return None if kind is None else str(kind)


def check_plant_kind(trained_on: str | None, plant: Plant, what: str, *,
                     stacklevel: int = 3) -> None:
    """Warn (once per message) when ``what`` was trained on another plant kind than ``plant``;
    ``stacklevel`` as for `warnings.warn`, counted from here (3: the caller's caller).

    A policy trained on the linear plant does run on the IBPM plant (same observation,
    limits and control step), and the built-in comparison does that on purpose; it is
    nonetheless a transfer, so it is said, not silently done.
    """
    have = plant_kind(plant)
    if trained_on and have and str(trained_on) != have:
        import warnings

        warnings.warn(f"{what} was trained on the {trained_on} plant and now runs on the "
                      f"{have} plant (a transfer, not the plant it was trained for)",
                      stacklevel=stacklevel)


def check_trained_setup(what: str, plant: Plant, *, n_features: int,
                        extras: Sequence[str] = (), trained_on: str | None = None,
                        dt_control: float | None = None, pivot: float | None = None,
                        sensor_positions: Sequence[float] | None = None,
                        action_limits: Sequence[float] | None = None) -> None:
    """Refuse a plant that does not give what a trained policy ``what`` reads.

    A policy reads ``n_features`` entries per observation (the plant's observation plus
    ``extras``) at the control step, pivot, sensors and limits it was trained with; any
    other set-up is a ValueError naming the quantity, because the policy would run but
    read the wrong signals. Quantities given as None are not checked (old checkpoints do
    not record every one). Another plant kind only warns (`check_plant_kind`).
    """
    require_plant(plant, batch=True)
    have = plant.observation_size
    if have + len(extras) != n_features:
        n_sensors = n_features - feature_count(0, extras)
        raise ValueError(f"{what} reads {n_features} observation features ({n_sensors}"
                         " sensors + C_L + alpha" + "".join(f" + {e}" for e in extras)
                         + f"), the plant gives {have}" + (" + the extras" if extras else ""))
    # The control step is compared relatively, the pivot (an offset that is often 0)
    # absolutely; both are set from the same decimal literals, so only a real change trips.
    for name, value, want, rel, abs_ in (
            ("dt_control", float(plant.dt_control), dt_control, 1e-9, 0.0),
            ("pivot", float(plant.pivot), pivot, 0.0, 1e-12)):
        if want is not None and not math.isclose(value, float(want), rel_tol=rel, abs_tol=abs_):
            raise ValueError(f"{what} was trained with {name} = {want}, the plant has "
                             f"{name} = {value}; use a controller trained for this plant")
    for name, values, want in (("sensor_positions", plant.sensor_positions, sensor_positions),
                               ("action_limits", plant.action_limits, action_limits)):
        values = [float(v) for v in values]
        if want is not None and (len(values) != len(want)
                                 or not np.allclose(values, want, rtol=0.0, atol=1e-9)):
            raise ValueError(f"{what} was trained with {name} = {[float(v) for v in want]}, "
                             f"the plant has {values}")
    # past this function and the controller's check_plant, to the code that bound it
    check_plant_kind(trained_on, plant, what, stacklevel=4)
