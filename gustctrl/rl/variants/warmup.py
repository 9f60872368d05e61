"""What an update leaves alone (beyond the paper): the critic warm-up, which holds the policy
still while a new critic learns, and frozen observation statistics.

``"variants": {"critic_warmup": {"iterations": 3}}``: for the first ``iterations``
iterations only the value head (and a separate critic encoder) learns, the policy and the
shared encoder are left as they are, and so are the observation statistics: a new critic,
such as the privileged one of the ``critic`` variant on a pretrained actor, first learns
the values of the policy it is to judge. Its first iteration also shifts the new value
head's output onto the returns (`calibrate_value`).

``"variants": {"frozen_obs_norm": {}}`` never updates the observation statistics (those of
a pretrained policy stay as it was fitted with). (Flat keys of older configurations:
``ppo.critic_warmup_iterations``; ``ppo.update_obs_norm`` false.)
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import torch

from gustctrl.rl.variants.base import Variant, Variants, register, require

__all__ = ["CriticWarmup", "FrozenObsNorm", "calibrate_value"]


@torch.no_grad()
def calibrate_value(trainer: Any, rollout: Any) -> None:
    """Shift the value head's output by the constant that makes the mean advantage of
    ``rollout`` zero (the rollout's values are shifted alike, in place).

    A new value head starts near 0 where the values are O(10-100), and Adam moves the
    output bias by about the learning rate per step: at 1e-4 and 64 steps an iteration,
    tens of iterations of warm-up would go to the mean alone. GAE is linear in the values,
    so two evaluations (``trainer.gae``) give the shift exactly.
    """
    def mean_advantage(shift: float) -> float:
        adv, _ = trainer.gae(replace(rollout, values=rollout.values + shift,
                                     next_value=rollout.next_value + shift))
        return float(adv[rollout.valid].double().mean())

    a0, a1 = mean_advantage(0.0), mean_advantage(1.0)
    if a0 == a1:   # gamma = 1 and no bootstrap: a shift changes no advantage
        return
    shift = a0 / (a0 - a1)
    rollout.values += shift
    rollout.next_value += shift
    trainer.policy.critic[-1].bias += shift


@register
@dataclass
class CriticWarmup(Variant):
    """The first ``iterations`` updates move only the critic."""

    name = "critic_warmup"

    iterations: int = 0

    def validate(self) -> None:
        require(isinstance(self.iterations, int) and not isinstance(self.iterations, bool)
                and self.iterations >= 1,
                f"{self.where}.iterations must be an integer >= 1, got {self.iterations!r}")

    def is_noop(self) -> bool:
        return self.iterations == 0

    def check(self, variants: Variants, config: Any) -> None:
        # Before a refinement (the refine section) PPO may be all warm-up: it then only
        # calibrates the observation statistics and the critic, and the refinement moves
        # the actor.
        top = config.ppo.iterations - (getattr(config, "refine", None) is None)
        name = "ppo.iterations" + ("" if top == config.ppo.iterations else " - 1")
        require(self.iterations <= top, f"{self.where}.iterations must be an integer from 1 "
                f"to {name} ({top}), got {self.iterations!r}")

    def critic_only(self, iteration: int) -> bool:
        return iteration < self.iterations

    def before_advantages(self, trainer: Any, rollout: Any) -> None:
        if trainer.iteration == 0:
            calibrate_value(trainer, rollout)

    def freezes_obs_norm(self, iteration: int) -> bool:
        return self.critic_only(iteration)


@register
@dataclass
class FrozenObsNorm(Variant):
    """The observation statistics are never updated."""

    name = "frozen_obs_norm"

    def freezes_obs_norm(self, iteration: int) -> bool:
        return True
