"""The paper's per-step reward (eq. reward) and the episode metrics built on it."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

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
) -> float:
    """Reward of one control step; ``action`` is the applied pitch acceleration."""
    ref = cfg.cl_ref if cl_ref is None else cl_ref
    r = 1.0 - ((cl - ref) / cfg.cl_scale) ** 2 - abs((action - prev_action) / cfg.action_scale)
    return r - (cfg.truncation_penalty if cut else 0.0)


def episode_rewards(
    cl: np.ndarray,
    actions: np.ndarray,
    cut: bool,
    cfg: RewardConfig = RewardConfig(),
    cl_ref: np.ndarray | float | None = None,
    initial_action: float = 0.0,
) -> np.ndarray:
    """Vectorised `step_reward` over an episode; the penalty lands on the last step if ``cut``."""
    cl = np.asarray(cl, dtype=float)
    a = np.asarray(actions, dtype=float)
    ref = cfg.cl_ref if cl_ref is None else np.asarray(cl_ref, dtype=float)
    prev = np.concatenate([[initial_action], a[:-1]])
    r = 1.0 - ((cl - ref) / cfg.cl_scale) ** 2 - np.abs((a - prev) / cfg.action_scale)
    if cut and len(r):
        r[-1] -= cfg.truncation_penalty
    return r
