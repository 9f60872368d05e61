"""Correlated exploration (beyond the paper): AR(1) action noise, scored as the rollout's
conditional or as noise outside the policy.

``"variants": {"exploration": {"correlation": 0.9}}`` makes the exploration noise the
AR(1) process eps_t = rho * eps_{t-1} + sqrt(1 - rho^2) * std * xi_t (an
Ornstein-Uhlenbeck process sampled at the control step, as in DDPG's exploration), with
rho = ``correlation``, stationary with standard deviation ``std`` from the first step of
every episode; the policy scored by PPO is the Gaussian N(mean + rho * eps_{t-1},
(1 - rho^2) std^2) given the previous step's noise, which the rollout records. White noise
at the control rate is what the |Delta alpha_ddot| term of the reward charges most and
what excites a P loop's control-rate mode (`gustctrl.linear.analysis.control_rate_pole`);
correlated noise of the same amplitude explores at the gusts' time scales instead. The
deterministic policy, and so every exported controller, is the same either way.

``"exogenous": true`` scores correlated exploration as what it is, noise outside the policy
added to its mean: the log-probability of a_t is that of the AR(1) process given the
previous action, N(mean(s_t) + rho * (a_{t-1} - mean(s_{t-1})), (1 - rho^2) std^2), with
both means those of the policy being updated (`exogenous_offsets`). Off (as every run
before it), the carried-over part is held at the rollout's value, and the update then
follows sum_k rho^k dJ/da_{t+k} at each step instead of dJ/da_t: a bump of the mean is
credited with the effect of a perturbation that lasts ~1 / (1 - rho) steps
(docs/training.md, "Scoring correlated exploration").
(Flat keys of older configurations: ``network.noise_correlation``, ``ppo.exogenous_noise``.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import torch

from gustctrl.rl.variants.base import Variant, Variants, in_range, register, require

__all__ = ["Exploration", "exogenous_offsets", "exploration_conditional"]


def exploration_conditional(rho: float, previous: torch.Tensor, fresh: torch.Tensor
                            ) -> tuple[torch.Tensor, torch.Tensor]:
    """Offset and scale of this step's exploration given the previous step's noise.

    Given eps_{t-1} (``previous``, normalised action units) the action is
    N(mean + rho * eps_{t-1}, (1 - rho^2) std^2), i.e. offset ``rho * previous`` and scale
    ``sqrt(1 - rho^2)``. At the first step of an episode (``fresh``) it is N(mean, std^2),
    so the process is stationary from the start.
    """
    offset = torch.where(fresh, torch.zeros_like(previous), rho * previous)
    scale = torch.where(fresh, torch.ones_like(previous),
                        torch.full_like(previous, math.sqrt(1.0 - rho * rho)))
    return offset, scale


def exogenous_offsets(policy: Any, prev_obs: torch.Tensor, prev_actions: torch.Tensor,
                      fresh: torch.Tensor, rho: float) -> torch.Tensor:
    """The carried-over exploration rho * (a_{t-1} - mean(s_{t-1})) under ``policy``.

    Under the rollout's policy it equals the rollout's ``noise_offsets`` (to round-off).
    ``prev_obs``, ``prev_actions`` and ``fresh`` (``(batch, ...)``) come from
    `gustctrl.rl.rollout.previous_steps`; the offset is 0 where ``fresh``.
    """
    carried = rho * (prev_actions - policy.action_mean(prev_obs))
    return torch.where(fresh.reshape(-1, 1), torch.zeros_like(carried), carried)


@register
@dataclass
class Exploration(Variant):
    """AR(1) exploration noise of correlation ``correlation`` from one control step to the
    next; ``exogenous`` scores it as noise outside the policy."""

    name = "exploration"
    on_policy = True

    correlation: float = 0.0
    exogenous: bool = False

    def validate(self) -> None:
        in_range(self.where, "correlation", self.correlation, 0.0, 1.0, hi_open=True)
        require(isinstance(self.exogenous, bool), f"{self.where}.exogenous must be true or "
                f"false, got {self.exogenous!r}")

    def is_noop(self) -> bool:
        return not self.correlation

    def check(self, variants: Variants, config: Any) -> None:
        require(not self.is_noop(), f"{self.where}.correlation must be > 0 (0 is white "
                "noise, the default without this variant)")

    def noise_conditional(self, previous: torch.Tensor, fresh: torch.Tensor
                          ) -> tuple[torch.Tensor, torch.Tensor]:
        return exploration_conditional(float(self.correlation), previous, fresh)

    def score_offsets(self, policy: Any, samples: dict[str, torch.Tensor],
                      idx: torch.Tensor) -> torch.Tensor | None:
        if not self.exogenous:
            return None
        return exogenous_offsets(policy, samples["prev_obs"][idx], samples["prev_actions"][idx],
                                 samples["fresh"][idx], float(self.correlation))
