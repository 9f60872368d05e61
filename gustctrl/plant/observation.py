"""The observation contract: what a learned controller reads, in one place.

Every layer that builds or checks an observation uses this module, so training, the torch
policy and the exported ONNX file cannot disagree on the layout:

Observation vector (`observation_vector`, `n_features`)
    [C_dp(1..n), C_L, alpha] of one `gustctrl.plant.base.Measurement` (the paper's: the
    pressure-jump coefficients at the plant's ``n`` sensors, in the order of its
    ``sensor_positions``, then lift and pitch angle), followed by the `OBSERVATION_EXTRAS`
    a policy asked for, in the order asked for (beyond the paper; none by default).
Window (`ObservationWindow`)
    The last N vectors, oldest first, newest last; at reset the first vector fills it.
    `gustctrl.envs.task.TaskSlot` builds the training observations with it, and the
    deployed `gustctrl.rl.policy_controller.PolicyController` and
    `gustctrl.deploy.runtime.OnnxController` rebuild the same window from measurements.
What a policy records about its plant (`plant_meta`)
    The window, the vector's length and extras, the sensor positions, the pivot, the
    control step, the action limits (the scale of the normalised action) and the pitch
    limit: saved in checkpoints and in the ONNX metadata, checked against the plant a
    policy is bound to (`gustctrl.plant.base.check_trained_setup`).
Feature table (`feature_table`)
    The vector's entries by name and meaning, as an exported controller lists them
    (ONNX metadata ``features``).

It sits in the plant layer, the lowest that needs it (a measurement's vector), and imports
neither torch nor gymnasium, so the ONNX deployment path can use it.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["OBSERVATION_EXTRAS", "ObservationWindow", "check_observation_extras",
           "feature_table", "n_features", "observation_vector", "plant_meta"]

#: Entries a policy may read beyond the paper's observation [C_dp(1..n), C_L, alpha], each a
#: `Measurement` attribute, appended in the order asked for. Both are already in the window
#: implicitly (differences of alpha), but only through second differences of a small
#: angle, which a small network resolves poorly; a PID law with full back-calculation is a
#: function of them and the recent lift alone (its velocity form a_k = a_{k-1} + ...), so a
#: policy that reads them can imitate one (docs/training.md, "A PID expert the policy can
#: read").
OBSERVATION_EXTRAS: dict[str, str] = {
    "alpha_dot": "pitch rate (rad per convective time unit)",
    "action": "pitch acceleration applied over the step that ended here (rad per convective "
              "time unit squared, after saturation; 0 at reset)",
}


def check_observation_extras(extras: Any) -> tuple[str, ...]:
    """``extras`` as a tuple of names of `OBSERVATION_EXTRAS`, or ValueError naming the bad
    one (a sequence of distinct names; None or empty for the paper's observation)."""
    if extras is None:
        return ()
    if isinstance(extras, str | bytes) or not isinstance(extras, Sequence):
        raise ValueError(f"observation_extras must be a list of names from "
                         f"{sorted(OBSERVATION_EXTRAS)}, got {extras!r}")
    bad = [e for e in extras if not isinstance(e, str) or e not in OBSERVATION_EXTRAS]
    if bad:
        raise ValueError(f"observation_extras: unknown entry {bad[0]!r}; valid: "
                         f"{sorted(OBSERVATION_EXTRAS)}")
    if len(set(extras)) != len(extras):
        raise ValueError(f"observation_extras lists an entry twice: {list(extras)}")
    return tuple(extras)


def n_features(n_sensors: int, extras: Sequence[str] = ()) -> int:
    """Length of the observation vector of a plant with ``n_sensors`` sensors: the
    sensors' C_dp, C_L, alpha and the ``extras``."""
    return int(n_sensors) + 2 + len(extras)


def observation_vector(m: Any, extras: Sequence[str] = ()) -> np.ndarray:
    """The observation vector (float64) of the measurement ``m``: [C_dp(1..n), C_L, alpha],
    then the `OBSERVATION_EXTRAS` named in ``extras`` (checked by the caller)."""
    return np.concatenate([np.asarray(m.cdp, dtype=float), [m.cl, m.alpha],
                           [float(getattr(m, name)) for name in extras]])


def feature_table(sensor_positions: Sequence[float],
                  extras: Sequence[str] = ()) -> list[dict[str, Any]]:
    """The observation features in vector order: C_dp at each sensor, then C_L, then
    alpha, then the `OBSERVATION_EXTRAS` named in ``extras``."""
    rows: list[dict[str, Any]] = [
        {"name": f"cdp_{i + 1}", "x": float(x),
         "description": "pressure-jump coefficient (P_lower - P_upper) / (0.5 rho U^2) at "
                        "chord position x from mid-chord (chords, positive downstream)"}
        for i, x in enumerate(sensor_positions)
    ]
    rows.append({"name": "cl", "description": "lift coefficient (inertial frame)"})
    rows.append({"name": "alpha", "description": "pitch angle (rad), positive = nose down"})
    rows += [{"name": name, "description": OBSERVATION_EXTRAS[name]} for name in extras]
    return rows


def plant_meta(plant: Any, window: int, extras: tuple[str, ...] = (),
               record: dict[str, Any] | None = None) -> dict[str, Any]:
    """What a policy trained on ``plant`` with observation ``window`` and observation
    ``extras`` must know about it to be deployed on another one (a plant or a batch of
    plants). ``observation_size`` is the length of one observation vector the policy
    reads: the plant's [C_dp, C_L, alpha] and the extras; ``plant`` is ``record``, the
    plant itself as a `gustctrl.plant.factory.PlantSpec` dict with its typed settings in
    full (`gustctrl.plant.factory.plant_record`; absent when None, as for a plant without
    typed settings)."""
    return {
        "dt_control": float(plant.dt_control),
        "action_limits": [float(v) for v in plant.action_limits],
        "pivot": float(plant.pivot),
        "sensor_positions": [float(v) for v in plant.sensor_positions],
        "observation_size": int(plant.observation_size) + len(extras),
        "observation_extras": list(extras),
        "window": int(window),
        "alpha_limit": float(plant.alpha_limit),
        **({} if record is None else {"plant": record}),
    }


class ObservationWindow:
    """The last ``length`` observation vectors, oldest first; padded by repetition at reset.

    Shared by the environments and the deployed `PolicyController` and `OnnxController`,
    so that a policy sees at evaluation exactly the window layout it was trained on.
    """

    def __init__(self, length: int, size: int) -> None:
        if not isinstance(length, int | np.integer) or length < 1:
            raise ValueError(f"window length must be a positive integer, got {length!r}")
        self._buf = np.zeros((int(length), int(size)), dtype=np.float32)
        self._filled = False

    @property
    def shape(self) -> tuple[int, int]:
        return self._buf.shape

    def reset(self, obs: np.ndarray) -> np.ndarray:
        """Fill the whole window with the first observation; return a copy."""
        self._buf[:] = self._checked(obs)
        self._filled = True
        return self._buf.copy()

    def push(self, obs: np.ndarray) -> np.ndarray:
        """Append the newest observation (dropping the oldest); return a copy."""
        if not self._filled:
            return self.reset(obs)
        row = self._checked(obs)
        self._buf[:-1] = self._buf[1:]
        self._buf[-1] = row
        return self._buf.copy()

    def clear(self) -> None:
        """Forget the window: the next `push` fills it again (a new episode)."""
        self._filled = False

    def _checked(self, obs: np.ndarray) -> np.ndarray:
        row = np.asarray(obs, dtype=np.float32).reshape(-1)
        if row.shape[0] != self._buf.shape[1]:
            raise ValueError(
                f"observation has {row.shape[0]} entries, the window expects {self._buf.shape[1]}"
            )
        return row
