"""What PPO learns from (beyond the paper): rewards scaled by the return's spread, and
advantages with a lambda of their own.

``"variants": {"reward_scaling": {}}`` divides the rewards PPO learns from by the running
standard deviation of the discounted return (`gustctrl.rl.normalization.ReturnScaler`, as
gymnasium's ``NormalizeReward``), so values are O(1) from scratch as well; the learning
curve still reports the task's own rewards, and a checkpoint keeps the statistics.

``"variants": {"advantage_lambda": {"gae_lambda": 0.5}}`` computes the policy's advantages
with their own GAE lambda; the critic keeps its targets of ``ppo.gae_lambda``: a small
lambda credits an action with its TD error instead of its noisy return, which on the
mid-chord plant gives the same expected direction with several times the signal-to-noise
ratio per parameter (`benchmarks/gradient_snr.py`; docs/training.md, "Gradient signal and
noise"). (Flat keys
of older configurations: ``ppo.scale_rewards``, ``ppo.advantage_lambda``.)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import torch

from gustctrl.rl.normalization import ReturnScaler
from gustctrl.rl.variants.base import Variant, in_range, register

__all__ = ["AdvantageLambda", "RewardScaling"]


@register
@dataclass
class RewardScaling(Variant):
    """PPO learns from the rewards divided by the running std of the discounted return."""

    name = "reward_scaling"

    scaler: ReturnScaler | None = field(default=None, init=False, repr=False)

    def start(self, config: Any) -> None:
        self.scaler = ReturnScaler(config.ppo.gamma)

    def learning_rollout(self, trainer: Any, rollout: Any) -> Any:
        self.scaler.update(rollout.rewards, rollout.valid, rollout.terminated | rollout.truncated)
        return replace(rollout, rewards=rollout.rewards * self.scaler.scale)

    def update_stats(self) -> dict[str, float]:
        return {"reward_scale": self.scaler.scale}

    def state_dict(self) -> dict[str, Any]:
        return {"return_scaler": self.scaler.state_dict()}

    def load_state_dict(self, state: dict[str, Any], where: str) -> None:
        if "return_scaler" not in state:
            raise ValueError(f"{where}: {self.where} is on but the checkpoint holds no "
                             "return statistics")
        self.scaler.load_state_dict(state["return_scaler"])


@register
@dataclass
class AdvantageLambda(Variant):
    """The policy's advantages with GAE lambda ``gae_lambda``."""

    name = "advantage_lambda"

    gae_lambda: float | None = None

    def validate(self) -> None:
        in_range(self.where, "gae_lambda", self.gae_lambda, 0.0, 1.0)

    def is_noop(self) -> bool:
        return self.gae_lambda is None

    def advantages(self, trainer: Any, rollout: Any, advantages: torch.Tensor) -> torch.Tensor:
        return trainer.gae(rollout, self.gae_lambda)[0]
