"""The paper's per-step reward (eq. reward) and the episode metrics built on it.

A reward that comes out NaN or infinite (a lift so large that its square overflows, as a
gust of strength 1e300 gives on the linear plant) is a divergence of the run: both
functions raise `gustctrl.errors.DivergenceError` naming the step, never return it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from gustctrl.errors import DivergenceError

__all__ = ["RewardConfig", "episode_rewards", "step_reward"]


@dataclass(frozen=True)
class RewardConfig:
    """r_t = 1 - ((C_L - C_Lref)/cl_scale)^2 - |(a_t - a_{t-1})/action_scale| - penalty*[cut]."""

    cl_ref: float = 0.0
    cl_scale: float = 0.3
    action_scale: float = 10.0
    truncation_penalty: float = 100.0

    def to_dict(self) -> dict[str, float]:
        return asdict(self)


def step_reward(
    cl: float,
    action: float,
    prev_action: float,
    cut: bool,
    cfg: RewardConfig = RewardConfig(),
    cl_ref: float | None = None,
    *,
    step: int = 0,
    t: float = float("nan"),
) -> float:
    """Reward of one control step; ``action`` is the applied pitch acceleration.

    ``step`` and ``t`` (the step's index and end time) only name the step in the
    `DivergenceError` of a non-finite reward.
    """
    ref = cfg.cl_ref if cl_ref is None else cl_ref
    with np.errstate(over="ignore", invalid="ignore"):
        try:
            r = 1.0 - ((cl - ref) / cfg.cl_scale) ** 2 \
                - abs((action - prev_action) / cfg.action_scale)
        except OverflowError:  # Python floats raise instead of giving inf
            r = -math.inf
    r = r - (cfg.truncation_penalty if cut else 0.0)
    if not math.isfinite(r):
        raise DivergenceError("the run", step, t, f"reward {r} from C_L = {cl}, "
                              f"alpha_ddot = {action}")
    return r


def episode_rewards(
    cl: np.ndarray,
    actions: np.ndarray,
    cut: bool,
    cfg: RewardConfig = RewardConfig(),
    cl_ref: np.ndarray | float | None = None,
    initial_action: float = 0.0,
    *,
    times: Sequence[float] | np.ndarray | None = None,
) -> np.ndarray:
    """Vectorised `step_reward` over an episode; the penalty lands on the last step if ``cut``.

    ``times`` (the end time of each step) only names the step in the `DivergenceError` of
    a non-finite reward, or of rewards whose episode sum overflows.
    """
    cl = np.asarray(cl, dtype=float)
    a = np.asarray(actions, dtype=float)
    ref = cfg.cl_ref if cl_ref is None else np.asarray(cl_ref, dtype=float)
    prev = np.concatenate([[initial_action], a[:-1]])
    with np.errstate(over="ignore", invalid="ignore"):
        r = 1.0 - ((cl - ref) / cfg.cl_scale) ** 2 - np.abs((a - prev) / cfg.action_scale)
        if cut and len(r):
            r[-1] -= cfg.truncation_penalty
        total = float(np.sum(r))
    if not math.isfinite(total):
        bad = np.flatnonzero(~np.isfinite(np.cumsum(r)))
        k = int(bad[0]) if bad.size else len(r) - 1
        t = float(times[k]) if times is not None and k < len(times) else float("nan")
        why = "; the rewards' sum overflows" if math.isfinite(r[k]) else ""
        raise DivergenceError("the run", k + 1, t, f"reward {r[k]} from C_L = {cl[k]}{why}")
    return r
