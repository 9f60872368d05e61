"""Running observation statistics that belong to a policy.

The statistics live in the policy module as buffers, so they are saved in its state dict,
travel with every checkpoint and exported model, and stay frozen when the policy is
deployed: the deployed controller normalises exactly as the policy did when it learned.
They change only when the training code calls `ObservationNormalizer.update`.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import nn

__all__ = ["ObservationNormalizer"]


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
        n = float(batch.shape[0])
        b_mean = batch.mean(0)
        b_var = batch.var(0, unbiased=False)
        total = self.count + n
        delta = b_mean - self.mean
        m2 = self.var * self.count + b_var * n + delta**2 * self.count * n / total
        self.mean.copy_(self.mean + delta * n / total)
        self.var.copy_(m2 / total)
        self.count.copy_(total)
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
