"""The privileged critic (beyond the paper): a value head that reads more than the window.

``"variants": {"critic": {"state": true}}`` makes the critic asymmetric: its head also
reads `gustctrl.envs.task.critic_state`, the episode's progress and the parameters and timing of
its gusts, which the environment knows and the policy does not. The policy, and so every
exported controller, sees only the observation window either way.

``"noise": true`` (needs the ``exploration`` variant) lets the critic also read the part of
this step's exploration carried over from the last step, rho * eps_{t-1} (in units of
``network.init_action_std``). With correlated noise that part is state: it moves the next
~1 / (1 - rho) actions, so a critic that cannot see it leaves its effect on the return in
every advantage as noise. (Flat keys of older configurations: ``network.critic_state``,
``network.critic_noise``.)
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import torch

from gustctrl.envs.task import CRITIC_STATE_SIZE
from gustctrl.rl.variants.base import Variant, Variants, register, require

__all__ = ["Critic"]


@register
@dataclass
class Critic(Variant):
    """The value head also reads the environment's critic state (``state``) and the
    carried-over exploration noise (``noise``), in that order."""

    name = "critic"
    on_policy = True

    state: bool = False
    noise: bool = False

    def validate(self) -> None:
        for key in ("state", "noise"):
            value = getattr(self, key)
            require(isinstance(value, bool), f"{self.where}.{key} must be true or false, got "
                    f"{value!r}")

    def is_noop(self) -> bool:
        return not self.state and not self.noise

    def check(self, variants: Variants, config: Any) -> None:
        require(not self.is_noop(), f"{self.where} reads nothing beyond the window: set "
                "state or noise")
        require(not self.noise or "exploration" in variants,
                f"{self.where}.noise needs correlated exploration (variants.exploration): "
                "with white noise nothing is carried over for the critic to read")

    def critic_size(self, policy: Any) -> int:
        return (CRITIC_STATE_SIZE if self.state else 0) + (1 if self.noise else 0)

    def critic_parts(self, policy: Any, env_state: torch.Tensor,
                     noise_offset: torch.Tensor | None) -> list[torch.Tensor]:
        parts = []
        if self.state:
            parts.append(env_state)
        if self.noise:
            unit = policy.config.init_action_std / float(policy.action_half)
            parts.append(torch.zeros((env_state.shape[0], 1)) if noise_offset is None
                         else noise_offset.reshape(-1, 1) / unit)
        return parts

    @classmethod
    def on_transfer(cls, old: Variant | None, new: Variant | None, checkpoint: str,
                    keep_value_head: bool) -> bool:
        # What the value head reads is the run's; a head that reads otherwise is replaced.
        def reads(v: Variant | None) -> str:
            return "nothing beyond the window" if v is None else str(v.params())

        changed = reads(old) != reads(new)
        if changed and keep_value_head:
            raise ValueError(f"variants.critic is {reads(new)} but the critic of {checkpoint} "
                             f"reads {reads(old)}; set init.keep_value_head = false for a new "
                             "value head")
        return changed
