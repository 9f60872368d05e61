"""Running statistics for training: observations (part of the policy) and returns (the trainer's).

The observation statistics live in the policy module as buffers, so they are saved in its
state dict, travel with every checkpoint and exported model, and stay frozen when the
policy is deployed: the deployed controller normalises exactly as the policy did when it
learned. They change only when the training code calls `ObservationNormalizer.update`.
The return statistics (`ReturnScaler`) only rescale the rewards PPO learns from; they are
saved in the training checkpoint, never in a policy.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["ObservationNormalizer", "ReturnScaler", "merge_moments"]


def merge_moments(count: torch.Tensor, mean: torch.Tensor, var: torch.Tensor,
                  batch: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Running (count, mean, population variance) merged with the samples ``batch``
    (``(n, ...)``, float64) by Chan et al.'s pairwise update, which stays accurate over
    millions of samples where summing squares would not."""
    n = float(batch.shape[0])
    b_mean = batch.mean(0)
    b_var = batch.var(0, unbiased=False)
    total = count + n
    delta = b_mean - mean
    m2 = var * count + b_var * n + delta**2 * count * n / total
    return total, mean + delta * n / total, m2 / total


class ObservationNormalizer(nn.Module):
    """Per-feature standardisation ``clip((x - mean) / sqrt(var + eps), -clip, clip)``.

    Applied to the last axis, so one set of statistics serves every frame of a window.
    The running moments are kept in float64 (they accumulate millions of samples); the
    forward pass uses float32 ``shift`` and ``scale`` buffers derived from them, so the
    graph has no casts and no data-dependent control flow.

    Parameters
    ----------
    size : int
        Number of features.
    clip : float
        Bound on the standardised values (> 0).
    eps : float
        Variance floor.
    enabled : bool
        When False the module is the identity (and `update` does nothing).
    """

    def __init__(self, size: int, clip: float = 10.0, eps: float = 1e-8,
                 enabled: bool = True) -> None:
        super().__init__()
        if size < 1:
            raise ValueError(f"size must be >= 1, got {size}")
        if not clip > 0:
            raise ValueError(f"clip must be > 0, got {clip}")
        self.size, self.clip, self.eps, self.enabled = int(size), float(clip), float(eps), enabled
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("mean", torch.zeros(size, dtype=torch.float64))
        self.register_buffer("var", torch.ones(size, dtype=torch.float64))
        self.register_buffer("shift", torch.zeros(size))
        self.register_buffer("scale", torch.ones(size))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.enabled:
            return x
        return torch.clamp((x - self.shift) * self.scale, -self.clip, self.clip)

    @torch.no_grad()
    def update(self, x: np.ndarray | torch.Tensor) -> None:
        """Merge a batch of samples (``(..., size)``) into the running moments (Chan et al.)."""
        if not self.enabled:
            return
        batch = torch.as_tensor(np.asarray(x), dtype=torch.float64).reshape(-1, self.size)
        if batch.shape[0] == 0:
            return
        if not torch.isfinite(batch).all():
            raise ValueError("observation statistics: the batch holds NaN or inf; not updated")
        count, mean, var = merge_moments(self.count, self.mean, self.var, batch)
        self.mean.copy_(mean)
        self.var.copy_(var)
        self.count.copy_(count)
        self._refresh()

    @torch.no_grad()
    def reset_statistics(self) -> None:
        self.count.zero_()
        self.mean.zero_()
        self.var.fill_(1.0)
        self._refresh()

    def _refresh(self) -> None:
        self.shift.copy_(self.mean.float())
        self.scale.copy_(torch.rsqrt(self.var + self.eps).float())

    def extra_repr(self) -> str:
        return f"size={self.size}, clip={self.clip}, enabled={self.enabled}"


class ReturnScaler:
    """Divide rewards by the running standard deviation of the discounted return.

    The scheme of gymnasium's ``NormalizeReward`` (and CleanRL's PPO): per environment the
    discounted return ``G_t = r_t + gamma G_{t-1}`` (restarted with each episode) is fed
    to running moments, and PPO learns from ``r_t / sqrt(var(G) + eps)``. The values, and
    with them the value loss and its gradient, are then O(1) whatever the size of the
    rewards, which matters from scratch: the first returns of the quarter-chord task are
    O(-10^4) and the reward of a regulated episode O(100). Advantages are normalised per
    minibatch anyway, so the scale changes the policy gradient only through the critic.

    The moments are updated once per rollout (`update`) and the rewards of that rollout
    are scaled with the updated ones (`scale`), so iteration k depends only on rollouts
    0..k; `state_dict` / `load_state_dict` carry them through a checkpoint.
    """

    def __init__(self, gamma: float, eps: float = 1e-8) -> None:
        self.gamma, self.eps = float(gamma), float(eps)
        self.count = torch.zeros((), dtype=torch.float64)
        self.mean = torch.zeros((), dtype=torch.float64)
        self.var = torch.ones((), dtype=torch.float64)

    @property
    def scale(self) -> float:
        """The factor rewards are multiplied by, ``1 / sqrt(var + eps)`` (1 before any data)."""
        return float(torch.rsqrt(self.var + self.eps)) if self.count > 0 else 1.0

    @torch.no_grad()
    def update(self, rewards: torch.Tensor, valid: torch.Tensor,
               done: torch.Tensor) -> None:
        """Merge the discounted returns of one rollout (``(num_steps, num_envs)`` arrays):
        ``valid`` False marks an autoreset step (no reward, the next episode starts) and
        ``done`` a step that ended its episode. Every environment starts the rollout with
        a fresh episode (`gustctrl.rl.ppo`)."""
        rewards = torch.as_tensor(rewards, dtype=torch.float64)
        valid = torch.as_tensor(valid, dtype=torch.bool)
        done = torch.as_tensor(done, dtype=torch.bool)
        if not torch.isfinite(rewards[valid]).all():
            raise ValueError("return statistics: the rewards hold NaN or inf; not updated")
        g = torch.zeros(rewards.shape[1], dtype=torch.float64)
        samples = []
        for t in range(rewards.shape[0]):
            g = torch.where(valid[t], self.gamma * g + rewards[t], torch.zeros_like(g))
            samples.append(g[valid[t]])
            g = torch.where(done[t], torch.zeros_like(g), g)
        batch = torch.cat(samples)
        if batch.numel():
            self.count, self.mean, self.var = merge_moments(self.count, self.mean, self.var,
                                                            batch)

    def state_dict(self) -> dict[str, float]:
        return {"count": float(self.count), "mean": float(self.mean), "var": float(self.var)}

    def load_state_dict(self, state: dict[str, float]) -> None:
        values = [state.get(k) for k in ("count", "mean", "var")]
        if not all(isinstance(v, (int, float)) and np.isfinite(v) for v in values) \
                or values[0] < 0 or values[2] < 0:
            raise ValueError(f"return statistics in the checkpoint are damaged: {state!r}")
        self.count, self.mean, self.var = (torch.tensor(float(v), dtype=torch.float64)
                                           for v in values)
