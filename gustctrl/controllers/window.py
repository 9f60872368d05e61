"""The observation window of the learned controllers: the last N observation vectors.

It lives beside the controllers, below the environment, because three layers share it:
`gustctrl.envs.single.GustLiftEnv` builds its observations with it, and the deployed
`gustctrl.rl.policy_controller.PolicyController` and `gustctrl.deploy.runtime.OnnxController`
rebuild the same window from measurements, so a policy sees at evaluation exactly the
layout it was trained on (and the ONNX path needs neither gymnasium nor torch).
(`gustctrl.envs.task.TaskSlot` keeps one per episode.)
"""

from __future__ import annotations

import numpy as np

__all__ = ["ObservationWindow"]


class ObservationWindow:
    """The last ``length`` observation vectors, oldest first; padded by repetition at reset.

    Shared by `GustLiftEnv` and the deployed `PolicyController` and `OnnxController`, so
    that a policy sees at evaluation exactly the window layout it was trained on.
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
        self._filled = False

    def _checked(self, obs: np.ndarray) -> np.ndarray:
        row = np.asarray(obs, dtype=np.float32).reshape(-1)
        if row.shape[0] != self._buf.shape[1]:
            raise ValueError(
                f"observation has {row.shape[0]} entries, the window expects {self._buf.shape[1]}"
            )
        return row
